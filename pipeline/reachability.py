"""Stage `reachability`: the arm's reachable workspace X at the fixed tool orientation, as a voxel map.

    python pipeline/reachability.py                              # as `dvc repro reachability` runs it
    python pipeline/reachability.py reachability.resolution=0.05 # Hydra overrides over params.yaml

Reads ``robot.name`` and the ``reachability`` section (``brrt.reachability.ReachSettings``); writes

* ``data/reachability/reach_map.npz`` (``brrt.reachability.load_reach_map``; same settings, same bytes),
* ``reports/reachability.json``: reachable volume, IK success rate over the candidate voxels (those the
  reach pre-filter kept), voxel counts, resolution, time, robot,
* ``reports/figures/reachability/rear.png`` and ``bottom.png`` (the paper's Fig. 6 views).
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

from brrt.atomic import atomic_write_json
from brrt.config import from_mapping
from brrt.errors import ConfigError
from brrt.reachability import ReachSettings, compute_reach_map, reach_figures
from brrt.robots.catalog import load_robot

try:
    from _stage import stage_main
except ImportError:  # imported as pipeline.reachability (tests)
    from pipeline._stage import stage_main

log = logging.getLogger("reachability")


def run(cfg: dict, repo: Path) -> None:
    if "reachability" not in cfg:
        raise ConfigError("config section 'reachability' is missing (compose params.yaml with `make params`)")
    settings = from_mapping(ReachSettings, cfg["reachability"], "reachability")
    robot = load_robot(cfg["robot"]["name"])
    data_dir = repo / cfg["paths"]["data"] / "reachability"
    reports = repo / cfg["paths"]["reports"]
    t0 = time.perf_counter()
    reach = compute_reach_map(robot, settings, workers=int(cfg.get("workers", 2)))
    elapsed = time.perf_counter() - t0
    st = reach.stats
    if st["n_reachable"] == 0:  # the planners' sampling domain would be empty: every later stage would fail
        raise ConfigError(
            f"reachability: none of the {st['n_candidates']} candidate voxels is reachable with "
            f"reachability.resolution {settings.resolution} m and reachability.max_iter {settings.max_iter}"
        )
    reach.save(data_dir / "reach_map.npz")
    report = {
        "robot": robot.name,
        "resolution": settings.resolution,
        "shape": list(reach.shape),
        "n_voxels": st["n_voxels"],
        "n_candidates": st["n_candidates"],
        "n_reachable": st["n_reachable"],
        "n_added_by_refinement": st["n_added_by_refinement"],
        "reachable_volume_m3": round(reach.volume_m3, 6),
        "ik_success_rate": round(st["ik_success_rate"], 6),
        "time_s": round(elapsed, 2),
        "rotation": reach.rotation.round(9).tolist(),
    }
    atomic_write_json(reports / "reachability.json", report)
    reach_figures(reach, reports / "figures" / "reachability", shoulder=robot.shoulder_position())
    log.info(
        "reachability: %s, %d of %d candidate voxels reachable (%.3f m^3) in %.0f s",
        robot.name, st["n_reachable"], st["n_candidates"], reach.volume_m3, elapsed,
    )  # fmt: skip


if __name__ == "__main__":
    stage_main(run, "reachability")
