"""The label_expert stage on a hand-built synth_scenes directory: outputs, determinism, resume, failures."""

from __future__ import annotations

import hashlib
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

import label_expert
from brrt.atomic import atomic_write_json
from brrt.config import from_mapping
from brrt.errors import BrrtInputError, ConfigError
from brrt.geometry.scene import Scene
from brrt.geometry.scene_io import save_scene
from brrt.geometry.voxel_grid import GridSpec, save_grid
from brrt.labelling import bottlenecks
from brrt.labelling.dataset import load_label_dataset

from .scenes import HOLE_CENTRE, TOOL_R, cage, wall_with_hole

REPO = Path(__file__).resolve().parents[2]
SPEC = GridSpec.centered((0.0, 0.0, 0.4), 0.06, (32, 32, 32))
CAGED_GOAL = (0.7, 0.28, 0.12)


def _make_synth(data: Path) -> None:
    """Two train scenes (one problem in the second is impossible: its goal is caged) and one eval scene."""
    root = data / "synth_scenes"
    rng = np.random.default_rng(0)
    scenes = {
        "train-narrow_circular-0000": wall_with_hole("train-narrow_circular-0000"),
        "train-narrow_circular-0001": wall_with_hole("train-narrow_circular-0001", hole=0.2),
        "eval-narrow_circular-0000": wall_with_hole("eval-narrow_circular-0000", hole=0.18),
    }
    s1 = scenes["train-narrow_circular-0001"]
    scenes["train-narrow_circular-0001"] = Scene(s1.obstacles + tuple(cage(CAGED_GOAL)), name=s1.name,
                                                 metadata=s1.metadata)
    for sid, sc in scenes.items():
        (root / "scenes" / sid).mkdir(parents=True)
        save_scene(sc, root / "scenes" / sid / "scene.json")
        save_grid(root / "scenes" / sid, rng.uniform(-1, 1, (32, 32, 32)).astype(np.float32), SPEC)
    # the start region lies partly outside the workspace box (as in the arc family): the box domain grows
    ends = [((0.3, 0.25, 0.1), (0.7, -0.25, 0.5)), ((0.15, -0.2, 0.4), (0.75, 0.2, 0.2)),
            ((0.3, 0.0, 0.3), (0.7, 0.1, 0.35))]
    probs = {"train": [], "eval": []}
    for split, sid, (a, b), n in [
        ("train", "train-narrow_circular-0000", ends[0], 0), ("train", "train-narrow_circular-0000", ends[1], 1),
        ("train", "train-narrow_circular-0001", ((0.3, 0.0, 0.3), (0.7, -0.25, 0.5)), 0),
        ("train", "train-narrow_circular-0001", (ends[0][0], CAGED_GOAL), 1),
        ("eval", "eval-narrow_circular-0000", ends[0], 0), ("eval", "eval-narrow_circular-0000", ends[2], 1),
    ]:  # fmt: skip
        probs[split].append(
            {"id": f"{sid}-{n:03d}", "scene": sid, "scene_id": sid, "family": "narrow_circular",
             "start": list(a), "goal": list(b), "seed": 7}
        )  # fmt: skip
    atomic_write_json(root / "problems.json", probs)
    atomic_write_json(root / "manifest.json", {"robot": {"name": "ur5", "tool_radius": TOOL_R}, "grid": SPEC.to_dict()})


def _cfg(tmp: Path, **over) -> dict:
    le = yaml.safe_load((REPO / "conf" / "label_expert" / "default.yaml").read_text())
    le.update(domain="workspace_box", workers=1, max_iterations=3000, time_limit_s=60.0)
    le.update(over)
    return {"label_expert": le, "robot": {"tool_radius": TOOL_R},
            "paths": {"data": str(tmp / "data"), "reports": str(tmp / "reports")}}


