"""Bottleneck selection, clearance profiles and the expert labeller."""

from __future__ import annotations

import numpy as np
import pytest

from brrt.errors import BrrtInputError
from brrt.geometry.scene import Obstacle, Pose, Scene, Sphere
from brrt.labelling import bottlenecks as bn
from brrt.labelling.bottlenecks import (
    ExpertSettings,
    clearance_profile,
    label_problem,
    local_minima,
    medoid_run,
    select_bottleneck_indices,
    select_bottlenecks,
)
from brrt.planning.collision import SceneChecker
from brrt.planning.problem import BoxDomain

from .scenes import HOLE_CENTRE, TOOL_R, WORKSPACE, cage, wall_with_hole

DOMAIN = BoxDomain(*WORKSPACE)
START, GOAL = (0.3, 0.25, 0.1), (0.7, -0.25, 0.5)


def _double_dip(n: int = 401) -> tuple[np.ndarray, np.ndarray]:
    s = np.linspace(0.0, 1.0, n)
    c = 0.1 - 0.08 * np.exp(-(((s - 0.3) / 0.05) ** 2)) - 0.06 * np.exp(-(((s - 0.7) / 0.05) ** 2))
    return s, c


def test_double_dip_picks_both_dips_not_three_samples_of_one():
    s, c = _double_dip()
    idx = select_bottleneck_indices(s, c, k=3, min_separation=0.1)
    chosen = s[idx]
    assert np.all(np.diff(idx) > 0)  # ordered start -> goal
    assert np.min(np.abs(chosen - 0.3)) <= 0.0025 and np.min(np.abs(chosen - 0.7)) <= 0.0025
    assert np.sum(np.abs(chosen - 0.3) < 0.09) == 1  # one point in the deeper dip (the 3rd fills at >= 0.1)
    assert np.min(np.diff(chosen)) >= 0.1 - 1e-12
    # the naive "three lowest samples" would all sit in the deeper dip
    naive = s[np.argsort(c)[:3]]
    assert np.all(np.abs(naive - 0.3) < 0.01)


def test_separation_and_order_on_a_wiggly_profile():
    rng = np.random.default_rng(4)
    s = np.linspace(0.0, 2.0, 801)
    c = 0.05 + 0.03 * np.sin(9 * s) + 0.005 * rng.standard_normal(len(s))  # many small local minima
    for sep in (0.05, 0.2, 0.4):
        idx = select_bottleneck_indices(s, c, k=3, min_separation=sep)
        assert len(idx) == 3 and np.all(np.diff(idx) > 0)
        assert np.min(np.diff(s[idx])) >= sep - 1e-12
    # the first choice is the global minimum (an interior local minimum here)
    idx = select_bottleneck_indices(s, c, k=3, min_separation=0.2)
    assert int(np.argmin(c)) in idx.tolist()


def test_local_minima_ignores_ends_and_counts_a_plateau_once():
    c = np.array([0.0, 1.0, 0.5, 0.5, 0.5, 1.0, 0.2, 0.3, 0.1])
    assert local_minima(c).tolist() == [3, 6]  # plateau 2..4 once (its middle); ends 0 and 8 are not minima


def test_fewer_minima_than_k_fill_with_next_lowest_then_even_spread():
    # one dip: the 2nd and 3rd points are the next-lowest samples outside min_separation of it
    s = np.linspace(0.0, 1.0, 201)
    c = np.abs(s - 0.5) + 0.01
    idx = select_bottleneck_indices(s, c, k=3, min_separation=0.2)
    assert np.allclose(s[idx], [0.3, 0.5, 0.7])
    # a path too short for three separated points: spread evenly, all distinct
    s = np.linspace(0.0, 0.15, 31)
    c = 0.2 - s  # monotone: no interior minimum
    idx = select_bottleneck_indices(s, c, k=3, min_separation=0.1)
    assert len(set(idx.tolist())) == 3 and np.all(np.diff(idx) > 0)
    assert np.min(np.diff(s[idx])) >= 0.03 and s[idx[0]] >= 0.03 and s[idx[-1]] <= 0.12  # spread, off the ends
    # the fill skips samples near the ends: a low start does not become a label
    s = np.linspace(0.0, 1.0, 201)
    c = 0.05 + s  # lowest at the start, no interior minimum
    idx = select_bottleneck_indices(s, c, k=2, min_separation=0.1)
    assert np.allclose(s[idx], [0.1, 0.2])
    # a single sample (start == goal): k copies of it
    pts = select_bottlenecks(np.zeros((1, 3)), [0.0], [0.3], k=3)
    assert pts.shape == (3, 3) and np.all(pts == 0)


