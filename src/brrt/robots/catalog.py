"""Robots by name ("ur5", "abb_irb1410") or from any URDF file: ``load_robot(name_or_path) -> RobotModel``.

Models are cached (one shared, read-mostly instance per robot name or resolved URDF path and modification time).

* ``ur5``: example-robot-data's UR5 (``ur5_robot.urdf`` with its STL collision meshes and ``ur5.srdf``
  collision-pair exclusions), loaded through ``example_robot_data.load("ur5")``.
* ``abb_irb1410``: the primitive-shape URDF shipped in ``brrt/robots/urdf/abb_irb1410.urdf`` (see its header
  for the product-specification values).
* a URDF path: ``package://`` mesh URIs are resolved against the file's folder, its ancestors and
  ``ROS_PACKAGE_PATH``; ``continuous`` joints become revolute joints limited to +-2 pi; the tool frame is
  ``tool0`` when present, else the last frame of the model.
"""

from __future__ import annotations

import contextlib
import functools
import math
import os
import sys
import tempfile
import xml.etree.ElementTree as ET
from importlib import resources
from pathlib import Path

import numpy as np
import pinocchio as pin

from brrt.errors import BrrtInputError
from brrt.robots.model import RobotModel

# Elbow-up, non-singular home configurations with tool0 in front of the robot (base +x) at
# DEFAULT_TOOL_ROTATION (tool z axis horizontal along +x).
# UR5: tool0 at about (0.34, 0.11, 0.40); shoulder lifted 108 deg, elbow bent 108 deg, wrist 2 at 90 deg.
_UR5_HOME = (0.0, -1.8849555921538759, 1.8849555921538759, 0.0, 1.5707963267948966, -1.5707963267948966)
# ABB IRB 1410: upper arm vertical, forearm 0.5 rad below horizontal, wrist 5 bent back up by 0.5 rad;
# tool0 at about (0.925, 0, 0.835).
_ABB_HOME = (0.0, 0.0, 0.5, 0.0, -0.5, 0.0)


def _load_ur5() -> RobotModel:
    """The UR5 of example-robot-data, located by its loader (``UR5Loader``), built with collision geometry only.

    ``example_robot_data.load("ur5")`` also loads the visual meshes (0.8 s of the 1 s it takes); planning,
    sensing and logging use the collision meshes, so they are all that is built. The SRDF's disabled collision
    pairs are applied as the loader does.
    """
    try:
        from example_robot_data.robots_loader import UR5Loader, getModelPath
    except ImportError as exc:  # a declared dependency: fail loudly
        raise BrrtInputError("robot 'ur5' needs the example-robot-data-loaders package") from exc
    rel = os.path.join(UR5Loader.path, UR5Loader.urdf_subpath, UR5Loader.urdf_filename)
    root = getModelPath(rel)
    urdf = os.path.join(root, rel)
    model = pin.buildModelFromUrdf(urdf)
    collision = pin.buildGeomFromUrdf(model, urdf, pin.COLLISION, package_dirs=[os.path.join(root, "../..")])
    collision.addAllCollisionPairs()
    srdf = os.path.join(root, UR5Loader.path, UR5Loader.srdf_subpath, UR5Loader.srdf_filename)
    pin.removeCollisionPairs(model, collision, srdf)
    return RobotModel(
        "ur5",
        model,
        collision,
        tool_frame="tool0",
        base_frame="base_link",
        q_home=np.array(_UR5_HOME),
        source="ur5",
    )


def _load_abb_irb1410() -> RobotModel:
    ref = resources.files("brrt.robots") / "urdf" / "abb_irb1410.urdf"
    with resources.as_file(ref) as path:
        return _robot_from_urdf(Path(path), name="abb_irb1410", q_home=np.array(_ABB_HOME), source="abb_irb1410")


ROBOTS = {"ur5": _load_ur5, "abb_irb1410": _load_abb_irb1410}


