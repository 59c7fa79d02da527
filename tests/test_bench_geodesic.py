"""benchmarks/bench_geodesic.py: times both kernels and finds their fields equal."""

from __future__ import annotations

import json

import numpy as np
import pytest


def test_bench_times_both_kernels_and_compares_their_fields(benchmark_module, tmp_path):
    bench = benchmark_module("bench_geodesic")
    out = tmp_path / "bench.json"
    assert bench.main(["--random", "--problems", "2", "--repeats", "1", "--out", str(out)]) == 0
    rep = json.loads(out.read_text())
    assert rep["source"] == "random boxes" and rep["problems"] == 2
    assert rep["runs"]["scipy"]["scene_ms"] > 0 and rep["runs"]["scipy"]["problem_ms"] > 0
    assert set(rep["runs"]) == {"native", "scipy"}
    assert rep["runs"]["scipy"]["max_abs_diff"] < 1e-6
    assert rep["speedup"] == pytest.approx(rep["runs"]["scipy"]["query_ms"] / rep["runs"]["native"]["query_ms"])
    assert rep["command"] == (".venv/bin/python benchmarks/bench_geodesic.py --random --problems 2 --repeats 1 "
                              f"--out {out}")


def test_query_ms_is_the_median_of_each_querys_total_not_the_sum_of_the_medians(benchmark_module, monkeypatch):
    bench = benchmark_module("bench_geodesic")
    from brrt.learning import geodesic

    parts = iter([(0.0, 10.0), (10.0, 0.0), (5.0, 6.0)])  # ms per query: scene part, problem part

    class Timed:  # GeodesicFields' clocks, each query taking the next parts
        def __init__(self, *args, **kwargs):
            self.prepare_s = self.query_s = 0.0

        def fields(self, grid, start, goal):
            scene_ms, problem_ms = next(parts)
            self.prepare_s += scene_ms / 1000
            self.query_s += problem_ms / 1000
            return np.zeros(1)

        def forget(self):
            pass

    monkeypatch.setattr(geodesic, "GeodesicFields", Timed)
    runs, fields = bench.time_kernel([(None, None, None)] * 3, np.zeros(3), 0.06, 0.05, True, 1)
    assert len(fields) == 3
    assert runs["scene_ms"] == pytest.approx(5.0) and runs["problem_ms"] == pytest.approx(6.0)
    assert runs["query_ms"] == pytest.approx(10.0)  # the totals 10, 10, 11; the medians' sum would be 11


@pytest.mark.parametrize("args, says", [
    (["--problems", "0"], "error: --problems and --repeats must be >= 1, --tool-radius a number >= 0"),
    # a given --data must hold the labels, not fall back quietly
    (["--data", "/nonexistent/data"], "error: --data /nonexistent/data: no labels/eval folder (run the pipeline's "
                                      "label_expert stage, or give --random)"),
])  # fmt: skip
def test_bench_refuses_bad_counts(benchmark_module, tmp_path, capsys, args, says):
    bench = benchmark_module("bench_geodesic")
    with pytest.raises(SystemExit) as exc:
        bench.main([*args, "--out", str(tmp_path / "x.json")])
    assert exc.value.code == 2
    assert says in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_the_tool_radius_is_the_labels_own_unless_given(benchmark_module, tmp_path, monkeypatch):
    import brrt.labelling.dataset as dataset

    bench = benchmark_module("bench_geodesic")
    grid = -np.ones((32, 32, 32), np.float32)

    class Labels:  # the ABB's labels: a 0.06 m tool on a 0.10 m grid
        meta = {"grid": {"origin": [-1.6, -1.6, -0.9], "voxel_size": 0.1, "shape": [32, 32, 32]}, "tool_radius": 0.06}

        def __len__(self):
            return 1

        def grid(self, i):
            return grid

        def starts_goals_m(self):
            return np.array([[[0.5, 0.2, 0.6], [0.7, -0.2, 0.9]]])

    monkeypatch.setattr(dataset, "load_label_dataset", lambda path: Labels())
    (tmp_path / "data" / "labels" / "eval").mkdir(parents=True)
    radii = []
    for extra in ([], ["--tool-radius", "0.07"]):
        out = tmp_path / "bench.json"
        assert bench.main(["--data", str(tmp_path / "data"), "--problems", "1", "--repeats", "1", "--out", str(out),
                           *extra]) == 0  # fmt: skip
        rep = json.loads(out.read_text())
        assert rep["source"] == "data/labels/eval"
        radii.append(rep["tool_radius"])
    assert radii == [0.06, 0.07]  # was 0.05 whatever the labels were made with
    del Labels.meta["tool_radius"]
    with pytest.raises(SystemExit):
        bench.main(["--data", str(tmp_path / "data"), "--problems", "1", "--out", str(tmp_path / "x.json")])
