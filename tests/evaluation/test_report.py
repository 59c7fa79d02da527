"""The report writer on a synthetic runs table: evaluate.json keys, the md table beside the paper, plot files."""

from __future__ import annotations

import csv
import json
import re

import numpy as np
import pytest

from brrt.evaluation.benchmark import FAMILIES, PLANNERS
from brrt.evaluation.metrics import summarize
from brrt.evaluation.report import summary_line, verdict, write_report

FACTOR = {"rrt_star": 1.0, "b_rrt_star_learned": 0.1, "b_rrt_star_oracle": 0.05, "b_rrt_star_random": 0.9,
          "ompl_rrt_star": 1.2, "ompl_rrt_connect": 0.3}  # fmt: skip


def factor(fam: str, p: str) -> float:
    # learned b-RRT* is 10x cheaper than RRT* except in narrow_circular, where it only halves the cost
    return 0.5 if (fam == "narrow_circular" and p == "b_rrt_star_learned") else FACTOR[p]


def synthetic_rows(n_problems: int = 4, n_seeds: int = 3) -> list[dict]:
    rng = np.random.default_rng(0)
    rows = []
    for fam in FAMILIES:
        for i in range(n_problems):
            base = float(rng.lognormal(7, 0.5))
            for k in range(n_seeds):
                for p in PLANNERS:
                    solved = not (p == "rrt_star" and i == 0 and k == 0)
                    bad = fam == "short_cluttered" and p == "ompl_rrt_connect" and i == 1 and k == 0
                    tree = int(base * factor(fam, p) * rng.uniform(0.9, 1.1))
                    rows.append({
                        "family": fam, "problem": f"{fam}-{i}", "scene": f"{fam}-s", "seed_index": k, "seed": k,
                        "planner": p, "world": "geometry", "valid": True, "error": "", "solved": solved,
                        "tree_size": tree, "collision_checks": tree * (3 if p == "b_rrt_star_learned" else 2),
                        "planning_time_s": base * factor(fam, p) * 1e-3, "path_length": 1.0 if solved else None,
                        "dense_free": (not bad) if solved else None, "dense_min_clearance": -0.01 if bad else 0.01,
                        "dense_where": [0.1, 0.2, 0.3], "dense_smoothed_free": None,
                        "arm_collision_free": True if p in ("rrt_star",) else None,
                        "bottleneck_source": "labels" if p == "b_rrt_star_oracle" else None,
                        # learned points: one of three moved 4 cm out of an obstacle in every run
                        "bottlenecks_moved_m": [0.0, 0.04, 0.0] if p == "b_rrt_star_learned" else None,
                        "bottlenecks_blocked": [False, True, False] if p == "b_rrt_star_learned" else None,
                        # and, in short_cluttered only, its third point outside the sampling domain
                        "bottlenecks_outside_domain": ([False, False, fam == "short_cluttered"]
                                                       if p.startswith("b_rrt_star") else None),
                    })  # fmt: skip
    rows.append({"family": "narrow_circular", "problem": "narrow_circular-x", "scene": "s", "seed_index": 0, "seed": 0,
                 "planner": "rrt_star", "world": "geometry", "valid": False, "solved": False,
                 "error": "start outside the domain"})  # fmt: skip
    return rows


