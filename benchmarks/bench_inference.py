"""Time one bottleneck prediction (grid + start + goal -> 3 points) on the CPU; writes ``reports/bench_inference.json``.

    python benchmarks/bench_inference.py [--model data/finetune/model.pt] [--threads 1] [--repeats 200]
                                         [--out reports/bench_inference.json]

Times :meth:`brrt.learning.predict.Predictor.predict` (normalization, the network forward pass in inference
mode, denormalization) for a single query, the way ``brrt plan --model`` calls it; sensing the scene is not
included (that is ``brrt sense``'s cost). Without ``--model`` (or when the file is missing) a randomly
initialised BottleneckNet of the same architecture is timed: the cost does not depend on the weights.
Target: under 5 ms per query.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import time
from pathlib import Path

import numpy as np

TARGET_MS = 5.0


def _predictor(model: Path | None):
    import torch

    from brrt.geometry.voxel_grid import GridSpec
    from brrt.labelling.dataset import LabelFrame
    from brrt.learning.predict import Predictor, load_predictor
    from brrt.learning.voxnet import BottleneckNet

    if model is not None and model.is_file():
        return load_predictor(model), str(model)
    torch.manual_seed(0)
    spec = GridSpec.centered((0.0, 0.0, 0.4), 0.06, (32, 32, 32))
    net = BottleneckNet().eval()
    return Predictor(net, LabelFrame.from_grid_spec(spec), spec, 3, "random"), "random BottleneckNet (default config)"


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", type=Path, default=Path("data/finetune/model.pt"))
    ap.add_argument("--threads", type=int, default=1, help="torch intra-op threads (default 1)")
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--out", type=Path, default=Path("reports/bench_inference.json"))
    args = ap.parse_args(argv)

    import torch

    from brrt.atomic import atomic_write_json

    torch.set_num_threads(args.threads)
    predictor, source = _predictor(args.model)
    rng = np.random.default_rng(0)
    grid = np.where(rng.random((32, 32, 32)) < 0.1, 1.0, -1.0).astype(np.float32)
    start, goal = np.array([0.3, 0.25, 0.3]), np.array([0.6, -0.25, 0.5])
    for _ in range(10):  # warm-up (first calls allocate)
        predictor.predict(grid, start, goal)
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        predictor.predict(grid, start, goal)
        times.append((time.perf_counter() - t0) * 1000.0)
    times.sort()
    result = {
        "what": "Predictor.predict: one query (normalize, BottleneckNet forward, denormalize), CPU",
        "model": source,
        "params": predictor.model.param_count(),
        "threads": args.threads,
        "repeats": args.repeats,
        "median_ms": statistics.median(times),
        "p90_ms": times[int(0.9 * (len(times) - 1))],
        "min_ms": times[0],
        "target_ms": TARGET_MS,
        "meets_target": statistics.median(times) < TARGET_MS,
        "torch": torch.__version__,
        "machine": platform.machine(),
        "processor": platform.processor() or platform.machine(),
    }
    atomic_write_json(args.out, result)
    print(f"{args.out}: median {result['median_ms']:.2f} ms, p90 {result['p90_ms']:.2f} ms per query "
          f"({args.threads} thread(s); target < {TARGET_MS} ms)")  # fmt: skip
    return result


if __name__ == "__main__":
    main()
