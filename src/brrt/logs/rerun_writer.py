"""One Rerun ``.rrd`` file per run, written through its own ``RecordingStream`` (never the global one).

Entities (base frame = the ``world`` space; z up):

* ``world/robot/<link frame>``: the link's collision meshes (``Mesh3D``, orange, in the link frame, static)
  and a ``Transform3D`` (link pose in the base frame) per trajectory sample on the ``time`` timeline (s);
  the robot stands at ``robot.q_home`` (static) when the run has no trajectory.
* ``world/robot/tool``: the tool sphere (``Points3D`` of radius ``tool_radius``) along the trajectory;
  ``world/robot/tool_trace``: its whole executed path (static line strip).
* ``world/scene/cloud``: the sensed cloud (``Points3D`` with colours);
  ``world/scene/grid``: occupied voxels (value > 0) as solid ``Boxes3D`` coloured by value (free and unknown
  voxels are not drawn), ``world/scene/grid_bounds`` the grid's box;
  ``world/scene/obstacles/<name>``: each obstacle as a ``Mesh3D`` (:func:`brrt.geometry.meshing.scene_meshes`).
* ``plan/tree`` (``LineStrips3D``, one strip per edge), ``plan/path`` (raw), ``plan/path_smoothed``,
  ``plan/bottlenecks/predicted`` and ``plan/bottlenecks/expert`` (``Points3D``, magenta vs green),
  ``plan/start`` / ``plan/goal``.
* ``joints/<joint name>``: joint positions (``Scalars``) on ``time``; ``run/metadata``: the run's metadata
  (``TextDocument``, JSON).

Determinism: the recording id is a UUID derived from the run's name (:func:`recording_id`), the wall-clock
``log_time`` timeline is disabled, no start time is sent, and every time point comes from ``t``. Rerun 0.41 still
gives every chunk and row an id made of the clock and a random counter, writes the blueprint with random store,
view and container ids (and its own ``log_time``), and orders the footer's columns per process, with no API to fix
any of them, so two writes of the same run are *semantically* identical (``rerun rrd compare`` passes) but not
byte-identical; a file without a footer could be made byte-identical, but ``rerun rrd verify`` refuses those.
"""

from __future__ import annotations

import json
import os
import uuid
from pathlib import Path
from typing import TYPE_CHECKING, Union

import numpy as np

from brrt.atomic import file_target, raise_naming
from brrt.errors import BrrtInputError
from brrt.geometry.meshing import scene_meshes
from brrt.logs.run_log import (
    ROBOT_RGB,
    RunLog,
    link_frame_meshes,
    link_frames,
    link_poses,
    trajectory_or_home,
    vertex_normals,
)

if TYPE_CHECKING:
    from brrt.robots.model import RobotModel

try:
    import rerun as rr
    import rerun.blueprint as rrb
except ImportError as exc:  # a declared optional dependency ([logs]): fail loudly
    raise ImportError("brrt.logs.rerun_writer needs the 'logs' extras: rerun-sdk") from exc

__all__ = ["write_rrd", "recording_id", "APPLICATION_ID", "TIMELINE"]

APPLICATION_ID = "brrt"
TIMELINE = "time"
_NAMESPACE = uuid.UUID("6d0c2b1e-7a4f-5e39-9b8a-0b7f2c1d3e4f")  # fixed: brrt run-log recording ids

_ROBOT_RGBA = tuple(int(round(255 * c)) for c in ROBOT_RGB) + (255,)
_OBSTACLE_RGBA = (140, 153, 178, 200)
_TREE_RGBA = (150, 150, 150, 160)
_PATH_RGBA = (230, 50, 50, 255)
_SMOOTH_RGBA = (25, 100, 255, 255)
_PREDICTED_RGBA = (215, 25, 215, 255)
_EXPERT_RGBA = (25, 205, 50, 255)
_TOOL_RGBA = (255, 215, 0, 200)
_CLOUD_RADIUS = 0.004
_BOTTLENECK_RADIUS = 0.02
_WAYPOINT_RADIUS = 0.008
_LINE_RADIUS = 0.002

PathLike = Union[str, os.PathLike]


