"""Start-goal reversal: a symmetry of the problem the fine-tune has not used yet.

    .venv/bin/python benchmarks/finetune_reverse.py [--seeds 3] [--head dense|heatmap]   # after `dvc repro finetune`

A problem from start s to goal g and the one from g to s ask for the same path, traversed the other way, so the
expert's bottlenecks of the second are those of the first in the reverse order (up to the expert's own asymmetry:
RRT\\* grows its tree from the start). In the problem frame (origin the midpoint, x toward the goal, z up) the
reversed problem is the same scene turned half a turn about z, so reversal is to the network what the mirror image
(``mirror_augment``) is: a second view of every problem, for free. This study fits the stage's head (its
``conf/finetune`` settings, no ablations, frozen convolutions) on the stage's split two ways per seed:

* ``forward only``: the stage's training set without the reversed problems (with the mirror images where the
  settings say so; ``stage`` in the reports of 2026-12-21, when reversal was not yet a stage option);
* ``+ reversed``: that set plus every problem of it reversed (start and goal swapped, labels in reverse order:
  ``brrt.learning.finetune.reverse_problems``), what the stage trains on with ``finetune.reverse_augment``;

and scores each fit on the stage's test split twice: as it predicts (``forward``) and with test-time reversal
(``+ TTA``: the mean of its prediction of the problem and, reordered, of the reversed problem). Reported: the best
validation loss (normalized MSE on the forward problems, what early stopping sees), the test error in metres
(matched, order-free) and its ratio to ``segment_even``, overall and by family; the mean of ``--seeds`` fits (the
new layers' initialization and batch order), the range in brackets. ``reversal_gap_m``: how far a fit's
prediction of the reversed problem lies from its forward prediction (matched), i.e. how far from symmetric the
fit itself is.

The premise is checked on the expert itself first (``--expert-runs R``, default 16; 0 skips): every test problem
planned again R times forward and R times reversed by the stage's expert (``label_shortcut.label_runs``, seed
``--seed``, not the stage's), and the medoid labels of the first 1 and of all R runs of each direction scored
against the stage's labels like a prediction (on the problems both directions solved). If the reversed plans
predict the labels as well as the forward ones, the label distribution is reversal-symmetric and reversal is a
fair augmentation. Runs are cached in ``data/benchmarks/finetune_reverse/``.

Cost on 2 cores without AVX-512: the expert part 2.6 min; a dense fit 4-5.5 min beside ``evaluate``; a heatmap fit
6 min, 10 min with the reversed problems, alone. Writes ``reports/finetune_reverse.{json,md}``
(``finetune_reverse_heatmap.*`` with ``--head heatmap``); nothing is asserted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml
from torch.utils.data import TensorDataset

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from brrt.atomic import atomic_write_text  # noqa: E402
from brrt.errors import BrrtInputError  # noqa: E402
from brrt.config import from_mapping  # noqa: E402
from brrt.labelling.dataset import load_label_dataset  # noqa: E402
from brrt.learning.checkpoint import load_checkpoint  # noqa: E402
from brrt.learning.finetune import (  # noqa: E402
    FinetuneSettings, build_model, fit, predict_normalized, reverse_problems, scene_split, tensor_dataset)
from brrt.learning.metrics import even_fractions, matched_error, segment_baseline  # noqa: E402

sys.path.insert(0, str(ROOT / "benchmarks"))
sys.path.insert(0, str(ROOT / "pipeline"))

import _portable  # noqa: E402
from compose_params import compose  # noqa: E402
from finetune_heatmap import _family_ratios  # noqa: E402
from label_shortcut import _label_all, _medoid_labels  # noqa: E402


def unreverse(pred: np.ndarray, k: int) -> np.ndarray:
    """Predictions of reversed problems, ``(M, 3k)``, back in the forward problems' start-to-goal order."""
    return pred.reshape(len(pred), k, 3)[:, ::-1].reshape(len(pred), -1)


