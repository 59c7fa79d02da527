"""The expert planned on what the robot senses: how well does it predict its own labels from the sensed map?

    .venv/bin/python benchmarks/label_sensed.py [--workers 2] [--seed 1000]   # after `dvc repro label_expert`

``label_predictors.py`` found that the stage's expert planned again on the *exact* scene predicts its labels with
a test ratio of 0.66 (one run) down to 0.39 (the medoid of 16), where the network reaches 0.80 and the target is
0.5. The network sees only the sensed scene. This benchmark plans the same problems with the same expert (the
stage's settings, reach map, goal bias, labelling rules; other seeds than the stage's) against each scene's
*sensed* OctoMap (``data/synth_scenes/scenes/<scene>/octree.bt``, the evaluation's sensed world, the tool sphere
not inflated) and labels its paths by the octree's clearance: what a predictor that ran the expert on its own
input would predict. Next to it the same runs on the exact scene (the same seeds: ``label_predictors.py``'s
rerun, on these problems), so the two rows differ only in the world. Both on the fine-tune's test split
(``conf/finetune/default.yaml``'s), n = 1, 2, 4, 8, 16 runs (their medoid labels), by family; scored like the
stage scores its network (matched error over ``segment_even``'s on the same problems).

A third world is the network's own input: the scene's 32³ grid (``grid.npy``, 6 cm voxels, traced from the
primary camera; its occupied voxels as 2 cm octree leaves, unknown space free, as the geodesic fields see it;
``label_shortcut.grid_octree``). ``--worlds`` picks the worlds (the exact geometry is always planned).

Not a predictor for the stage: it costs the planning it is meant to save. It says how much of the gap to the
target comes from sensing (the sensed scene holds less than the exact one) and how much from learning.
Runs are cached in ``data/benchmarks/label_sensed/`` (an interrupted run resumes). Writes
``reports/label_sensed.{json,md}``; nothing is asserted.
"""

from __future__ import annotations

import argparse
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

from label_predictors import medoid_predictions, medoid_rows  # noqa: E402
from label_shortcut import _label_all  # noqa: E402

WORLDS = ("sensed", "grid", "geometry")
NAMES = {"sensed": "the sensed OctoMap", "grid": "the sensed 32³ grid (occupied voxels; unknown space free)",
         "geometry": "the exact geometry"}


def same(world: str) -> str:
    """The name of the exact-geometry rows scored on only the problems ``world``'s runs solved."""
    return f"geometry, the problems {world} solved"


def render(out: dict) -> list[str]:
    fams = out["families"]
    lines = [f"# The expert on the sensed map ({out['n_test']} test problems, {out['runs']} runs each)", "",
             f"Written by `benchmarks/label_sensed.py --seed {out['seed']}`: the stage's expert planned again (seeds "
             "from the one given, not the stage's) against "
             + "; ".join(f"`{w}`: {NAMES[w]}" for w in out["worlds"] if w in NAMES)
             + " of each scene, the medoid labels of the first n runs scored against the stage's labels (matched "
             "error over "
             "`segment_even`'s on the same problems; problems that no run of the first n solved are left out, "
             "`solved`). The target for the network is 0.5.", "",
             "| world | runs n | solved | ratio | " + " | ".join(fams) + " |",
             "|---|---:|---:|---:|" + "---:|" * len(fams)]  # fmt: skip
    for w in out["worlds"]:
        for row in out["rows"][w]:
            sc = row["scores"]
            lines.append(f"| {w} | {row['runs']} | {sc['all']['n']} | {sc['all']['ratio']:.3f} | "
                         + " | ".join(f"{sc[f]['ratio']:.2f}" if f in sc else "" for f in fams) + " |")  # fmt: skip
    t = out["plan_time_per_run_s"]
    lines += ["", "\"geometry, the problems W solved\": the exact-geometry runs scored on only the problems that some "
              "run in world W solved. Planning time per run (one core): " + ", ".join(f"{w} {t[w]:.3f} s" for w in t)
              + f". Wall time {out['wall_s']:.0f} s (runs from the cache are not planned again)."]  # fmt: skip
    return lines


