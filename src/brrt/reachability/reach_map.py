"""The arm's reachable workspace X at a fixed tool orientation, as a voxel map (the planner's sampling domain).

A voxel belongs to X when inverse kinematics puts ``tool_frame`` at its centre with the fixed tool rotation,
within the joint limits and free of self-collision (:meth:`RobotModel.ik_batch` checks both).

Computation (:func:`compute_reach_map`):

* the grid is the bounding box of the robot's workspace sphere (:meth:`RobotModel.workspace_sphere`) grown by
  ``padding``, cut below at ``z_min`` (the base plane: the arm stands on z = 0) and voxelized at
  ``resolution``; voxel (i, j, k) covers ``origin + resolution * [i, j, k]`` to ``... [i+1, j+1, k+1]``;
* voxels certainly out of reach are dropped before IK: centre farther than ``reach_radius() + reach_margin``
  from every point of the arc the shoulder sweeps with joint 1, or inside the axis-aligned box of the fixed
  base link's collision geometry (the base keep-out);
* the remaining *candidate* centres go through batched IK one x-slab (a y-z layer) at a time. Slabs are split
  into ``chunks`` fixed contiguous groups (balanced by candidate count); each chunk starts at the slab nearest
  the home tool position (warm start ``q_home``) and sweeps outward, every slab warm-started from the solutions
  of the slab before it (same (j, k), else the nearest solved voxel there). A chunk's random restarts come from
  its own seed stream (``SeedSequence(seed).spawn(chunks)``), so the map does not depend on how many worker
  processes share the chunks.
* ``refine_passes`` hole-filling passes retry failed candidates next to a reachable voxel (26-neighbourhood)
  from that neighbour's solution (it catches voxels that a sweep direction or a chunk border missed).

:class:`ReachMap` keeps the boolean map and one joint solution (float32) per reachable voxel, usable as IK
warm starts (:meth:`ReachMap.ik_seed`). It satisfies the planner's ``Domain`` protocol (``sample``,
``contains``; ``convex = False``). Files: :meth:`ReachMap.save` writes an ``.npz`` with fixed zip timestamps
(same map, same bytes); :func:`load_reach_map` reads it back.
"""

from __future__ import annotations

import dataclasses
import functools
import io
import json
import os
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator, Mapping, Optional, Union

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from brrt.config import check_seed
from brrt.errors import BrrtInputError, ConfigError
from brrt.parallel import process_pool
from brrt.progress import progress_bar

FORMAT = "brrt-reach-map"
VERSION = 1
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


# ------------------------------------------------------------------------------------------------ settings


@dataclass(frozen=True)
class ReachSettings:
    """How the reach map is computed (the ``reachability`` config section).

    ``orientation``: ``"default"`` (the robot's :meth:`default_tool_rotation`), 9 numbers (a row-major 3x3
    rotation matrix) or 4 numbers (a quaternion x, y, z, w), all in the base frame.
    ``z_min``: voxels lie above this height (the base plane); ``None`` keeps the whole workspace box.
    """

    resolution: float = 0.02
    padding: float = 0.05
    z_min: Optional[float] = 0.0
    orientation: Union[str, tuple[float, ...]] = "default"
    n_restarts: int = 6
    max_iter: int = 100
    tol: float = 1e-4
    rot_tol: float = 1e-3
    warm_start: bool = True
    refine_passes: int = 3
    reach_margin: float = 0.02
    base_keepout: bool = True
    chunks: int = 4
    seed: int = 0

    def __post_init__(self) -> None:
        object.__setattr__(self, "seed", check_seed(self.seed, "reachability.seed"))
        if not self.resolution > 0:
            raise ConfigError(f"config key 'reachability.resolution': must be > 0, got {self.resolution}")
        if self.padding < 0:
            raise ConfigError(f"config key 'reachability.padding': must be >= 0, got {self.padding}")
        if self.reach_margin < 0:
            raise ConfigError(f"config key 'reachability.reach_margin': must be >= 0, got {self.reach_margin}")
        for key in ("n_restarts", "refine_passes"):
            if getattr(self, key) < 0:
                raise ConfigError(f"config key 'reachability.{key}': must be >= 0, got {getattr(self, key)}")
        for key in ("max_iter", "chunks"):
            if getattr(self, key) < 1:
                raise ConfigError(f"config key 'reachability.{key}': must be >= 1, got {getattr(self, key)}")
        if not (self.tol > 0 and self.rot_tol > 0):
            raise ConfigError("config keys 'reachability.tol' and 'reachability.rot_tol' must be > 0")
        if isinstance(self.orientation, str):
            if self.orientation != "default":
                raise ConfigError(
                    f"config key 'reachability.orientation': {self.orientation!r} is not 'default', "
                    "9 numbers (row-major rotation matrix) or 4 numbers (quaternion x, y, z, w)"
                )
        else:
            object.__setattr__(self, "orientation", tuple(float(v) for v in self.orientation))
            parse_orientation(self.orientation, None)  # validate now


