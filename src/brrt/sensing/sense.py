"""The whole sensing chain for one scene: capture -> base frame -> crop -> down-sample -> self-identification ->
32³ ray-traced grid and OctoMap. Shared by the ``synth_scenes`` stage and ``brrt sense``.

Multi-view rig (``sensor.extra_views``): the primary camera is the paper's; every extra fixed camera (same
intrinsics and noise model) captures its own frame, which goes through the same per-camera chain (base frame, crop,
down-sample, self-identification). The self-filtered clouds are then fused in the base frame and down-sampled
once more at ``preprocess.voxel_size`` (so overlapping views do not pile up points): that fused cloud is
``cloud.ply`` and the source of ``octree.bt``, the map the planner checks collisions against. A single camera
leaves the far side of every obstacle unseen (the backs of people, the inner faces of a double wall), and a planner
in the sensed world then cuts through it; a ring of cameras closes those gaps.

The 32³ network grid is ray-traced from the primary camera only by default (``sensor.grid_views: primary``): it is
the paper's environment descriptor, in which space occluded from the one camera is unknown (0), and the learned
model is trained on exactly that. ``grid_views: all`` integrates every view's rays from its own origin instead
(per-view clamped log-odds summed and clamped again, as OctoMap integrates successive scans).

Unknown space (``octree.unknown``): with ``"free"`` (the default) the octree holds the cloud's occupied leaves
only, and a planner treats everything the cameras did not see as free. With ``"occupied"`` every leaf inside the
crop box that no camera saw to be empty (:mod:`brrt.sensing.freespace`, from each camera's depth image) is added
to the octree, so the planner keeps to space the rig has seen. The cloud and the grid are the same either way.

Random numbers: the views draw their noise from the one generator in order (primary first), so the primary's
frame, and with ``extra_views: []`` every output, is exactly what the single-camera chain produced.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from brrt.errors import BrrtInputError, BrrtTypeError
from brrt.geometry.meshing import scene_meshes
from brrt.geometry.octree import octree_bytes
from brrt.geometry.scene import Scene
from brrt.geometry.voxel_grid import GridSpec, occupancy_grid
from brrt.settings import CameraView, GridSettings, OctreeSettings, PreprocessSettings, SensorSettings
from brrt.sensing.camera import CameraConfig, RGBDCamera
from brrt.sensing.freespace import DepthView, unknown_voxels
from brrt.sensing.preprocess import preprocess, voxel_downsample
from brrt.sensing.self_filter import colour_self_filter, kinematic_self_filter, removal_metrics


def _rz(deg: float) -> np.ndarray:
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])


def _config(s: SensorSettings, position: Any, look_at: Any, tilt_deg: Any) -> CameraConfig:
    extra: dict[str, Any] = {} if s.noise else {"noise_a": 0.0, "noise_b": 0.0, "color_noise": 0.0}
    rz = _rz(s.yaw_deg)
    return CameraConfig(
        width=s.width,
        height=s.height,
        hfov_deg=s.hfov_deg,
        vfov_deg=s.vfov_deg,
        min_range=s.min_range,
        max_range=s.max_range,
        position=tuple(float(v) for v in rz @ np.asarray(position, dtype=float)),
        look_at=tuple(float(v) for v in rz @ np.asarray(look_at, dtype=float)),
        tilt_deg=tilt_deg,
        **extra,
    )


def camera_config(s: SensorSettings) -> CameraConfig:
    """The simulated Kinect v2 from the ``sensor`` config section (the primary camera)."""
    return _config(s, s.position, s.look_at, s.tilt_deg)


def view_config(s: SensorSettings, view: CameraView) -> CameraConfig:
    """An extra camera of the rig: ``view``'s fields over the primary's, swung by ``view.azimuth_deg`` about the
    vertical axis through its look-at point, then the whole rig turned by ``sensor.yaw_deg``."""
    pos = np.asarray(s.position if view.position is None else view.position, dtype=float)
    target = np.asarray(s.look_at if view.look_at is None else view.look_at, dtype=float)
    pos = target + _rz(view.azimuth_deg) @ (pos - target)
    tilt = s.tilt_deg if view.tilt_deg is None else view.tilt_deg
    return _config(s, pos, target, tilt)


@functools.lru_cache(maxsize=16)
def _camera(config: CameraConfig) -> RGBDCamera:
    """One camera per configuration and process (its ray table costs ~0.1 s to build; a rig is reused per scene)."""
    return RGBDCamera(config)


def camera_configs(s: SensorSettings) -> list[CameraConfig]:
    """Every camera of the rig, the primary first."""
    return [camera_config(s)] + [view_config(s, v) for v in s.extra_views]


def facing_yaw_deg(scene: Scene, spec: GridSpec) -> float:
    """Camera yaw that puts the scene's obstacles (those centred inside the grid, else all) between camera and robot,
    as in the default set-up where they stand in front of the robot (+x) and the camera faces it."""
    centres = np.array([o.center for o in scene.obstacles]) if scene.obstacles else np.zeros((0, 3))
    inside = spec.contains(centres) if len(centres) else np.zeros(0, bool)
    centres = centres[inside] if inside.any() else centres  # none centred inside: use them all
    if len(centres) == 0:
        return 0.0
    c = centres.mean(axis=0)
    if np.hypot(c[0], c[1]) < 1e-6:
        return 0.0
    return float(np.degrees(np.arctan2(c[1], c[0])))


def grid_spec(g: GridSettings) -> GridSpec:
    return GridSpec.centered(tuple(g.center), g.voxel_size, tuple(g.shape))


@dataclass(frozen=True, eq=False)
class SensedScene:
    """What the robot knows of a scene: the filtered cloud (base frame), its grid and its OctoMap."""

    points: np.ndarray          # (N, 3) base frame, cropped, down-sampled, robot removed
    colors: np.ndarray          # (N, 3) in [0, 1]
    grid: np.ndarray            # float32 (32, 32, 32) in [-1, 1]
    spec: GridSpec
    octree: bytes               # OctoMap binary (.bt)
    sensor_origin: np.ndarray   # (3,) base frame, the primary camera's
    self_filter: dict[str, dict[str, float]] = field(default_factory=dict)  # method -> precision/recall
    timings: dict[str, float] = field(default_factory=dict)
    n_raw: int = 0              # points in the raw frames (all cameras)
    sensor_origins: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (V, 3) every camera, primary first
    n_points_per_view: tuple[int, ...] = ()  # each camera's self-filtered points before fusion
    n_unknown: int = 0          # octree leaves added as unknown (octree.unknown: occupied; 0 with "free")


def _check_sense_args(scene: Any, robot: Any, sensor: Any, pre: Any, grid: Any, octree: Any, rng: Any) -> None:
    """:func:`sense_scene`'s arguments of the right kinds (a misplaced one named, not an AttributeError later)."""
    from brrt.robots.model import RobotModel

    if not isinstance(scene, Scene):
        raise BrrtTypeError(f"sense_scene scene: expected a Scene, got {type(scene).__name__}")
    if not isinstance(robot, RobotModel):
        raise BrrtTypeError(f"sense_scene robot: expected a RobotModel (brrt.robots.catalog.load_robot(name)), "
                             f"got {type(robot).__name__}")  # fmt: skip
    for what, value, kind in (("sensor", sensor, SensorSettings), ("pre", pre, PreprocessSettings),
                              ("grid", grid, GridSettings), ("octree", octree, OctreeSettings)):  # fmt: skip
        if not isinstance(value, kind):
            raise BrrtTypeError(f"sense_scene {what}: expected {kind.__name__}, got {type(value).__name__}")
    if not isinstance(rng, np.random.Generator):
        raise BrrtTypeError(f"sense_scene rng: expected a numpy Generator (np.random.default_rng(seed)), got "
                             f"{type(rng).__name__}")  # fmt: skip


