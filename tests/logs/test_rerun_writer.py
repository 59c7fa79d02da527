"""The Rerun log: verified with `rerun rrd verify`, compared with `rerun rrd compare`, read back with RrdReader."""

from __future__ import annotations

import dataclasses
from collections import defaultdict

import numpy as np
import pytest
import rerun as rr

from brrt.errors import BrrtInputError
from brrt.logs.rerun_writer import APPLICATION_ID, TIMELINE, recording_id, write_rrd
from brrt.logs.run_log import link_frame_meshes, link_frames

from .conftest import N_CLOUD, N_SAMPLES, N_TREE, make_run, run_cli


def _chunks(path):
    """{entity path: [(is_static, record batch)]} of the file's recording store."""
    reader = rr.chunk.RrdReader(path)
    out = defaultdict(list)
    for chunk in reader.store().stream():
        out[chunk.entity_path].append((chunk.is_static, chunk.timeline_names, chunk.to_record_batch()))
    return reader, out


def _column(chunks, entity, column, static):
    rows = [rb for s, _, rb in chunks[entity] if s == static and column in rb.schema.names]
    assert rows, f"{entity}: no {'static' if static else 'temporal'} {column}"
    return rows


@pytest.fixture(scope="module")
def rrd_file(tmp_path_factory, ur5, demo_run):
    path = tmp_path_factory.mktemp("rrd") / "run.rrd"
    assert write_rrd(demo_run, ur5, path) == path
    return path


@pytest.fixture(scope="module")
def read(rrd_file):
    return _chunks(rrd_file)


def test_rrd_verify_passes(rrd_file):
    res = run_cli("rrd", "verify", str(rrd_file))
    assert res.returncode == 0, res.stderr
    assert not list(rrd_file.parent.glob(".*.tmp"))


def test_recording_identity(read, demo_run):
    reader, _ = read
    (rec,) = reader.recordings()
    assert rec.application_id == APPLICATION_ID
    assert rec.recording_id == recording_id(demo_run.name) == recording_id("demo/run 1")
    assert recording_id("other") != rec.recording_id


def test_entity_tree(read, ur5):
    _, chunks = read
    expected = {
        "/world/scene/cloud", "/world/scene/grid", "/world/robot/tool", "/world/robot/tool_trace",
        "/plan/tree", "/plan/path", "/plan/path_smoothed", "/plan/bottlenecks/predicted",
        "/plan/bottlenecks/expert", "/plan/start", "/plan/goal", "/run/metadata",
    }
    expected |= {f"/world/scene/obstacles/{n}" for n in ("table", "shelf", "post", "bar")}
    expected |= {f"/world/robot/{f}" for f in link_frames(ur5)}
    expected |= {f"/joints/{j}" for j in ur5.joint_names}
    assert expected <= set(chunks)
    # no wall clock: only the trajectory's timeline
    assert {tl for lst in chunks.values() for _, tls, _ in lst for tl in tls} == {TIMELINE}


def test_link_transforms_follow_the_trajectory(read, ur5, demo_run):
    _, chunks = read
    for frame in ("upper_arm_link", "tool0"):
        (rb,) = _column(chunks, f"/world/robot/{frame}", "Transform3D:translation", static=False)
        times = np.array(rb.column(TIMELINE).cast("int64").to_pylist())
        assert np.array_equal(times, np.round(demo_run.t * 1e9).astype(np.int64))
        trans = np.array([row[0] for row in rb.column("Transform3D:translation").to_pylist()])
        mats = np.array([row[0] for row in rb.column("Transform3D:mat3x3").to_pylist()])
        for i in (0, 25, N_SAMPLES - 1):
            T = ur5.fk(demo_run.Q[i])[frame]
            np.testing.assert_allclose(trans[i], T[:3, 3], atol=1e-6)
            np.testing.assert_allclose(np.reshape(mats[i], (3, 3), order="F"), T[:3, :3], atol=1e-6)


def test_link_meshes_are_static_in_link_frames(read, ur5):
    _, chunks = read
    for frame, v, f in link_frame_meshes(ur5):
        entity = "/world/robot" if frame == ur5.base_frame else f"/world/robot/{frame}"
        (rb,) = _column(chunks, entity, "Mesh3D:vertex_positions", static=True)
        verts = np.array(rb.column("Mesh3D:vertex_positions").to_pylist()[0])
        np.testing.assert_allclose(verts, v, atol=1e-6)
        assert len(rb.column("Mesh3D:triangle_indices").to_pylist()[0]) == len(f)


def test_tool_sphere_moves_with_tool0(read, ur5, demo_run):
    _, chunks = read
    (rb,) = _column(chunks, "/world/robot/tool", "Points3D:positions", static=False)
    pos = np.array([row[0] for row in rb.column("Points3D:positions").to_pylist()])
    assert pos.shape == (N_SAMPLES, 3)
    np.testing.assert_allclose(pos[40], ur5.tool_position(demo_run.Q[40]), atol=1e-6)
    (rb,) = _column(chunks, "/world/robot/tool", "Points3D:radii", static=True)
    assert rb.column("Points3D:radii").to_pylist()[0] == [pytest.approx(0.04)]


