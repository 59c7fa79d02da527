"""Path post-processing: random shortcutting, cubic Bézier corner rounding, and an independent dense check.

:func:`bezier_smooth` is the paper's local planner: each interior corner ``P_i`` is replaced by a cubic Bézier
from ``A`` (on the incoming segment) to ``B`` (on the outgoing one), tangent to both segments (its control
points are ``A + 2/3 (P_i - A)`` and ``B + 2/3 (P_i - B)``, the degree-elevated quadratic with control ``P_i``).
The curve is sampled densely and every piece of that polyline is checked with the checker's exact swept-sphere
edge check; a colliding curve is shrunk toward the corner, and after ``max_tries`` the sharp corner is kept.

:func:`dense_path_check` validates a path with a *different* method than the planner's fcl checker: analytic
numpy signed distances (:mod:`brrt.planning.distance`) at points every ``spacing`` metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from brrt.errors import BrrtInputError
from brrt.geometry.scene import Scene
from brrt.planning.collision import CollisionChecker
from brrt.planning.distance import scene_distance
from brrt.planning.rrt_star import densify


def _as_path(path: np.ndarray) -> np.ndarray:
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise BrrtInputError(f"path: expected an (M, 3) array, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise BrrtInputError("path: non-finite waypoint")
    return p


def shortcut(path: np.ndarray, checker: CollisionChecker, rng: np.random.Generator,
             iterations: int = 100) -> np.ndarray:
    """Random shortcutting: pick two waypoints ``i < j - 1``; drop the ones between if ``i -> j`` is free."""
    p = [row for row in _as_path(path)]
    for _ in range(int(iterations)):
        if len(p) < 3:
            break
        i, j = sorted(rng.choice(len(p), size=2, replace=False).tolist())
        if j - i < 2:
            continue
        if checker.segment_free(p[i], p[j]):
            p = p[: i + 1] + p[j:]
    return np.array(p)


def _bezier(a: np.ndarray, c: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """``n + 1`` points of the cubic from ``a`` to ``b`` tangent to ``a->c`` and ``c->b``."""
    q1 = a + (2.0 / 3.0) * (c - a)
    q2 = b + (2.0 / 3.0) * (c - b)
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    s = 1.0 - t
    return s**3 * a + 3 * s**2 * t * q1 + 3 * s * t**2 * q2 + t**3 * b


def bezier_smooth(
    path: np.ndarray,
    checker: CollisionChecker,
    *,
    cut_fraction: float = 0.5,
    max_cut: float | None = None,
    samples: int = 16,
    shrink: float = 0.5,
    max_tries: int = 5,
    spacing: float | None = None,
) -> np.ndarray:
    """Round every interior corner with a collision-free cubic Bézier; returns the densely sampled path.

    ``cut_fraction`` (<= 0.5, so neighbouring curves never overlap) times the shorter adjacent segment is the
    first distance of ``A`` and ``B`` from the corner, capped by ``max_cut``; a colliding curve has its cut
    multiplied by ``shrink`` up to ``max_tries`` times, else the corner stays sharp. ``spacing`` densifies the
    straight parts too. The result is re-validated edge by edge with the exact check; should any edge fail
    (it cannot, barring checker inconsistencies) the unsmoothed path is returned.
    """
    p = _as_path(path)
    if not 0.0 < cut_fraction <= 0.5:
        raise BrrtInputError(f"bezier_smooth cut_fraction: must be in (0, 0.5], got {cut_fraction!r}")
    if len(p) < 3:
        return densify(p, spacing) if spacing else p.copy()
    out = [p[0]]
    for i in range(1, len(p) - 1):
        prev, c, nxt = p[i - 1], p[i], p[i + 1]
        v_in, v_out = c - prev, nxt - c
        l_in, l_out = float(np.linalg.norm(v_in)), float(np.linalg.norm(v_out))
        if l_in < 1e-12 or l_out < 1e-12:
            out.append(c)
            continue
        u_in, u_out = v_in / l_in, v_out / l_out
        if float(u_in @ u_out) > 1.0 - 1e-9:  # collinear: nothing to round
            out.append(c)
            continue
        cut = cut_fraction * min(l_in, l_out)
        if max_cut is not None:
            cut = min(cut, float(max_cut))
        placed = False
        for _ in range(int(max_tries)):
            a, b = c - cut * u_in, c + cut * u_out
            curve = _bezier(a, c, b, int(samples))
            if bool(np.all(checker.segments_free(curve[:-1], curve[1:]))):
                out.extend(curve)
                placed = True
                break
            cut *= shrink
        if not placed:
            out.append(c)
    out.append(p[-1])
    res = np.array(out)
    # Drop consecutive duplicates (a curve ending where the next begins).
    keep = np.ones(len(res), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(res, axis=0), axis=1) > 1e-12
    res = res[keep]
    if spacing:
        res = densify(res, spacing)
    if not bool(np.all(checker.segments_free(res[:-1], res[1:]))):
        return densify(p, spacing) if spacing else p.copy()
    return res


@dataclass(frozen=True)
class DenseCheckResult:
    """``free``: every sample's sphere is clear of every obstacle (within ``tol``); ``min_clearance``: the least
    analytic distance minus the tool radius; ``worst_point``: where it occurs."""

    free: bool
    min_clearance: float
    n_points: int
    worst_point: np.ndarray

    def __bool__(self) -> bool:
        return self.free


def dense_path_check(
    path: np.ndarray, scene: Scene, tool_radius: float, spacing: float = 0.005, tol: float = 1e-6
) -> DenseCheckResult:
    """Independent check of a path: analytic sphere-vs-obstacle distances at points every ``spacing`` m."""
    p = _as_path(path)
    if not (math.isfinite(spacing) and spacing > 0):
        raise BrrtInputError(f"dense_path_check spacing: must be positive, got {spacing!r}")
    pts = densify(p, spacing)
    if len(pts) == 0:
        return DenseCheckResult(True, float("inf"), 0, np.zeros(3))
    clear = scene_distance(pts, scene) - float(tool_radius)
    k = int(np.argmin(clear))
    m = float(clear[k])
    return DenseCheckResult(bool(m >= -tol), m, int(len(pts)), pts[k].copy())
