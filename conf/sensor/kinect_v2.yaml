# @package _global_
# Eye-to-hand Kinect v2-like RGB-D camera and the paper's preprocessing.
sensor:
  width: 512
  height: 424
  hfov_deg: 70.6
  vfov_deg: 60.0
  min_range: 0.5
  max_range: 4.5
  position: [1.9, 0.0, 1.6]      # in the robot base frame, m
  look_at: [0.4, 0.0, 0.3]       # sets the heading (the camera faces this point's direction)
  tilt_deg: 45.0                 # pitched down 45 degrees, as in the paper's set-up
  yaw_deg: 0.0                   # camera heading about the base z axis (the families stand at +x)
  noise: true                    # range-dependent depth noise
  # More fixed cameras (same Kinect) whose self-filtered clouds are fused into cloud.ply / octree.bt, the map the
  # planner checks collisions against, and whose depth images say which space is empty (octree.unknown). A field
  # left out takes the primary's value; azimuth_deg swings the camera round the vertical axis through look_at. One
  # camera on each side, one behind the robot and one on the ceiling above its base (brrt.settings.DEFAULT_EXTRA_VIEWS):
  # the paper's single camera misses the backs of people and the far faces of walls, the four wall cameras the space
  # between the people and the robot (benchmarks/unknown_world.py, reports/unknown_world.md).
  # The paper's single camera: -S 'sensor.extra_views=[]'
  extra_views:
    - {azimuth_deg: 90.0}
    - {azimuth_deg: -90.0}
    - {azimuth_deg: 180.0}
    - {position: [0.0, 0.0, 2.6], look_at: [0.45, 0.0, 0.3], tilt_deg: 88.0}
  grid_views: primary            # the 32^3 network grid: primary (the paper's one camera) | all (every view's rays)
preprocess:
  voxel_size: 0.01               # down-sampling leaf, m
  self_filter: kinematic         # kinematic | colour: which robot removal feeds grid and octree
  kinematic_padding: 0.02        # m
