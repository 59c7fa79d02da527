"""Triangle meshes of scene primitives (pure numpy).

Every mesh is closed (each edge shared by exactly two faces) with a consistent counter-clockwise winding seen
from outside, so face normals point outward and the divergence-theorem volume is positive. Vertices of the
round shapes lie *on* the true surface (the polygonal approximation is inscribed), so ray-cast depth is never
in front of the real obstacle; at the default resolution (24) the volume deficit is about 1.1 % (cylinder),
1.3 % (capsule) and 1.6 % (sphere).

Used by the simulated depth camera (open3d ray casting) and for fcl BVH models.
"""

from __future__ import annotations

import numpy as np

from brrt.errors import BrrtInputError
from brrt.geometry.scene import Box, Capsule, Cylinder, Mesh, Obstacle, Scene, Shape, Sphere

MeshArrays = tuple[np.ndarray, np.ndarray]

# Box corners indexed by bits (x, y, z) = (i & 1, i >> 1 & 1, i >> 2 & 1); two CCW triangles per face.
_BOX_FACES = np.array(
    [
        [0, 2, 3], [0, 3, 1],  # -z
        [4, 5, 7], [4, 7, 6],  # +z
        [0, 1, 5], [0, 5, 4],  # -y
        [2, 6, 7], [2, 7, 3],  # +y
        [0, 4, 6], [0, 6, 2],  # -x
        [1, 3, 7], [1, 7, 5],  # +x
    ],
    dtype=np.int64,
)  # fmt: skip


def _box(size: tuple[float, float, float]) -> MeshArrays:
    idx = np.arange(8)
    bits = np.stack([idx & 1, (idx >> 1) & 1, (idx >> 2) & 1], axis=1).astype(np.float64)
    v = (bits - 0.5) * np.asarray(size, dtype=np.float64)
    return v, _BOX_FACES.copy()


def _revolve(profile: list[tuple[float, float]], segments: int) -> MeshArrays:
    """Surface of revolution about z of a profile ``[(rho, z), ...]`` listed from top to bottom.

    The first and last profile points must be on the axis (``rho == 0``): they become single pole vertices;
    every other point becomes a ring of ``segments`` vertices.
    """
    assert profile[0][0] == 0.0 and profile[-1][0] == 0.0 and len(profile) >= 3
    theta = 2.0 * np.pi * np.arange(segments) / segments
    c, s = np.cos(theta), np.sin(theta)
    rings = profile[1:-1]
    verts = [np.array([[0.0, 0.0, profile[0][1]]])]
    for rho, z in rings:
        verts.append(np.stack([rho * c, rho * s, np.full(segments, z)], axis=1))
    verts.append(np.array([[0.0, 0.0, profile[-1][1]]]))
    v = np.concatenate(verts, axis=0)

    top, bottom = 0, len(v) - 1
    j = np.arange(segments)
    jn = (j + 1) % segments

    def ring(k: int) -> int:  # index of the first vertex of ring k
        return 1 + k * segments

    faces = [np.stack([np.full(segments, top), ring(0) + j, ring(0) + jn], axis=1)]
    for k in range(len(rings) - 1):
        a, b = ring(k) + j, ring(k) + jn  # upper ring
        cc, d = ring(k + 1) + j, ring(k + 1) + jn  # lower ring
        faces.append(np.stack([a, cc, d], axis=1))
        faces.append(np.stack([a, d, b], axis=1))
    last = ring(len(rings) - 1)
    faces.append(np.stack([np.full(segments, bottom), last + jn, last + j], axis=1))
    return v, np.concatenate(faces, axis=0).astype(np.int64)


def shape_mesh(shape: Shape, resolution: int = 24) -> MeshArrays:
    """Triangulate ``shape`` in its local frame: ``(V (N, 3) float64, F (M, 3) int64)``.

    ``resolution`` is the number of segments around round shapes (at least 3); spheres and capsules use
    ``resolution`` (rounded up to even) latitude bands. A box gives 8 vertices and 12 triangles; a mesh is
    returned as a copy.
    """
    resolution = int(resolution)
    if resolution < 3:
        raise BrrtInputError(f"mesh resolution: must be at least 3, got {resolution}")
    if isinstance(shape, Box):
        return _box(shape.size)
    if isinstance(shape, Cylinder):
        r, hz = shape.radius, 0.5 * shape.height
        return _revolve([(0.0, hz), (r, hz), (r, -hz), (0.0, -hz)], resolution)
    bands = max(2, resolution)
    bands += bands % 2  # even, so the equator is a ring
    if isinstance(shape, Sphere):
        phi = np.pi * np.arange(bands + 1) / bands
        profile = [(float(shape.radius * np.sin(p)), float(shape.radius * np.cos(p))) for p in phi]
        profile[0], profile[-1] = (0.0, shape.radius), (0.0, -shape.radius)
        return _revolve(profile, resolution)
    if isinstance(shape, Capsule):
        r, hz = shape.radius, 0.5 * shape.height
        phi = np.pi * np.arange(bands + 1) / bands
        half = bands // 2
        profile = [(float(r * np.sin(p)), float(r * np.cos(p) + hz)) for p in phi[: half + 1]]
        profile += [(float(r * np.sin(p)), float(r * np.cos(p) - hz)) for p in phi[half:]]
        profile[0], profile[-1] = (0.0, hz + r), (0.0, -hz - r)
        return _revolve(profile, resolution)
    if isinstance(shape, Mesh):
        return np.array(shape.vertices, dtype=np.float64), np.array(shape.faces, dtype=np.int64)
    raise BrrtInputError(f"shape_mesh: unsupported shape {type(shape).__name__}")


def obstacle_mesh(obstacle: Obstacle, resolution: int = 24) -> MeshArrays:
    """The obstacle's mesh with vertices in the base frame (its pose applied)."""
    v, f = shape_mesh(obstacle.shape, resolution)
    r = obstacle.pose.rotation
    return v @ r.T + np.asarray(obstacle.pose.position), f


def scene_meshes(scene: Scene, resolution: int = 24) -> list[tuple[str, np.ndarray, np.ndarray]]:
    """``[(obstacle name, V in the base frame, F), ...]`` in the scene's obstacle order."""
    return [(o.name, *obstacle_mesh(o, resolution)) for o in scene.obstacles]


def signed_volume(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Volume enclosed by a closed triangle mesh (divergence theorem); positive for outward winding."""
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    return float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum() / 6.0)
