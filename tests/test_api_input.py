"""The library's entry points as a Python user calls them: bad input is a BrrtInputError naming the argument, not
a crash, a deep traceback or a wrong answer; the names the README's Python section uses are where it says."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from brrt.errors import BrrtInputError, BrrtTypeError
import coal
from brrt.geometry.scene import Box, Cylinder, Obstacle, Pose, Scene
from brrt.geometry.voxel_grid import GridSpec
from brrt.planning.collision import OctreeChecker, SceneChecker

NAN = float("nan")
POST = Scene((Obstacle("post", Cylinder(0.05, 0.6), Pose((0.5, 0.0, 0.3))),
              Obstacle("crate", Box((0.2, 0.2, 0.2)), Pose((0.3, 0.4, 0.1)))), name="post")  # fmt: skip


def _checkers() -> list:
    pts = np.stack(np.meshgrid(np.linspace(0.45, 0.55, 6), np.linspace(-0.05, 0.05, 6), np.linspace(0, 0.6, 13)),
                   axis=-1).reshape(-1, 3)  # fmt: skip
    return [SceneChecker(POST, 0.05), SceneChecker(Scene((), name="empty"), 0.05),
            OctreeChecker(coal.makeOctree(pts, 0.02), 0.05)]  # fmt: skip


@pytest.mark.parametrize("checker", _checkers(), ids=["scene", "empty", "octree"])
def test_a_non_finite_point_is_refused_by_the_batch_queries_and_never_free_in_the_scalar_ones(checker):
    bad = [[0.2, 0.0, 0.3], [NAN, 5.0, 5.0]]
    for call in (checker.points_free, checker.clearances):
        with pytest.raises(BrrtInputError, match=r"non-finite coordinate in row 1: \[nan, 5.0, 5.0\]"):
            call(bad)
    with pytest.raises(BrrtInputError, match="non-finite"):
        checker.clearance([NAN, NAN, NAN])  # reached fcl before, which aborted the process
    with pytest.raises(BrrtInputError, match="non-finite"):
        checker.segments_free([[0.2, 0, 0.3]], [[0.2, float("inf"), 0.3]])
    assert checker.point_free([0.2, 0.0, 0.3])  # far from both obstacles
    assert not checker.point_free([NAN, 0.0, 0.3]) and not checker.point_free([0.2, float("inf"), 0.3])
    assert checker.segment_free([0.2, 0.0, 0.3], [0.2, 0.1, 0.3])
    assert not checker.segment_free([0.2, 0.0, 0.3], [NAN, 0.1, 0.3])


@pytest.mark.parametrize("checker", _checkers(), ids=["scene", "empty", "octree"])
def test_a_point_of_the_wrong_length_is_named(checker):
    with pytest.raises(BrrtInputError, match=r"point: expected 3 coordinates, got \[0.5, 0\]"):
        checker.point_free([0.5, 0])
    with pytest.raises(BrrtInputError, match="segment: expected 3 coordinates"):
        checker.segment_free([0.5, 0, 0.3], [0.5, 0.1])
    with pytest.raises(BrrtInputError, match=r"points: expected an \(N, 3\) array, got shape \(2, 2\)"):
        checker.points_free([[0, 0], [1, 1]])
    with pytest.raises(BrrtInputError, match="points: expected an \\(N, 3\\) array of numbers"):
        checker.points_free([["a", "b", "c"]])


def test_plan_scene_takes_a_robot_name_and_that_robots_tool_radius(ur5):
    from brrt.planning import plan_scene  # re-exported from brrt.planning.pipeline

    start, goal = (0.4, -0.2, 0.4), (0.4, 0.2, 0.4)
    by_name = plan_scene(Scene(()), start, goal, robot="ur5", arm_check=False, joint_path_enabled=False)
    by_model = plan_scene(Scene(()), start, goal, robot=ur5, arm_check=False, joint_path_enabled=False)
    assert by_name["solved"] and by_name["tool_radius"] == by_model["tool_radius"] == 0.05
    assert by_name["waypoints"] == by_model["waypoints"]  # the same plan: the seed, not the robot, draws it
    abb = plan_scene(Scene(()), (0.8, -0.2, 0.8), (0.8, 0.2, 0.8), robot="abb_irb1410", arm_check=False,
                     joint_path_enabled=False)  # fmt: skip
    assert abb["solved"] and abb["tool_radius"] == 0.06  # the ABB's own tool sphere, not the UR5's 0.05
    with pytest.raises(BrrtInputError, match="unknown robot 'ur6'"):
        plan_scene(Scene(()), start, goal, robot="ur6")
    with pytest.raises(BrrtInputError, match="tool radius"):
        plan_scene(Scene(()), start, goal, robot=ur5, tool_radius=-1.0)


def test_one_rule_gives_a_robots_default_tool_radius_to_the_library_and_the_cli(ur5):
    """A URDF file gets the radius scaled from its reach even when its robot is named like a catalog robot (the
    ABB's URDF names it abb_irb1410): plan_scene, ``brrt plan`` and sense_grid all take model_defaults."""
    from pathlib import Path

    from brrt.planning import plan_scene
    from brrt.robots.catalog import load_robot
    from brrt.settings import default_tool_radius, model_defaults

    urdf = load_robot(str(Path(__file__).resolve().parents[1] / "src/brrt/robots/urdf/abb_irb1410.urdf"))
    assert urdf.name == "abb_irb1410" and urdf.source != "abb_irb1410"
    assert default_tool_radius(ur5) == 0.05 and default_tool_radius(load_robot("abb_irb1410")) == 0.06
    assert default_tool_radius(urdf) == round(0.05 * urdf.reach_radius() / 0.85, 3) == 0.083
    assert model_defaults(urdf)["grid"]["voxel_size"] == round(2.25 * urdf.reach_radius() / 32, 3)
    res = plan_scene(Scene(()), (0.8, -0.2, 0.8), (0.8, 0.2, 0.8), robot=urdf, arm_check=False,
                     joint_path_enabled=False)  # fmt: skip
    assert res["tool_radius"] == 0.083  # was the catalog's 0.06, by the URDF's robot name

    class Arm:  # any object with reach_radius() and a name: by its name
        name = "ur5"

        def reach_radius(self) -> float:
            return 1.7

    assert default_tool_radius(Arm()) == 0.05
    Arm.name = "my_arm"
    assert default_tool_radius(Arm()) == 0.1


def test_joint_vectors_of_the_wrong_length_are_named(ur5):
    from brrt.planning.arm_check import ArmCollisionChecker
    from brrt.planning.trajectory import joint_path

    with pytest.raises(BrrtInputError, match=r"q: expected shape \(6,\), got \(1,\)"):
        ur5.within_limits([0.0])  # was broadcast against all six limits: True
    assert ur5.within_limits(ur5.q_home) and not ur5.within_limits(ur5.q_upper + 1.0)
    arm = ArmCollisionChecker(ur5, Scene((), name="empty"))
    with pytest.raises(BrrtInputError, match=r"configuration: expected shape \(6,\), got \(5,\)"):
        arm.config_free(np.zeros(5))
    with pytest.raises(BrrtInputError, match="configuration: non-finite joint value"):
        arm.config_free([NAN] * 6)
    assert arm.config_free(ur5.q_home)
    with pytest.raises(BrrtInputError, match=r"joint_path q_start: expected shape \(6,\), got \(3,\)"):
        joint_path(ur5, [[0.4, 0.0, 0.4]], q_start=[0.0, 0.0, 0.0])


def test_solve_names_a_mapping_or_a_seed_where_it_wants_settings_and_a_generator():
    from brrt.planning import BoxDomain, GoalBiasedSampler, PlanningProblem, RRTStarSettings, solve

    domain = BoxDomain(np.array([-1.0, -1, 0]), np.array([1.0, 1, 1]))
    problem = PlanningProblem(np.array([0.2, 0.0, 0.3]), np.array([0.2, 0.3, 0.3]), domain)
    checker = SceneChecker(Scene((), name="empty"), 0.05)
    sampler = GoalBiasedSampler(domain, problem.goal, 0.1)
    with pytest.raises(BrrtTypeError, match="solve settings: expected RRTStarSettings .* got dict"):
        solve(problem, checker, sampler, {"step": 0.05}, np.random.default_rng(0))
    with pytest.raises(BrrtTypeError, match="solve rng: expected a numpy Generator .* got int"):
        solve(problem, checker, sampler, RRTStarSettings(), 0)
    rng, st = np.random.default_rng(0), RRTStarSettings()
    with pytest.raises(BrrtTypeError, match=r"solve problem: expected a PlanningProblem\(start, goal, domain\), "
                                             "got tuple"):  # fmt: skip
        solve((problem.start, problem.goal, domain), checker, sampler, st, rng)
    with pytest.raises(BrrtTypeError, match="solve checker: expected a collision checker .* got Scene without "
                                             "point_free, segment_free, clearance, clearances"):  # fmt: skip
        solve(problem, POST, sampler, st, rng)
    with pytest.raises(BrrtTypeError, match="solve checker: .* got NoneType without point_free"):
        solve(problem, None, sampler, st, rng)
    with pytest.raises(BrrtTypeError, match="solve sampler: expected a sampler .* got BoxDomain"):
        solve(problem, checker, domain, st, rng)
    assert solve(problem, checker, sampler, RRTStarSettings(time_limit_s=2.0), np.random.default_rng(0)).solved


@pytest.fixture(scope="module")
def predictor():
    from brrt.labelling.dataset import LabelFrame
    from brrt.learning import Predictor
    from brrt.learning.voxnet import BottleneckNet, BottleneckNetConfig, VoxNetConfig
    from tests.learning.test_finetune import SPEC

    torch.manual_seed(0)
    cfg = BottleneckNetConfig(backbone=VoxNetConfig(n_classes=3, conv1_filters=4, conv2_filters=4), fc_hidden=16)
    return Predictor(model=BottleneckNet(cfg).eval(), frame=LabelFrame.from_grid_spec(SPEC), spec=SPEC, n_labels=3)


def test_a_query_outside_the_networks_grid_is_refused_in_the_library(predictor):
    from brrt.learning.predict import predict_scene
    from tests.learning.test_finetune import SPEC

    grid = np.zeros(SPEC.shape, dtype=np.float32)
    inside, outside = [0.3, 0.25, 0.3], [5.0, 5.0, 5.0]
    assert predictor.predict_on(grid, SPEC, inside, [0.6, 0.25, 0.5]).shape == (3, 3)
    for call in (predictor.predict, lambda g, s, e: predictor.predict_on(g, SPEC, s, e)):
        with pytest.raises(BrrtInputError, match=r"goal \[5.0, 5.0, 5.0\] is outside the network's grid"):
            call(grid, inside, outside)
        with pytest.raises(BrrtInputError, match=r"start \[5.0, 5.0, 5.0\] is outside the network's grid"):
            call(grid, outside, inside)
    with pytest.raises(BrrtInputError, match="outside the network's grid"):  # before sensing the scene
        predict_scene(Scene(()), outside, inside, predictor)


def test_a_query_is_checked_against_the_grid_once(predictor, monkeypatch):
    import brrt.learning.predict as pr
    from tests.learning.test_finetune import SPEC

    calls = []
    real = pr.check_inside
    monkeypatch.setattr(pr, "check_inside", lambda *a, **k: (calls.append(a[0]), real(*a, **k))[1])
    grid = np.zeros(SPEC.shape, dtype=np.float32)
    start, goal = [0.3, 0.25, 0.3], [0.6, 0.25, 0.5]
    out = predictor.predict_on(grid, SPEC, start, goal)
    assert len(calls) == 1  # was two: predict_on's, then predict's again against the same spec
    calls.clear()
    np.testing.assert_array_equal(predictor.predict(grid, start, goal), out)
    assert len(calls) == 1
    calls.clear()
    monkeypatch.setattr(pr, "sense_grid", lambda *a, **k: (grid, SPEC))  # no camera: the checks are the subject
    np.testing.assert_array_equal(pr.predict_scene(Scene(()), start, goal, predictor), out)
    # before sensing (the early refusal), then predict_on's own guard on the sensed grid (was three)
    assert len(calls) == 2
    other = GridSpec.centered((0.0, 0.0, 0.5), 0.06, SPEC.shape)
    monkeypatch.setattr(pr, "sense_grid", lambda *a, **k: (grid, other))
    with pytest.raises(BrrtInputError, match="but this query.s is"):
        pr.predict_scene(Scene(()), start, goal, predictor)


def test_outside_the_grid_is_its_own_error_class_and_predict_scene_names_and_times_the_query(predictor, monkeypatch,
                                                                                             tmp_path):
    import brrt.learning.predict as pr
    from brrt.errors import OutsideGridError
    from tests.learning.test_finetune import SPEC

    grid = np.zeros(SPEC.shape, dtype=np.float32)
    inside, outside = [0.3, 0.25, 0.3], [5.0, 5.0, 5.0]
    with pytest.raises(OutsideGridError, match="goal"):
        pr.check_inside(SPEC, inside, outside)
    assert issubclass(OutsideGridError, BrrtInputError)  # so the CLI still prints it on one line, exit 2
    with pytest.raises(BrrtInputError) as exc:  # not outside the grid: the plain class, which evaluate does not skip
        predictor.predict_on(grid, GridSpec.centered((0.0, 0.0, 0.5), 0.06, SPEC.shape), inside, inside)
    assert not isinstance(exc.value, OutsideGridError)
    monkeypatch.setattr(pr, "sense_grid", lambda *a, **k: (grid, SPEC))
    with pytest.raises(OutsideGridError, match=r"^--goal \[5.0, 5.0, 5.0\] is outside"):
        pr.predict_scene(Scene(()), inside, outside, predictor, names=("--start", "--goal"))
    timings: dict = {}
    out = pr.predict_scene(Scene(()), inside, [0.6, 0.25, 0.5], predictor, timings=timings)
    np.testing.assert_array_equal(out, predictor.predict(grid, inside, [0.6, 0.25, 0.5]))
    assert set(timings) == {"sense_s", "inference_s"} and all(v >= 0 for v in timings.values())
    # a checkpoint that records no grid: nothing to check before sensing, the sensed grid's check after
    bare = pr.Predictor(model=predictor.model, frame=predictor.frame, spec=None, n_labels=3)
    s, e = bare.check_query(outside, inside)
    with pytest.raises(OutsideGridError, match="start"):
        bare.predict_on(grid, SPEC, s, e)
    # predict_on on its own (no check_query first) takes lists and still refuses what is outside or not finite
    np.testing.assert_array_equal(predictor.predict_on(grid, SPEC, inside, [0.6, 0.25, 0.5]), out)
    with pytest.raises(OutsideGridError, match="^--start"):
        predictor.predict_on(grid, SPEC, outside, inside, names=("--start", "--goal"))
    with pytest.raises(BrrtInputError, match="goal: non-finite"):
        predictor.predict_on(grid, SPEC, inside, [0.3, float("nan"), 0.3])
    # predict_scene checks the points before it loads a checkpoint: a bad --start is named, not the missing file
    with pytest.raises(BrrtInputError, match="^--start: expected 3 numbers"):
        pr.predict_scene(Scene(()), [1.0, 2.0], inside, tmp_path / "missing.pt", names=("--start", "--goal"))


def test_learned_bottlenecks_records_a_refused_query_and_stops_on_any_other_error(tmp_path):
    from brrt.errors import OutsideGridError
    from brrt.evaluation.benchmark import learned_bottlenecks
    from brrt.geometry.voxel_grid import save_grid
    from tests.learning.test_finetune import SPEC

    save_grid(tmp_path / "scenes" / "s0", np.zeros(SPEC.shape, dtype=np.float32), SPEC)
    probs = [{"id": f"p{i}", "scene": "s0", "start": [0.3, 0.25, 0.3], "goal": [0.6, 0.25, 0.5]} for i in range(3)]
    asked = []

    def predict(grid, spec, start, goal):  # the predictor's own check decides: learned_bottlenecks has none
        asked.append(spec)
        if len(asked) == 2:
            raise OutsideGridError("goal [5.0, 5.0, 5.0] is outside the network's grid")
        return np.full((3, 3), 0.4)

    refused: dict = {}
    out = learned_bottlenecks(probs, tmp_path, predict, refused)
    assert len(asked) == 3 and all(sp == SPEC for sp in asked)
    assert refused == {"p1": "goal [5.0, 5.0, 5.0] is outside the network's grid"}
    assert out["p1"].shape == (0, 3) and out["p0"].shape == out["p2"].shape == (3, 3)

    def corrupt(grid, spec, start, goal):
        raise BrrtInputError("grid: non-finite values")

    with pytest.raises(BrrtInputError, match="non-finite values"):
        learned_bottlenecks(probs, tmp_path, corrupt, {})


def test_the_python_entry_points_are_exported_where_the_readme_says(ur5):
    import brrt.learning
    import brrt.logs
    import brrt.planning
    import brrt.sensing
    from brrt.learning.predict import load_predictor, predict_scene, sense_grid
    from brrt.logs.export import export_run
    from brrt.planning.pipeline import plan_scene
    from brrt.sensing.sense import sense_scene

    assert brrt.planning.plan_scene is plan_scene and "plan_scene" in brrt.planning.__all__
    assert brrt.learning.load_predictor is load_predictor and brrt.learning.predict_scene is predict_scene
    assert brrt.learning.sense_grid is sense_grid
    assert brrt.sensing.sense_scene is sense_scene and brrt.logs.export_run is export_run
    with pytest.raises(AttributeError):
        brrt.planning.no_such_name  # noqa: B018


def test_the_readmes_python_example_runs_against_a_pipeline_shaped_data_folder(tmp_path, monkeypatch, ur5):
    """The README's one example, run as written, in a folder laid out as the pipeline's data/ (a small scene, a
    small network and a reach map made here): every name it imports exists and every call takes its arguments."""
    import json
    import re
    from pathlib import Path

    from brrt.geometry.scene_io import save_scene
    from brrt.labelling.dataset import LabelFrame
    from brrt.learning.checkpoint import save_checkpoint
    from brrt.learning.predict import predictor_extra
    from brrt.learning.voxnet import BottleneckNet, BottleneckNetConfig, VoxNetConfig
    from brrt.reachability import ReachSettings, compute_reach_map
    from tests.learning.test_finetune import SPEC

    readme = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    section = readme.split("## The library from Python", 1)[1].split("\n## ", 1)[0]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)

    data = tmp_path / "data"
    scene_dir = data / "synth_scenes" / "scenes" / "eval-narrow_circular-0000"
    scene_dir.mkdir(parents=True)
    save_scene(Scene((Obstacle("crate", Box((0.1, 0.1, 0.1)), Pose((0.45, 0.3, 0.1))),), name="s"),
               scene_dir / "scene.json")  # fmt: skip
    problem = {"id": "eval-narrow_circular-0000-000", "scene": "eval-narrow_circular-0000",
               "start": [0.4, -0.2, 0.4], "goal": [0.4, 0.2, 0.4]}  # fmt: skip
    (data / "synth_scenes" / "problems.json").write_text(json.dumps({"eval": [problem], "train": []}))
    torch.manual_seed(0)
    cfg = BottleneckNetConfig(backbone=VoxNetConfig(n_classes=3, conv1_filters=4, conv2_filters=4), fc_hidden=16)
    (data / "finetune").mkdir()
    save_checkpoint(data / "finetune" / "model.pt", BottleneckNet(cfg), cfg,
                    predictor_extra(LabelFrame.from_grid_spec(SPEC), SPEC))  # fmt: skip
    (data / "reachability").mkdir()
    compute_reach_map(ur5, ReachSettings(resolution=0.2, seed=3), progress=False).save(
        data / "reachability" / "reach_map.npz")
    monkeypatch.chdir(tmp_path)
    names: dict = {}
    exec(compile(code, "README.md", "exec"), names)  # noqa: S102
    assert names["bottlenecks"].shape == (3, 3) and names["result"]["planner"] == "b_rrt_star"
    assert names["result"]["solved"]


