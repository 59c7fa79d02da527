"""Training loops shared by the pretrain and finetune stages: a softmax classifier and an MSE regressor.

Both loops are deterministic for a given ``seed`` on the CPU: they run inside :func:`torch.random.fork_rng`
(the caller's RNG state is left untouched), seed it, switch on ``torch.use_deterministic_algorithms``
(``warn_only``) and use ``threads`` intra-op threads, restoring the previous settings on exit. Batches are
drawn with an explicit ``torch.Generator``; dropout draws from the seeded global generator.

Datasets are ``torch.utils.data.Dataset`` objects whose items are tuples ``(*inputs, target)``; the model is
called as ``model(*inputs)``. A :class:`~torch.utils.data.TensorDataset` is batched by fancy indexing (fast);
any other dataset goes through a ``DataLoader`` without workers.

``device``: ``"cpu"`` (default) or ``"cuda"`` / ``"cuda:N"``; asking for CUDA where it is not available is a
:class:`BrrtInputError`, never a silent fallback.
"""

from __future__ import annotations

import contextlib
import copy
import logging
import math
import time
from dataclasses import dataclass
from typing import Any, Iterator, Literal, Optional, Sequence

import numpy as np
import torch
from torch import nn
from torch.utils.data import DataLoader, Dataset, Subset, TensorDataset

from brrt.config import check_seed
from brrt.errors import BrrtInputError, ConfigError
from brrt.progress import progress_bar

__all__ = [
    "PretrainSettings",
    "resolve_device",
    "deterministic",
    "train_classifier",
    "train_regressor",
    "predict_logits",
    "predict_classes",
    "confusion_matrix",
]

log = logging.getLogger(__name__)

Optimizer = Literal["adam", "sgd"]


@dataclass(frozen=True)
class PretrainSettings:
    """The ``pretrain`` config section: synthetic object set and VoxNet classifier training."""

    n_per_class_train: int = 120
    n_per_class_test: int = 30
    views: int = 3
    classes: Optional[tuple[str, ...]] = None  # None: every class of brrt.learning.objects.CLASS_NAMES
    epochs: int = 20
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 0.0
    optimizer: Optimizer = "adam"
    seed: int = 0
    threads: int = 2
    device: str = "cpu"
    save_dataset: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "seed", check_seed(self.seed, "pretrain.seed"))
        for name in ("n_per_class_train", "n_per_class_test", "views", "epochs", "batch_size", "threads"):
            if getattr(self, name) < 1:
                raise ConfigError(f"config key 'pretrain.{name}' must be at least 1, got {getattr(self, name)}")
        if not self.lr > 0:
            raise ConfigError(f"config key 'pretrain.lr' must be positive, got {self.lr}")
        if self.weight_decay < 0:
            raise ConfigError(f"config key 'pretrain.weight_decay' must be >= 0, got {self.weight_decay}")
        if self.classes is not None and len(self.classes) < 2:
            raise ConfigError("config key 'pretrain.classes' needs at least two classes (or null for all)")
        if self.classes is not None and len(set(self.classes)) < len(self.classes):
            raise ConfigError(f"config key 'pretrain.classes' names a class twice: {list(self.classes)}")
        if self.classes is not None:
            from brrt.learning.objects import CLASS_NAMES

            unknown = [c for c in self.classes if c not in CLASS_NAMES]
            if unknown:
                raise ConfigError(f"config key 'pretrain.classes': unknown object class {unknown[0]!r} "
                                  f"(known: {', '.join(CLASS_NAMES)})")  # fmt: skip
        if not (self.device == "cpu" or self.device == "cuda" or self.device.startswith("cuda:")):
            raise ConfigError(f"config key 'pretrain.device': 'cpu', 'cuda' or 'cuda:N', got {self.device!r}")


