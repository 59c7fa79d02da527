"""What predicts the expert's labels? The expert planned again, a shortest path through the grid, the network.

    .venv/bin/python benchmarks/label_predictors.py [--workers 2] [--seed 1000]   # after `dvc repro finetune`

``finetune`` is asked for a test error of at most half the best baseline's (``segment_even``). This benchmark
puts that target next to predictors that need no learning, all scored like the stage scores its network (the
order-free matched error against the stage's labels, :func:`brrt.learning.metrics.matched_error`, over
``segment_even``'s error on the same problems), by scene family:

* **expert rerun, n runs**: every problem planned again R times (``runs_per_problem``) by the stage's own expert
  with independent seeds (:func:`label_shortcut.label_runs`: the stage's settings, reach map and rules); the
  prediction is the medoid labels of the first n new runs (n = 1, 2, 4, ... R). With n = R the rerun draws a
  label from the same distribution as the stage's, so half its error is a lower bound for any predictor made
  from the problem alone (the matched distance is a metric; ``label_noise.py`` gives the argument);
* **shortest path, sensed grid**: the network's own input, the sensed 32³ grid (6 cm; occupied where the value
  is above 0, unknown counted free), obstacles grown by the tool radius (distance transform), the shortest
  26-connected voxel path from start to goal (each joined to its nearest free voxel), labelled by the stage's rules
  with the grid's own clearance (distance transform, trilinear, minus the tool radius);
* **shortest path, exact geometry**: the same on a finer grid (``--exact-res``, default 3 cm) whose free voxels
  are those whose centre's tool sphere clears the scene's exact obstacles (:class:`SceneChecker`), labelled with
  the exact clearance profile: what a planner that knew the scene and took the shortest route would label;
* **fine-tuned network**: ``data/finetune/model.pt`` on the same problems.

The rerun runs on the whole training pool; the grid paths and the network on the fine-tune's test split
(``conf/finetune/default.yaml``'s split; ``--pool`` also runs the grid paths on the pool, 25 min more). Rerun
runs are cached in ``data/benchmarks/label_predictors/rerun_seed<seed>.jsonl`` (an interrupted run resumes).
About 10-15 min on 2 cores from nothing, 3 min with the cache. Writes ``reports/label_predictors.{json,md}`` and
``reports/figures/label_predictors.png``; nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import _portable  # noqa: E402
from brrt.atomic import atomic_write_text  # noqa: E402
from brrt.learning.geodesic import nearest_free, voxel_graph  # noqa: E402
from brrt.parallel import process_pool  # noqa: E402
from label_shortcut import _label_all, _medoid_labels  # noqa: E402

# ------------------------------------------------------------------------------------------- grid shortest paths
def shortest_path(free: np.ndarray, graph: Any, origin: np.ndarray, voxel: float, start: np.ndarray,
                  goal: np.ndarray) -> tuple[np.ndarray, bool]:  # fmt: skip
    """Polyline start -> voxel centres -> goal along the shortest free path (start and goal joined to their
    nearest free voxels); ``(segment start-goal, False)`` when no free path joins them."""
    from scipy.sparse.csgraph import dijkstra

    if not free.any():
        return np.stack([start, goal]), False
    s, g = nearest_free(free, origin, voxel, (start, goal))
    dist, pred = dijkstra(graph, indices=s, return_predecessors=True)
    if not np.isfinite(dist[g]):
        return np.stack([start, goal]), False
    path = [g]
    while path[-1] != s:
        path.append(int(pred[path[-1]]))
    cells = np.array(np.unravel_index(path[::-1], free.shape)).T
    return np.vstack([start, origin + (cells + 0.5) * voxel, goal]), True


class GridClearance:
    """``clearances(points)``: the sensed grid's distance to its nearest occupied voxel (trilinear) minus the tool
    radius, the grid's own idea of clearance (for :func:`brrt.labelling.bottlenecks.clearance_profile`)."""

    def __init__(self, edt: np.ndarray, origin: np.ndarray, voxel: float, tool_radius: float) -> None:
        self.edt, self.origin, self.voxel, self.r = edt, origin, voxel, tool_radius

    def clearances(self, points: np.ndarray) -> np.ndarray:
        from scipy import ndimage

        c = ((np.asarray(points) - self.origin) / self.voxel - 0.5).T
        return ndimage.map_coordinates(self.edt, c, order=1, mode="nearest") - self.r


