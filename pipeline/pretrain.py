"""Stage `pretrain`: VoxNet on the synthetic 3D object set (the paper pretrains on Sydney Urban Objects).

    python pipeline/pretrain.py                         # as `dvc repro pretrain` runs it
    python pipeline/pretrain.py pretrain.epochs=5       # Hydra overrides over params.yaml

Builds the object set (``brrt.learning.objects``: train and held-out test *instances* from different seeds,
``views`` scans each), trains VoxNet with softmax cross-entropy, and writes

* ``data/pretrain/voxnet.pt`` (checkpoint carrying its config; ``extra`` has class names and metrics),
  ``data/pretrain/objects.npz`` (the dataset, when ``pretrain.save_dataset``);
* ``reports/pretrain.json`` (test accuracy on held-out objects, per class, view-voted, sizes, times),
  ``reports/pretrain_history.csv`` (loss and accuracy per epoch), ``reports/figures/pretrain/confusion.png``.
"""

from __future__ import annotations

import dataclasses
import io
import logging
import time
from pathlib import Path

import numpy as np

from brrt.atomic import atomic_directory, atomic_write_bytes, atomic_write_json, atomic_write_text
from brrt.config import from_mapping
from brrt.learning.checkpoint import save_checkpoint
from brrt.learning.objects import ObjectScanConfig, make_object_dataset
from brrt.learning.train import PretrainSettings, confusion_matrix, predict_logits, resolve_device, train_classifier
from brrt.learning.voxnet import VoxNet, VoxNetConfig

try:
    from _stage import stage_main
except ImportError:  # imported as pipeline.pretrain (tests)
    from pipeline._stage import stage_main

log = logging.getLogger("pretrain")

HISTORY_COLUMNS = ("epoch", "train_loss", "train_accuracy", "test_loss", "test_accuracy", "epoch_time_s")


def _history_csv(hist: dict) -> str:
    lines = [",".join(HISTORY_COLUMNS)]
    for i in range(len(hist["epoch"])):
        row = [str(int(hist["epoch"][i]))] + [f"{hist[k][i]:.6f}" for k in HISTORY_COLUMNS[1:]]
        lines.append(",".join(row))
    return "\n".join(lines) + "\n"


