"""The evaluate stage's runs: every planner on every held-out problem, several seeds each.

Planners (:data:`PLANNERS`):

* ``rrt_star``: the 10 % goal-biased RRT* (``rrt_p_goal``), the reference of every reduction;
* ``b_rrt_star_learned``: b-RRT* (the paper's Algorithm 2: ``p_goal``, ``p_bottleneck``, ``sigma``) at the
  bottleneck points the fine-tuned network predicts from the scene's sensed grid, start and goal;
* ``b_rrt_star_oracle``: b-RRT* at the expert labels of the problem (``data/labels/eval``), an upper bound; where a
  problem has no label the scene generator's ``passages`` stand in, and the row says so (``bottleneck_source``);
* ``b_rrt_star_random``: b-RRT* at three random points of the sampling domain that are free for the tool
  sphere (a control: bottleneck sampling without the information);
* ``ompl_rrt_star``, ``ompl_rrt_connect``: OMPL's RRTstar (first solution) and RRTConnect, references.

Our four go through :func:`brrt.planning.pipeline.plan_scene` (search, smoothing, joint path, whole-arm check) in
the same world; run ``k`` of problem ``p`` uses the seed :func:`run_seed` ``(seed, p, k)`` for all four, so they
see the same random stream. OMPL's generator is process-global and can be seeded once
(:func:`~brrt.evaluation.ompl_baseline.set_seed_once`), so the OMPL runs of seed index ``k`` run in a fresh
subprocess of their own, over the problems in a fixed order (the families in turn, :func:`ompl_job_lists`); they
plan on the same checker with our exact swept-sphere edge test (``ompl_motion="exact"``; ``"discrete"`` is OMPL's
own validator at the tool radius), inside the bounding box of the domain with points outside the domain invalid,
except the start and goal themselves: those are checked as for our planners (collision-free, and reachable by IK
when the problem was drawn), not by the reach map's voxels, which can miss a voxel an IK solution reaches.

World (``world``): ``sensed`` (the paper's setting: the tool sphere against the scene's ``octree.bt``, the arm
against that octree and the true scene) or ``geometry`` (the exact obstacles). In the sensed world every planner,
ours and OMPL's, plans with the tool sphere inflated by ``sensed_margin`` (``null``: derived from the octree
resolution, :func:`brrt.planning.pipeline.default_sensed_margin`): the octree is an estimate of the surfaces. A
problem whose start or goal is clear of the octree for the real sphere but not by the margin is an invalid run
with ``invalid_reason`` "start_in_margin" / "goal_in_margin" (counted and listed in the report, never dropped).
Every returned raw path (and our smoothed one) is checked again, independently, against the TRUE scene geometry
with :func:`~brrt.planning.smoothing.dense_path_check`; in the sensed world a failure there may be the sensor's
fault (an occluded obstacle face), in the geometry world it is a planner bug.

Rows (:func:`run_benchmark`) are plain JSON dicts in a fixed order (family, problem, seed index, planner);
every field but the timings is independent of the number of worker processes (spawned, one problem and seed
index per job) when the iteration budget, not the time budget, ends a search.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Callable, Iterator, Literal, Mapping, Optional, Sequence

import numpy as np

from brrt.config import check_seed
from brrt.errors import BrrtInputError, ConfigError
from brrt.manifest import read_problems, read_scene_grid
from brrt.parallel import process_pool
from brrt.progress import progress_bar

__all__ = [
    "OURS",
    "OMPL",
    "PLANNERS",
    "FAMILIES",
    "EvaluateSettings",
    "Predict",
    "run_seed",
    "load_eval_problems",
    "oracle_bottlenecks",
    "learned_bottlenecks",
    "random_bottlenecks",
    "run_benchmark",
    "resolved_margin",
    "invalid_reason",
    "read_runs",
    "write_runs",
]

log = logging.getLogger(__name__)

OURS = ("rrt_star", "b_rrt_star_learned", "b_rrt_star_oracle", "b_rrt_star_random")
OMPL = {"ompl_rrt_star": "RRTstar", "ompl_rrt_connect": "RRTConnect"}
PLANNERS = OURS + tuple(OMPL)
FAMILIES = ("elongated_human", "narrow_circular", "short_cluttered")

# A predictor: (grid (X, Y, Z) float32, grid spec, start (3,), goal (3,)) -> (k, 3) points in metres.
Predict = Callable[[np.ndarray, Any, np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class EvaluateSettings:
    """The ``evaluate`` config section (``conf/evaluate/default.yaml`` holds the same defaults)."""

    families: tuple[str, ...] = FAMILIES
    n_problems_per_family: int = 20
    n_seeds: int = 5
    planners: tuple[str, ...] = PLANNERS
    time_limit_s: float = 10.0
    max_iterations: int = 100000
    step: float = 0.05
    k_nearest: int = 3
    rrt_p_goal: float = 0.1
    p_goal: float = 0.2
    p_bottleneck: float = 0.4
    sigma: float = 0.0
    project_radius: float = 0.0
    n_random_bottlenecks: int = 3
    world: Literal["sensed", "geometry"] = "sensed"
    domain: Literal["reach_map", "workspace_box"] = "reach_map"
    smooth: bool = True
    arm_check: bool = True
    ompl_motion: Literal["exact", "discrete"] = "exact"
    dense_spacing: float = 0.005
    sensed_margin: Optional[float] = None  # m added to the tool sphere against the sensed octree; None: derived
    n_bootstrap: int = 2000
    seed: int = 0
    workers: int = 2
    output_suffix: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "seed", check_seed(self.seed, "evaluate.seed"))
        def bad(key: str, msg: str) -> ConfigError:
            return ConfigError(f"config key 'evaluate.{key}': {msg}")

        object.__setattr__(self, "families", tuple(self.families))
        object.__setattr__(self, "planners", tuple(self.planners))
        if not self.families:
            raise bad("families", f"empty (name at least one of {', '.join(FAMILIES)})")
        for f in self.families:
            if f not in FAMILIES:
                raise bad("families", f"unknown family {f!r} (known: {', '.join(FAMILIES)})")
        if not self.planners:
            raise bad("planners", "empty")
        for p in self.planners:
            if p not in PLANNERS:
                raise bad("planners", f"unknown planner {p!r} (known: {', '.join(PLANNERS)})")
        if "rrt_star" not in self.planners:
            raise bad("planners", "must include rrt_star (the reference of every reduction)")
        for key in ("n_problems_per_family", "n_seeds", "max_iterations", "k_nearest", "workers", "n_bootstrap",
                    "n_random_bottlenecks"):  # fmt: skip
            if getattr(self, key) < 1:
                raise bad(key, f"must be >= 1, got {getattr(self, key)}")
        for key in ("time_limit_s", "step", "dense_spacing"):
            v = getattr(self, key)
            if not (math.isfinite(v) and v > 0):
                raise bad(key, f"must be a positive number, got {v}")
        for key in ("rrt_p_goal", "p_goal", "p_bottleneck"):
            if not 0.0 <= getattr(self, key) <= 1.0:
                raise bad(key, f"must be a probability in [0, 1], got {getattr(self, key)}")
        if self.p_goal + self.p_bottleneck > 1.0 + 1e-12:
            raise bad("p_bottleneck", f"p_goal + p_bottleneck must be <= 1, got {self.p_goal} + {self.p_bottleneck}")
        if self.sensed_margin is not None and not (math.isfinite(self.sensed_margin) and self.sensed_margin >= 0):
            raise bad("sensed_margin", f"must be null or a number >= 0, got {self.sensed_margin}")
        for key in ("sigma", "project_radius"):
            if not (math.isfinite(getattr(self, key)) and getattr(self, key) >= 0):
                raise bad(key, f"must be >= 0, got {getattr(self, key)}")
        if any(c in self.output_suffix for c in "/\\") or self.output_suffix in (".", ".."):
            raise bad("output_suffix", f"{self.output_suffix!r} must be a plain name (no path separators)")

    def without_effect(self) -> list[str]:
        """The keys set away from their defaults that do nothing with these planners and this world (the stage
        warns of each)."""
        b_rrt = [p for p in self.planners if p.startswith("b_rrt_star")]
        named = self.output_suffix == "auto"  # p_goal, p_bottleneck and sigma name a sweep point's files
        unused = {
            "p_goal": not (b_rrt or named), "p_bottleneck": not (b_rrt or named), "sigma": not (b_rrt or named),
            "project_radius": not b_rrt,
            "n_random_bottlenecks": "b_rrt_star_random" not in self.planners,
            "ompl_motion": not any(p in OMPL for p in self.planners),
            "sensed_margin": self.world == "geometry",
        }  # fmt: skip
        neutral = {f.name: [f.default] for f in fields(self)}
        neutral["sensed_margin"].append(0.0)  # the conf's value; None (derived) is the library's
        return [k for k, no_use in unused.items() if no_use and getattr(self, k) not in neutral[k]]

    def sweep_suffix(self) -> str:
        """``p<p_goal>_<p_bottleneck>`` (plus ``_s<sigma>`` when sigma > 0): the name of a sweep point."""
        s = f"p{self.p_goal:g}_{self.p_bottleneck:g}"
        return s + (f"_s{self.sigma:g}" if self.sigma > 0 else "")

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["families"], d["planners"] = list(self.families), list(self.planners)
        return d


# ---------------------------------------------------------------------------------------------- seeds, input
def _words(text: str) -> list[int]:
    return [int(w) for w in np.frombuffer(hashlib.sha256(text.encode("utf-8")).digest()[:16], dtype="<u4")]


def run_seed(seed: int, problem_id: str, k: int) -> int:
    """The integer seed of run ``k`` of a problem: from ``(seed, problem id, k)`` only (never the job order)."""
    ss = np.random.SeedSequence([int(seed), *_words(str(problem_id)), int(k)])
    return int(ss.generate_state(1, dtype=np.uint64)[0] >> np.uint64(1))


def ompl_seed(seed: int, k: int) -> int:
    """OMPL's process seed for seed index ``k`` (1 .. 2^31 - 1; OMPL rejects 0)."""
    return run_seed(seed, "ompl", k) % (2**31 - 2) + 1


