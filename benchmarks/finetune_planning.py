"""Does a lower label error make smaller b-RRT\\* trees? Planning with several fine-tuned networks per setting.

    .venv/bin/python benchmarks/finetune_planning.py [--seeds 3] [--families elongated_human,short_cluttered]

`evaluate` plans with one network, and a network's tree reduction moves by tens of points between fits of the same
test error (the README's *Results*), so one network per setting cannot say whether a setting that fits the labels
better also guides the planner better. This study fits the stage's dense head (its ``conf/finetune`` settings, no
ablations, frozen convolutions, the stage's split) ``--seeds`` times (the new layers' initialization and batch
order) on each training set:

* ``forward only``: the stage's training set (``reverse_augment: false``, the default);
* ``+ reversed``: that set plus every problem reversed (``reverse_augment: true``; the default for one run on
  2026-12-21, until this study);

and scores each network twice: as a predictor of the labels (the test split's ratio to ``segment_even``, and the
same on the 60 evaluation problems), and as a guide for the planner: RRT\\* and learned b-RRT\\* with the stage's
``evaluate`` settings (sensed world, reach map, 5 seeds per problem, the same run seeds) on the evaluation problems
of ``--families``, scored as ``evaluate`` scores them (tree-size and time reduction of the family medians, a
paired bootstrap interval) plus the share of the network's points inside an obstacle of the planner's map. The
oracle (expert labels) and random points are planned once, for reference. The whole-arm check and smoothing are
off (they change no tree or planning time, and cost most of a short run). Then, across all the networks, the rank
correlation of the test ratio with each family's tree reduction: negative if networks that fit the labels better
(a lower ratio) make smaller trees (a higher reduction).

Default families: elongated human and short cluttered, whose runs take milliseconds; narrow circular's end at
their budgets (10 s) and gave −55 % with learned, oracle and random points alike. Cost on 2 cores without AVX-512:
a fit 1-3 min, planning a network's 200 problem-seeds with both planners about 1 min. Writes
``reports/finetune_planning.{json,md}``; nothing is asserted.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import time
from pathlib import Path

import numpy as np
import yaml

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))

import _portable  # noqa: E402

from brrt.atomic import atomic_write_text  # noqa: E402
from brrt.config import from_mapping  # noqa: E402
from brrt.evaluation.benchmark import (  # noqa: E402
    EvaluateSettings, learned_bottlenecks, load_eval_problems, oracle_bottlenecks, run_benchmark)
from brrt.evaluation.metrics import summarize  # noqa: E402
from brrt.geometry.voxel_grid import GridSpec  # noqa: E402
from brrt.labelling.dataset import load_label_dataset  # noqa: E402
from brrt.learning.finetune import evaluate_m, predict_normalized, tensor_dataset  # noqa: E402
from brrt.learning.metrics import even_fractions, matched_error, segment_baseline  # noqa: E402
from brrt.learning.predict import Predictor  # noqa: E402
from brrt.manifest import read_manifest  # noqa: E402
from finetune_reverse import fit_frozen, stage_inputs  # noqa: E402
from finetune_reverse import settings as stage_settings  # noqa: E402

SETS = {"forward only": False, "+ reversed": True}


def ratio(ds, idx: np.ndarray, pred_normalized: np.ndarray) -> float:
    """Matched error of normalized predictions for problems ``idx`` of ``ds`` over ``segment_even``'s."""
    seg = matched_error(segment_baseline(ds.starts_goals_m()[idx], even_fractions(ds.n_labels)), ds.labels_m()[idx])
    return evaluate_m(ds, idx, pred_normalized) / float(seg.mean())


def spearman(x, y) -> float:
    """Rank correlation (no ties expected; ties get their order of appearance)."""
    rx, ry = np.argsort(np.argsort(x)), np.argsort(np.argsort(y))
    return float(np.corrcoef(rx, ry)[0, 1]) if len(x) > 2 else float("nan")


def planning_scores(rows: list[dict], planners: tuple[str, ...], families: tuple[str, ...], s: EvaluateSettings
                    ) -> dict:  # fmt: skip
    """Per family: each b-RRT\\* planner's tree and time reduction against RRT\\* (value, 95 % interval), the
    medians, and the share of its points inside an obstacle of the planner's map."""
    summ = summarize(rows, planners, families, n_boot=s.n_bootstrap, seed=s.seed)["families"]
    out = {}
    for f in families:
        fam = summ[f]
        out[f] = {"rrt_star_median_tree": fam["planners"]["rrt_star"]["tree_size"]["median"]}
        for p in planners:
            if p == "rrt_star":
                continue
            red = fam["reductions"][p]
            blocked = [bool(v) for r in rows if r["family"] == f and r["planner"] == p
                       for v in (r.get("bottlenecks_blocked") or [])]  # fmt: skip
            out[f][p] = {
                "tree": [red["tree_size"]["value"], red["tree_size"]["ci_low"], red["tree_size"]["ci_high"]],
                "time": [red["time"]["value"], red["time"]["ci_low"], red["time"]["ci_high"]],
                "median_tree": fam["planners"][p]["tree_size"]["median"],
                "blocked_share": float(np.mean(blocked)) if blocked else float("nan"),
            }
    return out