def _prepare_urdf(text: str, path: Path) -> str:
    """Turn ``continuous`` joints into revolute joints with +-2 pi limits (keeping velocity/effort)."""
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise BrrtInputError(f"{path}: not a valid URDF (XML error: {exc})") from exc
    if root.tag != "robot":
        raise BrrtInputError(f"{path}: not a URDF (root element <{root.tag}>, expected <robot>)")
    changed = False
    for joint in root.iter("joint"):
        if joint.get("type") == "continuous":
            joint.set("type", "revolute")
            limit = joint.find("limit")
            if limit is None:
                limit = ET.SubElement(joint, "limit")
            limit.set("lower", repr(-2 * math.pi))
            limit.set("upper", repr(2 * math.pi))
            limit.set("effort", limit.get("effort", "0"))
            limit.set("velocity", limit.get("velocity", "0"))
            changed = True
    return ET.tostring(root, encoding="unicode") if changed else text


def _package_dirs(path: Path) -> list[str]:
    dirs = [str(p) for p in [path.parent, *path.parent.parents][:4]]
    dirs += [p for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    return dirs


@contextlib.contextmanager
def _native_stderr(into: list[str]):
    """Collect what C++ code writes to file descriptor 2 meanwhile (urdfdom's ``Error: No link elements found``)
    into ``into``, so that a URDF it refuses is one line, ours; the caller passes it on when the parse succeeds."""
    try:
        fd = sys.stderr.fileno()
    except (AttributeError, OSError, ValueError):  # no real stderr (captured by a test runner): nothing to catch
        yield
        return
    sys.stderr.flush()
    saved = os.dup(fd)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), fd)
        try:
            yield
        finally:
            sys.stderr.flush()
            os.dup2(saved, fd)
            os.close(saved)
            tmp.seek(0)
            into.append(tmp.read().decode("utf-8", errors="replace"))


def _robot_from_urdf(path: Path, *, name: str | None = None, q_home=None, source: str | None = None) -> RobotModel:
    if not path.is_file():
        raise BrrtInputError(f"{path}: URDF file not found")
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise BrrtInputError(f"{path}: cannot read URDF ({exc})") from exc
    xml = _prepare_urdf(text, path)
    said: list[str] = []
    try:
        with _native_stderr(said):
            model = pin.buildModelFromXML(xml)
            geom = pin.buildGeomFromUrdfString(model, xml, pin.GeometryType.COLLISION,
                                               package_dirs=_package_dirs(path))  # fmt: skip
    except (RuntimeError, ValueError) as exc:
        parser = next((ln.strip() for ln in "".join(said).splitlines() if ln.strip()), "")
        why = f"{exc}; the parser said: {parser}" if parser and parser not in str(exc) else str(exc)
        raise BrrtInputError(f"{path}: Pinocchio could not build the URDF model ({why})") from exc
    if "".join(said):
        sys.stderr.write("".join(said))  # the parser's warnings on a URDF it read
    if model.nq == 0:
        raise BrrtInputError(f"{path}: URDF has no movable joints")
    tool = "tool0" if model.existFrame("tool0") else model.frames[len(model.frames) - 1].name
    return RobotModel(name or model.name or path.stem, model, geom, tool_frame=tool, q_home=q_home,
                      source=source or str(path))


@functools.lru_cache(maxsize=None)
def _load_named(name: str) -> RobotModel:
    return ROBOTS[name]()


@functools.lru_cache(maxsize=16)
def _load_path(resolved: str, mtime_ns: int) -> RobotModel:
    return _robot_from_urdf(Path(resolved))


def load_robot(name_or_path: str) -> RobotModel:
    """A :class:`RobotModel` by catalog name (``"ur5"``, ``"abb_irb1410"``) or from a URDF file path."""
    key = str(name_or_path)
    if key in ROBOTS:
        return _load_named(key)
    path = Path(key).expanduser()
    if path.suffix.lower() in (".urdf", ".xml") or path.exists() or os.sep in key:
        if not path.is_file():
            raise BrrtInputError(f"{key}: URDF file not found")
        resolved = path.resolve()
        return _load_path(str(resolved), resolved.stat().st_mtime_ns)
    raise BrrtInputError(f"unknown robot {key!r}: known robots are {sorted(ROBOTS)} (or pass a URDF file path)")
