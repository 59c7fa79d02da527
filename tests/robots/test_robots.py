"""Robot catalog and RobotModel: loading, FK against hand-computed geometry, IK, meshes, self-collision."""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from brrt.errors import BrrtInputError
from brrt.robots import DEFAULT_TOOL_ROTATION, load_robot
from brrt.robots.model import _geometry_mesh

ROBOT_NAMES = ["ur5", "abb_irb1410"]


@pytest.fixture(scope="module", params=ROBOT_NAMES)
def robot(request):
    return load_robot(request.param)


@pytest.fixture(scope="module")
def abb():
    return load_robot("abb_irb1410")


def _free_random_configs(robot, n, seed):
    rng = np.random.default_rng(seed)
    q = rng.uniform(robot.q_lower, robot.q_upper, size=(4 * n, robot.nq))
    q = q[~robot.self_collision_batch(q)]
    return q[:n]


def _rot_err(a, b):
    return float(np.linalg.norm(pin.log3(a @ b.T)))


# ---------------------------------------------------------------------------------------------- loading


def test_both_robots_load_with_consistent_limits(robot):
    assert robot.nq == 6 and len(robot.joint_names) == 6
    assert robot.tool_frame == "tool0" and robot.base_frame == "base_link"
    assert np.all(np.isfinite(robot.q_lower)) and np.all(np.isfinite(robot.q_upper))
    assert np.all(robot.q_lower < robot.q_upper)
    assert np.all(robot.q_upper <= 2 * np.pi + 1e-12) and np.all(robot.q_lower >= -2 * np.pi - 1e-12)
    assert np.all(robot.v_max > 0)
    assert robot.within_limits(robot.q_home)


def test_abb_limits_and_speeds_match_the_product_spec(abb):
    deg = np.deg2rad
    np.testing.assert_allclose(abb.q_lower, deg([-170, -70, -65, -150, -115, -300]))
    np.testing.assert_allclose(abb.q_upper, deg([170, 70, 70, 150, 115, 300]))
    np.testing.assert_allclose(abb.v_max, deg([120, 120, 120, 280, 280, 280]))


def test_catalog_caches_and_pickles_to_the_same_instance():
    r = load_robot("ur5")
    assert load_robot("ur5") is r
    assert pickle.loads(pickle.dumps(r)) is r


def test_unknown_name_raises_naming_known_robots():
    with pytest.raises(BrrtInputError, match="abb_irb1410.*ur5"):
        load_robot("kuka_kr6")


def test_missing_and_broken_urdf_paths_raise(tmp_path):
    with pytest.raises(BrrtInputError, match="not found"):
        load_robot(str(tmp_path / "nope.urdf"))
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'>")
    with pytest.raises(BrrtInputError, match="bad.urdf"):
        load_robot(str(bad))


def test_a_urdf_the_parser_refuses_is_one_line_of_ours_with_what_the_parser_printed(tmp_path):
    """urdfdom prints its reason on file descriptor 2 (two lines before ours, earlier): it goes into our message."""
    import subprocess
    import sys

    empty = tmp_path / "empty.urdf"
    empty.write_text("<robot name='x'></robot>")
    code = ("import sys\nfrom brrt.robots import load_robot\nfrom brrt.errors import BrrtInputError\n"
            f"try:\n    load_robot({str(empty)!r})\nexcept BrrtInputError as e:\n    print(e, file=sys.stderr)\n")
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0 and res.stderr.count("\n") == 1, res.stderr
    assert res.stderr.startswith(f"{empty}: Pinocchio could not build the URDF model (")
    assert "the parser said: Error:" in res.stderr and "No link elements found" in res.stderr


def test_urdf_path_with_continuous_joints_gets_finite_limits(tmp_path):
    urdf = tmp_path / "two_link.urdf"
    urdf.write_text(
        """<robot name="two_link">
  <link name="base_link"/>
  <link name="a"><collision><origin xyz="0 0 0.25"/><geometry><box size="0.05 0.05 0.5"/></geometry></collision></link>
  <link name="b"><collision><origin xyz="0 0 0.2"/><geometry><cylinder radius="0.02" length="0.4"/></geometry>"""
        """</collision></link>
  <link name="tool0"/>
  <joint name="j1" type="continuous"><parent link="base_link"/><child link="a"/><axis xyz="0 0 1"/></joint>
  <joint name="j2" type="revolute"><parent link="a"/><child link="b"/><origin xyz="0 0 0.5"/><axis xyz="0 1 0"/>
    <limit lower="-2" upper="2" effort="1" velocity="1.5"/></joint>
  <joint name="jt" type="fixed"><parent link="b"/><child link="tool0"/><origin xyz="0 0 0.4"/></joint>
</robot>"""
    )
    r = load_robot(str(urdf))
    assert r.name == "two_link" and r.nq == 2
    np.testing.assert_allclose(r.q_lower, [-2 * np.pi, -2.0])
    np.testing.assert_allclose(r.q_upper, [2 * np.pi, 2.0])
    np.testing.assert_allclose(r.tool_position([0.0, np.pi / 2]), [0.4, 0.0, 0.5], atol=1e-12)


