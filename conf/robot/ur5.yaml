# @package _global_
# Universal Robots UR5 from example-robot-data (reach 0.85 m).
robot:
  name: ur5            # a catalog name (ur5, abb_irb1410) or a URDF path
  tool_radius: 0.05    # the planned tool sphere, m
  # joint configuration while sensing (null = the catalog's home): the arm folded upright, out of the cameras' way
  # (at home it hides the space under the forearm from every camera; with octree.unknown: occupied that space is
  # blocked: benchmarks/unknown_world.py, 10 of 20 elongated_human eval problems invalid at home, 0 folded)
  home: [0.0, -1.5707963267948966, 0.0, -1.5707963267948966, 0.0, 0.0]
grid:                  # the 32^3 environment descriptor, covering the reachable workspace
  voxel_size: 0.06     # 32 x 0.06 = 1.92 m per side (the paper: 0.1 m for the 1.44 m-reach IRB 1410)
  center: [0.0, 0.0, 0.40]
  shape: [32, 32, 32]
octree:
  resolution: 0.02     # OctoMap leaf size for collision checking, m
  unknown: occupied    # free | occupied: space no camera saw to be empty is added to the octree (brrt.sensing.freespace)
