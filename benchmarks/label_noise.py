"""How noisy are the expert labels, and how many expert runs per problem does it take to tame them?

    .venv/bin/python benchmarks/label_noise.py             # after `dvc repro label_expert` with runs_per_problem >= 2

``label_expert`` with ``runs_per_problem`` R > 1 keeps every solved run's bottlenecks in its per-problem cache
(``data/.work/label_expert/<settings key>/<problem>.json``, key from ``data/labels/train/meta.json``). This script
splits each problem's runs into two disjoint halves (runs ``0 .. R/2 - 1`` and ``R/2 .. R - 1``), combines the
first ``n`` runs of each half by each consensus (:func:`brrt.labelling.bottlenecks.medoid_run`,
:func:`~brrt.labelling.bottlenecks.consensus_labels`) and reports the matched distance between the two label
sets (:func:`brrt.learning.metrics.matched_error`, metres), for n = 1, 2, 4, ... R/2, next to the error of the
``segment_even`` baseline against the same labels.

Why it matters: two label sets from independent runs X, Y are two draws of the same noisy target given the
problem. The matched distance is a metric on point sets, so for any prediction c made from the problem alone,
d(X, Y) <= d(X, c) + d(c, Y), and its expected error is at least half the expected set-to-set distance. So
(set-to-set distance) / 2 over the baseline's error is a lower bound on the test ratio ``finetune`` can reach
with n-run labels (``floor``; about 1/sqrt(2) of the ratio for Gaussian-like noise, the whole ratio where a
problem's labels jump between two ways round an obstacle). Nothing is asserted; writes
``reports/label_noise.{json,md}``.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))
sys.path.insert(0, str(ROOT / "benchmarks"))  # _portable

import _portable  # noqa: E402
from brrt.atomic import atomic_write_text  # noqa: E402
from brrt.errors import BrrtInputError  # noqa: E402
from brrt.labelling.bottlenecks import combine_runs  # noqa: E402
from brrt.learning.metrics import even_fractions, matched_error, segment_baseline  # noqa: E402
from brrt.manifest import read_problems  # noqa: E402


def combine(runs: list[dict], method: str, k: int, radius: float, min_sep: float) -> np.ndarray | None:
    """The labels ``label_expert`` gives from these runs (its own consensus step), None without runs."""
    if not runs:
        return None
    return combine_runs(runs, method, k, radius=radius, min_separation=min_sep)[1]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, default=ROOT / "data", help="the pipeline's data folder (default data/)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports",
                    help="folder for the report (default reports/, where the committed one is replaced)")
    ap.add_argument("--split", default="train", choices=("train", "eval"),
                    help="the label split whose runs are compared (default train)")
    a = ap.parse_args(argv)
    meta = _portable.read_output(a.data / "labels" / a.split / "meta.json", "settings")
    s = meta["settings"]
    R, k = int(s["runs_per_problem"]), int(s["n_labels"])
    if R < 2:
        print(f"label_expert ran {R} run per problem: nothing to compare (set label_expert.runs_per_problem >= 2)")
        return 2
    work = a.data / ".work" / "label_expert" / meta["settings_key"]
    problems = read_problems(a.data / "synth_scenes", (a.split,))[a.split]
    runs, sg, fam = [], [], []
    for p in problems:
        f = work / f"{p['id']}.json"
        if not f.is_file():
            raise BrrtInputError(f"{f}: missing; re-run `dvc repro label_expert`")
        r = _portable.read_output(f, "result", "re-run `dvc repro label_expert`")["result"]
        runs.append(r.get("runs") or [])
        sg.append([p["start"], p["goal"]])
        fam.append(p["family"])
    sg, fam = np.asarray(sg, dtype=float), np.asarray(fam)
    seg = segment_baseline(sg, even_fractions(k))
    half = R // 2
    rows: list[dict[str, Any]] = []
    n = 1
    while n <= half:
        for method in ("medoid", "cluster") if n > 1 else ("single run",):
            meth = "medoid" if method == "single run" else method
            A = [combine([r for r in rr if r["run"] < n], meth, k, s["consensus_radius"],
                         s["min_separation"]) for rr in runs]  # fmt: skip
            B = [combine([r for r in rr if half <= r["run"] < half + n], meth, k, s["consensus_radius"],
                         s["min_separation"]) for rr in runs]  # fmt: skip
            ok = np.array([x is not None and y is not None for x, y in zip(A, B)])
            a_, b_ = np.stack([x for x, o in zip(A, ok) if o]), np.stack([y for y, o in zip(B, ok) if o])
            d = matched_error(a_, b_)
            e = 0.5 * (matched_error(seg[ok], a_) + matched_error(seg[ok], b_))
            row = {"runs": n, "consensus": method, "n_problems": int(ok.sum()), "set_to_set_m": float(d.mean()),
                   "set_to_set_median_m": float(np.median(d)), "segment_even_m": float(e.mean()),
                   "ratio": float(d.mean() / e.mean()),
                   "families": {f: {"set_to_set_m": float(d[fam[ok] == f].mean()),
                                    "segment_even_m": float(e[fam[ok] == f].mean())}
                                for f in sorted(set(fam[ok]))}}  # fmt: skip
            rows.append(row)
            print(f"runs {n:2d} {method:10s} set-to-set {row['set_to_set_m']:.3f} m, "
                  f"segment_even {row['segment_even_m']:.3f} m, ratio {row['ratio']:.2f} "
                  f"(floor {row['ratio'] / 2:.2f}), {row['n_problems']} problems")  # fmt: skip
        n *= 2
    out = {"split": a.split, "runs_per_problem": R, "settings_key": meta["settings_key"], "rows": rows}
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(a.out / "label_noise.json", json.dumps(out, indent=2, sort_keys=True) + "\n")
    lines = [
        f"# Expert label noise ({a.split} split, {R} runs per problem, two disjoint halves of {half} runs)", "",
        "Matched distance between the labels of two independent sets of n expert runs, against the `segment_even`",
        "baseline's error on the same labels. No predictor's test ratio on such labels can fall below ratio / 2",
        "(`floor`; the matched distance is a metric). Written by `benchmarks/label_noise.py`.", "",
        "| runs n | consensus | problems | set-to-set (m) | median (m) | segment_even (m) | ratio | floor |",
        "|---|---|---|---|---|---|---|---|",
    ]  # fmt: skip
    for r in rows:
        lines.append(f"| {r['runs']} | {r['consensus']} | {r['n_problems']} | {r['set_to_set_m']:.3f} | "
                     f"{r['set_to_set_median_m']:.3f} | {r['segment_even_m']:.3f} | {r['ratio']:.2f} | "
                     f"{r['ratio'] / 2:.2f} |")  # fmt: skip
    atomic_write_text(a.out / "label_noise.md", "\n".join(lines) + "\n")
    return 0


if __name__ == "__main__":
    import _portable  # the stages' AVX2 kernels: the committed draw's figures on every machine

    _portable.ensure()
    with _portable.one_line_errors():
        raise SystemExit(main())
