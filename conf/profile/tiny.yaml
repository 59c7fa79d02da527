# @package _global_
# CI-sized: every stage runs, in a few minutes on 2 cores.
profile_name: tiny
scene:
  n_train: 20
  n_eval_per_family: 2
  problems_per_scene: 4
pretrain:
  n_per_class_train: 6
  n_per_class_test: 3
  views: 1
  epochs: 2
reachability:
  resolution: 0.05
label_expert:
  runs_per_problem: 2
finetune:
  epochs: 20
  patience: 5
  ablation_epochs: 2
  ablation_patience: 2
  small_n: 10
evaluate:
  n_problems_per_family: 2
  n_seeds: 2
  time_limit_s: 2.0
  max_iterations: 5000
  n_bootstrap: 200
export_logs:
  per_family: 1
  max_iterations: 5000
