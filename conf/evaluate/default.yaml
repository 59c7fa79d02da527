# Evaluation (stage evaluate; brrt.evaluation.benchmark): every planner on the held-out problems.
families: [elongated_human, narrow_circular, short_cluttered]
n_problems_per_family: 20  # eval-split problems per family (the first ones of problems.json)
n_seeds: 5                 # runs per problem and planner (our planners share the seed of each run)
planners: [rrt_star, b_rrt_star_learned, b_rrt_star_oracle, b_rrt_star_random, ompl_rrt_star, ompl_rrt_connect]
time_limit_s: 10.0         # search budget per run, s (a run without a path by then is a failure)
max_iterations: 100000     # sampling iterations per run (large: the time budget binds)
step: 0.05                 # extension step d, m (also OMPL's range)
k_nearest: 3               # choose-parent / rewire neighbours (the paper: 3)
rrt_p_goal: 0.1            # the RRT* baseline's goal bias (the paper: 10 %); also OMPL RRTstar's
p_goal: 0.2                # b-RRT*: P(goal sample)        (the paper's Algorithm 2: 0.2; its code: 0.3)
p_bottleneck: 0.4          # b-RRT*: P(bottleneck sample)  (the paper: 0.4; its code: 0.5)
sigma: 0.0                 # b-RRT*: Gaussian noise on bottleneck samples, m (0: the points themselves)
project_radius: 0.0        # b-RRT*: > 0 moves a point inside an obstacle (of the planner's map) to the nearest
                           # free point within this distance, m, before planning; 0: the points as given (the paper).
                           # 0.15 measured worse on elongated_human (README, evaluate), so it is off
n_random_bottlenecks: 3    # the random control's points per run
world: sensed              # sensed (tool sphere vs the scene's octree.bt, as in the paper) | geometry (exact obstacles)
domain: reach_map          # reach_map (data/reachability/reach_map.npz) | workspace_box (the scene's box; tests)
smooth: true               # shortcut + Bezier smoothing of our paths (not timed in planning_time_s)
arm_check: true            # joint path + whole-arm collision check of our paths (OMPL runs: none)
ompl_motion: exact         # exact (our swept-sphere edge test) | discrete (OMPL's validator at the tool radius)
dense_spacing: 0.005       # independent dense check of every path against the true geometry, m
sensed_margin: 0.0         # m added to the tool sphere against the sensed octree (all planners; not the dense check);
                           # null: max(octree.resolution / 2, 1.5 x the depth-noise sigma at 1.9 m) = 1 cm for the UR5
                           # (brrt.planning.pipeline.default_sensed_margin, where the choice is measured and explained).
                           # 0: the octree already holds unseen space as occupied (octree.unknown), and with 1 cm
                           # the tool-sized narrow_circular openings close (README, evaluate).
n_bootstrap: 2000          # bootstrap resamples for the intervals (fixed seed)
seed: 0                    # run seeds come from (seed, problem id, seed index)
workers: 2                 # worker processes (results do not depend on it; timings do)
output_suffix: ""          # "": the stage's outputs; NAME or auto (p<p_goal>_<p_bottleneck>): reports/sweeps/evaluate_NAME.*
