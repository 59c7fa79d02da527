"""Scene model: obstacles (box, cylinder, sphere, capsule, mesh) posed in the robot's base frame.

Conventions (the same as MoveIt's ``shape_msgs/SolidPrimitive``):

* ``Box.size`` are full edge lengths along the local x, y, z axes.
* ``Cylinder`` and ``Capsule`` have their axis along local z, centred at the pose's origin; ``height`` is the
  length of the cylindrical part (a capsule adds a hemisphere of ``radius`` at each end).
* A ``Pose`` is a position and a unit quaternion in ``(x, y, z, w)`` order.

Everything is immutable and built from plain floats, so scenes hash, compare and serialize deterministically.
File I/O lives in :mod:`brrt.geometry.scene_io`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Union

import numpy as np

from brrt.errors import BrrtInputError


_UNIT_TOL = 1e-15  # |q| within this of 1 counts as already normalised (a few ulp)


def _finite_tuple(values: Any, n: int, what: str) -> tuple[float, ...]:
    try:
        out = tuple(float(v) for v in values)
    except (TypeError, ValueError) as exc:
        raise BrrtInputError(f"{what}: expected {n} numbers, got {values!r}") from exc
    if len(out) != n:
        raise BrrtInputError(f"{what}: expected {n} numbers, got {len(out)}")
    if not all(math.isfinite(v) for v in out):
        raise BrrtInputError(f"{what}: non-finite value in {list(out)}")
    return out


def _positive(value: Any, what: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise BrrtInputError(f"{what}: expected a number, got {value!r}") from exc
    if not math.isfinite(v) or v <= 0.0:
        raise BrrtInputError(f"{what}: must be a positive finite number, got {value!r}")
    return v


@dataclass(frozen=True)
class Pose:
    """A rigid transform: ``position`` (m) and unit quaternion ``orientation`` as (x, y, z, w)."""

    position: tuple[float, float, float] = (0.0, 0.0, 0.0)
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        p = _finite_tuple(self.position, 3, "pose position")
        q = np.asarray(_finite_tuple(self.orientation, 4, "pose orientation"))
        norm = float(np.linalg.norm(q))
        if norm < 1e-9:
            raise BrrtInputError("pose orientation: zero quaternion")
        if abs(norm - 1.0) > _UNIT_TOL:
            # Only rescale quaternions that are not already unit to rounding: this keeps normalisation
            # idempotent, so a pose written to a file and read back compares equal bit for bit.
            q = q / norm
        object.__setattr__(self, "position", p)
        object.__setattr__(self, "orientation", tuple(float(v) for v in q))

    @property
    def rotation(self) -> np.ndarray:
        """3x3 rotation matrix."""
        x, y, z, w = self.orientation
        return np.array(
            [
                [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
            ]
        )

    @property
    def matrix(self) -> np.ndarray:
        """4x4 homogeneous transform."""
        t = np.eye(4)
        t[:3, :3] = self.rotation
        t[:3, 3] = self.position
        return t

    @staticmethod
    def from_matrix(t: np.ndarray) -> "Pose":
        t = np.asarray(t, dtype=float)
        r = t[:3, :3]
        # Shepperd's method, numerically stable for every rotation.
        tr = np.trace(r)
        if tr > 0:
            s = math.sqrt(tr + 1.0) * 2
            w, x, y, z = 0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s
        elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
            s = math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
            w, x, y, z = (r[2, 1] - r[1, 2]) / s, 0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s
        elif r[1, 1] > r[2, 2]:
            s = math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
            w, x, y, z = (r[0, 2] - r[2, 0]) / s, (r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s
        else:
            s = math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
            w, x, y, z = (r[1, 0] - r[0, 1]) / s, (r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s
        return Pose(tuple(float(v) for v in t[:3, 3]), (x, y, z, w))


@dataclass(frozen=True)
class Box:
    size: tuple[float, float, float]
    type: str = field(default="box", init=False)

    def __post_init__(self) -> None:
        s = _finite_tuple(self.size, 3, "box size")
        for v in s:
            _positive(v, "box size")
        object.__setattr__(self, "size", s)

    def bounding_radius(self) -> float:
        return 0.5 * float(np.linalg.norm(self.size))


@dataclass(frozen=True)
class Cylinder:
    radius: float
    height: float
    type: str = field(default="cylinder", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _positive(self.radius, "cylinder radius"))
        object.__setattr__(self, "height", _positive(self.height, "cylinder height"))

    def bounding_radius(self) -> float:
        return math.hypot(self.radius, 0.5 * self.height)


@dataclass(frozen=True)
class Sphere:
    radius: float
    type: str = field(default="sphere", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _positive(self.radius, "sphere radius"))

    def bounding_radius(self) -> float:
        return self.radius


@dataclass(frozen=True)
class Capsule:
    radius: float
    height: float
    type: str = field(default="capsule", init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "radius", _positive(self.radius, "capsule radius"))
        object.__setattr__(self, "height", _positive(self.height, "capsule height"))

    def bounding_radius(self) -> float:
        return 0.5 * self.height + self.radius


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh: ``vertices`` (N, 3) float64 in the local frame, ``faces`` (M, 3) int64."""

    vertices: np.ndarray
    faces: np.ndarray
    type: str = field(default="mesh", init=False)

    def __post_init__(self) -> None:
        v = np.asarray(self.vertices, dtype=np.float64)
        f = np.asarray(self.faces, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3 or len(v) < 3:
            raise BrrtInputError(f"mesh vertices: expected an (N>=3, 3) array, got shape {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3 or len(f) < 1:
            raise BrrtInputError(f"mesh faces: expected an (M>=1, 3) array, got shape {f.shape}")
        if not np.all(np.isfinite(v)):
            raise BrrtInputError("mesh vertices: non-finite value")
        if f.min() < 0 or f.max() >= len(v):
            raise BrrtInputError("mesh faces: vertex index out of range")
        v.setflags(write=False)
        f.setflags(write=False)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "faces", f)

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, Mesh)
            and np.array_equal(self.vertices, other.vertices)
            and np.array_equal(self.faces, other.faces)
        )

    def __hash__(self) -> int:
        return hash((self.vertices.tobytes(), self.faces.tobytes()))

    def bounding_radius(self) -> float:
        return float(np.max(np.linalg.norm(self.vertices, axis=1)))


