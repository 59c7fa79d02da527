"""A synthetic stand-in for Sydney Urban Objects: procedurally varied 3D objects, scanned and voxelized.

The paper pretrains VoxNet on Sydney Urban Objects (LiDAR segments of street objects), which cannot be
downloaded here. Instead every instance of :data:`CLASS_NAMES` is built from primitives (boxes, cylinders,
spheres, capsules, cones) with random sizes and proportions drawn from its own seeded
``numpy.random.Generator``, then, for each of ``views`` views:

1. it is turned by a random yaw about the vertical axis through its centre (VoxNet's rotation
   augmentation: the grid stays axis-aligned, so the object's orientation in the grid changes);
2. it is scanned by the project's simulated RGB-D camera (:class:`brrt.sensing.camera.RGBDCamera`, the same
   ray caster and depth-noise model as the scenes, at a lower resolution, by default 128 x 106 pixels with
   the Kinect v2 field of view) placed at a random azimuth and elevation and at a distance proportional to
   the object's size, aimed at its centre: a partial single-view scan with self-occlusion;
3. the scan is voxelized by the same ray-traced :func:`brrt.geometry.voxel_grid.occupancy_grid` (hits
   occupied, traversed voxels free, the rest unknown) into a 32^3 grid centred on the object, whose voxel
   edge is fitted to the object's size (its largest extent, height or footprint diameter, spans
   ``fill_voxels`` voxels; clipped to ``voxel_range``), as VoxNet does for scale-normalised objects.

Deterministic: the same generator state gives the same grids, whatever ``workers``. Instances are drawn
class by class; item ``k`` of the result is view ``k % views`` of instance ``k // views``.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from typing import Callable, Iterable, Sequence

import numpy as np

from brrt.errors import BrrtInputError
from brrt.geometry.meshing import shape_mesh
from brrt.geometry.scene import Box, Capsule, Cylinder, Sphere
from brrt.geometry.voxel_grid import GridSpec, occupancy_grid
from brrt.parallel import process_pool
from brrt.progress import progress_bar

__all__ = [
    "CLASS_NAMES",
    "ObjectScanConfig",
    "object_parts",
    "scan_object",
    "make_object_dataset",
]

Part = tuple[np.ndarray, np.ndarray]  # (V (N, 3), F (M, 3)) in the object frame: z up, standing on z = 0


@dataclass(frozen=True)
class ObjectScanConfig:
    """How an object is scanned and voxelized (sensor resolution, viewpoint ranges, grid fitting)."""

    width: int = 128
    height: int = 106
    hfov_deg: float = 70.6
    vfov_deg: float = 60.0
    noise: bool = True  # the camera's Kinect-like depth noise (sigma grows with depth)
    elevation_deg: tuple[float, float] = (5.0, 40.0)
    distance_factor: tuple[float, float] = (2.3, 3.0)  # camera distance / bounding-sphere radius
    grid_shape: tuple[int, int, int] = (32, 32, 32)
    fill_voxels: float = 28.0
    voxel_range: tuple[float, float] = (0.02, 0.25)
    mesh_resolution: int = 16

    def __post_init__(self) -> None:
        if self.width < 8 or self.height < 8:
            raise BrrtInputError(f"object scan: camera must be at least 8x8 pixels, got {self.width}x{self.height}")
        lo, hi = self.elevation_deg
        if not -80.0 <= lo <= hi <= 80.0:
            raise BrrtInputError(f"object scan elevation_deg: need -80 <= lo <= hi <= 80, got {self.elevation_deg}")
        # the bounding sphere must fit the vertical field of view: distance > radius / sin(vfov / 2)
        need = 1.0 / math.sin(math.radians(0.5 * min(self.vfov_deg, self.hfov_deg)))
        if not need < self.distance_factor[0] <= self.distance_factor[1]:
            raise BrrtInputError(f"object scan distance_factor: need {need:.2f} < lo <= hi, got {self.distance_factor}")
        if not 1.0 <= self.fill_voxels <= min(self.grid_shape):
            raise BrrtInputError(f"object scan fill_voxels: must be in [1, {min(self.grid_shape)}], "
                                 f"got {self.fill_voxels}")
        if not 0.0 < self.voxel_range[0] <= self.voxel_range[1]:
            raise BrrtInputError(f"object scan voxel_range: need 0 < lo <= hi, got {self.voxel_range}")


# ------------------------------------------------------------------------------------------ primitives
def _rot(axis: str, angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    if axis == "x":
        return np.array([[1.0, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1.0, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])


def _place(mesh: Part, position: Sequence[float], rotation: np.ndarray | None = None) -> Part:
    v, f = mesh
    if rotation is not None:
        v = v @ rotation.T
    return v + np.asarray(position, dtype=np.float64), f


def _box(sx: float, sy: float, sz: float, pos: Sequence[float], rot: np.ndarray | None = None) -> Part:
    return _place(shape_mesh(Box((sx, sy, sz))), pos, rot)


def _cyl(r: float, h: float, pos: Sequence[float], rot: np.ndarray | None = None, res: int = 16) -> Part:
    return _place(shape_mesh(Cylinder(r, h), res), pos, rot)


def _capsule(r: float, h: float, pos: Sequence[float], rot: np.ndarray | None = None, res: int = 12) -> Part:
    return _place(shape_mesh(Capsule(r, h), res), pos, rot)


def _ellipsoid(radii: Sequence[float], pos: Sequence[float], res: int = 16) -> Part:
    v, f = shape_mesh(Sphere(1.0), res)
    return v * np.asarray(radii, dtype=np.float64) + np.asarray(pos, dtype=np.float64), f


def _cone(r: float, h: float, pos: Sequence[float], res: int = 16) -> Part:
    """A closed cone, base disc at ``pos`` (centre), apex ``h`` above it."""
    t = 2.0 * np.pi * np.arange(res) / res
    ring = np.stack([r * np.cos(t), r * np.sin(t), np.zeros(res)], axis=1)
    v = np.concatenate([ring, [[0.0, 0.0, h]], [[0.0, 0.0, 0.0]]])
    j, jn = np.arange(res), (np.arange(res) + 1) % res
    apex, base = res, res + 1
    f = np.concatenate([np.stack([j, jn, np.full(res, apex)], 1), np.stack([jn, j, np.full(res, base)], 1)])
    return v + np.asarray(pos, dtype=np.float64), f.astype(np.int64)


def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


# ------------------------------------------------------------------------------------------ the classes
def _person(rng: np.random.Generator) -> list[Part]:
    h = _u(rng, 1.5, 1.95)
    w = h * _u(rng, 0.9, 1.15)  # girth factor
    leg_len, leg_r = 0.45 * h, 0.055 * w
    hip = leg_len + leg_r
    gap = _u(rng, 0.04, 0.12) * h
    parts = []
    for side in (-1, 1):
        swing = _u(rng, -0.35, 0.35)  # walking: legs swing in the sagittal (x) plane
        rot = _rot("y", swing)
        centre = np.array([0.0, side * gap, hip]) + rot @ np.array([0.0, 0.0, -0.5 * leg_len])
        parts.append(_capsule(leg_r, leg_len - 2 * leg_r, centre, rot))
    torso_len, torso_r = 0.30 * h, 0.11 * w
    torso_z = hip + 0.5 * torso_len + 0.4 * torso_r
    tv, tf = _capsule(torso_r, torso_len, (0, 0, 0))
    parts.append((tv * np.array([0.7, 1.0, 1.0]) + np.array([0.0, 0.0, torso_z]), tf))  # a flatter chest
    head_r = 0.065 * h
    parts.append(_ellipsoid((head_r, head_r * 0.9, head_r * 1.15), (0.0, 0.0, h - 1.1 * head_r)))
    shoulder = torso_z + 0.5 * torso_len
    arm_len, arm_r = 0.36 * h, 0.04 * w
    for side in (-1, 1):
        raise_ = _u(rng, 0.05, 1.4)  # abduction from the body
        swing = _u(rng, -0.5, 0.5)
        rot = _rot("y", swing) @ _rot("x", -side * raise_)
        top = np.array([0.0, side * (torso_r + arm_r + 0.01), shoulder])
        centre = top + rot @ np.array([0.0, 0.0, -0.5 * arm_len])
        parts.append(_capsule(arm_r, arm_len - 2 * arm_r, centre, rot))
    return parts


def _pole(rng: np.random.Generator) -> list[Part]:
    h = _u(rng, 2.5, 6.0)
    r = _u(rng, 0.04, 0.14)
    parts = [_cyl(r, h, (0, 0, 0.5 * h))]
    kind = rng.integers(3)
    if kind == 1:  # street lamp: an arm and a lamp head
        arm = _u(rng, 0.5, 1.5)
        parts.append(_cyl(0.6 * r, arm, (0.5 * arm, 0, h - 0.1), _rot("y", math.pi / 2)))
        parts.append(_box(_u(rng, 0.3, 0.6), _u(rng, 0.15, 0.3), 0.12, (arm, 0, h - 0.18)))
    elif kind == 2:  # a small sign plate near the top
        sw, sh = _u(rng, 0.3, 0.7), _u(rng, 0.3, 0.7)
        parts.append(_box(0.03, sw, sh, (r + 0.02, 0, h - 0.5 * sh - _u(rng, 0.0, 0.3))))
    return parts


def _tree(rng: np.random.Generator) -> list[Part]:
    trunk_h = _u(rng, 1.0, 2.8)
    trunk_r = _u(rng, 0.07, 0.22)
    crown_r = _u(rng, 0.7, 1.8)
    parts = [_cyl(trunk_r, trunk_h + 0.3 * crown_r, (0, 0, 0.5 * (trunk_h + 0.3 * crown_r)))]
    if rng.random() < 0.5:  # broadleaf: one to three blobs
        n = int(rng.integers(1, 4))
        for i in range(n):
            rr = crown_r * (_u(rng, 0.75, 1.0) if i == 0 else _u(rng, 0.45, 0.75))
            off = np.zeros(2) if i == 0 else rng.uniform(-0.6, 0.6, 2) * crown_r
            hz = rr * _u(rng, 0.8, 1.3)
            parts.append(_ellipsoid((rr, rr * _u(rng, 0.85, 1.15), hz),
                                    (off[0], off[1], trunk_h + hz * _u(rng, 0.7, 1.1))))
    else:  # conifer: a cone, sometimes two stacked
        ch = crown_r * _u(rng, 1.8, 3.2)
        parts.append(_cone(crown_r, ch, (0, 0, trunk_h * 0.6)))
        if rng.random() < 0.5:
            parts.append(_cone(0.7 * crown_r, 0.7 * ch, (0, 0, trunk_h * 0.6 + 0.45 * ch)))
    return parts


def _car(rng: np.random.Generator) -> list[Part]:
    length, width = _u(rng, 3.5, 5.0), _u(rng, 1.6, 2.0)
    wheel_r = _u(rng, 0.28, 0.38)
    body_h = _u(rng, 0.5, 0.8)
    body_z = wheel_r * 0.9
    parts = [_box(length, width, body_h, (0, 0, body_z + 0.5 * body_h))]
    cab_len = length * _u(rng, 0.4, 0.75)
    cab_h = _u(rng, 0.4, 0.7)
    cab_x = _u(rng, -0.15, 0.1) * length
    parts.append(_box(cab_len, width * _u(rng, 0.85, 0.95), cab_h, (cab_x, 0, body_z + body_h + 0.5 * cab_h)))
    axle = 0.5 * length - _u(rng, 0.6, 0.9)
    for sx in (-1, 1):
        for sy in (-1, 1):
            parts.append(_cyl(wheel_r, 0.22, (sx * axle, sy * (0.5 * width - 0.08), wheel_r), _rot("x", math.pi / 2)))
    return parts


def _box_obj(rng: np.random.Generator) -> list[Part]:
    base = _u(rng, 0.4, 1.4)
    size = base * rng.uniform(0.6, 1.4, 3)
    if rng.random() < 0.3:  # a stack of two boxes
        top = size * rng.uniform(0.5, 0.9, 3)
        off = rng.uniform(-0.15, 0.15, 2) * size[:2]
        return [_box(*size, (0, 0, 0.5 * size[2])), _box(*top, (off[0], off[1], size[2] + 0.5 * top[2]))]
    return [_box(*size, (0, 0, 0.5 * size[2]))]


def _barrel(rng: np.random.Generator) -> list[Part]:
    r, h = _u(rng, 0.25, 0.45), _u(rng, 0.75, 1.25)
    parts = [_cyl(r, h, (0, 0, 0.5 * h), res=20)]
    for z in (0.25, 0.75):  # two rolling hoops
        parts.append(_cyl(r * 1.04, 0.04, (0, 0, z * h), res=20))
    if rng.random() < 0.4:  # a second barrel beside it
        r2, h2 = r * _u(rng, 0.9, 1.1), h * _u(rng, 0.9, 1.1)
        a = _u(rng, 0, 2 * math.pi)
        d = r + r2 + 0.03
        parts.append(_cyl(r2, h2, (d * math.cos(a), d * math.sin(a), 0.5 * h2), res=20))
    return parts


def _legs(lx: float, ly: float, top_z: float, leg: float, round_: bool) -> list[Part]:
    out = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            p = (sx * lx, sy * ly, 0.5 * top_z)
            out.append(_cyl(0.5 * leg, top_z, p, res=8) if round_ else _box(leg, leg, top_z, p))
    return out


def _table(rng: np.random.Generator) -> list[Part]:
    length, width = _u(rng, 0.8, 2.0), _u(rng, 0.6, 1.1)
    top_z, thick = _u(rng, 0.68, 0.8), _u(rng, 0.03, 0.07)
    leg = _u(rng, 0.04, 0.08)
    inset = _u(rng, 0.03, 0.12)
    parts = [_box(length, width, thick, (0, 0, top_z - 0.5 * thick))]
    parts += _legs(0.5 * length - inset, 0.5 * width - inset, top_z - thick, leg, rng.random() < 0.5)
    return parts


def _chair(rng: np.random.Generator) -> list[Part]:
    seat, seat_z = _u(rng, 0.4, 0.52), _u(rng, 0.4, 0.5)
    depth = seat * _u(rng, 0.9, 1.15)
    thick, leg = _u(rng, 0.03, 0.06), _u(rng, 0.03, 0.05)
    back_h = _u(rng, 0.35, 0.55)
    parts = [_box(depth, seat, thick, (0, 0, seat_z - 0.5 * thick))]
    parts += _legs(0.5 * depth - 0.03, 0.5 * seat - 0.03, seat_z - thick, leg, rng.random() < 0.5)
    tilt = _u(rng, 0.0, 0.25)
    back = _box(0.04, seat, back_h, (0, 0, 0), _rot("y", -tilt))
    parts.append(_place(back, (-0.5 * depth + 0.02 + 0.5 * back_h * math.sin(tilt), 0, seat_z + 0.5 * back_h)))
    if rng.random() < 0.35:  # armrests
        for sy in (-1, 1):
            parts.append(_box(depth * 0.9, 0.04, 0.04, (0, sy * 0.5 * seat, seat_z + 0.22)))
            parts.append(_box(0.04, 0.04, 0.22, (0.4 * depth, sy * 0.5 * seat, seat_z + 0.11)))
    return parts


def _wall_opening(rng: np.random.Generator) -> list[Part]:
    width, height, thick = _u(rng, 2.0, 4.0), _u(rng, 2.0, 3.0), _u(rng, 0.1, 0.3)
    ow = width * _u(rng, 0.25, 0.5)
    door = rng.random() < 0.5
    oh = height * (_u(rng, 0.6, 0.85) if door else _u(rng, 0.3, 0.5))
    o_bottom = 0.0 if door else height * _u(rng, 0.25, 0.4)
    ox = _u(rng, -0.25, 0.25) * (width - ow)  # opening centre along the wall (y)
    left = (ox - 0.5 * ow) + 0.5 * width
    right = 0.5 * width - (ox + 0.5 * ow)
    parts = [
        _box(thick, left, height, (0, -0.5 * width + 0.5 * left, 0.5 * height)),
        _box(thick, right, height, (0, 0.5 * width - 0.5 * right, 0.5 * height)),
    ]
    top = height - (o_bottom + oh)
    if top > 1e-3:
        parts.append(_box(thick, ow, top, (0, ox, height - 0.5 * top)))
    if o_bottom > 1e-3:
        parts.append(_box(thick, ow, o_bottom, (0, ox, 0.5 * o_bottom)))
    return parts


def _ring(rng: np.random.Generator) -> list[Part]:
    """A hoop of cylinders (torus-like), standing on two short posts, its axis horizontal or tilted."""
    big_r = _u(rng, 0.4, 1.3)
    n = int(rng.integers(10, 19))
    r = big_r * _u(rng, 0.05, 0.12)
    seg_len = 2 * big_r * math.sin(math.pi / n) + r  # chords, slightly overlapping
    centre_z = big_r + r + _u(rng, 0.0, 0.6)
    tilt = _u(rng, -0.4, 0.4)  # the ring's plane leans about the x axis
    frame = _rot("x", tilt) @ _rot("y", 0.0)
    parts = []
    for k in range(n):
        phi = 2 * math.pi * (k + 0.5) / n  # the chord's midpoint angle in the ring's (x, z) plane
        mid = big_r * math.cos(math.pi / n) * np.array([math.cos(phi), 0.0, math.sin(phi)])
        # chord direction is tangent: (-sin, 0, cos); a cylinder's axis is local z -> rotate about y
        rot = frame @ _rot("y", -phi)
        parts.append(_cyl(r, seg_len, frame @ mid + np.array([0, 0, centre_z]), rot, res=10))
    post_h = centre_z - big_r * math.cos(tilt) * 0.9
    if post_h > 0.05:
        for sx in (-1, 1):
            parts.append(_cyl(r, post_h, (sx * 0.5 * big_r, 0, 0.5 * post_h), res=10))
    return parts


_BUILDERS: dict[str, Callable[[np.random.Generator], list[Part]]] = {
    "person": _person,
    "pole": _pole,
    "tree": _tree,
    "car": _car,
    "box": _box_obj,
    "barrel": _barrel,
    "table": _table,
    "chair": _chair,
    "wall_opening": _wall_opening,
    "ring": _ring,
}

CLASS_NAMES: tuple[str, ...] = tuple(_BUILDERS)
"""The synthetic classes, in label order."""


def object_parts(class_name: str, rng: np.random.Generator) -> list[Part]:
    """One random instance of ``class_name``: its parts ``[(V, F), ...]`` (object frame, z up, on z = 0)."""
    try:
        builder = _BUILDERS[class_name]
    except KeyError as exc:
        raise BrrtInputError(f"unknown object class {class_name!r} (known: {', '.join(CLASS_NAMES)})") from exc
    return builder(rng)


# ------------------------------------------------------------------------------------------ scanning
def scan_object(
    parts: Sequence[Part], rng: np.random.Generator, config: ObjectScanConfig = ObjectScanConfig()
) -> tuple[np.ndarray, GridSpec]:
    """One partial scan of an object: random yaw, random viewpoint, ray-traced 32^3 occupancy grid.

    Returns ``(grid float32 of config.grid_shape in [-1, 1], the GridSpec used)``.
    """
    from brrt.sensing.camera import CameraConfig, RGBDCamera  # open3d is only needed here

    verts = np.concatenate([v for v, _ in parts])
    lo, hi = verts.min(0), verts.max(0)
    c_xy = 0.5 * (lo[:2] + hi[:2])
    radius_xy = float(np.linalg.norm(verts[:, :2] - c_xy, axis=1).max())
    extent = max(float(hi[2] - lo[2]), 2.0 * radius_xy)
    centre = np.array([c_xy[0], c_xy[1], 0.5 * (lo[2] + hi[2])])
    bound_r = math.hypot(radius_xy, 0.5 * float(hi[2] - lo[2]))

    yaw = _rot("z", float(rng.uniform(0.0, 2.0 * math.pi)))
    meshes = [(f"part{i}", (v - centre) @ yaw.T, f) for i, (v, f) in enumerate(parts)]

    az = float(rng.uniform(0.0, 2.0 * math.pi))
    el = math.radians(float(rng.uniform(*config.elevation_deg)))
    dist = bound_r * float(rng.uniform(*config.distance_factor))
    eye = dist * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), math.sin(el)])
    cam = RGBDCamera(
        CameraConfig(
            width=config.width,
            height=config.height,
            hfov_deg=config.hfov_deg,
            vfov_deg=config.vfov_deg,
            min_range=max(1e-3, 0.05 * dist),
            max_range=4.0 * dist,
            noise_a=CameraConfig.noise_a if config.noise else 0.0,
            noise_b=CameraConfig.noise_b if config.noise else 0.0,
            position=tuple(eye.tolist()),
            look_at=(0.0, 0.0, 0.0),
            tilt_deg=None,
            color_noise=0.0,
        )
    )
    cloud = cam.capture(meshes, (), rng)
    voxel = float(np.clip(extent / config.fill_voxels, *config.voxel_range))
    spec = GridSpec.centered((0.0, 0.0, 0.0), voxel, config.grid_shape)
    grid = occupancy_grid(cloud.points_base, cloud.sensor_origin, spec)
    return grid, spec


def _scan_instance(job: tuple[str, int, int, ObjectScanConfig]) -> np.ndarray:
    class_name, seed, views, config = job
    rng = np.random.default_rng(seed)
    parts = object_parts(class_name, rng)
    return np.stack([scan_object(parts, rng, config)[0] for _ in range(views)])


def _map(jobs: list, workers: int) -> Iterable[np.ndarray]:
    if workers <= 1 or len(jobs) <= 1:
        yield from map(_scan_instance, jobs)
        return
    with process_pool(workers) as pool:
        yield from pool.map(_scan_instance, jobs, chunksize=max(1, len(jobs) // (8 * workers)))


def make_object_dataset(
    n_per_class: int,
    rng: np.random.Generator,
    *,
    views: int = 1,
    classes: Sequence[str] | None = None,
    config: ObjectScanConfig = ObjectScanConfig(),
    workers: int = 1,
    progress: bool | None = None,
) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """``n_per_class`` random instances of every class, each scanned from ``views`` random viewpoints.

    Returns ``(grids float32 (N, 1, *grid_shape) in [-1, 1], labels int64 (N,), class_names)`` with
    ``N = len(classes) * n_per_class * views``; item ``k`` is view ``k % views`` of instance ``k // views``,
    instances ordered class by class. Instance seeds are drawn from ``rng``, so two generators in different
    states give different instances. ``workers`` > 1 scans in spawned processes (same result).
    """
    if not isinstance(rng, np.random.Generator):
        raise BrrtInputError(f"make_object_dataset: rng must be a numpy.random.Generator, got {type(rng).__name__}")
    if n_per_class < 1 or views < 1:
        raise BrrtInputError(f"make_object_dataset: n_per_class and views must be >= 1, got {n_per_class}, {views}")
    names = tuple(CLASS_NAMES if classes is None else classes)
    for name in names:
        if name not in _BUILDERS:
            raise BrrtInputError(f"unknown object class {name!r} (known: {', '.join(CLASS_NAMES)})")
    if len(set(names)) != len(names):
        raise BrrtInputError(f"make_object_dataset: repeated class in {list(names)}")
    seeds = rng.integers(0, 2**63 - 1, size=(len(names), n_per_class))
    jobs = [(name, int(seeds[c, i]), int(views), config) for c, name in enumerate(names) for i in range(n_per_class)]
    workers = max(1, min(int(workers), os.cpu_count() or 1))
    out = np.empty((len(jobs) * views, 1, *config.grid_shape), dtype=np.float32)
    with progress_bar(len(jobs), "objects", "obj", progress) as bar:
        for i, grids in enumerate(_map(jobs, workers)):
            out[i * views : (i + 1) * views, 0] = grids
            bar.update(1)
    labels = np.repeat(np.arange(len(names), dtype=np.int64), n_per_class * views)
    return out, labels, names
