"""benchmarks/_portable.py: the study benchmarks take the stages' AVX2 kernels; the timing benchmarks stay native."""

from __future__ import annotations

import ast
import os
import platform
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from _stage import NATIVE_SWITCH, PORTABLE_NUMERICS

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
STUDIES = sorted([*BENCH.glob("finetune_*.py"), *BENCH.glob("label_*.py"), BENCH / "dense_failures.py",
                  BENCH / "unknown_world.py"])  # fmt: skip
TIMINGS = sorted(BENCH.glob("bench_*.py"))
X86 = platform.machine().lower() in ("x86_64", "amd64")


def _main_guard_calls(path: Path) -> list[str]:
    """The calls in the script's ``if __name__ == "__main__":`` block, in order (``_portable.ensure``, ``main``)."""
    for node in ast.parse(path.read_text(encoding="utf-8")).body:
        if isinstance(node, ast.If) and "__main__" in ast.unparse(node.test):
            return [ast.unparse(c.func) for c in ast.walk(node) if isinstance(c, ast.Call)]
    return []


@pytest.mark.parametrize("path", STUDIES, ids=lambda p: p.stem)
def test_a_study_sets_the_switches_before_its_main(path):
    calls = _main_guard_calls(path)
    assert "_portable.ensure" in calls and "main" in calls, calls
    assert calls.index("_portable.ensure") < calls.index("main")


@pytest.mark.parametrize("path", TIMINGS, ids=lambda p: p.stem)
def test_a_timing_benchmark_stays_native(path):
    assert "_portable.ensure" not in _main_guard_calls(path)


def _clean_env(**extra: str) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in PORTABLE_NUMERICS and k != NATIVE_SWITCH}
    env.update(extra)
    return env


@pytest.mark.skipif(not X86, reason="the switches are x86-64's")
def test_ensure_reruns_a_script_that_loaded_numpy_with_the_switches(tmp_path):
    script = tmp_path / "study.py"
    script.write_text(textwrap.dedent(f"""
        import os, sys
        sys.path.insert(0, {str(BENCH)!r})
        import numpy
        print("run", os.environ.get("ATEN_CPU_CAPABILITY"), flush=True)
        import _portable
        _portable.ensure()
        print("done", os.environ["NPY_DISABLE_CPU_FEATURES"], flush=True)
    """))
    out = subprocess.run([sys.executable, str(script)], env=_clean_env(), capture_output=True, text=True, timeout=120,
                         check=True).stdout.splitlines()  # fmt: skip
    assert out == ["run None", "run avx2", f"done {PORTABLE_NUMERICS['NPY_DISABLE_CPU_FEATURES']}"]


@pytest.mark.skipif(not X86, reason="the switches are x86-64's")
def test_a_study_rerun_keeps_its_command_line(tmp_path):
    """--help after the re-run: the arguments came through, and the script ran its main once."""
    res = subprocess.run([sys.executable, str(BENCH / "label_noise.py"), "--help"], env=_clean_env(), cwd=tmp_path,
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert res.stdout.count("usage:") == 1
