"""Tool-sphere path planning in 3D Cartesian space: one RRT* core, pluggable samplers and collision checkers.

RRT* is ``solve(problem, checker, GoalBiasedSampler(...), settings, rng)``; b-RRT* is the same call with a
``BottleneckSampler``. :func:`plan_scene` (from :mod:`brrt.planning.pipeline`, imported on first use) is the whole
query as ``brrt plan`` runs it: checks, IK, planning, smoothing and the joint path. This package never imports
torch, open3d, rerun or mcap.
"""

import importlib
from typing import Any

from brrt.planning.collision import CollisionChecker, OctreeChecker, SceneChecker
from brrt.planning.problem import BoxDomain, PlanningProblem
from brrt.planning.rrt_star import PlanResult, densify, path_length, solve
from brrt.planning.samplers import BottleneckSampler, GoalBiasedSampler, UniformSampler
from brrt.planning.settings import BottleneckSettings, GoalBiasedSettings, RRTStarSettings
from brrt.planning.smoothing import DenseCheckResult, bezier_smooth, dense_path_check, shortcut

# the query pipeline, imported on first use (it loads the robot and scene code the RRT* core does not need)
_LAZY = {"PLANNERS", "World", "geometry_world", "plan_scene", "sensed_world", "workspace_domain"}

__all__ = [
    "PLANNERS",
    "World",
    "geometry_world",
    "plan_scene",
    "sensed_world",
    "workspace_domain",
    "BottleneckSampler",
    "BottleneckSettings",
    "BoxDomain",
    "CollisionChecker",
    "DenseCheckResult",
    "GoalBiasedSampler",
    "GoalBiasedSettings",
    "OctreeChecker",
    "PlanResult",
    "PlanningProblem",
    "RRTStarSettings",
    "SceneChecker",
    "UniformSampler",
    "bezier_smooth",
    "dense_path_check",
    "densify",
    "path_length",
    "shortcut",
    "solve",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module("brrt.planning.pipeline"), name)
    raise AttributeError(f"module 'brrt.planning' has no attribute {name!r}")
