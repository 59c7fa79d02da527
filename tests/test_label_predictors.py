"""benchmarks/label_predictors.py: its grid shortest paths go through the opening there is, and say when none is."""

from __future__ import annotations

import numpy as np
import pytest


@pytest.fixture(scope="module")
def lp(benchmark_module):
    return benchmark_module("label_predictors")


def _wall(hole: bool) -> np.ndarray:
    free = np.ones((10, 10, 10), bool)
    free[5] = False  # the plane x = 5
    if hole:
        free[5, 7, 7] = True
    return free


def test_shortest_path_goes_through_the_hole(lp):
    voxel, origin = 0.1, np.zeros(3)
    free = _wall(hole=True)
    start, goal = np.array([0.15, 0.15, 0.15]), np.array([0.85, 0.15, 0.15])
    path, ok = lp.shortest_path(free, lp.voxel_graph(free, voxel), origin, voxel, start, goal)
    assert ok
    assert np.allclose(path[0], start) and np.allclose(path[-1], goal)
    assert np.any(np.all(np.isclose(path, [0.55, 0.75, 0.75]), axis=1))  # the hole's centre
    cells = np.floor((path[1:-1] - origin) / voxel).astype(int)
    assert free[tuple(cells.T)].all()  # every voxel on the way is free
    steps = np.abs(np.diff(cells, axis=0))
    assert steps.max() <= 1 and (steps.sum(axis=1) > 0).all()  # 26-connected moves
    # a detour: longer than the straight line, and no longer than the L-shaped route through the hole
    length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    assert np.linalg.norm(goal - start) + 0.5 < length < 2 * np.linalg.norm([0.4, 0.6, 0.6]) + 0.1


def test_shortest_path_without_a_route_falls_back_to_the_segment(lp):
    free = _wall(hole=False)
    start, goal = np.array([0.15, 0.5, 0.5]), np.array([0.85, 0.5, 0.5])
    path, ok = lp.shortest_path(free, lp.voxel_graph(free, 0.1), np.zeros(3), 0.1, start, goal)
    assert not ok
    assert np.allclose(path, [start, goal])


def test_grid_clearance_is_the_distance_transform_minus_the_radius(lp):
    from scipy import ndimage

    occ = np.zeros((9, 9, 9), bool)
    occ[4, 4, 4] = True
    voxel, origin = 0.06, np.array([-0.27, -0.27, 0.0])
    edt = ndimage.distance_transform_edt(~occ) * voxel
    gc = lp.GridClearance(edt, origin, voxel, 0.05)
    centre = origin + 4.5 * voxel
    pts = centre + np.array([[3 * voxel, 0, 0], [0, 0, 2 * voxel], [1.5 * voxel, 0, 0]])
    # on voxel centres exact; half-way between two centres the mean of their distances (trilinear)
    assert np.allclose(gc.clearances(pts), [3 * voxel - 0.05, 2 * voxel - 0.05, 1.5 * voxel - 0.05], atol=1e-9)