# ------------------------------------------------------------------------------------------ plumbing
def resolve_device(device: str | torch.device = "cpu", key: str | None = None) -> torch.device:
    """``torch.device`` for a setting; CUDA requested but unavailable is a clear error, which names the config
    ``key`` the setting came from when one is given (``"pretrain.device"``)."""
    what = f"config key '{key}': device" if key else "device"
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as exc:
        raise BrrtInputError(f"{what} {device!r}: not a torch device ({exc})") from exc
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            raise BrrtInputError(f"{what} {str(device)!r} requested but CUDA is not available on this machine")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise BrrtInputError(f"{what} {str(device)!r}: only {torch.cuda.device_count()} CUDA device(s) here")
    elif dev.type != "cpu":
        raise BrrtInputError(f"{what} {str(device)!r}: only 'cpu' and 'cuda[:N]' are supported")
    return dev


@contextlib.contextmanager
def deterministic(seed: int, threads: int | None = None, device: torch.device | None = None) -> Iterator[None]:
    """Seeded, deterministic torch inside the block; the caller's RNG state and settings are restored after."""
    devices = [device] if device is not None and device.type == "cuda" else []
    prev_threads = torch.get_num_threads()
    prev_det = torch.are_deterministic_algorithms_enabled()
    prev_warn = torch.is_deterministic_algorithms_warn_only_enabled()
    prev_bench = torch.backends.cudnn.benchmark
    with torch.random.fork_rng(devices=devices):
        try:
            if threads is not None:
                if threads < 1:
                    raise BrrtInputError(f"threads: must be at least 1, got {threads}")
                torch.set_num_threads(int(threads))
            torch.use_deterministic_algorithms(True, warn_only=True)
            torch.backends.cudnn.benchmark = False
            torch.manual_seed(int(seed))
            yield
        finally:
            torch.set_num_threads(prev_threads)
            torch.use_deterministic_algorithms(prev_det, warn_only=prev_warn)
            torch.backends.cudnn.benchmark = prev_bench


def _n_items(ds: Dataset) -> int:
    try:
        return len(ds)  # type: ignore[arg-type]
    except TypeError as exc:
        raise BrrtInputError("training data: the dataset must have a length") from exc


def _batches(
    ds: Dataset, batch_size: int, shuffle: bool, generator: torch.Generator | None
) -> Iterator[tuple[torch.Tensor, ...]]:
    n = _n_items(ds)
    if isinstance(ds, TensorDataset):
        order = torch.randperm(n, generator=generator) if shuffle else torch.arange(n)
        for i in range(0, n, batch_size):
            idx = order[i : i + batch_size]
            yield tuple(t[idx] for t in ds.tensors)
        return
    loader = DataLoader(ds, batch_size=batch_size, shuffle=shuffle, generator=generator, num_workers=0)
    for batch in loader:
        yield tuple(batch) if isinstance(batch, (tuple, list)) else (batch,)


def _split(batch: Sequence[torch.Tensor], device: torch.device) -> tuple[list[torch.Tensor], torch.Tensor]:
    if len(batch) < 2:
        raise BrrtInputError("training data: every item must be a tuple (*inputs, target)")
    *inputs, target = (t.to(device, non_blocking=True) for t in batch)
    return inputs, target


def _optimizer(model: nn.Module, kind: str, lr: float, weight_decay: float) -> torch.optim.Optimizer:
    params = [p for p in model.parameters() if p.requires_grad]
    if not params:
        raise BrrtInputError("training: the model has no trainable parameters")
    if kind == "adam":
        return torch.optim.Adam(params, lr=lr, weight_decay=weight_decay)
    if kind == "sgd":
        return torch.optim.SGD(params, lr=lr, momentum=0.9, weight_decay=weight_decay)
    raise BrrtInputError(f"optimizer: 'adam' or 'sgd', got {kind!r}")


