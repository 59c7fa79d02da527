"""Typed settings of the scene-synthesis and sensing chain, one frozen dataclass per config section.

Defaults live here, in one place; ``conf/`` sets the values a profile uses. Build them from plain dicts with
:func:`brrt.config.from_mapping`, which rejects unknown keys.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any, Literal, Optional

from brrt.config import check_seed
from brrt.errors import ConfigError

FAMILY_NAMES = ("elongated_human", "narrow_circular", "short_cluttered", "random_clutter")


@dataclass(frozen=True)
class RobotSettings:
    name: str = "ur5"
    tool_radius: float = 0.05
    home: Optional[tuple[float, ...]] = None

    def __post_init__(self) -> None:
        _check_positive(self.tool_radius, "robot.tool_radius")


@dataclass(frozen=True)
class GridSettings:
    voxel_size: float = 0.06
    center: tuple[float, float, float] = (0.0, 0.0, 0.4)
    shape: tuple[int, int, int] = (32, 32, 32)

    def __post_init__(self) -> None:
        _check_positive(self.voxel_size, "grid.voxel_size")
        _check_point(self.center, "grid.center")
        shape = self.shape if isinstance(self.shape, (tuple, list)) else ()
        if len(shape) != 3 or any(isinstance(n, bool) or not isinstance(n, numbers.Integral) or n <= 0 for n in shape):
            raise ConfigError(f"config key 'grid.shape' must be three positive integers, got {self.shape!r}")


@dataclass(frozen=True)
class OctreeSettings:
    resolution: float = 0.02
    # Space inside the crop box that no camera saw to be empty (brrt.sensing.freespace): "free" (the default, what
    # the paper's planner checks against) keeps the octree to the cloud's occupied leaves; "occupied" adds the
    # unknown leaves, so the planner keeps to space the cameras have seen (benchmarks/unknown_world.py measures it).
    unknown: Literal["free", "occupied"] = "free"

    def __post_init__(self) -> None:
        _check_positive(self.resolution, "octree.resolution")
        if self.unknown not in ("free", "occupied"):
            raise ConfigError(f"config key 'octree.unknown' must be free or occupied, got {self.unknown!r}")


@dataclass(frozen=True)
class CameraView:
    """An extra fixed eye-to-hand camera of the rig (same intrinsics, range and noise as the primary one).

    Each ``None`` field takes the primary camera's value; ``azimuth_deg`` then swings the camera about the vertical
    axis through its ``look_at`` point (so ``{azimuth_deg: 120}`` is the primary camera moved 120 degrees round the
    workspace, looking at the same point from the same distance and height). ``sensor.yaw_deg`` turns the whole rig.
    """

    position: Optional[tuple[float, float, float]] = None
    look_at: Optional[tuple[float, float, float]] = None
    tilt_deg: Optional[float] = None   # None: the primary camera's tilt
    azimuth_deg: float = 0.0

    def __post_init__(self) -> None:
        from brrt.sensing.camera import TILT_RANGE_DEG  # the camera's own limits

        if self.tilt_deg is not None:
            t = _real(self.tilt_deg)
            if t is None or not TILT_RANGE_DEG[0] < t < TILT_RANGE_DEG[1]:
                raise ConfigError(f"config key 'sensor.extra_views[].tilt_deg' must be in (-90, 90), "
                                  f"got {self.tilt_deg!r}")  # fmt: skip
            object.__setattr__(self, "tilt_deg", t)
        a = _real(self.azimuth_deg)
        if a is None or not math.isfinite(a):
            raise ConfigError(f"config key 'sensor.extra_views[].azimuth_deg' must be a finite angle in degrees, "
                              f"got {self.azimuth_deg!r}")  # fmt: skip
        object.__setattr__(self, "azimuth_deg", a)


def _real(v: Any) -> Optional[float]:
    """``v`` as a float when it is a real number (numpy's too, not a bool), else None."""
    return None if isinstance(v, bool) or not isinstance(v, numbers.Real) else float(v)


def _check_positive(v: Any, key: str) -> None:
    """ConfigError unless ``v`` is a positive finite real number (``key`` the dotted config key)."""
    x = _real(v)
    if x is None or not (math.isfinite(x) and x > 0):
        raise ConfigError(f"config key '{key}' must be a positive number, got {v!r}")


def _check_count(v: Any, key: str, minimum: int = 1) -> None:
    """ConfigError unless ``v`` is an integer (numpy's too, not a bool) >= ``minimum``."""
    if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v < minimum:
        raise ConfigError(f"config key '{key}' must be an integer >= {minimum}, got {v!r}")


def _check_point(v: Any, key: str) -> None:
    """ConfigError unless ``v`` is three finite real numbers (a position in m)."""
    try:
        xs = [_real(x) for x in v]
    except TypeError:
        xs = []
    if len(xs) != 3 or any(x is None or not math.isfinite(x) for x in xs):
        raise ConfigError(f"config key '{key}' must be three finite numbers (m), got {v!r}")


# The default rig: the paper's camera (in front of the robot) plus one on either side and one behind the robot, 90
# degrees apart round the workspace, as in a work cell with a camera on each wall. Measured on the eval scenes
# (README, synth_scenes): with the paper's camera alone about half of the obstacle surface within reach has no
# sensed point within 3 cm (the backs of people, the far faces of walls and shelf panels); with two more cameras
# at +-120 degrees 15 % of the people's surface is still missed (a person's back hidden by its neighbours); with
# this rig 2 %, and what is left is mostly the undersides of shelf boards (no camera looks up).
# A fifth camera on the ceiling, 2.6 m above the robot base and looking down, sees the space between the obstacles
# and the robot that the wall cameras cannot (people on three sides, the robot on the fourth): with unknown space
# occupied (OctoMap's safe reading) that space is otherwise blocked (benchmarks/unknown_world.py).
CEILING_VIEW = CameraView(position=(0.0, 0.0, 2.6), look_at=(0.45, 0.0, 0.3), tilt_deg=88.0)
DEFAULT_EXTRA_VIEWS: tuple[CameraView, ...] = (
    CameraView(azimuth_deg=90.0), CameraView(azimuth_deg=-90.0), CameraView(azimuth_deg=180.0), CEILING_VIEW
)


@dataclass(frozen=True)
class SensorSettings:
    width: int = 512
    height: int = 424
    hfov_deg: float = 70.6
    vfov_deg: float = 60.0
    min_range: float = 0.5
    max_range: float = 4.5
    position: tuple[float, float, float] = (1.9, 0.0, 1.6)
    look_at: tuple[float, float, float] = (0.4, 0.0, 0.3)
    tilt_deg: Optional[float] = 45.0
    yaw_deg: float = 0.0      # rotates position and look_at about the base z axis
    noise: bool = True
    # More fixed cameras whose self-filtered clouds are fused (base frame) into cloud.ply and octree.bt, the map the
    # planner checks collisions against; () is the paper's single camera.
    extra_views: tuple[CameraView, ...] = DEFAULT_EXTRA_VIEWS
    # Which views the 32^3 network grid is ray-traced from: "primary" (the paper's single camera, what the network
    # was designed for: occluded space stays unknown) or "all" (each view's rays from its own origin, log-odds summed).
    grid_views: Literal["primary", "all"] = "primary"

    def __post_init__(self) -> None:
        if self.grid_views not in ("primary", "all"):
            raise ConfigError(f"config key 'sensor.grid_views' must be primary or all, got {self.grid_views!r}")
        _check_count(self.width, "sensor.width")
        _check_count(self.height, "sensor.height")
        _check_positive(self.min_range, "sensor.min_range")
        _check_positive(self.max_range, "sensor.max_range")
        _check_point(self.position, "sensor.position")
        _check_point(self.look_at, "sensor.look_at")
        if not 0 < self.min_range < self.max_range:
            raise ConfigError("config keys 'sensor.min_range' < 'sensor.max_range' must both be positive, got "
                              f"{self.min_range} and {self.max_range}")  # fmt: skip
        from brrt.sensing.camera import FOV_RANGE_DEG, TILT_RANGE_DEG  # the camera's own limits

        for name in ("hfov_deg", "vfov_deg"):
            v = _real(getattr(self, name))
            if v is None or not FOV_RANGE_DEG[0] < v < FOV_RANGE_DEG[1]:
                raise ConfigError(f"config key 'sensor.{name}' must be in (0, 180) degrees, "
                                  f"got {getattr(self, name)!r}")  # fmt: skip
            object.__setattr__(self, name, v)
        if self.tilt_deg is not None:
            t = _real(self.tilt_deg)
            if t is None or not TILT_RANGE_DEG[0] < t < TILT_RANGE_DEG[1]:
                raise ConfigError(f"config key 'sensor.tilt_deg' must be in (-90, 90) or null, got {self.tilt_deg!r}")
            object.__setattr__(self, "tilt_deg", t)
        y = _real(self.yaw_deg)
        if y is None or not math.isfinite(y):
            raise ConfigError(f"config key 'sensor.yaw_deg' must be a finite angle in degrees, got {self.yaw_deg!r}")
        object.__setattr__(self, "yaw_deg", y)


@dataclass(frozen=True)
class PreprocessSettings:
    voxel_size: float = 0.01
    self_filter: Literal["kinematic", "colour"] = "kinematic"
    kinematic_padding: float = 0.02

    def __post_init__(self) -> None:
        _check_positive(self.voxel_size, "preprocess.voxel_size")
        if self.self_filter not in ("kinematic", "colour"):
            raise ConfigError("config key 'preprocess.self_filter' must be kinematic or colour, "
                              f"got {self.self_filter!r}")
        if not (isinstance(self.kinematic_padding, (int, float)) and math.isfinite(self.kinematic_padding)
                and self.kinematic_padding >= 0):
            raise ConfigError("config key 'preprocess.kinematic_padding' must be a length >= 0 in m, "
                              f"got {self.kinematic_padding!r}")


@dataclass(frozen=True)
class SceneSettings:
    families: tuple[str, ...] = ("elongated_human", "narrow_circular", "short_cluttered")
    train_families: tuple[str, ...] = FAMILY_NAMES
    n_train: int = 1000
    n_eval_per_family: int = 20
    problems_per_scene: int = 5
    min_distance: float = 0.2
    max_tries: int = 4000
    train_seed: int = 1
    eval_seed: int = 2

    def __post_init__(self) -> None:
        object.__setattr__(self, "train_seed", check_seed(self.train_seed, "scene.train_seed"))
        object.__setattr__(self, "eval_seed", check_seed(self.eval_seed, "scene.eval_seed"))
        for key in ("families", "train_families"):
            for fam in getattr(self, key):
                if fam not in FAMILY_NAMES:
                    raise ConfigError(f"config key 'scene.{key}': unknown family {fam!r} (known: {list(FAMILY_NAMES)})")
        for key in ("n_train", "n_eval_per_family", "problems_per_scene", "max_tries"):
            _check_count(getattr(self, key), f"scene.{key}")
        if _real(self.min_distance) is None or not (math.isfinite(self.min_distance) and self.min_distance >= 0):
            raise ConfigError(f"config key 'scene.min_distance' must be a number >= 0, got {self.min_distance}")
        if self.train_seed == self.eval_seed:
            raise ConfigError("config keys 'scene.train_seed' and 'scene.eval_seed' must differ")


# Per-robot defaults of the robot-dependent sections, for the CLI (which runs without params.yaml).
# conf/robot/<name>.yaml holds the same values for the pipeline; tests/test_config.py keeps the two equal.
# The UR5 folded upright (upper arm, forearm and wrist vertical): the sensing configuration. At the catalog's home the
# forearm hides the space under it from every camera, which unknown-as-occupied then blocks.
UR5_FOLDED: tuple[float, ...] = (0.0, -1.5707963267948966, 0.0, -1.5707963267948966, 0.0, 0.0)

ROBOT_DEFAULTS: dict[str, dict[str, dict]] = {
    "ur5": {
        "robot": {"name": "ur5", "tool_radius": 0.05, "home": list(UR5_FOLDED)},
        "grid": {"voxel_size": 0.06, "center": [0.0, 0.0, 0.40], "shape": [32, 32, 32]},
        "octree": {"resolution": 0.02, "unknown": "occupied"},
        "sensor": {},
    },
    "abb_irb1410": {
        "robot": {"name": "abb_irb1410", "tool_radius": 0.06, "home": None},
        "grid": {"voxel_size": 0.10, "center": [0.0, 0.0, 0.70], "shape": [32, 32, 32]},
        "octree": {"resolution": 0.03, "unknown": "occupied"},
        "sensor": {"position": [3.0, 0.0, 2.4]},
    },
}


def robot_defaults(name: str, reach: float | None = None) -> dict[str, dict]:
    """The robot-dependent config sections for catalog robot ``name``; for any other robot (a URDF path)
    they are scaled from its ``reach`` like the UR5's (grid side 2.25 x reach, camera 2.2 x reach away)."""
    if name in ROBOT_DEFAULTS:
        return ROBOT_DEFAULTS[name]
    if reach is None:
        raise ConfigError(f"robot {name!r}: not a catalog robot, its reach is needed to derive defaults")
    k = reach / 0.85
    return {
        "robot": {"name": name, "tool_radius": round(0.05 * k, 3), "home": None},
        "grid": {"voxel_size": round(2.25 * reach / 32, 3), "center": [0.0, 0.0, round(0.47 * reach, 2)],
                 "shape": [32, 32, 32]},
        "octree": {"resolution": round(0.02 * k, 3), "unknown": "occupied"},
        "sensor": {"position": [round(1.9 * k, 2), 0.0, round(1.6 * k, 2)],
                   "look_at": [round(0.4 * k, 2), 0.0, round(0.3 * k, 2)]},
    }


def model_defaults(robot: Any) -> dict[str, dict]:
    """:func:`robot_defaults` of a loaded :class:`~brrt.robots.model.RobotModel`: the catalog's sections for a
    catalog robot, those scaled from its reach for a URDF file (whatever name the URDF gives its robot). The one rule
    the CLI, :func:`brrt.planning.plan_scene` and :func:`brrt.learning.sense_grid` share. Any object with
    ``reach_radius()`` will do: one without a ``source`` goes by its ``name``."""
    key = getattr(robot, "source", None) or getattr(robot, "name", None) or "robot"
    return robot_defaults(str(key), reach=robot.reach_radius())


def default_tool_radius(robot: Any) -> float:
    """The tool sphere's radius (m) for a loaded robot when none is given (the UR5 0.05 m, the ABB 0.06 m; a URDF's
    scaled from its reach): :func:`model_defaults`' ``robot.tool_radius``."""
    return float(model_defaults(robot)["robot"]["tool_radius"])
