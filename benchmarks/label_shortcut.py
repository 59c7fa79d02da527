"""Would less noisy labels help the fine-tune? Labels from shortcut expert paths against the stage's raw-path labels.

    .venv/bin/python benchmarks/label_shortcut.py [--workers 2] [--seeds 1] [--head dense|heatmap|geodesic]

For every training problem this replans the ``label_expert`` stage's expert runs (the same settings, seeds and
reach map, so the raw-path labels come out as the stage's: checked against ``data/labels/train``), and labels each
run twice by the stage's rules (clearance profile, three separated low-clearance points, the medoid run):

* ``raw``: the run's first feasible path, as the stage does;
* ``shortcut``: the same path shortcut (:func:`brrt.planning.smoothing.shortcut`, 100 tries), then twice densified
  to 3 cm and shortcut again (300 tries each): close to the shortest path along the run's route, whose
  lowest-clearance points are where that route grazes the obstacles rather than where the random tree wandered.

It reports, for both label sets, the label noise as ``benchmarks/label_noise.py`` measures it (the medoid of runs
``0 .. R/2 - 1`` against the medoid of runs ``R/2 .. R - 1``, matched distance) and the fine-tune of the stage's
settings (``conf/finetune/default.yaml``, frozen features, no ablations, the stage's split) on each: test error,
the ``segment_even`` baseline on the same labels, their ratio. ``--head heatmap`` / ``geodesic`` fits the stage's
conf group of that name instead (``-S finetune=geodesic``: the heatmap head with the geodesic fields) and writes
``reports/label_shortcut_<head>.{json,md}``. Per-problem results are cached in
``data/benchmarks/label_shortcut/train.jsonl`` (an interrupted run resumes). About 20 min for the labels on 2
cores, then 2-4 min per fit. Writes ``reports/label_shortcut.{json,md}``; nothing is asserted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))  # _portable

import _portable  # noqa: E402

from brrt.atomic import atomic_write_text  # noqa: E402

KINDS = ("raw", "shortcut")
_CACHE: dict[str, Any] = {}  # per worker process: the reach map and the last scenes


def _medoid_labels(runs: list[dict], k: int, min_sep: float) -> list | None:
    """The stage's labels from these solved runs (the medoid run's, ``combine_runs``); None without runs."""
    from brrt.labelling.bottlenecks import combine_runs

    if not runs:
        return None
    return np.asarray(combine_runs(runs, "medoid", k, radius=0.05, min_separation=min_sep)[1]).tolist()


def shortcut_path(path: np.ndarray, checker: Any, rng: np.random.Generator) -> np.ndarray:
    """Shortcut, then twice densify to 3 cm and shortcut again (the waypoints can then slide along the route)."""
    from brrt.planning.rrt_star import densify
    from brrt.planning.smoothing import shortcut

    q = shortcut(path, checker, rng, 100)
    for _ in range(2):
        q = shortcut(densify(q, 0.03), checker, rng, 300)
    return q


def grid_octree(grid: np.ndarray, origin: Any, voxel_size: float, sub: int = 3) -> Any:
    """A ``coal.OcTree`` occupied exactly where the voxel grid is (values above 0; unknown space, 0, and free space
    stay free): each occupied voxel becomes ``sub``³ leaves of side ``voxel_size / sub``. The leaves tile the voxels
    only where the grid's origin lies on the leaf lattice (multiples of the leaf side; the stage's grid with
    ``sub=3``: 2 cm leaves); anything else raises."""
    import coal

    leaf = float(voxel_size) / int(sub)
    o = np.asarray(origin, dtype=np.float64).reshape(3)
    if np.max(np.abs(o / leaf - np.round(o / leaf))) > 1e-6:
        raise ValueError(f"grid_octree: the origin {o.tolist()} is not on the {leaf:g} m leaf lattice")
    idx = np.argwhere(np.asarray(grid) > 0)
    offs = (np.stack(np.meshgrid(*[np.arange(sub)] * 3, indexing="ij"), -1).reshape(-1, 3) + 0.5) * leaf
    pts = (o + idx[:, None, :] * float(voxel_size) + offs[None]).reshape(-1, 3)
    return coal.makeOctree(np.ascontiguousarray(pts, dtype=np.float64), leaf)


def label_runs(job: dict) -> dict:
    """One problem: every expert run's labels of its raw and of its shortcut path, and each kind's medoid labels.

    ``job["world"]`` ``"sensed"`` plans and labels against the scene's sensed OctoMap (``octree.bt`` beside
    ``scene_path``) instead of its exact geometry (``"geometry"``, the default, the stage's); ``"grid"`` against
    the network's own input, the scene's sensed 32³ grid (``grid.npy`` beside it; :func:`grid_octree`: its occupied
    voxels, unknown space free, as the geodesic fields see it)."""
    from brrt.geometry.scene_io import load_scene
    from brrt.labelling.bottlenecks import ExpertSettings, clearance_profile, problem_rng, select_bottleneck_indices
    from brrt.planning.collision import OctreeChecker, SceneChecker
    from brrt.planning.problem import PlanningProblem, as_point
    from brrt.planning.rrt_star import solve
    from brrt.planning.samplers import GoalBiasedSampler
    from brrt.reachability.reach_map import load_reach_map

    p, le = job["problem"], job["label_expert"]
    if "reach" not in _CACHE:
        _CACHE["reach"] = load_reach_map(job["reach_map"])
    domain = _CACHE["reach"]
    world = job.get("world", "geometry")  # sensed: the scene's OctoMap, grid: its 32³ grid (label_sensed.py)
    if world not in ("geometry", "sensed", "grid"):
        raise ValueError(f"label_runs: world must be geometry, sensed or grid, not {world!r}")
    key = world + ":" + p["scene"]
    if key not in _CACHE:
        if len(_CACHE) > 16:
            _CACHE.clear()
            _CACHE["reach"] = domain
        here = Path(job["scene_path"]).parent
        if world == "sensed":
            from brrt.geometry.octree import fcl_octree

            _CACHE[key] = fcl_octree((here / "octree.bt").read_bytes())
        elif world == "grid":
            from brrt.manifest import read_scene_grid

            grid, spec = read_scene_grid(here)  # checked: a bad grid.json or grid.npy names its file
            _CACHE[key] = grid_octree(grid, spec.origin, float(spec.voxel_size))
        else:
            _CACHE[key] = load_scene(job["scene_path"])
    st = ExpertSettings(step=le["step"], max_iterations=le["max_iterations"], time_limit_s=le["time_limit_s"],
                        p_goal=le["p_goal"], n_labels=le["n_labels"], min_separation=le["min_separation"],
                        clearance_spacing=le["clearance_spacing"])  # fmt: skip
    start, goal = as_point(p["start"], "problem start"), as_point(p["goal"], "problem goal")
    checker = (SceneChecker if world == "geometry" else OctreeChecker)(_CACHE[key], float(job["tool_radius"]))
    t0 = time.perf_counter()
    kinds = tuple(job.get("kinds", KINDS))
    runs: dict[str, list[dict]] = {k: [] for k in kinds}
    # the stage's generators (label_problem: problem_rng(seed, id).spawn(runs)), so with the stage's seed (the
    # default) the raw runs are the stage's; job["seed"] gives other, independent runs of the same expert
    seed = int(job.get("seed", le["seed"]))
    for r, run_rng in enumerate(problem_rng(seed, str(p["id"])).spawn(int(le["runs_per_problem"]))):
        res = solve(PlanningProblem(start, goal, domain), checker, GoalBiasedSampler(domain, goal, p_goal=st.p_goal),
                    st.planner(), run_rng, clearance_spacing=st.clearance_spacing)  # fmt: skip
        if not res.solved:
            continue
        paths = {"raw": res.waypoints}
        if "shortcut" in kinds:
            paths["shortcut"] = shortcut_path(res.waypoints, checker, np.random.default_rng([r, 1]))
        for kind, path in paths.items():
            pts, s, c = clearance_profile(path, checker, st.clearance_spacing)
            sel = select_bottleneck_indices(s, c, st.n_labels, st.min_separation)
            runs[kind].append({"run": r, "labels": pts[sel].tolist(), "clearance": c[sel].tolist(),
                               "s": s[sel].tolist(), "path_length": float(s[-1])})  # fmt: skip
    out: dict[str, Any] = {"id": p["id"], "runs": runs, "time_s": time.perf_counter() - t0}
    for kind in kinds:
        out[kind] = _medoid_labels(runs[kind], st.n_labels, st.min_separation)
    return out


def _label_all(problems: list[dict], params: dict, data: Path, cache: Path, workers: int,
               extra: dict | None = None, desc: str = "label_shortcut") -> dict[str, dict]:  # fmt: skip
    """``label_runs`` on every problem not yet in ``cache`` (a JSON-lines file, appended as results come), in
    ``workers`` processes; ``extra`` is merged into every job (``seed``, ``kinds``). Returns id -> record."""
    from brrt.parallel import process_pool
    from brrt.progress import progress_bar

    done: dict[str, dict] = {}
    if cache.is_file():
        for line in cache.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                done[r["id"]] = r
    todo = [{"problem": p, "label_expert": params["label_expert"], "tool_radius": params["robot"]["tool_radius"],
             "scene_path": str(data / "synth_scenes" / "scenes" / p["scene"] / "scene.json"),
             "reach_map": str(data / "reachability" / "reach_map.npz"), **(extra or {})}
            for p in problems if p["id"] not in done]  # fmt: skip
    cache.parent.mkdir(parents=True, exist_ok=True)
    with cache.open("a") as f, progress_bar(len(todo), desc, "problem") as bar:
        with process_pool(workers) as pool:
            for r in pool.map(label_runs, todo, chunksize=4):
                f.write(json.dumps(r) + "\n")
                f.flush()
                done[r["id"]] = r
                bar.update(1)
    return done


def _half_noise(rec: dict[str, dict], ids: list[str], kind: str, R: int, k: int, min_sep: float
                ) -> tuple[float, int]:  # fmt: skip
    """Mean matched distance between the medoid labels of runs 0 .. R/2 - 1 and of runs R/2 .. R - 1."""
    from brrt.learning.metrics import matched_error

    h, A, B = R // 2, [], []
    for pid in ids:
        runs = rec[pid]["runs"][kind]
        a = _medoid_labels([r for r in runs if r["run"] < h], k, min_sep)
        b = _medoid_labels([r for r in runs if r["run"] >= h], k, min_sep)
        if a is not None and b is not None:
            A.append(a)
            B.append(b)
    return float(matched_error(np.asarray(A), np.asarray(B)).mean()), len(A)


def main(argv: list[str] | None = None) -> int:
    from brrt.labelling.dataset import load_label_dataset
    from brrt.learning.checkpoint import load_checkpoint
    from brrt.learning.finetune import _baselines, _train_one, scene_split

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data", help="the pipeline's data folder (default data/)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports",
                    help="folder for the report (default reports/, where the committed one is replaced)")
    ap.add_argument("--workers", type=_portable.at_least(1), default=2, help="labelling processes (default 2)")
    ap.add_argument("--seeds", type=_portable.at_least(1), default=1,
                    help="fits per label set (initialization seeds; default 1)")
    ap.add_argument("--head", choices=("dense", "heatmap", "geodesic"), default="dense",
                    help="the fine-tune: the stage's default (dense) or the conf group finetune=heatmap / geodesic")
    a = ap.parse_args(argv)
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    ds = load_label_dataset(a.data / "labels" / "train")
    ids = [str(x) for x in ds.problem_ids]
    by_id = _portable.problems_by_id(a.data, ids)
    t0 = time.perf_counter()
    rec = _label_all([by_id[i] for i in ids], params, a.data, a.data / "benchmarks" / "label_shortcut" / "train.jsonl",
                     a.workers)  # fmt: skip
    label_s = time.perf_counter() - t0
    stage = ds.labels_m()
    raw = np.stack([np.asarray(rec[i]["raw"]) for i in ids])
    dev = float(np.abs(raw - stage).max())  # float32 storage in the dataset: ~1e-7 m
    if dev > 1e-5:
        raise SystemExit(f"the replanned raw labels differ from data/labels/train by up to {dev:.3g} m: "
                         "re-run `dvc repro label_expert` (or the params changed since)")  # fmt: skip
    ok = np.array([rec[i]["shortcut"] is not None for i in ids])
    from finetune_reverse import settings  # conf/ composed as the stage's params are (`-S finetune=<head>`)

    s = settings(a.head)
    tool_radius = float(params["robot"]["tool_radius"])
    split = scene_split(ds, s.test_fraction, s.val_fraction, s.seed)
    voxnet, _, _ = load_checkpoint(a.data / "pretrain" / "voxnet.pt")
    R, min_sep = int(params["label_expert"]["runs_per_problem"]), float(params["label_expert"]["min_separation"])
    rows = []
    for kind in KINDS:
        T = ds.targets.copy()
        for j, pid in enumerate(ids):
            if ok[j]:
                T[j] = ds.normalize(np.asarray(rec[pid][kind])).reshape(-1)
        dk = dataclasses.replace(ds, targets=T.astype(ds.targets.dtype))
        seg = _baselines(dk, split.train, split.test)["segment_even"]
        noise, n_noise = _half_noise(rec, ids, kind, R, ds.n_labels, min_sep)
        errs, t1 = [], time.perf_counter()
        for k in range(a.seeds):
            _, h = _train_one("frozen", dk, voxnet, dataclasses.replace(s, seed=s.seed + k), split, s.epochs,
                              s.patience, progress=False, tool_radius=tool_radius)  # fmt: skip
            errs.append(float(h["test_error_m"]))
        row = {"labels": kind, "half_to_half_m": noise, "noise_problems": n_noise, "segment_even_m": seg,
               "test_errors_m": errs, "test_error_m": float(np.mean(errs)), "ratio": float(np.mean(errs) / seg),
               "fit_time_s": time.perf_counter() - t1}  # fmt: skip
        rows.append(row)
        print(f"{kind:8s} half-to-half {noise:.3f} m  segment_even {seg:.4f} m  test {row['test_error_m']:.4f} m  "
              f"ratio {row['ratio']:.3f}", flush=True)  # fmt: skip
    out = {"head": a.head, "n_problems": len(ids), "n_shortcut_labelled": int(ok.sum()), "runs_per_problem": R,
           "seeds": a.seeds,
           "n_train": int(len(split.train)), "n_val": int(len(split.val)), "n_test": int(len(split.test)),
           "raw_vs_stage_max_m": dev, "label_time_s": label_s, "labels_settings_key": ds.meta.get("settings_key"),
           "rows": rows}  # fmt: skip
    a.out.mkdir(parents=True, exist_ok=True)
    stem = "label_shortcut" if a.head == "dense" else f"label_shortcut_{a.head}"
    atomic_write_text(a.out / f"{stem}.json", json.dumps(out, indent=2, sort_keys=True) + "\n")
    lines = [
        f"# Labels from shortcut expert paths ({len(ids)} training problems, {R} expert runs each)", "",
        f"Written by `benchmarks/label_shortcut.py --seeds {a.seeds}"
        + (f" --head {a.head}" if a.head != "dense" else "") + "`. The same expert runs labelled on their raw "
        "first path (the stage's labels, reproduced to "
        f"{dev:.1g} m) and on that path shortcut. Label noise: medoid of runs 0-{R // 2 - 1} against medoid of runs "
        f"{R // 2}-{R - 1}, matched distance. Fine-tune: the stage's settings"
        + ("" if a.head == "dense" else f" with the conf group `finetune={a.head}`")
        + ", frozen features, the stage's split "
        f"({out['n_train']} / {out['n_val']} / {out['n_test']}), the mean of {a.seeds} fit(s) "
        "(seeds of the new layers), "
        "their range in brackets; the baseline is scored on the same labels. `floor`: half the label noise over the "
        "baseline, the least test ratio any predictor could reach on labels that noisy (see `label_noise.md`).", "",
        "| labels | label noise, half to half (m) | segment_even (m) | floor | fine-tuned test error (m) | ratio |",
        "|---|---|---|---|---|---|",
    ]  # fmt: skip
    for r in rows:
        lines.append(f"| {r['labels']} | {r['half_to_half_m']:.3f} | {r['segment_even_m']:.4f} | "
                     f"{r['half_to_half_m'] / 2 / r['segment_even_m']:.2f} | {r['test_error_m']:.4f} "
                     f"[{min(r['test_errors_m']):.4f}, {max(r['test_errors_m']):.4f}] | "
                     f"{r['ratio']:.3f} |")  # fmt: skip
    atomic_write_text(a.out / f"{stem}.md", "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    import _portable  # the stages' AVX2 kernels: the committed draw's figures on every machine

    _portable.ensure()
    with _portable.one_line_errors():
        raise SystemExit(main())