def recording_id(run_name: str) -> str:
    """The recording id of a run's ``.rrd``: a UUID5 of its name (same name, same id)."""
    return str(uuid.uuid5(_NAMESPACE, run_name))


def _grid_colors(values: np.ndarray) -> np.ndarray:
    """Occupancy in (0, 1] -> yellow (barely occupied) to red (certain), more opaque when more certain."""
    v = np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0)
    rgba = np.stack([np.full_like(v, 255.0), 230.0 * (1.0 - v), np.zeros_like(v), 90.0 + 140.0 * v], axis=1)
    return np.round(rgba).astype(np.uint8)


def _blueprint() -> "rrb.Blueprint":
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="scene", origin="/", contents=["/world/**", "/plan/**"]),
            rrb.Vertical(
                rrb.TimeSeriesView(name="joints", origin="/joints"),
                rrb.TextDocumentView(name="run", origin="/run/metadata"),  # solved? arm free? the planner's message
                row_shares=[2, 1],
            ),
            column_shares=[3, 1],
        ),
        collapse_panels=True,
    )


def _log_robot(rec: "rr.RecordingStream", run: RunLog, robot: "RobotModel") -> None:
    t, Q = trajectory_or_home(run, robot)
    meshes = {frame: (v, f) for frame, v, f in link_frame_meshes(robot)}
    frames = link_frames(robot)
    if "tool" in frames or "tool_trace" in frames:
        raise BrrtInputError(f"robot {robot.name!r}: a link named 'tool'/'tool_trace' clashes with world/robot/tool")
    for frame, (v, f) in meshes.items():
        entity = "world/robot" if frame == robot.base_frame else f"world/robot/{rr.escape_entity_path_part(frame)}"
        rec.log(
            entity,
            rr.Mesh3D(
                vertex_positions=v.astype(np.float32),
                triangle_indices=f.astype(np.uint32),
                vertex_normals=vertex_normals(v, f).astype(np.float32),
                albedo_factor=_ROBOT_RGBA,
            ),
            static=True,
        )
    poses = link_poses(robot, Q, frames)
    static = run.n_samples == 0
    times = [rr.TimeColumn(TIMELINE, duration=t)]
    for j, frame in enumerate(frames):
        entity = f"world/robot/{rr.escape_entity_path_part(frame)}"
        if static:
            rec.log(entity, rr.Transform3D(translation=poses[0, j, :3, 3], mat3x3=poses[0, j, :3, :3]), static=True)
        else:
            rec.send_columns(
                entity,
                indexes=times,
                columns=rr.Transform3D.columns(translation=poses[:, j, :3, 3], mat3x3=poses[:, j, :3, :3]),
            )
    tool = poses[:, frames.index(robot.tool_frame), :3, 3]  # the tool sphere's centre (link_frames has it)
    radius = run.tool_radius if run.tool_radius > 0.0 else _BOTTLENECK_RADIUS
    if static:  # one static write: two would be two chunks whose order rerun may merge either way (not the same file)
        rec.log("world/robot/tool", rr.Points3D(tool[:1], radii=radius, colors=_TOOL_RGBA), static=True)
        return
    rec.log("world/robot/tool", rr.Points3D.from_fields(radii=radius, colors=_TOOL_RGBA), static=True)
    rec.send_columns("world/robot/tool", indexes=times, columns=rr.Points3D.columns(positions=tool))
    rec.log("world/robot/tool_trace", rr.LineStrips3D([tool], radii=_LINE_RADIUS, colors=_TOOL_RGBA), static=True)
    for k, name in enumerate(robot.joint_names):
        rec.send_columns(
            f"joints/{rr.escape_entity_path_part(name)}", indexes=times, columns=rr.Scalars.columns(scalars=Q[:, k])
        )