def test_numpy_numbers_are_taken_as_plain_ones_by_the_settings():
    """A seed drawn with NumPy (np.int64) and an angle computed with it (np.float32) are numbers: the settings take
    them and store plain ints and floats (settings are written to JSON and hashed into settings keys)."""
    import json

    from brrt.errors import ConfigError
    from brrt.evaluation.benchmark import EvaluateSettings
    from brrt.settings import SensorSettings

    s = EvaluateSettings(seed=np.int64(7))
    assert s.seed == 7 and type(s.seed) is int and json.loads(json.dumps(s.to_dict()))["seed"] == 7
    c = SensorSettings(hfov_deg=np.float32(70.0), tilt_deg=np.float64(30.0), yaw_deg=np.int32(90))
    assert (c.hfov_deg, c.tilt_deg, c.yaw_deg) == (70.0, 30.0, 90.0)
    assert {type(c.hfov_deg), type(c.tilt_deg), type(c.yaw_deg)} == {float}
    with pytest.raises(ConfigError, match=r"config key 'evaluate.seed' must be an integer >= 0, got 1.5"):
        EvaluateSettings(seed=1.5)
    with pytest.raises(ConfigError, match=r"config key 'evaluate.seed' must be an integer >= 0, got True"):
        EvaluateSettings(seed=True)
    with pytest.raises(ConfigError, match=r"config key 'sensor.hfov_deg' must be in \(0, 180\) degrees, got '70'"):
        SensorSettings(hfov_deg="70")
    from brrt.settings import CameraView

    v = CameraView(tilt_deg=np.float32(60.0), azimuth_deg=np.int64(90))
    assert (v.tilt_deg, v.azimuth_deg) == (60.0, 90.0) and {type(v.tilt_deg), type(v.azimuth_deg)} == {float}
    with pytest.raises(ConfigError, match=r"'sensor.extra_views\[\].tilt_deg' must be in \(-90, 90\), got 90.0"):
        CameraView(tilt_deg=90.0)
    with pytest.raises(ConfigError, match=r"'sensor.extra_views\[\].azimuth_deg' must be a finite angle in degrees, "
                                          r"got nan"):  # fmt: skip
        CameraView(azimuth_deg=float("nan"))