def load_eval_problems(synth_dir: Path, families: Sequence[str], n_per_family: int) -> list[dict[str, Any]]:
    """The first ``n_per_family`` held-out problems of each family (``problems.json`` order), family by family,
    checked by :func:`brrt.manifest.read_problems`.

    A family with fewer problems gives what it has (the report states the counts)."""
    path = Path(synth_dir) / "problems.json"
    problems = read_problems(synth_dir, ("eval",))["eval"]
    out: list[dict[str, Any]] = []
    for fam in families:
        rows = [p for p in problems if p["family"] == fam]
        if len(rows) < int(n_per_family):
            log.warning("%s: %d held-out problems of family %s, fewer than the %d asked for; evaluating those",
                        path, len(rows), fam, int(n_per_family))  # fmt: skip
        for p in rows[: int(n_per_family)]:
            out.append({"id": str(p["id"]), "scene": str(p["scene"]), "family": fam,
                        "start": [float(v) for v in p["start"]], "goal": [float(v) for v in p["goal"]]})  # fmt: skip
    if not out:
        raise BrrtInputError(f"{path}: no eval problems of families {list(families)}")
    return out


def _passages(synth_dir: Path, scene_id: str) -> np.ndarray:
    from brrt.geometry.scene_io import load_scene

    scene = load_scene(Path(synth_dir) / "scenes" / scene_id / "scene.json")
    return np.asarray((scene.metadata or {}).get("passages") or [], dtype=np.float64).reshape(-1, 3)