def parse_orientation(orientation: Union[str, tuple[float, ...], list, np.ndarray], robot: Any) -> np.ndarray:
    """The 3x3 tool rotation named by a :class:`ReachSettings` ``orientation`` value."""
    what = "config key 'reachability.orientation'"
    if isinstance(orientation, str):
        if orientation != "default":
            raise ConfigError(f"{what}: unknown value {orientation!r}")
        return np.array(robot.default_tool_rotation(), dtype=np.float64) if robot is not None else np.eye(3)
    v = np.asarray(orientation, dtype=np.float64).ravel()
    if not np.all(np.isfinite(v)):
        raise ConfigError(f"{what}: non-finite value in {v.tolist()}")
    if v.size == 4:
        n = np.linalg.norm(v)
        if n < 1e-9:
            raise ConfigError(f"{what}: zero quaternion")
        return Rotation.from_quat(v / n).as_matrix()
    if v.size == 9:
        R = v.reshape(3, 3)
        if np.abs(R @ R.T - np.eye(3)).max() > 1e-3 or np.linalg.det(R) <= 0:
            raise ConfigError(f"{what}: {v.tolist()} is not a rotation matrix (row-major)")
        u, _, vt = np.linalg.svd(R)  # snap hand-typed values onto the nearest rotation
        return u @ vt
    raise ConfigError(f"{what}: expected 'default', 9 or 4 numbers, got {v.size} numbers")


