"""Stage `finetune`: the pretrained VoxNet fine-tuned into the bottleneck regressor (Patil et al., Sec. IV).

    python pipeline/finetune.py                          # as `dvc repro finetune` runs it
    python pipeline/finetune.py finetune.ablations=false # Hydra overrides over params.yaml

Reads ``data/labels/train`` (and ``data/labels/eval`` when present) and ``data/pretrain/voxnet.pt``; splits the
training problems by scene into test (1/10 of the scenes), validation (early stopping) and training; trains the
network with frozen convolutions (``brrt.learning.finetune``; ``finetune.head``: the paper's dense layers or
the heatmap head, ``python pipeline/finetune.py finetune.head=heatmap ...`` or ``dvc exp run -S finetune=heatmap``;
with the geodesic fields ``-S finetune=geodesic``, which reads ``robot.tool_radius``); runs the ablations when
``finetune.ablations``. Writes

* ``data/finetune/model.pt``: the checkpoint (config + weights; ``extra`` carries the label frame, the grid
  spec and the settings, so ``brrt predict`` needs nothing else);
* ``reports/finetune.json``: ``test_error_m``, ``errors_by_split``, ``baselines``, ``ablations``, sizes, parameter
  counts, times, ``head``;
* ``reports/finetune_history.csv`` (epoch, train_loss, val_loss, test_loss: the paper's Fig. 7) and
  ``reports/figures/finetune/learning_curve.png``.
"""

from __future__ import annotations

import io
import logging
import time
from pathlib import Path
from typing import Any

from brrt.atomic import atomic_directory, atomic_write_bytes, atomic_write_json, atomic_write_text
from brrt.config import from_mapping
from brrt.errors import BrrtInputError, ConfigError

try:
    from _stage import stage_main
except ImportError:  # imported as pipeline.finetune (tests)
    from pipeline._stage import stage_main

log = logging.getLogger("finetune")

HISTORY_COLUMNS = ("epoch", "train_loss", "val_loss", "test_loss")


def history_csv(hist: dict) -> str:
    lines = [",".join(HISTORY_COLUMNS)]
    for i in range(len(hist["epoch"])):
        lines.append(",".join([str(int(hist["epoch"][i]))] + [f"{hist[k][i]:.6g}" for k in HISTORY_COLUMNS[1:]]))
    return "\n".join(lines) + "\n"


def learning_curve_png(hist: dict, best_epoch: int, title: str) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for key, style in (("train_loss", "-"), ("val_loss", "--"), ("test_loss", "-")):
        ax.plot(hist["epoch"], hist[key], style, label=key.replace("_", " "), lw=1.4)
    ax.axvline(best_epoch, color="grey", lw=0.8, ls=":", label=f"best epoch {best_epoch}")
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE (normalized frame)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def _load_voxnet(path: Path):
    from brrt.learning.checkpoint import load_checkpoint
    from brrt.learning.voxnet import VoxNet

    model, _, _ = load_checkpoint(path)
    if not isinstance(model, VoxNet):
        raise BrrtInputError(f"{path}: expected a pretrained VoxNet checkpoint, got {type(model).__name__}")
    return model