def oracle_bottlenecks(problems: Sequence[Mapping[str, Any]], labels_dir: Optional[Path], synth_dir: Path
                       ) -> dict[str, tuple[np.ndarray, str]]:  # fmt: skip
    """problem id -> (points (k, 3), source): the expert labels (``labels_dir/eval``) where the problem has one
    ("labels"), else the scene generator's passage points ("passages"), else none ("none")."""
    labels: dict[str, np.ndarray] = {}
    if labels_dir is not None and (Path(labels_dir) / "eval").is_dir():
        from brrt.labelling.dataset import load_label_dataset

        ds = load_label_dataset(labels_dir, "eval")
        L = ds.labels_m()
        labels = {str(pid): L[i] for i, pid in enumerate(ds.problem_ids)}
    out: dict[str, tuple[np.ndarray, str]] = {}
    for p in problems:
        if p["id"] in labels:
            out[p["id"]] = (np.asarray(labels[p["id"]], dtype=np.float64), "labels")
        else:
            pas = _passages(synth_dir, p["scene"])
            out[p["id"]] = (pas, "passages" if len(pas) else "none")
    return out


def learned_bottlenecks(problems: Sequence[Mapping[str, Any]], synth_dir: Path, predict: Predict,
                        refused: Optional[dict[str, str]] = None) -> dict[str, np.ndarray]:  # fmt: skip
    """problem id -> the predictor's (k, 3) points from the scene's sensed grid (``grid.npy``), start and goal.

    A problem the predictor refuses because its start or goal lies outside the grid (an
    :class:`~brrt.errors.OutsideGridError`: ``Predictor.predict_on`` checks it) gets no points, a ``(0, 3)`` array,
    so its b-RRT* runs are recorded as invalid (``outside_grid``) and the other problems still run; its message goes
    into ``refused`` (problem id -> message) when given. Any other error of the predictor (a checkpoint trained on
    another grid, a corrupt grid) stops the evaluation."""
    from brrt.errors import OutsideGridError

    grids: dict[str, tuple[np.ndarray, Any]] = {}
    out: dict[str, np.ndarray] = {}
    for p in problems:
        if p["scene"] not in grids:
            grids[p["scene"]] = read_scene_grid(Path(synth_dir) / "scenes" / p["scene"])
        g, spec = grids[p["scene"]]
        try:
            b = np.asarray(predict(g, spec, np.asarray(p["start"], float), np.asarray(p["goal"], float)),
                           dtype=np.float64)  # fmt: skip
        except OutsideGridError as exc:
            if refused is not None:
                refused[p["id"]] = str(exc)
            out[p["id"]] = np.empty((0, 3))
            continue
        if b.ndim != 2 or b.shape[1] != 3 or not np.all(np.isfinite(b)):
            raise BrrtInputError(f"predictor: expected finite (k, 3) points for {p['id']}, got shape {b.shape}")
        out[p["id"]] = b
    return out