def _label_path(path: np.ndarray, checker: Any, le: dict) -> np.ndarray:
    from brrt.labelling.bottlenecks import clearance_profile, select_bottleneck_indices

    pts, s, c = clearance_profile(path, checker, float(le["clearance_spacing"]))
    return pts[select_bottleneck_indices(s, c, int(le["n_labels"]), float(le["min_separation"]))]


def sensed_paths(ds: Any, idx: np.ndarray, tool_radius: float, le: dict) -> tuple[dict[int, np.ndarray], int]:
    """Shortest-path labels on the sensed grids for problems ``idx``; and how many had no free path."""
    from scipy import ndimage

    g = ds.meta["grid"]
    origin, voxel = np.asarray(g["origin"], dtype=np.float64), float(g["voxel_size"])
    sg = ds.starts_goals_m()
    out, missing, cache = {}, 0, {}
    for i in idx:
        gi = int(ds.grid_index[i])
        if gi not in cache:
            edt = ndimage.distance_transform_edt(ds.grids[gi] <= 0) * voxel
            free = edt > tool_radius
            cache = {gi: (free, voxel_graph(free, voxel), GridClearance(edt, origin, voxel, tool_radius))}
        free, graph, clear = cache[gi]
        path, ok = shortest_path(free, graph, origin, voxel, sg[i, 0], sg[i, 1])
        missing += not ok
        out[int(i)] = _label_path(path, clear, le)
    return out, missing


def exact_scene_job(job: dict) -> dict:
    """One scene's problems: shortest paths on a ``res`` grid of exact free space, labelled by exact clearance."""
    from brrt.geometry.scene_io import load_scene
    from brrt.planning.collision import SceneChecker

    checker = SceneChecker(load_scene(job["scene_path"]), float(job["tool_radius"]))
    lo, hi, res = np.asarray(job["lo"]), np.asarray(job["hi"]), float(job["res"])
    shape = tuple(int(v) for v in np.round((hi - lo) / res))
    cells = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).reshape(-1, 3)
    # Voxel centres sit on round coordinates, where python-fcl's signed distance aborted the process (a sphere
    # touching a cylinder's side) before SceneChecker.clearances guarded those queries (5d7fd97); the 0.1 mm shift
    # stays so that the committed report is what this code computes.
    centres = lo + 1e-4 + (cells + 0.5) * res
    free = (checker.clearances(centres) > 0).reshape(shape)
    graph = voxel_graph(free, res)
    out, missing = {}, 0
    for i, s, g in job["problems"]:
        path, ok = shortest_path(free, graph, lo + 1e-4, res, np.asarray(s), np.asarray(g))
        missing += not ok
        out[int(i)] = _label_path(path, checker, job["label_expert"]).tolist()
    return {"labels": out, "missing": missing}


def exact_paths(ds: Any, idx: np.ndarray, scene_of: dict[str, str], data: Path, params: dict, res: float,
                workers: int) -> tuple[dict[int, np.ndarray], int]:  # fmt: skip
    from brrt.progress import progress_bar

    g = ds.meta["grid"]
    lo = np.asarray(g["origin"], dtype=np.float64)
    hi = lo + np.asarray(g["shape"]) * float(g["voxel_size"])
    sg = ds.starts_goals_m()
    by_scene: dict[str, list] = {}
    for i in idx:
        by_scene.setdefault(scene_of[str(ds.problem_ids[i])], []).append((int(i), sg[i, 0].tolist(), sg[i, 1].tolist()))
    jobs = [{"scene_path": str(data / "synth_scenes" / "scenes" / sc / "scene.json"), "problems": probs,
             "tool_radius": params["robot"]["tool_radius"], "lo": lo.tolist(), "hi": hi.tolist(), "res": res,
             "label_expert": params["label_expert"]} for sc, probs in by_scene.items()]  # fmt: skip
    out, missing = {}, 0
    with process_pool(workers) as pool, \
            progress_bar(len(jobs), "exact shortest paths", "scene") as bar:  # fmt: skip
        for r in pool.map(exact_scene_job, jobs):
            out.update({int(i): np.asarray(v) for i, v in r["labels"].items()})
            missing += r["missing"]
            bar.update(1)
    return out, missing


