"""The network's grid traced from every camera of the rig (``sensor.grid_views: all``) instead of the paper's one.

    .venv/bin/python benchmarks/finetune_views.py [--seeds 2]   # after `dvc repro finetune`

``label_sensed.py`` plans the stage's expert again on three worlds of each test problem: the exact geometry, the
sensed OctoMap (five cameras, 2 cm) and the network's own input, the 32³ grid traced from the primary camera alone
(the paper's descriptor; unknown space free). On the grid the expert's 16-run medoid predicts the labels worse than
the networks already do, and on the OctoMap better: what the one camera leaves unknown (about 88 % of the grid's
voxels) is what separates the two. The rig's other four cameras see most of it, and ``sensor.grid_views: all``
(an option of ``synth_scenes``) traces the grid from all five. This study measures what that gives the network.

It synthesizes the stage's scenes again with ``sensor.grid_views=all`` (``pipeline/synth_scenes.py`` with
``paths.data`` under ``data/benchmarks/finetune_views/``; the same scenes, problems, clouds and OctoMaps, checked
byte for byte, only ``grid.npy`` differs) and labels them with ``pipeline/label_expert.py`` there, from the stage's
own per-problem cache (``data/.work/label_expert``, linked; the labels are checked equal to the stage's). Then, on
the stage's split, for the primary-camera grids and for the all-camera grids:

* ``dense``: the stage's default head (``conf/finetune/default.yaml``, frozen pretrained convolutions), ``--seeds``
  fits (the new layers' seed);
* ``geodesic only``: ``finetune_geodesic.py``'s fields-only heatmap head (the four geodesic fields of the grid,
  no convolutions), ``--seeds`` fits; epoch cap ``--epochs``; and on both grids' fields at once (eight channels,
  grid ``both``).

Scored like the stage (matched error over ``segment_even``'s, the test split by family, and the 60 evaluation
problems). With ``--expert-runs R`` (default 16; 0 skips) the expert is also planned on the all-camera grid
(``label_sensed.py``'s ``grid`` world, seed 1000, cached beside the data), next to ``label_sensed.py``'s figures
for the primary grid. ``--grids`` picks the rows' grids (``primary``, ``all``, ``both``).

``--scenes K`` adds to the training rows the problems of the first ``K`` of ``finetune_problems.py``'s 486 new
training scenes (4-run labels, as ``finetune_geodesic.py --scenes``; made and cached by it if not yet there), their
grids traced from the primary camera or, synthesized once more with ``sensor.grid_views=all`` under
``data/benchmarks/finetune_views/new_scenes/`` (checked against ``finetune_problems.py``'s scenes, problems and
OctoMaps), from all five; validation and test stay the stage's. Its reports are named ``..._scenesK``.
``--first-seed S`` starts the fits' seeds at ``S`` (reports ``..._seedsS-T``). Each fields-only fit's predictions
are kept under ``data/benchmarks/finetune_views/fits/`` (keyed by its fields, labels, split, seed and settings), so a
rerun, or one with more seeds, reads the fits it already has instead of fitting them again.

Cost on 2 cores without AVX-512: the scenes 9-10 min the first time (cached after), labels under a minute from
the stage's cache, a dense fit about 1 min, a fields-only fit 4-6 min, the expert 2-3 min; with ``--scenes 486``
the new scenes' five-camera grids about 30 min the first time and a fields-only fit 15-20 min. Writes
``reports/finetune_views.{json,md}``; nothing is asserted.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import _portable  # noqa: E402

from brrt.atomic import atomic_write_text  # noqa: E402
from brrt.errors import BrrtInputError  # noqa: E402
from brrt.labelling.dataset import load_label_dataset  # noqa: E402
from brrt.learning.finetune import predict_normalized, tensor_dataset  # noqa: E402
from finetune_geodesic import NEW_SCENES, field_lattices, scorer, with_channels, with_new_scenes  # noqa: E402
from finetune_heatmap import fit_heatmap  # noqa: E402
from finetune_reverse import fit_frozen, settings, stage_inputs  # noqa: E402
from label_predictors import medoid_rows  # noqa: E402
from label_shortcut import _label_all  # noqa: E402

GRIDS = ("primary", "all", "both")  # "both": the fields of the two grids stacked (the fields-only head only)
HEADS = ("dense", "geodesic only")
LINKED = ("reachability", "pretrain", ".work")  # the stage's, shared: the reach map, the convolutions, label cache


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _stale(path: Path, what: str, cache: Path) -> BrrtInputError:
    return BrrtInputError(f"{path} differs from {what}: {cache} is a cache of older data (the pipeline ran again "
                          "since); delete it and run the study again")  # fmt: skip


def _stage(script: str, args: list[str], env: dict[str, str]) -> None:
    """A pipeline stage script run for the study's copy; its failure one line (its own output is above it)."""
    res = subprocess.run([sys.executable, str(ROOT / "pipeline" / script), *args], env=env)
    if res.returncode:
        raise BrrtInputError(f"pipeline/{script} {' '.join(args)} failed with exit code {res.returncode} "
                             "(its output above)")  # fmt: skip


