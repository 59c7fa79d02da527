"""benchmarks/_portable.py: the study benchmarks take the stages' AVX2 kernels; the timing benchmarks stay native."""

from __future__ import annotations

import ast
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from brrt.numerics import PORTABLE_NUMERICS
from tests.conftest import X86_64, env_without_numerics_switches

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
STUDIES = sorted([*BENCH.glob("finetune_*.py"), *BENCH.glob("label_*.py"), BENCH / "dense_failures.py",
                  BENCH / "unknown_world.py"])  # fmt: skip
TIMINGS = sorted(BENCH.glob("bench_*.py"))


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


@pytest.mark.skipif(not X86_64, reason="the switches are x86-64's")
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
    out = subprocess.run([sys.executable, str(script)], env=env_without_numerics_switches(), capture_output=True,
                         text=True, timeout=120, check=True).stdout.splitlines()
    assert out == ["run None", "run avx2", f"done {PORTABLE_NUMERICS['NPY_DISABLE_CPU_FEATURES']}"]


@pytest.mark.skipif(not X86_64, reason="the switches are x86-64's")
def test_a_study_rerun_keeps_its_command_line(tmp_path):
    """--help after the re-run: the arguments came through, and the script ran its main once."""
    res = subprocess.run([sys.executable, str(BENCH / "label_noise.py"), "--help"], env=env_without_numerics_switches(),
                         cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert res.stdout.count("usage:") == 1


@pytest.mark.parametrize("path", STUDIES, ids=lambda p: p.stem)
def test_a_study_reports_bad_input_in_one_line(path):
    assert "_portable.one_line_errors" in _main_guard_calls(path)


def test_one_line_errors_turns_missing_data_and_bad_input_into_exit_2(benchmark_module, capsys):
    from brrt.errors import BrrtInputError

    portable = benchmark_module("_portable")
    for exc, needle in ((FileNotFoundError(2, "No such file", "/nope/labels/meta.json"), "/nope/labels/meta.json"),
                        (BrrtInputError("--seeds: at least 1"), "--seeds: at least 1")):  # fmt: skip
        with pytest.raises(SystemExit) as stop:
            with portable.one_line_errors():
                raise exc
        err = capsys.readouterr().err
        assert stop.value.code == 2 and needle in err and len(err.strip().splitlines()) == 1
    with pytest.raises(ValueError):  # anything else is a bug: its traceback stays
        with portable.one_line_errors():
            raise ValueError("a bug")


def test_a_study_without_its_data_says_so_in_one_line(tmp_path):
    res = subprocess.run([sys.executable, str(BENCH / "label_noise.py"), "--data", str(tmp_path / "none")],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert res.returncode == 2 and "not found" in res.stderr and "Traceback" not in res.stderr, res.stderr


def test_a_study_with_a_malformed_output_says_so_in_one_line(tmp_path):
    meta = tmp_path / "labels" / "train" / "meta.json"
    meta.parent.mkdir(parents=True)
    meta.write_text("{\"settings\": ", encoding="utf-8")
    res = subprocess.run([sys.executable, str(BENCH / "label_noise.py"), "--data", str(tmp_path)],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr
    last = res.stderr.strip().splitlines()[-1]
    assert last.startswith(f"label_noise.py: error: {meta}: not valid JSON (")
    assert last.endswith("; make run writes it again")


def test_read_output_names_a_missing_output_and_a_missing_key(benchmark_module, tmp_path):
    from brrt.errors import BrrtInputError

    read_output = benchmark_module("_portable").read_output
    path = tmp_path / "problems.json"
    with pytest.raises(BrrtInputError) as info:
        read_output(path)
    assert str(info.value) == f"{path}: not found (the pipeline's outputs: make run)"
    path.write_text('{"eval": []}', encoding="utf-8")
    assert read_output(path) == read_output(path, "eval") == {"eval": []}
    for text in ('{"eval": []}', "[]"):
        path.write_text(text, encoding="utf-8")
        with pytest.raises(BrrtInputError) as info:
            read_output(path, "train", remedy="delete it")
        assert str(info.value) == f"{path}: expected an object with 'train'; delete it"


def test_problems_by_id_checks_the_problems_and_names_an_id_the_labels_have_and_they_lack(benchmark_module, tmp_path):
    import json

    from brrt.errors import BrrtInputError

    problems_by_id = benchmark_module("_portable").problems_by_id
    synth = tmp_path / "synth_scenes"
    synth.mkdir()
    path = synth / "problems.json"
    point = [0.1, 0.2, 0.3]
    rows = [{"id": f"p{i}", "family": "clutter", "scene": "s0", "start": point, "goal": point} for i in range(3)]
    path.write_text(json.dumps({"train": rows, "eval": []}), encoding="utf-8")
    got = problems_by_id(tmp_path, ["p2", "p0"])
    assert list(got) == ["p2", "p0"] and got["p0"] is not got["p2"] and got["p2"]["id"] == "p2"
    with pytest.raises(BrrtInputError) as info:
        problems_by_id(tmp_path, ["p1", "q9", "q8"])
    assert str(info.value) == (f"{path} lacks 2 of the labels' train problems ('q9' first); "
                               "re-run `dvc repro label_expert`")  # fmt: skip
    with pytest.raises(BrrtInputError, match=r"lacks 1 of the labels' eval problems \('p0' first\)"):
        problems_by_id(tmp_path, ["p0"], split="eval")
    rows[1]["goal"] = [0.0, None, 0.0]  # a malformed problem: read_problems' message, not a TypeError later
    path.write_text(json.dumps({"train": rows}), encoding="utf-8")
    with pytest.raises(BrrtInputError, match=r"train problem 1 .*goal.*; re-run synth_scenes$"):
        problems_by_id(tmp_path, ["p0"])


def _calls(path: Path) -> list[ast.Call]:
    return [n for n in ast.walk(ast.parse(path.read_text(encoding="utf-8"))) if isinstance(n, ast.Call)]


@pytest.mark.parametrize("path", STUDIES, ids=lambda p: p.stem)
def test_a_study_writes_its_reports_and_figures_atomically(path):
    """A study killed mid-write would truncate the committed report or figure it replaces."""
    plain = [ast.unparse(c)[:80] for c in _calls(path) if isinstance(c.func, ast.Attribute)
             and c.func.attr in ("write_text", "write_bytes") or ast.unparse(c.func) == "fig.savefig"
             and not any(isinstance(a, ast.Name) and a.id == "buf" for a in c.args)]  # fmt: skip
    assert not plain, f"{path.name}: write through brrt.atomic / _portable.save_figure: {plain}"


@pytest.mark.parametrize("path", [*STUDIES, *TIMINGS], ids=lambda p: p.stem)
def test_every_benchmark_option_has_help(path):
    bare = [ast.unparse(c.args[0]) for c in _calls(path) if isinstance(c.func, ast.Attribute)
            and c.func.attr == "add_argument" and "help" not in {k.arg for k in c.keywords}]  # fmt: skip
    assert not bare, f"{path.name}: options without help: {bare}"


def test_option_types_name_what_was_wrong(benchmark_module):
    import argparse

    portable = benchmark_module("_portable")
    one = portable.at_least(1)
    assert one("3") == 3 and portable.at_least(0)("0") == 0 and portable.positive("0.5") == 0.5
    unit, nonneg = portable.in_range(0.0, 1.0), portable.in_range(0.0)
    assert unit("0") == 0.0 and unit("1") == 1.0 and nonneg("0") == 0.0 and nonneg("1e3") == 1000.0
    for parse, text, says in ((one, "0", "must be >= 1, got 0"), (one, "two", "an integer >= 1, got 'two'"),
                              (unit, "1.5", r"must be a finite number in \[0, 1\], got '1.5'"),
                              (unit, "nan", r"in \[0, 1\], got 'nan'"), (unit, "x", "a number, got 'x'"),
                              (nonneg, "-0.1", "must be a finite number >= 0, got '-0.1'"),
                              (nonneg, "inf", "must be a finite number >= 0, got 'inf'"),
                              (portable.positive, "0", "must be a finite number > 0, got '0'"),
                              (portable.positive, "nan", "must be a finite number > 0, got 'nan'"),
                              (portable.positive, "x", "a number > 0, got 'x'")):  # fmt: skip
        with pytest.raises(argparse.ArgumentTypeError, match=says):
            parse(text)


@pytest.mark.parametrize("script, args, says", [
    ("label_shortcut", ["--seeds", "0"], "argument --seeds: must be >= 1, got 0"),
    ("finetune_views", ["--workers", "0"], "argument --workers: must be >= 1, got 0"),
    ("finetune_views", ["--grids", "primary,nope"],
     "--grids: a comma-separated list of primary, all, both, got 'primary,nope'"),
    ("unknown_world", ["--time-limit", "-1"], "argument --time-limit: must be a finite number > 0, got '-1'"),
    ("finetune_modes", ["--lambdas", ""], "--lambdas: at least one value"),
    ("finetune_modes", ["--lambdas", "0.1,nan"], "--lambdas: finite weights >= 0, got '0.1,nan'"),
])  # fmt: skip
def test_a_bad_option_is_named_in_one_line_with_exit_2(tmp_path, script, args, says):
    res = subprocess.run([sys.executable, str(BENCH / f"{script}.py"), *args, "--out", str(tmp_path / "out")],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert res.returncode == 2, res.stderr
    assert says in res.stderr and "Traceback" not in res.stderr, res.stderr
    assert not (tmp_path / "out").exists()


def test_a_study_takes_the_tool_radius_its_labels_were_made_with(benchmark_module, tmp_path):
    from types import SimpleNamespace

    from brrt.errors import BrrtInputError

    portable = benchmark_module("_portable")
    assert portable.labels_tool_radius(SimpleNamespace(meta={"tool_radius": 0.06}), tmp_path) == 0.06
    for meta, says in (({}, "no tool_radius in the labels' metadata"), ({"tool_radius": -1}, "not a radius"),
                       ({"tool_radius": float("nan")}, "not a radius")):
        with pytest.raises(BrrtInputError, match=says):
            portable.labels_tool_radius(SimpleNamespace(meta=meta), tmp_path)
