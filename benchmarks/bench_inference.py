"""Time one bottleneck prediction (grid + start + goal -> 3 points) on the CPU; writes ``reports/bench_inference.json``.

    python benchmarks/bench_inference.py [--model CKPT | --random [--head dense|heatmap|geodesic]] [--threads 1,2]
                                         [--repeats 200] [--out reports/bench_inference.json]

Times :meth:`brrt.learning.predict.Predictor.predict` (normalization, the network forward pass in inference
mode, denormalization) for a single query, the way ``brrt plan --model`` calls it; sensing the scene is not
included (that is ``brrt sense``'s cost). ``--model`` defaults to the stage's checkpoint,
``data/finetune/model.pt`` (a given ``--model`` must exist). With ``--random``, or without ``--model`` where the
stage has not run, a randomly initialised network of the default config of ``--head`` is timed (``dense``, the
stage's default, a BottleneckNet; ``heatmap``, a HeatmapNet; ``geodesic``, a HeatmapNet with the geodesic
fields): the cost does not depend on the weights. The model's head is in the JSON (``head``, and
``geodesic``). Every timed query is a new one (its own random grid, start and goal, made before the clock starts),
so a network with the geodesic fields computes them each time, as for a new scene, instead of serving them from
its memo of problems already seen.
Target: under 5 ms per query (the issue's, for the stage's default network).

``--threads`` is a comma-separated list of torch intra-op thread counts, each timed in turn; the default is one
thread and every core of the machine. ``brrt plan`` and ``brrt predict`` run with torch's default, every core,
so the last entry is the latency a user sees; the one-thread figure is the cost when other work holds the
other cores. The JSON's top-level ``median_ms`` / ``meets_target`` are the last run's (every core by default),
``runs`` all of them.
"""

from __future__ import annotations

import argparse
import os
import platform
import shlex
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
TARGET_MS = 5.0


def _predictor(model: Path | None, head: str = "dense"):
    import torch

    from brrt.geometry.voxel_grid import GridSpec
    from brrt.labelling.dataset import LabelFrame
    from brrt.learning.finetune import geodesic_units
    from brrt.learning.heatmap import HeatmapNet, HeatmapNetConfig
    from brrt.learning.predict import Predictor, load_predictor
    from brrt.learning.voxnet import BottleneckNet

    if model is not None:  # main() has checked that it exists
        return load_predictor(model), str(model)
    torch.manual_seed(0)
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    g = params["grid"]  # the profile's grid, so the geodesic option's tool radius is in its own robot's frame
    spec = GridSpec.centered(tuple(g["center"]), float(g["voxel_size"]), tuple(g["shape"]))
    frame = LabelFrame.from_grid_spec(spec)
    if head == "geodesic":  # the stage's tool radius and tau (m) in the normalized frame
        r, tau = geodesic_units(frame, float(params["robot"]["tool_radius"]), float(params["finetune"]["geodesic_tau"]))
        net = HeatmapNet(HeatmapNetConfig(geodesic=True, geodesic_tool_radius=r, geodesic_tau=tau)).eval()
    else:
        net = (HeatmapNet() if head == "heatmap" else BottleneckNet()).eval()
    name = type(net).__name__
    return Predictor(net, frame, spec, 3, "random"), f"random {name} ({head}, default config)"


def _thread_counts(ap: argparse.ArgumentParser, text: str) -> list[int]:
    try:
        counts = [int(t) for t in text.split(",") if t.strip()]
    except ValueError:
        counts = []
    if not counts or min(counts) < 1:
        ap.error(f"--threads: a comma-separated list of positive integers, got {text!r}")
    return counts


