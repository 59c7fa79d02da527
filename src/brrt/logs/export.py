"""Run logs of selected planning runs: execute the plan, then one ``<run>.mcap`` and one ``<run>.rrd`` each.

For a run (a held-out problem, a planner variant, a seed) :func:`export_run`

1. re-plans the problem deterministically with :func:`brrt.planning.pipeline.plan_scene` (the search stops at
   its first path, so with ``max_iterations`` as the binding budget the same seed gives the same plan on any
   machine) and keeps the search tree (:func:`plan_with_tree`);
2. "executes" it: the plan's joint path (IK along the smoothed tool path, ``result["joint_path"]``) is
   time-parametrized within the robot's joint velocity limits (``robot.v_max * velocity_scale``) at
   ``rate_hz`` (>= 50 Hz) with :func:`brrt.planning.trajectory.time_parametrize` (:func:`execute`);
3. builds the :class:`~brrt.logs.run_log.RunLog` (the scene, its sensed cloud and 32³ grid, the tree, raw and
   smoothed paths, predicted vs expert bottlenecks, the trajectory) and writes it with
   :func:`~brrt.logs.write_mcap` and :func:`~brrt.logs.write_rrd`;
4. checks both files with the rerun CLI (:func:`check_mcap`, :func:`verify_rrd`, :func:`convert_mcap`).

Planner variants (:data:`PLANNER_VARIANTS`, the evaluate stage's names and meanings, with the samplers'
default settings, which are evaluate's): ``rrt_star`` (10 % goal-biased RRT*), ``b_rrt_star_oracle`` (b-RRT*
at label_expert's labels of the problem, or where it has none the scene generator's passages) and
``b_rrt_star_learned`` (b-RRT* at the fine-tuned network's prediction from the sensed grid). In the logs,
``plan/bottlenecks/predicted`` holds the points that guided b-RRT* (for ``rrt_star`` runs: the network's
prediction when a predictor is given, else nothing) and ``plan/bottlenecks/expert`` label_expert's labels of
the problem (when given); ``metadata["bottlenecks_predicted_source"]`` says which ("learned",
"oracle:labels", "oracle:passages" or "none"). Seeds: :func:`select_runs` gives run ``seed_index`` of a
problem the seed evaluate gives it (:func:`brrt.evaluation.benchmark.run_seed`), so with evaluate's world and
domain a log replays that evaluate run (exactly when the run found its path within evaluate's time limit).

The planning core is untouched: the tree is taken from the one :func:`~brrt.planning.rrt_star.solve` call that
``plan_scene`` makes (``plan_scene`` keeps only its size).
"""

from __future__ import annotations

import json
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Mapping, Optional, Sequence

import numpy as np

from brrt.config import check_seed
from brrt.errors import BrrtInputError, ConfigError
from brrt.logs.run_log import RunLog

__all__ = [
    "PLANNER_VARIANTS",
    "RunSpec",
    "ExportSettings",
    "SceneData",
    "select_runs",
    "load_scene_data",
    "load_expert_labels",
    "plan_with_tree",
    "execute",
    "run_log_from_result",
    "write_logs",
    "export_run",
    "rerun_cli",
    "check_mcap",
    "verify_rrd",
    "convert_mcap",
    "mcap_message_counts",
    "summarize",
]

#: variant -> (plan_scene planner, bottleneck source or None)
PLANNER_VARIANTS: dict[str, tuple[str, Optional[str]]] = {
    "rrt_star": ("rrt_star", None),
    "b_rrt_star_oracle": ("b_rrt_star", "oracle"),
    "b_rrt_star_learned": ("b_rrt_star", "learned"),
}
MIN_RATE_HZ = 50.0
_NAME_OK = re.compile(r"^[A-Za-z0-9_.\-]+$")


