"""brrt.logs.export: a re-planned run executed within the velocity limits and logged; the logs read back and pass
the rerun CLI's checks; `brrt plan --mcap --rrd` writes the same for one plan."""

from __future__ import annotations

import dataclasses
import json
from collections import defaultdict

import numpy as np
import pytest

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from brrt.cli import main
from brrt.errors import BrrtInputError, ConfigError
from brrt.geometry.scene import Scene
from brrt.geometry.scene_io import save_scene, write_point_cloud
from brrt.geometry.voxel_grid import GridSpec, occupancy_grid, save_grid
from brrt.logs.export import (
    ExportSettings,
    RunSpec,
    check_mcap,
    execute,
    export_run,
    load_scene_data,
    plan_with_tree,
    select_runs,
    verify_rrd,
)
from brrt.logs.mcap_writer import EPOCH_NS
from brrt.logs.run_log import link_frames
from brrt.planning.pipeline import plan_scene
from tests.test_cli_plan import GOAL, START, wall_with_hole

PASSAGE = [[0.43, 0.0, 0.4], [0.45, 0.0, 0.4], [0.47, 0.0, 0.4]]  # through the wall's hole
PROBLEM = {"id": "eval-wall-0000-000", "scene": "eval-wall-0000", "family": "wall",
           "start": [float(v) for v in START.split(",")], "goal": [float(v) for v in GOAL.split(",")]}  # fmt: skip
SETTINGS = ExportSettings(planners=("rrt_star",), max_iterations=4000, expert_labels=False, world="geometry",
                          domain="workspace_box")  # fmt: skip


def read_mcap(path):
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        msgs = defaultdict(list)
        for _, channel, message, decoded in reader.iter_decoded_messages():
            msgs[channel.topic].append((message.log_time, decoded))
    return msgs


def joint_states(msgs) -> tuple[np.ndarray, np.ndarray]:
    """(t, Q) as logged on /joint_states (from the file, not the writer's input)."""
    t = np.array([(lt - EPOCH_NS) * 1e-9 for lt, _ in msgs["/joint_states"]])
    Q = np.array([[j.position for j in m.joints] for _, m in msgs["/joint_states"]])
    return t, Q


def assert_within_velocity_limits(t: np.ndarray, Q: np.ndarray, v_max: np.ndarray) -> None:
    speed = np.abs(np.diff(Q, axis=0)) / np.diff(t)[:, None]
    assert np.all(speed <= v_max * (1 + 1e-6)), (speed / v_max).max()


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory):
    """A synth_scenes-like scene directory: the wall with a hole, its surface cloud (coloured) and a 32³ grid."""
    d = tmp_path_factory.mktemp("scene") / PROBLEM["scene"]
    d.mkdir()
    wall = wall_with_hole()
    save_scene(Scene(wall.obstacles, name=wall.name, metadata={"family": "wall", "passages": PASSAGE}),
               d / "scene.json")  # fmt: skip
    rng = np.random.default_rng(0)
    pts = []
    for ob in wall.obstacles:
        size = np.array(ob.shape.size)
        lo = np.array(ob.pose.position) - size / 2
        pts.append(lo + rng.random((int(np.prod(np.maximum(size / 0.02, 1))), 3)) * size)
    pts = np.concatenate(pts)
    write_point_cloud(d / "cloud.ply", pts, rng.random((len(pts), 3)))
    spec = GridSpec.centered((0.0, 0.0, 0.4), 0.06, (32, 32, 32))
    save_grid(d, occupancy_grid(pts, np.array([1.9, 0.0, 1.6]), spec), spec)
    return d


@pytest.fixture(scope="module")
def exported(tmp_path_factory, scene_dir, ur5):
    out = tmp_path_factory.mktemp("logs")
    spec = RunSpec(PROBLEM["id"], "rrt_star", seed=1)
    rec = export_run(spec, PROBLEM, load_scene_data(scene_dir), ur5, SETTINGS, out, tool_radius=0.05, convert=True)
    return spec, rec, out


