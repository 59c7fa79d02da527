seed: 0
paths:
  data: data
  reports: reports
workers: 2
sensor:
  width: 512
  height: 424
  hfov_deg: 70.6
  vfov_deg: 60.0
  min_range: 0.5
  max_range: 4.5
  position:
  - 1.9
  - 0.0
  - 1.6
  look_at:
  - 0.4
  - 0.0
  - 0.3
  tilt_deg: 45.0
  yaw_deg: 0.0
  noise: true
  extra_views:
  - azimuth_deg: 90.0
  - azimuth_deg: -90.0
  - azimuth_deg: 180.0
  - position:
    - 0.0
    - 0.0
    - 2.6
    look_at:
    - 0.45
    - 0.0
    - 0.3
    tilt_deg: 88.0
  grid_views: primary
preprocess:
  voxel_size: 0.01
  self_filter: kinematic
  kinematic_padding: 0.02
reachability:
  resolution: 0.02
  padding: 0.05
  z_min: 0.0
  orientation: default
  n_restarts: 6
  max_iter: 100
  tol: 0.0001
  rot_tol: 0.001
  warm_start: true
  refine_passes: 3
  reach_margin: 0.02
  base_keepout: true
  chunks: 4
  seed: 0
robot:
  name: ur5
  tool_radius: 0.05
  home:
  - 0.0
  - -1.5707963267948966
  - 0.0
  - -1.5707963267948966
  - 0.0
  - 0.0
grid:
  voxel_size: 0.06
  center:
  - 0.0
  - 0.0
  - 0.4
  shape:
  - 32
  - 32
  - 32
octree:
  resolution: 0.02
  unknown: occupied
scene:
  families:
  - elongated_human
  - narrow_circular
  - short_cluttered
  train_families:
  - elongated_human
  - narrow_circular
  - short_cluttered
  - random_clutter
  n_train: 1000
  n_eval_per_family: 20
  problems_per_scene: 5
  min_distance: 0.2
  max_tries: 4000
  train_seed: 1
  eval_seed: 2
label_expert:
  runs_per_problem: 16
  step: 0.05
  time_limit_s: 20.0
  max_iterations: 20000
  min_separation: 0.1
  clearance_spacing: 0.005
  n_labels: 3
  p_goal: 0.1
  seed: 0
  workers: 2
  domain: reach_map
  consensus: medoid
  consensus_radius: 0.05
pretrain:
  n_per_class_train: 120
  n_per_class_test: 30
  views: 3
  classes: null
  epochs: 20
  batch_size: 64
  lr: 0.001
  weight_decay: 0.0
  optimizer: adam
  seed: 0
  threads: 2
  device: cpu
  save_dataset: true
finetune:
  epochs: 170
  patience: 20
  min_delta: 0.0
  batch_size: 32
  lr: 0.001
  weight_decay: 0.001
  fc_hidden: 128
  dropout: 0.4
  test_fraction: 0.1
  val_fraction: 0.1
  cache_features: true
  seed: 0
  threads: 2
  device: cpu
  ablations: true
  ablation_epochs: 25
  ablation_patience: 10
  ablation_mirror_augment: false
  small_n: 200
  output_offset: segment
  feature_norm: true
  mirror_augment: true
  reverse_augment: false
  ablation_reverse_augment: false
  frame: problem
  head: dense
  heatmap_width: 32
  geodesic: false
  geodesic_tau: 0.12
evaluate:
  families:
  - elongated_human
  - narrow_circular
  - short_cluttered
  n_problems_per_family: 20
  n_seeds: 5
  planners:
  - rrt_star
  - b_rrt_star_learned
  - b_rrt_star_oracle
  - b_rrt_star_random
  - ompl_rrt_star
  - ompl_rrt_connect
  time_limit_s: 10.0
  max_iterations: 100000
  step: 0.05
  k_nearest: 3
  rrt_p_goal: 0.1
  p_goal: 0.2
  p_bottleneck: 0.4
  sigma: 0.0
  project_radius: 0.0
  n_random_bottlenecks: 3
  world: sensed
  domain: reach_map
  smooth: true
  arm_check: true
  ompl_motion: exact
  dense_spacing: 0.005
  sensed_margin: 0.0
  n_bootstrap: 2000
  seed: 0
  workers: 2
  output_suffix: ''
export_logs:
  runs: []
  per_family: 1
  planners:
  - rrt_star
  - b_rrt_star_learned
  seed: 0
  seed_index: 0
  world: sensed
  domain: reach_map
  step: 0.05
  time_limit_s: 30.0
  max_iterations: 20000
  rate_hz: 50.0
  velocity_scale: 1.0
  a_max: null
  expert_labels: true
  check: true
profile_name: default
