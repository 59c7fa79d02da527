"""Occupancy grid: fast traversal vs brute force, the log-odds formula, GridSpec conventions, grid I/O."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from brrt.errors import BrrtInputError
from brrt.geometry.voxel_grid import (
    GridSpec,
    load_grid,
    occupancy_grid,
    save_grid,
    traverse_rays,
    traverse_reference,
)

SPEC = GridSpec(origin=(-0.8, -0.8, -0.2), voxel_size=0.05)


def _logit(p: float) -> float:
    return math.log(p / (1 - p))


def _random_rays(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Starts and ends mixing inside/outside the grid (box [-0.8, 0.8]^2 x [-0.2, 1.4])."""
    lo, hi = SPEC.lo, SPEC.hi
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    starts = mid + half * rng.uniform(-1.6, 1.6, (n, 3))
    ends = mid + half * rng.uniform(-1.6, 1.6, (n, 3))
    # a quarter with both ends inside, a quarter from inside to outside
    q = n // 4
    starts[:q] = mid + half * rng.uniform(-0.99, 0.99, (q, 3))
    ends[:q] = mid + half * rng.uniform(-0.99, 0.99, (q, 3))
    starts[q : 2 * q] = mid + half * rng.uniform(-0.99, 0.99, (q, 3))
    return starts, ends


def test_fast_traversal_matches_brute_force_reference() -> None:
    rng = np.random.default_rng(1234)
    starts, ends = _random_rays(rng, 200)
    ray, ijk, is_hit = traverse_rays(starts, ends, SPEC)
    inside_end = SPEC.contains(ends)
    n_crossing = 0
    for r in range(len(starts)):
        sel = ray == r
        fast = [tuple(v) for v in ijk[sel]]
        ref = traverse_reference(starts[r], ends[r], SPEC)
        assert fast == ref, f"ray {r}: {starts[r]} -> {ends[r]}"
        hits = ijk[sel][is_hit[sel]]
        if inside_end[r]:
            assert hits.tolist() == [SPEC.index_of(ends[r]).tolist()]
        else:
            assert hits.size == 0
        n_crossing += bool(fast)
    # the sample exercises every case: rays starting/ending outside that still cross, and rays missing it
    start_out = ~SPEC.contains(starts)
    crossing = np.array([np.any(ray == r) for r in range(len(starts))])
    assert np.any(start_out & ~inside_end & crossing)
    assert np.any(start_out & inside_end)
    assert np.any(~crossing)
    assert n_crossing > 100


def test_traversal_along_an_axis_visits_the_straight_row() -> None:
    spec = GridSpec((0.0, 0.0, 0.0), 0.1, (8, 8, 8))
    start = np.array([-0.5, 0.35, 0.25])  # outside, on a voxel-centre line
    end = np.array([0.55, 0.35, 0.25])  # inside voxel (5, 3, 2)
    ray, ijk, is_hit = traverse_rays(start, end[None], spec)
    assert ijk.tolist() == [[i, 3, 2] for i in range(6)]
    assert is_hit.tolist() == [False] * 5 + [True]
    assert traverse_reference(start, end, spec) == [(i, 3, 2) for i in range(6)]


def test_single_point_gives_one_hit_and_misses_along_the_ray() -> None:
    sensor = np.array([1.5, 0.1, 0.9])
    point = np.array([-0.31, 0.07, 0.42])
    grid = occupancy_grid(point[None], sensor, SPEC)
    assert grid.dtype == np.float32 and grid.shape == (32, 32, 32)
    end_voxel = tuple(SPEC.index_of(point))
    assert np.argwhere(grid > 0).tolist() == [list(end_voxel)]
    assert grid[end_voxel] == pytest.approx(2 * 0.7 - 1, abs=1e-6)
    passed = traverse_reference(sensor, point, SPEC)
    assert passed[-1] == end_voxel and len(passed) > 10
    free = np.zeros(grid.shape, dtype=bool)
    free[tuple(np.array(passed[:-1]).T)] = True
    assert np.all(grid[free] == pytest.approx(2 * 0.4 - 1, abs=1e-6))
    untouched = ~free
    untouched[end_voxel] = False
    assert np.all(grid[untouched] == 0.0)


