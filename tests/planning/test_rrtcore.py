"""The compiled RRT* loop (brrt.planning._rrtcore) against the plain-Python reference loop: same seed, same tree."""

import numpy as np
import pytest

from brrt.geometry.scene import Box, Obstacle, Pose, Scene
from brrt.planning.collision import SceneChecker
from brrt.planning.problem import PlanningProblem
from brrt.planning.rrt_star import _solve_python, solve
from brrt.planning.samplers import BottleneckSampler, GoalBiasedSampler
from brrt.planning.settings import RRTStarSettings
from brrt.reachability.reach_map import ReachMap

from planning_scenes import DOMAIN, HOLE_CENTRE, SCENES_AND_PROBLEMS, TOOL_R, wall_with_hole


def _both(problem, scene, sampler_factory, settings, seed):
    out = []
    for run in (solve, _solve_python):
        checker = SceneChecker(scene, TOOL_R)
        r = run(problem, checker, sampler_factory(problem), settings, np.random.default_rng(seed))
        out.append((r, checker.n_checks))
    return out


def _assert_same(c, p):
    (rc, nc), (rp, npy) = c, p
    assert rc.solved == rp.solved and rc.message == rp.message
    assert rc.iterations == rp.iterations and rc.tree_size == rp.tree_size
    assert rc.iterations_to_first == rp.iterations_to_first and rc.final_tree_size == rp.final_tree_size
    assert np.array_equal(rc.tree_positions, rp.tree_positions)
    assert np.array_equal(rc.tree_parents, rp.tree_parents)
    assert np.array_equal(rc.tree_costs, rp.tree_costs)
    assert np.array_equal(rc.waypoints, rp.waypoints) and rc.goal_index == rp.goal_index
    assert nc == npy  # the same edge checks, in the same number


GOAL_BIASED = lambda pr: GoalBiasedSampler(pr.domain, pr.goal, 0.1)  # noqa: E731
BOTTLENECK = lambda pr: BottleneckSampler(pr.domain, pr.goal, np.array([HOLE_CENTRE]))  # noqa: E731


@pytest.mark.parametrize("name,make,endpoints", SCENES_AND_PROBLEMS)
@pytest.mark.parametrize("seed", [0, 1])
def test_compiled_loop_grows_the_reference_tree(name, make, endpoints, seed):
    problem = PlanningProblem(*endpoints, DOMAIN)
    s = RRTStarSettings(step=0.05, max_iterations=20000, time_limit_s=60.0)
    c, p = _both(problem, make(), GOAL_BIASED, s, seed)
    assert c[0].solved  # every one of these problems is solved well within the budget
    _assert_same(c, p)


@pytest.mark.parametrize(
    "settings",
    [
        RRTStarSettings(step=0.05, max_iterations=1500, stop_at_first=False, time_limit_s=60.0),  # run to budget
        RRTStarSettings(step=0.05, max_iterations=1500, stop_at_first=False, rewire=False, time_limit_s=60.0),
        RRTStarSettings(step=0.08, k_nearest=1, max_iterations=20000, time_limit_s=60.0),
        RRTStarSettings(step=0.03, k_nearest=12, max_iterations=20000, time_limit_s=60.0),
        RRTStarSettings(step=0.05, max_iterations=300, time_limit_s=60.0),  # budget ends before the first path
    ],
    ids=["to-budget", "no-rewire", "k1", "k12", "unsolved"],
)
def test_compiled_loop_matches_under_every_setting(hole_problem, hole_scene, settings):
    for sampler in (GOAL_BIASED, BOTTLENECK):
        c, p = _both(hole_problem, hole_scene, sampler, settings, 5)
        _assert_same(c, p)
    if settings.max_iterations == 300:
        assert not c[0].solved and c[0].message == "iteration budget exhausted" and c[0].iterations == 300


def _l_shaped_reach_map() -> ReachMap:
    """A non-convex domain: an L of 0.1 m voxels around the wall's hole (through it, then down)."""
    reach = np.zeros((10, 10, 10), dtype=bool)
    reach[:, 6:9, 5:8] = True  # a slab through the hole, in x
    reach[6:10, 0:9, 2:8] = True  # and, behind the wall, a block reaching down to the goal
    n = int(reach.sum())
    return ReachMap(origin=np.array([-0.5, -0.5, -0.5]), resolution=0.1, reachable=reach, rotation=np.eye(3),
                    robot="toy", q=np.zeros((n, 6), dtype=np.float32))


