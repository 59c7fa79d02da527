"""Config composition, typed settings and the stage wrapper's handling of bad keys."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import pytest
import yaml

from brrt.config import from_mapping
from brrt.errors import ConfigError
from brrt.settings import (
    GridSettings,
    OctreeSettings,
    PreprocessSettings,
    RobotSettings,
    SceneSettings,
    SensorSettings,
)
from label_expert import LabelExpertSettings  # pipeline/label_expert.py (on sys.path via conftest)
from brrt.evaluation.benchmark import EvaluateSettings
from brrt.learning.finetune import FinetuneSettings
from brrt.learning.train import PretrainSettings
from brrt.logs.export import ExportSettings
from brrt.reachability.reach_map import ReachSettings
from tests.conftest import REPO, compose

SECTIONS = {
    "robot": RobotSettings,
    "grid": GridSettings,
    "octree": OctreeSettings,
    "scene": SceneSettings,
    "sensor": SensorSettings,
    "preprocess": PreprocessSettings,
    "pretrain": PretrainSettings,
    "reachability": ReachSettings,
    "label_expert": LabelExpertSettings,
    "finetune": FinetuneSettings,
    "evaluate": EvaluateSettings,
    "export_logs": ExportSettings,
}
# keys a stage reads that do not change its outputs, so dvc.yaml leaves them out on purpose
NOT_DECLARED = {"label_expert.workers", "evaluate.workers"}

# the stage that reads each section (dvc.yaml must declare every key of it)
STAGE_OF = {name: name for name in ("pretrain", "reachability", "label_expert", "finetune", "evaluate", "export_logs")}


def test_committed_params_equal_the_composition_of_conf(tmp_path):
    fresh = compose(tmp_path=tmp_path)
    committed = yaml.safe_load((REPO / "params.yaml").read_text())
    assert committed == fresh, "params.yaml is stale: run `make params`"


def test_a_negative_seed_names_its_key_in_every_section():
    checked = set()
    for key, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            if f.type in (int, "int") and (f.name == "seed" or f.name.endswith("_seed")):
                with pytest.raises(ConfigError, match=rf"config key '{key}\.{f.name}' must be >= 0, got -1"):
                    from_mapping(cls, {f.name: -1}, key)
                checked.add(f"{key}.{f.name}")
    assert checked == {"reachability.seed", "evaluate.seed", "label_expert.seed", "pretrain.seed", "finetune.seed",
                       "scene.train_seed", "scene.eval_seed", "export_logs.seed"}  # fmt: skip


@pytest.mark.parametrize("script, arg, says", [
    ("reachability", "reachability.seed=-1", "config key 'reachability.seed' must be >= 0, got -1"),
    ("synth_scenes", "workers=0", "config key 'workers' must be an integer >= 1, got 0"),
    ("finetune", "finetune=heatmap", "(`.venv/bin/python pipeline/compose_params.py finetune=heatmap`, then run"),
    ("finetune", "finetune=heatmap", "or use `.venv/bin/dvc exp run -S finetune=heatmap`"),
    ("finetune", "finetune=nosuch", "'nosuch' is not an option of the config group 'finetune' (options: default, "
                                    "geodesic, heatmap)"),
    ("finetune", "finetune=heatmap,geodesic", "run `.venv/bin/dvc exp run -S finetune=OPTION` once per option"),
    ("synth_scenes", "profile=tiny", "compose_params.py profile=tiny`"),
    ("evaluate", "~evaluate.n_seeds", "'~evaluate.n_seeds' deletes the config key 'evaluate.n_seeds'"),
    ("evaluate", "+evaluate.n_seedz=3", "unknown config key 'evaluate.n_seedz'"),
])
def test_stage_refuses_with_one_line(tmp_path, script, arg, says):
    res = _stage(arg, f"paths.data={tmp_path}/d", f"paths.reports={tmp_path}/r", script=script)
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert says in res.stderr
    assert not (tmp_path / "d").exists()


@pytest.mark.parametrize("robot", ["ur5", "abb_irb1410"])
@pytest.mark.parametrize("profile", ["tiny", "default", "paper"])
def test_every_config_group_instantiates(tmp_path, robot, profile):
    cfg = compose(f"robot={robot}", f"profile={profile}", tmp_path=tmp_path)
    assert cfg["profile_name"] == profile
    assert cfg["robot"]["name"] == robot
    for key, cls in SECTIONS.items():
        settings = from_mapping(cls, cfg[key], key)
        assert isinstance(settings, cls)
        _assert_holds(settings, cfg[key], key)  # every key reaches its field, with its value


def _assert_holds(setting, value, where: str) -> None:
    """``setting`` (a settings object, or a value in one) holds every key and value of the YAML ``value``."""
    if isinstance(value, dict):
        for k, v in value.items():
            _assert_holds(setting[k] if isinstance(setting, dict) else getattr(setting, k), v, f"{where}.{k}")
    elif isinstance(value, list):
        assert isinstance(setting, (list, tuple)) and len(setting) == len(value), where
        for i, (s, v) in enumerate(zip(setting, value)):
            _assert_holds(s, v, f"{where}[{i}]")
    else:
        assert setting == value and type(setting) in (type(value), float), f"{where}: {setting!r} != {value!r}"


def test_profile_changes_sizes(tmp_path):
    tiny = compose("profile=tiny", tmp_path=tmp_path)
    default = compose(tmp_path=tmp_path)
    assert tiny["scene"]["n_train"] < default["scene"]["n_train"]


def test_unknown_key_names_the_key():
    with pytest.raises(ConfigError, match=r"scene\.n_trian"):
        from_mapping(SceneSettings, {"n_trian": 5}, "scene")


def test_numpy_numbers_are_taken_as_python_ones_and_bools_are_not_numbers():
    import numpy as np

    s = from_mapping(SceneSettings, {"n_train": np.int64(7)}, "scene")
    assert s.n_train == 7 and type(s.n_train) is int  # JSON and settings keys take it as it is
    g = from_mapping(GridSettings, {"center": [np.float32(0.5), np.int64(0), 0.5]}, "grid")
    assert g.center == (0.5, 0.0, 0.5) and all(type(v) is float for v in g.center)
    for bad in (np.float64(7.5), True, np.float64("nan")):
        with pytest.raises(ConfigError, match=r"scene\.n_train"):
            from_mapping(SceneSettings, {"n_train": bad}, "scene")
    with pytest.raises(ConfigError, match=r"grid\.center\[1\]': non-finite"):
        from_mapping(GridSettings, {"center": [0.5, np.float32("inf"), 0.5]}, "grid")


def test_mistyped_value_names_the_key():
    with pytest.raises(ConfigError, match=r"scene\.n_train"):
        from_mapping(SceneSettings, {"n_train": "many"}, "scene")
    with pytest.raises(ConfigError, match=r"preprocess\.self_filter"):
        from_mapping(PreprocessSettings, {"self_filter": "magic"}, "preprocess")
    with pytest.raises(ConfigError, match=r"grid\.center"):
        from_mapping(GridSettings, {"center": [0, 0]}, "grid")


def test_checks_made_in_the_library_name_the_config_key():
    with pytest.raises(ConfigError, match=r"config key 'scene\.min_distance' must be a number >= 0, got -1"):
        from_mapping(SceneSettings, {"min_distance": -1}, "scene")
    with pytest.raises(ConfigError, match=r"config key 'pretrain\.classes' names a class twice"):
        from_mapping(PretrainSettings, {"classes": ["box", "box", "pole"]}, "pretrain")


@pytest.mark.parametrize("cls, key, value, says", [
    (SensorSettings, "hfov_deg", 200, "config key 'sensor.hfov_deg' must be in (0, 180) degrees, got 200"),
    (SensorSettings, "vfov_deg", 0, "config key 'sensor.vfov_deg' must be in (0, 180) degrees, got 0.0"),
    (SensorSettings, "tilt_deg", 90, "config key 'sensor.tilt_deg' must be in (-90, 90) or null, got 90.0"),
    (SensorSettings, "min_range", 5.0,
     "'sensor.min_range' < 'sensor.max_range' must both be positive, got 5.0 and 4.5"),
    (PreprocessSettings, "kinematic_padding", -0.01,
     "config key 'preprocess.kinematic_padding' must be a length >= 0 in m, got -0.01"),
    (FinetuneSettings, "weight_decay", -1, "config key 'finetune.weight_decay' must be >= 0, got -1.0"),
    (FinetuneSettings, "min_delta", -0.5, "config key 'finetune.min_delta' must be >= 0, got -0.5"),
    (PretrainSettings, "classes", ["chair", "foo"],
     "config key 'pretrain.classes': unknown object class 'foo' (known: "),
])  # fmt: skip
def test_a_bad_value_names_its_key_and_the_value(cls, key, value, says):
    section = {v: k for k, v in SECTIONS.items()}[cls]
    with pytest.raises(ConfigError) as exc:
        from_mapping(cls, {key: value}, section)
    assert says in str(exc.value)
    from_mapping(cls, {}, section)  # the defaults pass


def test_sensor_tilt_may_be_null_and_padding_zero():
    assert from_mapping(SensorSettings, {"tilt_deg": None}, "sensor").tilt_deg is None
    assert from_mapping(PreprocessSettings, {"kinematic_padding": 0}, "preprocess").kinematic_padding == 0


def test_dvc_yaml_declares_every_setting_the_stage_reads():
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    for key, cls in SECTIONS.items():
        name = STAGE_OF.get(key, "synth_scenes")
        declared = set(stages[name]["params"])
        for f in dataclasses.fields(cls):
            if f"{key}.{f.name}" in NOT_DECLARED:
                continue
            assert f"{key}.{f.name}" in declared, f"dvc.yaml {name} does not declare {key}.{f.name}"


def _stage(*args: str, script: str = "synth_scenes") -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, str(REPO / "pipeline" / f"{script}.py"), *args],
        cwd=REPO, capture_output=True, text=True, timeout=120,
    )


def test_stage_rejects_unknown_override_with_one_line_and_exit_2(tmp_path):
    res = _stage("scene.n_trian=10", f"paths.data={tmp_path}/d", f"paths.reports={tmp_path}/r")
    assert res.returncode == 2
    assert "scene.n_trian" in res.stderr
    assert "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert list(tmp_path.iterdir()) == []


def test_stage_rejects_mistyped_value_with_exit_2(tmp_path):
    res = _stage("scene.n_train=many", f"paths.data={tmp_path}/d", f"paths.reports={tmp_path}/r")
    assert res.returncode == 2, res.stderr
    assert "scene.n_train" in res.stderr
    assert "Traceback" not in res.stderr
    assert not (tmp_path / "d").exists()


def test_a_group_switch_keeps_the_composed_profile_in_its_advice():
    from _stage import check_overrides  # pipeline/_stage.py

    from brrt.errors import BrrtInputError

    with pytest.raises(BrrtInputError) as exc:
        check_overrides(["finetune=heatmap"], {"profile_name": "tiny", "finetune": {}}, REPO / "conf")
    assert "compose_params.py finetune=heatmap profile=tiny`" in str(exc.value)
    assert "dvc exp run -S finetune=heatmap -S profile=tiny`" in str(exc.value)
    check_overrides(["finetune.epochs=3", "seed=1", "paths.data=/tmp/x"],
                    {"finetune": {"epochs": 1}, "seed": 0, "paths": {"data": "d"}}, REPO / "conf")  # fmt: skip


@pytest.mark.parametrize("arg, says", [
    ("~finetune.epochs", "'~finetune.epochs' deletes the config key 'finetune.epochs'"),
    ("~finetune.epochs=3", "'~finetune.epochs=3' deletes the config key 'finetune.epochs'"),
    ("~finetune", "'~finetune' deletes the config key 'finetune'"),
    ("+finetune.epocs=3", "unknown config key 'finetune.epocs'"),
    ("++finetune.epocs=3", "unknown config key 'finetune.epocs'"),
    ("+finetune.epochs=3", "'+finetune.epochs=3' adds the config key 'finetune.epochs', which is already set: set it "
                           "instead (`finetune.epochs=3`)"),
    ("+finetune=heatmap", "switches the config group 'finetune'"),
])
def test_overrides_may_not_delete_or_add_keys(arg, says):
    from _stage import check_overrides  # pipeline/_stage.py

    from brrt.errors import BrrtInputError

    params = {"finetune": {"epochs": 1}, "profile_name": "default"}
    with pytest.raises(BrrtInputError) as exc:
        check_overrides([arg], params, REPO / "conf")
    assert says in str(exc.value)
    check_overrides(["++finetune.epochs=3", "hydra.verbose=true", "+hydra/sweeper=basic"], params,
                    REPO / "conf")  # a known key, and Hydra's own  # fmt: skip


def _check_params(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO / "pipeline" / "check_params.py"), *args],
                          capture_output=True, text=True, timeout=120)  # fmt: skip


def test_check_params_refuses_a_bad_value_in_one_line_and_writes_nothing(tmp_path):
    cfg = compose("profile=tiny", tmp_path=tmp_path)
    cfg["evaluate"]["n_seeds"] = -1
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(cfg))
    res = _check_params("--params", str(tmp_path / "bad.yaml"), "--out", str(tmp_path / "out.json"))
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip() == ("error: config key 'evaluate.n_seeds': must be >= 1, got -1 (in bad.yaml; no stage "
                                  "was run)")  # fmt: skip
    assert not (tmp_path / "out.json").exists()
    del cfg["scene"]
    (tmp_path / "bad.yaml").write_text(yaml.safe_dump(cfg))
    res = _check_params("--params", str(tmp_path / "bad.yaml"), "--out", str(tmp_path / "out.json"))
    assert res.returncode == 2 and "config section 'scene' is missing" in res.stderr, res.stderr


def test_check_params_output_does_not_change_with_the_values(tmp_path):
    """Its output is every stage's dependency: if it moved with the values, any change would re-run every stage."""
    outs = []
    for i, overrides in enumerate((["profile=tiny"], ["profile=default", "evaluate.n_seeds=2"])):
        (tmp_path / f"c{i}").mkdir()
        cfg = compose(*overrides, tmp_path=tmp_path / f"c{i}")
        (tmp_path / f"p{i}.yaml").write_text(yaml.safe_dump(cfg))
        res = _check_params("--params", str(tmp_path / f"p{i}.yaml"), "--out", str(tmp_path / f"o{i}.json"))
        assert res.returncode == 0, res.stderr
        outs.append((tmp_path / f"o{i}.json").read_bytes())
    assert outs[0] == outs[1] and json.loads(outs[0]) == {"params.yaml": "checked"}