def views_data(data: Path, root: Path, workers: int) -> Path:
    """``root``: the stage's scenes synthesized again with ``sensor.grid_views=all`` and labelled, made once.
    Raises (BrrtInputError) if its scenes, problems or labels are not the stage's (a cache of older data)."""
    root.mkdir(parents=True, exist_ok=True)
    for name in LINKED:
        if not (root / name).exists():
            os.symlink((data / name).resolve(), root / name)
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ.get('PATH', '')}"}
    common = [f"paths.data={root}", f"paths.reports={root / 'reports'}", f"workers={workers}"]
    if not (root / "synth_scenes" / "manifest.json").is_file():
        print("synthesizing the scenes with sensor.grid_views=all ...", flush=True)
        _stage("synth_scenes.py", [*common, "sensor.grid_views=all"], env)
    mine, theirs = root / "synth_scenes", data / "synth_scenes"
    if _sha(mine / "problems.json") != _sha(theirs / "problems.json"):
        raise _stale(mine / "problems.json", "the stage's (not the same problems)", root)
    scenes = sorted(p.name for p in (theirs / "scenes").iterdir())
    for s in scenes:
        for f in ("scene.json", "octree.bt"):
            if _sha(mine / "scenes" / s / f) != _sha(theirs / "scenes" / s / f):
                raise _stale(mine / "scenes" / s / f, "the stage's", root)
    if not (root / "labels" / "train" / "labels.npz").is_file():
        _stage("label_expert.py", common, env)
    for split in ("train", "eval"):
        a, b = load_label_dataset(root / "labels" / split), load_label_dataset(data / "labels" / split)
        if not (np.array_equal(a.targets, b.targets) and np.array_equal(a.inputs, b.inputs)
                and list(a.problem_ids) == list(b.problem_ids)):  # fmt: skip
            raise _stale(root / "labels" / split, "the stage's problems and labels", root)
    return root