def test_log_odds_combination_and_clamping() -> None:
    spec = GridSpec((0.0, 0.0, 0.0), 0.1, (4, 4, 4))
    sensor = np.array([0.05, 0.05, 0.05])
    # two points in voxel (3, 0, 0), seen along the x axis: voxels 0..2 get two misses each
    pts = np.array([[0.35, 0.05, 0.05], [0.36, 0.04, 0.05]])
    g = occupancy_grid(pts, sensor, spec)
    assert g[3, 0, 0] == pytest.approx(math.tanh(_logit(0.7)), abs=1e-6)  # 2*sigmoid(2L)-1 = tanh(L)
    assert g[1, 0, 0] == pytest.approx(math.tanh(_logit(0.4)), abs=1e-6)
    # 100 hits saturate at clamp[1], 100 misses at clamp[0]
    many = np.repeat(pts[:1], 100, axis=0)
    g = occupancy_grid(many, sensor, spec)
    assert g[3, 0, 0] == pytest.approx(2 * 0.97 - 1, abs=1e-6)
    assert g[1, 0, 0] == pytest.approx(2 * 0.12 - 1, abs=1e-6)
    # custom model parameters are used
    g = occupancy_grid(pts[:1], sensor, spec, p_hit=0.9, p_miss=0.2, clamp=(0.01, 0.99))
    assert g[3, 0, 0] == pytest.approx(0.8, abs=1e-6) and g[1, 0, 0] == pytest.approx(-0.6, abs=1e-6)


def test_endpoint_outside_grid_gives_only_misses_and_missing_rays_nothing() -> None:
    sensor = np.array([1.5, 0.0, 0.5])
    through = np.array([[-1.5, 0.02, 0.47]])  # crosses the whole grid, ends beyond it
    g = occupancy_grid(through, sensor, SPEC)
    assert (g < 0).sum() >= 32 and not np.any(g > 0)
    away = np.array([[3.0, 0.0, 0.5]])  # ray pointing away from the grid
    assert not np.any(occupancy_grid(away, sensor, SPEC))
    assert not np.any(occupancy_grid(np.zeros((0, 3)), sensor, SPEC))


def test_cloud_values_range_determinism_and_order_independence() -> None:
    rng = np.random.default_rng(7)
    pts = np.concatenate(
        [
            np.c_[rng.uniform(-0.7, 0.7, (3000, 2)), np.full(3000, 0.0)],  # table
            rng.normal([0.0, 0.0, 0.4], 0.1, (2000, 3)),  # blob
            rng.uniform(-2.0, 2.0, (500, 3)),  # some outside the grid
        ]
    )
    sensor = (1.5, 0.0, 1.0)
    g1 = occupancy_grid(pts, sensor, SPEC)
    g2 = occupancy_grid(pts, sensor, SPEC)
    g3 = occupancy_grid(pts[rng.permutation(len(pts))], sensor, SPEC)
    assert g1.dtype == np.float32 and g1.shape == (32, 32, 32)
    assert g1.min() >= -1.0 and g1.max() <= 1.0
    assert (g1 > 0).any() and (g1 < 0).any() and (g1 == 0).any()
    assert g1.tobytes() == g2.tobytes() == g3.tobytes()
    # every voxel holding a point was hit at least once, so it is not "unknown"
    inside = SPEC.contains(pts)
    idx = SPEC.index_of(pts[inside])
    assert np.all(g1[tuple(idx.T)] != 0.0)


