"""The evaluate stage's report: ``evaluate.json``, ``evaluate.md`` (beside the paper's numbers), DVC plot CSVs
and box plots like the paper's Figs. 8 (tree size) and 9 (planning time).

:func:`write_report` takes the runs (rows of :func:`brrt.evaluation.benchmark.run_benchmark`) and the summary
(:func:`brrt.evaluation.metrics.summarize`) and writes whichever of the paths it is given.
"""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np

from brrt.atomic import atomic_write_bytes, atomic_write_json, atomic_write_text
from brrt.evaluation.metrics import GUIDED, PAPER

__all__ = ["PLOT_COLUMNS", "limits", "markdown", "plot_csv", "box_plot_png", "write_report", "verdict"]

PLOT_COLUMNS = ("family", "planner", "group", "value", "ci_low", "ci_high", "n", "success")
LABEL = {
    "rrt_star": "RRT* (10 % goal bias)",
    "b_rrt_star_learned": "b-RRT* (learned)",
    "b_rrt_star_oracle": "b-RRT* (oracle)",
    "b_rrt_star_random": "b-RRT* (random points)",
    "ompl_rrt_star": "OMPL RRTstar",
    "ompl_rrt_connect": "OMPL RRTConnect",
}


def _pct(v: Optional[float]) -> str:
    return "–" if v is None else f"{-100 * v:+.0f} %"


def summary_line(summary: Mapping[str, Any]) -> str:
    """The stage's closing log line: learned b-RRT*'s change in median tree size and planning time against RRT*, per
    family and overall, as the report's tables give them (negative is smaller or faster), each family with the
    paper's beside it; then the dense check. ``–`` where a value does not exist (no learned planner, no valid run)."""
    def pair(g: Mapping[str, Any]) -> str:
        return f"{_pct(g.get('tree_size_reduction'))}, {_pct(g.get('time_reduction'))}"

    parts = []
    for fam, g in summary["families"].items():
        paper = g.get("paper")
        parts.append(f"{fam} {pair(g)}" + (f" (paper {pair(paper)})" if paper else ""))
    ov = summary["overall"]
    parts.append(f"overall {pair(ov)}")
    return (f"learned b-RRT* against RRT*, tree size and time: {'; '.join(parts)}. Dense check: "
            f"{ov['dense_check_passed']} raw paths passed, {ov['dense_check_failed']} failed")


def _ci(d: Mapping[str, Any], fmt: str = "{:.3g}") -> str:
    if d.get("median") is None:
        return "–"
    return f"{fmt.format(d['median'])} [{fmt.format(d['ci_low'])}, {fmt.format(d['ci_high'])}]"


def verdict(ours: Mapping[str, Any], paper: Optional[float]) -> str:
    """Plain words: do we meet the paper's reduction (point estimate), and is it inside our 95 % interval?"""
    v = ours.get("value")
    if v is None or paper is None:
        return "–"
    gap = 100 * (v - paper)
    lo, hi = ours.get("ci_low"), ours.get("ci_high")
    inside = lo is not None and hi is not None and lo <= paper <= hi
    word = "meets" if gap >= 0 else "misses"
    by = f"by {abs(gap):.0f} pp" if abs(gap) >= 0.5 else "exactly"
    return f"{word} ({by}; paper's value {'inside' if inside else 'outside'} our CI)"


def _red_cell(r: Mapping[str, Any]) -> str:
    if r.get("value") is None:
        return "–"
    if r.get("ci_low") is None:
        return _pct(r["value"])
    return f"{_pct(r['value'])} [{_pct(r['ci_high'])}, {_pct(r['ci_low'])}]"


def _median_ratio(rows: Sequence[Mapping[str, Any]], num: str, den: str, scale: float = 1.0) -> Optional[float]:
    v = [float(r[num]) / float(r[den]) for r in rows
         if r.get(num) is not None and r.get(den) is not None and float(r[den]) > 0]  # fmt: skip
    return scale * float(np.median(v)) if v else None