def main(argv: list[str] | None = None) -> int:
    from brrt.config import from_mapping
    from brrt.labelling.dataset import load_label_dataset
    from brrt.learning.finetune import FinetuneSettings, scene_split
    from brrt.learning.metrics import even_fractions, segment_baseline

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data", help="the pipeline's data folder (default data/)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports",
                    help="folder for the report (default reports/, where the committed one is replaced)")
    ap.add_argument("--workers", type=_portable.at_least(1), default=2, help="processes (default 2)")
    ap.add_argument("--seed", type=_portable.at_least(0), default=1000,
                    help="seed of the new runs (not the stage's; default 1000)")
    ap.add_argument("--worlds", default=",".join(WORLDS), help=f"comma-separated, of {', '.join(WORLDS)} (default all)")
    a = ap.parse_args(argv)
    worlds = [w.strip() for w in a.worlds.split(",") if w.strip()]
    if not worlds or any(w not in WORLDS for w in worlds):
        ap.error(f"--worlds: a comma-separated list of {', '.join(WORLDS)}, got {a.worlds!r}")
    if "geometry" not in worlds:
        worlds.append("geometry")  # the like-for-like rows need it
    params = yaml.safe_load((ROOT / "params.yaml").read_text())
    le = params["label_expert"]
    if a.seed == int(le["seed"]):
        ap.error(f"--seed {a.seed} is label_expert's own seed: those are the stage's runs, not new ones")
    ds = load_label_dataset(a.data / "labels" / "train")
    ids = [str(x) for x in ds.problem_ids]
    problems = _portable.problems_by_id(a.data, ids)
    s = from_mapping(FinetuneSettings, yaml.safe_load((ROOT / "conf" / "finetune" / "default.yaml").read_text()),
                     "finetune")  # fmt: skip
    test = scene_split(ds, s.test_fraction, s.val_fraction, s.seed).test
    R, k, min_sep = int(le["runs_per_problem"]), ds.n_labels, float(le["min_separation"])
    labels, families = ds.labels_m(), np.asarray(ds.families).astype(str)
    seg = segment_baseline(ds.starts_goals_m(), even_fractions(k))
    t0 = time.perf_counter()
    out: dict = {"seed": a.seed, "runs": R, "n_test": int(len(test)), "worlds": list(worlds),
                 "families": sorted(set(families[test].tolist())), "rows": {}, "plan_time_per_run_s": {}}  # fmt: skip
    recs = {}
    for w in worlds:
        rec = recs[w] = _label_all([problems[ids[i]] for i in test], params, a.data,
                         a.data / "benchmarks" / "label_sensed" / f"{w}_seed{a.seed}.jsonl", a.workers,
                         extra={"seed": a.seed, "kinds": ["raw"], "world": w}, desc=f"expert, {w}")  # fmt: skip
        out["plan_time_per_run_s"][w] = float(np.mean([rec[ids[i]]["time_s"] for i in test]) / R)
        out["rows"][w] = medoid_rows(rec, ids, test, R, k, min_sep, labels, seg, families)
    # the exact-geometry runs again on only the problems each other world's runs solved: like-for-like comparisons
    for w in [w for w in worlds if w != "geometry"]:
        both = np.array(sorted(medoid_predictions(recs[w], ids, test, R, k, min_sep)), dtype=int)
        out["worlds"].append(same(w))
        out["rows"][same(w)] = medoid_rows(recs["geometry"], ids, both, R, k, min_sep, labels, seg, families)
    out["wall_s"] = time.perf_counter() - t0
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(a.out / "label_sensed.json", json.dumps(out, indent=2, sort_keys=True) + "\n")
    lines = render(out)
    atomic_write_text(a.out / "label_sensed.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    import _portable  # the stages' AVX2 kernels: the committed draw's figures on every machine

    _portable.ensure()
    with _portable.one_line_errors():
        raise SystemExit(main())