def test_run_is_executed_within_the_velocity_limits_and_logged_sample_by_sample(exported, ur5):
    spec, rec, out = exported
    assert rec["solved"] and rec["joint_path_ok"] and rec["error"] is None
    assert rec["joint_path_reason"] is None  # set only when the arm cannot follow the smoothed path
    msgs = read_mcap(out / f"{spec.name}.mcap")
    n = rec["n_samples"]
    assert n > 10 and len(msgs["/tf"]) == n == len(msgs["/joint_states"]) == rec["mcap"]["tf_messages"]
    t, Q = joint_states(msgs)
    assert t[0] == 0.0 and rec["duration_s"] == pytest.approx(t[-1], abs=1e-9)
    assert np.all(np.diff(t) <= 1 / 50 + 1e-9)  # 50 Hz (the last step may be shorter)
    assert_within_velocity_limits(t, Q, np.asarray(ur5.v_max))
    assert rec["max_speed_ratio"] == pytest.approx(1.0, abs=1e-6)  # at the limit: not needlessly slow either
    # the trajectory ends where the plan does: the tool at the goal
    np.testing.assert_allclose(ur5.tool_position(Q[-1]), PROBLEM["goal"], atol=1e-3)


def test_logs_pass_the_rerun_checks_and_convert_to_transforms_and_points(exported, ur5):
    spec, rec, out = exported
    assert rec["checks_ok"] is True
    check = rec["mcap"]["check"]
    assert check["ok"] and not check["problems"] and set(check["topics"].values()) == {"ok"}
    assert {"/tf", "/scene/cloud", "/scene/grid", "/plan/tree", "/plan/smoothed"} <= set(check["topics"])
    conv = rec["mcap"]["convert"]
    assert conv["ok"] and conv["tf_rows"] == rec["n_samples"] * len(link_frames(ur5))
    msgs = read_mcap(out / f"{spec.name}.mcap")
    pc = msgs["/scene/cloud"][0][1]
    assert conv["cloud_points"] == len(pc.data) // pc.point_stride > 100
    assert rec["rrd"]["verify"]["ok"] and rec["rrd"]["bytes"] == (out / f"{spec.name}.rrd").stat().st_size
    assert rec["mcap"]["bytes"] == (out / f"{spec.name}.mcap").stat().st_size


def test_the_logged_tree_and_path_are_plan_scenes(exported, scene_dir, ur5):
    spec, rec, out = exported
    data = load_scene_data(scene_dir)
    kwargs = dict(planner="rrt_star", seed=1, time_limit=30.0, step=0.05, tool_radius=0.05, robot=ur5,
                  settings={"max_iterations": SETTINGS.max_iterations})  # fmt: skip
    result, tree_pos, tree_par = plan_with_tree(data.scene, PROBLEM["start"], PROBLEM["goal"], **kwargs)
    plain = plan_scene(data.scene, PROBLEM["start"], PROBLEM["goal"], **kwargs)
    # keeping the tree changes nothing
    assert result["waypoints"] == plain["waypoints"] and result["smoothed"] == plain["smoothed"]
    assert len(tree_pos) == len(tree_par) == result["final_tree_size"] == rec["tree_vertices"]
    msgs = read_mcap(out / f"{spec.name}.mcap")
    tree = msgs["/plan/tree"][0][1].entities[0].lines[0]
    assert len(tree.points) == len(tree_pos) and len(tree.indices) == 2 * int((tree_par >= 0).sum())
    path = msgs["/plan/smoothed"][0][1].entities[0].lines[0]
    assert len(path.points) == len(result["smoothed"])


def test_same_run_same_mcap_bytes(exported, scene_dir, ur5, tmp_path):
    spec, _, out = exported
    again = export_run(spec, PROBLEM, load_scene_data(scene_dir), ur5, dataclasses.replace(SETTINGS, check=False),
                       tmp_path, tool_radius=0.05)  # fmt: skip
    assert "check" not in again["mcap"] and again["checks_ok"] is None
    assert (tmp_path / f"{spec.name}.mcap").read_bytes() == (out / f"{spec.name}.mcap").read_bytes()


class _Stub:
    """A predictor stand-in: always the hole's passage, shifted by 1 mm (so it differs from the oracle)."""

    def predict_on(self, grid, spec, start, goal):
        assert grid.shape == (32, 32, 32) and tuple(spec.shape) == grid.shape
        return np.asarray(PASSAGE) + 0.001


