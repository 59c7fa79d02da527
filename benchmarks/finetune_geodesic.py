"""Geodesic fields: the heatmap head told where the sensed grid's short paths run, as well as what the grid holds.

    .venv/bin/python benchmarks/finetune_geodesic.py [--seeds 2]   # after `dvc repro finetune`

``benchmarks/label_predictors.py`` found that on narrow circular the shortest path through the sensed grid
predicts the labels better than the network (0.59 against 0.84), and on the other families worse: the grid holds
where the path must go, and the frozen convolutions do not say it. This study gives the heatmap head
(``finetune_heatmap.py``'s fit, the stage's ``head: heatmap``) that information directly, as four more lattice
channels computed from the sensed grid, the start and the goal, nothing else:

* ``through``: exp(-excess / tau), where excess = d_s(x) + d_g(x) - d(s, g) is how much longer than the shortest
  path the shortest path from the start to the goal through the cell is (d: 26-connected voxel geodesics through
  the free voxels; tau = 0.12 m, two voxels); 0 where no free path passes;
* ``near``: exp(-edt(x) / tau), edt the distance to the nearest occupied voxel (clearance is what the labels are
  the minima of);
* ``along``: d_s / (d_s + d_g), the cell's place along the path from the start (the labels' order); 0 where no
  path passes;
* ``through * near``: short paths close to an obstacle.

Free voxels are those farther than the tool radius from every occupied one (a voxel above 0 is occupied; unknown
space counts as free), as in ``label_predictors.py``; the start and the goal join their nearest free voxel (the
fields are ``brrt.learning.geodesic``'s, the library's, so that a stage can use them). They are computed on the
world grid, resampled along the problem frame with the convolutions' own warp
(``problem_grid``), averaged over each lattice cell's 3³ voxels around its centre, and standardized with the
training rows' statistics, like the convolutions' features.

Three heads, ``--seeds`` fits each (the new layers' initialization and batch order): ``lattice`` (the heatmap head
on the frozen convolutions' lattice: ``finetune_heatmap.py`` as it is), ``lattice + geodesic`` and ``geodesic
only`` (the four fields without the convolutions). Each is scored by its best validation loss (normalized MSE,
what early stopping sees), its test ratio (the stage's test split, matched error over ``segment_even``'s, by
family) and its ratio on the 60 evaluation problems (``data/labels/eval``, the paper's three families, other
scenes), the mean of the fits with the range in brackets. The fields' cost is reported per scene (the grid's
distance transform; and its voxel graph where the compiled kernel is not built) and per problem (two Dijkstra
searches), on one core, on top of the network's (``bench_geodesic.py`` times the two kernels alone).

``--scenes K`` adds to the training rows the problems of the first ``K`` of ``finetune_problems.py``'s 486 new
training scenes (``synth_scenes``' code with another ``train_seed``, labels of 4 expert runs, families balanced in
every prefix; synthesized and labelled once and cached under ``data/benchmarks/finetune_problems/``, which takes
about 35 min on 2 cores the first time). The validation and test splits, their labels and the evaluation problems
stay the stage's; the standardization uses all the training rows. Its reports are named ``..._scenesK``.

Cost on 2 cores without AVX-512: the features and fields 36 s for the 1060 problems (70 s with ``--reverse``); a fit
4-5 min alone on 2 threads, 6-9 min on one thread beside another run, 16-17 min so with ``--reverse`` (24-48
epochs). The defaults, ``--seeds 2``, take 45 min beside another run of the same size. With ``--scenes 486`` (3,207
training problems) the features and fields take 70 s alone, a fit of the fields alone 14-15 min alone (20 min beside
tests), 28 min with ``--reverse``.
Writes ``reports/finetune_geodesic.{json,md}``; nothing is asserted.
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import sys
import time
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import torch
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import _portable  # noqa: E402

from brrt.atomic import atomic_write_text  # noqa: E402
from brrt.labelling.dataset import load_label_dataset  # noqa: E402
from brrt.learning.geodesic import FIELDS, TAU, GeodesicFields, pool_to_lattice  # noqa: E402
from brrt.learning.metrics import even_fractions, matched_error, segment_baseline  # noqa: E402
from brrt.learning.voxnet import problem_grid  # noqa: E402
from finetune_heatmap import LOSSES, Lattice, _family_ratios, fit_heatmap  # noqa: E402
from finetune_problems import CACHED_SCENES as NEW_SCENES, with_cached_scenes  # noqa: E402
from finetune_reverse import settings, stage_inputs  # noqa: E402

NEW_RUNS = 4  # expert runs per new problem, finetune_problems.py's default
LOSS_NAMES = {"mse": "normalized MSE", "dist": "mean distance to the labels in order (normalized units)",
              "matched": "mean matched distance to the labels (normalized units)"}


def lattice_fields(ds: Any, lat: Lattice, tool_radius: float, chunk: int = 64, tau: float = TAU
                   ) -> tuple[torch.Tensor, dict]:  # fmt: skip
    """The fields of every problem of ``ds`` on ``lat``'s problem-frame lattice, ``(n, 4, m, m, m)`` unstandardized,
    and their cost on the world grid: ``grid_ms`` per scene (distance transform, and graph with scipy's kernel;
    shared by the scene's problems), ``query_ms`` per problem (two Dijkstra searches and the fields), and
    ``kernel`` (``native`` or ``scipy``, :func:`brrt.learning.geodesic.geodesic_distances`)."""
    g = ds.meta["grid"]
    gf = GeodesicFields(np.asarray(g["origin"]), float(g["voxel_size"]), tool_radius, tau)
    sg = ds.starts_goals_m()
    out = on_lattice(ds, lat, lambda i: gf.fields(ds.grid(i), sg[i, 0], sg[i, 1]), chunk)
    cost = {"grid_ms": 1000.0 * gf.prepare_s / max(gf.n_prepare, 1),
            "query_ms": 1000.0 * gf.query_s / max(gf.n_query, 1),
            "n_grids": gf.n_prepare, "n_queries": gf.n_query, "kernel": "native" if gf.native else "scipy"}  # fmt: skip
    return out, cost


def on_lattice(ds: Any, lat: Lattice, world_fields: Any, chunk: int = 64) -> torch.Tensor:
    """``world_fields(i)`` (problem ``i``'s ``(C, X, Y, Z)`` fields on its world grid, asked in row order) for every
    problem of ``ds``, resampled along ``lat``'s problem frames with the convolutions' warp and pooled to its
    lattice: ``(n, C, m, m, m)``."""
    m = lat.coords.shape[-1]
    cond = torch.from_numpy(ds.inputs).float()
    out = []
    for i0 in range(0, len(ds), chunk):
        rows = range(i0, min(i0 + chunk, len(ds)))
        w = np.stack([world_fields(i) for i in rows])
        with torch.no_grad():
            pg = problem_grid(torch.from_numpy(w), cond[i0 : i0 + len(rows)],
                              (lat.origin[i0 : i0 + len(rows)], lat.rot[i0 : i0 + len(rows)]))  # fmt: skip
        out.append(pool_to_lattice(pg, m))
    return torch.cat(out)


def scorer(ds: Any, ev: Any, test: np.ndarray) -> tuple[Any, np.ndarray, np.ndarray, dict]:
    """``(scores, fam_te, fam_ev, segment_even_m)``: ``scores(p_te, p_ev, key="")`` the matched errors in m and the
    ratios over ``segment_even``'s by family of predictions (metres) for ``ds``'s ``test`` rows and for every problem
    of ``ev``, under keys prefixed by ``key``; the two sets' family names; ``segment_even``'s mean error on each."""
    k = ds.n_labels
    labels_te, labels_ev = ds.labels_m()[test], ev.labels_m()
    seg_te = matched_error(segment_baseline(ds.starts_goals_m()[test], even_fractions(k)), labels_te)
    seg_ev = matched_error(segment_baseline(ev.starts_goals_m(), even_fractions(k)), labels_ev)
    fam_te = np.asarray(ds.families).astype(str)[test]
    fam_ev = np.asarray(ev.families).astype(str)

    def scores(p_te: np.ndarray, p_ev: np.ndarray, key: str = "") -> dict:
        e_te, e_ev = matched_error(p_te, labels_te), matched_error(p_ev, labels_ev)
        return {key + "test_error_m": float(e_te.mean()), key + "eval_error_m": float(e_ev.mean()),
                key + "test_ratios": _family_ratios(e_te, seg_te, fam_te),
                key + "eval_ratios": _family_ratios(e_ev, seg_ev, fam_ev)}  # fmt: skip

    return scores, fam_te, fam_ev, {"test": float(seg_te.mean()), "eval": float(seg_ev.mean())}


class FieldLattices(NamedTuple):
    """A training and an evaluation label dataset's problem-frame lattices (``lat``, ``lat_ev``, the second
    standardized like the first) and the geodesic fields on them (``train``, ``eval``: ``(n, C, m, m, m)``,
    standardized with the training rows' statistics ``stats``), with the fields' cost on each (``cost``)."""

    lat: Lattice
    lat_ev: Lattice
    train: torch.Tensor
    eval: torch.Tensor
    stats: tuple[torch.Tensor, torch.Tensor]
    cost: dict


def field_lattices(ds: Any, ev: Any, voxnet: Any, train: np.ndarray, tool_radius: float, tau: float = TAU,
                   sources: tuple = ()) -> FieldLattices:  # fmt: skip
    """:class:`FieldLattices` of ``ds`` (the fit's rows ``train``) and ``ev``. ``sources``: more ``(train, eval)``
    label datasets of the same problems with other grids, whose fields are stacked after theirs (channels 4.. on
    the same lattices) before the standardization."""
    lat = Lattice(ds, voxnet, train)
    lat_ev = Lattice(ev, voxnet, np.arange(len(ev)), stats=lat.stats)
    f_tr, cost_tr = lattice_fields(ds, lat, tool_radius, tau=tau)
    f_ev, cost_ev = lattice_fields(ev, lat_ev, tool_radius, tau=tau)
    for s_tr, s_ev in sources:
        f_tr = torch.cat([f_tr, lattice_fields(s_tr, lat, tool_radius, tau=tau)[0]], 1)
        f_ev = torch.cat([f_ev, lattice_fields(s_ev, lat_ev, tool_radius, tau=tau)[0]], 1)
    f_tr, stats = standardize(f_tr, train)
    f_ev, _ = standardize(f_ev, stats=stats)
    return FieldLattices(lat, lat_ev, f_tr, f_ev, stats, {"train": cost_tr, "eval": cost_ev})


def standardize(x: torch.Tensor, rows: np.ndarray | None = None,
                stats: tuple[torch.Tensor, torch.Tensor] | None = None) -> tuple[torch.Tensor, tuple]:  # fmt: skip
    """Per-channel standardization with ``rows``' statistics (or given ``stats``); returns it and the stats."""
    if stats is None:
        r = x[torch.from_numpy(np.asarray(rows))]
        stats = r.mean((0, 2, 3, 4), keepdim=True), r.std((0, 2, 3, 4), keepdim=True) + 1e-3
    return (x - stats[0]) / stats[1], stats


def with_channels(lat: Lattice, conv: bool, fields: torch.Tensor | None) -> Lattice:
    """A shallow copy of ``lat`` whose features are its convolutions' (``conv``), the standardized ``fields``, or
    both (in that order)."""
    out = copy.copy(lat)
    parts = ([lat.Fn] if conv else []) + ([fields] if fields is not None else [])
    if not parts:
        raise ValueError("with_channels: neither the convolutions nor fields")
    out.Fn = torch.cat(parts, 1) if len(parts) > 1 else parts[0]
    out.channels = int(out.Fn.shape[1])
    return out


def with_new_scenes(ds: Any, data: Path, k: int, workers: int = 2) -> tuple[Any, np.ndarray]:
    """``ds`` with the labelled problems of the first ``k`` of ``finetune_problems.py``'s new training scenes
    appended (``finetune_problems.augmented``; made and cached by ``finetune_problems.scene_lever`` if not yet
    there), and the indices of the appended rows."""
    from brrt.geometry.voxel_grid import GridSpec
    from brrt.manifest import read_manifest

    if not 1 <= k <= NEW_SCENES:
        raise ValueError(f"--scenes must lie in 1..{NEW_SCENES} (finetune_problems.py's new scenes), not {k}")
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    spec = GridSpec.from_dict(read_manifest(data / "synth_scenes", require=("grid",))["grid"])
    big, rows = with_cached_scenes(ds, params, data, spec, k, NEW_RUNS, workers)
    return big, rows(k)


HEADS = {"lattice": (True, False), "lattice + geodesic": (True, True), "geodesic only": (False, True)}


def reversed_dataset(ds: Any) -> Any:
    """``ds`` with every problem from its goal to its start: inputs ``(goal, start)``, the labels last first (the
    same swap as ``brrt.learning.finetune.reverse_problems``, on the label dataset)."""
    n, k = len(ds), ds.n_labels
    inputs = np.concatenate([ds.inputs[:, 3:6], ds.inputs[:, 0:3]], 1)
    return dataclasses.replace(ds, inputs=inputs, targets=ds.targets.reshape(n, k, 3)[:, ::-1].reshape(n, -1).copy())


def stack(a: Lattice, b: Lattice) -> Lattice:
    """One lattice of ``a``'s rows then ``b``'s (row ``i`` of ``b`` becomes ``len(a) + i``); ``a``'s dataset
    places them (the two must share its normalized frame)."""
    out = copy.copy(a)
    for name in ("Fn", "q", "half", "origin", "rot"):
        setattr(out, name, torch.cat([getattr(a, name), getattr(b, name)]))
    return out


def _row(name: str, fits: list[dict], key: str = "") -> dict:
    """A report row: per fit (or one ensemble) the val loss and the test and eval ratios of ``key`` ("" or "tta_")."""
    return {"name": name, "val": [f["best_val_loss"] for f in fits if "best_val_loss" in f and not key],
            "test": {g: [f[key + "test_ratios"][g] for f in fits] for g in fits[0][key + "test_ratios"]},
            "eval": {g: [f[key + "eval_ratios"][g] for f in fits] for g in fits[0][key + "eval_ratios"]}}  # fmt: skip


def _cell(v: list[float], bracket: bool) -> str:
    if len(v) > 1 and bracket:
        return f"{np.mean(v):.3f} [{min(v):.3f}, {max(v):.3f}]"
    return f"{np.mean(v):.3f}"


def render(out: dict) -> list[str]:
    groups = list(out["test_groups"])
    eval_groups = list(out["eval_groups"])
    flags = f"--seeds {out['seeds']}" + (" --reverse" if out.get("reverse") else "") + (
        f" --epochs {out['epochs']}" if out.get("epochs", 40) != out.get("epochs_default", 40) else "") + (
        f" --tau {out['tau']}" if out.get("tau", TAU) != TAU else "") + (
        f" --scenes {out['scenes']}" if out.get("scenes") else "") + (
        f" --loss {out['loss']}" if out.get("loss", "mse") != "mse" else "") + (
        f' --heads "{",".join(out["heads"])}"' if list(out["heads"]) != list(HEADS) else "") + (
        f" --threads {out['threads']}" if out.get("threads", 2) != 2 else "")
    more = (f", of them {out['n_train_new']} in {out['scenes']} new training scenes (4-run labels)"
            if out.get("scenes") else "")
    lines = [
        f"# Geodesic fields for the heatmap head ({out['n_train']} train{more} / {out['n_val']} val / "
        f"{out['n_test']} test problems; {out['n_eval']} evaluation problems)", "",
        f"Written by `benchmarks/finetune_geodesic.py {flags}`: per head the mean of {out['seeds']} fit(s), the "
        f"range in brackets, each fit early-stopped (patience {out.get('patience', 10)}) within "
        f"{out.get('epochs', 40)} epochs; \"averaged\": the ratio of the fits' mean prediction. Val loss: "
        + LOSS_NAMES[out.get("loss", "mse")] + " (early stopping's)."
        + " Ratios: matched error over `segment_even`'s on the same problems; test: the stage's test "
        "split, by family; eval: `data/labels/eval`."
        + (" `--reverse`: trained on every training problem reversed too; \"TTA\": the mean of the prediction and, "
           "reordered, that of the reversed problem." if out.get("reverse") else ""), "",
        "| head | val loss | " + " | ".join(f"test: {g}" for g in groups) + " | eval: all |",
        "|---|---:|" + "---:|" * (len(groups) + 1),
    ]  # fmt: skip
    for r in out["rows"]:
        cells = [f"{np.mean(r['val']):.5f}" if r["val"] else ""]
        cells += [_cell(r["test"][g], g == "all") for g in groups] + [_cell(r["eval"]["all"], True)]
        lines.append(f"| {r['name']} | " + " | ".join(cells) + " |")
    lines += ["", "By evaluation family:", "",
              "| head | " + " | ".join(eval_groups) + " |", "|---|" + "---:|" * len(eval_groups)]  # fmt: skip
    for r in out["rows"]:
        lines.append(f"| {r['name']} | " + " | ".join(_cell(r["eval"][g], False) for g in eval_groups) + " |")
    c = out["field_cost"]["train"]
    graph = " and graph" if c.get("kernel", "scipy") == "scipy" else ""
    lines += ["", f"Fields, on one core: {c['grid_ms']:.0f} ms per scene (distance transform{graph}, "
              f"{c['n_grids']} scenes) and {c['query_ms']:.0f} ms per problem (two Dijkstra searches, "
              f"{c['n_queries']} problems; the {c.get('kernel', 'scipy')} kernel), on top of the network's inference; "
              f"tau = {out['tau']} m. Fit times: "
              + ", ".join(f"{n} {np.mean([f['fit_time_s'] for f in r['fits']]):.0f} s"
                          for n, r in out["heads"].items()) + "."]  # fmt: skip
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data", help="the pipeline's data folder (default data/)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports",
                    help="folder for the report (default reports/, where the committed one is replaced)")
    ap.add_argument("--seeds", type=_portable.at_least(1), default=2, help="fits per head (seeds 0, 1, ...; default 2)")
    ap.add_argument("--heads", default=",".join(HEADS), help=f"comma-separated, of {', '.join(HEADS)}")
    ap.add_argument("--reverse", action="store_true",
                    help="also train on every training problem reversed, and score with test-time reversal too")
    ap.add_argument("--epochs", type=_portable.at_least(1),
                    help="epoch cap (default: the heatmap head's, conf/finetune/heatmap.yaml)")
    ap.add_argument("--tau", type=_portable.positive, default=TAU,
                    help=f"the fields' length scale in m (default {TAU})")
    ap.add_argument("--scenes", type=int, default=0,
                    help=f"also train on the first N of finetune_problems.py's {NEW_SCENES} new scenes (default 0)")
    ap.add_argument("--loss", choices=LOSSES, default="mse",
                    help="the fit's loss: mse (the stage's), dist (mean distance of each point to its label), "
                         "matched (mean distance under the best matching: the test metric)")
    ap.add_argument("--threads", type=_portable.at_least(1), default=2, help="torch threads (default 2)")
    a = ap.parse_args(argv)
    heads = [h.strip() for h in a.heads.split(",") if h.strip()]
    if not heads or any(h not in HEADS for h in heads):
        ap.error(f"--heads: a comma-separated list of {', '.join(HEADS)}, got {a.heads!r}")
    if not 0 <= a.scenes <= NEW_SCENES:
        ap.error(f"--scenes: must lie in 0..{NEW_SCENES}, got {a.scenes}")
    torch.set_num_threads(a.threads)
    s = settings("heatmap")
    epochs = s.epochs if a.epochs is None else a.epochs
    ds, voxnet, split = stage_inputs(a.data, s)
    train = split.train
    n_new = 0
    if a.scenes:  # rows after the stage's: the split's indices keep their problems
        ds, new_rows = with_new_scenes(ds, a.data, a.scenes)
        train, n_new = np.concatenate([split.train, new_rows]), len(new_rows)
    ev = load_label_dataset(a.data / "labels" / "eval")
    tool_radius = _portable.labels_tool_radius(ds, a.data / "labels")
    t0 = time.perf_counter()
    fl = field_lattices(ds, ev, voxnet, train, tool_radius, a.tau)
    lat, lat_ev, f_tr, f_ev, stats = fl.lat, fl.lat_ev, fl.train, fl.eval, fl.stats
    cost_tr, cost_ev = fl.cost["train"], fl.cost["eval"]
    n, n_ev = len(ds), len(ev)
    if a.reverse:  # the reversed problems as rows n.. of the same lattices, standardized like the forward ones
        ds_r, ev_r = reversed_dataset(ds), reversed_dataset(ev)
        lr, lr_ev = (Lattice(ds_r, voxnet, train, stats=lat.stats),
                     Lattice(ev_r, voxnet, np.arange(n_ev), stats=lat.stats))
        fr, _ = lattice_fields(ds_r, lr, tool_radius, tau=a.tau)
        fr_ev, _ = lattice_fields(ev_r, lr_ev, tool_radius, tau=a.tau)
        lat, lat_ev = stack(lat, lr), stack(lat_ev, lr_ev)
        f_tr = torch.cat([f_tr, standardize(fr, stats=stats)[0]])
        f_ev = torch.cat([f_ev, standardize(fr_ev, stats=stats)[0]])
        train = np.concatenate([train, train + n])
    print(f"features and fields: {time.perf_counter() - t0:.0f} s; train {cost_tr}, eval {cost_ev}", flush=True)

    te, ev_idx = torch.from_numpy(split.test), torch.arange(n_ev)
    scores, fam_te, fam_ev, seg_m = scorer(ds, ev, split.test)

    out: dict[str, Any] = {"seeds": a.seeds, "reverse": a.reverse, "epochs": epochs, "epochs_default": s.epochs,
                           "patience": s.patience,
                           "n_train": len(train), "n_val": len(split.val),
                           "loss": a.loss, "threads": a.threads,
                           "scenes": a.scenes, "n_train_new": n_new * (2 if a.reverse else 1),
                           "n_test": len(split.test), "n_eval": n_ev, "tau": a.tau, "fields": list(FIELDS),
                           "tool_radius": tool_radius, "field_cost": {"train": cost_tr, "eval": cost_ev},
                           "segment_even_m": seg_m,
                           "test_groups": ["all", *sorted(set(fam_te.tolist()))],
                           "eval_groups": ["all", *sorted(set(fam_ev.tolist()))], "heads": {}, "rows": []}  # fmt: skip
    for name in heads:
        conv, geo = HEADS[name]
        lt = with_channels(lat, conv, f_tr if geo else None)
        le = with_channels(lat_ev, conv, f_ev if geo else None)
        fits, preds = [], []
        for seed in range(a.seeds):
            head, fit = fit_heatmap(lt, train, split.val, seed, epochs, s.patience, s.heatmap_width, a.loss)
            p_te, p_ev = lt.to_metres(te, lt.run(head, te)), le.to_metres(ev_idx, le.run(head, ev_idx))
            fit.update(scores(p_te, p_ev))
            pred = {"": (p_te, p_ev)}
            if a.reverse:  # the reversed problems' predictions, last point first, averaged with the forward ones
                r_te = lt.to_metres(te + n, lt.run(head, te + n))[:, ::-1]
                r_ev = le.to_metres(ev_idx + n_ev, le.run(head, ev_idx + n_ev))[:, ::-1]
                pred["tta_"] = (0.5 * (p_te + r_te), 0.5 * (p_ev + r_ev))
                fit.update(scores(*pred["tta_"], "tta_"))
            fits.append(fit)
            preds.append(pred)
            print(f"{name}, seed {seed}: val {fit['best_val_loss']:.5f}, test {fit['test_ratios']['all']:.3f}, eval "
                  f"{fit['eval_ratios']['all']:.3f}"
                  + (f", with TTA {fit['tta_test_ratios']['all']:.3f} / {fit['tta_eval_ratios']['all']:.3f}"
                     if a.reverse else "")
                  + f", best epoch {fit['best_epoch']} of {fit['epochs_run']}, {fit['fit_time_s']:.0f} s",
                  flush=True)  # fmt: skip
        ens = {}
        for key in preds[0]:
            ens.update(scores(np.mean([p[key][0] for p in preds], 0), np.mean([p[key][1] for p in preds], 0), key))
        out["heads"][name] = {"channels": lt.channels, "fits": fits, "averaged": ens}
        keys = ["", "tta_"] if a.reverse else [""]
        for key in keys:
            label = name + (", TTA" if key else "")
            out["rows"].append(_row(label, fits, key))
            if a.seeds > 1:
                out["rows"].append(_row(f"{label}, {a.seeds} fits averaged", [ens], key))
    suffix = ("_reverse" if a.reverse else "") + (f"_scenes{a.scenes}" if a.scenes else "") + (
        f"_loss{a.loss}" if a.loss != "mse" else "")
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(a.out / f"finetune_geodesic{suffix}.json", json.dumps(out, indent=2, sort_keys=True) + "\n")
    lines = render(out)
    atomic_write_text(a.out / f"finetune_geodesic{suffix}.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    import _portable  # the stages' AVX2 kernels: the committed draw's figures on every machine

    _portable.ensure()
    with _portable.one_line_errors():
        raise SystemExit(main())