Shape = Union[Box, Cylinder, Sphere, Capsule, Mesh]
SHAPE_TYPES: dict[str, type] = {"box": Box, "cylinder": Cylinder, "sphere": Sphere, "capsule": Capsule, "mesh": Mesh}


@dataclass(frozen=True)
class Obstacle:
    name: str
    shape: Shape
    pose: Pose = Pose()

    @property
    def center(self) -> np.ndarray:
        return np.asarray(self.pose.position)


@dataclass(frozen=True)
class Scene:
    """Obstacles in the robot's base frame, plus free-form metadata (family, seed, passage points...)."""

    obstacles: tuple[Obstacle, ...] = ()
    name: str = "scene"
    metadata: dict[str, Any] = field(default_factory=dict, compare=False, hash=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "obstacles", tuple(self.obstacles))
        names = [o.name for o in self.obstacles]
        if len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            raise BrrtInputError(f"scene {self.name!r}: duplicate obstacle names {dup}")

    def __len__(self) -> int:
        return len(self.obstacles)

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Conservative axis-aligned bounds (from each obstacle's bounding sphere)."""
        if not self.obstacles:
            return np.zeros(3), np.zeros(3)
        c = np.array([o.center for o in self.obstacles])
        r = np.array([o.shape.bounding_radius() for o in self.obstacles])[:, None]
        return (c - r).min(axis=0), (c + r).max(axis=0)
