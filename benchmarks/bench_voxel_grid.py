"""Time ``occupancy_grid`` on a synthetic cloud, single-threaded; writes ``reports/bench_voxel_grid.json``.

    python benchmarks/bench_voxel_grid.py [--n-points 50000] [--repeats 7] [--out reports/bench_voxel_grid.json]

The cloud: a table top, two box faces and a sphere cap in a 1.6 m grid (32³ voxels of 5 cm), seen from a
sensor 1.5 m out and 0.6 m up from the grid centre (1.62 m from it). Thread pools are pinned to one thread before
numpy is imported.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMEXPR_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import platform  # noqa: E402
import shlex  # noqa: E402
import sys  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from brrt.atomic import atomic_write_text  # noqa: E402
from brrt.geometry.voxel_grid import GridSpec, occupancy_grid  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def synthetic_cloud(n: int, rng: np.random.Generator) -> np.ndarray:
    """Points on a table plane, two box faces and a sphere surface (a quarter of ``n`` each)."""
    q = n // 4
    table = np.c_[rng.uniform(-0.7, 0.7, (q, 2)), np.zeros(q)]
    face_a = np.c_[np.full(q, 0.25), rng.uniform(-0.3, 0.1, q), rng.uniform(0.0, 0.5, q)]
    face_b = np.c_[rng.uniform(-0.4, 0.0, q), np.full(q, 0.3), rng.uniform(0.0, 0.35, q)]
    m = n - 3 * q
    v = rng.normal(size=(m, 3))
    sphere = np.array([-0.2, -0.3, 0.4]) + 0.15 * v / np.linalg.norm(v, axis=1, keepdims=True)
    return np.concatenate([table, face_a, face_b, sphere])


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-points", type=int, default=50_000, help="points in the cloud (default 50000)")
    ap.add_argument("--repeats", type=int, default=7, help="timed calls after one warm-up (default 7)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the random clouds (default 0)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "bench_voxel_grid.json",
                    help="the JSON report (default reports/bench_voxel_grid.json, the committed one replaced)")
    args = ap.parse_args(argv)
    if args.out.is_dir():
        ap.error(f"--out {args.out}: is a folder; give the report's file name")
    if args.n_points < 1 or args.repeats < 1:
        ap.error(f"--n-points and --repeats must be at least 1, got {args.n_points} and {args.repeats}")

    rng = np.random.default_rng(args.seed)
    points = synthetic_cloud(args.n_points, rng)
    spec = GridSpec.centered((0.0, 0.0, 0.4), 0.05)
    sensor = np.array([1.5, 0.0, 0.4]) + np.array([0.0, 0.0, 0.6])  # 1.5 m out, looking down at the table
    occupancy_grid(points, sensor, spec)  # warm-up
    times = []
    for _ in range(args.repeats):
        t = time.perf_counter()
        grid = occupancy_grid(points, sensor, spec)
        times.append(time.perf_counter() - t)
    result = {
        "n_points": int(points.shape[0]),
        "median_s": statistics.median(times),
        "min_s": min(times),
        "repeats": args.repeats,
        "threads": 1,
        "grid_shape": list(spec.shape),
        "voxel_size": spec.voxel_size,
        "occupied_voxels": int((grid > 0).sum()),
        "free_voxels": int((grid < 0).sum()),
        "machine": {
            "platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "cpu_count": os.cpu_count(),
        },
    }
    given = sys.argv[1:] if argv is None else argv
    result["command"] = shlex.join([".venv/bin/python", "benchmarks/bench_voxel_grid.py", *given])
    atomic_write_text(args.out, json.dumps(result, indent=2, sort_keys=True) + "\n")
    return result


if __name__ == "__main__":
    import _portable  # one line for bad input, as the studies (this timing benchmark keeps the native kernels)

    with _portable.one_line_errors():
        res = main()
    print(json.dumps({k: res[k] for k in ("n_points", "median_s", "repeats")}))