# ------------------------------------------------------------------------------------------------ the map


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class ReachMap:
    """Voxel map of the positions reachable at one tool rotation.

    ``reachable[i, j, k]`` is the voxel with centre ``origin + resolution * ([i, j, k] + 0.5)``. ``q`` holds one
    joint solution per reachable voxel, rows in C order of ``np.flatnonzero(reachable)`` (the order of
    :meth:`points`). ``stats``: counts from the computation (JSON-able).
    """

    origin: np.ndarray
    resolution: float
    reachable: np.ndarray
    rotation: np.ndarray
    robot: str
    q: np.ndarray
    stats: Mapping[str, Any] = field(default_factory=dict)

    convex = False  # class attribute: the planner checks steered points with contains()

    def __post_init__(self) -> None:
        origin = np.asarray(self.origin, dtype=np.float64)
        if origin.shape != (3,) or not np.all(np.isfinite(origin)):
            raise BrrtInputError(f"reach map origin: expected 3 finite numbers, got {origin!r}")
        res = float(self.resolution)
        if not (np.isfinite(res) and res > 0):
            raise BrrtInputError(f"reach map resolution: must be > 0, got {self.resolution!r}")
        reach = np.asarray(self.reachable)
        if reach.ndim != 3 or reach.dtype != bool:
            raise BrrtInputError(f"reach map 'reachable': expected a 3D bool array, got {reach.dtype} {reach.shape}")
        R = np.asarray(self.rotation, dtype=np.float64)
        if R.shape != (3, 3) or not np.all(np.isfinite(R)):
            raise BrrtInputError("reach map rotation: expected a finite 3x3 matrix")
        q = np.asarray(self.q, dtype=np.float32)
        n = int(reach.sum())
        if q.ndim != 2 or len(q) != n:
            raise BrrtInputError(f"reach map q: expected ({n}, nq) joint solutions, got shape {q.shape}")
        object.__setattr__(self, "origin", _readonly(origin))
        object.__setattr__(self, "resolution", res)
        object.__setattr__(self, "reachable", _readonly(reach))
        object.__setattr__(self, "rotation", _readonly(R))
        object.__setattr__(self, "q", _readonly(q))
        object.__setattr__(self, "robot", str(self.robot))
        object.__setattr__(self, "stats", dict(self.stats))

    # ---------------------------------------------------------------- geometry

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(int(s) for s in self.reachable.shape)  # type: ignore[return-value]

    @property
    def lo(self) -> np.ndarray:
        return self.origin.copy()

    @property
    def hi(self) -> np.ndarray:
        return self.origin + self.resolution * np.asarray(self.shape, dtype=np.float64)

    @property
    def n_reachable(self) -> int:
        return int(len(self.q))

    @property
    def volume_m3(self) -> float:
        return float(self.n_reachable * self.resolution**3)

    @functools.cached_property
    def _indices(self) -> np.ndarray:
        idx = np.argwhere(self.reachable)  # C order, the order of q
        idx.setflags(write=False)
        return idx

    def points(self) -> np.ndarray:
        """(M, 3) centres of the reachable voxels (rows match ``q``)."""
        return self.origin + (self._indices + 0.5) * self.resolution

    def voxel_index(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) int voxel indices of ``points`` and an (N,) mask of those inside the grid."""
        P = np.atleast_2d(np.asarray(points, dtype=np.float64))
        if P.ndim != 2 or P.shape[1] != 3:
            raise BrrtInputError(f"points: expected (N, 3), got shape {P.shape}")
        f = np.floor((P - self.origin) / self.resolution)
        inside = np.all(np.isfinite(f) & (f >= 0) & (f < np.asarray(self.shape)), axis=1)
        idx = np.where(inside[:, None], f, 0).astype(np.int64)
        return idx, inside

    def contains(self, points: np.ndarray) -> np.ndarray:
        """(N,) bool: the point lies in a reachable voxel."""
        idx, inside = self.voxel_index(points)
        out = np.zeros(len(idx), dtype=bool)
        out[inside] = self.reachable[idx[inside, 0], idx[inside, 1], idx[inside, 2]]
        return out

    @functools.cached_property
    def voxel_lookup(self) -> tuple[float, float, float, float, int, int, int, bytes]:
        """``(ox, oy, oz, resolution, nx, ny, nz, reachable)``: the origin, voxel size, shape and the C-order
        reachable flags as bytes. :meth:`contains_point` reads it, and so does the planner's compiled loop
        (``brrt.planning._rrtcore``), which tests every steered point without calling back into Python."""
        ox, oy, oz = (float(v) for v in self.origin)
        nx, ny, nz = (int(v) for v in self.shape)
        return ox, oy, oz, float(self.resolution), nx, ny, nz, np.ascontiguousarray(self.reachable).tobytes()

    def contains_point(self, x: float, y: float, z: float) -> bool:
        """:meth:`contains` for one point as three floats, without arrays: the planner's test of every steered
        point (a NumPy call costs tens of microseconds per point; this about one)."""
        ox, oy, oz, r, nx, ny, nz, flat = self.voxel_lookup
        fx, fy, fz = (x - ox) / r, (y - oy) / r, (z - oz) / r
        if not (0.0 <= fx < nx and 0.0 <= fy < ny and 0.0 <= fz < nz):  # NaN fails every comparison
            return False
        return flat[(int(fx) * ny + int(fy)) * nz + int(fz)] != 0

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """(n, 3) points uniform over the reachable volume: a reachable voxel uniformly, then a point in it."""
        n = int(n)
        if self.n_reachable == 0:
            raise BrrtInputError(f"reach map of {self.robot!r}: no reachable voxel to sample from")
        pick = rng.integers(0, self.n_reachable, size=n)
        u = rng.random((n, 3))
        eps = 1e-9  # keep samples off the voxel faces, so contains() agrees after rounding
        return self.origin + (self._indices[pick] + eps + u * (1.0 - 2.0 * eps)) * self.resolution

    @functools.cached_property
    def _tree(self) -> cKDTree:
        return cKDTree(self.points())

    def ik_seed(self, p: np.ndarray) -> np.ndarray:
        """The stored joint solution (float64) of the reachable voxel nearest to ``p`` ((3,) -> (nq,),
        (N, 3) -> (N, nq)): an IK warm start for a nearby target."""
        if self.n_reachable == 0:
            raise BrrtInputError(f"reach map of {self.robot!r}: no reachable voxel")
        P = np.asarray(p, dtype=np.float64)
        single = P.ndim == 1
        P2 = np.atleast_2d(P)
        if P2.ndim != 2 or P2.shape[1] != 3 or not np.all(np.isfinite(P2)):
            raise BrrtInputError(f"ik_seed: expected finite (3,) or (N, 3) points, got shape {P.shape}")
        _, nearest = self._tree.query(P2)
        Q = self.q[nearest].astype(np.float64)
        return Q[0] if single else Q

    def check_robot(self, robot: Any, n_probe: int = 8) -> None:
        """Refuse (:class:`BrrtInputError`) a ``robot`` (a :class:`~brrt.robots.model.RobotModel`) this map was not
        made for: another name, another number of joints, or (a URDF renamed, or edited since) stored solutions
        whose forward kinematics put the tool more than half a voxel from their voxels' centres, probed at
        ``n_probe`` voxels spread over the map (microseconds)."""
        what = f"domain: a reach map of robot {self.robot!r}"
        if self.robot != robot.name:
            raise BrrtInputError(f"{what} cannot plan for robot {robot.name!r} (its voxels and IK seeds are the "
                                 "other robot's)")  # fmt: skip
        if self.q.shape[1] != int(robot.nq):
            raise BrrtInputError(f"{what} holds {self.q.shape[1]}-joint solutions, but this robot {robot.name!r} "
                                 f"has {robot.nq} joints: another robot of that name (re-run reachability for "
                                 "it)")  # fmt: skip
        if self.n_reachable == 0:
            return
        rows = np.unique(np.linspace(0, self.n_reachable - 1, max(1, int(n_probe))).astype(np.int64))
        tool = robot.tool_pose_batch(self.q[rows].astype(np.float64))[:, :3, 3]
        centres = self.origin + (self._indices[rows] + 0.5) * self.resolution  # not all of points(): ~1 ms
        err = float(np.max(np.linalg.norm(tool - centres, axis=1)))
        if not err <= 0.5 * self.resolution:
            raise BrrtInputError(f"{what}: its stored joint solutions put this robot's tool up to {err:.3f} m from "
                                 f"their voxels (tolerance {0.5 * self.resolution:g} m): the map was made for another "
                                 f"robot of that name or an older URDF (re-run reachability for it)")  # fmt: skip

    def __repr__(self) -> str:
        return (
            f"ReachMap(robot={self.robot!r}, shape={self.shape}, resolution={self.resolution}, "
            f"n_reachable={self.n_reachable}, volume_m3={self.volume_m3:.4f})"
        )

    # ---------------------------------------------------------------- I/O

    def to_bytes(self) -> bytes:
        """The ``.npz`` file content: fixed entry order and zip timestamps, so the same map gives the same bytes."""
        arrays = {
            "format": np.array(FORMAT),
            "version": np.array(VERSION, dtype=np.int64),
            "robot": np.array(self.robot),
            "origin": self.origin,
            "resolution": np.array(self.resolution, dtype=np.float64),
            "rotation": self.rotation,
            "reachable": self.reachable,
            "q": self.q,
            "stats": np.array(json.dumps(self.stats, sort_keys=True)),
        }
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=6) as zf:
            for name, arr in arrays.items():
                info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = 0o644 << 16
                body = io.BytesIO()
                np.lib.format.write_array(body, np.asarray(arr, order="C"), allow_pickle=False)
                zf.writestr(info, body.getvalue(), compress_type=zipfile.ZIP_DEFLATED, compresslevel=6)
        return buf.getvalue()

    def save(self, path: str | os.PathLike) -> Path:
        from brrt.atomic import atomic_write_bytes

        return atomic_write_bytes(path, self.to_bytes())


def load_reach_map(path: str | os.PathLike) -> ReachMap:
    """Read a map written by :meth:`ReachMap.save`; :class:`BrrtInputError` naming the file if it is missing,
    not a reach map, or damaged."""
    path = Path(path)
    if path.is_dir():
        raise BrrtInputError(f"{path}: is a folder, not a reach map file (data/reachability/reach_map.npz)")
    if not path.is_file():
        raise BrrtInputError(f"{path}: reach map file not found")
    if not zipfile.is_zipfile(path):  # np.load would take any other file for a pickle and say so
        raise BrrtInputError(f"{path}: not a reach map (not a complete .npz archive: truncated, or not written by "
                             "the reachability stage)")
    try:
        with np.load(path, allow_pickle=False) as npz:
            keys = set(npz.files)
            need = {"format", "version", "robot", "origin", "resolution", "rotation", "reachable", "q"}
            if not need <= keys:
                raise BrrtInputError(f"{path}: not a reach map (missing {sorted(need - keys)})")
            if str(npz["format"]) != FORMAT:
                raise BrrtInputError(f"{path}: not a reach map (format {str(npz['format'])!r})")
            if int(npz["version"]) != VERSION:
                raise BrrtInputError(f"{path}: unsupported reach map version {int(npz['version'])}")
            stats = json.loads(str(npz["stats"])) if "stats" in keys else {}
            return ReachMap(
                origin=npz["origin"],
                resolution=float(npz["resolution"]),
                reachable=npz["reachable"],
                rotation=npz["rotation"],
                robot=str(npz["robot"]),
                q=npz["q"],
                stats=stats,
            )
    except BrrtInputError as exc:
        if str(path) in str(exc):
            raise
        raise BrrtInputError(f"{path}: invalid reach map ({exc})") from exc
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile, json.JSONDecodeError) as exc:
        raise BrrtInputError(f"{path}: cannot read reach map ({type(exc).__name__}: {exc})") from exc


# ------------------------------------------------------------------------------------------------ computation


@dataclass(frozen=True)
class _Grid:
    origin: np.ndarray
    shape: tuple[int, int, int]
    resolution: float

    def centres(self, idx: np.ndarray) -> np.ndarray:
        return self.origin + (np.asarray(idx, dtype=np.float64) + 0.5) * self.resolution


def reach_grid(robot: Any, settings: ReachSettings) -> _Grid:
    """The voxel box: the workspace sphere's bounding box grown by ``padding``, cut below at ``z_min``."""
    centre, radius = robot.workspace_sphere()
    lo = np.asarray(centre, dtype=np.float64) - radius - settings.padding
    hi = np.asarray(centre, dtype=np.float64) + radius + settings.padding
    if settings.z_min is not None:
        lo[2] = max(lo[2], float(settings.z_min))
        if hi[2] <= lo[2]:
            raise BrrtInputError(f"reachability.z_min {settings.z_min} lies above the workspace (top {hi[2]:.3f} m)")
    res = settings.resolution
    shape = tuple(int(max(1, np.ceil((hi[a] - lo[a]) / res - 1e-9))) for a in range(3))
    return _Grid(origin=lo, shape=shape, resolution=res)  # type: ignore[arg-type]


