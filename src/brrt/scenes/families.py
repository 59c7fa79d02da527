"""Procedural scene families of the paper (plus random clutter for training diversity).

Every scene is built in the robot's base frame (base at the origin, z up, the workspace in front of the robot
along +x) and is a pure function of the ``numpy.random.Generator`` passed in and a :class:`FamilyParams`.

Families
--------
``elongated_human``
    2-4 (more where needed to span the workspace) person-sized vertical capsules/cylinders (radius 0.12-0.25 m,
    height 1.5-1.9 m, a capsule's lower cap sunk into the floor) standing on a floor, consecutive ones leaving a
    narrow vertical slot (``2 r + gap_margin``) between them. Variant ``row``: a row running outwards from just
    outside the base keep-out (less than a tool diameter from it) until a person reaches past the workspace's far
    side, start and goal regions on either side of it. Variant ``arc``: people on an arc round the robot (radii
    capped so the tool fits both inside and outside within reach) whose end people reach behind the start
    region's near side, start region inside the arc, goal region outside. Either way, inside the regions' box
    the only ways across are the slots.
``narrow_circular``
    A wall (a triangulated :class:`~brrt.geometry.scene.Mesh` slab, so the openings are true circles up to a
    ``circle_segments``-gon) across the workspace, too large to go round within reach. Variants: ``plate`` (one or
    two circular holes), ``double`` (two parallel walls with laterally offset holes), ``tube`` (one hole continued
    by a thin-walled tube along the wall normal). Start region in front of the wall(s), goal region behind.
``short_cluttered``
    A table top (at the base's z = 0) with a row of low boxes/cylinders (5-20 cm tall) separated by narrow gaps
    and spanning the workspace, scattered extra low items, and (``shelf_probability``, 1 by default) a shelf unit
    over the row: a board whose underside every row item reaches within ``2 r - 2 cm`` of (the tool cannot pass
    over an item) and a panel above the board up past the workspace top (nor over the shelf). The tool weaves
    through the gaps under the board. Start and goal regions are low, on either side of the row.
``random_clutter``
    5-15 random boxes, cylinders, spheres and capsules with random orientations anywhere in the workspace, on an
    optional floor. No passages and no start/goal regions (problem sampling uses the whole workspace).

Metadata (all plain JSON types): ``family``, ``variant``, ``passages`` (list of [x, y, z] points at the
openings the tool must pass, each with clearance > ``tool_radius`` by construction; only those within 0.85 ``reach``
of the shoulder are listed), ``start_region`` / ``goal_region`` (``[[lo], [hi]]`` axis-aligned boxes, or ``None``),
``workspace`` (``[[lo], [hi]]``), ``tool_radius``, ``reach``, ``base_keepout`` (``{"radius", "height"}``),
``passage_widths`` (the opening's width at each of ``passages``: slot width or hole diameter) and
``passage_plugs`` (every opening the generator made, reachable or not: ``{"a", "b", "radius", "path"}``, the
opening is closed by the points within ``radius`` of the segment ``a -> b``; ``path``, where given, is a polyline
through it that is free for the tool), read by :class:`brrt.scenes.problems.PassageConnectivity`.

Nothing intersects the keep-out cylinder ``{x^2 + y^2 < keepout_radius^2, 0 < z < keepout_height}`` around the
base z-axis; floors and table tops end exactly at z = 0 (the base's mounting plane).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Callable, Optional

import numpy as np
from scipy.spatial import Delaunay

from brrt.errors import BrrtInputError, ConfigError
from brrt.geometry.scene import Box, Capsule, Cylinder, Mesh, Obstacle, Pose, Scene, Sphere

FAMILIES = ("elongated_human", "narrow_circular", "short_cluttered", "random_clutter")
NARROW_VARIANTS = ("plate", "double", "tube")

Range = tuple[float, float]


@dataclass(frozen=True)
class FamilyParams:
    """Sizes and counts of the scene families. Lengths in metres.

    The workspace box and everything that must be "out of reach" scale with ``reach`` (and ``shoulder_height``);
    gap widths scale with ``tool_radius``; obstacle sizes (people, tabletop items) are absolute.
    Use :meth:`for_robot` to derive the robot-dependent fields from a robot model.
    """

    reach: float = 0.85
    shoulder_height: float = 0.089
    tool_radius: float = 0.05
    gap_margin: Range = (0.02, 0.08)  # gap width = 2 * tool_radius + U(gap_margin)
    base_keepout_radius: float | None = None  # None: 0.18 * reach
    base_keepout_height: float | None = None  # None: top of the workspace
    floor_thickness: float = 0.05
    # elongated_human
    human_count: tuple[int, int] = (2, 4)
    human_radius: Range = (0.12, 0.25)
    human_height: Range = (1.5, 1.9)
    # narrow_circular
    narrow_variants: tuple[str, ...] = NARROW_VARIANTS
    plate_thickness: float = 0.02
    circle_segments: int = 48
    tube_length: Range = (0.10, 0.20)
    tube_wall: float = 0.01
    max_holes: int = 2
    # short_cluttered
    item_height: Range = (0.05, 0.20)
    item_footprint: Range = (0.06, 0.20)  # box edge / cylinder diameter
    extra_items: tuple[int, int] = (4, 10)
    shelf_probability: float = 1.0
    shelf_height: Range = (0.16, 0.24)  # underside of the shelf board above the table
    table_thickness: float = 0.04
    # random_clutter
    clutter_count: tuple[int, int] = (5, 15)
    clutter_size: Range = (0.04, 0.30)
    clutter_floor_probability: float = 0.5

    def __post_init__(self) -> None:
        for name in ("reach", "tool_radius", "floor_thickness", "plate_thickness", "tube_wall", "table_thickness"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ConfigError(f"FamilyParams.{name}: must be a positive number, got {v!r}")
        if not math.isfinite(self.shoulder_height):
            raise ConfigError(f"FamilyParams.shoulder_height: must be finite, got {self.shoulder_height!r}")
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, (tuple, list)) and f.name != "narrow_variants":
                if len(v) != 2 or not (0 <= v[0] <= v[1]):
                    raise ConfigError(f"FamilyParams.{f.name}: expected a range (lo, hi) with 0 <= lo <= hi, got {v!r}")
                object.__setattr__(self, f.name, tuple(v))
        if self.human_count[0] < 1 or self.clutter_count[0] < 1:
            raise ConfigError("FamilyParams.human_count / clutter_count: need at least one obstacle")
        if self.gap_margin[0] <= 0:
            raise ConfigError(f"FamilyParams.gap_margin: the lower bound must be > 0, got {self.gap_margin!r}")
        bad = [v for v in self.narrow_variants if v not in NARROW_VARIANTS]
        if bad or not self.narrow_variants:
            raise ConfigError(f"FamilyParams.narrow_variants: unknown {bad}; choose from {NARROW_VARIANTS}")
        object.__setattr__(self, "narrow_variants", tuple(self.narrow_variants))
        if self.circle_segments < 8:
            raise ConfigError(f"FamilyParams.circle_segments: need >= 8, got {self.circle_segments}")
        if self.item_height[0] > self.shelf_height[0] - 0.01:
            raise ConfigError("FamilyParams.shelf_height: the shelf underside must be >= 1 cm above the lowest item")

    # ----------------------------------------------------------------------------------------------- derived
    @property
    def keepout_radius(self) -> float:
        return float(self.base_keepout_radius) if self.base_keepout_radius is not None else 0.18 * self.reach

    @property
    def keepout_height(self) -> float:
        return float(self.base_keepout_height) if self.base_keepout_height is not None else float(self.workspace[1][2])

    @property
    def workspace(self) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned box in front of the robot: x in [0.3R, R], y in [-0.6R, 0.6R], z in [0, shoulder + 0.8R]."""
        r = self.reach
        return (np.array([0.3 * r, -0.6 * r, 0.0]), np.array([1.0 * r, 0.6 * r, self.shoulder_height + 0.8 * r]))

    @property
    def shoulder(self) -> np.ndarray:
        return np.array([0.0, 0.0, self.shoulder_height])

    # ------------------------------------------------------------------------------------------ constructors
    @classmethod
    def from_dict(cls, d: dict[str, Any] | None) -> "FamilyParams":
        """Build from a config mapping; unknown keys are an error (:class:`~brrt.errors.ConfigError`)."""
        d = dict(d or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ConfigError(f"scene family params: unknown keys {unknown}; known: {sorted(known)}")
        for k, v in list(d.items()):
            if isinstance(v, list):
                d[k] = tuple(v)
        return cls(**d)

    @classmethod
    def for_robot(cls, robot: Any, tool_radius: Optional[float] = None, **overrides: Any) -> "FamilyParams":
        """Params scaled to a robot offering ``reach_radius()`` and ``shoulder_position()``; ``tool_radius`` None is
        the robot's default (:func:`brrt.settings.default_tool_radius`)."""
        if tool_radius is None:
            from brrt.settings import default_tool_radius

            tool_radius = default_tool_radius(robot)
        reach = float(robot.reach_radius())
        shoulder_z = float(np.asarray(robot.shoulder_position(), dtype=float)[2])
        return cls.from_dict({"reach": reach, "shoulder_height": shoulder_z, "tool_radius": tool_radius, **overrides})


# ================================================================================================ helpers
def _u(rng: np.random.Generator, r: Range) -> float:
    return float(rng.uniform(r[0], r[1])) if r[1] > r[0] else float(r[0])


def _ui(rng: np.random.Generator, r: tuple[int, int]) -> int:
    return int(rng.integers(int(r[0]), int(r[1]) + 1))


def _yaw_quat(yaw: float) -> tuple[float, float, float, float]:
    return (0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw))


