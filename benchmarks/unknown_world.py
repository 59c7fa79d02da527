"""Unknown space as occupied: does it make sensed-world paths safe, and what does it cost? RRT* in conservative maps.

    .venv/bin/python benchmarks/unknown_world.py                     # every variant, 20 problems per family
    .venv/bin/python benchmarks/unknown_world.py --variants paper walls_unknown --problems 5

The ``evaluate`` stage plans in the paper's map: the octree of the sensed cloud, everything else free. Most of its
paths cut surfaces no camera saw (``benchmarks/dense_failures.py``). This script re-senses each eval scene
(``data/synth_scenes``: scene, eval problems) under several sensing set-ups and maps, and for each plans
goal-biased RRT* (10 %, step 0.05 m, k 3, the reach map as its domain, ``--seeds`` seeds, ``--time-limit`` s) with
the tool sphere in that map, then checks each solved raw path against the true geometry
(:func:`brrt.planning.smoothing.dense_path_check`, 5 mm). Variants:

* ``paper``: the paper's single camera, the robot at the catalog's home configuration, unknown space free;
* ``walls``: four wall cameras (the paper's and three more at 90, -90 and 180 degrees round the workspace), unknown
  free;
* ``walls_unknown``: the same, unknown space occupied (``octree.unknown: occupied``, :mod:`brrt.sensing.freespace`);
* ``walls_ceiling_unknown``: plus the ceiling camera above the robot base (``brrt.settings.CEILING_VIEW``);
* ``pipeline``: the set-up ``synth_scenes`` sensed these scenes with: its cameras (the manifest's
  ``sensor.extra_views``) and sensing configuration (the manifest's ``q_home``: ``robot.home``, the UR5 folded
  upright on the default profile), unknown space as the manifest's ``octree.unknown`` (occupied on the default profile).

Per variant and family it reports problems whose start or goal is not free in that map (``invalid``; the stage
draws problems valid in its own map, so they count only for the other variants), solved runs, solved runs that
pass the dense check, median tree size, unknown leaves per scene, and ``coverage``: the share of points sampled on
the true obstacle surfaces (one per 2 cm squared, ``dense_failures.surface_samples``) inside the grid box that lie
in an occupied leaf of the map (1 is what a planner needs to be safe whatever it does). Writes
``reports/unknown_world.{json,md}``. Nothing is asserted.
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
sys.path.insert(0, str(ROOT / "benchmarks"))  # _portable

import _portable  # noqa: E402

from brrt.atomic import atomic_write_text  # noqa: E402
from brrt.config import from_mapping  # noqa: E402
from brrt.evaluation.benchmark import load_eval_problems  # noqa: E402
from brrt.geometry.octree import fcl_octree  # noqa: E402
from brrt.geometry.scene_io import load_scene  # noqa: E402
from brrt.manifest import read_manifest  # noqa: E402
from brrt.planning import GoalBiasedSampler, PlanningProblem, RRTStarSettings, solve  # noqa: E402
from brrt.planning.collision import OctreeChecker  # noqa: E402
from brrt.planning.smoothing import dense_path_check  # noqa: E402
from brrt.reachability.reach_map import load_reach_map  # noqa: E402
from brrt.robots.catalog import load_robot  # noqa: E402
from brrt.sensing.sense import sense_scene  # noqa: E402
from dense_failures import surface_samples  # noqa: E402  (benchmarks/, the script's own directory)
from brrt.errors import BrrtInputError  # noqa: E402
from brrt.settings import (CEILING_VIEW, CameraView, GridSettings, OctreeSettings,  # noqa: E402
                           PreprocessSettings, SensorSettings)  # fmt: skip

FAMILIES = ("elongated_human", "narrow_circular", "short_cluttered")
WALLS = (CameraView(azimuth_deg=90.0), CameraView(azimuth_deg=-90.0), CameraView(azimuth_deg=180.0))
# q None: the catalog's home configuration; the pipeline variant's fields come from the data (pipeline_variant)
VARIANTS: dict[str, dict[str, Any]] = {
    "paper": {"views": (), "unknown": "free", "q": None},
    "walls": {"views": WALLS, "unknown": "free", "q": None},
    "walls_unknown": {"views": WALLS, "unknown": "occupied", "q": None},
    "walls_ceiling_unknown": {"views": WALLS + (CEILING_VIEW,), "unknown": "occupied", "q": None},
    "pipeline": {},
}


def pipeline_variant(man: dict[str, Any]) -> dict[str, Any]:
    """The ``pipeline`` variant: synth_scenes' cameras, sensing configuration and the octree's unknown space, all
    from its manifest."""
    try:
        views = tuple(from_mapping(CameraView, v, f"manifest sensor.extra_views[{i}]")
                      for i, v in enumerate(man["sensor"]["extra_views"]))  # fmt: skip
        q = np.asarray(man["q_home"], dtype=float)
        unknown = man["octree"]["unknown"]
    except KeyError as exc:
        raise BrrtInputError(f"synth_scenes' manifest.json has no {exc}: written by an older synth_scenes "
                             "(run `dvc repro synth_scenes`)") from None  # fmt: skip
    except (TypeError, ValueError) as exc:
        raise BrrtInputError(f"synth_scenes' manifest.json: a malformed sensor, q_home or octree entry ({exc})") \
            from None  # fmt: skip
    if unknown not in ("free", "occupied"):
        raise BrrtInputError(f"synth_scenes' manifest.json: octree.unknown is {unknown!r}, not free or occupied")
    return {"views": views, "unknown": unknown, "q": q}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS),
                    help="the sensing variants to compare (default all)")
    ap.add_argument("--problems", type=_portable.at_least(1), default=20, help="eval problems per family")
    ap.add_argument("--seeds", type=_portable.at_least(1), default=1, help="planner seeds per problem (default 1)")
    ap.add_argument("--time-limit", type=_portable.positive, default=2.0,
                    help="planning time limit per run in s (default 2.0)")
    ap.add_argument("--resolution", type=_portable.positive, default=None, help="octree leaf, m (default: the stage's)")
    ap.add_argument("--synth", type=Path, default=ROOT / "data/synth_scenes",
                    help="synth_scenes' output folder (default data/synth_scenes)")
    ap.add_argument("--reach-map", type=Path, default=ROOT / "data/reachability/reach_map.npz",
                    help="the reach map (default data/reachability/reach_map.npz)")
    ap.add_argument("--out", type=Path, default=ROOT / "reports",
                    help="folder for unknown_world.{json,md} (default reports/, the committed ones replaced)")
    a = ap.parse_args(argv)
    for flag, path in (("--synth", a.synth / "manifest.json"), ("--reach-map", a.reach_map)):
        if not path.is_file():
            ap.error(f"{flag}: {path} not found (run the pipeline's synth_scenes and reachability stages first)")
    man = read_manifest(a.synth, require=("robot",))
    robot = load_robot(man["robot"]["name"])
    variants = {**VARIANTS, "pipeline": pipeline_variant(man)} if "pipeline" in a.variants \
        else VARIANTS  # fmt: skip
    sensor_d = {k: v for k, v in man["sensor"].items() if k != "extra_views"}
    base_sensor = from_mapping(SensorSettings, {**sensor_d, "extra_views": []}, "sensor")
    pre = from_mapping(PreprocessSettings, man.get("preprocess", {}), "preprocess")
    g = man["grid"]  # the spec: origin (lower corner), voxel size, shape
    vs, shape = float(g["voxel_size"]), tuple(int(n) for n in g["shape"])
    centre = tuple(float(o) + 0.5 * vs * n for o, n in zip(g["origin"], shape))
    grid = GridSettings(voxel_size=vs, center=centre, shape=shape)
    res = float(man["octree_resolution"]) if a.resolution is None else a.resolution
    reach = load_reach_map(a.reach_map)
    probs = load_eval_problems(a.synth, FAMILIES, a.problems)
    t0 = time.time()
    table: dict[str, dict[str, Any]] = {}
    for name in a.variants:
        var = variants[name]
        sensor = SensorSettings(**{**base_sensor.__dict__, "extra_views": tuple(var["views"])})
        octree = OctreeSettings(resolution=res, unknown=var["unknown"])
        q = robot.q_home if var["q"] is None else var["q"]
        maps: dict[str, Any] = {}  # the scene sensed last (the problems come scene by scene)
        n_sensed = 0  # scenes sensed so far: each its own noise stream
        for fam in FAMILIES:
            st = {"problems": 0, "invalid": 0, "runs": 0, "solved": 0, "dense_ok": 0, "tree": [], "unknown": [],
                  "coverage": []}  # fmt: skip
            for p in (x for x in probs if x["family"] == fam):
                d = a.synth / "scenes" / p["scene"]
                if p["scene"] not in maps:
                    scene = load_scene(d / "scene.json")
                    rng = np.random.default_rng([0, n_sensed])
                    n_sensed += 1
                    sensed = sense_scene(scene, robot, q, sensor, pre, grid, octree, rng)
                    tree = fcl_octree(sensed.octree)
                    surf = surface_samples(scene, 0.02, np.random.default_rng(1))
                    surf = surf[np.all((surf >= sensed.spec.lo) & (surf <= sensed.spec.hi), axis=1)]
                    cov = float(np.mean(~OctreeChecker(tree, 1e-4).points_free(surf)))
                    maps = {p["scene"]: (scene, tree)}
                    st["unknown"].append(sensed.n_unknown)
                    st["coverage"].append(cov)
                scene, tree = maps[p["scene"]]
                r = float(scene.metadata["tool_radius"])
                ch = OctreeChecker(tree, r)
                s, g = np.asarray(p["start"], float), np.asarray(p["goal"], float)
                st["problems"] += 1
                if not (ch.point_free(s) and ch.point_free(g)):
                    st["invalid"] += 1
                    continue
                for seed in range(a.seeds):
                    out = solve(PlanningProblem(s, g, reach), ch, GoalBiasedSampler(reach, g, 0.1),
                                RRTStarSettings(step=0.05, k_nearest=3, max_iterations=100000,
                                                time_limit_s=a.time_limit), np.random.default_rng(seed))  # fmt: skip
                    st["runs"] += 1
                    if out.solved:
                        st["solved"] += 1
                        st["tree"].append(out.tree_size)
                        st["dense_ok"] += bool(dense_path_check(np.asarray(out.waypoints), scene, r, 0.005).free)
            tr, un, cv = st.pop("tree"), st.pop("unknown"), st.pop("coverage")
            st["median_tree"] = float(np.median(tr)) if tr else None
            st["unknown_leaves_per_scene"] = float(np.mean(un)) if un else 0.0
            st["coverage"] = float(np.mean(cv)) if cv else None
            table.setdefault(name, {})[fam] = st
            print(f"{name}, {fam}: {st}", file=sys.stderr, flush=True)
    meta = {"command": " ".join([".venv/bin/python benchmarks/unknown_world.py",
                                 *(sys.argv[1:] if argv is None else argv)]),
            "seconds": time.time() - t0, "seeds": a.seeds, "time_limit_s": a.time_limit, "octree_resolution": res,
            "problems_per_family": a.problems, "ceiling_camera": CEILING_VIEW.__dict__,
            **({"pipeline_q": variants["pipeline"]["q"].tolist(),
                "pipeline_views": [v.__dict__ for v in variants["pipeline"]["views"]],
                "pipeline_unknown": variants["pipeline"]["unknown"]} if "pipeline" in a.variants else {})}  # fmt: skip
    a.out.mkdir(parents=True, exist_ok=True)
    atomic_write_text(a.out / "unknown_world.json", json.dumps({"meta": meta, "variants": table}, indent=1) + "\n")
    lines = ["# RRT* in conservative sensed maps", "",
             f"Command: `{meta['command']}` ({meta['seconds']:.0f} s). Each eval scene re-sensed per variant, "
             "octree at "
             f"{res:g} m; goal-biased RRT*, {a.seeds} seed(s), {a.time_limit:g} s limit; a solved raw path is "
             "`dense ok` when it clears the true geometry; `coverage`: share of true-surface samples in an occupied "
             "leaf.", "",
             "| variant | family | problems | invalid (start or goal not free) | solved / runs | dense ok / solved | "
             "median tree | unknown leaves / scene | coverage |",
             "|---|---|---:|---:|---:|---:|---:|---:|---:|"]  # fmt: skip
    for name, per in table.items():
        for fam, st in per.items():
            tree = "–" if st["median_tree"] is None else f"{st['median_tree']:.0f}"
            cov = "–" if st["coverage"] is None else f"{st['coverage']:.3f}"
            lines.append(f"| {name} | {fam} | {st['problems']} | {st['invalid']} | {st['solved']} / {st['runs']} | "
                         f"{st['dense_ok']} / {st['solved']} | {tree} | {st['unknown_leaves_per_scene']:.0f} | {cov} |")
    atomic_write_text(a.out / "unknown_world.md", "\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    import _portable  # the stages' AVX2 kernels: the committed draw's figures on every machine

    _portable.ensure()
    with _portable.one_line_errors():
        raise SystemExit(main())
