"""`brrt sense`: outputs, determinism and bad input, through the installed console script."""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from brrt.geometry.octree import parse_octree
from brrt.geometry.scene import Box, Obstacle, Pose, Scene
from brrt.geometry.scene_io import read_point_cloud, save_scene

BRRT = shutil.which("brrt") or str(Path(__file__).resolve().parents[1] / ".venv" / "bin" / "brrt")


def _run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([BRRT, *args], capture_output=True, text=True, timeout=180)


@pytest.fixture(scope="module")
def scene_file(tmp_path_factory) -> Path:
    scene = Scene(
        (
            Obstacle("table", Box((0.8, 1.2, 0.04)), Pose((0.6, 0.0, -0.02))),
            Obstacle("crate", Box((0.2, 0.3, 0.25)), Pose((0.55, 0.25, 0.125))),
            Obstacle("wall", Box((0.02, 0.6, 0.6)), Pose((0.75, -0.2, 0.3))),
        ),
        name="cli_scene",
    )
    path = tmp_path_factory.mktemp("scene") / "scene.json"
    save_scene(scene, path)
    return path


def _digest(d: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(d.iterdir())}


def test_sense_writes_cloud_grid_and_octree(scene_file, tmp_path):
    out = tmp_path / "out"
    res = _run("sense", str(scene_file), "--out", str(out), "--seed", "3")
    assert res.returncode == 0, res.stderr
    assert sorted(p.name for p in out.iterdir()) == ["cloud.ply", "grid.json", "grid.npy", "octree.bt"]
    grid = np.load(out / "grid.npy")
    assert grid.dtype == np.float32 and grid.shape == (32, 32, 32)
    assert -1.0 <= grid.min() < 0.0 < grid.max() <= 1.0
    meta = json.loads((out / "grid.json").read_text())
    assert set(meta) == {"origin", "voxel_size", "shape"} and meta["shape"] == [32, 32, 32]
    points, colors = read_point_cloud(out / "cloud.ply")
    lo = np.array(meta["origin"])
    hi = lo + meta["voxel_size"] * 32
    assert np.all(points >= lo) and np.all(points <= hi)
    # the crate's top face (z = 0.25) is seen and lands in an occupied voxel
    top = points[(np.abs(points[:, 2] - 0.25) < 0.01) & (np.abs(points[:, 0] - 0.55) < 0.08)]
    assert len(top) > 20
    ijk = np.floor((top - lo) / meta["voxel_size"]).astype(int)
    assert np.mean(grid[ijk[:, 0], ijk[:, 1], ijk[:, 2]] > 0) > 0.9
    # robot removed: nothing orange left
    orange = (colors[:, 0] > 0.8) & (np.abs(colors[:, 1] - 0.5) < 0.15) & (colors[:, 2] < 0.2)
    assert orange.mean() < 0.01
    assert parse_octree(out / "octree.bt").size > 0


def test_sense_same_seed_is_byte_identical(scene_file, tmp_path):
    a, b = tmp_path / "a", tmp_path / "b"
    assert _run("sense", str(scene_file), "--out", str(a), "--seed", "5").returncode == 0
    assert _run("sense", str(scene_file), "--out", str(b), "--seed", "5").returncode == 0
    assert _digest(a) == _digest(b)


@pytest.mark.parametrize(
    "content, suffix, needle",
    [
        ("{not json", ".json", "scene.json"),
        ('{"format": "brrt-scene", "version": 1, "name": "x", "metadata": {}, "obstacles": '
         '[{"name": "a", "type": "cone", "radius": 1, "height": 1, "position": [0,0,0], "orientation": [0,0,0,1]}]}',
         ".json", "cone"),
        ("world:\n  collision_objects:\n    - id: box\n      primitives:\n        - type: box\n"
         "          dimensions: [.nan, 0.1, 0.1]\n      primitive_poses:\n        - position: [0, 0, 0]\n"
         "          orientation: [0, 0, 0, 1]\n", ".yaml", "box"),
    ],
)
def test_sense_bad_scene_is_one_line_exit_2_no_output(tmp_path, content, suffix, needle):
    bad = tmp_path / f"scene{suffix}"
    bad.write_text(content)
    out = tmp_path / "out"
    res = _run("sense", str(bad), "--out", str(out))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr
    assert needle in lines[0]
    assert not out.exists()


def test_sense_missing_file_and_unknown_robot(tmp_path, scene_file):
    res = _run("sense", str(tmp_path / "nope.json"), "--out", str(tmp_path / "o"))
    assert res.returncode == 2 and "nope.json" in res.stderr
    res = _run("sense", str(scene_file), "--out", str(tmp_path / "o"), "--robot", "r2d2")
    assert res.returncode == 2 and "r2d2" in res.stderr
    assert not (tmp_path / "o").exists()


