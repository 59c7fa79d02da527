"""Scene synthesis for the pipeline's first stage: scenes, problems and sensed descriptors of a whole dataset.

Library code (no DVC, no Hydra): :func:`synthesize` takes typed settings and output paths. Each scene is an
independent job seeded from ``(seed stream, family, index, attempt)``, so results do not depend on the number
of worker processes or their scheduling, and the same settings give byte-identical files.

Layout of ``out_dir``::

    manifest.json                 robot, tool radius, sensing configuration, grid spec, counts
    problems.json                 {"train": [...], "eval": [...]}: id, scene, family, start, goal, seed
    scenes/<scene_id>/scene.json  obstacles (brrt scene format), metadata: family, passages, regions
    scenes/<scene_id>/cloud.ply   sensed cloud, robot frame, cropped, down-sampled, robot removed
    scenes/<scene_id>/grid.npy    float32 32x32x32 in [-1, 1]  (+ grid.json: origin, voxel_size, shape)
    scenes/<scene_id>/octree.bt   OctoMap binary of the cloud
"""

from __future__ import annotations

import dataclasses
import math
import os
import time
import warnings
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterable, Iterator, Mapping

import numpy as np

from brrt.atomic import atomic_directory, atomic_write_json
from brrt.errors import BrrtInputError, ConfigError
from brrt.parallel import process_pool
from brrt.progress import progress_bar
from brrt.settings import (
    FAMILY_NAMES,
    GridSettings,
    OctreeSettings,
    PreprocessSettings,
    RobotSettings,
    SceneSettings,
    SensorSettings,
)

SPLIT_STREAM = {"train": 1, "eval": 2}
MAX_SCENE_ATTEMPTS = 20
MIN_SCENE_POINTS = 500  # a scene whose sensed cloud (robot removed) has fewer points is redrawn
SENSED_TOPUP_ROUNDS = 3  # rounds of fresh problems for those whose start or goal the sensed octree blocks


@dataclass(frozen=True)
class SynthSettings:
    seed: int
    robot: RobotSettings
    scene: SceneSettings
    sensor: SensorSettings
    preprocess: PreprocessSettings
    grid: GridSettings
    octree: OctreeSettings

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any]) -> "SynthSettings":
        """The settings from a plain config mapping with the keys ``seed``, ``robot``, ``scene``, ``sensor``,
        ``preprocess``, ``grid`` and ``octree`` (``params.yaml``'s layout); unknown keys inside a section raise."""
        from brrt.config import from_mapping

        seed = cfg["seed"]
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigError(f"config key 'seed' must be an integer >= 0, got {seed!r}")
        scene = from_mapping(SceneSettings, cfg["scene"], "scene")
        if not scene.families:
            raise ConfigError("config key 'scene.families' is empty: there would be no held-out problems to evaluate")
        if scene.n_train > 0 and not scene.train_families:
            raise ConfigError(f"config key 'scene.train_families' is empty, with scene.n_train {scene.n_train}")
        return cls(
            seed=seed,
            robot=from_mapping(RobotSettings, cfg["robot"], "robot"),
            scene=scene,
            sensor=from_mapping(SensorSettings, cfg["sensor"], "sensor"),
            preprocess=from_mapping(PreprocessSettings, cfg["preprocess"], "preprocess"),
            grid=from_mapping(GridSettings, cfg["grid"], "grid"),
            octree=from_mapping(OctreeSettings, cfg["octree"], "octree"),
        )


@dataclass(frozen=True)
class SceneJob:
    split: str
    family: str
    index: int
    n_problems: int

    @property
    def scene_id(self) -> str:
        return f"{self.split}-{self.family}-{self.index:04d}"


def split_counts(total: int, families: Iterable[str]) -> dict[str, int]:
    """Spread ``total`` problems evenly over ``families`` (the first ones take the remainder)."""
    fams = list(families)
    base, extra = divmod(total, len(fams))
    return {f: base + (1 if i < extra else 0) for i, f in enumerate(fams)}


def plan_jobs(scene: SceneSettings) -> list[SceneJob]:
    """Every scene the dataset needs, in a fixed order."""
    jobs: list[SceneJob] = []
    per_split = {
        "train": split_counts(scene.n_train, scene.train_families),
        "eval": {f: scene.n_eval_per_family for f in scene.families},
    }
    for split, counts in per_split.items():
        for family, n in counts.items():
            n_scenes = math.ceil(n / scene.problems_per_scene)
            for i in range(n_scenes):
                k = min(scene.problems_per_scene, n - i * scene.problems_per_scene)
                if k > 0:
                    jobs.append(SceneJob(split, family, i, k))
    return jobs