def random_bottlenecks(domain: Any, checker: Any, rng: np.random.Generator, n: int = 3, max_draws: int = 100000
                       ) -> np.ndarray:  # fmt: skip
    """``n`` points drawn uniformly from ``domain`` where ``checker`` finds the tool sphere free (the control)."""
    got: list[np.ndarray] = []
    drawn = 0
    while len(got) < n and drawn < max_draws:
        P = np.asarray(domain.sample(rng, 64), dtype=np.float64).reshape(-1, 3)
        drawn += len(P)
        free = np.asarray(checker.points_free(P), dtype=bool)
        got.extend(P[free][: n - len(got)])
    if len(got) < n:
        raise BrrtInputError(f"random bottlenecks: no {n} free points in {max_draws} draws from the domain")
    return np.asarray(got)


# ----------------------------------------------------------------------------------- per-process context
_CTX: dict[str, Any] = {}


def _cached(key: str, make: Callable[[], Any]) -> Any:
    if key not in _CTX:
        if len(_CTX) > 64:
            _CTX.clear()
        _CTX[key] = make()
    return _CTX[key]


def _robot(name: str) -> Any:
    from brrt.robots.catalog import load_robot

    return _cached("robot:" + name, lambda: load_robot(name))


def _scene(scene_dir: str) -> Any:
    from brrt.geometry.scene_io import load_scene

    return _cached("scene:" + scene_dir, lambda: load_scene(Path(scene_dir) / "scene.json"))


def resolved_margin(s: EvaluateSettings, octree_resolution: float) -> float:
    """The safety margin the planners use: ``sensed_margin``, or the default derived from the octree resolution;
    0 in the geometry world."""
    if s.world == "geometry":
        return 0.0
    if s.sensed_margin is not None:
        return float(s.sensed_margin)
    from brrt.planning.pipeline import default_sensed_margin

    return default_sensed_margin(octree_resolution)


def invalid_reason(error: str) -> str:
    """A short class of an invalid run's error: start_in_margin, goal_in_margin, start_in_collision,
    goal_in_collision, unreachable, outside_domain, outside_grid, no_bottlenecks or other."""
    e = error.lower()
    what = "start" if e.startswith("start") else "goal" if e.startswith("goal") else ""
    if "safety margin" in e and what:
        return f"{what}_in_margin"
    if "in collision" in e and what:
        return f"{what}_in_collision"
    if "reachable workspace" in e:
        return "unreachable"
    if "domain" in e:
        return "outside_domain"
    if "network's grid" in e:  # check_inside's message, or the learned planner's row for a refused query
        return "outside_grid"
    if "bottleneck" in e:
        return "no_bottlenecks"
    return "other"


def _world(scene_dir: str, kind: str, resolution: float, margin: float = 0.0) -> Any:
    from brrt.planning.pipeline import geometry_world, sensed_world

    def make() -> Any:
        scene = _scene(scene_dir)
        if kind == "geometry":
            return geometry_world(scene, source=scene_dir)
        from brrt.geometry.scene_io import read_point_cloud

        d = Path(scene_dir)
        bt = (d / "octree.bt").read_bytes()
        points, _ = read_point_cloud(d / "cloud.ply")
        return sensed_world(points, resolution, scene=scene, source=str(d), octree=bt, margin=margin)

    return _cached(f"world:{kind}:{margin!r}:{scene_dir}", make)


def _checker(world: Any, tool_radius: float) -> Any:
    """The planners' tool-sphere checker (the sensed world's inflated by its margin; the dense check never uses
    it)."""
    from brrt.planning.pipeline import planning_checker

    return planning_checker(world, tool_radius)


def _job_world(job: Mapping[str, Any]) -> Any:
    return _world(job["scene_dir"], job["settings"]["world"], float(job["octree_resolution"]),
                  float(job.get("sensed_margin", 0.0)))  # fmt: skip


def _domain(job: Mapping[str, Any]) -> Any:
    if job["domain"][0] == "reach_map":
        from brrt.reachability.reach_map import load_reach_map

        path = str(job["domain"][1])
        return _cached("reach:" + path, lambda: load_reach_map(path))
    from brrt.labelling.bottlenecks import workspace_box_domain

    return workspace_box_domain(_scene(job["scene_dir"]), job["start"], job["goal"])


def _dense(path: Any, scene: Any, tool_radius: float, spacing: float) -> dict[str, Any]:
    from brrt.planning.smoothing import dense_path_check

    P = np.asarray(path, dtype=np.float64).reshape(-1, 3)
    if len(P) == 0:
        return {"free": None, "min_clearance": None, "where": None}
    r = dense_path_check(P, scene, tool_radius, spacing=spacing)
    return {"free": bool(r.free), "min_clearance": float(r.min_clearance), "where": [float(v) for v in r.worst_point]}


def _finite(x: Any) -> Optional[float]:
    if x is None:
        return None
    v = float(x)
    return v if math.isfinite(v) else None


