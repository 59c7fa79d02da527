"""The MCAP log: read back with mcap's reader and checked/converted with the rerun CLI."""

from __future__ import annotations

import dataclasses
import json
import re
import time
from collections import Counter, defaultdict

import numpy as np
import pytest

from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from brrt.errors import BrrtInputError
from brrt.logs.mcap_writer import EPOCH_NS, TOPICS, mcap_bytes, write_mcap
from brrt.logs.run_log import link_frame_meshes, link_frames

from .conftest import N_CLOUD, N_SAMPLES, N_TREE, make_run, run_cli


def _read(path):
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
        msgs = defaultdict(list)
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            msgs[channel.topic].append((schema.name, message.log_time, decoded))
    return summary, metadata, msgs


@pytest.fixture(scope="module")
def mcap_file(tmp_path_factory, ur5, demo_run):
    path = tmp_path_factory.mktemp("mcap") / "run.mcap"
    write_mcap(demo_run, ur5, path)
    return path


@pytest.fixture(scope="module")
def decoded(mcap_file):
    return _read(mcap_file)


def test_same_input_same_bytes_without_the_wall_clock(ur5, demo_run, mcap_file, monkeypatch):
    first = mcap_file.read_bytes()
    monkeypatch.setattr(time, "time_ns", lambda: 123_456_789)  # a writer falling back to the clock would show
    monkeypatch.setattr(time, "time", lambda: 123.456)
    assert mcap_bytes(demo_run, ur5) == first
    assert mcap_bytes(make_run(ur5, name="other"), ur5) != first  # the name is in the metadata


def test_channels_schemas_and_counts(decoded):
    summary, _, msgs = decoded
    topics = {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}
    assert set(topics) == set(TOPICS)
    assert topics["/tf"] == "foxglove.FrameTransforms"
    assert topics["/scene/cloud"] == "foxglove.PointCloud"
    assert topics["/joint_states"] == "foxglove.JointStates"
    assert {topics[t] for t in TOPICS if t not in ("/tf", "/scene/cloud", "/joint_states")} == {"foxglove.SceneUpdate"}
    counts = Counter({t: len(m) for t, m in msgs.items()})
    assert counts["/tf"] == N_SAMPLES and counts["/joint_states"] == N_SAMPLES
    assert all(counts[t] == 1 for t in TOPICS if t not in ("/tf", "/joint_states"))
    assert summary.statistics.message_count == 2 * N_SAMPLES + len(TOPICS) - 2
    # one schema per message type, shared by its topics
    assert sorted(s.name for s in summary.schemas.values()) == sorted(set(topics.values()))
    assert summary.statistics.schema_count == 4 and summary.statistics.channel_count == len(TOPICS)


def test_times_come_from_the_trajectory(decoded, demo_run):
    _, _, msgs = decoded
    log_times = np.array([lt for _, lt, _ in msgs["/tf"]])
    assert np.array_equal(log_times, EPOCH_NS + np.round(demo_run.t * 1e9).astype(np.int64))
    stamp = msgs["/tf"][10][2].transforms[0].timestamp
    assert stamp.seconds * 10**9 + stamp.nanos == log_times[10]
    assert all(lt == EPOCH_NS for t in ("/scene/cloud", "/world/robot") for _, lt, _ in msgs[t])


