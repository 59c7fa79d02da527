"""`brrt plan`: a solved plan with every result key, no-plan exit 3, bad input exit 2, a point-cloud world,
determinism, and a planning start-up free of torch and open3d."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from brrt.cli import main
from brrt.geometry.scene import Box, Obstacle, Pose, Scene
from brrt.geometry.scene_io import save_scene, write_point_cloud
from brrt.planning.arm_check import ArmCollisionChecker
from brrt.planning.collision import SceneChecker
from brrt.planning.pipeline import RESULT_KEYS
from brrt.planning.settings import RRTStarSettings
from brrt.planning.smoothing import dense_path_check

START, GOAL = "0.3,0.25,0.3", "0.6,0.25,0.5"  # either side of the wall, the straight segment blocked
PYTHON = str(Path(sys.executable))


def wall_with_hole(x: float = 0.45, hole: float = 0.2, t: float = 0.02) -> Scene:
    """A wall x = 0.45 (y in [-0.4, 0.4], z in [0.1, 0.7]) with a 20 cm square hole centred at (0.45, 0, 0.4)."""
    obs, h = [], hole / 2

    def box(name, y0, y1, z0, z1):
        obs.append(Obstacle(name, Box((t, y1 - y0, z1 - z0)), Pose((x, (y0 + y1) / 2, (z0 + z1) / 2))))

    box("bottom", -0.4, 0.4, 0.1, 0.4 - h)
    box("top", -0.4, 0.4, 0.4 + h, 0.7)
    box("left", -0.4, -h, 0.4 - h, 0.4 + h)
    box("right", h, 0.4, 0.4 - h, 0.4 + h)
    return Scene(tuple(obs), name="wall_with_hole")


def closed_box(c=(0.6, -0.2, 0.3), inner: float = 0.16, t: float = 0.02) -> Scene:
    """Six walls enclosing free space around ``c``: a goal inside is free but cannot be reached."""
    obs = []
    for axis in range(3):
        for sgn in (-1, 1):
            size = [inner + 2 * t] * 3
            size[axis] = t
            pos = list(c)
            pos[axis] += sgn * (inner + t) / 2
            obs.append(Obstacle(f"wall_{axis}{'+' if sgn > 0 else '-'}", Box(tuple(size)), Pose(tuple(pos))))
    return Scene(tuple(obs), name="closed_box")


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("plan")
    save_scene(wall_with_hole(), d / "hole.json")
    save_scene(closed_box(), d / "closed.json")
    # a "sensed" cloud of the wall: its surface points every 1 cm
    rng = np.random.default_rng(0)
    pts = []
    for ob in wall_with_hole().obstacles:
        lo = np.array(ob.pose.position) - np.array(ob.shape.size) / 2
        n = int(np.prod(np.maximum(np.array(ob.shape.size) / 0.01, 1)))
        pts.append(lo + rng.random((n, 3)) * np.array(ob.shape.size))
    write_point_cloud(d / "hole.ply", np.concatenate(pts))
    return {"hole": d / "hole.json", "closed": d / "closed.json", "cloud": d / "hole.ply", "dir": d}


def run(capsys, *args: str) -> tuple[int, str, str]:
    rc = main(["plan", *args])
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_solved_plan_in_a_fresh_process_writes_every_key_without_torch_or_open3d(files, tmp_path, ur5):
    out = tmp_path / "result.json"
    code = (
        "import sys; from brrt.cli import main; "
        f"rc = main(['plan', {str(files['hole'])!r}, '--start', {START!r}, '--goal', {GOAL!r}, '--seed', '1', "
        f"'--out', {str(out)!r}]); "
        "bad = [m for m in ('torch', 'open3d', 'rerun', 'mcap') if m in sys.modules]; "
        "print('HEAVY', bad); sys.exit(rc)"
    )
    res = subprocess.run([PYTHON, "-c", code], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "HEAVY []" in res.stdout
    r = json.loads(out.read_text())
    assert set(RESULT_KEYS) <= set(r)
    assert r["solved"] is True and r["planner"] == "rrt_star" and r["seed"] == 1 and r["bottlenecks"] == []
    assert r["tool_radius"] == 0.05 and r["step"] == 0.05
    W = np.array(r["waypoints"])
    assert np.allclose(W[0], [0.3, 0.25, 0.3]) and np.allclose(W[-1], [0.6, 0.25, 0.5])
    assert r["path_length"] == pytest.approx(np.linalg.norm(np.diff(W, axis=0), axis=1).sum())
    assert r["planning_time_s"] > 0 and r["time_limit_s"] == 10.0  # the default --time-limit
    assert r["tree_size"] >= len(W) and r["collision_checks"] > 0
    assert r["iterations"] > 0 and r["min_clearance"] >= -1e-9
    scene = wall_with_hole()
    assert dense_path_check(W, scene, 0.05).free
    S = np.array(r["smoothed"])
    assert np.allclose(S[0], W[0]) and np.allclose(S[-1], W[-1]) and dense_path_check(S, scene, 0.05).free
    assert r["smoothed_length"] <= r["path_length"] + 1e-9
    Q = np.array(r["joint_path"])
    assert r["joint_path_ok"] is True and Q.shape == (len(S), 6)
    assert np.max(np.abs(np.diff(Q, axis=0))) < 0.5
    # the whole-arm verdict is the arm checker's on the written joint path (the geometry world: exact scene only)
    hit = ArmCollisionChecker(ur5, scene).check(Q)
    assert r["arm_collision_free"] is hit.free and set(r["arm_checks"]) == {"scene"}
    where = {"index": hit.index, "link": hit.link, "obstacle": hit.obstacle}
    assert r["arm_checks"]["scene"] == {"free": hit.free, **where}
    if hit.free:
        assert r["arm_collision"] is None
    else:
        assert r["arm_collision"] == where
        assert hit.obstacle in {o.name for o in scene.obstacles}


def test_same_seed_same_waypoints_and_b_rrt_star(files, tmp_path, capsys):
    outs = []
    for i, seed in enumerate(("4", "4", "5")):
        out = tmp_path / f"r{i}.json"
        rc, said, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL, "--seed", seed,
                            "--out", str(out))
        assert rc == 0, err
        outs.append(json.loads(out.read_text()))
        # the summary line gives the search time in the unit that shows it (ms below a second)
        t = outs[-1]["planning_time_s"]
        assert f"solved in {t * 1e3:.2f} ms" in said if t < 1 else f"solved in {t:.2f} s" in said
        assert f"tree {outs[-1]['tree_size']}," in said
    assert outs[0]["waypoints"] == outs[1]["waypoints"] and outs[0]["smoothed"] == outs[1]["smoothed"]
    assert outs[0]["waypoints"] != outs[2]["waypoints"]

    out = tmp_path / "b.json"
    rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL, "--planner", "b_rrt_star",
                     "--bottlenecks", "0.45,0,0.4; 0.40,0.1,0.35;0.5,0.1,0.45", "--out", str(out))  # fmt: skip
    assert rc == 0, err
    r = json.loads(out.read_text())
    given = [[0.45, 0, 0.4], [0.4, 0.1, 0.35], [0.5, 0.1, 0.45]]
    assert r["planner"] == "b_rrt_star" and r["bottlenecks"] == r["bottlenecks_given"] == given
    assert r["bottlenecks_moved_m"] == [0.0, 0.0, 0.0]  # --project-radius 0 by default: the points as given
    # the hole's centre is free; the other two lie within the tool radius of the wall at the hole's edge
    assert r["bottlenecks_blocked"] == [False, True, True]
    assert r["bottlenecks_outside_domain"] == [False, False, False] and "outside the sampling domain" not in err
    warned = [ln for ln in err.splitlines() if "warning: bottleneck" in ln]  # each blocked point said, not the free
    assert warned == [f"brrt plan: warning: bottleneck {i} {pt} is inside an obstacle of the planner's map (kept "
                      "there: --project-radius 0)" for i, pt in ((2, [0.4, 0.1, 0.35]), (3, [0.5, 0.1, 0.45]))]
    assert dense_path_check(np.array(r["waypoints"]), wall_with_hole(), 0.05).free

    out = tmp_path / "far.json"  # a point 3 m up, above any workspace: planned with, and said
    rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL, "--planner", "b_rrt_star",
                     "--bottlenecks", "0.45,0,0.4;0.45,0,3", "--out", str(out))  # fmt: skip
    assert rc == 0, err
    assert json.loads(out.read_text())["bottlenecks_outside_domain"] == [False, True]
    assert "warning: bottleneck 2 [0.45, 0.0, 3.0] is outside the sampling domain (the tree may leave the box" in err

    out = tmp_path / "p.json"
    rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL, "--planner", "b_rrt_star",
                     "--bottlenecks", "0.45,0,0.4; 0.40,0.1,0.35;0.5,0.1,0.45", "--project-radius", "0.15",
                     "--out", str(out))  # fmt: skip
    assert rc == 0, err
    p = json.loads(out.read_text())
    assert (p["bottlenecks_given"] == given and p["bottlenecks_moved_m"][0] == 0.0
            and min(p["bottlenecks_moved_m"][1:]) > 0)
    for i in (2, 3):
        assert (f"warning: bottleneck {i} {given[i - 1]} is inside an obstacle of the planner's map (moved "
                f"{p['bottlenecks_moved_m'][i - 1]:.3f} m to free space)") in err


def test_a_step_longer_than_the_workspace_is_planned_with_a_warning(files, tmp_path, capsys):
    out = tmp_path / "long.json"
    rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL, "--step", "5",
                     "--max-iterations", "3000", "--out", str(out))  # fmt: skip
    assert rc in (0, 3), err  # planned (a straight-line tree may not get through the hole in 3000 iterations)
    assert json.loads(out.read_text())["solved"] == (rc == 0)
    assert "warning: --step 5 m is longer than the workspace box of robot 'ur5' is across (" in err
    assert "(the goal tolerance is the step; the default step is 0.05 m)" in err
    for step, warned in (("2.8", False), ("2.9", True)):  # the UR5's box is 2.88 m across
        rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL, "--step", step,
                         "--max-iterations", "300", "--out", str(out))  # fmt: skip
        assert rc in (0, 3) and ("warning: --step" in err) == warned, (step, err)


def test_plan_scene_moves_bottlenecks_out_of_obstacles_when_asked():
    from brrt.planning.pipeline import plan_scene

    start, goal = [float(v) for v in START.split(",")], [float(v) for v in GOAL.split(",")]
    given = [[0.45, 0, 0.4], [0.4, 0.1, 0.35], [0.5, 0.1, 0.45]]
    r = plan_scene(wall_with_hole(), start, goal, planner="b_rrt_star", bottlenecks=given, seed=0,
                   sampler_settings={"project_radius": 0.15}, smooth=False, joint_path_enabled=False,
                   arm_check=False)  # fmt: skip
    moved, B = np.asarray(r["bottlenecks_moved_m"]), np.asarray(r["bottlenecks"])
    assert r["bottlenecks_given"] == given and r["sampler_settings"]["project_radius"] == 0.15
    assert np.allclose(np.linalg.norm(B - np.asarray(given), axis=1), moved, atol=1e-6)
    # the first point is the hole's centre (free); the other two lie 4 cm from the wall's faces at the hole's
    # edge, inside the tool radius (5 cm): moved
    assert moved[0] == 0.0 and moved[1] > 0 and moved[2] > 0
    assert SceneChecker(wall_with_hole(), 0.05).points_free(B).all()
    assert dense_path_check(np.array(r["waypoints"]), wall_with_hole(), 0.05).free


def test_enclosed_goal_exits_3_with_unsolved_result(files, tmp_path, capsys, monkeypatch):
    from brrt.planning import rrt_star

    given = []  # the settings the search is given: --time-limit's 0.3 s, not the default 10 s
    solve = rrt_star.solve
    monkeypatch.setattr(rrt_star, "solve", lambda p, c, smp, st, rng: given.append(st) or solve(p, c, smp, st, rng))
    out = tmp_path / "none.json"
    rc, _, err = run(capsys, str(files["closed"]), "--start", "0.35,0.1,0.4", "--goal", "0.6,-0.2,0.3",
                     "--time-limit", "0.3", "--out", str(out))  # fmt: skip
    assert rc == 3, err
    assert "no path" in err
    assert [s.time_limit_s for s in given] == [0.3]
    r = json.loads(out.read_text())
    assert r["solved"] is False and r["waypoints"] == [] and r["smoothed"] == [] and r["joint_path"] == []
    assert r["path_length"] is None and r["iterations"] > 0 and r["time_limit_s"] == 0.3
    # it ends at whichever budget binds first: the 0.3 s limit (honoured: not before it), or the iteration cap
    if r["message"] == "time limit reached":
        assert r["planning_time_s"] >= 0.3 - 1e-9, r
    else:
        assert r["message"] == "iteration budget exhausted" and r["iterations"] == given[0].max_iterations, r
    assert set(RESULT_KEYS) <= set(r)


@pytest.mark.parametrize(
    "extra, needle",
    [
        (["--start", "0.3,nan,0.3"], "--start"),
        (["--goal", "0.6,0.25"], "--goal"),
        (["--tool-radius", "0"], "--tool-radius"),
        (["--tool-radius", "-0.1"], "--tool-radius"),
        (["--step", "0"], "--step"),
        (["--planner", "b_rrt_star", "--bottlenecks", "0.4,0.1,0.35", "--project-radius", "-1"], "--project-radius"),
        (["--time-limit", "-1"], "--time-limit"),
        (["--planner", "prm"], "unknown planner"),
        (["--planner", "b_rrt_star"], "--bottlenecks"),
        (["--planner", "b_rrt_star", "--bottlenecks", "0.4,0.1;0.5,0.1,0.4"], "--bottlenecks"),
        (["--bottlenecks", "a,b,c"], "--bottlenecks"),
        (["--start", "0.45,0.3,0.3"], "--start [0.45, 0.3, 0.3] is in collision"),  # the sphere overlaps the wall
        # below the mounting plane: outside the sampling domain, named by its option, with the box
        (["--goal", "0.6,0.25,-0.1"],
         "--goal [0.6, 0.25, -0.1] is outside the workspace box of robot 'ur5': z = -0.1 is below 0.0 (the box ["),
        # just outside: the failing coordinate and bound unrounded, so the message cannot read as a point inside
        (["--goal", "0.5,0,-0.00001"], "z = -1e-05 is below 0.0"),
        # inside the robot's own base column: no IK, named by its option
        (["--goal", "0.0,0.0,0.3"], "--goal [0.0, 0.0, 0.3] is outside the reachable workspace"),
        (["--goal", "1.5,0.0,0.4"], "--goal [1.5, 0.0, 0.4] is outside the workspace box"),  # beyond reach
        (["--start", "5,5,5"], "--start [5.0, 5.0, 5.0] is outside the workspace box"),
    ],
)
def test_bad_input_exits_2_with_one_line_and_no_file(files, tmp_path, capsys, extra, needle):
    out = tmp_path / "bad.json"
    args = {"--start": START, "--goal": GOAL}
    rest: list[str] = []
    it = iter(extra)
    for k in it:
        v = next(it)
        if k in args:
            args[k] = v
        else:
            rest += [k, v]
    rc, stdout, err = run(capsys, str(files["hole"]), *[x for kv in args.items() for x in kv], *rest, "--out", str(out))
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("brrt plan: error:") and needle in lines[0], err
    assert "Traceback" not in err and not out.exists()


def test_point_cloud_world(files, tmp_path, capsys):
    out = tmp_path / "cloud.json"
    rc, _, err = run(capsys, str(files["cloud"]), "--start", START, "--goal", GOAL, "--out", str(out))
    assert rc == 0, err
    r = json.loads(out.read_text())
    assert r["world"] == "sensed" and r["solved"] is True and r["octree_resolution"] == 0.02
    W = np.array(r["waypoints"])
    assert np.allclose(W[0], [0.3, 0.25, 0.3]) and np.allclose(W[-1], [0.6, 0.25, 0.5])
    # the octree's voxels cover the wall, so a path planned in it clears the true wall as well
    assert dense_path_check(np.array(r["smoothed"]), wall_with_hole(), 0.05).free
    assert "octree" in r["arm_checks"] and "scene" not in r["arm_checks"]
    rc, _, err = run(capsys, str(files["cloud"]), "--start", START, "--goal", GOAL, "--world", "geometry",
                     "--out", str(out))  # fmt: skip
    assert rc == 2 and "point cloud" in err


def test_plan_help_is_fast_and_lists_the_options():
    res = subprocess.run([PYTHON, "-X", "importtime", "-m", "brrt.cli", "plan", "--help"], capture_output=True,
                         text=True, timeout=60)  # fmt: skip
    assert res.returncode == 0
    for opt in ("--start", "--goal", "--planner", "--bottlenecks", "--seed", "--time-limit", "--max-iterations",
                "--step", "--tool-radius", "--world", "--sensed-margin", "--single-camera", "--robot", "--reach-map",
                "--camera-yaw", "--out"):  # fmt: skip
        assert opt in res.stdout
    assert f"default {RRTStarSettings().max_iterations}, the planner's" in " ".join(res.stdout.split())
    imported = {line.split("|")[-1].strip() for line in res.stderr.splitlines() if "|" in line}
    assert not {"torch", "open3d", "pinocchio", "fcl"} & imported


def test_scene_sensed_with_the_camera(files, tmp_path, capsys):
    out = tmp_path / "sensed.json"
    rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL, "--world", "sensed", "--seed", "2",
                     "--out", str(out))  # fmt: skip
    assert rc == 0, err
    r = json.loads(out.read_text())
    assert r["world"] == "sensed" and r["solved"] is True
    assert set(r["arm_checks"]) == {"scene", "octree"}  # the arm is checked against the truth and the map
    assert r["arm_collision_free"] == (r["arm_checks"]["scene"]["free"] and r["arm_checks"]["octree"]["free"])
    # the fused camera rig and the default safety margin: the raw and the smoothed path clear the true wall
    assert r["sensed_margin"] == pytest.approx(0.01) and r["tool_radius"] == 0.05
    assert dense_path_check(np.array(r["waypoints"]), wall_with_hole(), 0.05).free
    assert dense_path_check(np.array(r["smoothed"]), wall_with_hole(), 0.05).free


def test_sensed_margin_option(files, tmp_path, capsys):
    out = tmp_path / "m.json"
    rc, _, err = run(capsys, str(files["cloud"]), "--start", START, "--goal", GOAL, "--sensed-margin", "0.03",
                     "--out", str(out))  # fmt: skip
    assert rc == 0, err
    r = json.loads(out.read_text())
    assert r["sensed_margin"] == 0.03 and r["tool_radius"] == 0.05
    assert r["min_clearance"] >= -1e-9  # measured for the inflated sphere: at least 3 cm beyond the real one
    rc, _, err = run(capsys, str(files["cloud"]), "--start", START, "--goal", GOAL, "--out", str(out))
    assert rc == 0 and json.loads(out.read_text())["sensed_margin"] == pytest.approx(0.01)  # auto
    bad = tmp_path / "bad.json"
    for extra, needle in ((["--sensed-margin", "-0.01"], "--sensed-margin"),
                          (["--sensed-margin", "0.02", "--world", "geometry"], "sensed world only"),
                          (["--sensed-margin", "0.3"], "safety margin")):  # fmt: skip
        scene = files["hole"] if "geometry" in extra else files["cloud"]
        rc, _, err = run(capsys, str(scene), "--start", START, "--goal", GOAL, *extra, "--out", str(bad))
        assert rc == 2 and needle in err and not bad.exists(), err


def test_an_empty_point_cloud_is_bad_input(tmp_path, capsys):
    empty = tmp_path / "empty.ply"
    empty.write_bytes(
        b"ply\nformat binary_little_endian 1.0\nelement vertex 0\nproperty double x\nproperty double y\n"
        b"property double z\nend_header\n"
    )
    out = tmp_path / "r.json"
    code, _, err = run(capsys, str(empty), "--start", START, "--goal", GOAL, "--out", str(out))
    assert code == 2
    assert "empty.ply" in err and len(err.strip().splitlines()) == 1
    assert not out.exists()


def test_unknown_occupied_needs_a_sensed_scene_file(files, tmp_path, capsys):
    out = tmp_path / "u.json"
    for scene, extra in ((files["cloud"], []), (files["hole"], ["--world", "geometry"])):
        rc, _, err = run(capsys, str(scene), "--start", START, "--goal", GOAL, "--unknown", "occupied", *extra,
                         "--out", str(out))  # fmt: skip
        assert rc == 2 and "--unknown occupied" in err and not out.exists(), err


def test_plan_samples_a_reach_map_and_refuses_another_robots(files, tmp_path, capsys, ur5):
    import dataclasses

    from brrt.reachability import ReachSettings, compute_reach_map, load_reach_map

    reach = compute_reach_map(ur5, ReachSettings(resolution=0.1, seed=3), progress=False)
    reach.save(tmp_path / "reach.npz")
    out = tmp_path / "r.json"
    rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL, "--seed", "2",
                     "--reach-map", str(tmp_path / "reach.npz"), "--out", str(out))  # fmt: skip
    assert rc == 0, err
    r = json.loads(out.read_text())
    assert r["solved"] and r["reach_map"] == str(tmp_path / "reach.npz") and r["domain"] == {"type": "ReachMap"}
    assert load_reach_map(tmp_path / "reach.npz").contains(np.array(r["waypoints"])).all()
    # the UR5's map given as another robot's: its voxels and IK seeds are the UR5's, so it is refused
    dataclasses.replace(reach, robot="abb_irb1410").save(tmp_path / "abb.npz")
    out2 = tmp_path / "r2.json"
    rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL,
                     "--reach-map", str(tmp_path / "abb.npz"), "--out", str(out2))  # fmt: skip
    assert rc == 2 and "abb_irb1410" in err and "--robot ur5" in err and not out2.exists(), err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize("extra, needle", [
    (["--seed", "-1"], "--seed: must be >= 0"),
    (["--bottlenecks", "0.45,0,0.4"], "--bottlenecks: only b_rrt_star"),
    (["--project-radius", "0.1"], "--project-radius: only b_rrt_star"),
    (["--unknown", "free"], "--unknown free: only a sensed world"),
    (["--max-iterations", "0"], "--max-iterations: must be from 1 to 1e+15, got 0"),
    (["--max-iterations", "99999999999999999999"], "--max-iterations: must be from 1 to 1e+15"),  # C's int64
    (["--unknown", "occupied"], "--unknown occupied: only a sensed world has unseen space"),
    (["--planner", "b_rrt_star", "--bottlenecks", "0.45,0,0.4;nan,0,0.4"],
     "--bottlenecks: point 2 [nan, 0.0, 0.4] has a non-finite value"),
    (["--sensed-margin", "0"], "--sensed-margin: the safety margin applies to a sensed world only"),  # 0 is given too
    (["--camera-yaw", "30"], "--camera-yaw: only a scene file that is sensed has cameras"),
    (["--camera-yaw", "1e300", "--world", "sensed"], "--camera-yaw: a heading in degrees from -360 to 360"),
])
def test_options_that_would_do_nothing_or_crash_are_bad_input(files, tmp_path, capsys, extra, needle):
    out = tmp_path / "r.json"
    rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL, *extra, "--out", str(out))
    assert rc == 2 and needle in err and len(err.strip().splitlines()) == 1 and not out.exists(), err


def test_out_naming_a_folder_is_bad_input(files, tmp_path, capsys):
    rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL, "--out", str(tmp_path))
    assert rc == 2 and "is a folder" in err and "Traceback" not in err, err


def test_version_prints_the_package_version(capsys):
    from brrt import __version__

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out == f"brrt {__version__}\n"


def test_an_unknown_option_is_said_by_the_subcommand_with_its_help(files, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        main(["plan", str(files["hole"]), "--start", START, "--goal", GOAL, "--out", str(tmp_path / "r.json"),
              "--bogus", "1"])  # fmt: skip
    err = capsys.readouterr().err
    assert exc.value.code == 2 and not (tmp_path / "r.json").exists()
    assert err == "brrt plan: error: unrecognized arguments: --bogus 1 (see brrt plan --help)\n", err


@pytest.mark.parametrize("flag", ["--out", "--mcap", "--rrd"])
def test_an_empty_output_name_is_named_not_read_as_the_current_folder(files, tmp_path, capsys, flag):
    args = ["--out", str(tmp_path / "r.json")] if flag != "--out" else []
    rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL, *args, flag, "")
    assert rc == 2 and err == f"brrt plan: error: {flag}: empty; give the name of the file to write\n", err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("option", ["--single-camera", "--unknown free", "--unknown occupied"])
def test_camera_options_on_a_point_cloud_are_bad_input(files, tmp_path, capsys, option):
    out = tmp_path / "r.json"
    rc, _, err = run(capsys, str(files["cloud"]), "--start", START, "--goal", GOAL, *option.split(), "--out", str(out))
    assert rc == 2 and err.startswith(f"brrt plan: error: {option.split()[0]}") and "point cloud" in err, err
    assert len(err.strip().splitlines()) == 1 and not out.exists()


def test_a_folder_given_as_the_scene_is_named_so(tmp_path, capsys):
    folder = tmp_path / "scene.json"
    folder.mkdir()
    rc, _, err = run(capsys, str(folder), "--start", START, "--goal", GOAL, "--out", str(tmp_path / "r.json"))
    assert rc == 2 and "is a folder, not a scene file" in err, err


def _plan_must_not_run(monkeypatch):
    import brrt.planning.pipeline as pipeline

    monkeypatch.setattr(pipeline, "plan_scene", lambda *a, **k: pytest.fail("planned before checking the outputs"))


@pytest.mark.parametrize("flag", ["--out", "--mcap", "--rrd"])
def test_an_output_under_a_file_is_bad_input_before_any_planning(files, tmp_path, capsys, monkeypatch, flag):
    _plan_must_not_run(monkeypatch)
    blocker = tmp_path / "b.json"
    blocker.write_text("{}")
    suffix = {"--out": ".json", "--mcap": ".mcap", "--rrd": ".rrd"}[flag]
    paths = {"--out": str(tmp_path / "r.json"), flag: str(blocker / f"x{suffix}")}
    rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL,
                     *[x for kv in paths.items() for x in kv])  # fmt: skip
    assert rc == 2 and f"{flag} {blocker / f'x{suffix}'}: {blocker} is a file, not a folder" in err, err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "r.json").exists()
    assert blocker.read_text() == "{}"


def test_a_log_file_that_is_a_folder_or_the_result_itself_is_bad_input(files, tmp_path, capsys, monkeypatch):
    _plan_must_not_run(monkeypatch)
    (tmp_path / "d.mcap").mkdir()
    out = tmp_path / "r.json"
    (tmp_path / "link.mcap").symlink_to(out)  # a log that would overwrite the result
    for extra, needle in ((["--mcap", str(tmp_path / "d.mcap")], "is a folder; give the name of the .mcap file"),
                          (["--mcap", str(tmp_path / "link.mcap")], "the same file as --out")):  # fmt: skip
        rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL, *extra, "--out", str(out))
        assert rc == 2 and needle in err and len(err.strip().splitlines()) == 1 and not out.exists(), err


def test_an_out_that_is_a_symlink_is_written_through_and_a_fifo_is_refused(files, tmp_path, capsys):
    import os

    target = tmp_path / "target" / "res.json"
    target.parent.mkdir()
    target.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(target)
    rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL, "--out", str(link))
    assert rc == 0, err
    assert link.is_symlink() and json.loads(target.read_text())["solved"] is True  # the link stays, its file is new
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL, "--out", str(fifo))
    assert rc == 2 and "exists and is not a regular file" in err and fifo.is_fifo(), err


def test_a_write_that_fails_past_the_checks_is_one_line_naming_the_file(files, tmp_path, capsys, monkeypatch):
    import os

    def full_disk(fd):
        raise OSError(28, "No space left on device")  # as a real full disk: no file name in the error

    monkeypatch.setattr(os, "fsync", full_disk)
    out = tmp_path / "r.json"
    rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL, "--out", str(out))
    assert rc == 2 and err == f"brrt plan: error: {out}: No space left on device\n", err
    assert list(tmp_path.iterdir()) == []  # no result, no temporary


def test_a_log_that_fails_leaves_no_log_and_no_result(files, tmp_path, capsys, monkeypatch):
    import brrt.logs.rerun_writer

    def broken(run, robot, path):
        raise OSError(28, "No space left on device", str(path))

    monkeypatch.setattr(brrt.logs.rerun_writer, "write_rrd", broken)
    kept = tmp_path / "old.rrd"
    kept.write_text("an earlier log, not written by this run")
    out, mcap = tmp_path / "r.json", tmp_path / "a.mcap"
    rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL, "--mcap", str(mcap),
                     "--rrd", str(kept), "--out", str(out))  # fmt: skip
    assert rc == 2 and f"{kept}: No space left on device" in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists() and not mcap.exists()  # the .mcap written before the failure goes too
    assert kept.read_text() == "an earlier log, not written by this run"  # but not a file this run did not write


def test_an_output_that_names_an_input_is_refused_and_the_input_kept(files, tmp_path, capsys, monkeypatch):
    _plan_must_not_run(monkeypatch)
    scene = tmp_path / "scene.json"
    scene.write_bytes(files["hole"].read_bytes())
    ckpt = tmp_path / "model.pt"
    ckpt.write_bytes(b"a checkpoint")
    (tmp_path / "link.json").symlink_to(scene)  # the same file by another name
    for extra, needle in (
        (["--out", str(scene)], f"--out {scene}: the same file as the scene, an input"),
        (["--out", str(tmp_path / "link.json")], "the same file as the scene"),
        (["--planner", "b_rrt_star", "--model", str(ckpt), "--out", str(ckpt)], "the same file as --model"),
    ):
        rc, _, err = run(capsys, str(scene), "--start", START, "--goal", GOAL, *extra)
        assert rc == 2 and needle in err and len(err.strip().splitlines()) == 1, err
    assert scene.read_bytes() == files["hole"].read_bytes() and ckpt.read_bytes() == b"a checkpoint"


def test_argparse_errors_are_one_line_and_integers_may_be_written_as_floats(files, tmp_path, capsys):
    for extra, needle in ((["--seed", "1.5"], "brrt plan: error: --seed: expected an integer, got '1.5'"),
                          (["--max-iterations", "1e5x"], "brrt plan: error: --max-iterations: expected an integer"),
                          (["--star", "0.3,0.25,0.3"], "brrt plan: error:")):  # whole option names only
        with pytest.raises(SystemExit) as exc:
            main(["plan", str(files["hole"]), "--goal", GOAL, *(["--start", START] if "--star" not in extra else []),
                  *extra, "--out", str(tmp_path / "r.json")])  # fmt: skip
        err = capsys.readouterr().err
        assert exc.value.code == 2 and needle in err and len(err.strip().splitlines()) == 1, err
        assert "(see brrt plan --help)" in err
    from brrt.planning import rrt_star

    given = []  # the settings the search is given
    solve = rrt_star.solve
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(rrt_star, "solve", lambda p, c, smp, st, rng: given.append(st) or solve(p, c, smp, st, rng))
        rc, _, err = run(capsys, str(files["hole"]), "--start", START, "--goal", GOAL, "--max-iterations", "3e3",
                         "--out", str(tmp_path / "r.json"))  # fmt: skip
    assert rc in (0, 3), err
    assert [s.max_iterations for s in given] == [3000] and type(given[0].max_iterations) is int
