"""Collision checking of the tool sphere (radius ``tool_radius``) against a scene or an octree.

Two checkers with one interface (:class:`CollisionChecker`):

* :class:`SceneChecker` -- python-fcl objects for every obstacle of a :class:`~brrt.geometry.scene.Scene`
  in a ``DynamicAABBTreeCollisionManager``.
* :class:`OctreeChecker` -- an occupancy octree, either a ``coal.OcTree`` (coal's hpp-fcl bindings) or a
  ``fcl.OcTree`` (python-fcl, built from OctoMap binary data).

Edge checks are *exact* for the swept sphere: the segment ``a -> b`` swept by the sphere is a capsule of the tool
radius, collided as one object (no discretisation). Before any fcl call, a vectorised numpy broad phase tests the
query's axis-aligned box against every obstacle's inflated world AABB, so queries far from obstacles cost no fcl
call at all (fcl calls from Python cost about a microsecond each plus the Python around them). Obstacles whose
local frame is rotated also get an oriented-box test (the query's extent along the obstacle's own axes against its
local box inflated by the tool radius): a separating axis proves the capsule or sphere misses that obstacle, so a
yawed wall, whose world AABB is far fatter than the wall, costs no fcl call away from it. Both tests are
conservative (they only ever skip obstacles the tool cannot touch), so every answer is still fcl's exact one. The
scalar queries (``point_free``/``segment_free``, the planner's and OMPL's callbacks) run these tests on plain
Python floats (no small numpy arrays) for scenes of up to ``_SCALAR_MAX`` obstacles.

Meshes are triangle *surfaces* to fcl (a sphere entirely inside a closed mesh does not touch it); a path that
starts outside cannot get inside without crossing the surface, which the edge check catches.

``n_checks`` counts queries (one per point or per segment, whichever phase decides it), for the planner's
``collision_checks`` metric; ``n_narrow`` counts the queries that reach the narrow phase, ``n_fcl`` those of
them that needed fcl.

Two more conservative-or-exact shortcuts keep the planner's per-iteration cost low. The broad phase memoises,
per range of 10 cm cells, the obstacles whose inflated AABB overlaps it, so a query loops only over those.
:class:`SceneChecker`'s narrow phase first tries exact plain-float tests per primitive (sphere and capsule
obstacles: segment-to-segment distance against the sum of radii; cylinders: free beyond their enclosing capsule,
a hit when the nearest axis point is inside the axis; boxes: the exact gap where the segment lies within the
box's extent on two of its axes) and calls fcl only for the obstacles those leave undecided (meshes, cylinder
caps, box edges and corners).

:class:`SceneChecker`'s ``segment_free`` runs all of that compiled (``_rrtcore.prims``, from
``_rrtcore.c``): the same broad phase and primitive tests in the same order, plus exact distances for box edges and
corners (the box swept by the ball is the union of three face-inflated boxes and twelve edge capsules) and for
mesh triangles (segment-triangle distance), which decide only where the distance is more than 10 micrometres from
the tool radius. What is left (cylinder caps, near-touching cases) goes to fcl, so its answers are the Python
path's (the tests compare them near every family's surfaces). The planner's compiled loop calls it without Python
(:meth:`SceneChecker.native_narrow_phase`); OMPL's motion validator reaches it through ``segment_free``.
"""

from __future__ import annotations

import math
from typing import Any, Protocol, runtime_checkable

import numpy as np

from brrt.errors import BrrtInputError
from brrt.geometry.scene import Box, Capsule, Cylinder, Mesh, Scene, Sphere
from brrt.planning.distance import obstacle_distance

try:  # the compiled part of the planner (the RRT* loop and SceneChecker's native narrow phase)
    from brrt.planning import _rrtcore
except ImportError as exc:  # a source checkout whose extension was not built (or was built for another Python)
    raise ImportError(
        "brrt.planning._rrtcore (the compiled RRT* loop and collision tests) is not built for this Python: run "
        "`make install` (or `pip install -e .`), which compiles it with the system C compiler and Python's headers"
    ) from exc

try:  # python-fcl is a hard dependency of the planning core: fail loudly, never fall back silently
    import fcl
except ImportError as exc:  # pragma: no cover - the environment always has it
    raise ImportError("brrt.planning.collision needs python-fcl (pip install python-fcl)") from exc

_EPS_LEN = 1e-12
_SCALAR_MAX = 12  # up to this many obstacles, the scalar broad phase loops in Python; above, one numpy test
_CELL = 0.1  # broad-phase memo cell (m): a planner step (5 cm) spans one or two cells per axis
_INV_CELL = 1.0 / _CELL
_CELL_SPAN = 3  # queries spanning more cells than this per axis skip the memo
_MEMO_MIN = 6  # scenes with more obstacles than this use the memo
# fcl's signed sphere distance (GJK/EPA through libccd) throws a C++ exception that aborts the whole process
# ("Error with configuration", "The origin is outside of the polytope": std::terminate, not a Python error) when
# the tool sphere is within about 1e-9 m of touching a cylinder's or a capsule's curved side. Queries within this
# band of such a surface take SceneChecker's guarded path instead (100 times the measured band).
_TOUCH_BAND = 1e-7


def _tool_radius(value: Any) -> float:
    """A checker's tool radius: a finite number >= 0 (m), or :class:`BrrtInputError` naming what was given."""
    try:
        if isinstance(value, (bool, str, bytes)):
            raise TypeError
        r = float(value)
    except (TypeError, ValueError):
        raise BrrtInputError(f"tool_radius: expected a number (m), got {value!r}") from None
    if not math.isfinite(r) or r < 0:
        raise BrrtInputError(f"tool_radius: must be a finite number >= 0, got {value!r}")
    return r


