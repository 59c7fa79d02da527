"""RunLog validation and the robot views both writers draw."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from brrt.errors import BrrtInputError
from brrt.logs.run_log import (
    RunLog,
    link_frame_meshes,
    link_frames,
    link_poses,
    rotation_to_quaternion,
    trajectory_or_home,
    vertex_normals,
)

from .conftest import N_CLOUD, N_TREE


def test_float_colours_become_uint8_and_arrays_are_normalised(demo_run):
    assert demo_run.cloud_colors.dtype == np.uint8 and demo_run.cloud_colors.shape == (N_CLOUD, 3)
    pts, rgb = [[0, 0, 0], [1, 1, 1]], [[0.0, 0.5, 1.0], [1.0, 0.0, 0.2]]
    run = RunLog(name="c", robot="ur5", cloud_points=pts, cloud_colors=rgb)
    assert run.cloud_colors.tolist() == [[0, 128, 255], [255, 0, 51]]
    assert run.path.shape == (0, 3) and run.tree_parents.shape == (0,) and run.n_samples == 0
    assert run.metadata == {}


def test_metadata_is_normalised_to_json(demo_run):
    assert demo_run.metadata["seed"] == 3 and type(demo_run.metadata["seed"]) is int
    with pytest.raises(BrrtInputError, match="metadata"):
        RunLog(name="m", robot="ur5", metadata={"bad": object()})


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"cloud_points": np.zeros((3, 2))}, "cloud_points"),
        ({"cloud_points": np.zeros((3, 3)), "cloud_colors": np.zeros((2, 3))}, "cloud_colors"),
        ({"cloud_points": np.zeros((1, 3)), "cloud_colors": [[2.0, 0.0, 0.0]]}, "cloud_colors"),
        ({"tree_positions": np.zeros((3, 3)), "tree_parents": [-1, 0, 5]}, "tree_parents"),
        ({"tree_positions": np.zeros((2, 3)), "tree_parents": [-1, 1]}, "tree_parents"),
        ({"grid": np.zeros((2, 2, 2), np.float32)}, "grid"),
        ({"t": [0.0, 0.1, 0.1], "Q": np.zeros((3, 6))}, "increase"),
        ({"t": [0.0, 0.1], "Q": np.zeros((3, 6))}, "Q"),
        ({"path": [[0.0, np.nan, 0.0]]}, "path"),
        ({"goal": [1.0, 2.0]}, "goal"),
        ({"tool_radius": -0.1}, "tool_radius"),
    ],
)
def test_bad_input_names_the_field(kwargs, match):
    with pytest.raises(BrrtInputError, match=match):
        RunLog(name="bad", robot="ur5", **kwargs)


def test_tree_edges_and_occupied_voxels(demo_run):
    edges = demo_run.tree_edges()
    assert edges.shape == (N_TREE - 1, 2)
    assert np.array_equal(edges[:, 1], np.arange(1, N_TREE))
    assert np.array_equal(edges[:, 0], demo_run.tree_parents[1:])
    centres, values = demo_run.occupied_voxels()
    assert len(centres) == int((demo_run.grid > 0).sum()) and np.all(values > 0)
    assert np.all(demo_run.grid_spec.contains(centres))


def test_link_frames_cover_every_mesh_and_the_tool(ur5):
    frames = link_frames(ur5)
    assert ur5.base_frame not in frames and ur5.tool_frame in frames
    mesh_frames = [f for f, _, _ in link_frame_meshes(ur5)]
    assert set(mesh_frames) - {ur5.base_frame} <= set(frames)
    assert "shoulder_link" in frames and "wrist_3_link" in frames


@pytest.mark.parametrize("robot_name", ["ur5", "abb_irb1410"])  # the ABB has two geometries on link_5
def test_link_frame_meshes_follow_fk_at_another_configuration(robot_name):
    """Meshes in link frames, moved by fk(q), reproduce link_meshes(q) at q != q_home."""
    from brrt.robots.catalog import load_robot

    ur5 = load_robot(robot_name)
    q = np.clip(np.asarray(ur5.q_home) + np.array([0.3, -0.2, 0.5, -0.4, 0.6, 1.1]), ur5.q_lower, ur5.q_upper)
    fk = ur5.fk(q)
    local = {f: v for f, v, _ in link_frame_meshes(ur5)}
    base_frame_meshes = ur5.link_meshes(q)
    geom_frames = [ur5.model.frames[g.parentFrame].name for g in ur5.collision_model.geometryObjects]
    offset: dict[str, int] = {}
    for (name, v_base, _), frame in zip(base_frame_meshes, geom_frames):
        T = np.eye(4) if frame == ur5.base_frame else fk[frame]
        k = offset.get(frame, 0)
        moved = local[frame][k : k + len(v_base)] @ T[:3, :3].T + T[:3, 3]
        offset[frame] = k + len(v_base)
        np.testing.assert_allclose(moved, v_base, atol=1e-9, err_msg=name)
    assert all(offset[f] == len(local[f]) for f in local)  # every merged vertex accounted for


def test_link_poses_and_quaternions(ur5, demo_run):
    t, Q = trajectory_or_home(demo_run, ur5)
    P = link_poses(ur5, Q[:3], ["tool0"])
    np.testing.assert_allclose(P[2, 0], ur5.tool_pose(Q[2]), atol=1e-12)
    q = rotation_to_quaternion(P[:, 0, :3, :3])
    assert np.all(q[:, 3] >= 0) and np.allclose(np.linalg.norm(q, axis=1), 1.0)
    t0, Q0 = trajectory_or_home(dataclasses.replace(demo_run, t=None, Q=None), ur5)
    assert t0.tolist() == [0.0] and np.array_equal(Q0[0], ur5.q_home)
    with pytest.raises(BrrtInputError, match="joints"):
        trajectory_or_home(dataclasses.replace(demo_run, Q=demo_run.Q[:, :5]), ur5)


def test_vertex_normals_point_outward_on_a_cube():
    from brrt.geometry.meshing import shape_mesh
    from brrt.geometry.scene import Box

    v, f = shape_mesh(Box((1.0, 1.0, 1.0)))
    n = vertex_normals(v, f)
    assert np.allclose(np.linalg.norm(n, axis=1), 1.0)
    assert np.all(np.einsum("ij,ij->i", n, v) > 0)  # corners: normal along the corner direction


def test_from_plan_result_takes_path_and_tree():
    from types import SimpleNamespace

    res = SimpleNamespace(
        waypoints=np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]),
        tree_positions=np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [1.0, 0.0, 0.0]]),
        tree_parents=np.array([-1, 0, 1]),
    )
    run = RunLog.from_plan_result("p", "ur5", res, tool_radius=0.03)
    assert run.path.shape == (2, 3) and run.tree_edges().tolist() == [[0, 1], [1, 2]] and run.tool_radius == 0.03
