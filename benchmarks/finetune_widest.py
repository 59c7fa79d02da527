"""Widest-path fields: the geodesic fields' heatmap head told also which route between the start and the goal is the
widest one, and where that route is narrowest.

    .venv/bin/python benchmarks/finetune_widest.py [--seeds 2]   # after `dvc repro finetune`

The labels are the three lowest-clearance points of the expert's first path. ``finetune_geodesic.py``'s fields say
where the *short* free paths run (``through``) and how close every voxel is to an obstacle (``near``); neither says
how wide a route is along its whole length, which is a property of the route, not of a voxel: a gap a little wider
than the tool passes the ``through`` field as well as a wide one. The widest (maximin-clearance) route is what a
threshold sweep of the free space finds. For clearance levels ``c_k = r + k * step`` (``r`` the tool radius,
``--levels`` of them, ``step`` half a voxel), ``F_k`` = the voxels whose distance to the nearest occupied voxel
(``edt``) exceeds ``c_k``, split into 26-connected components (``scipy.ndimage.label``; shared by a scene's
problems). At each level the start and the goal join their nearest voxel of ``F_k`` if it lies within 1.5 (c_k -
edt(end)) + 1.5 voxels of them (as far as the level's clearance asks them to move; farther, and the end would jump
to free space it cannot reach at that clearance: the level does not join them). Then, per problem:

* ``W*``: the highest level at which the start and the goal lie in one component (the bottleneck clearance of the
  widest route, to within a step); ``B(x)``: the highest level at which voxel ``x`` lies in their component (the
  clearance of the widest route from the start to the goal through ``x``);
* ``wide``: exp(-(W* - B(x)) / tau), 1 on the widest routes, 0 where no route passes;
* ``through wide``: the ``through`` field (exp(-excess / tau) of the 26-connected geodesics) computed in ``F_{k*}``
  alone: the short paths among the widest routes;
* ``pinch``: ``through wide`` * exp(-(edt(x) - c_{k*}) / tau): where the short widest paths come closest to an
  obstacle, the places a path through the widest route must squeeze (the bottlenecks, if the expert takes it).

The three come on top of the four geodesic fields (``brrt.learning.geodesic``), resampled along the problem frame
and pooled to conv2's lattice like them (``finetune_geodesic.lattice_fields``), standardized with the training
rows' statistics. Heads (the heatmap fit of ``finetune_heatmap.py`` without the convolutions' features, ``--seeds``
fits each): ``geodesic only`` (``finetune_geodesic.py``'s best head at the stage's data size, again, for a
comparison on this machine), ``geodesic + widest`` and ``widest only``. The report gives the validation loss, the
test ratio by family (the stage's split) and the evaluation problems' ratio, as ``finetune_geodesic.py``'s does.

``--bounded`` counts the grid's faces as obstacles for the widest fields (the sensed free space otherwise runs on
past them, and the widest route often goes round the scene). Found on 2026-12-22 (``docs/finetune_studies.md``,
*Widest-path fields*): they add nothing to the geodesic fields (test ratio 0.607 against 0.604, 2 fits each).

Cost on 2 cores: the widest fields 8-9 ms a problem in numpy with 16 levels, 22 ms with 32 (one ``ndimage.label``
per level and scene, a nearest-voxel search per level and problem, two more geodesic searches); a fit 2-4 min alone
on 2 threads; ``--seeds 2`` with two heads 17 min. Writes ``reports/finetune_widest.{json,md}``
(``finetune_widest_levelsN`` with ``--levels N`` other than 16, ``_bounded`` with ``--bounded``); nothing is
asserted.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy import ndimage

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import _portable  # noqa: E402

from brrt.atomic import atomic_write_text  # noqa: E402
from brrt.labelling.dataset import load_label_dataset  # noqa: E402
from brrt.learning.geodesic import TAU, GeodesicFields, geodesic_distances, nearest_free  # noqa: E402
from finetune_geodesic import field_lattices, on_lattice, scorer, standardize, with_channels  # noqa: E402
from finetune_heatmap import Lattice, fit_heatmap  # noqa: E402
from finetune_reverse import settings, stage_inputs  # noqa: E402

WIDE_FIELDS = ("wide", "through wide", "pinch")
LEVELS = 16
_CONN26 = np.ones((3, 3, 3), dtype=bool)


class WidestFields:
    """``fields(grid, start, goal)`` -> ``(3, X, Y, Z)`` float32: :data:`WIDE_FIELDS` of one problem on its world
    grid (the module's docstring defines them). ``origin``, ``voxel`` and ``tool_radius`` as
    :class:`brrt.learning.geodesic.GeodesicFields`' (whose distance transform this uses); ``levels`` clearance
    levels ``tool_radius + k * step``, ``step`` half a voxel by default; ``bounded``: the grid's faces count as
    obstacles (else the free space runs on past them, as in the geodesic fields). The last grid's components are
    cached, so a scene's problems asked in a row share them. ``level`` (after a call) is the last problem's ``k*``,
    -1 when the start and the goal are never joined."""

    def __init__(self, origin: np.ndarray, voxel: float, tool_radius: float, tau: float = TAU, levels: int = LEVELS,
                 step: float | None = None, bounded: bool = False) -> None:  # fmt: skip
        if levels < 1 or not tau > 0 or (step is not None and not step > 0):
            raise ValueError(f"WidestFields: levels >= 1, tau > 0 and step > 0, not {levels}, {tau}, {step}")
        self.gf = GeodesicFields(origin, voxel, tool_radius, tau)
        self.origin, self.voxel, self.r, self.tau = self.gf.origin, float(voxel), float(tool_radius), float(tau)
        self.step = 0.5 * self.voxel if step is None else float(step)
        self.c = self.r + self.step * np.arange(levels)
        self.bounded = bool(bounded)
        self._key: bytes | None = None
        self.level = -1
        self.query_s, self.n_query = 0.0, 0

    def _prepare(self, grid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        key = grid.tobytes()
        if key != self._key:
            if self.bounded:  # the grid's faces as obstacles: a shell of occupied voxels around it
                occ = np.pad(grid > 0, 1, constant_values=True)
                edt = ndimage.distance_transform_edt(~occ)[1:-1, 1:-1, 1:-1] * self.voxel
            else:
                edt = self.gf._prepare(grid)[0]
            comps = np.zeros((len(self.c), *grid.shape), np.int32)
            for k, c in enumerate(self.c):
                comps[k] = ndimage.label(edt > c, structure=_CONN26)[0]
            self._key, self._cache = key, (edt, comps)
        return self._cache

    def _centre(self, flat: int, shape: tuple[int, ...]) -> np.ndarray:
        return self.origin + (np.asarray(np.unravel_index(flat, shape)) + 0.5) * self.voxel

    def fields(self, grid: np.ndarray, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
        grid = np.asarray(grid)
        if grid.ndim != 3:
            raise ValueError(f"WidestFields.fields: a 3-D grid, not shape {grid.shape}")
        edt, comps = self._prepare(grid)
        t0 = time.perf_counter()
        out = np.zeros((len(WIDE_FIELDS), *grid.shape), np.float32)
        best = np.full(grid.shape, -1, np.int64)  # B(x) as a level index, -1: no route through x
        pts = (np.asarray(start, dtype=np.float64), np.asarray(goal, dtype=np.float64))
        shape = np.array(grid.shape)
        end_edt = [float(edt[tuple(np.clip(np.floor((p - self.origin) / self.voxel).astype(int), 0, shape - 1))])
                   for p in pts]  # fmt: skip
        top, top_ends = -1, None
        for k in range(len(self.c)):
            lab = comps[k]
            if not lab.any():
                break
            ends = nearest_free(lab > 0, self.origin, self.voxel, pts)
            if any(np.linalg.norm(self._centre(e, grid.shape) - p) > 1.5 * max(self.c[k] - ce, 0.0) + 1.5 * self.voxel
                   for e, p, ce in zip(ends, pts, end_edt)):  # fmt: skip
                continue  # an end would have to jump to the level's free space
            a, b = int(lab.flat[ends[0]]), int(lab.flat[ends[1]])
            if a != b:
                continue  # (a higher level may still join them: the ends' nearest voxels move with the level)
            best[lab == a] = k
            top, top_ends = k, ends
        self.level = top
        if top >= 0:
            out[0] = np.where(best >= 0, np.exp(-(self.c[top] - self.c[np.maximum(best, 0)]) / self.tau), 0.0)
            free = comps[top] > 0
            d_s, d_g = geodesic_distances(free, self.voxel, top_ends)
            shortest = float(d_s.flat[top_ends[1]])
            total = d_s + d_g
            ok = np.isfinite(total)
            out[1] = np.where(ok, np.exp(-np.maximum(np.where(ok, total - shortest, 0.0), 0.0) / self.tau), 0.0)
            out[2] = out[1] * np.exp(-np.maximum(edt - self.c[top], 0.0) / self.tau)
        self.query_s, self.n_query = self.query_s + time.perf_counter() - t0, self.n_query + 1
        return out


def lattice_widest(ds: Any, lat: Lattice, tool_radius: float, chunk: int = 64, tau: float = TAU,
                   levels: int = LEVELS, bounded: bool = False) -> tuple[torch.Tensor, dict]:  # fmt: skip
    """:class:`WidestFields` of every problem of ``ds`` on ``lat``'s problem-frame lattice, ``(n, 3, m, m, m)``
    unstandardized (as ``finetune_geodesic.lattice_fields``), and their cost: ``query_ms`` per problem and the
    distribution of ``W*`` (``joined``: problems whose start and goal some level joins)."""
    g = ds.meta["grid"]
    wf = WidestFields(np.asarray(g["origin"]), float(g["voxel_size"]), tool_radius, tau, levels, bounded=bounded)
    sg = ds.starts_goals_m()
    tops: list[int] = []

    def fields(i: int) -> np.ndarray:
        f = wf.fields(ds.grid(i), sg[i, 0], sg[i, 1])
        tops.append(wf.level)
        return f

    t0 = time.perf_counter()
    out = on_lattice(ds, lat, fields, chunk)
    top = np.asarray(tops)
    w_star = wf.c[top[top >= 0]] - tool_radius
    cost = {"query_ms": 1000.0 * wf.query_s / max(wf.n_query, 1), "total_s": time.perf_counter() - t0,
            "n_queries": wf.n_query, "joined": int((top >= 0).sum()),
            "w_star_minus_r_m": {"median": float(np.median(w_star)) if len(w_star) else None,
                                 "at_top_level": int((top == levels - 1).sum())}}  # fmt: skip
    return out, cost


HEADS = {"geodesic only": (True, False), "geodesic + widest": (True, True), "widest only": (False, True)}


def _cell(v: list[float]) -> str:
    return f"{np.mean(v):.3f} [{min(v):.3f}, {max(v):.3f}]" if len(v) > 1 else f"{np.mean(v):.3f}"


def render(out: dict) -> list[str]:
    groups, eval_groups = out["test_groups"], out["eval_groups"]
    lines = [
        f"# Widest-path fields for the heatmap head ({out['n_train']} train / {out['n_val']} val / {out['n_test']} "
        f"test problems; {out['n_eval']} evaluation problems)", "",
        f"Written by `benchmarks/finetune_widest.py --seeds {out['seeds']} --levels {out['levels']}"
        + (" --bounded" if out.get("bounded") else "")
        + (f" --epochs {out['epochs']}" if out["epochs"] != out.get("epochs_default", out["epochs"]) else "")
        + f"`: per head the "
        f"mean of {out['seeds']} fit(s), the range in brackets, each early-stopped (patience {out['patience']}) within "
        f"{out['epochs']} epochs; \"averaged\": the ratio of the fits' mean prediction. Val loss: normalized MSE. "
        "Ratios: matched error over `segment_even`'s; test: the stage's test split, by family; eval: "
        "`data/labels/eval`.", "",
        "| head | channels | val loss | " + " | ".join(f"test: {g}" for g in groups) + " | averaged | eval: all |",
        "|---|---:|---:|" + "---:|" * (len(groups) + 2),
    ]  # fmt: skip
    for name, h in out["heads"].items():
        f = h["fits"]
        cells = [str(h["channels"]), f"{np.mean([x['best_val_loss'] for x in f]):.5f}"]
        cells += [_cell([x["test_ratios"][g] for x in f]) for g in groups]
        cells += [f"{h['averaged']['test_ratios']['all']:.3f}", _cell([x["eval_ratios"]["all"] for x in f])]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    lines += ["", "By evaluation family (mean of the fits):", "",
              "| head | " + " | ".join(eval_groups) + " |", "|---|" + "---:|" * len(eval_groups)]  # fmt: skip
    for name, h in out["heads"].items():
        lines.append(f"| {name} | " + " | ".join(f"{np.mean([x['eval_ratios'][g] for x in h['fits']]):.3f}"
                                                for g in eval_groups) + " |")  # fmt: skip
    c = out["widest_cost"]["train"]
    lines += ["", f"Widest fields: {c['query_ms']:.0f} ms a problem on one core (numpy; {c['n_queries']} problems), "
              f"start and goal joined at some level in {c['joined']} of them, median W* - r = "
              f"{c['w_star_minus_r_m']['median']:.3f} m, {c['w_star_minus_r_m']['at_top_level']} at the top level. "
              "Fit times: " + ", ".join(f"{n} {np.mean([f['fit_time_s'] for f in h['fits']]):.0f} s"
                                         for n, h in out["heads"].items()) + "."]  # fmt: skip
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data", help="the pipeline's data folder (default data/)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports",
                    help="folder for the report (default reports/, where the committed one is replaced)")
    ap.add_argument("--seeds", type=_portable.at_least(1), default=2, help="fits per head (seeds 0, 1, ...; default 2)")
    ap.add_argument("--heads", default=",".join(HEADS), help=f"comma-separated, of {', '.join(HEADS)}")
    ap.add_argument("--levels", type=_portable.at_least(1), default=LEVELS,
                    help=f"clearance levels, half a voxel apart (default {LEVELS})")
    ap.add_argument("--bounded", action="store_true", help="the grid's faces count as obstacles for the widest fields")
    ap.add_argument("--epochs", type=_portable.at_least(1),
                    help="epoch cap (default: the heatmap head's, conf/finetune/heatmap.yaml)")
    ap.add_argument("--threads", type=_portable.at_least(1), default=2, help="torch threads (default 2)")
    a = ap.parse_args(argv)
    heads = [h.strip() for h in a.heads.split(",") if h.strip()]
    if not heads or any(h not in HEADS for h in heads):
        ap.error(f"--heads: a comma-separated list of {', '.join(HEADS)}, got {a.heads!r}")
    torch.set_num_threads(a.threads)
    s = settings("heatmap")
    epochs = s.epochs if a.epochs is None else a.epochs
    ds, voxnet, split = stage_inputs(a.data, s)
    train = split.train
    ev = load_label_dataset(a.data / "labels" / "eval")
    tool_radius = _portable.labels_tool_radius(ds, a.data / "labels")
    t0 = time.perf_counter()
    fl = field_lattices(ds, ev, voxnet, train, tool_radius)
    lat, lat_ev, g_tr, g_ev = fl.lat, fl.lat_ev, fl.train, fl.eval
    w_tr, cost_tr = lattice_widest(ds, lat, tool_radius, levels=a.levels, bounded=a.bounded)
    w_ev, cost_ev = lattice_widest(ev, lat_ev, tool_radius, levels=a.levels, bounded=a.bounded)
    w_tr, wstats = standardize(w_tr, train)
    w_ev, _ = standardize(w_ev, stats=wstats)
    print(f"features and fields: {time.perf_counter() - t0:.0f} s; widest: train {cost_tr}, eval {cost_ev}", flush=True)

    n_ev = len(ev)
    te, ev_idx = torch.from_numpy(split.test), torch.arange(n_ev)
    scores, fam_te, fam_ev, _ = scorer(ds, ev, split.test)

    out: dict[str, Any] = {"seeds": a.seeds, "levels": a.levels, "bounded": a.bounded,
                           "step_m": 0.5 * float(ds.meta["grid"]["voxel_size"]),
                           "epochs": epochs, "epochs_default": s.epochs,
                           "patience": s.patience, "n_train": len(train), "n_val": len(split.val),
                           "n_test": len(split.test), "n_eval": n_ev, "tau": TAU, "fields": list(WIDE_FIELDS),
                           "tool_radius": tool_radius, "widest_cost": {"train": cost_tr, "eval": cost_ev},
                           "test_groups": ["all", *sorted(set(fam_te.tolist()))],
                           "eval_groups": ["all", *sorted(set(fam_ev.tolist()))], "heads": {}}  # fmt: skip
    for name in heads:
        geo, wide = HEADS[name]
        parts_tr = ([g_tr] if geo else []) + ([w_tr] if wide else [])
        parts_ev = ([g_ev] if geo else []) + ([w_ev] if wide else [])
        lt = with_channels(lat, False, torch.cat(parts_tr, 1))
        le = with_channels(lat_ev, False, torch.cat(parts_ev, 1))
        fits, preds = [], []
        for seed in range(a.seeds):
            head, fit = fit_heatmap(lt, train, split.val, seed, epochs, s.patience, s.heatmap_width)
            p_te, p_ev = lt.to_metres(te, lt.run(head, te)), le.to_metres(ev_idx, le.run(head, ev_idx))
            fit.update(scores(p_te, p_ev))
            fits.append(fit)
            preds.append((p_te, p_ev))
            print(f"{name}, seed {seed}: val {fit['best_val_loss']:.5f}, test {fit['test_ratios']['all']:.3f} "
                  f"{fit['test_ratios']}, eval {fit['eval_ratios']['all']:.3f}, best epoch {fit['best_epoch']} of "
                  f"{fit['epochs_run']}, {fit['fit_time_s']:.0f} s", flush=True)  # fmt: skip
        ens = scores(np.mean([p[0] for p in preds], 0), np.mean([p[1] for p in preds], 0))
        out["heads"][name] = {"channels": lt.channels, "fits": fits, "averaged": ens}
    a.out.mkdir(parents=True, exist_ok=True)
    name = "finetune_widest" + (f"_levels{a.levels}" if a.levels != LEVELS else "") + ("_bounded" if a.bounded else "")
    atomic_write_text(a.out / f"{name}.json", json.dumps(out, indent=2, sort_keys=True) + "\n")
    lines = render(out)
    atomic_write_text(a.out / f"{name}.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    import _portable  # the stages' AVX2 kernels: the committed draw's figures on every machine

    _portable.ensure()
    with _portable.one_line_errors():
        raise SystemExit(main())
