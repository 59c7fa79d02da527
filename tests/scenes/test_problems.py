from __future__ import annotations

import warnings

import numpy as np
import pytest

from brrt.errors import BrrtInputError
from brrt.geometry.scene import Obstacle, Pose, Scene
from brrt.planning.collision import SceneChecker
from brrt.scenes.families import FAMILIES, generate_scene
from brrt.scenes.problems import (
    PassageConnectivity,
    Problem,
    ProblemSamplingError,
    ProblemSamplingWarning,
    ik_reachable,
    problem_stats,
    requires_passage,
    sample_problems,
    sampling_regions,
)

N = 6


def _setup(family, seed, params):
    sc = generate_scene(family, np.random.default_rng(seed), params)
    return sc, SceneChecker(sc, params.tool_radius)


def _sample(sc, ch, params, reachable, seed=0, n=N, **kw):
    return sample_problems(sc, n, np.random.default_rng(seed), checker=ch, reachable=reachable,
                           tool_radius=params.tool_radius, **kw)


def _in_box(p, box) -> bool:
    lo, hi = box
    return bool(np.all(np.asarray(p) >= lo - 1e-12) and np.all(np.asarray(p) <= hi + 1e-12))


@pytest.mark.parametrize("family", FAMILIES)
def test_problems_are_free_reachable_far_apart_and_blocked(family, params, reachable):
    for seed in range(2):
        sc, ch = _setup(family, seed, params)
        probs = _sample(sc, ch, params, reachable, seed=seed, min_distance=0.2)
        assert len(probs) == N
        S = np.array([p.start for p in probs])
        G = np.array([p.goal for p in probs])
        assert ch.points_free(S).all() and ch.points_free(G).all()
        assert reachable(S).all() and reachable(G).all()
        assert not ch.segments_free(S, G).any()  # every straight start-goal segment is blocked
        assert np.all(np.linalg.norm(G - S, axis=1) >= 0.2)
        A, B = sampling_regions(sc)
        for p in probs:
            assert (_in_box(p.start, A) and _in_box(p.goal, B)) or (_in_box(p.start, B) and _in_box(p.goal, A))
            assert p.family == family and p.scene_id == sc.name
        assert len({p.id for p in probs}) == N and len({p.seed for p in probs}) == N


def test_which_region_is_the_start_is_random(params, reachable):
    sc, ch = _setup("narrow_circular", 0, params)
    probs = _sample(sc, ch, params, reachable, n=16)
    A, _ = sampling_regions(sc)
    in_a = [_in_box(p.start, A) for p in probs]
    assert any(in_a) and not all(in_a)


def test_sampling_is_deterministic(params, reachable):
    sc, ch = _setup("short_cluttered", 2, params)
    a = _sample(sc, ch, params, reachable, seed=7)
    b = _sample(sc, SceneChecker(sc, params.tool_radius), params, reachable, seed=7)
    c = _sample(sc, ch, params, reachable, seed=8)
    assert a == b
    assert a != c


def test_random_clutter_falls_back_to_the_workspace(params, reachable):
    sc, ch = _setup("random_clutter", 1, params)
    A, B = sampling_regions(sc)
    np.testing.assert_allclose(A[0], params.workspace[0])
    np.testing.assert_allclose(B[1], params.workspace[1])
    bare = Scene(sc.obstacles, name="bare", metadata={"family": "random_clutter"})
    with pytest.raises(BrrtInputError, match="workspace"):
        sampling_regions(bare)


def test_reachability_is_enforced(params):
    sc, ch = _setup("elongated_human", 0, params)
    calls = []

    def only_low(P):  # reachable only below z = 0.3
        calls.append(len(P))
        return np.asarray(P)[:, 2] < 0.3

    probs = _sample(sc, ch, params, only_low)
    assert calls and len(probs) == N
    assert all(p.start[2] < 0.3 and p.goal[2] < 0.3 for p in probs)


def test_shortfall_warns_or_raises(params, reachable):
    empty = Scene((), name="empty", metadata={"family": "random_clutter",
                                              "workspace": [list(params.workspace[0]), list(params.workspace[1])]})
    ch = SceneChecker(empty, params.tool_radius)
    with pytest.warns(ProblemSamplingWarning, match="found 0 of 3"):
        assert _sample(empty, ch, params, reachable, n=3, max_tries=200) == []
    with pytest.raises(ProblemSamplingError, match="found 0 of 3"):
        _sample(empty, ch, params, reachable, n=3, max_tries=200, strict=True)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert _sample(empty, ch, params, reachable, n=0) == []


