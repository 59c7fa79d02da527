"""Stage `label_expert`: expert RRT* bottleneck labels for every training and held-out problem.

    python pipeline/label_expert.py                               # as `dvc repro label_expert` runs it
    python pipeline/label_expert.py label_expert.workers=4        # Hydra overrides over params.yaml

For each problem of ``data/synth_scenes/problems.json`` (both splits) a 10 % goal-biased RRT* plans on the exact
scene geometry with the tool sphere (``robot.tool_radius``), sampling the reach map
(``data/reachability/reach_map.npz``; ``label_expert.domain=workspace_box`` samples the scene's workspace box
instead, a stand-in for tests), stops at its first path, and the ``n_labels`` lowest-clearance points of that
path become the labels (``brrt.labelling.bottlenecks``). Problems run in spawned worker processes, each seeded
from ``(label_expert.seed, problem id)``, so results do not depend on the number of workers.

Resumable: every finished problem is cached as ``<paths.data>/.work/label_expert/<settings hash>/<id>.json``
(outside the stage's DVC output, which DVC deletes before a run). A re-run with the same settings, scenes, reach
map and numerics switches (``brrt.numerics``) skips cached problems. Problems without a path within the budget are
recorded and excluded.

Writes ``data/labels/{train,eval}/labels.npz + meta.json`` (``brrt.labelling.dataset``) and
``reports/labels.json``.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from collections import Counter
from concurrent.futures import FIRST_COMPLETED, wait
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Iterator, Literal

import numpy as np

from brrt.atomic import atomic_directory, atomic_write_json, dumps_json
from brrt.config import check_seed, from_mapping
from brrt.errors import BrrtInputError, ConfigError, SettingsError
from brrt.geometry.voxel_grid import GridSpec
from brrt.labelling.bottlenecks import ExpertSettings, label_job
from brrt.labelling.dataset import LabelEntry, build_label_dataset, save_label_dataset
from brrt.manifest import PROBLEM_KEYS, SYNTH_REMEDY, read_manifest, read_problems, read_scene_grid
from brrt.numerics import numerics_switches
from brrt.parallel import process_pool
from brrt.progress import progress_bar

try:
    from _stage import stage_main
except ImportError:  # imported as pipeline.label_expert (tests)
    from pipeline._stage import stage_main

log = logging.getLogger("label_expert")

SPLITS = ("train", "eval")
CACHE_VERSION = 1


@dataclass(frozen=True)
class LabelExpertSettings:
    """The ``label_expert`` config section (defaults here; ``conf/label_expert/default.yaml`` sets them)."""

    runs_per_problem: int = 1
    step: float = 0.05
    time_limit_s: float = 10.0
    max_iterations: int = 20000
    min_separation: float = 0.1
    clearance_spacing: float = 0.005
    n_labels: int = 3
    p_goal: float = 0.1
    seed: int = 0
    workers: int = 2
    domain: Literal["reach_map", "workspace_box"] = "reach_map"
    consensus: Literal["medoid", "cluster"] = "medoid"
    consensus_radius: float = 0.05

    def __post_init__(self) -> None:
        object.__setattr__(self, "seed", check_seed(self.seed, "label_expert.seed"))
        if self.consensus not in ("medoid", "cluster"):
            raise ConfigError("config key 'label_expert.consensus' must be 'medoid' or 'cluster', "
                              f"got {self.consensus!r}")
        if not self.consensus_radius > 0:
            raise ConfigError("config key 'label_expert.consensus_radius' must be positive, "
                              f"got {self.consensus_radius}")
        if self.runs_per_problem < 1:
            raise ConfigError(f"config key 'label_expert.runs_per_problem' must be >= 1, got {self.runs_per_problem}")
        if self.workers < 1:
            raise ConfigError(f"config key 'label_expert.workers' must be >= 1, got {self.workers}")
        try:
            self.expert()
        except BrrtInputError as exc:
            if isinstance(exc, SettingsError) and exc.field in {f.name for f in fields(self)}:
                raise ConfigError(f"config key 'label_expert.{exc.field}': {exc.reason}") from exc  # this key's name
            raise ConfigError(f"config section 'label_expert': {exc}") from exc

    def expert(self) -> ExpertSettings:
        return ExpertSettings(
            step=self.step, max_iterations=self.max_iterations, time_limit_s=self.time_limit_s, p_goal=self.p_goal,
            n_labels=self.n_labels, min_separation=self.min_separation, clearance_spacing=self.clearance_spacing,
        )  # fmt: skip


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def code_hash() -> str:
    """Hash of the source that computes a label (the labeller, the planner, scene reading): a code change under
    ``dvc repro`` must not reuse cached labels made by the old code."""
    import brrt.geometry.scene_io as scene_io
    import brrt.labelling.bottlenecks as labeller
    import brrt.planning as planning

    files = [Path(labeller.__file__), Path(scene_io.__file__), Path(scene_io.__file__).with_name("scene.py")]
    files += sorted(Path(planning.__file__).parent.glob("*.py"))
    files += sorted(Path(planning.__file__).parent.glob("*.c"))  # the compiled loop and collision tests
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def settings_key(s: LabelExpertSettings, tool_radius: float, domain_id: str) -> str:
    """Hash of everything that changes a problem's result except the problem and its scene (checked per file):
    the settings (less ``workers``: results do not depend on it), tool radius, domain, :func:`code_hash` and the
    numerics switches in force (:func:`brrt.numerics.numerics_switches`: with ``BRRT_NATIVE_SIMD=1`` on a machine
    with AVX-512 the same problem plans other trees)."""
    d = {k: v for k, v in asdict(s).items() if k != "workers"}
    blob = dumps_json(
        {"v": CACHE_VERSION, "settings": d, "tool_radius": float(tool_radius), "domain": domain_id, "code": code_hash(),
         "numerics": numerics_switches()}
    )  # fmt: skip
    return hashlib.sha256(blob.encode("utf-8")).hexdigest()[:16]


def _problem_record(p: dict) -> dict:
    return {k: p[k] for k in PROBLEM_KEYS}


def _load_cached(path: Path, record: dict, scene_hash: str) -> dict | None:
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except (FileNotFoundError, json.JSONDecodeError, UnicodeDecodeError):
        return None
    if not isinstance(d, dict) or d.get("problem") != record or d.get("scene_sha256") != scene_hash:
        return None
    return d.get("result")


def _run_jobs(jobs: list[dict], workers: int) -> Iterator[tuple[dict, dict]]:
    """Yield ``(job, result)`` as each finishes (any order)."""
    if workers <= 1 or len(jobs) <= 1:
        for job in jobs:
            yield job, label_job(job)
        return
    with process_pool(workers) as pool:
        pending = {pool.submit(label_job, job): job for job in jobs}
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                yield pending.pop(fut), fut.result()


def _summary(values: list[float]) -> dict[str, Any]:
    a = np.asarray([v for v in values if v is not None and np.isfinite(v)], dtype=float)
    if a.size == 0:
        return {"n": 0, "mean": None, "median": None, "min": None, "max": None}
    return {"n": int(a.size), "mean": float(a.mean()), "median": float(np.median(a)), "min": float(a.min()),
            "max": float(a.max())}


def _group_stats(items: list[tuple[dict, dict]], tool_radius: float) -> dict[str, Any]:
    ok = [r for _, r in items if r["success"]]
    pd = [r["passage_distance"] for r in ok if r["passage_distance"] is not None]
    return {
        "n_problems": len(items),
        "n_labelled": len(ok),
        "n_failed": len(items) - len(ok),
        "label_clearance": _summary([c for r in ok for c in r["label_clearance"]]),
        "label_clearance_lowest": _summary([min(r["label_clearance"]) for r in ok]),
        "label_separation": _summary([float(np.min(np.diff(r["label_s"]))) for r in ok if len(r["label_s"]) > 1]),
        "path_length": _summary([r["path_length"] for r in ok]),
        "tree_size": _summary([r["tree_size"] for r in ok]),
        "iterations": _summary([r["iterations"] for r in ok]),
        "passage_distance": _summary(pd),
        "label_near_passage_fraction": (float(np.mean(np.asarray(pd) <= 2.0 * tool_radius)) if pd else None),
    }


def label_expert(
    s: LabelExpertSettings,
    tool_radius: float,
    synth_dir: Path,
    out_dir: Path,
    report_path: Path,
    work_root: Path,
    reach_map_path: Path | None = None,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Label every problem of ``synth_dir`` (cached per problem under ``work_root``), write the datasets into
    ``out_dir`` (replaced whole) and the report; returns the report."""
    t0 = time.perf_counter()
    problems = read_problems(synth_dir, SPLITS)
    manifest = read_manifest(synth_dir, require=("grid",), tool_radius=tool_radius)
    spec = GridSpec.from_dict(manifest["grid"], where=f"{synth_dir / 'manifest.json'} key 'grid'")
    if s.domain == "reach_map":
        if reach_map_path is None or not Path(reach_map_path).is_file():
            raise BrrtInputError(
                f"{reach_map_path}: reach map missing; run the reachability stage first "
                f"(or set label_expert.domain=workspace_box to sample the scenes' workspace boxes)"
            )
        from brrt.reachability import load_reach_map

        reach = load_reach_map(reach_map_path)
        scene_robot = manifest.get("robot", {}).get("name", reach.robot)
        if reach.robot != scene_robot:
            raise BrrtInputError(f"{reach_map_path}: a reach map of robot {reach.robot!r}, but the scenes of "
                                 f"{synth_dir} were made for robot {scene_robot!r}; re-run the reachability "
                                 "stage")  # fmt: skip
        from brrt.robots.catalog import load_robot

        reach.check_robot(load_robot(scene_robot))  # its joints and IK solutions too: once, before any job
        domain: list = ["reach_map", str(Path(reach_map_path).resolve())]
        domain_id = "reach_map:" + _sha256(Path(reach_map_path))
    else:
        domain, domain_id = ["workspace_box"], "workspace_box"
    key = settings_key(s, tool_radius, domain_id)
    work = Path(work_root) / key
    work.mkdir(parents=True, exist_ok=True)

    scene_hash: dict[str, str] = {}
    results: dict[str, dict] = {}
    todo: list[dict] = []
    for split in SPLITS:
        for p in problems[split]:
            sid = p["scene"]
            spath = synth_dir / "scenes" / sid / "scene.json"
            if sid not in scene_hash:
                if not spath.is_file():
                    raise BrrtInputError(f"{spath}: missing (problem {p['id']!r}); {SYNTH_REMEDY}")
                scene_hash[sid] = _sha256(spath)
            rec = _problem_record(p)
            cached = _load_cached(work / f"{p['id']}.json", rec, scene_hash[sid])
            if cached is not None:
                results[p["id"]] = cached
                continue
            todo.append(
                {
                    "problem": rec, "split": split, "scene_path": str(spath), "domain": domain,
                    "tool_radius": float(tool_radius), "settings": s.expert().to_dict(),
                    "runs": s.runs_per_problem, "seed": s.seed, "consensus": s.consensus,
                    "consensus_radius": s.consensus_radius,
                }
            )  # fmt: skip
    n_cached = len(results)
    workers = max(1, min(s.workers, os.cpu_count() or 1))
    bar = progress_bar(len(todo), "label_expert", "problem", progress)
    for job, res in _run_jobs(todo, workers):
        rec = job["problem"]
        atomic_write_json(
            work / f"{rec['id']}.json",
            {"problem": rec, "scene_sha256": scene_hash[rec["scene"]], "settings_key": key, "result": res},
        )
        results[rec["id"]] = res
        bar.update(1)
    bar.close()

    for split in SPLITS:  # a split the expert solved none of has nothing to train or test on
        mine = [results[p["id"]] for p in problems[split]]
        if mine and not any(r["success"] for r in mine):
            reasons = Counter(str(r["message"]) for r in mine).most_common(2)
            raise BrrtInputError(
                f"label_expert: the expert solved none of the {len(mine)} {split} problems ("
                + "; ".join(f"{n} x {m!r}" for m, n in reasons)
                + "); see label_expert.max_iterations and the reach map (reports/reachability.json)"
            )

    # ---- assemble the datasets (order: problems.json) ----
    grids: dict[str, np.ndarray] = {}
    report: dict[str, Any] = {"splits": {}, "failures": []}
    with atomic_directory(out_dir) as tmp:
        for split in SPLITS:
            entries, items, failures = [], [], []
            for p in problems[split]:
                r = results[p["id"]]
                items.append((p, r))
                if not r["success"]:
                    failures.append({"id": p["id"], "family": p["family"], "split": split, "message": r["message"]})
                    continue
                sid = p["scene"]
                if sid not in grids:
                    g, gspec = read_scene_grid(synth_dir / "scenes" / sid)
                    if gspec != spec:
                        raise BrrtInputError(f"{synth_dir / 'scenes' / sid / 'grid.json'}: grid differs from "
                                             f"the manifest's; {SYNTH_REMEDY}")
                    grids[sid] = g
                entries.append(
                    LabelEntry(
                        problem_id=p["id"], scene_id=sid, family=p["family"], start=p["start"], goal=p["goal"],
                        labels=np.asarray(r["labels"], dtype=float),
                        label_clearance=np.asarray(r["label_clearance"], dtype=float),
                        path_length=float(r["path_length"]), tree_size=int(r["tree_size"]),
                    )
                )  # fmt: skip
            meta = {
                "split": split,
                "settings": {k: v for k, v in asdict(s).items() if k != "workers"},
                "tool_radius": float(tool_radius),
                "domain": domain_id,
                "settings_key": key,
                "failures": [f["id"] for f in failures],
                "source": {"problems_sha256": _sha256(synth_dir / "problems.json")},
            }
            ds = build_label_dataset(entries, grids, spec, s.n_labels, meta)
            save_label_dataset(ds, tmp / split, atomic=False)
            fams = sorted({p["family"] for p, _ in items})
            report["splits"][split] = {
                **_group_stats(items, tool_radius),
                "families": {f: _group_stats([it for it in items if it[0]["family"] == f], tool_radius) for f in fams},
            }
            report["failures"] += failures
    done = list(results.values())
    report["n_problems"] = sum(len(problems[k]) for k in SPLITS)
    report["n_failed"] = len(report["failures"])
    report["settings"] = {**asdict(s), "tool_radius": float(tool_radius), "domain_id": domain_id, "settings_key": key}
    report["timings"] = {
        "note": "wall-clock seconds (the only non-deterministic part); per problem as first computed, "
                "cached ones included",
        "total_s": time.perf_counter() - t0,
        "n_planned": len(todo),
        "n_cached": n_cached,
        "workers": workers,
        "per_problem_s": _summary([r["total_time_s"] for r in done]),
        "planning_s": _summary([r["planning_time_s"] for r in done if r["success"]]),
    }
    atomic_write_json(report_path, report)
    log.info(
        "label_expert: %d problems, %d failed, %d planned now, %d from cache, %.1f s",
        report["n_problems"], report["n_failed"], len(todo), n_cached, report["timings"]["total_s"],
    )  # fmt: skip
    return report


def run(cfg: dict, repo: Path) -> dict[str, Any]:
    if "label_expert" not in cfg:
        raise ConfigError("config section 'label_expert' is missing (conf/config.yaml needs `- label_expert: default`)")
    s = from_mapping(LabelExpertSettings, cfg["label_expert"], "label_expert")
    tool_radius = cfg["robot"]["tool_radius"]
    if isinstance(tool_radius, bool) or not isinstance(tool_radius, (int, float)) or not tool_radius > 0:
        raise ConfigError(f"config key 'robot.tool_radius' must be a positive number, got {tool_radius!r}")
    data = repo / cfg["paths"]["data"]
    return label_expert(
        s,
        float(tool_radius),
        synth_dir=data / "synth_scenes",
        out_dir=data / "labels",
        report_path=repo / cfg["paths"]["reports"] / "labels.json",
        work_root=data / ".work" / "label_expert",
        reach_map_path=data / "reachability" / "reach_map.npz",
    )


if __name__ == "__main__":
    stage_main(run, "label_expert")
