"""brrt.numerics, as pipeline/_stage.py uses it: the AVX2 switches, set once, the process re-run with them."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from brrt.numerics import (
    NATIVE_SWITCH,
    NUMERICS_SWITCHES,
    PORTABLE_NUMERICS,
    is_x86_64,
    numerics_switches,
    portable_numerics,
)
from tests.conftest import X86_64, env_without_numerics_switches

PIPELINE = Path(__file__).resolve().parents[2] / "pipeline"


def test_all_switches_are_set_on_x86_64_when_none_is():
    assert portable_numerics({}, machine="x86_64") == PORTABLE_NUMERICS
    assert portable_numerics({}, machine="AMD64") == PORTABLE_NUMERICS


def test_a_switch_the_user_set_is_kept():
    missing = portable_numerics({"OPENBLAS_CORETYPE": "SkylakeX"}, machine="x86_64")
    assert "OPENBLAS_CORETYPE" not in missing
    assert set(missing) == set(PORTABLE_NUMERICS) - {"OPENBLAS_CORETYPE"}


@pytest.mark.parametrize("value, opted_out", [("1", True), ("yes", True), ("0", False), ("", False)])
def test_brrt_native_simd_opts_out(value, opted_out):
    missing = portable_numerics({NATIVE_SWITCH: value}, machine="x86_64")
    assert missing == ({} if opted_out else PORTABLE_NUMERICS)


def test_nothing_is_set_off_x86_64():
    assert portable_numerics({}, machine="aarch64") == {}


def test_the_switches_in_force_name_every_switch_and_unset_ones_as_none():
    env = {"OPENBLAS_CORETYPE": "SkylakeX", NATIVE_SWITCH: "1", "UNRELATED": "x"}
    got = numerics_switches(env)
    assert set(got) == {*PORTABLE_NUMERICS, NATIVE_SWITCH} == set(NUMERICS_SWITCHES)
    assert got["OPENBLAS_CORETYPE"] == "SkylakeX" and got[NATIVE_SWITCH] == "1"
    assert all(got[k] is None for k in PORTABLE_NUMERICS if k != "OPENBLAS_CORETYPE")
    assert numerics_switches({**env, "UNRELATED": "y"}) == got and numerics_switches({}) != got


def test_x86_64_is_named_as_linux_and_windows_name_it():
    assert is_x86_64("x86_64") and is_x86_64("AMD64")
    assert not is_x86_64("aarch64") and not is_x86_64("arm64") and not is_x86_64("i686")


# numpy first, as the stage scripts import it (through brrt) before _stage's stage_main runs
SCRIPT = textwrap.dedent(
    """
    import os, sys
    sys.path.insert(0, {pipeline!r})
    import numpy
    print("run", os.getpid(), os.environ.get("NPY_DISABLE_CPU_FEATURES"), flush=True)
    from _stage import ensure_portable_numerics
    ensure_portable_numerics()
    from numpy._core._multiarray_umath import __cpu_features__
    print("numpy", __cpu_features__.get("X86_V4"), __cpu_features__.get("AVX512_ICL"), flush=True)
    import torch
    print("torch", torch.backends.cpu.get_cpu_capability(), flush=True)
    """
)


@pytest.mark.skipif(not X86_64, reason="the switches are x86-64's")
def test_a_process_that_loaded_numpy_first_runs_again_with_the_switches(tmp_path):
    script = tmp_path / "stage.py"
    script.write_text(SCRIPT.format(pipeline=str(PIPELINE)))
    out = subprocess.run([sys.executable, str(script)], env=env_without_numerics_switches(), capture_output=True,
                         text=True, timeout=120, check=True).stdout.splitlines()
    runs = [line.split(" ", 2) for line in out if line.startswith("run ")]
    assert [r[2] for r in runs] == ["None", PORTABLE_NUMERICS["NPY_DISABLE_CPU_FEATURES"]]
    assert runs[0][1] == runs[1][1]  # os.execv: the same process (DVC and a shell wait on that pid)
    assert "numpy False False" in out  # NumPy's AVX-512 loops are off, on a machine that has them too
    assert any(line in ("torch AVX2", "torch DEFAULT") for line in out), out


@pytest.mark.skipif(not X86_64, reason="the switches are x86-64's")
def test_opted_out_the_process_runs_once_and_keeps_the_machines_own(tmp_path):
    script = tmp_path / "stage.py"
    script.write_text(SCRIPT.format(pipeline=str(PIPELINE)))
    env = env_without_numerics_switches(**{NATIVE_SWITCH: "1"})
    out = subprocess.run([sys.executable, str(script)], env=env, capture_output=True, text=True, timeout=120,
                         check=True).stdout.splitlines()
    runs = [line for line in out if line.startswith("run ")]
    assert len(runs) == 1 and runs[0].endswith(" None")


def test_the_switch_module_loads_no_numerics_library():
    # a script calls it before NumPy or PyTorch loads, so the switches apply without a re-run
    code = "import sys, brrt.numerics; print(sorted(m for m in ('numpy', 'scipy', 'torch') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "[]"
