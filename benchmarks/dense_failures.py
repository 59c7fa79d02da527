"""Why evaluated paths fail the independent dense check: the true surface they cut was seen by the sensor, or not.

    .venv/bin/python benchmarks/dense_failures.py        # reads the evaluate stage's runs (after `dvc repro`)
    .venv/bin/python benchmarks/dense_failures.py --runs data/evaluate_sweeps/runs_p0.3_0.5.jsonl \\
        --out-name dense_failures_p0.3_0.5

In the sensed world every planner avoids the OctoMap built from the camera's cloud; the evaluate stage then checks
each returned raw path against the exact obstacles (``dense_free``). This script takes every run whose path fails
that check and asks where it cut the true geometry:

* it re-densifies the raw path (``--spacing``, the stage's 5 mm) and keeps the tool positions inside an obstacle
  (``scene_distance < tool_radius``);
* for each, the penetrated patch is the true surface within the tool radius (surface samples every ~``--sample``
  m, 1 cm, area-weighted on the scene's obstacle meshes, fixed seed);
* a surface sample counts as **seen** when a point of the scene's sensed cloud (``cloud.ply``: what the octree was
  built from) lies within ``--seen-radius`` m of it (default: the octree resolution);
* a run's cause is ``unseen_surface`` when less than half of all its penetrated patch samples were seen (the
  planner crossed a face the camera never saw: an obstacle's far side, or a part hidden behind another obstacle
  or the arm), else ``seen_surface`` (it grazed a mapped face: the map's resolution and noise, what a safety
  margin covers).

Writes ``reports/<out-name>.json`` (per family and planner: paths checked, failures, by cause, median and max
penetration depth; every failing run) and ``reports/<out-name>.md`` (the table), and
``reports/figures/<out-name>.png`` (penetration depth per cause). Nothing is asserted: it is a measurement of the
sensed world, run after the stage.
"""

from __future__ import annotations

import argparse
import io
import json
import shlex
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from brrt.atomic import atomic_write_bytes, atomic_write_text  # noqa: E402
from brrt.errors import BrrtInputError  # noqa: E402
from brrt.geometry.meshing import scene_meshes  # noqa: E402
from brrt.geometry.scene_io import load_scene, read_point_cloud  # noqa: E402
from brrt.manifest import read_manifest  # noqa: E402
from brrt.planning.distance import scene_distance  # noqa: E402
from brrt.planning.rrt_star import densify  # noqa: E402

PLANNER_ORDER = ["rrt_star", "b_rrt_star_learned", "b_rrt_star_oracle", "b_rrt_star_random", "ompl_rrt_star",
                 "ompl_rrt_connect"]  # fmt: skip


def surface_samples(scene: Any, spacing: float, rng: np.random.Generator) -> np.ndarray:
    """Points on the scene's obstacle surfaces, about one per ``spacing``² of area (area-weighted on the meshes)."""
    out = []
    for _, V, F in scene_meshes(scene, resolution=48):
        T = V[F]  # (m, 3, 3)
        area = 0.5 * np.linalg.norm(np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0]), axis=1)
        n = max(1, int(np.ceil(area.sum() / spacing**2)))
        tri = rng.choice(len(F), size=n, p=area / area.sum())
        u, v = rng.random(n), rng.random(n)
        flip = u + v > 1
        u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
        t = T[tri]
        out.append(t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0]))
    return np.concatenate(out) if out else np.zeros((0, 3))


class SceneCache:
    def __init__(self, synth: Path, sample: float, seen_radius: float, box: Any = None) -> None:
        from scipy.spatial import cKDTree

        self._kd = cKDTree
        self.box = None if box is None else (np.asarray(box[0], float) - 0.1, np.asarray(box[1], float) + 0.1)
        self.synth, self.sample, self.seen_radius = synth, sample, seen_radius
        self._c: dict[str, Any] = {}

    def get(self, name: str) -> tuple[Any, Any, np.ndarray, np.ndarray]:
        if name not in self._c:
            d = self.synth / "scenes" / name
            scene = load_scene(d / "scene.json")
            cloud, _ = read_point_cloud(d / "cloud.ply")
            S = surface_samples(scene, self.sample, np.random.default_rng(0))
            if self.box is not None:  # the sensor's crop box (the floor is large; nothing outside is ever seen)
                S = S[np.all((S >= self.box[0]) & (S <= self.box[1]), axis=1)]
            seen = self._kd(cloud).query(S, distance_upper_bound=self.seen_radius)[0] <= self.seen_radius
            self._c = {name: (scene, self._kd(S), S, seen)}  # one scene at a time (runs are grouped by problem)
        return self._c[name]


