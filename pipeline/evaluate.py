"""Stage `evaluate`: RRT*, b-RRT* (learned / oracle / random bottlenecks) and OMPL on the held-out problems.

    python pipeline/evaluate.py                                   # as `dvc repro evaluate` runs it
    python pipeline/evaluate.py evaluate.n_seeds=2 evaluate.world=geometry
    python pipeline/evaluate.py -m evaluate.p_goal=0.2,0.3 evaluate.p_bottleneck=0.4,0.5   # a sweep

Reads ``data/synth_scenes`` (eval split of ``problems.json``, each scene's ``scene.json``, ``octree.bt``,
``cloud.ply``, ``grid.npy``), ``data/reachability/reach_map.npz`` (the sampling domain), ``data/labels/eval`` (the
oracle's expert labels; the scenes' passage points stand in where a problem has none) and
``data/finetune/model.pt`` (the learned bottlenecks). Runs ``brrt.evaluation.benchmark`` and writes

* ``data/evaluate/runs.jsonl``: one row per run (planner, problem, seed, solved, planning_time_s, tree_size,
  iterations, collision_checks, path_length, arm_collision_free, dense_free, the raw path, ...);
* ``reports/evaluate.json`` (metrics: per family and overall reductions, success, medians with intervals),
  ``reports/evaluate.md`` (beside the paper's numbers), ``reports/evaluate_tree_size.csv``,
  ``reports/evaluate_time.csv`` (DVC plots) and ``reports/figures/evaluate/{tree_size,planning_time}.png``.

Sweeps: with ``evaluate.output_suffix`` set (``auto`` means ``p<p_goal>_<p_bottleneck>``), and always in a Hydra
multirun (``-m``; the suffix is then ``auto`` unless set), the outputs go to
``reports/sweeps/evaluate_<suffix>.{json,md}`` and ``data/evaluate_sweeps/runs_<suffix>.jsonl`` instead, so sweep
points do not overwrite each other or the stage's DVC outputs.
"""

from __future__ import annotations

import logging
import os
import platform
import socket
import time
from datetime import datetime
from pathlib import Path
from typing import Any, Callable, Optional

import numpy as np

from brrt.config import from_mapping
from brrt.errors import BrrtInputError, ConfigError
from brrt.evaluation.benchmark import (
    EvaluateSettings,
    learned_bottlenecks,
    load_eval_problems,
    oracle_bottlenecks,
    run_benchmark,
    write_runs,
)
from brrt.evaluation.metrics import summarize
from brrt.evaluation.report import summary_line, write_report
from brrt.manifest import read_manifest

try:
    from _stage import stage_main
except ImportError:  # imported as pipeline.evaluate (tests)
    from pipeline._stage import stage_main

log = logging.getLogger("evaluate")


def model_predictor(path: Path) -> Callable[[np.ndarray, Any, np.ndarray, np.ndarray], np.ndarray]:
    """``predict(grid, spec, start, goal)`` from a fine-tuned checkpoint (the grid spec must be the training one)."""
    from brrt.learning.predict import load_predictor

    if not Path(path).is_file():
        raise BrrtInputError(f"{path}: fine-tuned model missing; run the finetune stage first "
                             "(or leave b_rrt_star_learned out of evaluate.planners)")  # fmt: skip
    return load_predictor(path).predict_on


def _in_multirun() -> bool:
    try:
        from hydra.core.hydra_config import HydraConfig
        from hydra.types import RunMode

        return HydraConfig.initialized() and HydraConfig.get().mode == RunMode.MULTIRUN
    except Exception:  # outside a Hydra app (tests, library use)
        return False


def output_paths(s: EvaluateSettings, data: Path, reports: Path, multirun: bool = False) -> dict[str, Optional[Path]]:
    """Where this run writes: the stage's outputs, or a sweep point's (see the module notes)."""
    suffix = s.output_suffix or ("auto" if multirun else "")
    if suffix == "auto":
        suffix = s.sweep_suffix()
    if not suffix:
        return {
            "runs": data / "evaluate" / "runs.jsonl",
            "json": reports / "evaluate.json",
            "md": reports / "evaluate.md",
            "tree_csv": reports / "evaluate_tree_size.csv",
            "time_csv": reports / "evaluate_time.csv",
            "figures": reports / "figures" / "evaluate",
        }
    return {
        "runs": data / "evaluate_sweeps" / f"runs_{suffix}.jsonl",
        "json": reports / "sweeps" / f"evaluate_{suffix}.json",
        "md": reports / "sweeps" / f"evaluate_{suffix}.md",
        "tree_csv": None,
        "time_csv": None,
        "figures": None,
    }


