"""The synth_scenes stage end to end, into tmp_path."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

import synth_scenes
from brrt.geometry.octree import parse_octree
from brrt.geometry.scene_io import load_scene, read_point_cloud
from brrt.geometry.voxel_grid import load_grid
from brrt.planning.collision import SceneChecker
from brrt.scenes.problems import Problem


def _digest(root: Path) -> dict[str, str]:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def _small(cfg: dict, tmp: Path, name: str, workers: int) -> dict:
    cfg = json.loads(json.dumps(cfg))
    cfg["scene"].update(n_train=4, n_eval_per_family=1, problems_per_scene=2,
                        train_families=["narrow_circular", "random_clutter"])
    cfg["paths"] = {"data": str(tmp / name / "data"), "reports": str(tmp / name / "reports")}
    cfg["workers"] = workers
    return cfg


def _check_dataset(cfg: dict) -> None:
    data = Path(cfg["paths"]["data"]) / "synth_scenes"
    problems = json.loads((data / "problems.json").read_text())
    n_eval = cfg["scene"]["n_eval_per_family"] * len(cfg["scene"]["families"])
    assert len(problems["train"]) == cfg["scene"]["n_train"]
    assert len(problems["eval"]) == n_eval
    train_scenes = {p["scene"] for p in problems["train"]}
    eval_scenes = {p["scene"] for p in problems["eval"]}
    assert not train_scenes & eval_scenes
    assert {p["family"] for p in problems["eval"]} == set(cfg["scene"]["families"])
    radius = cfg["robot"]["tool_radius"]
    for split in ("train", "eval"):
        for d in problems[split]:
            p = Problem.from_dict({k: v for k, v in d.items() if k != "scene"})
            sdir = data / "scenes" / d["scene"]
            checker = SceneChecker(load_scene(sdir / "scene.json"), radius)
            ends = np.array([p.start, p.goal])
            assert checker.points_free(ends).all(), f"{p.id}: an endpoint is in collision"
            assert not checker.segment_free(ends[0], ends[1]), f"{p.id}: trivial problem (straight line is free)"
    for sdir in sorted((data / "scenes").iterdir()):
        grid, spec = load_grid(sdir)
        assert grid.shape == (32, 32, 32) and grid.dtype == np.float32
        assert grid.min() >= -1 and grid.max() <= 1 and (grid > 0).any() and (grid < 0).any()
        assert spec.voxel_size == pytest.approx(cfg["grid"]["voxel_size"])
        points, colors = read_point_cloud(sdir / "cloud.ply")
        assert len(points) > 100 and colors is not None
        assert spec.contains(points).all()
        assert parse_octree(sdir / "octree.bt").size > 0
    # the manifest records the octree settings the scenes' octrees were made with (unknown_world's pipeline variant)
    manifest = json.loads((data / "manifest.json").read_text())
    assert manifest["octree"] == {"resolution": cfg["octree"]["resolution"], "unknown": cfg["octree"]["unknown"]}
    assert manifest["octree_resolution"] == cfg["octree"]["resolution"]
    report = json.loads((Path(cfg["paths"]["reports"]) / "scenes.json").read_text())
    for method in ("colour", "kinematic"):
        assert report["self_filter"][method]["recall"] > 0.95
    # the colour filter keeps scene points; the kinematic one also drops scene points within its padding of a
    # link (an obstacle touching the arm), so its precision is lower on small samples of cluttered scenes
    assert report["self_filter"]["colour"]["precision"] > 0.95
    assert report["self_filter"]["kinematic"]["precision"] > 0.7
    figures = Path(cfg["paths"]["reports"]) / "figures" / "synth_scenes"
    assert {p.name for p in figures.glob("*.png")} >= {f"{f}_grid.png" for f in cfg["scene"]["families"]}


@pytest.mark.slow  # the stage twice: 76 s on the slow machine of 2026-12-25, the fast suite's heaviest
def test_stage_is_deterministic_and_independent_of_workers(tiny_cfg, tmp_path):
    a = _small(tiny_cfg, tmp_path, "a", workers=1)
    b = _small(tiny_cfg, tmp_path, "b", workers=2)
    synth_scenes.run(a, Path(synth_scenes.__file__).parents[1])
    synth_scenes.run(b, Path(synth_scenes.__file__).parents[1])
    _check_dataset(a)
    da = _digest(Path(a["paths"]["data"]))
    db = _digest(Path(b["paths"]["data"]))
    assert da == db
    assert len(da) > 10


@pytest.mark.slow
def test_stage_on_the_tiny_profile(tiny_cfg):
    synth_scenes.run(tiny_cfg, Path(synth_scenes.__file__).parents[1])
    _check_dataset(tiny_cfg)


def test_settings_come_from_every_section_and_reject_unknown_keys(tiny_cfg):
    from brrt.config import ConfigError
    from brrt.synthesis import SynthSettings

    s = SynthSettings.from_config(tiny_cfg)
    assert s.seed == tiny_cfg["seed"]
    assert s.scene.n_train == tiny_cfg["scene"]["n_train"]
    assert s.robot.tool_radius == pytest.approx(tiny_cfg["robot"]["tool_radius"])
    assert s.grid.voxel_size == pytest.approx(tiny_cfg["grid"]["voxel_size"])
    assert s.octree.resolution == pytest.approx(tiny_cfg["octree"]["resolution"])
    bad = json.loads(json.dumps(tiny_cfg))
    bad["sensor"]["widht"] = 1
    with pytest.raises(ConfigError, match="sensor.widht"):
        SynthSettings.from_config(bad)


@pytest.mark.parametrize("key, value, needle", [
    ("seed", -1, "config key 'seed' must be an integer >= 0"),
    ("scene.eval_seed", -2, "config key 'scene.eval_seed' must be >= 0"),
    ("scene.families", [], "config key 'scene.families' is empty"),
    ("scene.train_families", [], "config key 'scene.train_families' is empty"),
])
def test_settings_that_would_crash_later_or_give_nothing_are_refused(tiny_cfg, key, value, needle):
    """A negative seed crashed in NumPy inside a worker, no train families in a division by zero, and no families
    gave a dataset without held-out problems that only `evaluate` noticed."""
    from brrt.config import ConfigError
    from brrt.synthesis import SynthSettings

    cfg = json.loads(json.dumps(tiny_cfg))
    *path, last = key.split(".")
    node = cfg
    for k in path:
        node = node[k]
    node[last] = value
    with pytest.raises(ConfigError, match=needle):
        SynthSettings.from_config(cfg)
