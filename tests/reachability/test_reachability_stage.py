"""The reachability stage on a coarse config, into tmp_path."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from brrt.errors import ConfigError
from brrt.reachability import load_reach_map
from pipeline.reachability import run

REPO = Path(__file__).resolve().parents[2]


def _cfg(tiny_cfg: dict, **overrides) -> dict:
    cfg = json.loads(json.dumps(tiny_cfg))
    cfg["reachability"].update(resolution=0.2, **overrides)
    cfg["workers"] = 1
    return cfg


def test_stage_writes_its_outputs(tiny_cfg, tmp_path):
    cfg = _cfg(tiny_cfg)
    run(cfg, tmp_path)
    data, reports = Path(cfg["paths"]["data"]), Path(cfg["paths"]["reports"])
    m = load_reach_map(data / "reachability" / "reach_map.npz")
    rep = json.loads((reports / "reachability.json").read_text())
    assert rep["robot"] == cfg["robot"]["name"] == m.robot
    assert rep["resolution"] == 0.2 == m.resolution
    assert rep["n_reachable"] == m.n_reachable > 50
    assert rep["n_voxels"] == int(np.prod(m.shape)) > rep["n_candidates"] >= rep["n_reachable"]
    assert rep["reachable_volume_m3"] == pytest.approx(m.volume_m3, abs=1e-6)
    assert rep["ik_success_rate"] == pytest.approx(rep["n_reachable"] / rep["n_candidates"], abs=1e-6)
    assert rep["time_s"] > 0
    for name in ("rear.png", "bottom.png"):
        assert (reports / "figures" / "reachability" / name).read_bytes()[:4] == b"\x89PNG"
    first = (data / "reachability" / "reach_map.npz").read_bytes()
    run(cfg, tmp_path)  # same config, same map bytes
    assert (data / "reachability" / "reach_map.npz").read_bytes() == first


def test_an_empty_reach_map_is_an_error_not_an_output(tiny_cfg, tmp_path):
    """One IK iteration reaches no voxel: every later stage would fail on an empty sampling domain."""
    with pytest.raises(ConfigError, match=r"none of the \d+ candidate voxels is reachable .*reachability.max_iter 1"):
        run(_cfg(tiny_cfg, max_iter=1), tmp_path)
    assert not (tmp_path / tiny_cfg["paths"]["data"] / "reachability" / "reach_map.npz").exists()


def test_stage_rejects_unknown_keys(tiny_cfg):
    cfg = _cfg(tiny_cfg)
    cfg["reachability"]["voxel"] = 0.1
    with pytest.raises(ConfigError, match="reachability.voxel"):
        run(cfg, Path("/nonexistent"))
    del cfg["reachability"]
    with pytest.raises(ConfigError, match="'reachability' is missing"):
        run(cfg, Path("/nonexistent"))


def test_default_config_matches_the_settings_defaults():
    from dataclasses import asdict

    from brrt.reachability import ReachSettings

    conf = yaml.safe_load((REPO / "conf" / "reachability" / "default.yaml").read_text())
    assert conf == asdict(ReachSettings())