class _CallableDomain:
    """The same L, but only through ``contains``/``contains_point`` (no voxel table): the C loop calls back."""

    convex = False

    def __init__(self, m: ReachMap) -> None:
        self._m = m

    def sample(self, rng, n):
        return self._m.sample(rng, n)

    def contains(self, P):
        return self._m.contains(P)

    def contains_point(self, x, y, z):
        return self._m.contains_point(x, y, z)


def test_reach_map_domain_is_read_in_c_and_matches_the_callback():
    m = _l_shaped_reach_map()
    start, goal = [-0.35, 0.25, 0.15], [0.35, -0.2, -0.15]
    assert m.contains(np.array([start, goal])).all()
    s = RRTStarSettings(step=0.05, max_iterations=20000, time_limit_s=60.0)
    runs = {}
    for label, dom in (("grid", m), ("callback", _CallableDomain(m))):
        problem = PlanningProblem(start, goal, dom)
        c, p = _both(problem, wall_with_hole(), GOAL_BIASED, s, 2)
        _assert_same(c, p)
        runs[label] = c[0]
    assert runs["grid"].solved
    assert np.array_equal(runs["grid"].tree_positions, runs["callback"].tree_positions)
    assert m.contains(runs["grid"].tree_positions).all()  # every vertex lies in the domain


class _FailingChecker(SceneChecker):
    def __init__(self, scene, r, fail_after):
        super().__init__(scene, r)
        self._left = fail_after

    def segment_free(self, a, b):
        self._left -= 1
        if self._left < 0:
            raise RuntimeError("checker failed")
        return super().segment_free(a, b)


def test_errors_in_callbacks_propagate(hole_problem, hole_scene):
    s = RRTStarSettings(step=0.05, max_iterations=20000, time_limit_s=60.0)
    with pytest.raises(RuntimeError, match="checker failed"):
        solve(hole_problem, _FailingChecker(hole_scene, TOOL_R, 40), GOAL_BIASED(hole_problem), s,
              np.random.default_rng(0))

    class BadSampler:
        def sample_n(self, rng, n):
            return np.zeros((n, 2))

    with pytest.raises(ValueError, match="sample_n"):
        solve(hole_problem, SceneChecker(hole_scene, TOOL_R), BadSampler(), s, np.random.default_rng(0))


CLOSED = Scene((Obstacle("wall", Box((0.02, 1.2, 1.2)), Pose((0.0, 0.0, 0.0))),))  # no way through


def test_time_limit_stops_the_compiled_loop(hole_problem):
    s = RRTStarSettings(step=0.05, max_iterations=10_000_000, time_limit_s=0.2)
    r = solve(hole_problem, SceneChecker(CLOSED, TOOL_R), GOAL_BIASED(hole_problem), s, np.random.default_rng(0))
    assert not r.solved and r.message == "time limit reached"
    assert r.planning_time_s >= 0.2


@pytest.mark.parametrize("shift_s, iterations, message", [
    (-1e6, 0, "time limit reached"),  # the deadline long past when the loop starts: not one iteration
    (1e6, 300, "iteration budget exhausted"),  # the deadline far ahead: the iteration budget ends it
])  # fmt: skip
def test_the_compiled_loop_reads_the_deadline_on_perf_counters_clock(hole_problem, monkeypatch, shift_s,
                                                                     iterations, message):
    """The C loop's clock is perf_counter's: a deadline set from a shifted perf_counter moves where it stops."""
    import time
    import types

    from brrt.planning import rrt_star

    clock = types.SimpleNamespace(perf_counter=lambda: time.perf_counter() + shift_s)
    monkeypatch.setattr(rrt_star, "time", clock)  # t0 and the deadline: 0.2 s after a shifted start
    s = RRTStarSettings(step=0.05, max_iterations=300, time_limit_s=0.2)
    r = solve(hole_problem, SceneChecker(CLOSED, TOOL_R), GOAL_BIASED(hole_problem), s, np.random.default_rng(0))
    assert not r.solved and r.message == message and r.iterations == iterations