def _base_row(job: Mapping[str, Any], planner: str) -> dict[str, Any]:
    return {
        "family": job["family"], "problem": job["id"], "scene": job["scene"], "seed_index": int(job["k"]),
        "seed": int(job["seed"]), "planner": planner, "world": job["settings"]["world"], "valid": True,
        "error": "", "invalid_reason": None, "bottleneck_source": None, "bottlenecks": None,
        "bottlenecks_moved_m": None,
        "bottlenecks_blocked": None,
        "bottlenecks_outside_domain": None,
        "sensed_margin": float(job.get("sensed_margin", 0.0)),
    }  # fmt: skip


# --------------------------------------------------------------------------------------------- our planners
def run_ours_job(job: Mapping[str, Any]) -> list[dict[str, Any]]:
    """One problem, one seed index: every one of our planners in ``job["planners"]`` (picklable; a worker)."""
    from brrt.planning.pipeline import plan_scene

    s = job["settings"]
    r = float(job["tool_radius"])
    robot = _robot(job["robot"])
    scene = _scene(job["scene_dir"])
    world = _job_world(job)
    domain = _domain(job)
    rows = []
    for planner in job["planners"]:
        row = _base_row(job, planner)
        t0 = time.perf_counter()
        try:
            if planner == "rrt_star":
                kind, B, sampler = "rrt_star", None, {"p_goal": s["rrt_p_goal"]}
            else:
                kind = "b_rrt_star"
                sampler = {"p_goal": s["p_goal"], "p_bottleneck": s["p_bottleneck"], "sigma": s["sigma"],
                           "project_radius": s["project_radius"]}
                if planner == "b_rrt_star_random":
                    rng = np.random.default_rng(np.random.SeedSequence([int(job["seed"]), 0xB077]))
                    B = random_bottlenecks(domain, _checker(world, r), rng, int(s["n_random_bottlenecks"]))
                    src = "random"
                else:
                    B, src = job["bottlenecks"][planner]
                    B = np.asarray(B, dtype=np.float64).reshape(-1, 3)
                row["bottleneck_source"] = src
                row["bottlenecks"] = np.round(B, 6).tolist()
            res = plan_scene(
                world, job["start"], job["goal"], planner=kind, bottlenecks=B, seed=int(job["seed"]),
                time_limit=s["time_limit_s"], step=s["step"], tool_radius=r, robot=robot, domain=domain,
                settings={"k_nearest": s["k_nearest"], "max_iterations": s["max_iterations"]},
                sampler_settings=sampler, smooth=s["smooth"], joint_path_enabled=s["arm_check"],
                arm_check=s["arm_check"],
            )  # fmt: skip
        except BrrtInputError as exc:  # an invalid problem (outside the domain, no IK, start in collision)
            row.update(valid=False, error=str(exc), invalid_reason=invalid_reason(str(exc)), solved=False)
            rows.append(row)
            continue
        raw = res["waypoints"] if res["solved"] else []
        d_raw = _dense(raw, scene, r, s["dense_spacing"])
        d_smooth = _dense(res["smoothed"], scene, r, s["dense_spacing"]) if res["solved"] else _dense([], scene, r, 1)
        row.update(
            solved=bool(res["solved"]),
            planning_time_s=float(res["planning_time_s"]),
            tree_size=int(res["tree_size"]),
            iterations=int(res["iterations"]),
            collision_checks=int(res["collision_checks"]),
            path_length=_finite(res["path_length"]) if res["solved"] else None,
            smoothed_length=_finite(res["smoothed_length"]),
            time_to_first_s=res["time_to_first_s"],
            joint_path_ok=res["joint_path_ok"],
            arm_collision_free=res["arm_collision_free"],
            arm_collision=res["arm_collision"],
            dense_free=d_raw["free"],
            dense_min_clearance=d_raw["min_clearance"],
            dense_where=d_raw["where"],
            dense_smoothed_free=d_smooth["free"],
            dense_smoothed_min_clearance=d_smooth["min_clearance"],
            message=res["message"],
            bottlenecks_moved_m=res["bottlenecks_moved_m"] if kind == "b_rrt_star" else None,
            bottlenecks_blocked=res["bottlenecks_blocked"] if kind == "b_rrt_star" else None,
            bottlenecks_outside_domain=res["bottlenecks_outside_domain"] if kind == "b_rrt_star" else None,
            bottleneck_projection_s=res["timings"].get("bottleneck_projection_s", 0.0),
            total_time_s=time.perf_counter() - t0,
            path=raw,
        )
        rows.append(row)
    return rows


# -------------------------------------------------------------------------------------------------- OMPL
class _InDomain:
    """A checker whose points outside ``domain`` are invalid (OMPL samples the domain's bounding box), except the
    ``endpoints`` (start and goal), which are valid wherever they are free, as for our planners."""

    def __init__(self, checker: Any, domain: Any, endpoints: Sequence[Any] = ()) -> None:
        self.checker = checker
        self.domain = domain
        self.tool_radius = checker.tool_radius
        self._box = getattr(domain, "convex", False)
        self._endpoints = [tuple(float(v) for v in p) for p in endpoints]

    @property
    def n_checks(self) -> int:
        return int(self.checker.n_checks)

    def point_free(self, p: Any) -> bool:
        if not self._box and (float(p[0]), float(p[1]), float(p[2])) not in self._endpoints and not bool(
                self.domain.contains(np.asarray(p, dtype=np.float64).reshape(1, 3))[0]):
            return False
        return bool(self.checker.point_free(p))

    def segment_free(self, a: Any, b: Any) -> bool:
        return bool(self.checker.segment_free(a, b))


