"""How does the fine-tuned network's test ratio scale with the training data: more scenes, or less noisy labels?

    .venv/bin/python benchmarks/finetune_scaling.py [--seeds 2] [--fractions 0.125,0.25,0.5] [--runs 1,4,16,32]
    # after `dvc repro finetune`, benchmarks/label_shortcut.py and benchmarks/label_predictors.py (their run caches)

Issue 4 asks for a test error at most half the best baseline's (ratio 0.5); the stage reaches about 0.8. This
benchmark measures the two data levers with the stage's own network, split and settings (the frozen-feature fit of
``conf/finetune/default.yaml``, no ablations), each row the mean of ``--seeds`` fits (the new layers' seed):

* **Training scenes:** the stage's fit on a whole-scene subset (``subset_by_scene``) of ``--fractions`` of its
  training problems, validated and tested as the stage is. A power law through the ratios, ``r(n) = f + a n^-b``
  with the floor ``f`` either 0 or the label-noise floor (``reports/label_predictors.json``'s ``floor_pool``:
  no predictor can beat it on these labels), says how many training problems the 0.5 target would take if the
  curve went on as measured. It is an extrapolation, and the table says so.
* **Label runs:** every problem's labels taken again as the medoid (the stage's ``combine_runs``) of the solved
  runs among its first n expert runs, from the stage's own 16 runs (``data/benchmarks/label_shortcut/train.jsonl``,
  the stage's seeds: its ``raw`` runs are the stage's) followed by 16 independent ones
  (``data/benchmarks/label_predictors/rerun_seed1000.jsonl``). With n = 16 these are the stage's labels (the
  script counts the problems where they differ). Trained, validated and tested on the n-run labels; the test error
  is reported against the n-run labels (what the stage would report had it labelled with n runs) and against the
  stage's 16-run test labels.

Writes ``reports/finetune_scaling.{json,md}`` and ``reports/figures/finetune_scaling.png``; nothing is asserted.
Every fit's result goes to ``data/benchmarks/finetune_scaling/`` as it comes, so a rerun resumes (and a finished
one rewrites the reports in seconds).
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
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
from brrt.errors import BrrtInputError  # noqa: E402
from brrt.config import from_mapping  # noqa: E402
from brrt.labelling.bottlenecks import combine_runs  # noqa: E402
from brrt.labelling.dataset import load_label_dataset  # noqa: E402
from brrt.learning.checkpoint import load_checkpoint  # noqa: E402
from brrt.learning.finetune import (  # noqa: E402
    FinetuneSettings, SceneSplit, _baselines, _train_one, evaluate_m, predict_normalized, scene_split, subset_by_scene)


def _jsonl(path: Path) -> list[dict]:
    """The records of a JSON-lines file ([] if there is none)."""
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def read_runs(path: Path, kind: str = "raw") -> dict[str, list[dict]]:
    """problem id -> its solved runs of ``kind`` (each with ``run``, ``labels``, ``clearance``, ``s``,
    ``path_length``) from a run cache of ``label_shortcut.py`` / ``label_predictors.py``."""
    return {str(r["id"]): list(r["runs"][kind]) for r in _jsonl(path)}


def pooled_runs(stage: list[dict], extra: list[dict], runs_per_problem: int) -> list[dict | None]:
    """The stage's attempts 0..runs_per_problem-1 then the extra ones, as one list in attempt order with None for
    the attempts that found no path (the caches hold solved runs only, each with its attempt index)."""
    out: list[dict | None] = [None] * (2 * runs_per_problem)
    for r in stage:
        out[int(r["run"])] = r
    for r in extra:
        out[runs_per_problem + int(r["run"])] = r
    return out


def labels_of_n(pool: list[dict | None], n: int, k: int, min_separation: float, radius: float) -> np.ndarray | None:
    """The stage's labels (``combine_runs``' medoid) from the solved attempts among the first ``n`` of ``pool``; with
    none solved there, the first solved attempt's of the whole pool; None if no attempt solved."""
    runs = [r for r in pool[:n] if r is not None] or [r for r in pool if r is not None][:1]
    if not runs:
        return None
    return np.asarray(combine_runs(runs, "medoid", k, radius=radius, min_separation=min_separation)[1])


def power_law_n(ns: np.ndarray, ratios: np.ndarray, floor: float, target: float) -> dict[str, float] | None:
    """Least squares of log(r - floor) = log a - b log n; the n where the fitted curve reaches ``target`` (inf if
    the fit does not fall, or the target is at or below the floor). None when fewer than 2 points lie above it."""
    ok = ratios > floor
    if ok.sum() < 2:
        return None
    slope, icpt = np.polyfit(np.log(ns[ok]), np.log(ratios[ok] - floor), 1)
    b, a = -float(slope), float(np.exp(icpt))
    n_at = float("inf") if (b <= 0 or target <= floor) else float(((target - floor) / a) ** (-1.0 / b))
    return {"floor": float(floor), "a": a, "b": b, "n_at_target": n_at}