def _pt(p: Any) -> list[float]:
    return [float(v) for v in p]


def _region(lo: Any, hi: Any) -> list[list[float]] | None:
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    if np.any(hi <= lo):
        return None
    return [_pt(lo), _pt(hi)]


def _within_reach(p: np.ndarray, params: FamilyParams, frac: float = 0.85) -> bool:
    return float(np.linalg.norm(np.asarray(p) - params.shoulder)) <= frac * params.reach


def _floor(params: FamilyParams, name: str = "floor") -> Obstacle:
    r, t = params.reach, params.floor_thickness
    return Obstacle(name, Box((3.0 * r, 3.0 * r, t)), Pose((0.25 * r, 0.0, -0.5 * t)))


def _revolve(profile: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Surface of revolution of a closed profile loop ``[(axial, radius), ...]`` about the local x axis."""
    m = len(profile)
    th = 2.0 * np.pi * np.arange(n) / n
    verts = np.array([[a, rad * math.cos(t), rad * math.sin(t)] for a, rad in profile for t in th])
    faces = []
    for j in range(m):
        j2 = (j + 1) % m
        for k in range(n):
            k2 = (k + 1) % n
            a, b, c, d = j * n + k, j2 * n + k, j2 * n + k2, j * n + k2
            faces += [(a, b, c), (a, c, d)]
    return _orient_outward(verts, np.array(faces, dtype=np.int64))


def _signed_volume(v: np.ndarray, f: np.ndarray) -> float:
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def _orient_outward(v: np.ndarray, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if _signed_volume(v, f) < 0:
        f = f[:, ::-1].copy()
    return v, f


def tube_mesh(inner_radius: float, outer_radius: float, length: float, segments: int = 48) -> Mesh:
    """Closed thin-walled tube along the local x axis, centred at the origin."""
    h = 0.5 * length
    profile = np.array([[-h, inner_radius], [h, inner_radius], [h, outer_radius], [-h, outer_radius]])
    v, f = _revolve(profile, segments)
    return Mesh(v, f)


def plate_with_holes_mesh(
    width: float, height: float, thickness: float, holes: list[tuple[float, float, float]], segments: int = 48
) -> Mesh:
    """Closed slab with circular through-holes (``segments``-gons inscribed in the circles).

    Local frame: the slab normal is local x (faces at ``x = +-thickness/2``), the plate spans local y in
    ``[-width/2, width/2]`` and local z in ``[-height/2, height/2]``; ``holes`` are ``(y, z, radius)``.
    """
    hw, hh = 0.5 * width, 0.5 * height
    for (hu, hv, hr) in holes:
        if abs(hu) + hr + 0.02 > hw or abs(hv) + hr + 0.02 > hh:
            raise BrrtInputError(f"plate hole at ({hu:.3f}, {hv:.3f}) radius {hr:.3f} too close to the plate edge")
    step = max(0.05, min(0.15, width / 8, height / 8))
    nu, nv = max(2, math.ceil(width / step)), max(2, math.ceil(height / step))
    us, vs = np.linspace(-hw, hw, nu + 1), np.linspace(-hh, hh, nv + 1)
    loop = (
        [(u, -hh) for u in us[:-1]] + [(hw, v) for v in vs[:-1]]
        + [(u, hh) for u in us[::-1][:-1]] + [(-hw, v) for v in vs[::-1][:-1]]
    )
    pts: list[tuple[float, float]] = list(loop)
    n_loop = len(loop)
    th = 2.0 * np.pi * np.arange(segments) / segments
    hole_start = []
    for (hu, hv, hr) in holes:
        hole_start.append(len(pts))
        pts += [(hu + hr * math.cos(t), hv + hr * math.sin(t)) for t in th]
    centres = np.array([(h[0], h[1]) for h in holes]).reshape(-1, 2)
    radii = np.array([h[2] for h in holes])
    for (hu, hv, hr) in holes:  # a coarser ring round each hole, for better-shaped triangles
        ring = [(hu + 1.7 * hr * math.cos(t), hv + 1.7 * hr * math.sin(t)) for t in th[::2] + np.pi / segments]
        for p in ring:
            d = np.linalg.norm(centres - np.array(p), axis=1)
            if np.all(d > 1.5 * radii) and abs(p[0]) < hw - 0.01 and abs(p[1]) < hh - 0.01:
                pts.append(p)
    gu, gv = np.meshgrid(us[1:-1], vs[1:-1], indexing="ij")
    for p in np.stack([gu.ravel(), gv.ravel()], axis=1):
        if len(holes) == 0 or np.all(np.linalg.norm(centres - p, axis=1) > radii + np.maximum(0.6 * step, 0.9 * radii)):
            pts.append((float(p[0]), float(p[1])))
    P = np.array(pts)
    tri = Delaunay(P).simplices
    if len(holes):
        cen = P[tri].mean(axis=1)
        inside = (np.linalg.norm(cen[:, None, :] - centres[None], axis=2) < radii[None]).any(axis=1)
        tri = tri[~inside]
    # make every 2D triangle counter-clockwise
    a, b, c = P[tri[:, 0]], P[tri[:, 1]], P[tri[:, 2]]
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    tri = np.where((cross < 0)[:, None], tri[:, [0, 2, 1]], tri)
    area = 0.5 * np.abs(cross).sum()
    want = width * height - sum(0.5 * segments * h[2] ** 2 * math.sin(2 * math.pi / segments) for h in holes)
    if abs(area - want) > 1e-9 * max(1.0, want):
        raise RuntimeError(f"plate triangulation does not conform to its holes (area {area:.9f} != {want:.9f})")
    n2 = len(P)
    t = 0.5 * thickness
    verts = np.concatenate([np.column_stack([np.full(n2, t), P]), np.column_stack([np.full(n2, -t), P])])
    faces = [tri, tri[:, ::-1] + n2]
    walls = []
    for i in range(n_loop):  # outer rim (loop is counter-clockwise)
        ia, ib = i, (i + 1) % n_loop
        walls += [(ib, ia, ia + n2), (ib, ia + n2, ib + n2)]
    for s in hole_start:  # hole walls
        for k in range(segments):
            ka, kb = s + k, s + (k + 1) % segments
            walls += [(ka, kb, kb + n2), (ka, kb + n2, ka + n2)]
    faces.append(np.array(walls, dtype=np.int64))
    return Mesh(verts, np.concatenate(faces).astype(np.int64))


# ================================================================================================ families
def _plug(a: Any, b: Any, radius: float, path: list[Any] | None = None) -> dict[str, Any]:
    """One ``passage_plugs`` entry: the opening is closed by the points within ``radius`` of segment ``a -> b``;
    ``path`` (optional) is a polyline the tool centre can follow through the opening (free by construction)."""
    out: dict[str, Any] = {"a": _pt(a), "b": _pt(b), "radius": float(radius)}
    if path is not None:
        out["path"] = [_pt(q) for q in path]
    return out


def _people_obstacles(
    rng: np.random.Generator, p: FamilyParams, people: list[tuple[np.ndarray, float]]
) -> tuple[list[Obstacle], list[list[float]], list[float], list[dict[str, Any]]]:
    """Floor, one capsule/cylinder per ``(centre_xy, radius)``; the gap midpoints between consecutive ones (those
    within reach), their widths, and a plug for every gap (a vertical capsule along the slot)."""
    obstacles = [_floor(p)]
    heights = []
    for i, (c, rad) in enumerate(people):
        h = _u(rng, p.human_height)
        heights.append(h)
        if rng.random() < 0.5 and h > 2 * rad:
            # a capsule's lower cap is sunk into the floor: a rounded foot would leave a wide way under it
            shape: Any = Capsule(rad, h - rad)
            zc = 0.5 * (h - rad)
        else:
            shape, zc = Cylinder(rad, h), 0.5 * h
        obstacles.append(Obstacle(f"person_{i}", shape, Pose((float(c[0]), float(c[1]), zc))))
    z_pass = p.shoulder_height + 0.25 * p.reach
    passages, widths, plugs = [], [], []
    for k, ((c1, r1), (c2, r2)) in enumerate(zip(people[:-1], people[1:])):
        d = float(np.linalg.norm(c2 - c1))
        u = (c2 - c1) / d
        g = d - r1 - r2
        m = c1 + u * (r1 + 0.5 * g)
        q = np.array([m[0], m[1], z_pass])
        n = np.array([-u[1], u[0], 0.0])
        L = max(r1, r2) + p.tool_radius + 0.05
        top = min(heights[k], heights[k + 1])
        plugs.append(_plug([m[0], m[1], -p.floor_thickness], [m[0], m[1], top], 0.5 * g, [q - L * n, q + L * n]))
        if _within_reach(q, p):
            passages.append(_pt(q))
            widths.append(float(g))
    return obstacles, passages, widths, plugs


def _human_row(rng: np.random.Generator, p: FamilyParams) -> dict[str, Any]:
    """People in a row running outwards from the robot; start and goal on either side of the row.

    The row starts at the base keep-out (the first person less than a tool diameter from it) and ends with a
    person reaching past the workspace's far side, so inside the workspace the only ways across are the gaps.
    """
    R, r = p.reach, p.tool_radius
    y_row = float(rng.uniform(-0.12, 0.12)) * R
    n_target = _ui(rng, p.human_count)
    n_max = int(p.human_count[1])
    x_far = p.workspace[1][0] + 2 * r + 0.03  # the last person reaches past this x
    people: list[tuple[np.ndarray, float]] = []
    rad = _u(rng, p.human_radius)
    d0 = p.keepout_radius + rad + float(rng.uniform(0.005, 0.03))
    people.append((np.array([math.sqrt(max(d0 * d0 - y_row * y_row, 0.0)), y_row]), rad))
    while True:
        c_prev, rad_prev = people[-1]
        beyond = c_prev[0] + rad_prev > x_far
        if beyond and len(people) >= n_target:
            break
        if len(people) >= n_max + 4:  # pragma: no cover - a person covers >= 2 human_radius[0] + 2 r of the row
            break
        for _ in range(50):
            rad_new = _u(rng, p.human_radius)
            gap = 2 * r + _u(rng, p.gap_margin)
            ang = float(rng.uniform(-0.25, 0.25))
            c_new = c_prev + (rad_prev + gap + rad_new) * np.array([math.cos(ang), math.sin(ang)])
            ok = all(
                np.linalg.norm(c_new - c) - rr - rad_new >= 2 * r + p.gap_margin[0] for c, rr in people[:-1]
            ) and np.linalg.norm(c_new) - rad_new > p.keepout_radius
            if ok:
                break
        else:  # pragma: no cover - the geometry above always leaves room
            break
        people.append((c_new, rad_new))
    obstacles, passages, widths, plugs = _people_obstacles(rng, p, people)
    z_lo, z_hi = r + 0.02, p.shoulder_height + 0.6 * R
    R6 = 0.6 * R
    return {
        "obstacles": obstacles,
        "variant": "row",
        "passages": passages,
        "passage_widths": widths,
        "passage_plugs": plugs,
        "start_region": _region([0.3 * R, -R6, z_lo], [0.95 * R, y_row - 0.06, z_hi]),
        "goal_region": _region([0.3 * R, y_row + 0.06, z_lo], [0.95 * R, R6, z_hi]),
    }


def _human_arc(rng: np.random.Generator, p: FamilyParams) -> dict[str, Any] | None:
    """People standing on an arc round the robot; start inside the arc (near the base), goal outside.

    The arc is long enough that both end people reach behind the start region's near side (``x`` below the
    keep-out radius), so round the ends is no way from inside to outside within the regions' box. Returns None
    where the reach leaves no room for a person between the two regions (small robots) or the people
    (``human_count``) cannot span the arc.
    """
    R, r = p.reach, p.tool_radius
    inner_min = p.keepout_radius + 2 * r + 0.03  # room for the tool between the base and the people
    outer_max = 0.8 * R - 2 * r  # room for the tool behind the people, within reach
    rad_hi = min(p.human_radius[1], 0.5 * (outer_max - inner_min))
    if rad_hi < p.human_radius[0]:
        return None
    rho = float(rng.uniform(inner_min + rad_hi, max(inner_min + rad_hi, outer_max - rad_hi)))
    x_cut = p.keepout_radius - 0.05  # each end person's tool-inflated disc reaches below this x

    def need(rad: float) -> float:  # smallest |angle| at which a person of radius rad reaches x_cut
        return math.acos(max(-1.0, min(1.0, (x_cut + rad + r) / rho)))

    people: list[tuple[np.ndarray, float]] = []
    for _ in range(20):
        rad = _u(rng, (p.human_radius[0], rad_hi))
        ang = [-need(rad) - float(rng.uniform(0.0, 0.1))]
        radii = [rad]
        while ang[-1] < need(radii[-1]) and len(radii) < int(p.human_count[1]):
            rad_new = _u(rng, (p.human_radius[0], rad_hi))
            gap = 2 * r + _u(rng, p.gap_margin)
            ang.append(ang[-1] + 2.0 * math.asin(min(1.0, (radii[-1] + gap + rad_new) / (2 * rho))))
            radii.append(rad_new)
        if ang[-1] >= need(radii[-1]) and len(radii) >= int(p.human_count[0]) and ang[-1] - ang[0] < 0.9 * 2 * math.pi:
            people = [(rho * np.array([math.cos(a), math.sin(a)]), rr) for a, rr in zip(ang, radii)]
            break
    if not people:
        return None
    obstacles, passages, widths, plugs = _people_obstacles(rng, p, people)
    z_lo, z_hi = r + 0.02, p.shoulder_height + 0.6 * R
    inner = rho - rad_hi - r - 0.01
    return {
        "obstacles": obstacles,
        "variant": "arc",
        "passages": passages,
        "passage_widths": widths,
        "passage_plugs": plugs,
        "start_region": _region([p.keepout_radius, -0.7 * inner, z_lo], [inner, 0.7 * inner, z_hi]),
        "goal_region": _region([rho + rad_hi + r + 0.01, -0.5 * R, z_lo], [0.95 * R, 0.5 * R, z_hi]),
    }


def _elongated_human(rng: np.random.Generator, p: FamilyParams) -> dict[str, Any]:
    if rng.random() < 0.5:
        built = _human_arc(rng, p)
        if built is not None:
            return built
    return _human_row(rng, p)


def _narrow_circular(rng: np.random.Generator, p: FamilyParams) -> dict[str, Any]:
    R, r, t = p.reach, p.tool_radius, p.plate_thickness
    variant = p.narrow_variants[int(rng.integers(len(p.narrow_variants)))]
    yaw = float(rng.uniform(-0.12, 0.12))
    normal = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    lateral = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    half_w = 1.15 * R
    top = p.shoulder_height + 1.05 * R
    height = top  # from the floor (z = 0) up
    y_half = 0.4 * R  # lateral half-extent of the start/goal regions
    hole_z = (p.shoulder_height + 0.05 * R, p.shoulder_height + 0.45 * R)
    seg = p.circle_segments

    def hole_radius() -> float:
        return r + 0.5 * _u(rng, p.gap_margin)

    def wall(name: str, dist: float, holes_world: list[tuple[float, float, float]]) -> Obstacle:
        centre = dist * normal + np.array([0.0, 0.0, 0.5 * height])
        holes_local = [(u, z - 0.5 * height, hr) for (u, z, hr) in holes_world]
        mesh = plate_with_holes_mesh(2 * half_w, height, t, holes_local, seg)
        return Obstacle(name, mesh, Pose(_pt(centre), _yaw_quat(yaw)))

    def hole_point(dist: float, u: float, z: float) -> np.ndarray:
        return dist * normal + u * lateral + np.array([0.0, 0.0, z])

    obstacles = [_floor(p)]
    passages = []
    widths: list[float] = []
    plugs: list[dict[str, Any]] = []
    ext = 0.5 * t + r + 0.05  # a path through a hole runs this far either side of the wall's mid-plane
    shift = y_half * abs(math.tan(yaw)) / max(math.cos(yaw), 1e-9)  # x change of a wall across the regions
    if variant == "double":
        d1 = float(rng.uniform(0.42, 0.47)) * R
        d2 = d1 + t + 2 * r + float(rng.uniform(0.03, 0.08))
        u1 = float(rng.uniform(-0.3, 0.3)) * R
        u2 = u1 + float(rng.choice([-1.0, 1.0])) * float(rng.uniform(0.15, 0.3)) * R
        u2 = float(np.clip(u2, -0.3 * R, 0.3 * R))
        if abs(u2 - u1) < 0.1 * R:
            u2 = u1 - math.copysign(0.2 * R, u1) if u1 != 0 else 0.2 * R
        holes = []
        for i, (d, u) in enumerate(((d1, u1), (d2, u2))):
            hr, z = hole_radius(), float(rng.uniform(*hole_z))
            holes.append((u, z, hr))
            obstacles.append(wall(f"wall_{i}", d, [(u, z, hr)]))
            passages.append(hole_point(d, u, z))
            widths.append(2 * hr)
        dm = 0.5 * (d1 + d2)  # mid-plane between the walls: free by construction
        (ua, za, _), (ub, zb, _) = holes
        path = [hole_point(d1 - ext, ua, za), hole_point(dm, ua, za), hole_point(dm, ub, zb),
                hole_point(d2 + ext, ub, zb)]
        for (u, z, hr), d in zip(holes, (d1, d2)):
            plugs.append(_plug(hole_point(d, u, z), hole_point(d, u, z), hr, path))
        near, far = d1 - 0.5 * t, d2 + 0.5 * t
    else:
        d = float(rng.uniform(*((0.42, 0.48) if variant == "tube" else (0.45, 0.55)))) * R
        n_holes = 1 if variant == "tube" else int(rng.integers(1, max(1, p.max_holes) + 1))
        holes = []
        for _ in range(200):
            if len(holes) == n_holes:
                break
            hr, u, z = hole_radius(), float(rng.uniform(-0.3, 0.3)) * R, float(rng.uniform(*hole_z))
            if all(math.hypot(u - hu, z - hz) > hr + hh + 0.15 for hu, hz, hh in holes):
                holes.append((u, z, hr))
        obstacles.append(wall("wall_0", d, holes))
        passages += [hole_point(d, u, z) for u, z, _ in holes]
        widths += [2 * hr for _, _, hr in holes]
        for u, z, hr in holes:
            q = hole_point(d, u, z)
            plugs.append(_plug(q, q, hr, [hole_point(d - ext, u, z), hole_point(d + ext, u, z)]))
        near, far = d - 0.5 * t, d + 0.5 * t
        if variant == "tube":  # the tube starts in the wall and runs away from the robot
            (u, z, hr) = holes[0]
            length = _u(rng, p.tube_length)
            tube = tube_mesh(hr, hr + p.tube_wall, length, seg)
            mid = d - 0.5 * t + 0.5 * length
            obstacles.append(Obstacle("tube", tube, Pose(_pt(hole_point(mid, u, z)), _yaw_quat(yaw))))
            passages.append(hole_point(mid, u, z))
            widths.append(2 * hr)
            far = d - 0.5 * t + length
            q = hole_point(mid, u, z)  # the tube's plug; the path runs through the hole and the whole tube
            plugs[0]["path"] = [_pt(hole_point(d - ext, u, z)), _pt(hole_point(far + r + 0.05, u, z))]
            plugs.append(_plug(q, q, hr, plugs[0]["path"]))
    z_lo, z_hi = r + 0.02, p.shoulder_height + 0.6 * R
    pad = r + 0.01
    start = _region([0.2 * R, -y_half, z_lo], [near / math.cos(yaw) - shift - pad, y_half, z_hi])
    goal = _region([far / math.cos(yaw) + shift + pad, -y_half, z_lo], [0.95 * R, y_half, z_hi])
    keep = [i for i, q in enumerate(passages) if _within_reach(q, p)]
    return {
        "obstacles": obstacles,
        "variant": variant,
        "passages": [_pt(passages[i]) for i in keep],
        "passage_widths": [float(widths[i]) for i in keep],
        "passage_plugs": plugs,
        "start_region": start,
        "goal_region": goal,
    }


def _short_cluttered(rng: np.random.Generator, p: FamilyParams) -> dict[str, Any]:
    """Low items on a table; variant ``shelf`` (probability ``shelf_probability``): the row of items stands in
    the open bottom compartment of a shelf unit (a board over the row, a panel above the board up past the
    workspace top, both spanning the table's length). Every row item reaches within ``2 r - 2 cm`` of the board's
    underside, so the tool cannot pass over an item: the only ways from one side of the row to the other are
    the gaps between items. Variant ``open``: the row without the shelf (the tool can go over the items)."""
    R, r = p.reach, p.tool_radius
    tt = p.table_thickness
    x_tab = (0.2 * R, 1.15 * R)
    y_tab = 0.75 * R
    obstacles = [
        Obstacle("table", Box((x_tab[1] - x_tab[0], 2 * y_tab, tt)), Pose((0.5 * sum(x_tab), 0.0, -0.5 * tt)))
    ]
    shelf = bool(rng.random() < p.shelf_probability)
    # room for the tool under the board (a 4 cm layer for its centre) whatever the tool size
    shelf_z = max(_u(rng, p.shelf_height), 2 * r + 0.04) if shelf else math.inf
    max_h = min(p.item_height[1], shelf_z - 0.02)
    # row items under a shelf: their tops within (2 r - 2 cm) of the board's underside, and below it
    # (where item_height allows: otherwise as tall as it allows, and the tool may pass over some)
    hi_h = min(p.item_height[1], shelf_z - 0.01)
    row_h = (min(hi_h, max(p.item_height[0], shelf_z - 2 * r + 0.02)), hi_h) if shelf else (p.item_height[0], max_h)
    y_row = float(rng.uniform(-0.08, 0.08)) * R
    ws_lo, ws_hi = p.workspace
    # the row starts before the workspace's near side (the first item's inflated footprint reaches past it) and
    # ends past its far side, clear of the keep-out
    x = max(x_tab[0] + 0.01, p.keepout_radius + 0.01, ws_lo[0] - 2 * r + 0.01 - float(rng.uniform(0.0, 0.03)) * R)
    x_end = ws_hi[0] + 2 * r + 0.03
    row: list[tuple[float, float, float]] = []  # (x_centre, half_x, half_y) footprints along the row
    gaps: list[tuple[float, float, float]] = []  # (x_lo, x_hi, lower item top) of the gaps
    items = []
    prev_end, prev_h = None, 0.0
    while True:
        h = _u(rng, row_h)
        if rng.random() < 0.5:
            sx, sy = _u(rng, p.item_footprint), _u(rng, p.item_footprint)
            shape: Any = Box((sx, sy, h))
            hx, hy = 0.5 * sx, 0.5 * sy
        else:
            rad = 0.5 * _u(rng, p.item_footprint)
            shape, hx, hy = Cylinder(rad, h), rad, rad
        if prev_end is None:
            xc = x + hx
        else:
            g = 2 * r + _u(rng, p.gap_margin)
            gaps.append((prev_end, prev_end + g, min(prev_h, h)))
            xc = prev_end + g + hx
        row.append((xc, hx, hy))
        items.append(Obstacle(f"item_{len(items)}", shape, Pose((xc, y_row, 0.5 * h))))
        prev_end, prev_h = xc + hx, h
        if prev_end > x_end and len(row) >= 2:
            break
    band = max(hy for _, _, hy in row)
    w = band + float(rng.uniform(0.08, 0.15)) if shelf else band  # half-depth of the shelf unit
    # scattered extra items, clear of the row band (and the shelf), the keep-out, each other and the table edge
    placed: list[tuple[float, float, float]] = []
    n_extra = _ui(rng, p.extra_items)
    for _ in range(400):
        if len(placed) >= n_extra:
            break
        h = _u(rng, (p.item_height[0], max_h))
        cx, cy = float(rng.uniform(0.3 * R, 0.95 * R)), float(rng.uniform(-0.6 * R, 0.6 * R))
        if rng.random() < 0.5:
            sx, sy = _u(rng, p.item_footprint), _u(rng, p.item_footprint)
            yaw = float(rng.uniform(-math.pi, math.pi))
            shape, rho, quat = Box((sx, sy, h)), 0.5 * math.hypot(sx, sy), _yaw_quat(yaw)
        else:
            rad = 0.5 * _u(rng, p.item_footprint)
            shape, rho, quat = Cylinder(rad, h), rad, (0.0, 0.0, 0.0, 1.0)
        if abs(cy - y_row) < max(band, w) + 2 * r + 0.035 + rho:  # clear of the row, the shelf and its paths
            continue
        if math.hypot(cx, cy) < p.keepout_radius + rho + 0.01 or abs(cy) + rho > y_tab or cx - rho < x_tab[0]:
            continue
        if any(math.hypot(cx - ox, cy - oy) < rho + orr + 0.02 for ox, oy, orr in placed):
            continue
        placed.append((cx, cy, rho))
        items.append(Obstacle(f"item_{len(items)}", shape, Pose((cx, cy, 0.5 * h), quat)))
    obstacles += items
    if shelf:
        bt = 0.02
        x0 = max(row[0][0] - row[0][1] - 0.03, x_tab[0])
        x0 = max(x0, math.sqrt(max(0.0, p.keepout_radius**2 - max(0.0, abs(y_row) - w) ** 2)) + 0.01)
        x1 = x_tab[1] - 0.02
        obstacles.append(
            Obstacle("shelf_board", Box((x1 - x0, 2 * w, bt)), Pose((0.5 * (x0 + x1), y_row, shelf_z + 0.5 * bt)))
        )
        top = ws_hi[2] + 0.1
        pt = 0.02
        obstacles.append(
            Obstacle("shelf_panel", Box((x1 - x0, pt, top - shelf_z - bt)),
                     Pose((0.5 * (x0 + x1), y_row, 0.5 * (top + shelf_z + bt))))
        )
        leg = 0.03
        for i, (lx, ly) in enumerate([(x0, -w), (x0, w), (x1, -w), (x1, w)]):
            lx_c = lx + (0.5 * leg if lx == x0 else -0.5 * leg)
            ly_c = y_row + ly + (0.5 * leg if ly < 0 else -0.5 * leg)
            obstacles.append(Obstacle(f"shelf_leg_{i}", Box((leg, leg, shelf_z)), Pose((lx_c, ly_c, 0.5 * shelf_z))))
    # passage points low in the gaps (under a shelf: midway between table and board)
    z_pass = 0.5 * shelf_z if shelf else r + 0.015
    passages, widths, plugs = [], [], []
    L = w + r + 0.03  # a path through a gap runs from in front of the row (or shelf) to behind it
    for a, b, h_low in gaps:
        q = np.array([0.5 * (a + b), y_row, z_pass])
        top = shelf_z if shelf else h_low
        clear = not shelf or q[0] < x_tab[1] - 0.02 - 0.03 - r - 0.01  # the far shelf legs
        plugs.append(_plug([q[0], y_row, -tt], [q[0], y_row, top], 0.5 * (b - a),
                           [q - [0.0, L, 0.0], q + [0.0, L, 0.0]] if clear else None))
        if _within_reach(q, p):
            passages.append(_pt(q))
            widths.append(float(b - a))
    z_lo = r + 0.01
    z_hi = (shelf_z + 0.15) if shelf else 0.16
    edge = band + r + 0.01
    return {
        "obstacles": obstacles,
        "variant": "shelf" if shelf else "open",
        "passages": passages,
        "passage_widths": widths,
        "passage_plugs": plugs,
        "start_region": _region([0.3 * R, -0.6 * R, z_lo], [0.95 * R, y_row - edge, z_hi]),
        "goal_region": _region([0.3 * R, y_row + edge, z_lo], [0.95 * R, 0.6 * R, z_hi]),
    }


def _random_clutter(rng: np.random.Generator, p: FamilyParams) -> dict[str, Any]:
    lo, hi = p.workspace
    lo, hi = lo - 0.05, hi + 0.05
    obstacles = []
    floor = bool(rng.random() < p.clutter_floor_probability)
    if floor:
        obstacles.append(_floor(p))
    n = _ui(rng, p.clutter_count)
    s = p.clutter_size
    tries = 0
    while len(obstacles) < n + int(floor) and tries < 50 * n:
        tries += 1
        kind = int(rng.integers(4))
        if kind == 0:
            shape: Any = Box(tuple(_u(rng, s) for _ in range(3)))
        elif kind == 1:
            shape = Cylinder(0.5 * _u(rng, s), _u(rng, s))
        elif kind == 2:
            shape = Sphere(0.5 * _u(rng, s))
        else:
            shape = Capsule(0.3 * _u(rng, s), _u(rng, s))
        c = rng.uniform(lo, hi)
        q = rng.normal(size=4)
        br = shape.bounding_radius()
        if math.hypot(c[0], c[1]) < p.keepout_radius + br and c[2] - br < p.keepout_height:
            continue
        obstacles.append(Obstacle(f"clutter_{len(obstacles) - int(floor)}", shape, Pose(_pt(c), _pt(q))))
    return {"obstacles": obstacles, "variant": "floor" if floor else "free", "passages": [],
            "start_region": None, "goal_region": None}


_BUILDERS: dict[str, Callable[[np.random.Generator, FamilyParams], dict[str, Any]]] = {
    "elongated_human": _elongated_human,
    "narrow_circular": _narrow_circular,
    "short_cluttered": _short_cluttered,
    "random_clutter": _random_clutter,
}


def generate_scene(
    family: str, rng: np.random.Generator, params: FamilyParams | None = None, *, name: str | None = None
) -> Scene:
    """One scene of ``family`` (see :data:`FAMILIES`); a pure function of ``rng``'s state and ``params``."""
    if family not in _BUILDERS:
        raise BrrtInputError(f"scene family {family!r}: unknown; choose from {list(FAMILIES)}")
    if not isinstance(rng, np.random.Generator):
        raise BrrtInputError(f"generate_scene: rng must be a numpy.random.Generator, got {type(rng).__name__}")
    params = params or FamilyParams()
    built = _BUILDERS[family](rng, params)
    lo, hi = params.workspace
    meta = {
        "family": family,
        "variant": built["variant"],
        "passages": built["passages"],
        "passage_widths": built.get("passage_widths", []),
        "passage_plugs": built.get("passage_plugs", []),
        "start_region": built["start_region"],
        "goal_region": built["goal_region"],
        "workspace": [_pt(lo), _pt(hi)],
        "tool_radius": float(params.tool_radius),
        "reach": float(params.reach),
        "base_keepout": {"radius": params.keepout_radius, "height": params.keepout_height},
    }
    return Scene(tuple(built["obstacles"]), name=name or family, metadata=meta)