def test_every_stage_waits_for_check_params():
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    check = stages.pop("check_params")
    assert check["params"] == [{"params.yaml": None}]  # the whole file: any change runs it first
    assert check["outs"] == ["data/params_check.json"]
    for name, st in stages.items():
        assert "data/params_check.json" in st["deps"], name


@pytest.mark.parametrize("robot", ["ur5", "abb_irb1410"])
def test_cli_robot_defaults_match_conf(tmp_path, robot):
    from brrt.settings import ROBOT_DEFAULTS

    cfg = compose(f"robot={robot}", tmp_path=tmp_path)
    table = ROBOT_DEFAULTS[robot]
    for section in ("robot", "grid", "octree"):
        assert cfg[section] == table[section], section
    base = compose("robot=ur5", tmp_path=tmp_path)["sensor"]
    assert cfg["sensor"] == {**base, **table["sensor"]}


def _compose_script(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(REPO / "pipeline" / "compose_params.py"), *args],
                          capture_output=True, text=True, timeout=120)  # fmt: skip


@pytest.mark.parametrize("override, says", [
    ("scene.n_trian=5", "compose_params.py: error: Could not override 'scene.n_trian'."),
    ("profile=tny", "compose_params.py: error: In 'config': Could not find 'profile/tny'"),
    ("scene.n_train=abc", "config key 'scene.n_train': expected an integer, got 'abc'"),
    ("evaluate.n_seeds=-1", "config key 'evaluate.n_seeds': must be >= 1, got -1"),
    ("label_expert.p_goal=2", "config key 'label_expert.p_goal': must be in [0, 1], got 2"),
    ("workers=0", "config key 'workers' must be an integer >= 1, got 0"),
])
def test_compose_refuses_a_bad_key_or_value_in_one_line_and_writes_nothing(tmp_path, override, says):
    out = tmp_path / "params.yaml"
    out.write_text("as it was\n")
    res = _compose_script("profile=tiny", override, "--output", str(out))
    assert res.returncode == 2 and says in res.stderr and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert out.read_text() == "as it was\n" and [p.name for p in tmp_path.iterdir()] == ["params.yaml"]


