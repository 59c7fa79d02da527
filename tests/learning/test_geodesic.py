"""brrt.learning.geodesic: the fields follow the free space's geodesics (through a hole in a wall, none through a
closed wall, symmetric under swapping start and goal), the tool radius closes narrow holes, the pooling reads each
lattice cell's centre voxel, and bad input is refused."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from brrt.learning import geodesic
from brrt.learning.geodesic import GeodesicFields, geodesic_distances, nearest_free, pool_to_lattice, voxel_graph

VOXEL = 0.06


def test_the_compiled_kernel_is_built():
    assert geodesic._geodesiccore is not None, "brrt.learning._geodesiccore is not built: run make install"


def _wall(hole: bool) -> np.ndarray:
    """16³ grid, free (-1) but a wall (+1) at x = 8 with a 3 x 3 hole around (y, z) = (3, 3) when ``hole``."""
    g = -np.ones((16, 16, 16), np.float32)
    g[8] = 1.0
    if hole:
        g[8, 2:5, 2:5] = -1.0
    return g


def _centre(i: tuple[int, int, int]) -> np.ndarray:
    return (np.asarray(i) + 0.5) * VOXEL


def test_fields_pass_through_the_hole_and_order_start_to_goal():
    gf = GeodesicFields(np.zeros(3), VOXEL, tool_radius=0.03)
    start, goal = _centre((2, 12, 12)), _centre((13, 12, 12))
    f = gf.fields(_wall(True), start, goal)
    through, near, along = f[0], f[1], f[2]
    assert f.shape == (4, 16, 16, 16)
    assert np.all(through[8][_wall(True)[8] > 0] == 0)  # no path through the wall itself
    assert through[8, 2:5, 2:5].max() == pytest.approx(1.0)  # the shortest path passes the hole ...
    assert through[8, 3, 3] > 0.1  # 2.8 voxels longer through the hole's far corner: exp(-0.17 / 0.12)
    assert through[8, 12, 12] == 0  # ... not the wall straight ahead
    assert through[0, 15, 0] < 0.01  # a corner far from the start, the goal and the hole: a long detour
    assert through[2, 12, 12] == pytest.approx(1.0) and through[13, 12, 12] == pytest.approx(1.0)
    assert along[2, 12, 12] == pytest.approx(0.0) and along[13, 12, 12] == pytest.approx(1.0)
    assert 0.3 < along[8, 3, 3] < 0.7
    assert np.all(near[_wall(True) > 0] == pytest.approx(1.0))  # distance 0 to an occupied voxel
    assert np.allclose(f[3], through * near)
    assert gf.n_prepare == 1 and gf.n_query == 1

    r = gf.fields(_wall(True), goal, start)  # the same grid: its graph is reused
    assert gf.n_prepare == 1 and gf.n_query == 2
    assert np.allclose(r[0], through, atol=1e-6)
    ok = through > 0
    assert np.allclose(r[2][ok], 1 - along[ok], atol=1e-6)


def test_a_closed_wall_has_no_path():
    gf = GeodesicFields(np.zeros(3), VOXEL, tool_radius=0.03)
    f = gf.fields(_wall(False), _centre((2, 12, 12)), _centre((13, 12, 12)))
    assert np.all(f[0] == 0) and np.all(f[2] == 0) and np.all(f[3] == 0)
    assert f[1].max() == pytest.approx(1.0)  # the clearance field does not need a path


def test_a_grid_without_free_space_has_only_the_near_field_and_counts_as_a_query():
    gf = GeodesicFields(np.zeros(3), VOXEL, tool_radius=0.03)
    f = gf.fields(np.ones((16, 16, 16), np.float32), _centre((2, 2, 2)), _centre((13, 13, 13)))
    assert np.all(f[[0, 2, 3]] == 0) and np.all(f[1] == pytest.approx(1.0))
    assert (gf.n_prepare, gf.n_query) == (1, 1) and gf.query_s > 0


def test_tool_radius_closes_a_narrow_hole():
    # the hole's centre voxel is two voxels (12 cm) from the rim: free for a small tool, blocked for a 13 cm one
    start, goal = _centre((2, 12, 12)), _centre((13, 12, 12))
    small = GeodesicFields(np.zeros(3), VOXEL, tool_radius=0.03).fields(_wall(True), start, goal)
    large = GeodesicFields(np.zeros(3), VOXEL, tool_radius=0.13).fields(_wall(True), start, goal)
    assert small[0].max() == pytest.approx(1.0) and large[0].max() == 0


def test_pool_reads_the_cell_centres():
    n = 32
    x = torch.arange(n, dtype=torch.float32)[:, None, None].expand(n, n, n)[None, None].contiguous()
    p = pool_to_lattice(x, 12)
    assert p.shape == (1, 1, 12, 12, 12)
    assert torch.allclose(p[0, 0, :, 0, 0], 2 * torch.arange(12, dtype=torch.float32) + 4)


def test_graph_links_26_neighbours_with_their_distances():
    free = np.ones((3, 3, 3), bool)
    g = voxel_graph(free, 0.1)
    centre = np.ravel_multi_index((1, 1, 1), free.shape)
    row = g.getrow(centre)
    assert row.nnz == 26
    assert sorted(np.round(row.data / 0.1, 6).tolist()) == sorted([1.0] * 6 + [round(2 ** 0.5, 6)] * 12
                                                                  + [round(3 ** 0.5, 6)] * 8)
    free[1, 1, 1] = False
    assert voxel_graph(free, 0.1).getrow(centre).nnz == 0  # a blocked voxel has no edges


def test_nearest_free_picks_the_closest_free_centre():
    free = np.zeros((4, 4, 4), bool)
    free[0, 0, 0] = free[3, 3, 3] = True
    ends = nearest_free(free, np.zeros(3), 0.1, [np.array([0.01, 0.0, 0.0]), np.array([0.39, 0.4, 0.3])])
    assert ends == [0, int(np.ravel_multi_index((3, 3, 3), free.shape))]
    with pytest.raises(ValueError, match="no free voxel"):
        nearest_free(np.zeros((4, 4, 4), bool), np.zeros(3), 0.1, [np.zeros(3)])


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_nearest_free_equals_comparing_every_free_voxel(seed):
    """The box search gives what the scan over all free voxels gives, for points inside, in obstacles and outside
    the grid, and picks the first in C order on an exact tie."""
    rng = np.random.default_rng(seed)
    free = _clutter(seed)
    free[: 8 + seed, :, :] = False  # a large blocked slab: points there search far
    origin, voxel = np.array([-0.3, 0.2, -0.1]), 0.06
    fi = np.argwhere(free)
    centres = origin + (fi + 0.5) * voxel
    lo, hi = origin - 0.3, origin + np.array(free.shape) * voxel + 0.3
    points = list(rng.uniform(lo, hi, size=(60, 3))) + [origin + (np.array([3, 4, 5]) + 1.0) * voxel]
    expect = [int(np.ravel_multi_index(tuple(fi[np.argmin(np.linalg.norm(centres - p, axis=1))]), free.shape))
              for p in points]  # fmt: skip
    assert nearest_free(free, origin, voxel, points) == expect
    tie = np.zeros((3, 3, 3), bool)
    tie[0, 0, 0] = tie[2, 0, 0] = True  # the point lies halfway between two free centres
    assert nearest_free(tie, np.zeros(3), 1.0, [np.array([1.5, 0.5, 0.5])]) == [0]


def test_compiled_distance_transform_equals_scipys():
    from scipy import ndimage

    rng = np.random.default_rng(3)
    for shape in [(20, 18, 16), (1, 7, 3), (32, 32, 32)]:
        occ = rng.random(shape) < 0.05
        occ.flat[rng.integers(occ.size)] = True
        out = np.empty(shape)
        geodesic._geodesiccore.edt(occ.view(np.uint8), *shape, out)
        assert np.array_equal(out, ndimage.distance_transform_edt(~occ))
    with pytest.raises(ValueError, match="no non-zero voxel"):
        geodesic._geodesiccore.edt(np.zeros(8, np.uint8), 2, 2, 2, np.empty(8))


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="voxel and tau"):
        GeodesicFields(np.zeros(3), 0.0, tool_radius=0.05)
    with pytest.raises(ValueError, match="voxel and tau"):
        GeodesicFields(np.zeros(3), VOXEL, tool_radius=0.05, tau=-1.0)
    with pytest.raises(ValueError, match="3-D grid"):
        GeodesicFields(np.zeros(3), VOXEL, tool_radius=0.05).fields(np.zeros((4, 4)), np.zeros(3), np.ones(3))
    with pytest.raises(ValueError, match="3-D occupancy mask"):
        voxel_graph(np.ones((4, 4), bool), 0.1)
    with pytest.raises(ValueError, match=">= 28"):
        pool_to_lattice(torch.zeros(1, 1, 27, 32, 32), 12)


def _clutter(seed: int, shape=(20, 18, 16)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    free = np.ones(shape, bool)
    for _ in range(30):
        c, r = rng.integers(0, shape), rng.integers(1, 4)
        free[tuple(slice(max(0, ci - r), ci + r) for ci in c)] = False
    return free


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_compiled_geodesics_equal_scipys(seed):
    free = _clutter(seed)
    fi = np.argwhere(free)
    sources = [int(np.ravel_multi_index(tuple(fi[j]), free.shape)) for j in (0, len(fi) // 2, -1)]
    a = geodesic_distances(free, 0.06, sources, native=True)
    b = geodesic_distances(free, 0.06, sources, native=False)
    assert a.shape == (3, *free.shape)
    assert np.array_equal(np.isfinite(a), np.isfinite(b))
    assert np.isfinite(a).sum() > 0.5 * free.sum()  # most free voxels are reached: a real comparison
    ok = np.isfinite(b)
    np.testing.assert_allclose(a[ok], b[ok], rtol=1e-12, atol=1e-12)
    assert np.all(np.isinf(a[:, ~free]))  # blocked voxels are never reached


def test_compiled_geodesics_blocked_source_and_straight_line():
    free = np.ones((5, 4, 3), bool)
    d = geodesic_distances(free, 0.1, [0], native=True)[0]
    assert d[4, 0, 0] == pytest.approx(0.4) and d[3, 3, 2] == pytest.approx(0.1 * (2 * 3**0.5 + 2**0.5))
    free[0, 0, 0] = False
    for native in (True, False):
        d = geodesic_distances(free, 0.1, [0], native=native)[0]
        assert d[0, 0, 0] == 0 and np.all(np.isinf(d.flat[1:]))  # a blocked source reaches only itself
    with pytest.raises(ValueError, match="outside the grid"):
        geodesic_distances(free, 0.1, [free.size])


def test_fields_do_not_depend_on_the_kernel():
    g = np.where(_clutter(3, (16, 16, 16)), -1.0, 1.0).astype(np.float32)
    start, goal = _centre((1, 1, 1)), _centre((14, 14, 14))
    ref = GeodesicFields(np.zeros(3), VOXEL, tool_radius=0.03, native=False).fields(g, start, goal)  # scipy
    f = GeodesicFields(np.zeros(3), VOXEL, tool_radius=0.03, native=True).fields(g, start, goal)
    assert ref[0].max() == pytest.approx(1.0)  # a path exists: the fields are not trivially zero
    np.testing.assert_allclose(f, ref, atol=1e-6)


def test_the_last_grid_is_prepared_once_until_forgotten():
    g = np.where(_clutter(4, (16, 16, 16)), -1.0, 1.0).astype(np.float32)
    gf = GeodesicFields(np.zeros(3), 0.06, tool_radius=0.0)
    start, goal = np.full(3, 0.1), np.full(3, 0.85)
    first = gf.fields(g, start, goal)
    np.testing.assert_array_equal(gf.fields(g, goal, start)[1], first[1])  # near: the grid's alone
    assert (gf.n_prepare, gf.n_query) == (1, 2)
    gf.forget()
    np.testing.assert_array_equal(gf.fields(g, start, goal), first)
    assert (gf.n_prepare, gf.n_query) == (2, 3)


def test_the_compiled_kernels_refuse_buffers_of_the_wrong_size():
    core = geodesic._geodesiccore
    free, occ = np.ones(8, np.uint8), np.zeros(8, np.uint8)
    occ[3] = 1
    with pytest.raises(ValueError, match="geodesics: free has 7 bytes"):
        core.geodesics(free[:7], 2, 2, 2, 0.1, 0, np.empty(8))
    with pytest.raises(ValueError, match="geodesics: out has 56 bytes"):
        core.geodesics(free, 2, 2, 2, 0.1, 0, np.empty(7))
    with pytest.raises(ValueError, match="edt: occ has 7 bytes"):
        core.edt(occ[:7], 2, 2, 2, np.empty(8))
    with pytest.raises(ValueError, match="edt: out has 72 bytes"):
        core.edt(occ, 2, 2, 2, np.empty(9))
    out = np.empty(8)
    core.edt(occ, 2, 2, 2, out)  # the right sizes still work after the refusals
    assert out[3] == 0.0 and out.max() == pytest.approx(3**0.5)
