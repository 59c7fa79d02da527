"""The evaluate stage on a tiny hand-built eval set: every planner runs, every path passes the dense check."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest
import yaml

import evaluate
from brrt.atomic import atomic_write_json
from brrt.errors import BrrtInputError
from brrt.evaluation.benchmark import PLANNERS, EvaluateSettings, interleave_families, ompl_job_lists, read_runs
from brrt.geometry.octree import write_octree
from brrt.geometry.scene_io import save_scene, write_point_cloud
from brrt.geometry.voxel_grid import GridSpec, save_grid
from brrt.labelling.dataset import LabelEntry, LabelFrame, build_label_dataset, save_label_dataset

from ..labelling.scenes import HOLE_CENTRE, TOOL_R, wall_with_hole

REPO = Path(__file__).resolve().parents[2]
SPEC = GridSpec.centered((0.0, 0.0, 0.4), 0.06, (32, 32, 32))
FAMILY = "narrow_circular"
ENDS = [((0.3, 0.25, 0.1), (0.7, -0.25, 0.5)), ((0.3, 0.0, 0.3), (0.7, 0.1, 0.35))]


def _box_points(scene, spacing: float = 0.01) -> np.ndarray:
    """Points filling every (axis-aligned) box of the scene: the 'sensed' cloud of a perfect sensor."""
    out = []
    for o in scene.obstacles:
        c, h = np.asarray(o.pose.position), np.asarray(o.shape.size) / 2
        ax = [np.arange(c[i] - h[i], c[i] + h[i] + 1e-9, spacing) for i in range(3)]
        out.append(np.stack(np.meshgrid(*ax, indexing="ij"), -1).reshape(-1, 3))
    P = np.concatenate(out)
    return P[np.all(np.abs(P) < 1.5, axis=1)]


def make_eval_set(data: Path) -> None:
    """One narrow_circular scene (a wall with a square hole), two eval problems, labels for the first only."""
    root = data / "synth_scenes"
    sid = "eval-narrow_circular-0000"
    scene = wall_with_hole(sid)
    d = root / "scenes" / sid
    d.mkdir(parents=True)
    save_scene(scene, d / "scene.json")
    grid = np.random.default_rng(0).uniform(-1, 1, (32, 32, 32)).astype(np.float32)
    save_grid(d, grid, SPEC)
    P = _box_points(scene)
    write_point_cloud(d / "cloud.ply", P)
    write_octree(d / "octree.bt", P, 0.02)
    probs = [{"id": f"{sid}-{i:03d}", "scene": sid, "scene_id": sid, "family": FAMILY, "start": list(a),
              "goal": list(b), "seed": 1} for i, (a, b) in enumerate(ENDS)]  # fmt: skip
    atomic_write_json(root / "problems.json", {"train": [], "eval": probs})
    atomic_write_json(root / "manifest.json", {"robot": {"name": "ur5", "tool_radius": TOOL_R}, "grid": SPEC.to_dict(),
                                               "octree_resolution": 0.02})  # fmt: skip
    hx, hy, hz = HOLE_CENTRE
    labels = np.array([[hx - 0.08, hy, hz], [hx, hy, hz], [hx + 0.08, hy, hz]])
    e = LabelEntry(problem_id=probs[0]["id"], scene_id=sid, family=FAMILY, start=ENDS[0][0], goal=ENDS[0][1],
                   labels=labels, label_clearance=np.full(3, 0.03), path_length=1.0, tree_size=100)  # fmt: skip
    ds = build_label_dataset([e], {sid: grid}, SPEC, 3, {"split": "eval"})
    save_label_dataset(ds, data / "labels" / "eval")


def random_checkpoint(path: Path) -> None:
    """A randomly initialised BottleneckNet checkpoint (the learned planner's input, untrained)."""
    import torch

    from brrt.learning.checkpoint import save_checkpoint
    from brrt.learning.predict import predictor_extra
    from brrt.learning.voxnet import BottleneckNet, BottleneckNetConfig

    torch.manual_seed(0)
    m = BottleneckNet(BottleneckNetConfig())
    save_checkpoint(path, m, m.config, predictor_extra(LabelFrame.from_grid_spec(SPEC), SPEC))


def _cfg(tmp: Path, **over) -> dict:
    ev = yaml.safe_load((REPO / "conf" / "evaluate" / "default.yaml").read_text())
    ev.update(families=[FAMILY], n_problems_per_family=2, n_seeds=2, time_limit_s=30.0, max_iterations=4000,
              domain="workspace_box", workers=1, n_bootstrap=200, arm_check=False,
              # a perfect "sensor" (the boxes filled with points): no margin; 16 cm hole
              sensed_margin=0.0)  # fmt: skip
    ev.update(over)
    return {"evaluate": ev, "robot": {"name": "ur5", "tool_radius": TOOL_R},
            "paths": {"data": str(tmp / "data"), "reports": str(tmp / "reports")}}  # fmt: skip


@pytest.fixture(scope="module")
def evaluated(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("evaluate")
    make_eval_set(tmp / "data")
    random_checkpoint(tmp / "data" / "finetune" / "model.pt")
    doc = evaluate.run(_cfg(tmp), Path("/"))
    return tmp, doc


def test_conf_file_matches_the_settings():
    ev = yaml.safe_load((REPO / "conf" / "evaluate" / "default.yaml").read_text())
    s = EvaluateSettings(**ev)  # every key known
    d = s.to_dict()
    assert ev == d  # and every setting has its line, with the dataclass default
    assert (s.p_goal, s.p_bottleneck, s.rrt_p_goal, s.world) == (0.2, 0.4, 0.1, "sensed")


def test_every_planner_runs_and_every_path_passes_the_dense_check(evaluated):
    tmp, doc = evaluated
    rows = read_runs(tmp / "data" / "evaluate" / "runs.jsonl")
    assert len(rows) == 2 * 2 * len(PLANNERS)
    assert [r["planner"] for r in rows[: len(PLANNERS)]] == list(PLANNERS)  # fixed order
    for p in PLANNERS:
        mine = [r for r in rows if r["planner"] == p]
        assert all(r["valid"] for r in mine), [r["error"] for r in mine]
        assert sum(r["solved"] for r in mine) >= 3, p
        for r in mine:
            if r["solved"]:
                assert r["dense_free"] is True and r["dense_min_clearance"] >= -1e-6, (p, r["problem"])
                assert len(r["path"]) >= 2 and r["tree_size"] > 0 and r["planning_time_s"] > 0
    ours = [r for r in rows if r["planner"] in ("rrt_star", "b_rrt_star_oracle")]
    by = {(r["problem"], r["seed_index"]): set() for r in ours}
    for r in ours:
        by[(r["problem"], r["seed_index"])].add(r["seed"])
    assert all(len(v) == 1 for v in by.values())  # our planners share the seed of each run
    assert len({r["seed"] for r in ours}) == 4
    src = {(r["problem"][-3:], r["bottleneck_source"]) for r in rows if r["planner"] == "b_rrt_star_oracle"}
    assert src == {("000", "labels"), ("001", "passages")}  # labels where present, the passages stand in
    fam = doc["families"][FAMILY]
    assert fam["dense_check_failed"] == 0 and doc["dense_check_failures"] == []
    assert set(fam["success"]) == set(PLANNERS) and fam["n_problems"] == 2 and fam["n_seeds"] == 2
    md = (tmp / "reports" / "evaluate.md").read_text()
    assert "-96 %" in md and "Every returned raw path" in md
    for f in ("evaluate.json", "evaluate_tree_size.csv", "evaluate_time.csv", "figures/evaluate/tree_size.png",
              "figures/evaluate/planning_time.png"):  # fmt: skip
        assert (tmp / "reports" / f).is_file(), f
    assert json.loads((tmp / "reports" / "evaluate.json").read_text())["meta"]["oracle_sources"] == {
        "labels": 1, "passages": 1}


def test_results_do_not_depend_on_the_worker_count(evaluated, tmp_path):
    tmp, _ = evaluated
    cfg = _cfg(tmp, planners=["rrt_star", "b_rrt_star_oracle"], workers=2, n_bootstrap=50, output_suffix="w2")
    evaluate.run(cfg, Path("/"))
    keys = ("problem", "seed_index", "seed", "planner", "solved", "tree_size", "iterations", "collision_checks",
            "path_length", "path")  # fmt: skip
    one = [{k: r[k] for k in keys} for r in read_runs(tmp / "data" / "evaluate" / "runs.jsonl")
           if r["planner"] in ("rrt_star", "b_rrt_star_oracle")]  # fmt: skip
    two = [{k: r[k] for k in keys} for r in read_runs(tmp / "data" / "evaluate_sweeps" / "runs_w2.jsonl")]
    assert one == two
    assert (tmp / "reports" / "sweeps" / "evaluate_w2.json").is_file()


def test_families_are_interleaved_each_in_its_own_order():
    jobs = [{"family": f, "i": i} for f, n in (("a", 3), ("b", 1), ("c", 2)) for i in range(n)]
    got = [(j["family"], j["i"]) for j in interleave_families(jobs)]
    assert got == [("a", 0), ("b", 0), ("c", 0), ("a", 1), ("c", 1), ("a", 2)]
    assert interleave_families([]) == []


def test_each_ompl_process_takes_the_families_in_turn():
    jobs = [{"family": f, "problem": f"{f}{i}", "k": k} for f, n in (("a", 2), ("b", 2)) for i in range(n)
            for k in (0, 1)]  # fmt: skip
    got = ompl_job_lists(jobs, ("ompl_rrt_star",))
    assert list(got) == [0, 1]
    for k, js in got.items():  # every process: its own seed index only, the families alternating
        assert [(j["problem"], j["k"]) for j in js] == [("a0", k), ("b0", k), ("a1", k), ("b1", k)]
        assert all(j["planners"] == ["ompl_rrt_star"] for j in js)
    assert "planners" not in jobs[0] and ompl_job_lists([], ("ompl_rrt_star",)) == {}


def test_our_planners_and_ompl_count_their_own_runs(evaluated, monkeypatch):
    import brrt.evaluation.benchmark as bm

    bars = []
    real = bm.progress_bar

    def recording(total, desc, unit, progress=None, **kw):
        bars.append((desc, total, real(total, desc, unit, False, **kw)))
        return bars[-1][2]

    monkeypatch.setattr(bm, "progress_bar", recording)
    tmp, _ = evaluated
    cfg = _cfg(tmp, planners=["rrt_star", "b_rrt_star_oracle", "ompl_rrt_connect"], n_seeds=1, n_bootstrap=20,
               output_suffix="phases")  # fmt: skip
    evaluate.run(cfg, Path("/"))
    # two problems, one seed: 2 x 2 runs of ours first, then 2 of OMPL, each phase to its end
    assert [(d, n, b.n) for d, n, b in bars if d.startswith("evaluate")] == [
        ("evaluate 1/2, our planners", 4, 4), ("evaluate 2/2, OMPL", 2, 2)]
    bars.clear()
    evaluate.run(_cfg(tmp, planners=["rrt_star"], n_seeds=1, n_bootstrap=20, output_suffix="phases1"), Path("/"))
    assert [(d, n, b.n) for d, n, b in bars if d.startswith("evaluate")] == [("evaluate 1/1, our planners", 2, 2)]


def test_the_closing_log_line_names_the_report_from_where_the_stage_ran(evaluated, monkeypatch, caplog):
    tmp, _ = evaluated
    monkeypatch.chdir(tmp)
    with caplog.at_level(logging.INFO):
        evaluate.run(_cfg(tmp, planners=["rrt_star"], n_seeds=1, n_bootstrap=20, output_suffix="logline"), Path("/"))
    [line] = [r.getMessage() for r in caplog.records if r.getMessage().startswith("evaluate: 2 runs")]
    # no learned planner here, so every change reads "–"; the dense check counts RRT*'s solved runs
    assert "tree size and time: narrow_circular –, – (paper -96 %, -72 %); overall –, –. Dense check: 2 " in line
    assert line.endswith(" failed (reports/sweeps/evaluate_logline.md)"), line  # a suffixed run goes to sweeps/


def test_sweep_outputs_are_separate():
    s = EvaluateSettings(p_goal=0.3, p_bottleneck=0.5, output_suffix="auto")
    p = evaluate.output_paths(s, Path("d"), Path("r"))
    assert p["json"] == Path("r/sweeps/evaluate_p0.3_0.5.json") and p["figures"] is None
    assert p["runs"] == Path("d/evaluate_sweeps/runs_p0.3_0.5.jsonl")
    plain = evaluate.output_paths(EvaluateSettings(), Path("d"), Path("r"))
    assert plain["json"] == Path("r/evaluate.json") and plain["runs"] == Path("d/evaluate/runs.jsonl")
    multi = evaluate.output_paths(EvaluateSettings(), Path("d"), Path("r"), multirun=True)
    assert multi["json"] == Path("r/sweeps/evaluate_p0.2_0.4.json")


def test_bad_settings_name_the_key(tmp_path):
    with pytest.raises(BrrtInputError, match="evaluate.planners"):
        evaluate.run(_cfg(tmp_path, planners=["rrt_star", "prm"]), Path("/"))
    with pytest.raises(BrrtInputError, match="evaluate.p_bottleneck"):
        evaluate.run(_cfg(tmp_path, p_goal=0.7, p_bottleneck=0.5), Path("/"))
    with pytest.raises(BrrtInputError, match="model.pt: fine-tuned model missing"):
        evaluate.run(_cfg(tmp_path), Path("/"))
    with pytest.raises(BrrtInputError, match="manifest.json: missing"):
        evaluate.run(_cfg(tmp_path, planners=["rrt_star", "b_rrt_star_oracle"]), Path("/"))
    synth = tmp_path / "data" / "synth_scenes"  # a manifest of an older synth_scenes: no resolution, and no guess
    synth.mkdir(parents=True)
    atomic_write_json(synth / "manifest.json", {"robot": {"name": "ur5", "tool_radius": TOOL_R}})
    with pytest.raises(BrrtInputError, match="manifest.json: no octree_resolution"):
        evaluate.run(_cfg(tmp_path, planners=["rrt_star", "b_rrt_star_oracle"]), Path("/"))
    atomic_write_json(synth / "manifest.json", {"robot": {"name": "ur5"}, "octree_resolution": 0.02})
    with pytest.raises(BrrtInputError, match="manifest.json: no robot.tool_radius"):
        evaluate.run(_cfg(tmp_path, planners=["rrt_star", "b_rrt_star_oracle"]), Path("/"))


def test_no_families_is_refused_by_its_key():
    with pytest.raises(BrrtInputError, match="config key 'evaluate.families': empty"):
        EvaluateSettings(families=())


def test_settings_without_effect_are_named():
    assert EvaluateSettings().without_effect() == []
    assert EvaluateSettings(world="geometry", sensed_margin=0.0).without_effect() == []
    ours = ("rrt_star", "ompl_rrt_connect")
    s = EvaluateSettings(planners=ours, sigma=0.02, project_radius=0.1, p_goal=0.2, world="geometry",
                         sensed_margin=0.01)  # fmt: skip
    assert s.without_effect() == ["sigma", "project_radius", "sensed_margin"]
    assert EvaluateSettings(planners=("rrt_star",), ompl_motion="discrete", n_random_bottlenecks=5).without_effect() \
        == ["n_random_bottlenecks", "ompl_motion"]
    assert EvaluateSettings(planners=("rrt_star", "b_rrt_star_oracle"), sigma=0.02).without_effect() == []
    assert EvaluateSettings(planners=ours, sigma=0.02, output_suffix="auto").without_effect() == []  # names files


def test_a_family_with_fewer_problems_than_asked_is_a_warning(tmp_path, caplog):
    from brrt.evaluation.benchmark import load_eval_problems

    make_eval_set(tmp_path / "data")
    with caplog.at_level(logging.WARNING, logger="brrt.evaluation.benchmark"):
        probs = load_eval_problems(tmp_path / "data" / "synth_scenes", [FAMILY], 5)
    assert len(probs) == 2
    assert f"2 held-out problems of family {FAMILY}, fewer than the 5 asked for" in caplog.text
    caplog.clear()
    with caplog.at_level(logging.WARNING, logger="brrt.evaluation.benchmark"):
        assert len(load_eval_problems(tmp_path / "data" / "synth_scenes", [FAMILY], 2)) == 2
    assert caplog.text == ""


_P = '{"id": "a", "family": "f", "scene": "s", "start": [0.1, 0.2, 0.3], "goal": [0.3, 0.2, 0.1]}'


@pytest.mark.parametrize("text, match", [
    (None, r"problems\.json: missing; run the synth_scenes stage first$"),
    ('{"train": []}', r"problems\.json: expected an object with an 'eval' list; re-run synth_scenes$"),
    ('{"eval": [' + _P + ', 7]}', r"problems\.json: eval problem 1 is 7, not an object; re-run synth_scenes$"),
    ('{"eval": [{"family": "f", "id": "a"}]}', r"problems\.json: eval problem 0 has no 'scene'; re-run synth_scenes$"),
    ('{"eval": [' + _P.replace('"family": "f", ', "") + ']}', r"eval problem 0 has no 'family'"),
    ('{"eval": [' + _P.replace("[0.1, 0.2, 0.3]", "null") + ']}',
     r"problems\.json: eval problem 0 \('a'\) start: expected 3 numbers, got None; re-run synth_scenes$"),
    ('{"eval": [' + _P.replace("[0.3, 0.2, 0.1]", "[0.3, 0.2]") + ']}',
     r"eval problem 0 \('a'\) goal: expected 3 numbers, got shape \(2,\)"),
    ('{"eval": [' + _P + ", " + _P + ']}', r"eval problem 1: id 'a' given twice; re-run synth_scenes$"),
    ("[", r"problems\.json: not valid JSON \(.*\); re-run synth_scenes$"),
])  # fmt: skip
def test_a_missing_or_malformed_problems_file_is_one_clear_error(tmp_path, text, match):
    from brrt.evaluation.benchmark import load_eval_problems

    if text is not None:
        (tmp_path / "problems.json").write_text(text, encoding="utf-8")
    with pytest.raises(BrrtInputError, match=match):
        load_eval_problems(tmp_path, ["f"], 2)


def test_problems_invalid_under_the_safety_margin_are_counted_not_dropped(evaluated, tmp_path):
    tmp, _ = evaluated
    # 15 cm of margin: the starts and goals (19-21 cm from the wall) are free for the real sphere, not beyond it
    cfg = _cfg(tmp, planners=["rrt_star", "ompl_rrt_connect"], n_seeds=1, sensed_margin=0.15, n_bootstrap=20,
               output_suffix="m10")  # fmt: skip
    doc = evaluate.run(cfg, Path("/"))
    rows = read_runs(tmp / "data" / "evaluate_sweeps" / "runs_m10.jsonl")
    assert len(rows) == 2 * 2  # every run is there, none dropped
    assert all(r["sensed_margin"] == 0.15 for r in rows)
    reasons = {r["invalid_reason"] for r in rows if not r["valid"]}
    assert reasons and reasons <= {"start_in_margin", "goal_in_margin"}, [r["error"] for r in rows]
    assert doc["invalid_reasons"] and sum(v["runs"] for v in doc["invalid_reasons"].values()) == sum(
        not r["valid"] for r in rows)
    md = (tmp / "reports" / "sweeps" / "evaluate_m10.md").read_text()
    assert "Invalid runs by reason" in md and "_in_margin" in md and "safety margin of 0.15 m" in md


def test_a_problem_outside_the_networks_grid_is_an_invalid_run_not_the_end_of_the_stage(tmp_path, caplog):
    """The predictor refuses a goal outside its grid (1.36 m is the grid's top); that problem's learned runs are
    recorded invalid with the reason, and the other problem still plans."""
    data = tmp_path / "data"
    make_eval_set(data)
    random_checkpoint(data / "finetune" / "model.pt")
    path = data / "synth_scenes" / "problems.json"
    doc = json.loads(path.read_text())
    doc["eval"][1]["goal"] = [0.7, 0.1, 1.45]
    atomic_write_json(path, doc)
    with caplog.at_level(logging.WARNING):
        out = evaluate.run(_cfg(tmp_path, planners=["rrt_star", "b_rrt_star_learned"], n_seeds=1,
                                n_bootstrap=20), Path("/"))  # fmt: skip
    rows = {r["problem"][-3:]: r for r in read_runs(data / "evaluate" / "runs.jsonl")
            if r["planner"] == "b_rrt_star_learned"}  # fmt: skip
    assert rows["000"]["valid"] and rows["000"]["bottleneck_source"] == "predicted"
    bad = rows["001"]
    assert (bad["valid"], bad["solved"], bad["invalid_reason"]) == (False, False, "outside_grid")
    assert bad["error"] == "no predicted bottleneck points (the start or goal is outside the network's grid)"
    [(pid, why)] = out["meta"]["learned_refused_problems"].items()
    assert pid.endswith("-001") and why.startswith("goal [0.7, 0.1, 1.45] is outside the network's grid")
    assert f"problem {pid} refused by the predictor (goal [0.7, 0.1, 1.45] is outside" in caplog.text
    assert out["invalid_reasons"]["outside_grid"] == {"runs": 1, "problems": 1}
    md = (tmp_path / "reports" / "evaluate.md").read_text()
    assert f"| {FAMILY} | 1 |" in md  # the learned reduction pairs one problem, not RRT*'s two valid ones


def test_a_model_trained_on_another_grid_still_stops_the_stage(tmp_path):
    """Only a query outside the grid is a per-problem refusal: a checkpoint of another grid is the whole stage's
    error."""
    import torch

    from brrt.learning.checkpoint import save_checkpoint
    from brrt.learning.predict import predictor_extra
    from brrt.learning.voxnet import BottleneckNet, BottleneckNetConfig

    data = tmp_path / "data"
    make_eval_set(data)
    other = GridSpec.centered((0.0, 0.0, 0.5), 0.06, (32, 32, 32))
    torch.manual_seed(0)
    m = BottleneckNet(BottleneckNetConfig())
    save_checkpoint(data / "finetune" / "model.pt", m, m.config,
                    predictor_extra(LabelFrame.from_grid_spec(other), other))  # fmt: skip
    with pytest.raises(BrrtInputError, match="but this query.s is"):
        evaluate.run(_cfg(tmp_path, planners=["rrt_star", "b_rrt_star_learned"], n_seeds=1, n_bootstrap=20),
                     Path("/"))  # fmt: skip


def test_the_stage_refuses_a_reach_map_that_does_not_fit_its_robot_before_any_job(tmp_path, ur5):
    """Inside a job plan_scene's refusal would be recorded as every row's invalid problem: the jobs are not made."""
    import dataclasses

    import pytest

    from brrt.errors import BrrtInputError
    from brrt.evaluation.benchmark import EvaluateSettings, _jobs
    from brrt.reachability import ReachSettings, compute_reach_map

    reach = compute_reach_map(ur5, ReachSettings(resolution=0.25, seed=3), progress=False)
    path = tmp_path / "reach_map.npz"
    problem = {"id": "p0", "scene": "s0", "family": "f", "start": [0.4, -0.2, 0.4], "goal": [0.4, 0.2, 0.4]}
    kwargs = dict(synth_dir=tmp_path, robot="ur5", tool_radius=0.05, octree_resolution=0.02, reach_map_path=path,
                  bottlenecks={})
    reach.save(path)
    assert len(_jobs([problem], EvaluateSettings(n_seeds=2), **kwargs)) == 2
    dataclasses.replace(reach, q=np.zeros_like(reach.q)).save(path)
    with pytest.raises(BrrtInputError, match="reach map of robot 'ur5': its stored joint solutions put this robot's"):
        _jobs([problem], EvaluateSettings(n_seeds=2), **kwargs)
    dataclasses.replace(reach, robot="abb_irb1410").save(path)
    with pytest.raises(BrrtInputError, match="reach map of robot 'abb_irb1410' cannot plan for robot 'ur5'"):
        _jobs([problem], EvaluateSettings(n_seeds=2), **kwargs)
