# Fine-tuning the pretrained VoxNet into the bottleneck regressor (stage finetune; brrt.learning.finetune).
# The label dataset's training problems are split BY SCENE: test_fraction of the scenes are the test split
# (test : train = 1 : 9), then val_fraction of the rest are held out for early stopping (never the test split).
epochs: 170                # the paper: about 170 epochs; early stopping usually ends sooner
patience: 20               # epochs without a validation improvement before stopping (best weights restored)
min_delta: 0.0
batch_size: 32
lr: 0.001                  # Adam
weight_decay: 0.001        # Adam's L2 penalty (chosen on the validation loss with the problem frame, 2026-12-17)
fc_hidden: 128             # the new hidden dense layer
dropout: 0.4               # after the hidden dense layer
test_fraction: 0.1         # of the training split's scenes
val_fraction: 0.1          # of the remaining scenes
cache_features: true       # frozen convs: compute their features once (eval mode) and train the dense layers on them
seed: 0
threads: 2                 # torch intra-op threads
device: cpu                # cpu | cuda | cuda:N (an error where CUDA is missing, never a silent fallback)
ablations: true            # also scratch / frozen / tune_all, on the full pool and on small_n problems
ablation_epochs: 25        # epoch cap of the scratch and tune_all ablations (they train every conv: slow on a CPU)
ablation_patience: 10
ablation_mirror_augment: false  # the ablations (all three modes alike) train without the mirror images: half the cost
small_n: 200               # the paper's dataset size
output_offset: segment     # none | segment: the 9 outputs are offsets from the 1/4, 1/2, 3/4 points of the start-goal
                           # segment (a fixed skip connection; same function class, an easier start)
feature_norm: true         # standardize the flattened conv features with training-set statistics (stored buffers)
mirror_augment: true       # also train on every problem mirrored in the x-z plane (grid flipped along y);
                           # chosen on the validation loss (benchmarks/finetune_heads.py, 2026-12-17)
reverse_augment: false     # also train on every problem (mirror images included) from its goal to its start, labels
                           # in reverse order. Off: it lowers the validation loss and the test ratio (0.80 -> 0.76,
                           # benchmarks/finetune_reverse.py) but raises the evaluation problems' (0.65 -> 0.67) and
                           # makes b-RRT*'s trees larger (benchmarks/finetune_planning.py, 3 fits each, 2026-12-21)
ablation_reverse_augment: false  # the ablations train without the reversed problems: half the cost
frame: problem             # world | problem: the convolutions see the grid resampled along each problem's frame
                           # (origin the start-goal midpoint, x toward the goal, z up), outputs rotated back
head: dense                # dense | heatmap: the paper's dense layers (BottleneckNet), or a head that localizes the
                           # points on the frozen convolutions' lattice (HeatmapNet; `-S finetune=heatmap` selects
                           # conf/finetune/heatmap.yaml, its settings). fc_hidden, dropout, output_offset: dense only
heatmap_width: 32          # channels of the heatmap head's three convolutions (heatmap only)
geodesic: false            # the heatmap head also sees the grid's geodesic fields (brrt.learning.geodesic: where the
                           # short free paths from the start to the goal run; heatmap only; `-S finetune=geodesic`)
geodesic_tau: 0.12         # m: the fields' length scale (two voxels; benchmarks/finetune_geodesic.py --tau)
