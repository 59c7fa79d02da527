import numpy as np
import pytest

from brrt.geometry.scene import Box, Obstacle, Pose, Scene, Sphere
from brrt.planning.collision import SceneChecker
from brrt.planning.distance import obstacle_distance
from brrt.planning.rrt_star import path_length
from brrt.planning.smoothing import bezier_smooth, dense_path_check, shortcut

from planning_scenes import TOOL_R, tetra

L_PATH = np.array([[0.0, 0.0, 0.0], [0.4, 0.0, 0.0], [0.4, 0.4, 0.0]])


def _max_turn(path):
    d = np.diff(path, axis=0)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return float(np.degrees(np.arccos(np.clip((d[:-1] * d[1:]).sum(axis=1), -1, 1))).max())


def test_bezier_rounds_a_free_corner():
    checker = SceneChecker(Scene(()), TOOL_R)
    out = bezier_smooth(L_PATH, checker, samples=32)
    assert np.array_equal(out[0], L_PATH[0]) and np.array_equal(out[-1], L_PATH[-1])
    assert _max_turn(L_PATH) == pytest.approx(90.0)
    assert _max_turn(out) < 5.0
    assert path_length(out) < path_length(L_PATH)
    # The curve is tangent to both legs: it leaves the first at y = 0 and joins the second at x = 0.4.
    assert np.any(np.all(np.isclose(out, [0.2, 0.0, 0.0]), axis=1))
    assert np.any(np.all(np.isclose(out, [0.4, 0.2, 0.0]), axis=1))


def test_bezier_shrinks_or_keeps_a_blocked_corner():
    # A ball inside the corner's inner side: the full-size curve would cut through it.
    ball = Scene((Obstacle("ball", Sphere(0.05), Pose((0.33, 0.07, 0.0))),))
    checker = SceneChecker(ball, TOOL_R)
    assert checker.segments_free(L_PATH[:-1], L_PATH[1:]).all()
    out = bezier_smooth(L_PATH, checker, samples=32)
    assert dense_path_check(out, ball, TOOL_R).free
    far = np.linalg.norm(out - L_PATH[1], axis=1)
    assert far[far > 1e-9].min() < 0.1  # the rounding stayed close to the corner (shrunk)
    # A ball inside the corner, nearly touching both legs: the curve's point nearest the corner is
    # (0.4 - c/4, c/4), so cuts c of 0.2 and 0.1 cross the ball and 0.05 passes between it and the corner.
    tight = Scene((Obstacle("b", Sphere(0.055), Pose((0.34, 0.06, 0.0))),))
    tc = SceneChecker(tight, 0.0)
    assert tc.segments_free(L_PATH[:-1], L_PATH[1:]).all()
    kept = bezier_smooth(L_PATH, tc, max_tries=2)
    assert np.array_equal(kept, L_PATH)
    rounded = bezier_smooth(L_PATH, tc, max_tries=3)
    assert len(rounded) > 3 and dense_path_check(rounded, tight, 0.0, spacing=0.001).free
    assert np.linalg.norm(rounded[1] - L_PATH[1]) == pytest.approx(0.05)


def test_shortcut_removes_detours_when_free():
    checker = SceneChecker(Scene(()), TOOL_R)
    zig = np.array([[0, 0, 0], [0.1, 0.1, 0], [0.2, 0, 0], [0.3, 0.1, 0], [0.4, 0, 0]], dtype=float)
    out = shortcut(zig, checker, np.random.default_rng(0), iterations=50)
    assert len(out) == 2 and np.array_equal(out, zig[[0, -1]])
    wall = Scene((Obstacle("w", Box((0.01, 0.2, 0.2)), Pose((0.2, -0.1, 0.0))),))
    out = shortcut(zig, SceneChecker(wall, TOOL_R), np.random.default_rng(0), iterations=50)
    assert len(out) > 2 and dense_path_check(out, wall, TOOL_R).free


def test_dense_check_detects_collisions_the_planner_checker_also_sees():
    wall = Scene((Obstacle("w", Box((0.01, 0.4, 0.4)), Pose((0.0, 0.0, 0.0))),))
    through = np.array([[-0.15, 0, 0], [0.15, 0, 0]])
    res = dense_path_check(through, wall, TOOL_R)
    assert not res.free and res.min_clearance < -TOOL_R and abs(res.worst_point[0]) < 0.005
    around = np.array([[-0.15, 0, 0], [-0.15, 0.25, 0], [0.15, 0.25, 0], [0.15, 0, 0]])
    res = dense_path_check(around, wall, TOOL_R)
    assert res.free and res.min_clearance == pytest.approx(0.05 - TOOL_R, abs=1e-9)


def test_analytic_distances():
    box = Obstacle("b", Box((0.2, 0.4, 0.6)), Pose((1.0, 0.0, 0.0)))
    d = obstacle_distance(np.array([[1.0, 0, 0], [1.3, 0, 0], [1.0, 0.3, 0], [1.2, 0.3, 0]]), box)
    assert np.allclose(d, [-0.1, 0.2, 0.1, np.hypot(0.1, 0.1)])
    tet = Obstacle("t", tetra(1.0), Pose((0, 0, 0)))
    d = obstacle_distance(np.array([[0.2, 0.2, -0.5], [-1, 0, 0], [0.2, 0.2, 0.2]]), tet)
    assert np.allclose(d, [0.5, 1.0, 0.2])  # below a face, off a vertex, inside (unsigned: to the nearest face)