def _shoulder_arc(robot: Any, n: int = 181) -> tuple[np.ndarray, float]:
    """Points of the arc the shoulder sweeps (within the joint limits) and half the largest gap between two
    neighbouring samples. Only the first joint of the tool chain moves the shoulder; rather than assume which
    joint that is, every joint is swept alone from ``q_home`` (the others just add the home point)."""
    home = np.asarray(robot.q_home, dtype=np.float64)
    arcs, gap = [], 0.0
    for j in range(robot.nq):
        qs = np.tile(home, (n, 1))
        qs[:, j] = np.linspace(robot.q_lower[j], robot.q_upper[j], n)
        S = np.array([robot.shoulder_position(q) for q in qs])
        gap = max(gap, float(np.linalg.norm(np.diff(S, axis=0), axis=1).max()))
        arcs.append(S)
    return np.concatenate(arcs), gap / 2.0


def _base_boxes(robot: Any) -> list[tuple[np.ndarray, np.ndarray]]:
    """Axis-aligned boxes (base frame) of the collision geometry fixed to the base (parent joint 0)."""
    boxes = []
    meshes = robot.link_meshes(robot.q_home)
    for (name, V, _), g in zip(meshes, robot.collision_model.geometryObjects):
        if int(g.parentJoint) == 0 and len(V):
            boxes.append((V.min(axis=0), V.max(axis=0)))
    return boxes


