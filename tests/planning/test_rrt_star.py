import numpy as np
import pytest

from brrt.errors import BrrtInputError
from brrt.planning.collision import SceneChecker
from brrt.planning.problem import BoxDomain, PlanningProblem
from brrt.planning.rrt_star import solve
from brrt.planning.samplers import BottleneckSampler, GoalBiasedSampler
from brrt.planning.settings import RRTStarSettings
from brrt.planning.smoothing import bezier_smooth, dense_path_check, shortcut

from planning_scenes import DOMAIN, HOLE_CENTRE, SCENES_AND_PROBLEMS, TOOL_R

FAST = RRTStarSettings(step=0.05, max_iterations=20000, time_limit_s=20.0)


def _rrt(problem, scene, seed, settings=FAST):
    checker = SceneChecker(scene, TOOL_R)
    sampler = GoalBiasedSampler(problem.domain, problem.goal, 0.1)
    return solve(problem, checker, sampler, settings, np.random.default_rng(seed)), checker


def _assert_tree_consistent(r):
    par, pos, cost = r.tree_parents, r.tree_positions, r.tree_costs
    assert par[0] == -1 and np.all(par[1:] >= 0) and np.all(par[1:] < len(par))
    edge = np.linalg.norm(pos[1:] - pos[par[1:]], axis=1)
    assert np.allclose(cost[1:], cost[par[1:]] + edge, rtol=0, atol=1e-9)
    assert cost[0] == 0.0


def test_rewiring_keeps_costs_consistent(hole_scene, hole_problem):
    s = RRTStarSettings(step=0.05, max_iterations=4000, stop_at_first=False, time_limit_s=20.0)
    r, _ = _rrt(hole_problem, hole_scene, seed=3, settings=s)  # seed 3 finds its first path at ~900 iterations
    assert r.solved and r.final_tree_size > 1500
    _assert_tree_consistent(r)
    # Optimisation after the first path never makes the path worse, and the final cost is the path's length.
    assert r.final_cost == pytest.approx(r.path_length, abs=1e-9)
    first, _ = _rrt(hole_problem, hole_scene, seed=3)
    assert r.final_cost <= first.final_cost + 1e-12
    assert r.tree_size == first.tree_size  # the first path appears at the same iteration either way


def test_rewiring_lowers_tree_costs(hole_scene, hole_problem):
    trees = {}
    for rewire in (True, False):
        s = RRTStarSettings(step=0.05, max_iterations=1500, stop_at_first=False, rewire=rewire)
        trees[rewire] = _rrt(hole_problem, hole_scene, 0, s)[0]
    on, off = trees[True], trees[False]
    # Same samples, same vertices (rewiring never changes which vertices are added) ...
    assert np.array_equal(on.tree_positions, off.tree_positions)
    # ... but rewired vertices get a later-added parent and every cost-to-come is at most the unrewired one.
    assert np.all(off.tree_parents[1:] < np.arange(1, off.final_tree_size))
    assert np.any(on.tree_parents[1:] > np.arange(1, on.final_tree_size))
    assert np.all(on.tree_costs <= off.tree_costs + 1e-9) and on.tree_costs.sum() < off.tree_costs.sum() - 1e-3
    _assert_tree_consistent(on)


@pytest.mark.parametrize("name,make,endpoints", SCENES_AND_PROBLEMS)
def test_paths_are_free_under_the_independent_check(name, make, endpoints):
    scene = make()
    problem = PlanningProblem(endpoints[0], endpoints[1], DOMAIN)
    for seed in (0, 1):
        r, checker = _rrt(problem, scene, seed)
        assert r.solved, f"{name} seed {seed}: {r.message}"
        wp = r.waypoints
        assert np.array_equal(wp[0], problem.start) and np.array_equal(wp[-1], problem.goal)
        raw = dense_path_check(wp, scene, TOOL_R)
        assert raw.free, f"{name}: raw path collides at {raw.worst_point}"
        assert r.min_clearance >= -1e-9
        assert abs(r.min_clearance - raw.min_clearance) < 0.01
        short = shortcut(wp, checker, np.random.default_rng(seed), iterations=200)
        assert len(short) < len(wp) and dense_path_check(short, scene, TOOL_R).free
        smooth = bezier_smooth(short, checker)
        assert np.allclose(smooth[0], problem.start) and np.allclose(smooth[-1], problem.goal)
        assert dense_path_check(smooth, scene, TOOL_R).free, f"{name}: smoothed path collides"