def test_bad_inputs_raise() -> None:
    with pytest.raises(BrrtInputError, match="points"):
        occupancy_grid(np.array([[0.0, np.nan, 0.0]]), (0, 0, 0), SPEC)
    with pytest.raises(BrrtInputError, match="points"):
        occupancy_grid(np.zeros((4, 2)), (0, 0, 0), SPEC)
    with pytest.raises(BrrtInputError, match="sensor_origin"):
        occupancy_grid(np.zeros((4, 3)), (0, 0), SPEC)
    with pytest.raises(BrrtInputError, match="p_hit"):
        occupancy_grid(np.zeros((4, 3)), (0, 0, 0), SPEC, p_hit=0.4)
    with pytest.raises(BrrtInputError, match="voxel_size"):
        GridSpec((0, 0, 0), 0.0)
    with pytest.raises(BrrtInputError, match="shape"):
        GridSpec((0, 0, 0), 0.1, (32, 32))


# ------------------------------------------------------------------------------------------ GridSpec
def test_gridspec_index_convention_and_centers() -> None:
    spec = GridSpec((0.1, -0.2, 0.3), 0.05)
    ijk = np.array([[0, 0, 0], [5, 17, 31], [31, 31, 31], [12, 0, 9]])
    pts = spec.lo + spec.voxel_size * (ijk + 0.5)
    assert spec.index_of(pts).tolist() == ijk.tolist()
    assert np.allclose(spec.voxel_centers()[tuple(ijk.T)], pts)
    assert np.allclose(spec.hi, np.array([0.1, -0.2, 0.3]) + 1.6)
    assert spec.index_of(spec.lo).tolist() == [0, 0, 0]
    assert spec.contains(np.array([spec.lo, spec.hi, spec.hi - 1e-9, spec.lo - 1e-9])).tolist() == [
        True,
        False,
        True,
        False,
    ]


def test_gridspec_constructors_and_dict_round_trip() -> None:
    c = GridSpec.centered((0.0, 0.0, 0.5), 0.05)
    assert np.allclose(c.origin, (-0.8, -0.8, -0.3)) and c.shape == (32, 32, 32)
    b = GridSpec.from_bounds((0.0, 0.0, 0.0), (1.6, 0.8, 0.4))
    assert b.voxel_size == pytest.approx(0.05)
    assert np.allclose(b.lo, (0.0, -0.4, -0.6)) and np.allclose(b.hi, (1.6, 1.2, 1.0))
    d = c.to_dict()
    assert set(d) == {"origin", "voxel_size", "shape"} and d["shape"] == [32, 32, 32]
    assert GridSpec.from_dict(json.loads(json.dumps(d))) == c
    with pytest.raises(BrrtInputError, match="unknown keys"):
        GridSpec.from_dict({**d, "extra": 1})
    with pytest.raises(BrrtInputError, match="shape"):
        GridSpec.from_dict({**d, "shape": [32.0, 32, 32]})
    with pytest.raises(BrrtInputError, match="hi > lo"):
        GridSpec.from_bounds((0, 0, 0), (1, 0, 1))


# ----------------------------------------------------------------------------------------------- I/O
def test_save_load_round_trip_and_deterministic_bytes(tmp_path) -> None:
    rng = np.random.default_rng(3)
    grid = rng.uniform(-1, 1, (32, 32, 32)).astype(np.float32)
    npy, js = save_grid(tmp_path / "a", grid, SPEC)
    assert (npy.name, js.name) == ("grid.npy", "grid.json")
    loaded, spec = load_grid(tmp_path / "a")
    assert spec == SPEC and loaded.dtype == np.float32 and np.array_equal(loaded, grid)
    assert json.loads(js.read_text()) == {"origin": [-0.8, -0.8, -0.2], "shape": [32, 32, 32], "voxel_size": 0.05}
    save_grid((tmp_path / "b.npy", tmp_path / "b.json"), grid, SPEC)
    assert (tmp_path / "b.npy").read_bytes() == npy.read_bytes()
    assert (tmp_path / "b.json").read_bytes() == js.read_bytes()
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["grid.json", "grid.npy"]  # no temp files left