def test_select_rejects_bad_input():
    with pytest.raises(BrrtInputError, match="k"):
        select_bottleneck_indices([0, 1, 2], [1, 0, 1], k=0)
    with pytest.raises(BrrtInputError, match="equal-length"):
        select_bottleneck_indices([0, 1, 2], [1, 0], k=1)
    with pytest.raises(BrrtInputError, match="NaN"):
        select_bottleneck_indices([0, 1, 2], [1, np.nan, 1], k=1)


def test_clearance_profile_matches_a_sphere_beside_a_straight_path():
    R, d, r = 0.1, 0.25, 0.05
    scene = Scene((Obstacle("ball", Sphere(R), Pose((0.6, d, 0.0))),))
    checker = SceneChecker(scene, r)
    path = np.array([[0.0, 0.0, 0.0], [0.35, 0.0, 0.0], [1.0, 0.0, 0.0]])
    pts, s, c = clearance_profile(path, checker, spacing=0.005)
    assert len(pts) == len(s) == len(c) and np.all(np.diff(s) <= 0.005 + 1e-12)
    assert s[-1] == pytest.approx(1.0) and np.allclose(s, pts[:, 0])
    analytic = np.hypot(pts[:, 0] - 0.6, d) - R - r
    assert np.max(np.abs(c - analytic)) < 1e-3  # fcl's sphere-sphere distance (GJK) is good to ~0.3 mm
    k = int(np.argmin(c))
    assert abs(pts[k, 0] - 0.6) <= 0.0025 and c[k] == pytest.approx(d - R - r, abs=1e-3)
    one = select_bottlenecks(pts, s, c, k=1)
    assert np.allclose(one[0], [pts[k, 0], 0, 0])


def test_medoid_ignores_an_outlier_run():
    base = np.array([[0.0, 0, 0], [1, 0, 0], [2, 0, 0]])
    triples = [base + 0.01, base - 0.01, base + [0, 5, 0], base]
    assert medoid_run(triples, [1.0, 1.0, 1.0, 1.0]) == 3
    assert medoid_run(triples[:2], [2.0, 1.0]) == 1  # tie on distance: the shorter path


def test_label_problem_puts_a_label_at_the_hole():
    scene = wall_with_hole()
    settings = ExpertSettings(step=0.05, max_iterations=20000, time_limit_s=30.0, min_separation=0.1)
    res = label_problem({"start": START, "goal": GOAL}, scene, DOMAIN, TOOL_R, settings, np.random.default_rng(0))
    assert res.success and res.labels.shape == (3, 3) and res.n_solved == 1
    d = np.linalg.norm(res.labels - np.asarray(HOLE_CENTRE), axis=1)
    assert d.min() <= 2 * TOOL_R
    # the hole is the tightest point: the label there has the least clearance, which is the path's minimum
    assert res.label_clearance[np.argmin(d)] == pytest.approx(res.min_clearance)
    assert np.all(res.label_clearance >= -1e-9)  # every label is on a feasible path
    assert np.all(np.diff(res.label_s) >= 0.1 - 1e-12)
    assert res.path_length >= np.linalg.norm(np.subtract(GOAL, START)) and res.tree_size > 1
    # same generator seed, same labels
    again = label_problem({"start": START, "goal": GOAL}, scene, DOMAIN, TOOL_R, settings, np.random.default_rng(0))
    assert np.array_equal(again.labels, res.labels)
    # JSON round trip (the stage's cache) is exact
    back = bn.LabelResult.from_dict(res.to_dict())
    assert np.array_equal(back.labels, res.labels) and back.path_length == res.path_length


def test_several_runs_label_from_the_medoid_run():
    scene = wall_with_hole()
    settings = ExpertSettings(max_iterations=20000, time_limit_s=30.0)
    res = label_problem({"start": START, "goal": GOAL}, scene, DOMAIN, TOOL_R, settings, np.random.default_rng(1),
                        runs=3)
    assert res.success and res.n_runs == 3 and res.n_solved == 3 and res.chosen_run in (0, 1, 2)
    assert np.linalg.norm(res.labels - np.asarray(HOLE_CENTRE), axis=1).min() <= 2 * TOOL_R