def fit_frozen(s: FinetuneSettings, voxnet, train: TensorDataset, val: TensorDataset, seed: int):
    """The stage's head on ``voxnet``'s frozen convolutions, fitted with the stage's settings ``s`` and the new
    layers' seed ``s.seed + seed``: ``(model, fit history)``."""
    model = build_model("frozen", voxnet, s, n_outputs=int(train.tensors[2].shape[1]), seed=s.seed + seed)
    h = fit(model, train, val, epochs=s.epochs, patience=s.patience, min_delta=s.min_delta, lr=s.lr,
            batch_size=s.batch_size, weight_decay=s.weight_decay, cache_features=s.cache_features,
            seed=s.seed + seed, threads=s.threads, device=s.device, progress=False)  # fmt: skip
    return model, h


def stage_inputs(data: Path, s: FinetuneSettings):
    """The stage's inputs under ``data``: the training label dataset, the pretrained VoxNet (eval mode) and the
    stage's split of ``s``: ``(ds, voxnet, split)``."""
    ds = load_label_dataset(data / "labels" / "train")
    voxnet, _, _ = load_checkpoint(data / "pretrain" / "voxnet.pt")
    voxnet.eval()
    return ds, voxnet, scene_split(ds, s.test_fraction, s.val_fraction, s.seed)


def settings(head: str) -> FinetuneSettings:
    """The stage's settings for ``head``, no ablations: ``conf/`` composed by DVC's own Hydra composer, with the
    conf group ``finetune=heatmap`` for the heatmap head (what ``dvc exp run -S finetune=heatmap`` runs)."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "params.yaml"
        compose([] if head == "dense" else [f"finetune={head}"], out)
        conf = yaml.safe_load(out.read_text())["finetune"]
    return dataclasses.replace(from_mapping(FinetuneSettings, conf, "finetune"), ablations=False)


def expert_symmetry(ds, idx: np.ndarray, data: Path, runs: int, workers: int, seed: int) -> dict:
    """The stage's expert on problems ``idx`` of ``ds``, ``runs`` times forward and ``runs`` times reversed (other
    seeds than the stage's): the ratio of the medoid labels of the first 1 and of all ``runs`` runs of each
    direction to ``segment_even``, against the stage's labels, on the problems that both directions solved."""
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    le = params["label_expert"]
    if seed == int(le["seed"]):
        raise BrrtInputError(f"--seed {seed} is label_expert's own seed: those are the stage's runs, not new ones")
    ids = [str(ds.problem_ids[i]) for i in idx]
    problems = _portable.problems_by_id(data, ids)
    fwd = [problems[i] for i in ids]
    rev = [{**p, "id": p["id"] + ":reversed", "start": p["goal"], "goal": p["start"]} for p in fwd]
    t0 = time.perf_counter()
    rec = _label_all(fwd + rev, {**params, "label_expert": dict(le, runs_per_problem=runs)}, data,
                     data / "benchmarks" / "finetune_reverse" / f"expert_seed{seed}_runs{runs}.jsonl", workers,
                     extra={"seed": seed, "kinds": ["raw"]}, desc="expert, forward and reversed")  # fmt: skip
    k, min_sep = ds.n_labels, float(le["min_separation"])
    labels = ds.labels_m()[idx]
    seg = matched_error(segment_baseline(ds.starts_goals_m()[idx], even_fractions(k)), labels)
    # the runs' own planning time (summed over problems: the same whether they ran now or came from the cache)
    out: dict = {"runs": runs, "seed": seed, "time_s": time.perf_counter() - t0, "n_problems": len(ids),
                 "planning_time_s": float(sum(rec[pid + sfx]["time_s"] for pid in ids for sfx in ("", ":reversed")))}
    for n in sorted({1, runs}):
        pred = {d: [_medoid_labels([r for r in rec[pid + suffix]["runs"]["raw"] if r["run"] < n], k, min_sep)
                    for pid in ids] for d, suffix in (("forward", ""), ("reversed", ":reversed"))}  # fmt: skip
        both = np.array([f is not None and r is not None for f, r in zip(pred["forward"], pred["reversed"])])
        row = {"n_both_solved": int(both.sum())}
        for d, p in pred.items():
            err = matched_error(np.asarray([x for x, ok in zip(p, both) if ok]), labels[both])
            row[d] = float(err.mean() / seg[both].mean())
        out[f"medoid_of_{n}"] = row
    return out