def test_bad_arguments(params, reachable):
    sc, ch = _setup("narrow_circular", 0, params)
    with pytest.raises(BrrtInputError, match="tool_radius"):
        sample_problems(sc, 2, np.random.default_rng(0), checker=ch, reachable=reachable, tool_radius=0.08)
    with pytest.raises(BrrtInputError, match="n must be"):
        _sample(sc, ch, params, reachable, n=-1)


def test_checker_with_only_segment_free_works(params, reachable):
    sc, ch = _setup("narrow_circular", 1, params)

    class Minimal:  # only the single-segment API
        tool_radius = ch.tool_radius

        def points_free(self, P):
            return ch.points_free(P)

        def segment_free(self, a, b):
            return ch.segment_free(a, b)

    assert _sample(sc, Minimal(), params, reachable, seed=3) == _sample(sc, ch, params, reachable, seed=3)


def test_problem_dict_round_trip_and_validation():
    p = Problem("s-000", "s", "narrow_circular", (0.3, 0.1, 0.4), (0.7, -0.1, 0.3), 12345)
    d = p.to_dict()
    assert d == {"id": "s-000", "scene_id": "s", "family": "narrow_circular", "start": [0.3, 0.1, 0.4],
                 "goal": [0.7, -0.1, 0.3], "seed": 12345}
    assert Problem.from_dict(d) == p
    assert Problem.from_dict({**d, "scene": "s"}) == p  # the alias synthesis writes into problems.json
    assert p.distance == pytest.approx(np.linalg.norm([0.4, -0.2, -0.1]))
    with pytest.raises(BrrtInputError, match="unknown keys"):
        Problem.from_dict({**d, "colour": 1})
    with pytest.raises(BrrtInputError, match="missing keys"):
        Problem.from_dict({k: v for k, v in d.items() if k != "goal"})
    with pytest.raises(BrrtInputError, match="disagree"):
        Problem.from_dict({**d, "scene": "other"})
    with pytest.raises(BrrtInputError, match="'start'"):
        Problem.from_dict({**d, "start": [0, 0, float("nan")]})
    with pytest.raises(BrrtInputError, match="seed"):
        Problem.from_dict({**d, "seed": -1})


def test_problem_stats():
    ps = [Problem(f"a-{i}", "a" if i < 2 else "b", "x", (0, 0, 0), (i + 1.0, 0, 0), i) for i in range(3)]
    st = problem_stats(ps)
    assert st["count"] == 3 and st["n_scenes"] == 2 and st["families"] == {"x": 3}
    assert (st["distance_min"], st["distance_mean"], st["distance_max"]) == pytest.approx((1.0, 2.0, 3.0))
    empty = problem_stats([])
    assert empty["count"] == 0 and empty["distance_mean"] is None


def test_ik_reachable_prefers_batch_and_falls_back_to_single():
    class Single:
        def __init__(self):
            self.calls = 0

        def default_tool_rotation(self):
            return np.eye(3)

        def ik_position(self, p, rotation, q0=None, rng=None):
            self.calls += 1
            return np.zeros(6), bool(p[0] > 0)

    class Batch(Single):
        def ik_batch(self, P, rotation, q0s=None, rng=None):
            return np.zeros((len(P), 6)), np.asarray(P)[:, 0] > 0

    P = np.array([[0.5, 0, 0.2], [-0.5, 0, 0.2]])
    s, b = Single(), Batch()
    assert ik_reachable(s)(P).tolist() == [True, False] and s.calls == 2
    assert ik_reachable(b)(P).tolist() == [True, False] and b.calls == 0
    assert ik_reachable(b)(np.zeros((0, 3))).shape == (0,)