def _check_common(epochs: int, batch_size: int, lr: float) -> None:
    if epochs < 1:
        raise BrrtInputError(f"epochs: must be at least 1, got {epochs}")
    if batch_size < 1:
        raise BrrtInputError(f"batch_size: must be at least 1, got {batch_size}")
    if not (lr > 0 and math.isfinite(lr)):
        raise BrrtInputError(f"lr: must be a positive number, got {lr}")


def check_finite_loss(loss: float, epoch: int, lr: float) -> None:
    """Stop a fit whose training loss is no longer finite: it has diverged, and every later epoch would only spend
    time before a NaN checkpoint or a failure far from its cause."""
    if not math.isfinite(loss):
        raise BrrtInputError(f"the fit diverged: training loss {loss} at epoch {epoch} with learning rate {lr:g} "
                             "(lower the stage's lr)")  # fmt: skip


def _bar(total: int, desc: str, progress: bool | None):
    # progress None: a tqdm bar on a TTY, plain log lines otherwise (brrt.progress)
    return progress_bar(total, desc, "batch", progress, leave=False)


# ------------------------------------------------------------------------------------------ classifier
@torch.no_grad()
def _evaluate_classifier(
    model: nn.Module, ds: Dataset, batch_size: int, device: torch.device
) -> tuple[float, float, torch.Tensor]:
    model.eval()
    total_loss, correct, n, preds = 0.0, 0, 0, []
    for batch in _batches(ds, batch_size, False, None):
        inputs, y = _split(batch, device)
        logits = model(*inputs)
        total_loss += float(nn.functional.cross_entropy(logits, y, reduction="sum"))
        p = logits.argmax(dim=1)
        correct += int((p == y).sum())
        n += int(y.numel())
        preds.append(p.cpu())
    if n == 0:
        raise BrrtInputError("evaluation: empty dataset")
    return total_loss / n, correct / n, torch.cat(preds)


def train_classifier(
    model: nn.Module,
    train_ds: Dataset,
    test_ds: Dataset | None = None,
    *,
    epochs: int = 20,
    lr: float = 1e-3,
    batch_size: int = 64,
    optimizer: str = "adam",
    weight_decay: float = 0.0,
    seed: int = 0,
    threads: int | None = None,
    device: str | torch.device = "cpu",
    progress: bool | None = None,
) -> dict[str, list[float]]:
    """Train ``model`` (logits out) with softmax cross-entropy; evaluate ``test_ds`` after every epoch.

    Returns the history ``{"epoch", "train_loss", "train_accuracy", "test_loss", "test_accuracy",
    "epoch_time_s"}`` (lists, one entry per epoch; the test entries are NaN without ``test_ds``). The train
    figures are running averages over the epoch (dropout on). The model is left on ``device`` in eval mode.
    """
    _check_common(epochs, batch_size, lr)
    dev = resolve_device(device)
    n_train = _n_items(train_ds)
    if n_train == 0:
        raise BrrtInputError("train_classifier: empty training set")
    keys = ("epoch", "train_loss", "train_accuracy", "test_loss", "test_accuracy", "epoch_time_s")
    hist: dict[str, list[float]] = {k: [] for k in keys}
    with deterministic(seed, threads, dev):
        model.to(dev)
        opt = _optimizer(model, optimizer, lr, weight_decay)
        gen = torch.Generator().manual_seed(int(seed))
        n_batches = math.ceil(n_train / batch_size)
        for epoch in range(1, epochs + 1):
            t0 = time.perf_counter()
            model.train()
            total_loss, correct, n = 0.0, 0, 0
            with _bar(n_batches, f"epoch {epoch}/{epochs}", progress) as bar:
                for batch in _batches(train_ds, batch_size, True, gen):
                    inputs, y = _split(batch, dev)
                    logits = model(*inputs)
                    loss = nn.functional.cross_entropy(logits, y)
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    opt.step()
                    total_loss += loss.item() * int(y.numel())
                    correct += int((logits.argmax(1) == y).sum())
                    n += int(y.numel())
                    bar.update(1)
            check_finite_loss(total_loss / n, epoch, lr)
            test_loss, test_acc = float("nan"), float("nan")
            if test_ds is not None:
                test_loss, test_acc, _ = _evaluate_classifier(model, test_ds, max(batch_size, 128), dev)
            dt = time.perf_counter() - t0
            for key, val in zip(hist, (epoch, total_loss / n, correct / n, test_loss, test_acc, dt)):
                hist[key].append(float(val))
            log.info(
                "epoch %d/%d  train loss %.4f acc %.3f  test loss %.4f acc %.3f  (%.1f s)",
                epoch, epochs, total_loss / n, correct / n, test_loss, test_acc, dt,
            )  # fmt: skip
    model.eval()
    return hist