def limits(rows: Sequence[Mapping[str, Any]], summary: Mapping[str, Any]) -> dict[str, Any]:
    """What bounds each family's result, from the runs: per family, the tree reductions of the learned, oracle and
    random bottleneck points and the share of the oracle's gain over random points the learned ones recover; per
    planner the share of runs that end unsolved (at the time or iteration limit), and the median collision checks
    and planning time per tree vertex (a guided planner whose points lie in or behind obstacles spends checks on
    extensions that add nothing, so its time falls less than its tree)."""
    out: dict[str, Any] = {}
    for fam, g in summary["families"].items():
        red = g.get("reductions") or {}

        def tree_red(p: str) -> Optional[float]:
            return (red.get(p) or {}).get("tree_size", {}).get("value")

        learned, oracle, rand = (tree_red(p) for p in ("b_rrt_star_learned", "b_rrt_star_oracle", "b_rrt_star_random"))
        recovered = None
        if None not in (learned, oracle, rand) and oracle - rand > 0.05:  # type: ignore[operator]
            recovered = (learned - rand) / (oracle - rand)  # type: ignore[operator]
        per: dict[str, Any] = {}
        for p in g["planners"]:
            rs = [r for r in rows if r["family"] == fam and r["planner"] == p and r.get("valid", True)]
            if not rs:
                continue
            per[p] = {
                "unsolved": float(np.mean([not r.get("solved") for r in rs])),
                "checks_per_vertex": _median_ratio(rs, "collision_checks", "tree_size"),
                "us_per_vertex": _median_ratio(rs, "planning_time_s", "tree_size", scale=1e6),
            }
            blocked = [bool(v) for r in rs for v in (r.get("bottlenecks_blocked") or [])]
            if blocked:  # b-RRT*: the points given inside an obstacle of the planner's map
                per[p]["points_blocked"] = float(np.mean(blocked))
            outside = [bool(v) for r in rs for v in (r.get("bottlenecks_outside_domain") or [])]
            if outside:  # b-RRT*: the points given outside the sampling domain (the tree can only grow towards them)
                per[p]["points_outside_domain"] = float(np.mean(outside))
            moved = [float(v) for r in rs for v in (r.get("bottlenecks_moved_m") or [])]
            if moved:  # b-RRT*: the points moved out of obstacles before planning (project_radius)
                shifts = [v for v in moved if v > 0]
                per[p]["points_moved"] = float(np.mean([v > 0 for v in moved]))
                per[p]["median_shift_m"] = float(np.median(shifts)) if shifts else None
        out[fam] = {"tree_reduction": {"learned": learned, "oracle": oracle, "random": rand},
                    "learned_share_of_oracle_gain": recovered, "planners": per}  # fmt: skip
    return out


def _fmt(v: Optional[float], fmt: str) -> str:
    """A number in ``fmt``, or a dash where there is none."""
    return "–" if v is None else fmt.format(v)


