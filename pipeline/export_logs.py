"""Stage `export_logs`: one MCAP and one Rerun .rrd per selected held-out run, checked with the rerun CLI.

    python pipeline/export_logs.py                                   # as `dvc repro export_logs` runs it
    python pipeline/export_logs.py export_logs.per_family=2          # Hydra overrides over params.yaml
    python pipeline/export_logs.py \\
        'export_logs.runs=[{problem: eval-narrow_circular-0000-000, planner: rrt_star, seed: 3}]'

Selection (``export_logs.runs``, or when empty the first ``export_logs.per_family`` held-out problems of each
family times ``export_logs.planners`` at ``export_logs.seed``); each run is re-planned deterministically
(``plan_scene``, first path, ``max_iterations`` the binding budget), its joint path time-parametrized within
the robot's velocity limits at ``rate_hz`` and logged (``brrt.logs.export``). As in evaluate: the world
(``export_logs.world``, default sensed: the scene's ``octree.bt``), the sampling domain
(``<paths.data>/reachability/reach_map.npz``, or ``export_logs.domain=workspace_box``), run seeds
(``run_seed(seed, problem, seed_index)``) and bottlenecks: ``<paths.data>/labels/eval`` (label_expert: the expert
markers, and ``b_rrt_star_oracle``'s points, the scene's passages where a problem has none;
``export_logs.expert_labels=false`` goes without) and ``<paths.data>/finetune/model.pt`` (``b_rrt_star_learned``;
loaded only when a learned run is selected).

Writes ``<paths.data>/logs/<problem>__<planner>__s<seed>.{mcap,rrd}`` and ``<paths.reports>/export_logs.json``
(per run: file sizes, message and sample counts, duration, the max joint speed over its limit, and the verdicts
of ``rerun mcap check``, ``rerun mcap convert`` and ``rerun rrd verify``). A failed check fails the stage.
"""

from __future__ import annotations

import json
from dataclasses import asdict
from pathlib import Path

from brrt.atomic import atomic_directory, atomic_write_json
from brrt.config import from_mapping
from brrt.errors import BrrtInputError
from brrt.logs.export import (
    PLANNER_VARIANTS,
    ExportSettings,
    export_run,
    load_expert_labels,
    load_scene_data,
    select_runs,
    summarize,
)
from brrt.manifest import read_problems
from brrt.progress import progress_bar

try:
    from _stage import stage_main
except ImportError:  # imported as pipeline.export_logs (tests)
    from pipeline._stage import stage_main


def run(cfg: dict, repo: Path) -> dict:
    settings = from_mapping(ExportSettings, cfg.get("export_logs"), "export_logs")
    data = repo / cfg["paths"]["data"]
    synth = data / "synth_scenes"
    problems = read_problems(synth, ("eval",))["eval"]
    runs = select_runs(problems, settings)
    sources = {PLANNER_VARIANTS[r.planner][1] for r in runs} - {None}

    from brrt.robots.catalog import load_robot

    robot_name = cfg["robot"]["name"]
    robot = load_robot(robot_name)
    tool_radius = float(cfg["robot"]["tool_radius"])
    expert = load_expert_labels(data / "labels" / "eval") if settings.expert_labels else None
    reach_map = None
    if settings.domain == "reach_map":
        from brrt.reachability.reach_map import load_reach_map

        path = data / "reachability" / "reach_map.npz"
        if not path.is_file():
            raise BrrtInputError(f"{path}: reach map missing; run the reachability stage first "
                                 "(or set export_logs.domain=workspace_box)")  # fmt: skip
        reach_map = load_reach_map(path)
    predictor = None
    if "learned" in sources:
        from brrt.learning.predict import load_predictor

        predictor = load_predictor(data / "finetune" / "model.pt")

    by_id = {str(p["id"]): p for p in problems}
    records = {}
    with atomic_directory(data / "logs") as out:
        bar = progress_bar(len(runs), "export_logs", "run")
        for spec in runs:
            problem = by_id[spec.problem]
            scene = load_scene_data(synth / "scenes" / str(problem["scene"]))
            domain = reach_map
            if domain is None:
                from brrt.labelling.bottlenecks import workspace_box_domain

                domain = workspace_box_domain(scene.scene, problem["start"], problem["goal"])
            records[spec.name] = export_run(spec, problem, scene, robot, settings, out, tool_radius=tool_radius,
                                            predictor=predictor, expert=expert, domain=domain,
                                            convert=settings.check)  # fmt: skip
            records[spec.name]["mcap"]["path"] = f"{cfg['paths']['data']}/logs/{spec.name}.mcap"
            records[spec.name]["rrd"]["path"] = f"{cfg['paths']['data']}/logs/{spec.name}.rrd"
            bar.update(1)
        bar.close()
        report = summarize(records)
        report.update(robot=robot_name, settings=json.loads(json.dumps(asdict(settings))))
        if settings.check and not report["all_checks_ok"]:
            bad = [n for n, r in report["runs"].items() if not r["checks_ok"]]
            atomic_write_json(repo / cfg["paths"]["reports"] / "export_logs.json", report)
            raise BrrtInputError(f"export_logs: the rerun CLI rejected the logs of {', '.join(bad)} "
                                 f"(see {cfg['paths']['reports']}/export_logs.json)")  # fmt: skip
    atomic_write_json(repo / cfg["paths"]["reports"] / "export_logs.json", report)
    return report


if __name__ == "__main__":
    stage_main(run, "export_logs")
