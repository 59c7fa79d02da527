"""`brrt predict` and `brrt plan --model`: three finite points from a checkpoint, bad input exit 2 with one line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from brrt.cli import main
from brrt.errors import BrrtInputError
from brrt.geometry.scene_io import load_scene, save_scene
from brrt.labelling.dataset import LabelFrame
from brrt.learning.checkpoint import save_checkpoint
from brrt.learning.predict import load_predictor, predict_scene, predictor_extra, sense_grid
from brrt.learning.voxnet import BottleneckNet, BottleneckNetConfig, VoxNetConfig
from tests.learning.test_finetune import SPEC
from tests.test_cli_plan import GOAL, START, wall_with_hole


@pytest.fixture(scope="module")
def files(tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("predict")
    save_scene(wall_with_hole(), d / "hole.json")
    torch.manual_seed(0)
    cfg = BottleneckNetConfig(backbone=VoxNetConfig(n_classes=3, conv1_filters=4, conv2_filters=4), fc_hidden=16)
    net = BottleneckNet(cfg)
    with torch.no_grad():  # a "trained" net that answers the hole centre whatever the input: (0.45, 0, 0.4)
        for p in net.out.parameters():
            p.zero_()
        frame = LabelFrame.from_grid_spec(SPEC)
        net.out.bias.copy_(torch.tensor(frame.normalize([0.45, 0.0, 0.4] * 3), dtype=torch.float32))
    save_checkpoint(d / "model.pt", net, cfg, predictor_extra(frame, SPEC))
    save_checkpoint(d / "random.pt", BottleneckNet(cfg), cfg, predictor_extra(frame, SPEC))
    save_checkpoint(d / "no_frame.pt", net, cfg, {})
    (d / "corrupt.pt").write_bytes(b"not a checkpoint at all")
    return {"scene": d / "hole.json", "model": d / "model.pt", "random": d / "random.pt",
            "no_frame": d / "no_frame.pt", "corrupt": d / "corrupt.pt"}  # fmt: skip


def predict(capsys, files, tmp_path, *extra: str, model: str = "model") -> tuple[int, str, str, Path]:
    out = tmp_path / "bottlenecks.json"
    rc = main(["predict", str(files["scene"]), "--start", START, "--goal", GOAL, "--model", str(files[model]),
               "--out", str(out), *extra])  # fmt: skip
    cap = capsys.readouterr()
    return rc, cap.out, cap.err, out


def test_predict_writes_three_finite_points_in_metres(capsys, files, tmp_path):
    rc, out_text, _, out = predict(capsys, files, tmp_path, model="random")
    assert rc == 0, out_text
    pts = np.array(json.loads(out.read_text())["bottlenecks"])
    assert pts.shape == (3, 3) and np.all(np.isfinite(pts))
    # the same numbers as the library on the same sensed grid
    grid, spec = sense_grid(load_scene(files["scene"]))
    lib = load_predictor(files["random"]).predict(grid, [0.3, 0.25, 0.3], [0.6, 0.25, 0.5])
    assert spec == SPEC and np.allclose(pts, lib, atol=1e-5)
    # and the library's one-call predict_scene, from a checkpoint path or a loaded predictor, with the CLI's defaults
    scene = load_scene(files["scene"])
    for predictor in (files["random"], load_predictor(files["random"])):
        assert np.allclose(predict_scene(scene, [0.3, 0.25, 0.3], [0.6, 0.25, 0.5], predictor), pts, atol=1e-5)
    with pytest.raises(BrrtInputError, match="goal"):
        predict_scene(scene, [0.3, 0.25, 0.3], [0.6, np.nan, 0.5], files["random"])
    rc, _, _, out = predict(capsys, files, tmp_path)
    assert np.allclose(json.loads(out.read_text())["bottlenecks"], [[0.45, 0.0, 0.4]] * 3, atol=1e-5)


@pytest.mark.parametrize(
    "model, args, message",
    [
        ("corrupt", (), "not a brrt checkpoint (not a complete zip archive: truncated, or not written by torch.save)"),
        ("no_frame", (), "label_frame"),
        ("model", ("--start", "nan,0,0.3"), "non-finite"),
        ("model", ("--start", "1,2"), "3 comma-separated"),
        ("model", ("--start", "5,5,5"), "--start [5.0, 5.0, 5.0] is outside the network's grid"),
        ("model", ("--goal", "-0.6,0.25,3.5"), "--goal [-0.6, 0.25, 3.5] is outside the network's grid"),
    ],
)
def test_bad_input_is_one_line_and_exit_2_with_no_output(capsys, files, tmp_path, model, args, message):
    out = tmp_path / "bottlenecks.json"
    argv = ["predict", str(files["scene"]), "--start", START, "--goal", GOAL, "--model", str(files[model]),
            "--out", str(out)]  # fmt: skip
    for i in range(0, len(args), 2):
        argv[argv.index(args[i]) + 1] = args[i + 1]
    rc = main(argv)
    err = capsys.readouterr().err
    assert rc == 2 and message in err and err.count("\n") == 1
    assert not out.exists()


def test_missing_checkpoint_is_exit_2(capsys, files, tmp_path):
    files = {**files, "missing": tmp_path / "nope.pt"}
    rc, _, err, out = predict(capsys, files, tmp_path, model="missing")
    assert rc == 2 and "not found" in err and not out.exists()


def test_plan_with_model_samples_the_predicted_bottlenecks(capsys, files, tmp_path):
    out = tmp_path / "plan.json"
    rc = main(["plan", str(files["scene"]), "--start", START, "--goal", GOAL, "--planner", "b_rrt_star",
               "--model", str(files["model"]), "--seed", "1", "--out", str(out)])  # fmt: skip
    capsys.readouterr()
    assert rc == 0
    result = json.loads(out.read_text())
    assert result["solved"] and result["bottlenecks_used"] and result["model"] == str(files["model"])
    assert np.allclose(result["bottlenecks"], [[0.45, 0.0, 0.4]] * 3, atol=1e-5)
    # --bottlenecks and --model together are an error (one would go unused: a text file as --model went unread);
    # --model with plain RRT* is one too
    before = out.read_bytes()
    rc = main(["plan", str(files["scene"]), "--start", START, "--goal", GOAL, "--planner", "b_rrt_star",
               "--model", str(files["corrupt"]), "--bottlenecks", "0.45,0.01,0.4", "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and err == ("brrt plan: error: --model and --bottlenecks: give one (--bottlenecks plans with the "
                               "points given, --model predicts them for the scene)\n")  # fmt: skip
    assert out.read_bytes() == before
    rc = main(["plan", str(files["scene"]), "--start", START, "--goal", GOAL, "--model", str(files["model"]),
               "--out", str(tmp_path / "x.json")])  # fmt: skip
    assert rc == 2 and "only b_rrt_star" in capsys.readouterr().err and not (tmp_path / "x.json").exists()


def test_a_negative_seed_or_a_folder_for_out_is_exit_2(capsys, files, tmp_path):
    for extra, needle in ((["--seed", "-1"], "--seed: must be >= 0"), ([], "is a folder")):
        rc = main(["predict", str(files["scene"]), "--start", START, "--goal", GOAL, "--model", str(files["model"]),
                   "--out", str(tmp_path), *extra])  # fmt: skip
        err = capsys.readouterr().err
        assert rc == 2 and needle in err and "Traceback" not in err, err


def test_predict_refuses_an_out_that_names_an_input_or_a_scene_it_cannot_sense_before_loading_torch(
        capsys, files, tmp_path, monkeypatch):
    import brrt.learning.predict as pr

    monkeypatch.setattr(pr, "load_predictor", lambda *a, **k: pytest.fail("loaded the checkpoint before the checks"))
    scene = tmp_path / "scene.json"
    scene.write_bytes(files["scene"].read_bytes())
    (tmp_path / "cloud.ply").write_text("ply\n")
    (tmp_path / "folder.json").mkdir()
    for scene_arg, out, needle in ((scene, scene, "--out " + str(scene) + ": the same file as the scene, an input"),
                                   (scene, files["model"], "the same file as --model"),
                                   (tmp_path / "cloud.ply", tmp_path / "b.json", "unknown file type '.ply'"),
                                   (tmp_path / "folder.json", tmp_path / "b.json", "is a folder, not a scene file")):
        rc = main(["predict", str(scene_arg), "--start", START, "--goal", GOAL, "--model", str(files["model"]),
                   "--out", str(out)])  # fmt: skip
        err = capsys.readouterr().err
        assert rc == 2 and needle in err and err.count("\n") == 1, err
    assert scene.read_bytes() == files["scene"].read_bytes() and not (tmp_path / "b.json").exists()


def test_plan_with_model_takes_the_camera_yaw_predict_takes(capsys, files, tmp_path):
    got = {}
    for yaw in ("30", "auto"):
        rc = main(["predict", str(files["scene"]), "--start", START, "--goal", GOAL, "--model", str(files["random"]),
                   "--camera-yaw", yaw, "--out", str(tmp_path / f"b{yaw}.json")])  # fmt: skip
        assert rc == 0, capsys.readouterr().err
        got[yaw] = np.array(json.loads((tmp_path / f"b{yaw}.json").read_text())["bottlenecks"])
    assert not np.allclose(got["30"], got["auto"], atol=1e-4)  # the grid, so the points, depend on the yaw
    rc = main(["plan", str(files["scene"]), "--start", START, "--goal", GOAL, "--planner", "b_rrt_star",
               "--model", str(files["random"]), "--camera-yaw", "30", "--out", str(tmp_path / "plan.json")])
    capsys.readouterr()
    assert rc in (0, 3)
    assert np.allclose(json.loads((tmp_path / "plan.json").read_text())["bottlenecks_given"], got["30"], atol=1e-5)


def test_plan_with_model_refuses_a_query_outside_the_networks_grid_by_its_option_before_sensing(
        capsys, files, tmp_path, monkeypatch):
    import brrt.learning.predict as pr
    from brrt.geometry.voxel_grid import GridSpec

    # a network of a smaller grid than the robot's box (the fixture's covers the whole box): x in [0.13, 0.77] m
    small = GridSpec.centered((0.45, 0.1, 0.4), 0.02, (32, 32, 32))
    cfg = BottleneckNetConfig(backbone=VoxNetConfig(n_classes=3, conv1_filters=4, conv2_filters=4), fc_hidden=16)
    save_checkpoint(tmp_path / "small.pt", BottleneckNet(cfg), cfg,
                    predictor_extra(LabelFrame.from_grid_spec(small), small))  # fmt: skip
    monkeypatch.setattr(pr, "sense_grid", lambda *a, **k: pytest.fail("sensed the scene before checking the query"))
    out = tmp_path / "plan.json"
    for option, value, says in (("--start", "0.05,0.25,0.3", "--start [0.05, 0.25, 0.3] is outside the network's grid"),
                                ("--goal", "0.6,0.25,0.9", "--goal [0.6, 0.25, 0.9] is outside the network's grid")):
        argv = ["plan", str(files["scene"]), "--start", START, "--goal", GOAL, "--planner", "b_rrt_star",
                "--model", str(tmp_path / "small.pt"), "--out", str(out)]  # fmt: skip
        argv[argv.index(option) + 1] = value
        rc = main(argv)
        err = capsys.readouterr().err
        assert rc == 2 and says in err and err.count("\n") == 1, err
    # a query inside the network's grid, but the grid is not the one this robot senses: refused before sensing too
    rc = main(["plan", str(files["scene"]), "--start", "0.3,0.25,0.3", "--goal", "0.6,0.25,0.5", "--planner",
               "b_rrt_star", "--model", str(tmp_path / "small.pt"), "--out", str(out)])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "small.pt: trained on the grid (origin [0.13, -0.22, 0.08] m, voxel 0.02 m" in err, err
    assert "but this query's is (origin [-0.96, -0.96, -0.56] m, voxel 0.06 m" in err and err.count("\n") == 1
    assert not out.exists()


def test_plan_with_model_refuses_a_point_outside_the_workspace_box_before_loading_torch(
        capsys, files, tmp_path, monkeypatch):
    import brrt.learning.predict as pr

    monkeypatch.setattr(pr, "load_predictor", lambda *a, **k: pytest.fail("loaded the checkpoint before the box check"))
    rc = main(["plan", str(files["scene"]), "--start", START, "--goal", "0.6,0.25,-0.1", "--planner", "b_rrt_star",
               "--model", str(files["model"]), "--out", str(tmp_path / "plan.json")])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "--goal [0.6, 0.25, -0.1] is outside the workspace box" in err and err.count("\n") == 1, err
