# @package reachability
# The reach map X: voxels whose centre IK reaches at the fixed tool orientation (brrt.reachability).
resolution: 0.02       # voxel edge, m (the tiny profile: 0.05)
padding: 0.05          # grid = workspace sphere's bounding box grown by this, m
z_min: 0.0             # the base plane: no voxels below it (null: keep the whole box)
orientation: default   # default | 9 numbers (row-major rotation) | 4 numbers (quaternion x, y, z, w)
n_restarts: 6          # random IK restarts per voxel after the warm start and the neighbour seed
max_iter: 100          # damped least-squares iterations per attempt
tol: 0.0001            # position tolerance, m
rot_tol: 0.001         # orientation tolerance, rad
warm_start: true       # seed each x-slab from the previous slab's solutions (false: q_home)
refine_passes: 3       # retry failed voxels next to reachable ones from the neighbour's solution
reach_margin: 0.02     # pre-filter: drop voxels farther than reach + margin from the shoulder arc, m
base_keepout: true     # pre-filter: drop voxels inside the base link's box
chunks: 4              # fixed work split (the map does not depend on the worker count)
seed: 0
