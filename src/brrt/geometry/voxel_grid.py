"""The network's input: a 32³ occupancy grid of the sensed scene, built by ray traversal from the sensor.

Grid convention
---------------
A :class:`GridSpec` is an axis-aligned box of ``shape`` cubic voxels of edge ``voxel_size`` whose *minimum
corner* is ``origin``. Voxel ``(i, j, k)`` covers the half-open box
``origin + s*[i, j, k]  <=  p  <  origin + s*[i+1, j+1, k+1]``, so a point maps to ``floor((p - origin) / s)``
and the grid covers ``[origin, hi)`` with ``hi = origin + s*shape``. Arrays are indexed ``grid[i, j, k]``
(x, y, z order).

Occupancy values
----------------
:func:`occupancy_grid` casts one ray from the sensor origin to every point (Amanatides & Woo traversal,
clipped to the grid box with a slab test). Per voxel it counts ``h`` hits (ray endpoints inside the voxel)
and ``m`` misses (rays that pass through the voxel before reaching their endpoint voxel), then::

    L     = clip(h * logit(p_hit) + m * logit(p_miss), logit(clamp[0]), logit(clamp[1]))
    p     = 1 / (1 + exp(-L))
    value = 2 p - 1  (= tanh(L / 2))          for voxels with h + m > 0
    value = 0                                  for voxels no ray touched (unknown)

This is OctoMap's log-odds sensor model, except that the clamp is applied once to the sum rather than after
every update, which makes the result independent of the order of the points (and deterministic).

The traversal is vectorised: all rays advance in lockstep, one voxel boundary per iteration (at most
``sum(shape) - 3`` iterations); each ray takes exactly the Manhattan number of steps between its first and
last voxel, choosing at every step the axis whose boundary comes first, so it always ends in its endpoint
voxel.
"""

from __future__ import annotations

import io
import json
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence, Union

import numpy as np

from brrt.atomic import atomic_write_bytes, read_json
from brrt.errors import BrrtInputError

__all__ = [
    "GridSpec",
    "occupancy_grid",
    "traverse_rays",
    "traverse_reference",
    "save_grid",
    "load_grid",
    "GRID_NPY",
    "GRID_JSON",
]

GRID_NPY = "grid.npy"
GRID_JSON = "grid.json"
_DICT_KEYS = frozenset({"origin", "voxel_size", "shape"})

PathLike = Union[str, os.PathLike]


