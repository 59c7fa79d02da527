import coal
import numpy as np
import pytest

from brrt.geometry import octree as octree_mod
from brrt.geometry.scene import Box, Obstacle, Pose, Scene
from brrt.planning.collision import OctreeChecker, SceneChecker
from brrt.planning.distance import scene_distance

from planning_scenes import TOOL_R, box_with_slot, mixed_primitives, wall_with_hole


def thin_wall_scene() -> Scene:
    return Scene((Obstacle("wall", Box((0.01, 0.4, 0.4)), Pose((0.0, 0.0, 0.0))),), name="thin")


def test_exact_edge_check_catches_a_thin_wall_both_endpoints_miss():
    c = SceneChecker(thin_wall_scene(), TOOL_R)
    a, b = np.array([-0.15, 0.0, 0.0]), np.array([0.15, 0.0, 0.0])
    assert c.point_free(a) and c.point_free(b)
    assert not c.segment_free(a, b)
    # A fine discretisation at the step the endpoints alone represent (0.3 m) would miss it; going around is free.
    assert c.segment_free(a + [0, 0.25, 0], b + [0, 0.25, 0])
    # Sphere radius matters: a segment passing 1.5 cm above the wall's top edge collides only with the tool radius.
    top = 0.2 + 0.015
    assert not c.segment_free([-0.15, 0, top], [0.15, 0, top])
    assert SceneChecker(thin_wall_scene(), 0.01).segment_free([-0.15, 0, top], [0.15, 0, top])


def test_segment_orientations_and_degenerate_segments():
    c = SceneChecker(thin_wall_scene(), TOOL_R)
    # Segments along every axis direction (including -z, the quaternion's singular case) through the wall.
    centre = np.zeros(3)
    for d in np.vstack([np.eye(3), -np.eye(3)]):
        assert not c.segment_free(centre - 0.1 * d + [0.0, 0.0, 0.0], centre + 0.1 * d)
    # Parallel to the wall, just clear of it (x = 0.005 + r + 1 mm), in both z directions.
    x = 0.005 + TOOL_R + 0.001
    assert c.segment_free([x, 0, -0.1], [x, 0, 0.1]) and c.segment_free([x, 0, 0.1], [x, 0, -0.1])
    assert not c.segment_free([x - 0.002, 0, 0.1], [x - 0.002, 0, -0.1])
    # A zero-length segment is a point check.
    assert c.segment_free([0.2, 0, 0], [0.2, 0, 0]) and not c.segment_free([0, 0, 0], [0, 0, 0])


def test_batched_equals_single_and_counts_checks():
    c = SceneChecker(mixed_primitives(), TOOL_R)
    rng = np.random.default_rng(3)
    A = rng.uniform(-0.5, 0.5, (300, 3))
    B = A + rng.normal(0, 0.08, (300, 3))
    n0 = c.n_checks
    batch = c.segments_free(A, B)
    assert c.n_checks - n0 == 300
    single = np.array([c.segment_free(a, b) for a, b in zip(A, B)])
    assert np.array_equal(batch, single)
    assert 0.1 < batch.mean() < 0.95  # the test exercises both outcomes
    assert np.array_equal(c.points_free(A), np.array([c.point_free(a) for a in A]))
    # Broadcasting one end point against many.
    assert np.array_equal(c.segments_free(A[:10], B[0]), np.array([c.segment_free(a, B[0]) for a in A[:10]]))


@pytest.mark.parametrize("make", [mixed_primitives, box_with_slot, wall_with_hole])
def test_fcl_agrees_with_the_analytic_distances(make):
    scene = make()
    c = SceneChecker(scene, TOOL_R)
    rng = np.random.default_rng(7)
    P = rng.uniform(-0.5, 0.5, (2000, 3))
    analytic = scene_distance(P, scene) - TOOL_R
    free = c.points_free(P)
    decided = np.abs(analytic) > 1e-6
    assert np.array_equal(free[decided], analytic[decided] > 0)
    # Clearance: fcl's (signed, for primitives) distance matches the analytic one outside obstacles.
    sel = np.flatnonzero(analytic > 1e-3)[:200]
    assert np.allclose(c.clearances(P[sel]), analytic[sel], atol=1e-4)
    inside = np.flatnonzero(analytic < -1e-3)[:50]
    assert np.all(c.clearances(P[inside]) <= 0)


