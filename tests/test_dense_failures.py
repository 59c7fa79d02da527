"""benchmarks/dense_failures.py: a failing path is blamed on the face it cuts, seen by the sensor or not."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from brrt.geometry.scene import Box, Obstacle, Pose, Scene
from brrt.geometry.scene_io import save_scene, write_point_cloud


@pytest.fixture(scope="module")
def df(benchmark_module):
    return benchmark_module("dense_failures")


def _synth(tmp_path: Path) -> Path:
    """One 0.2 m cube at x 0.4..0.6; the 'camera' saw only its +x face (a 1 cm grid of points on it)."""
    d = tmp_path / "synth"
    (d / "scenes" / "cube").mkdir(parents=True)
    scene = Scene((Obstacle("cube", Box((0.2, 0.2, 0.2)), Pose((0.5, 0.0, 0.3))),), name="cube",
                  metadata={"tool_radius": 0.05})  # fmt: skip
    save_scene(scene, d / "scenes" / "cube" / "scene.json")
    y, z = np.meshgrid(np.arange(-0.1, 0.1001, 0.01), np.arange(0.2, 0.4001, 0.01))
    face = np.column_stack([np.full(y.size, 0.6), y.ravel(), z.ravel()])
    write_point_cloud(d / "scenes" / "cube" / "cloud.ply", face)
    (d / "manifest.json").write_text(json.dumps({"octree_resolution": 0.02}))
    return d


def _row(planner: str, x: float, free: bool) -> dict:
    return {"family": "f", "problem": f"p-{planner}", "scene": "cube", "planner": planner, "seed": 0, "valid": True,
            "solved": True, "dense_free": free, "path": [[x, -0.3, 0.3], [x, 0.3, 0.3]]}  # fmt: skip


def test_cause_follows_the_face_that_was_cut(df, tmp_path):
    synth = _synth(tmp_path)
    cache = df.SceneCache(synth, 0.01, 0.02)
    front = df.classify(_row("a", 0.63, False), cache, 0.005)  # grazes the seen +x face, 2 cm deep
    back = df.classify(_row("b", 0.37, False), cache, 0.005)  # grazes the unseen -x face, 2 cm deep
    assert front["cause"] == "seen_surface" and front["seen_fraction"] > 0.9
    assert back["cause"] == "unseen_surface" and back["seen_fraction"] < 0.1
    assert front["depth_m"] == pytest.approx(0.02, abs=2e-3) and back["depth_m"] == pytest.approx(0.02, abs=2e-3)


def test_summary_counts_every_checked_path(df, tmp_path):
    synth = _synth(tmp_path)
    runs = tmp_path / "runs.jsonl"
    rows = [_row("rrt_star", 0.37, False), _row("rrt_star", 0.63, False), _row("rrt_star", 0.75, True),
            {**_row("b_rrt_star_learned", 0.37, False), "solved": False}]  # fmt: skip
    runs.write_text("".join(json.dumps(r) + "\n" for r in rows))
    out = tmp_path / "out"
    assert df.main(["--runs", str(runs), "--synth", str(synth), "--out-name", str(out)]) == 0
    doc = json.loads(out.with_suffix(".json").read_text())
    s = doc["summary"]["f"]["rrt_star"]
    assert (s["paths"], s["failed"], s["unseen_surface"], s["seen_surface"]) == (3, 2, 1, 1)
    assert "b_rrt_star_learned" not in doc["summary"]["f"]  # unsolved runs are not checked
    assert "| f | rrt_star | 3 | 2 | 1 | 1 |" in out.with_suffix(".md").read_text()


def test_a_run_without_failures_replaces_an_older_figure_and_bad_spacings_are_refused(df, tmp_path, capsys):
    synth = _synth(tmp_path)
    runs = tmp_path / "runs.jsonl"
    runs.write_text(json.dumps(_row("rrt_star", 0.75, True)) + "\n")
    out = tmp_path / "sub" / "clean"  # a folder that does not exist yet
    out.parent.mkdir()
    out.with_suffix(".png").write_bytes(b"an older figure, with failures")
    assert df.main(["--runs", str(runs), "--synth", str(synth), "--out-name", str(out)]) == 0
    assert out.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"  # replaced, not left behind
    assert json.loads(out.with_suffix(".json").read_text())["failures"] == []
    for bad in (["--spacing", "-1"], ["--sample", "0"], ["--seen-radius", "nan"]):
        with pytest.raises(SystemExit) as info:
            df.main(["--runs", str(runs), "--synth", str(synth), "--out-name", str(tmp_path / "bad"), *bad])
        assert info.value.code == 2 and f"{bad[0]} must be a positive number" in capsys.readouterr().err
    assert not (tmp_path / "bad.json").exists()


def test_the_tool_radius_comes_from_the_scene_the_run_or_the_manifest_never_a_guess(df, tmp_path):
    synth = _synth(tmp_path)
    d = synth / "scenes" / "cube"
    bare = Scene((Obstacle("cube", Box((0.2, 0.2, 0.2)), Pose((0.5, 0.0, 0.3))),), name="cube")  # no tool_radius
    save_scene(bare, d / "scene.json")
    row = _row("a", 0.67, False)  # 7 cm from the +x face: inside with a 0.1 m tool, clear of a 0.05 m one
    assert df.classify(row, df.SceneCache(synth, 0.01, 0.02), 0.005, 0.1)["depth_m"] == pytest.approx(0.03, abs=2e-3)
    assert df.classify({**row, "tool_radius": 0.08}, df.SceneCache(synth, 0.01, 0.02), 0.005, 0.1)["depth_m"] \
        == pytest.approx(0.01, abs=2e-3)  # the run's own radius first
    with pytest.raises(df.BrrtInputError, match="scene cube: no tool radius"):
        df.classify(row, df.SceneCache(synth, 0.01, 0.02), 0.005)