def run(cfg: dict, repo: Path) -> dict[str, Any]:
    import torch

    from brrt.labelling.dataset import load_label_dataset
    from brrt.learning.checkpoint import save_checkpoint
    from brrt.learning.finetune import PAPER_PARAMS, FinetuneSettings, finetune, fit_settings, run_ablations
    from brrt.learning.train import resolve_device

    if "finetune" not in cfg:
        raise ConfigError("config section 'finetune' is missing (conf/config.yaml needs `- finetune: default`)")
    s = from_mapping(FinetuneSettings, cfg["finetune"], "finetune")
    resolve_device(s.device, "finetune.device")  # fail before anything is read
    data = repo / cfg["paths"]["data"]
    reports = repo / cfg["paths"]["reports"]
    labels_dir = data / "labels"
    ds = load_label_dataset(labels_dir, "train")
    eval_ds = load_label_dataset(labels_dir, "eval") if (labels_dir / "eval").is_dir() else None
    if eval_ds is not None and eval_ds.frame != ds.frame:
        raise BrrtInputError(f"{labels_dir}: the train and eval splits use different normalized frames")
    tool_radius = None
    if s.geodesic:  # the fields' free space is the tool's: the robot's tool radius
        try:
            tool_radius = float(cfg["robot"]["tool_radius"])
        except (KeyError, TypeError, ValueError):
            raise ConfigError("config key 'robot.tool_radius' (a length in m) is needed by "
                              "'finetune.geodesic'") from None
    voxnet = _load_voxnet(data / "pretrain" / "voxnet.pt")
    torch.set_num_threads(s.threads)

    t0 = time.perf_counter()
    model, res = finetune(ds, voxnet, s, eval_ds=eval_ds, tool_radius=tool_radius)
    ablations = run_ablations(ds, voxnet, s, main=res, tool_radius=tool_radius) if s.ablations else {}
    total_time = time.perf_counter() - t0
    best_baseline = min(res["baselines"], key=res["baselines"].get)
    report: dict[str, Any] = {
        "test_error_m": res["test_error_m"],
        "baselines": res["baselines"],
        "best_baseline": best_baseline,
        "ratio_to_best_baseline": res["test_error_m"] / res["baselines"][best_baseline],
        "errors_by_split": res["errors_by_split"],
        "reference": res["reference"],
        "ablations": ablations,
        "n_train": res["split"]["train"],
        "n_val": res["split"]["val"],
        "n_test": res["split"]["test"],
        "split": res["split"],
        "params": res["params"],
        "trainable_params": res["trainable_params"],
        "paper_params": PAPER_PARAMS,
        "train_time_s": round(res["train_time_s"], 2),
        "total_time_s": round(total_time, 2),
        "epochs_run": res["epochs_run"],
        "best_epoch": res["best_epoch"],
        "stopped_early": res["stopped_early"],
        "feature_cache": res["feature_cache"],
        "device": s.device,
        "head": s.head,
        "n_labels": ds.n_labels,
    }
    # the fields' lengths in metres (the model's config holds them in normalized units)
    geodesic = {"tool_radius_m": tool_radius, "tau_m": s.geodesic_tau} if s.geodesic else None
    if geodesic:
        report["geodesic"] = geodesic
    if "eval" in res:
        report["eval_split"] = res["eval"]
    extra = {
        "label_frame": ds.frame.to_dict(),
        "grid": ds.meta.get("grid"),
        "n_labels": ds.n_labels,
        "inputs": "start xyz, goal xyz in the label frame (x_n = (x - centre) / half_extent)",
        "outputs": "n_labels bottleneck points xyz, ordered start to goal, in the label frame",
        "finetune": fit_settings(s),
        "test_error_m": res["test_error_m"],
        "baselines": res["baselines"],
        "labels_settings_key": ds.meta.get("settings_key"),
    }
    if geodesic:
        extra["geodesic"] = geodesic
    with atomic_directory(data / "finetune") as tmp:
        save_checkpoint(tmp / "model.pt", model, model.config, extra)
    atomic_write_json(reports / "finetune.json", report)
    atomic_write_text(reports / "finetune_history.csv", history_csv(res["history"]))
    head = f"{s.head} head{' + geodesic fields' if s.geodesic else ''}"
    title = (f"fine-tune ({head}, frozen convs): test {res['test_error_m'] * 100:.1f} cm, best baseline "
             f"{best_baseline} {res['baselines'][best_baseline] * 100:.1f} cm")  # fmt: skip
    atomic_write_bytes(reports / "figures" / "finetune" / "learning_curve.png",
                       learning_curve_png(res["history"], res["best_epoch"], title))  # fmt: skip
    log.info(
        "finetune: test error %.4f m (best baseline %s %.4f m) on %d test problems; %d params (%d trainable; "
        "the paper: %d); %d epochs, %.1f s; total with ablations %.1f s",
        res["test_error_m"], best_baseline, res["baselines"][best_baseline], res["split"]["test"], res["params"],
        res["trainable_params"], PAPER_PARAMS, res["epochs_run"], res["train_time_s"], total_time,
    )  # fmt: skip
    return report


if __name__ == "__main__":
    stage_main(run, "finetune")