def test_real_ur5_ik_problems(ur5):
    from brrt.scenes.families import FamilyParams

    params = FamilyParams.for_robot(ur5, tool_radius=0.05)
    assert params.reach == pytest.approx(ur5.reach_radius())
    reach = ik_reachable(ur5, q0=ur5.q_home)
    home = ur5.tool_position(ur5.q_home)
    assert reach(np.array([home, [3.0, 0.0, 0.0]])).tolist() == [True, False]
    rot = ur5.default_tool_rotation()
    for family in ("narrow_circular", "elongated_human"):
        sc, ch = _setup(family, 0, params)
        probs = _sample(sc, ch, params, reach, n=3)
        assert len(probs) == 3
        for p in probs:
            for pt in (p.start, p.goal):
                q, ok = ur5.ik_position(np.array(pt), rot, q0=ur5.q_home)
                assert ok
                np.testing.assert_allclose(ur5.tool_position(q), pt, atol=1e-3)


# ------------------------------------------------------------------------------------ passages are required
PASSAGE_FAMILIES = [f for f in FAMILIES if f != "random_clutter"]


def _label_grid(sc, ch, res, plugged: bool):
    """An independent occupancy grid (its own code, no forced paths) over the regions' box, 6-connected labels."""
    from scipy import ndimage

    m = sc.metadata
    boxes = [np.asarray(m[k], dtype=float) for k in ("workspace", "start_region", "goal_region")]
    lo = np.min([b[0] for b in boxes], axis=0) - res
    hi = np.max([b[1] for b in boxes], axis=0) + res
    axes = [np.arange(lo[i] + res / 2, hi[i], res) for i in range(3)]
    P = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    free = ch.points_free(P)
    if plugged:
        for pl in m["passage_plugs"]:
            a, b = np.asarray(pl["a"]), np.asarray(pl["b"])
            t = np.clip((P - a) @ (b - a) / max((b - a) @ (b - a), 1e-18), 0, 1)
            free &= np.linalg.norm(P - a - t[:, None] * (b - a), axis=1) > pl["radius"]
    shape = tuple(len(a) for a in axes)
    labels, _ = ndimage.label(free.reshape(shape))

    def label_of(q):
        idx = np.clip(np.floor((np.asarray(q) - lo) / res).astype(int), 0, np.array(shape) - 1)
        best, lab = np.inf, 0  # nearest labelled voxel centre within 2 voxels
        for off in np.stack(np.meshgrid(*[np.arange(-2, 3)] * 3, indexing="ij"), -1).reshape(-1, 3):
            j = idx + off
            if np.all(j >= 0) and np.all(j < shape) and labels[tuple(j)]:
                d = np.linalg.norm(lo + res * (j + 0.5) - q)
                if d < best:
                    best, lab = d, labels[tuple(j)]
        return lab

    return label_of


@pytest.mark.parametrize("family,res", [("elongated_human", 0.01), ("narrow_circular", 0.015),
                                        ("short_cluttered", 0.015)])
def test_required_passage_problems_are_cut_by_the_plugs_on_a_finer_grid(family, res, params, reachable):
    """With require_passage, every problem is connected with the openings open and cut with them plugged, as an
    independent finer grid sees (1 cm on one scene, 1.5 cm on the others, against the sampler's 2 cm).

    The independent grid draws no paths through the openings, so it is only sure to see an opening whose free
    half-width for the tool centre exceeds half its voxel diagonal: the first such scene is used."""
    for seed in range(20):
        sc, ch = _setup(family, seed, params)
        if min(sc.metadata["passage_widths"]) / 2 - params.tool_radius > 0.5 * np.sqrt(3) * res:
            break
    else:
        pytest.fail(f"no {family} scene among 20 seeds has an opening the {res} m grid is sure to see")
    probs = _sample(sc, ch, params, reachable, n=5, require_passage=True)
    assert len(probs) == 5
    opened, plugged = _label_grid(sc, ch, res, False), _label_grid(sc, ch, res, True)
    for p in probs:
        assert opened(p.start) and opened(p.start) == opened(p.goal), p
        assert plugged(p.start) and plugged(p.goal) and plugged(p.start) != plugged(p.goal), p


@pytest.mark.parametrize("family", PASSAGE_FAMILIES)
def test_most_scenes_give_five_required_passage_problems(family, params, reachable):
    ok = 0
    for seed in range(1, 7):
        sc, ch = _setup(family, seed, params)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ProblemSamplingWarning)
            probs = _sample(sc, ch, params, reachable, seed=seed, n=5, require_passage=True, max_tries=2000)
        ok += len(probs) == 5
        conn = PassageConnectivity(sc, ch)
        S, G = np.array([p.start for p in probs]).reshape(-1, 3), np.array([p.goal for p in probs]).reshape(-1, 3)
        assert conn.filter(S, G).all()
        assert not ch.segments_free(S, G).any()
    assert ok >= 5, f"{family}: only {ok} of 6 scenes gave 5 required-passage problems"