def test_segments_agree_with_dense_analytic_sampling():
    scene = mixed_primitives()
    c = SceneChecker(scene, TOOL_R)
    rng = np.random.default_rng(11)
    A = rng.uniform(-0.5, 0.5, (400, 3))
    B = A + rng.normal(0, 0.1, (400, 3))
    free = c.segments_free(A, B)
    t = np.linspace(0, 1, 200)
    for a, b, f in zip(A, B, free):
        clear = (scene_distance(a + t[:, None] * (b - a), scene) - TOOL_R).min()
        if f:
            assert clear > -1e-6
        else:  # colliding capsule: the dense samples come within the sampling gap of the obstacle
            assert clear < np.linalg.norm(b - a) / 199


def test_empty_scene_is_free():
    c = SceneChecker(Scene(()), TOOL_R)
    assert c.point_free([0, 0, 0]) and c.segment_free([0, 0, 0], [1, 1, 1])
    assert c.clearance([0, 0, 0]) == np.inf


def test_octree_checker_coal_interface():
    res = 0.02
    # A 20 cm square wall of points at x = 0 with a hole in the middle.
    g = np.arange(-0.1, 0.1001, res / 2)
    yy, zz = np.meshgrid(g, g)
    pts = np.stack([np.zeros(yy.size), yy.ravel(), zz.ravel()], axis=1)
    pts = pts[np.max(np.abs(pts[:, 1:]), axis=1) > 0.05]
    c = OctreeChecker(coal.makeOctree(pts, res), 0.01)
    assert not c.point_free([0, 0.08, 0.0])
    assert c.point_free([0.1, 0.0, 0.0]) and c.point_free([0.0, 0.0, 0.0])
    assert not c.segment_free([-0.1, 0.08, 0], [0.1, 0.08, 0])
    assert c.segment_free([-0.1, 0.0, 0.0], [0.1, 0.0, 0.0])  # through the hole
    # The wall's points at x = 0 lie on a voxel boundary and fill the voxel [0, res]: its faces are at x = 0 and
    # x = res, so the tool sphere's clearance is 0.1 - res - r from +x and 0.1 - r from -x.
    assert c.clearance([0.1, 0.08, 0.0]) == pytest.approx(0.1 - res - 0.01, abs=1e-9)
    assert c.clearance([-0.1, 0.08, 0.0]) == pytest.approx(0.1 - 0.01, abs=1e-9)
    assert c.clearance([0.0, 0.08, 0.0]) == 0.0
    assert np.array_equal(c.points_free([[0, 0.08, 0], [0.1, 0, 0]]), [False, True])
    assert c.n_checks > 0


def test_octree_checker_fcl_backend_agrees_with_coal():
    res = 0.02
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.2, 0.2, (300, 3))
    fc = OctreeChecker(octree_mod.fcl_octree(octree_mod.octree_bytes(pts, res)), 0.01)
    cc = OctreeChecker(coal.makeOctree(pts, res), 0.01)
    Q = rng.uniform(-0.3, 0.3, (300, 3))
    a, b = fc.points_free(Q), cc.points_free(Q)
    assert 0.5 < a.mean() < 0.99
    # Both hold the same occupied voxels (coal's grid and OctoMap keys align at the origin).
    assert np.array_equal(a, b)
    np.testing.assert_allclose([fc.clearance(q) for q in Q[:50]], [cc.clearance(q) for q in Q[:50]], atol=1e-9)
    assert not fc.point_free(pts[0]) and fc.point_free([0.29, 0.29, 0.29])