def sense_scene(
    scene: Scene,
    robot: Any,
    q: np.ndarray,
    sensor: SensorSettings,
    pre: PreprocessSettings,
    grid: GridSettings,
    octree: OctreeSettings,
    rng: np.random.Generator,
) -> SensedScene:
    """Capture ``scene`` with ``robot`` at joint configuration ``q`` and build the environment descriptors.

    Every camera of the rig (:func:`camera_configs`) captures a frame; both self-identification methods run on
    each and are scored (pooled) against the ray cast's ground-truth labels; the one named by ``pre.self_filter``
    decides which points are removed. The clouds are fused for ``points`` and ``octree``; ``grid`` follows
    ``sensor.grid_views`` (see the module notes).
    """
    _check_sense_args(scene, robot, sensor, pre, grid, octree, rng)
    timings: dict[str, float] = {k: 0.0 for k in ("capture_s", "preprocess_s", "colour_filter_s",
                                                   "kinematic_filter_s")}  # fmt: skip
    spec = grid_spec(grid)
    links = robot.link_meshes(q)
    meshes = scene_meshes(scene)
    views: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []  # per camera: points, colours, origin
    counts = {m: {"n_robot_true": 0, "n_removed": 0, "n_true_removed": 0} for m in ("colour", "kinematic")}
    n_raw = 0
    depth_views: list[DepthView] = []
    for i, config in enumerate(camera_configs(sensor)):
        t0 = time.perf_counter()
        frame = _camera(config).capture(meshes, links, rng)
        timings["capture_s"] += time.perf_counter() - t0
        depth_views.append(DepthView.from_frame(frame, config))
        if len(frame) == 0:
            if i == 0:
                raise BrrtInputError(f"scene {scene.name!r}: the camera sees nothing (empty depth image)")
            views.append((np.zeros((0, 3)), np.zeros((0, 3)), frame.sensor_origin))
            continue
        n_raw += len(frame)
        t0 = time.perf_counter()
        try:
            cloud = preprocess(frame, spec.lo, spec.hi, pre.voxel_size)
        except BrrtInputError:
            if i == 0:
                raise
            # an extra camera that sees nothing of the workspace adds nothing
            views.append((np.zeros((0, 3)), np.zeros((0, 3)), frame.sensor_origin))
            continue
        timings["preprocess_s"] += time.perf_counter() - t0

        truth = cloud.labels == 1
        t0 = time.perf_counter()
        by_colour = colour_self_filter(cloud.points, cloud.colors)
        timings["colour_filter_s"] += time.perf_counter() - t0
        t0 = time.perf_counter()
        by_kinematics = kinematic_self_filter(cloud.points, links, padding=pre.kinematic_padding)
        timings["kinematic_filter_s"] += time.perf_counter() - t0
        for method, mask in (("colour", by_colour), ("kinematic", by_kinematics)):
            m = removal_metrics(mask, truth)
            for k in counts[method]:
                counts[method][k] += int(m[k])
        keep = ~(by_kinematics if pre.self_filter == "kinematic" else by_colour)
        views.append((cloud.points[keep], cloud.colors[keep], np.asarray(cloud.sensor_origin, dtype=float)))

    # scored over every camera's points pooled (with one camera: exactly that camera's scores)
    metrics: dict[str, dict[str, float]] = {}
    for method, c in counts.items():
        metrics[method] = {
            "precision": c["n_true_removed"] / c["n_removed"] if c["n_removed"] else 1.0,
            "recall": c["n_true_removed"] / c["n_robot_true"] if c["n_robot_true"] else 1.0,
            **c,
        }
    if len(views[0][0]) == 0:
        raise BrrtInputError(f"scene {scene.name!r}: no scene points left after removing the robot")

    t0 = time.perf_counter()
    if len(views) == 1:
        points, colors = views[0][0], views[0][1]
    else:  # fuse in the base frame, then one more down-sampling so overlapping views do not pile up points
        points, colors, _ = voxel_downsample(
            np.concatenate([v[0] for v in views]), np.concatenate([v[1] for v in views]), None, pre.voxel_size
        )
    timings["fuse_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    values = occupancy_grid(views[0][0], views[0][2], spec)
    if sensor.grid_views == "all":
        values = _fuse_grids([values] + [occupancy_grid(p, o, spec) for p, _, o in views[1:] if len(p)])
    timings["grid_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    unknown = np.zeros((0, 3))
    if octree.unknown == "occupied":
        unknown = unknown_voxels(spec.lo, spec.hi, octree.resolution, depth_views, links, pre.kinematic_padding)
        timings["unknown_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    tree = octree_bytes(np.concatenate([points, unknown]) if len(unknown) else points, octree.resolution)
    timings["octree_s"] = time.perf_counter() - t0
    return SensedScene(
        points=points,
        colors=colors,
        grid=values,
        spec=spec,
        octree=tree,
        sensor_origin=np.asarray(views[0][2], dtype=float),
        self_filter=metrics,
        timings=timings,
        n_raw=n_raw,
        sensor_origins=np.array([v[2] for v in views], dtype=float),
        n_points_per_view=tuple(int(len(v[0])) for v in views),
        n_unknown=int(len(unknown)),
    )


def _fuse_grids(grids: list[np.ndarray], clamp: tuple[float, float] = (0.12, 0.97)) -> np.ndarray:
    """Integrate per-view occupancy grids (values ``tanh(L / 2)``, 0 unknown) as successive scans: log-odds
    summed, clamped after each (OctoMap's clamping update); a voxel no view touched stays exactly 0."""
    lo, hi = (float(np.log(c / (1.0 - c))) for c in clamp)
    L = np.zeros(grids[0].shape, dtype=np.float64)
    known = np.zeros(grids[0].shape, dtype=bool)
    for g in grids:
        v = np.clip(np.asarray(g, dtype=np.float64), -0.999999, 0.999999)
        L = np.clip(L + 2.0 * np.arctanh(v), lo, hi)
        known |= g != 0
    out = np.tanh(0.5 * L)
    out[~known] = 0.0
    return out.astype(np.float32)


SENSED_FILES = ("cloud.ply", "grid.npy", "grid.json", "octree.bt")  # what write_sensed writes


def write_sensed(sensed: SensedScene, out_dir: Path) -> dict[str, Path]:
    """Write the files of :data:`SENSED_FILES` into ``out_dir``, each atomically: the cloud (``cloud.ply``), the
    grid (``grid.npy`` + ``grid.json``) and the OctoMap (``octree.bt``)."""
    from brrt.atomic import atomic_write_bytes
    from brrt.geometry.scene_io import write_point_cloud
    from brrt.geometry.voxel_grid import save_grid

    out_dir.mkdir(parents=True, exist_ok=True)
    write_point_cloud(out_dir / "cloud.ply", sensed.points, sensed.colors)
    grid_npy, grid_json = save_grid(out_dir, sensed.grid, sensed.spec)
    atomic_write_bytes(out_dir / "octree.bt", sensed.octree)
    return {"cloud": out_dir / "cloud.ply", "grid": grid_npy, "grid_json": grid_json, "octree": out_dir / "octree.bt"}
