"""The whole sensing chain for one scene: capture -> base frame -> crop -> down-sample -> self-identification ->
32³ ray-traced grid and OctoMap. Shared by the ``synth_scenes`` stage and ``brrt sense``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from brrt.errors import BrrtInputError
from brrt.geometry.meshing import scene_meshes
from brrt.geometry.octree import octree_bytes
from brrt.geometry.scene import Scene
from brrt.geometry.voxel_grid import GridSpec, occupancy_grid
from brrt.settings import GridSettings, OctreeSettings, PreprocessSettings, SensorSettings
from brrt.sensing.camera import CameraConfig, RGBDCamera
from brrt.sensing.preprocess import preprocess
from brrt.sensing.self_filter import colour_self_filter, kinematic_self_filter, removal_metrics


def camera_config(s: SensorSettings) -> CameraConfig:
    """The simulated Kinect v2 from the ``sensor`` config section."""
    extra: dict[str, Any] = {} if s.noise else {"noise_a": 0.0, "noise_b": 0.0, "color_noise": 0.0}
    yaw = np.radians(s.yaw_deg)
    rz = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    return CameraConfig(
        width=s.width,
        height=s.height,
        hfov_deg=s.hfov_deg,
        vfov_deg=s.vfov_deg,
        min_range=s.min_range,
        max_range=s.max_range,
        position=tuple(float(v) for v in rz @ np.asarray(s.position, dtype=float)),
        look_at=tuple(float(v) for v in rz @ np.asarray(s.look_at, dtype=float)),
        tilt_deg=s.tilt_deg,
        **extra,
    )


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
    sensor_origin: np.ndarray   # (3,) base frame
    self_filter: dict[str, dict[str, float]] = field(default_factory=dict)  # method -> precision/recall
    timings: dict[str, float] = field(default_factory=dict)
    n_raw: int = 0              # points in the raw frame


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

    Both self-identification methods run and are scored against the ray cast's ground-truth labels; the one
    named by ``pre.self_filter`` decides which points are removed.
    """
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    cam = RGBDCamera(camera_config(sensor))
    links = robot.link_meshes(q)
    frame = cam.capture(scene_meshes(scene), links, rng)
    timings["capture_s"] = time.perf_counter() - t0
    if len(frame) == 0:
        raise BrrtInputError(f"scene {scene.name!r}: the camera sees nothing (empty depth image)")

    spec = grid_spec(grid)
    t0 = time.perf_counter()
    cloud = preprocess(frame, spec.lo, spec.hi, pre.voxel_size)
    timings["preprocess_s"] = time.perf_counter() - t0

    truth = cloud.labels == 1
    t0 = time.perf_counter()
    by_colour = colour_self_filter(cloud.points, cloud.colors)
    timings["colour_filter_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    by_kinematics = kinematic_self_filter(cloud.points, links, padding=pre.kinematic_padding)
    timings["kinematic_filter_s"] = time.perf_counter() - t0
    metrics = {
        "colour": removal_metrics(by_colour, truth),
        "kinematic": removal_metrics(by_kinematics, truth),
    }
    robot_mask = by_kinematics if pre.self_filter == "kinematic" else by_colour
    keep = ~robot_mask
    points, colors = cloud.points[keep], cloud.colors[keep]
    if len(points) == 0:
        raise BrrtInputError(f"scene {scene.name!r}: no scene points left after removing the robot")

    t0 = time.perf_counter()
    values = occupancy_grid(points, cloud.sensor_origin, spec)
    timings["grid_s"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    tree = octree_bytes(points, octree.resolution)
    timings["octree_s"] = time.perf_counter() - t0
    return SensedScene(
        points=points,
        colors=colors,
        grid=values,
        spec=spec,
        octree=tree,
        sensor_origin=np.asarray(cloud.sensor_origin, dtype=float),
        self_filter=metrics,
        timings=timings,
        n_raw=len(frame),
    )


def write_sensed(sensed: SensedScene, out_dir: Path) -> dict[str, Path]:
    """Write ``cloud.ply``, ``grid.npy`` + ``grid.json`` and ``octree.bt`` into ``out_dir`` (each atomically)."""
    from brrt.atomic import atomic_write_bytes
    from brrt.geometry.scene_io import write_point_cloud
    from brrt.geometry.voxel_grid import save_grid

    out_dir.mkdir(parents=True, exist_ok=True)
    write_point_cloud(out_dir / "cloud.ply", sensed.points, sensed.colors)
    grid_npy, grid_json = save_grid(out_dir, sensed.grid, sensed.spec)
    atomic_write_bytes(out_dir / "octree.bt", sensed.octree)
    return {"cloud": out_dir / "cloud.ply", "grid": grid_npy, "grid_json": grid_json, "octree": out_dir / "octree.bt"}