def _fits(ds: Any, voxnet: Any, s: FinetuneSettings, split: SceneSplit, seeds: int,
          score: list[tuple[str, Any]], cache: Path, done: dict, row: str) -> dict[str, Any]:  # fmt: skip
    """``seeds`` fits; for each (name, dataset) in ``score`` the test error of the predictions against that
    dataset's labels: mean, per fit. ``done``: the fits already in ``cache`` ((row, seed) -> record), which are
    not run again; each new fit is appended to ``cache`` (JSON lines) and to ``done``, so an interrupted run
    resumes where it stopped."""
    errs: dict[str, list[float]] = {name: [] for name, _ in score}
    epochs = []
    for j in range(seeds):
        seed = s.seed + j
        r = done.get((row, seed))
        if r is None:
            model, h = _train_one("frozen", ds, voxnet, dataclasses.replace(s, seed=seed), split, s.epochs,
                                  s.patience, progress=False)  # fmt: skip
            pred = predict_normalized(model, ds, split.test)
            r = {"row": row, "seed": seed, "epochs_run": int(h["epochs_run"]),
                 "errors": {name: evaluate_m(target, split.test, pred) for name, target in score}}  # fmt: skip
            cache.parent.mkdir(parents=True, exist_ok=True)
            with cache.open("a") as fh:
                fh.write(json.dumps(r) + "\n")
            done[(row, seed)] = r
        for name, _ in score:
            errs[name].append(float(r["errors"][name]))
        epochs.append(int(r["epochs_run"]))
    return {"test_error_m": {k: float(np.mean(v)) for k, v in errs.items()}, "test_errors_m": errs,
            "epochs_run": epochs}  # fmt: skip


