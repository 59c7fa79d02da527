"""What one planning run produced, as a plain data container for the log writers (MCAP, Rerun).

:class:`RunLog` holds arrays and plain values only; it never plans. Everything is in the robot's base frame
(metres, radians). Missing parts are empty arrays (``(0, 3)`` point sets, an empty trajectory) or ``None``
(grid, start, goal), so a failed run still logs its scene, cloud and tree.

The helpers :func:`link_frames`, :func:`link_frame_meshes` and :func:`link_poses` turn a
:class:`~brrt.robots.model.RobotModel` into what both writers draw: one mesh per link frame (in that frame)
and the frames' base-frame poses along the joint trajectory.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Optional

import numpy as np

from brrt.errors import BrrtInputError
from brrt.geometry.scene import Scene
from brrt.geometry.voxel_grid import GridSpec

if TYPE_CHECKING:  # the logs package reads a RobotModel; it never builds one
    from brrt.robots.model import RobotModel

__all__ = ["RunLog", "link_frames", "link_frame_meshes", "link_poses", "trajectory_or_home", "vertex_normals",
           "rotation_to_quaternion", "ROBOT_RGB"]

#: Colour of the robot links in both viewers (the paper paints the arm orange; see brrt.sensing.camera).
ROBOT_RGB = (1.0, 0.5, 0.0)


def _points(value: Any, what: str) -> np.ndarray:
    if value is None:
        return np.zeros((0, 3), dtype=np.float64)
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise BrrtInputError(f"{what}: expected an (N, 3) array of numbers") from exc
    if a.size == 0:
        return np.zeros((0, 3), dtype=np.float64)
    if a.ndim != 2 or a.shape[1] != 3:
        raise BrrtInputError(f"{what}: expected an (N, 3) array, got shape {a.shape}")
    if not np.isfinite(a).all():
        raise BrrtInputError(f"{what}: contains non-finite values")
    return a


def _point(value: Any, what: str) -> Optional[np.ndarray]:
    if value is None:
        return None
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise BrrtInputError(f"{what}: expected 3 numbers, got {value!r}") from exc
    if a.shape != (3,) or not np.isfinite(a).all():
        raise BrrtInputError(f"{what}: expected 3 finite numbers, got {value!r}")
    return a


def _colors_u8(value: Any, n: int, what: str) -> Optional[np.ndarray]:
    """(N, 3) uint8 from uint8 values or floats in [0, 1] (or None)."""
    if value is None:
        return None
    a = np.asarray(value)
    if a.size == 0 and n == 0:
        return np.zeros((0, 3), dtype=np.uint8)
    if a.ndim != 2 or a.shape != (n, 3):
        raise BrrtInputError(f"{what}: expected a ({n}, 3) array (one RGB per cloud point), got shape {a.shape}")
    if a.dtype == np.uint8:
        return a.copy()
    try:
        f = a.astype(np.float64)
    except (TypeError, ValueError) as exc:
        raise BrrtInputError(f"{what}: expected numbers") from exc
    if not np.isfinite(f).all() or f.min(initial=0.0) < 0.0 or f.max(initial=0.0) > 1.0:
        raise BrrtInputError(f"{what}: float colours must lie in [0, 1] (or pass uint8 0..255)")
    return np.round(f * 255.0).astype(np.uint8)


def _jsonable(meta: Any, what: str) -> dict[str, Any]:
    if meta is None:
        return {}
    if not isinstance(meta, dict) or not all(isinstance(k, str) for k in meta):
        raise BrrtInputError(f"{what}: expected a dict with string keys")
    try:  # normalise numpy scalars etc. and prove it serialises
        return json.loads(json.dumps(meta, sort_keys=True, default=_json_default))
    except (TypeError, ValueError) as exc:
        raise BrrtInputError(f"{what}: values must be JSON-serialisable ({exc})") from exc


def _json_default(o: Any) -> Any:
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"{type(o).__name__} is not JSON-serialisable")


@dataclass(frozen=True, eq=False)
class RunLog:
    """One planning run's results, ready to be written by :func:`brrt.logs.write_mcap` / :func:`write_rrd`.

    * ``name``: the run's name (also seeds the Rerun recording id); ``robot``: the robot's name.
    * ``scene``: the obstacles (base frame).
    * ``cloud_points`` (N, 3) and ``cloud_colors`` (N, 3): uint8, or floats in [0, 1] (stored as uint8); or None.
    * ``grid`` (float32 in [-1, 1], ``grid_spec.shape``) with its ``grid_spec``, or both None.
    * ``tree_positions`` (M, 3) and ``tree_parents`` (M,) int, -1 for roots (``PlanResult``'s arrays).
    * ``path`` (K, 3) the raw planned tool-sphere path, ``path_smoothed`` (K', 3) after smoothing.
    * ``bottlenecks_predicted`` / ``bottlenecks_expert`` (P, 3) points.
    * ``t`` (T,) seconds, strictly increasing, ``t[0] >= 0``, and ``Q`` (T, nq): the executed joint trajectory
      (already time-parametrised). Empty when the run produced none; the writers then draw ``robot.q_home``.
    * ``start`` / ``goal``: tool-sphere centres, or None; ``tool_radius``: the planned sphere's radius (m).
    * ``metadata``: JSON-serialisable dict (planner, seed, metrics...), written verbatim into both logs.
    """

    name: str
    robot: str
    scene: Scene = field(default_factory=Scene)
    cloud_points: Any = None
    cloud_colors: Any = None
    grid: Any = None
    grid_spec: Optional[GridSpec] = None
    tree_positions: Any = None
    tree_parents: Any = None
    path: Any = None
    path_smoothed: Any = None
    bottlenecks_predicted: Any = None
    bottlenecks_expert: Any = None
    t: Any = None
    Q: Any = None
    start: Any = None
    goal: Any = None
    tool_radius: float = 0.0
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name:
            raise BrrtInputError(f"RunLog name: expected a non-empty string, got {self.name!r}")
        w = f"run {self.name!r}"
        if not isinstance(self.robot, str) or not self.robot:
            raise BrrtInputError(f"{w}: robot: expected a non-empty robot name, got {self.robot!r}")
        if not isinstance(self.scene, Scene):
            raise BrrtInputError(f"{w}: scene: expected a brrt.geometry.scene.Scene, got {type(self.scene).__name__}")
        set_ = lambda k, v: object.__setattr__(self, k, v)  # noqa: E731 (frozen dataclass)

        cloud = _points(self.cloud_points, f"{w}: cloud_points")
        set_("cloud_points", cloud)
        set_("cloud_colors", _colors_u8(self.cloud_colors, len(cloud), f"{w}: cloud_colors"))

        if (self.grid is None) != (self.grid_spec is None):
            raise BrrtInputError(f"{w}: grid and grid_spec must be given together")
        if self.grid is not None:
            if not isinstance(self.grid_spec, GridSpec):
                raise BrrtInputError(f"{w}: grid_spec: expected a GridSpec, got {type(self.grid_spec).__name__}")
            g = np.asarray(self.grid, dtype=np.float32)
            if g.shape != self.grid_spec.shape:
                raise BrrtInputError(
                    f"{w}: grid: shape {g.shape} does not match grid_spec.shape {self.grid_spec.shape}"
                )
            if not np.isfinite(g).all() or (g.size and (g.min() < -1.0 or g.max() > 1.0)):
                raise BrrtInputError(f"{w}: grid: values must be finite and lie in [-1, 1]")
            set_("grid", g)

        tp = _points(self.tree_positions, f"{w}: tree_positions")
        if self.tree_parents is None:
            par = np.full(len(tp), -1, dtype=np.int64)
        else:
            par = np.asarray(self.tree_parents)
            if par.size == 0:
                par = np.zeros(0, dtype=np.int64)
            if par.ndim != 1 or len(par) != len(tp) or (par.size and not np.issubdtype(par.dtype, np.integer)):
                raise BrrtInputError(f"{w}: tree_parents: expected ({len(tp)},) integers, got {par.dtype} {par.shape}")
            par = par.astype(np.int64)
            if par.size and (par.min() < -1 or par.max() >= len(tp) or np.any(par == np.arange(len(tp)))):
                raise BrrtInputError(f"{w}: tree_parents: indices must be -1 (root) or another vertex's index")
        set_("tree_positions", tp)
        set_("tree_parents", par)

        for k in ("path", "path_smoothed", "bottlenecks_predicted", "bottlenecks_expert"):
            set_(k, _points(getattr(self, k), f"{w}: {k}"))
        set_("start", _point(self.start, f"{w}: start"))
        set_("goal", _point(self.goal, f"{w}: goal"))

        t = np.zeros(0) if self.t is None else np.asarray(self.t, dtype=np.float64).reshape(-1)
        if self.Q is None or np.size(self.Q) == 0:
            if t.size:
                raise BrrtInputError(f"{w}: t has {t.size} samples but Q is empty")
            Q = np.zeros((0, 0))
        else:
            Q = np.asarray(self.Q, dtype=np.float64)
            if Q.ndim != 2 or Q.shape[0] != t.size:
                raise BrrtInputError(f"{w}: Q: expected ({t.size}, nq) to match t, got shape {Q.shape}")
        if not (np.isfinite(t).all() and np.isfinite(Q).all()):
            raise BrrtInputError(f"{w}: t/Q: contain non-finite values")
        if t.size and (t[0] < 0.0 or np.any(np.diff(t) <= 0.0)):
            raise BrrtInputError(f"{w}: t: must start at >= 0 s and increase strictly")
        set_("t", t)
        set_("Q", Q)

        try:
            r = float(self.tool_radius)
        except (TypeError, ValueError) as exc:
            raise BrrtInputError(f"{w}: tool_radius: expected a number, got {self.tool_radius!r}") from exc
        if not math.isfinite(r) or r < 0.0:
            raise BrrtInputError(f"{w}: tool_radius: must be finite and >= 0, got {self.tool_radius!r}")
        set_("tool_radius", r)
        set_("metadata", _jsonable(self.metadata, f"{w}: metadata"))

    # ------------------------------------------------------------------------------------- derived views
    @property
    def n_samples(self) -> int:
        """Number of joint-trajectory samples (0 when the run has no trajectory)."""
        return int(self.t.size)

    def tree_edges(self) -> np.ndarray:
        """(E, 2) int64 ``(parent, child)`` vertex indices, one per non-root vertex, in vertex order."""
        child = np.flatnonzero(self.tree_parents >= 0)
        return np.stack([self.tree_parents[child], child], axis=1).astype(np.int64)

    def occupied_voxels(self, threshold: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Centres (V, 3) and values (V,) of the voxels whose value exceeds ``threshold`` (C order)."""
        if self.grid is None or self.grid_spec is None:
            return np.zeros((0, 3)), np.zeros(0, dtype=np.float32)
        mask = self.grid > threshold
        return self.grid_spec.voxel_centers()[mask], self.grid[mask]

    @classmethod
    def from_plan_result(cls, name: str, robot: str, result: Any, **kwargs: Any) -> "RunLog":
        """A RunLog taking ``path``/``tree_positions``/``tree_parents`` from a ``PlanResult`` (duck-typed)."""
        kwargs.setdefault("path", getattr(result, "waypoints", None))
        kwargs.setdefault("tree_positions", getattr(result, "tree_positions", None))
        kwargs.setdefault("tree_parents", getattr(result, "tree_parents", None))
        return cls(name=name, robot=robot, **kwargs)


# ----------------------------------------------------------------------------------------- robot views
def _geometry_frames(robot: "RobotModel") -> list[str]:
    """The frame each collision geometry hangs from (same order as ``robot.link_meshes``)."""
    frames = robot.model.frames
    out = []
    for g in robot.collision_model.geometryObjects:
        fid = int(g.parentFrame)
        if not 0 <= fid < len(frames):
            raise BrrtInputError(f"robot {robot.name!r}: geometry {g.name!r} has no valid parent frame")
        out.append(frames[fid].name)
    return out


def link_frames(robot: "RobotModel") -> list[str]:
    """Frames published as transforms (base-frame children), in model order.

    Every frame carrying a collision mesh, every link (BODY frame) that moves with a joint, and the tool frame;
    minus the base frame itself (the fixed frame of both logs).
    """
    import pinocchio as pin

    wanted = set(_geometry_frames(robot)) | {robot.tool_frame}
    for fr in robot.model.frames:
        if fr.type == pin.FrameType.BODY and fr.parentJoint != 0:
            wanted.add(fr.name)
    wanted.discard(robot.base_frame)
    return [fr.name for fr in robot.model.frames if fr.name in wanted]


def link_frame_meshes(robot: "RobotModel") -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``[(frame, V (N, 3) in that frame, F (M, 3) int64)]``: the collision meshes merged per parent frame.

    Computed from the public ``link_meshes(q_home)`` (base frame) moved back into each frame with ``fk``.
    Frames appear in model order; the base frame's mesh (if any) is in the base frame.
    """
    q = robot.q_home
    meshes = robot.link_meshes(q)
    frames = _geometry_frames(robot)
    if len(meshes) != len(frames):
        raise BrrtInputError(f"robot {robot.name!r}: link_meshes and collision_model disagree on the geometry count")
    poses = robot.fk(q)
    merged: dict[str, tuple[list[np.ndarray], list[np.ndarray], int]] = {}
    for (_, v, f), frame in zip(meshes, frames):
        T = np.eye(4) if frame == robot.base_frame else poses[frame]
        v_local = (np.asarray(v) - T[:3, 3]) @ T[:3, :3]
        vs, fs, n = merged.get(frame, ([], [], 0))
        vs.append(v_local)
        fs.append(np.asarray(f, dtype=np.int64) + n)
        merged[frame] = (vs, fs, n + len(v_local))
    order = [fr.name for fr in robot.model.frames if fr.name in merged]
    return [(k, np.concatenate(merged[k][0]), np.concatenate(merged[k][1])) for k in order]


def trajectory_or_home(run: RunLog, robot: "RobotModel") -> tuple[np.ndarray, np.ndarray]:
    """``(t, Q)`` of the run, or ``([0.0], [q_home])`` when it has none; checks ``Q``'s width against the robot."""
    if run.n_samples == 0:
        return np.zeros(1), np.asarray(robot.q_home, dtype=np.float64)[None]
    if run.Q.shape[1] != robot.nq:
        raise BrrtInputError(f"run {run.name!r}: Q has {run.Q.shape[1]} joints, robot {robot.name!r} has {robot.nq}")
    return run.t, run.Q


def link_poses(robot: "RobotModel", Q: np.ndarray, frames: list[str]) -> np.ndarray:
    """(T, F, 4, 4) base-frame poses of ``frames`` at every configuration of ``Q`` (T, nq)."""
    out = np.empty((len(Q), len(frames), 4, 4))
    for i, q in enumerate(Q):
        fk = robot.fk(q)
        for j, name in enumerate(frames):
            out[i, j] = fk[name]
    return out


def vertex_normals(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Area-weighted unit vertex normals (zero for unused vertices)."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    fn = np.cross(b - a, c - a)
    n = np.zeros_like(v)
    for k in range(3):
        np.add.at(n, f[:, k], fn)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, length, out=np.zeros_like(n), where=length > 0)


def rotation_to_quaternion(R: np.ndarray) -> np.ndarray:
    """(..., 3, 3) rotations to (..., 4) unit quaternions (x, y, z, w), w >= 0 (deterministic sign)."""
    from scipy.spatial.transform import Rotation

    R = np.asarray(R, dtype=np.float64)
    q = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat()
    q[q[:, 3] < 0] *= -1.0
    return q.reshape(*R.shape[:-2], 4)
