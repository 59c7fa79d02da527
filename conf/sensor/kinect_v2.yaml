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
  # planner checks collisions against. A field left out takes the primary's value; azimuth_deg swings the camera
  # round the vertical axis through look_at. One camera on each side and one behind the robot: a single camera
  # misses the backs of people and the far faces of walls (see brrt.settings.DEFAULT_EXTRA_VIEWS).
  # The pipeline keeps the paper's single camera (extra_views: []): with the 4-camera rig below and a 1 cm margin the
  # sensed-world dense check fails far less, but most narrow_circular problems become unsolvable (README, evaluate).
  # The CLI (brrt sense / plan / predict) senses with the rig (brrt.settings.DEFAULT_EXTRA_VIEWS) unless
  # --single-camera. To run the pipeline with it:
  #   -S 'sensor.extra_views=[{azimuth_deg: 90.0}, {azimuth_deg: -90.0}, {azimuth_deg: 180.0}]'
  extra_views: []
  grid_views: primary            # the 32^3 network grid: primary (the paper's one camera) | all (every view's rays)
preprocess:
  voxel_size: 0.01               # down-sampling leaf, m
  self_filter: kinematic         # kinematic | colour: which robot removal feeds grid and octree
  kinematic_padding: 0.02        # m
