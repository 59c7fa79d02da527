"""From a Cartesian tool path to a joint trajectory: continuous IK at the fixed tool orientation, then timing.

:func:`joint_path` solves inverse kinematics for every point of a densely sampled (smoothed) tool path, each
warm-started from the previous point's solution and *without random restarts* (a restart may land on another
IK branch: elbow up/down, wrist flip). A solution whose largest joint change from the previous point exceeds
``max_joint_step`` is treated as a branch flip and rejected; so is a point where the warm-started iteration does
not converge. Either way the Cartesian segment to that point is bisected and walked in finer steps (the
intermediate solutions only carry the warm start along), down to ``max_subdivisions`` halvings; if even the
finest step fails, the path is reported infeasible (``ok`` False and a reason). Joint limits hold throughout:
the IK clips every step to them.

:func:`time_parametrize` turns the joint path into samples at a fixed rate within the joint velocity limits
(and, optionally, a trapezoidal speed profile for an acceleration limit).
"""

from __future__ import annotations

import math
from typing import Any, Optional

import numpy as np

from brrt.errors import BrrtInputError

__all__ = ["joint_path", "time_parametrize"]


def _as_points(points: Any) -> np.ndarray:
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise BrrtInputError("joint_path points: expected an (M, 3) array of numbers") from exc
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        raise BrrtInputError(f"joint_path points: expected a non-empty (M, 3) array, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise BrrtInputError("joint_path points: non-finite value")
    return p


def joint_path(
    robot: Any,
    points: Any,
    rotation: Any = None,
    q_start: Any = None,
    *,
    max_joint_step: float = 0.5,
    max_subdivisions: int = 6,
    tol: float = 1e-4,
    rot_tol: float = 1e-3,
    max_iter: int = 200,
    start_restarts: int = 20,
    start_branches: int = 1,
    branch_seed: int = 0,
    rng: Optional[np.random.Generator] = None,
) -> tuple[np.ndarray, bool, dict[str, Any]]:
    """Joint configurations ``Q`` (M, nq) putting the tool at ``points[i]`` with ``rotation`` (default the robot's
    planning orientation), continuous along the path.

    The first point is solved from ``q_start`` (default ``robot.q_home``), with up to ``start_restarts`` random
    restarts from ``rng`` (default ``default_rng(0)``) if that fails; when ``q_start`` already puts the tool at
    ``points[0]`` it is used as is. Every later point is solved from the previous solution only. A step whose
    largest joint change exceeds ``max_joint_step`` (rad; metres for a prismatic joint) counts as a branch flip
    and is retried through ``2, 4, ... 2**max_subdivisions`` intermediate Cartesian steps. With
    ``start_branches`` > 1, when the path cannot be followed from that first configuration, up to
    ``start_branches - 1`` other IK solutions of ``points[0]`` (distinct by more than ``max_joint_step``, found
    from random seeds of ``default_rng(branch_seed)``) are tried in turn; the trajectory is then continuous but
    starts from another configuration.

    Returns ``(Q, ok, info)``; ``info`` holds ``reason`` ("" when ok), ``failed_index`` (-1 when ok),
    ``max_joint_step`` (largest change between consecutive rows), ``subdivided`` (how many segments needed
    finer steps), ``start_branches_tried`` and ``ik_calls``. On failure ``Q`` holds the rows solved so far and
    the last good row repeated.
    """
    P = _as_points(points)
    R = robot.default_tool_rotation() if rotation is None else np.asarray(rotation, dtype=np.float64)
    step_limit = float(max_joint_step)
    if not (math.isfinite(step_limit) and step_limit > 0):
        raise BrrtInputError(f"joint_path max_joint_step: must be positive, got {max_joint_step!r}")
    rng = np.random.default_rng(0) if rng is None else rng
    nq = int(robot.nq)
    Q = np.zeros((len(P), nq))
    info: dict[str, Any] = {"reason": "", "failed_index": -1, "max_joint_step": 0.0, "subdivided": 0, "ik_calls": 0}

    def fk_error(q: np.ndarray, p: np.ndarray) -> tuple[float, float]:
        T = robot.tool_pose(q)
        ep = float(np.linalg.norm(T[:3, 3] - p))
        cos = np.clip(0.5 * (np.trace(R.T @ T[:3, :3]) - 1.0), -1.0, 1.0)
        return ep, float(np.arccos(cos))

    def solve_from(p: np.ndarray, q0: np.ndarray) -> tuple[np.ndarray, bool]:
        info["ik_calls"] += 1
        q, ok = robot.ik_position(p, R, q0=q0, rng=rng, n_restarts=0, tol=tol, rot_tol=rot_tol, max_iter=max_iter)
        return q, bool(ok) and bool(np.max(np.abs(q - q0)) <= step_limit)

    def fail(i: int, reason: str) -> tuple[np.ndarray, bool, dict[str, Any]]:
        if i > 0:
            Q[i:] = Q[i - 1]
        info["reason"] = reason
        info["failed_index"] = int(i)
        return Q, False, info

    # --- the first point: the configurations to track the path from (IK branches of points[0])
    q0 = robot.q_home.copy() if q_start is None else robot._check_q(q_start, "joint_path q_start")
    ep, er = fk_error(np.clip(q0, robot.q_lower, robot.q_upper), P[0])
    if q_start is not None and ep < tol and er < rot_tol and robot.within_limits(q0):
        first = q0
    else:
        info["ik_calls"] += 1
        first, ok = robot.ik_position(P[0], R, q0=q0, rng=rng, n_restarts=int(start_restarts), tol=tol,
                                      rot_tol=rot_tol, max_iter=max_iter)  # fmt: skip
        if not ok:
            return fail(0, f"no IK solution at the path's first point {np.round(P[0], 4).tolist()}")

    def track(q_first: np.ndarray) -> tuple[int, str]:
        """Fill ``Q`` from ``q_first`` along the path; ``(-1, "")`` or ``(failed index, reason)``."""
        Q[0] = q_first
        for i in range(1, len(P)):
            q_prev = Q[i - 1]
            q, ok = solve_from(P[i], q_prev)
            if not ok:
                info["subdivided"] += 1
                for level in range(1, int(max_subdivisions) + 1):
                    n = 2**level
                    qc, good = q_prev, True
                    for t in np.arange(1, n + 1) / n:
                        qc, good = solve_from(P[i - 1] + t * (P[i] - P[i - 1]), qc)
                        if not good:
                            break
                    if good:
                        q, ok = qc, True
                        break
            if not ok:
                d = float(np.linalg.norm(P[i] - P[i - 1]))
                return i, (f"no continuous IK solution at path point {i} of {len(P)} {np.round(P[i], 4).tolist()} "
                           f"(step {d * 1000:.1f} mm, joint step limit {step_limit} rad, "
                           f"{2 ** int(max_subdivisions)} sub-steps tried)")  # fmt: skip
            Q[i] = q
        return -1, ""

    # Other IK branches at the first point, tried in turn when tracking from the first one fails.
    tried: list[np.ndarray] = []
    branch_rng = np.random.default_rng(int(branch_seed))
    seeds = iter(branch_rng.uniform(robot.q_lower, robot.q_upper, (8 * max(int(start_branches), 1), nq)))
    candidate: Optional[np.ndarray] = first
    failed_i, reason = 0, ""
    while candidate is not None:
        tried.append(candidate)
        failed_i, reason = track(candidate)
        if failed_i < 0:
            break
        candidate = None
        if len(tried) < int(start_branches):
            for seed_q in seeds:
                info["ik_calls"] += 1
                q, ok = robot.ik_position(P[0], R, q0=seed_q, n_restarts=0, tol=tol, rot_tol=rot_tol,
                                          max_iter=max_iter)  # fmt: skip
                if ok and all(np.max(np.abs(q - t)) > step_limit for t in tried):
                    candidate = q
                    break
    info["start_branches_tried"] = len(tried)
    if failed_i >= 0:
        if len(tried) > 1:
            reason += f"; {len(tried)} IK branches at the first point tried"
        return fail(failed_i, reason)
    if len(Q) > 1:
        info["max_joint_step"] = float(np.max(np.abs(np.diff(Q, axis=0))))
    return Q, True, info


def time_parametrize(
    Q: Any,
    v_max: Any,
    rate_hz: float = 50.0,
    a_max: Any = None,
    *,
    velocity_scale: float = 1.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Time stamps ``t`` (K,) from 0 and joint samples ``Q_sampled`` (K, nq) at ``rate_hz`` along the piecewise
    linear joint path ``Q``, with every joint's speed within ``velocity_scale * v_max``.

    The path is parametrized by ``s``, the time each segment takes when its slowest joint moves at its limit
    (``max_j |dq_j| / v_j``); the path speed ``ds/dt`` is at most 1. Without ``a_max`` the robot moves at that
    speed throughout (each segment at its limiting joint's maximum velocity). With ``a_max`` (scalar or per
    joint) the speed follows a trapezoidal profile from rest to rest, accelerating at ``min_j a_j / v_j`` (so no
    joint exceeds its acceleration limit within a segment; direction changes at the vertices are not limited).
    The last sample is the path's end, exactly at the total duration.
    """
    Q = np.asarray(Q, dtype=np.float64)
    if Q.ndim != 2 or len(Q) == 0 or not np.all(np.isfinite(Q)):
        raise BrrtInputError(f"time_parametrize Q: expected a finite non-empty (M, nq) array, got shape {Q.shape}")
    nq = Q.shape[1]
    v = np.broadcast_to(np.asarray(v_max, dtype=np.float64), (nq,)) * float(velocity_scale)
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise BrrtInputError("time_parametrize v_max: every joint velocity limit must be positive and finite")
    rate = float(rate_hz)
    if not (math.isfinite(rate) and rate > 0):
        raise BrrtInputError(f"time_parametrize rate_hz: must be positive, got {rate_hz!r}")
    if len(Q) == 1:
        return np.zeros(1), Q.copy()
    seg = np.max(np.abs(np.diff(Q, axis=0)) / v, axis=1)  # minimum duration of each segment
    keep = np.concatenate([[True], seg > 0.0])  # repeated rows take no time (and would break interpolation)
    Q, seg = Q[keep], seg[seg > 0.0]
    s_knots = np.concatenate([[0.0], np.cumsum(seg)])
    S = float(s_knots[-1])
    if S <= 0.0:
        return np.zeros(1), Q[:1].copy()

    if a_max is None:
        T = S

        def s_of_t(t: np.ndarray) -> np.ndarray:
            return t
    else:
        a = np.broadcast_to(np.asarray(a_max, dtype=np.float64), (nq,))
        if not np.all(np.isfinite(a)) or np.any(a <= 0):
            raise BrrtInputError("time_parametrize a_max: every acceleration limit must be positive and finite")
        alpha = float(np.min(a / v))  # path acceleration (1/s) keeping every joint within its limit
        if S >= 1.0 / alpha:  # trapezoid: ramp to speed 1 over s = 1/(2 alpha), cruise, ramp down
            t_ramp = 1.0 / alpha
            T = S + t_ramp

            def s_of_t(t: np.ndarray) -> np.ndarray:
                up = 0.5 * alpha * t**2
                cruise = 0.5 / alpha + (t - t_ramp)
                down = S - 0.5 * alpha * (T - t) ** 2
                return np.where(t < t_ramp, up, np.where(t <= T - t_ramp, cruise, down))
        else:  # triangle: peak speed below the limit
            t_peak = math.sqrt(S / alpha)
            T = 2.0 * t_peak

            def s_of_t(t: np.ndarray) -> np.ndarray:
                return np.where(t < t_peak, 0.5 * alpha * t**2, S - 0.5 * alpha * (T - t) ** 2)

    n = int(math.floor(T * rate + 1e-9))
    t = np.arange(n + 1) / rate
    if T - t[-1] > 1e-9:
        t = np.append(t, T)
    else:
        t[-1] = T
    s = np.clip(s_of_t(t), 0.0, S)
    out = np.column_stack([np.interp(s, s_knots, Q[:, j]) for j in range(nq)])
    out[-1] = Q[-1]
    return t, out