def candidate_mask(robot: Any, grid: _Grid, settings: ReachSettings) -> np.ndarray:
    """(nx, ny, nz) bool: voxels not certainly out of reach (the ones that go through IK)."""
    nx, ny, nz = grid.shape
    arc, sag = _shoulder_arc(robot)
    tree = cKDTree(arc)
    limit = robot.reach_radius() + settings.reach_margin + sag
    mask = np.zeros(grid.shape, dtype=bool)
    jj, kk = np.meshgrid(np.arange(ny), np.arange(nz), indexing="ij")
    boxes = _base_boxes(robot) if settings.base_keepout else []
    for i in range(nx):
        idx = np.column_stack([np.full(jj.size, i), jj.ravel(), kk.ravel()])
        P = grid.centres(idx)
        d, _ = tree.query(P)
        ok = d <= limit
        for lo, hi in boxes:
            ok &= ~np.all((P >= lo) & (P <= hi), axis=1)
        mask[i] = ok.reshape(ny, nz)
    return mask


def _chunk_slabs(counts: np.ndarray, n_chunks: int) -> list[tuple[int, int]]:
    """Split slabs 0..nx-1 into at most ``n_chunks`` contiguous [a, b) ranges of about equal candidate count."""
    nonempty = np.flatnonzero(counts)
    if len(nonempty) == 0:
        return []
    first, last = int(nonempty[0]), int(nonempty[-1]) + 1
    cum = np.cumsum(counts[first:last])
    total = cum[-1]
    cuts = [first]
    for c in range(1, n_chunks):
        b = first + int(np.searchsorted(cum, total * c / n_chunks)) + 1
        if cuts[-1] < b < last:
            cuts.append(b)
    cuts.append(last)
    return [(a, b) for a, b in zip(cuts[:-1], cuts[1:]) if b > a]


