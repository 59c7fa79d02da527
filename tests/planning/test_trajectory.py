"""Continuous IK of a smoothed tool path (no branch flips) and its time parametrization."""

from __future__ import annotations

import numpy as np
import pytest

from brrt.geometry.scene import Scene
from brrt.planning.collision import SceneChecker
from brrt.planning.smoothing import bezier_smooth
from brrt.planning.trajectory import joint_path, time_parametrize
from brrt.robots.catalog import load_robot


@pytest.fixture(scope="module")
def robot():
    return load_robot("ur5")


@pytest.fixture(scope="module")
def smoothed():
    """A zig-zag in front of the UR5, corners rounded by the Bézier smoother, every 5 mm."""
    corners = np.array([[0.30, 0.25, 0.30], [0.45, 0.10, 0.45], [0.40, -0.15, 0.35], [0.55, -0.20, 0.50]])
    return bezier_smooth(corners, SceneChecker(Scene((), name="empty"), 0.05), spacing=0.005)


class Wrapped:
    """The real robot with its ``ik_position`` replaced (for the failure-path tests)."""

    def __init__(self, robot, ik):
        self._robot, self._ik = robot, ik

    def __getattr__(self, name):
        return getattr(self._robot, name)

    def ik_position(self, *args, **kw):
        return self._ik(self._robot, *args, **kw)


def test_joint_path_is_continuous_and_exact(robot, smoothed):
    P = smoothed
    assert len(P) > 100 and np.max(np.linalg.norm(np.diff(P, axis=0), axis=1)) <= 0.005 + 1e-9
    Q, ok, info = joint_path(robot, P)
    assert ok, info["reason"]
    assert Q.shape == (len(P), robot.nq) and info["failed_index"] == -1
    steps = np.max(np.abs(np.diff(Q, axis=0)), axis=1)
    assert steps.max() < 0.1 and info["max_joint_step"] == pytest.approx(steps.max())
    T = robot.tool_pose_batch(Q)
    assert np.max(np.linalg.norm(T[:, :3, 3] - P, axis=1)) < 1e-3
    assert np.max(np.abs(T[:, :3, :3] - robot.default_tool_rotation())) < 1e-3
    assert np.all(Q >= robot.q_lower) and np.all(Q <= robot.q_upper)
    assert not any(robot.self_collision(q) for q in Q[::20])


def test_start_configuration_is_kept(robot, smoothed):
    q0, ok0 = robot.ik_position(smoothed[0], q0=robot.q_home)
    assert ok0
    Q, ok, _ = joint_path(robot, smoothed[:40], q_start=q0)
    assert ok and np.array_equal(Q[0], q0)


def test_branch_flip_is_rejected(robot, smoothed):
    """At one point the wrapped IK jumps to another valid IK branch: the path must not accept it."""
    P = smoothed[:60]
    Q_ref, ok, _ = joint_path(robot, P)
    assert ok
    k = 30
    # another exact IK solution of P[k], on a different branch (found from random seeds)
    rng = np.random.default_rng(3)
    other = None
    for q_seed in rng.uniform(robot.q_lower, robot.q_upper, (200, robot.nq)):
        q, good = robot.ik_position(P[k], q0=q_seed, n_restarts=0)
        if good and np.max(np.abs(q - Q_ref[k])) > 1.0:
            other = q
            break
    assert other is not None
    assert np.linalg.norm(robot.tool_position(other) - P[k]) < 1e-3  # a genuine solution, just the wrong branch

    def flipping(real, target, rotation=None, q0=None, **kw):
        if np.linalg.norm(np.asarray(target) - P[k]) < 1e-9:
            return other.copy(), True
        return real.ik_position(target, rotation, q0=q0, **kw)

    Q, ok, info = joint_path(Wrapped(robot, flipping), P)
    assert not ok and info["failed_index"] == k and "continuous" in info["reason"]
    assert np.max(np.abs(np.diff(Q[:k], axis=0))) < 0.1  # nothing of the flip got in


