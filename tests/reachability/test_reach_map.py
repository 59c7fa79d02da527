"""The reach map: IK ground truth on a coarse UR5 map, the Domain methods, file I/O, determinism."""

from __future__ import annotations

import numpy as np
import pytest

from brrt.config import from_mapping
from brrt.errors import BrrtInputError, ConfigError
from brrt.planning.problem import Domain, PlanningProblem
from brrt.reachability import ReachMap, ReachSettings, compute_reach_map, load_reach_map, parse_orientation
from brrt.reachability.reach_map import candidate_mask, reach_figure_bytes, reach_grid


@pytest.fixture(scope="module")
def coarse(ur5) -> ReachMap:
    return compute_reach_map(ur5, ReachSettings(resolution=0.1, seed=3), progress=False)


def _tiny_map() -> ReachMap:
    reach = np.zeros((3, 2, 2), dtype=bool)
    reach[0, 0, 0] = reach[2, 1, 1] = reach[1, 0, 1] = True
    q = np.arange(3 * 6, dtype=np.float32).reshape(3, 6)
    return ReachMap(origin=np.array([-0.1, 0.0, 0.2]), resolution=0.1, reachable=reach, rotation=np.eye(3),
                    robot="toy", q=q, stats={"n_reachable": 3})  # fmt: skip


# ------------------------------------------------------------------ IK ground truth


def test_stored_solutions_put_the_tool_at_the_voxel_centres(ur5, coarse):
    assert coarse.n_reachable > 500 and coarse.robot == "ur5"
    P = coarse.points()
    Q = coarse.q.astype(np.float64)
    T = ur5.tool_pose_batch(Q)
    assert np.abs(T[:, :3, 3] - P).max() < 1e-3
    R_err = np.abs(T[:, :3, :3] - ur5.default_tool_rotation()).max()
    assert R_err < 5e-3
    assert np.all(Q >= ur5.q_lower - 1e-6) and np.all(Q <= ur5.q_upper + 1e-6)
    assert not ur5.self_collision_batch(Q).any()


def test_reachable_centres_resolve_with_the_reference_ik(ur5, coarse):
    P = coarse.points()
    rng = np.random.default_rng(0)
    for p in P[rng.choice(len(P), 6, replace=False)]:
        q, ok = ur5.ik_position(p, rng=np.random.default_rng(1))
        assert ok, p
        assert np.linalg.norm(ur5.tool_position(q) - p) < 1e-3


def test_points_beyond_reach_are_not_reachable(ur5, coarse):
    shoulder = ur5.shoulder_position()
    centre, _ = ur5.workspace_sphere()
    # the shoulder circles axis 1 at its height: distance to that circle bounds the reach
    rho = np.linalg.norm((shoulder - centre)[:2])
    P = coarse.points()
    d = np.hypot(np.linalg.norm(P[:, :2] - centre[:2], axis=1) - rho, P[:, 2] - centre[2])
    assert d.max() <= ur5.reach_radius() + 1e-6
    far = np.array([[1.2, 0.0, 0.3], [0.0, -1.1, 0.5], [0.0, 0.0, 1.2], [0.5, 0.5, -0.2]])
    assert not coarse.contains(far).any()
    assert np.all(coarse.points()[:, 2] > 0.0)  # nothing below the base plane (z_min = 0)


def test_map_is_nearly_complete_on_failed_candidates(ur5, coarse):
    """Candidates the map calls unreachable mostly stay unreachable for the reference IK with many restarts."""
    s = ReachSettings(resolution=0.1, seed=3)
    grid = reach_grid(ur5, s)
    cand = candidate_mask(ur5, grid, s)
    assert cand.shape == coarse.reachable.shape
    assert not (coarse.reachable & ~cand).any()
    failed = np.argwhere(cand & ~coarse.reachable)
    assert len(failed) > 50
    rng = np.random.default_rng(5)
    pick = failed[rng.choice(len(failed), 25, replace=False)]
    found = sum(ur5.ik_position(grid.centres(i[None])[0], n_restarts=20, rng=np.random.default_rng(2))[1] for i in pick)
    assert found <= 2
    assert 0.3 < coarse.stats["ik_success_rate"] < 0.9
    assert coarse.stats["n_reachable"] == coarse.n_reachable
    assert coarse.stats["n_candidates"] == int(cand.sum())


