"""Would treating the camera's shadows as occupied make the sensed world safe? RRT* in "shadowed" octrees.

    .venv/bin/python benchmarks/shadow_world.py                    # shadow depths 0 and 0.3 m, 1 seed, 2 s limit
    .venv/bin/python benchmarks/shadow_world.py --depths 0 0.15 0.3 0.6 --seeds 2

One camera sees only the faces turned to it; a planner in its OctoMap cuts through the rest (see
``benchmarks/dense_failures.py``). The usual conservative fix is to treat space the camera did not see as occupied.
This script measures a bounded version of it: every point of a scene's sensed cloud (``cloud.ply``) is extended
along its camera ray, away from the camera (the primary camera's position from ``manifest.json``), by ``depth``
metres in steps of half an octree leaf, and the octree is rebuilt from the result at the stage's resolution
(``depth`` 0: the stage's own octree, rebuilt from the cloud). Then, for the first ``--problems`` eval problems of
each family (``problems.json``), goal-biased RRT* (10 %, step 0.05 m, k 3, the reach map as its domain) plans the
tool sphere in that octree, and every raw path is checked against the true geometry
(:func:`brrt.planning.smoothing.dense_path_check`, 5 mm).

Per family and depth it reports problems whose start or goal is inside the shadowed map (invalid), solved runs,
and solved runs whose path passes the dense check. Writes ``reports/shadow_world.{json,md}``. Nothing is asserted.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from brrt.evaluation.benchmark import load_eval_problems  # noqa: E402
from brrt.geometry.octree import fcl_octree, octree_bytes  # noqa: E402
from brrt.geometry.scene_io import load_scene, read_point_cloud  # noqa: E402
from brrt.planning import GoalBiasedSampler, PlanningProblem, RRTStarSettings, solve  # noqa: E402
from brrt.planning.collision import OctreeChecker  # noqa: E402
from brrt.planning.smoothing import dense_path_check  # noqa: E402
from brrt.reachability.reach_map import load_reach_map  # noqa: E402

FAMILIES = ("elongated_human", "narrow_circular", "short_cluttered")


def shadowed(points: np.ndarray, origin: np.ndarray, depth: float, resolution: float) -> np.ndarray:
    """``points`` plus each point's camera ray continued ``depth`` m beyond it, every half leaf."""
    if depth <= 0:
        return points
    d = points - origin
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ts = np.arange(resolution / 2, depth + 1e-9, resolution / 2)
    ext = (points[:, None, :] + ts[None, :, None] * d[:, None, :]).reshape(-1, 3)
    return np.concatenate([points, ext])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--depths", type=float, nargs="+", default=[0.0, 0.3], help="shadow depths, m")
    ap.add_argument("--problems", type=int, default=20, help="eval problems per family")
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--time-limit", type=float, default=2.0)
    ap.add_argument("--synth", type=Path, default=ROOT / "data/synth_scenes")
    ap.add_argument("--reach-map", type=Path, default=ROOT / "data/reachability/reach_map.npz")
    ap.add_argument("--out", type=Path, default=ROOT / "reports")
    a = ap.parse_args(argv)
    man = json.loads((a.synth / "manifest.json").read_text())
    if man["sensor"].get("yaw_deg", 0.0) != 0.0 or man["sensor"].get("extra_views"):
        raise SystemExit("shadow_world.py handles the default single camera at yaw 0 only")
    res, origin = float(man["octree_resolution"]), np.asarray(man["sensor"]["position"], dtype=float)
    reach = load_reach_map(a.reach_map)
    probs = load_eval_problems(a.synth, FAMILIES, a.problems)
    t0 = time.time()
    table: dict[str, dict[str, Any]] = {}
    for depth in a.depths:
        for fam in FAMILIES:
            st = {"problems": 0, "invalid": 0, "runs": 0, "solved": 0, "dense_ok": 0, "tree": [], "time_s": []}
            trees: dict[str, Any] = {}
            for p in (q for q in probs if q["family"] == fam):
                d = a.synth / "scenes" / p["scene"]
                if p["scene"] not in trees:
                    cloud, _ = read_point_cloud(d / "cloud.ply")
                    trees = {p["scene"]: (load_scene(d / "scene.json"),
                                          fcl_octree(octree_bytes(shadowed(cloud, origin, depth, res), res)))}  # fmt: skip
                scene, tree = trees[p["scene"]]
                r = float(scene.metadata["tool_radius"])
                ch = OctreeChecker(tree, r)
                s, g = np.asarray(p["start"], float), np.asarray(p["goal"], float)
                st["problems"] += 1
                if not (ch.point_free(s) and ch.point_free(g)):
                    st["invalid"] += 1
                    continue
                for seed in range(a.seeds):
                    res_ = solve(PlanningProblem(s, g, reach), ch, GoalBiasedSampler(reach, g, 0.1),
                                 RRTStarSettings(step=0.05, k_nearest=3, max_iterations=100000,
                                                 time_limit_s=a.time_limit), np.random.default_rng(seed))  # fmt: skip
                    st["runs"] += 1
                    if res_.solved:
                        st["solved"] += 1
                        st["tree"].append(res_.tree_size)
                        st["time_s"].append(res_.planning_time_s)
                        st["dense_ok"] += bool(dense_path_check(np.asarray(res_.waypoints), scene, r, 0.005).free)
            st["median_tree"] = float(np.median(st.pop("tree"))) if st["solved"] else None
            st["median_time_s"] = float(np.median(st.pop("time_s"))) if st["solved"] else None
            table.setdefault(f"{depth:g}", {})[fam] = st
            print(f"depth {depth:g} m, {fam}: {st}", file=sys.stderr, flush=True)
    meta = {"command": " ".join([".venv/bin/python benchmarks/shadow_world.py", *(sys.argv[1:] if argv is None
                                                                                   else argv)]),
            "seconds": time.time() - t0, "seeds": a.seeds, "time_limit_s": a.time_limit, "octree_resolution": res,
            "camera": origin.tolist(), "problems_per_family": a.problems}  # fmt: skip
    a.out.mkdir(parents=True, exist_ok=True)
    (a.out / "shadow_world.json").write_text(json.dumps({"meta": meta, "depths": table}, indent=1) + "\n")
    lines = ["# RRT* in shadowed sensed worlds", "",
             f"Command: `{meta['command']}` ({meta['seconds']:.0f} s). Every cloud point extended `depth` m away "
             f"from the camera at {meta['camera']}, octree at {res:g} m; goal-biased RRT*, {a.seeds} seed(s), "
             f"{a.time_limit:g} s limit; a solved raw path is `dense ok` when it clears the true geometry.", "",
             "| shadow depth (m) | family | problems | invalid (start or goal in the map) | solved / runs | "
             "dense ok / solved | median tree | median time (s) |", "|---:|---|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for depth, per in table.items():
        for fam, st in per.items():
            tree = "–" if st["median_tree"] is None else f"{st['median_tree']:.0f}"
            secs = "–" if st["median_time_s"] is None else f"{st['median_time_s']:.3f}"
            lines.append(f"| {depth} | {fam} | {st['problems']} | {st['invalid']} | {st['solved']} / {st['runs']} | "
                         f"{st['dense_ok']} / {st['solved']} | {tree} | {secs} |")
    (a.out / "shadow_world.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