def test_failed_steps_are_retried_finer(robot, smoothed):
    """An IK that only converges for targets within 2 mm of the warm start: 5 mm steps need sub-steps."""
    P = smoothed[:30]

    def short_reach(real, target, rotation=None, q0=None, **kw):
        if q0 is not None and np.linalg.norm(real.tool_position(q0) - np.asarray(target)) > 0.002:
            return np.asarray(q0, dtype=float), False
        return real.ik_position(target, rotation, q0=q0, **kw)

    Q, ok, info = joint_path(Wrapped(robot, short_reach), P, q_start=robot.ik_position(P[0])[0])
    assert ok and info["subdivided"] > 0
    assert np.max(np.linalg.norm(robot.tool_pose_batch(Q)[:, :3, 3] - P, axis=1)) < 1e-3
    _, ok, info = joint_path(Wrapped(robot, short_reach), P, q_start=robot.ik_position(P[0])[0], max_subdivisions=1)
    assert not ok and info["failed_index"] == 1


def test_unreachable_point_fails_with_reason(robot):
    P = np.array([[0.4, 0.0, 0.4], [0.41, 0.0, 0.4], [3.0, 0.0, 0.4]])
    Q, ok, info = joint_path(robot, P)
    assert not ok and info["failed_index"] == 2 and "point 2" in info["reason"]
    _, ok, info = joint_path(robot, P[::-1])
    assert not ok and info["failed_index"] == 0 and "first point" in info["reason"]


def test_time_parametrize_respects_velocity_limits(robot, smoothed):
    Q, ok, _ = joint_path(robot, smoothed)
    assert ok
    v = np.asarray(robot.v_max) * 0.2
    t, S = time_parametrize(Q, v, rate_hz=50)
    assert t[0] == 0.0 and np.all(np.diff(t) > 0) and np.allclose(np.diff(t)[:-1], 0.02)
    assert np.array_equal(S[0], Q[0]) and np.array_equal(S[-1], Q[-1])
    speed = np.abs(np.diff(S, axis=0)) / np.diff(t)[:, None]
    assert np.all(speed <= v * (1 + 1e-6))
    assert speed.max(axis=0).max() > 0.5 * v.min()  # not needlessly slow
    # the total time is what the slowest joint per segment needs
    assert t[-1] == pytest.approx(np.sum(np.max(np.abs(np.diff(Q, axis=0)) / v, axis=1)), rel=1e-9)

    ta, Sa = time_parametrize(Q, v, rate_hz=50, a_max=0.5)
    sp = np.abs(np.diff(Sa, axis=0)) / np.diff(ta)[:, None]
    assert np.all(sp <= v * (1 + 1e-6)) and ta[-1] > t[-1]
    assert sp[0].max() < 0.1 * sp.max()  # starts from rest
    assert np.array_equal(Sa[-1], Q[-1])


def test_time_parametrize_bad_input():
    from brrt.errors import BrrtInputError

    with pytest.raises(BrrtInputError, match="v_max"):
        time_parametrize(np.zeros((3, 2)), [1.0, 0.0])
    t, S = time_parametrize(np.ones((4, 2)), [1.0, 1.0])
    assert len(t) == 1 and np.array_equal(S, np.ones((1, 2)))


def test_other_start_branches_are_tried(robot, smoothed):
    """An IK that refuses every target past point 10 on the first solution's elbow side: only another start
    branch gets through."""
    P = smoothed[:40]
    q_first, ok = robot.ik_position(P[0])
    assert ok
    side = np.sign(q_first[2])

    def one_sided(real, target, rotation=None, q0=None, **kw):
        q, good = real.ik_position(target, rotation, q0=q0, **kw)
        far = np.linalg.norm(np.asarray(target) - P[0]) > np.linalg.norm(P[10] - P[0])
        return q, good and not (far and np.sign(q[2]) == side)

    _, ok, info = joint_path(Wrapped(robot, one_sided), P, q_start=q_first)
    assert not ok and info["start_branches_tried"] == 1
    Q, ok, info = joint_path(Wrapped(robot, one_sided), P, q_start=q_first, start_branches=8)
    assert ok and info["start_branches_tried"] > 1 and np.sign(Q[0, 2]) == -side
    assert np.max(np.abs(np.diff(Q, axis=0))) < 0.1
    assert np.max(np.linalg.norm(robot.tool_pose_batch(Q)[:, :3, 3] - P, axis=1)) < 1e-3