def test_a_negative_seed_is_refused_when_settings_are_built_in_python_too():
    """Not only through from_mapping (tests/test_config.py): a seed given in code fails at once, naming its key,
    and not later inside NumPy's seeding."""
    from label_expert import LabelExpertSettings  # pipeline/label_expert.py

    from brrt.errors import ConfigError
    from brrt.evaluation.benchmark import EvaluateSettings
    from brrt.learning.finetune import FinetuneSettings
    from brrt.learning.train import PretrainSettings
    from brrt.logs.export import ExportSettings
    from brrt.reachability import ReachSettings
    from brrt.settings import SceneSettings

    for cls, field, key in ((SceneSettings, "train_seed", "scene.train_seed"),
                            (SceneSettings, "eval_seed", "scene.eval_seed"),
                            (ReachSettings, "seed", "reachability.seed"), (EvaluateSettings, "seed", "evaluate.seed"),
                            (FinetuneSettings, "seed", "finetune.seed"), (PretrainSettings, "seed", "pretrain.seed"),
                            (LabelExpertSettings, "seed", "label_expert.seed"),
                            (ExportSettings, "seed", "export_logs.seed")):  # fmt: skip
        with pytest.raises(ConfigError, match=rf"config key '{key}' must be >= 0, got -1"):
            cls(**{field: -1})
        assert getattr(cls(**{field: 7}), field) == 7