# ------------------------------------------------------------------ Domain methods


def test_samples_are_contained_and_uniform_over_voxels(coarse):
    assert isinstance(coarse, Domain) and coarse.convex is False
    rng = np.random.default_rng(7)
    n = 200 * coarse.n_reachable
    S = coarse.sample(rng, n)
    assert S.shape == (n, 3)
    assert coarse.contains(S).all()
    idx, inside = coarse.voxel_index(S)
    assert inside.all()
    flat = np.ravel_multi_index(idx.T, coarse.shape)
    counts = np.bincount(flat, minlength=int(np.prod(coarse.shape)))[coarse.reachable.ravel()]
    assert counts.min() > 0
    expected = n / coarse.n_reachable
    chi2_per_dof = float(((counts - expected) ** 2 / expected).sum() / (len(counts) - 1))
    assert 0.85 < chi2_per_dof < 1.15
    # inside each voxel the offsets are uniform: mean offset near the centre
    off = (S - coarse.origin) / coarse.resolution - idx
    assert np.all(np.abs(off.mean(axis=0) - 0.5) < 0.01)


def test_contains_on_a_hand_made_map():
    m = _tiny_map()
    centres = m.points()
    assert m.contains(centres).all()
    assert m.contains(np.array([-0.1, 0.0, 0.2])).tolist() == [True]  # the min corner belongs to voxel 0
    unreachable_centre = m.origin + (np.array([1, 1, 0]) + 0.5) * m.resolution
    outside = np.array([[-0.2, 0.05, 0.25], [0.21, 0.05, 0.25], [0.0, 0.0, 0.0], [np.nan, 0.0, 0.3]])
    assert not m.contains(np.vstack([unreachable_centre, outside])).any()
    assert m.volume_m3 == pytest.approx(3 * 0.1**3)
    assert np.allclose(m.hi, [0.2, 0.2, 0.4])


