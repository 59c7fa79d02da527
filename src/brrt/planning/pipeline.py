"""The whole planning flow for one scene, shared by ``brrt plan`` and the evaluate stage.

:func:`plan_scene` validates the query, searches a tool-sphere path with RRT* or b-RRT* (the one
:func:`~brrt.planning.rrt_star.solve` core with a goal-biased or a bottleneck sampler), smooths it (random
shortcuts, then the paper's Bézier corner rounding, densely resampled), turns it into a continuous joint
trajectory at the fixed tool orientation (:func:`~brrt.planning.trajectory.joint_path`) and checks the whole arm
along it (:class:`~brrt.planning.arm_check.ArmCollisionChecker`). It returns the result as a JSON-ready dict.

Worlds (:class:`World`):

* **geometry**: the scene's exact obstacles; the tool sphere is checked with :class:`SceneChecker` (python-fcl),
  the arm against coal copies of the same primitives and meshes.
* **sensed**: a point cloud (robot frame, robot removed) turned into an OctoMap at ``resolution``; the tool sphere
  is checked with :class:`OctreeChecker` on a python-fcl octree of the ``.bt`` bytes, the arm against a coal octree
  of the same voxels, and also against the exact scene when it is known (a scene sensed with the simulated
  camera). ``arm_checks`` reports each ("scene", "octree") and ``arm_collision_free`` is their conjunction. Note
  that robot points the self-filter missed stay in the octree and can make the arm check against it fail near
  the sensing configuration.

Safety margin (``World.margin``, sensed worlds only): the planner's tool sphere is checked against the sensed
octree with radius ``tool_radius + margin`` (searching, shortcutting and smoothing alike), because the map is only
an estimate of the surfaces: depth noise, down-sampling and voxelisation put the true surface up to about a voxel
and a few noise sigmas from the occupied leaves (:func:`default_sensed_margin`). The reported ``tool_radius`` stays
the real one, and anything that checks a path against the true geometry uses the real radius. A start or goal that
is free for the real sphere but not for the inflated one is a :class:`BrrtInputError` naming the margin.

Sampling domain: the reach map when one is given (anything with ``sample(rng, n)`` and ``contains(P)``), else
:func:`workspace_domain`, the axis-aligned bounding box of the robot's workspace sphere
(``robot.workspace_sphere()``) with its bottom clipped to z = 0 (the mounting plane). Start and goal must lie in
the domain.

Validation (each a :class:`BrrtInputError` naming the value): an unknown planner; b-RRT* without bottleneck
points; malformed bottlenecks; a non-finite start or goal; a non-positive tool radius, step or time limit; the
tool sphere in collision at the start or goal; no IK solution at the fixed tool orientation for the start or
goal (outside the reachable workspace). Nothing here imports torch or open3d.

Random streams: the search uses ``default_rng(seed)`` alone (same seed, same waypoints); shortcutting uses an
independent stream derived from the seed, so smoothing never changes the search.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, replace
from typing import Any, Mapping, Optional

import numpy as np

from brrt.errors import BrrtInputError, BrrtTypeError
from brrt.geometry.scene import Scene
from brrt.planning.problem import BoxDomain, PlanningProblem, as_count, as_point

__all__ = [
    "PLANNERS",
    "World",
    "geometry_world",
    "sensed_world",
    "default_sensed_margin",
    "workspace_domain",
    "parse_bottlenecks",
    "plan_scene",
]

PLANNERS = ("rrt_star", "b_rrt_star")
RESULT_KEYS = (
    "solved", "planner", "seed", "tool_radius", "step", "planning_time_s", "tree_size", "iterations",
    "collision_checks", "path_length", "min_clearance", "waypoints", "smoothed", "joint_path",
    "arm_collision_free", "bottlenecks",
)  # fmt: skip


@dataclass(frozen=True, eq=False)
class World:
    """What the planner plans in: ``kind`` "geometry" (``scene``) or "sensed" (``points`` -> ``octree`` bytes at
    ``resolution``; ``scene`` is the ground truth when known, used only for the arm check). ``margin``: the safety
    margin added to the tool sphere against the sensed octree (0 in a geometry world)."""

    kind: str
    scene: Optional[Scene] = None
    points: Optional[np.ndarray] = None
    octree: Optional[bytes] = None
    resolution: Optional[float] = None
    source: str = ""
    margin: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in ("geometry", "sensed"):
            raise BrrtInputError(f"world: unknown kind {self.kind!r} (expected geometry or sensed)")
        if self.kind == "geometry" and not isinstance(self.scene, Scene):
            raise BrrtInputError("world: a geometry world needs a Scene")
        if self.kind == "sensed" and self.octree is None:
            raise BrrtInputError("world: a sensed world needs an octree")
        m = float(self.margin)
        if not (math.isfinite(m) and m >= 0):
            raise BrrtInputError(f"world: the safety margin must be a finite number >= 0, got {self.margin!r}")
        if self.kind == "geometry" and m > 0:
            raise BrrtInputError("world: a safety margin applies to a sensed world only (the geometry is exact)")
        object.__setattr__(self, "margin", m)


def geometry_world(scene: Scene, source: str = "") -> World:
    return World("geometry", scene=scene, source=source or getattr(scene, "name", ""))


def default_sensed_margin(resolution: float, noise_sigma: float = 0.0055) -> float:
    """The default safety margin of a sensed world: ``max(resolution / 2, 1.5 * noise_sigma)`` (rounded to the mm).

    Why: an occupied leaf holds at least one (down-sampled) surface point somewhere inside it, so the leaf covers
    the surface within it; what it can miss is the true surface up to about half a leaf beyond the point (where
    the neighbouring samples are sparse: grazing incidence, silhouettes) and the surface in front of a point the
    depth noise pushed backwards (``noise_sigma``, 5.5 mm: the Kinect model's axial sigma at 1.9 m, the cameras'
    distance to the middle of the workspace). For the UR5's 2 cm octree this is 1 cm. Measured on the eval scenes
    with the fused camera rig (README, evaluate): without a margin the surfaces the rig sees are penetrated by up to
    8 mm; with 1 cm none is, while every centimetre more closes a share of the tool-sized openings (their slack is
    2-8 cm in all, and the 2 cm leaves already take up to 2 cm of it per side).
    """
    r = float(resolution)
    if not (math.isfinite(r) and r > 0):
        raise BrrtInputError(f"octree resolution: must be a positive finite number, got {resolution!r}")
    return round(max(0.5 * r, 1.5 * float(noise_sigma)), 3)


def sensed_world(points: Any, resolution: float, scene: Optional[Scene] = None, source: str = "",
                 octree: Optional[bytes] = None, margin: float = 0.0) -> World:  # fmt: skip
    """A sensed world from a point cloud (base frame): its OctoMap at ``resolution`` (or the given ``octree``),
    planned in with the tool sphere inflated by ``margin`` (see :func:`default_sensed_margin`)."""
    from brrt.geometry.octree import octree_bytes

    where = source or "point cloud"
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise BrrtInputError(f"{where}: expected (N, 3) point coordinates, got {type(points).__name__}") from None
    if p.size == 0:
        raise BrrtInputError(f"{where}: no points")
    if p.ndim != 2 or p.shape[1] != 3:
        raise BrrtInputError(f"{where}: expected (N, 3) point coordinates, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise BrrtInputError(f"{where}: non-finite point coordinates")
    res = _positive(resolution, "octree resolution")
    try:
        m = float("nan") if isinstance(margin, (bool, str)) else float(margin)  # a 0-d array too
    except (TypeError, ValueError):
        m = float("nan")
    if not (math.isfinite(m) and m >= 0):
        raise BrrtInputError(f"sensed margin: expected a finite number >= 0 (m), got {margin!r}")
    try:
        tree = octree if octree is not None else octree_bytes(p, res)
    except BrrtInputError as exc:  # points beyond what an OctoMap of this resolution holds
        raise BrrtInputError(f"{where}: {exc}") from exc
    return World("sensed", scene=scene, points=p, octree=tree, resolution=res, source=source,
                 margin=m)  # fmt: skip


def workspace_domain(robot: Any) -> BoxDomain:
    """Bounding box of ``robot.workspace_sphere()`` with z clipped to >= 0 (the default sampling domain)."""
    c, r = robot.workspace_sphere()
    c = np.asarray(c, dtype=np.float64)
    lo, hi = c - r, c + r
    lo[2] = max(lo[2], 0.0)
    return BoxDomain(lo, hi)


def parse_bottlenecks(value: Any, what: str = "bottlenecks") -> np.ndarray:
    """``"x,y,z;x,y,z;..."`` or a (K, 3) array-like -> finite (K, 3) float64."""
    if value is None:
        return np.zeros((0, 3))
    if isinstance(value, str):
        text = value.strip()
        if not text:
            raise BrrtInputError(f"{what}: empty; expected X,Y,Z;X,Y,Z;...")
        rows = []
        for k, part in enumerate(text.split(";")):
            items = [s.strip() for s in part.split(",")]
            try:
                row = [float(s) for s in items]
            except ValueError:
                raise BrrtInputError(f"{what}: point {k + 1} {part.strip()!r} is not X,Y,Z numbers") from None
            if len(row) != 3:
                raise BrrtInputError(f"{what}: point {k + 1} {part.strip()!r} has {len(row)} numbers, expected 3")
            rows.append(row)
        b = np.array(rows, dtype=np.float64)
    else:
        try:
            b = np.asarray(value, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise BrrtInputError(f"{what}: expected a (K, 3) array of numbers") from exc
        if b.size == 0:
            return np.zeros((0, 3))
        if b.shape == (3,):
            b = b[None]
        if b.ndim != 2 or b.shape[1] != 3:
            raise BrrtInputError(f"{what}: expected a (K, 3) array, got shape {b.shape}")
    if not np.all(np.isfinite(b)):
        k = int(np.flatnonzero(~np.all(np.isfinite(b), axis=1))[0])
        raise BrrtInputError(f"{what}: point {k + 1} {[float(v) for v in b[k]]} has a non-finite value")
    return b


def _positive(value: Any, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise BrrtInputError(f"{what}: expected a number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise BrrtInputError(f"{what}: must be a positive finite number, got {value!r}")
    return v


def _num(x: Any) -> Optional[float]:
    """A JSON-safe float: inf and NaN become None."""
    v = float(x)
    return v if math.isfinite(v) else None


def _rows(a: Any, digits: int = 9) -> list[list[float]]:
    return [[round(float(v), digits) for v in row] for row in np.asarray(a, dtype=np.float64)]


def planning_checker(world: World, tool_radius: float) -> Any:
    """The tool-sphere checker the planner uses in ``world``: the exact scene, or the sensed octree with the sphere
    inflated by the world's safety margin (``tool_radius + world.margin``)."""
    from brrt.planning.collision import OctreeChecker, SceneChecker

    if world.kind == "geometry":
        return SceneChecker(world.scene, tool_radius)
    from brrt.geometry.octree import fcl_octree

    return OctreeChecker(fcl_octree(world.octree), float(tool_radius) + world.margin)