def test_plan_scene_names_a_wrong_robot_settings_count_rotation_or_an_unused_bottleneck(ur5):
    from brrt.planning.pipeline import plan_scene

    start, goal = (0.4, -0.2, 0.4), (0.4, 0.2, 0.4)
    kinds = ("robot: ", "settings: ", "sampler_settings: ")  # an argument of the wrong kind: a TypeError, not data
    cases = [
        (dict(robot=5), "robot: expected a RobotModel, a catalog name (ur5, abb_irb1410) or a URDF path, got int"),
        (dict(settings="k_nearest=3"), "settings: expected a mapping of setting names to values (a dict) or None, "
                                       "got str"),
        (dict(settings=[("k_nearest", 3)]), "settings: expected a mapping"),
        (dict(sampler_settings=0.1), "sampler_settings: expected a mapping"),
        (dict(shortcut_iterations="x"), "shortcut iterations: expected an integer >= 0, got 'x'"),
        (dict(shortcut_iterations=-5), "shortcut iterations: expected an integer >= 0, got -5"),
        (dict(start_branches=0), "start branches: expected an integer >= 1, got 0"),
        (dict(start_branches=True), "start branches: expected an integer >= 1, got True"),
        (dict(shortcut_iterations=2.0), "shortcut iterations: expected an integer >= 0, got 2.0"),
        (dict(rotation="x"), "rotation: expected a finite 3x3 rotation matrix, got 'x'"),
        (dict(rotation=np.zeros((3, 3))), "rotation: not a proper rotation matrix"),
        (dict(bottlenecks=[[0.4, 0.0, 0.4]]), "bottlenecks: planner 'rrt_star' samples no bottleneck points"),
    ]
    for kwargs, says in cases:
        kwargs.setdefault("robot", ur5)
        with pytest.raises(BrrtTypeError if says.startswith(kinds) else BrrtInputError) as info:
            plan_scene(Scene(()), start, goal, arm_check=False, **kwargs)
        assert str(info.value).startswith(says), (kwargs, str(info.value))
        assert isinstance(info.value, BrrtInputError) != says.startswith(kinds)
    res = plan_scene(Scene(()), start, goal, robot=ur5, arm_check=False, shortcut_iterations=np.int64(0),
                     start_branches=1, settings={"k_nearest": 3})  # fmt: skip
    assert res["solved"] and res["settings"]["k_nearest"] == 3


