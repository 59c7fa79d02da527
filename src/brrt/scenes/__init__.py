"""Procedural scenes of the paper's families and start/goal problems in them.

* :mod:`brrt.scenes.families` -- ``FAMILIES``, ``FamilyParams``, ``generate_scene(family, rng, params)``
* :mod:`brrt.scenes.problems` -- ``Problem``, ``sample_problems(...)``, ``ik_reachable``, ``problem_stats``,
  ``PassageConnectivity`` / ``requires_passage`` (is a passage the only way from start to goal?)
* :mod:`brrt.scenes.preview` -- ``preview_scene_png(scene, path, problems=None)`` (matplotlib, Agg)
"""

from brrt.scenes.families import FAMILIES, FamilyParams, generate_scene
from brrt.scenes.problems import (
    PassageConnectivity,
    Problem,
    ProblemSamplingError,
    ProblemSamplingWarning,
    ik_reachable,
    problem_stats,
    requires_passage,
    sample_problems,
    sampling_regions,
)

__all__ = [
    "FAMILIES",
    "FamilyParams",
    "generate_scene",
    "PassageConnectivity",
    "Problem",
    "ProblemSamplingError",
    "ProblemSamplingWarning",
    "ik_reachable",
    "problem_stats",
    "requires_passage",
    "sample_problems",
    "sampling_regions",
]