@runtime_checkable
class CollisionChecker(Protocol):
    tool_radius: float
    n_checks: int

    def point_free(self, p: np.ndarray) -> bool: ...

    def points_free(self, points: np.ndarray) -> np.ndarray: ...

    def segment_free(self, a: np.ndarray, b: np.ndarray) -> bool: ...

    def segments_free(self, a: np.ndarray, b: np.ndarray) -> np.ndarray: ...

    def clearance(self, p: np.ndarray) -> float: ...

    def clearances(self, points: np.ndarray) -> np.ndarray: ...


def _quat_z_to(x: float, y: float, z: float) -> tuple[float, float, float, float]:
    """Unit quaternion ``(w, x, y, z)`` rotating the local z axis onto the unit vector ``(x, y, z)``."""
    w = 1.0 + z
    if w < 1e-9:
        return (0.0, 1.0, 0.0, 0.0)
    n = math.sqrt(w * w + x * x + y * y)
    return (w / n, -y / n, x / n, 0.0)


def _rotation_z_to(x: float, y: float, z: float) -> np.ndarray:
    """Rotation matrix taking the local z axis onto the unit vector ``(x, y, z)`` (Rodrigues, plain floats)."""
    if z < -1.0 + 1e-9:
        return np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])
    f = 1.0 / (1.0 + z)
    return np.array(
        [
            [1.0 - x * x * f, -x * y * f, x],
            [-x * y * f, 1.0 - y * y * f, y],
            [-x, -y, z],
        ]
    )


def _obb_separated(o: tuple[float, ...], ax: float, ay: float, az: float, bx: float, by: float, bz: float) -> bool:
    """Segment a->b lies wholly outside the inflated oriented box ``o`` on one of the box's axes (plain floats)."""
    cx, cy, cz, r00, r01, r02, r10, r11, r12, r20, r21, r22, e0, e1, e2 = o
    px, py, pz = ax - cx, ay - cy, az - cz
    qx, qy, qz = bx - cx, by - cy, bz - cz
    u = px * r00 + py * r10 + pz * r20
    v = qx * r00 + qy * r10 + qz * r20
    if (u > e0 and v > e0) or (u < -e0 and v < -e0):
        return True
    u = px * r01 + py * r11 + pz * r21
    v = qx * r01 + qy * r11 + qz * r21
    if (u > e1 and v > e1) or (u < -e1 and v < -e1):
        return True
    u = px * r02 + py * r12 + pz * r22
    v = qx * r02 + qy * r12 + qz * r22
    return (u > e2 and v > e2) or (u < -e2 and v < -e2)


def _seg_seg(ax: float, ay: float, az: float, bx: float, by: float, bz: float,
             cx: float, cy: float, cz: float, dx: float, dy: float, dz: float) -> tuple[float, float]:
    """``(squared distance, t)`` between segments a->b and c->d, ``t`` in [0, 1] the parameter of the closest
    point on c->d (Ericson, Real-Time Collision Detection 5.1.9; plain floats)."""
    ux, uy, uz = bx - ax, by - ay, bz - az
    vx, vy, vz = dx - cx, dy - cy, dz - cz
    wx, wy, wz = ax - cx, ay - cy, az - cz
    a = ux * ux + uy * uy + uz * uz
    e = vx * vx + vy * vy + vz * vz
    f = vx * wx + vy * wy + vz * wz
    if a <= _EPS_LEN * _EPS_LEN:
        s = 0.0
        t = min(1.0, max(0.0, f / e)) if e > _EPS_LEN * _EPS_LEN else 0.0
    else:
        c = ux * wx + uy * wy + uz * wz
        if e <= _EPS_LEN * _EPS_LEN:
            t = 0.0
            s = min(1.0, max(0.0, -c / a))
        else:
            b = ux * vx + uy * vy + uz * vz
            den = a * e - b * b
            s = min(1.0, max(0.0, (b * f - c * e) / den)) if den > 1e-18 * a * e else 0.0
            t = (b * s + f) / e
            if t < 0.0:
                t = 0.0
                s = min(1.0, max(0.0, -c / a))
            elif t > 1.0:
                t = 1.0
                s = min(1.0, max(0.0, (b - c) / a))
    px, py, pz = wx + ux * s - vx * t, wy + uy * s - vy * t, wz + uz * s - vz * t
    return px * px + py * py + pz * pz, t


def _prim_decides(pr: tuple[Any, ...], r: float, ax: float, ay: float, az: float, bx: float, by: float,
                  bz: float) -> bool | None:
    """Exact answer, where plain geometry gives one, to "does the tool (radius ``r``) swept from a to b touch the
    primitive ``pr``": True (touches), False (misses) or None (undecided: ask fcl). Touching counts as a hit.

    * sphere (centre, R) and capsule (axis segment, R): the sweep overlaps iff the distance between the tool's
      segment and the centre / axis segment is below R + r (exact).
    * cylinder (axis segment, R): it lies inside the capsule of the same axis and radius, so a distance of at
      least R + r misses; a smaller one whose nearest axis point is strictly inside the axis overlaps (the
      nearest tool point is then level with the cylinder's side, nearer than r to it); the caps are fcl's.
    * box (centre, rotation, half extents h): in the box's frame, where the segment lies within the box's extent
      on two axes, its distance to the box is the gap along the third (exact); elsewhere (near edges and
      corners) fcl decides.
    """
    kind = pr[0]
    if kind == 1:  # box
        _, cx, cy, cz, r00, r01, r02, r10, r11, r12, r20, r21, r22, h0, h1, h2 = pr
        px, py, pz = ax - cx, ay - cy, az - cz
        qx, qy, qz = bx - cx, by - cy, bz - cz
        u0, v0 = px * r00 + py * r10 + pz * r20, qx * r00 + qy * r10 + qz * r20
        u1, v1 = px * r01 + py * r11 + pz * r21, qx * r01 + qy * r11 + qz * r21
        u2, v2 = px * r02 + py * r12 + pz * r22, qx * r02 + qy * r12 + qz * r22
        in0 = -h0 <= u0 <= h0 and -h0 <= v0 <= h0
        in1 = -h1 <= u1 <= h1 and -h1 <= v1 <= h1
        in2 = -h2 <= u2 <= h2 and -h2 <= v2 <= h2
        if in0 and in1:
            lo, hi, h = (u2, v2, h2) if u2 <= v2 else (v2, u2, h2)
        elif in0 and in2:
            lo, hi, h = (u1, v1, h1) if u1 <= v1 else (v1, u1, h1)
        elif in1 and in2:
            lo, hi, h = (u0, v0, h0) if u0 <= v0 else (v0, u0, h0)
        else:
            return None
        return max(lo - h, -h - hi, 0.0) < r
    if kind == 2:  # sphere
        _, cx, cy, cz, R = pr
        d2, _t = _seg_seg(ax, ay, az, bx, by, bz, cx, cy, cz, cx, cy, cz)
        return d2 < (R + r) * (R + r)
    _, cx, cy, cz, dx, dy, dz, R = pr
    d2, t = _seg_seg(ax, ay, az, bx, by, bz, cx, cy, cz, dx, dy, dz)
    lim = (R + r) * (R + r)
    if kind == 3:  # capsule
        return d2 < lim
    if d2 >= lim:  # cylinder
        return False
    if 0.0 < t < 1.0:
        return True
    return None