def job_rng(settings: SynthSettings, job: SceneJob, attempt: int) -> np.random.Generator:
    stream = settings.scene.train_seed if job.split == "train" else settings.scene.eval_seed
    return np.random.default_rng(
        [settings.seed, stream, SPLIT_STREAM[job.split], FAMILY_NAMES.index(job.family), job.index, attempt]
    )


# --- per-process state: each worker loads the robot once -------------------------------------------------
_WORKER: dict[str, Any] = {}


def _context(settings: SynthSettings) -> dict[str, Any]:
    key = (settings.robot.name,)
    if _WORKER.get("key") != key:
        from brrt.robots.catalog import load_robot
        robot = load_robot(settings.robot.name)
        q_home = robot.q_home if settings.robot.home is None else np.asarray(settings.robot.home, dtype=float)
        if len(q_home) != robot.nq:
            raise BrrtInputError(f"config key 'robot.home': expected {robot.nq} joint values, got {len(q_home)}")
        rotation = robot.default_tool_rotation()
        from brrt.scenes.problems import ik_reachable

        _WORKER.update(
            key=key,
            robot=robot,
            q_home=q_home,
            rotation=rotation,
            # tool-sphere problems as in the paper: IK at the fixed orientation, self-collision free; the whole
            # arm against the scene is checked (and reported) on the planned trajectory, not here: an arm
            # posture through a wall's opening is what the narrow_circular family asks for
            # warm-started from the catalog's home, not robot.home (the sensing configuration, which may be a pose
            # folded out of the cameras' way, far from the planning orientation)
            reachable=ik_reachable(robot, rotation, q0=robot.q_home),
        )
    return _WORKER


def family_params(robot: Any, settings: SynthSettings) -> Any:
    from brrt.scenes.families import FamilyParams

    # The reach is estimated by FK sampling; its last bits differ between processes with different BLAS
    # threading, so it is rounded to the micrometre to keep scenes byte-identical across worker counts.
    reach = round(float(robot.reach_radius()), 6)
    shoulder_z = round(float(np.asarray(robot.shoulder_position(), dtype=float)[2]), 6)
    return FamilyParams.for_robot(robot, tool_radius=settings.robot.tool_radius, reach=reach,
                                  shoulder_height=shoulder_z)


