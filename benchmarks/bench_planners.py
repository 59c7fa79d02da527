"""Our RRT* (and b-RRT*) vs OMPL's RRTstar / RRTConnect on narrow-passage scenes, same collision checker.

    .venv/bin/python benchmarks/bench_planners.py [--seeds 10] [--time-limit 10] [--out reports]

Writes ``reports/bench_planners.json`` (per scene and planner: median time to first solution, median tree size,
success rate, every run), ``reports/bench_planners.md`` (a table, plus our/OMPL time ratios) and
``reports/bench_planners.log`` (OMPL's benchmark log format, one experiment whose planners are
``<scene>/<planner>``, readable by ``ompl_benchmark_statistics.py``).

OMPL's random generator is process-global and seeded once, so each seed's OMPL runs happen in a fresh
subprocess (this script with ``--worker``); seeds alternate between OMPL and our planner so machine load drifts
hit both alike. Times are wall time of the search only (``time.perf_counter``), with the same ``SceneChecker``
behind every planner. Results are reported, never asserted.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import socket
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from brrt.geometry.scene import Box, Cylinder, Obstacle, Pose, Scene
from brrt.planning import (
    BottleneckSampler,
    BoxDomain,
    GoalBiasedSampler,
    PlanningProblem,
    RRTStarSettings,
    SceneChecker,
    solve,
)

STEP = 0.05
GOAL_BIAS = 0.1
OMPL_CONFIGS = {  # name -> OmplSettings keyword arguments
    "ompl_RRTstar": {"planner": "RRTstar", "motion": "discrete"},
    "ompl_RRTstar_exact": {"planner": "RRTstar", "motion": "exact"},
    "ompl_RRTConnect": {"planner": "RRTConnect", "motion": "discrete"},
}
OURS = ("brrt_RRTstar", "brrt_bRRTstar")


# ---------------------------------------------------------------------------------------------------- scenes
def wall_with_hole(hole: float = 0.1, t: float = 0.02, ext: float = 0.5) -> tuple[Scene, list[list[float]]]:
    cy, cz, h = 0.2, 0.1, hole / 2
    obs = []
    for name, y0, y1, z0, z1 in (
        ("bottom", -ext, ext, -ext, cz - h),
        ("top", -ext, ext, cz + h, ext),
        ("left", -ext, cy - h, cz - h, cz + h),
        ("right", cy + h, ext, cz - h, cz + h),
    ):
        obs.append(Obstacle(name, Box((t, y1 - y0, z1 - z0)), Pose((0.0, (y0 + y1) / 2, (z0 + z1) / 2))))
    return Scene(tuple(obs), name="wall_with_hole"), [[-0.05, cy, cz], [0.0, cy, cz], [0.05, cy, cz]]


def box_with_slot() -> tuple[Scene, list[list[float]]]:
    """A box-shaped barrier with a thin horizontal slot (8 cm) and a post and a rotated block in the way."""
    q = (0.0, 0.0, float(np.sin(np.pi / 8)), float(np.cos(np.pi / 8)))
    scene = Scene(
        (
            Obstacle("lower", Box((0.1, 1.0, 0.46)), Pose((0.0, 0.0, -0.27))),
            Obstacle("upper", Box((0.1, 1.0, 0.46)), Pose((0.0, 0.0, 0.27))),
            Obstacle("rotated", Box((0.1, 0.2, 0.3)), Pose((-0.25, 0.1, 0.0), q)),
            Obstacle("post", Cylinder(0.05, 0.6), Pose((0.25, -0.1, 0.0))),
        ),
        name="box_with_slot",
    )
    return scene, [[-0.08, 0.0, 0.0], [0.0, 0.0, 0.0], [0.08, 0.0, 0.0]]


def _free_point_in(region: Any, checker: SceneChecker, rng: np.random.Generator) -> list[float]:
    lo, hi = np.asarray(region[0]), np.asarray(region[1])
    c = 0.5 * (lo + hi)
    if checker.point_free(c):
        return c.tolist()
    for _ in range(10000):
        p = lo + rng.random(3) * (hi - lo)
        if checker.point_free(p):
            return p.tolist()
    raise RuntimeError("no free point in region")


def build_cases() -> dict[str, dict[str, Any]]:
    """name -> {scene, start, goal, lo, hi, tool_radius, bottlenecks}; deterministic."""
    cases: dict[str, dict[str, Any]] = {}
    lo, hi = [-0.5] * 3, [0.5] * 3
    s, b = wall_with_hole()
    cases["wall_with_hole"] = dict(scene=s, start=[-0.4, -0.3, -0.2], goal=[0.4, -0.3, -0.2], lo=lo, hi=hi,
                                   tool_radius=0.02, bottlenecks=b)
    s, b = box_with_slot()
    cases["box_with_slot"] = dict(scene=s, start=[-0.4, 0.0, 0.3], goal=[0.4, 0.0, -0.3], lo=lo, hi=hi,
                                  tool_radius=0.02, bottlenecks=b)
    try:  # the paper's families, when that module is present
        from brrt.scenes.families import generate_scene
    except ImportError:
        return cases
    for fam in ("narrow_circular", "elongated_human"):
        scene = generate_scene(fam, np.random.default_rng(0))
        m = scene.metadata
        r = float(m["tool_radius"])
        ch = SceneChecker(scene, r)
        rng = np.random.default_rng(1)
        boxes = np.array([m["workspace"], m["start_region"], m["goal_region"]])  # (3, 2, 3): lo/hi of each
        cases[f"{fam}_0"] = dict(
            scene=scene, start=_free_point_in(m["start_region"], ch, rng), goal=_free_point_in(m["goal_region"], ch, rng),
            lo=boxes[:, 0].min(axis=0).tolist(), hi=boxes[:, 1].max(axis=0).tolist(), tool_radius=r,
            bottlenecks=m["passages"],
        )
    return cases


def _problem(case: dict[str, Any]) -> PlanningProblem:
    return PlanningProblem(case["start"], case["goal"], BoxDomain(case["lo"], case["hi"]))


# ---------------------------------------------------------------------------------------------------- runs
def run_ours(case: dict[str, Any], planner: str, seed: int, time_limit: float) -> dict[str, Any]:
    problem = _problem(case)
    checker = SceneChecker(case["scene"], case["tool_radius"])
    settings = RRTStarSettings(step=STEP, k_nearest=3, max_iterations=200000, time_limit_s=time_limit)
    samplers = {
        "brrt_RRTstar": lambda: GoalBiasedSampler(problem.domain, problem.goal, GOAL_BIAS),
        "brrt_bRRTstar": lambda: BottleneckSampler(problem.domain, problem.goal, np.asarray(case["bottlenecks"])),
    }
    r = solve(problem, checker, samplers[planner](), settings, np.random.default_rng(seed))
    return {
        "seed": seed, "solved": r.solved, "time_s": r.planning_time_s, "tree_size": r.tree_size,
        "path_length": r.path_length if r.solved else None, "collision_checks": r.collision_checks,
    }


def worker(seed: int, time_limit: float) -> None:
    """One process, one OMPL seed: every scene and OMPL planner, JSON lines on stdout."""
    from brrt.evaluation.ompl_baseline import OmplSettings, ompl_solve, set_seed_once

    set_seed_once(seed + 1)  # OMPL rejects seed 0
    for name, case in build_cases().items():
        problem = _problem(case)
        for pname, kw in OMPL_CONFIGS.items():
            checker = SceneChecker(case["scene"], case["tool_radius"])
            st = OmplSettings(range=STEP, goal_bias=GOAL_BIAS, time_limit_s=time_limit, **kw)
            r = ompl_solve(problem, checker, st)
            row = {"scene": name, "planner": pname, "seed": seed, "solved": r.solved, "time_s": r.planning_time_s,
                   "tree_size": r.tree_size, "path_length": r.path_length if r.solved else None,
                   "collision_checks": r.collision_checks}
            print(json.dumps(row), flush=True)
    sys.stdout.flush()
    os._exit(0)  # skip nanobind's leak report at interpreter teardown


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def summarise(runs: list[dict[str, Any]]) -> dict[str, Any]:
    ok = [r for r in runs if r["solved"]]
    return {
        "n": len(runs),
        "success": len(ok) / len(runs) if runs else 0.0,
        # Median over all runs with failures counted at the time limit they used (an upper bound).
        "median_time_s": _median([r["time_s"] for r in runs]),
        "median_time_solved_s": _median([r["time_s"] for r in ok]),
        "median_tree_size": _median([r["tree_size"] for r in runs]),
        "median_path_length": _median([r["path_length"] for r in ok]),
        "runs": runs,
    }


def write_markdown(path: Path, results: dict[str, Any], meta: dict[str, Any]) -> None:
    planners = list(OURS) + list(OMPL_CONFIGS)
    lines = [
        "# Planner benchmark: time to first solution",
        "",
        f"{meta['seeds']} seeds per planner and scene, step {STEP} m, goal bias {GOAL_BIAS}, time limit "
        f"{meta['time_limit_s']} s, host `{meta['host']}` ({meta['cpus']} CPUs). Same `SceneChecker` behind "
        "every planner. Median time over all runs (a failure counts as the time it used); tree size = vertices "
        "when the first path was found.",
        "",
        "| scene | planner | median time (s) | median tree size | success | median path length (m) |",
        "|---|---|---:|---:|---:|---:|",
    ]
    for scene, per in results.items():
        for p in planners:
            s = per[p]
            pl = "-" if s["median_path_length"] is None else f"{s['median_path_length']:.3f}"
            lines.append(f"| {scene} | {p} | {s['median_time_s']:.4f} | {s['median_tree_size']:.0f} | "
                         f"{s['success']:.0%} | {pl} |")
    lines += ["", "Ratio of medians, our RRT* time / OMPL RRTstar time (< 1: ours faster):", ""]
    for scene, per in results.items():
        lines.append(f"- {scene}: {meta['ratios'][scene]['vs_ompl_RRTstar']:.3f} (vs OMPL RRTstar with our exact "
                     f"edge check: {meta['ratios'][scene]['vs_ompl_RRTstar_exact']:.3f})")
    path.write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--time-limit", type=float, default=10.0)
    ap.add_argument("--out", type=Path, default=Path("reports"))
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        worker(args.seed, args.time_limit)
        return 0
    from brrt.evaluation.ompl_baseline import write_benchmark_log

    cases = build_cases()
    runs: dict[str, dict[str, list[dict[str, Any]]]] = {
        s: {p: [] for p in (*OURS, *OMPL_CONFIGS)} for s in cases
    }
    t_start = time.time()
    for seed in range(args.seeds):
        out = subprocess.run(
            [sys.executable, __file__, "--worker", "--seed", str(seed), "--time-limit", str(args.time_limit)],
            check=True, capture_output=True, text=True,
        ).stdout
        for line in out.splitlines():
            if line.startswith("{"):
                row = json.loads(line)
                runs[row.pop("scene")][row.pop("planner")].append(row)
        for name, case in cases.items():
            for p in OURS:
                runs[name][p].append(run_ours(case, p, seed, args.time_limit))
    total = time.time() - t_start
    results = {s: {p: summarise(r) for p, r in per.items()} for s, per in runs.items()}
    ratios = {
        s: {
            "vs_ompl_RRTstar": per["brrt_RRTstar"]["median_time_s"] / per["ompl_RRTstar"]["median_time_s"],
            "vs_ompl_RRTstar_exact": per["brrt_RRTstar"]["median_time_s"] / per["ompl_RRTstar_exact"]["median_time_s"],
        }
        for s, per in results.items()
    }
    meta = {
        "seeds": args.seeds, "time_limit_s": args.time_limit, "step": STEP, "goal_bias": GOAL_BIAS,
        "host": socket.gethostname(), "cpus": os.cpu_count(), "python": platform.python_version(),
        "date": datetime.now().isoformat(timespec="seconds"), "total_time_s": total, "ratios": ratios,
        "ompl_configs": OMPL_CONFIGS,
    }
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "bench_planners.json").write_text(json.dumps({"meta": meta, "results": results}, indent=1))
    write_markdown(args.out / "bench_planners.md", results, meta)
    write_benchmark_log(
        args.out / "bench_planners.log",
        experiment="bench_planners",
        planners={f"{s}/{p}": r for s, per in runs.items() for p, r in per.items()},
        time_limit_s=args.time_limit,
        total_time_s=total,
        setup=f"scenes: {', '.join(cases)}; step {STEP} m; goal bias {GOAL_BIAS}; seeds 0..{args.seeds - 1}",
        settings={"range": STEP, "goal_bias": GOAL_BIAS},
    )
    print((args.out / "bench_planners.md").read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