def test_abb_loads_from_its_urdf_path_too():
    path = Path(__file__).parents[2] / "src" / "brrt" / "robots" / "urdf" / "abb_irb1410.urdf"
    r = load_robot(str(path))
    np.testing.assert_allclose(r.tool_position(np.zeros(6)), load_robot("abb_irb1410").tool_position(np.zeros(6)))


# ---------------------------------------------------------------------------------------------- kinematics


def test_abb_fk_at_zero_matches_hand_computed_geometry(abb):
    frames = abb.fk(np.zeros(6))
    np.testing.assert_allclose(frames["link_2"][:3, 3], [0.15, 0.0, 0.475], atol=1e-12)
    np.testing.assert_allclose(frames["link_3"][:3, 3], [0.15, 0.0, 1.075], atol=1e-12)
    # tool0 = shoulder offset + forearm + flange forward; floor->shoulder + upper arm + elbow offset up.
    t = abb.tool_pose(np.zeros(6))
    np.testing.assert_allclose(t[:3, 3], [0.15 + 0.72 + 0.085, 0.0, 0.475 + 0.60 + 0.12], atol=1e-12)
    np.testing.assert_allclose(t[:3, :3], DEFAULT_TOOL_ROTATION, atol=1e-12)
    # Axis 1 at +90 deg swings the arm onto base +y; axis 2 at +90 deg would lay the upper arm forward.
    np.testing.assert_allclose(abb.tool_position([np.pi / 2, 0, 0, 0, 0, 0]), [0.0, 0.955, 1.195], atol=1e-12)
    np.testing.assert_allclose(
        abb.tool_position([0, np.pi / 2, 0, 0, 0, 0]), [0.15 + 0.6 + 0.12, 0.0, 0.475 - 0.72 - 0.085], atol=1e-12
    )


def test_batched_fk_matches_pinocchio(robot):
    q = np.random.default_rng(3).uniform(robot.q_lower, robot.q_upper, size=(20, robot.nq))
    batch = robot.tool_pose_batch(q)
    single = np.array([robot.tool_pose(qi) for qi in q])
    np.testing.assert_allclose(batch, single, atol=1e-12)


def test_q_home_is_in_front_non_singular_and_at_the_planning_rotation(robot):
    t = robot.tool_pose(robot.q_home)
    assert t[0, 3] > 0.3
    np.testing.assert_allclose(t[:3, :3], robot.default_tool_rotation(), atol=1e-9)
    J = pin.computeFrameJacobian(robot.model, robot.model.createData(), robot.q_home,
                                 robot.model.getFrameId("tool0"), pin.LOCAL_WORLD_ALIGNED)
    assert np.linalg.svd(J, compute_uv=False).min() > 0.02
    assert not robot.self_collision(robot.q_home)


def test_default_tool_rotation_points_tool_z_forward(robot):
    r = robot.default_tool_rotation()
    np.testing.assert_allclose(r[:, 2], [1.0, 0.0, 0.0])
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-15)
    r[0, 0] = 5.0  # a copy: the shared constant is untouched
    assert DEFAULT_TOOL_ROTATION[0, 0] == 0.0


def test_abb_reach_radius_close_to_the_published_reach(abb):
    assert abs(abb.reach_radius() - 1.44) < 0.05 * 1.44
    np.testing.assert_allclose(abb.shoulder_position(np.zeros(6)), [0.15, 0.0, 0.475], atol=1e-12)


def test_reach_radius_bounds_sampled_tool_positions(robot):
    q = np.random.default_rng(11).uniform(robot.q_lower, robot.q_upper, size=(2000, robot.nq))
    d = [np.linalg.norm(robot.tool_position(qi) - robot.shoulder_position(qi)) for qi in q[:200]]
    assert max(d) <= robot.reach_radius() + 1e-9
    centre, radius = robot.workspace_sphere()
    p = robot.tool_pose_batch(q)[:, :3, 3]
    assert np.linalg.norm(p - centre, axis=1).max() <= radius + 1e-9


# ---------------------------------------------------------------------------------------------- IK


def test_ik_position_round_trip(robot):
    rng = np.random.default_rng(5)
    for q_true in _free_random_configs(robot, 4, seed=21):
        target = robot.tool_pose(q_true)
        q, ok = robot.ik_position(target[:3, 3], target[:3, :3], q0=robot.q_home, rng=rng)
        assert ok
        assert robot.within_limits(q)
        got = robot.tool_pose(q)
        assert np.linalg.norm(got[:3, 3] - target[:3, 3]) < 1e-4
        assert _rot_err(got[:3, :3], target[:3, :3]) < 1e-3
        assert not robot.self_collision(q)


def test_ik_batch_round_trip_respects_limits(robot):
    q_true = _free_random_configs(robot, 30, seed=8)
    t = robot.tool_pose_batch(q_true)
    q, ok = robot.ik_batch(t[:, :3, 3], t[:, :3, :3], rng=np.random.default_rng(1))
    assert ok.mean() >= 0.9
    assert np.all(q >= robot.q_lower) and np.all(q <= robot.q_upper)
    got = robot.tool_pose_batch(q[ok])
    assert np.abs(got[:, :3, 3] - t[ok, :3, 3]).max() < 1e-4
    assert max(_rot_err(a, b) for a, b in zip(got[:, :3, :3], t[ok, :3, :3])) < 1e-3
    assert not robot.self_collision_batch(q[ok]).any()