def classify(row: dict[str, Any], cache: SceneCache, spacing: float, tool_radius: Any = None) -> dict[str, Any]:
    """One failing run; the tool radius is the scene's, else the run's, else ``tool_radius`` (synth_scenes'
    manifest)."""
    scene, kd, S, seen = cache.get(row["scene"])
    r = scene.metadata.get("tool_radius", row.get("tool_radius", tool_radius))
    if r is None:
        raise BrrtInputError(f"scene {row['scene']}: no tool radius in its scene.json, its run or the synth "
                             "manifest (robot.tool_radius)")  # fmt: skip
    r = float(r)
    X = densify(np.asarray(row["path"], dtype=np.float64).reshape(-1, 3), spacing)
    c = scene_distance(X, scene) - r
    bad = X[c < 0]
    idx = sorted({i for lst in kd.query_ball_point(bad, r) for i in lst}) if len(bad) else []
    frac = float(seen[idx].mean()) if idx else float("nan")
    return {
        "family": row["family"], "problem": row["problem"], "planner": row["planner"], "seed": row["seed"],
        "depth_m": float(-c.min()), "n_inside": int(len(bad)), "patch_samples": len(idx),
        "seen_fraction": frac, "cause": "seen_surface" if frac >= 0.5 else "unseen_surface",
        "worst_z": float(X[int(np.argmin(c))][2]),
    }  # fmt: skip


def summarise(rows: list[dict[str, Any]], failures: list[dict[str, Any]]) -> dict[str, Any]:
    checked: dict[tuple[str, str], int] = defaultdict(int)
    for r in rows:
        checked[(r["family"], r["planner"])] += 1
        checked[("overall", r["planner"])] += 1
    groups: dict[tuple[str, str], list[dict[str, Any]]] = defaultdict(list)
    for f in failures:
        groups[(f["family"], f["planner"])].append(f)
        groups[("overall", f["planner"])].append(f)
    out: dict[str, Any] = {}
    fams = sorted({f for f, _ in checked if f != "overall"}) + ["overall"]
    for (fam, pl), n in sorted(checked.items(), key=lambda kv: (fams.index(kv[0][0]), kv[0][1])):
        g = groups.get((fam, pl), [])
        depths = {c: [f["depth_m"] for f in g if f["cause"] == c] for c in ("unseen_surface", "seen_surface")}
        out.setdefault(fam, {})[pl] = {
            "paths": n, "failed": len(g),
            **{c: len(v) for c, v in depths.items()},
            **{f"{c}_median_depth_m": (float(np.median(v)) if v else None) for c, v in depths.items()},
            "max_depth_m": max((f["depth_m"] for f in g), default=None),
        }  # fmt: skip
    return out


def _md(summary: dict[str, Any], meta: dict[str, Any]) -> str:
    lines = [
        "# Dense-check failures of the evaluated paths, by cause",
        "",
        f"Runs: `{meta['runs']}`; scenes: `{meta['synth']}`. A failing path's penetrated true surface counts as "
        f"seen when a cloud point lies within {meta['seen_radius']:g} m of it; the run is `unseen_surface` when less "
        "than half of it was seen. Depth: how far the tool sphere reaches inside the true obstacle (m; the tool radius "
        "minus the signed distance of its centre, unsigned for mesh obstacles, so at most the radius there). Command: "
        f"`{meta['command']}`.",
        "",
        "| family | planner | paths | failed | unseen surface | seen surface | median depth unseen / seen (m) "
        "| max depth (m) |",
        "|---|---|---:|---:|---:|---:|---:|---:|",
    ]
    fmt = lambda v: "–" if v is None else f"{v:.3f}"  # noqa: E731
    for fam, per in summary.items():
        for pl in sorted(per, key=lambda p: PLANNER_ORDER.index(p) if p in PLANNER_ORDER else 99):
            s = per[pl]
            lines.append(
                f"| {fam} | {pl} | {s['paths']} | {s['failed']} | {s['unseen_surface']} | {s['seen_surface']} | "
                f"{fmt(s['unseen_surface_median_depth_m'])} / {fmt(s['seen_surface_median_depth_m'])} | "
                f"{fmt(s['max_depth_m'])} |"
            )
    return "\n".join(lines) + "\n"