def views_new_scenes(big: Any, ds_all: Any, data: Path, views: Path, workers: int) -> Any:
    """``big`` (the stage's training label dataset with ``finetune_problems.py``'s new scenes' problems appended,
    :func:`finetune_geodesic.with_new_scenes`) with every grid traced from all five cameras: the stage's scenes'
    from ``ds_all`` (:func:`views_data`'s), the new scenes' synthesized again with ``sensor.grid_views=all`` under
    ``views/new_scenes`` (made once, ``finetune_problems.new_scenes`` with the one setting changed). Raises
    (BrrtInputError) if those scenes, problems or OctoMaps are not ``finetune_problems.py``'s."""
    import dataclasses

    from brrt.geometry.voxel_grid import load_grid
    from finetune_problems import NEW_SCENES_SEED, new_scenes

    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    print(f"the {NEW_SCENES} new scenes with sensor.grid_views=all ...", flush=True)
    root, _, _ = new_scenes(NEW_SCENES, {**params, "sensor": {**params["sensor"], "grid_views": "all"}}, data,
                            views / "new_scenes", workers)  # fmt: skip
    mine, theirs = root / "synth_scenes", data / "benchmarks" / "finetune_problems" / "root" / "synth_scenes"
    if _sha(mine / "problems.json") != _sha(theirs / "problems.json"):
        raise _stale(mine / "problems.json", "finetune_problems.py's (not the same problems)", views / "new_scenes")
    if list(ds_all.scene_ids) != list(big.scene_ids[: len(ds_all.scene_ids)]):
        raise BrrtInputError("the five-camera training scenes are not the stage's, in its order: delete "
                             f"{views} and run the study again")  # fmt: skip
    tag, grids = f"s{NEW_SCENES_SEED}:", [ds_all.grids]
    for sc in big.scene_ids[len(ds_all.scene_ids) :]:
        name = str(sc).removeprefix(tag)
        for f in ("scene.json", "octree.bt"):
            if _sha(mine / "scenes" / name / f) != _sha(theirs / "scenes" / name / f):
                raise _stale(mine / "scenes" / name / f, "finetune_problems.py's", views / "new_scenes")
        remedy = f"{views / 'new_scenes'} is a damaged cache: delete it and run the study again"
        grid = load_grid(mine / "scenes" / name, missing=f"missing; {remedy}", remedy=remedy)[0]
        grids.append(grid[None].astype(big.grids.dtype))
    return dataclasses.replace(big, grids=np.concatenate(grids))


def grid_stats(ds: Any) -> dict[str, float]:
    g = ds.grids
    return {"occupied": float((g > 0).mean()), "free": float((g < 0).mean()), "unknown": float((g == 0).mean())}


def fit_dense(ds: Any, ev: Any, voxnet: Any, split: Any, s: Any, seeds: range, scores: Any) -> list[dict]:
    """The stage's dense head (settings ``s``) fitted with each of ``seeds`` on ``split`` of ``ds``, scored on its
    test rows and on ``ev``."""
    tr, va, te = (tensor_dataset(ds, split.train), tensor_dataset(ds, split.val), tensor_dataset(ds, split.test))
    ev_td = tensor_dataset(ev, np.arange(len(ev)))
    k = ds.n_labels
    fits = []
    for seed in seeds:
        t0 = time.perf_counter()
        model, h = fit_frozen(s, voxnet, tr, va, seed)
        p_te = ds.denormalize(predict_normalized(model, te)).reshape(-1, k, 3)
        p_ev = ev.denormalize(predict_normalized(model, ev_td)).reshape(-1, k, 3)
        fits.append({"seed": seed, "best_val_loss": float(h["best_val_loss"]), "best_epoch": int(h["best_epoch"]),
                     "fit_time_s": time.perf_counter() - t0, "pred": (p_te, p_ev), **scores(p_te, p_ev)})  # fmt: skip
    return fits


def fit_key(fl: Any, arrays: tuple[np.ndarray, ...], *settings: Any) -> str:
    """A fields-only fit's cache key: its standardized fields (``fl``, :class:`finetune_geodesic.FieldLattices`),
    ``arrays`` (the labels, the split) and ``settings``."""
    h = hashlib.sha256()
    for a in (fl.train.numpy(), fl.eval.numpy(), *arrays):
        h.update(np.ascontiguousarray(a).tobytes())
    h.update(json.dumps([str(x) for x in settings]).encode())
    return h.hexdigest()[:20]


