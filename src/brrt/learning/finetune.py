"""Fine-tuning the pretrained VoxNet into the bottleneck regressor (Patil et al.'s transfer learning).

The procedure (:func:`finetune`):

1. **Splits by scene.** The label dataset's *training* problems are split into a test set and a training pool
   by scene (``test_fraction`` of the scenes, seeded), so the problems of one scene never straddle train and
   test (they share a grid; a per-problem split would test on seen grids). From the pool, ``val_fraction`` of
   the scenes are held out again for early stopping: the test split is never looked at while training.
2. **Network.** :class:`~brrt.learning.voxnet.BottleneckNet`: VoxNet's convolutions (copied from the pretrained
   checkpoint, frozen: ``requires_grad`` False), a new ``Linear(6912 -> 128)`` + ReLU + dropout, concatenation
   of the normalized start and goal (6 numbers), a new ``Linear(134 -> 9)`` with linear outputs.
3. **Training.** MSE on the normalized targets, Adam (lr 1e-3), up to ``epochs`` epochs, early stopping on the
   validation loss (``patience``), the best epoch's weights restored. With frozen features and
   ``cache_features`` (the default) the convolutional features of every scene are computed once, in eval mode,
   and only the two dense layers run per step: the same network and gradients, minus the feature dropout
   (a frozen layer is a fixed feature extractor) and about 50 times faster on a CPU.
4. **Scores.** :func:`brrt.learning.metrics.matched_error` in metres on the test split, against the baselines
   of :mod:`brrt.learning.metrics`; the same on the label dataset's ``eval`` split (held-out scenes of the
   evaluation families) when given.

``head`` "heatmap" replaces step 2's dense layers by :class:`~brrt.learning.heatmap.HeatmapNet`'s localizing
head (same inputs, outputs, frozen convolutions, loss and procedure; its cached features are conv2's lattice
before the pool). With ``geodesic`` that lattice also holds the grid's geodesic fields
(:mod:`brrt.learning.geodesic`; ``geodesic_tau`` their length scale and the robot's tool radius, both in metres,
which :func:`finetune` converts to the normalized frame of the label dataset).

Ablations (:func:`run_ablations`): ``scratch`` (random convolutions, all layers trained), ``frozen`` (the paper)
and ``tune_all`` (pretrained, then every layer trained), each on the whole training pool and on a subset of
``small_n`` problems (whole scenes), all scored on the same test split, all with the same augmentation
(``ablation_mirror_augment``, ``ablation_reverse_augment``), so the three modes are compared like with like.

Augmentation (:func:`tensor_dataset`): ``mirror_augment`` adds every training problem's mirror image in the x-z
plane; ``reverse_augment`` adds every training problem (mirror images included) from its goal to its start, with
its labels in reverse order (:func:`reverse_problems`). Validation and test problems are never augmented.

Everything is deterministic for a seed on the CPU (:func:`brrt.learning.train.deterministic`).
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import math
import time
from dataclasses import dataclass
from typing import Any, Literal, Optional, Sequence

import numpy as np
import torch
from torch import nn
from torch.utils.data import TensorDataset

from brrt.config import check_seed
from brrt.errors import BrrtInputError, ConfigError
from brrt.labelling.dataset import LabelDataset, LabelFrame
from brrt.learning.metrics import baseline_errors, matched_error
from brrt.learning.train import check_finite_loss, deterministic, resolve_device
from brrt.learning.heatmap import BottleneckModel, HeatmapNet, HeatmapNetConfig
from brrt.learning.voxnet import BottleneckNet, BottleneckNetConfig, VoxNet, VoxNetConfig
from brrt.progress import progress_bar

__all__ = [
    "FinetuneSettings",
    "Mode",
    "MODES",
    "HEADS",
    "SceneSplit",
    "scene_split",
    "subset_by_scene",
    "tensor_dataset",
    "reverse_problems",
    "build_model",
    "fit",
    "predict_normalized",
    "evaluate_m",
    "linear_reference",
    "finetune",
    "run_ablations",
    "fit_settings",
    "PAPER_PARAMS",
]

log = logging.getLogger(__name__)

PAPER_PARAMS = 921_736
"""Parameter count Patil et al. report (VoxNet with a 40-way output; see :mod:`brrt.learning.voxnet`)."""

Mode = Literal["scratch", "frozen", "tune_all"]
MODES: tuple[str, ...] = ("scratch", "frozen", "tune_all")
HEADS: tuple[str, ...] = ("dense", "heatmap")
"""``finetune.head``: ``dense`` (the paper's dense layers, :class:`~brrt.learning.voxnet.BottleneckNet`) or
``heatmap`` (:class:`~brrt.learning.heatmap.HeatmapNet`)."""


@dataclass(frozen=True)
class FinetuneSettings:
    """The ``finetune`` config section (defaults here; ``conf/finetune/default.yaml`` sets them)."""

    epochs: int = 170
    patience: int = 20
    min_delta: float = 0.0
    batch_size: int = 32
    lr: float = 1e-3
    weight_decay: float = 0.0
    fc_hidden: int = 128
    dropout: float = 0.4
    test_fraction: float = 0.1
    val_fraction: float = 0.1
    cache_features: bool = True
    seed: int = 0
    threads: int = 2
    device: str = "cpu"
    ablations: bool = True
    ablation_epochs: int = 40
    ablation_patience: int = 10
    small_n: int = 200
    output_offset: str = "none"
    feature_norm: bool = False
    mirror_augment: bool = False
    ablation_mirror_augment: bool = False
    reverse_augment: bool = False
    ablation_reverse_augment: bool = False
    frame: str = "world"
    head: str = "dense"
    heatmap_width: int = 32
    geodesic: bool = False
    geodesic_tau: float = 0.12

    def __post_init__(self) -> None:
        object.__setattr__(self, "seed", check_seed(self.seed, "finetune.seed"))
        if self.frame not in ("world", "problem"):
            raise ConfigError(f"config key 'finetune.frame': 'world' or 'problem', got {self.frame!r}")
        if self.head not in HEADS:
            raise ConfigError(f"config key 'finetune.head': one of {', '.join(HEADS)}, got {self.head!r}")
        if self.head == "heatmap" and self.frame != "problem":
            raise ConfigError(f"config key 'finetune.head' heatmap needs 'finetune.frame' problem, got {self.frame!r} "
                              "(conf/finetune/heatmap.yaml sets both)")  # fmt: skip
        if self.geodesic and self.head != "heatmap":
            raise ConfigError(f"config key 'finetune.geodesic' needs 'finetune.head' heatmap, got {self.head!r} "
                              "(conf/finetune/geodesic.yaml sets both)")  # fmt: skip
        if not (isinstance(self.geodesic_tau, (int, float)) and math.isfinite(self.geodesic_tau)
                and self.geodesic_tau > 0):
            raise ConfigError("config key 'finetune.geodesic_tau' must be a positive length in m, "
                              f"got {self.geodesic_tau!r}")
        if self.output_offset not in ("none", "segment"):
            raise ConfigError(f"config key 'finetune.output_offset': 'none' or 'segment', got {self.output_offset!r}")
        for name in ("epochs", "patience", "batch_size", "fc_hidden", "threads", "ablation_epochs",
                     "ablation_patience", "small_n", "heatmap_width"):  # fmt: skip
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ConfigError(f"config key 'finetune.{name}' must be an integer >= 1, got {v!r}")
        if not self.lr > 0:
            raise ConfigError(f"config key 'finetune.lr' must be positive, got {self.lr}")
        for name in ("weight_decay", "min_delta"):
            if not getattr(self, name) >= 0:
                raise ConfigError(f"config key 'finetune.{name}' must be >= 0, got {getattr(self, name)}")
        if not 0.0 <= self.dropout < 1.0:
            raise ConfigError(f"config key 'finetune.dropout' must be in [0, 1), got {self.dropout}")
        for name in ("test_fraction", "val_fraction"):
            if not 0.0 < getattr(self, name) < 0.5:
                raise ConfigError(f"config key 'finetune.{name}' must be in (0, 0.5), got {getattr(self, name)}")
        if not (self.device == "cpu" or self.device == "cuda" or self.device.startswith("cuda:")):
            raise ConfigError(f"config key 'finetune.device': 'cpu', 'cuda' or 'cuda:N', got {self.device!r}")


# ------------------------------------------------------------------------------------------------ data
@dataclass(frozen=True)
class SceneSplit:
    """Problem indices of a label dataset: ``train`` (fitted), ``val`` (early stopping), ``test`` (scored)."""

    train: np.ndarray
    val: np.ndarray
    test: np.ndarray

    def sizes(self) -> dict[str, int]:
        return {"train": int(len(self.train)), "val": int(len(self.val)), "test": int(len(self.test))}


def _split_scenes(idx: np.ndarray, grid_index: np.ndarray, fraction: float, rng: np.random.Generator,
                  what: str) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Split problem indices ``idx`` into (rest, held) with about ``fraction`` of their scenes held out."""
    scenes = np.unique(grid_index[idx])
    if len(scenes) < 2:
        raise BrrtInputError(f"{what}: {len(scenes)} scene(s) are too few to hold out a split by scene")
    n_held = min(len(scenes) - 1, max(1, int(round(fraction * len(scenes)))))
    held_scenes = rng.permutation(scenes)[:n_held]
    held = np.isin(grid_index[idx], held_scenes)
    return np.sort(idx[~held]), np.sort(idx[held])


def scene_split(ds: LabelDataset, test_fraction: float = 0.1, val_fraction: float = 0.1,
                seed: int = 0) -> SceneSplit:  # fmt: skip
    """Test, validation and training problems, split by scene (a scene's problems stay together).

    ``test_fraction`` of the scenes go to the test split (test : train about 1 : 9), then ``val_fraction`` of
    the remaining scenes to the validation split. Deterministic for ``seed``.
    """
    n = len(ds)
    if n == 0:
        raise BrrtInputError("scene_split: empty label dataset")
    test_rng, val_rng = (np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(2))
    pool, test = _split_scenes(np.arange(n), ds.grid_index, test_fraction, test_rng, "test split")
    train, val = _split_scenes(pool, ds.grid_index, val_fraction, val_rng, "validation split")
    return SceneSplit(train=train, val=val, test=test)


def subset_by_scene(ds: LabelDataset, pool: np.ndarray, n: int, seed: int = 0) -> np.ndarray:
    """About ``n`` problems of ``pool`` taken whole scene by whole scene (seeded); all of ``pool`` if smaller."""
    pool = np.asarray(pool, dtype=np.int64)
    if n >= len(pool):
        return np.sort(pool)
    rng = np.random.default_rng(np.random.SeedSequence([seed, 200]))
    chosen: list[np.ndarray] = []
    total = 0
    for s in rng.permutation(np.unique(ds.grid_index[pool])):
        members = pool[ds.grid_index[pool] == s]
        if total and total + len(members) > n:
            continue
        chosen.append(members)
        total += len(members)
        if total >= n:
            break
    return np.sort(np.concatenate(chosen))


def tensor_dataset(ds: LabelDataset, idx: Sequence[int] | np.ndarray, mirror: bool = False,
                   reverse: bool = False) -> TensorDataset:  # fmt: skip
    """``TensorDataset(grid (M, 1, 32, 32, 32), inputs (M, 6), targets (M, 9))``, float32, normalized.

    ``mirror``: append the mirror image of every problem in the x-z plane of the base frame (grid flipped along
    y; start, goal and labels with y negated): the robot, gravity and the scene families are symmetric in it.
    Needs a frame centred at y = 0 (the grid box symmetric about the x-z plane).
    ``reverse``: then append every problem so far (mirror images included) reversed (:func:`reverse_problems`).
    Rows: the problems, [their mirror images], [the reversed problems, [the reversed mirror images]].
    """
    idx = np.asarray(idx, dtype=np.int64)
    g = np.ascontiguousarray(ds.grids[ds.grid_index[idx]], dtype=np.float32)
    x = np.ascontiguousarray(ds.inputs[idx], dtype=np.float32)
    y = np.ascontiguousarray(ds.targets[idx], dtype=np.float32)
    if mirror:
        if abs(ds.frame.centre[1]) > 1e-9:
            raise BrrtInputError(f"mirror augmentation: the label frame's centre {ds.frame.centre} is not at y = 0")
        g = np.concatenate([g, g[:, :, ::-1, :]])
        flip_x = np.tile(np.array([1.0, -1.0, 1.0], dtype=np.float32), x.shape[1] // 3)
        flip_y = np.tile(np.array([1.0, -1.0, 1.0], dtype=np.float32), y.shape[1] // 3)
        x, y = np.concatenate([x, x * flip_x]), np.concatenate([y, y * flip_y])
    grids = torch.from_numpy(np.ascontiguousarray(g)).unsqueeze(1)
    td = TensorDataset(grids, torch.from_numpy(x), torch.from_numpy(y))
    if reverse:
        rev = reverse_problems(td)
        td = TensorDataset(*(torch.cat([a, b]) for a, b in zip(td.tensors, rev.tensors)))
    return td


def reverse_problems(td: TensorDataset) -> TensorDataset:
    """Every problem of ``td`` from its goal to its start: inputs ``(goal, start)``, the labels in reverse order.

    A path from s to g traversed backwards is a path from g to s through the same bottlenecks, so the reversed
    problem's targets are the forward labels, last first. (The expert itself is not quite symmetric: RRT* grows
    its tree from the start; ``benchmarks/finetune_reverse.py`` measures by how much.) The grid is shared: in the
    problem frame the network sees it turned half a turn about z. Inputs must be ``(start, goal)`` (6 numbers)
    and targets whole xyz points.
    """
    g, x, y = td.tensors
    if x.shape[1] != 6 or y.shape[1] % 3:
        raise BrrtInputError(f"reverse_problems: inputs (M, 6) and targets (M, 3k), got {tuple(x.shape)} and "
                             f"{tuple(y.shape)}")  # fmt: skip
    k = y.shape[1] // 3
    return TensorDataset(g, torch.cat([x[:, 3:6], x[:, 0:3]], 1), y.reshape(len(y), k, 3).flip(1).reshape(len(y), -1))


# ------------------------------------------------------------------------------------------------ model
def build_model(mode: str, voxnet: Optional[VoxNet], s: FinetuneSettings, *, n_outputs: int = 9,
                backbone: Optional[VoxNetConfig] = None, seed: int = 0,
                geodesic_n: Optional[tuple[float, float]] = None) -> BottleneckModel:  # fmt: skip
    """The network of ``s.head`` for an ablation ``mode`` ("scratch", "frozen", "tune_all"); new layers seeded.

    ``head`` "dense" is a BottleneckNet, "heatmap" a :class:`~brrt.learning.heatmap.HeatmapNet`. ``frozen``
    and ``tune_all`` copy ``voxnet``'s convolutions; ``scratch`` initialises them at random (its ``backbone``
    config is ``voxnet.config`` when given, else ``backbone`` or VoxNet's defaults). With ``s.geodesic``,
    ``geodesic_n`` is the tool radius and the fields' length scale in the normalized frame
    (:func:`geodesic_units`).
    """
    if mode not in MODES:
        raise BrrtInputError(f"finetune mode {mode!r}: expected one of {', '.join(MODES)}")
    geo: dict[str, Any] = {}
    if s.geodesic:
        if geodesic_n is None:
            raise BrrtInputError("finetune: the geodesic fields need the robot's tool radius "
                                 "(geodesic_units; finetune(..., tool_radius=m))")  # fmt: skip
        geo = {"geodesic": True, "geodesic_tool_radius": float(geodesic_n[0]), "geodesic_tau": float(geodesic_n[1])}
    bb = voxnet.config if voxnet is not None else (backbone or VoxNetConfig())
    cls: type[BottleneckNet] | type[HeatmapNet]
    if s.head == "heatmap":
        cls, cfg = HeatmapNet, HeatmapNetConfig(backbone=bb, cond_dim=6, n_outputs=int(n_outputs),
                                                width=s.heatmap_width, freeze_features=(mode == "frozen"),
                                                feature_norm=bool(s.feature_norm), **geo)  # fmt: skip
    else:
        cls, cfg = BottleneckNet, BottleneckNetConfig(
            backbone=bb,
            fc_hidden=s.fc_hidden, cond_dim=6, n_outputs=int(n_outputs), dropout=float(s.dropout),
            freeze_features=(mode == "frozen"), output_offset=s.output_offset, feature_norm=bool(s.feature_norm),
            frame=s.frame,
        )  # fmt: skip
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(int(seed))
        if mode == "scratch":
            return cls(cfg)
        if voxnet is None:
            raise BrrtInputError(f"finetune mode {mode!r} needs the pretrained VoxNet")
        return cls.from_voxnet(voxnet, cfg)


def geodesic_units(frame: LabelFrame, tool_radius_m: Optional[float], tau_m: float) -> tuple[float, float]:
    """The tool radius and the fields' length scale (m) in the normalized ``frame`` (divided by its half extent)."""
    if tool_radius_m is None:
        raise BrrtInputError("finetune.geodesic: the fields need the robot's tool radius (robot.tool_radius)")
    if not (math.isfinite(tool_radius_m) and tool_radius_m >= 0):
        raise BrrtInputError(f"finetune: the tool radius must be a finite length >= 0 m, got {tool_radius_m!r}")
    h = frame.half_extent
    return float(tool_radius_m) / h, float(tau_m) / h


def _frozen(model: BottleneckModel) -> bool:
    return not any(p.requires_grad for p in model.features.parameters())


@torch.no_grad()
def _features_of(model: BottleneckModel, grids: torch.Tensor, cond: torch.Tensor, device: torch.device,
                 batch: int = 64) -> torch.Tensor:  # fmt: skip
    model.features.eval()
    out = [model.features_of(grids[i : i + batch].to(device), cond[i : i + batch].to(device))
           for i in range(0, len(grids), batch)]  # fmt: skip
    if out:
        return torch.cat(out)
    return torch.zeros(0, *model.feature_shape, device=device)


class _Head(nn.Module):
    """The head of a bottleneck model (the dense layers, or the heatmap head) on precomputed features: shares its
    parameters."""

    def __init__(self, net: BottleneckModel) -> None:
        super().__init__()
        self.net = net

    def forward(self, feat: torch.Tensor, cond: torch.Tensor) -> torch.Tensor:
        return self.net.head(feat, cond)


@torch.no_grad()
def _mse(model: nn.Module, ds: TensorDataset, batch: int = 256) -> float:
    model.eval()
    total, n = 0.0, 0
    *xs, y = ds.tensors
    for i in range(0, len(y), batch):
        out = model(*(x[i : i + batch] for x in xs))
        total += float(nn.functional.mse_loss(out, y[i : i + batch], reduction="sum"))
        n += int(y[i : i + batch].numel())
    return total / max(n, 1)


def fit(
    model: BottleneckModel,
    train: TensorDataset,
    val: TensorDataset,
    test: Optional[TensorDataset] = None,
    *,
    epochs: int = 170,
    patience: int = 20,
    min_delta: float = 0.0,
    lr: float = 1e-3,
    batch_size: int = 32,
    weight_decay: float = 0.0,
    cache_features: bool = True,
    seed: int = 0,
    threads: Optional[int] = None,
    device: str | torch.device = "cpu",
    progress: Optional[bool] = None,
) -> dict[str, Any]:
    """Train ``model`` with MSE + Adam on ``(grid, cond, target)`` datasets; early stopping on ``val``.

    Only parameters with ``requires_grad`` are optimised (frozen features stay bit-identical). With frozen
    features and ``cache_features`` the features are computed once (eval mode) and only the dense layers run.
    Returns ``{"epoch", "train_loss", "val_loss", "test_loss", "epoch_time_s"}`` (lists; ``test_loss`` NaN
    without ``test``; train loss is the running mean over the epoch with dropout on, the others in eval mode)
    plus ``best_epoch``, ``best_val_loss``, ``epochs_run``, ``stopped_early``, ``train_time_s``, ``cached``.
    The best epoch's weights are restored; the model is left on the CPU in eval mode.
    """
    if epochs < 1 or patience < 1 or batch_size < 1 or not lr > 0:
        raise BrrtInputError("fit: epochs, patience and batch_size must be >= 1 and lr positive")
    if len(train) == 0 or len(val) == 0:
        raise BrrtInputError("fit: empty training or validation set")
    dev = resolve_device(device)
    cached = bool(cache_features and _frozen(model))
    keys = ("epoch", "train_loss", "val_loss", "test_loss", "epoch_time_s")
    hist: dict[str, Any] = {k: [] for k in keys}
    best, best_epoch, best_state, since = math.inf, 0, None, 0
    stopped = False
    t_start = time.perf_counter()
    with deterministic(seed, threads, dev):
        model.to(dev)
        if model.config.feature_norm:  # fixed standardization from the training grids' features (eval mode)
            f = _features_of(model, train.tensors[0], train.tensors[1], dev)
            # per feature for the dense head's flat features, per channel for the heatmap head's lattice
            model.set_feature_stats(*model.feature_stats(f))
            model.features.train()
        if cached:
            # features once per distinct grid row would be leaner; per problem is simple and small (27 kB each)
            sets = [(_features_of(model, d.tensors[0], d.tensors[1], dev), *(t.to(dev) for t in d.tensors[1:]))
                    if d is not None else None for d in (train, val, test)]  # fmt: skip
            runner: nn.Module = _Head(model)
        else:
            sets = [tuple(t.to(dev) for t in d.tensors) if d is not None else None for d in (train, val, test)]
            runner = model
        tr, va, te = (TensorDataset(*s) if s is not None else None for s in sets)
        params = [p for p in model.parameters() if p.requires_grad]
        if not params:
            raise BrrtInputError("fit: the model has no trainable parameters")
        opt = torch.optim.Adam(params, lr=lr, weight_decay=weight_decay)
        gen = torch.Generator().manual_seed(int(seed))
        n = len(tr)
        bar = progress_bar(epochs, "finetune", "epoch", progress)
        for epoch in range(1, epochs + 1):
            t0 = time.perf_counter()
            runner.train()
            if cached:
                model.features.eval()
            total = 0.0
            perm = torch.randperm(n, generator=gen).to(dev)
            *xs, y = tr.tensors
            for i in range(0, n, batch_size):
                b = perm[i : i + batch_size]
                loss = nn.functional.mse_loss(runner(*(x[b] for x in xs)), y[b])
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                total += float(loss.item()) * len(b)
            check_finite_loss(total / n, epoch, lr)
            val_loss = _mse(runner, va)
            test_loss = _mse(runner, te) if te is not None else float("nan")
            for k, v in zip(keys, (epoch, total / n, val_loss, test_loss, time.perf_counter() - t0)):
                hist[k].append(float(v))
            bar.set_postfix(train=total / n, val=val_loss, best=min(best, val_loss))
            bar.update(1)
            (log.info if epoch % 10 == 0 or epoch == 1 else log.debug)(
                "epoch %d/%d  train %.5f  val %.5f  test %.5f  (%.2f s)", epoch, epochs, total / n, val_loss, test_loss,
                hist["epoch_time_s"][-1],
            )  # fmt: skip
            if val_loss < best - min_delta:
                best, best_epoch, since = val_loss, epoch, 0
                best_state = copy.deepcopy(model.state_dict())
            else:
                since += 1
                if since >= patience:
                    stopped = epoch < epochs
                    break
        bar.close()
    if best_state is not None:
        model.load_state_dict(best_state)
    model.cpu().eval()
    hist.update(best_epoch=best_epoch, best_val_loss=float(best), epochs_run=len(hist["epoch"]),
                stopped_early=bool(stopped), train_time_s=time.perf_counter() - t_start, cached=cached)  # fmt: skip
    return hist


@torch.no_grad()
def predict_normalized(model: BottleneckModel, ds: TensorDataset | LabelDataset, idx: Any = None,
                       batch: int = 128) -> np.ndarray:  # fmt: skip
    """Network outputs (normalized frame), ``(M, 9)`` float64, for a tensor dataset or label-dataset rows."""
    if isinstance(ds, LabelDataset):
        ds = tensor_dataset(ds, np.arange(len(ds)) if idx is None else idx)
    model.eval()
    grids, cond = ds.tensors[0], ds.tensors[1]
    outs = [model(grids[i : i + batch], cond[i : i + batch]) for i in range(0, len(grids), batch)]
    if not outs:
        return np.zeros((0, model.config.n_outputs))
    return torch.cat(outs).double().numpy()


def evaluate_m(ds: LabelDataset, idx: np.ndarray, pred_normalized: np.ndarray) -> float:
    """Mean matched error (m) of normalized predictions for problems ``idx`` of ``ds``."""
    pred_m = ds.denormalize(pred_normalized)
    return float(matched_error(pred_m, ds.labels_m()[idx]).mean())


def linear_reference(ds: LabelDataset, train_idx: np.ndarray, test_idx: np.ndarray) -> float:
    """Test error (m) of a least-squares affine map start, goal -> labels (no grid): how much the scene adds."""
    X = np.c_[ds.inputs[train_idx].astype(np.float64), np.ones(len(train_idx))]
    W, *_ = np.linalg.lstsq(X, ds.targets[train_idx].astype(np.float64), rcond=None)
    Xt = np.c_[ds.inputs[test_idx].astype(np.float64), np.ones(len(test_idx))]
    return evaluate_m(ds, test_idx, Xt @ W)


# ------------------------------------------------------------------------------------------------ procedures
def _baselines(ds: LabelDataset, train_idx: np.ndarray, idx: np.ndarray, eval_ds: Optional[LabelDataset] = None
               ) -> dict[str, float]:  # fmt: skip
    target = eval_ds if eval_ds is not None else ds
    return baseline_errors(ds.labels_m()[train_idx], target.starts_goals_m()[idx], target.labels_m()[idx])


def _train_one(mode: str, ds: LabelDataset, voxnet: Optional[VoxNet], s: FinetuneSettings, split: SceneSplit,
               epochs: int, patience: int, backbone: Optional[VoxNetConfig] = None,
               progress: Optional[bool] = None, tool_radius: Optional[float] = None
               ) -> tuple[BottleneckModel, dict[str, Any]]:  # fmt: skip
    geo = geodesic_units(ds.frame, tool_radius, s.geodesic_tau) if s.geodesic else None
    model = build_model(mode, voxnet, s, n_outputs=int(ds.targets.shape[1]), backbone=backbone, seed=s.seed,
                        geodesic_n=geo)  # fmt: skip
    hist = fit(
        model, tensor_dataset(ds, split.train, mirror=s.mirror_augment, reverse=s.reverse_augment),
        tensor_dataset(ds, split.val),
        tensor_dataset(ds, split.test),
        epochs=epochs, patience=patience, min_delta=s.min_delta, lr=s.lr, batch_size=s.batch_size,
        weight_decay=s.weight_decay, cache_features=s.cache_features, seed=s.seed, threads=s.threads,
        device=s.device, progress=progress,
    )  # fmt: skip
    hist["test_error_m"] = evaluate_m(ds, split.test, predict_normalized(model, ds, split.test))
    return model, hist


def finetune(
    ds: LabelDataset,
    voxnet: Optional[VoxNet],
    s: FinetuneSettings,
    *,
    eval_ds: Optional[LabelDataset] = None,
    mode: str = "frozen",
    backbone: Optional[VoxNetConfig] = None,
    progress: Optional[bool] = None,
    tool_radius: Optional[float] = None,
) -> tuple[BottleneckModel, dict[str, Any]]:
    """The main fine-tune (``mode`` "frozen": the paper) on ``ds`` (the label dataset's training split).

    ``tool_radius`` (m, the robot's): needed by the geodesic fields (``s.geodesic``), unused otherwise.

    Returns the trained network and a result dict: ``test_error_m``, ``errors_by_split`` (train / val / test:
    ``n``, ``error_m``, ``segment_even_m``, ``ratio``, the trained network in eval mode), ``baselines``
    (name -> m), ``reference`` (a start/goal-only affine fit), ``split`` sizes, ``history`` (per-epoch lists),
    ``params``, ``trainable_params``, ``train_time_s``, ``epochs_run``, ``best_epoch``, ``stopped_early``,
    ``split_indices`` and, with ``eval_ds``, ``eval`` (its error, baselines and size).
    """
    split = scene_split(ds, s.test_fraction, s.val_fraction, s.seed)
    model, hist = _train_one(mode, ds, voxnet, s, split, s.epochs, s.patience, backbone, progress, tool_radius)
    # the same matched error on every split, each against segment_even on its own problems: how far the fit's
    # training error lies below its validation and test errors (over-fitting, or a head that cannot fit at all)
    baselines = _baselines(ds, split.train, split.test)
    by_split: dict[str, dict[str, float]] = {}
    for name, idx in (("train", split.train), ("val", split.val), ("test", split.test)):
        if len(idx) == 0:
            continue
        err = hist["test_error_m"] if name == "test" else evaluate_m(ds, idx, predict_normalized(model, ds, idx))
        seg = float((baselines if name == "test" else _baselines(ds, split.train, idx))["segment_even"])
        by_split[name] = {"n": int(len(idx)), "error_m": float(err), "segment_even_m": seg,
                          "ratio": float(err / seg) if seg > 0 else float("nan")}  # fmt: skip
    result: dict[str, Any] = {
        "test_error_m": hist["test_error_m"],
        "errors_by_split": by_split,
        "baselines": baselines,
        "reference": {"linear_start_goal": linear_reference(ds, split.train, split.test)},
        "split": {**split.sizes(), "by": "scene",
                  "n_train_scenes": int(len(np.unique(ds.grid_index[split.train]))),
                  "n_val_scenes": int(len(np.unique(ds.grid_index[split.val]))),
                  "n_test_scenes": int(len(np.unique(ds.grid_index[split.test])))},  # fmt: skip
        "history": {k: hist[k] for k in ("epoch", "train_loss", "val_loss", "test_loss", "epoch_time_s")},
        "params": model.param_count(),
        "trainable_params": model.param_count(trainable_only=True),
        "train_time_s": hist["train_time_s"],
        "epochs_run": hist["epochs_run"],
        "best_epoch": hist["best_epoch"],
        "best_val_loss": hist["best_val_loss"],
        "stopped_early": hist["stopped_early"],
        "feature_cache": hist["cached"],
        "split_indices": {"train": split.train, "val": split.val, "test": split.test},
        "mode": mode,
    }
    if eval_ds is not None and len(eval_ds):
        eidx = np.arange(len(eval_ds))
        pred = predict_normalized(model, eval_ds, eidx)
        result["eval"] = {
            "n": len(eval_ds),
            "error_m": float(matched_error(ds.denormalize(pred), eval_ds.labels_m()).mean()),
            "baselines": _baselines(ds, split.train, eidx, eval_ds),
        }
    return model, result


def run_ablations(
    ds: LabelDataset,
    voxnet: Optional[VoxNet],
    s: FinetuneSettings,
    *,
    main: Optional[dict[str, Any]] = None,
    modes: Sequence[str] = MODES,
    progress: Optional[bool] = None,
    tool_radius: Optional[float] = None,
) -> dict[str, dict[str, Any]]:
    """Every ``mode`` on the whole training pool (``<mode>_full``) and on ``small_n`` problems (``<mode>_<n>``;
    left out, with a warning, when ``small_n`` is not below the pool's size).

    All runs use the test split of :func:`scene_split`; the small runs take whole scenes of the training +
    validation pool and split their own validation scenes. ``ablation_epochs`` / ``ablation_patience`` cap
    the runs that train the convolutions (``scratch``, ``tune_all``); ``frozen`` runs get ``epochs`` /
    ``patience`` like the main run. Every run trains with mirror augmentation iff ``ablation_mirror_augment`` and
    with the reversed problems iff ``ablation_reverse_augment`` (both off by default: each doubles the cost of
    the runs that train the convolutions); ``main`` (the :func:`finetune` result of mode "frozen") is reused as
    ``frozen_full`` instead of training again when its augmentation is the same. Each entry: ``test_error_m``,
    ``n_train``, ``n_val``, ``epochs_run``, ``best_epoch``, ``epoch_cap``, ``train_time_s``,
    ``trainable_params``, ``pretrained``, ``frozen``, ``mirror_augment``, ``reverse_augment``.
    """
    main_ok = s.mirror_augment == s.ablation_mirror_augment and s.reverse_augment == s.ablation_reverse_augment
    s = dataclasses.replace(s, mirror_augment=s.ablation_mirror_augment, reverse_augment=s.ablation_reverse_augment)
    split = scene_split(ds, s.test_fraction, s.val_fraction, s.seed)
    pool = np.sort(np.concatenate([split.train, split.val]))
    splits = {"full": split}
    if s.small_n < len(pool):
        small = subset_by_scene(ds, pool, s.small_n, s.seed)
        sub_rng = np.random.default_rng(np.random.SeedSequence([s.seed, 201]))
        small_train, small_val = _split_scenes(small, ds.grid_index, s.val_fraction, sub_rng,
                                               "small validation split")  # fmt: skip
        splits[str(s.small_n)] = SceneSplit(small_train, small_val, split.test)
    else:  # the "small" runs would be the full pool again, under another name
        log.warning("finetune.small_n=%d is not below the %d problems of the training pool: the small-data "
                    "ablations are left out", s.small_n, len(pool))  # fmt: skip
    out: dict[str, dict[str, Any]] = {}
    for size, sp in splits.items():
        for mode in modes:
            name = f"{mode}_{size}"
            if name == "frozen_full" and main_ok and main is not None and main.get("mode") == "frozen":
                h = {"test_error_m": main["test_error_m"], "epochs_run": main["epochs_run"],
                     "best_epoch": main["best_epoch"], "train_time_s": main["train_time_s"]}  # fmt: skip
                cap, trainable = s.epochs, main["trainable_params"]
            else:
                t0 = time.perf_counter()
                # frozen runs are cheap (cached features): the main run's budget; the others train every conv
                cap, pat = (s.epochs, s.patience) if mode == "frozen" else (s.ablation_epochs, s.ablation_patience)
                model, h = _train_one(mode, ds, voxnet, s, sp, cap, pat, progress=progress, tool_radius=tool_radius)
                h["train_time_s"] = time.perf_counter() - t0
                trainable = model.param_count(trainable_only=True)
            out[name] = {
                "test_error_m": float(h["test_error_m"]),
                "n_train": int(len(sp.train)),
                "n_val": int(len(sp.val)),
                "epochs_run": int(h["epochs_run"]),
                "best_epoch": int(h["best_epoch"]),
                "epoch_cap": int(cap),
                "train_time_s": round(float(h["train_time_s"]), 2),
                "trainable_params": int(trainable),
                "pretrained": mode != "scratch",
                "frozen": mode == "frozen",
                "mirror_augment": bool(s.mirror_augment),
                "reverse_augment": bool(s.reverse_augment),
            }
            log.info("ablation %s: test error %.4f m (%d problems, %d epochs, %.0f s)", name,
                     out[name]["test_error_m"], len(sp.train), out[name]["epochs_run"],
                     out[name]["train_time_s"])  # fmt: skip
    return out


def settings_dict(s: FinetuneSettings) -> dict[str, Any]:
    return dataclasses.asdict(s)


ABLATION_KEYS = ("ablations", "ablation_epochs", "ablation_patience", "ablation_mirror_augment",
                 "ablation_reverse_augment", "small_n")
HEAD_KEYS = {"dense": ("fc_hidden", "dropout", "output_offset"),
             "heatmap": ("head", "heatmap_width", "geodesic", "geodesic_tau")}
"""The settings only one head uses; ``head`` itself is recorded for the heatmap head only (see fit_settings)."""


def fit_settings(s: FinetuneSettings) -> dict[str, Any]:
    """The settings of the main fit, without those of the ablations and of the other head: what a checkpoint records.

    The ablations' settings do not change the model, nor do the other head's, so changing them leaves the
    checkpoint, and what depends on it, as is. A dense head's record has no ``head`` key: it is what checkpoints
    recorded before the heatmap head existed (their model type says which head they hold), so the same dense fit
    writes the same bytes as before; for the same reason ``reverse_augment`` is recorded only when it is on.
    """
    other = HEAD_KEYS["heatmap" if s.head == "dense" else "dense"]
    out = {k: v for k, v in dataclasses.asdict(s).items() if k not in ABLATION_KEYS and k not in other}
    if not s.reverse_augment:  # recorded only when on: a fit without it writes the bytes it wrote before the option
        del out["reverse_augment"]
    return out
