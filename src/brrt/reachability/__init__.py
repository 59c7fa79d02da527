"""The arm's reachable workspace at the fixed tool orientation: a voxel reach map (the planner's domain X)."""

from brrt.reachability.reach_map import (
    ReachMap,
    ReachSettings,
    compute_reach_map,
    load_reach_map,
    parse_orientation,
    reach_figure_bytes,
    reach_figures,
)

__all__ = [
    "ReachMap",
    "ReachSettings",
    "compute_reach_map",
    "load_reach_map",
    "parse_orientation",
    "reach_figure_bytes",
    "reach_figures",
]
