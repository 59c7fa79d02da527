"""benchmarks/bench_geodesic.py: times both kernels and finds their fields equal."""

from __future__ import annotations

import json

import pytest


def test_bench_times_both_kernels_and_compares_their_fields(benchmark_module, tmp_path):
    bench = benchmark_module("bench_geodesic")
    from brrt.learning import geodesic

    out = tmp_path / "bench.json"
    assert bench.main(["--random", "--problems", "2", "--repeats", "1", "--out", str(out)]) == 0
    rep = json.loads(out.read_text())
    assert rep["source"] == "random boxes" and rep["problems"] == 2
    assert rep["runs"]["scipy"]["scene_ms"] > 0 and rep["runs"]["scipy"]["problem_ms"] > 0
    assert geodesic._geodesiccore is not None, "brrt.learning._geodesiccore is not built: run make install"
    assert set(rep["runs"]) == {"native", "scipy"}
    assert rep["runs"]["scipy"]["max_abs_diff"] < 1e-6
    assert rep["speedup"] == pytest.approx(rep["runs"]["scipy"]["query_ms"] / rep["runs"]["native"]["query_ms"])


def test_bench_refuses_bad_counts(benchmark_module):
    bench = benchmark_module("bench_geodesic")
    with pytest.raises(SystemExit):
        bench.main(["--problems", "0"])
    with pytest.raises(SystemExit):
        bench.main(["--data", "/nonexistent/data"])  # a given --data must hold the labels, not fall back quietly