# ------------------------------------------------------------------------------------------------ settings
@dataclass(frozen=True)
class RunSpec:
    """One run to log: a held-out problem id, a planner variant, a planner seed."""

    problem: str
    planner: str
    seed: int = 0

    def __post_init__(self) -> None:
        if self.planner not in PLANNER_VARIANTS:
            raise ConfigError(f"config key 'export_logs.runs': unknown planner {self.planner!r} "
                              f"(known: {', '.join(PLANNER_VARIANTS)})")  # fmt: skip
        if not _NAME_OK.match(self.problem):
            raise ConfigError(f"config key 'export_logs.runs': problem id {self.problem!r} is not a file-name-safe id")
        object.__setattr__(self, "seed", check_seed(self.seed, "export_logs.runs.seed"))

    @property
    def name(self) -> str:
        """The run's name and the stem of its files: ``<problem>__<planner>__s<seed>``."""
        return f"{self.problem}__{self.planner}__s{self.seed}"


@dataclass(frozen=True)
class ExportSettings:
    """The ``export_logs`` config section (defaults here; ``conf/export_logs/default.yaml`` sets them)."""

    runs: tuple[RunSpec, ...] = ()
    per_family: int = 1
    planners: tuple[str, ...] = ("rrt_star", "b_rrt_star_learned")
    seed: int = 0
    seed_index: int = 0
    world: Literal["geometry", "sensed"] = "sensed"
    domain: Literal["reach_map", "workspace_box"] = "reach_map"
    step: float = 0.05
    time_limit_s: float = 30.0
    max_iterations: int = 20000
    rate_hz: float = 50.0
    velocity_scale: float = 1.0
    a_max: Optional[float] = None
    expert_labels: bool = True
    check: bool = True

    def __post_init__(self) -> None:
        for p in self.planners:
            if p not in PLANNER_VARIANTS:
                raise ConfigError(f"config key 'export_logs.planners': unknown planner {p!r} "
                                  f"(known: {', '.join(PLANNER_VARIANTS)})")  # fmt: skip
        if not self.runs and self.per_family < 1:
            raise ConfigError("config key 'export_logs.per_family' must be >= 1 when export_logs.runs is empty")
        if not self.runs and not self.planners:
            raise ConfigError("config key 'export_logs.planners' is empty (and export_logs.runs too): nothing to log")
        for key in ("seed", "seed_index"):
            object.__setattr__(self, key, check_seed(getattr(self, key), f"export_logs.{key}"))
        if not (math.isfinite(self.rate_hz) and self.rate_hz >= MIN_RATE_HZ):
            raise ConfigError(f"config key 'export_logs.rate_hz' must be >= {MIN_RATE_HZ:g}, got {self.rate_hz}")
        if not 0.0 < self.velocity_scale <= 1.0:
            raise ConfigError(f"config key 'export_logs.velocity_scale' must lie in (0, 1], got {self.velocity_scale}")
        if self.a_max is not None and not self.a_max > 0:
            raise ConfigError(f"config key 'export_logs.a_max' must be positive or null, got {self.a_max}")
        for key in ("step", "time_limit_s"):
            if not getattr(self, key) > 0:
                raise ConfigError(f"config key 'export_logs.{key}' must be positive, got {getattr(self, key)}")
        if self.max_iterations < 1:
            raise ConfigError(f"config key 'export_logs.max_iterations' must be >= 1, got {self.max_iterations}")
        names = [r.name for r in self.runs]
        if len(set(names)) != len(names):
            raise ConfigError("config key 'export_logs.runs': a run (problem, planner, seed) is listed twice")

    @property
    def bottleneck_sources(self) -> set[str]:
        """The bottleneck sources the selected planners need (the learned one also feeds every run's display)."""
        planners = [r.planner for r in self.runs] if self.runs else list(self.planners)
        return {src for p in planners if (src := PLANNER_VARIANTS[p][1]) is not None}


