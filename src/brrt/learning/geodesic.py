"""Geodesic fields of a sensed occupancy grid: where the short free paths from a start to a goal run.

The fields are inputs for a network that predicts bottleneck points: extra lattice channels of the heatmap head
(:class:`brrt.learning.heatmap.HeatmapNet` with ``geodesic``, the ``finetune`` stage's ``-S finetune=geodesic``;
``benchmarks/finetune_geodesic.py`` studies them). For one problem, on the grid's own voxels:

* ``through``: exp(-excess / tau), where excess = d_s(x) + d_g(x) - d(s, g) is how much longer than the shortest
  free path from the start to the goal the shortest one through voxel x is; 0 where no free path passes;
* ``near``: exp(-edt(x) / tau), edt the distance to the nearest occupied voxel;
* ``along``: d_s / (d_s + d_g), the voxel's place along the path from the start; 0 where no path passes;
* ``through * near``: short paths close to an obstacle (the bottlenecks are the paths' lowest-clearance points).

d are 26-connected geodesics (edges the voxel centres' distances) through the *free* voxels: those farther than
the tool radius from every occupied voxel (a value above 0 is occupied; unknown space counts as free). The start
and the goal join their nearest free voxel. Only the sensed grid, the start and the goal go in.

    gf = GeodesicFields(spec.origin, spec.voxel_size, tool_radius=0.05)
    f = gf.fields(grid, start, goal)                 # (4, 32, 32, 32) float32
    lattice = pool_to_lattice(warped, 12)            # the fields on conv2's 12³ cells

The geodesics are Dijkstra's on the implicit voxel graph in C (``brrt.learning._geodesiccore``, built by ``make
install``); without it (a source tree never installed) the same distances come from scipy's dijkstra on
:func:`voxel_graph`'s sparse graph, several times slower.
"""

from __future__ import annotations

import time
from typing import Any, Sequence

import numpy as np
import torch

try:
    from brrt.learning import _geodesiccore
except ImportError:  # not built (a source tree without `make install`): scipy's dijkstra on voxel_graph
    _geodesiccore = None

FIELDS = ("through", "near", "along", "through * near")
TAU = 0.12  # m: the length scale of the through and near fields (two 6 cm voxels)

_OFFSETS = [(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1) if (a, b, c) != (0, 0, 0)]


