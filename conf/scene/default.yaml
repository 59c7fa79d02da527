# Scene synthesis and planning problems (stage synth_scenes).
families: [elongated_human, narrow_circular, short_cluttered]   # the paper's three (evaluation)
train_families: [elongated_human, narrow_circular, short_cluttered, random_clutter]
n_train: 1000              # training problems, spread evenly over train_families
n_eval_per_family: 20      # held-out problems per evaluation family (other seeds)
problems_per_scene: 5      # problems drawn in each generated scene
min_distance: 0.2          # minimum start-goal distance, m
max_tries: 4000            # candidate draws per scene before giving up on it
train_seed: 1              # seed streams: training scenes
eval_seed: 2               #               held-out scenes (never overlap with training)