def test_same_seed_same_result(hole_scene, hole_problem):
    a, _ = _rrt(hole_problem, hole_scene, seed=9)
    b, _ = _rrt(hole_problem, hole_scene, seed=9)
    c, _ = _rrt(hole_problem, hole_scene, seed=10)
    assert np.array_equal(a.waypoints, b.waypoints)
    assert np.array_equal(a.tree_parents, b.tree_parents) and np.array_equal(a.tree_positions, b.tree_positions)
    assert (a.tree_size, a.iterations, a.collision_checks) == (b.tree_size, b.iterations, b.collision_checks)
    assert not np.array_equal(a.tree_positions[: min(a.final_tree_size, c.final_tree_size)],
                              c.tree_positions[: min(a.final_tree_size, c.final_tree_size)])


def test_bottleneck_guidance_grows_smaller_trees(hole_scene, hole_problem):
    hole = np.array(HOLE_CENTRE)
    bottlenecks = np.array([hole + [-0.05, 0, 0], hole, hole + [0.05, 0, 0]])
    checker = SceneChecker(hole_scene, TOOL_R)
    sizes = {"rrt": [], "brrt": []}
    for seed in range(7):
        rs = GoalBiasedSampler(DOMAIN, hole_problem.goal, 0.1)
        bs = BottleneckSampler(DOMAIN, hole_problem.goal, bottlenecks)
        r1 = solve(hole_problem, checker, rs, FAST, np.random.default_rng(seed))
        r2 = solve(hole_problem, checker, bs, FAST, np.random.default_rng(seed))
        assert r1.solved and r2.solved
        sizes["rrt"].append(r1.tree_size)
        sizes["brrt"].append(r2.tree_size)
    assert np.median(sizes["brrt"]) < 0.6 * np.median(sizes["rrt"])


def test_unsolvable_start_and_budgets(hole_scene):
    checker = SceneChecker(hole_scene, TOOL_R)
    inside = PlanningProblem([0.0, -0.3, -0.2], [0.4, -0.3, -0.2], DOMAIN)
    r = solve(inside, checker, GoalBiasedSampler(DOMAIN, inside.goal), FAST, np.random.default_rng(0))
    assert not r.solved and "start" in r.message and len(r.waypoints) == 0
    # A sealed wall (hole far smaller than the tool) cannot be crossed within the iteration budget.
    from planning_scenes import wall_with_hole

    sealed = SceneChecker(wall_with_hole(hole=0.02), TOOL_R)
    p = PlanningProblem([-0.4, -0.3, -0.2], [0.4, -0.3, -0.2], DOMAIN)
    s = RRTStarSettings(max_iterations=300)
    r = solve(p, sealed, GoalBiasedSampler(DOMAIN, p.goal), s, np.random.default_rng(0))
    assert not r.solved and r.iterations == 300 and r.final_tree_size > 50
    s = RRTStarSettings(max_iterations=10**7, time_limit_s=0.2)
    r = solve(p, sealed, GoalBiasedSampler(DOMAIN, p.goal), s, np.random.default_rng(0))
    assert not r.solved and r.message == "time limit reached" and r.planning_time_s >= 0.2


def test_straight_line_when_in_reach():
    from brrt.geometry.scene import Scene

    checker = SceneChecker(Scene(()), TOOL_R)
    p = PlanningProblem([0, 0, 0], [0.03, 0, 0], DOMAIN)
    r = solve(p, checker, GoalBiasedSampler(DOMAIN, p.goal), FAST, np.random.default_rng(0))
    assert r.solved and r.iterations == 0 and len(r.waypoints) == 2
    assert r.path_length == pytest.approx(0.03)


def test_extra_time_keeps_optimising(hole_scene, hole_problem):
    first, _ = _rrt(hole_problem, hole_scene, seed=2)
    assert first.solved and first.iterations < 12000
    # the extra time outlasts the iteration budget: the search goes on past its first path to the last iteration
    s = RRTStarSettings(extra_time_s=1e6, time_limit_s=1e6, max_iterations=12000)
    r, _ = _rrt(hole_problem, hole_scene, seed=2, settings=s)
    assert r.solved and r.message == "solved" and r.iterations == 12000
    assert r.iterations_to_first == first.iterations and r.tree_size == first.tree_size  # the same first path
    assert r.final_tree_size > first.final_tree_size and r.final_cost <= first.final_cost
    _assert_tree_consistent(r)
    # the clock, not the budget, ends it: not before the extra time after the first path
    s = RRTStarSettings(extra_time_s=0.3, max_iterations=10**6)
    r, _ = _rrt(hole_problem, hole_scene, seed=2, settings=s)
    assert r.solved and r.iterations < 10**6 and r.planning_time_s >= r.time_to_first_s + 0.3 - 1e-3
    assert r.final_cost <= first.final_cost
    _assert_tree_consistent(r)