def _sweep_order(a: int, b: int, start: int) -> list[tuple[int, Optional[int]]]:
    """(slab, parent slab) pairs: from ``start`` up to b-1, then from start-1 down to a."""
    s = int(np.clip(start, a, b - 1))
    order: list[tuple[int, Optional[int]]] = [(s, None)]
    order += [(i, i - 1) for i in range(s + 1, b)]
    order += [(i, i + 1) for i in range(s - 1, a - 1, -1)]
    return order


@dataclass(frozen=True)
class _Chunk:
    robot: str
    settings: ReachSettings
    grid: _Grid
    rotation: np.ndarray
    slabs: tuple[int, int]
    start: int
    seed: np.random.SeedSequence
    candidates: np.ndarray  # (b - a, ny, nz) bool


def _ik_kwargs(s: ReachSettings) -> dict:
    return dict(n_restarts=s.n_restarts, tol=s.tol, max_iter=s.max_iter, rot_tol=s.rot_tol)


def _run_chunk(chunk: _Chunk, robot: Any = None) -> tuple[np.ndarray, np.ndarray]:
    """IK over one chunk's slabs. Returns (ok (b-a, ny, nz) bool, Q (b-a, ny, nz, nq) float64)."""
    if robot is None:
        from brrt.robots.catalog import load_robot

        robot = load_robot(chunk.robot)
    s, g = chunk.settings, chunk.grid
    a, b = chunk.slabs
    _, ny, nz = g.shape
    rng = np.random.default_rng(chunk.seed)
    ok = np.zeros((b - a, ny, nz), dtype=bool)
    Q = np.zeros((b - a, ny, nz, robot.nq))
    home = np.asarray(robot.q_home, dtype=np.float64)
    for slab, parent in _sweep_order(a, b, chunk.start):
        cand = chunk.candidates[slab - a]
        jk = np.argwhere(cand)
        if len(jk) == 0:
            continue
        idx = np.column_stack([np.full(len(jk), slab), jk])
        P = g.centres(idx)
        q0 = np.broadcast_to(home, (len(jk), robot.nq)).copy()
        if s.warm_start and parent is not None:
            pok = ok[parent - a]
            if pok.any():
                solved = np.argwhere(pok)
                same = pok[jk[:, 0], jk[:, 1]]
                q0[same] = Q[parent - a][jk[same, 0], jk[same, 1]]
                if not same.all():
                    _, near = cKDTree(solved).query(jk[~same])
                    q0[~same] = Q[parent - a][solved[near, 0], solved[near, 1]]
        sol, good = robot.ik_batch(P, chunk.rotation, q0s=q0, rng=rng, **_ik_kwargs(s))
        ok[slab - a][jk[good, 0], jk[good, 1]] = True
        Q[slab - a][jk[good, 0], jk[good, 1]] = sol[good]
    return ok, Q