def _limits_markdown(lim: Mapping[str, Any], time_limit: float, max_iterations: int,
                     project_radius: float = 0.0) -> list[str]:  # fmt: skip
    if project_radius > 0:
        where = (f"Learned points whose tool sphere collides in the planner's map are moved to the nearest free point "
                 f"within {project_radius:g} m first (`evaluate.project_radius`); the next-to-last column is the "
                 "share of them moved and the median move.")  # fmt: skip
        last = "learned points moved (median move)"

        def last_cell(get: Any) -> str:
            return (f"{_fmt(get('b_rrt_star_learned', 'points_moved'), '{:.0%}')} "
                    f"({_fmt(get('b_rrt_star_learned', 'median_shift_m'), '{:.3f} m')})")  # fmt: skip
    else:
        where = ("The learned points are planned as given (`evaluate.project_radius` 0, the paper's algorithm); the "
                 "next-to-last column is the share of them where the tool sphere collides in the planner's map (a "
                 "sample drawn there is rejected).")  # fmt: skip
        last = "learned points inside an obstacle"

        def last_cell(get: Any) -> str:
            return _fmt(get("b_rrt_star_learned", "points_blocked"), "{:.0%}")
    L = ["## What limits the result", "",
         "Computed from the runs: how much of the oracle's tree reduction over random points the learned points "
         "recover, how many runs end unsolved (at a budget: their time is how fast a planner spends it, not a time "
         "to a path), and what a tree vertex costs (collision checks and planning time per vertex: samples aimed "
         "at points in or behind obstacles cost checks and add nothing).", "", where, "",
         "| family | tree reduction: learned / oracle / random | learned share of the oracle's gain | unsolved: "
         "RRT* / learned | checks per vertex: RRT* / learned / oracle | us per vertex: RRT* / learned | "
         f"{last} | learned points outside the sampling domain |",
         "|---|---:|---:|---:|---:|---:|---:|---:|"]  # fmt: skip

    f = _fmt
    for fam, d in lim.items():
        t, pl = d["tree_reduction"], d["planners"]
        get = lambda p, k: (pl.get(p) or {}).get(k)  # noqa: E731
        L.append(
            f"| {fam} | {_pct(t['learned'])} / {_pct(t['oracle'])} / {_pct(t['random'])} | "
            f"{f(d['learned_share_of_oracle_gain'], '{:.0%}')} | "
            f"{f(get('rrt_star', 'unsolved'), '{:.0%}')} / {f(get('b_rrt_star_learned', 'unsolved'), '{:.0%}')} | "
            f"{f(get('rrt_star', 'checks_per_vertex'), '{:.2f}')} / "
            f"{f(get('b_rrt_star_learned', 'checks_per_vertex'), '{:.2f}')} / "
            f"{f(get('b_rrt_star_oracle', 'checks_per_vertex'), '{:.2f}')} | "
            f"{f(get('rrt_star', 'us_per_vertex'), '{:.0f}')} / "
            f"{f(get('b_rrt_star_learned', 'us_per_vertex'), '{:.0f}')} | "
            f"{last_cell(get)} | {f(get('b_rrt_star_learned', 'points_outside_domain'), '{:.0%}')} |"
        )  # fmt: skip
    L.append("")
    for fam, d in lim.items():
        words = []
        share = d["learned_share_of_oracle_gain"]
        if share is not None:
            words.append(f"the learned points recover {share:.0%} of what the oracle gains over random points"
                         + (" (the network's error, issue 4, is the limit)" if share < 0.5 else ""))  # fmt: skip
        un = (d["planners"].get("rrt_star") or {}).get("unsolved")
        if un is not None and un >= 0.5:
            words.append(f"{un:.0%} of RRT* runs end unsolved, at the {time_limit:g} s limit or the {max_iterations} "
                         "iteration budget, whichever comes first, so the family's medians compare how fast each "
                         "planner spends its budget (an iteration costs less in a smaller tree), not times to a "
                         "path")  # fmt: skip
        cr = (d["planners"].get("rrt_star") or {}).get("checks_per_vertex")
        cl = (d["planners"].get("b_rrt_star_learned") or {}).get("checks_per_vertex")
        if cr and cl and cl > 1.15 * cr:
            words.append(f"learned b-RRT* spends {cl / cr:.1f}x the collision checks per vertex of RRT*, so its time "
                         "falls less than its tree")  # fmt: skip
        out_share = (d["planners"].get("b_rrt_star_learned") or {}).get("points_outside_domain")
        if out_share:
            words.append(f"{out_share:.0%} of the learned points lie outside the sampling domain, so the samples "
                         "aimed at them grow the tree towards the domain's edge (a reach map) or out of it "
                         "(a box)")  # fmt: skip
        if words:
            L.append(f"* **{fam}**: " + "; ".join(words) + ".")
    return L + [""]