@pytest.mark.parametrize(
    "bad, match",
    [
        (np.zeros((32, 32, 32), dtype=np.float64), "float32"),
        (np.zeros((16, 32, 32), dtype=np.float32), "shape"),
        (np.full((32, 32, 32), 1.5, dtype=np.float32), r"\[-1, 1\]"),
    ],
)
def test_load_grid_rejects_bad_arrays(tmp_path, bad, match) -> None:
    save_grid(tmp_path, np.zeros((32, 32, 32), np.float32), SPEC)
    np.save(tmp_path / "grid.npy", bad)
    with pytest.raises(BrrtInputError, match=match):
        load_grid(tmp_path)


def test_load_grid_rejects_bad_json_and_save_rejects_bad_grid(tmp_path) -> None:
    save_grid(tmp_path, np.zeros((32, 32, 32), np.float32), SPEC)
    (tmp_path / "grid.json").write_text('{"origin": [0, 0, 0], "voxel_size": 0.05}')
    with pytest.raises(BrrtInputError, match="grid.json"):
        load_grid(tmp_path)
    with pytest.raises(BrrtInputError, match="not found"):
        load_grid(tmp_path / "nowhere")
    with pytest.raises(BrrtInputError, match="float32"):
        save_grid(tmp_path / "c", np.zeros((32, 32, 32)), SPEC)


def test_load_grid_says_the_callers_missing_and_remedy(tmp_path) -> None:
    kw = {"missing": "missing; run the synth_scenes stage first", "remedy": "re-run synth_scenes"}
    with pytest.raises(BrrtInputError) as e:
        load_grid(tmp_path / "nowhere", **kw)
    assert str(e.value) == f"{tmp_path / 'nowhere' / 'grid.json'}: missing; run the synth_scenes stage first"
    save_grid(tmp_path, np.zeros((32, 32, 32), np.float32), SPEC)
    (tmp_path / "grid.npy").unlink()
    with pytest.raises(BrrtInputError) as e:
        load_grid(tmp_path, **kw)
    assert str(e.value) == f"{tmp_path / 'grid.npy'}: missing; run the synth_scenes stage first"
    np.save(tmp_path / "grid.npy", np.zeros((16, 32, 32), np.float32))
    with pytest.raises(BrrtInputError, match=r"grid\.npy: shape \(16, 32, 32\) does not match .*; re-run synth_scenes"):
        load_grid(tmp_path, **kw)
    (tmp_path / "grid.npy").write_bytes(b"not an array")
    with pytest.raises(BrrtInputError, match=r"grid\.npy: not a valid \.npy array \(.*\); re-run synth_scenes$"):
        load_grid(tmp_path, **kw)
    save_grid(tmp_path, np.zeros((32, 32, 32), np.float32), SPEC)
    (tmp_path / "grid.json").write_text('{"origin": [0, 0, 0], "voxel_size": 0.05}')  # no shape
    with pytest.raises(BrrtInputError, match=r"grid\.json.*; re-run synth_scenes$"):
        load_grid(tmp_path, **kw)
    with pytest.raises(BrrtInputError) as e:
        load_grid(tmp_path)  # no remedy: nothing appended
    assert not str(e.value).endswith("synth_scenes")
    save_grid(tmp_path, np.zeros((32, 32, 32), np.float32), SPEC)
    huge = "9" * 400
    (tmp_path / "grid.json").write_text('{"origin": [0, 0, ' + huge + '], "voxel_size": 0.05, "shape": [32, 32, 32]}')
    with pytest.raises(BrrtInputError, match=r"grid\.json.*grid origin: expected 3 numbers.*; re-run synth_scenes$"):
        load_grid(tmp_path, **kw)  # beyond any float: an OverflowError before
    save_grid(tmp_path, np.zeros((32, 32, 32), np.float32), SPEC)
    np.savez(tmp_path / "grid.npz", grid=np.zeros((32, 32, 32), np.float32))
    (tmp_path / "grid.npz").replace(tmp_path / "grid.npy")
    with pytest.raises(BrrtInputError, match=r"grid\.npy: not a valid \.npy array \(a NpzFile\); re-run synth_scenes$"):
        load_grid(tmp_path, **kw)
