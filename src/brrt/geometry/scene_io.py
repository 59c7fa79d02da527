"""Scene and point-cloud files.

* Own scene format (``.json``)::

    {"format": "brrt-scene", "version": 1, "name": ..., "metadata": {...},
     "obstacles": [{"name": ..., "type": "box", "size": [x, y, z],
                    "position": [x, y, z], "orientation": [x, y, z, w]}, ...]}

  Per type: box ``size`` (full edge lengths); cylinder and capsule ``radius``, ``height``; sphere ``radius``;
  mesh ``vertices`` ``[[x, y, z], ...]`` and ``faces`` ``[[i, j, k], ...]``. Files are written
  deterministically (sorted keys, Python's shortest round-trip float repr, two-space indent, final newline),
  so the same scene always gives the same bytes, and atomically. The reader is strict: unknown keys are
  errors (a typo such as ``"raduis"`` must not silently become a default).
* MoveIt planning scenes (``.yaml``/``.yml``) as MotionBenchMaker writes them: ``world.collision_objects[]``
  with ``primitives``/``primitive_poses`` and ``meshes``/``mesh_poses``. An object ``pose``, when present,
  is composed with each shape pose (``world_T_shape = pose * shape_pose``, MoveIt >= 1.1.6 semantics; the 100
  ``table_pick`` scenes of the MBM UR5 set rely on it). Unknown keys are ignored; ``planes``, cones and an
  ``operation`` other than ADD (0; a scene diff's REMOVE, APPEND or MOVE) are rejected. A capsule is written as
  one collision object made of a cylinder and two spheres (the same solid), so it reads back as three obstacles
  ``name``, ``name/1``, ``name/2``; boxes, cylinders, spheres and meshes round-trip exactly.
* Point clouds (``.ply``, ``.pcd``): read with open3d (imported lazily), written by a small numpy writer
  (binary little-endian; PLY float64 coordinates, PCD float32; 8-bit colours), byte-deterministic and atomic.

Every malformed input raises :class:`brrt.errors.BrrtInputError` whose message starts with the file path.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any, Callable, Iterator, Optional

import numpy as np
import yaml

from brrt.atomic import atomic_write_bytes
from brrt.errors import BrrtInputError, BrrtTypeError
from brrt.geometry.scene import SHAPE_TYPES, Box, Capsule, Cylinder, Mesh, Obstacle, Pose, Scene, Shape, Sphere

PathLike = str | os.PathLike[str]

FORMAT_NAME = "brrt-scene"
FORMAT_VERSION = 1
SCENE_SUFFIXES = (".json", ".yaml", ".yml")
CLOUD_SUFFIXES = (".ply", ".pcd")

try:  # the C loader is ~10x faster on the 700 MBM scenes
    _YamlLoader: Any = yaml.CSafeLoader
    _YamlDumper: Any = yaml.CSafeDumper
except AttributeError:  # pragma: no cover - PyYAML built without libyaml
    _YamlLoader = yaml.SafeLoader
    _YamlDumper = yaml.SafeDumper


# --------------------------------------------------------------------------------------------------------------
# small helpers


def _atomic_write(path: PathLike, data: bytes) -> None:
    """Atomic write (see :mod:`brrt.atomic`); a missing target folder is bad input, not created."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise BrrtInputError(f"{path}: directory {parent} does not exist")
    atomic_write_bytes(path, data)


def _read_text(path: Path) -> str:
    if not path.exists():
        raise BrrtInputError(f"{path}: file does not exist")
    if not path.is_file():
        raise BrrtInputError(f"{path}: not a regular file")
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise BrrtInputError(f"{path}: cannot read file: {exc}") from exc


def _number(value: Any, where: str) -> float:
    """A finite float from an int/float (or a numeric string, as yaml-cpp may emit ``1e-05``); never a bool."""
    if isinstance(value, bool) or not isinstance(value, (int, float, str)):
        raise BrrtInputError(f"{where}: expected a number, got {value!r}")
    try:
        v = float(value)
    except ValueError as exc:
        raise BrrtInputError(f"{where}: expected a number, got {value!r}") from exc
    if not math.isfinite(v):
        raise BrrtInputError(f"{where}: non-finite value {value!r}")
    return v


def _numbers(value: Any, n: int | None, where: str) -> list[float]:
    if not isinstance(value, (list, tuple)):
        raise BrrtInputError(f"{where}: expected a list of {n if n else 'some'} numbers, got {value!r}")
    if n is not None and len(value) != n:
        raise BrrtInputError(f"{where}: expected {n} numbers, got {len(value)}")
    return [_number(v, f"{where}[{i}]") for i, v in enumerate(value)]