def test_learned_run_shows_predicted_vs_expert_bottlenecks(scene_dir, ur5, tmp_path):
    expert = {PROBLEM["id"]: np.array([[0.45, 0.01, 0.41], [0.46, 0.0, 0.4]])}
    spec = RunSpec(PROBLEM["id"], "b_rrt_star_learned", seed=0)
    rec = export_run(spec, PROBLEM, load_scene_data(scene_dir), ur5, dataclasses.replace(SETTINGS, check=False),
                     tmp_path, tool_radius=0.05, predictor=_Stub(), expert=expert)  # fmt: skip
    assert rec["solved"] and rec["bottlenecks_predicted_source"] == "learned" and rec["n_expert"] == 2
    msgs = read_mcap(tmp_path / f"{spec.name}.mcap")
    pred = [(s.pose.position.x, s.pose.position.y)
            for s in msgs["/plan/bottlenecks/predicted"][0][1].entities[0].spheres]
    exp = [(s.pose.position.x, s.pose.position.y) for s in msgs["/plan/bottlenecks/expert"][0][1].entities[0].spheres]
    np.testing.assert_allclose(pred, np.asarray(PASSAGE)[:, :2] + 0.001)
    np.testing.assert_allclose(exp, expert[PROBLEM["id"]][:, :2])
    with pytest.raises(BrrtInputError, match="b_rrt_star_learned needs a bottleneck predictor"):
        export_run(RunSpec(PROBLEM["id"], "b_rrt_star_learned"), PROBLEM, load_scene_data(scene_dir), ur5,
                   SETTINGS, tmp_path, tool_radius=0.05)  # fmt: skip


def test_oracle_runs_at_the_expert_labels_else_at_the_passages(scene_dir, ur5, tmp_path):
    data = load_scene_data(scene_dir)
    settings = dataclasses.replace(SETTINGS, check=False)
    spec = RunSpec(PROBLEM["id"], "b_rrt_star_oracle", seed=2)
    labels = np.array([[0.44, 0.0, 0.4], [0.46, 0.0, 0.4]])
    rec = export_run(spec, PROBLEM, data, ur5, settings, tmp_path / "a", tool_radius=0.05,
                     expert={PROBLEM["id"]: labels})  # fmt: skip
    assert rec["solved"] and rec["bottlenecks_predicted_source"] == "oracle:labels"
    pred = msgs_points(read_mcap(tmp_path / "a" / f"{spec.name}.mcap"), "predicted")
    np.testing.assert_allclose(pred, labels)
    rec = export_run(spec, PROBLEM, data, ur5, settings, tmp_path / "b", tool_radius=0.05, expert={})
    assert rec["bottlenecks_predicted_source"] == "oracle:passages" and rec["n_expert"] == 0
    np.testing.assert_allclose(msgs_points(read_mcap(tmp_path / "b" / f"{spec.name}.mcap"), "predicted"), PASSAGE)


def msgs_points(msgs, kind: str) -> np.ndarray:
    spheres = msgs[f"/plan/bottlenecks/{kind}"][0][1].entities[0].spheres
    return np.array([(s.pose.position.x, s.pose.position.y, s.pose.position.z) for s in spheres])


