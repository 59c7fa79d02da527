"""One MCAP file per run, with Foxglove protobuf schemas (opens in Foxglove; ``rerun mcap convert`` reads it).

Topics (all geometry in the robot's base frame, ``robot.base_frame``, unless noted):

==============================  ==========================  =================================================
topic                           schema                      content
==============================  ==========================  =================================================
``/tf``                         ``foxglove.FrameTransforms``  base frame -> every link frame, one message per
                                                            trajectory sample (``robot.q_home`` if none)
``/joint_states``               ``foxglove.JointStates``    joint names, positions and velocities (toward the
                                                            next sample; 0 at the last), one per sample
``/world/robot``                ``foxglove.SceneUpdate``    one entity per link frame (``frame_id`` = the
                                                            link, ``frame_locked``): the collision meshes as
                                                            triangle lists, so they move with ``/tf``; plus
                                                            the tool sphere in the tool frame
``/scene/cloud``                ``foxglove.PointCloud``     float32 x, y, z + uint8 red, green, blue, alpha
``/scene/obstacles``            ``foxglove.SceneUpdate``    cubes, cylinders, spheres; a capsule is a cylinder
                                                            and two spheres; a mesh is a triangle list
``/scene/grid``                 ``foxglove.SceneUpdate``    occupied voxels (value > 0) as cubes (if a grid)
``/plan/tree``                  ``foxglove.SceneUpdate``    tree edges, one LINE_LIST
``/plan/path``                  ``foxglove.SceneUpdate``    raw path (LINE_STRIP + waypoint spheres)
``/plan/smoothed``              ``foxglove.SceneUpdate``    smoothed path (LINE_STRIP + waypoint spheres)
``/plan/bottlenecks/predicted``  ``foxglove.SceneUpdate``    spheres
``/plan/bottlenecks/expert``    ``foxglove.SceneUpdate``    spheres
``/plan/endpoints``             ``foxglove.SceneUpdate``    start (green) and goal (red) spheres, when known
==============================  ==========================  =================================================

The static topics are written once at the first sample's time. Times are :data:`EPOCH_NS` plus the
trajectory's ``t`` (so they read as real dates in Foxglove and ``rerun mcap convert``); nothing depends on
the wall clock, so the same input gives the same bytes. The run's name, robot and ``metadata`` go into an
MCAP metadata record ``brrt.run`` (values JSON-encoded).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Iterable, Sequence, Union

import numpy as np

from brrt.atomic import atomic_write_bytes
from brrt.errors import BrrtInputError
from brrt.geometry.scene import Box, Capsule, Cylinder, Mesh, Obstacle, Sphere
from brrt.logs.run_log import (
    ROBOT_RGB,
    RunLog,
    link_frame_meshes,
    link_frames,
    link_poses,
    rotation_to_quaternion,
    trajectory_or_home,
)

if TYPE_CHECKING:
    from brrt.robots.model import RobotModel

try:
    from foxglove_schemas_protobuf.Color_pb2 import Color
    from foxglove_schemas_protobuf.CubePrimitive_pb2 import CubePrimitive
    from foxglove_schemas_protobuf.CylinderPrimitive_pb2 import CylinderPrimitive
    from foxglove_schemas_protobuf.FrameTransform_pb2 import FrameTransform
    from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
    from foxglove_schemas_protobuf.JointState_pb2 import JointState
    from foxglove_schemas_protobuf.JointStates_pb2 import JointStates
    from foxglove_schemas_protobuf.KeyValuePair_pb2 import KeyValuePair
    from foxglove_schemas_protobuf.LinePrimitive_pb2 import LinePrimitive
    from foxglove_schemas_protobuf.PackedElementField_pb2 import PackedElementField
    from foxglove_schemas_protobuf.Point3_pb2 import Point3
    from foxglove_schemas_protobuf.PointCloud_pb2 import PointCloud
    from foxglove_schemas_protobuf.Pose_pb2 import Pose as PbPose
    from foxglove_schemas_protobuf.Quaternion_pb2 import Quaternion
    from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
    from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
    from foxglove_schemas_protobuf.SpherePrimitive_pb2 import SpherePrimitive
    from foxglove_schemas_protobuf.TriangleListPrimitive_pb2 import TriangleListPrimitive
    from foxglove_schemas_protobuf.Vector3_pb2 import Vector3
    from google.protobuf.timestamp_pb2 import Timestamp
    from mcap.well_known import MessageEncoding
    from mcap.writer import LIBRARY_IDENTIFIER as MCAP_LIBRARY
    from mcap.writer import CompressionType
    from mcap.writer import Writer as McapWriter
    from mcap_protobuf import __version__ as MCAP_PROTOBUF_VERSION
    from mcap_protobuf.schema import register_schema
except ImportError as exc:  # a declared optional dependency ([logs]): fail loudly, never silently skip
    raise ImportError(
        "brrt.logs.mcap_writer needs the 'logs' extras: mcap, mcap-protobuf-support, foxglove-schemas-protobuf"
    ) from exc

__all__ = ["write_mcap", "mcap_bytes", "EPOCH_NS", "TOPICS"]

#: Fixed time origin of every log (2024-01-01T00:00:00Z, in ns since the Unix epoch): sample ``t`` is
#: written at ``EPOCH_NS + round(t * 1e9)``.
EPOCH_NS = 1_704_067_200 * 1_000_000_000

#: Every topic :func:`write_mcap` can write (``/scene/grid`` only with a grid, ``/plan/endpoints`` only
#: with a start or goal).
TOPICS = (
    "/tf",
    "/joint_states",
    "/world/robot",
    "/scene/cloud",
    "/scene/obstacles",
    "/scene/grid",
    "/plan/tree",
    "/plan/path",
    "/plan/smoothed",
    "/plan/bottlenecks/predicted",
    "/plan/bottlenecks/expert",
    "/plan/endpoints",
)

_OBSTACLE_RGBA = (0.55, 0.6, 0.7, 0.8)
_TREE_RGBA = (0.6, 0.6, 0.6, 0.6)
_PATH_RGBA = (0.9, 0.2, 0.2, 1.0)
_SMOOTH_RGBA = (0.1, 0.4, 1.0, 1.0)
_PREDICTED_RGBA = (0.85, 0.1, 0.85, 0.9)
_EXPERT_RGBA = (0.1, 0.8, 0.2, 0.9)
_TOOL_RGBA = (1.0, 0.85, 0.0, 0.5)
_BOTTLENECK_RADIUS = 0.02  # m, marker size
_WAYPOINT_RADIUS = 0.008  # m
_LINE_THICKNESS = 0.004  # m

PathLike = Union[str, os.PathLike]


# ----------------------------------------------------------------------------------------- primitives
def _stamp(ns: int) -> Timestamp:
    return Timestamp(seconds=ns // 1_000_000_000, nanos=ns % 1_000_000_000)


def _color(rgba: Sequence[float]) -> Color:
    return Color(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))


def _pose(position: Sequence[float] = (0.0, 0.0, 0.0), xyzw: Sequence[float] = (0.0, 0.0, 0.0, 1.0)) -> PbPose:
    return PbPose(
        position=Vector3(x=float(position[0]), y=float(position[1]), z=float(position[2])),
        orientation=Quaternion(x=float(xyzw[0]), y=float(xyzw[1]), z=float(xyzw[2]), w=float(xyzw[3])),
    )


def _p3(points: np.ndarray) -> list[Point3]:
    return [Point3(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in np.asarray(points, dtype=np.float64)]


def _sphere(center: Sequence[float], radius: float, rgba: Sequence[float]) -> SpherePrimitive:
    d = 2.0 * float(radius)
    return SpherePrimitive(pose=_pose(center), size=Vector3(x=d, y=d, z=d), color=_color(rgba))


def _vec(v: Sequence[float]) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _cylinder(pose: PbPose, radius: float, height: float, rgba: Sequence[float]) -> CylinderPrimitive:
    d = 2.0 * float(radius)
    return CylinderPrimitive(pose=pose, size=_vec((d, d, height)), bottom_scale=1.0, top_scale=1.0, color=_color(rgba))


def _triangles(
    v: np.ndarray, f: np.ndarray, rgba: Sequence[float], pose: PbPose | None = None
) -> TriangleListPrimitive:
    return TriangleListPrimitive(
        pose=pose if pose is not None else _pose(),
        points=_p3(v),
        color=_color(rgba),
        indices=[int(i) for i in np.asarray(f, dtype=np.int64).reshape(-1)],
    )


def _entity(entity_id: str, frame_id: str, ns: int, **primitives: Any) -> SceneEntity:
    return SceneEntity(timestamp=_stamp(ns), frame_id=frame_id, id=entity_id, frame_locked=True, **primitives)


def _obstacle_entity(o: Obstacle, frame_id: str, ns: int) -> SceneEntity:
    pos, quat = o.pose.position, o.pose.orientation
    s = o.shape
    meta = [KeyValuePair(key="type", value=s.type)]
    rgba = _OBSTACLE_RGBA
    if isinstance(s, Box):
        prims: dict[str, Any] = {"cubes": [CubePrimitive(pose=_pose(pos, quat), size=_vec(s.size), color=_color(rgba))]}
    elif isinstance(s, Cylinder):
        prims = {"cylinders": [_cylinder(_pose(pos, quat), s.radius, s.height, rgba)]}
    elif isinstance(s, Sphere):
        prims = {"spheres": [_sphere(pos, s.radius, rgba)]}
    elif isinstance(s, Capsule):
        axis = o.pose.rotation[:, 2] * (0.5 * s.height)  # cap centres at the ends of the local z segment
        c = np.asarray(pos)
        prims = {
            "cylinders": [_cylinder(_pose(pos, quat), s.radius, s.height, rgba)],
            "spheres": [_sphere(c - axis, s.radius, rgba), _sphere(c + axis, s.radius, rgba)],
        }
    elif isinstance(s, Mesh):
        prims = {"triangles": [_triangles(s.vertices, s.faces, rgba, _pose(pos, quat))]}
    else:  # pragma: no cover - Scene only holds the five shapes
        raise BrrtInputError(f"obstacle {o.name!r}: unsupported shape {type(s).__name__}")
    return SceneEntity(timestamp=_stamp(ns), frame_id=frame_id, id=o.name, frame_locked=True, metadata=meta, **prims)


def _line(kind: int, points: np.ndarray, rgba: Sequence[float], thickness: float, indices=None) -> LinePrimitive:
    return LinePrimitive(
        type=kind,
        pose=_pose(),
        thickness=thickness,
        scale_invariant=False,
        points=_p3(points),
        color=_color(rgba),
        indices=[] if indices is None else [int(i) for i in np.asarray(indices).reshape(-1)],
    )


def _polyline_entity(entity_id: str, frame_id: str, ns: int, points: np.ndarray, rgba: Sequence[float]) -> SceneEntity:
    lines = []
    if len(points) >= 2:
        lines.append(_line(LinePrimitive.LINE_STRIP, points, rgba, _LINE_THICKNESS))
    spheres = [_sphere(p, _WAYPOINT_RADIUS, rgba) for p in points]
    return _entity(entity_id, frame_id, ns, lines=lines, spheres=spheres)


def _spheres_entity(
    entity_id: str, frame_id: str, ns: int, points: np.ndarray, radius: float, rgba: Sequence[float]
) -> SceneEntity:
    return _entity(entity_id, frame_id, ns, spheres=[_sphere(p, radius, rgba) for p in points])


def _point_cloud(run: RunLog, frame_id: str, ns: int) -> PointCloud:
    """Packed float32 x, y, z + uint8 r, g, b, a (stride 16); points without colours are white."""
    n = len(run.cloud_points)
    dtype = np.dtype(
        [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("red", "u1"), ("green", "u1"), ("blue", "u1"), ("alpha", "u1")]
    )
    buf = np.zeros(n, dtype=dtype)
    for k, name in enumerate(("x", "y", "z")):
        buf[name] = run.cloud_points[:, k]
    rgb = run.cloud_colors if run.cloud_colors is not None else np.full((n, 3), 255, dtype=np.uint8)
    for k, name in enumerate(("red", "green", "blue")):
        buf[name] = rgb[:, k]
    buf["alpha"] = 255
    F32, U8 = PackedElementField.FLOAT32, PackedElementField.UINT8
    fields = [
        PackedElementField(name=name, offset=int(dtype.fields[name][1]), type=F32 if k < 3 else U8)
        for k, name in enumerate(dtype.names)
    ]
    return PointCloud(
        timestamp=_stamp(ns),
        frame_id=frame_id,
        pose=_pose(),
        point_stride=dtype.itemsize,
        fields=fields,
        data=buf.tobytes(),
    )


# ----------------------------------------------------------------------------------------------- writer
def _messages(run: RunLog, robot: "RobotModel") -> Iterable[tuple[str, Any, int]]:
    """``(topic, message, log_time_ns)`` in log-time order."""
    base = robot.base_frame
    t, Q = trajectory_or_home(run, robot)
    stamps = [EPOCH_NS + int(round(float(s) * 1e9)) for s in t]
    t0 = stamps[0]

    # The robot: one entity per link frame, in that frame, following /tf.
    entities = [
        _entity(frame, frame, t0, triangles=[_triangles(v, f, (*ROBOT_RGB, 1.0))])
        for frame, v, f in link_frame_meshes(robot)
    ]
    if run.tool_radius > 0.0:
        tool = _sphere((0.0, 0.0, 0.0), run.tool_radius, _TOOL_RGBA)
        entities.append(_entity("tool", robot.tool_frame, t0, spheres=[tool]))
    yield "/world/robot", SceneUpdate(entities=entities), t0

    yield "/scene/cloud", _point_cloud(run, base, t0), t0
    obstacles = [_obstacle_entity(o, base, t0) for o in run.scene.obstacles]
    yield "/scene/obstacles", SceneUpdate(entities=obstacles), t0
    if run.grid is not None and run.grid_spec is not None:
        centres, values = run.occupied_voxels()
        s = run.grid_spec.voxel_size
        # yellow (barely occupied) to red (certain), more opaque when more certain
        cubes = [
            CubePrimitive(pose=_pose(c), size=_vec((s, s, s)), color=_color((1.0, 1.0 - v, 0.0, 0.35 + 0.5 * v)))
            for c, v in zip(centres, values.astype(np.float64).tolist())
        ]
        yield "/scene/grid", SceneUpdate(entities=[_entity("occupied", base, t0, cubes=cubes)]), t0

    edges = run.tree_edges()
    tree_lines = []
    if len(edges):
        tree_lines.append(_line(LinePrimitive.LINE_LIST, run.tree_positions, _TREE_RGBA, _LINE_THICKNESS / 2, edges))
    yield "/plan/tree", SceneUpdate(entities=[_entity("tree", base, t0, lines=tree_lines)]), t0
    yield "/plan/path", SceneUpdate(entities=[_polyline_entity("path", base, t0, run.path, _PATH_RGBA)]), t0
    smoothed = _polyline_entity("smoothed", base, t0, run.path_smoothed, _SMOOTH_RGBA)
    yield "/plan/smoothed", SceneUpdate(entities=[smoothed]), t0
    for kind, pts, rgba in (
        ("predicted", run.bottlenecks_predicted, _PREDICTED_RGBA),
        ("expert", run.bottlenecks_expert, _EXPERT_RGBA),
    ):
        entity = _spheres_entity(kind, base, t0, pts, _BOTTLENECK_RADIUS, rgba)
        yield f"/plan/bottlenecks/{kind}", SceneUpdate(entities=[entity]), t0
    if run.start is not None or run.goal is not None:
        ends = []
        r = max(run.tool_radius, _BOTTLENECK_RADIUS)
        if run.start is not None:
            ends.append(_entity("start", base, t0, spheres=[_sphere(run.start, r, (0.1, 0.9, 0.1, 0.6))]))
        if run.goal is not None:
            ends.append(_entity("goal", base, t0, spheres=[_sphere(run.goal, r, (0.9, 0.1, 0.1, 0.6))]))
        yield "/plan/endpoints", SceneUpdate(entities=ends), t0

    frames = link_frames(robot)
    poses = link_poses(robot, Q, frames)
    quats = rotation_to_quaternion(poses[:, :, :3, :3])
    names = list(robot.joint_names)
    # each sample's velocity (rad/s) toward the next sample, the piecewise-linear motion the samples describe; the
    # last sample, where the arm stops, and a trajectory of one sample (the home pose) at rest
    V = np.zeros_like(Q)
    if len(Q) > 1:
        V[:-1] = np.diff(Q, axis=0) / np.diff(np.asarray(t, dtype=np.float64))[:, None]
    for i, ns in enumerate(stamps):
        ts = _stamp(ns)
        tfs = [
            FrameTransform(
                timestamp=ts,
                parent_frame_id=base,
                child_frame_id=frame,
                translation=_vec(poses[i, j, :3, 3]),
                rotation=Quaternion(x=float(x), y=float(y), z=float(z), w=float(w)),
            )
            for j, (frame, (x, y, z, w)) in enumerate(zip(frames, quats[i]))
        ]
        yield "/tf", FrameTransforms(transforms=tfs), ns
        joints = [JointState(name=n, position=float(v), velocity=float(w)) for n, v, w in zip(names, Q[i], V[i])]
        yield "/joint_states", JointStates(timestamp=ts, joints=joints), ns


def mcap_bytes(run: RunLog, robot: "RobotModel") -> bytes:
    """The MCAP file :func:`write_mcap` writes, as bytes (deterministic for the same input)."""
    import io

    if run.robot != robot.name:
        raise BrrtInputError(f"run {run.name!r}: logged for robot {run.robot!r}, got robot {robot.name!r}")
    buf = io.BytesIO()
    # mcap's own writer, not mcap_protobuf's, which registers the schema again for every topic (ten copies of
    # foxglove.SceneUpdate): each message type's schema is written once and shared by its topics
    writer = McapWriter(buf, chunk_size=1024 * 1024, compression=CompressionType.ZSTD, enable_crcs=True)
    writer.start(profile="", library=f"{MCAP_LIBRARY} mcap-protobuf-support/{MCAP_PROTOBUF_VERSION}")
    meta = {"name": run.name, "robot": run.robot, "tool_radius": json.dumps(run.tool_radius)}
    meta.update({f"metadata.{k}": json.dumps(v, sort_keys=True) for k, v in sorted(run.metadata.items())})
    writer.add_metadata("brrt.run", meta)
    schemas: dict[str, int] = {}
    channels: dict[str, int] = {}
    seq: dict[str, int] = {}
    for topic, msg, ns in _messages(run, robot):
        if topic not in channels:
            kind = type(msg).DESCRIPTOR.full_name
            if kind not in schemas:
                schemas[kind] = register_schema(writer, type(msg))
            channels[topic] = writer.register_channel(
                topic=topic, message_encoding=MessageEncoding.Protobuf, schema_id=schemas[kind]
            )
        seq[topic] = seq.get(topic, -1) + 1
        writer.add_message(channels[topic], log_time=ns, data=msg.SerializeToString(), publish_time=ns,
                           sequence=seq[topic])  # fmt: skip
    writer.finish()
    return buf.getvalue()


def write_mcap(run: RunLog, robot: "RobotModel", path: PathLike) -> Path:
    """Write the run as one MCAP file at ``path`` (atomically); returns the path."""
    out = Path(path)
    atomic_write_bytes(out, mcap_bytes(run, robot))
    return out