def _as_points(points: Any, what: str) -> np.ndarray:
    """``points`` as a finite float64 (N, 3) array (one point may be given as a 3-vector); else BrrtInputError.
    A non-finite coordinate would reach fcl, whose distance query aborts the process on one."""
    if type(points) is np.ndarray and points.dtype == np.float64 and points.ndim == 2 and points.shape[1] == 3:
        p = points
    else:
        try:
            p = np.asarray(points, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise BrrtInputError(f"{what}: expected an (N, 3) array of numbers ({exc})") from None
        if p.ndim == 1:
            p = p.reshape(1, -1)
        if p.ndim != 2 or p.shape[1] != 3:
            raise BrrtInputError(f"{what}: expected an (N, 3) array, got shape {np.shape(points)}")
    if not np.isfinite(p).all():
        bad = int(np.flatnonzero(~np.isfinite(p).all(axis=1))[0])
        raise BrrtInputError(f"{what}: non-finite coordinate in row {bad}: {p[bad].tolist()}")
    return p


def _bad_xyz(p: Any, what: str) -> BrrtInputError:
    """The error of a scalar fast path's point that has fewer than 3 coordinates or is not numbers (the fast paths
    read ``p[0], p[1], p[2]`` under a ``try``, which costs nothing until it fails)."""
    return BrrtInputError(f"{what}: expected 3 coordinates, got {p!r}")


class _BroadPhaseChecker:
    """Shared batching, counting and numpy AABB broad phase; subclasses provide the narrow phase.

    The narrow phase receives the indices of the obstacles whose inflated AABB the query's box overlaps.
    """

    def __init__(
        self,
        tool_radius: float,
        aabb_lo: np.ndarray,
        aabb_hi: np.ndarray,
        frames: list[tuple[np.ndarray, np.ndarray, np.ndarray] | None] | None = None,
    ) -> None:
        """``frames[j]`` (optional): obstacle ``j``'s oriented box ``(rotation, centre, half_extents)`` in world
        coordinates (local axes are the rotation's columns), or ``None`` where its AABB is all there is."""
        r = _tool_radius(tool_radius)
        self.tool_radius = r
        self.n_checks = 0
        self.n_narrow = 0
        self.n_fcl = 0
        # Obstacle AABBs inflated by the tool radius (plus a hair so touching contacts reach the narrow phase).
        pad = r + 1e-7
        self._lo = np.asarray(aabb_lo, dtype=np.float64).reshape(-1, 3) - pad
        self._hi = np.asarray(aabb_hi, dtype=np.float64).reshape(-1, 3) + pad
        self._any = len(self._lo) > 0
        if self._any:
            self._glo = self._lo.min(axis=0)
            self._ghi = self._hi.max(axis=0)
            self._gbox = tuple(float(v) for v in (*self._glo, *self._ghi))
        # Oriented boxes, inflated like the AABBs, for obstacles whose local axes are not the world axes (an
        # axis-aligned box's OBB is its AABB: nothing to add). Per obstacle: (cx, cy, cz, 9 rotation entries
        # row-major, ex, ey, ez) as floats, or None.
        m = len(self._lo)
        fr = list(frames) if frames is not None else [None] * m
        if len(fr) != m:
            raise ValueError(f"frames: {len(fr)} entries for {m} obstacles")
        self._obb: list[tuple[float, ...] | None] = []
        for f in fr:
            if f is None:
                self._obb.append(None)
                continue
            rot, c, h = (np.asarray(v, dtype=np.float64) for v in f)
            if np.count_nonzero(np.abs(rot) > 1e-12) == 3:  # a signed permutation: the AABB is exact
                self._obb.append(None)
                continue
            self._obb.append((*c.tolist(), *rot.reshape(9).tolist(), *(h + pad).tolist()))
        self._any_obb = any(o is not None for o in self._obb)
        self._boxes = [
            (*lo_j, *hi_j, o) for lo_j, hi_j, o in zip(self._lo.tolist(), self._hi.tolist(), self._obb)
        ]
        self._scalar = m <= _SCALAR_MAX
        # Cell memo of the broad phase: the world is cut into cubes of ``_CELL`` metres; a query whose box spans
        # at most ``_CELL_SPAN`` cells per axis is looked up by its range of cells, whose entry (computed on first
        # use, then reused) lists the obstacles whose inflated AABB overlaps that whole range: a superset of
        # those the query's own box overlaps, so nothing is skipped that the full test would keep.
        self._cells: dict[tuple[int, int, int, int, int, int], tuple[int, ...]] = {}
        self._memo = m > _MEMO_MIN  # with a handful of obstacles, testing them all is as cheap as a lookup

    # -- narrow phase, provided by subclasses -------------------------------------------------------------------
    def _sphere_hits(self, p: np.ndarray, obstacles: list[int]) -> bool:
        raise NotImplementedError

    def _capsule_hits(self, a: np.ndarray, b: np.ndarray, length: float, obstacles: list[int]) -> bool:
        raise NotImplementedError

    def _distance(self, p: np.ndarray) -> float:
        raise NotImplementedError

    def _capsule_hits_xyz(self, ax: float, ay: float, az: float, bx: float, by: float, bz: float, length: float,
                          obstacles: list[int]) -> bool:
        """:meth:`_capsule_hits` on plain floats (subclasses may avoid the arrays)."""
        return self._capsule_hits(np.array((ax, ay, az)), np.array((bx, by, bz)), length, obstacles)

    # -- broad phase --------------------------------------------------------------------------------------------
    def _candidates(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(rows, overlap)``: query rows whose box [lo, hi] overlaps the obstacles' global box, and for those
        rows a bool (len(rows), M) matrix of inflated-obstacle-AABB overlaps."""
        g = ((lo <= self._ghi) & (hi >= self._glo)).all(axis=1)
        rows = g.nonzero()[0]
        if len(rows) == 0:
            return rows, np.zeros((0, len(self._lo)), dtype=bool)
        ov = ((lo[rows, None, :] <= self._hi) & (hi[rows, None, :] >= self._lo)).all(axis=2)
        return rows, ov

    def _obb_filter(self, ov: np.ndarray, A: np.ndarray, B: np.ndarray) -> np.ndarray:
        """Clear ``ov[i, j]`` where obstacle ``j``'s inflated oriented box separates it from segment ``A[i]->B[i]``
        (rows already restricted to the candidates; a point is a segment with ``A is B``)."""
        if not self._any_obb or len(ov) == 0:
            return ov
        for j, o in enumerate(self._obb):
            if o is None or not ov[:, j].any():
                continue
            c = np.array(o[0:3])
            rot = np.array(o[3:12]).reshape(3, 3)
            e = np.array(o[12:15])
            la = (A - c) @ rot
            lb = la if B is A else (B - c) @ rot
            sep = ((np.minimum(la, lb) > e) | (np.maximum(la, lb) < -e)).any(axis=1)
            ov[:, j] &= ~sep
        return ov

    def _near(self, lx: float, ly: float, lz: float, hx: float, hy: float, hz: float,
              ax: float, ay: float, az: float, bx: float, by: float, bz: float) -> list[int]:
        """Obstacles the query box [l, h] (the AABB of segment a->b) may touch: AABB overlap, then the OBB test."""
        if self._memo:
            fl = math.floor
            i0, j0, k0 = fl(lx * _INV_CELL), fl(ly * _INV_CELL), fl(lz * _INV_CELL)
            i1, j1, k1 = fl(hx * _INV_CELL), fl(hy * _INV_CELL), fl(hz * _INV_CELL)
            key = (i0, j0, k0, i1, j1, k1) if (i1 - i0 < _CELL_SPAN and j1 - j0 < _CELL_SPAN
                                               and k1 - k0 < _CELL_SPAN) else None
        else:
            key = None
        if key is not None:
            cand = self._cells.get(key)
            if cand is None:
                cand = self._cells[key] = self._cell_candidates(key)
            if not cand:
                return []
            boxes = self._boxes
            out = []
            for j in cand:
                l0, l1, l2, h0, h1, h2, o = boxes[j]
                if lx > h0 or hx < l0 or ly > h1 or hy < l1 or lz > h2 or hz < l2:
                    continue
                if o is not None and _obb_separated(o, ax, ay, az, bx, by, bz):
                    continue
                out.append(j)
            return out
        if self._scalar:
            out = []
            for j, (l0, l1, l2, h0, h1, h2, o) in enumerate(self._boxes):
                if lx > h0 or hx < l0 or ly > h1 or hy < l1 or lz > h2 or hz < l2:
                    continue
                if o is not None and _obb_separated(o, ax, ay, az, bx, by, bz):
                    continue
                out.append(j)
            return out
        lo = np.array((lx, ly, lz))
        hi = np.array((hx, hy, hz))
        cand = ((lo <= self._hi) & (hi >= self._lo)).all(axis=1).nonzero()[0].tolist()
        if not self._any_obb:
            return cand
        obb = self._obb
        return [j for j in cand if obb[j] is None or not _obb_separated(obb[j], ax, ay, az, bx, by, bz)]

    def _cell_candidates(self, key: tuple[int, int, int, int, int, int]) -> tuple[int, ...]:
        """Obstacles whose inflated AABB overlaps the box of cells ``key`` (padded by a hair for rounding)."""
        i0, j0, k0, i1, j1, k1 = key
        eps = 1e-9
        lo = (i0 * _CELL - eps, j0 * _CELL - eps, k0 * _CELL - eps)
        hi = ((i1 + 1) * _CELL + eps, (j1 + 1) * _CELL + eps, (k1 + 1) * _CELL + eps)
        if len(self._boxes) > _SCALAR_MAX:
            return tuple(((np.array(lo) <= self._hi) & (np.array(hi) >= self._lo)).all(axis=1).nonzero()[0].tolist())
        return tuple(
            j for j, (l0, l1, l2, h0, h1, h2, _) in enumerate(self._boxes)
            if not (lo[0] > h0 or hi[0] < l0 or lo[1] > h1 or hi[1] < l1 or lo[2] > h2 or hi[2] < l2)
        )

    # -- public interface ---------------------------------------------------------------------------------------
    def point_free(self, p: Any) -> bool:
        """The tool sphere centred at ``p`` touches no obstacle (a scalar fast path: a validity callback). A point
        with a non-finite coordinate is never free. Only ``p[0:3]`` is read, and a longer ``p`` is not refused (a
        length check would cost every call; :meth:`points_free` refuses any shape but ``(N, 3)``)."""
        try:
            x, y, z = float(p[0]), float(p[1]), float(p[2])
        except (IndexError, TypeError, ValueError):
            raise _bad_xyz(p, "point") from None
        if not x - x + y - y + z - z == 0.0:  # NaN or inf (x - x is NaN): every comparison below would be False
            self.n_checks += 1
            return False
        if not self._any:
            self.n_checks += 1
            return True
        lx, ly, lz, hx, hy, hz = self._gbox
        self.n_checks += 1
        if x < lx or x > hx or y < ly or y > hy or z < lz or z > hz:
            return True
        obs = self._near(x, y, z, x, y, z, x, y, z, x, y, z)
        if not obs:
            return True
        self.n_narrow += 1
        return not self._sphere_hits(np.array((x, y, z)), obs)

    def points_free(self, points: Any) -> np.ndarray:
        """Bool mask (N,): the tool sphere centred at each point touches no obstacle."""
        p = _as_points(points, "points")
        self.n_checks += len(p)
        free = np.ones(len(p), dtype=bool)
        if not self._any:
            return free
        rows, ov = self._candidates(p, p)
        if self._any_obb:
            pr = p[rows]
            ov = self._obb_filter(ov, pr, pr)
        for i, o in zip(rows.tolist(), ov):
            obs = o.nonzero()[0].tolist()
            if obs:
                self.n_narrow += 1
                if self._sphere_hits(p[i], obs):
                    free[i] = False
        return free

    def segment_free(self, a: Any, b: Any) -> bool:
        """The sphere swept from ``a`` to ``b`` (a capsule) touches no obstacle (scalar fast path; like
        :meth:`point_free`, it reads only the first three coordinates of each)."""
        self.n_checks += 1
        try:
            ax, ay, az = float(a[0]), float(a[1]), float(a[2])
            bx, by, bz = float(b[0]), float(b[1]), float(b[2])
        except (IndexError, TypeError, ValueError):
            raise _bad_xyz((a, b), "segment") from None
        if not ax - ax + ay - ay + az - az + bx - bx + by - by + bz - bz == 0.0:  # NaN or inf: never free
            return False
        if not self._any:
            return True
        lx, ly, lz = min(ax, bx), min(ay, by), min(az, bz)
        hx, hy, hz = max(ax, bx), max(ay, by), max(az, bz)
        glx, gly, glz, ghx, ghy, ghz = self._gbox
        if lx > ghx or hx < glx or ly > ghy or hy < gly or lz > ghz or hz < glz:
            return True
        obs = self._near(lx, ly, lz, hx, hy, hz, ax, ay, az, bx, by, bz)
        if not obs:
            return True
        self.n_narrow += 1
        dx, dy, dz = bx - ax, by - ay, bz - az
        L = math.sqrt(dx * dx + dy * dy + dz * dz)
        if L <= _EPS_LEN:
            return not self._sphere_hits(np.array((ax, ay, az)), obs)
        return not self._capsule_hits_xyz(ax, ay, az, bx, by, bz, L, obs)

    def segments_free(self, a: Any, b: Any) -> np.ndarray:
        """Bool mask (N,): the sphere swept from ``a[i]`` to ``b[i]`` (a capsule) touches no obstacle.

        Either side may be a single point, broadcast against the other.
        """
        A = _as_points(a, "segment starts")
        B = _as_points(b, "segment ends")
        n = max(len(A), len(B))
        if len(A) != len(B) and len(A) != 1 and len(B) != 1:
            raise BrrtInputError(f"segments: starts {A.shape} and ends {B.shape} differ in shape")
        self.n_checks += n
        free = np.ones(n, dtype=bool)
        if not self._any:
            return free
        rows, ov = self._candidates(np.minimum(A, B), np.maximum(A, B))
        if len(rows) == 0:
            return free
        oneA, oneB = len(A) == 1, len(B) == 1
        if self._any_obb:
            ov = self._obb_filter(ov, A[np.zeros(len(rows), dtype=np.int64)] if oneA else A[rows],
                                  B[np.zeros(len(rows), dtype=np.int64)] if oneB else B[rows])
        for i, o in zip(rows.tolist(), ov):
            obs = o.nonzero()[0].tolist()
            if not obs:
                continue
            self.n_narrow += 1
            ai = A[0] if oneA else A[i]
            bi = B[0] if oneB else B[i]
            d = bi - ai
            L = math.sqrt(float(d @ d))
            if L <= _EPS_LEN:
                hit = self._sphere_hits(ai, obs)
            else:
                hit = self._capsule_hits(ai, bi, L, obs)
            if hit:
                free[i] = False
        return free

    def clearance(self, p: Any) -> float:
        return float(self.clearances(p)[0])

    def clearances(self, points: Any) -> np.ndarray:
        """Distance from each sphere centre to the nearest obstacle surface minus the tool radius.

        Negative (the penetration depth, where the backend computes signed distances) or 0 in collision;
        ``inf`` when there are no obstacles.
        """
        p = _as_points(points, "points")
        if not self._any:
            return np.full(len(p), np.inf)
        return np.array([self._distance(q) for q in p], dtype=np.float64)


class SceneChecker(_BroadPhaseChecker):
    """python-fcl checker for a :class:`Scene`: one ``fcl.CollisionObject`` per obstacle in a
    ``DynamicAABBTreeCollisionManager``; the tool is an ``fcl.Sphere`` (points) or ``fcl.Capsule`` (segments)."""

    def __init__(self, scene: Scene, tool_radius: float) -> None:
        if not isinstance(scene, Scene):
            raise BrrtInputError(f"SceneChecker: expected a Scene, got {type(scene).__name__}")
        self.scene = scene
        objs, los, his, frames = [], [], [], []
        self._all_primitive = True
        # Per obstacle, the data of the exact plain-float tests of _prim_decides (None: meshes, fcl only).
        self._prims: list[tuple[Any, ...] | None] = []
        for ob in scene.obstacles:
            geom, local_lo, local_hi = self._geometry(ob.shape, ob.name)
            rot = ob.pose.rotation
            pos = np.asarray(ob.pose.position, dtype=np.float64)
            self._prims.append(self._prim(ob.shape, np.asarray(rot, dtype=np.float64), pos))
            objs.append(fcl.CollisionObject(geom, fcl.Transform(rot, pos)))
            c_local = 0.5 * (local_lo + local_hi)
            h_local = 0.5 * (local_hi - local_lo)
            c = pos + rot @ c_local
            h = np.abs(rot) @ h_local
            los.append(c - h)
            his.append(c + h)
            frames.append((rot, c, h_local))
            if isinstance(ob.shape, Mesh):
                self._all_primitive = False
        super().__init__(tool_radius, np.array(los).reshape(-1, 3), np.array(his).reshape(-1, 3), frames)
        self._objects = objs  # keep the geometries alive for the manager
        # Cylinders and capsules: the obstacles whose touching queries clearances() guards (see _TOUCH_BAND).
        self._curved = [j for j, ob in enumerate(scene.obstacles) if isinstance(ob.shape, (Cylinder, Capsule))]
        self._manager = fcl.DynamicAABBTreeCollisionManager()
        if objs:
            self._manager.registerObjects(objs)
            self._manager.setup()
        r = self.tool_radius
        # fcl rejects zero-size primitives: a zero tool radius is a vanishingly small sphere.
        self._r_fcl = max(r, 1e-9)
        self._sphere = fcl.CollisionObject(fcl.Sphere(self._r_fcl), fcl.Transform())
        self._capsule_geom = fcl.Capsule(self._r_fcl, 1.0)
        self._capsule = fcl.CollisionObject(self._capsule_geom, fcl.Transform())
        self._creq = fcl.CollisionRequest()
        # One reused result: ``fcl.collide`` returns this call's contact count (what we test) and appends its
        # contacts to the result, which is emptied after every hit.
        self._cres = fcl.CollisionResult()
        self._dreq = fcl.DistanceRequest(enable_signed_distance=True)
        self._dcallback = fcl.defaultDistanceCallback
        meshes = []
        for ob in scene.obstacles:
            if isinstance(ob.shape, Mesh):
                rot = np.asarray(ob.pose.rotation, dtype=np.float64)
                v = np.asarray(ob.shape.vertices, dtype=np.float64) @ rot.T + np.asarray(ob.pose.position)
                meshes.append(np.ascontiguousarray(v[np.asarray(ob.shape.faces)].reshape(-1, 9)))
            else:
                meshes.append(None)
        self._native = _rrtcore.prims(self._r_fcl, self._boxes, self._prims, meshes)

    @staticmethod
    def _prim(shape: Any, rot: np.ndarray, pos: np.ndarray) -> tuple[Any, ...] | None:
        if isinstance(shape, Box):
            h = 0.5 * np.asarray(shape.size, dtype=np.float64)
            return (1, *pos.tolist(), *rot.reshape(9).tolist(), *h.tolist())
        if isinstance(shape, Sphere):
            return (2, *pos.tolist(), float(shape.radius))
        if isinstance(shape, (Capsule, Cylinder)):
            half = 0.5 * float(shape.height) * rot[:, 2]
            return (3 if isinstance(shape, Capsule) else 4, *(pos - half).tolist(), *(pos + half).tolist(),
                    float(shape.radius))
        return None

    @staticmethod
    def _geometry(shape: Any, name: str) -> tuple[Any, np.ndarray, np.ndarray]:
        if isinstance(shape, Box):
            s = np.asarray(shape.size)
            return fcl.Box(*shape.size), -0.5 * s, 0.5 * s
        if isinstance(shape, Sphere):
            r = shape.radius
            return fcl.Sphere(r), np.full(3, -r), np.full(3, r)
        if isinstance(shape, Cylinder):
            h = np.array([shape.radius, shape.radius, 0.5 * shape.height])
            return fcl.Cylinder(shape.radius, shape.height), -h, h
        if isinstance(shape, Capsule):
            h = np.array([shape.radius, shape.radius, 0.5 * shape.height + shape.radius])
            return fcl.Capsule(shape.radius, shape.height), -h, h
        if isinstance(shape, Mesh):
            m = fcl.BVHModel()
            m.beginModel(len(shape.vertices), len(shape.faces))
            m.addSubModel(np.ascontiguousarray(shape.vertices), np.ascontiguousarray(shape.faces, dtype=np.int32))
            m.endModel()
            return m, shape.vertices.min(axis=0), shape.vertices.max(axis=0)
        raise BrrtInputError(f"obstacle {name!r}: unsupported shape type {type(shape).__name__}")

    def _undecided(self, ax: float, ay: float, az: float, bx: float, by: float, bz: float,
                   obstacles: list[int]) -> list[int] | None:
        """None if a primitive test proves a hit; else the obstacles no primitive test could decide (for fcl)."""
        prims, r = self._prims, self._r_fcl
        rest = []
        for j in obstacles:
            pr = prims[j]
            hit = None if pr is None else _prim_decides(pr, r, ax, ay, az, bx, by, bz)
            if hit is None:
                rest.append(j)
            elif hit:
                return None
        return rest

    def _sphere_hits(self, p: np.ndarray, obstacles: list[int]) -> bool:
        x, y, z = float(p[0]), float(p[1]), float(p[2])
        obstacles = self._undecided(x, y, z, x, y, z, obstacles)
        if obstacles is None:
            return True
        if not obstacles:
            return False
        return self._fcl_sphere_hits(x, y, z, obstacles)

    def _capsule_hits(self, a: np.ndarray, b: np.ndarray, length: float, obstacles: list[int]) -> bool:
        return self._capsule_hits_xyz(float(a[0]), float(a[1]), float(a[2]), float(b[0]), float(b[1]),
                                      float(b[2]), length, obstacles)

    def _capsule_hits_xyz(self, ax: float, ay: float, az: float, bx: float, by: float, bz: float, length: float,
                          obstacles: list[int]) -> bool:
        obstacles = self._undecided(ax, ay, az, bx, by, bz, obstacles)
        if obstacles is None:
            return True
        if not obstacles:
            return False
        return self._fcl_capsule_hits(ax, ay, az, bx, by, bz, length, obstacles)

    # -- the native narrow phase ----------------------------------------------------------------------------
    def segment_free(self, a: Any, b: Any) -> bool:
        """The sphere swept from ``a`` to ``b`` touches no obstacle: the compiled broad and narrow phase
        (``_rrtcore.prims_segment``), and fcl for whatever that leaves undecided (see :meth:`native_narrow_phase`)."""
        self.n_checks += 1
        try:
            ax, ay, az = float(a[0]), float(a[1]), float(a[2])
            bx, by, bz = float(b[0]), float(b[1]), float(b[2])
        except (IndexError, TypeError, ValueError):
            raise _bad_xyz((a, b), "segment") from None
        if not ax - ax + ay - ay + az - az + bx - bx + by - by + bz - bz == 0.0:  # NaN or inf: never free
            return False
        code, narrow, undecided = _rrtcore.prims_segment(self._native, ax, ay, az, bx, by, bz)
        if narrow:
            self.n_narrow += 1
        if code == 0:
            return True
        if code == 1:
            return False
        return not self._fcl_segment_hits(ax, ay, az, bx, by, bz, undecided)

    def native_narrow_phase(self) -> tuple[Any, Any] | None:
        """``(prims, fallback)`` for the compiled planner loop, or ``None`` when ``segment_free`` is overridden (a
        subclass or an instance attribute: the loop must then call it).

        ``prims`` holds every obstacle for ``_rrtcore``: the broad phase (inflated AABBs, oriented-box
        separation) and :func:`_prim_decides` as here, plus exact distances for what that leaves open (box edges
        and corners; mesh triangles), which decide only farther than 10 micrometres from touching. The rest
        (cylinder caps, near-touching cases) goes to ``fallback(ax, ay, az, bx, by, bz, obstacles) -> hit``,
        which is fcl. The answers are this class's Python ones: ``tests/planning/test_collision.py`` compares
        them on every scene family."""
        if "segment_free" in self.__dict__ or type(self).segment_free is not SceneChecker.segment_free:
            return None
        return self._native, self._fcl_segment_hits

    def _fcl_segment_hits(self, ax: float, ay: float, az: float, bx: float, by: float, bz: float,
                          obstacles: list[int]) -> bool:
        dx, dy, dz = bx - ax, by - ay, bz - az
        L = math.sqrt(dx * dx + dy * dy + dz * dz)
        if L <= _EPS_LEN:
            return self._fcl_sphere_hits(ax, ay, az, obstacles)
        return self._fcl_capsule_hits(ax, ay, az, bx, by, bz, L, obstacles)

    def _fcl_sphere_hits(self, x: float, y: float, z: float, obstacles: list[int]) -> bool:
        self.n_fcl += 1
        self._sphere.setTranslation(np.array((x, y, z)))
        sph, req, res, objs, collide = self._sphere, self._creq, self._cres, self._objects, fcl.collide
        for j in obstacles:
            if collide(sph, objs[j], req, res):
                res.contacts.clear()
                return True
        return False

    def _fcl_capsule_hits(self, ax: float, ay: float, az: float, bx: float, by: float, bz: float, length: float,
                          obstacles: list[int]) -> bool:
        self.n_fcl += 1
        self._capsule_geom.lz = length
        cap = self._capsule
        inv = 1.0 / length
        cap.setQuatRotation(_quat_z_to((bx - ax) * inv, (by - ay) * inv, (bz - az) * inv))
        cap.setTranslation(np.array((0.5 * (ax + bx), 0.5 * (ay + by), 0.5 * (az + bz))))
        req, res, objs, collide = self._creq, self._cres, self._objects, fcl.collide
        for j in obstacles:
            if collide(cap, objs[j], req, res):
                res.contacts.clear()
                return True
        return False

    def clearances(self, points: Any) -> np.ndarray:
        """Distance from each sphere centre to the nearest obstacle surface minus the tool radius (fcl's signed
        distance; negative inside primitives, 0 inside or on meshes; ``inf`` with no obstacles).

        A sphere within ``_TOUCH_BAND`` of touching a cylinder's or capsule's curved side would abort the process
        inside fcl, so those queries take :meth:`_distance_guarded`; every other query is fcl's, as before.
        """
        p = _as_points(points, "points")
        touching = self._touching(p) if self._any else None
        if touching is None:
            return super().clearances(p)
        mask, gap = touching
        return np.array([self._distance(q) if not m.any() else self._distance_guarded(q, m, g) for q, m, g in
                         zip(p, mask, gap)], dtype=np.float64)  # fmt: skip

    def _touching(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """For the queries within ``_TOUCH_BAND`` of touching a cylinder or capsule: the (N, number of curved
        obstacles) mask of which, and the (N, same) analytic gaps (signed distance minus the fcl sphere's radius,
        :func:`brrt.planning.distance.obstacle_distance`); None if no query is."""
        if not self._curved:
            return None
        obs = self.scene.obstacles
        gap = np.stack([obstacle_distance(p, obs[j]) for j in self._curved], axis=1) - self._r_fcl
        mask = np.abs(gap) < _TOUCH_BAND
        return (mask, gap) if mask.any() else None

    def _distance_guarded(self, p: np.ndarray, touching: np.ndarray, gap: np.ndarray) -> float:
        """:meth:`_distance` for a query that touches (within ``_TOUCH_BAND``) the curved obstacles flagged in
        ``touching``: their analytic gap (from :meth:`_touching`), fcl's distance for every other obstacle one by
        one; the minimum."""
        hit = np.flatnonzero(touching)
        skip = {self._curved[k] for k in hit}
        d = float(gap[hit].min())
        self._sphere.setTranslation(p)
        for j, obj in enumerate(self._objects):
            if j not in skip:
                d = min(d, float(fcl.distance(self._sphere, obj, self._dreq, fcl.DistanceResult())))
        return self._finish(d)

    def _distance(self, p: np.ndarray) -> float:
        self._sphere.setTranslation(p)
        dd = fcl.DistanceData(request=self._dreq)
        self._manager.distance(self._sphere, dd, self._dcallback)
        return self._finish(float(dd.result.min_distance))

    def _finish(self, d: float) -> float:
        """fcl's minimum distance of the (``_r_fcl``) sphere to a clearance of the tool."""
        if d < 1e-12:
            # In collision. fcl's signed distance holds for primitive pairs; with meshes it reports arbitrary
            # values (negative, or a denormal), so report 0 there.
            return min(d, 0.0) if self._all_primitive else 0.0
        return d + (self._r_fcl - self.tool_radius)


class OctreeChecker(_BroadPhaseChecker):
    """Checker against an occupancy octree (occupied leaves are boxes), same interface as :class:`SceneChecker`.

    ``octree`` is a ``coal.OcTree`` (e.g. ``coal.makeOctree(points, resolution)``) or a ``fcl.OcTree`` (python-fcl,
    ``fcl.OcTree(resolution, octomap_binary_bytes)``). Distances against an fcl octree are unsigned (0 in
    collision). The broad phase uses the bounding box of the octree's occupied cells.
    """

    def __init__(self, octree: Any, tool_radius: float) -> None:
        r_fcl = max(_tool_radius(tool_radius), 1e-9)
        if isinstance(octree, fcl.OcTree):
            self._backend = "fcl"
            self._tree_obj = fcl.CollisionObject(octree, fcl.Transform())
            self._sphere = fcl.CollisionObject(fcl.Sphere(r_fcl), fcl.Transform())
            self._capsule_geom = fcl.Capsule(r_fcl, 1.0)
            self._capsule = fcl.CollisionObject(self._capsule_geom, fcl.Transform())
            self._creq = fcl.CollisionRequest()
            self._dreq = fcl.DistanceRequest()
            lo, hi = self._fcl_bounds(octree)
        else:
            try:
                import coal
            except ImportError as exc:  # pragma: no cover
                raise ImportError("OctreeChecker needs coal for a non-fcl octree") from exc
            if not isinstance(octree, coal.OcTree):
                raise BrrtInputError("OctreeChecker: expected a coal.OcTree or fcl.OcTree, "
                                     f"got {type(octree).__name__}")
            self._coal = coal
            self._backend = "coal"
            self._tree_obj = coal.CollisionObject(octree, coal.Transform3s())
            self._sphere = coal.CollisionObject(coal.Sphere(r_fcl), coal.Transform3s())
            self._creq = coal.CollisionRequest()
            self._cres = coal.CollisionResult()
            self._dreq = coal.DistanceRequest()
            self._dres = coal.DistanceResult()
            boxes = np.array([np.asarray(b) for b in octree.toBoxes()]).reshape(-1, 6)
            if len(boxes):
                half = 0.5 * boxes[:, 3:4]
                lo, hi = (boxes[:, :3] - half).min(axis=0)[None], (boxes[:, :3] + half).max(axis=0)[None]
            else:
                lo = hi = np.zeros((0, 3))
        self.octree = octree
        self._r_fcl = r_fcl
        super().__init__(tool_radius, lo, hi)

    @staticmethod
    def _fcl_bounds(octree: Any) -> tuple[np.ndarray, np.ndarray]:
        # python-fcl exposes no leaf iterator; use the octree's AABB (conservative, fine for a broad phase).
        geom = fcl.CollisionObject(octree, fcl.Transform())
        try:
            aabb = geom.getAABB()  # type: ignore[attr-defined]
            return np.asarray(aabb.min_)[None], np.asarray(aabb.max_)[None]
        except AttributeError:
            big = 1e6
            return np.full((1, 3), -big), np.full((1, 3), big)

    def _sphere_hits(self, p: np.ndarray, obstacles: list[int] | None = None) -> bool:
        self._sphere.setTranslation(p)
        if self._backend == "coal":
            self._cres.clear()
            self._coal.collide(self._sphere, self._tree_obj, self._creq, self._cres)
            return bool(self._cres.isCollision())
        return bool(fcl.collide(self._sphere, self._tree_obj, self._creq, fcl.CollisionResult()))

    def _capsule_hits(self, a: np.ndarray, b: np.ndarray, length: float, obstacles: list[int] | None = None) -> bool:
        inv = 1.0 / length
        u = (float(b[0] - a[0]) * inv, float(b[1] - a[1]) * inv, float(b[2] - a[2]) * inv)
        c = 0.5 * (a + b)
        if self._backend == "coal":
            cap = self._coal.CollisionObject(
                self._coal.Capsule(self._r_fcl, length), self._coal.Transform3s(_rotation_z_to(*u), c)
            )
            self._cres.clear()
            self._coal.collide(cap, self._tree_obj, self._creq, self._cres)
            return bool(self._cres.isCollision())
        self._capsule_geom.lz = length
        self._capsule.setQuatRotation(_quat_z_to(*u))
        self._capsule.setTranslation(c)
        return bool(fcl.collide(self._capsule, self._tree_obj, self._creq, fcl.CollisionResult()))

    def _distance(self, p: np.ndarray) -> float:
        if self._sphere_hits(p):
            return 0.0
        self._sphere.setTranslation(p)
        if self._backend == "coal":
            self._dres.clear()
            self._coal.distance(self._sphere, self._tree_obj, self._dreq, self._dres)
            d = float(self._dres.min_distance)
        else:
            res = fcl.DistanceResult()
            d = float(fcl.distance(self._sphere, self._tree_obj, self._dreq, res))
        return max(d, 0.0) + (self._r_fcl - self.tool_radius)
