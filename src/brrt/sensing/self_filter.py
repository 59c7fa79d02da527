"""Self-identification: which cloud points belong to the robot itself (to be removed before voxelizing).

Two methods, each returning a boolean mask "is robot":

* :func:`colour_self_filter` is the paper's: the arm is painted orange and found by colour-based region
  growing (in the spirit of PCL's ``RegionGrowingRGB``). Seeds are points whose HSV colour is close to the
  robot's orange; regions grow over a radius-neighbourhood graph to neighbours whose colour is similar, with a
  looser (hysteresis) colour gate than the seeds'; connected regions that contain a seed and reach a minimum
  size are the robot. Vectorized: one ``cKDTree.query_pairs`` plus ``scipy.sparse.csgraph.connected_components``.
* :func:`kinematic_self_filter` is the paper's suggested improvement: put the robot's link meshes at its
  current configuration (forward kinematics) and drop every point within ``padding`` of them, using open3d's
  exact point-to-triangle distance (``RaycastingScene.compute_distance``).

:func:`removal_metrics` scores a mask against ground-truth labels.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from brrt.errors import BrrtInputError

ORANGE: tuple[float, float, float] = (1.0, 0.5, 0.0)


def rgb_to_hsv(rgb: np.ndarray) -> np.ndarray:
    """Vectorized RGB → HSV, all channels in [0, 1] (hue as a fraction of a turn; 0 for greys)."""
    rgb = np.asarray(rgb, dtype=np.float64)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    mx = rgb.max(axis=-1)
    mn = rgb.min(axis=-1)
    delta = mx - mn
    safe = np.where(delta > 0, delta, 1.0)
    h = np.where(
        mx == r,
        ((g - b) / safe) % 6.0,
        np.where(mx == g, (b - r) / safe + 2.0, (r - g) / safe + 4.0),
    )
    h = np.where(delta > 0, h / 6.0, 0.0)
    s = np.where(mx > 0, delta / np.where(mx > 0, mx, 1.0), 0.0)
    return np.stack([h, s, mx], axis=-1)


def _hue_distance(h: np.ndarray, h0: float) -> np.ndarray:
    d = np.abs(h - h0) % 1.0
    return np.minimum(d, 1.0 - d)


def _check_cloud(points: np.ndarray, colors: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise BrrtInputError(f"points: expected an (N, 3) array, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise BrrtInputError("points: non-finite coordinate")
    if colors is None:
        return p, None
    c = np.asarray(colors, dtype=np.float64)
    if c.shape != p.shape:
        raise BrrtInputError(f"colors: expected shape {p.shape}, got {c.shape}")
    return p, c


def colour_self_filter(
    points: np.ndarray,
    colors: np.ndarray,
    *,
    seed_rgb: Sequence[float] = ORANGE,
    hue_tol: float = 0.05,
    sat_min: float = 0.5,
    val_min: float = 0.15,
    grow_hue_tol: float | None = None,
    grow_sat_min: float | None = None,
    radius: float = 0.03,
    color_tol: float = 0.2,
    min_region_size: int = 10,
) -> np.ndarray:
    """Colour-based region growing from robot-coloured seeds; returns a boolean "is robot" mask.

    * seed: ``hue`` within ``hue_tol`` (fraction of a turn; 0.05 = 18 deg) of ``seed_rgb``'s hue, saturation
      ``>= sat_min``, value ``>= val_min``;
    * growable: the looser gate ``grow_hue_tol`` (default ``2 * hue_tol``), ``grow_sat_min`` (default
      ``sat_min / 2``), same ``val_min``;
    * two growable points are neighbours when within ``radius`` (m) and their RGB colours differ by at most
      ``color_tol`` (Euclidean);
    * a connected region of growable points is the robot when it holds at least one seed and
      ``min_region_size`` points.

    ``radius`` should exceed the cloud's point spacing (the voxel size after down-sampling).
    """
    p, c = _check_cloud(points, colors)
    n = len(p)
    if n == 0:
        return np.zeros(0, dtype=bool)
    for name, v in (("hue_tol", hue_tol), ("radius", radius), ("color_tol", color_tol)):
        if not (math.isfinite(float(v)) and float(v) > 0):
            raise BrrtInputError(f"colour_self_filter {name}: must be a positive number, got {v!r}")
    g_hue = 2.0 * hue_tol if grow_hue_tol is None else float(grow_hue_tol)
    g_sat = 0.5 * sat_min if grow_sat_min is None else float(grow_sat_min)

    h0 = float(rgb_to_hsv(np.asarray(seed_rgb, dtype=np.float64))[0])
    hsv = rgb_to_hsv(c)
    dh = _hue_distance(hsv[:, 0], h0)
    bright = hsv[:, 2] >= val_min
    seed = (dh <= hue_tol) & (hsv[:, 1] >= sat_min) & bright
    grow = seed | ((dh <= g_hue) & (hsv[:, 1] >= g_sat) & bright)
    cand = np.flatnonzero(grow)
    mask = np.zeros(n, dtype=bool)
    if not np.any(seed):
        return mask

    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pc = p[cand]
    pairs = cKDTree(pc).query_pairs(float(radius), output_type="ndarray")
    if len(pairs):
        dc = np.linalg.norm(c[cand[pairs[:, 0]]] - c[cand[pairs[:, 1]]], axis=1)
        pairs = pairs[dc <= color_tol]
    m = len(cand)
    graph = coo_matrix((np.ones(len(pairs), dtype=np.int8), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
    _, comp = connected_components(graph, directed=False)
    sizes = np.bincount(comp, minlength=comp.max() + 1)
    has_seed = np.bincount(comp, weights=seed[cand].astype(np.float64), minlength=len(sizes)) > 0
    good = has_seed & (sizes >= int(min_region_size))
    mask[cand] = good[comp]
    return mask


def link_distance(points: np.ndarray, link_meshes: Sequence[tuple[str, np.ndarray, np.ndarray]]) -> np.ndarray:
    """Unsigned distance (m) from each point to the nearest robot-link triangle; ``inf`` with no meshes."""
    import open3d as o3d

    p, _ = _check_cloud(points)
    scene = o3d.t.geometry.RaycastingScene()
    added = 0
    for i, item in enumerate(link_meshes):
        try:
            name, v, f = item
        except (TypeError, ValueError) as exc:
            raise BrrtInputError(f"link mesh [{i}]: expected a (name, vertices, faces) triple") from exc
        v = np.ascontiguousarray(v, dtype=np.float32)
        f = np.ascontiguousarray(f, dtype=np.uint32)
        if v.ndim != 2 or v.shape[1] != 3 or f.ndim != 2 or f.shape[1] != 3:
            raise BrrtInputError(f"link mesh {name!r}: expected vertices (N, 3) and faces (M, 3)")
        if len(f) == 0:
            continue
        scene.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(f))
        added += 1
    if added == 0 or len(p) == 0:
        return np.full(len(p), np.inf)
    q = o3d.core.Tensor(np.ascontiguousarray(p, dtype=np.float32))
    return scene.compute_distance(q).numpy().astype(np.float64)


def kinematic_self_filter(
    points: np.ndarray,
    link_meshes: Sequence[tuple[str, np.ndarray, np.ndarray]],
    padding: float = 0.02,
) -> np.ndarray:
    """Boolean "is robot" mask: points within ``padding`` (m) of the link meshes (base frame, posed by FK,
    e.g. ``RobotModel.link_meshes(q)``). The padding absorbs depth noise, calibration error and mesh
    simplification; unsigned distance, so surface points on either side of a link's skin count."""
    if not (math.isfinite(float(padding)) and float(padding) >= 0):
        raise BrrtInputError(f"kinematic_self_filter padding: must be a finite number >= 0, got {padding!r}")
    p, _ = _check_cloud(points)
    mask = np.zeros(len(p), dtype=bool)
    verts = [np.asarray(item[1], dtype=np.float64).reshape(-1, 3) for item in link_meshes if len(item) == 3]
    verts = [v for v in verts if len(v)]
    if not verts or len(p) == 0:
        return link_distance(p, link_meshes) <= float(padding)
    # Exact broad phase: a point outside the links' bounding box grown by the padding is farther than the padding
    # from every triangle, so only the points inside it need the (costly) distance query.
    v = np.concatenate(verts)
    lo, hi = v.min(axis=0) - float(padding) - 1e-6, v.max(axis=0) + float(padding) + 1e-6
    near = np.flatnonzero(np.all((p >= lo) & (p <= hi), axis=1))
    if len(near):
        mask[near] = link_distance(p[near], link_meshes) <= float(padding)
    return mask


def removal_metrics(pred_mask: np.ndarray, true_mask: np.ndarray) -> dict[str, float | int]:
    """Score a predicted "is robot" mask against the truth.

    ``precision`` = removed points that truly are robot / removed points (1.0 if nothing was removed);
    ``recall`` = robot points removed / robot points (1.0 if there are no robot points);
    also ``n_robot_true``, ``n_removed`` and ``n_true_removed`` (the true positives).
    """
    pred = np.asarray(pred_mask).astype(bool)
    true = np.asarray(true_mask).astype(bool)
    if pred.shape != true.shape or pred.ndim != 1:
        raise BrrtInputError(f"removal_metrics: masks must be 1-D of one shape, got {pred.shape} and {true.shape}")
    n_removed = int(pred.sum())
    n_true = int(true.sum())
    tp = int((pred & true).sum())
    return {
        "precision": tp / n_removed if n_removed else 1.0,
        "recall": tp / n_true if n_true else 1.0,
        "n_robot_true": n_true,
        "n_removed": n_removed,
        "n_true_removed": tp,
    }