def _run_chunk_star(chunk: _Chunk) -> tuple[np.ndarray, np.ndarray]:
    return _run_chunk(chunk)


def _map_chunks(chunks: list[_Chunk], robot: Any, workers: int) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    if workers <= 1 or len(chunks) <= 1:
        for c in chunks:
            yield _run_chunk(c, robot)
        return
    with process_pool(workers) as pool:
        yield from pool.map(_run_chunk_star, chunks)


def _refine(robot: Any, grid: _Grid, cand: np.ndarray, ok: np.ndarray, Q: np.ndarray, rotation: np.ndarray,
            settings: ReachSettings, rng: np.random.Generator) -> int:
    """Retry failed candidates that touch a reachable voxel, from that neighbour's solution. Returns #added."""
    from scipy.ndimage import binary_dilation

    failed = cand & ~ok
    near = failed & binary_dilation(ok, structure=np.ones((3, 3, 3), dtype=bool))
    idx = np.argwhere(near)
    if len(idx) == 0:
        return 0
    solved = np.argwhere(ok)
    _, nn = cKDTree(solved).query(idx)
    q0 = Q[tuple(solved[nn].T)]
    kw = _ik_kwargs(settings)
    kw["n_restarts"] = min(kw["n_restarts"], 2)  # the neighbour seed is the point of the pass
    sol, good = robot.ik_batch(grid.centres(idx), rotation, q0s=q0, rng=rng, **kw)
    hit = idx[good]
    ok[tuple(hit.T)] = True
    Q[tuple(hit.T)] = sol[good]
    return int(good.sum())


def compute_reach_map(
    robot: Any,
    settings: ReachSettings = ReachSettings(),
    *,
    workers: int = 1,
    progress: Optional[bool] = None,
) -> ReachMap:
    """The reach map of ``robot`` (a :class:`RobotModel`) at the settings' fixed tool orientation.

    ``workers`` processes share the fixed chunks (the result does not depend on it); ``progress``: a
    :func:`brrt.progress.progress_bar` over chunks (``None``: a bar on a TTY, log lines otherwise).
    """
    R = parse_orientation(settings.orientation, robot)
    grid = reach_grid(robot, settings)
    cand = candidate_mask(robot, grid, settings)
    nx = grid.shape[0]
    counts = cand.reshape(nx, -1).sum(axis=1)
    ranges = _chunk_slabs(counts, settings.chunks)
    home_x = float(robot.tool_position(robot.q_home)[0])
    home_slab = int(np.floor((home_x - grid.origin[0]) / grid.resolution))
    ss = np.random.SeedSequence(settings.seed)
    chunk_seeds = ss.spawn(settings.chunks + 1)  # the last stream drives the refinement passes
    chunks = [
        _Chunk(robot=robot.source, settings=settings, grid=grid, rotation=R, slabs=(a, b),
               start=int(np.clip(home_slab, a, b - 1)), seed=chunk_seeds[c], candidates=cand[a:b])
        for c, (a, b) in enumerate(ranges)
    ]  # fmt: skip
    workers = max(1, min(int(workers), len(chunks), os.cpu_count() or 1))
    ok = np.zeros(grid.shape, dtype=bool)
    Q = np.zeros(grid.shape + (robot.nq,))
    bar = progress_bar(int(cand.sum()), f"reach map {robot.name}", "voxel", progress)
    for (a, b), (ok_c, Q_c) in zip(ranges, _map_chunks(chunks, robot, workers)):
        ok[a:b] = ok_c
        Q[a:b] = Q_c
        bar.update(int(cand[a:b].sum()))
    bar.close()
    n_sweep = int(ok.sum())
    rng = np.random.default_rng(chunk_seeds[-1])
    added = 0
    for _ in range(settings.refine_passes):
        n = _refine(robot, grid, cand, ok, Q, R, settings, rng)
        added += n
        if n == 0:
            break
    n_cand = int(cand.sum())
    n_reach = int(ok.sum())
    stats = {
        "n_voxels": int(np.prod(grid.shape)),
        "n_candidates": n_cand,
        "n_reachable": n_reach,
        "n_added_by_refinement": added,
        "n_reachable_after_sweep": n_sweep,
        "ik_success_rate": (n_reach / n_cand) if n_cand else 0.0,
        "settings": _settings_dict(settings),
    }
    return ReachMap(
        origin=grid.origin, resolution=grid.resolution, reachable=ok, rotation=R, robot=robot.name,
        q=Q[ok].astype(np.float32), stats=stats,
    )  # fmt: skip


