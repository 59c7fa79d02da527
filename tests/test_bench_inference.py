"""benchmarks/bench_inference.py: times new queries, so a network with the geodesic fields computes them every time."""

from __future__ import annotations

import json

import pytest


def test_bench_times_new_queries_and_records_the_head(benchmark_module, tmp_path, monkeypatch):
    bench = benchmark_module("bench_inference")
    from brrt.learning.geodesic import GeodesicFields

    calls = []
    fields = GeodesicFields.fields
    monkeypatch.setattr(GeodesicFields, "fields", lambda self, *a: calls.append(1) or fields(self, *a))
    out = tmp_path / "bench.json"
    rep = bench.main(["--random", "--head", "geodesic", "--threads", "1,2", "--repeats", "3",
                      "--out", str(out)])  # fmt: skip
    assert json.loads(out.read_text()) == json.loads(json.dumps(rep))
    assert rep["head"] == "heatmap" and rep["geodesic"] is True and rep["repeats"] == 3
    assert rep["median_ms"] > 0 and [r["threads"] for r in rep["runs"]] == [1, 2]
    # warm-up and timed queries of both runs: every one new, none from the network's memo of problems seen
    assert len(calls) == 2 * (20 + 3)
    dense = bench.main(["--random", "--threads", "1", "--repeats", "2",
                        "--out", str(tmp_path / "d.json")])  # fmt: skip
    assert dense["head"] == "dense" and dense["geodesic"] is False


@pytest.mark.parametrize("args, says", [
    (["--model", "{tmp}/none.pt"], "error: --model {tmp}/none.pt: no such checkpoint"),
    (["--random", "--model", "{tmp}/none.pt"], "error: --random and --model: give one of them"),
    # an existing checkpoint: --head beside it is refused before it is read
    (["--model", "{tmp}/model.pt", "--head", "geodesic"],
     "error: --head picks the random network's head; {tmp}/model.pt has its own (add --random to time a random one)"),
    (["--random", "--threads", "1,0"], "error: --threads: a comma-separated list of positive integers, got '1,0'"),
])  # fmt: skip
def test_bench_refuses_a_missing_checkpoint_and_a_head_beside_one(benchmark_module, tmp_path, capsys, args, says):
    bench = benchmark_module("bench_inference")
    (tmp_path / "model.pt").write_bytes(b"")
    with pytest.raises(SystemExit) as exc:
        bench.main([a.format(tmp=tmp_path) for a in args] + ["--out", str(tmp_path / "x.json")])
    assert exc.value.code == 2
    assert capsys.readouterr().err.strip().splitlines()[-1].endswith(says.format(tmp=tmp_path))  # after the usage
    assert sorted(p.name for p in tmp_path.iterdir()) == ["model.pt"]
