"""benchmarks/finetune_scaling.py: its n-run labels are the stage's medoid of the right runs, and its power law
recovers the curve it is given."""

from __future__ import annotations

import numpy as np
import pytest

from brrt.labelling.bottlenecks import combine_runs


@pytest.fixture(scope="module")
def fs(benchmark_module):
    return benchmark_module("finetune_scaling")


def _run(i: int, rng: np.random.Generator) -> dict:
    labels = rng.uniform(-0.5, 0.5, (3, 3))
    return {"run": i, "labels": labels.tolist(), "clearance": rng.uniform(0, 0.05, 3).tolist(),
            "s": [0.1 * i + 0.1, 0.1 * i + 0.3, 0.1 * i + 0.5], "path_length": 1.0}


def test_pooled_runs_place_attempts_and_n_run_labels_use_only_the_first_n(fs):
    rng = np.random.default_rng(0)
    stage = [_run(i, rng) for i in (1, 2, 3)]  # attempt 0 found no path
    extra = [_run(i, rng) for i in (0, 3)]
    pool = fs.pooled_runs(stage, extra, 4)
    assert [r is not None for r in pool] == [False, True, True, True, True, False, False, True]
    assert pool[4] is extra[0] and pool[7] is extra[1]
    # n = 1: attempt 0 failed, so the first solved attempt (1) alone
    assert np.array_equal(fs.labels_of_n(pool, 1, 3, 0.1, 0.05), np.asarray(stage[0]["labels"]))
    # n = 4: the stage's own medoid of its solved attempts 1-3
    want = combine_runs(stage, "medoid", 3, radius=0.05, min_separation=0.1)[1]
    assert np.array_equal(fs.labels_of_n(pool, 4, 3, 0.1, 0.05), np.asarray(want))
    both = combine_runs([*stage, *extra], "medoid", 3, radius=0.05, min_separation=0.1)[1]
    assert np.array_equal(fs.labels_of_n(pool, 8, 3, 0.1, 0.05), np.asarray(both))
    assert fs.labels_of_n([None, None], 2, 3, 0.1, 0.05) is None


def test_power_law_recovers_its_parameters_and_the_target_n(fs):
    ns = np.array([100.0, 200.0, 400.0, 800.0])
    floor, a, b = 0.2, 3.0, 0.4
    fit = fs.power_law_n(ns, floor + a * ns ** -b, floor, 0.5)
    assert fit["a"] == pytest.approx(a) and fit["b"] == pytest.approx(b)
    assert floor + a * fit["n_at_target"] ** -b == pytest.approx(0.5)
    assert fs.power_law_n(ns, np.full(4, 0.8), 0.0, 0.5)["n_at_target"] == float("inf")  # a flat curve never gets there
    assert fs.power_law_n(ns, np.array([0.9, 0.1, 0.1, 0.1]), 0.2, 0.5) is None  # one point above the floor
    assert fs.power_law_n(ns, floor + a * ns ** -b, 0.5, 0.5)["n_at_target"] == float("inf")  # target at the floor
