"""Config composition, typed settings and the stage wrapper's handling of bad keys."""

from __future__ import annotations

import dataclasses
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


def test_stage_rejects_unknown_override_with_one_line_and_exit_2():
    res = _stage("scene.n_trian=10")
    assert res.returncode == 2
    assert "scene.n_trian" in res.stderr
    assert "Traceback" not in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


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
