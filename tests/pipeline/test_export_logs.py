"""The export_logs stage on a tiny synthetic dataset (synth_scenes at minimal counts), into tmp_path."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import export_logs
import synth_scenes
from brrt.errors import BrrtInputError
from brrt.evaluation.benchmark import run_seed
from tests.logs.test_export import assert_within_velocity_limits, joint_states, read_mcap

REPO = Path(export_logs.__file__).resolve().parents[1]
FAMILIES = ["narrow_circular", "short_cluttered"]
PLANNERS = ["rrt_star", "b_rrt_star_oracle"]


@pytest.fixture(scope="module")
def stage_cfg(tmp_path_factory) -> dict:
    """The tiny profile shrunk to one training and one held-out scene per family (a smaller camera image), with
    synth_scenes' outputs in place, and export_logs' section from conf/."""
    from tests.conftest import compose

    tmp = tmp_path_factory.mktemp("export_logs")
    cfg = compose("profile=tiny", tmp_path=tmp)
    cfg["scene"].update(n_train=1, train_families=FAMILIES[:1], families=FAMILIES, n_eval_per_family=2,
                        problems_per_scene=2)  # fmt: skip
    cfg["sensor"].update(width=256, height=212)
    # the cloud's octree only: with unknown space occupied these paths leave the scene's workspace box (the stand-in
    # domain here), and what is under test is the logging, not the map
    cfg["octree"]["unknown"] = "free"
    cfg["paths"] = {"data": str(tmp / "data"), "reports": str(tmp / "reports")}
    cfg["workers"] = 1
    synth_scenes.run(cfg, REPO)  # the synth_scenes stage itself, into tmp
    # the sensed world (the default, as evaluate); the scene's box instead of the reach map (no reachability stage)
    cfg["export_logs"].update(planners=PLANNERS, expert_labels=False, max_iterations=4000, domain="workspace_box")
    return cfg


@pytest.fixture(scope="module")
def report(stage_cfg) -> dict:
    return export_logs.run(stage_cfg, REPO)


def test_stage_writes_one_checked_mcap_and_rrd_per_selected_run(stage_cfg, report):
    data = Path(stage_cfg["paths"]["data"])
    problems = json.loads((data / "synth_scenes" / "problems.json").read_text())["eval"]
    first = {}
    for p in problems:  # per_family 1: the first held-out problem of each family, at evaluate's seed of run 0
        first.setdefault(p["family"], p["id"])
    names = {f"{pid}__{planner}__s{run_seed(0, pid, 0)}" for pid in first.values() for planner in PLANNERS}
    assert set(report["runs"]) == names and report["n_runs"] == len(FAMILIES) * len(PLANNERS)
    files = {p.name for p in (data / "logs").iterdir()}
    assert files == {f"{n}.{ext}" for n in names for ext in ("mcap", "rrd")}  # exactly the declared outputs
    assert report["all_checks_ok"] is True and report["n_solved"] >= 2
    on_disk = json.loads((Path(stage_cfg["paths"]["reports"]) / "export_logs.json").read_text())
    assert on_disk == report
    assert report["total_bytes"] == sum((data / "logs" / f).stat().st_size for f in files)
    for name, rec in report["runs"].items():
        assert rec["mcap"]["check"]["ok"] and set(rec["mcap"]["check"]["topics"].values()) == {"ok"}
        assert rec["mcap"]["convert"]["ok"] and rec["rrd"]["verify"]["ok"], name
        assert rec["mcap"]["convert"]["cloud_points"] > 100
        assert Path(rec["mcap"]["path"]).name == f"{name}.mcap" and Path(rec["rrd"]["path"]).name == f"{name}.rrd"


def test_tf_count_is_the_sample_count_and_the_trajectory_respects_v_max(stage_cfg, report):
    from brrt.robots.catalog import load_robot

    v_max = np.asarray(load_robot(stage_cfg["robot"]["name"]).v_max)
    data = Path(stage_cfg["paths"]["data"])
    executed = 0
    for name, rec in report["runs"].items():
        msgs = read_mcap(data / "logs" / f"{name}.mcap")
        assert len(msgs["/tf"]) == rec["mcap"]["tf_messages"] == max(rec["n_samples"], 1)
        if rec["n_samples"] > 1:
            executed += 1
            t, Q = joint_states(msgs)
            assert len(t) == rec["n_samples"] and np.all(np.diff(t) <= 1 / stage_cfg["export_logs"]["rate_hz"] + 1e-9)
            assert_within_velocity_limits(t, Q, v_max)
            assert rec["duration_s"] == pytest.approx(t[-1], abs=1e-9)
        oracle = rec["planner"] == "b_rrt_star_oracle"  # no labels here: the passages
        assert rec["bottlenecks_predicted_source"] == ("oracle:passages" if oracle else "none")
    assert executed >= 2


@pytest.mark.parametrize("key, value, match", [("expert_labels", True, "labels/eval"),
                                               ("domain", "reach_map", "reachability/reach_map.npz"),
                                               ("planners", ["rrt_star", "b_rrt_star_learned"], "finetune/model.pt")])
def test_missing_inputs_name_the_path(stage_cfg, key, value, match):
    cfg = json.loads(json.dumps(stage_cfg))
    cfg["export_logs"][key] = value
    cfg["paths"]["reports"] = cfg["paths"]["reports"] + "_missing"
    with pytest.raises(BrrtInputError, match=match):
        export_logs.run(cfg, REPO)
    assert not (Path(cfg["paths"]["reports"]) / "export_logs.json").exists()


_P = '{"id": "a", "family": "f", "scene": "s", "start": [0.1, 0.2, 0.3], "goal": [0.3, 0.2, 0.1]}'


@pytest.mark.parametrize("text, match", [
    (None, r"problems\.json: missing; run the synth_scenes stage first$"),
    ("[1, 2]", r"problems\.json: expected an object with an 'eval' list; re-run synth_scenes$"),
    ('{"eval": {"a": 1}}', r"problems\.json: expected an object with an 'eval' list"),
    ('{"train": []}', r"problems\.json: expected an object with an 'eval' list"),
    ('{"eval": [1]}', r"problems\.json: eval problem 0 is 1, not an object; re-run synth_scenes$"),
    *[('{"eval": [' + _P.replace(f'"{key}": ', '"other": ') + ']}', rf"eval problem 0 has no '{key}'")
      for key in ("id", "family", "scene", "start", "goal")],
    ('{"eval": [' + _P.replace("[0.1, 0.2, 0.3]", "null") + ']}', r"eval problem 0 \('a'\) start: expected 3 numbers"),
    ('{"eval": [' + _P + ", " + _P + ']}', r"eval problem 1: id 'a' given twice"),
    ("{\"eval\": [", r"problems\.json: not valid JSON \(.*\); re-run synth_scenes$"),
])  # fmt: skip
def test_a_missing_or_malformed_problems_file_is_one_clear_error(tmp_path, text, match):
    from tests.conftest import compose

    cfg = compose("profile=tiny", tmp_path=tmp_path)  # the file is read first: no synth_scenes run needed
    cfg["paths"] = {"data": str(tmp_path / "data"), "reports": str(tmp_path / "reports")}
    synth = tmp_path / "data" / "synth_scenes"
    synth.mkdir(parents=True)
    if text is not None:
        (synth / "problems.json").write_text(text, encoding="utf-8")
    with pytest.raises(BrrtInputError, match=match):
        export_logs.run(cfg, REPO)
    assert not (tmp_path / "reports").exists()