@torch.no_grad()
def predict_logits(
    model: nn.Module, ds: Dataset, *, batch_size: int = 128, device: str | torch.device = "cpu"
) -> np.ndarray:
    """Model outputs for every item of ``ds`` (the inputs of each ``(*inputs, target)`` item), eval mode."""
    dev = resolve_device(device)
    model.to(dev).eval()
    outs = [model(*_split(batch, dev)[0]).float().cpu() for batch in _batches(ds, batch_size, False, None)]
    if not outs:
        raise BrrtInputError("prediction: empty dataset")
    return torch.cat(outs).numpy()


def predict_classes(
    model: nn.Module, ds: Dataset, *, batch_size: int = 128, device: str | torch.device = "cpu"
) -> np.ndarray:
    """Arg-max class of every item of ``ds`` (int64 array), model in eval mode."""
    return predict_logits(model, ds, batch_size=batch_size, device=device).argmax(axis=1).astype(np.int64)


def confusion_matrix(labels: Any, predictions: Any, n_classes: int) -> np.ndarray:
    """``(n_classes, n_classes)`` int64 counts, rows = true class, columns = predicted class."""
    y = np.asarray(labels, dtype=np.int64).ravel()
    p = np.asarray(predictions, dtype=np.int64).ravel()
    if y.shape != p.shape:
        raise BrrtInputError(f"confusion_matrix: {y.size} labels but {p.size} predictions")
    if y.size and (min(y.min(), p.min()) < 0 or max(y.max(), p.max()) >= n_classes):
        raise BrrtInputError(f"confusion_matrix: class index outside [0, {n_classes})")
    return np.bincount(y * n_classes + p, minlength=n_classes * n_classes).reshape(n_classes, n_classes)


# ------------------------------------------------------------------------------------------ regressor
@torch.no_grad()
def _evaluate_mse(model: nn.Module, ds: Dataset, batch_size: int, device: torch.device) -> float:
    model.eval()
    total, n = 0.0, 0
    for batch in _batches(ds, batch_size, False, None):
        inputs, y = _split(batch, device)
        out = model(*inputs)
        total += float(nn.functional.mse_loss(out, y, reduction="sum"))
        n += int(y.numel())
    if n == 0:
        raise BrrtInputError("evaluation: empty validation set")
    return total / n  # mean squared error per element, as mse_loss


