"""Analytic distances from points to scene obstacles, in numpy: an independent check of the fcl-based planner.

Signed distance (negative inside) for box, sphere, cylinder and capsule; for meshes the *unsigned* distance to the
triangle surface (meshes are surfaces, as they are to fcl's BVH models). Used by
:func:`brrt.planning.smoothing.dense_path_check`, never by the planner itself.
"""

from __future__ import annotations

import numpy as np

from brrt.errors import BrrtInputError
from brrt.geometry.scene import Box, Capsule, Cylinder, Mesh, Obstacle, Scene, Sphere


def _local(points: np.ndarray, ob: Obstacle) -> np.ndarray:
    """Points in the obstacle's local frame (rows)."""
    return (points - np.asarray(ob.pose.position)) @ ob.pose.rotation


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance of points (N, 3) to segments a->b, each (N, 3) or (3,)/(F, 3) broadcastable."""
    ab = b - a
    ap = p - a
    denom = np.einsum("...i,...i->...", ab, ab)
    t = np.where(denom > 0, np.einsum("...i,...i->...", ap, ab) / np.where(denom > 0, denom, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    return np.linalg.norm(ap - t[..., None] * ab, axis=-1)


def _box_sd(q: np.ndarray, size: tuple[float, float, float]) -> np.ndarray:
    d = np.abs(q) - 0.5 * np.asarray(size)
    outside = np.linalg.norm(np.maximum(d, 0.0), axis=1)
    inside = np.minimum(d.max(axis=1), 0.0)
    return outside + inside


def _cylinder_sd(q: np.ndarray, radius: float, height: float) -> np.ndarray:
    dr = np.hypot(q[:, 0], q[:, 1]) - radius
    dz = np.abs(q[:, 2]) - 0.5 * height
    outside = np.hypot(np.maximum(dr, 0.0), np.maximum(dz, 0.0))
    inside = np.minimum(np.maximum(dr, dz), 0.0)
    return outside + inside


def _capsule_sd(q: np.ndarray, radius: float, height: float) -> np.ndarray:
    z = np.clip(q[:, 2], -0.5 * height, 0.5 * height)
    return np.sqrt(q[:, 0] ** 2 + q[:, 1] ** 2 + (q[:, 2] - z) ** 2) - radius


def _mesh_distance(q: np.ndarray, vertices: np.ndarray, faces: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """Unsigned distance of points (N, 3) to a triangle mesh (min over triangles), chunked over points."""
    A = vertices[faces[:, 0]]
    B = vertices[faces[:, 1]]
    C = vertices[faces[:, 2]]
    nrm = np.cross(B - A, C - A)
    area2 = np.linalg.norm(nrm, axis=1)
    ok = area2 > 1e-15
    unit = np.where(ok[:, None], nrm / np.where(ok, area2, 1.0)[:, None], 0.0)
    out = np.empty(len(q))
    per = max(1, chunk * 64 // max(1, len(faces)))
    for s in range(0, len(q), per):
        p = q[s : s + per, None, :]  # (n, 1, 3)
        h = np.einsum("nfi,fi->nf", p - A, unit)  # signed height above each plane
        proj = p - h[..., None] * unit
        # Barycentric inside test of the projection (via sub-triangle normals).
        c0 = np.einsum("nfi,fi->nf", np.cross(B - A, proj - A), unit)
        c1 = np.einsum("nfi,fi->nf", np.cross(C - B, proj - B), unit)
        c2 = np.einsum("nfi,fi->nf", np.cross(A - C, proj - C), unit)
        inside = ok & (c0 >= 0) & (c1 >= 0) & (c2 >= 0)
        d_face = np.where(inside, np.abs(h), np.inf)
        d_edge = np.minimum(
            np.minimum(_segment_distance(p, A, B), _segment_distance(p, B, C)), _segment_distance(p, C, A)
        )
        out[s : s + per] = np.minimum(d_face, d_edge).min(axis=1)
    return out


def obstacle_distance(points: np.ndarray, ob: Obstacle) -> np.ndarray:
    """Signed distance (m) of each point to one obstacle's surface (unsigned for meshes)."""
    q = _local(np.asarray(points, dtype=np.float64).reshape(-1, 3), ob)
    sh = ob.shape
    if isinstance(sh, Box):
        return _box_sd(q, sh.size)
    if isinstance(sh, Sphere):
        return np.linalg.norm(q, axis=1) - sh.radius
    if isinstance(sh, Cylinder):
        return _cylinder_sd(q, sh.radius, sh.height)
    if isinstance(sh, Capsule):
        return _capsule_sd(q, sh.radius, sh.height)
    if isinstance(sh, Mesh):
        return _mesh_distance(q, sh.vertices, sh.faces)
    raise BrrtInputError(f"obstacle {ob.name!r}: unsupported shape type {type(sh).__name__}")


def scene_distance(points: np.ndarray, scene: Scene) -> np.ndarray:
    """Minimum over obstacles of :func:`obstacle_distance` (``inf`` for an empty scene)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.full(len(p), np.inf)
    for ob in scene.obstacles:
        np.minimum(out, obstacle_distance(p, ob), out=out)
    return out