def test_ik_seed_is_the_nearest_voxels_solution(coarse):
    P = coarse.points()
    k = [0, len(P) // 2, len(P) - 1]
    assert np.array_equal(coarse.ik_seed(P[k] + 0.01), coarse.q[k].astype(np.float64))
    q = coarse.ik_seed(P[3])
    assert q.shape == (6,) and np.array_equal(q, coarse.q[3])


def test_reach_map_works_as_the_planning_domain(coarse):
    P = coarse.points()
    prob = PlanningProblem(start=P[0], goal=P[-1], domain=coarse)
    assert isinstance(prob.domain, Domain) and prob.domain.convex is False
    # A voxel domain is not convex, which is why the planner tests steered points with contains(): the segment
    # between these two reachable voxels passes the base, where the arm cannot put its tool.
    mid = 0.5 * (P[0] + P[-1])
    assert np.linalg.norm(mid[:2]) < 0.15 and mid[2] < 0.3  # beside the UR5's base column
    assert prob.domain.contains(np.stack([P[0], P[-1], mid])).tolist() == [True, True, False]
    assert [prob.domain.contains_point(*p) for p in (P[0], P[-1], mid)] == [True, True, False]


# ------------------------------------------------------------------ files


def test_save_load_round_trip_and_byte_determinism(coarse, tmp_path):
    a, b = tmp_path / "a.npz", tmp_path / "b" / "b.npz"
    coarse.save(a)
    coarse.save(b)
    assert a.read_bytes() == b.read_bytes()
    m = load_reach_map(a)
    assert np.array_equal(m.reachable, coarse.reachable) and np.array_equal(m.q, coarse.q)
    assert np.array_equal(m.origin, coarse.origin) and m.resolution == coarse.resolution
    assert np.array_equal(m.rotation, coarse.rotation) and m.robot == "ur5"
    assert m.stats == coarse.stats
    assert m.to_bytes() == a.read_bytes()
    with np.load(a) as npz:  # a plain npz for anyone with numpy
        assert npz["reachable"].dtype == bool and npz["q"].dtype == np.float32


def test_load_errors_name_the_file(tmp_path):
    with pytest.raises(BrrtInputError, match="not found"):
        load_reach_map(tmp_path / "missing.npz")
    bad = tmp_path / "corrupt.npz"
    bad.write_bytes(b"PK\x03\x04 not really a zip")
    with pytest.raises(BrrtInputError, match="corrupt.npz"):
        load_reach_map(bad)
    other = tmp_path / "other.npz"
    np.savez(other, x=np.zeros(3))
    with pytest.raises(BrrtInputError, match="not a reach map"):
        load_reach_map(other)
    good = tmp_path / "good.npz"
    _tiny_map().save(good)
    data = bytearray(good.read_bytes())
    (tmp_path / "truncated.npz").write_bytes(bytes(data[: len(data) // 2]))
    with pytest.raises(BrrtInputError, match="truncated.npz"):
        load_reach_map(tmp_path / "truncated.npz")


def test_bad_maps_are_rejected():
    m = _tiny_map()
    with pytest.raises(BrrtInputError, match="joint solutions"):
        ReachMap(origin=m.origin, resolution=0.1, reachable=m.reachable, rotation=np.eye(3), robot="x", q=m.q[:2])
    with pytest.raises(BrrtInputError, match="bool"):
        ReachMap(origin=m.origin, resolution=0.1, reachable=m.reachable.astype(int), rotation=np.eye(3), robot="x",
                 q=m.q)
    with pytest.raises(BrrtInputError, match="no reachable voxel"):
        ReachMap(origin=m.origin, resolution=0.1, reachable=np.zeros((2, 2, 2), bool), rotation=np.eye(3), robot="x",
                 q=np.zeros((0, 6))).sample(np.random.default_rng(0), 3)  # fmt: skip


# ------------------------------------------------------------------ computation settings


def test_compute_is_deterministic(ur5):
    s = ReachSettings(resolution=0.2, seed=11, chunks=3)
    a = compute_reach_map(ur5, s, progress=False)
    b = compute_reach_map(ur5, s, progress=False)
    assert a.n_reachable > 50
    assert a.to_bytes() == b.to_bytes()


@pytest.mark.slow
def test_compute_is_independent_of_the_worker_count(ur5):
    s = ReachSettings(resolution=0.15, seed=11, chunks=3)
    a = compute_reach_map(ur5, s, progress=False)
    c = compute_reach_map(ur5, s, workers=2, progress=False)
    assert a.n_reachable > 100
    assert a.to_bytes() == c.to_bytes()


def test_warm_start_setting_changes_only_the_search(ur5):
    """With or without warm starts the same voxels are found (up to a few on the IK's edge)."""
    warm = compute_reach_map(ur5, ReachSettings(resolution=0.2, warm_start=True), progress=False)
    cold = compute_reach_map(ur5, ReachSettings(resolution=0.2, warm_start=False), progress=False)
    assert warm.stats["settings"]["warm_start"] and not cold.stats["settings"]["warm_start"]
    assert (warm.reachable ^ cold.reachable).sum() <= 0.02 * warm.n_reachable


def test_orientation_settings(ur5):
    R0 = ur5.default_tool_rotation()
    from scipy.spatial.transform import Rotation

    quat = tuple(Rotation.from_matrix(R0).as_quat())
    assert np.allclose(parse_orientation(quat, ur5), R0)
    assert np.allclose(parse_orientation(tuple(R0.ravel()), ur5), R0)
    assert np.allclose(parse_orientation("default", ur5), R0)
    s = from_mapping(ReachSettings, {"orientation": list(quat), "resolution": 0.05}, "reachability")
    assert s.orientation == quat and s.resolution == 0.05
    for bad in ("up", [1.0, 2.0, 3.0], [0.0] * 4, [1.0] * 9):
        with pytest.raises(ConfigError, match="reachability.orientation"):
            from_mapping(ReachSettings, {"orientation": bad}, "reachability")
    with pytest.raises(ConfigError, match="reachability.resolutoin"):
        from_mapping(ReachSettings, {"resolutoin": 0.1}, "reachability")
    with pytest.raises(ConfigError, match="resolution"):
        ReachSettings(resolution=0.0)


def test_a_different_orientation_gives_a_different_map(ur5, coarse):
    down = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])  # tool z pointing down
    m = compute_reach_map(ur5, ReachSettings(resolution=0.1, orientation=tuple(down.ravel()), n_restarts=2),
                          progress=False)
    assert np.allclose(m.rotation, down)
    T = ur5.tool_pose_batch(m.q.astype(np.float64))
    assert np.abs(T[:, :3, :3] - down).max() < 5e-3 and np.abs(T[:, :3, 3] - m.points()).max() < 1e-3
    assert (m.reachable != coarse.reachable).sum() > 50


def test_figures_are_pngs_and_deterministic(coarse):
    a = reach_figure_bytes(coarse, shoulder=np.array([0.0, 0.136, 0.089]))
    b = reach_figure_bytes(coarse, shoulder=np.array([0.0, 0.136, 0.089]))
    assert set(a) == {"rear.png", "bottom.png"}
    for name in a:
        assert a[name][:8] == b"\x89PNG\r\n\x1a\n" and len(a[name]) > 10_000
        assert a[name] == b[name]


def test_contains_point_agrees_with_contains():
    m = _tiny_map()
    rng = np.random.default_rng(0)
    P = np.vstack([
        rng.uniform(m.origin - 0.15, m.hi + 0.15, size=(4000, 3)),  # inside, outside, around the map
        m.origin + rng.integers(0, 5, size=(200, 3)) * m.resolution,  # exactly on voxel faces
        [[np.nan, 0.05, 0.25], [np.inf, 0.05, 0.25], [-0.1, 0.0, 0.2]],
    ])  # fmt: skip
    fast = np.array([m.contains_point(*map(float, p)) for p in P])
    assert np.array_equal(fast, m.contains(P))
    assert 0 < fast.sum() < len(P)  # the sample exercises both answers


def test_planner_uses_the_fast_path_with_identical_results(coarse):
    """RRT* over the reach map: the compiled loop reading the voxel table, the contains_point callback and only
    contains() grow the same tree and path."""
    from brrt.planning import GoalBiasedSampler, PlanningProblem, RRTStarSettings, solve
    from brrt.planning.collision import SceneChecker
    from brrt.geometry.scene import Box, Obstacle, Pose, Scene

    class ArraysOnly:  # the reach map without its scalar fast path
        convex = False

        def __init__(self, m):
            self.sample, self.contains = m.sample, m.contains

    class PointCallback(ArraysOnly):  # contains_point, but no voxel table: the loop calls back into Python
        def __init__(self, m, calls):
            super().__init__(m)
            self._m, self._calls = m, calls

        def contains_point(self, x, y, z):
            self._calls.append(1)
            return self._m.contains_point(x, y, z)

    P = coarse.points()
    start, goal = P[0], P[len(P) - 1]
    mid = 0.5 * (start + goal)
    scene = Scene((Obstacle("block", Box((0.12, 0.12, 0.12)), Pose(tuple(mid))),), name="block")
    calls: list[int] = []
    reach_map_calls: list[int] = []
    orig = coarse.contains_point
    out = []
    for dom in (coarse, PointCallback(coarse, calls), ArraysOnly(coarse)):
        if dom is coarse:  # count any Python call the loop would make to the reach map's own point test
            object.__setattr__(dom, "contains_point", lambda x, y, z: reach_map_calls.append(1) or orig(x, y, z))
        try:
            r = solve(PlanningProblem(start, goal, dom), SceneChecker(scene, 0.03), GoalBiasedSampler(dom, goal),
                      RRTStarSettings(step=0.05, max_iterations=400, time_limit_s=30), np.random.default_rng(4))
        finally:
            if dom is coarse:
                object.__delattr__(dom, "contains_point")
        out.append(r)
    assert not reach_map_calls  # the compiled loop read the voxel table itself
    assert len(calls) > 100  # the callback domain was asked about every steered point
    for b in out[1:]:
        a = out[0]
        assert a.iterations == b.iterations and a.tree_size == b.tree_size
        assert np.array_equal(a.tree_positions, b.tree_positions) and np.array_equal(a.waypoints, b.waypoints)
