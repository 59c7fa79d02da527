import numpy as np
import pytest

from brrt.errors import BrrtInputError
from brrt.planning.samplers import (
    BRANCH_BOTTLENECK,
    BRANCH_GOAL,
    BRANCH_UNIFORM,
    BottleneckSampler,
    BoxDomain,
    GoalBiasedSampler,
    UniformSampler,
)

N = 20000
GOAL = np.array([0.3, -0.2, 0.1])
BOTTLENECKS = np.array([[0.0, 0.2, 0.1], [0.1, 0.0, 0.0], [-0.1, -0.1, 0.3]])


def _chi2_ok(counts, probs, n):
    expected = np.asarray(probs) * n
    chi2 = float(((np.asarray(counts) - expected) ** 2 / expected).sum())
    return chi2 < 13.8  # p = 0.001 for 2 degrees of freedom


def test_goal_biased_frequencies(domain):
    s = GoalBiasedSampler(domain, GOAL, p_goal=0.1)
    pts, br = s.branches(np.random.default_rng(0), N)
    is_goal = np.all(pts == GOAL, axis=1)
    assert np.array_equal(is_goal, br == BRANCH_GOAL)
    assert abs(is_goal.mean() - 0.1) < 0.01
    assert np.all(domain.contains(pts))


def test_bottleneck_frequencies_match_branch_probabilities(domain):
    s = BottleneckSampler(domain, GOAL, BOTTLENECKS, p_goal=0.2, p_bottleneck=0.4)
    pts, br = s.branches(np.random.default_rng(1), N)
    counts = [np.sum(br == BRANCH_GOAL), np.sum(br == BRANCH_BOTTLENECK), np.sum(br == BRANCH_UNIFORM)]
    assert _chi2_ok(counts, [0.2, 0.4, 0.4], N)
    # Bottleneck samples are exactly the points, each chosen about equally often.
    bp = pts[br == BRANCH_BOTTLENECK]
    which = np.argmin(np.linalg.norm(bp[:, None] - BOTTLENECKS[None], axis=2), axis=1)
    assert np.allclose(bp, BOTTLENECKS[which])
    per = np.bincount(which, minlength=3) / len(bp)
    assert np.all(np.abs(per - 1 / 3) < 0.02)
    assert np.all(pts[br == BRANCH_GOAL] == GOAL)


def test_bottleneck_sigma_spreads_samples(domain):
    s = BottleneckSampler(domain, GOAL, BOTTLENECKS[:1], p_goal=0.0, p_bottleneck=1.0, sigma=0.05)
    pts = s.sample_n(np.random.default_rng(2), 5000)
    assert np.allclose(pts.mean(axis=0), BOTTLENECKS[0], atol=0.005)
    assert np.allclose(pts.std(axis=0), 0.05, rtol=0.1)


def test_samplers_are_deterministic_and_shaped(domain):
    s = BottleneckSampler(domain, GOAL, BOTTLENECKS)
    a = s.sample_n(np.random.default_rng(5), 100)
    b = s.sample_n(np.random.default_rng(5), 100)
    assert a.shape == (100, 3) and np.array_equal(a, b)
    assert s.sample(np.random.default_rng(5)).shape == (3,)
    u = UniformSampler(domain).sample_n(np.random.default_rng(0), 1000)
    assert np.all(domain.contains(u)) and u.std(axis=0).min() > 0.2


def test_bad_inputs():
    with pytest.raises(BrrtInputError):
        BoxDomain([0, 0, 0], [1, 0, 1])
    dom = BoxDomain([0, 0, 0], [1, 1, 1])
    with pytest.raises(BrrtInputError, match="bottlenecks"):
        BottleneckSampler(dom, GOAL, np.zeros((2, 2)))
    with pytest.raises(BrrtInputError, match="domain"):
        UniformSampler(object())


# ---------------------------------------------------------------------------------------- project_to_free
def _ball_checker(radius: float = 0.105, tool: float = 0.02):
    from brrt.geometry.scene import Obstacle, Pose, Scene, Sphere
    from brrt.planning.collision import SceneChecker

    return SceneChecker(Scene((Obstacle("ball", Sphere(radius), Pose((0.0, 0.0, 0.0))),)), tool)


def test_project_to_free_moves_a_point_inside_an_obstacle_to_the_nearest_free_shell():
    from brrt.planning.samplers import project_to_free

    checker = _ball_checker()  # free where |p| > 0.125 (no shell lands on the boundary)
    pts = np.array([[0.05, 0.0, 0.0], [0.3, 0.0, 0.0]])
    out, moved = project_to_free(pts, checker, 0.2)
    assert np.all(checker.points_free(out))
    assert np.array_equal(out[1], pts[1]) and moved[1] == 0.0  # a free point stays where it is
    # the nearest free shell around (0.05, 0, 0) is the 8 cm one (0.05 + 0.07 < 0.125 < 0.05 + 0.08)
    assert moved[0] == pytest.approx(0.08)
    assert np.linalg.norm(out[0] - pts[0]) == pytest.approx(moved[0])


def test_project_to_free_prefers_the_side_of_the_start_goal_segment_and_keeps_hopeless_points():
    from brrt.planning.samplers import project_to_free

    checker = _ball_checker()
    start, goal = np.array([-0.4, 0.0, 0.3]), np.array([0.4, 0.0, 0.3])
    out, moved = project_to_free([[0.0, 0.0, 0.0]], checker, 0.2, start=start, goal=goal)
    assert moved[0] == pytest.approx(0.13) and out[0, 2] > 0.1  # out through the top, toward the segment
    same, none = project_to_free([[0.0, 0.0, 0.0]], checker, 0.1)  # no free point within 10 cm: kept
    assert np.array_equal(same, [[0.0, 0.0, 0.0]]) and none[0] == 0.0
    kept, zero = project_to_free([[0.0, 0.0, 0.0]], checker, 0.0)  # radius 0: the paper's points as given
    assert np.array_equal(kept, [[0.0, 0.0, 0.0]]) and zero[0] == 0.0


def test_project_to_free_takes_the_callers_blocked_flags_and_checks_their_length():
    from brrt.planning.samplers import project_to_free

    checker = _ball_checker()
    pts = np.array([[0.05, 0.0, 0.0], [0.3, 0.0, 0.0]])
    blocked = ~np.asarray(checker.points_free(pts), dtype=bool)
    ref, ref_moved = project_to_free(pts, checker, 0.2)
    out, moved = project_to_free(pts, checker, 0.2, blocked=blocked)
    assert np.array_equal(out, ref) and np.array_equal(moved, ref_moved) and moved[0] > 0
    # the flags decide which points are searched: a point flagged free is left where it is
    kept, none = project_to_free(pts, checker, 0.2, blocked=[False, False])
    assert np.array_equal(kept, pts) and not none.any()
    with pytest.raises(ValueError, match="2 points"):
        project_to_free(pts, checker, 0.2, blocked=[True])


def test_project_to_free_stays_in_the_domain():
    from brrt.planning.samplers import project_to_free

    checker = _ball_checker()
    dom = BoxDomain([-0.5, -0.5, -0.5], [0.5, 0.5, 0.0])  # no free point above the ball's centre plane
    out, moved = project_to_free([[0.0, 0.0, 0.0]], checker, 0.2, domain=dom,
                                 start=[-0.4, 0.0, 0.3], goal=[0.4, 0.0, 0.3])  # fmt: skip
    assert moved[0] == pytest.approx(0.13) and out[0, 2] <= 0.0 and bool(dom.contains(out)[0])