def evaluate(
    s: EvaluateSettings,
    *,
    synth_dir: Path,
    reach_map_path: Optional[Path],
    labels_dir: Optional[Path],
    predict: Optional[Callable[..., np.ndarray]],
    robot: str,
    tool_radius: float,
    paths: dict[str, Optional[Path]],
    progress: Optional[bool] = None,
) -> dict[str, Any]:
    """Run the evaluation and write its files (``paths`` from :func:`output_paths`); returns evaluate.json's doc."""
    t0 = time.perf_counter()
    manifest = read_manifest(synth_dir, require=("octree_resolution",), tool_radius=tool_radius)
    resolution = float(manifest["octree_resolution"])
    problems = load_eval_problems(synth_dir, s.families, s.n_problems_per_family)
    oracle = oracle_bottlenecks(problems, labels_dir, synth_dir) if "b_rrt_star_oracle" in s.planners else None
    learned = None
    refused: dict[str, str] = {}
    if "b_rrt_star_learned" in s.planners:
        if predict is None:
            raise BrrtInputError("b_rrt_star_learned needs a predictor (data/finetune/model.pt)")
        learned = learned_bottlenecks(problems, synth_dir, predict, refused)
        for pid, why in refused.items():
            log.warning("evaluate: b_rrt_star_learned: problem %s refused by the predictor (%s): its runs are "
                        "recorded invalid", pid, why)  # fmt: skip
    rows = run_benchmark(
        problems, s, synth_dir=synth_dir, robot=robot, tool_radius=tool_radius, octree_resolution=resolution,
        reach_map_path=reach_map_path, oracle=oracle, learned=learned, progress=progress,
    )  # fmt: skip
    write_runs(paths["runs"], rows)  # type: ignore[arg-type]
    summary = summarize(rows, s.planners, s.families, n_boot=s.n_bootstrap, seed=s.seed)
    sources: dict[str, int] = {}
    for _, src in (oracle or {}).values():
        sources[src] = sources.get(src, 0) + 1
    meta = {
        "settings": s.to_dict(),
        "planners": list(s.planners),
        "n_runs": len(rows),
        "workers": s.workers,
        "robot": robot,
        "tool_radius": tool_radius,
        "octree_resolution": resolution,
        "oracle_sources": sources,
        "oracle_fallback_problems": sorted(pid for pid, (_, src) in (oracle or {}).items() if src != "labels"),
        "learned_refused_problems": dict(sorted(refused.items())),
        "total_time_s": time.perf_counter() - t0,
        "host": socket.gethostname(),
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "date": datetime.now().isoformat(timespec="seconds"),
    }
    doc = write_report(rows, summary, meta, json_path=paths["json"], md_path=paths["md"],  # type: ignore[arg-type]
                       tree_csv=paths["tree_csv"], time_csv=paths["time_csv"],
                       figures_dir=paths["figures"])  # fmt: skip
    md = os.path.relpath(paths["md"])  # the report as the user finds it from where the stage ran
    log.info("evaluate: %d runs in %.0f s; %s (%s)", len(rows), meta["total_time_s"], summary_line(summary),
             paths["md"] if md.startswith("..") else md)  # fmt: skip
    return doc


def run(cfg: dict, repo: Path) -> dict[str, Any]:
    if "evaluate" not in cfg:
        raise ConfigError("config section 'evaluate' is missing (conf/config.yaml needs `- evaluate: default`)")
    s = from_mapping(EvaluateSettings, cfg["evaluate"], "evaluate")
    for key in s.without_effect():
        log.warning("evaluate.%s=%r has no effect with evaluate.planners=%s and evaluate.world=%s", key,
                    getattr(s, key), list(s.planners), s.world)  # fmt: skip
    tool_radius = cfg["robot"]["tool_radius"]
    if isinstance(tool_radius, bool) or not isinstance(tool_radius, (int, float)) or not tool_radius > 0:
        raise ConfigError(f"config key 'robot.tool_radius' must be a positive number, got {tool_radius!r}")
    data = repo / cfg["paths"]["data"]
    reports = repo / cfg["paths"]["reports"]
    predict = model_predictor(data / "finetune" / "model.pt") if "b_rrt_star_learned" in s.planners else None
    return evaluate(
        s,
        synth_dir=data / "synth_scenes",
        reach_map_path=data / "reachability" / "reach_map.npz",
        labels_dir=data / "labels",
        predict=predict,
        robot=str(cfg["robot"]["name"]),
        tool_radius=float(tool_radius),
        paths=output_paths(s, data, reports, multirun=_in_multirun()),
    )


if __name__ == "__main__":
    stage_main(run, "evaluate")
