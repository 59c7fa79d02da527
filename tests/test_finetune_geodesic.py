"""benchmarks/finetune_geodesic.py: its fields follow the free space's geodesics (through a hole in a wall, none
through a closed wall, symmetric under swapping start and goal), and its pooling reads each lattice cell's
centre voxel."""

from __future__ import annotations

import numpy as np
import pytest
import torch


@pytest.fixture(scope="module")
def geo(benchmark_module):
    return benchmark_module("finetune_geodesic")


VOXEL = 0.06


def _wall(hole: bool) -> np.ndarray:
    """16³ grid, free (-1) but a wall (+1) at x = 8 with a 3 x 3 hole around (y, z) = (3, 3) when ``hole``."""
    g = -np.ones((16, 16, 16), np.float32)
    g[8] = 1.0
    if hole:
        g[8, 2:5, 2:5] = -1.0
    return g


def _centre(i: tuple[int, int, int]) -> np.ndarray:
    return (np.asarray(i) + 0.5) * VOXEL


def test_fields_pass_through_the_hole_and_order_start_to_goal(geo):
    gf = geo.GeodesicFields(np.zeros(3), VOXEL, tool_radius=0.03)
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


def test_a_closed_wall_has_no_path(geo):
    gf = geo.GeodesicFields(np.zeros(3), VOXEL, tool_radius=0.03)
    f = gf.fields(_wall(False), _centre((2, 12, 12)), _centre((13, 12, 12)))
    assert np.all(f[0] == 0) and np.all(f[2] == 0) and np.all(f[3] == 0)
    assert f[1].max() == pytest.approx(1.0)  # the clearance field does not need a path


def test_tool_radius_closes_a_narrow_hole(geo):
    # the hole's centre voxel is two voxels (12 cm) from the rim: free for a small tool, blocked for a 13 cm one
    start, goal = _centre((2, 12, 12)), _centre((13, 12, 12))
    small = geo.GeodesicFields(np.zeros(3), VOXEL, tool_radius=0.03).fields(_wall(True), start, goal)
    large = geo.GeodesicFields(np.zeros(3), VOXEL, tool_radius=0.13).fields(_wall(True), start, goal)
    assert small[0].max() == pytest.approx(1.0) and large[0].max() == 0


def test_pool_reads_the_cell_centres(geo):
    n = 32
    x = torch.arange(n, dtype=torch.float32)[:, None, None].expand(n, n, n)[None, None].contiguous()
    p = geo.pool_to_lattice(x, 12)
    assert p.shape == (1, 1, 12, 12, 12)
    assert torch.allclose(p[0, 0, :, 0, 0], 2 * torch.arange(12, dtype=torch.float32) + 4)


def test_standardize_and_channels(geo):
    x = torch.randn(6, 2, 3, 3, 3) * 5 + 2
    z, stats = geo.standardize(x, np.arange(4))
    assert torch.allclose(z[:4].mean((0, 2, 3, 4)), torch.zeros(2), atol=1e-5)
    z2, _ = geo.standardize(x, stats=stats)
    assert torch.equal(z, z2)

    lat = object.__new__(geo.Lattice)
    lat.Fn, lat.channels = torch.zeros(6, 5, 3, 3, 3), 5
    both = geo.with_channels(lat, True, z)
    assert both.channels == 7 and torch.equal(both.Fn[:, 5:], z) and lat.channels == 5
    only = geo.with_channels(lat, False, z)
    assert only.channels == 2
    with pytest.raises(ValueError):
        geo.with_channels(lat, False, None)


def test_report_lists_every_head_with_its_mean(geo):
    fit = {"best_val_loss": 0.01, "fit_time_s": 10.0, "test_ratios": {"all": 0.7, "a": 0.6},
           "eval_ratios": {"all": 0.5, "b": 0.4}}  # fmt: skip
    other = {**fit, "best_val_loss": 0.03, "test_ratios": {"all": 0.9, "a": 0.8}}
    averaged = {"test_ratios": {"all": 0.65, "a": 0.55}, "eval_ratios": {"all": 0.45, "b": 0.35}}
    out = {"n_train": 8, "n_val": 1, "n_test": 1, "n_eval": 2, "seeds": 2, "tau": 0.12,
           "test_groups": ["all", "a"], "eval_groups": ["all", "b"],
           "field_cost": {"train": {"grid_ms": 20.0, "query_ms": 30.0, "n_grids": 2, "n_queries": 8}},
           "heads": {"lattice": {"fits": [fit, other]}},
           "rows": [geo._row("lattice", [fit, other]), geo._row("lattice, 2 fits averaged", [averaged])]}  # fmt: skip
    text = "\n".join(geo.render(out))
    assert "| lattice | 0.02000 | 0.800 [0.700, 0.900] | 0.700 | 0.500 [0.500, 0.500] |" in text
    assert "| lattice, 2 fits averaged |  | 0.650 | 0.550 | 0.450 |" in text  # one prediction: no val loss, no range
    assert "| lattice, 2 fits averaged | 0.450 | 0.350 |" in text  # by evaluation family
    assert "20 ms per scene" in text and "30 ms per problem" in text


def test_reversed_dataset_swaps_start_and_goal_and_reverses_the_labels(geo):
    from brrt.labelling.dataset import LabelEntry, build_label_dataset
    from brrt.geometry.voxel_grid import GridSpec

    rng = np.random.default_rng(0)
    spec = GridSpec.centered((0.0, 0.0, 0.4), 0.06, (32, 32, 32))
    entries = [LabelEntry(problem_id=f"p{j}", scene_id="s", family="f", start=rng.uniform(-0.5, 0.5, 3).tolist(),
                          goal=rng.uniform(-0.5, 0.5, 3).tolist(), labels=rng.uniform(-0.5, 0.9, (3, 3)),
                          label_clearance=rng.uniform(0, 0.05, 3), path_length=1.0, tree_size=10) for j in range(2)]
    ds = build_label_dataset(entries, {"s": -np.ones((32, 32, 32), np.float32)}, spec, 3)
    r = geo.reversed_dataset(ds)
    assert np.allclose(r.starts_goals_m(), ds.starts_goals_m()[:, ::-1])
    assert np.allclose(r.labels_m(), ds.labels_m()[:, ::-1])
    assert np.allclose(geo.reversed_dataset(r).targets, ds.targets)


def test_stack_puts_the_second_lattice_after_the_first(geo):
    def lattice(v: float, n: int):
        lat = object.__new__(geo.Lattice)
        lat.Fn, lat.q, lat.half = torch.full((n, 2, 3, 3, 3), v), torch.full((n, 3, 3), v), torch.full((n,), v)
        lat.origin, lat.rot, lat.channels = torch.full((n, 3), v), torch.eye(3).expand(n, 3, 3) * v, 2
        return lat

    a, b = lattice(1.0, 3), lattice(2.0, 2)
    s = geo.stack(a, b)
    for name in ("Fn", "q", "half", "origin", "rot"):
        t = getattr(s, name)
        assert len(t) == 5 and torch.all(t[:3] == getattr(a, name)) and torch.all(t[3:] == getattr(b, name))
    assert s.channels == 2 and len(a.Fn) == 3  # the inputs are left as they were