def _confusion_png(cm: np.ndarray, names: tuple[str, ...], accuracy: float) -> bytes:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = cm.sum(axis=1, keepdims=True)
    frac = cm / np.maximum(rows, 1)
    k = len(names)
    fig, ax = plt.subplots(figsize=(1.0 + 0.6 * k, 0.8 + 0.55 * k))
    im = ax.imshow(frac, vmin=0.0, vmax=1.0, cmap="Blues")
    for i in range(k):
        for j in range(k):
            if cm[i, j]:
                ax.text(j, i, str(cm[i, j]), ha="center", va="center", fontsize=7,
                        color="white" if frac[i, j] > 0.5 else "black")  # fmt: skip
    ax.set_xticks(range(k), names, rotation=45, ha="right", fontsize=8)
    ax.set_yticks(range(k), names, fontsize=8)
    ax.set_xlabel("predicted")
    ax.set_ylabel("true")
    ax.set_title(f"VoxNet on held-out synthetic objects (accuracy {accuracy:.3f})", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="fraction of the true class")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def run(cfg: dict, repo: Path) -> None:
    import torch
    from torch.utils.data import TensorDataset

    s = from_mapping(PretrainSettings, cfg["pretrain"], "pretrain")
    resolve_device(s.device, "pretrain.device")  # fail before the dataset is built
    torch.set_num_threads(s.threads)
    data_dir = repo / cfg["paths"]["data"] / "pretrain"
    reports = repo / cfg["paths"]["reports"]
    scan = ObjectScanConfig()

    # train and test instances come from independent seed streams: different objects, not just views
    train_ss, test_ss = np.random.SeedSequence(s.seed).spawn(2)
    t0 = time.perf_counter()
    # scans run in this process: open3d's ray caster already uses every core (2 processes were slower)
    x_train, y_train, names = make_object_dataset(
        s.n_per_class_train, np.random.default_rng(train_ss), views=s.views, classes=s.classes, config=scan
    )
    x_test, y_test, _ = make_object_dataset(
        s.n_per_class_test, np.random.default_rng(test_ss), views=s.views, classes=s.classes, config=scan
    )
    dataset_time = time.perf_counter() - t0
    log.info(
        "object set: %d train + %d test scans of %d classes in %.1f s",
        len(x_train), len(x_test), len(names), dataset_time,
    )  # fmt: skip

    train_ds = TensorDataset(torch.from_numpy(x_train), torch.from_numpy(y_train))
    test_ds = TensorDataset(torch.from_numpy(x_test), torch.from_numpy(y_test))
    torch.manual_seed(s.seed)  # the initial weights
    model = VoxNet(VoxNetConfig(n_classes=len(names), in_shape=scan.grid_shape))
    t1 = time.perf_counter()
    hist = train_classifier(
        model, train_ds, test_ds, epochs=s.epochs, lr=s.lr, batch_size=s.batch_size, optimizer=s.optimizer,
        weight_decay=s.weight_decay, seed=s.seed, threads=s.threads, device=s.device,
    )  # fmt: skip
    train_time = time.perf_counter() - t1

    logits = predict_logits(model, test_ds, device=s.device)
    pred = logits.argmax(axis=1)
    cm = confusion_matrix(y_test, pred, len(names))
    accuracy = float((pred == y_test).mean())
    per_class = {n: float(cm[i, i] / max(1, cm[i].sum())) for i, n in enumerate(names)}
    # VoxNet-style voting: average the logits of an instance's views
    voted = logits.reshape(-1, s.views, len(names)).mean(axis=1).argmax(axis=1)
    voted_acc = float((voted == y_test[:: s.views]).mean())
    model.cpu()

    report = {
        "test_accuracy": accuracy,
        "test_accuracy_voted": voted_acc,
        "per_class_accuracy": per_class,
        "class_names": list(names),
        "params": model.param_count(),
        "n_train": int(len(x_train)),
        "n_test": int(len(x_test)),
        "n_train_instances": int(len(x_train) // s.views),
        "n_test_instances": int(len(x_test) // s.views),
        "views": s.views,
        "epochs": s.epochs,
        "final_train_accuracy": hist["train_accuracy"][-1],
        "dataset_time_s": round(dataset_time, 2),
        "train_time_s": round(train_time, 2),
        "device": s.device,
    }
    extra = {
        "class_names": list(names),
        "test_accuracy": accuracy,
        "pretrain": dataclasses.asdict(s),
        "scan": dataclasses.asdict(scan),
    }
    with atomic_directory(data_dir) as tmp:
        save_checkpoint(tmp / "voxnet.pt", model, model.config, extra)
        if s.save_dataset:
            buf = io.BytesIO()
            np.savez_compressed(
                buf, x_train=x_train, y_train=y_train, x_test=x_test, y_test=y_test,
                class_names=np.array(names), views=np.int64(s.views),
            )  # fmt: skip
            atomic_write_bytes(tmp / "objects.npz", buf.getvalue())
    atomic_write_json(reports / "pretrain.json", report)
    atomic_write_text(reports / "pretrain_history.csv", _history_csv(hist))
    atomic_write_bytes(reports / "figures" / "pretrain" / "confusion.png", _confusion_png(cm, names, accuracy))
    log.info(
        "pretrain: test accuracy %.3f (voted %.3f) on %d held-out scans; %d params; data %.0f s, training %.0f s",
        accuracy, voted_acc, len(x_test), report["params"], dataset_time, train_time,
    )  # fmt: skip


if __name__ == "__main__":
    stage_main(run, "pretrain")