def test_scene_and_plan_content(read, demo_run):
    _, chunks = read
    (rb,) = _column(chunks, "/world/scene/cloud", "Points3D:positions", static=True)
    pts = np.array(rb.column("Points3D:positions").to_pylist()[0])
    np.testing.assert_allclose(pts, demo_run.cloud_points, atol=1e-6)
    rgba = np.array(rb.column("Points3D:colors").to_pylist()[0], dtype=np.uint32)
    rgb = np.stack([rgba >> 24, (rgba >> 16) & 255, (rgba >> 8) & 255], 1)
    np.testing.assert_array_equal(rgb, demo_run.cloud_colors)
    assert len(pts) == N_CLOUD
    (rb,) = _column(chunks, "/world/scene/grid", "Boxes3D:centers", static=True)
    assert len(rb.column("Boxes3D:centers").to_pylist()[0]) == int((demo_run.grid > 0).sum())
    (rb,) = _column(chunks, "/plan/tree", "LineStrips3D:strips", static=True)
    strips = rb.column("LineStrips3D:strips").to_pylist()[0]
    assert len(strips) == N_TREE - 1 and all(len(s) == 2 for s in strips)
    np.testing.assert_allclose(strips[4], demo_run.tree_positions[[demo_run.tree_parents[5], 5]], atol=1e-6)
    pred = _column(chunks, "/plan/bottlenecks/predicted", "Points3D:positions", True)[0]
    expert = _column(chunks, "/plan/bottlenecks/expert", "Points3D:positions", True)[0]
    assert len(pred.column("Points3D:positions").to_pylist()[0]) == 5
    assert len(expert.column("Points3D:positions").to_pylist()[0]) == 3
    assert pred.column("Points3D:colors").to_pylist() != expert.column("Points3D:colors").to_pylist()
    raw = _column(chunks, "/plan/path", "LineStrips3D:strips", True)[0].column("LineStrips3D:strips").to_pylist()[0]
    smooth = _column(chunks, "/plan/path_smoothed", "LineStrips3D:strips", True)[0]
    assert len(raw[0]) == len(demo_run.path) and len(smooth.column("LineStrips3D:strips").to_pylist()[0][0]) == 3
    text = _column(chunks, "/run/metadata", "TextDocument:text", True)[0].column("TextDocument:text").to_pylist()[0]
    assert '"planner": "b-rrt*"' in str(text)


def test_same_run_compares_equal_and_a_change_does_not(tmp_path, ur5, demo_run, rrd_file):
    again = write_rrd(demo_run, ur5, tmp_path / "again.rrd")
    res = run_cli("rrd", "compare", str(rrd_file), str(again))
    assert res.returncode == 0, res.stderr[-2000:]
    moved = demo_run.cloud_points.copy()
    moved[0, 0] += 1e-3
    changed = write_rrd(dataclasses.replace(demo_run, cloud_points=moved), ur5, tmp_path / "changed.rrd")
    assert run_cli("rrd", "compare", str(rrd_file), str(changed)).returncode != 0


def test_run_without_trajectory_is_static_and_verifies(tmp_path, ur5, demo_run):
    run = dataclasses.replace(make_run(ur5, "failed"), t=None, Q=None, path=None, path_smoothed=None)
    path = write_rrd(run, ur5, tmp_path / "failed.rrd")
    assert run_cli("rrd", "verify", str(path)).returncode == 0
    _, chunks = _chunks(path)
    (rb,) = _column(chunks, "/world/robot/tool0", "Transform3D:translation", static=True)
    home = rb.column("Transform3D:translation").to_pylist()[0][0]
    np.testing.assert_allclose(home, ur5.tool_position(ur5.q_home), atol=1e-6)
    assert "/plan/path" not in chunks and not any(p.startswith("/joints") for p in chunks)
    # the tool sphere in one static chunk, with its position: two static writes were two chunks that rerun kept or
    # merged by the order it stamped them, so the same run's .rrd failed `rerun rrd compare` between runs
    tool = chunks["/world/robot/tool"]
    assert len(tool) == 1 and tool[0][0] and "Points3D:positions" in tool[0][2].schema.names
    np.testing.assert_allclose(tool[0][2].column("Points3D:positions").to_pylist()[0][0],
                               ur5.tool_position(ur5.q_home), atol=1e-6)  # fmt: skip


def test_robot_mismatch_is_an_input_error(tmp_path, ur5, demo_run):
    with pytest.raises(BrrtInputError, match="robot"):
        write_rrd(dataclasses.replace(demo_run, robot="abb_irb1410"), ur5, tmp_path / "x.rrd")
    assert not (tmp_path / "x.rrd").exists()