def test_predict_scene_and_sense_grid_check_their_arguments_before_loading_or_sensing(predictor, tmp_path,
                                                                                    monkeypatch):
    from brrt.learning.predict import predict_scene, sense_grid

    start, goal = [0.3, 0.25, 0.3], [0.6, 0.25, 0.5]
    missing = tmp_path / "missing.pt"  # each is refused before the checkpoint would be read
    for kwargs, says in [
        (dict(seed=-1), "seed: expected an integer >= 0, got -1"),
        (dict(seed=1.5), "seed: expected an integer >= 0, got 1.5"),
        (dict(camera_yaw="x"), "camera yaw: expected a number of degrees or None, got 'x'"),
        (dict(camera_yaw=float("inf")), "camera yaw: non-finite value inf"),
        (dict(camera_yaw=True), "camera yaw: expected a number of degrees or None, got True"),
        (dict(names=None), "names must be two non-empty strings (start, goal), got None"),
    ]:
        with pytest.raises(BrrtInputError) as info:
            predict_scene(Scene(()), start, goal, missing, **kwargs)
        assert str(info.value) == says
    with pytest.raises(BrrtTypeError, match=r"^scene: expected a brrt Scene \(read a file with "
                                             r"brrt.geometry.scene_io.load_scene\), got str$"):  # fmt: skip
        predict_scene("data/x.json", start, goal, missing)
    with pytest.raises(BrrtInputError, match="^seed: expected an integer >= 0, got True$"):
        sense_grid(Scene(()), seed=True)
    # another robot's grid is refused before the scene is sensed (which takes seconds)
    import brrt.learning.predict as pr

    def no_sensing(*a, **k):
        raise AssertionError("sensed before the grid check")

    monkeypatch.setattr(pr, "sense_grid", no_sensing)
    with pytest.raises(BrrtInputError, match=r"trained on the grid \(origin \[-0.96, -0.96, -0.56\] m, voxel "
                                             r"0.06 m, shape \[32, 32, 32\]\), but this query's is \(origin "
                                             r"\[-1.6, -1.6, -0.9\] m, voxel 0.1 m"):  # fmt: skip
        predict_scene(Scene(()), start, goal, predictor, robot="abb_irb1410")