def _bounding_box(domain: Any) -> Any:
    from brrt.planning.problem import BoxDomain

    if isinstance(domain, BoxDomain):
        return domain
    return BoxDomain(np.asarray(domain.lo, dtype=np.float64), np.asarray(domain.hi, dtype=np.float64))


def run_ompl_jobs(jobs: Sequence[Mapping[str, Any]], seed: int) -> Iterator[dict[str, Any]]:
    """OMPL's planners on ``jobs`` (one seed index), in order, in THIS process (seeded once: a fresh process)."""
    from brrt.evaluation.ompl_baseline import OmplSettings, ompl_solve, set_seed_once
    from brrt.planning.problem import PlanningProblem

    set_seed_once(int(seed))
    for job in jobs:
        s = job["settings"]
        r = float(job["tool_radius"])
        scene = _scene(job["scene_dir"])
        world = _job_world(job)
        domain = _domain(job)
        for planner in job["planners"]:
            row = _base_row(job, planner)
            row["seed"] = int(seed)
            t0 = time.perf_counter()
            try:
                checker = _InDomain(_checker(world, r), domain, (job["start"], job["goal"]))
                box = _bounding_box(domain)
                for what, p in (("start", job["start"]), ("goal", job["goal"])):
                    if not bool(box.contains(np.asarray(p, dtype=np.float64).reshape(1, 3))[0]):
                        raise BrrtInputError(f"{what} {list(p)} is outside the domain's bounding box (OMPL's bounds)")
                    if not checker.point_free(p):
                        if world.kind == "sensed" and world.margin > 0 and _checker(
                                _world(job["scene_dir"], "sensed", float(job["octree_resolution"])), r).point_free(p):
                            raise BrrtInputError(f"{what} {list(p)} is within the safety margin: the tool sphere "
                                                 f"(radius {r:g} m) is clear of the sensed octree but not by the "
                                                 f"margin {world.margin:g} m")  # fmt: skip
                        raise BrrtInputError(f"{what} {list(p)} is in collision")
                problem = PlanningProblem(job["start"], job["goal"], box)
                st = OmplSettings(planner=OMPL[planner], range=s["step"], goal_bias=s["rrt_p_goal"],
                                  time_limit_s=s["time_limit_s"], motion=s["ompl_motion"])  # fmt: skip
                res = ompl_solve(problem, checker, st)
            except BrrtInputError as exc:
                row.update(valid=False, error=str(exc), invalid_reason=invalid_reason(str(exc)), solved=False)
                yield row
                continue
            raw = res.waypoints.tolist() if res.solved else []
            d_raw = _dense(raw, scene, r, s["dense_spacing"])
            row.update(
                solved=bool(res.solved), planning_time_s=float(res.planning_time_s), tree_size=int(res.tree_size),
                iterations=None, collision_checks=int(res.collision_checks),
                path_length=_finite(res.path_length) if res.solved else None, smoothed_length=None,
                time_to_first_s=float(res.planning_time_s) if res.solved else None, joint_path_ok=None,
                arm_collision_free=None, arm_collision=None, dense_free=d_raw["free"],
                dense_min_clearance=d_raw["min_clearance"], dense_where=d_raw["where"], dense_smoothed_free=None,
                dense_smoothed_min_clearance=None, message="solved" if res.solved else "no solution",
                total_time_s=time.perf_counter() - t0, path=np.round(np.asarray(raw), 9).tolist(),
            )  # fmt: skip
            yield row


def ompl_worker_main(argv: Optional[list[str]] = None) -> None:
    """Entry of an OMPL subprocess: ``argv = [jobs.json]``; JSON lines on stdout, one per run."""
    args = sys.argv[1:] if argv is None else argv
    doc = json.loads(Path(args[0]).read_text(encoding="utf-8"))
    warnings.simplefilter("ignore")
    for row in run_ompl_jobs(doc["jobs"], int(doc["seed"])):
        sys.stdout.write("ROW " + json.dumps(row) + "\n")
        sys.stdout.flush()
    sys.stdout.flush()
    os._exit(0)  # skip nanobind's leak report at interpreter teardown


