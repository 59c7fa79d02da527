# Run logs (stage export_logs; brrt.logs.export): selected held-out problems re-planned deterministically, their
# joint paths time-parametrized within the robot's joint velocity limits, each written as data/logs/<run>.mcap
# (Foxglove schemas) and data/logs/<run>.rrd (Rerun), <run> = <problem>__<planner>__s<seed>.
runs: []                   # explicit runs: [{problem: eval-narrow_circular-0000-000, planner: rrt_star, seed: 12}]
                           # (seed: the planner seed, e.g. a row of data/evaluate/runs.jsonl); empty: per_family
per_family: 1              # the first per_family held-out problems of each family, each with every planner
planners: [rrt_star, b_rrt_star_learned]   # rrt_star | b_rrt_star_oracle | b_rrt_star_learned (evaluate's meanings)
seed: 0                    # per_family runs use evaluate's seed of run seed_index: run_seed(seed, problem id, seed_index)
seed_index: 0
world: sensed              # sensed (the scene's octree.bt, as evaluate) | geometry (the exact obstacles)
domain: reach_map          # reach_map (data/reachability/reach_map.npz) | workspace_box (the scene's box; tests)
step: 0.05                 # RRT* extension step, m
time_limit_s: 30.0         # a safety net: keep max_iterations the binding budget (deterministic plans)
max_iterations: 20000      # sampling iterations per run (the search stops at its first path)
rate_hz: 50.0              # trajectory sample rate, Hz (>= 50)
velocity_scale: 1.0        # fraction of the robot's joint velocity limits the trajectory moves at, (0, 1]
a_max: null                # rad/s^2: a trapezoidal speed profile; null: each segment at its velocity limit
expert_labels: true        # label_expert's labels (data/labels/eval): the expert markers and the oracle's points
check: true                # rerun mcap check / mcap convert / rrd verify on every file (a failure fails the stage)