def fit_fields(sets: list[tuple[Any, Any]], voxnet: Any, split: Any, s: Any, seeds: range, epochs: int,
               tool_radius: float, scores: Any, cache: Path | None = None) -> list[dict]:  # fmt: skip
    """The fields-only head (the heatmap settings ``s``) on the geodesic fields of each ``(train, eval)`` label
    dataset's grids (the same problems), stacked, one fit per seed of ``seeds``. With ``cache`` (a folder), each
    fit's predictions and record are kept there under :func:`fit_key` and read back instead of fitting again."""
    (ds, ev), more = sets[0], tuple(sets[1:])
    fl = field_lattices(ds, ev, voxnet, split.train, tool_radius, sources=more)
    lt, le = with_channels(fl.lat, False, fl.train), with_channels(fl.lat_ev, False, fl.eval)
    te, ev_idx = torch.from_numpy(split.test), torch.arange(len(ev))
    fits = []
    for seed in seeds:
        path = None
        if cache is not None:
            arrays = (ds.targets, ev.targets, split.train, split.val, split.test)
            key = fit_key(fl, arrays, seed, epochs, s.patience, s.heatmap_width)
            path = cache / f"{key}.npz"
        if path is not None and path.is_file():
            with np.load(path) as z:
                p_te, p_ev, fit = z["test"], z["eval"], json.loads(str(z["record"]))
        else:
            head, fit = fit_heatmap(lt, split.train, split.val, seed, epochs, s.patience, s.heatmap_width)
            p_te, p_ev = lt.to_metres(te, lt.run(head, te)), le.to_metres(ev_idx, le.run(head, ev_idx))
            if path is not None:
                path.parent.mkdir(parents=True, exist_ok=True)
                np.savez(path.with_suffix(".tmp.npz"), test=p_te, eval=p_ev, record=json.dumps(fit))
                path.with_suffix(".tmp.npz").replace(path)
        fits.append({**fit, "pred": (p_te, p_ev), **scores(p_te, p_ev)})
    return fits