# -------------------------------------------------------------------------------------------------- scoring
def run_counts(runs: int) -> list[int]:
    """1, 2, 4, ... up to and with ``runs``: the numbers of runs whose medoid labels are scored."""
    return sorted({min(2**j, runs) for j in range(runs.bit_length() + 1)})


def medoid_predictions(rec: dict, ids: list[str], idx: np.ndarray, n: int, k: int, min_sep: float) -> dict:
    """Problem index -> the medoid labels ``(k, 3)`` of the first ``n`` solved runs of ``rec`` (id -> the record of
    ``label_shortcut.label_runs``), for the problems ``idx`` of ``ids``; problems none of whose first ``n`` runs
    solved are left out."""
    pred = {}
    for i in idx:
        m = _medoid_labels([r for r in rec[ids[i]]["runs"]["raw"] if r["run"] < n], k, min_sep)
        if m is not None:
            pred[int(i)] = np.asarray(m)
    return pred


def medoid_rows(rec: dict, ids: list[str], idx: np.ndarray, runs: int, k: int, min_sep: float, labels: np.ndarray,
                seg: np.ndarray, families: np.ndarray) -> list[dict]:  # fmt: skip
    """For n in :func:`run_counts` (``runs``): ``{"runs": n, "scores": ...}``, the medoid labels of the first n
    runs (:func:`medoid_predictions`) on ``idx`` scored against ``labels`` (:func:`_scores`)."""
    return [{"runs": n, "scores": _scores(medoid_predictions(rec, ids, idx, n, k, min_sep), labels, seg, idx, families)}
            for n in run_counts(runs)]  # fmt: skip


def _scores(pred: dict[int, np.ndarray], labels: np.ndarray, seg: np.ndarray, idx: np.ndarray,
            families: np.ndarray) -> dict:  # fmt: skip
    """Matched error of the predictions (problem index -> (k, 3)) on ``idx``, and segment_even's on the same;
    overall (``all``) and per family."""
    from brrt.learning.metrics import matched_error

    have = np.array([i for i in idx if int(i) in pred], dtype=int)
    if len(have) == 0:
        return {}
    e = matched_error(np.stack([pred[int(i)] for i in have]), labels[have])
    s = matched_error(seg[have], labels[have])
    fam = families[have]
    out = {}
    for name in ["all", *sorted(set(fam.tolist()))]:
        m = np.ones(len(have), bool) if name == "all" else fam == name
        out[name] = {"n": int(m.sum()), "error_m": float(e[m].mean()), "segment_even_m": float(s[m].mean()),
                     "ratio": float(e[m].mean() / s[m].mean())}  # fmt: skip
    out["all"]["of"] = int(len(idx))
    return out


