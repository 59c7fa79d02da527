"""Time the geodesic fields of one problem (``brrt.learning.geodesic``) with the compiled kernel and with scipy.

    .venv/bin/python benchmarks/bench_geodesic.py [--data data] [--problems 60] [--repeats 3]
                                                  [--out reports/bench_geodesic.json]

The fields (``finetune_geodesic.py``'s inputs for the heatmap head) cost per *scene* a distance transform (and,
with scipy, the sparse voxel graph) and per *problem* two geodesic searches (from the start and from the goal).
This times both, on the sensed grids of the evaluation problems (``data/labels/eval``, after ``dvc repro
label_expert``) or, without them, on ``--problems`` grids of random boxes, once with
``brrt.learning._geodesiccore`` (Dijkstra on the implicit grid, in C) and once with scipy's dijkstra on
``voxel_graph``'s graph, each ``--repeats`` times on one thread; the medians are reported. The two kernels' fields
are compared too (``max_abs_diff``: they should agree to rounding). A new query in a new scene costs its scene
part plus its problem part: ``query_ms`` is the median over the queries of that total (each query's own two parts
summed), ``scene_ms`` and ``problem_ms`` the medians of the two parts on their own (their sum need not be
``query_ms``). Writes ``--out`` (JSON, with the ``command`` that made it); nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import shlex
import statistics
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))


RANDOM_TOOL_RADIUS = 0.05  # the random boxes' tool (m): the UR5's, on a grid of its voxel size


def _random_problems(n: int, seed: int = 0
                     ) -> tuple[list[tuple[np.ndarray, np.ndarray, np.ndarray]], np.ndarray, float, float]:  # fmt: skip
    """``n`` random-box grids with a start and goal each, the grid origin, voxel size and tool radius."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        g = -np.ones((32, 32, 32), np.float32)
        for _ in range(25):
            c, r = rng.integers(0, 32, 3), rng.integers(1, 4)
            g[tuple(slice(max(0, ci - r), ci + r) for ci in c)] = 1.0
        out.append((g, rng.uniform(0.05, 0.5, 3), rng.uniform(1.4, 1.85, 3)))
    return out, np.zeros(3), 0.06, RANDOM_TOOL_RADIUS


def _eval_problems(data: Path, n: int) -> tuple[list[tuple[np.ndarray, np.ndarray, np.ndarray]], np.ndarray, float,
                                                 float]:  # fmt: skip
    """The first ``n`` evaluation problems, the grid's origin and voxel size, and the tool radius the labels were
    made with (None where their metadata lacks it)."""
    from brrt.labelling.dataset import load_label_dataset

    ds = load_label_dataset(data / "labels" / "eval")
    sg = ds.starts_goals_m()
    g = ds.meta["grid"]
    r = ds.meta.get("tool_radius")
    return ([(ds.grid(i), sg[i, 0], sg[i, 1]) for i in range(min(n, len(ds)))], np.asarray(g["origin"]),
            float(g["voxel_size"]), None if r is None else float(r))


