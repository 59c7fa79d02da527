"""Which fine-tuning head? The frozen-feature fine-tune of the ``finetune`` stage under each input frame / head option.

    .venv/bin/python benchmarks/finetune_heads.py          # after `dvc repro finetune` (needs data/labels, data/pretrain)

Trains the paper's network (pretrained VoxNet convolutions frozen, new dense layers, start + goal before the last
layer) on the stage's label dataset and split (``conf/finetune/default.yaml`` settings, no ablations) once per
variant below, and reports the best validation loss (normalized MSE, what the defaults were chosen on), the test
error in metres (matched, order-free) and its ratio to the best baseline, next to a start/goal-only affine fit.
Each variant takes 15-30 s on 2 cores. Writes ``reports/finetune_heads.{json,md}``; nothing is asserted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from brrt.config import from_mapping  # noqa: E402
from brrt.labelling.dataset import load_label_dataset  # noqa: E402
from brrt.learning.checkpoint import load_checkpoint  # noqa: E402
from brrt.learning.finetune import FinetuneSettings, finetune  # noqa: E402

BASE = {"frame": "world", "output_offset": "none", "feature_norm": False, "weight_decay": 0.0, "mirror_augment": False}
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


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data")
    ap.add_argument("--out", type=Path, default=ROOT / "reports")
    a = ap.parse_args(argv)
    conf = yaml.safe_load((ROOT / "conf" / "finetune" / "default.yaml").read_text())
    default = from_mapping(FinetuneSettings, conf, "finetune")
    ds = load_label_dataset(a.data / "labels" / "train")
    voxnet, _, _ = load_checkpoint(a.data / "pretrain" / "voxnet.pt")
    rows = []
    for name, kw in VARIANTS.items():
        s = dataclasses.replace(default, ablations=False, **{**BASE, **kw})
        t0 = time.perf_counter()
        _, r = finetune(ds, voxnet, s, progress=False)
        b = r["baselines"]["segment_even"]
        row = {"variant": name, "settings": {**BASE, **kw}, "best_val_loss": r["best_val_loss"],
               "test_error_m": r["test_error_m"], "segment_even_m": b, "ratio": r["test_error_m"] / b,
               "linear_start_goal_m": r["reference"]["linear_start_goal"], "epochs_run": r["epochs_run"],
               "time_s": time.perf_counter() - t0}  # fmt: skip
        rows.append(row)
        print(f"{name:44s} val {row['best_val_loss']:.5f}  test {row['test_error_m']:.4f} m  ratio {row['ratio']:.3f}"
              f"  ({row['epochs_run']} epochs, {row['time_s']:.0f} s)", flush=True)  # fmt: skip
    out = {"n_train": r["split"]["train"], "n_val": r["split"]["val"], "n_test": r["split"]["test"],
           "labels_settings_key": ds.meta.get("settings_key"), "rows": rows}  # fmt: skip
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "finetune_heads.json").write_text(json.dumps(out, indent=2, sort_keys=True) + "\n")
    lines = [
        f"# Fine-tuning heads (frozen features; {out['n_train']} train / {out['n_val']} val / {out['n_test']} test problems)",
        "", "Written by `benchmarks/finetune_heads.py`. Chosen on `val loss`; the test columns are for reading only.", "",
        "| variant | val loss | test error (m) | / segment_even | start/goal-only fit (m) | epochs |", "|---|---|---|---|---|---|",
    ]  # fmt: skip
    for row in rows:
        lines.append(f"| {row['variant']} | {row['best_val_loss']:.5f} | {row['test_error_m']:.4f} | {row['ratio']:.3f} | "
                     f"{row['linear_start_goal_m']:.4f} | {row['epochs_run']} |")  # fmt: skip
    (a.out / "finetune_heads.md").write_text("\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