def run_job(settings: SynthSettings, job: SceneJob, out_root: Path) -> dict[str, Any]:
    """Generate one scene with its problems, sense it, write its files; return its record for the report."""
    from brrt.geometry.scene_io import save_scene
    from brrt.planning.collision import SceneChecker
    from brrt.scenes.families import generate_scene
    from brrt.scenes.problems import ProblemSamplingWarning, sample_problems
    from brrt.sensing.sense import sense_scene, write_sensed

    ctx = _context(settings)
    params = family_params(ctx["robot"], settings)
    t_start = time.perf_counter()
    rejected: dict[str, int] = {"problems": 0, "view": 0, "sensed": 0, "sensed_endpoints": 0}
    for attempt in range(MAX_SCENE_ATTEMPTS):
        rng = job_rng(settings, job, attempt)
        scene = generate_scene(job.family, rng, params, name=job.scene_id)
        checker = SceneChecker(scene, settings.robot.tool_radius)
        with warnings.catch_warnings():  # a shortfall is handled here: the scene is redrawn
            warnings.simplefilter("ignore", ProblemSamplingWarning)
            problems = sample_problems(
                scene,
                job.n_problems,
                rng,
                checker=checker,
                reachable=ctx["reachable"],
                tool_radius=settings.robot.tool_radius,
                min_distance=settings.scene.min_distance,
                max_tries=settings.scene.max_tries,
                scene_id=job.scene_id,
                require_passage=True,  # families with openings: only problems that must pass one of them
            )
        if len(problems) < job.n_problems:
            rejected["problems"] += 1
            continue
        scene = type(scene)(scene.obstacles, name=scene.name, metadata={**scene.metadata, "attempt": attempt})
        t_scene = time.perf_counter() - t_start
        try:
            sensed = sense_scene(
                scene, ctx["robot"], ctx["q_home"], settings.sensor, settings.preprocess, settings.grid,
                settings.octree, rng,
            )
        except BrrtInputError:  # e.g. an obstacle right in front of the lens: the camera sees nothing
            sensed = None
        if sensed is None or len(sensed.points) < MIN_SCENE_POINTS:
            rejected["view"] += 1
            continue
        # Every problem must also be posable in the sensed world: start and goal clear of the scene's own octree by
        # the tool radius plus the default safety margin (what the evaluate stage plans with). Problems that are
        # not are replaced by fresh draws (counted in the report), a few rounds at most, else the scene is redrawn.
        problems = _sensed_valid(problems, sensed, settings, rejected)
        for _ in range(SENSED_TOPUP_ROUNDS):
            if len(problems) >= job.n_problems:
                break
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", ProblemSamplingWarning)
                more = sample_problems(
                    scene, job.n_problems - len(problems), rng, checker=checker, reachable=ctx["reachable"],
                    tool_radius=settings.robot.tool_radius, min_distance=settings.scene.min_distance,
                    max_tries=settings.scene.max_tries, scene_id=job.scene_id, require_passage=True,
                )  # fmt: skip
            problems += _sensed_valid(more, sensed, settings, rejected)
        if len(problems) < job.n_problems:
            rejected["sensed"] += 1
            continue
        problems = [dataclasses.replace(p, id=f"{job.scene_id}-{k:03d}") for k, p in enumerate(problems)]
        break
    else:
        raise BrrtInputError(  # the settings ask for what the family cannot give: one line, not a worker's traceback
            f"{job.scene_id}: no scene of family {job.family!r} in {MAX_SCENE_ATTEMPTS} attempts gave "
            f"{job.n_problems} non-trivial problems and a usable view (rejected: {rejected}; "
            f"scene.max_tries={settings.scene.max_tries}, scene.min_distance={settings.scene.min_distance})"
        )
    scene_dir = out_root / "scenes" / job.scene_id
    scene_dir.mkdir(parents=True, exist_ok=True)
    save_scene(scene, scene_dir / "scene.json")
    write_sensed(sensed, scene_dir)
    grid = sensed.grid
    return {
        "scene_id": job.scene_id,
        "split": job.split,
        "family": job.family,
        "n_obstacles": len(scene.obstacles),
        "n_points_raw": int(sensed.n_raw),
        "n_points": int(len(sensed.points)),
        "grid_occupied_fraction": float(np.mean(grid > 0)),
        "grid_free_fraction": float(np.mean(grid < 0)),
        "self_filter": sensed.self_filter,
        "problems": [p.to_dict() for p in problems],
        "attempts": attempt + 1,
        "rejected": rejected,
        "timings": {**sensed.timings, "scene_and_problems_s": t_scene},
    }


def _sensed_valid(problems: list[Any], sensed: Any, settings: SynthSettings, rejected: dict[str, int]) -> list[Any]:
    """The problems whose start and goal are clear of the sensed octree by tool radius + default margin."""
    from brrt.geometry.octree import fcl_octree
    from brrt.planning.collision import OctreeChecker
    from brrt.planning.pipeline import default_sensed_margin

    if not problems:
        return []
    r = settings.robot.tool_radius + default_sensed_margin(settings.octree.resolution)
    checker = OctreeChecker(fcl_octree(sensed.octree), r)
    P = np.array([[p.start, p.goal] for p in problems], dtype=np.float64).reshape(-1, 3)
    ok = np.asarray(checker.points_free(P), dtype=bool).reshape(-1, 2).all(axis=1)
    rejected["sensed_endpoints"] += int((~ok).sum())
    return [p for p, k in zip(problems, ok) if k]


def _run_job_star(args: tuple[SynthSettings, SceneJob, Path]) -> dict[str, Any]:
    return run_job(*args)


def _map_jobs(settings: SynthSettings, jobs: list[SceneJob], out_root: Path, workers: int) -> Iterator[dict]:
    args = [(settings, job, out_root) for job in jobs]
    if workers <= 1 or len(jobs) <= 1:
        yield from map(_run_job_star, args)
        return
    with process_pool(workers) as pool:
        yield from pool.map(_run_job_star, args, chunksize=1)


