"""A head that localizes: three heatmaps over the frozen convolutions' feature lattice instead of dense layers.

    .venv/bin/python benchmarks/finetune_heatmap.py [--seeds 3] [--mirror]   # after `dvc repro finetune`

``benchmarks/label_predictors.py`` finds the network's largest gap on narrow circular, where the labels sit in a
hole of a wall that a shortest path through the sensed grid finds: a matter of *where* in the grid, which dense
layers on pooled features answer poorly. This head keeps the stage's frozen, pretrained VoxNet convolutions and
its problem frame (the grid resampled along each problem's start-goal frame, ``frame: problem``) and replaces the
dense layers by a small fully convolutional net on the second convolution's output before its pool (12³ x 32,
12 cm cells; standardized with training-set statistics), with the problem's geometry as five more channels
(the cells' problem-frame coordinates, their distance to the start-goal segment, their position along it):
three 3³ convolutions (dilations 1, 2, 4, so each cell sees most of the grid), then one heatmap per bottleneck,
a softmax over the cells (learned temperature) and the heatmap-weighted mean of the cell centres (soft-argmax):
three points in the problem frame, rotated back. Loss: MSE on the ordered labels in the normalized frame, like
the stage (a rotation keeps squared distances); Adam 1e-3, weight decay 1e-4, batch 32, early stopping on the
stage's validation split, the stage's test split for the report. ``--mirror`` also trains on every problem
mirrored in the problem frame's x-z plane (grid flipped along y before the convolutions, labels' y negated).

Reports, per fit (``--seeds``: the new layers' initialization and batch order) and as the mean, the test error
(matched, order-free) and its ratio to ``segment_even``, overall and by family, next to the stage's model
(``data/finetune/model.pt``) on the same problems, and two averages of predictions: the heatmap fits', and that
with the stage's model (half each). About 6-9 min per fit on 2 cores (13 s per epoch, twice that
with ``--mirror``). Writes ``reports/finetune_heatmap.{json,md}``; nothing is asserted. The head is the library's
(``brrt.learning.heatmap.HeatmapHead``, the stage's ``finetune.head: heatmap``); this study fits it on its own
feature cache (``Lattice``) with its own batch order and early stopping, so its fits are not the stage's.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))  # _portable

import _portable  # noqa: E402

from brrt.atomic import atomic_write_text  # noqa: E402
from brrt.config import from_mapping  # noqa: E402
from brrt.labelling.dataset import load_label_dataset  # noqa: E402
from brrt.learning.checkpoint import load_checkpoint  # noqa: E402
from brrt.learning.finetune import FinetuneSettings, predict_normalized, scene_split  # noqa: E402
from brrt.learning.heatmap import HeatmapHead, cell_centres  # noqa: E402
from brrt.learning.metrics import even_fractions, matched_error, segment_baseline  # noqa: E402
from brrt.learning.predict import load_predictor  # noqa: E402
from brrt.learning.voxnet import problem_frame, problem_grid  # noqa: E402
from brrt.progress import progress_bar  # noqa: E402

N_FEATURE_LAYERS = 5  # conv1, LeakyReLU, dropout, conv2, LeakyReLU: conv2's output before the pool


def _family_ratios(err: np.ndarray, seg: np.ndarray, fam: np.ndarray) -> dict[str, float]:
    out = {"all": float(err.mean() / seg.mean())}
    out.update({str(f): float(err[fam == f].mean() / seg[fam == f].mean()) for f in sorted(set(fam.tolist()))})
    return out


class Lattice:
    """The frozen convolutions' features of every problem of a label dataset in its problem frame, and what a
    heatmap fit needs beside them: conv2's output before the pool (standardized with the ``train`` rows'
    statistics, or with ``stats``, another lattice's ``stats``: a held-out dataset standardized like the
    training one), its mirror image (``mirror``), the labels in the problem frame, half the start-goal distance,
    and the cell centres."""

    def __init__(self, ds: Any, voxnet: Any, train: np.ndarray, mirror: bool = False,
                 stats: tuple[torch.Tensor, torch.Tensor] | None = None) -> None:  # fmt: skip
        self.ds, self.k, self.mirror = ds, ds.n_labels, mirror
        grids = torch.from_numpy(ds.grids[ds.grid_index]).float().unsqueeze(1)
        cond = torch.from_numpy(ds.inputs).float()
        target = torch.from_numpy(ds.targets).float().reshape(-1, self.k, 3)
        t0 = time.perf_counter()
        with torch.no_grad():
            self.origin, self.rot = problem_frame(cond)
            feats, feats_m = [], []
            for i in range(0, len(cond), 64):
                pg = problem_grid(grids[i : i + 64], cond[i : i + 64], (self.origin[i : i + 64], self.rot[i : i + 64]))
                feats.append(voxnet.features[:N_FEATURE_LAYERS](pg))
                if mirror:
                    feats_m.append(voxnet.features[:N_FEATURE_LAYERS](pg.flip(3)))
            F = torch.cat(feats)
            Fm = torch.cat(feats_m) if mirror else None
            self.q = torch.einsum("nji,nkj->nki", self.rot, target - self.origin[:, None, :])  # R^T (t - o)
        self.feature_s = time.perf_counter() - t0
        n = F.shape[-1]
        vc = voxnet.config  # the pretrained network's own kernel sizes and stride place the cells
        u = cell_centres(n, grids.shape[-1], vc.conv1_kernel, vc.conv1_stride, vc.conv2_kernel)
        self.coords = torch.stack(torch.meshgrid(u, u, u, indexing="ij"))
        if stats is None:
            tr = torch.from_numpy(np.asarray(train))
            stats = F[tr].mean((0, 2, 3, 4), keepdim=True), F[tr].std((0, 2, 3, 4), keepdim=True) + 1e-3
        self.stats = stats
        mu, sd = stats
        self.Fn = (F - mu) / sd
        self.Fmn = (Fm - mu) / sd if mirror else None
        self.channels = int(F.shape[1])
        self.half = 0.5 * (cond[:, 3:] - cond[:, :3]).norm(dim=1)

    def run(self, head: "HeatmapHead", idx: torch.Tensor) -> torch.Tensor:
        """The head's points (problem frame, normalized) for rows ``idx``."""
        head.eval()
        with torch.no_grad():
            return torch.cat([head(self.Fn[idx[i : i + 64]], self.half[idx[i : i + 64]])
                              for i in range(0, len(idx), 64)])  # fmt: skip

    def to_metres(self, idx: torch.Tensor, p: torch.Tensor) -> np.ndarray:
        """Problem-frame points of rows ``idx`` -> world points in metres, (len(idx), k, 3)."""
        w = self.origin[idx][:, None, :] + torch.einsum("nij,nkj->nki", self.rot[idx], p)
        return self.ds.denormalize(w.reshape(len(idx), -1).double().numpy()).reshape(len(idx), self.k, 3)