def test_selection_and_settings():
    from brrt.evaluation.benchmark import run_seed

    problems = [{"id": f"eval-{f}-000{i}-000", "family": f} for f in ("a", "b") for i in range(3)]
    s = ExportSettings(per_family=2, planners=("rrt_star", "b_rrt_star_oracle"), seed=4, seed_index=1)
    runs = select_runs(problems, s)
    k0, k1 = run_seed(4, "eval-a-0000-000", 1), run_seed(4, "eval-a-0001-000", 1)  # evaluate's seeds of run 1
    assert k0 != k1
    assert [r.name for r in runs][:3] == [f"eval-a-0000-000__rrt_star__s{k0}",
                                          f"eval-a-0000-000__b_rrt_star_oracle__s{k0}",
                                          f"eval-a-0001-000__rrt_star__s{k1}"]  # fmt: skip
    assert len(runs) == 8 and {r.problem for r in runs} == {"eval-a-0000-000", "eval-a-0001-000",
                                                            "eval-b-0000-000", "eval-b-0001-000"}  # fmt: skip
    explicit = ExportSettings(runs=(RunSpec("eval-b-0002-000", "rrt_star", 7),))
    assert [r.name for r in select_runs(problems, explicit)] == ["eval-b-0002-000__rrt_star__s7"]
    with pytest.raises(BrrtInputError, match="eval-c-0000-000"):
        select_runs(problems, ExportSettings(runs=(RunSpec("eval-c-0000-000", "rrt_star"),)))
    with pytest.raises(ConfigError, match="rate_hz"):
        ExportSettings(rate_hz=25.0)
    with pytest.raises(ConfigError, match="unknown planner 'b_rrt'"):
        ExportSettings(planners=("b_rrt",))
    with pytest.raises(ConfigError, match="'export_logs.planners' is empty"):
        ExportSettings(planners=())
    for key in ("seed", "seed_index"):
        with pytest.raises(ConfigError, match=f"'export_logs.{key}' must be >= 0"):
            ExportSettings(**{key: -1})


def test_execute_without_a_joint_path_and_below_50_hz(ur5):
    t, Q = execute({"joint_path": []}, ur5)
    assert t.shape == (0,) and Q.shape == (0, ur5.nq)
    with pytest.raises(BrrtInputError, match="50 Hz"):
        execute({"joint_path": [list(ur5.q_home)] * 2}, ur5, rate_hz=20.0)
    Qp = np.stack([ur5.q_home, ur5.q_home + 0.3])
    t, Q = execute({"joint_path": Qp.tolist()}, ur5, rate_hz=100.0, velocity_scale=0.5)
    assert_within_velocity_limits(t, Q, 0.5 * np.asarray(ur5.v_max))
    assert np.diff(t).max() <= 0.01 + 1e-12


def test_checks_reject_a_truncated_mcap_and_a_foreign_rrd(exported, tmp_path):
    spec, _, out = exported
    bad = tmp_path / "bad.mcap"
    bad.write_bytes((out / f"{spec.name}.mcap").read_bytes()[:4000])
    assert check_mcap(bad)["ok"] is False
    junk = tmp_path / "junk.rrd"
    junk.write_bytes(b"not an rrd file at all")
    assert verify_rrd(junk)["ok"] is False


# ---------------------------------------------------------------------------------------------- the CLI
def test_cli_plan_writes_mcap_and_rrd_that_pass_the_checks(scene_dir, ur5, tmp_path, capsys):
    mcap, rrd = tmp_path / "plan.mcap", tmp_path / "plan.rrd"
    rc = main(["plan", str(scene_dir / "scene.json"), "--start", START, "--goal", GOAL, "--seed", "1",
               "--out", str(tmp_path / "result.json"), "--mcap", str(mcap), "--rrd", str(rrd)])  # fmt: skip
    assert rc == 0, capsys.readouterr().err
    result = json.loads((tmp_path / "result.json").read_text())
    check = check_mcap(mcap)
    assert check["ok"] and {"/tf", "/plan/tree", "/plan/smoothed", "/scene/obstacles"} <= set(check["topics"])
    assert verify_rrd(rrd)["ok"]
    msgs = read_mcap(mcap)
    t, Q = joint_states(msgs)
    expected_t, _ = execute(result, ur5)
    assert len(msgs["/tf"]) == len(expected_t) == len(t) > 10
    assert_within_velocity_limits(t, Q, np.asarray(ur5.v_max))
    tree = msgs["/plan/tree"][0][1].entities[0].lines[0]
    assert len(tree.points) == result["final_tree_size"]
    assert f"{len(t)} trajectory samples" in capsys.readouterr().out


def test_cli_plan_rejects_a_wrong_log_suffix_before_planning(scene_dir, tmp_path, capsys):
    rc = main(["plan", str(scene_dir / "scene.json"), "--start", START, "--goal", GOAL,
               "--out", str(tmp_path / "r.json"), "--mcap", str(tmp_path / "r.rrd")])  # fmt: skip
    assert rc == 2 and "--mcap: expected a .mcap file name" in capsys.readouterr().err
    assert not (tmp_path / "r.json").exists() and not (tmp_path / "r.rrd").exists()