# --------------------------------------------------------------------------------------------- GridSpec
@dataclass(frozen=True)
class GridSpec:
    """An axis-aligned voxel grid: min corner ``origin`` (m), cubic voxels of edge ``voxel_size`` (m)."""

    origin: tuple[float, float, float]
    voxel_size: float
    shape: tuple[int, int, int] = (32, 32, 32)

    def __post_init__(self) -> None:
        try:
            origin = tuple(float(v) for v in self.origin)
        except (TypeError, ValueError, OverflowError) as exc:  # OverflowError: an integer beyond any float
            raise BrrtInputError(f"grid origin: expected 3 numbers, got {self.origin!r}") from exc
        if len(origin) != 3 or not all(math.isfinite(v) for v in origin):
            raise BrrtInputError(f"grid origin: expected 3 finite numbers, got {self.origin!r}")
        try:
            s = float(self.voxel_size)
        except (TypeError, ValueError, OverflowError) as exc:
            raise BrrtInputError(f"grid voxel_size: expected a number, got {self.voxel_size!r}") from exc
        if not math.isfinite(s) or s <= 0.0:
            raise BrrtInputError(f"grid voxel_size: must be positive and finite, got {self.voxel_size!r}")
        shape = tuple(self.shape)
        if len(shape) != 3 or not all(
            isinstance(n, (int, np.integer)) and not isinstance(n, bool) and int(n) > 0 for n in shape
        ):
            raise BrrtInputError(f"grid shape: expected 3 positive integers, got {self.shape!r}")
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "voxel_size", s)
        object.__setattr__(self, "shape", tuple(int(n) for n in shape))

    # constructors ----------------------------------------------------------------------------------
    @classmethod
    def from_bounds(
        cls, lo: Sequence[float], hi: Sequence[float], shape: tuple[int, int, int] = (32, 32, 32)
    ) -> "GridSpec":
        """The smallest grid of cubic voxels covering the box ``[lo, hi]``, centred on it.

        ``voxel_size = max((hi - lo) / shape)``; on the other axes the grid extends equally on both sides.
        """
        lo_a = np.asarray(lo, dtype=np.float64)
        hi_a = np.asarray(hi, dtype=np.float64)
        if lo_a.shape != (3,) or hi_a.shape != (3,) or not (np.isfinite(lo_a).all() and np.isfinite(hi_a).all()):
            raise BrrtInputError(f"grid bounds: expected two finite 3-vectors, got {lo!r}, {hi!r}")
        if not np.all(hi_a > lo_a):
            raise BrrtInputError(f"grid bounds: need hi > lo on every axis, got lo={lo!r}, hi={hi!r}")
        n = np.asarray(cls._check_shape(shape), dtype=np.float64)
        s = float(np.max((hi_a - lo_a) / n))
        origin = lo_a - (s * n - (hi_a - lo_a)) / 2.0
        return cls(tuple(origin.tolist()), s, tuple(int(v) for v in n))

    @classmethod
    def centered(
        cls, center: Sequence[float], voxel_size: float, shape: tuple[int, int, int] = (32, 32, 32)
    ) -> "GridSpec":
        """A grid whose box is centred on ``center``."""
        c = np.asarray(center, dtype=np.float64)
        if c.shape != (3,) or not np.isfinite(c).all():
            raise BrrtInputError(f"grid center: expected a finite 3-vector, got {center!r}")
        n = np.asarray(cls._check_shape(shape), dtype=np.float64)
        origin = c - float(voxel_size) * n / 2.0
        return cls(tuple(origin.tolist()), voxel_size, tuple(int(v) for v in n))

    @staticmethod
    def _check_shape(shape: Any) -> tuple[int, int, int]:
        try:
            t = tuple(shape)
        except TypeError as exc:
            raise BrrtInputError(f"grid shape: expected 3 positive integers, got {shape!r}") from exc
        if len(t) != 3 or not all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v > 0 for v in t):
            raise BrrtInputError(f"grid shape: expected 3 positive integers, got {shape!r}")
        return tuple(int(v) for v in t)  # type: ignore[return-value]

    # geometry -------------------------------------------------------------------------------------
    @property
    def lo(self) -> np.ndarray:
        """Minimum corner (= ``origin``) as an array."""
        return np.asarray(self.origin, dtype=np.float64)

    @property
    def hi(self) -> np.ndarray:
        """Maximum corner ``origin + voxel_size * shape`` (exclusive)."""
        return self.lo + self.voxel_size * np.asarray(self.shape, dtype=np.float64)

    @property
    def n_voxels(self) -> int:
        return int(np.prod(self.shape))

    def index_of(self, points: Any) -> np.ndarray:
        """Integer voxel indices ``floor((p - origin) / voxel_size)``, shape ``(N, 3)`` int64 (or ``(3,)``).

        Indices are not clipped: points outside the grid give indices outside ``[0, shape)``
        (see :meth:`contains`).
        """
        p = np.asarray(points, dtype=np.float64)
        return np.floor((p - self.lo) / self.voxel_size).astype(np.int64)

    def contains(self, points: Any) -> np.ndarray:
        """Boolean mask of the points whose voxel index is inside the grid."""
        idx = self.index_of(points)
        return np.all((idx >= 0) & (idx < np.asarray(self.shape)), axis=-1)

    def voxel_centers(self) -> np.ndarray:
        """Centres of all voxels, shape ``(*shape, 3)``: ``centers[i, j, k] = origin + s * ([i, j, k] + 0.5)``."""
        axes = [self.origin[a] + self.voxel_size * (np.arange(self.shape[a]) + 0.5) for a in range(3)]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    # serialisation --------------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {"origin": list(self.origin), "voxel_size": self.voxel_size, "shape": list(self.shape)}

    @classmethod
    def from_dict(cls, data: Any, where: str = "grid spec") -> "GridSpec":
        if not isinstance(data, dict):
            raise BrrtInputError(f"{where}: expected an object with keys {sorted(_DICT_KEYS)}, "
                                 f"got {type(data).__name__}")
        keys = set(data)
        if keys != _DICT_KEYS:
            extra, missing = sorted(keys - _DICT_KEYS), sorted(_DICT_KEYS - keys)
            raise BrrtInputError(f"{where}: unknown keys {extra}, missing keys {missing}")
        origin, s, shape = data["origin"], data["voxel_size"], data["shape"]
        if not isinstance(origin, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in origin
        ):
            raise BrrtInputError(f"{where}: key 'origin' must be a list of 3 numbers, got {origin!r}")
        if not isinstance(s, (int, float)) or isinstance(s, bool):
            raise BrrtInputError(f"{where}: key 'voxel_size' must be a number, got {s!r}")
        if not isinstance(shape, list) or not all(isinstance(v, int) and not isinstance(v, bool) for v in shape):
            raise BrrtInputError(f"{where}: key 'shape' must be a list of 3 integers, got {shape!r}")
        try:
            return cls(tuple(origin), s, tuple(shape))  # type: ignore[arg-type]
        except BrrtInputError as exc:
            raise BrrtInputError(f"{where}: {exc}") from exc