def train_regressor(
    model: nn.Module,
    train_ds: Dataset,
    val_ds: Dataset | None = None,
    *,
    val_fraction: float = 0.1,
    epochs: int = 100,
    lr: float = 1e-3,
    batch_size: int = 32,
    patience: int = 10,
    min_delta: float = 0.0,
    weight_decay: float = 0.0,
    restore_best: bool = True,
    seed: int = 0,
    threads: int | None = None,
    device: str | torch.device = "cpu",
    progress: bool | None = None,
) -> dict[str, Any]:
    """Train with MSE and Adam; early stopping on a validation split.

    Without ``val_ds`` a seeded random ``val_fraction`` of ``train_ds`` is held out. Training stops when the
    validation loss has not improved by more than ``min_delta`` for ``patience`` epochs; with
    ``restore_best`` the weights of the best epoch are put back. Losses are the mean squared error per
    element (``mse_loss``) for training and the same for validation.

    Returns ``{"epoch", "train_loss", "val_loss", "epoch_time_s"}`` (lists) plus ``best_epoch``,
    ``best_val_loss``, ``stopped_early`` (bool), ``n_train``, ``n_val``.
    """
    _check_common(epochs, batch_size, lr)
    if patience < 1:
        raise BrrtInputError(f"patience: must be at least 1, got {patience}")
    dev = resolve_device(device)
    if val_ds is None:
        n = _n_items(train_ds)
        if not 0.0 < val_fraction < 1.0:
            raise BrrtInputError(f"val_fraction: must be in (0, 1), got {val_fraction}")
        n_val = max(1, int(round(val_fraction * n)))
        if n - n_val < 1:
            raise BrrtInputError(f"train_regressor: {n} items are too few to hold out a validation split")
        perm = torch.randperm(n, generator=torch.Generator().manual_seed(int(seed) + 1)).tolist()
        val_ds, train_ds = Subset(train_ds, perm[:n_val]), Subset(train_ds, sorted(perm[n_val:]))
        if all(isinstance(d.dataset, TensorDataset) for d in (val_ds, train_ds)):  # keep the fast path
            val_ds = TensorDataset(*(t[val_ds.indices] for t in val_ds.dataset.tensors))
            train_ds = TensorDataset(*(t[train_ds.indices] for t in train_ds.dataset.tensors))
    n_train, n_val = _n_items(train_ds), _n_items(val_ds)
    if n_train == 0 or n_val == 0:
        raise BrrtInputError("train_regressor: empty training or validation set")

    hist: dict[str, Any] = {k: [] for k in ("epoch", "train_loss", "val_loss", "epoch_time_s")}
    best_loss, best_epoch, best_state, since_best = math.inf, 0, None, 0
    stopped_early = False
    with deterministic(seed, threads, dev):
        model.to(dev)
        opt = _optimizer(model, "adam", lr, weight_decay)
        gen = torch.Generator().manual_seed(int(seed))
        n_batches = math.ceil(n_train / batch_size)
        for epoch in range(1, epochs + 1):
            t0 = time.perf_counter()
            model.train()
            total, n = 0.0, 0
            with _bar(n_batches, f"epoch {epoch}/{epochs}", progress) as bar:
                for batch in _batches(train_ds, batch_size, True, gen):
                    inputs, y = _split(batch, dev)
                    loss = nn.functional.mse_loss(model(*inputs), y)
                    opt.zero_grad(set_to_none=True)
                    loss.backward()
                    opt.step()
                    total += loss.item() * int(y.shape[0])
                    n += int(y.shape[0])
                    bar.update(1)
            check_finite_loss(total / n, epoch, lr)
            val_loss = _evaluate_mse(model, val_ds, max(batch_size, 128), dev)
            dt = time.perf_counter() - t0
            for key, val in zip(("epoch", "train_loss", "val_loss", "epoch_time_s"), (epoch, total / n, val_loss, dt)):
                hist[key].append(float(val))
            log.info("epoch %d/%d  train mse %.5f  val mse %.5f  (%.1f s)", epoch, epochs, total / n, val_loss, dt)
            if val_loss < best_loss - min_delta:
                best_loss, best_epoch, since_best = val_loss, epoch, 0
                if restore_best:
                    best_state = copy.deepcopy(model.state_dict())
            else:
                since_best += 1
                if since_best >= patience:
                    stopped_early = epoch < epochs
                    break
    if restore_best and best_state is not None:
        model.load_state_dict(best_state)
    model.eval()
    hist.update(best_epoch=best_epoch, best_val_loss=float(best_loss), stopped_early=bool(stopped_early),
                n_train=n_train, n_val=n_val)  # fmt: skip
    return hist

