"""Which space the cameras have seen to be free: unknown space as occupied in the planner's map.

A camera's depth image says two things: there is a surface at each measured depth, and the ray in front of it is
empty. The OctoMap of the cloud keeps only the first. A planner that treats everything else as free cuts through
whatever no camera saw: the far side of a person, the inner face of a double wall, the space under a shelf (on
the eval scenes, 1235 of 1246 sensed-world paths that failed the dense check did exactly that).
:func:`unknown_voxels` returns the other half: every leaf of the octree's grid inside a box that no camera of the
rig has seen to be empty, so that the map the planner checks against is *occupied or unknown* rather than
*occupied*, as a conservative OctoMap user would query it (``isNodeOccupied`` or unknown).

A leaf counts as **seen free** by one camera when its centre projects into that camera's image at a camera-frame
depth ``z`` within ``[min_range, max_range)`` and, at that pixel, either

* the measured depth ``d`` is larger than ``z`` by more than two standard deviations of the sensor's depth noise
  at ``d`` (so noise that pushes a measurement behind the true surface rarely frees the leaf in front of it), or
* the pixel has no return (``d = 0``): nothing within range on that ray, so the ray is taken as empty up to
  ``max_range``. On a real sensor a pixel also has no return for a surface closer than ``min_range`` or a dark or
  specular one; here that case is an obstacle within ``min_range`` (0.5 m) of a camera, which the rigs never
  have.

The test projects leaf centres into each image (as a TSDF integrator does), so its cost is one pass over the box's
leaves per camera, not a ray traversal per pixel. A leaf is free when **any** camera sees it free (a surface
hidden from one camera and seen by another is mapped by the second). Leaves in the robot's own volume at the
sensing configuration (inside a link mesh or within ``padding`` of one) are free as well: no obstacle can be where
the robot is, and the robot moves away from there when it plans; the space the robot *hides* from every camera
stays unknown.

The leaves that hold the seen surface itself are occupied through the cloud's points, not through this test.
Everything else inside the box is unknown and comes back as leaf centres, to be added to the cloud before the
octree is built (:func:`brrt.geometry.octree.octree_bytes` places each centre in its own leaf, on the same key
grid, so the union is exact).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from brrt.errors import BrrtInputError


@dataclass(frozen=True, eq=False)
class DepthView:
    """What :func:`unknown_voxels` needs of one frame: its depth image and the camera that took it."""

    depth: np.ndarray        # (H, W) measured depth (camera-frame z), 0 where there is no return
    base_T_cam: np.ndarray   # 4x4, optical frame (z forward, x right, y down) in the base frame
    fx: float
    fy: float
    cx: float
    cy: float
    min_range: float
    max_range: float
    noise_a: float = 0.0     # depth noise sigma(d) = noise_a + noise_b * (d - noise_z0)^2
    noise_b: float = 0.0
    noise_z0: float = 0.0

    @classmethod
    def from_frame(cls, frame, config) -> "DepthView":
        """From a :class:`~brrt.sensing.camera.SensedCloud` and the :class:`~brrt.sensing.camera.CameraConfig`
        that captured it."""
        return cls(depth=np.asarray(frame.depth, dtype=np.float32), base_T_cam=np.asarray(frame.camera_pose, float),
                   fx=config.fx, fy=config.fy, cx=config.cx, cy=config.cy, min_range=config.min_range,
                   max_range=config.max_range, noise_a=config.noise_a, noise_b=config.noise_b,
                   noise_z0=config.noise_z0)  # fmt: skip

    def sigma(self, d: np.ndarray) -> np.ndarray:
        return self.noise_a + self.noise_b * (d - self.noise_z0) ** 2


def leaf_centres(lo: Sequence[float], hi: Sequence[float], resolution: float) -> np.ndarray:
    """(N, 3) centres of the octree leaves (key grid: ``floor(x / resolution)``) that overlap the box [lo, hi]."""
    r = float(resolution)
    if not (math.isfinite(r) and r > 0):
        raise BrrtInputError(f"leaf_centres: resolution must be a positive number, got {resolution!r}")
    lo_k = np.floor(np.asarray(lo, dtype=np.float64) / r).astype(np.int64)
    hi_k = np.ceil(np.asarray(hi, dtype=np.float64) / r).astype(np.int64)
    if np.any(hi_k <= lo_k):
        raise BrrtInputError(f"leaf_centres: empty box lo={list(lo)}, hi={list(hi)}")
    axes = [(np.arange(a, b, dtype=np.int64) + 0.5) * r for a, b in zip(lo_k, hi_k)]
    g = np.meshgrid(*axes, indexing="ij")
    return np.stack([a.ravel() for a in g], axis=1)


def seen_free(centres: np.ndarray, view: DepthView, resolution: float) -> np.ndarray:
    """Boolean mask: the leaves (centres, base frame) that ``view`` saw to be empty (see the module notes)."""
    c = np.asarray(centres, dtype=np.float64)
    R, t = view.base_T_cam[:3, :3], view.base_T_cam[:3, 3]
    p = (c - t) @ R  # camera frame
    z = p[:, 2]
    out = np.zeros(len(c), dtype=bool)
    ok = (z >= view.min_range) & (z < view.max_range)
    idx = np.flatnonzero(ok)
    if len(idx) == 0:
        return out
    zi = z[idx]
    col = np.floor(view.fx * p[idx, 0] / zi + view.cx).astype(np.int64)
    row = np.floor(view.fy * p[idx, 1] / zi + view.cy).astype(np.int64)
    h, w = view.depth.shape
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    idx, zi, col, row = idx[inside], zi[inside], col[inside], row[inside]
    d = view.depth[row, col].astype(np.float64)
    tol = 2.0 * view.sigma(d)
    out[idx] = (d == 0) | (zi < d - tol)
    return out


def unknown_voxels(
    lo: Sequence[float],
    hi: Sequence[float],
    resolution: float,
    views: Sequence[DepthView],
    robot_links: Sequence[tuple[str, np.ndarray, np.ndarray]] = (),
    padding: float = 0.02,
) -> np.ndarray:
    """(M, 3) centres of the leaves overlapping [lo, hi] that no view saw free and that are not the robot's own
    volume (inside a link mesh or within ``padding`` of one). See the module notes."""
    if not views:
        raise BrrtInputError("unknown_voxels: needs at least one depth view")
    centres = leaf_centres(lo, hi, resolution)
    free = np.zeros(len(centres), dtype=bool)
    for v in views:
        rest = np.flatnonzero(~free)
        free[rest] = seen_free(centres[rest], v, resolution)
    rest = np.flatnonzero(~free)
    if len(rest) and robot_links:
        free[rest[robot_volume(centres[rest], robot_links, padding)]] = True
    return centres[~free]


def robot_volume(points: np.ndarray, link_meshes: Sequence[tuple[str, np.ndarray, np.ndarray]],
                 padding: float) -> np.ndarray:  # fmt: skip
    """Boolean mask: ``points`` within ``padding`` of a link mesh (the kinematic self-filter's test) or inside one
    (open3d's occupancy, asked only of the points inside the links' padded bounding box)."""
    import open3d as o3d

    from brrt.sensing.self_filter import kinematic_self_filter

    p = np.asarray(points, dtype=np.float64)
    mask = kinematic_self_filter(p, link_meshes, padding=padding)
    meshes = [(np.asarray(v, np.float32).reshape(-1, 3), np.asarray(f, np.uint32).reshape(-1, 3))
              for _, v, f in link_meshes]  # fmt: skip
    meshes = [(v, f) for v, f in meshes if len(v) and len(f)]
    if not meshes or len(p) == 0:
        return mask
    allv = np.concatenate([v for v, _ in meshes])
    lo, hi = allv.min(axis=0) - padding - 1e-6, allv.max(axis=0) + padding + 1e-6
    near = np.flatnonzero(np.all((p >= lo) & (p <= hi), axis=1) & ~mask)
    if len(near) == 0:
        return mask
    q = o3d.core.Tensor(np.ascontiguousarray(p[near], dtype=np.float32))
    for v, f in meshes:
        # occupancy counts crossings, so it is asked per link (neighbouring links overlap at the joints)
        one = o3d.t.geometry.RaycastingScene()
        one.add_triangles(o3d.core.Tensor(np.ascontiguousarray(v)), o3d.core.Tensor(np.ascontiguousarray(f)))
        mask[near] |= one.compute_occupancy(q).numpy() > 0
    return mask