def test_sensing_a_scene_with_nothing_but_the_robot_is_an_empty_cloud_error():
    from brrt.errors import BrrtInputError
    from brrt.robots.catalog import load_robot
    from brrt.settings import GridSettings, OctreeSettings, PreprocessSettings, SensorSettings
    from brrt.sensing.sense import sense_scene

    robot = load_robot("ur5")
    with pytest.raises(BrrtInputError, match="no scene points"):
        sense_scene(Scene((), name="empty"), robot, robot.q_home, SensorSettings(noise=False),
                    PreprocessSettings(kinematic_padding=0.05), GridSettings(), OctreeSettings(),
                    np.random.default_rng(0))


def test_sense_fuses_the_camera_rig_and_keeps_the_primary_grid(scene_file, tmp_path):
    rig, one = tmp_path / "rig", tmp_path / "one"
    res = _run("sense", str(scene_file), "--out", str(rig), "--seed", "3")
    assert res.returncode == 0, res.stderr
    assert "from 5 cameras" in res.stdout
    res = _run("sense", str(scene_file), "--out", str(one), "--seed", "3", "--single-camera")
    assert res.returncode == 0, res.stderr
    assert "from 1 camera " in res.stdout
    p_rig, _ = read_point_cloud(rig / "cloud.ply")
    p_one, _ = read_point_cloud(one / "cloud.ply")
    assert len(p_rig) > 1.2 * len(p_one)  # the other cameras add what the paper's one does not see
    assert (rig / "grid.npy").read_bytes() == (one / "grid.npy").read_bytes()  # the network grid: primary camera
    assert (rig / "octree.bt").read_bytes() != (one / "octree.bt").read_bytes()


def test_sense_unknown_occupied_adds_the_unseen_space_to_the_octree(scene_file, tmp_path):
    free, occ = tmp_path / "free", tmp_path / "occ"
    for out, extra in ((free, ["--unknown", "free"]), (occ, [])):  # occupied: the default
        res = _run("sense", str(scene_file), "--out", str(out), "--seed", "3", "--single-camera", *extra)
        assert res.returncode == 0, res.stderr
    from brrt.geometry.octree import octree_leaves

    c_free, s_free, _ = octree_leaves((free / "octree.bt").read_bytes())
    c_occ, s_occ, _ = octree_leaves((occ / "octree.bt").read_bytes())
    assert (s_occ ** 3).sum() > 5 * (s_free ** 3).sum()  # the occluded space behind the crate and the wall
    assert (free / "cloud.ply").read_bytes() == (occ / "cloud.ply").read_bytes()
    assert np.array_equal(np.load(free / "grid.npy"), np.load(occ / "grid.npy"))


def test_sense_out_refuses_a_folder_with_other_files_and_replaces_its_own(scene_file, tmp_path):
    keep = tmp_path / "keep"
    keep.mkdir()
    (keep / "notes.txt").write_text("important")
    res = _run("sense", str(scene_file), "--out", str(keep))
    assert res.returncode == 2 and "notes.txt" in res.stderr and len(res.stderr.strip().splitlines()) == 1
    assert [p.name for p in keep.iterdir()] == ["notes.txt"] and (keep / "notes.txt").read_text() == "important"
    a_file = tmp_path / "a_file"
    a_file.write_text("x")
    res = _run("sense", str(scene_file), "--out", str(a_file))
    assert res.returncode == 2 and "not a folder" in res.stderr and a_file.read_text() == "x"
    # a folder an earlier `brrt sense` wrote is replaced; so is `--out .` there (no stray temporary folder)
    out = tmp_path / "out"
    assert _run("sense", str(scene_file), "--out", str(out), "--seed", "1").returncode == 0
    first = _digest(out)
    res = subprocess.run([BRRT, "sense", str(scene_file), "--out", ".", "--seed", "2"], cwd=out, capture_output=True,
                         text=True, timeout=180)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert set(_digest(out)) == set(first) and _digest(out) != first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "keep", "out"]


def test_a_negative_seed_is_bad_input(scene_file, tmp_path):
    res = _run("sense", str(scene_file), "--out", str(tmp_path / "o"), "--seed", "-1")
    assert res.returncode == 2 and "--seed: must be >= 0" in res.stderr and "Traceback" not in res.stderr
    assert not (tmp_path / "o").exists()


def test_an_out_under_a_file_is_bad_input_and_a_linked_folder_is_written_through(scene_file, tmp_path):
    blocker = tmp_path / "b.json"
    blocker.write_text("{}")
    res = _run("sense", str(scene_file), "--out", str(blocker / "sub"))
    assert res.returncode == 2 and f"{blocker} is a file, not a folder" in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1 and blocker.read_text() == "{}"
    real = tmp_path / "real"
    real.mkdir()
    (tmp_path / "link").symlink_to(real)
    res = _run("sense", str(scene_file), "--out", str(tmp_path / "link"))
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "link").is_symlink() and (real / "grid.npy").is_file()  # the link stays; its folder is new