def _plot(scenes: list[dict], runs: list[dict], fits: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    n = np.array([r["n_train"] for r in scenes], float)
    r = np.array([r["ratio"] for r in scenes])
    lo = np.array([r["ratio_range"][0] for r in scenes])
    hi = np.array([r["ratio_range"][1] for r in scenes])
    ax[0].errorbar(n, r, yerr=[r - lo, hi - r], fmt="o", color="k", capsize=3, label="measured (mean, range)")
    xs = np.geomspace(n.min(), max(n.max() * 40, 2e4), 200)
    for name, f in fits.items():
        if f is not None:
            ax[0].plot(xs, f["floor"] + f["a"] * xs ** (-f["b"]), "--", label=f"power law, floor {f['floor']:.2f}"
                       f" (0.5 at n = {f['n_at_target']:.3g})")  # fmt: skip
    ax[0].axhline(0.5, color="tab:red", lw=1, label="target 0.5")
    ax[0].set_xscale("log")
    ax[0].set_xlabel("training problems (whole scenes)")
    ax[0].set_ylabel("test error / segment_even")
    ax[0].set_title("more scenes")
    ax[0].legend(fontsize=8)
    m = [x["runs"] for x in runs]
    for key, lab in (("ratio_same", "tested on the n-run labels"), ("ratio_stage", "tested on the stage's labels")):
        ax[1].plot(m, [x[key] for x in runs], "o-", label=lab)
    if runs:
        ax[1].plot(m, [x["segment_even_m_same"] / runs[0]["segment_even_m_same"] for x in runs], ":", color="gray",
                   label=f"segment_even error, relative to n = {m[0]}")  # fmt: skip
    ax[1].axhline(0.5, color="tab:red", lw=1)
    ax[1].set_xscale("log", base=2)
    ax[1].set_xlabel("expert runs per problem (medoid labels)")
    ax[1].set_title("less noisy labels")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    _portable.save_figure(fig, path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data", help="the pipeline's data folder (default data/)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports",
                    help="folder for the report (default reports/, where the committed one is replaced)")
    ap.add_argument("--seeds", type=_portable.at_least(1), default=2,
                    help="fits per row (new layers' seeds; default 2)")
    ap.add_argument("--fractions", default="0.125,0.25,0.5", help="fractions of the training problems (whole scenes)")
    ap.add_argument("--runs", default="1,4,16,32", help="expert runs per problem for the label rows ('' skips)")
    a = ap.parse_args(argv)
    fractions = _portable.number_list(ap, a.fractions, "--fractions", float)
    if any(not 0 < f < 1 for f in fractions):
        ap.error("--fractions: each in (0, 1); the whole set is a row of its own")
    run_counts = _portable.number_list(ap, a.runs, "--runs")
    if any(n < 1 for n in run_counts):
        ap.error(f"--runs: each a number of expert runs >= 1, got {a.runs!r}")
    conf = yaml.safe_load((ROOT / "conf" / "finetune" / "default.yaml").read_text())
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    le = params["label_expert"]
    s = dataclasses.replace(from_mapping(FinetuneSettings, conf, "finetune"), ablations=False)
    ds = load_label_dataset(a.data / "labels" / "train")
    voxnet, _, _ = load_checkpoint(a.data / "pretrain" / "voxnet.pt")
    split = scene_split(ds, s.test_fraction, s.val_fraction, s.seed)
    seg = _baselines(ds, split.train, split.test)["segment_even"]
    R = int(le["runs_per_problem"])
    if run_counts:  # the label rows' run caches, checked before the fits of the scene rows, not after them
        if max(run_counts) > 2 * R:
            raise BrrtInputError(f"--runs: at most {2 * R} runs are cached per problem, got {max(run_counts)}")
        stage_runs = read_runs(a.data / "benchmarks" / "label_shortcut" / "train.jsonl")
        extra_runs = read_runs(a.data / "benchmarks" / "label_predictors" / "rerun_seed1000.jsonl")
        ids = [str(x) for x in ds.problem_ids]
        missing = [i for i in ids if i not in stage_runs or i not in extra_runs]
        if missing:
            raise BrrtInputError(f"run caches lack {len(missing)} problems (e.g. {missing[0]}): run "
                                 "label_shortcut.py and label_predictors.py first")  # fmt: skip
    floor_path = next((d / "label_predictors.json" for d in (a.out, ROOT / "reports")
                       if (d / "label_predictors.json").is_file()), a.out / "label_predictors.json")  # fmt: skip
    floor = float(json.loads(floor_path.read_text())["floor_pool"]) if floor_path.is_file() else None
    # per-fit results, keyed by the labels themselves (problem ids and targets), so that new labels start a new cache
    # and a relabelling with the same result (say, after a code change of the planner) keeps it
    h = hashlib.sha256("\n".join(str(x) for x in ds.problem_ids).encode())
    h.update(np.ascontiguousarray(ds.targets).tobytes())
    cache = a.data / "benchmarks" / "finetune_scaling" / f"fits_{h.hexdigest()[:16]}.jsonl"
    done = {(r["row"], r["seed"]): r for r in _jsonl(cache)}

    # -- more scenes ---------------------------------------------------------------------------------------------
    scenes = []
    for f in [*fractions, 1.0]:
        keep = split.train if f == 1.0 else subset_by_scene(ds, split.train, int(round(f * len(split.train))), s.seed)
        t0 = time.perf_counter()
        r = _fits(ds, voxnet, s, SceneSplit(keep, split.val, split.test), a.seeds, [("stage", ds)], cache, done,
                  f"scenes:{len(keep)}")
        e = np.asarray(r["test_errors_m"]["stage"])
        row = {"fraction": f, "n_train": int(len(keep)), "n_scenes": int(len(np.unique(ds.grid_index[keep]))),
               "test_error_m": float(e.mean()), "test_errors_m": e.tolist(), "ratio": float(e.mean() / seg),
               "ratio_range": [float(e.min() / seg), float(e.max() / seg)], "epochs_run": r["epochs_run"]}  # fmt: skip
        scenes.append(row)
        print(f"{row['n_train']:4d} problems ({row['n_scenes']} scenes): ratio {row['ratio']:.3f} "
              f"[{row['ratio_range'][0]:.3f}, {row['ratio_range'][1]:.3f}] ({time.perf_counter() - t0:.0f} s)",
              flush=True)
    ns = np.array([r["n_train"] for r in scenes], float)
    rs = np.array([r["ratio"] for r in scenes])
    fits = {"no floor": power_law_n(ns, rs, 0.0, 0.5)}
    if floor is not None:
        fits["label-noise floor"] = power_law_n(ns, rs, floor, 0.5)

    # -- less noisy labels ---------------------------------------------------------------------------------------
    runs_rows: list[dict] = []
    n_differ_16 = None
    if run_counts:
        k = ds.n_labels
        pools = [pooled_runs(stage_runs[i], extra_runs[i], R) for i in ids]

        def targets(n: int) -> np.ndarray:
            """The n-run labels as the dataset stores them (normalized, its dtype)."""
            lab = np.stack([labels_of_n(p, n, k, float(le["min_separation"]), float(le["consensus_radius"]))
                            for p in pools])  # fmt: skip
            return ds.normalize(lab).reshape(len(ds), -1).astype(ds.targets.dtype)

        # the caches' first R runs must give the stage's labels, or the rows below are not about the stage's expert
        # (compared as stored: float32 targets, which the float64 metres round to)
        targets_R = targets(R)
        n_differ_16 = int(np.sum(np.any(targets_R != ds.targets, axis=1)))
        for n in run_counts:
            ds_n = dataclasses.replace(ds, targets=targets_R if n == R else targets(n))
            seg_n = _baselines(ds_n, split.train, split.test)["segment_even"]
            t0 = time.perf_counter()
            if n == R and n_differ_16 == 0:  # the stage's labels: the whole-set row's fits, same and stage alike
                full = scenes[-1]["test_errors_m"]
                r = {"test_error_m": {"same": float(np.mean(full)), "stage": float(np.mean(full))},
                     "test_errors_m": {"same": full, "stage": full},
                     "epochs_run": scenes[-1]["epochs_run"]}  # fmt: skip
            else:
                r = _fits(ds_n, voxnet, s, split, a.seeds, [("same", ds_n), ("stage", ds)], cache, done,
                          f"runs:{n}")
            row = {"runs": n, "test_error_m_same": r["test_error_m"]["same"], "segment_even_m_same": seg_n,
                   "ratio_same": r["test_error_m"]["same"] / seg_n, "test_error_m_stage": r["test_error_m"]["stage"],
                   "ratio_stage": r["test_error_m"]["stage"] / seg, "test_errors_m": r["test_errors_m"],
                   "epochs_run": r["epochs_run"]}  # fmt: skip
            runs_rows.append(row)
            print(f"labels of {n:2d} runs: ratio {row['ratio_same']:.3f} on their own test labels "
                  f"(segment_even {seg_n:.4f} m), {row['ratio_stage']:.3f} on the stage's "
                  f"({time.perf_counter() - t0:.0f} s)",
                  flush=True)  # fmt: skip

    out = {"n_train": int(len(split.train)), "n_val": int(len(split.val)), "n_test": int(len(split.test)),
           "seeds": a.seeds, "segment_even_m": seg, "label_noise_floor": floor, "scenes": scenes,
           "power_law": fits, "label_runs": runs_rows, "labels_differing_from_stage_at_16": n_differ_16,
           "labels_settings_key": ds.meta.get("settings_key")}  # fmt: skip
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(a.out / "finetune_scaling.json", json.dumps(out, indent=2, sort_keys=True) + "\n")
    _plot(scenes, runs_rows, fits, a.out / "figures" / "finetune_scaling.png")
    lines = [
        f"# The fine-tune's test ratio against its training data ({out['n_train']} train / {out['n_val']} val / "
        f"{out['n_test']} test problems)", "",
        f"Written by `benchmarks/finetune_scaling.py --seeds {a.seeds} --fractions {a.fractions} --runs {a.runs}`: "
        f"the stage's frozen-feature fit (`conf/finetune/default.yaml`), each row the mean of {a.seeds} fits, the "
        "range in brackets. Ratio: test error over `segment_even`'s on the same test labels. "
        "Figure: `reports/figures/finetune_scaling.png`.", "",
        "## More training scenes (the stage's labels, validation and test split)", "",
        "| training problems | scenes | test error (m) | / segment_even |", "|---:|---:|---:|---:|",
    ]  # fmt: skip
    for r in scenes:
        lines.append(f"| {r['n_train']} | {r['n_scenes']} | {r['test_error_m']:.4f} | {r['ratio']:.3f} "
                     f"[{r['ratio_range'][0]:.3f}, {r['ratio_range'][1]:.3f}] |")  # fmt: skip
    lines += ["", "Power laws r(n) = f + a n^-b through those ratios (an extrapolation far beyond the data):", ""]
    for name, f in fits.items():
        if f is None:
            lines.append(f"* {name}: fewer than two ratios above the floor, no fit")
        else:
            lines.append(f"* {name} (f = {f['floor']:.3f}): b = {f['b']:.3f}; ratio 0.5 at about "
                         f"{f['n_at_target']:,.0f} training problems, {f['n_at_target'] / out['n_train']:.1f} times "
                         "the stage's")  # fmt: skip
    if runs_rows:
        lines += ["", "## Less noisy labels (medoid of the solved runs among each problem's first n expert runs)", "",
                  f"Labels of 16 runs differ from the stage's on {n_differ_16} of {len(ds)} problems.", "",
                  "| runs per problem | test error, own labels (m) | segment_even, own labels (m) | / segment_even "
                  "| test error, the stage's labels (m) | / segment_even (stage's) |",
                  "|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
        for r in runs_rows:
            lines.append(f"| {r['runs']} | {r['test_error_m_same']:.4f} | {r['segment_even_m_same']:.4f} | "
                         f"{r['ratio_same']:.3f} | {r['test_error_m_stage']:.4f} | "
                         f"{r['ratio_stage']:.3f} |")  # fmt: skip
    atomic_write_text(a.out / "finetune_scaling.md", "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    import _portable  # the stages' AVX2 kernels: the committed draw's figures on every machine

    _portable.ensure()
    with _portable.one_line_errors():
        raise SystemExit(main())
