"""Bootstrap intervals and reductions (brrt.evaluation.metrics)."""

from __future__ import annotations

import numpy as np
import pytest

from brrt.evaluation.metrics import bootstrap_median, bootstrap_reduction, reduction


def test_bootstrap_interval_contains_the_median_and_is_deterministic():
    rng = np.random.default_rng(3)
    v = rng.lognormal(5.0, 1.0, 60)
    a = bootstrap_median(v, n_boot=2000, seed=0)
    b = bootstrap_median(v, n_boot=2000, seed=0)
    assert a == b
    assert a["median"] == pytest.approx(float(np.median(v)))
    assert a["ci_low"] < a["median"] < a["ci_high"]
    # an interval for the median, not the spread
    assert a["ci_high"] - a["ci_low"] < 0.5 * (np.quantile(v, 0.75) - np.quantile(v, 0.25))
    assert a["n"] == 60


def test_grouped_bootstrap_resamples_problems_and_is_wider_for_correlated_runs():
    # 10 problems x 5 runs: runs of one problem are nearly equal, so resampling runs understates the spread
    rng = np.random.default_rng(0)
    centres = rng.lognormal(4.0, 1.0, 10)
    v = np.repeat(centres, 5) * rng.uniform(0.98, 1.02, 50)
    g = np.repeat(np.arange(10), 5)
    runs = bootstrap_median(v, n_boot=2000, seed=0)
    probs = bootstrap_median(v, g, n_boot=2000, seed=0)
    assert probs["median"] == runs["median"]
    assert probs["ci_low"] <= probs["median"] <= probs["ci_high"]
    assert probs["ci_high"] - probs["ci_low"] > runs["ci_high"] - runs["ci_low"]


def test_missing_values_are_dropped_and_empty_gives_none():
    a = bootstrap_median([1.0, None, float("nan"), 3.0, 2.0], n_boot=200)
    assert a["n"] == 3 and a["median"] == 2.0
    e = bootstrap_median([None, float("nan")])
    assert e["median"] is None and e["n"] == 0
    one = bootstrap_median([4.0])
    assert one["median"] == one["ci_low"] == one["ci_high"] == 4.0


def test_reduction_formula():
    assert reduction(13.0, 100.0) == pytest.approx(0.87)
    assert reduction(150.0, 100.0) == pytest.approx(-0.5)  # b-RRT* worse: negative
    assert reduction(None, 100.0) is None
    assert reduction(10.0, 0.0) is None


def test_bootstrap_reduction_is_the_pooled_formula_with_a_paired_interval():
    rng = np.random.default_rng(1)
    ref = {f"p{i}": list(rng.lognormal(6.0, 0.5, 5)) for i in range(12)}
    oth = {k: [x * 0.1 for x in v] for k, v in ref.items()}  # exactly 90 % smaller, run by run
    r = bootstrap_reduction(ref, oth, n_boot=500, seed=0)
    assert r["value"] == pytest.approx(0.9)
    assert r["ci_low"] == pytest.approx(0.9) and r["ci_high"] == pytest.approx(0.9)  # paired: no spread at all
    noisy = {k: [x * rng.uniform(0.05, 0.3) for x in v] for k, v in ref.items()}
    q = bootstrap_reduction(ref, noisy, n_boot=500, seed=0)
    med_b = np.median(np.concatenate([noisy[k] for k in ref]))
    med_r = np.median(np.concatenate([ref[k] for k in ref]))
    assert q["value"] == pytest.approx(1 - med_b / med_r)
    assert q["ci_low"] <= q["value"] <= q["ci_high"] and q["ci_low"] < q["ci_high"]
    assert q == bootstrap_reduction(ref, noisy, n_boot=500, seed=0)
    assert bootstrap_reduction({}, {})["value"] is None
