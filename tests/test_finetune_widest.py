"""benchmarks/finetune_widest.py: the widest-path fields take the wide hole of a wall where the shortest path takes
the narrow one, and find no route through a closed wall."""

from __future__ import annotations

import numpy as np
import pytest

VOXEL, R = 0.06, 0.03


def _wall(narrow: bool = True, wide: bool = True) -> np.ndarray:
    """16³ grid, free (-1) but a wall (+1) at x = 8 with a one-voxel hole at (y, z) = (3, 3) and a 5 x 5 one around
    (11, 11): the narrow hole's voxel is one voxel (6 cm) from the wall, the wide hole's centre three (18 cm)."""
    g = -np.ones((16, 16, 16), np.float32)
    g[8] = 1.0
    if narrow:
        g[8, 3, 3] = -1.0
    if wide:
        g[8, 9:14, 9:14] = -1.0
    return g


def _centre(i: tuple[int, int, int]) -> np.ndarray:
    return (np.asarray(i) + 0.5) * VOXEL


def test_the_widest_route_takes_the_wide_hole(benchmark_module):
    mod = benchmark_module("finetune_widest")
    from brrt.learning.geodesic import GeodesicFields

    start, goal = _centre((2, 3, 3)), _centre((13, 3, 3))  # in line with the narrow hole
    wf = mod.WidestFields(np.zeros(3), VOXEL, R)
    wide, through_wide, pinch = wf.fields(_wall(), start, goal)
    # levels 3, 6, 9, 12, 15, 18 cm ...: the wide hole (centre 18 cm from the wall) stays open below 18 cm
    assert wf.level == 4 and wf.c[wf.level] == pytest.approx(0.15)
    assert wide[8, 11, 11] == pytest.approx(1.0)
    assert wide[8, 3, 3] == pytest.approx(np.exp(-(0.15 - 0.03) / 0.12))  # only the lowest level passes it
    assert np.all(wide[8][_wall()[8] > 0] == 0)
    assert through_wide[8, 3, 3] == 0 and through_wide[8, 11, 11] == pytest.approx(1.0)
    i = np.unravel_index(np.argmax(pinch[8]), pinch[8].shape)
    assert 9 <= i[0] < 14 and 9 <= i[1] < 14 and pinch[8, 3, 3] == 0
    # the geodesic fields' shortest path goes through the narrow hole instead
    through = GeodesicFields(np.zeros(3), VOXEL, R).fields(_wall(), start, goal)[0]
    assert through[8, 3, 3] == pytest.approx(1.0) and through[8, 11, 11] < 0.1
    # without the wide hole the widest route is the narrow one, at the lowest level
    only = mod.WidestFields(np.zeros(3), VOXEL, R)
    f = only.fields(_wall(wide=False), start, goal)
    assert only.level == 0 and f[0][8, 3, 3] == pytest.approx(1.0) and f[1][8, 3, 3] == pytest.approx(1.0)


def test_a_closed_wall_has_no_route(benchmark_module):
    mod = benchmark_module("finetune_widest")
    wf = mod.WidestFields(np.zeros(3), VOXEL, R)
    f = wf.fields(_wall(narrow=False, wide=False), _centre((2, 3, 3)), _centre((13, 3, 3)))
    assert wf.level == -1 and f.shape == (3, 16, 16, 16) and not f.any()
    with pytest.raises(ValueError):
        mod.WidestFields(np.zeros(3), VOXEL, R, levels=0)
    with pytest.raises(ValueError):
        wf.fields(np.zeros((4, 4)), _centre((2, 3, 3)), _centre((13, 3, 3)))


def test_bounded_fields_take_the_grids_faces_for_obstacles(benchmark_module):
    mod = benchmark_module("finetune_widest")
    empty = -np.ones((16, 16, 16), np.float32)
    start, goal = _centre((4, 8, 8)), _centre((11, 8, 8))
    open_ = mod.WidestFields(np.zeros(3), VOXEL, R, levels=24)
    bounded = mod.WidestFields(np.zeros(3), VOXEL, R, levels=24, bounded=True)
    open_.fields(empty, start, goal)
    f = bounded.fields(empty, start, goal)
    # unbounded, the free space runs on past the faces: every level (up to 72 cm) joins them; bounded, no voxel is
    # farther than 8 voxels (48 cm) from a face, so the highest level is 45 cm (edt > c), the ends moving to it
    assert open_.level == 23
    assert bounded.level == 14 and bounded.c[14] == pytest.approx(0.45)
    assert f[0][8, 8, 8] == pytest.approx(1.0) and f[0][0, 0, 0] < 1.0
