"""benchmarks/bench_planners.py: each OMPL worker's warm-up is untimed, never a run, and keeps its runs seeded."""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
import types
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_planners.py"


def test_the_warm_up_solves_are_listed_in_meta_and_not_among_the_runs(benchmark_module, tmp_path):
    bench = benchmark_module("bench_planners")
    assert bench.main(["--quick", "--seeds", "1", "--time-limit", "2", "--out", str(tmp_path)]) == 0
    rep = json.loads((tmp_path / "bench_planners.json").read_text())
    wu = rep["meta"]["warm_up"]
    first = next(iter(rep["cases"]))
    assert wu["time_limit_s"] == bench.WARM_UP_S and wu["case"] == first == "wall_with_hole"
    assert [w["planner"] for w in wu["runs"]] == list(bench.OMPL_CONFIGS) == wu["planners"]
    assert all(w["case"] == first and w["seed"] == 0 for w in wu["runs"])
    assert wu["solved"] == sum(w["solved"] for w in wu["runs"])
    for name, per in rep["results"].items():  # one seed: one run per problem and planner, the first's too
        assert {p: s["n"] for p, s in per.items()} == {p: 1 for p in rep["meta"]["planners"]}, name
    assert "untimed and discarded" in (tmp_path / "bench_planners.md").read_text()


class _Exited(Exception):
    pass


def test_each_warm_up_solve_gets_the_warm_up_limit_and_each_run_the_time_limit(benchmark_module, tmp_path,
                                                                             monkeypatch, capsys):
    """Which limit each OMPL solve is given, captured (not timed): the warm-up's own, then --time-limit's."""
    bench = benchmark_module("bench_planners")
    from brrt.evaluation import ompl_baseline

    cases = dict(list(bench.build_cases(1, 1).items())[:2])
    cases_file = tmp_path / "cases.pkl"
    cases_file.write_bytes(pickle.dumps(cases))
    limits, seeds = [], []

    def solve(problem, checker, st):
        limits.append(st.time_limit_s)
        return types.SimpleNamespace(solved=True, planning_time_s=0.0, tree_size=1, path_length=1.0,
                                     collision_checks=0)  # fmt: skip

    def _exit(code):
        raise _Exited(code)

    monkeypatch.setattr(ompl_baseline, "ompl_solve", solve)
    monkeypatch.setattr(ompl_baseline, "set_seed_once", seeds.append)  # OMPL's RNG is process-global
    monkeypatch.setattr(bench, "os", types.SimpleNamespace(_exit=_exit))
    with pytest.raises(_Exited, match="^0$"):
        bench.worker(3, 7.0, str(cases_file), 0.25)
    n = len(bench.OMPL_CONFIGS)
    assert seeds == [4] and limits == [0.25] * n + [7.0] * n * len(cases)
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    first = next(iter(cases))
    assert [r["warm_up"]["case"] for r in rows[:n]] == [first] * n and not any("warm_up" in r for r in rows[n:])
    assert len(rows) == n + n * len(cases)


def _worker_runs(cases_file: Path, warm_up: float) -> tuple[list[dict], list[tuple]]:
    res = subprocess.run([sys.executable, str(SCRIPT), "--worker", "--seed", "0", "--time-limit", "10",
                          "--cases-file", str(cases_file), "--warm-up", str(warm_up)],
                         capture_output=True, text=True, check=True)  # fmt: skip
    rows = [json.loads(line) for line in res.stdout.splitlines() if line.startswith("{")]
    runs = [(r["case"], r["planner"], r["tree_size"], r["collision_checks"], r["path_length"])
            for r in rows if "warm_up" not in r]  # fmt: skip
    return [r["warm_up"] for r in rows if "warm_up" in r], runs


def test_the_warm_up_takes_a_fixed_share_of_the_seeded_stream(benchmark_module, tmp_path):
    """The timed runs' trees do not depend on whether the warm-up solved (a 10 us limit or a 1 s one), so they
    stay deterministic per seed; they are not those without a warm-up (the docstring's stream shift)."""
    bench = benchmark_module("bench_planners")
    cases = {n: c for n, c in bench.build_cases(1, 1).items() if c["family"] != "synthetic"}  # quick problems
    cases_file = tmp_path / "cases.pkl"
    cases_file.write_bytes(pickle.dumps(cases))
    short_w, short = _worker_runs(cases_file, 1e-5)
    long_w, long = _worker_runs(cases_file, 1.0)
    none_w, none = _worker_runs(cases_file, 0)
    assert len(short_w) == len(long_w) == len(bench.OMPL_CONFIGS) and none_w == []
    assert not any(w["solved"] for w in short_w) and all(w["solved"] for w in long_w)
    assert len(short) == len(cases) * len(bench.OMPL_CONFIGS)
    assert all(path is not None for *_, path in short)  # solved within the limit: the trees are the stream's
    assert short == long
    assert [r[2] for r in none] != [r[2] for r in short]


@pytest.mark.parametrize("value", ["-1", "nan"])
def test_refuses_a_bad_warm_up(benchmark_module, value, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        benchmark_module("bench_planners").main(["--warm-up", value, "--quick", "--out", str(tmp_path)])
    assert exc.value.code == 2
    assert f"--warm-up must be 0 or a positive number of seconds, got {float(value)}" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_an_out_that_is_a_file_is_refused_before_any_run(benchmark_module, tmp_path, capsys):
    f = tmp_path / "report.json"
    f.write_text("kept")
    with pytest.raises(SystemExit) as exc:
        benchmark_module("bench_planners").main(["--quick", "--out", str(f)])
    assert exc.value.code == 2 and f"--out {f}: is a file" in capsys.readouterr().err
    assert f.read_text() == "kept"