def _log_scene(rec: "rr.RecordingStream", run: RunLog) -> None:
    if len(run.cloud_points):
        colors = run.cloud_colors if run.cloud_colors is not None else None
        rec.log("world/scene/cloud", rr.Points3D(run.cloud_points, colors=colors, radii=_CLOUD_RADIUS), static=True)
    if run.grid is not None and run.grid_spec is not None:
        centres, values = run.occupied_voxels()
        half = 0.5 * run.grid_spec.voxel_size
        rec.log(
            "world/scene/grid",
            rr.Boxes3D(
                centers=centres, half_sizes=np.full((len(centres), 3), half), colors=_grid_colors(values),
                fill_mode=rr.components.FillMode.Solid,
            ),
            static=True,
        )
        spec = run.grid_spec
        rec.log(
            "world/scene/grid_bounds",
            rr.Boxes3D(mins=[spec.lo], sizes=[spec.hi - spec.lo], colors=[(200, 200, 200, 255)], radii=_LINE_RADIUS),
            static=True,
        )
    for name, v, f in scene_meshes(run.scene):
        rec.log(
            f"world/scene/obstacles/{rr.escape_entity_path_part(name)}",
            rr.Mesh3D(
                vertex_positions=v.astype(np.float32), triangle_indices=f.astype(np.uint32),
                vertex_normals=vertex_normals(v, f).astype(np.float32), albedo_factor=_OBSTACLE_RGBA,
            ),
            static=True,
        )


def _log_plan(rec: "rr.RecordingStream", run: RunLog) -> None:
    edges = run.tree_edges()
    if len(edges):
        strips = run.tree_positions[edges]  # (E, 2, 3)
        rec.log("plan/tree", rr.LineStrips3D(strips, radii=_LINE_RADIUS, colors=_TREE_RGBA), static=True)
        vertices = rr.Points3D(run.tree_positions, radii=_LINE_RADIUS * 2, colors=_TREE_RGBA)
        rec.log("plan/tree/vertices", vertices, static=True)
    for entity, pts, rgba in (
        ("plan/path", run.path, _PATH_RGBA),
        ("plan/path_smoothed", run.path_smoothed, _SMOOTH_RGBA),
    ):
        if len(pts):
            rec.log(entity, rr.LineStrips3D([pts], radii=_LINE_RADIUS * 1.5, colors=rgba), static=True)
            rec.log(f"{entity}/waypoints", rr.Points3D(pts, radii=_WAYPOINT_RADIUS, colors=rgba), static=True)
    for entity, pts, rgba in (
        ("plan/bottlenecks/predicted", run.bottlenecks_predicted, _PREDICTED_RGBA),
        ("plan/bottlenecks/expert", run.bottlenecks_expert, _EXPERT_RGBA),
    ):
        if len(pts):
            rec.log(entity, rr.Points3D(pts, radii=_BOTTLENECK_RADIUS, colors=rgba), static=True)
    r = max(run.tool_radius, _BOTTLENECK_RADIUS)
    for entity, p, rgba in (("plan/start", run.start, (25, 230, 25, 160)), ("plan/goal", run.goal, (230, 25, 25, 160))):
        if p is not None:
            rec.log(entity, rr.Points3D([p], radii=r, colors=rgba, labels=[entity.split("/")[-1]]), static=True)


def write_rrd(run: RunLog, robot: "RobotModel", path: PathLike) -> Path:
    """Write the run as one ``.rrd`` at ``path`` (via a temporary file renamed into place); returns the path."""
    if run.robot != robot.name:
        raise BrrtInputError(f"run {run.name!r}: logged for robot {run.robot!r}, got robot {robot.name!r}")
    given = Path(path)
    out = file_target(given)  # a link is written through; a device or folder is refused
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    rec = rr.RecordingStream(APPLICATION_ID, recording_id=recording_id(run.name), send_properties=False)
    try:
        rec.set_log_time_enabled(False)
        rec.set_log_tick_enabled(False)
        rec.save(tmp, default_blueprint=_blueprint())
        rec.send_recording_name(run.name)
        rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        info = {"name": run.name, "robot": run.robot, "tool_radius": run.tool_radius, "metadata": run.metadata}
        text = json.dumps(info, indent=2, sort_keys=True)
        rec.log("run/metadata", rr.TextDocument(text), static=True)
        _log_robot(rec, run, robot)
        _log_scene(rec, run)
        _log_plan(rec, run)
        rec.flush()
        rec.disconnect()
        os.replace(tmp, out)
    except BaseException as exc:
        rec.disconnect()
        tmp.unlink(missing_ok=True)
        if isinstance(exc, OSError):  # name the file asked for, not the temporary
            raise_naming(exc, given)
        raise
    return given
