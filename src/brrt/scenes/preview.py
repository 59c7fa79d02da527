"""Quick-look PNG of a scene: a 3D view plus top / front / side orthographic projections.

Obstacles are tessellated here (boxes, cylinders, capsules, spheres as closed triangle surfaces; meshes as they
are), oracle passages are red stars, start/goal regions dashed rectangles, problem starts green and goals blue.
Uses matplotlib's Agg canvas directly (no pyplot), so it never opens a window. The output is for people,
not for comparison.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from brrt.geometry.scene import Box, Capsule, Cylinder, Mesh, Obstacle, Scene, Sphere

from .families import _revolve

_COLOURS = ["#4c72b0", "#dd8452", "#55a868", "#8172b3", "#937860", "#da8bc3", "#8c8c8c", "#ccb974", "#64b5cd"]
_GROUND = {"floor", "table"}


def _box_tris(size: tuple[float, float, float]) -> tuple[np.ndarray, np.ndarray]:
    h = 0.5 * np.asarray(size)
    v = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], dtype=float) * h
    f = np.array(
        [[0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
         [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3]]
    )
    return v, f


def _z_axis(v: np.ndarray) -> np.ndarray:
    """Revolution surfaces are built about local x; shapes have their axis along local z."""
    return v[:, [1, 2, 0]]


def shape_triangles(obstacle: Obstacle, segments: int = 24) -> tuple[np.ndarray, np.ndarray]:
    """World-frame ``(V, F)`` of one obstacle, for drawing."""
    s = obstacle.shape
    if isinstance(s, Box):
        v, f = _box_tris(s.size)
    elif isinstance(s, Cylinder):
        h = 0.5 * s.height
        v, f = _revolve(np.array([[-h, 1e-6], [-h, s.radius], [h, s.radius], [h, 1e-6]]), segments)
        v = _z_axis(v)
    elif isinstance(s, (Sphere, Capsule)):
        h = 0.5 * s.height if isinstance(s, Capsule) else 0.0
        k = max(4, segments // 4)
        ang = np.linspace(0.0, 0.5 * math.pi, k + 1)
        top = [(h + s.radius * math.sin(a), s.radius * math.cos(a)) for a in ang]
        bottom = [(-a_, r_) for a_, r_ in top[::-1]]
        prof = np.array(bottom + top)
        prof[:, 1] = np.maximum(prof[:, 1], 1e-6)
        v, f = _revolve(prof, segments)
        v = _z_axis(v)
    elif isinstance(s, Mesh):
        v, f = s.vertices, s.faces
    else:  # pragma: no cover - Scene only holds the five shapes
        raise TypeError(f"unknown shape {type(s).__name__}")
    pose = obstacle.pose
    return np.asarray(v) @ pose.rotation.T + np.asarray(pose.position), np.asarray(f)


def _limits(scene: Scene, extra: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    ws = scene.metadata.get("workspace")
    if ws is not None:
        lo, hi = np.asarray(ws[0], dtype=float), np.asarray(ws[1], dtype=float)
        lo = np.minimum(lo, [-0.2, lo[1], -0.05])
    else:
        lo, hi = scene.bounds()
    pts = [lo, hi] + [np.atleast_2d(e) for e in extra if len(e)]
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    pad = 0.05 * float(np.max(hi - lo)) + 0.02
    return lo - pad, hi + pad


def preview_scene_png(
    scene: Scene, path: str | Path, problems: Iterable[Any] | None = None, *, title: str | None = None, dpi: int = 90
) -> Path:
    """Draw ``scene`` (and optionally problems with ``start``/``goal``) to a PNG at ``path``; returns the path."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.collections import PolyCollection
    from matplotlib.patches import Circle, Rectangle
    from matplotlib.figure import Figure
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    problems = list(problems or [])
    meta = scene.metadata
    passages = np.asarray(meta.get("passages") or np.zeros((0, 3)), dtype=float).reshape(-1, 3)
    starts = np.array([p.start for p in problems], dtype=float).reshape(-1, 3)
    goals = np.array([p.goal for p in problems], dtype=float).reshape(-1, 3)
    lo, hi = _limits(scene, [passages, starts, goals])

    fig = Figure(figsize=(13, 10))  # no pyplot: Agg canvas, no global state, no window
    FigureCanvasAgg(fig)
    ax3 = fig.add_subplot(2, 2, 1, projection="3d")
    views = [  # (axis, (i, j) coordinate indices, title)
        (fig.add_subplot(2, 2, 2), (0, 1), "top (x right, y up)"),
        (fig.add_subplot(2, 2, 3), (1, 2), "front, seen from the robot (y, z)"),
        (fig.add_subplot(2, 2, 4), (0, 2), "side (x, z)"),
    ]
    for k, ob in enumerate(scene.obstacles):
        v, f = shape_triangles(ob)
        ground = ob.name in _GROUND
        colour = "#bbbbbb" if ground else _COLOURS[k % len(_COLOURS)]
        tris = v[f]
        keep = np.all((tris >= lo - 0.5) & (tris <= hi + 0.5), axis=(1, 2)) if ground else slice(None)
        ax3.add_collection3d(
            Poly3DCollection(tris[keep] if ground else tris, facecolor=colour, edgecolor="none",
                             alpha=0.15 if ground else 0.45)
        )
        for ax, (i, j), _ in views:
            ax.add_collection(
                PolyCollection(tris[:, :, [i, j]], facecolor=colour, edgecolor="none",
                               alpha=0.08 if ground else 0.25, zorder=1)
            )
    for ax, (i, j), name in views:
        for key, col in (("start_region", "green"), ("goal_region", "blue")):
            reg = meta.get(key)
            if reg is not None:
                a, b = np.asarray(reg[0]), np.asarray(reg[1])
                ax.add_patch(Rectangle((a[i], a[j]), b[i] - a[i], b[j] - a[j], fill=False, ls="--", ec=col, lw=1))
        keep = meta.get("base_keepout")
        if keep and (i, j) == (0, 1):
            ax.add_patch(Circle((0, 0), keep["radius"], fill=False, ec="k", lw=1))
        ax.plot([0], [0] if (i, j) == (0, 1) else [0], "k+", ms=10)
        for s, g in zip(starts, goals):
            ax.plot([s[i], g[i]], [s[j], g[j]], color="0.5", lw=0.6, ls=":", zorder=2)
        ax.scatter(starts[:, i], starts[:, j], c="green", s=14, zorder=3)
        ax.scatter(goals[:, i], goals[:, j], c="blue", s=14, zorder=3)
        ax.scatter(passages[:, i], passages[:, j], c="red", marker="*", s=90, zorder=4)
        ax.set_xlim(lo[i], hi[i])
        ax.set_ylim(lo[j], hi[j])
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3)
    ax3.scatter(*passages.T, c="red", marker="*", s=90)
    ax3.scatter(*starts.T, c="green", s=12)
    ax3.scatter(*goals.T, c="blue", s=12)
    ax3.plot([0, 0], [0, 0], [0, 0.3], "k-", lw=3)
    ax3.set_xlim(lo[0], hi[0])
    ax3.set_ylim(lo[1], hi[1])
    ax3.set_zlim(lo[2], hi[2])
    ax3.set_box_aspect(tuple(hi - lo))
    ax3.set_xlabel("x")
    ax3.set_ylabel("y")
    ax3.set_zlabel("z")
    ax3.view_init(elev=25, azim=-130)
    fig.suptitle(title or f"{scene.name}: {meta.get('family', '?')} / {meta.get('variant', '')} "
                 f"({len(scene)} obstacles, {len(passages)} passages, {len(problems)} problems)")
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    return path
