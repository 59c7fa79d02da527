"""Our RRT* (and b-RRT*) vs OMPL's RRTstar / RRTConnect on narrow-passage problems, same collision checker.

    .venv/bin/python benchmarks/bench_planners.py            # full: 3 families x 3 scenes x 2 problems + 2 synthetic,
                                                             # 10 seeds
    .venv/bin/python benchmarks/bench_planners.py --quick    # 1 scene x 1 problem per family + synthetic, 3 seeds,
                                                             # 3 s limit

Problems: for each of the paper's families (``elongated_human``, ``narrow_circular``, ``short_cluttered``),
``--scenes`` scenes from ``generate_scene(family, default_rng(s))`` and ``--problems`` problems per scene from
``sample_problems`` with the real ``SceneChecker`` (both ends free, the straight swept segment blocked, and
``require_passage=True``: the ends are joined only through one of the scene's openings) and, as the reachability
predicate, the family's workspace box (no IK: the planner's domain is that box, so every end must lie in it); plus
two synthetic scenes (``wall_with_hole``, ``box_with_slot``, family ``synthetic``). b-RRT* gets oracle bottlenecks:
:func:`brrt.scenes.problems.opening_points` of the scene inside the workspace box (every opening's entry,
narrowest cross-section and exit; the synthetic scenes: points through their opening).

Planners: ours (RRT*, b-RRT*), OMPL's RRTstar with our exact swept-sphere edge test as its motion validator
(``ompl_RRTstar_exact``: the same collision model, the headline reference), OMPL's RRTstar with its discrete motion
validator over ``point_free`` every tool radius (``ompl_RRTstar``: a weaker model, blind to contacts shallower than
0.13 tool radii between two checked states) and RRTConnect (discrete).

Writes ``reports/bench_planners.json`` (per problem and planner: median time to first solution, median tree size,
success rate, every run; per family and overall: the median-time ratios against both OMPL RRTstar variants and
the b-RRT* / RRT* tree-size ratio with a bootstrap interval), ``reports/bench_planners.md`` (tables) and
``reports/bench_planners.log`` (OMPL's benchmark log format, one experiment whose planners are
``<problem>/<planner>``, readable by ``ompl_benchmark_statistics.py``); with ``--quick`` the three go to
``data/benchmarks/bench_planners_quick/`` instead, and ``--out`` names another folder.

OMPL's random generator is process-global and seeded once, so each seed's OMPL runs happen in a fresh
subprocess (this script with ``--worker``); our planner runs in this process. The two alternate seed by seed
(even seeds OMPL first, odd seeds ours first) so machine-load drifts hit both alike; the load average is
recorded. Times are wall time of the search only (``time.perf_counter``), with a fresh ``SceneChecker`` of the
same scene behind every run (its construction is not timed for anyone). Results are reported, never asserted.

Warm-up: before its timed runs each OMPL worker solves the first problem once with every OMPL planner, untimed,
with a ``--warm-up`` second limit (default 0.1 s; 0: none), and discards the result (the report's
``meta.warm_up`` lists these solves; they are not among the runs), so that no one-time cost of the process (the
first solve's lazy set-up, first allocations, the Python validators' first calls) lands in a timed run. Ours
gets none: it runs in this one process, where only its very first solve (seed 0's first problem) is cold, and
a one-time cost there would count against ours, not OMPL.
OMPL's RNG is seeded first, as before (``set_seed_once(seed + 1)``, before any use of it), and the warm-up
solves draw from it: every OMPL ``RNG`` object (planner, state sampler, nearest-neighbour structure) takes its
seed from the process's seed generator when it is made, so the timed runs get the seeds that come after the
warm-up's. Their stream is therefore another one than without a warm-up (``--warm-up 0``, the stream of the
reports before 2026-12-24): the same seed still gives the same OMPL trees run after run (the warm-up makes a
fixed number of RNG objects, whether or not it solves; runs that reach the time limit apart), but not the trees
of ``--warm-up 0``. No OMPL planner
plans without an RNG, and seeding again after the warm-up, which would give back the old stream, is what OMPL
reports as an error (a seed after the first use), so neither is done. Measured on this benchmark's problems
(2026-12-24, 2-core AMD EPYC; the same three first solves cold and then warm in one process, the second time on
the same stream, so with the same trees; 10-20 seeds): the first solve's one-time cost is a median 0.0-0.3 ms,
within the run-to-run noise. What the warm-up changed in the report is the stream (other OMPL trees), not the time
per tree.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import platform
import shlex
import socket
import subprocess
import sys
import tempfile
import time
import warnings
from datetime import datetime
from pathlib import Path
from typing import Any

import numpy as np

from brrt.atomic import atomic_write_text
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

ROOT = Path(__file__).resolve().parents[1]

STEP = 0.05
GOAL_BIAS = 0.1
FAMILIES = ("elongated_human", "narrow_circular", "short_cluttered")
OMPL_CONFIGS = {  # name -> OmplSettings keyword arguments
    # The headline reference: OMPL's RRTstar with our exact swept-sphere edge test as its motion validator (a
    # Python MotionValidator calling checker.segment_free): the same collision model as ours.
    "ompl_RRTstar_exact": {"planner": "RRTstar", "motion": "exact"},
    # OMPL's own discrete motion validator (states every tool radius, point_free each): a weaker model (between
    # two checked spheres it misses contacts up to 0.13 tool radii deep: grazed edges and corners), cheaper.
    "ompl_RRTstar": {"planner": "RRTstar", "motion": "discrete"},
    "ompl_RRTConnect": {"planner": "RRTConnect", "motion": "discrete"},
}
HEADLINE = "ompl_RRTstar_exact"
OURS = ("brrt_RRTstar", "brrt_bRRTstar", "brrt_bRRTstar_code")
# b-RRT*'s sampler settings: the paper's Algorithm 2 (p_goal 0.2, p_bottleneck 0.4; the library's default) and the
# paper's published code (0.3 / 0.5). Same oracle points for both.
BRRT_SETTINGS = {"brrt_bRRTstar": {"p_goal": 0.2, "p_bottleneck": 0.4},
                 "brrt_bRRTstar_code": {"p_goal": 0.3, "p_bottleneck": 0.5}}
N_BOOT = 2000
WARM_UP_S = 0.1  # default --warm-up: the limit of each OMPL worker's untimed solves of the first problem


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


def build_cases(n_scenes: int = 3, n_problems: int = 2) -> dict[str, dict[str, Any]]:
    """name -> {family, scene, start, goal, lo, hi, tool_radius, bottlenecks}; deterministic."""
    from brrt.scenes.families import generate_scene
    from brrt.scenes.problems import opening_points, sample_problems

    cases: dict[str, dict[str, Any]] = {}
    lo, hi = [-0.5] * 3, [0.5] * 3
    s, b = wall_with_hole()
    cases["wall_with_hole"] = dict(family="synthetic", scene=s, start=[-0.4, -0.3, -0.2], goal=[0.4, -0.3, -0.2],
                                   lo=lo, hi=hi, tool_radius=0.02, bottlenecks=b)
    s, b = box_with_slot()
    cases["box_with_slot"] = dict(family="synthetic", scene=s, start=[-0.4, 0.0, 0.3], goal=[0.4, 0.0, -0.3],
                                  lo=lo, hi=hi, tool_radius=0.02, bottlenecks=b)
    for fam in FAMILIES:
        for k in range(n_scenes):
            scene = generate_scene(fam, np.random.default_rng(k), name=f"{fam}_{k}")
            m = scene.metadata
            r = float(m["tool_radius"])
            ws_lo, ws_hi = (np.asarray(v, dtype=float) for v in m["workspace"])

            def in_workspace(P: np.ndarray, ws_lo: np.ndarray = ws_lo, ws_hi: np.ndarray = ws_hi) -> np.ndarray:
                P = np.asarray(P, dtype=float).reshape(-1, 3)
                return np.all((P >= ws_lo) & (P <= ws_hi), axis=1)

            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # a short scene is reported by the count of problems, not a warning
                probs = sample_problems(scene, n_problems, np.random.default_rng(100 + k),
                                        checker=SceneChecker(scene, r), reachable=in_workspace, tool_radius=r,
                                        require_passage=True)
            # The oracle: every opening the planner's domain (the workspace box) lets it use, each as its entry,
            # narrowest cross-section and exit (metadata "passages" lists only those within the arm's reach, and
            # one point per opening).
            oracle = opening_points(scene, BoxDomain(ws_lo, ws_hi).contains)
            for p in probs:
                cases[p.id] = dict(family=fam, variant=m["variant"], scene=scene, start=list(p.start),
                                   goal=list(p.goal), lo=ws_lo.tolist(), hi=ws_hi.tolist(), tool_radius=r,
                                   bottlenecks=oracle.tolist(), n_passages_metadata=len(m["passages"]))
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
        **{name: (lambda kw=kw: BottleneckSampler(problem.domain, problem.goal, np.asarray(case["bottlenecks"]), **kw))
           for name, kw in BRRT_SETTINGS.items()},
    }
    r = solve(problem, checker, samplers[planner](), settings, np.random.default_rng(seed))
    return {
        "seed": seed, "solved": r.solved, "time_s": r.planning_time_s, "tree_size": r.tree_size,
        "path_length": r.path_length if r.solved else None, "collision_checks": r.collision_checks,
    }


def worker(seed: int, time_limit: float, cases_file: str, warm_up_s: float = WARM_UP_S) -> None:
    """One process, one OMPL seed: every problem and OMPL planner, JSON lines on stdout. First, where
    ``warm_up_s`` > 0, one untimed solve of the first problem with each OMPL planner (limit ``warm_up_s``),
    each printed as a ``{"warm_up": {...}}`` line, never as a run."""
    from brrt.evaluation.ompl_baseline import OmplSettings, ompl_solve, set_seed_once

    set_seed_once(seed + 1)  # OMPL rejects seed 0; before any use of the RNG, the warm-up's included
    with open(cases_file, "rb") as fh:
        cases = pickle.load(fh)
    if warm_up_s > 0:  # its RNG objects take the seed generator's first seeds (the module docstring)
        name, case = next(iter(cases.items()))
        for pname, kw in OMPL_CONFIGS.items():
            checker = SceneChecker(case["scene"], case["tool_radius"])
            st = OmplSettings(range=STEP, goal_bias=GOAL_BIAS, time_limit_s=warm_up_s, **kw)
            r = ompl_solve(_problem(case), checker, st)
            print(json.dumps({"warm_up": {"case": name, "planner": pname, "seed": seed, "solved": r.solved,
                                          "time_s": r.planning_time_s, "tree_size": r.tree_size}}), flush=True)
    for name, case in cases.items():
        problem = _problem(case)
        for pname, kw in OMPL_CONFIGS.items():
            checker = SceneChecker(case["scene"], case["tool_radius"])
            st = OmplSettings(range=STEP, goal_bias=GOAL_BIAS, time_limit_s=time_limit, **kw)
            r = ompl_solve(problem, checker, st)
            row = {"case": name, "planner": pname, "seed": seed, "solved": r.solved, "time_s": r.planning_time_s,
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
        # Median over all runs with failures counted at the time they used (the limit: an upper bound).
        "median_time_s": _median([r["time_s"] for r in runs]),
        "median_time_solved_s": _median([r["time_s"] for r in ok]),
        "median_tree_size": _median([r["tree_size"] for r in runs]),
        "median_path_length": _median([r["path_length"] for r in ok]),
        "runs": runs,
    }


def _pooled_tree_ratio(per_problem: list[tuple[np.ndarray, np.ndarray]]) -> float:
    a = np.concatenate([b for b, _ in per_problem])
    r = np.concatenate([r for _, r in per_problem])
    return float(np.median(a) / np.median(r))


def tree_ratio_stats(runs: dict[str, dict[str, list[dict[str, Any]]]], names: list[str],
                     brrt: str = "brrt_bRRTstar") -> dict[str, Any]:
    """b-RRT* (oracle; the planner ``brrt``) / RRT* tree size at the first path: the ratio of the medians pooled
    over the problems' runs, the median of the per-problem ratios, and a two-level bootstrap 95 % interval of the
    pooled ratio (problems resampled, then each chosen problem's seeds, independently per planner; ``N_BOOT`` draws,
    ``default_rng(0)``). A failed run counts at the tree it had grown when it stopped (a lower bound)."""
    per = [(np.array([r["tree_size"] for r in runs[n][brrt]], dtype=float),
            np.array([r["tree_size"] for r in runs[n]["brrt_RRTstar"]], dtype=float)) for n in names]
    rng = np.random.default_rng(0)
    boot = []
    for _ in range(N_BOOT):
        pick = rng.integers(0, len(per), len(per))
        boot.append(_pooled_tree_ratio([(per[i][0][rng.integers(0, len(per[i][0]), len(per[i][0]))],
                                         per[i][1][rng.integers(0, len(per[i][1]), len(per[i][1]))]) for i in pick]))
    lo, hi = np.percentile(boot, [2.5, 97.5])
    return {
        "problems": len(names), "runs_per_problem": len(per[0][0]) if per else 0,
        "pooled_ratio": _pooled_tree_ratio(per),
        "per_problem_median_ratio": _median([float(np.median(b) / np.median(r)) for b, r in per]),
        "bootstrap_95": [float(lo), float(hi)],
        "median_tree_brrt_RRTstar": _median([float(v) for _, r in per for v in r]),
        "median_tree_brrt_bRRTstar": _median([float(v) for b, _ in per for v in b]),
    }


def group_stats(runs: dict[str, dict[str, list[dict[str, Any]]]], names: list[str], planners: list[str]) -> dict:
    """Pooled over the problems ``names`` (all their runs): per planner median time / success; for each OMPL
    RRTstar variant the ratios ours / OMPL of the pooled medians, and the median and max over problems of the
    per-problem median ratios; and the oracle tree ratio (:func:`tree_ratio_stats`)."""
    out: dict[str, Any] = {"problems": len(names), "planners": {}}
    for p in planners:
        rr = [r for n in names for r in runs[n][p]]
        out["planners"][p] = {"n": len(rr), "median_time_s": _median([r["time_s"] for r in rr]),
                              "median_tree_size": _median([r["tree_size"] for r in rr]),
                              "success": float(np.mean([r["solved"] for r in rr])) if rr else 0.0}
    for ref_name in ("ompl_RRTstar_exact", "ompl_RRTstar"):
        ref = out["planners"][ref_name]["median_time_s"]
        for ours in OURS:
            mine = out["planners"][ours]["median_time_s"]
            per = [_median([r["time_s"] for r in runs[n][ours]]) / _median([r["time_s"] for r in runs[n][ref_name]])
                   for n in names]
            out[f"{ours}_vs_{ref_name}"] = mine / ref
            out[f"{ours}_vs_{ref_name}_per_problem_median"] = _median(per)
            out[f"{ours}_vs_{ref_name}_per_problem_max"] = float(np.max(per))
    out["tree_ratio_oracle"] = tree_ratio_stats(runs, names)
    out["tree_ratio_oracle_code"] = tree_ratio_stats(runs, names, "brrt_bRRTstar_code")
    return out


def write_markdown(path: Path, results: dict[str, Any], groups: dict[str, Any], cases: dict[str, Any],
                   meta: dict[str, Any]) -> None:
    planners = meta["planners"]
    load = meta["load"]
    S = meta["seeds"]
    lines = [
        "# Planner benchmark: time to first solution, and b-RRT*'s tree",
        "",
        f"Command: `{meta['command']}` -- took {meta['total_time_s']:.0f} s on host `{meta['host']}` "
        f"({meta['cpus']} CPUs), {meta['date']}. Load average (1 min) {load['start']:.1f} at the start, "
        f"{load['end']:.1f} at the end, {load['min']:.1f}-{load['max']:.1f} over the seeds (the machine is shared; "
        "OMPL and ours alternate seed by seed, so load hits both).",
        "",
        f"{S} seeds per planner and problem, step {STEP} m, goal bias {GOAL_BIAS}, time limit "
        f"{meta['time_limit_s']} s, a fresh `SceneChecker` of the scene behind every run. "
        + (f"Each OMPL process first solves the first problem once with every OMPL planner, untimed and "
           f"discarded (limit {meta['warm_up']['time_limit_s']} s; {meta['warm_up']['solved']} of "
           f"{len(meta['warm_up']['runs'])} solved), so no one-time cost lands in a timed run; it draws OMPL's "
           "seeded stream, so the timed runs' is not the one without it. "
           if meta["warm_up"]["time_limit_s"] > 0 else "No warm-up solve before the OMPL runs. ")
        + "Planners: ours "
        "(`brrt_RRTstar`: goal-biased RRT*, k = 3; `brrt_bRRTstar`: b-RRT* with oracle bottlenecks, the "
        "paper's Algorithm 2 settings p_goal 0.2 / p_bottleneck 0.4; `brrt_bRRTstar_code`: the same with its "
        "code's 0.3 / 0.5), OMPL's "
        "RRTstar (its C++ core) with **our exact swept-sphere edge test as its motion validator** "
        "(`ompl_RRTstar_exact`, a Python `MotionValidator` calling `segment_free`: the same collision model as "
        "ours; the headline comparison), OMPL's RRTstar with its own **discrete** motion validator "
        "(`ompl_RRTstar`: `point_free` every tool radius along an edge, a weaker model: between two checked "
        "spheres it misses contacts up to (1 - sqrt(3)/2) r, 13 % of the tool radius, deep -- a grazed edge or "
        "corner) and RRTConnect (discrete). Median time over all runs (a failure counts as the "
        "time it used); tree size = vertices when the first path was found (at the stop for a failure).",
        "",
        "Problems: `generate_scene` + `sample_problems(require_passage=True)` (real `SceneChecker`; "
        "reachability = the family's workspace box, which is also the sampling domain; every problem can be "
        "solved only through one of the scene's openings). b-RRT*'s oracle bottlenecks: "
        "`brrt.scenes.problems.opening_points` -- for every opening inside the workspace box, its entry, narrowest "
        "cross-section and exit (the synthetic scenes: points through their opening).",
        "",
        "## Time: ours / OMPL RRTstar, ratio of median times (< 1: ours faster)",
        "",
        "| family | problems x seeds | RRT* / OMPL exact (pooled medians) | per-problem ratio: median / max | "
        "b-RRT* / OMPL exact | RRT* / OMPL discrete | median s: ours RRT* | median s: OMPL exact | "
        "median s: OMPL discrete | success ours / OMPL exact / OMPL discrete |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for g, st in groups.items():
        pp = st["planners"]
        lines.append(
            f"| {g} | {st['problems']} x {S} | **{st['brrt_RRTstar_vs_ompl_RRTstar_exact']:.3f}** | "
            f"{st['brrt_RRTstar_vs_ompl_RRTstar_exact_per_problem_median']:.3f} / "
            f"{st['brrt_RRTstar_vs_ompl_RRTstar_exact_per_problem_max']:.3f} | "
            f"{st['brrt_bRRTstar_vs_ompl_RRTstar_exact']:.3f} | {st['brrt_RRTstar_vs_ompl_RRTstar']:.3f} | "
            f"{pp['brrt_RRTstar']['median_time_s']:.4f} | {pp['ompl_RRTstar_exact']['median_time_s']:.4f} | "
            f"{pp['ompl_RRTstar']['median_time_s']:.4f} | {pp['brrt_RRTstar']['success']:.0%} / "
            f"{pp['ompl_RRTstar_exact']['success']:.0%} / {pp['ompl_RRTstar']['success']:.0%} |"
        )
    for key, title in (("tree_ratio_oracle", "the paper's Algorithm 2: p_goal 0.2, p_bottleneck 0.4"),
                       ("tree_ratio_oracle_code", "the paper's code: p_goal 0.3, p_bottleneck 0.5")):
        lines += [
            "",
            f"## Tree size: b-RRT* (oracle bottlenecks; {title}) / goal-biased RRT* (ours, same seeds)",
            "",
            f"Ratio of the median tree sizes pooled over the problems' runs (< 0.5: at most half the tree); bootstrap "
            f"95 % interval over problems and seeds ({N_BOOT} draws).",
            "",
            "| family | problems x seeds | tree ratio (pooled medians) | bootstrap 95 % | per-problem ratio: median | "
            "median tree: RRT* | median tree: b-RRT* |",
            "|---|---:|---:|---:|---:|---:|---:|",
        ]
        for g, st in groups.items():
            t = st[key]
            lines.append(
                f"| {g} | {t['problems']} x {t['runs_per_problem']} | **{t['pooled_ratio']:.3f}** | "
                f"{t['bootstrap_95'][0]:.3f}-{t['bootstrap_95'][1]:.3f} | {t['per_problem_median_ratio']:.3f} | "
                f"{t['median_tree_brrt_RRTstar']:.0f} | {t['median_tree_brrt_bRRTstar']:.0f} |"
            )
    lines += [
        "",
        "## Per problem",
        "",
        "| problem | family (variant) | oracle points | planner | median time (s) | median tree size | success | "
        "median path length (m) |",
        "|---|---|---:|---|---:|---:|---:|---:|",
    ]
    for name, per in results.items():
        c = cases[name]
        fam = c["family"] + (f" ({c['variant']})" if c.get("variant") else "")
        for p in planners:
            s = per[p]
            pl = "-" if s["median_path_length"] is None else f"{s['median_path_length']:.3f}"
            lines.append(f"| {name} | {fam} | {len(c['bottlenecks'])} | {p} | {s['median_time_s']:.4f} | "
                         f"{s['median_tree_size']:.0f} | {s['success']:.0%} | {pl} |")
    atomic_write_text(path, "\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=None, help="seeds per problem (default 10; --quick: 3)")
    ap.add_argument("--time-limit", type=float, default=None, help="seconds per run (default 10; --quick: 3)")
    ap.add_argument("--scenes", type=int, default=None, help="scenes per family (default 3; --quick: 1)")
    ap.add_argument("--problems", type=int, default=None, help="problems per scene (default 2; --quick: 1)")
    ap.add_argument("--quick", action="store_true", help="a small run (smoke test of the whole benchmark)")
    ap.add_argument("--warm-up", type=float, default=WARM_UP_S,
                    help=f"seconds: each OMPL worker's untimed solve of the first problem with each OMPL planner, "
                         f"before its timed runs (default {WARM_UP_S}; 0: none, the OMPL stream of the reports "
                         "before 2026-12-24)")
    ap.add_argument("--out", type=Path, default=None,
                    help="folder for bench_planners.{json,md,log} (default reports/, where the committed ones are "
                         "replaced; --quick: data/benchmarks/bench_planners_quick/, so a smoke test leaves them)")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--seed", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--cases-file", default="", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    q = args.quick
    seeds = args.seeds if args.seeds is not None else (3 if q else 10)
    time_limit = args.time_limit if args.time_limit is not None else (3.0 if q else 10.0)
    n_scenes = args.scenes if args.scenes is not None else (1 if q else 3)
    n_problems = args.problems if args.problems is not None else (1 if q else 2)
    for flag, value in (("--seeds", seeds), ("--scenes", n_scenes), ("--problems", n_problems)):
        if value < 1:
            ap.error(f"{flag} must be at least 1, got {value}")
    if not (time_limit > 0 and np.isfinite(time_limit)):
        ap.error(f"--time-limit must be a positive number of seconds, got {time_limit}")
    if not (args.warm_up >= 0 and np.isfinite(args.warm_up)):
        ap.error(f"--warm-up must be 0 or a positive number of seconds, got {args.warm_up}")
    if args.out is None:
        args.out = ROOT / ("data/benchmarks/bench_planners_quick" if q else "reports")
    if args.out.exists() and not args.out.is_dir():  # before the runs, not after them
        ap.error(f"--out {args.out}: is a file; give the folder for bench_planners.{{json,md,log}}")
    if args.worker:
        worker(args.seed, time_limit, args.cases_file, args.warm_up)
        return 0
    from brrt.evaluation.ompl_baseline import write_benchmark_log

    t_start = time.time()
    cases = build_cases(n_scenes, n_problems)
    ompl_configs = dict(OMPL_CONFIGS)
    planners = [*OURS, *ompl_configs]
    runs: dict[str, dict[str, list[dict[str, Any]]]] = {s: {p: [] for p in planners} for s in cases}
    warm_ups: list[dict[str, Any]] = []
    loads = [os.getloadavg()[0]]
    with tempfile.TemporaryDirectory() as tmp:
        cases_file = str(Path(tmp) / "cases.pkl")
        with open(cases_file, "wb") as fh:
            pickle.dump(cases, fh)

        def run_ompl(seed: int) -> None:
            cmd = [sys.executable, __file__, "--worker", "--seed", str(seed), "--time-limit", str(time_limit),
                   "--cases-file", cases_file, "--warm-up", repr(args.warm_up)]
            res = subprocess.run(cmd, capture_output=True, text=True)
            if res.returncode != 0:  # the worker's own error, not only CalledProcessError's command line
                sys.stderr.write(res.stderr)
                raise SystemExit(f"bench_planners: the OMPL worker for seed {seed} failed (exit {res.returncode})")
            out = res.stdout
            for line in out.splitlines():
                if line.startswith("{"):
                    row = json.loads(line)
                    if "warm_up" in row:  # untimed, discarded: only listed in the report's meta
                        warm_ups.append(row["warm_up"])
                        continue
                    runs[row.pop("case")][row.pop("planner")].append(row)

        def run_mine(seed: int) -> None:
            for name, case in cases.items():
                for p in OURS:
                    runs[name][p].append(run_ours(case, p, seed, time_limit))

        for seed in range(seeds):
            first, second = (run_ompl, run_mine) if seed % 2 == 0 else (run_mine, run_ompl)
            first(seed)
            loads.append(os.getloadavg()[0])
            second(seed)
            loads.append(os.getloadavg()[0])
            print(f"seed {seed} done ({time.time() - t_start:.0f} s, load {loads[-1]:.1f})", file=sys.stderr)
    total = time.time() - t_start
    results = {s: {p: summarise(r) for p, r in per.items()} for s, per in runs.items()}
    fams = [f for f in ("synthetic", *FAMILIES) if any(c["family"] == f for c in cases.values())]
    groups = {f: group_stats(runs, [n for n, c in cases.items() if c["family"] == f], planners) for f in fams}
    groups["families (no synthetic)"] = group_stats(runs, [n for n, c in cases.items() if c["family"] in FAMILIES],
                                                    planners)
    groups["overall"] = group_stats(runs, list(cases), planners)
    argv_s = shlex.join(sys.argv[1:] if argv is None else argv)
    meta = {
        "command": f".venv/bin/python benchmarks/bench_planners.py {argv_s}".strip(),
        "seeds": seeds, "time_limit_s": time_limit, "scenes_per_family": n_scenes, "problems_per_scene": n_problems,
        "step": STEP, "goal_bias": GOAL_BIAS, "reachability": "family workspace box (no IK)",
        "host": socket.gethostname(), "cpus": os.cpu_count(), "python": platform.python_version(),
        "date": datetime.now().isoformat(timespec="seconds"), "total_time_s": total,
        "load": {"start": loads[0], "end": loads[-1], "min": min(loads), "max": max(loads), "samples": loads},
        "planners": planners, "ompl_configs": ompl_configs,
        "warm_up": {
            "time_limit_s": args.warm_up, "case": next(iter(cases)) if args.warm_up > 0 else None,
            "planners": list(ompl_configs) if args.warm_up > 0 else [],
            "what": "each OMPL worker's untimed solve of the first problem with each OMPL planner before its timed "
                    "runs, the result discarded (not among the runs); 0: none" if args.warm_up > 0 else "none",
            "rng": "OMPL seeded first (seed + 1) as before; the warm-up's RNG objects take the seed generator's "
                   "first seeds, so the timed runs' OMPL stream is not --warm-up 0's (deterministic per seed)"
                   if args.warm_up > 0 else "OMPL seeded first (seed + 1); the timed runs take its first seeds",
            "solved": sum(bool(w["solved"]) for w in warm_ups), "runs": warm_ups,
        },
    }
    args.out.mkdir(parents=True, exist_ok=True)
    case_info = {n: {k: (v if k != "scene" else v.name) for k, v in c.items()} for n, c in cases.items()}
    atomic_write_text(args.out / "bench_planners.json",
                      json.dumps({"meta": meta, "groups": groups, "cases": case_info, "results": results}, indent=1))
    write_markdown(args.out / "bench_planners.md", results, groups, cases, meta)
    write_benchmark_log(
        args.out / "bench_planners.log",
        experiment="bench_planners",
        planners={f"{s}/{p}": r for s, per in runs.items() for p, r in per.items()},
        time_limit_s=time_limit,
        total_time_s=total,
        setup=f"problems: {', '.join(cases)}; step {STEP} m; goal bias {GOAL_BIAS}; seeds 0..{seeds - 1}; "
              f"OMPL warm-up {args.warm_up} s (untimed, not among the runs)",
        settings={"range": STEP, "goal_bias": GOAL_BIAS},
    )
    print((args.out / "bench_planners.md").read_text())
    return 0


if __name__ == "__main__":
    import _portable  # its one-line errors only: a timing benchmark keeps each library's own kernels

    with _portable.one_line_errors():
        raise SystemExit(main())