def _time(predictor, threads: int, repeats: int, seed: int = 0) -> dict:
    import torch

    torch.set_num_threads(threads)
    rng = np.random.default_rng(seed)  # each run its own queries: none the network has seen in an earlier run
    # new queries every time: 10 % random clutter, start and goal spread over the box (x 0.2-0.7, z 0.2-0.6)
    grids = np.where(rng.random((20 + repeats, 32, 32, 32)) < 0.1, 1.0, -1.0).astype(np.float32)
    starts = rng.uniform([0.2, 0.1, 0.2], [0.7, 0.4, 0.6], (20 + repeats, 3))
    goals = starts * np.array([1.0, -1.0, 1.0]) + rng.uniform(-0.1, 0.1, (20 + repeats, 3))
    for i in range(20):  # warm-up (first calls allocate, oneDNN builds its kernels)
        predictor.predict(grids[i], starts[i], goals[i])
    times = []
    for i in range(20, 20 + repeats):
        t0 = time.perf_counter()
        predictor.predict(grids[i], starts[i], goals[i])
        times.append((time.perf_counter() - t0) * 1000.0)
    times.sort()
    median = statistics.median(times)
    return {"threads": threads, "median_ms": median, "p90_ms": times[int(0.9 * (len(times) - 1))],
            "min_ms": times[0], "meets_target": median < TARGET_MS}  # fmt: skip


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--model", type=Path, default=None,
                    help="fine-tuned checkpoint to time (default data/finetune/model.pt, when the stage has run)")
    ap.add_argument("--random", action="store_true",
                    help="time a randomly initialised network of --head instead of a checkpoint")
    ap.add_argument("--threads", default=f"1,{os.cpu_count() or 1}",
                    help="comma-separated torch intra-op thread counts (default: 1 and every core)")  # fmt: skip
    ap.add_argument("--repeats", type=int, default=200, help="timed queries per thread count (default 200)")
    ap.add_argument("--head", choices=("dense", "heatmap", "geodesic"), default=None,
                    help="the random network's head (default dense); a checkpoint has its own")  # fmt: skip
    ap.add_argument("--out", type=Path, default=ROOT / "reports" / "bench_inference.json",
                    help="the JSON report (default reports/bench_inference.json, the committed one replaced)")
    args = ap.parse_args(argv)
    counts = list(dict.fromkeys(_thread_counts(ap, args.threads)))
    if args.repeats < 1:
        ap.error("--repeats: at least 1")
    if args.out.is_dir():
        ap.error(f"--out {args.out}: is a folder; give the report's file name")
    if args.random and args.model is not None:
        ap.error("--random and --model: give one of them")
    if args.model is not None and not args.model.is_file():
        ap.error(f"--model {args.model}: no such checkpoint")
    stage_model = ROOT / "data" / "finetune" / "model.pt"
    model = None if args.random else (args.model or (stage_model if stage_model.is_file() else None))
    if model is not None and args.head is not None:
        ap.error(f"--head picks the random network's head; {model} has its own (add --random to time a random one)")
    if model is None and not args.random:
        print(f"no checkpoint at {stage_model}: timing a random network (--random)")

    import torch

    from brrt.atomic import atomic_write_json
    from brrt.learning.heatmap import HeatmapNet

    predictor, source = _predictor(model, args.head or "dense")
    runs = []
    for i, n in enumerate(counts):
        runs.append(_time(predictor, n, args.repeats, seed=i))
        r = runs[-1]
        print(f"{n} thread(s): median {r['median_ms']:.2f} ms, p90 {r['p90_ms']:.2f} ms per query "
              f"(target < {TARGET_MS} ms)")  # fmt: skip
    last = runs[-1]
    cpu_name, avx512 = _cpu()
    result = {
        "what": "Predictor.predict: one query (normalize, the network's forward pass, denormalize), CPU",
        "model": source,
        "head": "heatmap" if isinstance(predictor.model, HeatmapNet) else "dense",
        "geodesic": bool(getattr(predictor.model.config, "geodesic", False)),
        "params": predictor.model.param_count(),
        "threads": last["threads"],
        "repeats": args.repeats,
        "median_ms": last["median_ms"],
        "p90_ms": last["p90_ms"],
        "min_ms": last["min_ms"],
        "target_ms": TARGET_MS,
        "meets_target": last["meets_target"],
        "runs": runs,
        "cpu_count": os.cpu_count(),
        "cpu_flags_avx512": avx512,
        "torch": torch.__version__,
        "machine": platform.machine(),
        "processor": cpu_name or platform.processor() or platform.machine(),
        "load_avg_1min": os.getloadavg()[0],  # what else ran: a contended run reads slower
        "command": shlex.join([".venv/bin/python", "benchmarks/bench_inference.py",
                               *(sys.argv[1:] if argv is None else argv)]),
    }
    atomic_write_json(args.out, result)
    print(f"{args.out}: written (top level: the {last['threads']}-thread run)")
    return result


def _cpu() -> tuple[str, bool | None]:
    """The CPU's model name ("" if unknown) and whether it reports AVX-512 (oneDNN's fastest float32 kernels;
    None where /proc/cpuinfo is missing), from one read of /proc/cpuinfo."""
    try:
        info = Path("/proc/cpuinfo").read_text()
    except OSError:
        return "", None
    name = next((line.split(":", 1)[1].strip() for line in info.splitlines() if line.startswith("model name")), "")
    return name, "avx512f" in info


if __name__ == "__main__":
    import _portable  # one line for bad input, as the studies (this timing benchmark keeps the native kernels)

    with _portable.one_line_errors():
        main()