def _plot(rerun: list[dict], rows: list[dict], families: list[str], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, bx) = plt.subplots(1, 2, figsize=(12, 4.4))
    for where, style in (("pool", "o-"), ("test", "s--")):
        pts = [(r["runs"], r[where]["all"]["ratio"]) for r in rerun if r[where]]
        ax.plot(*zip(*pts), style, label=f"expert rerun ({where})")
    net = next((r for r in rows if r["name"] == "fine-tuned network"), None)
    if net is not None:
        ax.axhline(net["test"]["all"]["ratio"], color="C3", label=f"fine-tuned network, test "
                   f"({net['test']['all']['ratio']:.2f})")  # fmt: skip
    ax.axhline(rerun[-1]["pool"]["all"]["ratio"] / 2, color="grey", ls=":", label="floor (half the full rerun)")
    ax.axhline(0.5, color="k", lw=0.8, label="target (0.5)")
    ax.set_xscale("log", base=2)
    ax.set_xticks([r["runs"] for r in rerun], [str(r["runs"]) for r in rerun])
    ax.set_xlabel("expert runs planned again (their medoid labels)")
    ax.set_ylabel("error / segment_even error")
    ax.set_ylim(0, 1.2)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("The expert as a predictor of its own labels")
    groups = ["all", *families]
    width = 0.8 / len(rows)
    for j, r in enumerate(rows):
        vals = [r["test"].get(f, {}).get("ratio", np.nan) for f in groups]
        bx.bar(np.arange(len(groups)) + (j - (len(rows) - 1) / 2) * width, vals, width, label=r["name"])
    bx.axhline(0.5, color="k", lw=0.8)
    bx.axhline(1.0, color="grey", lw=0.6, ls=":")
    bx.set_xticks(np.arange(len(groups)), [g.replace("_", "\n") for g in groups], fontsize=8)
    bx.set_ylabel("error / segment_even error (test split)")
    bx.legend(fontsize=7)
    bx.set_title("By family, test split")
    fig.tight_layout()
    _portable.save_figure(fig, path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    from brrt.config import from_mapping
    from brrt.labelling.dataset import load_label_dataset
    from brrt.learning.finetune import FinetuneSettings, predict_normalized, scene_split
    from brrt.learning.metrics import even_fractions, segment_baseline
    from brrt.learning.predict import load_predictor

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data", help="the pipeline's data folder (default data/)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports",
                    help="folder for the report (default reports/, where the committed one is replaced)")
    ap.add_argument("--workers", type=_portable.at_least(1), default=2, help="processes (default 2)")
    ap.add_argument("--seed", type=_portable.at_least(0), default=1000,
                    help="seed of the rerun (not the stage's; default 1000)")
    ap.add_argument("--exact-res", type=_portable.positive, default=0.03,
                    help="voxel of the exact-geometry grid (m; 0.03)")
    ap.add_argument("--pool", action="store_true", help="also the grid paths on the whole pool (25 min more)")
    a = ap.parse_args(argv)
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    le, tool_r = params["label_expert"], float(params["robot"]["tool_radius"])
    if a.seed == int(le["seed"]):
        ap.error(f"--seed {a.seed} is label_expert's own seed: those are the stage's runs, not new ones")
    ds = load_label_dataset(a.data / "labels" / "train")
    ids = [str(x) for x in ds.problem_ids]
    model = load_predictor(a.data / "finetune" / "model.pt").model  # before the rerun, which takes minutes
    problems = _portable.problems_by_id(a.data, ids)
    t0 = time.perf_counter()
    rec = _label_all([problems[i] for i in ids], params, a.data,
                     a.data / "benchmarks" / "label_predictors" / f"rerun_seed{a.seed}.jsonl", a.workers,
                     extra={"seed": a.seed, "kinds": ["raw"]}, desc="expert rerun")  # fmt: skip
    R, k = int(le["runs_per_problem"]), ds.n_labels
    labels, families = ds.labels_m(), np.asarray(ds.families).astype(str)
    seg = segment_baseline(ds.starts_goals_m(), even_fractions(k))
    s = from_mapping(FinetuneSettings, yaml.safe_load((ROOT / "conf" / "finetune" / "default.yaml").read_text()),
                     "finetune")  # fmt: skip
    test = scene_split(ds, s.test_fraction, s.val_fraction, s.seed).test
    pool = np.arange(len(ids))
    rerun, rerun_pred = [], {}
    for n in run_counts(R):
        pred = rerun_pred[n] = medoid_predictions(rec, ids, pool, n, k, float(le["min_separation"]))
        rerun.append({"runs": n, "pool": _scores(pred, labels, seg, pool, families),
                      "test": _scores(pred, labels, seg, test, families)})  # fmt: skip
    t_rerun = time.perf_counter() - t0
    grid_idx = pool if a.pool else test
    t1 = time.perf_counter()
    sensed, sensed_missing = sensed_paths(ds, grid_idx, tool_r, le)
    t_sensed = time.perf_counter() - t1
    t1 = time.perf_counter()
    exact, exact_missing = exact_paths(ds, grid_idx, {i: problems[i]["scene"] for i in ids}, a.data, params,
                                       a.exact_res, a.workers)  # fmt: skip
    t_exact = time.perf_counter() - t1
    net = dict(zip(test.tolist(), ds.denormalize(predict_normalized(model, ds, test)).reshape(len(test), k, 3)))
    rows = [
        {"name": "fine-tuned network", "pred": net},
        {"name": "expert rerun, 1 run", "pred": rerun_pred[1]},
        {"name": f"expert rerun, {R} runs", "pred": rerun_pred[R]},
        {"name": "shortest path, sensed grid", "pred": sensed, "no_path": sensed_missing},
        {"name": f"shortest path, exact geometry ({a.exact_res * 100:g} cm)", "pred": exact, "no_path": exact_missing},
    ]
    for r in rows:
        pred = r.pop("pred")
        r["test"] = _scores(pred, labels, seg, test, families)
        r["pool"] = _scores(pred, labels, seg, pool, families) if len(pred) > len(test) else {}
    fams = sorted(set(families.tolist()))
    times = np.array([rec[i].get("time_s", np.nan) for i in ids], dtype=float)
    out = {"seed": a.seed, "stage_seed": int(le["seed"]), "runs_per_problem": R, "n_problems": len(ids),
           "n_test": int(len(test)), "exact_res_m": a.exact_res, "grid_paths_on_pool": a.pool, "rerun": rerun,
           "rows": rows, "floor_pool": rerun[-1]["pool"]["all"]["ratio"] / 2,
           "rerun_plan_time_per_run_s": float(np.nanmean(times) / R),
           "wall_s": {"rerun": t_rerun, "sensed_paths": t_sensed, "exact_paths": t_exact}}  # fmt: skip
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(a.out / "label_predictors.json", json.dumps(out, indent=2, sort_keys=True) + "\n")
    _plot(rerun, rows, fams, a.out / "figures" / "label_predictors.png")
    lines = [
        f"# What predicts the expert's labels ({len(ids)} training problems, test split {len(test)})", "",
        f"Written by `benchmarks/label_predictors.py --seed {a.seed}{' --pool' if a.pool else ''}`. Every error is "
        "the matched error against the stage's labels (`data/labels/train`), every ratio that error over "
        "`segment_even`'s on the same problems; `finetune`'s target is a ratio of at most 0.5. Figure: "
        "`figures/label_predictors.png`.", "",
        f"**The expert planned again** ({R} new runs per problem, seeds from {a.seed}; the medoid labels of the first "
        f"n; {out['rerun_plan_time_per_run_s']:.2f} s per run on average, one core):", "",
        "| runs n | problems | error, pool (m) | ratio, pool | error, test (m) | ratio, test |",
        "|---:|---:|---:|---:|---:|---:|",
    ]  # fmt: skip
    for r in rerun:
        p, t = r["pool"]["all"], r["test"]["all"]
        lines.append(f"| {r['runs']} | {p['n']} | {p['error_m']:.4f} | {p['ratio']:.3f} | {t['error_m']:.4f} | "
                     f"{t['ratio']:.3f} |")  # fmt: skip
    lines += ["", f"Half the {R}-run rerun's pool ratio, the floor for any predictor of these labels: "
              f"{out['floor_pool']:.2f}.", "",
              "**By family, test split** (error in m, ratio in brackets; problems per family in the header):", "",
              "| predictor | all | " + " | ".join(f"{f} ({r})" for f, r in
                                               ((f, rows[0]["test"][f]["n"]) for f in fams)) + " |",
              "|---|" + "---|" * (len(fams) + 1)]  # fmt: skip
    for r in rows:
        cells = [f"{r['test'][g]['error_m']:.3f} ({r['test'][g]['ratio']:.2f})" if g in r["test"] else "-"
                 for g in ["all", *fams]]  # fmt: skip
        lines.append(f"| {r['name']} | " + " | ".join(cells) + " |")
    seg_cells = [f"{rows[0]['test'][g]['segment_even_m']:.3f}" for g in ["all", *fams]]
    lines.append("| segment_even | " + " | ".join(seg_cells) + " |")
    lines += ["", f"Grid paths with no free route (labelled on the straight segment instead): sensed {sensed_missing}, "
              f"exact {exact_missing} of {len(grid_idx)}."]  # fmt: skip
    atomic_write_text(a.out / "label_predictors.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    import _portable  # the stages' AVX2 kernels: the committed draw's figures on every machine

    _portable.ensure()
    with _portable.one_line_errors():
        raise SystemExit(main())