def _figure(failures: list[dict[str, Any]], path: Path, n_checked: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 3.6))
    if not failures:  # a figure all the same, so that an older one with failures does not stay behind
        ax.text(0.5, 0.5, f"every one of the {n_checked} checked paths passes", ha="center", va="center",
                transform=ax.transAxes, fontsize=12)  # fmt: skip
        ax.set_yticks([])
    bins = np.linspace(0, max([f["depth_m"] for f in failures] + [0.01]), 30)
    for cause, colour in (("unseen_surface", "tab:red"), ("seen_surface", "tab:blue")):
        d = [f["depth_m"] for f in failures if f["cause"] == cause]
        ax.hist(d, bins=bins, alpha=0.6, color=colour, label=f"{cause.replace('_', ' ')} ({len(d)})")
    ax.set_xlabel("penetration of the true obstacle (m)")
    ax.set_ylabel("failing paths")
    ax.set_title("Evaluated paths failing the dense check")
    if failures:
        ax.legend()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(path, buf.getvalue())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=Path, default=ROOT / "data/evaluate/runs.jsonl",
                    help="evaluate's runs table (default: %(default)s)")
    ap.add_argument("--synth", type=Path, default=ROOT / "data/synth_scenes",
                    help="synth_scenes' output folder, for the true scenes (default: %(default)s)")
    ap.add_argument("--out-name", default="dense_failures",
                    help="reports/NAME.{json,md} and reports/figures/NAME.png (an absolute path: PATH.{json,md,png})")
    ap.add_argument("--spacing", type=float, default=0.005, help="dense re-check spacing along the path, m")
    ap.add_argument("--sample", type=float, default=0.01, help="true-surface sample spacing, m")
    ap.add_argument("--seen-radius", type=float, default=None, help="m; default: the octree resolution")
    a = ap.parse_args(argv)
    for name, v in (("--spacing", a.spacing), ("--sample", a.sample), ("--seen-radius", a.seen_radius)):
        if v is not None and not (np.isfinite(v) and v > 0):
            ap.error(f"{name} must be a positive number of metres, got {v}")
    if not a.runs.is_file():
        raise BrrtInputError(f"{a.runs}: not found; run `dvc repro evaluate` first")
    manifest = read_manifest(a.synth)
    if a.seen_radius is None and "octree_resolution" not in manifest:
        raise BrrtInputError(f"{a.synth / 'manifest.json'}: no octree_resolution (an older synth_scenes): give "
                             "--seen-radius, or run `dvc repro synth_scenes`")  # fmt: skip
    seen_radius = float(a.seen_radius if a.seen_radius is not None else manifest["octree_resolution"])
    rows = [json.loads(line) for line in a.runs.read_text().splitlines() if line.strip()]
    checked = [r for r in rows if r.get("valid") and r.get("solved") and r.get("dense_free") is not None]
    failing = sorted((r for r in checked if not r["dense_free"]), key=lambda r: (r["scene"], r["problem"]))
    if any(not r.get("path") for r in failing):
        raise BrrtInputError(f"{a.runs}: failing runs without a 'path' (written by an older evaluate stage?)")
    g = manifest.get("grid")  # the 32³ grid box: the sensing chain's crop
    box = None if not g else (np.asarray(g["origin"], float),
                              np.asarray(g["origin"], float) + np.asarray(g["shape"], float) * float(g["voxel_size"]))
    cache = SceneCache(a.synth, a.sample, seen_radius, box)
    from brrt.progress import progress_bar

    failures = []
    with progress_bar(len(failing), "failing paths", "path") as bar:
        for r in failing:
            failures.append(classify(r, cache, a.spacing, manifest.get("robot", {}).get("tool_radius")))
            bar.update(1)
    summary = summarise(checked, failures)
    args_s = shlex.join(sys.argv[1:] if argv is None else argv)
    rel = lambda p: str(p.relative_to(ROOT) if p.is_relative_to(ROOT) else p)  # noqa: E731
    meta = {"runs": rel(a.runs), "synth": rel(a.synth), "seen_radius": seen_radius, "spacing": a.spacing,
            "sample": a.sample, "command": f".venv/bin/python benchmarks/dense_failures.py {args_s}".strip()}
    reports = ROOT / "reports"
    md = _md(summary, meta)
    atomic_write_text(reports / f"{a.out_name}.json", json.dumps({"meta": meta, "summary": summary,
                                                                "failures": failures}, indent=1, sort_keys=True) + "\n")
    atomic_write_text(reports / f"{a.out_name}.md", md)
    _figure(failures, reports / "figures" / f"{a.out_name}.png", len(checked))
    print(md)
    return 0


if __name__ == "__main__":
    import _portable  # the stages' AVX2 kernels: the committed draw's figures on every machine

    _portable.ensure()
    with _portable.one_line_errors():
        raise SystemExit(main())
