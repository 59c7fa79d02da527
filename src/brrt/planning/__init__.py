"""Tool-sphere path planning in 3D Cartesian space: one RRT* core, pluggable samplers and collision checkers.

RRT* is ``solve(problem, checker, GoalBiasedSampler(...), settings, rng)``; b-RRT* is the same call with a
``BottleneckSampler``. This package never imports torch, open3d, rerun or mcap.
"""

from brrt.planning.collision import CollisionChecker, OctreeChecker, SceneChecker
from brrt.planning.problem import BoxDomain, PlanningProblem
from brrt.planning.rrt_star import PlanResult, densify, path_length, solve
from brrt.planning.samplers import BottleneckSampler, GoalBiasedSampler, UniformSampler
from brrt.planning.settings import BottleneckSettings, GoalBiasedSettings, RRTStarSettings
from brrt.planning.smoothing import DenseCheckResult, bezier_smooth, dense_path_check, shortcut

__all__ = [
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