def _settings_dict(settings: ReachSettings) -> dict:
    d = dataclasses.asdict(settings)
    if not isinstance(d["orientation"], str):
        d["orientation"] = list(d["orientation"])
    return d


# ------------------------------------------------------------------------------------------------ figures


def _first_hit(reachable: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """Index of the first reachable voxel along ``axis`` (from index 0) and the mask of columns with any."""
    any_ = reachable.any(axis=axis)
    first = np.argmax(reachable, axis=axis)
    return first, any_


def _png_bytes(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    return buf.getvalue()


def reach_figure_bytes(reach_map: ReachMap, shoulder: Optional[np.ndarray] = None) -> dict[str, bytes]:
    """``{"rear.png": ..., "bottom.png": ...}``: the paper's Fig. 6 views of the reachable workspace.

    * rear: looking along +x (from behind the robot), the y-z projection;
    * bottom: looking up along +z (from below), the x-y projection.

    Left panel: depth of the first reachable voxel the viewer meets (x, resp. z); right panel: the reachable
    thickness along the line of sight (shows holes inside the envelope). The base origin is a black cross, the
    shoulder (when given) a white circle.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    m = reach_map
    lo, hi, res = m.lo, m.hi, m.resolution
    out = {}
    views = [
        ("rear.png", 0, (1, 2), "viridis", "rear view (looking along +x): y-z projection"),
        ("bottom.png", 2, (0, 1), "plasma", "bottom view (looking up along +z): x-y projection"),
    ]
    for name, axis, (h, v), cmap, what in views:
        first, any_ = _first_hit(m.reachable, axis)
        depth = np.where(any_, lo[axis] + (first + 0.5) * res, np.nan)  # indexed (h, v)
        thick = np.where(any_, m.reachable.sum(axis=axis) * res, np.nan)
        fig, axes = plt.subplots(1, 2, figsize=(11.5, 5.0))
        panels = [
            (depth, cmap, f"{'xyz'[axis]} of the first reachable voxel seen [m]"),
            (thick, "cividis", f"reachable thickness along {'xyz'[axis]} [m]"),
        ]
        for ax, (img, cm, label) in zip(axes, panels):
            im = ax.imshow(img.T, origin="lower", cmap=cm, extent=(lo[h], hi[h], lo[v], hi[v]),
                           interpolation="nearest")  # fmt: skip
            ax.plot([0.0], [0.0], marker="x", color="black", ms=11, mew=2.5, label="base origin", ls="none")
            if shoulder is not None:
                ax.plot([shoulder[h]], [shoulder[v]], marker="o", mfc="white", mec="black", ms=7, label="shoulder",
                        ls="none")  # fmt: skip
            ax.set_xlabel("xyz"[h] + " [m]")
            ax.set_ylabel("xyz"[v] + " [m]")
            ax.set_aspect("equal")
            ax.legend(loc="upper right", fontsize=7)
            fig.colorbar(im, ax=ax, shrink=0.8, label=label)
        fig.suptitle(
            f"{m.robot}: reachable workspace at the fixed tool orientation, {what}\n"
            f"{m.n_reachable} voxels of {res * 100:.0f} cm, {m.volume_m3:.3f} m³",
            fontsize=10,
        )
        fig.tight_layout()
        out[name] = _png_bytes(fig)
        plt.close(fig)
    return out


def reach_figures(reach_map: ReachMap, out_dir: str | os.PathLike, shoulder: Optional[np.ndarray] = None) -> list[Path]:
    """Write ``rear.png`` and ``bottom.png`` (see :func:`reach_figure_bytes`) into ``out_dir``."""
    from brrt.atomic import atomic_write_bytes

    out_dir = Path(out_dir)
    return [atomic_write_bytes(out_dir / n, b) for n, b in reach_figure_bytes(reach_map, shoulder).items()]