def select_runs(problems: Sequence[Mapping[str, Any]], settings: ExportSettings) -> list[RunSpec]:
    """The runs to log: ``settings.runs`` (each problem must be among ``problems``; seeds as given) or, when
    empty, the first ``per_family`` problems of each family (in ``problems`` order) times ``settings.planners``,
    each at evaluate's seed of its run ``seed_index`` (``run_seed(seed, problem id, seed_index)``)."""
    from brrt.evaluation.benchmark import run_seed

    ids = [str(p["id"]) for p in problems]
    if settings.runs:
        for r in settings.runs:
            if r.problem not in ids:
                raise BrrtInputError(f"config key 'export_logs.runs': problem {r.problem!r} is not a held-out problem "
                                     f"(known: {', '.join(ids[:6])}{', ...' if len(ids) > 6 else ''})")  # fmt: skip
        return list(settings.runs)
    taken: dict[str, int] = {}
    out = []
    for p in problems:
        fam = str(p["family"])
        if taken.get(fam, 0) >= settings.per_family:
            continue
        taken[fam] = taken.get(fam, 0) + 1
        k_seed = run_seed(settings.seed, str(p["id"]), settings.seed_index)
        out += [RunSpec(str(p["id"]), planner, k_seed) for planner in settings.planners]
    if not out:
        raise BrrtInputError("export_logs: no held-out problems to log (problems.json has an empty 'eval' list)")
    return out


# ------------------------------------------------------------------------------------------------- inputs
@dataclass(frozen=True, eq=False)
class SceneData:
    """One synth_scenes scene directory: obstacles, sensed cloud, grid, OctoMap bytes, oracle passages."""

    scene: Any
    cloud_points: np.ndarray
    cloud_colors: Optional[np.ndarray]
    grid: Optional[np.ndarray]
    grid_spec: Any
    octree: Optional[bytes] = None
    passages: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))


def load_scene_data(scene_dir: str | os.PathLike) -> SceneData:
    """Read ``scene.json``, ``cloud.ply``, ``grid.npy``/``grid.json`` and ``octree.bt`` (the last three optional)."""
    from brrt.geometry.scene_io import load_scene, read_point_cloud
    from brrt.manifest import SYNTH_MISSING, read_scene_grid

    d = Path(scene_dir)
    if not (d / "scene.json").is_file():
        raise BrrtInputError(f"{d / 'scene.json'}: {SYNTH_MISSING}")
    scene = load_scene(d / "scene.json")
    points, colors = (np.zeros((0, 3)), None)
    if (d / "cloud.ply").is_file():
        points, colors = read_point_cloud(d / "cloud.ply")
    grid, spec = (None, None)
    if (d / "grid.npy").is_file():
        grid, spec = read_scene_grid(d)
    octree = (d / "octree.bt").read_bytes() if (d / "octree.bt").is_file() else None
    passages = np.asarray((scene.metadata or {}).get("passages") or np.zeros((0, 3)), dtype=np.float64).reshape(-1, 3)
    return SceneData(scene, np.asarray(points, dtype=np.float64), colors, grid, spec, octree, passages)


def load_expert_labels(labels_dir: str | os.PathLike) -> dict[str, np.ndarray]:
    """``problem id -> (k, 3)`` expert bottleneck labels (m) from a label_expert split directory."""
    from brrt.labelling.dataset import load_label_dataset

    ds = load_label_dataset(labels_dir)
    labels = ds.labels_m()
    return {str(pid): labels[i] for i, pid in enumerate(ds.problem_ids)}


# ----------------------------------------------------------------------------------------------- planning
def plan_with_tree(world: Any, start: Any, goal: Any, **kwargs: Any) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    """:func:`~brrt.planning.pipeline.plan_scene` plus its search tree: ``(result, tree_positions, tree_parents)``
    (the result without its ``tree`` entry, so it stays JSON-ready)."""
    from brrt.planning.pipeline import plan_scene

    result = plan_scene(world, start, goal, keep_tree=True, **kwargs)
    tree = result.pop("tree")
    return result, tree["positions"], tree["parents"]


