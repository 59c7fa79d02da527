"""Whole-arm collision check of joint trajectories (UR5 collision meshes vs scene primitives and octrees)."""

from __future__ import annotations

import numpy as np
import pytest

from brrt.geometry.octree import coal_octree, octree_bytes
from brrt.geometry.scene import Box, Obstacle, Pose, Scene
from brrt.planning.arm_check import ArmCollisionChecker, interpolate_joints
from brrt.robots.catalog import load_robot

# Turning joint 1 from home by 0 -> 1.6 rad swings wrist 1 from (0.26, 0.02, 0.49) through (0.17, 0.20, 0.49)
# (at 0.8 rad), where the block stands.
BLOCK = Obstacle("block", Box((0.08, 0.08, 0.08)), Pose((0.17, 0.20, 0.49)))
FAR = Obstacle("far", Box((0.1, 0.1, 0.1)), Pose((-0.45, -0.45, 0.5)))


@pytest.fixture(scope="module")
def robot():
    return load_robot("ur5")


def sweep(robot, a0: float = 0.0, a1: float = 1.6, n: int = 81) -> np.ndarray:
    Q = np.tile(robot.q_home, (n, 1))
    Q[:, 0] += np.linspace(a0, a1, n)
    return Q


def test_sweep_through_box_is_caught_and_clear_sweep_passes(robot):
    Q = sweep(robot)
    hit = ArmCollisionChecker(robot, Scene((BLOCK, FAR), name="s")).check(Q)
    assert not hit.free
    assert hit.obstacle == "block"
    assert hit.link in ("forearm_link_0", "wrist_1_link_0", "wrist_2_link_0", "wrist_3_link_0", "ee_link_0")
    # the first hit is on the way to the block (0.8 rad), neither at the start nor at the end
    assert 5 < hit.index < 60
    assert ArmCollisionChecker(robot, Scene((BLOCK,), name="s")).config_free(Q[hit.index - 1])

    clear = ArmCollisionChecker(robot, Scene((FAR,), name="s")).check(Q)
    assert clear == (True, -1, "", "")


def test_motion_between_two_free_rows_is_interpolated(robot):
    Q = sweep(robot, n=2)  # both end configurations are free; only the motion between them hits
    ac = ArmCollisionChecker(robot, Scene((BLOCK,), name="s"))
    assert ac.config_free(Q[0]) and ac.config_free(Q[1])
    hit = ac.check(Q)
    assert not hit.free and hit.index == 1 and hit.obstacle == "block"
    S, rows = interpolate_joints(Q, 0.02)
    assert np.max(np.abs(np.diff(S, axis=0))) <= 0.02 + 1e-12 and len(S) == 81
    assert rows[0] == 0 and np.all(rows[1:] == 1)


def test_octree_world_catches_the_same_sweep(robot):
    g = np.linspace(-0.04, 0.04, 9)
    pts = np.stack(np.meshgrid(g, g, g, indexing="ij"), -1).reshape(-1, 3) + np.array(BLOCK.pose.position)
    tree = coal_octree(octree_bytes(pts, 0.02))
    hit = ArmCollisionChecker(robot, octree=tree).check(sweep(robot))
    exact = ArmCollisionChecker(robot, Scene((BLOCK,), name="s")).check(sweep(robot))
    # the voxels cover the block (and a little more): hit at the same row or a little earlier
    assert not hit.free and hit.obstacle == "octree" and exact.index - 5 <= hit.index <= exact.index
    far = pts - np.array(BLOCK.pose.position) + np.array(FAR.pose.position)
    assert ArmCollisionChecker(robot, octree=coal_octree(octree_bytes(far, 0.02))).check(sweep(robot)).free


def test_self_collision_is_reported(robot):
    rng = np.random.default_rng(1)
    q = next(q for q in rng.uniform(robot.q_lower, robot.q_upper, (500, robot.nq)) if robot.self_collision(q))
    ac = ArmCollisionChecker(robot, Scene((FAR,), name="s"))
    hit = ac.check(np.stack([q, q]))
    assert not hit.free and hit.index == 0 and hit.obstacle.startswith("self:")
    assert ArmCollisionChecker(robot, Scene((FAR,), name="s"), check_self=False).check(np.stack([q, q])).free


def test_margin_and_fixed_links(robot):
    # a block just clear of the arm at home: free without margin, colliding with a 20 cm margin
    q = robot.q_home
    p = robot.fk(q)["wrist_1_link"][:3, 3]
    near = Obstacle("near", Box((0.05, 0.05, 0.05)), Pose((p[0], p[1], p[2] + 0.16)))
    assert ArmCollisionChecker(robot, Scene((near,), name="s")).config_free(q)
    assert not ArmCollisionChecker(robot, Scene((near,), name="s"), margin=0.2).config_free(q)
    # an obstacle around the base touches only the fixed base link, which is left out unless asked for
    collar = Obstacle("collar", Box((0.2, 0.2, 0.02)), Pose((0.0, 0.0, 0.01)))
    assert ArmCollisionChecker(robot, Scene((collar,), name="s")).config_free(q)
    hit = ArmCollisionChecker(robot, Scene((collar,), name="s"), include_fixed_links=True).config_collision(q)
    assert hit is not None and hit[0] == "base_link_0" and hit[1] == "collar"