def test_required_passage_sampling_is_deterministic_and_a_subset_of_the_rule(params, reachable):
    sc, ch = _setup("elongated_human", 3, params)
    a = _sample(sc, ch, params, reachable, seed=5, n=4, require_passage=True)
    b = _sample(sc, SceneChecker(sc, params.tool_radius), params, reachable, seed=5, n=4, require_passage=True)
    assert a == b and len(a) == 4
    conn = PassageConnectivity(sc, ch)
    c = _sample(sc, ch, params, reachable, seed=5, n=4, require_passage=True, connectivity=conn)
    assert c == a  # a prebuilt connectivity gives the same answer
    assert all(requires_passage(sc, p.start, p.goal, ch) for p in a)


def test_require_passage_is_ignored_without_passages(params, reachable):
    sc, ch = _setup("random_clutter", 1, params)
    assert (_sample(sc, ch, params, reachable, seed=2, require_passage=True)
            == _sample(sc, ch, params, reachable, seed=2))


def test_connectivity_sees_a_way_round_an_unlisted_opening(params):
    """A wall with two holes: with only one listed as a passage, the other is a way round (not required);
    with both listed, crossing the wall requires a passage; an end inside a plug requires nothing."""
    from brrt.scenes.families import plate_with_holes_mesh

    holes = [(0.0, 0.0, 0.08), (0.3, 0.1, 0.08)]  # (y, z) in the wall's plane, radius
    wall = Obstacle("wall", plate_with_holes_mesh(1.4, 1.0, 0.02, holes, 32), Pose((0.6, 0.0, 0.4)))
    pts = [[0.6, y, 0.4 + z] for y, z, _ in holes]
    ws = [[0.3, -0.5, 0.0], [0.9, 0.5, 0.8]]

    def scene(listed):
        meta = {"family": "narrow_circular", "workspace": ws, "passages": [pts[i] for i in listed],
                "passage_widths": [0.16 for _ in listed]}
        return Scene((wall,), name="two_holes", metadata=meta)

    start, goal = [0.4, 0.0, 0.4], [0.8, 0.0, 0.4]
    one, both = scene([0]), scene([0, 1])
    ch = SceneChecker(one, 0.05)
    assert not requires_passage(one, start, goal, ch)
    conn = PassageConnectivity(both, ch)
    assert conn.requires_passage(start, goal)
    assert conn.filter([start, start, pts[0]], [goal, [0.4, 0.3, 0.4], goal]).tolist() == [True, False, False]
    assert not conn.requires_passage(start, [5.0, 0.0, 0.4])  # outside the grid


@pytest.mark.parametrize("family", ["elongated_human", "narrow_circular", "short_cluttered"])
def test_opening_points_cover_every_opening_with_free_points(family, params):
    from brrt.scenes.problems import opening_points

    for seed in range(4):
        sc, ch = _setup(family, seed, params)
        meta = sc.metadata
        mids = opening_points(sc, through=False)
        pts = opening_points(sc)
        # One narrowest point per plug (a shared path through two walls adds nothing), plus each path's two ends.
        assert len(mids) == len(meta["passage_plugs"])
        assert len(mids) < len(pts) <= 3 * len(mids)
        # The metadata's passages (the openings within reach) are among them, at the same spots.
        for q in meta["passages"]:
            assert np.min(np.linalg.norm(mids - np.asarray(q), axis=1)) < 1e-9
        # Every point is free for the tool: an oracle bottleneck the planner can actually reach.
        assert ch.points_free(pts).all()
        # The domain filter keeps exactly the points inside it.
        lo, hi = (np.asarray(v) for v in meta["workspace"])
        inside = np.all((pts >= lo) & (pts <= hi), axis=1)
        kept = opening_points(sc, lambda P: np.all((P >= lo) & (P <= hi), axis=1))
        assert np.array_equal(kept, pts[inside])
        assert np.array_equal(opening_points(sc), pts)  # deterministic