def markdown(summary: Mapping[str, Any], meta: Mapping[str, Any]) -> str:
    fams = summary["families"]
    groups = [*fams.items(), ("overall", summary["overall"])]
    planners = list(meta["planners"])
    s = meta["settings"]
    L: list[str] = [
        "# Evaluation: b-RRT* against RRT* (Patil, Rout & Kalaichelvi)",
        "",
        f"World **{s['world']}** (tool sphere against "
        f"{'the sensed OctoMap' if s['world'] == 'sensed' else 'the exact obstacles'}), "
        f"domain {s['domain']}, {s['n_seeds']} seeds per problem and planner, time limit {s['time_limit_s']:g} s, "
        f"max {s['max_iterations']} iterations, step {s['step']:g} m; RRT* goal bias {s['rrt_p_goal']:g}; b-RRT* "
        f"p_goal {s['p_goal']:g}, p_bottleneck {s['p_bottleneck']:g}, sigma {s['sigma']:g}. "
        f"{meta.get('n_runs', '?')} runs in {meta.get('total_time_s', 0):.0f} s ({meta.get('workers', '?')} workers).",
        "",
        "Reductions are `1 - median(b-RRT*) / median(RRT*)` over all valid runs of a family (a failed run counts "
        "with the tree and the time it used); in brackets the paired 95 % bootstrap interval (problems "
        f"resampled, {s['n_bootstrap']} resamples, fixed seed). The paper reports 20 runs per family.",
        "",
        "## Learned b-RRT* against RRT*, beside the paper",
        "",
        "| family | problems | tree size: ours | paper | verdict | time: ours | paper | verdict |",
        "|---|---:|---:|---:|---|---:|---:|---|",
    ]
    for name, g in groups:
        red = g["reductions"].get("b_rrt_star_learned")
        paper = g.get("paper") or {}
        pt, pm = paper.get("tree_size_reduction"), paper.get("time_reduction")
        label = name if name != "overall" else "overall (paper: mean of families)"
        if red is None:
            L.append(f"| {label} | {g['n_problems']} | not run | {_pct(pt)} | – | not run | {_pct(pm)} | – |")
            continue
        L.append(
            f"| {label} | {red['tree_size']['n_problems']} | {_red_cell(red['tree_size'])} | {_pct(pt)} | "
            f"{verdict(red['tree_size'], pt)} | {_red_cell(red['time'])} | {_pct(pm)} | {verdict(red['time'], pm)} |"
        )
    L += ["", "## Every b-RRT* variant against RRT*", "",
          "| family | variant | tree size | time | success (variant / RRT*) |", "|---|---|---:|---:|---:|"]  # fmt: skip
    for name, g in groups:
        for p in GUIDED:
            if p in g["reductions"]:
                r = g["reductions"][p]
                sv, sr = g["success"].get(p), g["success"].get("rrt_star")
                succ = f"{_frac(sv)} / {_frac(sr)}"
                L.append(f"| {name} | {LABEL[p]} | {_red_cell(r['tree_size'])} | {_red_cell(r['time'])} | {succ} |")
    L += ["", "## Per planner (medians, 95 % bootstrap intervals)", "",
          "| family | planner | success | tree size | planning time (s) | path length (m) | "
          "dense check passed | arm free |",
          "|---|---|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for name, g in groups:
        for p in planners:
            st = g["planners"].get(p)
            if st is None:
                continue
            dc, arm = st["dense_check"], st["arm_collision_free"]
            armc = "–" if arm["checked"] == 0 else f"{arm['free']}/{arm['checked']}"
            L.append(
                f"| {name} | {LABEL[p]} | {_frac(st['success'])} | {_ci(st['tree_size'], '{:.0f}')} | "
                f"{_ci(st['planning_time_s'])} | {_ci(st['path_length'])} | {dc['passed']}/{dc['checked']} | {armc} |"
            )
    L += ["", "OMPL's planners are references: same checker (exact swept-sphere edges unless `ompl_motion=discrete`), "
          "their own random generator; RRTstar stops at its first solution; no arm check (`arm free` –).",
          ""]  # fmt: skip
    if summary.get("limits"):
        L += _limits_markdown(summary["limits"], float(s["time_limit_s"]), int(s["max_iterations"]),
                              float(s.get("project_radius", 0.0) or 0.0))  # fmt: skip

    fails = summary["dense_check_failures"]
    L += ["## Independent dense check against the true geometry", ""]
    n_checked = sum(st["dense_check"]["checked"] for st in summary["overall"]["planners"].values())
    if not fails:
        L.append(f"Every returned raw path ({n_checked}) passes `dense_path_check` against the true scene.")
    else:
        where = ("In the sensed world the planner only knows what the camera saw: a path through an occluded part "
                 "of an obstacle fails here without a planner bug. In the geometry world every failure is a bug.")
        L += [f"**{len(fails)} of {n_checked} raw paths fail** the dense check (least clearance below 0). {where}", "",
              "| family | problem | seed | planner | least clearance (m) | at |",
              "|---|---|---:|---|---:|---|"]  # fmt: skip
        for f in fails[:200]:
            at = "–" if f.get("dense_where") is None else ", ".join(f"{v:.3f}" for v in f["dense_where"])
            L.append(f"| {f['family']} | {f['problem']} | {f['seed_index']} | {f['planner']} | "
                     f"{f['dense_min_clearance']:.4f} | {at} |")  # fmt: skip
        if len(fails) > 200:
            L.append(f"| … {len(fails) - 200} more in evaluate.json | | | | | |")
    so = summary.get("dense_check_failures_smoothed_only") or []
    if so:
        L += ["", f"{len(so)} smoothed paths fail the dense check while their raw path passes "
                  "(listed in evaluate.json)."]
    margin = summary.get("sensed_margin", meta.get("sensed_margin"))
    if meta.get("settings", {}).get("world") == "sensed" and margin is not None:
        views = meta.get("sensor_views")
        rig = f" (the fused cloud of {views} cameras)" if views else ""
        L += ["", f"Sensed world: the planners check the tool sphere (radius {meta.get('tool_radius')} m) inflated by "
              f"a safety margin of {margin:g} m against each scene's octree{rig}, {meta.get('octree_resolution')} m "
              "leaves; the dense check uses the real radius against the true geometry."]  # fmt: skip
    reasons = summary.get("invalid_reasons") or {}
    if reasons:
        L += ["", "Invalid runs by reason (runs / distinct problems): "
              + "; ".join(f"{k} {v['runs']} / {v['problems']}" for k, v in reasons.items())
              + ". `*_in_margin`: the start or goal is clear of the sensed octree for the real tool sphere but not "
              "by the safety margin (the planner would have to leave it through space it cannot trust)."]  # fmt: skip
    inv = summary.get("invalid") or []
    if inv:
        L += ["", "## Invalid runs (left out of their planner's statistics)", "",
              "| family | problem | planner | error |", "|---|---|---|---|"]  # fmt: skip
        for r in inv[:100]:
            L.append(f"| {r['family']} | {r['problem']} | {r['planner']} | {r['error'][:160]} |")
    src = meta.get("oracle_sources")
    if src:
        L += ["", f"Oracle bottlenecks: {', '.join(f'{v} problems from {k}' for k, v in sorted(src.items()))}."]
    arm = summary["overall"]["planners"].get("rrt_star", {}).get("arm_collision_free", {})
    if arm.get("checked"):
        L += ["", f"Whole-arm check (RRT*): {arm['free']} of {arm['checked']} solved paths free; "
              f"{arm['colliding_at_start']} collide already at the start configuration (the problem set checks the "
              "tool sphere and IK only, not the whole arm, at start and goal)."]  # fmt: skip
    return "\n".join(L) + "\n"


def _frac(v: Optional[float]) -> str:
    return "–" if v is None else f"{100 * v:.0f} %"


def plot_csv(summary: Mapping[str, Any], metric: str, planners: Sequence[str]) -> str:
    """``family,planner,group,value,ci_low,ci_high,n,success`` per family (and overall) and planner."""
    lines = [",".join(PLOT_COLUMNS)]
    groups = [*summary["families"].items(), ("overall", summary["overall"])]
    for name, g in groups:
        for p in planners:
            st = g["planners"].get(p)
            if st is None or st[metric]["median"] is None:
                continue
            m = st[metric]
            lines.append(",".join([name, p, f"{name}/{p}", f"{m['median']:.6g}", f"{m['ci_low']:.6g}",
                                   f"{m['ci_high']:.6g}", str(m["n"]), f"{st['success']:.4f}"]))  # fmt: skip
    return "\n".join(lines) + "\n"


def box_plot_png(rows: Sequence[Mapping[str, Any]], metric: str, families: Sequence[str], planners: Sequence[str],
                 ylabel: str, title: str) -> bytes:  # fmt: skip
    """One panel per family, one box per planner (log scale), every valid run; a panel without one says so."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(families), figsize=(4.2 * len(families), 4.0), squeeze=False)
    for ax, fam in zip(axes[0], families):
        data, labels = [], []
        for p in planners:
            v = [float(r[metric]) for r in rows if r["family"] == fam and r["planner"] == p and r.get("valid", True)
                 and r.get(metric) is not None and float(r[metric]) > 0]  # fmt: skip
            data.append(v if v else [np.nan])
            labels.append(LABEL[p].replace(" (", "\n("))
        ax.boxplot(data, showfliers=True)
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=60, fontsize=7, ha="right")
        if any(np.isfinite(v).any() for v in data):
            ax.set_yscale("log")
        else:  # a log axis has no range to show (matplotlib raises on it)
            ax.text(0.5, 0.5, "no valid run", transform=ax.transAxes, ha="center", va="center", color="0.4")
        ax.set_title(fam.replace("_", " "), fontsize=10)
        ax.set_ylabel(ylabel)
        ax.grid(axis="y", lw=0.3, alpha=0.6)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100, metadata={"Software": None})
    plt.close(fig)
    return buf.getvalue()


def write_report(
    rows: Sequence[Mapping[str, Any]],
    summary: Mapping[str, Any],
    meta: Mapping[str, Any],
    *,
    json_path: Path,
    md_path: Path,
    tree_csv: Optional[Path] = None,
    time_csv: Optional[Path] = None,
    figures_dir: Optional[Path] = None,
) -> dict[str, Any]:
    """Write the report files; returns the evaluate.json document."""
    planners = list(meta["planners"])
    summary = {**summary, "limits": limits(rows, summary)}
    doc = {**summary, "settings": meta["settings"], "meta": {k: v for k, v in meta.items() if k != "settings"},
           "paper": PAPER}  # fmt: skip
    atomic_write_json(json_path, doc)
    atomic_write_text(md_path, markdown(summary, meta))
    if tree_csv is not None:
        atomic_write_text(tree_csv, plot_csv(summary, "tree_size", planners))
    if time_csv is not None:
        atomic_write_text(time_csv, plot_csv(summary, "planning_time_s", planners))
    if figures_dir is not None:
        fams = list(summary["families"])
        fig = Path(figures_dir)
        atomic_write_bytes(fig / "tree_size.png",
                           box_plot_png(rows, "tree_size", fams, planners, "tree size (vertices)",
                                        "Tree size per family (cf. the paper's Fig. 8)"))  # fmt: skip
        atomic_write_bytes(fig / "planning_time.png",
                           box_plot_png(rows, "planning_time_s", fams, planners, "planning time (s)",
                                        "Planning time per family (cf. the paper's Fig. 9)"))  # fmt: skip
    return doc
