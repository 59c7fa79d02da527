"""Meshes of scene primitives: closed, outward-facing, with the right volume."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from brrt.errors import BrrtInputError
from brrt.geometry.meshing import obstacle_mesh, scene_meshes, shape_mesh, signed_volume
from brrt.geometry.scene import Box, Capsule, Cylinder, Mesh, Obstacle, Pose, Scene, Sphere

TETRA = Mesh(
    vertices=[[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]],
    faces=[[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
)

SHAPES = {
    "box": (Box((0.3, 0.5, 0.7)), 0.3 * 0.5 * 0.7),
    "cylinder": (Cylinder(radius=0.2, height=0.9), math.pi * 0.2**2 * 0.9),
    "sphere": (Sphere(radius=0.35), 4.0 / 3.0 * math.pi * 0.35**3),
    "capsule": (Capsule(radius=0.1, height=0.6), math.pi * 0.1**2 * 0.6 + 4.0 / 3.0 * math.pi * 0.1**3),
    "mesh": (TETRA, 1.0 / 6.0),
}


def _directed_edges(faces: np.ndarray) -> list[tuple[int, int]]:
    return [(int(f[i]), int(f[(i + 1) % 3])) for f in faces for i in range(3)]


@pytest.mark.parametrize("kind", sorted(SHAPES))
def test_mesh_is_closed_and_consistently_wound(kind):
    v, f = shape_mesh(SHAPES[kind][0])
    assert v.dtype == np.float64 and v.ndim == 2 and v.shape[1] == 3
    assert f.dtype == np.int64 and f.ndim == 2 and f.shape[1] == 3
    assert f.min() >= 0 and f.max() < len(v)
    assert len(np.unique(f)) == len(v), "every vertex is used"
    undirected = Counter(tuple(sorted(e)) for e in _directed_edges(f))
    assert set(undirected.values()) == {2}, "every edge shared by exactly two faces"
    directed = Counter(_directed_edges(f))
    assert set(directed.values()) == {1}, "each directed edge once: neighbours have consistent winding"
    assert all((b, a) in directed for a, b in directed)
    # no degenerate triangles
    areas = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
    assert areas.min() > 1e-9


@pytest.mark.parametrize("kind", sorted(SHAPES))
def test_volume_matches_analytic_and_normals_point_outward(kind):
    shape, volume = SHAPES[kind]
    v, f = shape_mesh(shape)
    vol = signed_volume(v, f)
    assert vol > 0, "outward winding gives a positive signed volume"
    assert vol == pytest.approx(volume, rel=0.02)
    # every face normal points away from the centroid-ish origin (all shapes are convex and centred)
    if kind != "mesh":
        n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
        centres = v[f].mean(axis=1)
        assert np.all(np.einsum("ij,ij->i", n, centres) > 0)


def test_box_has_twelve_triangles_and_exact_extent():
    v, f = shape_mesh(Box((1.0, 2.0, 3.0)))
    assert f.shape == (12, 3) and v.shape == (8, 3)
    np.testing.assert_allclose(v.min(axis=0), [-0.5, -1.0, -1.5])
    np.testing.assert_allclose(v.max(axis=0), [0.5, 1.0, 1.5])
    assert signed_volume(v, f) == pytest.approx(6.0, rel=1e-12)


def test_round_shapes_have_vertices_on_the_surface():
    v, _ = shape_mesh(Sphere(0.4))
    np.testing.assert_allclose(np.linalg.norm(v, axis=1), 0.4, rtol=1e-12)
    v, _ = shape_mesh(Cylinder(radius=0.2, height=1.0))
    rho = np.hypot(v[:, 0], v[:, 1])
    assert np.all(np.isclose(rho, 0.2) | np.isclose(rho, 0.0))
    assert set(np.round(v[:, 2], 12)) == {0.5, -0.5}
    cap = Capsule(radius=0.1, height=0.6)
    v, _ = shape_mesh(cap)
    # distance to the axis segment equals the radius everywhere
    z = np.clip(v[:, 2], -0.3, 0.3)
    d = np.linalg.norm(v - np.column_stack([np.zeros_like(z), np.zeros_like(z), z]), axis=1)
    np.testing.assert_allclose(d, 0.1, rtol=1e-12)
    assert v[:, 2].max() == pytest.approx(0.4) and v[:, 2].min() == pytest.approx(-0.4)


@pytest.mark.parametrize("kind", ["cylinder", "sphere", "capsule"])
def test_volume_error_shrinks_with_resolution(kind):
    shape, volume = SHAPES[kind]
    errors = [abs(signed_volume(*shape_mesh(shape, r)) / volume - 1) for r in (8, 24, 64)]
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.003


def test_mesh_passthrough_is_a_copy():
    v, f = shape_mesh(TETRA)
    np.testing.assert_array_equal(v, TETRA.vertices)
    np.testing.assert_array_equal(f, TETRA.faces)
    v[0, 0] = 42.0  # the shape's arrays are read-only; the returned ones are not shared
    assert TETRA.vertices[0, 0] == 0.0


def test_obstacle_mesh_applies_pose():
    c, s = math.cos(math.pi / 8), math.sin(math.pi / 8)  # 45 deg about z
    pose = Pose((1.0, -2.0, 0.5), (0.0, 0.0, s, c))
    obstacle = Obstacle("b", Box((2.0, 0.2, 0.2)), pose)
    v_local, f_local = shape_mesh(obstacle.shape)
    v, f = obstacle_mesh(obstacle)
    np.testing.assert_array_equal(f, f_local)
    np.testing.assert_allclose(v.mean(axis=0), [1.0, -2.0, 0.5], atol=1e-12)
    # the local +x corner (1, 0.1, 0.1) goes to p + Rz(45) (1, 0.1, 0.1)
    i = int(np.argmax(v_local[:, 0] + v_local[:, 1] + v_local[:, 2]))
    r = math.sqrt(0.5)
    np.testing.assert_allclose(v[i], [1.0 + r * (1 - 0.1), -2.0 + r * (1 + 0.1), 0.6], atol=1e-12)
    assert signed_volume(v, f) == pytest.approx(2.0 * 0.2 * 0.2, rel=1e-12)


def test_scene_meshes_in_scene_order():
    scene = Scene(
        (
            Obstacle("a", Sphere(0.1), Pose((0.0, 0.0, 1.0))),
            Obstacle("b", Cylinder(0.1, 0.2)),
            Obstacle("c", TETRA, Pose((5.0, 0.0, 0.0))),
        )
    )
    out = scene_meshes(scene, resolution=12)
    assert [name for name, _, _ in out] == ["a", "b", "c"]
    np.testing.assert_allclose(out[0][1].mean(axis=0), [0.0, 0.0, 1.0], atol=1e-12)
    assert out[2][1][:, 0].min() == pytest.approx(5.0)
    assert scene_meshes(Scene()) == []


def test_resolution_too_small_is_rejected():
    with pytest.raises(BrrtInputError, match="resolution"):
        shape_mesh(Sphere(1.0), resolution=2)