def _summary(values: list[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {"mean": float("nan"), "min": float("nan"), "max": float("nan")}
    return {"mean": float(a.mean()), "median": float(np.median(a)), "min": float(a.min()), "max": float(a.max())}


def build_report(settings: SynthSettings, records: list[dict[str, Any]], wall_s: float) -> dict[str, Any]:
    from brrt.scenes.problems import Problem, problem_stats

    report: dict[str, Any] = {"splits": {}, "self_filter": {}, "timings": {}}
    for split in ("train", "eval"):
        recs = [r for r in records if r["split"] == split]
        fams: dict[str, Any] = {}
        for fam in sorted({r["family"] for r in recs}):
            fr = [r for r in recs if r["family"] == fam]
            probs = [Problem.from_dict(p) for r in fr for p in r["problems"]]
            fams[fam] = {
                "n_scenes": len(fr),
                "n_problems": len(probs),
                "obstacles_per_scene": _summary([r["n_obstacles"] for r in fr]),
                "points_per_cloud": _summary([r["n_points"] for r in fr]),
                "grid_occupied_fraction": _summary([r["grid_occupied_fraction"] for r in fr]),
                "problems": problem_stats(probs),
            }
        report["splits"][split] = {
            "n_scenes": len(recs),
            "n_problems": sum(len(r["problems"]) for r in recs),
            "families": fams,
        }
    for method in ("colour", "kinematic"):
        # pooled over every scene's points (a scene where the robot is nearly hidden says little on its own)
        m = [r["self_filter"][method] for r in records]
        removed = sum(x["n_removed"] for x in m)
        robot_pts = sum(x["n_robot_true"] for x in m)
        hit = sum(x["n_true_removed"] for x in m)
        report["self_filter"][method] = {
            "precision": hit / removed if removed else 1.0,
            "recall": hit / robot_pts if robot_pts else 1.0,
            "n_robot_points": robot_pts,
            "n_removed": removed,
            "per_scene_precision": _summary([x["precision"] for x in m]),
            "per_scene_recall": _summary([x["recall"] for x in m]),
        }
    report["self_filter"]["used"] = settings.preprocess.self_filter
    from brrt.planning.pipeline import default_sensed_margin

    report["sensed_validity"] = {
        "note": "problems drawn with start or goal not clear of the scene's sensed octree by tool radius + margin "
                "were replaced by fresh draws (scenes redrawn when that failed)",
        "margin": default_sensed_margin(settings.octree.resolution),
        "cameras": 1 + len(settings.sensor.extra_views),
        "problems_replaced": sum(int(r["rejected"].get("sensed_endpoints", 0)) for r in records),
        "scenes_redrawn": sum(int(r["rejected"].get("sensed", 0)) for r in records),
    }  # fmt: skip
    keys = sorted({k for r in records for k in r["timings"]})
    report["timings"] = {
        "note": "wall-clock seconds; the only part of this report that differs between identical runs",
        "total_s": wall_s,
        "per_scene": {k: _summary([r["timings"][k] for r in records]) for k in keys},
    }
    return report


def synthesize(
    settings: SynthSettings,
    out_dir: Path,
    report_path: Path,
    figures_dir: Path | None = None,
    workers: int = 2,
    progress: bool | None = None,
) -> dict[str, Any]:
    """Build the whole dataset into ``out_dir`` (replaced atomically), write the report and previews."""
    jobs = plan_jobs(settings.scene)
    workers = max(1, min(workers, os.cpu_count() or 1))
    t0 = time.perf_counter()
    records: list[dict[str, Any]] = []
    with atomic_directory(out_dir) as tmp:
        bar = progress_bar(len(jobs), "synth_scenes", "scene", progress)
        for rec in _map_jobs(settings, jobs, tmp, workers):
            records.append(rec)
            bar.update(1)
        bar.close()
        ctx = _context(settings)
        problems = {
            split: [{**p, "scene": r["scene_id"]} for r in records if r["split"] == split for p in r["problems"]]
            for split in ("train", "eval")
        }
        atomic_write_json(tmp / "problems.json", problems)
        from brrt.sensing.sense import grid_spec

        atomic_write_json(
            tmp / "manifest.json",
            {
                "robot": asdict(settings.robot),
                "q_home": [float(v) for v in ctx["q_home"]],
                "tool_rotation": np.asarray(ctx["rotation"], dtype=float).round(12).tolist(),
                "grid": grid_spec(settings.grid).to_dict(),
                "octree_resolution": settings.octree.resolution,
                "octree": asdict(settings.octree),
                "sensor": asdict(settings.sensor),
                "preprocess": asdict(settings.preprocess),
                "seed": settings.seed,
                "scenes": [r["scene_id"] for r in records],
                "counts": {s: len(v) for s, v in problems.items()},
            },
        )
    wall = time.perf_counter() - t0
    report = build_report(settings, records, wall)
    atomic_write_json(report_path, report)
    if figures_dir is not None:
        from brrt.sensing.figures import write_previews

        write_previews(out_dir, records, figures_dir)
    return report