def render(out: dict) -> list[str]:
    """The Markdown report of a result dict (what ``finetune_reverse.json`` holds)."""
    fams, ex = out["families"], out["expert"]
    flags = f"--seeds {out['seeds']} --head {out['head']} --expert-runs {ex['runs'] if ex else 0}"
    lines = [
        f"# Start-goal reversal ({out['head']} head, frozen convolutions; {out['n_train']} train / {out['n_val']} val "
        f"/ {out['n_test']} test problems)", "",
        f"Written by `benchmarks/finetune_reverse.py {flags}`: test error over `segment_even`'s "
        f"({out['segment_even_m']:.4f} m) on the stage's test split, by family; the mean of {out['seeds']} fit(s), the "
        "range in brackets. `+ reversed` also trains on every training problem reversed; `TTA` averages each fit's "
        "prediction with its prediction of the reversed problem; the reversal gap is how far apart those two lie.", "",
        "| training set | scored | val loss | reversal gap (m) | "
        + " | ".join(f"{g} ({out['n_test_by_family'][g]})" for g in fams) + " |",
        "|---|---|---:|---:|" + "---|" * len(fams),
    ]  # fmt: skip
    for name in out["sets"]:
        r = out["summary"][name]
        for how in ("forward", "tta"):
            lines.append(f"| {name} | {'forward' if how == 'forward' else '+ TTA'} | {r['best_val_loss']:.5f} | "
                         f"{r['reversal_gap_m']:.3f} | "
                         + " | ".join(f"{r[how][g][0]:.3f} [{r[how][g][1]:.3f}, {r[how][g][2]:.3f}]" for g in fams)
                         + " |")  # fmt: skip
    if ex:
        lines += ["", f"The expert itself ({ex['runs']} runs per direction, seed {ex['seed']}, "
                  f"{ex['planning_time_s']:.0f} s of planning): its medoid labels scored against the stage's labels "
                  "like a prediction (test error over `segment_even`'s, on the problems both directions solved).", "",
                  "| expert runs | problems | forward | reversed |", "|---:|---:|---:|---:|"]  # fmt: skip
        for n in sorted({1, ex["runs"]}):
            r = ex[f"medoid_of_{n}"]
            lines.append(f"| {n} | {r['n_both_solved']} | {r['forward']:.3f} | {r['reversed']:.3f} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data", help="the pipeline's data folder (default data/)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports",
                    help="folder for the report (default reports/, where the committed one is replaced)")
    ap.add_argument("--seeds", type=_portable.at_least(1), default=3,
                    help="fits per training set (seeds 0, 1, ...; default 3)")
    ap.add_argument("--head", choices=("dense", "heatmap"), default="dense",
                    help="the stage's head to fit (default dense)")
    ap.add_argument("--expert-runs", type=_portable.at_least(0), default=16,
                    help="expert runs per direction on the test split (0 skips)")
    ap.add_argument("--seed", type=_portable.at_least(0), default=1000,
                    help="seed of those runs (not the stage's; default 1000)")
    ap.add_argument("--workers", type=_portable.at_least(1), default=2, help="processes for the expert runs")
    a = ap.parse_args(argv)
    s = settings(a.head)
    ds, voxnet, split = stage_inputs(a.data, s)
    k = ds.n_labels
    # the stage's training set without and with the reversed problems (finetune.reverse_augment)
    sets = {"forward only": tensor_dataset(ds, split.train, mirror=s.mirror_augment),
            "+ reversed": tensor_dataset(ds, split.train, mirror=s.mirror_augment, reverse=True)}
    val, test = tensor_dataset(ds, split.val), tensor_dataset(ds, split.test)
    test_rev = reverse_problems(test)
    labels_te = ds.labels_m()[split.test]
    seg = matched_error(segment_baseline(ds.starts_goals_m()[split.test], even_fractions(k)), labels_te)
    fam = np.asarray(ds.families).astype(str)[split.test]
    groups = ["all", *sorted(set(fam.tolist()))]
    expert = expert_symmetry(ds, split.test, a.data, a.expert_runs, a.workers, a.seed) if a.expert_runs else None
    if expert:
        print("expert, ratio of its medoid labels:", {n: v for n, v in expert.items() if n.startswith("medoid")},
              flush=True)  # fmt: skip
    fits = []
    for name, tr in sets.items():
        for seed in range(a.seeds):
            t0 = time.perf_counter()
            model, h = fit_frozen(s, voxnet, tr, val, seed)
            fwd = predict_normalized(model, test)
            back = unreverse(predict_normalized(model, test_rev), k)
            row = {"set": name, "seed": seed, "n_train": len(tr), "best_val_loss": float(h["best_val_loss"]),
                   "best_epoch": int(h["best_epoch"]), "epochs_run": int(h["epochs_run"]),
                   "fit_time_s": time.perf_counter() - t0,
                   "reversal_gap_m": float(matched_error(ds.denormalize(fwd).reshape(-1, k, 3),
                                                         ds.denormalize(back).reshape(-1, k, 3)).mean())}  # fmt: skip
            for how, p in (("forward", fwd), ("tta", 0.5 * (fwd + back))):
                err = matched_error(ds.denormalize(p).reshape(-1, k, 3), labels_te)
                row[how] = {"test_error_m": float(err.mean()), "ratios": _family_ratios(err, seg, fam)}
            fits.append(row)
            print(f"{name:11s} seed {seed}: val {row['best_val_loss']:.5f}  ratio {row['forward']['ratios']['all']:.3f}"
                  f"  with TTA {row['tta']['ratios']['all']:.3f}  gap {row['reversal_gap_m']:.3f} m  "
                  f"(best epoch {row['best_epoch']} of {row['epochs_run']}, {row['fit_time_s']:.0f} s)",
                  flush=True)  # fmt: skip
    summary = {}
    for name in sets:
        rows = [f for f in fits if f["set"] == name]
        summary[name] = {
            "best_val_loss": float(np.mean([f["best_val_loss"] for f in rows])),
            "reversal_gap_m": float(np.mean([f["reversal_gap_m"] for f in rows])),
            **{how: {g: [float(np.mean(v := [f[how]["ratios"][g] for f in rows])), float(min(v)), float(max(v))]
                     for g in groups} for how in ("forward", "tta")},
        }  # fmt: skip
    out = {"head": a.head, "seeds": a.seeds, "n_train": int(len(split.train)), "n_val": int(len(split.val)),
           "n_test": int(len(split.test)), "mirror_augment": bool(s.mirror_augment),
           "segment_even_m": float(seg.mean()),
           "labels_settings_key": ds.meta.get("settings_key"), "fits": fits, "summary": summary,
           "expert": expert, "families": groups, "sets": list(sets),
           "n_test_by_family": {g: int(len(fam) if g == "all" else (fam == g).sum()) for g in groups}}  # fmt: skip
    a.out.mkdir(parents=True, exist_ok=True)
    stem = "finetune_reverse" if a.head == "dense" else f"finetune_reverse_{a.head}"
    atomic_write_text(a.out / f"{stem}.json", json.dumps(out, indent=2, sort_keys=True) + "\n")
    md = "\n".join(render(out))
    atomic_write_text(a.out / f"{stem}.md", md + "\n")
    print(md)
    return 0


if __name__ == "__main__":
    import _portable  # the stages' AVX2 kernels: the committed draw's figures on every machine

    _portable.ensure()
    with _portable.one_line_errors():
        raise SystemExit(main())
