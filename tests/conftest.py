"""Shared fixtures: the real config composed with the tiny profile, outputs under tmp_path."""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
import yaml

from brrt.numerics import NUMERICS_SWITCHES, is_x86_64

REPO = Path(__file__).resolve().parents[1]
if str(REPO / "pipeline") not in sys.path:  # the stage scripts import their sibling `_stage`
    sys.path.insert(0, str(REPO / "pipeline"))


X86_64 = is_x86_64()  # where the AVX2 switches apply


def env_without_numerics_switches(**extra: str) -> dict[str, str]:
    """This process's environment less ``brrt.numerics.NUMERICS_SWITCHES``, plus ``extra``: for a subprocess that
    must set the switches itself."""
    env = {k: v for k, v in os.environ.items() if k not in NUMERICS_SWITCHES}
    env.update(extra)
    return env


@pytest.fixture(scope="session")
def benchmark_module():
    """``load(name)``: the module ``benchmarks/<name>.py`` (the benchmarks are scripts, not a package)."""
    import importlib.util

    def load(name: str):
        spec = importlib.util.spec_from_file_location(name, REPO / "benchmarks" / f"{name}.py")
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        return mod

    return load


@pytest.fixture(scope="session")
def ur5():
    """The UR5 model, loaded once for the whole session (every test module shares it)."""
    from brrt.robots.catalog import load_robot

    return load_robot("ur5")


def compose(*overrides: str, tmp_path: Path) -> dict:
    """Compose conf/ exactly as DVC does (its own composer) and return a plain dict."""
    from dvc.utils.hydra import compose_and_dump

    out = tmp_path / "params.yaml"
    compose_and_dump(out, str(REPO / "conf"), None, "config", str(REPO), list(overrides))
    return yaml.safe_load(out.read_text())


@pytest.fixture
def tiny_cfg(tmp_path: Path) -> dict:
    """The tiny profile, with data/ and reports/ redirected into tmp_path."""
    cfg = compose("profile=tiny", tmp_path=tmp_path)
    cfg["paths"] = {"data": str(tmp_path / "data"), "reports": str(tmp_path / "reports")}
    return cfg