def _ompl_subprocess(jobs: list[dict[str, Any]], seed: int, on_row: Callable[[dict[str, Any]], None]) -> None:
    with tempfile.TemporaryDirectory(prefix="brrt-ompl-") as tmp:
        f = Path(tmp) / "jobs.json"
        f.write_text(json.dumps({"jobs": jobs, "seed": int(seed)}), encoding="utf-8")
        cmd = [sys.executable, "-c", "from brrt.evaluation.benchmark import ompl_worker_main; ompl_worker_main()",
               str(f)]  # fmt: skip
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        err: list[str] = []
        reader = threading.Thread(target=lambda: err.extend(proc.stderr.readlines()), daemon=True)  # type: ignore[union-attr]
        reader.start()
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.startswith("ROW "):
                on_row(json.loads(line[4:]))
        rc = proc.wait()
        reader.join(timeout=5)
        if rc != 0:
            raise RuntimeError(f"OMPL worker (seed {seed}) failed with exit code {rc}: {''.join(err)[-2000:]}")


# ------------------------------------------------------------------------------------------------ driver
def _jobs(problems: Sequence[Mapping[str, Any]], s: EvaluateSettings, *, synth_dir: Path, robot: str,
          tool_radius: float, octree_resolution: float, reach_map_path: Optional[Path],
          bottlenecks: Mapping[str, Mapping[str, tuple[np.ndarray, str]]]) -> list[dict[str, Any]]:  # fmt: skip
    if s.domain == "reach_map":
        if reach_map_path is None or not Path(reach_map_path).is_file():
            raise BrrtInputError(f"{reach_map_path}: reach map missing; run the reachability stage first "
                                 "(or set evaluate.domain=workspace_box)")  # fmt: skip
        from brrt.reachability.reach_map import load_reach_map

        # once, here: inside a job plan_scene's refusal would be every row's invalid problem
        load_reach_map(reach_map_path).check_robot(_robot(robot))
        domain: list[str] = ["reach_map", str(Path(reach_map_path).resolve())]
    else:
        domain = ["workspace_box"]
    sd = s.to_dict()
    jobs = []
    for p in problems:
        per = {k: (np.asarray(v[0]).tolist(), v[1]) for k, v in bottlenecks.get(p["id"], {}).items()}
        for k in range(s.n_seeds):
            jobs.append({
                "id": p["id"], "scene": p["scene"], "family": p["family"], "start": p["start"], "goal": p["goal"],
                "scene_dir": str(Path(synth_dir) / "scenes" / p["scene"]), "k": k,
                "seed": run_seed(s.seed, p["id"], k), "settings": sd, "robot": robot,
                "tool_radius": float(tool_radius), "octree_resolution": float(octree_resolution),
                "sensed_margin": resolved_margin(s, octree_resolution), "domain": domain, "bottlenecks": per,
            })  # fmt: skip
    return jobs