def test_transforms_match_forward_kinematics(decoded, ur5, demo_run):
    _, _, msgs = decoded
    frames = link_frames(ur5)
    for i in (0, 31, N_SAMPLES - 1):
        tfs = msgs["/tf"][i][2].transforms
        assert [tf.child_frame_id for tf in tfs] == frames
        assert {tf.parent_frame_id for tf in tfs} == {ur5.base_frame}
        fk = ur5.fk(demo_run.Q[i])
        for tf in tfs:
            T = fk[tf.child_frame_id]
            np.testing.assert_allclose([tf.translation.x, tf.translation.y, tf.translation.z], T[:3, 3], atol=1e-12)
            x, y, z, w = tf.rotation.x, tf.rotation.y, tf.rotation.z, tf.rotation.w
            R = np.array(
                [
                    [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                    [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                    [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
                ]
            )
            np.testing.assert_allclose(R, T[:3, :3], atol=1e-9)


def test_joint_states(decoded, ur5, demo_run):
    _, _, msgs = decoded
    js = msgs["/joint_states"][17][2]
    assert [j.name for j in js.joints] == list(ur5.joint_names)
    np.testing.assert_allclose([j.position for j in js.joints], demo_run.Q[17], atol=0)
    # velocities toward the next sample (the motion between samples), at rest at the last
    t, Q = np.asarray(demo_run.t), np.asarray(demo_run.Q)
    V = np.array([[j.velocity for j in m.joints] for _, _, m in msgs["/joint_states"]])
    np.testing.assert_allclose(V[:-1], np.diff(Q, axis=0) / np.diff(t)[:, None], rtol=1e-12, atol=1e-12)
    assert np.all(V[-1] == 0.0) and np.abs(V[:-1]).max() > 0


def test_point_cloud_decodes_to_the_cloud(decoded, demo_run):
    _, _, msgs = decoded
    pc = msgs["/scene/cloud"][0][2]
    assert pc.frame_id == "base_link" and pc.point_stride == 16
    assert len(pc.data) // pc.point_stride == N_CLOUD
    fields = {f.name: (f.offset, f.type) for f in pc.fields}
    assert set(fields) == {"x", "y", "z", "red", "green", "blue", "alpha"}
    dt = np.dtype({"names": list(fields), "formats": ["<f4" if n in "xyz" else "u1" for n in fields],
                   "offsets": [o for o, _ in fields.values()], "itemsize": pc.point_stride})
    pts = np.frombuffer(pc.data, dtype=dt)
    np.testing.assert_array_equal(np.stack([pts["x"], pts["y"], pts["z"]], 1), demo_run.cloud_points.astype(np.float32))
    np.testing.assert_array_equal(np.stack([pts["red"], pts["green"], pts["blue"]], 1), demo_run.cloud_colors)
    assert np.all(pts["alpha"] == 255)


def test_obstacles_as_primitives(decoded, demo_run):
    _, _, msgs = decoded
    ents = {e.id: e for e in msgs["/scene/obstacles"][0][2].entities}
    assert list(ents) == [o.name for o in demo_run.scene.obstacles]
    assert len(ents["table"].cubes) == 1 and ents["table"].cubes[0].size.x == pytest.approx(0.8)
    assert ents["shelf"].cubes[0].pose.orientation.z == pytest.approx(0.3826834)
    post = ents["post"].cylinders[0]
    assert (post.size.x, post.size.z) == pytest.approx((0.1, 0.6))
    bar = ents["bar"]  # capsule along local z, turned 90 deg about x: caps at y = -+0.2
    assert len(bar.cylinders) == 1 and len(bar.spheres) == 2
    caps = sorted((s.pose.position.x, s.pose.position.y, s.pose.position.z) for s in bar.spheres)
    np.testing.assert_allclose(caps, [[0.5, -0.2, 0.6], [0.5, 0.2, 0.6]], atol=1e-6)
    assert bar.spheres[0].size.x == pytest.approx(0.06)


def test_sphere_and_mesh_obstacles(tmp_path, ur5, demo_run):
    from brrt.geometry.meshing import shape_mesh
    from brrt.geometry.scene import Box, Mesh, Obstacle, Pose, Scene, Sphere

    v, f = shape_mesh(Box((0.1, 0.2, 0.3)))
    scene = Scene(
        (
            Obstacle("ball", Sphere(0.07), Pose((0.3, 0.1, 0.2))),
            Obstacle("blob", Mesh(v, f), Pose((0.4, 0.0, 0.1), (0.0, 0.0, 0.7071068, 0.7071068))),
        )
    )
    _, _, msgs = _read(write_mcap(dataclasses.replace(demo_run, scene=scene), ur5, tmp_path / "shapes.mcap"))
    ball, blob = msgs["/scene/obstacles"][0][2].entities
    assert ball.spheres[0].size.z == pytest.approx(0.14) and ball.spheres[0].pose.position.x == pytest.approx(0.3)
    tri = blob.triangles[0]
    assert len(tri.points) == 8 and list(tri.indices) == f.reshape(-1).tolist()
    assert tri.pose.orientation.z == pytest.approx(0.7071068) and tri.pose.position.x == pytest.approx(0.4)


def test_robot_meshes_ride_on_link_frames(decoded, ur5):
    _, _, msgs = decoded
    ents = {e.id: e for e in msgs["/world/robot"][0][2].entities}
    for frame, v, f in link_frame_meshes(ur5):
        e = ents[frame]
        assert e.frame_id == frame and e.frame_locked
        tri = e.triangles[0]
        assert len(tri.points) == len(v) and len(tri.indices) == 3 * len(f)
        assert tri.points[5].x == pytest.approx(v[5, 0])
    assert ents["tool"].frame_id == ur5.tool_frame and ents["tool"].spheres[0].size.x == pytest.approx(0.08)


def test_plan_markers(decoded, demo_run):
    _, _, msgs = decoded
    tree = msgs["/plan/tree"][0][2].entities[0].lines[0]
    assert tree.type == tree.LINE_LIST and len(tree.points) == N_TREE and len(tree.indices) == 2 * (N_TREE - 1)
    path = msgs["/plan/path"][0][2].entities[0]
    assert path.lines[0].type == path.lines[0].LINE_STRIP and len(path.lines[0].points) == len(demo_run.path)
    assert len(msgs["/plan/smoothed"][0][2].entities[0].lines[0].points) == len(demo_run.path_smoothed)
    pred = msgs["/plan/bottlenecks/predicted"][0][2].entities[0].spheres
    expert = msgs["/plan/bottlenecks/expert"][0][2].entities[0].spheres
    assert len(pred) == 5 and len(expert) == 3 and pred[0].color != expert[0].color
    assert pred[2].pose.position.y == pytest.approx(demo_run.bottlenecks_predicted[2, 1])
    grid = msgs["/scene/grid"][0][2].entities[0].cubes
    assert len(grid) == int((demo_run.grid > 0).sum())


def test_metadata_record(decoded):
    _, metadata, _ = decoded
    rec = metadata["brrt.run"]
    assert rec["name"] == "demo/run 1" and rec["robot"] == "ur5"
    assert json.loads(rec["metadata.metrics"]) == {"path_length": 1.25}


def test_run_without_trajectory_logs_the_home_pose(tmp_path, ur5, demo_run):
    run = dataclasses.replace(demo_run, t=None, Q=None, start=None, goal=None, grid=None, grid_spec=None)
    path = write_mcap(run, ur5, tmp_path / "home.mcap")
    _, _, msgs = _read(path)
    assert len(msgs["/tf"]) == 1 and "/plan/endpoints" not in msgs and "/scene/grid" not in msgs
    tool = [tf for tf in msgs["/tf"][0][2].transforms if tf.child_frame_id == "tool0"][0]
    assert tool.translation.x == pytest.approx(ur5.tool_position(ur5.q_home)[0])


def test_robot_mismatch_is_an_input_error(ur5, demo_run):
    with pytest.raises(BrrtInputError, match="robot"):
        mcap_bytes(dataclasses.replace(demo_run, robot="abb_irb1410"), ur5)


# ------------------------------------------------------------------------------------------ rerun CLI
def test_rerun_mcap_check_reports_every_topic_ok(mcap_file):
    res = run_cli("mcap", "check", "--full", str(mcap_file))
    assert res.returncode == 0, res.stderr
    # `rerun mcap check` exits 0 even when it finds problems: read its table.
    assert "PROBLEM" not in res.stdout
    rows = {topic: status for status, topic in re.findall(r"^(\w+)\s+\d+\s+\d+\s+(/\S+)", res.stdout, flags=re.M)}
    assert set(rows) == set(TOPICS) and set(rows.values()) == {"ok"}


def test_rerun_mcap_convert_gives_transforms_and_points(tmp_path, mcap_file, ur5):
    import rerun as rr

    out = tmp_path / "converted.rrd"
    res = run_cli("mcap", "convert", str(mcap_file), "-o", str(out), "--application-id", "brrt")
    assert res.returncode == 0, res.stderr
    assert run_cli("rrd", "verify", str(out)).returncode == 0
    tf_rows, children, cloud = 0, set(), None
    for chunk in rr.chunk.RrdReader(out).store().stream():
        rb = chunk.to_record_batch()
        names = rb.schema.names
        if chunk.entity_path == "/tf" and "Transform3D:translation" in names:
            tf_rows += chunk.num_rows
            children |= {v for lst in rb.column("Transform3D:child_frame").to_pylist() for v in lst}
        if chunk.entity_path == "/scene/cloud" and "Points3D:positions" in names:
            cloud = rb.column("Points3D:positions").to_pylist()[0]
    frames = link_frames(ur5)
    assert tf_rows == N_SAMPLES * len(frames) and children == set(frames)
    assert cloud is not None and len(cloud) == N_CLOUD
