"""Simulated eye-to-hand RGB-D sensing: ray-cast camera, preprocessing, robot self-identification.

Names are imported lazily so that ``brrt.sensing.preprocess`` (pure numpy) does not pull in open3d. The
function ``preprocess`` is not re-exported here (it would clash with its submodule's name): import it from
``brrt.sensing.preprocess``.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "CameraConfig": "camera",
    "RGBDCamera": "camera",
    "SensedCloud": "camera",
    "camera_pose": "camera",
    "ROBOT_RGB": "camera",
    "ProcessedCloud": "preprocess",
    "to_robot_frame": "preprocess",
    "to_camera_frame": "preprocess",
    "passthrough": "preprocess",
    "voxel_downsample": "preprocess",
    "colour_self_filter": "self_filter",
    "kinematic_self_filter": "self_filter",
    "removal_metrics": "self_filter",
    "sense_scene": "sense",
    "SensedScene": "sense",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        module = importlib.import_module(f"brrt.sensing.{_EXPORTS[name]}")
        return getattr(module, name)
    raise AttributeError(f"module 'brrt.sensing' has no attribute {name!r}")
