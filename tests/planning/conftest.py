"""Fixtures for the planning tests; the scenes live in planning_scenes.py."""

from __future__ import annotations

import pytest

from brrt.geometry.scene import Scene
from brrt.planning.problem import BoxDomain, PlanningProblem
from planning_scenes import DOMAIN, wall_with_hole


@pytest.fixture
def domain() -> BoxDomain:
    return DOMAIN


@pytest.fixture
def hole_scene() -> Scene:
    return wall_with_hole()


@pytest.fixture
def hole_problem() -> PlanningProblem:
    return PlanningProblem([-0.4, -0.3, -0.2], [0.4, -0.3, -0.2], DOMAIN)
