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