def voxel_graph(free: np.ndarray, voxel: float) -> Any:
    """Sparse graph (scipy CSR) of the 26-connected free voxels of ``free`` (X, Y, Z), edge weights their centre
    distance; node ``i`` is the voxel of flat index ``i``."""
    from scipy import sparse

    free = np.asarray(free, dtype=bool)
    if free.ndim != 3:
        raise ValueError(f"voxel_graph: a 3-D occupancy mask, not shape {free.shape}")
    shape = free.shape
    idx = np.arange(free.size).reshape(shape)
    rows, cols, w = [], [], []
    for o in _OFFSETS:
        a = tuple(slice(max(0, -k), n - max(0, k)) for k, n in zip(o, shape))
        b = tuple(slice(max(0, k), n - max(0, -k)) for k, n in zip(o, shape))
        m = free[a] & free[b]
        rows.append(idx[a][m])
        cols.append(idx[b][m])
        w.append(np.full(int(m.sum()), voxel * float(np.sqrt(np.dot(o, o)))))
    return sparse.csr_matrix((np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(free.size, free.size))  # fmt: skip


def geodesic_distances(free: np.ndarray, voxel: float, sources: Sequence[int], graph: Any = None,
                       native: bool | None = None) -> np.ndarray:  # fmt: skip
    """``(len(sources), X, Y, Z)`` float64: the shortest 26-connected path lengths from each flat voxel index of
    ``sources`` through the voxels of ``free`` (edges as :func:`voxel_graph`'s), +inf where none reaches.

    ``native`` (default: when built) takes the compiled kernel; otherwise scipy's dijkstra runs on ``graph``
    (:func:`voxel_graph` of ``free``, built here when not given)."""
    free = np.ascontiguousarray(free, dtype=bool)
    if free.ndim != 3:
        raise ValueError(f"geodesic_distances: a 3-D occupancy mask, not shape {free.shape}")
    sources = [int(s) for s in sources]
    if any(not 0 <= s < free.size for s in sources):
        raise ValueError(f"geodesic_distances: sources {sources} outside the grid's {free.size} voxels")
    native = _geodesiccore is not None if native is None else native
    if native and _geodesiccore is None:
        raise RuntimeError("geodesic_distances: brrt.learning._geodesiccore is not built (run `make install`)")
    if native:
        mask = free.view(np.uint8)
        out = np.empty((len(sources), free.size), np.float64)
        for j, s in enumerate(sources):
            _geodesiccore.geodesics(mask, *free.shape, float(voxel), s, out[j])
    else:
        from scipy.sparse.csgraph import dijkstra

        out = np.atleast_2d(dijkstra(voxel_graph(free, voxel) if graph is None else graph, indices=sources))
    return out.reshape(len(sources), *free.shape)


def nearest_free(free: np.ndarray, origin: np.ndarray, voxel: float, points: Sequence[np.ndarray]) -> list[int]:
    """Flat indices of the voxels of ``free`` (X, Y, Z bool, at least one True) nearest to each of ``points``, by
    voxel centre (centres at ``origin + (i + 0.5) * voxel``; a tie goes to the first in C order).

    A box around the point's voxel grows until it holds a free voxel; that voxel's distance bounds the search, so
    only the free voxels of a box of that radius are compared (the same answer as comparing them all)."""
    free = np.asarray(free, dtype=bool)
    if free.ndim != 3:
        raise ValueError(f"nearest_free: a 3-D occupancy mask, not shape {free.shape}")
    if not free.any():
        raise ValueError("nearest_free: no free voxel")
    shape, origin = np.array(free.shape), np.asarray(origin, dtype=np.float64)

    def box(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:  # the free voxels' indices in [lo, hi), in C order
        lo, hi = np.maximum(lo, 0), np.minimum(hi, shape)
        return np.argwhere(free[lo[0]:hi[0], lo[1]:hi[1], lo[2]:hi[2]]) + lo

    out = []
    for p in points:
        p = np.asarray(p, dtype=np.float64)
        u = (p - origin) / voxel - 0.5  # the point in voxel-centre units
        c = np.clip(np.rint(u), 0, shape - 1).astype(np.int64)
        r, cand = 0, box(c, c + 1)
        while len(cand) == 0:
            r += 1
            cand = box(c - r, c + r + 1)
        reach = float(np.min(np.linalg.norm(cand - u, axis=1))) + 1.0  # voxels; the 1 covers rounding
        cand = box(np.floor(u - reach).astype(np.int64), np.ceil(u + reach).astype(np.int64) + 1)
        centres = origin + (cand + 0.5) * voxel
        out.append(int(np.ravel_multi_index(tuple(cand[np.argmin(np.linalg.norm(centres - p, axis=1))]), free.shape)))
    return out


class GeodesicFields:
    """``fields(grid, start, goal)`` -> ``(4, X, Y, Z)`` float32: :data:`FIELDS` of one problem on its world grid.

    ``origin`` and ``voxel`` place the grid (voxel centres at ``origin + (i + 0.5) * voxel``); free voxels lie
    farther than ``tool_radius`` from every occupied one (value > 0). The last grid's distance transform (and, with
    scipy's kernel, its graph) is cached, so the problems of one scene, asked in a row, share it. ``prepare_s`` /
    ``n_prepare`` and ``query_s`` / ``n_query`` count the time spent on grids and on problems. ``native`` as
    :func:`geodesic_distances`'s (the compiled kernel also computes the distance transform)."""

    def __init__(self, origin: np.ndarray, voxel: float, tool_radius: float, tau: float = TAU,
                 native: bool | None = None) -> None:  # fmt: skip
        if not (voxel > 0 and tau > 0 and tool_radius >= 0):
            raise ValueError(f"GeodesicFields: voxel and tau must be > 0 and tool_radius >= 0, not {voxel}, {tau}, "
                             f"{tool_radius}")  # fmt: skip
        self.origin, self.voxel, self.r, self.tau = np.asarray(origin, dtype=np.float64), float(voxel), tool_radius, tau
        self.native = _geodesiccore is not None if native is None else bool(native)
        self._key: bytes | None = None
        self.prepare_s, self.n_prepare, self.query_s, self.n_query = 0.0, 0, 0.0, 0

    def forget(self) -> None:
        """Drop the cached grid: the next problem's grid is prepared anew even if it is the last one."""
        self._key = None

    def _prepare(self, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray, Any, np.ndarray]:
        key = grid.tobytes()
        if key != self._key:
            t0 = time.perf_counter()
            occ = np.ascontiguousarray(grid > 0)
            if self.native and occ.any():
                edt = np.empty(grid.shape, np.float64)
                _geodesiccore.edt(occ.view(np.uint8), *grid.shape, edt)
                edt *= self.voxel
            else:  # scipy's (with nothing occupied, as before: its distances to a phantom site past the corner)
                from scipy import ndimage

                edt = ndimage.distance_transform_edt(~occ) * self.voxel
            free = edt > self.r
            graph = None if self.native else voxel_graph(free, self.voxel)
            near = np.exp(-edt / self.tau).astype(np.float32)  # the near field: the grid's alone
            self._key, self._cache = key, (edt, free, graph, near)
            self.prepare_s, self.n_prepare = self.prepare_s + time.perf_counter() - t0, self.n_prepare + 1
        return self._cache

    def fields(self, grid: np.ndarray, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        grid = np.asarray(grid)
        if grid.ndim != 3:
            raise ValueError(f"GeodesicFields.fields: a 3-D grid, not shape {grid.shape}")
        edt, free, graph, near = self._prepare(grid)
        t0 = time.perf_counter()
        out = np.zeros((len(FIELDS), *edt.shape), np.float32)
        out[1] = near
        if free.any():  # else nothing is free: no path anywhere, and only the near field
            ends = nearest_free(free, self.origin, self.voxel, (np.asarray(start), np.asarray(goal)))
            d_s, d_g = geodesic_distances(free, self.voxel, ends, graph, self.native)
            shortest = float(d_s.flat[ends[1]])
            if np.isfinite(shortest):  # else no free path joins the start and the goal: no through or along field
                total = d_s + d_g
                ok = np.isfinite(total)
                excess = np.where(ok, total - shortest, 0.0)
                out[0] = np.where(ok, np.exp(-np.maximum(excess, 0.0) / self.tau), 0.0)
                out[2] = np.where(ok, d_s / np.where(ok & (total > 0), total, 1.0), 0.0)
                out[3] = out[0] * out[1]
        self.query_s, self.n_query = self.query_s + time.perf_counter() - t0, self.n_query + 1
        return out


def pool_to_lattice(x: torch.Tensor, m: int) -> torch.Tensor:
    """``(B, C, 32, 32, 32)`` voxels -> ``(B, C, m, m, m)``: the mean of the 3³ voxels around each conv2 cell's
    centre (voxel 2 j + 4 for VoxNet's 5³ stride-2 and 3³ kernels: ``benchmarks/finetune_heatmap.cell_centres``)."""
    if x.ndim != 5 or min(x.shape[-3:]) < 2 * m + 4:
        raise ValueError(f"pool_to_lattice: (B, C, X, Y, Z) with X, Y, Z >= {2 * m + 4}, not {tuple(x.shape)}")
    return torch.nn.functional.avg_pool3d(x[..., 3:, 3:, 3:], 3, stride=2)[..., :m, :m, :m].contiguous()
