"""PNG previews of sensed scenes: the cloud with the problem endpoints, and slices of the 32³ grid."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from brrt.geometry.voxel_grid import GridSpec


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def cloud_png(
    path: Path,
    points: np.ndarray,
    colors: np.ndarray | None,
    *,
    title: str = "",
    problems: Sequence[dict] = (),
    passages: Sequence[Sequence[float]] = (),
    max_points: int = 30000,
) -> Path:
    """3D scatter of a cloud (robot frame) with start (green), goal (blue) and passage points (red)."""
    plt = _pyplot()
    pts = np.asarray(points)
    if len(pts) > max_points:  # even stride, deterministic
        idx = np.linspace(0, len(pts) - 1, max_points).astype(int)
        pts = pts[idx]
        colors = None if colors is None else np.asarray(colors)[idx]
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.scatter(pts[:, 0], pts[:, 1], pts[:, 2], c=colors if colors is not None else "grey", s=0.5, depthshade=False)
    for p in problems:
        ax.scatter(*p["start"], c="green", s=40, marker="o")
        ax.scatter(*p["goal"], c="blue", s=40, marker="^")
        ax.plot(*np.array([p["start"], p["goal"]]).T, c="black", lw=0.6, ls="--")
    for q in passages:
        ax.scatter(*q, c="red", s=80, marker="*")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    mid, half = (lo + hi) / 2, float(np.max(hi - lo)) / 2
    ax.set_xlim(mid[0] - half, mid[0] + half)
    ax.set_ylim(mid[1] - half, mid[1] + half)
    ax.set_zlim(mid[2] - half, mid[2] + half)
    ax.view_init(elev=25, azim=-150)
    ax.set_title(title + "\nsensed cloud (robot removed); start o, goal ^, passages *", fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def grid_slices_png(path: Path, grid: np.ndarray, spec: GridSpec, *, title: str = "", n_slices: int = 6) -> Path:
    """Horizontal slices of the occupancy grid: red occupied (+1), blue free (-1), white unknown (0).

    The slices shown are the layers with the most occupied voxels (ties: most observed), bottom to top."""
    plt = _pyplot()
    occupied = (grid > 0).sum(axis=(0, 1))
    observed = (grid != 0).sum(axis=(0, 1))
    order = np.lexsort((-observed, -occupied))  # most occupied first, then most observed
    ks = np.sort(order[:n_slices])
    fig, axes = plt.subplots(1, n_slices, figsize=(2.6 * n_slices, 3.0), constrained_layout=True)
    lo, hi = spec.lo, spec.hi
    im = None
    for ax, k in zip(np.atleast_1d(axes), ks):
        z = lo[2] + spec.voxel_size * (k + 0.5)
        im = ax.imshow(grid[:, :, k].T, origin="lower", cmap="RdBu_r", vmin=-1, vmax=1,
                       extent=(lo[0], hi[0], lo[1], hi[1]))
        ax.set_title(f"z = {z:.2f} m", fontsize=9)
        ax.set_xlabel("x [m]", fontsize=8)
        ax.tick_params(labelsize=7)
    np.atleast_1d(axes)[0].set_ylabel("y [m]", fontsize=8)
    fig.colorbar(im, ax=axes, shrink=0.8, label="occupancy (-1 free, 0 unknown, +1 occupied)")
    fig.suptitle(title, fontsize=10)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def write_previews(data_dir: Path, records: list[dict[str, Any]], figures_dir: Path) -> list[Path]:
    """For the first scene of each family (held-out scenes first): cloud, grid slices and geometry previews."""
    from brrt.geometry.scene_io import load_scene, read_point_cloud
    from brrt.geometry.voxel_grid import load_grid
    from brrt.scenes.preview import preview_scene_png
    from brrt.scenes.problems import Problem

    chosen: dict[str, dict[str, Any]] = {}
    for rec in sorted(records, key=lambda r: (r["split"] != "eval", r["scene_id"])):
        chosen.setdefault(rec["family"], rec)
    written = []
    for family, rec in sorted(chosen.items()):
        sdir = data_dir / "scenes" / rec["scene_id"]
        scene = load_scene(sdir / "scene.json")
        points, colors = read_point_cloud(sdir / "cloud.ply")
        grid, spec = load_grid(sdir)
        title = f"{family} ({rec['scene_id']})"
        written.append(cloud_png(figures_dir / f"{family}_cloud.png", points, colors, title=title,
                                 problems=rec["problems"], passages=scene.metadata.get("passages", ())))
        written.append(grid_slices_png(figures_dir / f"{family}_grid.png", grid, spec, title=f"{title}: 32³ grid"))
        written.append(Path(preview_scene_png(scene, figures_dir / f"{family}_scene.png",
                                              problems=[Problem.from_dict(p) for p in rec["problems"]])))
    return written