def test_unreachable_goal_is_a_recorded_failure():
    goal = (0.7, 0.0, 0.3)
    scene = Scene(tuple(wall_with_hole().obstacles) + tuple(cage(goal)), name="caged")
    settings = ExpertSettings(max_iterations=300, time_limit_s=30.0)
    res = label_problem({"start": START, "goal": goal}, scene, DOMAIN, TOOL_R, settings, np.random.default_rng(0))
    assert not res.success and res.labels.shape == (0, 3) and res.n_solved == 0
    assert "no path" in res.message and "iteration budget" in res.message


def test_consensus_takes_the_point_every_run_shares_and_orders_by_path_fraction():
    rng = np.random.default_rng(0)
    hole = np.array([0.5, 0.0, 0.3])
    cands, fracs, clears = [], [], []
    for r in range(6):  # every run passes the hole (fraction 0.5); its other two minima are anywhere
        cands.append(np.stack([rng.uniform(0, 1, 3), hole + 0.005 * rng.standard_normal(3), rng.uniform(0, 1, 3)]))
        fracs.append(np.array([0.2, 0.5, 0.8]))
        clears.append(np.array([0.02, 0.001, 0.03]))
    idx, order = bn.consensus_labels(cands, fracs, clears, k=3, radius=0.05, min_separation=0.1)
    pts = np.stack([cands[a][b] for a, b in idx])
    assert idx.shape == (3, 2) and np.all(np.diff(order) >= 0)  # ordered start -> goal by path fraction
    hole_pick = np.flatnonzero(np.linalg.norm(pts - hole, axis=1) < 0.02)
    assert len(hole_pick) == 1  # the shared point once, not three samples of it
    assert order[hole_pick[0]] == pytest.approx(0.5)
    assert np.min(np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(3)) >= 0.1  # kept distinct
    # the hole's label is the most central of the runs' hole points (the medoid of its cluster)
    hole_pts = np.stack([c[1] for c in cands])
    spread = np.linalg.norm(hole_pts[:, None] - hole_pts[None], axis=-1).sum(axis=1)
    assert np.allclose(pts[hole_pick[0]], hole_pts[np.argmin(spread)])
    # a second cluster shared by 4 of the 6 runs beats the single-run points
    for r in range(4):
        cands[r][2] = np.array([0.8, 0.2, 0.2]) + 0.005 * rng.standard_normal(3)
    idx, _ = bn.consensus_labels(cands, fracs, clears, k=3, radius=0.05, min_separation=0.1)
    pts = np.stack([cands[a][b] for a, b in idx])
    assert np.linalg.norm(pts - [0.8, 0.2, 0.2], axis=1).min() < 0.02
    with pytest.raises(BrrtInputError):
        bn.consensus_labels([np.zeros((2, 3))], [np.zeros(2)], [np.zeros(2)], k=3)


def test_several_runs_with_cluster_consensus_label_the_hole_with_path_points():
    scene = wall_with_hole()
    settings = ExpertSettings(max_iterations=20000, time_limit_s=30.0)
    prob = {"start": START, "goal": GOAL}
    res = label_problem(prob, scene, DOMAIN, TOOL_R, settings, np.random.default_rng(1), runs=4, consensus="cluster")
    assert res.success and res.n_solved == 4 and res.labels.shape == (3, 3)
    assert np.linalg.norm(res.labels - np.asarray(HOLE_CENTRE), axis=1).min() <= 2 * TOOL_R
    assert np.all(res.label_clearance >= -1e-9) and np.all(np.diff(res.label_s) >= 0)
    checker = SceneChecker(scene, TOOL_R)
    assert np.allclose(checker.clearances(res.labels), res.label_clearance, atol=1e-9)  # actual path samples
    again = label_problem(prob, scene, DOMAIN, TOOL_R, settings, np.random.default_rng(1), runs=4, consensus="cluster")
    assert np.array_equal(again.labels, res.labels)
    # every solved run's bottlenecks are kept (and survive the cache's JSON): the medoid is recomputable from them
    back = bn.LabelResult.from_dict(res.to_dict())
    assert len(back.runs) == 4 and all(np.asarray(r["labels"]).shape == (3, 3) for r in back.runs)
    med = label_problem(prob, scene, DOMAIN, TOOL_R, settings, np.random.default_rng(1), runs=4)
    m = medoid_run([np.asarray(r["labels"]) for r in back.runs], [r["path_length"] for r in back.runs])
    assert np.allclose(np.asarray(back.runs[m]["labels"]), med.labels)
    with pytest.raises(BrrtInputError, match="consensus"):
        label_problem(prob, scene, DOMAIN, TOOL_R, settings, np.random.default_rng(1), runs=2, consensus="mean")
