"""Which fine-tuning head? The frozen-feature fine-tune of the ``finetune`` stage under each input frame / head option.

    .venv/bin/python benchmarks/finetune_heads.py [--seeds 3] [--per-scene 1,2,3]   # after `dvc repro finetune`

Trains the paper's network (pretrained VoxNet convolutions frozen, new dense layers, start + goal before the last
layer) on the stage's label dataset and split (``conf/finetune/default.yaml`` settings, no ablations) once per
variant below, and reports the best validation loss (normalized MSE, what the defaults were chosen on), the test
error in metres (matched, order-free) and its ratio to the best baseline, next to a start/goal-only affine fit.
Then the stage's own settings again on 1, 2, 3, ... problems of each training scene (``--per-scene``; the same
scenes, validation and test split): does the network want more problems per scene or more scenes?
Each fit takes 15-60 s on 2 cores, and every row is ``--seeds`` fits (default 3: one fit's test ratio moves by
about 0.02 with the seed of the new layers alone): about 25 min in all. Writes ``reports/finetune_heads.{json,md}``;
nothing is asserted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))  # _portable

import _portable  # noqa: E402
from brrt.atomic import atomic_write_text  # noqa: E402
from brrt.config import from_mapping  # noqa: E402
from brrt.labelling.dataset import load_label_dataset  # noqa: E402
from brrt.learning.checkpoint import load_checkpoint  # noqa: E402
from brrt.learning.finetune import (  # noqa: E402
    FinetuneSettings, SceneSplit, _baselines, _train_one, linear_reference, scene_split)

BASE = {"frame": "world", "output_offset": "none", "feature_norm": False, "weight_decay": 0.0, "mirror_augment": False,
        "reverse_augment": False}
VARIANTS: dict[str, dict] = {
    "world (the paper)": {},
    "world + feature_norm": {"feature_norm": True},
    "world + segment + feature_norm": {"output_offset": "segment", "feature_norm": True},
    "problem": {"frame": "problem"},
    "problem + feature_norm": {"frame": "problem", "feature_norm": True},
    "problem + segment": {"frame": "problem", "output_offset": "segment"},
    "problem + segment + feature_norm": {"frame": "problem", "output_offset": "segment", "feature_norm": True},
    "problem + segment + feature_norm + wd 1e-3": {"frame": "problem", "output_offset": "segment",
                                                    "feature_norm": True, "weight_decay": 1e-3},  # fmt: skip
    "problem + segment + feature_norm + mirror": {"frame": "problem", "output_offset": "segment",
                                                   "feature_norm": True, "mirror_augment": True},  # fmt: skip
}
DEFAULT_ROW = "the stage's settings (conf/finetune/default.yaml)"  # added in main(), read from the conf


def _fit(ds, voxnet, s: FinetuneSettings, split: SceneSplit, seeds: int, b: float) -> dict:
    """``seeds`` fits of one setting on one split (only the new layers' initialization and the batch order
    change with the seed): mean and range of the best validation loss, the test error and its ratio."""
    val, test, epochs = [], [], []
    for k in range(seeds):
        _, h = _train_one("frozen", ds, voxnet, dataclasses.replace(s, seed=s.seed + k), split, s.epochs, s.patience,
                          progress=False)  # fmt: skip
        val.append(float(h["best_val_loss"]))
        test.append(float(h["test_error_m"]))
        epochs.append(int(h["epochs_run"]))
    t = np.asarray(test)
    return {"best_val_loss": float(np.mean(val)), "val_losses": val, "test_error_m": float(t.mean()),
            "test_errors_m": test, "ratio": float(t.mean() / b),
            "ratio_range": [float(t.min() / b), float(t.max() / b)], "epochs_run": epochs}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data", help="the pipeline's data folder (default data/)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports",
                    help="folder for the report (default reports/, where the committed one is replaced)")
    ap.add_argument("--seeds", type=_portable.at_least(1), default=3,
                    help="fits per variant (initialization seeds; default 3)")
    ap.add_argument("--per-scene", default="1,2,3", help="problems per training scene for the second table ('' skips)")
    a = ap.parse_args(argv)
    per_scene = _portable.number_list(ap, a.per_scene, "--per-scene")
    if any(k < 1 for k in per_scene):
        ap.error(f"--per-scene: each a number of problems >= 1, got {a.per_scene!r}")
    conf = yaml.safe_load((ROOT / "conf" / "finetune" / "default.yaml").read_text())
    default = dataclasses.replace(from_mapping(FinetuneSettings, conf, "finetune"), ablations=False)
    ds = load_label_dataset(a.data / "labels" / "train")
    voxnet, _, _ = load_checkpoint(a.data / "pretrain" / "voxnet.pt")
    split = scene_split(ds, default.test_fraction, default.val_fraction, default.seed)  # the stage's split
    b = _baselines(ds, split.train, split.test)["segment_even"]
    lin = linear_reference(ds, split.train, split.test)
    variants = {**VARIANTS, DEFAULT_ROW: {k: getattr(default, k) for k in BASE}}
    rows = []
    for name, kw in variants.items():
        t0 = time.perf_counter()
        row = {"variant": name, "settings": {**BASE, **kw}, "segment_even_m": b, "linear_start_goal_m": lin,
               **_fit(ds, voxnet, dataclasses.replace(default, **{**BASE, **kw}), split, a.seeds, b),
               "time_s": time.perf_counter() - t0}  # fmt: skip
        rows.append(row)
        print(f"{name:44s} val {row['best_val_loss']:.5f}  test {row['test_error_m']:.4f} m  ratio {row['ratio']:.3f}"
              f" ({row['ratio_range'][0]:.3f}-{row['ratio_range'][1]:.3f}; {row['time_s']:.0f} s)",
              flush=True)  # fmt: skip
    curve = []
    gi = ds.grid_index
    for k in per_scene:
        rng = np.random.default_rng(k)  # the same k problems of each scene whatever else runs
        keep = np.sort(np.concatenate([rng.permutation(split.train[gi[split.train] == sc])[:k]
                                       for sc in np.unique(gi[split.train])]))  # fmt: skip
        t0 = time.perf_counter()
        c = {"per_scene": k, "n_train": int(len(keep)),
             **_fit(ds, voxnet, default, SceneSplit(keep, split.val, split.test), a.seeds, b),
             "time_s": time.perf_counter() - t0}  # fmt: skip
        curve.append(c)
        print(f"{k} per scene ({len(keep)} problems): val {c['best_val_loss']:.5f}  test {c['test_error_m']:.4f} m  "
              f"ratio {c['ratio']:.3f} ({c['ratio_range'][0]:.3f}-{c['ratio_range'][1]:.3f})", flush=True)  # fmt: skip
    out = {"n_train": int(len(split.train)), "n_val": int(len(split.val)), "n_test": int(len(split.test)),
           "seeds": a.seeds, "labels_settings_key": ds.meta.get("settings_key"), "rows": rows,
           "per_scene": curve}  # fmt: skip
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(a.out / "finetune_heads.json", json.dumps(out, indent=2, sort_keys=True) + "\n")
    lines = [
        f"# Fine-tuning heads (frozen features; {out['n_train']} train / {out['n_val']} val / "
        f"{out['n_test']} test problems)",
        "", f"Written by `benchmarks/finetune_heads.py --seeds {a.seeds}`: each row is the mean of {a.seeds} fits "
        "(new layers initialized and batches shuffled by seeds 0, 1, ...; the same split), the range over them "
        "in brackets. Chosen on `val loss`; the test columns are for reading only.", "",
        "| variant | val loss | test error (m) | / segment_even | start/goal-only fit (m) |", "|---|---|---|---|---|",
    ]  # fmt: skip
    for row in rows:
        lines.append(f"| {row['variant']} | {row['best_val_loss']:.5f} | {row['test_error_m']:.4f} | "
                     f"{row['ratio']:.3f} [{row['ratio_range'][0]:.3f}, {row['ratio_range'][1]:.3f}] | "
                     f"{row['linear_start_goal_m']:.4f} |")  # fmt: skip
    if curve:
        n_sc = len(np.unique(gi[split.train]))
        lines += ["", f"## The default settings on fewer problems per training scene ({n_sc} scenes)", "",
                  "| problems per scene | training problems | val loss | test error (m) | / segment_even |",
                  "|---:|---:|---:|---:|---:|"]  # fmt: skip
        for c in curve:
            lines.append(f"| {c['per_scene']} | {c['n_train']} | {c['best_val_loss']:.5f} | {c['test_error_m']:.4f} | "
                         f"{c['ratio']:.3f} [{c['ratio_range'][0]:.3f}, {c['ratio_range'][1]:.3f}] |")  # fmt: skip
        default_row = next(row for row in rows if row["variant"] == DEFAULT_ROW)
        lines.append(f"| all | {out['n_train']} | {default_row['best_val_loss']:.5f} | "
                     f"{default_row['test_error_m']:.4f} | {default_row['ratio']:.3f} |")  # fmt: skip
    atomic_write_text(a.out / "finetune_heads.md", "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    import _portable  # the stages' AVX2 kernels: the committed draw's figures on every machine

    _portable.ensure()
    with _portable.one_line_errors():
        raise SystemExit(main())
