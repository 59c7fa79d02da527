"""Time the reach map with and without warm starts, on 1 and 2 worker processes; writes
``reports/bench_reachability.json``.

    python benchmarks/bench_reachability.py [--robot ur5] [--resolution 0.05] [--out reports/bench_reachability.json]

Each variant is one full :func:`compute_reach_map` run (wall time and this process's CPU time; worker
processes' CPU is not counted) with the voxel counts it found, so a faster variant that misses voxels shows.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shlex
import sys
import time
from pathlib import Path

import numpy as np

from brrt.atomic import atomic_write_text
from brrt.errors import BrrtInputError
from brrt.reachability import ReachSettings, compute_reach_map
from brrt.robots.catalog import load_robot

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0].replace("\n", " "))
    ap.add_argument("--robot", default="ur5", help="ur5 | abb_irb1410 | a URDF path (default ur5)")
    ap.add_argument("--resolution", type=float, default=0.05, help="voxel edge in m (default 0.05)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "bench_reachability.json",
                    help="the JSON report (default reports/bench_reachability.json)")
    args = ap.parse_args(argv)
    if args.out.is_dir():
        ap.error(f"--out {args.out}: is a folder; give the report's file name")
    if not args.resolution > 0:
        ap.error(f"--resolution must be a positive length in m, got {args.resolution}")
    try:
        robot = load_robot(args.robot)
    except BrrtInputError as exc:
        ap.error(f"--robot: {exc}")
    robot.workspace_sphere()  # the cached reach statistics, outside the timings
    variants = {
        "warm_1_worker": (dict(warm_start=True), 1),
        "cold_1_worker": (dict(warm_start=False), 1),
        "warm_2_workers": (dict(warm_start=True), 2),
    }
    runs = {}
    for name, (kw, workers) in variants.items():
        s = ReachSettings(resolution=args.resolution, **kw)
        t, c = time.perf_counter(), time.process_time()
        m = compute_reach_map(robot, s, workers=workers, progress=False)
        runs[name] = {
            "wall_s": round(time.perf_counter() - t, 2),
            "main_cpu_s": round(time.process_time() - c, 2),
            "workers": workers,
            "n_reachable": m.n_reachable,
            "n_reachable_after_sweep": m.stats["n_reachable_after_sweep"],
            "n_candidates": m.stats["n_candidates"],
            "volume_m3": round(m.volume_m3, 5),
        }
    result = {
        "robot": args.robot,
        "resolution": args.resolution,
        "runs": runs,
        "machine": {
            "platform": platform.platform(),
            "python": platform.python_version(),
            "numpy": np.__version__,
            "cpu_count": os.cpu_count(),
            "load_avg_1min": os.getloadavg()[0],
        },
    }
    given = sys.argv[1:] if argv is None else argv
    result["command"] = shlex.join([".venv/bin/python", "benchmarks/bench_reachability.py", *given])
    atomic_write_text(args.out, json.dumps(result, indent=2, sort_keys=True) + "\n")
    return result


if __name__ == "__main__":
    import _portable  # one line for bad input, as the studies (this timing benchmark keeps the native kernels)

    with _portable.one_line_errors():
        print(json.dumps(main()["runs"], indent=1))
