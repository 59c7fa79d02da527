"""Point-cloud preprocessing, as in the paper: camera → robot base frame, passthrough crop to the workspace,
voxel down-sampling. Pure numpy (no open3d), deterministic: the same input gives the same output, in the same
order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np

from brrt.errors import BrrtInputError

if TYPE_CHECKING:  # pragma: no cover
    from brrt.sensing.camera import SensedCloud


def _points(points: np.ndarray, what: str = "points") -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise BrrtInputError(f"{what}: expected an (N, 3) array, got shape {p.shape}")
    return p


def _transform(t: np.ndarray, what: str) -> np.ndarray:
    t = np.asarray(t, dtype=np.float64)
    if t.shape != (4, 4) or not np.all(np.isfinite(t)):
        raise BrrtInputError(f"{what}: expected a finite 4x4 transform, got shape {t.shape}")
    return t


def to_robot_frame(points_cam: np.ndarray, base_T_cam: np.ndarray) -> np.ndarray:
    """Camera-frame points (N, 3) → robot base frame, with ``base_T_cam`` the camera pose in the base frame."""
    p = _points(points_cam, "points_cam")
    t = _transform(base_T_cam, "base_T_cam")
    return p @ t[:3, :3].T + t[:3, 3]


def to_camera_frame(points: np.ndarray, base_T_cam: np.ndarray) -> np.ndarray:
    """Inverse of :func:`to_robot_frame`: base-frame points (N, 3) → camera frame."""
    p = _points(points)
    t = _transform(base_T_cam, "base_T_cam")
    return (p - t[:3, 3]) @ t[:3, :3]


def _box(lo: Sequence[float], hi: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    lo_a, hi_a = np.asarray(lo, dtype=np.float64), np.asarray(hi, dtype=np.float64)
    if lo_a.shape != (3,) or hi_a.shape != (3,) or not (np.all(np.isfinite(lo_a)) and np.all(np.isfinite(hi_a))):
        raise BrrtInputError(f"crop box: expected finite 3-vectors lo, hi, got {lo!r}, {hi!r}")
    if np.any(lo_a >= hi_a):
        raise BrrtInputError(f"crop box: need lo < hi on every axis, got lo={list(lo_a)}, hi={list(hi_a)}")
    return lo_a, hi_a


def passthrough(points: np.ndarray, lo: Sequence[float], hi: Sequence[float]) -> np.ndarray:
    """Boolean mask of the points inside the axis-aligned box ``lo <= p <= hi`` (inclusive)."""
    p = _points(points)
    lo_a, hi_a = _box(lo, hi)
    return np.all((p >= lo_a) & (p <= hi_a), axis=1)


def voxel_keys(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """Integer voxel index ``floor(p / voxel_size)`` of each point, (N, 3) int64."""
    return np.floor(_points(points) / voxel_size).astype(np.int64)


def voxel_downsample(
    points: np.ndarray,
    colors: np.ndarray | None,
    labels: np.ndarray | None,
    voxel_size: float,
) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Replace the points of each occupied voxel by their centroid.

    Voxels are ``floor(p / voxel_size)`` cells of a grid anchored at the origin. Colours are averaged; the
    label is the per-voxel majority (ties go to the smaller label value). The output is sorted by voxel index
    (lexicographically on x, then y, then z), so it does not depend on the input order of the points except
    through floating-point summation order. ``colors`` and ``labels`` may be ``None`` (returned as ``None``).
    """
    p = _points(points)
    try:
        vs = float(voxel_size)
    except (TypeError, ValueError) as exc:
        raise BrrtInputError(f"voxel_size: expected a number, got {voxel_size!r}") from exc
    if not (math.isfinite(vs) and vs > 0):
        raise BrrtInputError(f"voxel_size: must be a positive finite number, got {voxel_size!r}")
    c = None if colors is None else np.asarray(colors, dtype=np.float64)
    lab = None if labels is None else np.asarray(labels)
    if c is not None and (c.ndim != 2 or len(c) != len(p)):
        raise BrrtInputError(f"colors: expected ({len(p)}, k), got shape {c.shape}")
    if lab is not None and lab.shape != (len(p),):
        raise BrrtInputError(f"labels: expected shape ({len(p)},), got {lab.shape}")
    if len(p) == 0:
        return p.copy(), (None if c is None else c.copy()), (None if lab is None else lab.copy())
    if not np.all(np.isfinite(p)):
        raise BrrtInputError("points: non-finite coordinate")

    keys = voxel_keys(p, vs)
    kmin = keys.min(axis=0)
    dims = keys.max(axis=0) - kmin + 1
    if float(np.prod(dims.astype(np.float64))) < 2.0**62:
        # One int64 per voxel; C-order raveling keeps the lexicographic (x, y, z) order.
        flat = np.ravel_multi_index((keys - kmin).T, tuple(int(d) for d in dims))
        _, inverse, counts = np.unique(flat, return_inverse=True, return_counts=True)
    else:  # astronomically sparse extent: fall back to row-wise unique
        _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.reshape(-1)
    m = len(counts)

    out_p = np.empty((m, 3), dtype=np.float64)
    for j in range(3):
        out_p[:, j] = np.bincount(inverse, weights=p[:, j], minlength=m) / counts
    out_c = None
    if c is not None:
        out_c = np.empty((m, c.shape[1]), dtype=np.float64)
        for j in range(c.shape[1]):
            out_c[:, j] = np.bincount(inverse, weights=c[:, j], minlength=m) / counts
    out_l = None
    if lab is not None:
        values, lab_idx = np.unique(lab, return_inverse=True)
        votes = np.zeros((m, len(values)), dtype=np.int64)
        np.add.at(votes, (inverse, lab_idx.reshape(-1)), 1)
        out_l = values[np.argmax(votes, axis=1)].astype(lab.dtype)  # argmax picks the first (smallest) on ties
    return out_p, out_c, out_l


