"""Shared fixtures for the scene tests: the real UR5-scaled family params, checkers and a stub reach predicate."""

from __future__ import annotations

import numpy as np
import pytest

from brrt.scenes.families import FamilyParams

# The real UR5 numbers (reach from the shoulder, shoulder height), so the fast tests need no robot model.
UR5_REACH = 0.9426
UR5_SHOULDER_Z = 0.089159


@pytest.fixture(scope="session")
def params() -> FamilyParams:
    return FamilyParams(reach=UR5_REACH, shoulder_height=UR5_SHOULDER_Z, tool_radius=0.05)


def sphere_reachable(params: FamilyParams, frac: float = 0.85, axis_clear: float = 0.1):
    """Analytic stand-in for IK: within ``frac * reach`` of the shoulder and ``axis_clear`` off the base axis."""

    def reachable(points: np.ndarray) -> np.ndarray:
        P = np.asarray(points, dtype=float).reshape(-1, 3)
        near = np.linalg.norm(P - params.shoulder, axis=1) <= frac * params.reach
        return near & (np.hypot(P[:, 0], P[:, 1]) >= axis_clear)

    return reachable


@pytest.fixture(scope="session")
def reachable(params: FamilyParams):
    return sphere_reachable(params)