# ------------------------------------------------------------------------------------------ traversal
def _as_points(points: Any, what: str) -> np.ndarray:
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise BrrtInputError(f"{what}: expected an (N, 3) array of numbers") from exc
    if p.ndim != 2 or p.shape[1] != 3:
        raise BrrtInputError(f"{what}: expected shape (N, 3), got {p.shape}")
    if not np.isfinite(p).all():
        raise BrrtInputError(f"{what}: contains non-finite values")
    return p


def _as_starts(starts: Any, n: int, what: str) -> np.ndarray:
    try:
        a = np.asarray(starts, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise BrrtInputError(f"{what}: expected a 3-vector or an (N, 3) array") from exc
    if a.shape == (3,):
        a = np.broadcast_to(a, (n, 3))
    if a.shape != (n, 3):
        raise BrrtInputError(f"{what}: expected shape (3,) or ({n}, 3), got {a.shape}")
    if not np.isfinite(a).all():
        raise BrrtInputError(f"{what}: contains non-finite values")
    return a


def _slab(a: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Parameter interval ``[t0, t1]`` (within [0, 1]) of the segments ``a + t d`` inside the box [lo, hi]."""
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (lo - a) / d
        tb = (hi - a) / d
    parallel = d == 0.0
    inside = (a >= lo) & (a < hi)
    tmin = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(ta, tb))
    tmax = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(ta, tb))
    t0 = np.maximum(tmin.max(axis=1), 0.0)
    t1 = np.minimum(tmax.min(axis=1), 1.0)
    return t0, t1


def _traverse(
    starts: np.ndarray, ends: np.ndarray, spec: GridSpec, with_rays: bool
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
    """Core lockstep traversal.

    Returns ``(pass_flat, pass_ray, last_flat, last_ray, last_is_hit)``: flat indices of the voxels crossed
    before each ray's last voxel (and the rays they belong to, when ``with_rays``), and each traversing ray's
    last voxel together with whether that is its endpoint voxel (a hit) or the voxel where it leaves the grid.
    """
    n = np.asarray(spec.shape, dtype=np.int64)
    lo, hi, s = spec.lo, spec.hi, spec.voxel_size
    strides = np.array([n[1] * n[2], n[2], 1], dtype=np.int64)

    d = ends - starts
    t0, t1 = _slab(starts, d, lo, hi)
    end_idx = np.floor((ends - lo) / s).astype(np.int64)
    end_in = np.all((end_idx >= 0) & (end_idx < n), axis=1)
    active = end_in | (t0 < t1)
    rays = np.flatnonzero(active)
    a, d, t0, t1, end_idx, end_in = starts[rays], d[rays], t0[rays], t1[rays], end_idx[rays], end_in[rays]

    p0 = a + t0[:, None] * d
    first = np.clip(np.floor((p0 - lo) / s).astype(np.int64), 0, n - 1)
    p1 = a + t1[:, None] * d
    exit_idx = np.clip(np.floor((p1 - lo) / s).astype(np.int64), 0, n - 1)
    last = np.where(end_in[:, None], end_idx, exit_idx)

    # The walk must be monotone along d; rounding at a boundary can (in measure-zero cases) contradict that,
    # in which case the first voxel takes the last one's index on that axis.
    delta = last - first
    bad = delta * np.sign(d).astype(np.int64) < 0
    bad |= (d == 0.0) & (delta != 0)
    first = np.where(bad, last, first)
    delta = last - first
    step = np.sign(delta)
    remaining = np.abs(delta)
    n_steps = remaining.sum(axis=1)

    with np.errstate(divide="ignore", invalid="ignore"):
        plane = lo + s * (first + (step > 0))
        t_max = np.where(remaining > 0, (plane - a) / d, np.inf)
        t_delta = np.where(remaining > 0, s / np.abs(d), np.inf)

    # Longest walks first so that the rays still walking at iteration k are a prefix.
    order = np.argsort(-n_steps, kind="stable")
    n_sorted = n_steps[order]
    cur = (first[order] * strides).sum(axis=1)
    flat_step = (step[order] * strides).reshape(-1)
    t_max = np.ascontiguousarray(t_max[order]).reshape(-1)
    t_delta = np.ascontiguousarray(t_delta[order]).reshape(-1)
    remaining = np.ascontiguousarray(remaining[order]).reshape(-1)
    ray_sorted = rays[order]

    total = int(n_sorted.sum())
    pass_flat = np.empty(total, dtype=np.int64)
    pass_ray = np.empty(total, dtype=np.int64) if with_rays else None
    max_steps = int(n_sorted[0]) if n_sorted.size else 0
    # active count per iteration k = number of rays with n_steps > k (n_sorted is descending)
    counts = np.searchsorted(-n_sorted, -np.arange(max_steps), side="left")
    base3 = np.arange(n_sorted.size, dtype=np.int64) * 3
    pos = 0
    for k in range(max_steps):
        m = int(counts[k])
        pass_flat[pos : pos + m] = cur[:m]
        if pass_ray is not None:
            pass_ray[pos : pos + m] = ray_sorted[:m]
        pos += m
        tm = t_max[: 3 * m].reshape(m, 3)
        li = base3[:m] + np.argmin(tm, axis=1)
        cur[:m] += flat_step[li]
        rem = remaining[li] - 1
        remaining[li] = rem
        t_max[li] = np.where(rem > 0, t_max[li] + t_delta[li], np.inf)

    last_flat = (last * strides).sum(axis=1)
    return pass_flat, pass_ray, last_flat, rays, end_in


def traverse_rays(
    starts: Any, ends: Any, spec: GridSpec
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised traversal of the segments ``starts -> ends`` through the grid.

    ``starts`` is a 3-vector (one sensor) or an ``(N, 3)`` array. Returns ``(ray, ijk, is_hit)``: for every
    (ray, voxel) pair the ray passes through inside the grid, its ray index, voxel index ``(M, 3)`` and whether
    it is that ray's endpoint voxel. Each ray's voxels come in order along the ray; the ray's endpoint voxel,
    when inside the grid, is last and flagged ``is_hit``.
    """
    e = _as_points(ends, "ray ends")
    a = _as_starts(starts, e.shape[0], "ray starts")
    pass_flat, pass_ray, last_flat, last_ray, last_hit = _traverse(a, e, spec, with_rays=True)
    assert pass_ray is not None
    flat = np.concatenate([pass_flat, last_flat])
    ray = np.concatenate([pass_ray, last_ray])
    hit = np.concatenate([np.zeros(pass_flat.size, dtype=bool), last_hit])
    # stable sort by ray keeps the per-ray walking order (pass records are written in step order)
    order = np.argsort(ray, kind="stable")
    ijk = np.stack(np.unravel_index(flat[order], spec.shape), axis=1).astype(np.int64)
    return ray[order], ijk, hit[order]


def traverse_reference(origin: Any, end: Any, spec: GridSpec, eps: float = 1e-12) -> list[tuple[int, int, int]]:
    """Brute-force reference for ONE segment: every voxel whose box the segment crosses, in order along it.

    An exact slab intersection of the segment with each of the grid's voxels; a voxel counts when the
    segment spends a parameter interval longer than ``eps`` inside it (so touching an edge or a corner does
    not count). The endpoint voxel, when the endpoint is inside the grid, is the last entry. Slow
    (O(number of voxels)); for tests only. Degenerate rays (zero length, or lying exactly on voxel faces) are
    not meaningful here.
    """
    a = np.asarray(origin, dtype=np.float64).reshape(3)
    b = np.asarray(end, dtype=np.float64).reshape(3)
    d = b - a
    idx = np.stack(np.meshgrid(*[np.arange(v) for v in spec.shape], indexing="ij"), axis=-1).reshape(-1, 3)
    lo = spec.lo + spec.voxel_size * idx
    hi = lo + spec.voxel_size
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (lo - a) / d
        tb = (hi - a) / d
    parallel = d == 0.0
    inside = (a >= lo) & (a < hi)
    tmin = np.where(parallel, np.where(inside, -np.inf, np.inf), np.minimum(ta, tb))
    tmax = np.where(parallel, np.where(inside, np.inf, -np.inf), np.maximum(ta, tb))
    t_in = np.maximum(tmin.max(axis=1), 0.0)
    t_out = np.minimum(tmax.min(axis=1), 1.0)
    hit = t_out - t_in > eps
    sel = np.flatnonzero(hit)
    sel = sel[np.argsort(t_in[sel], kind="stable")]
    return [tuple(int(v) for v in idx[i]) for i in sel]


# ------------------------------------------------------------------------------------------ occupancy
def _logit(p: float) -> float:
    return math.log(p / (1.0 - p))


def occupancy_grid(
    points: Any,
    sensor_origin: Any,
    spec: GridSpec,
    *,
    p_hit: float = 0.7,
    p_miss: float = 0.4,
    clamp: tuple[float, float] = (0.12, 0.97),
) -> np.ndarray:
    """Occupancy grid of a point cloud seen from ``sensor_origin``: float32 array of ``spec.shape`` in [-1, 1].

    For every point a ray is traversed from ``sensor_origin`` to the point (clipped to the grid box). With
    ``h`` = number of points whose voxel is this voxel (hits) and ``m`` = number of rays passing through the
    voxel before their endpoint voxel (misses; rays whose endpoint is outside the grid give only misses)::

        L = clip(h * logit(p_hit) + m * logit(p_miss), logit(clamp[0]), logit(clamp[1]))
        value = 2 * sigmoid(L) - 1 = tanh(L / 2)     if h + m > 0
        value = 0                                     otherwise (unknown)

    so occupied voxels are > 0, observed-free voxels < 0 and unobserved voxels exactly 0 (a touched voxel
    whose log-odds sum is exactly 0 also reads 0). With the defaults the values lie in [-0.76, 0.94].
    Deterministic; vectorised over rays.
    """
    if not (0.5 < p_hit < 1.0):
        raise BrrtInputError(f"occupancy_grid: p_hit must be in (0.5, 1), got {p_hit!r}")
    if not (0.0 < p_miss < 0.5):
        raise BrrtInputError(f"occupancy_grid: p_miss must be in (0, 0.5), got {p_miss!r}")
    c_lo, c_hi = (float(v) for v in clamp)
    if not (0.0 < c_lo < 0.5 < c_hi < 1.0):
        raise BrrtInputError(f"occupancy_grid: clamp must satisfy 0 < lo < 0.5 < hi < 1, got {clamp!r}")
    p = _as_points(points, "points")
    o = np.asarray(sensor_origin, dtype=np.float64)
    if o.shape != (3,) or not np.isfinite(o).all():
        raise BrrtInputError(f"sensor_origin: expected a finite 3-vector, got {sensor_origin!r}")

    nv = spec.n_voxels
    if p.shape[0] == 0:
        return np.zeros(spec.shape, dtype=np.float32)
    pass_flat, _, last_flat, _, last_hit = _traverse(np.broadcast_to(o, p.shape), p, spec, with_rays=False)
    hits = np.bincount(last_flat[last_hit], minlength=nv)
    misses = np.bincount(pass_flat, minlength=nv) + np.bincount(last_flat[~last_hit], minlength=nv)

    log_odds = hits * _logit(p_hit) + misses * _logit(p_miss)
    log_odds = np.clip(log_odds, _logit(c_lo), _logit(c_hi))
    value = np.tanh(0.5 * log_odds)
    value[(hits + misses) == 0] = 0.0
    return value.reshape(spec.shape).astype(np.float32)


# ------------------------------------------------------------------------------------------------ I/O
def _grid_paths(dir_or_paths: Any) -> tuple[Path, Path]:
    if isinstance(dir_or_paths, (tuple, list)):
        if len(dir_or_paths) != 2:
            raise BrrtInputError(f"grid paths: expected (npy_path, json_path), got {dir_or_paths!r}")
        return Path(dir_or_paths[0]), Path(dir_or_paths[1])
    base = Path(dir_or_paths)
    return base / GRID_NPY, base / GRID_JSON


def _check_grid(grid: np.ndarray, spec: GridSpec, where: str) -> None:
    if grid.dtype != np.float32:
        raise BrrtInputError(f"{where}: dtype must be float32, got {grid.dtype}")
    if tuple(grid.shape) != spec.shape:
        raise BrrtInputError(f"{where}: shape {tuple(grid.shape)} does not match the spec's {spec.shape}")
    if not np.isfinite(grid).all():
        raise BrrtInputError(f"{where}: contains non-finite values")
    if grid.size and (float(grid.min()) < -1.0 or float(grid.max()) > 1.0):
        raise BrrtInputError(f"{where}: values must lie in [-1, 1], got [{grid.min()}, {grid.max()}]")


def save_grid(dir_or_paths: Any, grid: np.ndarray, spec: GridSpec) -> tuple[Path, Path]:
    """Write ``grid.npy`` (float32) and ``grid.json`` (``spec.to_dict()``, sorted keys) atomically.

    ``dir_or_paths`` is a directory (files ``grid.npy`` / ``grid.json`` in it) or an ``(npy_path, json_path)``
    pair. Same inputs give the same bytes. Returns the two paths.
    """
    npy_path, json_path = _grid_paths(dir_or_paths)
    g = np.asarray(grid)
    _check_grid(g, spec, "save_grid")
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(g), allow_pickle=False)
    text = json.dumps(spec.to_dict(), sort_keys=True, indent=2) + "\n"
    atomic_write_bytes(npy_path, buf.getvalue())
    atomic_write_bytes(json_path, text.encode("utf-8"))
    return npy_path, json_path


def load_grid(dir_or_paths: Any, *, missing: str = "file not found", remedy: str | None = None
              ) -> tuple[np.ndarray, GridSpec]:  # fmt: skip
    """Read a grid written by :func:`save_grid`; validates dtype, shape and range (``BrrtInputError`` naming the
    file). A missing file says ``"{path}: {missing}"``; any other fault ends ``"; {remedy}"`` when one is given (a
    stage reading synth_scenes' grids passes ``brrt.manifest``'s wording)."""
    npy_path, json_path = _grid_paths(dir_or_paths)
    tail = f"; {remedy}" if remedy else ""
    data = read_json(json_path, missing=missing, remedy=remedy)
    try:
        grid = np.load(npy_path, allow_pickle=False)
    except FileNotFoundError as exc:
        raise BrrtInputError(f"{npy_path}: {missing}") from exc
    except (ValueError, OSError, EOFError) as exc:
        raise BrrtInputError(f"{npy_path}: not a valid .npy array ({exc}){tail}") from exc
    if not isinstance(grid, np.ndarray):  # an .npz archive under the name
        getattr(grid, "close", lambda: None)()
        raise BrrtInputError(f"{npy_path}: not a valid .npy array (a {type(grid).__name__}){tail}")
    try:
        spec = GridSpec.from_dict(data, where=str(json_path))
        _check_grid(grid, spec, str(npy_path))
    except BrrtInputError as exc:
        if not tail:
            raise
        raise BrrtInputError(f"{exc}{tail}") from exc
    return grid, spec