@dataclass(frozen=True, eq=False)
class ProcessedCloud:
    """A cropped, down-sampled cloud in the robot base frame.

    ``points`` (N, 3), ``colors`` (N, 3) in [0, 1], ``labels`` (N,) int8 ground truth (1 robot, 0 scene),
    ``sensor_origin`` (3,) the camera centre in the base frame (for occupancy ray casting).
    """

    points: np.ndarray
    colors: np.ndarray
    labels: np.ndarray
    sensor_origin: np.ndarray

    def __len__(self) -> int:
        return int(len(self.points))

    def subset(self, mask: np.ndarray) -> "ProcessedCloud":
        """The cloud restricted to ``mask`` (e.g. ``~robot_mask`` after self-identification)."""
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != (len(self),):
            raise BrrtInputError(f"subset mask: expected shape ({len(self)},), got {mask.shape}")
        return ProcessedCloud(self.points[mask], self.colors[mask], self.labels[mask], self.sensor_origin.copy())


def preprocess(
    cloud: "SensedCloud",
    crop_lo: Sequence[float],
    crop_hi: Sequence[float],
    voxel_size: float,
) -> ProcessedCloud:
    """The paper's pipeline up to self-identification: to the base frame, crop to the workspace box
    ``[crop_lo, crop_hi]`` (base frame), voxel down-sample. Raises :class:`BrrtInputError` if nothing is left
    after cropping."""
    pts = to_robot_frame(cloud.points_cam, cloud.camera_pose)
    keep = passthrough(pts, crop_lo, crop_hi)
    if not np.any(keep):
        raise BrrtInputError(
            f"point cloud is empty after cropping to lo={list(map(float, crop_lo))}, hi={list(map(float, crop_hi))} "
            f"({len(pts)} points before the crop)"
        )
    p, c, lab = voxel_downsample(pts[keep], cloud.colors[keep], cloud.labels[keep], voxel_size)
    return ProcessedCloud(points=p, colors=c, labels=lab.astype(np.int8), sensor_origin=cloud.sensor_origin)