def test_predictor_and_loader_messages_name_the_argument(predictor, tmp_path):
    from brrt.learning.predict import load_predictor
    from tests.learning.test_finetune import SPEC

    grid = np.zeros((1, *SPEC.shape), dtype=np.float32)
    with pytest.raises(BrrtInputError, match=r"^predict: starts: expected \(B, 3\) numbers, got shape \(2,\)$"):
        predictor.predict_batch(grid, [0.1, 0.2], [[0.3, 0.25, 0.3]])
    with pytest.raises(BrrtInputError, match=r"^predict: goals: expected \(B, 3\) numbers, got str$"):
        predictor.predict_batch(grid, [[0.3, 0.25, 0.3]], "x")
    assert predictor.predict_batch(grid, [0.3, 0.25, 0.3], [[0.6, 0.25, 0.5]]).shape == (1, 3, 3)
    with pytest.raises(BrrtInputError, match=r"^names must be two non-empty strings"):
        predictor.check_query([0.3, 0.25, 0.3], [0.6, 0.25, 0.5], names=None)
    missing = tmp_path / "none.pt"
    with pytest.raises(BrrtInputError) as info:
        load_predictor(missing)
    assert str(info.value) == f"{missing}: checkpoint file not found"  # was "... not found ...)"


def test_checkers_worlds_settings_and_sensing_name_a_value_of_the_wrong_kind(ur5, tmp_path):
    from brrt.config import ConfigError
    from brrt.geometry.scene_io import load_scene, save_scene
    from brrt.planning.pipeline import sensed_world
    from brrt.reachability import load_reach_map
    from brrt.sensing.sense import sense_scene
    from brrt.settings import GridSettings, OctreeSettings, PreprocessSettings, RobotSettings, SensorSettings

    tree = coal.makeOctree(np.array([[0.5, 0.0, 0.3]]), 0.02)
    for make in (lambda r: SceneChecker(POST, r), lambda r: OctreeChecker(tree, r)):
        with pytest.raises(BrrtInputError, match=r"^tool_radius: expected a number \(m\), got 'abc'$"):
            make("abc")
        with pytest.raises(BrrtInputError, match="^tool_radius: must be a finite number >= 0, got -0.1$"):
            make(-0.1)
        for kind in (True, "0.05"):
            with pytest.raises(BrrtInputError, match=r"^tool_radius: expected a number \(m\), got "):
                make(kind)
        assert make(np.float32(0.05)).tool_radius == pytest.approx(0.05)
    for points, says in [(np.zeros((4, 2)), r"expected \(N, 3\) point coordinates, got shape \(4, 2\)"),
                         ([[0.0, 0.0, NAN]], "non-finite point coordinates"),
                         (np.zeros((0, 3)), "no points"),
                         ("cloud", r"expected \(N, 3\) point coordinates, got str")]:  # fmt: skip
        with pytest.raises(BrrtInputError, match=f"^point cloud: {says}$"):
            sensed_world(points, 0.02)
    with pytest.raises(BrrtInputError, match="^octree resolution: must be a positive finite number, got nan$"):
        sensed_world(np.zeros((4, 3)), NAN)
    with pytest.raises(BrrtInputError, match=r"^far.ply: octree points: coordinates must lie within"):
        sensed_world([[1000.0, 0.0, 0.0]], 0.02, source="far.ply")
    for margin in (-1.0, True, "0.01", [0.01]):
        with pytest.raises(BrrtInputError, match="^sensed margin: expected a finite number >= 0"):
            sensed_world(np.zeros((4, 3)), 0.02, margin=margin)
    assert sensed_world(np.zeros((4, 3)), 0.02, margin=np.array(0.01)).margin == 0.01  # a 0-d array reads
    bad_settings = [
        (lambda: OctreeSettings(resolution=NAN), "'octree.resolution' must be a positive number, got nan"),
        (lambda: OctreeSettings(resolution="a"), "'octree.resolution' must be a positive number, got 'a'"),
        (lambda: GridSettings(voxel_size=NAN), "'grid.voxel_size' must be a positive number"),
        (lambda: GridSettings(shape=(32, 32)), "'grid.shape' must be three positive integers"),
        (lambda: GridSettings(center=(0.0, NAN, 0.4)), "'grid.center' must be three finite numbers"),
        (lambda: SensorSettings(width="a"), "'sensor.width' must be an integer >= 1, got 'a'"),
        (lambda: SensorSettings(position=(1.0, 2.0)), "'sensor.position' must be three finite"),
        (lambda: PreprocessSettings(voxel_size=NAN), "'preprocess.voxel_size' must be a positive"),
        (lambda: RobotSettings(tool_radius=float("inf")), "'robot.tool_radius' must be a positive"),
    ]
    for make, says in bad_settings:
        with pytest.raises(ConfigError, match=f"^config key {says}"):
            make()
    rng, args = np.random.default_rng(0), (SensorSettings(), PreprocessSettings(), GridSettings(), OctreeSettings())
    with pytest.raises(BrrtTypeError, match=r"^sense_scene robot: expected a RobotModel .* got str$"):
        sense_scene(POST, "ur5", ur5.q_home, *args, rng)
    with pytest.raises(BrrtTypeError, match="^sense_scene sensor: expected SensorSettings, got GridSettings$"):
        sense_scene(POST, ur5, ur5.q_home, args[2], args[1], args[0], args[3], rng)
    with pytest.raises(BrrtTypeError, match="^sense_scene rng: expected a numpy Generator"):
        sense_scene(POST, ur5, ur5.q_home, *args, 0)
    with pytest.raises(BrrtTypeError, match="^sense_scene scene: expected a Scene, got dict$"):
        sense_scene({}, ur5, ur5.q_home, *args, rng)
    for i, name in enumerate(("pre", "grid", "octree")):
        wrong = list(args)
        wrong[i + 1] = args[0]
        with pytest.raises(BrrtTypeError, match=f"^sense_scene {name}: expected .* got SensorSettings$"):
            sense_scene(POST, ur5, ur5.q_home, *wrong, rng)
    assert not issubclass(BrrtTypeError, BrrtInputError)  # a stage stops at it, not records it as bad data
    with pytest.raises(BrrtTypeError, match=r"s.json: save_scene writes a Scene, got dict$"):
        save_scene({"a": 1}, tmp_path / "s.json")
    assert not (tmp_path / "s.json").exists()
    with pytest.raises(BrrtInputError, match=r": is a folder, not a scene file \(.json, .yaml or .yml\)$"):
        load_scene(tmp_path)
    with pytest.raises(BrrtInputError, match=r": is a folder, not a reach map file"):
        load_reach_map(tmp_path)