def render(out: dict) -> list[str]:
    """The Markdown report of a result dict (what ``finetune_planning.json`` holds)."""
    fams = out["families"]
    pct = lambda v: f"{-100 * v:+.0f} %"  # noqa: E731  (a reduction of 0.3 is a -30 % change)
    lines = [
        f"# Label error against tree size: {out['seeds']} dense-head fits per training set", "",
        f"Written by `benchmarks/finetune_planning.py --seeds {out['seeds']} --families {','.join(fams)}`: each fit's "
        "test ratio (to `segment_even`, the stage's test split) and ratio on the evaluation problems, and learned "
        "b-RRT\\*'s tree and time change against RRT\\* on the evaluation problems of each family (the stage's "
        f"`evaluate` settings, {out['n_seeds']} seeds per problem; median of the family, 95 % paired bootstrap "
        "interval), with the share of its points inside an obstacle of the planner's map.", "",
        "| training set | seed | val loss | test ratio | eval ratio | "
        + " | ".join(f"{f}: tree | time | points inside" for f in fams) + " |",
        "|---|---:|---:|---:|---:|" + "---:|---:|---:|" * len(fams),
    ]  # fmt: skip
    for n in out["networks"]:
        cells = []
        for f in fams:
            r = n["planning"][f]["b_rrt_star_learned"]
            cells.append(f"{pct(r['tree'][0])} [{pct(r['tree'][2])}, {pct(r['tree'][1])}] | {pct(r['time'][0])} | "
                         f"{100 * r['blocked_share']:.0f} %")  # fmt: skip
        lines.append(f"| {n['set']} | {n['seed']} | {n['best_val_loss']:.5f} | {n['test_ratio']:.3f} | "
                     f"{n['eval_ratio']:.3f} | " + " | ".join(cells) + " |")  # fmt: skip
    lines += ["", "Mean over the fits of each training set:", "",
              "| training set | test ratio | eval ratio | "
              + " | ".join(f"{f}: tree | points inside" for f in fams) + " |",
              "|---|---:|---:|" + "---:|---:|" * len(fams)]  # fmt: skip
    for name, m in out["means"].items():
        lines.append(f"| {name} | {m['test_ratio']:.3f} | {m['eval_ratio']:.3f} | "
                     + " | ".join(f"{pct(m[f]['tree'])} | {100 * m[f]['blocked_share']:.0f} %" for f in fams)
                     + " |")  # fmt: skip
    ref = out["reference"]
    lines += ["", "The same runs with the expert labels (oracle) and random free points; RRT\\*'s median tree:", "",
              "| family | RRT\\* median tree | oracle: tree | random: tree |", "|---|---:|---:|---:|"]  # fmt: skip
    for f in fams:
        r = ref[f]
        lines.append(f"| {f} | {r['rrt_star_median_tree']:.0f} | {pct(r['b_rrt_star_oracle']['tree'][0])} | "
                     f"{pct(r['b_rrt_star_random']['tree'][0])} |")  # fmt: skip
    lines += ["",
              f"Rank correlation over all {len(out['networks'])} networks (Spearman) of the test ratio with the tree "
              "reduction (negative: networks that fit the labels better make smaller trees), and of the eval ratio "
              "with it:", "", "| family | test ratio | eval ratio |", "|---|---:|---:|"]  # fmt: skip
    for f in fams:
        c = out["correlation"][f]
        lines.append(f"| {f} | {c['test_ratio']:+.2f} | {c['eval_ratio']:+.2f} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data", help="the pipeline's data folder (default data/)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports",
                    help="folder for the report (default reports/, where the committed one is replaced)")
    ap.add_argument("--seeds", type=_portable.at_least(1), default=3,
                    help="fits per training set (seeds 0, 1, ...; default 3)")
    ap.add_argument("--families", default="elongated_human,short_cluttered", help="evaluation families to plan")
    ap.add_argument("--workers", type=_portable.at_least(1), default=2, help="planner processes")
    a = ap.parse_args(argv)
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    families = tuple(f.strip() for f in a.families.split(",") if f.strip())
    try:
        ev = from_mapping(EvaluateSettings, params["evaluate"], "evaluate")
        ev = dataclasses.replace(ev, families=families, arm_check=False, smooth=False, workers=a.workers,
                                 planners=("rrt_star", "b_rrt_star_learned"))  # fmt: skip
    except Exception as exc:  # a ConfigError names the bad key (an unknown family, for one)
        ap.error(str(exc))
    s = stage_settings("dense")
    ds, voxnet, split = stage_inputs(a.data, s)
    eval_ds = load_label_dataset(a.data / "labels" / "eval")
    k = ds.n_labels
    spec = GridSpec.from_dict(ds.meta["grid"]) if ds.meta.get("grid") else None  # checked against each scene's
    val, test = tensor_dataset(ds, split.val), tensor_dataset(ds, split.test)
    synth = a.data / "synth_scenes"
    problems = load_eval_problems(synth, families, ev.n_problems_per_family)
    tool_radius = float(params["robot"]["tool_radius"])  # as the evaluate stage, refused if not the scenes'
    manifest = read_manifest(synth, require=("octree_resolution",), tool_radius=tool_radius,
                             radius_source="params.yaml's robot.tool_radius")  # fmt: skip
    common = dict(synth_dir=synth, robot=str(params["robot"]["name"]), tool_radius=tool_radius,
                  octree_resolution=float(manifest["octree_resolution"]),
                  reach_map_path=a.data / "reachability" / "reach_map.npz", progress=False)  # fmt: skip
    t0 = time.perf_counter()
    ref_planners = ("rrt_star", "b_rrt_star_oracle", "b_rrt_star_random")
    ref_rows = run_benchmark(problems, dataclasses.replace(ev, planners=ref_planners),
                             oracle=oracle_bottlenecks(problems, a.data / "labels", synth), **common)  # fmt: skip
    reference = planning_scores(ref_rows, ref_planners, families, ev)
    rrt_trees = [r["tree_size"] for r in ref_rows if r["planner"] == "rrt_star"]
    print(f"reference (RRT*, oracle, random): {time.perf_counter() - t0:.0f} s", flush=True)
    networks = []
    for name, rev in SETS.items():
        train = tensor_dataset(ds, split.train, mirror=s.mirror_augment, reverse=rev)
        for seed in range(a.seeds):
            t1 = time.perf_counter()
            model, h = fit_frozen(s, voxnet, train, val, seed)
            fit_s = time.perf_counter() - t1
            pred = Predictor(model=model, frame=ds.frame, spec=spec, n_labels=k)
            learned = learned_bottlenecks(problems, synth, pred.predict_on)
            rows = run_benchmark(problems, ev, learned=learned, **common)
            if [r["tree_size"] for r in rows if r["planner"] == "rrt_star"] != rrt_trees:
                raise SystemExit("RRT*'s trees differ between runs of the same seeds: the comparison is not paired")
            n = {"set": name, "seed": seed, "reverse_augment": rev, "best_val_loss": float(h["best_val_loss"]),
                 "best_epoch": int(h["best_epoch"]), "fit_time_s": fit_s,
                 "test_ratio": ratio(ds, split.test, predict_normalized(model, test)),
                 "eval_ratio": ratio(eval_ds, np.arange(len(eval_ds)), predict_normalized(model, eval_ds)),
                 "planning": planning_scores(rows, ev.planners, families, ev),
                 "time_s": time.perf_counter() - t1}  # fmt: skip
            networks.append(n)
            print(f"{name:12s} seed {seed}: test {n['test_ratio']:.3f}  eval {n['eval_ratio']:.3f}  "
                  + "  ".join(f"{f} tree {-100 * n['planning'][f]['b_rrt_star_learned']['tree'][0]:+.0f} %"
                              for f in families)
                  + f"  ({fit_s:.0f} s fit, {n['time_s']:.0f} s in all)", flush=True)  # fmt: skip
    means = {}
    for name in SETS:
        ns = [n for n in networks if n["set"] == name]
        means[name] = {"test_ratio": float(np.mean([n["test_ratio"] for n in ns])),
                       "eval_ratio": float(np.mean([n["eval_ratio"] for n in ns])),
                       **{f: {"tree": float(np.mean([n["planning"][f]["b_rrt_star_learned"]["tree"][0] for n in ns])),
                              "blocked_share": float(np.mean([n["planning"][f]["b_rrt_star_learned"]["blocked_share"]
                                                              for n in ns]))} for f in families}}  # fmt: skip
    corr = {f: {key: spearman([n[key] for n in networks],
                              [n["planning"][f]["b_rrt_star_learned"]["tree"][0] for n in networks])
                for key in ("test_ratio", "eval_ratio")} for f in families}  # fmt: skip
    out = {"seeds": a.seeds, "families": list(families), "n_seeds": ev.n_seeds, "n_problems": len(problems),
           "evaluate_settings": ev.to_dict(), "labels_settings_key": ds.meta.get("settings_key"),
           "networks": networks, "means": means, "reference": reference, "correlation": corr,
           "time_s": time.perf_counter() - t0}  # fmt: skip
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(a.out / "finetune_planning.json", json.dumps(out, indent=2, sort_keys=True) + "\n")
    md = "\n".join(render(out))
    atomic_write_text(a.out / "finetune_planning.md", md + "\n")
    print(md)
    return 0


if __name__ == "__main__":
    import _portable  # the stages' AVX2 kernels: the committed draw's figures on every machine

    _portable.ensure()
    with _portable.one_line_errors():
        raise SystemExit(main())