LOSSES = ("mse", "dist", "matched")


def point_loss(pred: torch.Tensor, target: torch.Tensor, loss: str = "mse") -> torch.Tensor:
    """The fit's loss between ``(B, k, 3)`` points, a scalar: ``mse`` the mean squared coordinate error (the stage's),
    ``dist`` the mean Euclidean distance of each point to its label (in order), ``matched`` the mean distance under
    the best one-to-one matching of the points to the labels (the test metric, :func:`matched_error`, in the frame's
    units). The distances are smoothed at 0 (sqrt(d² + 1e-6)) so that their gradient stays finite."""
    if loss == "mse":
        return ((pred - target) ** 2).mean()
    if loss not in LOSSES:
        raise ValueError(f"loss must be one of {', '.join(LOSSES)}, not {loss!r}")
    if loss == "dist":
        return torch.sqrt(((pred - target) ** 2).sum(-1) + 1e-6).mean()
    d = torch.sqrt(((pred[:, :, None, :] - target[:, None, :, :]) ** 2).sum(-1) + 1e-6)  # (B, k pred, k label)
    k = pred.shape[1]
    perms = torch.tensor(list(itertools.permutations(range(k))), device=pred.device)  # (P, k)
    cost = d[:, torch.arange(k, device=pred.device)[None, :], perms].mean(-1)  # (B, P)
    return cost.min(1).values.mean()