def _brute_force(c: SceneChecker, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """fcl on every obstacle, no broad phase: the reference for the prefilters."""
    import fcl

    from brrt.planning.collision import _quat_z_to

    out = []
    for a, b in zip(A, B):
        L = float(np.linalg.norm(b - a))
        if L <= 1e-12:
            c._sphere.setTranslation(a)
            probe = c._sphere
        else:
            c._capsule_geom.lz = L
            c._capsule.setQuatRotation(_quat_z_to(*((b - a) / L)))
            c._capsule.setTranslation(0.5 * (a + b))
            probe = c._capsule
        out.append(not any(fcl.collide(probe, o, fcl.CollisionRequest(), fcl.CollisionResult()) for o in c._objects))
    return np.array(out)


def test_oriented_box_prefilter_never_changes_fcls_answer():
    from brrt.scenes.families import generate_scene

    # A yawed mesh wall with holes (its world AABB is much fatter than the wall) and rotated primitives.
    scene = generate_scene("narrow_circular", np.random.default_rng(3))
    r = float(scene.metadata["tool_radius"])
    c = SceneChecker(scene, r)
    assert any(o is not None for o in c._obb)
    lo, hi = (np.asarray(v) for v in scene.metadata["workspace"])
    rng = np.random.default_rng(0)
    passages = np.asarray(scene.metadata["passages"])
    A = np.concatenate([rng.uniform(lo, hi, (600, 3)), passages[rng.integers(0, len(passages), 400)]
                        + rng.normal(0, 0.04, (400, 3))])
    B = A + rng.normal(0, 0.04, A.shape)
    single = np.array([c.segment_free(a, b) for a, b in zip(A, B)])
    ref = _brute_force(c, A, B)
    assert np.array_equal(single, ref)
    assert np.array_equal(c.segments_free(A, B), ref)
    assert 0.05 < ref.mean() < 0.95
    pts = np.array([c.point_free(a) for a in A])
    assert np.array_equal(pts, _brute_force(c, A, A)) and np.array_equal(c.points_free(A), pts)
    # The prefilter does skip fcl calls away from the wall.
    n0 = c.n_narrow
    for a, b in zip(A, B):
        c.segment_free(a, b)
    assert c.n_narrow - n0 < 0.9 * len(A)

    q = (0.0, 0.3, 0.2, float(np.sqrt(1 - 0.13)))
    mixed = Scene((Obstacle("tilted", Box((0.05, 0.4, 0.3)), Pose((0.0, 0.0, 0.0), q)),), name="tilted")
    c2 = SceneChecker(mixed, TOOL_R)
    A = rng.uniform(-0.3, 0.3, (800, 3))
    B = A + rng.normal(0, 0.05, A.shape)
    ref = _brute_force(c2, A, B)
    assert np.array_equal(np.array([c2.segment_free(a, b) for a, b in zip(A, B)]), ref)
    assert np.array_equal(c2.segments_free(A, B), ref)


def test_exact_primitive_tests_and_cell_memo_agree_with_fcl_and_skip_it():
    """The plain-float primitive tests (spheres, capsules, cylinders, boxes, rotated and not) and the broad phase's
    cell memo give fcl's answer on every query near the surfaces, and leave most of them to no fcl call."""
    from brrt.geometry.scene import Capsule, Cylinder, Sphere

    tilt = (0.2, -0.3, 0.1, float(np.sqrt(1 - 0.14)))
    scene = Scene(
        (
            Obstacle("floor", Box((1.0, 1.0, 0.02)), Pose((0.0, 0.0, -0.01))),
            Obstacle("person", Cylinder(0.12, 0.6), Pose((0.15, 0.1, 0.3))),
            Obstacle("capsule", Capsule(0.08, 0.4), Pose((-0.15, 0.1, 0.3))),
            Obstacle("ball", Sphere(0.07), Pose((0.0, -0.2, 0.2))),
            Obstacle("tilted_cyl", Cylinder(0.05, 0.3), Pose((-0.2, -0.2, 0.3), tilt)),
            Obstacle("tilted_box", Box((0.2, 0.05, 0.15)), Pose((0.2, -0.2, 0.35), tilt)),
            Obstacle("box", Box((0.1, 0.3, 0.1)), Pose((0.0, 0.3, 0.05))),
        ),
        name="primitives",
    )
    c = SceneChecker(scene, TOOL_R)
    rng = np.random.default_rng(7)
    centres = np.array([o.pose.position for o in scene.obstacles[1:]])
    # Points near every surface (and some anywhere), segments of a planner step or so, some long ones.
    A = np.concatenate([centres[rng.integers(0, len(centres), 3000)] + rng.normal(0, 0.12, (3000, 3)),
                        rng.uniform([-0.5, -0.5, -0.05], [0.5, 0.5, 0.7], (1000, 3))])
    B = A + rng.normal(0, 0.04, A.shape)
    B[:200] = A[:200] + rng.normal(0, 0.4, (200, 3))
    ref = _brute_force(c, A, B)
    assert 0.2 < ref.mean() < 0.8
    assert np.array_equal(np.array([c.segment_free(a, b) for a, b in zip(A, B)]), ref)
    assert np.array_equal(c.segments_free(A, B), ref)
    pts = _brute_force(c, A, A)
    assert np.array_equal(np.array([c.point_free(a) for a in A]), pts)
    assert np.array_equal(c.points_free(A), pts)
    # Most narrow-phase queries were decided without fcl, and the memo holds entries.
    assert c.n_fcl < 0.5 * c.n_narrow and len(c._cells) > 0
    # A micrometre decides: a tool centre just inside / outside r + R of a capsule's axis, or r above a box.
    assert not c.point_free([-0.15 + 0.08 + TOOL_R - 1e-6, 0.1, 0.3])
    assert c.point_free([-0.15 + 0.08 + TOOL_R + 1e-6, 0.1, 0.3])
    assert not c.segment_free([-0.45, -0.45, TOOL_R - 1e-6], [0.45, -0.45, TOOL_R - 1e-6])
    assert c.segment_free([-0.45, -0.45, TOOL_R + 1e-6], [0.45, -0.45, TOOL_R + 1e-6])


# ------------------------------------------------------------------ the native narrow phase (_rrtcore.prims)
def _python_segment_free(checker, a, b):
    """The Python broad phase + _prim_decides + fcl: the reference for SceneChecker's native segment_free."""
    from brrt.planning.collision import _BroadPhaseChecker

    return _BroadPhaseChecker.segment_free(checker, a, b)


@pytest.mark.parametrize("family", ["elongated_human", "narrow_circular", "short_cluttered"])
def test_native_segment_free_agrees_with_python_and_fcl_near_surfaces(family):
    from brrt.scenes.families import generate_scene

    scene = generate_scene(family, np.random.default_rng(7))
    r = float(scene.metadata["tool_radius"])
    c = SceneChecker(scene, r)
    lo, hi = (np.asarray(v) for v in scene.metadata["workspace"])
    rng = np.random.default_rng(0)
    P = lo + rng.random((6000, 3)) * (hi - lo)
    P = P[np.abs(c.clearances(P)) < 0.01][:600]  # near a surface: where a wrong answer would show
    D = rng.normal(size=P.shape)
    D /= np.linalg.norm(D, axis=1, keepdims=True)
    B = P + D * rng.choice([0.0, 0.003, 0.02, 0.06], size=len(P))[:, None]
    native = np.array([c.segment_free(a, b) for a, b in zip(P, B)])
    python = np.array([_python_segment_free(c, a, b) for a, b in zip(P, B)])
    assert len(P) > 300 and 0.2 < (~python).mean() < 0.98  # a real mix of hits and misses
    assert np.array_equal(native, python)


def test_native_box_corner_and_mesh_tests_decide_exactly_away_from_touching():
    """Box edges/corners and mesh triangles are the cases the Python narrow phase hands to fcl; the native one
    decides them by exact distance. A segment passing a corner (or a tetrahedron's vertex) at r - 0.1 mm hits,
    at r + 0.1 mm misses, and the native checker answers as fcl does, without asking fcl."""
    from planning_scenes import tetra

    r = 0.02
    rot = (float(np.sin(np.pi / 10)), 0.0, float(np.sin(np.pi / 10)), float(np.cos(np.pi / 10)))
    box = Scene((Obstacle("b", Box((0.2, 0.1, 0.3)), Pose((0.1, -0.05, 0.2), rot)),))
    tet = Scene((Obstacle("t", tetra(0.3), Pose((0.0, 0.0, 0.0))),))
    for scene in (box, tet):
        c = SceneChecker(scene, r)
        ob = scene.obstacles[0]
        R = np.asarray(ob.pose.rotation)
        if isinstance(ob.shape, Box):
            h = 0.5 * np.asarray(ob.shape.size)
            corner_local, out_local = h, h / np.linalg.norm(h)
        else:
            corner_local, out_local = np.array([0.3, 0.0, 0.0]), np.array([1.0, -1.0, -1.0]) / np.sqrt(3)
        corner = R @ corner_local + ob.pose.position
        out = R @ out_local  # pointing away from the solid at the corner
        side = np.cross(out, [0.0, 0.0, 1.0])
        side /= np.linalg.norm(side)
        for gap, want_free in ((r - 1e-4, False), (r + 1e-4, True)):
            mid = corner + gap * out  # the segment's nearest point to the corner, the corner its nearest solid point
            a, b = mid - 0.05 * side, mid + 0.05 * side
            fcl0 = c.n_fcl
            assert c.segment_free(a, b) is want_free
            assert c.n_fcl == fcl0  # decided natively
            assert _python_segment_free(c, a, b) is want_free  # fcl's answer


_TOUCH_SCRIPT = r"""
import json, sys
import numpy as np
from brrt.geometry.scene import Box, Capsule, Cylinder, Obstacle, Pose, Scene
from brrt.planning.collision import SceneChecker
from brrt.planning.distance import scene_distance

R = 0.05
rc, hc = 0.096139247922056136897, 0.16360915767752748362
c0 = np.array([0.88354063954497852329, -0.51206110539117843938, 0.08180457883876374181])
q = (0.3, -0.2, 0.1, 0.927)
q = tuple(np.array(q) / np.linalg.norm(q))
scene = Scene((
    Obstacle("upright", Cylinder(rc, hc), Pose(tuple(c0))),
    Obstacle("tilted", Cylinder(rc, hc), Pose((0.3, 0.4, 0.2), q)),
    Obstacle("capsule", Capsule(0.07, 0.2), Pose((-0.4, 0.1, 0.3))),
    Obstacle("slab", Box((0.4, 0.4, 0.05)), Pose((0.88, -0.51, -0.2))),
), name="touching")
checker = SceneChecker(scene, R)
rng = np.random.default_rng(0)
pts = []
for ob, r, h in ((scene.obstacles[0], rc, hc), (scene.obstacles[1], rc, hc), (scene.obstacles[2], 0.07, 0.2)):
    ang = rng.uniform(0, 2 * np.pi, 200)
    z = rng.uniform(-h / 2, h / 2, 200)
    gap = rng.choice([0.0, 1e-12, -1e-12, 1e-11, -1e-11], 200)
    local = np.stack([(r + R + gap) * np.cos(ang), (r + R + gap) * np.sin(ang), z], axis=1)
    pts.append(local @ ob.pose.rotation.T + np.asarray(ob.pose.position))
P = np.concatenate(pts)
# one point on the upright cylinder's side that is also 1 cm deep in the slab's top
P = np.vstack([P, c0 + [rc + R, 0.0, -0.2 + 0.025 + R - 0.01 - c0[2]]])
got = checker.clearances(P)
want = scene_distance(P, scene) - R
print(json.dumps({"got": got.tolist(), "want": want.tolist()}))
"""


def test_clearance_of_a_sphere_touching_a_curved_side_does_not_abort_the_process():
    """fcl's signed distance aborts the process (a C++ exception) for a sphere within ~1e-9 m of touching a
    cylinder's or capsule's side; clearances() answers those analytically. In a subprocess, so a regression
    fails this test instead of killing the test run."""
    import json
    import subprocess
    import sys

    res = subprocess.run([sys.executable, "-c", _TOUCH_SCRIPT], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr[-2000:]
    out = json.loads(res.stdout)
    got, want = np.array(out["got"]), np.array(out["want"])
    assert got.shape == (601,) and np.all(np.isfinite(got))
    assert np.allclose(got[:600], want[:600], atol=1e-9) and np.all(np.abs(got[:600]) < 1e-9)
    assert got[600] == pytest.approx(-0.01, abs=1e-6)  # the slab's penetration, not the cylinder's zero


def test_clearance_guard_leaves_every_other_query_to_fcl_bit_for_bit():
    scene = box_with_slot()
    c = SceneChecker(scene, TOOL_R)
    rng = np.random.default_rng(11)
    P = rng.uniform(-0.5, 0.5, (500, 3))
    assert c._touching(P) is None
    assert np.array_equal(c.clearances(P), np.array([c._distance(p) for p in P]))
    # The post's side exactly touched: only that query is guarded, and it reads (about) zero.
    P[0] = (0.25 + 0.05 + TOOL_R, -0.1, 0.1)
    touching = c._touching(P)
    assert touching is not None
    mask, gap = touching
    assert mask.shape == gap.shape == (len(P), len(c._curved))
    assert np.flatnonzero(mask.any(axis=1)).tolist() == [0]
    got = c.clearances(P)
    assert abs(got[0]) < 1e-9
    assert np.array_equal(got[1:], np.array([c._distance(p) for p in P[1:]]))