def time_kernel(problems: list, origin: np.ndarray, voxel: float, tool_radius: float, native: bool,
                repeats: int) -> tuple[dict, list[np.ndarray]]:  # fmt: skip
    """Median ms per scene (a new grid each problem), per problem (the grid's graph cached) and per query (the
    two parts of the same query summed, then the median), and the fields."""
    from brrt.learning.geodesic import GeodesicFields

    scene, problem, fields = [], [], []
    for r in range(repeats):
        gf = GeodesicFields(origin, voxel, tool_radius, native=native)
        for j, (grid, s, g) in enumerate(problems):
            p0, q0 = gf.prepare_s, gf.query_s
            f = gf.fields(grid, s, g)
            scene.append(1000.0 * (gf.prepare_s - p0))
            problem.append(1000.0 * (gf.query_s - q0))
            if r == 0:
                fields.append(f)
            gf.forget()  # the next problem's grid is new even where two problems share a scene
    return {"scene_ms": statistics.median(scene), "problem_ms": statistics.median(problem),
            "query_ms": statistics.median([a + b for a, b in zip(scene, problem)])}, fields  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=None,
                    help="the pipeline's data folder, whose data/labels/eval grids are timed (default data/)")
    ap.add_argument("--random", action="store_true",
                    help="time grids of random boxes instead (also what it times where the stages have not run)")
    ap.add_argument("--problems", type=int, default=60, help="problems to time (default 60, the evaluation set's)")
    ap.add_argument("--repeats", type=int, default=3, help="timed repeats per case (default 3)")
    ap.add_argument("--tool-radius", type=float, default=None,
                    help=f"m (default: the one the labels were made with; {RANDOM_TOOL_RADIUS} with --random)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "bench_geodesic.json",
                    help="the JSON report (default reports/bench_geodesic.json, the committed one replaced)")
    a = ap.parse_args(argv)
    if a.problems < 1 or a.repeats < 1 or not (a.tool_radius is None
                                               or (math.isfinite(a.tool_radius) and a.tool_radius >= 0)):
        ap.error("--problems and --repeats must be >= 1, --tool-radius a number >= 0")
    if a.out.is_dir():
        ap.error(f"--out {a.out}: is a folder; give the report's file name")
    if a.random and a.data is not None:
        ap.error("--random and --data: give one of them")
    if a.data is not None and not (a.data / "labels" / "eval").is_dir():
        ap.error(f"--data {a.data}: no labels/eval folder (run the pipeline's label_expert stage, or give --random)")
    import torch

    from brrt.learning import geodesic

    torch.set_num_threads(1)
    data = a.data or ROOT / "data"
    if not a.random and (data / "labels" / "eval").is_dir():
        problems, origin, voxel, radius = _eval_problems(data, a.problems)
        source = "data/labels/eval"
    else:
        problems, origin, voxel, radius = _random_problems(a.problems)
        source = "random boxes"
    tool_radius = radius if a.tool_radius is None else a.tool_radius
    if tool_radius is None:
        ap.error(f"{data / 'labels' / 'eval'}: no tool_radius in its metadata (an older label_expert): give "
                 "--tool-radius, or run `dvc repro label_expert`")  # fmt: skip
    print(f"timing {len(problems)} problems from {source}", flush=True)
    runs = {}
    ref = None
    kernels = (["native"] if geodesic._geodesiccore is not None else []) + ["scipy"]
    for name in kernels:
        runs[name], fields = time_kernel(problems, origin, voxel, tool_radius, name == "native", a.repeats)
        if ref is None:
            ref = fields
        else:
            runs[name]["max_abs_diff"] = float(max(np.abs(x - y).max() for x, y in zip(ref, fields)))
        print(f"{name}: {runs[name]['scene_ms']:.1f} ms per scene, {runs[name]['problem_ms']:.1f} ms per problem "
              f"(medians), {runs[name]['query_ms']:.1f} ms a query (the median of each query's sum)",
              flush=True)  # fmt: skip
    argv_s = shlex.join(sys.argv[1:] if argv is None else argv)  # quoted as a shell would need it
    out = {"command": f".venv/bin/python benchmarks/bench_geodesic.py {argv_s}".strip(),
           "query_ms_is": "the median over the queries of scene + problem ms (each query's own two parts)",
           "problems": len(problems), "source": source, "repeats": a.repeats, "tool_radius": tool_radius,
           "threads": 1, "machine": {"cpu": platform.processor() or platform.machine(), "cores": os.cpu_count()},
           "date": time.strftime("%Y-%m-%d"), "runs": runs}  # fmt: skip
    if "native" in runs:
        out["speedup"] = runs["scipy"]["query_ms"] / runs["native"]["query_ms"]
    from brrt.atomic import atomic_write_text

    atomic_write_text(a.out, json.dumps(out, indent=2, sort_keys=True) + "\n")
    print(json.dumps(out, indent=2, sort_keys=True))
    return 0


if __name__ == "__main__":
    import _portable  # one line for bad input, as the studies (this timing benchmark keeps the native kernels)

    with _portable.one_line_errors():
        raise SystemExit(main())
