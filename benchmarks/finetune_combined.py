"""Every lever at once: the most training data measured, both heads, each averaged over fits. The fine-tune's ratio.

    .venv/bin/python benchmarks/finetune_combined.py [--scenes 162,486] [--seeds 3]
    # after `dvc repro finetune` and benchmarks/finetune_problems.py (whose caches it reads)

The studies before this one each moved one lever with the others at the stage's settings: four times the
training scenes (``finetune_problems.py``: 0.751), a head that localizes (``finetune_heatmap.py``: 0.775, its
fits averaged 0.747), the average of several fits of one head (five dense fits: 0.773). Their gains need not
add up. This benchmark stacks them, on the stage's validation and test splits and its test labels:

* *data*: the stage's 810 training problems, and those plus the problems of the first k new training scenes for
  each k of ``--scenes`` (``finetune_problems.scene_lever``: ``synth_scenes``' code and settings with another
  ``train_seed``, labels of 4 expert runs, families balanced in every prefix; synthesized and labelled once by
  ``finetune_problems.py``, read from its cache here: the first k of its 486 new scenes, so k <= 486);
* *heads*: the stage's dense head on the frozen convolutions (``conf/finetune/default.yaml``, its problem frame and
  mirror images; seeds ``finetune.seed`` + j, as ``finetune_problems.py``), and ``finetune_heatmap.py``'s heatmap
  head (no mirror images; seeds 0, 1, ...);
* per data and head, ``--seeds`` fits: the mean of their ratios (the range in brackets) and the ratio of the
  average of their predictions; per data, the two heads' averages averaged (half each);
* per head, ``finetune_scaling.power_law_n`` through the mean ratios against the training problems: where it
  would reach 0.5, with no floor and with ``finetune_scaling.py``'s label-noise floor.

Every fit's test predictions are cached in ``data/benchmarks/finetune_combined/fits.jsonl`` (a rerun resumes and
reuses them). Ratio: matched test error over ``segment_even``'s on the same problems, overall and by family. Writes
``reports/finetune_combined.{json,md}`` and ``reports/figures/finetune_combined.png``; nothing is asserted. About
75 min on 2 cores with 3 seeds (the heatmap head about 2.5, 7 and 13 min a fit on the three sets; the dense
head under a minute). A study, not wired into the stage.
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
import torch

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

from brrt.atomic import atomic_write_text  # noqa: E402

import _portable  # noqa: E402
from finetune_heatmap import Lattice, _family_ratios, fit_heatmap  # noqa: E402
from finetune_problems import (CACHED_SCENES, _law, fit_frozen, stage_context, train_key,  # noqa: E402
                               with_cached_scenes)  # fmt: skip

HEADS = ("dense", "heatmap")


def _fit_heatmap(big: Any, voxnet: Any, train: np.ndarray, split: Any, seed: int,
                 cache: dict[str, Any]) -> tuple[np.ndarray, dict]:  # fmt: skip
    # one lattice per training set (its standardization uses the training rows), built when first needed
    key = len(train)
    if cache.get("key") != key:
        cache.clear()
        cache.update(key=key, lattice=Lattice(big, voxnet, train))
    lat = cache["lattice"]
    head, rec = fit_heatmap(lat, train, split.val, seed)
    te = torch.from_numpy(split.test)
    return lat.to_metres(te, lat.run(head, te)), {"epochs_run": rec["epochs_run"], "fit_s": rec["fit_time_s"]}


def _plot(rows: list[dict], laws: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.8, 4.4))
    colour = {"dense": "tab:blue", "heatmap": "tab:orange", "both": "tab:green"}
    for head in (*HEADS, "both"):
        for kind, style in (("fits", "o-"), ("average", "s--")):
            rr = sorted((r for r in rows if r["head"] == head and r["kind"] == kind), key=lambda r: r["n_train"])
            if not rr:
                continue
            n = np.array([r["n_train"] for r in rr], float)
            y = np.array([r["ratio"] for r in rr])
            what = "one fit (mean, range)" if kind == "fits" else ("fits averaged" if head != "both" else
                                                                   "both heads' averages, half each")  # fmt: skip
            if kind == "fits":
                lo, hi = np.array([r["range"][0] for r in rr]), np.array([r["range"][1] for r in rr])
                ax.errorbar(n, y, yerr=[y - lo, hi - y], fmt=style, color=colour[head], capsize=3,
                            label=f"{head}, {what}")  # fmt: skip
            else:
                ax.plot(n, y, style, color=colour[head], label=f"{head}, {what}" if head != "both" else what)
    ns = sorted({r["n_train"] for r in rows})
    xs = np.geomspace(ns[0], ns[-1] * 4, 60)
    for head, law in laws.items():
        f = law.get("no floor")
        if f:
            ax.plot(xs, _law(f, xs), ":", lw=1, color=colour[head], label=f"{head}: power law, no floor")
    ax.axhline(0.5, color="tab:red", lw=1, label="target 0.5")
    ax.set_xscale("log")
    ax.set_xlabel("training problems (the stage's 810, then new scenes added)")
    ax.set_ylabel("test error / segment_even (the stage's test split)")
    ax.set_title("every lever at once: data, heads, averages of fits")
    ax.legend(fontsize=7)
    fig.tight_layout()
    _portable.save_figure(fig, path, dpi=120)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    from brrt.learning.metrics import even_fractions, matched_error, segment_baseline
    from finetune_scaling import power_law_n

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data", help="the pipeline's data folder (default data/)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports",
                    help="folder for the report (default reports/, where the committed one is replaced)")
    ap.add_argument("--scenes", default="162,486", help="new training scenes added, one data set each (default "
                    f"162,486; at most {CACHED_SCENES}: the first k of finetune_problems.py's cached new "
                    "scenes)")  # fmt: skip
    ap.add_argument("--runs", type=_portable.at_least(1), default=4,
                    help="expert runs per new problem (finetune_problems' default 4)")
    ap.add_argument("--seeds", type=_portable.at_least(1), default=3, help="fits per data and head (default 3)")
    ap.add_argument("--workers", type=_portable.at_least(1), default=2,
                    help="processes for synthesis and labelling if not cached")
    ap.add_argument("--threads", type=_portable.at_least(1), default=2, help="torch threads (default 2)")
    a = ap.parse_args(argv)
    counts = sorted(set(_portable.number_list(ap, a.scenes, "--scenes")))
    if not counts or min(counts) < 1 or counts[-1] > CACHED_SCENES:
        ap.error(f"--scenes: positive integers up to {CACHED_SCENES}, got {a.scenes!r}")
    torch.set_num_threads(a.threads)
    params, s, ds, spec, voxnet, split = stage_context(a.data)
    t0 = time.perf_counter()
    # finetune_problems.py's cached new scenes (made here if missing), of which each data set takes the first k
    big, scene_rows = with_cached_scenes(ds, params, a.data, spec, counts[-1], a.runs, a.workers)
    prep_s = time.perf_counter() - t0
    sets = {"stage": split.train}
    for k in counts:
        sets[f"+{k} scenes"] = np.concatenate([split.train, scene_rows(k)])
    n_scenes = {k: len({int(big.grid_index[i]) for i in v}) for k, v in sets.items()}
    labels_te = ds.labels_m()[split.test]
    seg = matched_error(segment_baseline(ds.starts_goals_m()[split.test], even_fractions(ds.n_labels)), labels_te)
    fam = np.asarray(ds.families).astype(str)[split.test]

    # fits are keyed by what they train on and the fine-tune settings (a change of either, e.g. other --runs,
    # is a new fit), head and seed
    settings_bytes = json.dumps(dataclasses.asdict(s), sort_keys=True, default=str).encode()
    cache_path = a.data / "benchmarks" / "finetune_combined" / "fits.jsonl"
    done: dict[tuple, dict] = {}
    if cache_path.is_file():
        for r in map(json.loads, cache_path.read_text().splitlines()):
            done[(r["set"], r["head"], r["seed"])] = r
    preds: dict[tuple[str, str], list[np.ndarray]] = {}
    fits: list[dict] = []
    lattice: dict[str, Any] = {}
    for data_name, train in sets.items():
        set_key = train_key(big, train, settings_bytes)
        for head in HEADS:
            for j in range(a.seeds):
                seed = s.seed + j if head == "dense" else j
                key = (set_key, head, seed)
                r = done.get(key)
                if r is None:
                    if head == "dense":
                        pred, info = fit_frozen(big, voxnet, s, train, split, seed)
                    else:
                        pred, info = _fit_heatmap(ds if data_name == "stage" else big, voxnet, train, split, seed,
                                                  lattice)  # fmt: skip
                    r = {"set": key[0], "n_train": int(len(train)), "head": head, "seed": seed, **info,
                         "pred": np.round(pred, 6).tolist()}  # fmt: skip
                    cache_path.parent.mkdir(parents=True, exist_ok=True)
                    with cache_path.open("a") as fh:
                        fh.write(json.dumps(r) + "\n")
                    done[key] = r
                p = np.asarray(r["pred"], dtype=float)
                err = matched_error(p, labels_te)
                preds.setdefault((data_name, head), []).append(p)
                fits.append({"data": data_name, "n_train": r["n_train"], "head": head, "seed": seed,
                             "epochs_run": r["epochs_run"], "fit_s": r["fit_s"],
                             "ratios": _family_ratios(err, seg, fam)})  # fmt: skip
                print(f"{data_name} ({len(train)} problems), {head} seed {seed}: ratio "
                      f"{fits[-1]['ratios']['all']:.3f} ({r['fit_s']:.0f} s)", flush=True)  # fmt: skip

    groups = ["all", *sorted(set(fam.tolist()))]
    rows: list[dict] = []
    for data_name, train in sets.items():
        n, avg = int(len(train)), {}
        for head in HEADS:
            fs = [f for f in fits if f["data"] == data_name and f["head"] == head]
            mean = {g: float(np.mean([f["ratios"][g] for f in fs])) for g in groups}
            rng = [min(f["ratios"]["all"] for f in fs), max(f["ratios"]["all"] for f in fs)]
            rows.append({"data": data_name, "n_train": n, "head": head, "kind": "fits", "ratio": mean["all"],
                         "ratios": mean, "range": rng})  # fmt: skip
            avg[head] = np.mean(preds[(data_name, head)], axis=0)
            r = _family_ratios(matched_error(avg[head], labels_te), seg, fam)
            rows.append({"data": data_name, "n_train": n, "head": head, "kind": "average", "ratio": r["all"],
                         "ratios": r})  # fmt: skip
        r = _family_ratios(matched_error(0.5 * (avg["dense"] + avg["heatmap"]), labels_te), seg, fam)
        rows.append({"data": data_name, "n_train": n, "head": "both", "kind": "average", "ratio": r["all"],
                     "ratios": r})  # fmt: skip
    # power laws through the mean of one fit, per head; the label-noise floor is finetune_scaling.py's
    scaling = a.out / "finetune_scaling.json"
    noise_floor = None
    if scaling.is_file():
        f = json.loads(scaling.read_text()).get("power_law", {}).get("label-noise floor")
        noise_floor = f["floor"] if f else None
    laws: dict[str, Any] = {}
    for head in HEADS:
        rr = sorted((r for r in rows if r["head"] == head and r["kind"] == "fits"), key=lambda r: r["n_train"])
        ns, ys = np.array([r["n_train"] for r in rr], float), np.array([r["ratio"] for r in rr])
        laws[head] = {"no floor": power_law_n(ns, ys, 0.0, 0.5)}
        if noise_floor is not None:
            laws[head]["label-noise floor"] = power_law_n(ns, ys, noise_floor, 0.5)
    fit_s = {f"{d}/{h}": float(sum(f["fit_s"] for f in fits if f["data"] == d and f["head"] == h))
             for d in sets for h in HEADS}  # fmt: skip
    out = {"scenes": counts, "runs": a.runs, "seeds": a.seeds, "n_train": {k: int(len(v)) for k, v in sets.items()},
           "n_scenes": n_scenes, "n_val": int(len(split.val)), "n_test": int(len(split.test)),
           "new_problems_labelled": int(len(scene_rows(counts[-1]))), "segment_even_m": float(seg.mean()),
           "prep_s": prep_s, "fit_s": fit_s, "power_law": laws, "fits": fits, "rows": rows}  # fmt: skip
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(a.out / "finetune_combined.json", json.dumps(out, indent=2, sort_keys=True) + "\n")
    n_test = {g: int(len(fam) if g == "all" else (fam == g).sum()) for g in groups}
    lines = [
        f"# Every lever at once ({len(split.val)} validation and {len(split.test)} test problems of the stage)", "",
        f"Written by `benchmarks/finetune_combined.py --scenes {a.scenes} --runs {a.runs} --seeds {a.seeds}`: "
        f"the stage's dense head and `finetune_heatmap.py`'s heatmap head on the frozen convolutions, each fitted "
        f"{a.seeds} times on the stage's {len(sets['stage'])} training problems ({n_scenes['stage']} scenes) and on "
        f"those plus the problems of the first {', '.join(map(str, counts))} new training scenes "
        f"({a.runs}-run labels, from `finetune_problems.py`'s cache). Ratio: test error over `segment_even`'s "
        f"({seg.mean():.4f} m) on the stage's test labels; one fit: the mean of the fits' ratios, their range in "
        "brackets; averaged: the ratio of the average prediction. Figure: `reports/figures/finetune_combined.png`.",
        "",
        "| training problems (scenes) | head | " + " | ".join(f"{g} ({n_test[g]})" for g in groups) + " |",
        "|---|---|" + "---:|" * len(groups),
    ]  # fmt: skip
    for r in rows:
        what = (f"{r['head']}, one fit" if r["kind"] == "fits" else f"{r['head']}, {a.seeds} fits averaged"
                if r["head"] != "both" else "both heads' averages, half each")  # fmt: skip
        ratio = f"{r['ratio']:.3f}" + (f" [{r['range'][0]:.3f}, {r['range'][1]:.3f}]" if "range" in r else "")
        lines.append(f"| {r['n_train']} ({n_scenes[r['data']]}) | {what} | {ratio} | "
                     + " | ".join(f"{r['ratios'][g]:.2f}" for g in groups[1:]) + " |")  # fmt: skip
    lines += ["", "Power laws through one fit's mean ratio against the training problems "
              "(`finetune_scaling.power_law_n`), the training problems at which each would reach 0.5:", ""]  # fmt: skip
    for head, per in laws.items():
        lines.append(f"* {head}: " + "; ".join(
            f"{name} {f['n_at_target']:,.0f} (exponent {f['b']:.3f})" if f else f"{name}: no fit"
            for name, f in per.items()))  # fmt: skip
    lines += ["", "Seconds of fitting on 2 cores (all seeds): " + ", ".join(f"{k} {v:.0f}" for k, v in fit_s.items())
              + f"; reading the new scenes and labels {prep_s:.0f} s."]  # fmt: skip
    _plot(rows, laws, a.out / "figures" / "finetune_combined.png")
    atomic_write_text(a.out / "finetune_combined.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    import _portable  # the stages' AVX2 kernels: the committed draw's figures on every machine

    _portable.ensure()
    with _portable.one_line_errors():
        raise SystemExit(main())
