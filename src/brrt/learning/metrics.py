"""How far predicted bottleneck points are from the expert's, and the trivial predictors to beat.

The matching metric is order-free: the three predicted points are matched to the three labelled points by
the permutation (of the 3! = 6) that minimises the mean Euclidean distance, so a network that finds the right
points in another order is not penalised. Everything is in metres (denormalize network outputs first).

Baselines (each a ``(N, k, 3)`` prediction in metres, scored with :func:`matched_error`):

* ``mean_train_label``: the mean of the training labels, point by point (one constant prediction);
* ``midpoint``: the start-goal midpoint, repeated k times;
* ``segment_even``: k points evenly spaced on the start-goal segment (1/4, 1/2, 3/4 for k = 3).

Numpy only: no torch here.
"""

from __future__ import annotations

import itertools
from typing import Any, Callable, Mapping

import numpy as np

from brrt.errors import BrrtInputError

__all__ = [
    "as_points",
    "matched_error",
    "test_error_m",
    "mean_label_baseline",
    "midpoint_baseline",
    "segment_baseline",
    "BASELINES",
    "baseline_errors",
]


def as_points(a: Any, k: int | None = None, what: str = "points") -> np.ndarray:
    """``(N, k, 3)`` or ``(N, 3k)`` (a 2-D array is always ``(N, 3k)``) -> float64 ``(N, k, 3)``."""
    p = np.asarray(a, dtype=np.float64)
    if p.ndim == 2:
        if p.shape[1] % 3:
            raise BrrtInputError(f"{what}: last axis {p.shape[1]} is not a multiple of 3")
        p = p.reshape(p.shape[0], p.shape[1] // 3, 3)
    if p.ndim != 3 or p.shape[2] != 3:
        raise BrrtInputError(f"{what}: expected (N, k, 3) or (N, 3k), got shape {np.shape(a)}")
    if k is not None and p.shape[1] != k:
        raise BrrtInputError(f"{what}: expected {k} points per problem, got {p.shape[1]}")
    return p


def matched_error(pred: Any, target: Any) -> np.ndarray:
    """Per-problem mean per-point L2 error after optimal matching (min over the k! permutations).

    ``pred`` and ``target``: ``(N, k, 3)`` or ``(N, 3k)`` in the same units (metres). Returns ``(N,)``.
    """
    t = as_points(target, what="target")
    p = as_points(pred, k=t.shape[1], what="pred")
    if p.shape != t.shape:
        raise BrrtInputError(f"matched_error: pred {p.shape} and target {t.shape} differ")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(t))):
        raise BrrtInputError("matched_error: non-finite points")
    k = t.shape[1]
    if k == 0:
        raise BrrtInputError("matched_error: no points")
    # d[n, i, j] = |p_i - t_j|
    d = np.linalg.norm(p[:, :, None, :] - t[:, None, :, :], axis=-1)
    rows = np.arange(k)
    costs = np.stack([d[:, rows, list(perm)].mean(axis=1) for perm in itertools.permutations(range(k))], axis=1)
    return costs.min(axis=1)


def test_error_m(pred: Any, target: Any) -> float:
    """Mean over problems of :func:`matched_error` (metres)."""
    return float(matched_error(pred, target).mean())


test_error_m.__test__ = False  # type: ignore[attr-defined]  # not a pytest test despite the name


def _starts_goals(starts_goals: Any) -> tuple[np.ndarray, np.ndarray]:
    sg = np.asarray(starts_goals, dtype=np.float64)
    if sg.ndim == 2 and sg.shape[1] == 6:
        sg = sg.reshape(-1, 2, 3)
    if sg.ndim != 3 or sg.shape[1:] != (2, 3):
        raise BrrtInputError(f"start/goal: expected (N, 2, 3) or (N, 6), got shape {sg.shape}")
    return sg[:, 0], sg[:, 1]


def mean_label_baseline(train_labels: Any, n: int) -> np.ndarray:
    """The mean training label (point by point, metres), repeated for ``n`` problems: ``(n, k, 3)``."""
    lab = as_points(train_labels, what="train labels")
    if len(lab) == 0:
        raise BrrtInputError("mean_label_baseline: no training labels")
    return np.broadcast_to(lab.mean(axis=0), (int(n), *lab.shape[1:])).copy()


def segment_baseline(starts_goals: Any, fractions: Any) -> np.ndarray:
    """Points at the given fractions of the start-goal segment: ``(N, len(fractions), 3)``."""
    s, g = _starts_goals(starts_goals)
    f = np.asarray(fractions, dtype=np.float64).reshape(1, -1, 1)
    return s[:, None, :] + f * (g - s)[:, None, :]


def midpoint_baseline(starts_goals: Any, k: int = 3) -> np.ndarray:
    """The start-goal midpoint, ``k`` times: ``(N, k, 3)``."""
    return segment_baseline(starts_goals, [0.5] * int(k))


def even_fractions(k: int) -> np.ndarray:
    """``k`` evenly spaced interior fractions: 1/4, 1/2, 3/4 for ``k = 3``."""
    return np.arange(1, k + 1, dtype=np.float64) / (k + 1)


BASELINES: Mapping[str, Callable[[np.ndarray, np.ndarray, int], np.ndarray]] = {
    "mean_train_label": lambda train_labels, sg, k: mean_label_baseline(train_labels, len(sg)),
    "midpoint": lambda train_labels, sg, k: midpoint_baseline(sg, k),
    "segment_even": lambda train_labels, sg, k: segment_baseline(sg, even_fractions(k)),
}
"""name -> f(train labels (M, k, 3) m, test starts/goals (N, 2, 3) m, k) -> prediction (N, k, 3) m."""


def baseline_errors(train_labels: Any, test_starts_goals: Any, test_labels: Any) -> dict[str, float]:
    """``{baseline name: test_error_m}`` for every entry of :data:`BASELINES` (metres)."""
    t = as_points(test_labels, what="test labels")
    sg = np.asarray(test_starts_goals, dtype=np.float64).reshape(-1, 2, 3)
    if len(sg) != len(t):
        raise BrrtInputError(f"baseline_errors: {len(sg)} start/goal pairs but {len(t)} labels")
    tl = as_points(train_labels, k=t.shape[1], what="train labels")
    return {name: test_error_m(f(tl, sg, t.shape[1]), t) for name, f in BASELINES.items()}
