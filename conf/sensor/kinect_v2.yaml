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
preprocess:
  voxel_size: 0.01               # down-sampling leaf, m
  self_filter: kinematic         # kinematic | colour: which robot removal feeds grid and octree
  kinematic_padding: 0.02        # m