def test_problem_validation():
    with pytest.raises(BrrtInputError, match="start"):
        PlanningProblem([0, 0, float("nan")], [0, 0, 0], DOMAIN)
    with pytest.raises(BrrtInputError, match="goal"):
        PlanningProblem([0, 0, 0], [0, 0], DOMAIN)
    box = BoxDomain([-1, -1, -1], [1, 1, 1.0004])
    # the failing coordinate and bound unrounded, then the box to the millimetre (not the raw repr)
    with pytest.raises(BrrtInputError, match=r"^planning problem goal \[2.0, 0.0, 0.0\] is outside the sampling "
                       r"domain: x = 2.0 is above 1.0 \(the box \[-1.0, -1.0, -1.0\] to \[1.0, 1.0, 1.0\] m\)$"):
        PlanningProblem([0, 0, 0], [2, 0, 0], box)
    with pytest.raises(BrrtInputError, match=r"^planning problem start \[0.0, 0.0, 1.0005\] is outside the "
                       r"sampling domain: z = 1.0005 is above 1.0004 \("):  # rounded, the bound would read 1.0
        PlanningProblem([0, 0, 1.0005], [0, 0, 0], box)


def test_problem_messages_use_the_callers_names():
    box = BoxDomain([-1, -1, -1], [1, 1, 1])
    with pytest.raises(BrrtInputError, match=r"^--goal \[2\.0, 0\.0, 0\.0\] is outside the sampling domain: x = 2.0"):
        PlanningProblem([0, 0, 0], [2, 0, 0], box, ("--start", "--goal"))
    with pytest.raises(BrrtInputError, match=r"^--start: non-finite value in \[0\.0, nan, 0\.0\]$"):
        PlanningProblem([0, float("nan"), 0], [0, 0, 0], box, names=("--start", "--goal"))
    with pytest.raises(BrrtInputError, match=r"^planning problem: names must be two non-empty strings"):
        PlanningProblem([0, 0, 0], [0, 0, 0], box, ("--start", ""))
    pp = PlanningProblem([0, 0, 0], [0.5, 0, 0], box, ("a", "b"))  # the names are not kept
    assert "names" not in vars(pp) and "names" not in repr(pp) and pp.goal.tolist() == [0.5, 0.0, 0.0]
    assert pp.names is None  # an InitVar's class attribute: never the names given, so not a wrong pair


def test_as_point_names_a_scalar_it_was_given():
    from brrt.planning.problem import as_point

    with pytest.raises(BrrtInputError, match=r"^start: expected 3 numbers, got None$"):
        as_point(None, "start")
    with pytest.raises(BrrtInputError, match=r"^goal: expected 3 numbers, got 0\.5$"):
        as_point(0.5, "goal")
    with pytest.raises(BrrtInputError, match=r"^goal: expected 3 numbers, got shape \(2, 3\)$"):
        as_point([[0, 0, 0], [1, 1, 1]], "goal")
    with pytest.raises(BrrtInputError, match=r"^goal: expected 3 numbers, got 'abc'$"):
        as_point("abc", "goal")
    with pytest.raises(BrrtInputError, match=r"^goal: expected 3 numbers, got 0\.25$"):  # not np.float64(0.25)
        as_point(np.float64(0.25), "goal")


def test_box_outside_reason_names_the_first_failing_axis():
    box = BoxDomain([-1, -2, 0], [1, 2, 3])
    assert box.outside_reason([0.5, -1.5, 2.9]) is None and box.outside_reason([1, 2, 0]) is None  # edges: inside
    assert box.outside_reason([0, -2.5, -1]).startswith("y = -2.5 is below -2.0 (the box")  # y before z
    assert box.outside_reason([0, 0, -1e-05]).startswith("z = -1e-05 is below 0.0")
    with pytest.raises(BrrtInputError, match="box domain point: non-finite"):
        box.outside_reason([0, float("nan"), 0])