def test_compose_writes_what_dvc_composes_with_the_usual_permissions(tmp_path):
    import os
    import stat

    out = tmp_path / "params.yaml"
    res = _compose_script("profile=tiny", "--output", str(out))
    assert res.returncode == 0, res.stderr
    (tmp_path / "c").mkdir()
    assert yaml.safe_load(out.read_text()) == compose("profile=tiny", tmp_path=tmp_path / "c")
    mask = os.umask(0)
    os.umask(mask)
    assert stat.S_IMODE(out.stat().st_mode) == 0o666 & ~mask  # not a temporary file's 0600
    assert _compose_script("profile=tiny", "--check", "--output", str(out)).returncode == 0


@pytest.mark.parametrize("change, says", [
    (lambda c: c["robot"].update(name="ur6"), "config key 'robot.name': unknown robot 'ur6'"),
    (lambda c: c["finetune"].update(device="cuda"), "config key 'finetune.device': device 'cuda' requested but CUDA"),
    (lambda c: c["pretrain"].update(device="cuda:0"), "config key 'pretrain.device': device 'cuda:0' requested"),
    (lambda c: c.pop("evaluate"), "'evaluate'"),
])  # fmt: skip
def test_check_params_refuses_what_a_stage_would_refuse_after_its_outputs_are_gone(tmp_path, monkeypatch, change,
                                                                                     says):
    """Not only the settings classes: the robot every stage loads, a device without CUDA, a missing section."""
    import torch
    from check_params import validate  # pipeline/check_params.py

    from brrt.errors import BrrtInputError

    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    cfg = compose("profile=tiny", tmp_path=tmp_path)
    validate(cfg)
    change(cfg)
    with pytest.raises((BrrtInputError, KeyError)) as exc:
        validate(cfg)
    assert says in str(exc.value)