def test_ik_at_the_default_rotation_in_front_of_the_robot(robot):
    home = robot.tool_position(robot.q_home)
    targets = home + np.array([[0.0, 0.0, 0.0], [0.05, 0.1, -0.05], [-0.1, -0.1, 0.1]])
    q, ok = robot.ik_batch(targets)
    assert ok.all()
    got = robot.tool_pose_batch(q)
    assert np.abs(got[:, :3, 3] - targets).max() < 1e-4
    assert max(_rot_err(g[:3, :3], DEFAULT_TOOL_ROTATION) for g in got) < 1e-3


def test_ik_reports_failure_for_unreachable_targets(robot):
    far = robot.tool_position(robot.q_home) + np.array([3.0, 0.0, 0.0])
    q, ok = robot.ik_position(far, rng=np.random.default_rng(0), n_restarts=2)
    assert not ok
    assert robot.within_limits(q)
    # Inside the workspace sphere but at the robot's own base, pointing forward: not reachable either.
    _, ok_b = robot.ik_batch(np.array([far, [0.0, 0.0, -0.3]]), n_restarts=2)
    assert not ok_b.any()


def test_ik_rejects_bad_input(robot):
    with pytest.raises(BrrtInputError):
        robot.ik_position([0.1, 0.2])
    with pytest.raises(BrrtInputError):
        robot.ik_position([0.1, 0.2, 0.3], np.ones((3, 3)))
    with pytest.raises(BrrtInputError):
        robot.tool_pose(np.zeros(robot.nq + 1))


# ---------------------------------------------------------------------------------------------- geometry


def test_link_meshes_are_finite_and_follow_the_joints(robot):
    m0 = robot.link_meshes(robot.q_home)
    assert len(m0) == len(robot.collision_model.geometryObjects) >= 6
    for name, v, f in m0:
        assert v.ndim == 2 and v.shape[1] == 3 and len(v) >= 4 and v.dtype == np.float64
        assert f.ndim == 2 and f.shape[1] == 3 and len(f) >= 4 and f.dtype == np.int64
        assert np.all(np.isfinite(v)) and f.min() >= 0 and f.max() < len(v)
    q1 = robot.q_home.copy()
    q1[0] += 0.5
    m1 = robot.link_meshes(q1)
    moved = {n0: not np.allclose(v0, v1) for (n0, v0, _), (_, v1, _) in zip(m0, m1)}
    assert not moved[m0[0][0]]  # the base does not move with joint 1
    assert sum(moved.values()) == len(m0) - 1


def test_ur5_meshes_come_from_the_stl_files():
    import open3d as o3d

    r = load_robot("ur5")
    g = r.collision_model.geometryObjects[2]
    v = dict((n, v) for n, v, _ in r.link_meshes(np.zeros(6)))[g.name]
    mesh = o3d.io.read_triangle_mesh(g.meshPath)
    ref = np.asarray(mesh.vertices)
    local = r._local_meshes[2][1]
    np.testing.assert_allclose(local.min(axis=0), ref.min(axis=0), atol=1e-6)
    np.testing.assert_allclose(local.max(axis=0), ref.max(axis=0), atol=1e-6)
    assert np.ptp(v, axis=0).max() > 0.4  # the upper arm is ~0.5 m long


def _volume(v, f):
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)


def test_primitive_link_meshes_match_the_collision_geometry_volumes():
    import coal

    abb = load_robot("abb_irb1410")
    shapes = [g.geometry for g in abb.collision_model.geometryObjects]
    assert shapes
    for geom, kind in [(coal.Box(0.2, 0.4, 0.6), "box"), (coal.Cylinder(0.1, 1.0), "cyl"),
                       (coal.Sphere(0.2), "sphere"), (coal.Capsule(0.1, 0.4), "capsule"),
                       *[(g, "abb") for g in shapes]]:
        v, f = _geometry_mesh(geom, kind)
        # closed, outward, and within 3 % of the exact volume (the mesh is inscribed)
        assert _volume(v, f) == pytest.approx(geom.computeVolume(), rel=0.03), kind


def test_self_collision_detects_a_folded_arm():
    ur5 = load_robot("ur5")
    folded = np.array([0.0, -np.pi / 2, 2.9, 0.0, np.pi / 2, 0.0])  # forearm folded down onto the upper arm
    assert ur5.within_limits(folded)
    assert ur5.self_collision(folded)
    assert ur5.self_collision_batch(np.array([ur5.q_home, folded])).tolist() == [False, True]
    abb = load_robot("abb_irb1410")
    folded_abb = np.array([0.0, 0.0, 1.9, 0.0, 0.0, 0.0])  # beyond axis 3's +70 deg: self_collision is geometric
    assert abb.self_collision(folded_abb)
    assert not abb.self_collision(abb.q_home)
