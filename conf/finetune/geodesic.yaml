# The heatmap head with the geodesic fields (brrt.learning.geodesic) as four more lattice channels: where the sensed
# grid's short free paths from the start to the goal run. The heatmap head's settings (conf/finetune/heatmap.yaml)
# plus the fields; they read robot.tool_radius (the free space is the tool's). Select it with
# `dvc exp run -S finetune=geodesic` (or `make params` after setting it in conf/config.yaml).
defaults:
  - heatmap
  - _self_

geodesic: true
