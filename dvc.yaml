# The pipeline. Each stage declares the params it reads key by key, so a change re-runs only what it touches.
# Commands call `python` from the project's venv (`make run` puts .venv/bin first on PATH).
stages:
  # First whenever a parameter changes: every stage's settings built from params.yaml, so that a bad value fails
  # here in one line, before DVC removes any stage's outputs to run it. Its output does not change with the values
  # (a fixed constant), so a change still re-runs only the stages that declare the key.
  check_params:
    cmd: python pipeline/check_params.py
    deps:
      - pipeline/check_params.py
      - pipeline/_stage.py
      - pipeline/label_expert.py
      - src/brrt/__init__.py
      - src/brrt/atomic.py
      - src/brrt/config.py
      - src/brrt/errors.py
      - src/brrt/manifest.py
      - src/brrt/numerics.py
      - src/brrt/parallel.py
      - src/brrt/progress.py
      - src/brrt/settings.py
      - src/brrt/synthesis.py
      - src/brrt/evaluation
      - src/brrt/geometry
      - src/brrt/labelling
      - src/brrt/learning
      - src/brrt/logs
      - src/brrt/planning
      - src/brrt/reachability
      - src/brrt/robots
      - src/brrt/scenes
      - src/brrt/sensing
    params:
      - params.yaml:
    outs:
      - data/params_check.json

  synth_scenes:
    cmd: python pipeline/synth_scenes.py
    deps:
      - pipeline/synth_scenes.py
      - data/params_check.json
      - pipeline/_stage.py
      - src/brrt/synthesis.py
      - src/brrt/settings.py
      - src/brrt/geometry
      - src/brrt/robots
      - src/brrt/scenes
      - src/brrt/sensing
      - src/brrt/__init__.py
      - src/brrt/atomic.py
      - src/brrt/config.py
      - src/brrt/errors.py
      - src/brrt/parallel.py
      - src/brrt/numerics.py
      - src/brrt/progress.py
      - src/brrt/planning
    params:
      - seed
      - robot.name
      - robot.tool_radius
      - robot.home
      - grid.voxel_size
      - grid.center
      - grid.shape
      - octree.resolution
      - octree.unknown
      - scene.families
      - scene.train_families
      - scene.n_train
      - scene.n_eval_per_family
      - scene.problems_per_scene
      - scene.min_distance
      - scene.max_tries
      - scene.train_seed
      - scene.eval_seed
      - sensor.width
      - sensor.height
      - sensor.hfov_deg
      - sensor.vfov_deg
      - sensor.min_range
      - sensor.max_range
      - sensor.position
      - sensor.look_at
      - sensor.tilt_deg
      - sensor.yaw_deg
      - sensor.noise
      - sensor.extra_views
      - sensor.grid_views
      - preprocess.voxel_size
      - preprocess.self_filter
      - preprocess.kinematic_padding
      - paths.data
      - paths.reports
    outs:
      - data/synth_scenes
    metrics:
      - reports/scenes.json:
          cache: false
    plots:
      - reports/figures/synth_scenes:
          cache: false

  reachability:
    cmd: python pipeline/reachability.py
    deps:
      - pipeline/reachability.py
      - data/params_check.json
      - pipeline/_stage.py
      - src/brrt/reachability
      - src/brrt/robots
      - src/brrt/config.py
      - src/brrt/atomic.py
      - src/brrt/__init__.py
      - src/brrt/errors.py
      - src/brrt/parallel.py
      - src/brrt/numerics.py
      - src/brrt/progress.py
      - src/brrt/geometry/__init__.py
      - src/brrt/geometry/meshing.py
      - src/brrt/geometry/scene.py
    params:
      - robot.name
      - reachability.resolution
      - reachability.padding
      - reachability.z_min
      - reachability.orientation
      - reachability.n_restarts
      - reachability.max_iter
      - reachability.tol
      - reachability.rot_tol
      - reachability.warm_start
      - reachability.refine_passes
      - reachability.reach_margin
      - reachability.base_keepout
      - reachability.chunks
      - reachability.seed
      - paths.data
      - paths.reports
    outs:
      - data/reachability
    metrics:
      - reports/reachability.json:
          cache: false
    plots:
      - reports/figures/reachability:
          cache: false

  label_expert:
    cmd: python pipeline/label_expert.py
    deps:
      - pipeline/label_expert.py
      - data/params_check.json
      - pipeline/_stage.py
      - src/brrt/labelling
      - src/brrt/planning
      - src/brrt/geometry/scene.py
      - src/brrt/geometry/scene_io.py
      - src/brrt/geometry/voxel_grid.py
      - src/brrt/config.py
      - data/synth_scenes
      - data/reachability/reach_map.npz
      - src/brrt/__init__.py
      - src/brrt/atomic.py
      - src/brrt/errors.py
      - src/brrt/manifest.py
      - src/brrt/parallel.py
      - src/brrt/numerics.py
      - src/brrt/progress.py
      - src/brrt/geometry/__init__.py
      - src/brrt/geometry/meshing.py
      - src/brrt/reachability
      - src/brrt/robots
    params:
      - robot.tool_radius
      - label_expert.runs_per_problem
      - label_expert.step
      - label_expert.time_limit_s
      - label_expert.max_iterations
      - label_expert.min_separation
      - label_expert.clearance_spacing
      - label_expert.n_labels
      - label_expert.p_goal
      - label_expert.seed
      - label_expert.domain
      - label_expert.consensus
      - label_expert.consensus_radius
      - paths.data
      - paths.reports
    outs:
      - data/labels
    metrics:
      - reports/labels.json:
          cache: false

  pretrain:
    cmd: python pipeline/pretrain.py
    deps:
      - pipeline/pretrain.py
      - data/params_check.json
      - pipeline/_stage.py
      - src/brrt/learning/voxnet.py
      - src/brrt/learning/objects.py
      - src/brrt/learning/train.py
      - src/brrt/learning/checkpoint.py
      - src/brrt/learning/heatmap.py
      - src/brrt/learning/geodesic.py
      - src/brrt/learning/_geodesiccore.c
      - src/brrt/geometry/voxel_grid.py
      - src/brrt/geometry/meshing.py
      - src/brrt/sensing/camera.py
      - src/brrt/__init__.py
      - src/brrt/atomic.py
      - src/brrt/config.py
      - src/brrt/errors.py
      - src/brrt/parallel.py
      - src/brrt/numerics.py
      - src/brrt/progress.py
      - src/brrt/geometry/__init__.py
      - src/brrt/geometry/scene.py
      - src/brrt/learning/__init__.py
      - src/brrt/sensing/__init__.py
    params:
      - pretrain.n_per_class_train
      - pretrain.n_per_class_test
      - pretrain.views
      - pretrain.classes
      - pretrain.epochs
      - pretrain.batch_size
      - pretrain.lr
      - pretrain.weight_decay
      - pretrain.optimizer
      - pretrain.seed
      - pretrain.threads
      - pretrain.device
      - pretrain.save_dataset
      - paths.data
      - paths.reports
    outs:
      - data/pretrain
    metrics:
      - reports/pretrain.json:
          cache: false
    plots:
      - reports/pretrain_history.csv:
          cache: false
          x: epoch
          y: test_accuracy
      - reports/figures/pretrain:
          cache: false

  finetune:
    cmd: python pipeline/finetune.py
    deps:
      - pipeline/finetune.py
      - data/params_check.json
      - pipeline/_stage.py
      - src/brrt/learning/finetune.py
      - src/brrt/learning/metrics.py
      - src/brrt/learning/voxnet.py
      - src/brrt/learning/_warpcore.c
      - src/brrt/learning/train.py
      - src/brrt/learning/objects.py  # PretrainSettings' class check (train.py); never run here
      - src/brrt/learning/checkpoint.py
      - src/brrt/learning/heatmap.py
      - src/brrt/learning/geodesic.py
      - src/brrt/learning/_geodesiccore.c
      - data/labels
      - data/pretrain
      - src/brrt/__init__.py
      - src/brrt/atomic.py
      - src/brrt/config.py
      - src/brrt/errors.py
      - src/brrt/parallel.py
      - src/brrt/numerics.py
      - src/brrt/progress.py
      - src/brrt/geometry/__init__.py
      - src/brrt/geometry/meshing.py
      - src/brrt/geometry/scene.py
      - src/brrt/geometry/scene_io.py
      - src/brrt/geometry/voxel_grid.py
      - src/brrt/labelling
      - src/brrt/learning/__init__.py
      - src/brrt/planning/__init__.py
      - src/brrt/planning/collision.py
      - src/brrt/planning/distance.py
      - src/brrt/planning/nearest.py
      - src/brrt/planning/problem.py
      - src/brrt/planning/rrt_star.py
      - src/brrt/planning/samplers.py
      - src/brrt/planning/settings.py
      - src/brrt/planning/smoothing.py
      - src/brrt/reachability
      - src/brrt/sensing/__init__.py
      - src/brrt/sensing/camera.py
      - src/brrt/robots
    params:
      - finetune.epochs
      - finetune.patience
      - finetune.min_delta
      - finetune.batch_size
      - finetune.lr
      - finetune.weight_decay
      - finetune.fc_hidden
      - finetune.dropout
      - finetune.test_fraction
      - finetune.val_fraction
      - finetune.cache_features
      - finetune.seed
      - finetune.threads
      - finetune.device
      - finetune.ablations
      - finetune.ablation_epochs
      - finetune.ablation_patience
      - finetune.ablation_mirror_augment
      - finetune.ablation_reverse_augment
      - finetune.output_offset
      - finetune.feature_norm
      - finetune.mirror_augment
      - finetune.reverse_augment
      - finetune.frame
      - finetune.head
      - finetune.heatmap_width
      - finetune.geodesic
      - finetune.geodesic_tau
      - finetune.small_n
      - robot.tool_radius
      - paths.data
      - paths.reports
    outs:
      - data/finetune
    metrics:
      - reports/finetune.json:
          cache: false
    plots:
      - reports/finetune_history.csv:
          cache: false
          x: epoch
          y: test_loss
      - reports/figures/finetune:
          cache: false

  evaluate:
    cmd: python pipeline/evaluate.py
    deps:
      - pipeline/evaluate.py
      - data/params_check.json
      - pipeline/_stage.py
      - src/brrt/planning
      - src/brrt/learning/predict.py
      - data/synth_scenes
      - data/reachability/reach_map.npz
      - data/labels
      - data/finetune/model.pt
      - src/brrt/__init__.py
      - src/brrt/atomic.py
      - src/brrt/config.py
      - src/brrt/errors.py
      - src/brrt/manifest.py
      - src/brrt/parallel.py
      - src/brrt/numerics.py
      - src/brrt/progress.py
      - src/brrt/evaluation
      - src/brrt/geometry
      - src/brrt/labelling
      - src/brrt/learning/__init__.py
      - src/brrt/learning/checkpoint.py
      - src/brrt/learning/heatmap.py
      - src/brrt/learning/geodesic.py
      - src/brrt/learning/_geodesiccore.c
      - src/brrt/learning/voxnet.py
      - src/brrt/learning/_warpcore.c
      - src/brrt/reachability
      - src/brrt/robots
      - src/brrt/sensing/__init__.py
      - src/brrt/sensing/camera.py
      - src/brrt/sensing/preprocess.py
      - src/brrt/sensing/self_filter.py
      - src/brrt/sensing/sense.py
      - src/brrt/sensing/freespace.py
      - src/brrt/settings.py
    params:
      - robot.name
      - robot.tool_radius
      - evaluate.families
      - evaluate.n_problems_per_family
      - evaluate.n_seeds
      - evaluate.planners
      - evaluate.time_limit_s
      - evaluate.max_iterations
      - evaluate.step
      - evaluate.k_nearest
      - evaluate.rrt_p_goal
      - evaluate.p_goal
      - evaluate.p_bottleneck
      - evaluate.sigma
      - evaluate.project_radius
      - evaluate.n_random_bottlenecks
      - evaluate.world
      - evaluate.domain
      - evaluate.smooth
      - evaluate.arm_check
      - evaluate.ompl_motion
      - evaluate.dense_spacing
      - evaluate.sensed_margin
      - evaluate.n_bootstrap
      - evaluate.seed
      - evaluate.output_suffix
      - paths.data
      - paths.reports
    outs:
      - data/evaluate
      - reports/evaluate.md:
          cache: false
    metrics:
      - reports/evaluate.json:
          cache: false
    plots:
      - reports/evaluate_tree_size.csv:
          cache: false
          template: bar_horizontal
          x: value
          y: group
      - reports/evaluate_time.csv:
          cache: false
          template: bar_horizontal
          x: value
          y: group
      - reports/figures/evaluate:
          cache: false

  export_logs:
    cmd: python pipeline/export_logs.py
    deps:
      - pipeline/export_logs.py
      - data/params_check.json
      - pipeline/_stage.py
      - src/brrt/logs
      - src/brrt/planning
      - src/brrt/robots
      - src/brrt/geometry
      - src/brrt/evaluation/benchmark.py
      - src/brrt/manifest.py
      - src/brrt/learning/predict.py
      - data/synth_scenes
      - data/reachability
      - data/labels
      - data/finetune
      - src/brrt/__init__.py
      - src/brrt/atomic.py
      - src/brrt/config.py
      - src/brrt/errors.py
      - src/brrt/parallel.py
      - src/brrt/numerics.py
      - src/brrt/progress.py
      - src/brrt/evaluation/__init__.py
      - src/brrt/evaluation/ompl_baseline.py
      - src/brrt/labelling
      - src/brrt/learning/__init__.py
      - src/brrt/learning/checkpoint.py
      - src/brrt/learning/heatmap.py
      - src/brrt/learning/geodesic.py
      - src/brrt/learning/_geodesiccore.c
      - src/brrt/learning/voxnet.py
      - src/brrt/learning/_warpcore.c
      - src/brrt/reachability
      - src/brrt/sensing/__init__.py
      - src/brrt/sensing/camera.py
      - src/brrt/sensing/preprocess.py
      - src/brrt/sensing/self_filter.py
      - src/brrt/sensing/sense.py
      - src/brrt/sensing/freespace.py
      - src/brrt/settings.py
    params:
      - robot.name
      - robot.tool_radius
      - export_logs.runs
      - export_logs.per_family
      - export_logs.planners
      - export_logs.seed
      - export_logs.seed_index
      - export_logs.world
      - export_logs.domain
      - export_logs.step
      - export_logs.time_limit_s
      - export_logs.max_iterations
      - export_logs.rate_hz
      - export_logs.velocity_scale
      - export_logs.a_max
      - export_logs.expert_labels
      - export_logs.check
      - paths.data
      - paths.reports
    outs:
      - data/logs
    metrics:
      - reports/export_logs.json:
          cache: false

plots:
  - finetune_loss:
      x: epoch
      y:
        reports/finetune_history.csv: [train_loss, test_loss]
