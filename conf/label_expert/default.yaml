# Expert labels (stage label_expert): a 10 % goal-biased RRT* on the exact scene geometry, first feasible path,
# its n_labels lowest-clearance points (brrt.labelling.bottlenecks).
runs_per_problem: 16       # expert runs per problem (different seeds); > 1: combined by `consensus`
step: 0.05                 # RRT* extension step, m
time_limit_s: 20.0         # wall-clock budget per run, s (a safety net: keep max_iterations the binding budget,
                           # a time cut makes the labels depend on the machine)
max_iterations: 20000      # sampling iterations per run
min_separation: 0.1        # least arc-length distance between two labels of one path, m (2 tool radii)
clearance_spacing: 0.005   # path sampling for the clearance profile, m
n_labels: 3                # bottleneck points per problem (the paper: 3)
p_goal: 0.1                # goal bias of the expert (the paper: 10 %)
seed: 0                    # per-problem generators come from (seed, problem id)
workers: 2                 # worker processes
domain: reach_map          # reach_map (data/reachability/reach_map.npz) | workspace_box (the scene's box; tests)
consensus: medoid          # runs > 1: medoid (the labels of the run most like the others) | cluster (the k points
                           # supported by the most runs: brrt.labelling.bottlenecks.consensus_labels)
consensus_radius: 0.05     # cluster: two runs' bottlenecks within this distance (m) support each other
