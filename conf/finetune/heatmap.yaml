# The heatmap head (brrt.learning.heatmap.HeatmapNet) instead of the paper's dense layers: the default fine-tune's
# settings, with those the heatmap studies used (benchmarks/finetune_heatmap.py, finetune_combined.py).
# Select it with `dvc exp run -S finetune=heatmap` (or `make params` after setting it in conf/config.yaml).
defaults:
  - default
  - _self_

head: heatmap
frame: problem             # the heatmaps lie on the problem-frame lattice
weight_decay: 0.0001
epochs: 40                 # the studies' cap; their fits stopped at epoch 20-30
patience: 10
mirror_augment: false      # mirroring gave no gain for this head in the studies (0.77 against 0.775, twice the cost)