_checker = planning_checker


def _ik_at(robot: Any, p: np.ndarray, rotation: np.ndarray, domain: Any, what: str) -> np.ndarray:
    seed_fn = getattr(domain, "ik_seed", None)
    q0 = None
    if callable(seed_fn):
        s = seed_fn(p)
        q0 = None if s is None else np.asarray(s, dtype=np.float64)
    q, ok = robot.ik_position(p, rotation, q0=q0, rng=np.random.default_rng(0), n_restarts=30)
    if not ok:
        raise BrrtInputError(
            f"{what} {np.round(p, 4).tolist()} is outside the reachable workspace of robot {robot.name!r}: "
            "no collision-free IK solution at the fixed tool orientation"
        )
    return q


def plan_scene(
    world: World | Scene,
    start: Any,
    goal: Any,
    *,
    planner: str = "rrt_star",
    bottlenecks: Any = None,
    seed: int = 0,
    time_limit: float = 10.0,
    step: float = 0.05,
    tool_radius: Optional[float] = None,
    robot: Any = None,
    domain: Any = None,
    rotation: Any = None,
    settings: Optional[Mapping[str, Any]] = None,
    sampler_settings: Optional[Mapping[str, Any]] = None,
    smooth: bool = True,
    shortcut_iterations: int = 100,
    path_spacing: float = 0.005,
    joint_path_enabled: bool = True,
    start_branches: int = 8,
    arm_check: bool = True,
    keep_tree: bool = False,
    names: tuple[str, str] = ("start", "goal"),
) -> dict[str, Any]:
    """Plan one query in one world; returns the result dict (JSON-ready; see :data:`RESULT_KEYS`).

    ``keep_tree`` adds ``result["tree"] = {"positions": (N, 3) array, "parents": (N,) array}``, the search tree
    (for logs and figures); it is not JSON: take it out before writing the result.

    Points are in metres in the robot's base frame: ``start`` and ``goal`` (the tool sphere's centre),
    ``bottlenecks`` ((k, 3)); ``step`` (the tree's edge length) and ``path_spacing`` in m, ``time_limit`` in s.
    ``robot`` is a :class:`~brrt.robots.model.RobotModel`, a catalog name (``"ur5"``, ``"abb_irb1410"``) or a URDF
    path, and defaults to the UR5; ``tool_radius`` (m) to that robot's tool sphere
    (:func:`brrt.settings.default_tool_radius`: the UR5's 0.05 m, the ABB's 0.06 m);
    ``domain`` to :func:`workspace_domain` (pass a reach map to sample it instead); ``rotation`` to the robot's
    planning orientation. ``settings`` overrides
    :class:`RRTStarSettings` keys (``step`` and ``time_limit_s`` come from the arguments), ``sampler_settings``
    the sampler's (:class:`GoalBiasedSettings` or :class:`BottleneckSettings`); unknown keys are errors.
    ``smoothed`` is the smoothed path resampled every ``path_spacing`` m, and ``joint_path[i]`` puts the tool at
    ``smoothed[i]``; it starts from the start's IK solution, or from up to ``start_branches - 1`` other IK
    branches there when the path cannot be followed continuously from that one. Raises :class:`BrrtInputError`
    for bad input (see the module notes); ``names`` is what its messages call the start and goal (a CLI passes
    its option names, ``("--start", "--goal")``).
    """
    from brrt.planning.rrt_star import solve
    from brrt.planning.samplers import BottleneckSampler, GoalBiasedSampler, project_to_free
    from brrt.planning.settings import BottleneckSettings, GoalBiasedSettings, RRTStarSettings

    t_total = time.perf_counter()
    if isinstance(world, Scene):
        world = geometry_world(world)
    if not isinstance(world, World):
        raise BrrtInputError(f"plan_scene: world must be a World or a Scene, got {type(world).__name__}")
    if planner not in PLANNERS:
        raise BrrtInputError(f"planner: unknown planner {planner!r} (expected one of {', '.join(PLANNERS)})")
    B = parse_bottlenecks(bottlenecks)
    if planner == "b_rrt_star" and len(B) == 0:
        raise BrrtInputError("bottlenecks: b_rrt_star needs at least one bottleneck point")
    if planner != "b_rrt_star" and len(B):
        raise BrrtInputError(f"bottlenecks: planner {planner!r} samples no bottleneck points (they are "
                             "b_rrt_star's): pass planner='b_rrt_star' or no bottlenecks")  # fmt: skip
    if not (isinstance(names, (tuple, list)) and len(names) == 2 and all(isinstance(n, str) and n for n in names)):
        raise BrrtInputError(f"plan_scene: names must be two non-empty strings (start, goal), got {names!r}")
    p_start = as_point(start, names[0])
    p_goal = as_point(goal, names[1])
    d = _positive(step, "step")
    tl = _positive(time_limit, "time limit")
    spacing = _positive(path_spacing, "path spacing")
    seed = as_count(seed, "seed")
    shortcut_iterations = as_count(shortcut_iterations, "shortcut iterations")
    start_branches = as_count(start_branches, "start branches", 1)
    for what, given in (("settings", settings), ("sampler_settings", sampler_settings)):
        if given is not None and not isinstance(given, Mapping):
            raise BrrtTypeError(f"{what}: expected a mapping of setting names to values (a dict) or None, got "
                                 f"{type(given).__name__}")  # fmt: skip
    overrides = dict(settings or {})
    for key in ("step", "time_limit_s"):
        if key in overrides:
            raise BrrtInputError(f"settings.{key}: pass it as the {key.removesuffix('_s')} argument")
    rrt_settings = RRTStarSettings.from_dict({**overrides, "step": d, "time_limit_s": tl})

    if robot is None or isinstance(robot, (str, os.PathLike)):
        from brrt.robots.catalog import load_robot

        robot = load_robot("ur5" if robot is None else robot)
    from brrt.robots.model import RobotModel

    if not isinstance(robot, RobotModel):
        raise BrrtTypeError(f"robot: expected a RobotModel, a catalog name (ur5, abb_irb1410) or a URDF path, got "
                             f"{type(robot).__name__}")  # fmt: skip
    if tool_radius is None:
        from brrt.settings import default_tool_radius

        tool_radius = default_tool_radius(robot)
    r = _positive(tool_radius, "tool radius")
    R = robot.default_tool_rotation() if rotation is None else RobotModel._check_rotation(rotation, "rotation")

    checker = planning_checker(world, r)
    for what, p in ((names[0], p_start), (names[1], p_goal)):
        if not checker.point_free(p):
            if world.kind == "sensed" and world.margin > 0 and planning_checker(
                    replace(world, margin=0.0), r).point_free(p):
                raise BrrtInputError(
                    f"{what} {np.round(p, 4).tolist()} is within the safety margin: the tool sphere (radius {r:g} m) "
                    f"is clear of the sensed octree but not by the margin {world.margin:g} m"
                )
            raise BrrtInputError(
                f"{what} {np.round(p, 4).tolist()} is in collision: the tool sphere (radius {r:g} m) touches "
                f"{'an obstacle' if world.kind == 'geometry' else 'the sensed octree'}"
            )
    if domain is None:
        domain = workspace_domain(robot)
    if callable(getattr(domain, "check_robot", None)):  # a reach map knows whose it is
        domain.check_robot(robot)
    problem = PlanningProblem(p_start, p_goal, domain, names)  # checks the endpoints lie in an exact domain
    q_start = _ik_at(robot, p_start, R, domain, names[0])
    _ik_at(robot, p_goal, R, domain, names[1])

    B_given, B_moved, t_project = B, np.zeros(len(B)), 0.0
    B_blocked = np.zeros(len(B), dtype=bool)
    B_outside = np.zeros(len(B), dtype=bool)
    if planner == "b_rrt_star":
        bs = BottleneckSettings.from_dict(sampler_settings)
        if len(B):  # which points the tool sphere cannot reach (inside an obstacle of the planner's map)
            B_blocked = ~np.asarray(checker.points_free(B), dtype=bool)
            contains = getattr(domain, "contains", None)  # a domain need only sample (planning/problem.py)
            if callable(contains):  # outside a convex domain the tree leaves it for them; else it only nears them
                B_outside = ~np.asarray(contains(B), dtype=bool).reshape(len(B))
        t0 = time.perf_counter()
        B, B_moved = project_to_free(B, checker, bs.project_radius, domain=domain, start=p_start, goal=p_goal,
                                     blocked=B_blocked)  # fmt: skip
        t_project = time.perf_counter() - t0
        sampler: Any = BottleneckSampler.from_settings(domain, p_goal, B, bs)
        sampler_cfg = bs.to_dict()
    else:
        gs = GoalBiasedSettings.from_dict(sampler_settings)
        sampler = GoalBiasedSampler.from_goal_settings(domain, p_goal, gs)
        sampler_cfg = gs.to_dict()

    checks0 = checker.n_checks
    res = solve(problem, checker, sampler, rrt_settings, np.random.default_rng(int(seed)))

    out: dict[str, Any] = {
        "solved": bool(res.solved),
        "planner": planner,
        "seed": int(seed),
        "tool_radius": r,
        "step": d,
        "planning_time_s": float(res.planning_time_s),
        "tree_size": int(res.tree_size),
        "iterations": int(res.iterations),
        "collision_checks": int(res.collision_checks),
        "path_length": _num(res.path_length),
        "min_clearance": _num(res.min_clearance) if res.solved else None,
        "waypoints": _rows(res.waypoints) if res.solved else [],
        "smoothed": [],
        "joint_path": [],
        "arm_collision_free": None,
        "bottlenecks": _rows(B),
        # extras
        "bottlenecks_used": planner == "b_rrt_star",
        "bottlenecks_given": _rows(B_given),
        "bottlenecks_moved_m": [float(v) for v in B_moved],
        "bottlenecks_blocked": [bool(v) for v in B_blocked],
        "bottlenecks_outside_domain": [bool(v) for v in B_outside],
        "message": res.message,
        "start": p_start.tolist(),
        "goal": p_goal.tolist(),
        "time_limit_s": tl,
        "world": world.kind,
        "world_source": world.source,
        "robot": getattr(robot, "name", str(robot)),
        "tool_rotation": _rows(R),
        "domain": _domain_summary(domain),
        "settings": rrt_settings.to_dict(),
        "sampler_settings": sampler_cfg,
        "time_to_first_s": _num(res.time_to_first_s),
        "iterations_to_first": int(res.iterations_to_first),
        "final_tree_size": int(res.final_tree_size),
        "smoothed_length": None,
        "joint_path_ok": None,
        "joint_path_reason": "",
        "joint_path_max_step": None,
        "arm_collision": None,
        "arm_checks": {},
        "timings": {"bottleneck_projection_s": t_project},
    }
    if world.kind == "sensed":
        out["octree_resolution"] = world.resolution
        out["sensed_margin"] = world.margin
    if keep_tree:
        out["tree"] = {"positions": np.asarray(res.tree_positions, dtype=np.float64),
                       "parents": np.asarray(res.tree_parents, dtype=np.int64)}
    if not res.solved:
        out["timings"]["total_s"] = time.perf_counter() - t_total
        return out

    timings = out["timings"]
    t0 = time.perf_counter()
    path = np.asarray(res.waypoints, dtype=np.float64)
    if smooth and len(path) > 2:
        from brrt.planning.smoothing import bezier_smooth, shortcut

        ss = np.random.SeedSequence([int(seed), 0x5307])  # independent of the search's stream
        path = shortcut(path, checker, np.random.default_rng(ss), iterations=int(shortcut_iterations))
        path = bezier_smooth(path, checker, spacing=spacing)
    else:
        from brrt.planning.rrt_star import densify

        path = densify(path, spacing)
    path[0], path[-1] = p_start, p_goal
    timings["smoothing_s"] = time.perf_counter() - t0
    out["smoothed"] = _rows(path)
    out["smoothed_length"] = float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0
    out["collision_checks_smoothing"] = int(checker.n_checks - checks0 - res.collision_checks)

    if joint_path_enabled:
        from brrt.planning.trajectory import joint_path

        t0 = time.perf_counter()
        Q, ok, info = joint_path(robot, path, R, q_start=q_start, start_branches=int(start_branches))
        timings["joint_path_s"] = time.perf_counter() - t0
        out["joint_path_ok"] = bool(ok)
        out["joint_path_reason"] = info["reason"]
        out["joint_path_max_step"] = info["max_joint_step"] if ok else None
        out["joint_names"] = list(getattr(robot, "joint_names", ()))
        if ok:
            out["joint_path"] = _rows(Q)
            if arm_check:
                t0 = time.perf_counter()
                checks = {name: ac.check(Q) for name, ac in _arm_checkers(robot, world).items()}
                timings["arm_check_s"] = time.perf_counter() - t0
                out["arm_collision_free"] = all(hit.free for hit in checks.values())
                out["arm_checks"] = {
                    name: {"free": bool(hit.free), "index": hit.index, "link": hit.link, "obstacle": hit.obstacle}
                    for name, hit in checks.items()
                }
                first = next((hit for hit in checks.values() if not hit.free), None)
                if first is not None:
                    out["arm_collision"] = {"index": first.index, "link": first.link, "obstacle": first.obstacle}
        else:
            out["arm_collision_free"] = None
    timings["total_s"] = time.perf_counter() - t_total
    return out


def _arm_checkers(robot: Any, world: World) -> dict[str, Any]:
    """The whole-arm checks of a world: "scene" (exact geometry, when known) and "octree" (a sensed world's map).

    Self-collision is checked once, with the first of them."""
    from brrt.planning.arm_check import ArmCollisionChecker

    out: dict[str, Any] = {}
    if world.scene is not None:
        out["scene"] = ArmCollisionChecker(robot, world.scene)
    if world.kind == "sensed":
        from brrt.geometry.octree import coal_octree

        out["octree"] = ArmCollisionChecker(robot, None, coal_octree(world.octree), check_self=not out)
    return out


def _domain_summary(domain: Any) -> dict[str, Any]:
    if isinstance(domain, BoxDomain):
        return {"type": "box", "lo": domain.lo.tolist(), "hi": domain.hi.tolist()}
    return {"type": type(domain).__name__}
