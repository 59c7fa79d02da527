"""benchmarks/finetune_planning.py: its scores are evaluate's (reductions, points inside an obstacle), its rank
correlation has the sign the report explains, and the report's percentages are changes, not reductions."""

from __future__ import annotations

import numpy as np
import pytest

from brrt.evaluation.benchmark import EvaluateSettings


@pytest.fixture(scope="module")
def fp(benchmark_module):
    return benchmark_module("finetune_planning")


def _rows(family: str, trees: dict[str, list[int]], blocked: list[bool]) -> list[dict]:
    rows = []
    for planner, ts in trees.items():
        for i, t in enumerate(ts):
            rows.append({"family": family, "planner": planner, "problem": f"p{i // 2}", "seed_index": i % 2,
                         "valid": True, "solved": True, "tree_size": t, "planning_time_s": t / 1000.0,
                         "path_length": 1.0, "dense_free": True,
                         "bottlenecks_blocked": blocked if planner != "rrt_star" else None})  # fmt: skip
    return rows


def test_planning_scores_are_the_reductions_of_the_family_medians(fp):
    rows = _rows("short_cluttered", {"rrt_star": [100, 100, 200, 200], "b_rrt_star_learned": [50, 50, 100, 100]},
                 [True, False, False])  # fmt: skip
    s = EvaluateSettings(n_bootstrap=50)
    out = fp.planning_scores(rows, ("rrt_star", "b_rrt_star_learned"), ("short_cluttered",), s)
    r = out["short_cluttered"]
    assert r["rrt_star_median_tree"] == 150 and r["b_rrt_star_learned"]["median_tree"] == 75
    assert r["b_rrt_star_learned"]["tree"][0] == pytest.approx(0.5)  # half the tree: a reduction of 0.5
    assert r["b_rrt_star_learned"]["time"][0] == pytest.approx(0.5)
    assert r["b_rrt_star_learned"]["blocked_share"] == pytest.approx(1 / 3)


def test_spearman_and_ratio(fp):
    assert fp.spearman([0.7, 0.8, 0.9], [0.3, 0.2, 0.1]) == pytest.approx(-1.0)
    assert fp.spearman([0.7, 0.8, 0.9, 1.0], [0.1, 0.3, 0.2, 0.4]) == pytest.approx(0.8)
    assert np.isnan(fp.spearman([0.7, 0.8], [0.1, 0.2]))  # too few networks to rank


def test_the_report_writes_reductions_as_changes(fp):
    cell = {"tree": [0.27, 0.19, 0.33], "time": [-0.34, -0.52, -0.2], "median_tree": 131, "blocked_share": 0.38}
    net = {"set": "+ reversed", "seed": 0, "best_val_loss": 0.01261, "test_ratio": 0.769, "eval_ratio": 0.691,
           "planning": {"short_cluttered": {"b_rrt_star_learned": cell}}}  # fmt: skip
    out = {"seeds": 1, "families": ["short_cluttered"], "n_seeds": 5, "networks": [net],
           "means": {"+ reversed": {"test_ratio": 0.769, "eval_ratio": 0.691,
                                    "short_cluttered": {"tree": 0.27, "blocked_share": 0.38}}},
           "reference": {"short_cluttered": {"rrt_star_median_tree": 180,
                                             "b_rrt_star_oracle": {"tree": [0.42, 0.36, 0.48]},
                                             "b_rrt_star_random": {"tree": [0.28, 0.17, 0.37]}}},
           "correlation": {"short_cluttered": {"test_ratio": 0.5, "eval_ratio": -0.5}}}  # fmt: skip
    md = "\n".join(fp.render(out))
    assert "--seeds 1 --families short_cluttered" in md
    assert "| + reversed | 0 | 0.01261 | 0.769 | 0.691 | -27 % [-33 %, -19 %] | +34 % | 38 % |" in md
    assert "| + reversed | 0.769 | 0.691 | -27 % | 38 % |" in md
    assert "| short_cluttered | 180 | -42 % | -28 % |" in md
    assert "| short_cluttered | +0.50 | -0.50 |" in md