def interleave_families(jobs: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """``jobs`` with their families taken in turn (the first job of each family, then the second of each, ...),
    each family's jobs in their own order: a run's cost depends mostly on its family."""
    by_family: dict[str, list[Mapping[str, Any]]] = {}
    for j in jobs:
        by_family.setdefault(str(j["family"]), []).append(j)
    queues = list(by_family.values())
    return [q[i] for i in range(max((len(q) for q in queues), default=0)) for q in queues if i < len(q)]


def ompl_job_lists(jobs: Sequence[Mapping[str, Any]], planners: Sequence[str]) -> dict[int, list[dict[str, Any]]]:
    """Seed index ``k`` -> the jobs its OMPL subprocess plans, in order, each with ``planners``: families in turn
    (:func:`interleave_families`), so the phase's counter, linear in runs, holds from the start (a process that
    planned one family after another would finish elongated human's millisecond runs before narrow circular's 10 s
    ones, and its first estimates would run several times low)."""
    by_k: dict[int, list[dict[str, Any]]] = {}
    for j in interleave_families(jobs):
        by_k.setdefault(int(j["k"]), []).append({**j, "planners": list(planners)})
    return dict(sorted(by_k.items()))


def _sort_key(order: Mapping[str, int]) -> Callable[[Mapping[str, Any]], tuple]:
    fam = {f: i for i, f in enumerate(FAMILIES)}
    pl = {p: i for i, p in enumerate(PLANNERS)}
    return lambda r: (fam.get(r["family"], 99), order[r["problem"]], r["seed_index"], pl[r["planner"]])


def run_benchmark(
    problems: Sequence[Mapping[str, Any]],
    settings: EvaluateSettings,
    *,
    synth_dir: Path,
    robot: str,
    tool_radius: float,
    octree_resolution: float,
    reach_map_path: Optional[Path] = None,
    oracle: Optional[Mapping[str, tuple[np.ndarray, str]]] = None,
    learned: Optional[Mapping[str, np.ndarray]] = None,
    progress: Optional[bool] = None,
) -> list[dict[str, Any]]:
    """Every planner of ``settings.planners`` on every problem, ``n_seeds`` runs each; rows in a fixed order.

    ``oracle``: problem id -> (points, source) (needed for ``b_rrt_star_oracle``); ``learned``: problem id ->
    points (needed for ``b_rrt_star_learned``). Workers: ``settings.workers`` spawned processes for ours, as many
    OMPL subprocesses at a time (one per seed index) afterwards."""
    s = settings
    ours = [p for p in s.planners if p in OURS]
    ompl = [p for p in s.planners if p in OMPL]
    per: dict[str, dict[str, tuple[np.ndarray, str]]] = {}
    for p in problems:
        d: dict[str, tuple[np.ndarray, str]] = {}
        if "b_rrt_star_oracle" in ours:
            if oracle is None or p["id"] not in oracle:
                raise BrrtInputError(f"b_rrt_star_oracle: no oracle bottlenecks for problem {p['id']!r}")
            d["b_rrt_star_oracle"] = oracle[p["id"]]
        if "b_rrt_star_learned" in ours:
            if learned is None or p["id"] not in learned:
                raise BrrtInputError(f"b_rrt_star_learned: no predicted bottlenecks for problem {p['id']!r}")
            d["b_rrt_star_learned"] = (np.asarray(learned[p["id"]]), "predicted")
        per[p["id"]] = d
    common = dict(synth_dir=synth_dir, robot=robot, tool_radius=tool_radius, octree_resolution=octree_resolution,
                  reach_map_path=reach_map_path, bottlenecks=per)  # fmt: skip
    jobs = _jobs(problems, s, **common)  # type: ignore[arg-type]
    rows: list[dict[str, Any]] = []
    # one counter per phase: our planners' runs take milliseconds to seconds, OMPL's last ones their whole budget,
    # so one linear estimate over both would promise far too little time left
    n_phases = int(bool(ours)) + int(bool(ompl))

    def phase_bar(i: int, what: str, planners: Sequence[str]) -> Any:
        return progress_bar(len(jobs) * len(planners), f"evaluate {i}/{n_phases}, {what}", "run", progress)

    bar = phase_bar(1, "our planners", ours) if ours else phase_bar(1, "OMPL", ompl)
    lock = threading.Lock()
    workers = max(1, min(s.workers, os.cpu_count() or 1))

    # a job with no b-RRT* bottlenecks of its own (no points: 'none' source) runs b-RRT* unguided: drop it there
    for j in jobs:
        j["planners"] = [p for p in ours if p not in j["bottlenecks"] or len(j["bottlenecks"][p][0])]
    skipped = [(j, p) for j in jobs for p in ours if p not in j["planners"]]
    why = {"b_rrt_star_oracle": ("no bottleneck points (no label and no passages)", "no_bottlenecks"),
           "b_rrt_star_learned": ("no predicted bottleneck points (the start or goal is outside the network's grid)",
                                  "outside_grid")}  # fmt: skip
    for j, p in skipped:
        row = _base_row(j, p)
        error, reason = why.get(p, ("no bottleneck points", "no_bottlenecks"))
        row.update(valid=False, solved=False, error=error, invalid_reason=reason)
        rows.append(row)
        bar.update(1)

    if ours:
        if workers <= 1 or len(jobs) <= 1:
            for j in jobs:
                out = run_ours_job(j)
                rows.extend(out)
                bar.update(len(out))
        else:
            with process_pool(workers) as pool:
                # families in turn, so the counter's linear estimate holds (each run has its own seed, so the order
                # changes no tree while the iteration budget ends the searches, as it does ours; rows sorted below)
                pending = {pool.submit(run_ours_job, j) for j in interleave_families(jobs)}
                while pending:
                    done, pending = wait(pending, return_when=FIRST_COMPLETED)
                    for fut in done:
                        out = fut.result()
                        rows.extend(out)
                        bar.update(len(out))
    if ompl:
        if ours:
            bar.close()
            bar = phase_bar(2, "OMPL", ompl)

        def on_row(row: dict[str, Any]) -> None:
            with lock:
                rows.append(row)
                bar.update(1)

        with ThreadPoolExecutor(max_workers=workers) as tp:
            futs = [tp.submit(_ompl_subprocess, js, ompl_seed(s.seed, k), on_row)
                    for k, js in ompl_job_lists(jobs, ompl).items()]  # fmt: skip
            for f in futs:
                f.result()
    bar.close()
    order = {p["id"]: i for i, p in enumerate(problems)}
    rows.sort(key=_sort_key(order))
    return rows


# -------------------------------------------------------------------------------------------------- files
def write_runs(path: Path, rows: Sequence[Mapping[str, Any]]) -> Path:
    """One JSON object per line (sorted keys), in the rows' order."""
    from brrt.atomic import atomic_write_text

    return atomic_write_text(path, "".join(json.dumps(r, sort_keys=True) + "\n" for r in rows))


def read_runs(path: Path) -> list[dict[str, Any]]:
    rows = []
    for i, line in enumerate(Path(path).read_text(encoding="utf-8").splitlines()):
        if line.strip():
            try:
                rows.append(json.loads(line))
            except json.JSONDecodeError as exc:
                raise BrrtInputError(f"{path}: line {i + 1} is not JSON ({exc})") from exc
    return rows