def fit_heatmap(lat: Lattice, train: np.ndarray, val: np.ndarray, seed: int, epochs: int = 40, patience: int = 10,
                width: int = 32, loss: str = "mse") -> tuple[HeatmapHead, dict[str, Any]]:  # fmt: skip
    """One heatmap head fitted on rows ``train`` (and their mirror images when ``lat.mirror``) with ``loss``
    (:func:`point_loss`), early stopping on ``val``'s value of the same loss; returns the best epoch's head and its
    record."""
    if loss not in LOSSES:
        raise ValueError(f"loss must be one of {', '.join(LOSSES)}, not {loss!r}")
    torch.manual_seed(seed)
    gen = torch.Generator().manual_seed(seed)
    tr, va_idx = torch.from_numpy(np.asarray(train)), torch.from_numpy(np.asarray(val))
    flip = torch.tensor([1.0, -1.0, 1.0])
    # training samples: (problem, mirrored?)
    samples = torch.cat([torch.stack([tr, torch.zeros_like(tr)], 1)]
                        + ([torch.stack([tr, torch.ones_like(tr)], 1)] if lat.mirror else []))  # fmt: skip
    head = HeatmapHead(lat.channels, lat.coords, lat.k, width)
    opt = torch.optim.Adam(head.parameters(), lr=1e-3, weight_decay=1e-4)
    best, best_state, best_epoch, since, t1 = float("inf"), None, 0, 0, time.perf_counter()
    bar = progress_bar(epochs, f"heatmap fit, seed {seed}", "epoch", leave=False)
    for epoch in range(1, epochs + 1):
        head.train()
        for b in samples[torch.randperm(len(samples), generator=gen)].split(32):
            i, m = b[:, 0], b[:, 1].bool()
            feat = lat.Fn[i].clone()
            tgt = lat.q[i].clone()
            if m.any():
                feat[m] = lat.Fmn[i[m]]
                tgt[m] = tgt[m] * flip
            value = point_loss(head(feat, lat.half[i]), tgt, loss)
            opt.zero_grad(set_to_none=True)
            value.backward()
            opt.step()
        val_loss = float(point_loss(lat.run(head, va_idx), lat.q[va_idx], loss))
        bar.set_postfix(val=val_loss, best=min(best, val_loss))
        bar.update(1)
        if val_loss < best:
            best, best_epoch, since = val_loss, epoch, 0
            best_state = {key: v.clone() for key, v in head.state_dict().items()}
        else:
            since += 1
            if since >= patience:
                break
    bar.close()
    head.load_state_dict(best_state)
    return head, {"seed": seed, "loss": loss, "best_epoch": best_epoch, "epochs_run": epoch, "best_val_loss": best,
                  "fit_time_s": time.perf_counter() - t1}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data", help="the pipeline's data folder (default data/)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports",
                    help="folder for the report (default reports/, where the committed one is replaced)")
    ap.add_argument("--seeds", type=_portable.at_least(1), default=3, help="fits (seeds 0, 1, ...; default 3)")
    ap.add_argument("--epochs", type=_portable.at_least(1), default=40, help="epoch cap (default 40)")
    ap.add_argument("--patience", type=_portable.at_least(1), default=10,
                    help="early-stopping patience in epochs (default 10)")
    ap.add_argument("--width", type=_portable.at_least(1), default=32, help="channels of the head's convolutions")
    ap.add_argument("--mirror", action="store_true", help="also train on the problem-frame mirror images")
    ap.add_argument("--threads", type=_portable.at_least(1), default=2, help="torch threads (default 2)")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    ds = load_label_dataset(a.data / "labels" / "train")
    s = from_mapping(FinetuneSettings, yaml.safe_load((ROOT / "conf" / "finetune" / "default.yaml").read_text()),
                     "finetune")  # fmt: skip
    split = scene_split(ds, s.test_fraction, s.val_fraction, s.seed)
    voxnet, _, _ = load_checkpoint(a.data / "pretrain" / "voxnet.pt")
    voxnet.eval()
    stage_model = load_predictor(a.data / "finetune" / "model.pt").model  # before the fits, which take minutes
    k = ds.n_labels
    lat = Lattice(ds, voxnet, split.train, a.mirror)
    te_idx = torch.from_numpy(split.test)
    labels_te = ds.labels_m()[split.test]
    seg = matched_error(segment_baseline(ds.starts_goals_m()[split.test], even_fractions(k)), labels_te)
    fam = np.asarray(ds.families).astype(str)[split.test]
    fits, preds = [], []
    for seed in range(a.seeds):
        head, fit = fit_heatmap(lat, split.train, split.val, seed, a.epochs, a.patience, a.width)
        pred_m = lat.to_metres(te_idx, lat.run(head, te_idx))
        preds.append(pred_m)
        err = matched_error(pred_m, labels_te)
        fit = {**fit, "test_error_m": float(err.mean()), "ratios": _family_ratios(err, seg, fam)}
        fits.append(fit)
        print(f"seed {seed}: test {fit['test_error_m']:.4f} m, ratio {fit['ratios']['all']:.3f}, "
              f"best epoch {fit['best_epoch']} of {fit['epochs_run']}, {fit['fit_time_s']:.0f} s",
              flush=True)  # fmt: skip
    stage_pred = ds.denormalize(predict_normalized(stage_model, ds, split.test)).reshape(-1, k, 3)
    stage_err = matched_error(stage_pred, labels_te)
    # averages of ordered predictions (both heads predict the labels in their start-to-goal order)
    heat_mean = np.mean(preds, axis=0)
    ensembles = {
        f"heatmap head, the {a.seeds} fits averaged": heat_mean,
        "heatmap fits averaged + the stage's model, half each": 0.5 * (heat_mean + stage_pred),
    }
    ens = {}
    for name, p in ensembles.items():
        e = matched_error(p, labels_te)
        ens[name] = {"test_error_m": float(e.mean()), "ratios": _family_ratios(e, seg, fam)}
    groups = ["all", *sorted(set(fam.tolist()))]
    mean = {g: float(np.mean([f["ratios"][g] for f in fits])) for g in groups}
    out = {"fits": fits, "mean_ratios": mean, "mean_test_error_m": float(np.mean([f["test_error_m"] for f in fits])),
           "stage_model": {"test_error_m": float(stage_err.mean()), "ratios": _family_ratios(stage_err, seg, fam)},
           "segment_even_m": float(seg.mean()), "n_test": len(split.test), "mirror": a.mirror, "width": a.width,
           "epochs": a.epochs, "patience": a.patience, "params": sum(p.numel() for p in head.parameters()),
           "feature_time_s": lat.feature_s, "ensembles": ens}  # fmt: skip
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(a.out / "finetune_heatmap.json", json.dumps(out, indent=2, sort_keys=True) + "\n")
    counts = {g: int(len(fam) if g == "all" else (fam == g).sum()) for g in groups}
    rng = {g: (min(f["ratios"][g] for f in fits), max(f["ratios"][g] for f in fits)) for g in groups}
    flags = f"--seeds {a.seeds}" + (" --mirror" if a.mirror else "")
    lines = [
        f"# A localizing (heatmap) head on the frozen convolutions ({len(split.train)} train / {len(split.val)} val / "
        f"{len(split.test)} test problems)", "",
        f"Written by `benchmarks/finetune_heatmap.py {flags}`: test error over `segment_even`'s on the same problems, "
        f"by family; the heatmap head is the mean of {a.seeds} fit(s) (seeds 0, 1, ...), the range in brackets; "
        f"{out['params']:,} trainable parameters. The stage's model is `data/finetune/model.pt` (its dense head).", "",
        "| head | " + " | ".join(f"{g} ({counts[g]})" for g in groups) + " |",
        "|---|" + "---|" * len(groups),
        "| the stage's model (dense layers) | " + " | ".join(f"{out['stage_model']['ratios'][g]:.3f}" for g in groups)
        + " |",
        "| heatmap head | " + " | ".join(f"{mean[g]:.3f} [{rng[g][0]:.3f}, {rng[g][1]:.3f}]" for g in groups) + " |",
        *(f"| {name} | " + " | ".join(f"{r['ratios'][g]:.3f}" for g in groups) + " |" for name, r in ens.items()),
        "", f"Test error: heatmap head {out['mean_test_error_m']:.4f} m, the stage's model "
        f"{out['stage_model']['test_error_m']:.4f} m, `segment_even` {out['segment_even_m']:.4f} m.",
    ]  # fmt: skip
    atomic_write_text(a.out / "finetune_heatmap.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    import _portable  # the stages' AVX2 kernels: the committed draw's figures on every machine

    _portable.ensure()
    with _portable.one_line_errors():
        raise SystemExit(main())