def execute(result: Mapping[str, Any], robot: Any, *, rate_hz: float = 50.0, velocity_scale: float = 1.0,
            a_max: Optional[float] = None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """The executed trajectory ``(t, Q)`` of a plan result: its joint path (continuous IK along the smoothed
    tool path) time-parametrized within ``velocity_scale * robot.v_max`` at ``rate_hz`` (>= 50 Hz). Empty
    arrays when the plan has no joint path (unsolved, or IK could not follow it)."""
    from brrt.planning.trajectory import time_parametrize

    if not (math.isfinite(float(rate_hz)) and float(rate_hz) >= MIN_RATE_HZ):
        raise BrrtInputError(f"rate_hz: the trajectory is sampled at {MIN_RATE_HZ:g} Hz or more, got {rate_hz!r}")
    Q = np.asarray(result.get("joint_path") or [], dtype=np.float64)
    if Q.size == 0:
        return np.zeros(0), np.zeros((0, int(robot.nq)))
    if Q.ndim != 2 or Q.shape[1] != int(robot.nq):
        raise BrrtInputError(f"joint_path: expected (M, {robot.nq}) joint values, got shape {Q.shape}")
    return time_parametrize(Q, np.asarray(robot.v_max, dtype=np.float64), rate_hz=float(rate_hz), a_max=a_max,
                            velocity_scale=float(velocity_scale))  # fmt: skip


def run_log_from_result(
    name: str,
    result: Mapping[str, Any],
    robot: Any,
    *,
    t: Any = None,
    Q: Any = None,
    tree_positions: Any = None,
    tree_parents: Any = None,
    scene: Any = None,
    cloud_points: Any = None,
    cloud_colors: Any = None,
    grid: Any = None,
    grid_spec: Any = None,
    bottlenecks_predicted: Any = None,
    bottlenecks_expert: Any = None,
    metadata: Optional[Mapping[str, Any]] = None,
) -> RunLog:
    """A :class:`RunLog` from a ``plan_scene`` result dict and what the run saw (scene, cloud, grid)."""
    from brrt.geometry.scene import Scene

    # no wall-clock values (planning_time_s, timings): the same run gives the same MCAP bytes
    keys = ("solved", "planner", "seed", "tree_size", "iterations", "path_length",
            "smoothed_length", "min_clearance", "joint_path_ok", "joint_path_reason", "arm_collision_free",
            "message", "world", "world_source")  # fmt: skip
    meta = {k: result.get(k) for k in keys if k in result}
    meta.update(metadata or {})
    return RunLog(
        name=name,
        robot=robot.name,
        scene=scene if scene is not None else Scene(),
        cloud_points=cloud_points,
        cloud_colors=cloud_colors,
        grid=grid,
        grid_spec=grid_spec,
        tree_positions=tree_positions,
        tree_parents=tree_parents,
        path=result.get("waypoints") or None,
        path_smoothed=result.get("smoothed") or None,
        bottlenecks_predicted=bottlenecks_predicted,
        bottlenecks_expert=bottlenecks_expert,
        t=t if t is not None and np.size(t) else None,
        Q=Q if Q is not None and np.size(Q) else None,
        start=result.get("start"),
        goal=result.get("goal"),
        tool_radius=float(result.get("tool_radius") or 0.0),
        metadata=meta,
    )


# ---------------------------------------------------------------------------------------------- rerun CLI
def rerun_cli() -> str:
    """The ``rerun`` executable of this environment (next to the interpreter, else on PATH)."""
    exe = Path(sys.executable).with_name("rerun")
    found = str(exe) if exe.exists() else shutil.which("rerun")
    if found is None:
        raise BrrtInputError("the rerun CLI (rerun-sdk, the 'logs' extras) is not installed; "
                             "set export_logs.check=false to skip the file checks")  # fmt: skip
    return found


def _rerun(*args: str, timeout: float = 300.0) -> subprocess.CompletedProcess:
    return subprocess.run([rerun_cli(), *args], capture_output=True, text=True, timeout=timeout)


def check_mcap(path: str | os.PathLike) -> dict[str, Any]:
    """``rerun mcap check --full``: ``{"ok", "returncode", "topics": {topic: status}, "problems": [lines]}``.

    rerun 0.41 exits 0 even when its table reports PROBLEM rows, so the table is parsed: ``ok`` needs exit 0,
    at least one topic, every topic "ok" and no PROBLEM anywhere in the output."""
    res = _rerun("mcap", "check", "--full", str(path))
    text = res.stdout + res.stderr
    topics = {topic: status for status, topic in re.findall(r"^(\w+)\s+\d+\s+\d+\s+(/\S+)", res.stdout, flags=re.M)}
    problems = [line.strip() for line in text.splitlines() if "PROBLEM" in line]
    ok = res.returncode == 0 and bool(topics) and set(topics.values()) == {"ok"} and not problems
    return {"ok": bool(ok), "returncode": res.returncode, "topics": dict(sorted(topics.items())), "problems": problems}


def verify_rrd(path: str | os.PathLike) -> dict[str, Any]:
    """``rerun rrd verify``: ``{"ok", "returncode", "output"}`` (the output's last lines)."""
    res = _rerun("rrd", "verify", str(path))
    tail = "\n".join((res.stdout + res.stderr).strip().splitlines()[-5:])
    return {"ok": res.returncode == 0, "returncode": res.returncode, "output": tail}


def convert_mcap(path: str | os.PathLike) -> dict[str, Any]:
    """``rerun mcap convert`` into a temporary ``.rrd``, read back: ``{"ok", "returncode", "tf_rows",
    "tf_children", "cloud_points"}`` (Transform3D rows on ``/tf`` and Points3D positions on ``/scene/cloud``)."""
    import rerun as rr

    with tempfile.TemporaryDirectory(prefix="brrt-convert-") as tmp:
        out = Path(tmp) / "converted.rrd"
        res = _rerun("mcap", "convert", str(path), "-o", str(out), "--application-id", "brrt")
        tf_rows, children, cloud = 0, set(), 0
        if res.returncode == 0 and out.is_file():
            for chunk in rr.chunk.RrdReader(out).store().stream():
                rb = chunk.to_record_batch()
                names = rb.schema.names
                if chunk.entity_path == "/tf" and "Transform3D:translation" in names:
                    tf_rows += chunk.num_rows
                    if "Transform3D:child_frame" in names:
                        children |= {v for lst in rb.column("Transform3D:child_frame").to_pylist() if lst for v in lst}
                if chunk.entity_path == "/scene/cloud" and "Points3D:positions" in names:
                    cloud += sum(len(v or []) for v in rb.column("Points3D:positions").to_pylist())
    ok = res.returncode == 0 and tf_rows > 0 and cloud > 0
    return {"ok": bool(ok), "returncode": res.returncode, "tf_rows": int(tf_rows), "tf_children": len(children),
            "cloud_points": int(cloud)}  # fmt: skip


def mcap_message_counts(path: str | os.PathLike) -> dict[str, int]:
    """Messages per topic of an MCAP file (from its summary)."""
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    if summary is None or summary.statistics is None:
        raise BrrtInputError(f"{path}: an MCAP file without a summary")
    counts = summary.statistics.channel_message_counts
    return {summary.channels[cid].topic: int(n) for cid, n in sorted(counts.items())}


# ----------------------------------------------------------------------------------------------- the runs
def write_logs(run: RunLog, robot: Any, mcap_path: str | os.PathLike | None, rrd_path: str | os.PathLike | None,
               *, check: bool = True, convert: bool = False) -> dict[str, Any]:  # fmt: skip
    """Write the run's ``.mcap`` and/or ``.rrd``; returns their record (paths, sizes, message counts and, with
    ``check``, the rerun CLI's verdicts; ``convert`` adds :func:`convert_mcap`)."""
    from brrt.logs.mcap_writer import write_mcap
    from brrt.logs.rerun_writer import write_rrd

    rec: dict[str, Any] = {
        "n_samples": run.n_samples,
        "duration_s": float(run.t[-1] - run.t[0]) if run.n_samples else 0.0,
    }
    if mcap_path is not None:
        p = write_mcap(run, robot, mcap_path)
        counts = mcap_message_counts(p)
        m: dict[str, Any] = {"path": str(p), "bytes": p.stat().st_size, "messages": sum(counts.values()),
                             "tf_messages": counts.get("/tf", 0)}  # fmt: skip
        if check:
            m["check"] = check_mcap(p)
        if convert:
            m["convert"] = convert_mcap(p)
        rec["mcap"] = m
    if rrd_path is not None:
        p = write_rrd(run, robot, rrd_path)
        r: dict[str, Any] = {"path": str(p), "bytes": p.stat().st_size}
        if check:
            r["verify"] = verify_rrd(p)
        rec["rrd"] = r
    verdicts = [v["ok"] for k in ("mcap", "rrd") if k in rec for v in rec[k].values() if isinstance(v, dict)]
    rec["checks_ok"] = all(verdicts) if verdicts else None
    return rec


def _max_speed_ratio(t: np.ndarray, Q: np.ndarray, v: np.ndarray) -> Optional[float]:
    """``max_j max_k |ΔQ_kj| / Δt_k / v_j`` (<= 1 within the limits); None without a trajectory."""
    if len(t) < 2:
        return None
    return float(np.max(np.abs(np.diff(Q, axis=0)) / np.diff(t)[:, None] / v))


def export_run(
    spec: RunSpec,
    problem: Mapping[str, Any],
    data: SceneData,
    robot: Any,
    settings: ExportSettings,
    out_dir: str | os.PathLike,
    *,
    tool_radius: float,
    predictor: Any = None,
    expert: Optional[Mapping[str, np.ndarray]] = None,
    domain: Any = None,
    convert: bool = False,
) -> dict[str, Any]:
    """Plan, execute and log one run into ``out_dir/<name>.mcap`` and ``.rrd``; returns its report record.

    ``predictor``: anything with ``predict_on(grid, spec, start, goal) -> (k, 3)`` (a :class:`brrt.learning.
    predict.Predictor`), needed by ``b_rrt_star_learned``; ``expert``: problem id -> (k, 3) labels (the oracle's points,
    else the scene's passages); ``domain``: the sampling domain (default the robot's workspace box). A planning
    input error (say, an endpoint inside the sensed octree) is recorded as the
    run's ``error`` and the logs then hold the scene without a plan."""
    from brrt.planning.pipeline import geometry_world, sensed_world

    if str(problem["id"]) != spec.problem:
        raise BrrtInputError(f"export_run: problem {problem['id']!r} given for run {spec.name!r}")
    planner, source = PLANNER_VARIANTS[spec.planner]
    start, goal = problem["start"], problem["goal"]
    expert_pts = None if expert is None else expert.get(spec.problem)
    learned = None
    if predictor is not None and data.grid is not None:
        # predict_on checks that the grid is the one the network was trained on
        learned = np.asarray(predictor.predict_on(data.grid, data.grid_spec, start, goal),
                             dtype=np.float64).reshape(-1, 3)
    guide, guide_source = None, None
    if source == "oracle":
        labelled = expert_pts is not None and len(expert_pts) > 0
        guide, guide_source = (expert_pts, "oracle:labels") if labelled else (data.passages, "oracle:passages")
    elif source == "learned":
        guide, guide_source = learned, "learned"
    if source is not None and (guide is None or len(guide) == 0):
        need = {"oracle": f"label_expert's labels of {spec.problem} or the scene generator's passages (none here)",
                "learned": "a bottleneck predictor and the scene's grid"}[source]  # fmt: skip
        raise BrrtInputError(f"run {spec.name!r}: {spec.planner} needs {need}")
    if guide_source is not None:
        predicted, predicted_source = guide, guide_source
    else:
        predicted, predicted_source = (learned, "learned") if learned is not None else (None, "none")

    if settings.world == "geometry":
        world = geometry_world(data.scene, source=str(problem.get("scene", "")))
    else:
        if data.octree is None:
            raise BrrtInputError(f"run {spec.name!r}: export_logs.world=sensed needs the scene's octree.bt")
        world = sensed_world(data.cloud_points, _octree_resolution(data), scene=data.scene,
                             source=str(problem.get("scene", "")), octree=data.octree)  # fmt: skip
    error = None
    try:
        result, tree_pos, tree_par = plan_with_tree(
            world, start, goal, planner=planner, bottlenecks=guide if source else None, seed=int(spec.seed),
            time_limit=settings.time_limit_s, step=settings.step, tool_radius=tool_radius, robot=robot,
            domain=domain, settings={"max_iterations": settings.max_iterations},
        )  # fmt: skip
    except BrrtInputError as exc:
        error = str(exc)
        result = {"solved": False, "planner": planner, "seed": int(spec.seed), "start": list(map(float, start)),
                  "goal": list(map(float, goal)), "tool_radius": float(tool_radius), "message": error}  # fmt: skip
        tree_pos, tree_par = np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    t, Q = execute(result, robot, rate_hz=settings.rate_hz, velocity_scale=settings.velocity_scale,
                   a_max=settings.a_max)  # fmt: skip
    v = np.asarray(robot.v_max, dtype=np.float64) * settings.velocity_scale
    meta = {
        "problem": spec.problem, "family": problem.get("family"), "scene": problem.get("scene"),
        "planner_variant": spec.planner, "bottlenecks_predicted_source": predicted_source,
        "rate_hz": settings.rate_hz, "velocity_scale": settings.velocity_scale, "a_max": settings.a_max,
        "v_max": v.tolist(), "max_iterations": settings.max_iterations, "world": settings.world,
        "domain": type(domain).__name__ if domain is not None else "workspace_domain", "error": error,
    }  # fmt: skip
    run = run_log_from_result(
        spec.name, result, robot, t=t, Q=Q, tree_positions=tree_pos, tree_parents=tree_par, scene=data.scene,
        cloud_points=data.cloud_points, cloud_colors=data.cloud_colors, grid=data.grid, grid_spec=data.grid_spec,
        bottlenecks_predicted=predicted, bottlenecks_expert=expert_pts, metadata=meta,
    )  # fmt: skip
    out = Path(out_dir)
    rec = write_logs(run, robot, out / f"{spec.name}.mcap", out / f"{spec.name}.rrd", check=settings.check,
                     convert=convert)  # fmt: skip
    rec.update(
        problem=spec.problem, family=problem.get("family"), planner=spec.planner, seed=int(spec.seed),
        solved=bool(result.get("solved")), joint_path_ok=result.get("joint_path_ok"),
        joint_path_reason=result.get("joint_path_reason") or None,
        arm_collision_free=result.get("arm_collision_free"), tree_vertices=int(len(tree_pos)),
        path_length=result.get("path_length"), planning_time_s=result.get("planning_time_s"),
        rate_hz=settings.rate_hz, max_speed_ratio=_max_speed_ratio(t, Q, v), error=error,
        bottlenecks_predicted_source=predicted_source, n_expert=0 if expert_pts is None else int(len(expert_pts)),
    )  # fmt: skip
    return rec


def _octree_resolution(data: SceneData) -> float:
    """The resolution of a scene's OctoMap bytes (from its header)."""
    from brrt.geometry.octree import parse_octree

    return float(parse_octree(data.octree).resolution)


def summarize(records: Mapping[str, Mapping[str, Any]]) -> dict[str, Any]:
    """The stage report: per-run records keyed by run name, plus counts and totals."""
    recs = dict(sorted(records.items()))
    checks = [r.get("checks_ok") for r in recs.values()]
    return {
        "n_runs": len(recs),
        "n_solved": sum(bool(r.get("solved")) for r in recs.values()),
        "n_with_trajectory": sum(r.get("n_samples", 0) > 1 for r in recs.values()),
        "all_checks_ok": all(c is True for c in checks) if checks and None not in checks else None,
        "total_bytes": sum(r.get(k, {}).get("bytes", 0) for r in recs.values() for k in ("mcap", "rrd")),
        "runs": json.loads(json.dumps(recs)),
    }
