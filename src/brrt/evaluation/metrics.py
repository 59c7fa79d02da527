"""Statistics of the evaluate stage: medians with bootstrap intervals, success rates, reductions against RRT*.

* :func:`bootstrap_median` -- the median of a sample and a percentile bootstrap interval for it, from a fixed
  seed (same input, same interval). With ``groups`` the bootstrap resamples whole groups (problems) rather
  than single runs: runs of one problem under different seeds are not independent draws.
* :func:`reduction` -- ``1 - median_b / median_ref`` as a fraction (0.87 means 87 % smaller, the paper's
  "-87 %"); :func:`bootstrap_reduction` adds a paired interval (the same resampled problems for both planners).
* :func:`summarize` -- the ``evaluate.json`` body: per family and overall, per planner medians and intervals of
  tree size, planning time and path length, success rates, dense-check counts, and the reductions of each
  b-RRT* variant against ``rrt_star``.

Conventions: tree size and planning time are taken over every valid run, a failed run counted at what it used
(its tree when the budget ran out, the time budget): an optimistic value for a planner that fails, so a
reduction is never inflated by failures of the reference. Path length is over solved runs only. Invalid runs
(a problem the planner rejects: start outside the domain, no IK) are left out and listed.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Optional, Sequence

import numpy as np

__all__ = [
    "PAPER",
    "METRICS",
    "bootstrap_median",
    "reduction",
    "bootstrap_reduction",
    "summarize",
]

# The paper's Table/Figs. 8-9: b-RRT* against 10 % goal-biased RRT*, 20 runs per family (reductions as fractions).
PAPER: dict[str, dict[str, float]] = {
    "elongated_human": {"tree_size_reduction": 0.87, "time_reduction": 0.56},
    "narrow_circular": {"tree_size_reduction": 0.96, "time_reduction": 0.72},
    "short_cluttered": {"tree_size_reduction": 0.95, "time_reduction": 0.68},
}
METRICS = ("tree_size", "planning_time_s", "path_length")
REFERENCE = "rrt_star"
GUIDED = ("b_rrt_star_learned", "b_rrt_star_oracle", "b_rrt_star_random")


def _clean(values: Sequence[Any]) -> np.ndarray:
    a = np.asarray([np.nan if v is None else float(v) for v in values], dtype=np.float64)
    return a


def _grouped(values: Sequence[Any], groups: Optional[Sequence[Any]]) -> list[np.ndarray]:
    """Finite values split by group, in first-appearance order (one group per value when ``groups`` is None)."""
    a = _clean(values)
    if groups is None:
        return [np.array([v]) for v in a if math.isfinite(v)]
    if len(groups) != len(a):
        raise ValueError(f"bootstrap: {len(a)} values but {len(groups)} group labels")
    order: dict[Any, list[float]] = {}
    for v, g in zip(a, groups):
        order.setdefault(g, [])
        if math.isfinite(v):
            order[g].append(float(v))
    return [np.asarray(v) for v in order.values() if v]


def _resampled(parts: list[np.ndarray], n_boot: int, rng: np.random.Generator) -> list[np.ndarray]:
    G = len(parts)
    idx = rng.integers(0, G, size=(n_boot, G))
    return [np.concatenate([parts[i] for i in row]) for row in idx]


def bootstrap_median(
    values: Sequence[Any],
    groups: Optional[Sequence[Any]] = None,
    *,
    n_boot: int = 2000,
    level: float = 0.95,
    seed: int = 0,
) -> dict[str, Any]:
    """``{"median", "ci_low", "ci_high", "n", "level"}`` of the finite ``values`` (None and NaN are dropped).

    Percentile bootstrap with ``default_rng(seed)``: ``n_boot`` resamples of the groups (or of the values),
    the interval between the ``(1 - level) / 2`` and ``(1 + level) / 2`` quantiles of the resampled medians. An
    empty sample gives None everywhere; a single value gives a zero-width interval."""
    parts = _grouped(values, groups)
    if not parts:
        return {"median": None, "ci_low": None, "ci_high": None, "n": 0, "level": level}
    allv = np.concatenate(parts)
    med = float(np.median(allv))
    if len(parts) == 1 and len(allv) == 1:
        return {"median": med, "ci_low": med, "ci_high": med, "n": 1, "level": level}
    rng = np.random.default_rng(seed)
    if groups is None:
        boots = np.median(rng.choice(allv, size=(n_boot, len(allv)), replace=True), axis=1)
    else:
        boots = np.array([np.median(s) for s in _resampled(parts, n_boot, rng)])
    lo, hi = np.quantile(boots, [(1 - level) / 2, (1 + level) / 2])
    return {"median": med, "ci_low": float(lo), "ci_high": float(hi), "n": int(len(allv)), "level": level}


def reduction(median_b: Optional[float], median_ref: Optional[float]) -> Optional[float]:
    """``1 - median_b / median_ref`` (a fraction; positive: b is smaller). None when either is missing or the
    reference is not positive."""
    if median_b is None or median_ref is None:
        return None
    if not (math.isfinite(median_b) and math.isfinite(median_ref)) or median_ref <= 0:
        return None
    return 1.0 - float(median_b) / float(median_ref)


def bootstrap_reduction(
    ref: Mapping[Any, Sequence[float]],
    other: Mapping[Any, Sequence[float]],
    *,
    n_boot: int = 2000,
    level: float = 0.95,
    seed: int = 0,
) -> dict[str, Any]:
    """The reduction of ``other`` against ``ref`` (both: problem -> its runs' values) and a paired percentile
    interval: each resample draws problems (those both have values for) and pools their runs for both."""
    keys = [k for k in ref if k in other and len(_finite(ref[k])) and len(_finite(other[k]))]
    if not keys:
        return {"value": None, "ci_low": None, "ci_high": None, "n_problems": 0, "level": level}
    R = [_finite(ref[k]) for k in keys]
    B = [_finite(other[k]) for k in keys]
    value = reduction(float(np.median(np.concatenate(B))), float(np.median(np.concatenate(R))))
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, len(keys), size=(n_boot, len(keys)))
    boots = []
    for row in idx:
        v = reduction(float(np.median(np.concatenate([B[i] for i in row]))),
                      float(np.median(np.concatenate([R[i] for i in row]))))  # fmt: skip
        if v is not None:
            boots.append(v)
    if not boots or value is None:
        return {"value": value, "ci_low": None, "ci_high": None, "n_problems": len(keys), "level": level}
    lo, hi = np.quantile(np.asarray(boots), [(1 - level) / 2, (1 + level) / 2])
    return {"value": value, "ci_low": float(lo), "ci_high": float(hi), "n_problems": len(keys), "level": level}


def _finite(values: Sequence[Any]) -> np.ndarray:
    a = _clean(values)
    return a[np.isfinite(a)]


def _by_problem(rows: Sequence[Mapping[str, Any]], key: str) -> dict[str, list[float]]:
    out: dict[str, list[float]] = {}
    for r in rows:
        out.setdefault(r["problem"], []).append(r.get(key))
    return out


def _metric_values(rows: Sequence[Mapping[str, Any]], key: str) -> tuple[list[Any], list[str]]:
    sel = [r for r in rows if key != "path_length" or r.get("solved")]
    return [r.get(key) for r in sel], [r["problem"] for r in sel]


def _planner_stats(rows: Sequence[Mapping[str, Any]], n_boot: int, seed: int) -> dict[str, Any]:
    valid = [r for r in rows if r.get("valid", True)]
    solved = [r for r in valid if r.get("solved")]
    dense = [r for r in solved if r.get("dense_free") is not None]
    arm = [r for r in solved if r.get("arm_collision_free") is not None]
    out: dict[str, Any] = {
        "n_runs": len(rows),
        "n_valid": len(valid),
        "n_solved": len(solved),
        "success": (len(solved) / len(valid)) if valid else None,
    }
    for k, m in enumerate(METRICS):
        vals, groups = _metric_values(valid, m)
        out[m] = bootstrap_median(vals, groups, n_boot=n_boot, seed=seed + 101 * k)
    out["solved_only"] = {
        m: bootstrap_median(*_metric_values(solved, m), n_boot=n_boot, seed=seed + 101 * k)["median"]
        for k, m in enumerate(METRICS[:2])
    }
    out["dense_check"] = {
        "checked": len(dense),
        "passed": sum(1 for r in dense if r["dense_free"]),
        "failed": sum(1 for r in dense if not r["dense_free"]),
    }
    out["arm_collision_free"] = {
        "checked": len(arm),
        "free": sum(1 for r in arm if r["arm_collision_free"]),
        "colliding_at_start": sum(1 for r in arm if not r["arm_collision_free"]
                                  and (r.get("arm_collision") or {}).get("index") == 0),  # fmt: skip
    }
    srcs: dict[str, int] = {}
    for r in valid:
        if r.get("bottleneck_source"):
            srcs[r["bottleneck_source"]] = srcs.get(r["bottleneck_source"], 0) + 1
    if srcs:
        out["bottleneck_sources"] = srcs
    return out


def _group_summary(rows: Sequence[Mapping[str, Any]], planners: Sequence[str], n_boot: int, seed: int,
                   paper: Optional[Mapping[str, float]]) -> dict[str, Any]:  # fmt: skip
    per = {p: [r for r in rows if r["planner"] == p] for p in planners}
    ref_valid = [r for r in per.get(REFERENCE, []) if r.get("valid", True)]
    out: dict[str, Any] = {
        "n_problems": len({r["problem"] for r in rows}),
        "n_problems_valid": len({r["problem"] for r in ref_valid}),
        "n_seeds": len({r["seed_index"] for r in rows}),
        "n_runs": len(rows),
        "success": {},
        "planners": {},
        "reductions": {},
    }
    for i, p in enumerate(planners):
        st = _planner_stats(per[p], n_boot, seed + 7919 * i)
        out["planners"][p] = st
        out["success"][p] = st["success"]
    for i, p in enumerate(g for g in GUIDED if g in planners):
        valid = [r for r in per[p] if r.get("valid", True)]
        out["reductions"][p] = {
            key: bootstrap_reduction(_by_problem(ref_valid, m), _by_problem(valid, m), n_boot=n_boot,
                                     seed=seed + 31 * i + j)  # fmt: skip
            for j, (key, m) in enumerate((("tree_size", "tree_size"), ("time", "planning_time_s")))
        }
    learned = out["reductions"].get("b_rrt_star_learned", {})
    out["tree_size_reduction"] = learned.get("tree_size", {}).get("value")
    out["time_reduction"] = learned.get("time", {}).get("value")
    for p in GUIDED:
        if p in out["reductions"]:
            short = p.removeprefix("b_rrt_star_")
            out[f"tree_size_reduction_{short}"] = out["reductions"][p]["tree_size"]["value"]
            out[f"time_reduction_{short}"] = out["reductions"][p]["time"]["value"]
    dense = [r for r in rows if r.get("solved") and r.get("dense_free") is not None]
    out["dense_check_passed"] = sum(1 for r in dense if r["dense_free"])
    out["dense_check_failed"] = sum(1 for r in dense if not r["dense_free"])
    if paper is not None:
        out["paper"] = dict(paper)
    return out


def summarize(rows: Sequence[Mapping[str, Any]], planners: Sequence[str], families: Sequence[str], *,
              n_boot: int = 2000, seed: int = 0) -> dict[str, Any]:  # fmt: skip
    """``{"families": {family: {...}}, "overall": {...}, "dense_check_failures": [...], "invalid": [...]}``."""
    fams = {}
    for i, f in enumerate(families):
        fr = [r for r in rows if r["family"] == f]
        if fr:
            fams[f] = _group_summary(fr, planners, n_boot, seed + 1000 * (i + 1), PAPER.get(f))
    mean_paper = {k: float(np.mean([PAPER[f][k] for f in PAPER])) for k in ("tree_size_reduction", "time_reduction")}
    overall = _group_summary([r for r in rows if r["family"] in fams], planners, n_boot, seed, mean_paper)
    overall["paper_note"] = "the paper reports per family only; 'paper' here is the mean of its three families"
    failures = [
        {k: r.get(k) for k in ("family", "problem", "seed_index", "seed", "planner", "world", "dense_min_clearance",
                               "dense_where", "dense_smoothed_free")}  # fmt: skip
        for r in rows if r.get("solved") and r.get("dense_free") is False
    ]
    smooth_fail = [
        {k: r.get(k) for k in ("family", "problem", "seed_index", "planner", "dense_smoothed_min_clearance")}
        for r in rows if r.get("solved") and r.get("dense_free") is True and r.get("dense_smoothed_free") is False
    ]
    invalid = sorted({(r["family"], r["problem"], r["planner"], r.get("error", "")) for r in rows
                      if not r.get("valid", True)})
    return {
        "families": fams,
        "overall": overall,
        "dense_check_failures": failures,
        "dense_check_failures_smoothed_only": smooth_fail,
        "invalid": [{"family": f, "problem": p, "planner": pl, "error": e} for f, p, pl, e in invalid],
        "invalid_reasons": invalid_reasons(rows),
        "sensed_margin": _margin(rows),
    }


def _margin(rows: Sequence[Mapping[str, Any]]) -> Optional[float]:
    """The sensed world's safety margin the runs planned with (None: geometry world, or rows without it)."""
    ms = sorted({float(r["sensed_margin"]) for r in rows
                 if r.get("world") == "sensed" and r.get("sensed_margin") is not None})
    return ms[0] if len(ms) == 1 else (max(ms) if ms else None)


def invalid_reasons(rows: Sequence[Mapping[str, Any]]) -> dict[str, dict[str, int]]:
    """``{reason: {"runs": n, "problems": m}}`` over the invalid runs (``invalid_reason``, "other" where a row has
    none), e.g. how many problems the sensed world's safety margin made unplannable (start_in_margin, ...)."""
    out: dict[str, dict[str, Any]] = {}
    for r in rows:
        if r.get("valid", True):
            continue
        k = r.get("invalid_reason") or "other"
        d = out.setdefault(k, {"runs": 0, "problems": set()})
        d["runs"] += 1
        d["problems"].add(r["problem"])
    return {k: {"runs": v["runs"], "problems": len(v["problems"])} for k, v in sorted(out.items())}
