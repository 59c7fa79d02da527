"""Is the bottleneck prediction multi-modal, and can the grid tell which mode? A K-hypothesis head on the stage's fit.

    .venv/bin/python benchmarks/finetune_modes.py [--k 1,2,3] [--lambdas 0.01,0.1] [--seeds 2] [--spread 0.15]

The ``finetune`` stage's network (pretrained VoxNet convolutions frozen, problem frame, segment offsets, feature
normalization, mirror augmentation: ``conf/finetune/default.yaml``) with its last layer widened to K hypotheses
of three points each, plus a K-way mode classifier on the same hidden layer (the start and goal concatenated, as
for the points). Trained with the relaxed winner-takes-all loss of multiple-choice learning (Guzman-Rivera et
al. 2012; Rupprecht et al. 2017): ``(1 - eps) * min_k MSE_k + eps * mean_k MSE_k``, plus ``lambda`` times the
cross-entropy of the classifier against the hypothesis that won. Early stopping on the validation MSE of the
classifier's choice (what a planner would be given). On the stage's test split, in metres (matched, order-free):

* ``top1``: the classifier's hypothesis, the prediction one would deploy;
* ``best_of_k``: the hypothesis nearest the label (an oracle choice): how much multi-modality there is to use;
* ``classifier_acc``: how often the classifier picks that nearest hypothesis.

If ``best_of_k`` is far below K = 1's error but ``top1`` is not, the expert's path has several sides and the grid
does not say which one it takes: no head trained on these labels can do better than the mean. Each fit takes
1-2 min on 2 cores (cached features). Writes ``reports/finetune_modes.{json,md}``; nothing is asserted.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import math
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch
import yaml
from torch import nn

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))  # _portable

import _portable  # noqa: E402
from brrt.atomic import atomic_write_text  # noqa: E402
from brrt.errors import BrrtInputError  # noqa: E402
from brrt.config import from_mapping  # noqa: E402
from brrt.labelling.dataset import load_label_dataset  # noqa: E402
from brrt.learning.checkpoint import load_checkpoint  # noqa: E402
from brrt.learning.finetune import (  # noqa: E402
    FinetuneSettings, _baselines, _features_of, build_model, scene_split, tensor_dataset)
from brrt.learning.metrics import matched_error  # noqa: E402
from brrt.learning.train import deterministic  # noqa: E402

EPS = 0.05  # relaxed winner-takes-all (default): every hypothesis keeps a little of the gradient (no dead ones)


class MultiHead(nn.Module):
    """K hypotheses of the stage's head (problem frame, segment offsets) and a K-way classifier."""

    def __init__(self, net, k: int, seed: int, spread: float = 0.0) -> None:
        super().__init__()
        c = net.config
        self.net, self.k = net, k
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(seed + 1000)
            self.out = nn.Linear(c.fc_hidden + c.cond_dim, 9 * k)
            self.cls = nn.Linear(c.fc_hidden + c.cond_dim, k)
        # a small random spread of the hypotheses' start (else they begin alike and only eps separates them);
        # with ``spread`` > 0 hypothesis j starts that far (normalized units) to one side of the start-goal
        # segment, at angle 2 pi j / K in the problem frame's y-z plane (K = 2: left and right)
        with torch.no_grad():
            b = 0.02 * torch.randn(k, 3, 3, generator=torch.Generator().manual_seed(seed))
            if spread > 0 and k > 1:
                ang = 2 * torch.pi * torch.arange(k) / k
                b[:, :, 1] += spread * torch.cos(ang)[:, None]
                b[:, :, 2] += spread * torch.sin(ang)[:, None]
            self.out.bias.copy_(b.reshape(-1))

    def forward(self, feat: torch.Tensor, cond: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        net = self.net
        if net.config.feature_norm:
            feat = (feat - net.feat_mean) / net.feat_std
        h = torch.cat([net.hidden(feat), cond], dim=1)
        q = self.out(h).reshape(len(h), self.k, 3, 3)  # (B, K, 3 points, xyz) in the problem frame
        _, rot = net.frame_of(cond)
        base = net.offset(cond).reshape(len(h), 3, 3)  # the stage head's own segment points (1/4, 1/2, 3/4)
        pts = base[:, None] + torch.einsum("bij,bkpj->bkpi", rot, q)
        return pts.reshape(len(h), self.k, 9), self.cls(h)


def _loss(pts: torch.Tensor, logits: torch.Tensor, y: torch.Tensor, lam: float, eps: float = EPS) -> torch.Tensor:
    e = ((pts - y[:, None, :]) ** 2).mean(dim=2)  # (B, K)
    win = e.argmin(dim=1)
    wta = (1 - eps) * e.gather(1, win[:, None]).squeeze(1) + eps * e.mean(dim=1) if e.shape[1] > 1 else e[:, 0]
    ce = nn.functional.cross_entropy(logits, win) if e.shape[1] > 1 else torch.zeros(())
    return wta.mean() + lam * ce


def _top1(pts: torch.Tensor, logits: torch.Tensor) -> torch.Tensor:
    return pts[torch.arange(len(pts)), logits.argmax(dim=1)]


def fit_one(k: int, lam: float, seed: int, feats, s: FinetuneSettings, voxnet, stats,
            spread: float = 0.0, eps: float = EPS) -> tuple[MultiHead, dict]:  # fmt: skip
    net = build_model("frozen", voxnet, s, n_outputs=9, seed=seed)  # the new hidden layer seeded too
    if s.feature_norm:
        net.set_feature_stats(*stats)
    head = MultiHead(net, k, seed, spread)
    params = [p for p in head.parameters() if p.requires_grad]
    (ftr, ctr, ytr), (fva, cva, yva) = feats["train"], feats["val"]
    best, best_state, since, epochs = float("inf"), None, 0, 0
    with deterministic(seed, s.threads, torch.device("cpu")):
        opt = torch.optim.Adam(params, lr=s.lr, weight_decay=s.weight_decay)
        gen = torch.Generator().manual_seed(seed)
        for epoch in range(1, s.epochs + 1):
            head.train()
            perm = torch.randperm(len(ytr), generator=gen)
            for i in range(0, len(perm), s.batch_size):
                b = perm[i : i + s.batch_size]
                loss = _loss(*head(ftr[b], ctr[b]), ytr[b], lam, eps)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
            head.eval()
            with torch.no_grad():
                val = float(nn.functional.mse_loss(_top1(*head(fva, cva)), yva))
            epochs = epoch
            if val < best:
                best, since, best_state = val, 0, copy.deepcopy(head.state_dict())
            else:
                since += 1
                if since >= s.patience:
                    break
    head.load_state_dict(best_state)
    head.eval()
    return head, {"best_val_mse": best, "epochs_run": epochs}


def score(head: MultiHead, feats, ds, test_idx) -> dict:
    f, c, _ = feats["test"]
    with torch.no_grad():
        pts, logits = head(f, c)
    label = ds.labels_m()[test_idx]
    per = np.stack([matched_error(ds.denormalize(pts[:, j].double().numpy()), label) for j in range(head.k)], axis=1)
    choice = logits.argmax(dim=1).numpy()
    top1 = per[np.arange(len(per)), choice]
    return {"top1_m": float(top1.mean()), "best_of_k_m": float(per.min(axis=1).mean()),
            "classifier_acc": float(np.mean(choice == per.argmin(axis=1))),
            "mode_share": np.bincount(choice, minlength=head.k).tolist()}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data", help="the pipeline's data folder (default data/)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports",
                    help="folder for the report (default reports/, where the committed one is replaced)")
    ap.add_argument("--k", default="1,2,3", help="hypothesis counts (comma-separated)")
    ap.add_argument("--lambdas", default="0.01,0.1", help="classifier loss weights (comma-separated; K = 1 has none)")
    ap.add_argument("--seeds", type=_portable.at_least(1), default=2,
                    help="fits per row (seeds of the new layers and batch order)")
    ap.add_argument("--spread", type=_portable.in_range(0.0), default=0.0,
                    help="start hypothesis j this far to the side of the segment (normalized units; 0: 2 cm noise)")
    ap.add_argument("--eps", type=_portable.in_range(0.0, 1.0), default=EPS,
                    help=f"relaxed winner-takes-all weight of the losers (default {EPS})")
    a = ap.parse_args(argv)
    ks = _portable.number_list(ap, a.k, "--k")
    lams = _portable.number_list(ap, a.lambdas, "--lambdas", float)
    if not ks or min(ks) < 1:
        ap.error(f"--k: positive integers, got {a.k!r}")
    if not lams:
        ap.error("--lambdas: at least one value")
    if not all(math.isfinite(v) and v >= 0 for v in lams):
        ap.error(f"--lambdas: finite weights >= 0, got {a.lambdas!r}")
    conf = yaml.safe_load((ROOT / "conf" / "finetune" / "default.yaml").read_text())
    s = dataclasses.replace(from_mapping(FinetuneSettings, conf, "finetune"), ablations=False)
    if not (s.frame == "problem" and s.output_offset == "segment"):
        raise BrrtInputError("finetune_modes.py builds the stage's problem-frame, segment-offset head: "
                         f"conf/finetune/default.yaml has frame {s.frame!r}, "
                         f"output_offset {s.output_offset!r}")  # fmt: skip
    ds = load_label_dataset(a.data / "labels" / "train")
    voxnet, _, _ = load_checkpoint(a.data / "pretrain" / "voxnet.pt")
    split = scene_split(ds, s.test_fraction, s.val_fraction, s.seed)
    b = _baselines(ds, split.train, split.test)["segment_even"]
    net = build_model("frozen", voxnet, s, n_outputs=9, seed=s.seed)
    t0 = time.perf_counter()
    feats = {}
    with deterministic(s.seed, s.threads, torch.device("cpu")):
        for name, idx, mirror in (("train", split.train, s.mirror_augment), ("val", split.val, False),
                                  ("test", split.test, False)):  # fmt: skip
            g, c, y = tensor_dataset(ds, idx, mirror=mirror).tensors
            feats[name] = (_features_of(net, g, c, torch.device("cpu")), c, y)
    stats = (feats["train"][0].mean(dim=0), feats["train"][0].std(dim=0))  # as the stage's fit computes them
    print(f"features: {time.perf_counter() - t0:.0f} s; segment_even {b:.4f} m", flush=True)
    rows = []
    for k in ks:
        for lam in (lams if k > 1 else [0.0]):
            t0 = time.perf_counter()
            fits = []
            for seed in range(a.seeds):
                head, h = fit_one(k, lam, s.seed + seed, feats, s, voxnet, stats, a.spread, a.eps)
                fits.append({**h, **score(head, feats, ds, split.test)})
            row = {"k": k, "lambda": lam, "fits": fits, "time_s": time.perf_counter() - t0,
                   **{m: float(np.mean([f[m] for f in fits]))
                      for m in ("top1_m", "best_of_k_m", "classifier_acc")}}  # fmt: skip
            row["top1_ratio"], row["best_of_k_ratio"] = row["top1_m"] / b, row["best_of_k_m"] / b
            rows.append(row)
            print(f"K {k} lambda {lam:g}: top1 {row['top1_m']:.4f} m ({row['top1_ratio']:.3f}), best of K "
                  f"{row['best_of_k_m']:.4f} m ({row['best_of_k_ratio']:.3f}), classifier {row['classifier_acc']:.2f} "
                  f"({row['time_s']:.0f} s)", flush=True)  # fmt: skip
    out = {"segment_even_m": b, "spread": a.spread, "n_train": int(len(split.train)), "n_val": int(len(split.val)),
           "n_test": int(len(split.test)), "seeds": a.seeds, "eps": a.eps, "rows": rows}  # fmt: skip
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(a.out / "finetune_modes.json", json.dumps(out, indent=2, sort_keys=True) + "\n")
    lines = [f"# K-hypothesis heads ({out['n_train']} train / {out['n_val']} val / {out['n_test']} test problems)", "",
             f"Written by `benchmarks/finetune_modes.py --k {a.k} --lambdas {a.lambdas} --seeds {a.seeds} "
             f"--spread {a.spread:g} --eps {a.eps:g}`: the stage's head with K hypotheses and a mode classifier, "
             f"relaxed winner-takes-all (eps {a.eps:g}); each row the mean of "
             f"{a.seeds} fits. Errors in m on the test split, ratios to `segment_even` ({b:.4f} m).", "",
             "| K | lambda | top-1 (deployed) | / segment_even | best of K (oracle choice) | / segment_even | "
             "classifier picks the best |", "|---:|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for r in rows:
        lines.append(f"| {r['k']} | {r['lambda']:g} | {r['top1_m']:.4f} | {r['top1_ratio']:.3f} | "
                     f"{r['best_of_k_m']:.4f} | {r['best_of_k_ratio']:.3f} | {r['classifier_acc']:.0%} |")  # fmt: skip
    atomic_write_text(a.out / "finetune_modes.md", "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    import _portable  # the stages' AVX2 kernels: the committed draw's figures on every machine

    _portable.ensure()
    with _portable.one_line_errors():
        raise SystemExit(main())
