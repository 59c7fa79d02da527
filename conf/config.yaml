# Root of the Hydra composition. DVC composes this into params.yaml (see .dvc/config, [hydra]);
# `dvc exp run -S scene.n_train=50` or `-S profile=tiny` recomposes it. Never edit params.yaml by hand:
# run `make params` (or any `dvc exp run`) after changing conf/.
defaults:
  - _self_
  - sensor: kinect_v2
  - reachability: default
  - robot: ur5          # after sensor: a robot may move the camera for its larger workspace
  - scene: default
  - label_expert: default
  - pretrain: default
  - finetune: default
  - evaluate: default
  - export_logs: default
  - profile: default

seed: 0
paths:
  data: data
  reports: reports
workers: 2           # worker processes for the per-scene / per-problem stages
