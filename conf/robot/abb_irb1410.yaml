# @package _global_
# ABB IRB 1410 (the paper's arm), URDF written in this project from ABB's product specification.
robot:
  name: abb_irb1410
  tool_radius: 0.06
  home: null
grid:
  voxel_size: 0.10     # the paper's value
  center: [0.0, 0.0, 0.70]
  shape: [32, 32, 32]
octree:
  resolution: 0.03
  unknown: occupied    # free | occupied: space no camera saw to be empty is added to the octree (brrt.sensing.freespace)
sensor:
  position: [3.0, 0.0, 2.4]   # farther back for the 1.44 m reach
reachability:
  resolution: 0.04     # the 1.44 m reach makes a 2 cm sweep take ~10 min