def _digest(d: Path) -> dict[str, str]:
    return {str(p.relative_to(d)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(d.rglob("*")) if p.is_file()}


@pytest.fixture
def synth(tmp_path: Path) -> Path:
    _make_synth(tmp_path / "data")
    return tmp_path


def test_conf_file_matches_the_settings():
    le = yaml.safe_load((REPO / "conf" / "label_expert" / "default.yaml").read_text())
    s = from_mapping(label_expert.LabelExpertSettings, le, "label_expert")
    assert s.domain == "reach_map" and s.p_goal == 0.1 and s.n_labels == 3
    with pytest.raises(ConfigError, match="label_expert.runs_per_probem"):
        from_mapping(label_expert.LabelExpertSettings, {**le, "runs_per_probem": 2}, "label_expert")
    with pytest.raises(ConfigError, match="label_expert.domain"):
        from_mapping(label_expert.LabelExpertSettings, {**le, "domain": "box"}, "label_expert")


def test_stage_outputs_failures_and_report(synth):
    rep = label_expert.run(_cfg(synth), synth)
    labels = synth / "data" / "labels"
    train, ev = load_label_dataset(labels, "train"), load_label_dataset(labels, "eval")
    assert len(train) == 3 and len(ev) == 2  # the caged problem is excluded
    assert "train-narrow_circular-0001-001" not in train.problem_ids.tolist()
    assert train.meta["failures"] == ["train-narrow_circular-0001-001"] and ev.meta["failures"] == []
    assert (train.grids.shape == (2, 32, 32, 32) and train.grid_index.tolist() == [0, 0, 1]
            and ev.grids.shape == (1, 32, 32, 32))
    assert train.targets.shape == (3, 9) and np.all(np.abs(train.targets) < 1)
    # the labels are the expert's in metres: one of them at the hole of each wall
    d = np.linalg.norm(train.labels_m() - np.asarray(HOLE_CENTRE), axis=2).min(axis=1)
    assert np.all(d <= 2 * TOOL_R)
    assert np.allclose(train.starts_goals_m()[0], [[0.3, 0.25, 0.1], [0.7, -0.25, 0.5]], atol=1e-6)
    assert rep["n_problems"] == 6 and rep["n_failed"] == 1
    assert rep["failures"][0]["id"] == "train-narrow_circular-0001-001" and "no path" in rep["failures"][0]["message"]
    tr = rep["splits"]["train"]
    assert (tr["n_problems"], tr["n_labelled"], tr["n_failed"]) == (4, 3, 1)
    assert tr["families"]["narrow_circular"]["n_labelled"] == 3
    assert tr["label_clearance"]["n"] == 9 and tr["label_clearance"]["min"] >= -1e-9
    assert tr["label_separation"]["min"] >= 0.1 - 1e-9
    assert tr["label_near_passage_fraction"] == 1.0
    assert rep["timings"]["n_planned"] == 6 and rep["timings"]["n_cached"] == 0
    assert rep["timings"]["per_problem_s"]["n"] == 6
    on_disk = json.loads((synth / "reports" / "labels.json").read_text())
    assert on_disk["n_failed"] == 1


def test_output_is_deterministic_and_independent_of_workers(tmp_path):
    outs = []
    for name, workers in (("a", 1), ("b", 2)):
        _make_synth(tmp_path / name / "data")
        label_expert.run(_cfg(tmp_path / name, workers=workers), tmp_path / name)
        outs.append(_digest(tmp_path / name / "data" / "labels"))
    assert outs[0] == outs[1] and set(outs[0]) == {"train/labels.npz", "train/meta.json", "eval/labels.npz",
                                                   "eval/meta.json"}


def test_resume_skips_done_problems_and_gives_identical_output(synth, monkeypatch):
    cfg = _cfg(synth)
    runs = int(cfg["label_expert"]["runs_per_problem"])  # the expert solves each problem this many times
    label_expert.run(cfg, synth)
    labels = synth / "data" / "labels"
    first = _digest(labels)
    calls = []
    real_solve = bottlenecks.solve
    monkeypatch.setattr(bottlenecks, "solve", lambda *a, **k: calls.append(1) or real_solve(*a, **k))
    # interrupted after the cache was written: the assembled outputs are gone, the work dir is not
    shutil.rmtree(labels)
    (synth / "reports" / "labels.json").unlink()
    rep = label_expert.run(cfg, synth)
    assert calls == [] and rep["timings"]["n_cached"] == 6 and rep["timings"]["n_planned"] == 0
    assert _digest(labels) == first
    # two problems lost from the cache: exactly those are planned again, same output
    work = next((synth / "data" / ".work" / "label_expert").iterdir())
    for pid in ("train-narrow_circular-0000-001", "eval-narrow_circular-0000-000"):
        (work / f"{pid}.json").unlink()
    rep = label_expert.run(cfg, synth)
    assert len(calls) == 2 * runs and rep["timings"]["n_planned"] == 2 and rep["timings"]["n_cached"] == 4
    assert _digest(labels) == first
    # a changed setting is a different cache: everything is planned again
    calls.clear()
    rep = label_expert.run(_cfg(synth, min_separation=0.12), synth)
    assert rep["timings"]["n_planned"] == 6 and len(calls) == 6 * runs


def test_the_cache_key_changes_with_the_numerics_switches(monkeypatch):
    le = yaml.safe_load((REPO / "conf" / "label_expert" / "default.yaml").read_text())
    s = from_mapping(label_expert.LabelExpertSettings, le, "label_expert")
    monkeypatch.delenv("BRRT_NATIVE_SIMD", raising=False)
    portable = label_expert.settings_key(s, TOOL_R, "reach_map:abc")
    monkeypatch.setenv("BRRT_NATIVE_SIMD", "1")  # the libraries' own kernels: on AVX-512, other trees
    native = label_expert.settings_key(s, TOOL_R, "reach_map:abc")
    monkeypatch.delenv("BRRT_NATIVE_SIMD")
    assert native != portable and label_expert.settings_key(s, TOOL_R, "reach_map:abc") == portable
    # workers change no result, so they are not in the key
    s2 = from_mapping(label_expert.LabelExpertSettings, {**le, "workers": 7}, "label_expert")
    assert label_expert.settings_key(s2, TOOL_R, "reach_map:abc") == portable


def test_a_split_the_expert_solves_none_of_is_an_error_naming_why(synth):
    """With one iteration no problem is solved: the stage stops there, not finetune on an empty dataset."""
    with pytest.raises(BrrtInputError, match=r"the expert solved none of the 4 train problems \(4 x "):
        label_expert.run(_cfg(synth, max_iterations=1), synth)
    assert not (synth / "data" / "labels").exists()


def test_a_reach_map_of_another_robot_is_refused(synth, ur5):
    import dataclasses

    from brrt.reachability import ReachSettings, compute_reach_map

    reach = compute_reach_map(ur5, ReachSettings(resolution=0.2, seed=3), progress=False)
    dataclasses.replace(reach, robot="abb_irb1410").save(synth / "data" / "reachability" / "reach_map.npz")
    with pytest.raises(BrrtInputError, match="robot 'abb_irb1410', but the scenes of .* were made for robot 'ur5'"):
        label_expert.run(_cfg(synth, domain="reach_map"), synth)
    # the UR5's name on solutions that are not the UR5's (a renamed or edited URDF's map): refused before any job,
    # not every problem's "invalid problem"
    dataclasses.replace(reach, q=np.zeros_like(reach.q)).save(synth / "data" / "reachability" / "reach_map.npz")
    with pytest.raises(BrrtInputError, match="reach map of robot 'ur5': its stored joint solutions put this robot's "
                                             "tool up to"):  # fmt: skip
        label_expert.run(_cfg(synth, domain="reach_map"), synth)


@pytest.mark.parametrize("key, value, says", [
    ("p_goal", 2.0, "config key 'label_expert.p_goal': must be in [0, 1], got 2.0"),
    ("step", -1.0, "config key 'label_expert.step': must be a positive finite number, got -1.0"),
    ("n_labels", 0, "config key 'label_expert.n_labels': must be >= 1, got 0"),
])
def test_a_bad_expert_setting_names_its_config_key(key, value, says):
    le = yaml.safe_load((REPO / "conf" / "label_expert" / "default.yaml").read_text())
    with pytest.raises(ConfigError) as exc:
        from_mapping(label_expert.LabelExpertSettings, {**le, key: value}, "label_expert")
    assert str(exc.value) == says


def test_missing_reach_map_and_mismatched_tool_radius_are_clear_errors(synth):
    with pytest.raises(BrrtInputError, match="reach map missing; run the reachability stage"):
        label_expert.run(_cfg(synth, domain="reach_map"), synth)
    cfg = _cfg(synth)
    cfg["robot"]["tool_radius"] = 0.04
    with pytest.raises(BrrtInputError, match="robot.tool_radius"):
        label_expert.run(cfg, synth)
    problems = synth / "data" / "synth_scenes" / "problems.json"
    good = problems.read_text(encoding="utf-8")
    problems.write_text('{"train": []}', encoding="utf-8")
    with pytest.raises(BrrtInputError, match=r"problems\.json: expected an object with 'train' and 'eval' lists; "
                                             r"re-run synth_scenes$"):  # fmt: skip
        label_expert.run(_cfg(synth), synth)
    doc = json.loads(good)
    del doc["train"][1]["scene"]  # a KeyError traceback before
    problems.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(BrrtInputError, match=r"problems\.json: train problem 1 has no 'scene'; re-run synth_scenes$"):
        label_expert.run(_cfg(synth), synth)
    doc = json.loads(good)
    doc["eval"][0]["id"] = doc["train"][0]["id"]  # one cache file for two problems
    problems.write_text(json.dumps(doc), encoding="utf-8")
    with pytest.raises(BrrtInputError, match=r"eval problem 0: id 'train-narrow_circular-0000-000' given twice; "):
        label_expert.run(_cfg(synth), synth)
    problems.write_text("[", encoding="utf-8")
    with pytest.raises(BrrtInputError, match=r"problems\.json: not valid JSON \(.*\); re-run synth_scenes$"):
        label_expert.run(_cfg(synth), synth)
    problems.write_text(good, encoding="utf-8")
    man = synth / "data" / "synth_scenes" / "manifest.json"  # an older synth_scenes' manifest: refused, not assumed
    atomic_write_json(man, {"robot": {"name": "ur5"}, "grid": SPEC.to_dict()})
    with pytest.raises(BrrtInputError, match="manifest.json: no robot.tool_radius"):
        label_expert.run(_cfg(synth), synth)
    shutil.rmtree(synth / "data" / "synth_scenes")
    with pytest.raises(BrrtInputError, match="run the synth_scenes stage"):
        label_expert.run(_cfg(synth), synth)