def _mapping(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise BrrtInputError(f"{where}: expected a mapping, got {type(value).__name__}")
    return value


def _sequence(value: Any, where: str) -> list[Any]:
    if not isinstance(value, list):
        raise BrrtInputError(f"{where}: expected a list, got {type(value).__name__}")
    return value


def _get(d: dict[str, Any], key: str, where: str) -> Any:
    if key not in d:
        raise BrrtInputError(f"{where}: missing key {key!r}")
    return d[key]


def _guard(where: str, build: Callable[[], Any]) -> Any:
    """Run a scene-type constructor, prefixing its BrrtInputError with ``where``."""
    try:
        return build()
    except BrrtInputError as exc:
        raise BrrtInputError(f"{where}: {exc}") from exc


def _vertices(value: Any, where: str) -> np.ndarray:
    rows = _sequence(value, where)
    out = np.empty((len(rows), 3))
    for i, row in enumerate(rows):
        if isinstance(row, dict):  # geometry_msgs/Point written as a mapping
            out[i] = [_number(_get(row, k, f"{where}[{i}]"), f"{where}[{i}].{k}") for k in "xyz"]
        else:
            out[i] = _numbers(row, 3, f"{where}[{i}]")
    return out


def _faces(value: Any, where: str) -> np.ndarray:
    rows = _sequence(value, where)
    out = np.empty((len(rows), 3), dtype=np.int64)
    for i, row in enumerate(rows):
        if isinstance(row, dict):  # shape_msgs/MeshTriangle written as a mapping
            row = _get(row, "vertex_indices", f"{where}[{i}]")
        vals = _numbers(row, 3, f"{where}[{i}]")
        if any(v != int(v) for v in vals):
            raise BrrtInputError(f"{where}[{i}]: vertex indices must be integers, got {row!r}")
        out[i] = [int(v) for v in vals]
    return out


# --------------------------------------------------------------------------------------------------------------
# own JSON format

_SHAPE_KEYS: dict[str, tuple[str, ...]] = {
    "box": ("size",),
    "cylinder": ("radius", "height"),
    "capsule": ("radius", "height"),
    "sphere": ("radius",),
    "mesh": ("vertices", "faces"),
}
_OBSTACLE_KEYS = {"name", "type", "position", "orientation"}
_TOP_KEYS = {"format", "version", "name", "metadata", "obstacles"}


def _plain(value: Any, where: str) -> Any:
    """Metadata to JSON-able plain Python: numpy arrays/scalars to lists/numbers, tuples to lists."""
    if isinstance(value, np.ndarray):
        return _plain(value.tolist(), where)
    if isinstance(value, np.generic):
        return _plain(value.item(), where)
    if isinstance(value, bool) or value is None or isinstance(value, (int, str)):
        return value
    if isinstance(value, float):
        if not math.isfinite(value):
            raise BrrtInputError(f"{where}: non-finite value {value!r}")
        return value
    if isinstance(value, os.PathLike):
        return os.fspath(value)
    if isinstance(value, dict):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise BrrtInputError(f"{where}: keys must be strings, got {k!r}")
            out[k] = _plain(v, f"{where}.{k}")
        return out
    if isinstance(value, (list, tuple)):
        return [_plain(v, f"{where}[{i}]") for i, v in enumerate(value)]
    raise BrrtInputError(f"{where}: cannot store a {type(value).__name__} in a scene file")


def _shape_fields(shape: Shape) -> dict[str, Any]:
    if isinstance(shape, Box):
        return {"size": list(shape.size)}
    if isinstance(shape, (Cylinder, Capsule)):
        return {"radius": shape.radius, "height": shape.height}
    if isinstance(shape, Sphere):
        return {"radius": shape.radius}
    if isinstance(shape, Mesh):
        return {"vertices": shape.vertices.tolist(), "faces": shape.faces.tolist()}
    raise BrrtInputError(f"unsupported shape {type(shape).__name__}")


def scene_to_dict(scene: Scene) -> dict[str, Any]:
    """The own-format document for ``scene`` (plain lists, floats and strings)."""
    obstacles = []
    for o in scene.obstacles:
        entry = {"name": o.name, "type": o.shape.type, **_shape_fields(o.shape)}
        entry["position"] = list(o.pose.position)
        entry["orientation"] = list(o.pose.orientation)
        obstacles.append(entry)
    return {
        "format": FORMAT_NAME,
        "version": FORMAT_VERSION,
        "name": scene.name,
        "metadata": _plain(dict(scene.metadata), "metadata"),
        "obstacles": obstacles,
    }


def scene_to_json(scene: Scene) -> str:
    """Deterministic JSON text (sorted keys, shortest round-trip floats, trailing newline)."""
    try:
        text = json.dumps(scene_to_dict(scene), sort_keys=True, indent=2, allow_nan=False, ensure_ascii=False)
    except ValueError as exc:  # pragma: no cover - _plain already rejects non-finite values
        raise BrrtInputError(f"scene {scene.name!r}: {exc}") from exc
    return text + "\n"


def _shape_from_json(kind: str, entry: dict[str, Any], where: str) -> Shape:
    if kind == "box":
        size = tuple(_numbers(_get(entry, "size", where), 3, f"{where}.size"))  # its own messages, not _guard's
        return _guard(where, lambda: Box(size))
    if kind in ("cylinder", "capsule"):
        r = _number(_get(entry, "radius", where), f"{where}.radius")
        h = _number(_get(entry, "height", where), f"{where}.height")
        return _guard(where, lambda: SHAPE_TYPES[kind](r, h))
    if kind == "sphere":
        r = _number(_get(entry, "radius", where), f"{where}.radius")
        return _guard(where, lambda: Sphere(r))
    v = _vertices(_get(entry, "vertices", where), f"{where}.vertices")
    f = _faces(_get(entry, "faces", where), f"{where}.faces")
    return _guard(where, lambda: Mesh(v, f))


def scene_from_dict(doc: Any, source: str = "<scene>") -> Scene:
    """Parse an own-format document; error messages start with ``source``."""
    doc = _mapping(doc, source)
    unknown = sorted(set(doc) - _TOP_KEYS)
    if unknown:
        raise BrrtInputError(f"{source}: unknown top-level keys {unknown}")
    if doc.get("format") != FORMAT_NAME:
        raise BrrtInputError(f"{source}: key 'format' must be {FORMAT_NAME!r}, got {doc.get('format')!r}")
    if doc.get("version") != FORMAT_VERSION:
        raise BrrtInputError(f"{source}: unsupported 'version' {doc.get('version')!r} (expected {FORMAT_VERSION})")
    name = doc.get("name", "scene")
    if not isinstance(name, str):
        raise BrrtInputError(f"{source}: key 'name' must be a string, got {name!r}")
    metadata = _mapping(doc.get("metadata", {}), f"{source}: metadata")
    obstacles = []
    for i, entry in enumerate(_sequence(_get(doc, "obstacles", source), f"{source}: obstacles")):
        where = f"{source}: obstacles[{i}]"
        entry = _mapping(entry, where)
        oname = _get(entry, "name", where)
        if not isinstance(oname, str) or not oname:
            raise BrrtInputError(f"{where}: 'name' must be a non-empty string, got {oname!r}")
        where = f"{source}: obstacle {oname!r}"
        kind = _get(entry, "type", where)
        if kind not in _SHAPE_KEYS:
            raise BrrtInputError(f"{where}: unknown type {kind!r} (expected one of {sorted(_SHAPE_KEYS)})")
        unknown = sorted(set(entry) - _OBSTACLE_KEYS - set(_SHAPE_KEYS[kind]))
        if unknown:
            raise BrrtInputError(f"{where}: unknown keys {unknown} for a {kind}")
        shape = _shape_from_json(kind, entry, where)
        position = _numbers(entry.get("position", [0.0, 0.0, 0.0]), 3, f"{where}.position")
        orientation = _numbers(entry.get("orientation", [0.0, 0.0, 0.0, 1.0]), 4, f"{where}.orientation")
        pose = _guard(where, lambda: Pose(tuple(position), tuple(orientation)))
        obstacles.append(Obstacle(oname, shape, pose))
    return _guard(source, lambda: Scene(tuple(obstacles), name=name, metadata=dict(metadata)))


def _read_own_scene(path: Path) -> Scene:
    text = _read_text(path)
    try:
        doc = json.loads(text, parse_constant=_Constant)
    except json.JSONDecodeError as exc:
        raise BrrtInputError(f"{path}: JSON syntax error: {exc}") from exc
    where = _first_constant(doc)
    if where is not None:
        key, name = where
        raise BrrtInputError(f"{path}: {key}: non-finite number {name} is not allowed")
    return scene_from_dict(doc, str(path))


class _Constant(str):
    """JSON's ``NaN``/``Infinity``/``-Infinity`` as read, so the reader can name where it stands."""


def _first_constant(doc: Any, key: str = "") -> Optional[tuple[str, str]]:
    """``(key path, constant)`` of the first non-finite JSON constant in ``doc`` (``obstacles[2].size[0]``)."""
    if isinstance(doc, _Constant):
        return key or "(top level)", str(doc)
    if isinstance(doc, dict):
        items: Any = ((f"{key}.{k}" if key else str(k), v) for k, v in doc.items())
    elif isinstance(doc, list):
        items = ((f"{key}[{i}]", v) for i, v in enumerate(doc))
    else:
        return None
    for k, v in items:
        hit = _first_constant(v, k)
        if hit is not None:
            return hit
    return None


# --------------------------------------------------------------------------------------------------------------
# MoveIt planning scenes (MotionBenchMaker YAML)

# shape_msgs/SolidPrimitive type constants.
_PRIMITIVE_IDS = {1: "box", 2: "sphere", 3: "cylinder", 4: "cone"}
_PRIMITIVE_DIMS = {"box": 3, "sphere": 1, "cylinder": 2}


def _load_yaml(path: Path) -> Any:
    text = _read_text(path)
    try:
        return yaml.load(text, Loader=_YamlLoader)
    except yaml.YAMLError as exc:
        msg = " ".join(str(exc).split())
        raise BrrtInputError(f"{path}: YAML syntax error: {msg}") from exc


def _moveit_pose(value: Any, where: str) -> Pose:
    """geometry_msgs/Pose with ``position``/``orientation`` as lists or as ``{x, y, z(, w)}`` mappings."""
    value = _mapping(value, where)
    out = []
    for key, axes in (("position", "xyz"), ("orientation", "xyzw")):
        item = _get(value, key, where)
        if isinstance(item, dict):
            out.append([_number(_get(item, a, f"{where}.{key}"), f"{where}.{key}.{a}") for a in axes])
        else:
            out.append(_numbers(item, len(axes), f"{where}.{key}"))
    return _guard(where, lambda: Pose(tuple(out[0]), tuple(out[1])))


def _compose(a: Pose, b: Pose) -> Pose:
    if a == Pose():
        return b
    return Pose.from_matrix(a.matrix @ b.matrix)


def _primitive(value: Any, where: str) -> Shape:
    value = _mapping(value, where)
    kind = _get(value, "type", where)
    if isinstance(kind, int) and not isinstance(kind, bool):
        kind = _PRIMITIVE_IDS.get(kind, kind)
    if isinstance(kind, str):
        kind = kind.lower()
    else:
        raise BrrtInputError(f"{where}: unknown primitive type {kind!r} (expected box, cylinder or sphere)")
    if kind == "cone":
        raise BrrtInputError(f"{where}: cone primitives are not supported (no cone shape in brrt scenes)")
    if kind not in _PRIMITIVE_DIMS:
        raise BrrtInputError(f"{where}: unknown primitive type {kind!r} (expected box, cylinder or sphere)")
    dims = _numbers(_get(value, "dimensions", where), _PRIMITIVE_DIMS[kind], f"{where}.dimensions")
    if kind == "box":
        return _guard(where, lambda: Box(tuple(dims)))
    if kind == "sphere":
        return _guard(where, lambda: Sphere(dims[0]))
    return _guard(where, lambda: Cylinder(radius=dims[1], height=dims[0]))  # [height, radius]


def _paired(obj: dict[str, Any], shapes_key: str, poses_key: str, where: str) -> Iterator[tuple[Any, Any, str]]:
    shapes = obj.get(shapes_key)
    if shapes is None:
        return
    shapes = _sequence(shapes, f"{where}.{shapes_key}")
    poses = _sequence(_get(obj, poses_key, where), f"{where}.{poses_key}")
    if len(poses) != len(shapes):
        raise BrrtInputError(f"{where}: {len(shapes)} {shapes_key} but {len(poses)} {poses_key}")
    for i, (s, p) in enumerate(zip(shapes, poses)):
        yield s, p, f"{where}.{shapes_key}[{i}]"


def moveit_scene_from_dict(doc: Any, source: str = "<moveit scene>", default_name: str = "scene") -> Scene:
    """Parse a MoveIt planning-scene document; error messages start with ``source``."""
    if doc is None:  # YAML reads an empty file (or one of comments only) as null
        raise BrrtInputError(f"{source}: empty (expected a MoveIt planning scene with a 'world' mapping)")
    doc = _mapping(doc, source)
    world = _mapping(_get(doc, "world", source), f"{source}: world")
    objects = world.get("collision_objects") or []
    objects = _sequence(objects, f"{source}: world.collision_objects")
    obstacles: list[Obstacle] = []
    for i, obj in enumerate(objects):
        where = f"{source}: collision_objects[{i}]"
        obj = _mapping(obj, where)
        oid = _get(obj, "id", where)
        if not isinstance(oid, (str, int)) or isinstance(oid, bool) or str(oid) == "":
            raise BrrtInputError(f"{where}: 'id' must be a non-empty string, got {oid!r}")
        oid = str(oid)
        where = f"{source}: object {oid!r}"
        if obj.get("planes"):
            raise BrrtInputError(f"{where}: planes are not supported")
        op = obj.get("operation")  # moveit_msgs/CollisionObject's byte, or its name (robowflex: any case)
        if op is not None and (isinstance(op, bool) or str(op).strip().upper() not in ("0", "ADD")):
            raise BrrtInputError(f"{where}: operation {op!r} is not ADD (0): brrt reads whole scenes, whose "
                                 "objects are added, not a diff that removes (1), appends to (2) or moves (3) "
                                 "them")  # fmt: skip
        pose = _moveit_pose(obj["pose"], f"{where}.pose") if obj.get("pose") is not None else Pose()
        shapes: list[tuple[Shape, Pose]] = []
        for s, p, w in _paired(obj, "primitives", "primitive_poses", where):
            shapes.append((_primitive(s, w), _moveit_pose(p, f"{w} pose")))
        for s, p, w in _paired(obj, "meshes", "mesh_poses", where):
            s = _mapping(s, w)
            if "resource" in s and "vertices" not in s:
                raise BrrtInputError(f"{w}: mesh resources ({s['resource']!r}) are not supported, inline vertices")
            v = _vertices(_get(s, "vertices", w), f"{w}.vertices")
            f = _faces(_get(s, "triangles", w), f"{w}.triangles")
            shapes.append((_guard(w, lambda: Mesh(v, f)), _moveit_pose(p, f"{w} pose")))
        if not shapes:
            raise BrrtInputError(f"{where}: no primitives or meshes")
        for k, (shape, local) in enumerate(shapes):
            name = oid if k == 0 else f"{oid}/{k}"
            obstacles.append(Obstacle(name, shape, _guard(where, lambda: _compose(pose, local))))
    name = doc.get("name")
    if not isinstance(name, str) or not name:
        name = default_name
    metadata: dict[str, Any] = {"source_format": "moveit"}
    if isinstance(doc.get("robot_model_name"), str):
        metadata["robot_model_name"] = doc["robot_model_name"]
    return _guard(source, lambda: Scene(tuple(obstacles), name=name, metadata=metadata))


def read_moveit_scene(path: PathLike) -> Scene:
    """Read a MoveIt planning-scene YAML (MotionBenchMaker ``sceneNNNN.yaml``) in the base (``world``) frame.

    An object with several shapes becomes obstacles ``id``, ``id/1``, ``id/2``, ... (primitives first, then
    meshes). The scene is named after the file's ``name`` or, when that is empty, the file stem.
    """
    path = Path(path)
    return moveit_scene_from_dict(_load_yaml(path), str(path), default_name=path.stem)


def _flow_pose(pose: Pose) -> dict[str, Any]:
    return {"position": list(pose.position), "orientation": list(pose.orientation)}


def scene_to_moveit_dict(scene: Scene) -> dict[str, Any]:
    """The MoveIt planning-scene document for ``scene`` (object poses identity, shape poses in ``world``)."""
    objects = []
    for o in scene.obstacles:
        obj: dict[str, Any] = {"id": o.name, "pose": _flow_pose(Pose())}
        s = o.shape
        if isinstance(s, Mesh):
            obj["meshes"] = [{"vertices": s.vertices.tolist(), "triangles": s.faces.tolist()}]
            obj["mesh_poses"] = [_flow_pose(o.pose)]
        elif isinstance(s, Capsule):
            r = o.pose.rotation
            p = np.asarray(o.pose.position)
            caps = [Pose(tuple(p + r[:, 2] * sign * 0.5 * s.height), o.pose.orientation) for sign in (1, -1)]
            obj["primitives"] = [
                {"type": "cylinder", "dimensions": [s.height, s.radius]},
                {"type": "sphere", "dimensions": [s.radius]},
                {"type": "sphere", "dimensions": [s.radius]},
            ]
            obj["primitive_poses"] = [_flow_pose(o.pose)] + [_flow_pose(c) for c in caps]
        else:
            if isinstance(s, Box):
                prim = {"type": "box", "dimensions": list(s.size)}
            elif isinstance(s, Cylinder):
                prim = {"type": "cylinder", "dimensions": [s.height, s.radius]}
            elif isinstance(s, Sphere):
                prim = {"type": "sphere", "dimensions": [s.radius]}
            else:  # pragma: no cover
                raise BrrtInputError(f"obstacle {o.name!r}: unsupported shape {type(s).__name__}")
            obj["primitives"] = [prim]
            obj["primitive_poses"] = [_flow_pose(o.pose)]
        objects.append(obj)
    return {"name": scene.name, "world": {"collision_objects": objects}}


def write_moveit_scene(scene: Scene, path: PathLike) -> None:
    """Write ``scene`` as a MoveIt planning-scene YAML (atomic, deterministic).

    Boxes, cylinders, spheres and meshes (as ``meshes`` with ``vertices``/``triangles``) round-trip exactly
    through :func:`read_moveit_scene`; a capsule becomes a cylinder plus two spheres in one collision object,
    which reads back as three obstacles. Metadata is not written.
    """
    text = yaml.dump(
        scene_to_moveit_dict(scene), Dumper=_YamlDumper, sort_keys=False, default_flow_style=None, width=120
    )
    _atomic_write(path, text.encode("utf-8"))


def read_moveit_request(path: PathLike, n_joints: int = 6) -> dict[str, Any]:
    """Read a MoveIt motion-plan request (MotionBenchMaker ``requestNNNN.yaml``).

    Returns ``{"start_joints": (n,) float64, "goal_joints": (n,) float64, "joint_names": [n names]}`` for the
    first ``n_joints`` joints of ``start_state.joint_state`` (the arm); the goal is taken from
    ``goal_constraints[0].joint_constraints`` matched by joint name.
    """
    path = Path(path)
    source = str(path)
    doc = _mapping(_load_yaml(path), source)
    start = _mapping(_get(doc, "start_state", source), f"{source}: start_state")
    js = _mapping(_get(start, "joint_state", f"{source}: start_state"), f"{source}: start_state.joint_state")
    where = f"{source}: start_state.joint_state"
    names = _sequence(_get(js, "name", where), f"{where}.name")
    positions = _numbers(_get(js, "position", where), len(names), f"{where}.position")
    if len(names) < n_joints:
        raise BrrtInputError(f"{where}: expected at least {n_joints} joints, got {len(names)}")
    if not all(isinstance(n, str) for n in names):
        raise BrrtInputError(f"{where}.name: joint names must be strings")
    arm = [str(n) for n in names[:n_joints]]
    goals = _sequence(_get(doc, "goal_constraints", source), f"{source}: goal_constraints")
    if not goals:
        raise BrrtInputError(f"{source}: goal_constraints is empty")
    where = f"{source}: goal_constraints[0]"
    constraints = _sequence(_get(_mapping(goals[0], where), "joint_constraints", where), f"{where}.joint_constraints")
    goal: dict[str, float] = {}
    for i, c in enumerate(constraints):
        w = f"{where}.joint_constraints[{i}]"
        c = _mapping(c, w)
        jname = _get(c, "joint_name", w)
        goal[str(jname)] = _number(_get(c, "position", w), f"{w}.position")
    missing = [n for n in arm if n not in goal]
    if missing:
        raise BrrtInputError(f"{where}: no joint constraint for {missing}")
    return {
        "start_joints": np.array(positions[:n_joints], dtype=np.float64),
        "goal_joints": np.array([goal[n] for n in arm], dtype=np.float64),
        "joint_names": arm,
    }


# --------------------------------------------------------------------------------------------------------------
# dispatch


def load_scene(path: PathLike) -> Scene:
    """Read a scene: ``.json`` (own format) or ``.yaml``/``.yml`` (MoveIt planning scene)."""
    path = Path(path)
    if path.is_dir():
        raise BrrtInputError(f"{path}: is a folder, not a scene file (.json, .yaml or .yml)")
    suffix = path.suffix.lower()
    if suffix == ".json":
        return _read_own_scene(path)
    if suffix in (".yaml", ".yml"):
        return read_moveit_scene(path)
    raise BrrtInputError(f"{path}: unknown scene file type {path.suffix!r} (expected .json, .yaml or .yml)")


def save_scene(scene: Scene, path: PathLike) -> None:
    """Write a scene atomically: ``.json`` in the own format (byte-deterministic), ``.yaml``/``.yml`` as MoveIt."""
    path = Path(path)
    if not isinstance(scene, Scene):
        raise BrrtTypeError(f"{path}: save_scene writes a Scene, got {type(scene).__name__}")
    suffix = path.suffix.lower()
    if suffix == ".json":
        _atomic_write(path, _guard(str(path), lambda: scene_to_json(scene)).encode("utf-8"))
    elif suffix in (".yaml", ".yml"):
        write_moveit_scene(scene, path)
    else:
        raise BrrtInputError(f"{path}: unknown scene file type {path.suffix!r} (expected .json, .yaml or .yml)")


# --------------------------------------------------------------------------------------------------------------
# point clouds


def _check_cloud(path: PathLike, points: Any, colors: Any) -> tuple[np.ndarray, np.ndarray | None]:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise BrrtInputError(f"{path}: points must be an (N, 3) array, got shape {p.shape}")
    if len(p) == 0:
        raise BrrtInputError(f"{path}: empty point cloud")
    if not np.all(np.isfinite(p)):
        raise BrrtInputError(f"{path}: non-finite point coordinates")
    if colors is None:
        return p, None
    c = np.asarray(colors, dtype=np.float64)
    if c.shape != p.shape:
        raise BrrtInputError(f"{path}: colors must have shape {p.shape}, got {c.shape}")
    if not np.all(np.isfinite(c)) or c.min() < 0.0 or c.max() > 1.0:
        raise BrrtInputError(f"{path}: colors must be finite and in [0, 1]")
    return p, c


def _color_bytes(colors: np.ndarray) -> np.ndarray:
    return np.round(colors * 255.0).astype(np.uint8)


def _ply_bytes(points: np.ndarray, colors: np.ndarray | None) -> bytes:
    header = ["ply", "format binary_little_endian 1.0", "comment written by brrt", f"element vertex {len(points)}"]
    header += [f"property double {a}" for a in "xyz"]
    fields: list[tuple[str, str]] = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    if colors is not None:
        header += [f"property uchar {a}" for a in ("red", "green", "blue")]
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    header.append("end_header")
    rec = np.empty(len(points), dtype=np.dtype(fields))
    rec["x"], rec["y"], rec["z"] = points.T
    if colors is not None:
        c = _color_bytes(colors)
        rec["red"], rec["green"], rec["blue"] = c.T
    return ("\n".join(header) + "\n").encode("ascii") + rec.tobytes()


def _pcd_bytes(path: Path, points: np.ndarray, colors: np.ndarray | None) -> bytes:
    # float32 coordinates: PCL's convention, and open3d 0.20 silently reads 8-byte PCD fields as zeros.
    # Colour is PCL's packed ``rgb`` (0x00RRGGBB stored in a float32 field).
    n = len(points)
    names, sizes, types = ["x", "y", "z"], ["4", "4", "4"], ["F", "F", "F"]
    fields: list[tuple[str, str]] = [("x", "<f4"), ("y", "<f4"), ("z", "<f4")]
    if colors is not None:
        names.append("rgb")
        sizes.append("4")
        types.append("F")
        fields.append(("rgb", "<u4"))
    header = [
        "# .PCD v0.7 - Point Cloud Data file format",
        "VERSION 0.7",
        f"FIELDS {' '.join(names)}",
        f"SIZE {' '.join(sizes)}",
        f"TYPE {' '.join(types)}",
        f"COUNT {' '.join('1' for _ in names)}",
        f"WIDTH {n}",
        "HEIGHT 1",
        "VIEWPOINT 0 0 0 1 0 0 0",
        f"POINTS {n}",
        "DATA binary",
    ]
    p32 = points.astype(np.float32)
    if not np.all(np.isfinite(p32)):
        raise BrrtInputError(f"{path}: point coordinates overflow float32")
    rec = np.empty(n, dtype=np.dtype(fields))
    rec["x"], rec["y"], rec["z"] = p32.T
    if colors is not None:
        c = _color_bytes(colors).astype(np.uint32)
        rec["rgb"] = (c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]
    return ("\n".join(header) + "\n").encode("ascii") + rec.tobytes()


_PLY_SIZES = {
    **dict.fromkeys(("char", "int8", "uchar", "uint8"), 1),
    **dict.fromkeys(("short", "int16", "ushort", "uint16"), 2),
    **dict.fromkeys(("int", "int32", "uint", "uint32", "float", "float32"), 4),
    **dict.fromkeys(("double", "float64"), 8),
}


def _check_ascii_rows(path: Path, data: bytes, n_rows: int, n_values: int, what: str, exact: bool,
                      names: list[str] | None = None) -> None:
    """The first ``n_rows`` non-empty lines of ``data`` hold ``n_values`` numbers each: open3d reads a short or
    garbled ASCII body as zeros or uninitialised memory, with only a warning. ``exact``: there are no other lines
    (open3d drops rows past the header's count without a word; a PLY with more elements has their rows after).
    ``names`` (a PLY's vertex properties): none may be infinite, as RPly stops at an infinite value in any property
    and open3d reads the rest of the cloud as zeros (a ``nan`` reads as it is: a NaN normal is PCL's habit, a NaN
    coordinate is refused after reading)."""
    lines = [ln for ln in data.split(b"\n") if ln.strip()]
    if len(lines) < n_rows or (exact and len(lines) > n_rows):
        raise BrrtInputError(f"{path}: {what}: the header declares {n_rows} points, the file holds {len(lines)} rows")
    for i, ln in enumerate(lines[:n_rows]):
        tokens = ln.split()
        if len(tokens) != n_values:
            raise BrrtInputError(f"{path}: {what}: point {i} has {len(tokens)} values, the header declares {n_values}")
    try:
        values = np.array(b" ".join(lines[:n_rows]).split(), dtype=np.float64)
    except ValueError as exc:
        raise BrrtInputError(f"{path}: {what}: a value is not a number ({exc})") from None
    if names is not None and np.isinf(values).any():
        k = int(np.flatnonzero(np.isinf(values))[0])
        prop = names[k % n_values] if k % n_values < len(names) else f"value {k % n_values}"
        raise BrrtInputError(f"{path}: {what}: point {k // n_values} property {prop!r} is infinite (open3d's reader "
                             "stops there and reads the rest of the cloud as zeros)")  # fmt: skip


_HEADER_BYTES = 65536  # where a cloud's header must end
_PLY_LINE_BYTES = 1000  # open3d's PLY reader (RPly) aborts the process on a header line of about 1030 bytes


def _head(path: Path) -> bytes:
    """The file's first ``_HEADER_BYTES``, and the rest of the line they end in."""
    with path.open("rb") as fh:
        return fh.read(_HEADER_BYTES) + fh.readline()


def _ply_header_check(path: Path) -> None:
    """Catch truncated binary PLY files and short or garbled ASCII ones, which open3d reads as garbage points with
    only a warning. Reads the header only, and the body only of an ASCII file (a binary one needs its size)."""
    raw, size = _head(path), path.stat().st_size
    if not raw.startswith(b"ply"):
        raise BrrtInputError(f"{path}: not a PLY file (missing 'ply' magic)")
    end = raw.find(b"end_header", 0, _HEADER_BYTES)
    if end < 0:
        raise BrrtInputError(f"{path}: PLY header has no end_header")
    data_start = raw.index(b"\n", end) + 1 if b"\n" in raw[end:] else size
    fmt = ""
    elements: list[list] = []  # [name, count, record bytes, n properties, scalar only, property names]
    for i, line in enumerate(raw[:end].decode("ascii", errors="replace").splitlines()):
        if len(line) > _PLY_LINE_BYTES:
            raise BrrtInputError(f"{path}: PLY header line {i + 1} is {len(line)} bytes long, over the "
                                 f"{_PLY_LINE_BYTES} that open3d's reader takes (it overflows its line buffer)")
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "format" and len(parts) > 1:
            fmt = parts[1]
        elif parts[0] == "element" and len(parts) == 3:
            try:
                elements.append([parts[1], int(parts[2]), 0, 0, True, []])
            except ValueError as exc:
                raise BrrtInputError(f"{path}: bad PLY element line {line!r}") from exc
        elif parts[0] == "property" and len(parts) >= 3 and elements:
            el = elements[-1]
            el[3] += 1
            el[5].append(parts[-1])
            if parts[1] == "list" or parts[1] not in _PLY_SIZES:
                el[4] = False
            else:
                el[2] += _PLY_SIZES[parts[1]]
    vertex = next((el for el in elements if el[0] == "vertex"), None)
    if vertex is not None:  # open3d reads a missing coordinate as uninitialised memory
        for axis in "xyz":
            if axis not in vertex[5]:
                raise BrrtInputError(f"{path}: PLY vertex element has no {axis!r} property")
    if fmt.startswith("binary") and all(el[4] for el in elements):
        expected = sum(el[1] * el[2] for el in elements)
        if size - data_start < expected:
            raise BrrtInputError(f"{path}: truncated PLY file ({size - data_start} data bytes, header needs "
                                 f"{expected})")  # fmt: skip
    elif fmt == "ascii" and elements and elements[0][0] == "vertex" and elements[0][4]:
        _check_ascii_rows(path, path.read_bytes()[data_start:], elements[0][1], elements[0][3], "ASCII PLY",
                          exact=len(elements) == 1, names=elements[0][5])  # fmt: skip


def _pcd_header_check(path: Path) -> None:
    """Reject PCD files whose x/y/z fields open3d would silently misread (8-byte or non-float fields), and
    truncated, short or garbled bodies, which it reads as garbage points with only a warning. Reads the header
    only, and the body only of an ASCII file (a binary one needs its size)."""
    raw, size = _head(path), path.stat().st_size
    lines: dict[str, list[str]] = {}
    data_start = size
    pos = 0
    while pos < len(raw):
        nl = raw.find(b"\n", pos)
        nl = len(raw) if nl < 0 else nl
        parts = raw[pos:nl].decode("ascii", errors="replace").split()
        pos = nl + 1
        if parts and parts[0].isupper():
            lines.setdefault(parts[0], parts[1:])
        if parts and parts[0] == "DATA":
            data_start = pos
            break
    if "FIELDS" not in lines or "DATA" not in lines:
        raise BrrtInputError(f"{path}: not a PCD file (no FIELDS/DATA header)")
    fields = lines["FIELDS"]
    sizes = lines.get("SIZE", [])
    types = lines.get("TYPE", [])
    for axis in "xyz":
        if axis not in fields:
            raise BrrtInputError(f"{path}: PCD has no {axis!r} field")
        i = fields.index(axis)
        if i >= len(sizes) or i >= len(types) or sizes[i] != "4" or types[i] != "F":
            raise BrrtInputError(
                f"{path}: PCD field {axis!r} must be a 4-byte float (SIZE 4 TYPE F) to be read reliably, "
                f"got SIZE {sizes[i] if i < len(sizes) else '?'} TYPE {types[i] if i < len(types) else '?'}"
            )
    try:
        counts = [int(c) for c in lines.get("COUNT", ["1"] * len(fields))]
        byte_sizes = [int(b) for b in sizes]
        if "POINTS" in lines:
            n = int(lines["POINTS"][0])
        else:
            n = int(lines.get("WIDTH", ["0"])[0]) * int(lines.get("HEIGHT", ["1"])[0])
    except (ValueError, IndexError) as exc:
        raise BrrtInputError(f"{path}: bad PCD header ({exc})") from None
    if len(counts) != len(fields) or len(byte_sizes) != len(fields) or n < 0:
        raise BrrtInputError(f"{path}: bad PCD header (FIELDS, SIZE and COUNT differ in length)")
    kind = lines["DATA"][0] if lines["DATA"] else ""
    if kind == "ascii":
        _check_ascii_rows(path, path.read_bytes()[data_start:], n, sum(counts), "ASCII PCD", exact=True)
    elif kind == "binary":
        expected = n * sum(c * b for c, b in zip(counts, byte_sizes))
        if size - data_start < expected:
            raise BrrtInputError(f"{path}: truncated PCD file ({size - data_start} data bytes, header needs "
                                 f"{expected})")  # fmt: skip


def write_point_cloud(path: PathLike, points: Any, colors: Any = None) -> None:
    """Write an (N, 3) cloud (and optional (N, 3) colours in [0, 1]) as binary ``.ply`` or ``.pcd``, atomically.

    PLY stores coordinates as float64 (exact round trip); PCD as float32 (PCL's convention; open3d cannot read
    8-byte PCD fields). Colours are stored as 8-bit channels (rounded to k/255).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in CLOUD_SUFFIXES:
        raise BrrtInputError(f"{path}: unknown point-cloud file type {path.suffix!r} (expected .ply or .pcd)")
    p, c = _check_cloud(path, points, colors)
    data = _ply_bytes(p, c) if suffix == ".ply" else _pcd_bytes(path, p, c)
    _atomic_write(path, data)


def read_point_cloud(path: PathLike) -> tuple[np.ndarray, np.ndarray | None]:
    """Read a ``.ply`` or ``.pcd`` cloud: ``(points (N, 3) float64, colors (N, 3) float64 in [0, 1] or None)``."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in CLOUD_SUFFIXES:
        raise BrrtInputError(f"{path}: unknown point-cloud file type {path.suffix!r} (expected .ply or .pcd)")
    if not path.exists():
        raise BrrtInputError(f"{path}: file does not exist")
    if not path.is_file():
        raise BrrtInputError(f"{path}: not a regular file")
    if suffix == ".ply":
        _ply_header_check(path)
    else:
        _pcd_header_check(path)
    import open3d as o3d  # lazy: the planning CLI must start without it

    try:
        # our own checks give clearer messages than open3d's warnings, so keep those quiet
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            cloud = o3d.io.read_point_cloud(str(path), format=suffix[1:], remove_nan_points=False,
                                            remove_infinite_points=False, print_progress=False)  # fmt: skip
    except (RuntimeError, ValueError, OSError) as exc:
        raise BrrtInputError(f"{path}: cannot read point cloud: {exc}") from exc
    points = np.asarray(cloud.points, dtype=np.float64).reshape(-1, 3).copy()
    if len(points) == 0:
        raise BrrtInputError(f"{path}: empty or unreadable point cloud")
    if not np.all(np.isfinite(points)):
        raise BrrtInputError(f"{path}: non-finite point coordinates")
    colors = None
    if cloud.has_colors():
        colors = np.asarray(cloud.colors, dtype=np.float64).reshape(-1, 3).copy()
        if colors.shape != points.shape or not np.all(np.isfinite(colors)):
            raise BrrtInputError(f"{path}: malformed colours")
        colors = np.clip(colors, 0.0, 1.0)
    return points, colors
