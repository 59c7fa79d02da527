"""plan_scene's argument checks that come before any planning: the seed, and whose reach map the domain is."""

from __future__ import annotations

import numpy as np
import pytest

from brrt.errors import BrrtInputError
from brrt.geometry.scene import Scene
from brrt.planning.pipeline import plan_scene
from brrt.reachability import ReachMap

START, GOAL = (0.4, -0.2, 0.4), (0.4, 0.2, 0.4)


@pytest.mark.parametrize("seed", [-1, True, 1.5, "0"])
def test_the_seed_must_be_an_integer_at_least_zero(ur5, seed):
    with pytest.raises(BrrtInputError, match="seed: expected an integer >= 0"):
        plan_scene(Scene(()), START, GOAL, seed=seed, robot=ur5, arm_check=False)


def test_another_robots_reach_map_is_refused(ur5):
    reach = np.ones((2, 2, 2), bool)
    other = ReachMap(origin=np.array([0.3, -0.3, 0.3]), resolution=0.3, reachable=reach, rotation=np.eye(3),
                     robot="abb_irb1410", q=np.zeros((8, 6), np.float32))  # fmt: skip
    with pytest.raises(BrrtInputError, match="reach map of robot 'abb_irb1410' cannot plan for robot 'ur5'"):
        plan_scene(Scene(()), START, GOAL, robot=ur5, domain=other, arm_check=False)


def _ur5_map(ur5, q=None) -> ReachMap:
    """Two 0.05 m voxels around START whose stored solutions are the UR5's IK at their centres (or ``q``)."""
    origin, res = np.array(START) - [0.025, 0.025, 0.025], 0.05
    reach = np.ones((1, 1, 2), bool)
    if q is None:
        centres = origin + (np.argwhere(reach) + 0.5) * res
        q = np.array([ur5.ik_position(c, ur5.default_tool_rotation(), rng=np.random.default_rng(0))[0]
                      for c in centres], np.float32)  # fmt: skip
    return ReachMap(origin=origin, resolution=res, reachable=reach, rotation=np.eye(3), robot="ur5", q=q)


def test_a_reach_map_of_another_robot_of_the_same_name_is_refused(ur5):
    """Its name alone does not tell: a renamed URDF's map stores joint solutions that put this arm's tool
    elsewhere, or has another number of joints."""
    good = _ur5_map(ur5)
    good.check_robot(ur5)  # the UR5's own solutions: within half a voxel
    tool = ur5.tool_pose_batch(good.q.astype(float))[:, :3, 3]
    assert np.allclose(tool, good.points(), atol=1e-3)
    with pytest.raises(BrrtInputError, match=r"reach map of robot 'ur5': its stored joint solutions put this "
                                             r"robot's tool up to \d\.\d{3} m from their voxels \(tolerance "
                                             r"0.025 m\): the map was made for another robot"):  # fmt: skip
        plan_scene(Scene(()), START, GOAL, robot=ur5, domain=_ur5_map(ur5, np.zeros((2, 6), np.float32)),
                   arm_check=False)  # fmt: skip
    with pytest.raises(BrrtInputError, match="holds 7-joint solutions, but this robot 'ur5' has 6 joints"):
        _ur5_map(ur5, np.zeros((2, 7), np.float32)).check_robot(ur5)


def test_names_are_what_the_messages_call_the_points(ur5):
    with pytest.raises(BrrtInputError, match=r"^goal \[0.0, 0.0, 0.3\] is outside the reachable workspace"):
        plan_scene(Scene(()), START, (0.0, 0.0, 0.3), robot=ur5, arm_check=False)  # the base column: no IK
    with pytest.raises(BrrtInputError, match=r"^to \[0.0, 0.0, 0.3\] is outside the reachable workspace"):
        plan_scene(Scene(()), START, (0.0, 0.0, 0.3), robot=ur5, arm_check=False, names=("from", "to"))
    with pytest.raises(BrrtInputError, match="^from: non-finite value"):
        plan_scene(Scene(()), (0.4, float("nan"), 0.4), GOAL, robot=ur5, arm_check=False, names=("from", "to"))
    for bad in (("start",), ("start", ""), "ab", ("start", 3)):
        with pytest.raises(BrrtInputError, match="plan_scene: names must be two non-empty strings"):
            plan_scene(Scene(()), START, GOAL, robot=ur5, arm_check=False, names=bad)


def test_outside_the_box_is_named_and_classified_as_evaluate_counts_it(ur5):
    from brrt.evaluation.benchmark import invalid_reason
    from brrt.planning.problem import BoxDomain, PlanningProblem

    box = BoxDomain([0.0, -0.5, 0.0], [0.8, 0.5, 0.8])
    with pytest.raises(BrrtInputError) as e:
        plan_scene(Scene(()), START, (0.4, 0.2, 0.9), robot=ur5, domain=box, arm_check=False, names=("from", "to"))
    assert str(e.value).startswith("to [0.4, 0.2, 0.9] is outside the sampling domain: z = 0.9 is above 0.8 (the box")
    for names in (("start", "goal"), ("from", "to")):  # PlanningProblem's message, with the default and given names
        with pytest.raises(BrrtInputError) as e:
            plan_scene(Scene(()), (0.4, -0.7, 0.4), GOAL, robot=ur5, domain=box, arm_check=False, names=names)
        assert invalid_reason(str(e.value)) == "outside_domain", str(e.value)
    with pytest.raises(BrrtInputError) as e:
        PlanningProblem(START, (0.4, 0.2, 0.9), box)
    assert invalid_reason(str(e.value)) == "outside_domain", str(e.value)