def render(out: dict) -> list[str]:
    groups, fams = out["test_groups"], out["expert_families"]
    more = (f", of them {out['n_train_new']} in {out['scenes']} new training scenes (4-run labels)"
            if out.get("scenes") else "")
    flags = f"--seeds {out['seeds']} --epochs {out['epochs']}" + (f" --scenes {out['scenes']}" if more else "") + (
        f" --first-seed {out['first_seed']}" if out.get("first_seed") else "")
    lines = [f"# The network's grid from one camera or from five ({out['n_train']} train{more} / {out['n_val']} val / "
             f"{out['n_test']} test problems; {out['n_eval']} evaluation problems)", "",
             f"Written by `benchmarks/finetune_views.py {flags}`: the stage's "
             "scenes (and with `--scenes`, `finetune_problems.py`'s new ones) with the 32³ grid traced from the "
             "primary camera (`sensor.grid_views: primary`, the stage's) or "
             "from all five cameras of the rig (`all`), or the geodesic fields of both (`both`); the same problems "
             "and labels. Per head the mean of the fits, the range in brackets; \"averaged\": the ratio of the fits' "
             "mean prediction. Ratios: matched error over "
             "`segment_even`'s; test: the stage's test split, by family; eval: the 60 evaluation problems.", "",
             "| grid | head | val loss | " + " | ".join(f"test: {g}" for g in groups) + " | eval |",
             "|---|---|---:|" + "---:|" * (len(groups) + 1)]  # fmt: skip
    for r in out["rows"]:
        t = r["test"]
        cells = [f"{np.mean(r['val']):.5f}" if r["val"] else ""]
        cells += [(f"{np.mean(t[g]):.3f} [{min(t[g]):.3f}, {max(t[g]):.3f}]" if g == "all" and len(t[g]) > 1
                   else f"{np.mean(t[g]):.3f}") for g in groups]
        cells.append(f"{np.mean(r['eval']):.3f}")
        lines.append(f"| {r['grid']} | {r['head']} | " + " | ".join(cells) + " |")
    lines += ["", "Grid voxels (training scenes): "
              + "; ".join(f"{g}: {v['occupied']:.1%} occupied, {v['free']:.1%} free, {v['unknown']:.1%} unknown"
                          for g, v in out["grid_voxels"].items()) + "."]  # fmt: skip
    if out.get("expert"):
        lines += ["", f"The expert planned on the grid itself (`label_sensed.py`'s `grid` world: occupied voxels, "
                  f"unknown space free; seed {out['expert_seed']}, {out['expert_runs']} runs per test problem), its "
                  "medoid labels of the first n runs against the stage's labels:", "",
                  "| grid | runs n | solved | ratio | " + " | ".join(fams) + " |",
                  "|---|---:|---:|---:|" + "---:|" * len(fams)]  # fmt: skip
        for g, rows in out["expert"].items():
            for row in rows:
                sc = row["scores"]
                lines.append(f"| {g} | {row['runs']} | {sc['all']['n']} | {sc['all']['ratio']:.3f} | "
                             + " | ".join(f"{sc[f]['ratio']:.2f}" if f in sc else "" for f in fams) + " |")  # fmt: skip
    lines += ["", f"Wall time {out['wall_s'] / 60:.0f} min."]
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data", help="the pipeline's data folder (default data/)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports",
                    help="folder for the report (default reports/, where the committed one is replaced)")
    ap.add_argument("--seeds", type=_portable.at_least(1), default=2, help="fits per head and grid (default 2)")
    ap.add_argument("--first-seed", type=_portable.at_least(0), default=0,
                    help="the fits' seeds start here (default 0)")
    ap.add_argument("--epochs", type=_portable.at_least(1), default=100,
                    help="the fields-only head's epoch cap (default 100)")
    ap.add_argument("--heads", default=",".join(HEADS), help=f"comma-separated, of {', '.join(HEADS)}")
    ap.add_argument("--grids", default=",".join(GRIDS),
                    help=f"comma-separated, of {', '.join(GRIDS)} (both: the fields-only head only)")
    ap.add_argument("--scenes", type=int, default=0,
                    help=f"also train on the first N of finetune_problems.py's {NEW_SCENES} new scenes (default 0)")
    ap.add_argument("--expert-runs", type=_portable.at_least(0), default=16,
                    help="expert runs per test problem on the grid (0 skips)")
    ap.add_argument("--workers", type=_portable.at_least(1), default=2,
                    help="processes for synthesis and labelling (default 2)")
    ap.add_argument("--threads", type=_portable.at_least(1), default=2, help="torch threads (default 2)")
    a = ap.parse_args(argv)
    heads = [h.strip() for h in a.heads.split(",") if h.strip()]
    grids = [g.strip() for g in a.grids.split(",") if g.strip()]
    if not heads or any(h not in HEADS for h in heads):
        ap.error(f"--heads: a comma-separated list of {', '.join(HEADS)}, got {a.heads!r}")
    if not grids or any(g not in GRIDS for g in grids):
        ap.error(f"--grids: a comma-separated list of {', '.join(GRIDS)}, got {a.grids!r}")
    if not 0 <= a.scenes <= NEW_SCENES:
        ap.error(f"--scenes must lie in 0..{NEW_SCENES} (finetune_problems.py's new scenes), got {a.scenes}")
    torch.set_num_threads(a.threads)
    t0 = time.perf_counter()
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    tool_radius = float(params["robot"]["tool_radius"])
    views = a.data / "benchmarks" / "finetune_views"
    dense, heatmap = settings("dense"), settings("heatmap")  # the same split: the heatmap group keeps default's
    ds, voxnet, split = stage_inputs(a.data, dense)  # the stage's data first: not a synthesis into a wrong folder
    roots = {"primary": a.data, "all": views_data(a.data, views, a.workers)}
    ev = load_label_dataset(a.data / "labels" / "eval")
    sets = {"primary": (ds, ev), "all": tuple(load_label_dataset(views / "labels" / p) for p in ("train", "eval"))}
    scores, fam_te, _, seg_m = scorer(ds, ev, split.test)
    n_new = 0
    if a.scenes:  # the new scenes' rows after the stage's: the split's indices keep their problems
        from brrt.learning.finetune import SceneSplit

        big, new_rows = with_new_scenes(ds, a.data, a.scenes, a.workers)
        sets = {"primary": (big, ev), "all": (views_new_scenes(big, sets["all"][0], a.data, views, a.workers),
                                              sets["all"][1])}  # fmt: skip
        split, n_new = SceneSplit(np.concatenate([split.train, new_rows]), split.val, split.test), len(new_rows)
    out: dict[str, Any] = {"seeds": a.seeds, "first_seed": a.first_seed, "epochs": a.epochs,
                           "n_train": int(len(split.train)),
                           "scenes": a.scenes, "n_train_new": n_new,
                           "n_val": int(len(split.val)), "n_test": int(len(split.test)), "n_eval": len(ev),
                           "segment_even_m": seg_m, "test_groups": ["all", *sorted(set(fam_te.tolist()))],
                           "grid_voxels": {g: grid_stats(sets[g][0]) for g in sets},
                           "rows": [], "fits": {}}  # fmt: skip
    seeds = range(a.first_seed, a.first_seed + a.seeds)
    for head in heads:
        for g in [g for g in grids if g != "both" or head == "geodesic only"]:
            if head == "dense":
                fits = fit_dense(*sets[g], voxnet, split, dense, seeds, scores)
            else:  # "both": the fields of the primary grid and of the all-camera grid, eight channels
                fits = fit_fields(list(sets.values()) if g == "both" else [sets[g]], voxnet, split, heatmap, seeds,
                                  a.epochs, tool_radius, scores, cache=views / "fits")  # fmt: skip
            ens = scores(np.mean([f["pred"][0] for f in fits], 0), np.mean([f["pred"][1] for f in fits], 0))
            for f in fits:
                f.pop("pred")
                print(f"{g} grid, {head}, seed {f['seed']}: val {f['best_val_loss']:.5f}, test "
                      f"{f['test_ratios']['all']:.3f}, eval {f['eval_ratios']['all']:.3f}", flush=True)  # fmt: skip
            out["fits"][f"{g}/{head}"] = fits
            out["rows"].append({"grid": g, "head": head, "val": [f["best_val_loss"] for f in fits],
                                "test": {k: [f["test_ratios"][k] for f in fits] for k in out["test_groups"]},
                                "eval": [f["eval_ratios"]["all"] for f in fits]})  # fmt: skip
            if a.seeds > 1:
                out["rows"].append({"grid": g, "head": f"{head}, {a.seeds} fits averaged", "val": [],
                                    "test": {k: [ens["test_ratios"][k]] for k in out["test_groups"]},
                                    "eval": [ens["eval_ratios"]["all"]]})  # fmt: skip
    fam_all = np.asarray(ds.families).astype(str)
    out["expert_families"] = sorted(set(fam_all[split.test].tolist()))
    if a.expert_runs:
        le = dict(params["label_expert"], runs_per_problem=a.expert_runs)
        ids = [str(x) for x in ds.problem_ids]
        problems = _portable.problems_by_id(a.data, [ids[i] for i in split.test])
        labels = ds.labels_m()
        from brrt.learning.metrics import even_fractions, segment_baseline

        seg = segment_baseline(ds.starts_goals_m(), even_fractions(ds.n_labels))
        out["expert_seed"], out["expert_runs"], out["expert"] = 1000, a.expert_runs, {}
        for g, root in roots.items():
            # the primary grid's 16 runs are label_sensed.py's (the same jobs): its cache serves both
            cache = (a.data / "benchmarks" / "label_sensed" / "grid_seed1000.jsonl" if g == "primary"
                     and a.expert_runs == 16 else views / f"expert_{g}_grid_seed1000_runs{a.expert_runs}.jsonl")
            rec = _label_all([problems[ids[i]] for i in split.test], {**params, "label_expert": le}, root, cache,
                             a.workers, extra={"seed": 1000, "kinds": ["raw"], "world": "grid"},
                             desc=f"expert on the {g} grid")  # fmt: skip
            out["expert"][g] = medoid_rows(rec, ids, split.test, a.expert_runs, ds.n_labels,
                                           float(le["min_separation"]), labels, seg, fam_all)
    out["wall_s"] = time.perf_counter() - t0
    a.out.mkdir(parents=True, exist_ok=True)
    name = "finetune_views" + (f"_scenes{a.scenes}" if a.scenes else "") + (
        f"_seeds{seeds.start}-{seeds.stop - 1}" if a.first_seed else "")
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
