"""Planning in the sensed world safely: the fused camera rig and the safety margin on the tool sphere, checked by
the independent dense check against the true geometry (which always uses the real tool radius)."""

from __future__ import annotations

import numpy as np
import pytest

from brrt.errors import BrrtInputError, ConfigError
from brrt.evaluation.benchmark import EvaluateSettings, _checker, invalid_reason, resolved_margin
from brrt.evaluation.metrics import invalid_reasons, summarize
from brrt.planning.pipeline import default_sensed_margin, geometry_world, plan_scene, sensed_world
from brrt.planning.smoothing import dense_path_check
from tests.person_scene import person_scene, sense_person

R = 0.05
# start and goal behind the person (on the robot's side), the straight line between them through its back half
START, GOAL = (0.42, -0.27, 0.5), (0.42, 0.27, 0.5)


@pytest.fixture(scope="module")
def sensed(ur5):
    return sense_person(ur5, 0)


def _plan(world, ur5):
    return plan_scene(world, START, GOAL, seed=0, time_limit=10.0, tool_radius=R, robot=ur5, joint_path_enabled=False,
                      arm_check=False, settings={"max_iterations": 20000})  # fmt: skip


def test_a_path_through_the_unseen_back_of_a_person_passes_with_the_rig_and_the_margin(sensed, ur5):
    one, rig = sensed
    scene = person_scene()
    naive = _plan(sensed_world(one.points, 0.02, scene=scene, octree=one.octree), ur5)
    assert naive["solved"]
    bad = dense_path_check(np.asarray(naive["waypoints"]), scene, R)
    assert not bad.free and bad.min_clearance < -0.005  # the single camera's map lets it cut through the person
    m = default_sensed_margin(0.02)
    safe = _plan(sensed_world(rig.points, 0.02, scene=scene, octree=rig.octree, margin=m), ur5)
    assert safe["solved"] and safe["tool_radius"] == R and safe["sensed_margin"] == m
    for path in (safe["waypoints"], safe["smoothed"]):
        res = dense_path_check(np.asarray(path), scene, R)  # the real radius against the true geometry
        assert res.free, res.min_clearance


def test_the_margin_inflates_the_planners_sphere_only(sensed):
    _, rig = sensed
    w = sensed_world(rig.points, 0.02, octree=rig.octree, margin=0.016)
    assert _checker(w, R).tool_radius == pytest.approx(R + 0.016)
    assert _checker(sensed_world(rig.points, 0.02, octree=rig.octree), R).tool_radius == R
    assert _checker(geometry_world(person_scene()), R).tool_radius == R
    with pytest.raises(BrrtInputError, match="sensed world only"):
        geometry_world(person_scene()).__class__("geometry", scene=person_scene(), margin=0.01)
    with pytest.raises(BrrtInputError, match="margin"):
        sensed_world(rig.points, 0.02, octree=rig.octree, margin=-0.01)


def test_a_start_within_the_margin_is_a_clear_invalid_problem(sensed, ur5):
    _, rig = sensed
    scene = person_scene()
    # tool sphere 1 cm clear of the sensed front of the person: free for the real sphere, not with a 3 cm margin
    world0 = sensed_world(rig.points, 0.02, scene=scene, octree=rig.octree)
    xs = np.linspace(0.95, 0.80, 151)
    clear = [x for x in xs if _checker(world0, R).point_free((x, 0.0, 0.6))]
    x = min(clear)  # the closest free start in front of the person
    start = (float(x), 0.0, 0.6)
    with pytest.raises(BrrtInputError, match="safety margin") as exc:
        plan_scene(sensed_world(rig.points, 0.02, scene=scene, octree=rig.octree, margin=0.03), start, (0.42, 0.3, 0.5),
                   tool_radius=R, robot=ur5, joint_path_enabled=False, arm_check=False)  # fmt: skip
    assert invalid_reason(str(exc.value)) == "start_in_margin"
    with pytest.raises(BrrtInputError, match="in collision"):
        plan_scene(world0, (0.81, 0.0, 0.6), GOAL, tool_radius=R, robot=ur5, joint_path_enabled=False, arm_check=False)


def test_margin_settings_and_defaults():
    assert default_sensed_margin(0.02) == pytest.approx(0.01, abs=1e-9)
    assert default_sensed_margin(0.004) == pytest.approx(0.008, abs=1e-9)  # then the noise term binds
    assert default_sensed_margin(0.03) > default_sensed_margin(0.02)
    assert resolved_margin(EvaluateSettings(), 0.02) == default_sensed_margin(0.02)
    assert resolved_margin(EvaluateSettings(sensed_margin=0.0), 0.02) == 0.0
    assert resolved_margin(EvaluateSettings(world="geometry", sensed_margin=0.02), 0.02) == 0.0
    with pytest.raises(ConfigError, match="evaluate.sensed_margin"):
        EvaluateSettings(sensed_margin=-0.01)


def test_invalid_runs_are_counted_by_reason():
    rows = [
        {"family": "f", "problem": "p0", "planner": "rrt_star", "seed_index": 0, "valid": False,
         "error": "start [0.1, 0.2, 0.3] is within the safety margin: ...", "invalid_reason": "start_in_margin"},
        {"family": "f", "problem": "p0", "planner": "rrt_star", "seed_index": 1, "valid": False,
         "error": "start [0.1, 0.2, 0.3] is within the safety margin: ...", "invalid_reason": "start_in_margin"},
        {"family": "f", "problem": "p1", "planner": "rrt_star", "seed_index": 0, "valid": False,
         "error": "goal [1, 2, 3] is in collision", "invalid_reason": "goal_in_collision"},
        {"family": "f", "problem": "p2", "planner": "rrt_star", "seed_index": 0, "valid": True, "solved": True,
         "tree_size": 10, "planning_time_s": 0.1, "path_length": 1.0, "dense_free": True, "world": "sensed",
         "sensed_margin": 0.015},
    ]  # fmt: skip
    assert invalid_reasons(rows) == {"goal_in_collision": {"runs": 1, "problems": 1},
                                     "start_in_margin": {"runs": 2, "problems": 1}}  # fmt: skip
    assert invalid_reason("goal [1, 2] is within the safety margin: x") == "goal_in_margin"
    assert invalid_reason("start [1] is outside the reachable workspace of robot 'ur5': no IK") == "unreachable"
    assert invalid_reason("goal [5.0, 5.0, 5.0] is outside the network's grid [0, 0, 0] - [1, 1, 1] m") \
        == "outside_grid"
    s = summarize(rows, ["rrt_star"], ["f"], n_boot=20)
    assert s["invalid_reasons"]["start_in_margin"]["problems"] == 1 and s["sensed_margin"] == 0.015