def test_report_on_a_synthetic_table(tmp_path):
    rows = synthetic_rows()
    summary = summarize(rows, PLANNERS, FAMILIES, n_boot=300, seed=0)
    settings = {"world": "geometry", "domain": "workspace_box", "n_seeds": 3, "time_limit_s": 1.0,
                "max_iterations": 10, "step": 0.05, "rrt_p_goal": 0.1, "p_goal": 0.2, "p_bottleneck": 0.4,
                "sigma": 0.0, "n_bootstrap": 300}  # fmt: skip
    meta = {"settings": settings, "planners": list(PLANNERS), "n_runs": len(rows), "total_time_s": 1.0, "workers": 1}
    paths = dict(json_path=tmp_path / "r" / "evaluate.json", md_path=tmp_path / "r" / "evaluate.md",
                 tree_csv=tmp_path / "r" / "evaluate_tree_size.csv", time_csv=tmp_path / "r" / "evaluate_time.csv",
                 figures_dir=tmp_path / "r" / "fig")  # fmt: skip
    write_report(rows, summary, meta, **paths)
    doc = json.loads(paths["json_path"].read_text())
    assert set(doc["families"]) == set(FAMILIES)
    for g in [*doc["families"].values(), doc["overall"]]:
        for key in ("tree_size_reduction", "time_reduction", "success", "n_problems", "n_seeds", "planners",
                    "dense_check_passed", "dense_check_failed"):  # fmt: skip
            assert key in g
        assert set(g["success"]) == set(PLANNERS)
        assert -1.0 < g["time_reduction"] < 1.0 and -1.0 < g["tree_size_reduction"] < 1.0
        st = g["planners"]["rrt_star"]["tree_size"]
        assert st["ci_low"] <= st["median"] <= st["ci_high"]
    for fam in ("elongated_human", "short_cluttered"):
        assert doc["families"][fam]["time_reduction"] == pytest.approx(0.9, abs=0.02)  # 10x less time by construction
        assert 0.85 < doc["families"][fam]["tree_size_reduction"] < 0.95
    nc = doc["families"]["narrow_circular"]
    assert nc["time_reduction"] == pytest.approx(0.5, abs=0.02)
    assert nc["tree_size_reduction_oracle"] > 0.9 and abs(nc["time_reduction_random"] - 0.1) < 0.05
    assert nc["n_problems"] == 5 and nc["n_problems_valid"] == 4 and nc["n_seeds"] == 3
    assert nc["success"]["rrt_star"] == pytest.approx(11 / 12)  # the invalid run is left out
    assert doc["families"]["short_cluttered"]["dense_check_failed"] == 1
    assert [f["planner"] for f in doc["dense_check_failures"]] == ["ompl_rrt_connect"]
    assert doc["invalid"][0]["problem"] == "narrow_circular-x"

    lim = doc["limits"]["elongated_human"]
    # learned 0.1x, oracle 0.05x, random 0.9x the RRT* tree: (0.9 - 0.1) / (0.95 - 0.1) of the oracle's gain
    assert lim["learned_share_of_oracle_gain"] == pytest.approx(0.8 / 0.85, abs=0.03)
    assert lim["planners"]["rrt_star"]["unsolved"] == pytest.approx(1 / 12)  # one failed RRT* run per family
    assert lim["planners"]["b_rrt_star_learned"]["unsolved"] == 0.0
    assert lim["planners"]["rrt_star"]["us_per_vertex"] == pytest.approx(1e3, rel=0.15)  # time = tree x 1 ms
    assert lim["planners"]["b_rrt_star_learned"]["points_moved"] == pytest.approx(1 / 3)
    assert lim["planners"]["b_rrt_star_learned"]["median_shift_m"] == pytest.approx(0.04)
    assert lim["planners"]["b_rrt_star_learned"]["points_blocked"] == pytest.approx(1 / 3)
    assert "points_moved" not in lim["planners"]["rrt_star"] and "points_blocked" not in lim["planners"]["rrt_star"]
    assert lim["planners"]["b_rrt_star_learned"]["points_outside_domain"] == 0.0
    assert doc["limits"]["short_cluttered"]["planners"]["b_rrt_star_learned"]["points_outside_domain"] == 1 / 3
    assert "points_outside_domain" not in lim["planners"]["rrt_star"]

    md = paths["md_path"].read_text()
    assert "## What limits the result" in md
    eh_lim = next(x for x in md.splitlines() if x.startswith("| elongated_human | -90 % / -95 % /"))
    # no project_radius in the settings: the points were planned as given; the column is the share inside an obstacle
    assert "| 94% |" in eh_lim and "| 2.00 / 3.00 / 2.00 |" in eh_lim and eh_lim.endswith("| 33% | 0% |")
    sc_lim = next(x for x in md.splitlines() if x.startswith("| short_cluttered | -90 % / -95 % /"))
    assert sc_lim.endswith("| 33% | 33% |")
    assert "**short_cluttered**" in md and "33% of the learned points lie outside the sampling domain" in md
    assert "0% of the learned points lie outside" not in md
    assert "planned as given" in md and "moved to the nearest free point" not in md
    assert "learned b-RRT* spends 1.5x the collision checks per vertex of RRT*" in md
    for paper in ("-87 %", "-96 %", "-95 %", "-56 %", "-72 %", "-68 %"):
        assert paper in md
    eh = next(x for x in md.splitlines() if x.startswith("| elongated_human | 4 |"))
    assert "-90 %" in eh and eh.count("meets") == 2 and "misses" not in eh  # -90 % against -87 % and -56 %
    nc_line = next(x for x in md.splitlines() if x.startswith("| narrow_circular | 4 |"))
    assert "-50 %" in nc_line and "misses (by 46 pp" in nc_line and "misses (by 22 pp" in nc_line
    assert "1 of" in md and "fail" in md  # the dense check failure is reported
    assert "OMPL RRTstar" in md and "OMPL RRTConnect" in md

    with paths["tree_csv"].open() as fh:
        recs = list(csv.DictReader(fh))
    assert recs and set(recs[0]) >= {"family", "planner", "value"}
    assert {r["family"] for r in recs} == {*FAMILIES, "overall"}
    for name in ("tree_size.png", "planning_time.png"):
        assert (paths["figures_dir"] / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"

    # with projection on, the column is the share moved and the median move
    meta["settings"] = {**settings, "project_radius": 0.15}
    write_report(rows, summary, meta, **paths)
    md = paths["md_path"].read_text()
    eh_lim = next(x for x in md.splitlines() if x.startswith("| elongated_human | -90 % / -95 % /"))
    assert eh_lim.endswith("| 33% (0.040 m) | 0% |") and "within 0.15 m first" in md and "planned as given" not in md


def test_a_report_with_every_run_invalid_is_written_figures_included(tmp_path):
    rows = [{**r, "valid": False, "solved": False, "error": "start in collision"} for r in synthetic_rows(2, 1)]
    summary = summarize(rows, PLANNERS, FAMILIES, n_boot=50, seed=0)
    settings = {"world": "sensed", "domain": "reach_map", "n_seeds": 1, "time_limit_s": 1.0, "max_iterations": 10,
                "step": 0.05, "rrt_p_goal": 0.1, "p_goal": 0.2, "p_bottleneck": 0.4, "sigma": 0.0, "n_bootstrap": 50}
    meta = {"settings": settings,
            "planners": list(PLANNERS), "n_runs": len(rows), "total_time_s": 1.0, "workers": 1}  # fmt: skip
    fig = tmp_path / "fig"
    doc = write_report(rows, summary, meta, json_path=tmp_path / "e.json", md_path=tmp_path / "e.md",
                       figures_dir=fig)  # fmt: skip
    assert len(doc["invalid"]) == len(rows)
    assert all(g["n_problems_valid"] == 0 for g in doc["families"].values())
    for name in ("tree_size.png", "planning_time.png"):
        assert (fig / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_summary_line_gives_each_family_beside_the_paper():
    summary = summarize(synthetic_rows(), PLANNERS, FAMILIES, n_boot=50, seed=0)
    line = summary_line(summary)
    head, dense = line.split(". Dense check: ")
    ours = re.sub(r" \(paper [^)]*\)", "", head.split(": ", 1)[1])
    found = dict(re.findall(r"(\w+) ([+-]\d+ %, [+-]\d+ %)", ours))
    assert list(found) == [*summary["families"], "overall"]
    for fam, pair in found.items():
        tree, time = (int(v.rstrip(" %")) for v in pair.split(", "))
        expected = -50 if fam == "narrow_circular" else -90  # synthetic_rows' factors of learned b-RRT*
        if fam != "overall":
            assert abs(tree - expected) <= 3 and abs(time - expected) <= 3, (fam, pair)
    assert "elongated_human -" in head and "(paper -87 %, -56 %)" in head and "(paper -96 %, -72 %)" in head
    ov = summary["overall"]
    assert ov["dense_check_failed"] == 1
    assert dense == f"{ov['dense_check_passed']} raw paths passed, 1 failed"


def test_summary_line_without_the_learned_planner_says_so():
    planners = [p for p in PLANNERS if p != "b_rrt_star_learned"]
    rows = [r for r in synthetic_rows() if r["planner"] in planners]
    line = summary_line(summarize(rows, planners, FAMILIES, n_boot=50, seed=0))
    assert "overall –, –." in line and "narrow_circular –, – (paper -96 %, -72 %)" in line


def test_verdict_words():
    assert verdict({"value": 0.9, "ci_low": 0.8, "ci_high": 0.95}, 0.87).startswith(
        "meets (by 3 pp; paper's value inside")
    assert verdict({"value": 0.5, "ci_low": 0.4, "ci_high": 0.6}, 0.96).startswith(
        "misses (by 46 pp; paper's value outside")
    assert verdict({"value": None}, 0.5) == "–"
