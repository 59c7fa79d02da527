"""OMPL baselines (RRTstar, RRTConnect) on the same problem and the same collision checker as our RRT*.

The validity checker is a plain Python callable around ``checker.point_free``; motions are checked either by
OMPL's discrete motion validator (states every ``resolution_m`` metres, default the tool radius, so that no wall
thicker than zero hides between two touching spheres) or, with ``motion="exact"``, by our exact swept-sphere
``checker.segment_free`` in a Python ``MotionValidator`` subclass (the same edge test our planner uses).

RRTstar stops at its first solution only when the optimisation objective's cost threshold is infinite, which is
how it is set here (the paper's "time to first solution"). OMPL's random generator is global to the process and
its seed can be set once, before any sampling: :func:`set_seed_once` enforces that, so run one process per seed.
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from brrt.errors import BrrtInputError, SettingsError
from brrt.planning.collision import CollisionChecker
from brrt.planning.problem import BoxDomain, PlanningProblem

PLANNERS = ("RRTstar", "RRTConnect")
MOTIONS = ("discrete", "exact")
_SEED: list[int] = []


def _ompl() -> tuple[Any, Any, Any]:
    try:
        from ompl import base as ob
        from ompl import geometric as og
        from ompl import util as ou
    except ImportError as exc:  # never a silent fallback
        raise ImportError("the OMPL baseline needs the 'ompl' wheel (pip install 'brrt[bench]')") from exc
    return ob, og, ou


def set_seed_once(seed: int) -> None:
    """Seed OMPL's process-global RNG; a different seed later in the same process is an error."""
    _, _, ou = _ompl()
    if _SEED:
        if _SEED[0] != int(seed):
            raise RuntimeError(
                f"OMPL's RNG was seeded with {_SEED[0]} in this process; seed {seed} needs a fresh process"
            )
        return
    ou.RNG.setSeed(int(seed))
    _SEED.append(int(seed))


@dataclass(frozen=True)
class OmplSettings:
    """planner: 'RRTstar' or 'RRTConnect'; range: extension step (m); goal_bias (RRTstar); motion: 'discrete'
    or 'exact'; resolution_m: discrete motion check spacing (None: the tool radius, or 0.01 m for a point)."""

    planner: str = "RRTstar"
    range: float = 0.05
    goal_bias: float = 0.1
    time_limit_s: float = 10.0
    motion: str = "discrete"
    resolution_m: float | None = None
    goal_threshold: float = 1e-9

    def __post_init__(self) -> None:
        if self.planner not in PLANNERS:
            raise SettingsError("OmplSettings", "planner", f"{self.planner!r} is not one of {list(PLANNERS)}")
        if self.motion not in MOTIONS:
            raise SettingsError("OmplSettings", "motion", f"{self.motion!r} is not one of {list(MOTIONS)}")
        for name in ("range", "time_limit_s"):
            if not getattr(self, name) > 0:
                raise SettingsError("OmplSettings", name, f"must be positive, got {getattr(self, name)!r}")
        if self.resolution_m is not None and not self.resolution_m > 0:
            raise SettingsError("OmplSettings", "resolution_m", f"must be positive, got {self.resolution_m!r}")


@dataclass
class OmplResult:
    solved: bool
    planning_time_s: float
    tree_size: int
    path_length: float
    waypoints: np.ndarray = field(repr=False)
    validity_calls: int = 0
    motion_calls: int = 0
    collision_checks: int = 0

    def summary(self) -> dict[str, Any]:
        return {
            "solved": self.solved,
            "planning_time_s": self.planning_time_s,
            "time_to_first_s": self.planning_time_s if self.solved else float("nan"),
            "tree_size": self.tree_size,
            "path_length": self.path_length,
            "validity_calls": self.validity_calls,
            "motion_calls": self.motion_calls,
            "collision_checks": self.collision_checks,
        }


def _make_motion_validator(ob: Any, si: Any, checker: CollisionChecker, counter: list[int]) -> Any:
    class ExactSweptSphere(ob.MotionValidator):  # type: ignore[misc, name-defined]
        def __init__(self, si_: Any) -> None:
            super().__init__(si_)

        def checkMotion(self, s1: Any, s2: Any, *rest: Any) -> bool:  # noqa: N802 (OMPL's name)
            counter[0] += 1
            return checker.segment_free((s1[0], s1[1], s1[2]), (s2[0], s2[1], s2[2]))

    return ExactSweptSphere(si)


def ompl_solve(
    problem: PlanningProblem, checker: CollisionChecker, settings: OmplSettings, seed: int | None = None
) -> OmplResult:
    """Plan with OMPL; ``planning_time_s`` is the wall time of ``planner.solve`` (time to first solution)."""
    ob, og, ou = _ompl()
    if seed is not None:
        set_seed_once(seed)
    dom = problem.domain
    if not isinstance(dom, BoxDomain):
        raise BrrtInputError(f"ompl_solve: needs a BoxDomain (OMPL bounds), got {type(dom).__name__}")
    ou.setLogLevel(ou.LOG_ERROR)
    space = ob.RealVectorStateSpace(3)
    bounds = ob.RealVectorBounds(3)
    for i in range(3):
        bounds.setLow(i, float(dom.lo[i]))
        bounds.setHigh(i, float(dom.hi[i]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    calls = [0, 0]

    def valid(s: Any) -> bool:
        calls[0] += 1
        return checker.point_free((s[0], s[1], s[2]))

    si.setStateValidityChecker(valid)
    res = settings.resolution_m if settings.resolution_m is not None else (checker.tool_radius or 0.01)
    si.setStateValidityCheckingResolution(min(1.0, res / space.getMaximumExtent()))
    motion_counter = [0]
    mv = None
    if settings.motion == "exact":
        mv = _make_motion_validator(ob, si, checker, motion_counter)
        si.setMotionValidator(mv)
    si.setup()
    start, goal = si.allocState(), si.allocState()
    for i in range(3):
        start[i] = float(problem.start[i])
        goal[i] = float(problem.goal[i])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal, float(settings.goal_threshold))
    obj = ob.PathLengthOptimizationObjective(si)
    obj.setCostThreshold(ob.Cost(float("inf")))  # RRTstar: stop at the first solution
    pdef.setOptimizationObjective(obj)
    planner = getattr(og, settings.planner)(si)  # validated against PLANNERS
    planner.setRange(float(settings.range))
    if hasattr(planner, "setGoalBias"):
        planner.setGoalBias(float(settings.goal_bias))
    planner.setProblemDefinition(pdef)
    planner.setup()
    checks0 = checker.n_checks
    t0 = time.perf_counter()
    status = planner.solve(float(settings.time_limit_s))
    dt = time.perf_counter() - t0
    solved = bool(pdef.hasExactSolution()) and str(status) == "Exact solution"
    pd = ob.PlannerData(si)
    planner.getPlannerData(pd)
    wp = np.zeros((0, 3))
    length = float("inf")
    if solved:
        path = pdef.getSolutionPath()
        wp = np.array([[path.getState(i)[j] for j in range(3)] for i in range(path.getStateCount())])
        length = float(np.linalg.norm(np.diff(wp, axis=0), axis=1).sum()) if len(wp) > 1 else 0.0
    # Keep the validator alive until OMPL is done with it.
    del mv
    return OmplResult(
        solved=solved,
        planning_time_s=dt,
        tree_size=int(pd.numVertices()),
        path_length=length,
        waypoints=wp,
        validity_calls=calls[0],
        motion_calls=motion_counter[0],
        collision_checks=int(checker.n_checks - checks0),
    )


# Run properties written to the log: (log name, type, key in a run dict).
_LOG_PROPERTIES = (
    ("time", "REAL", "time_s"),
    ("solved", "BOOLEAN", "solved"),
    ("graph states", "INTEGER", "tree_size"),
    ("solution length", "REAL", "path_length"),
    ("collision checks", "INTEGER", "collision_checks"),
    ("seed", "INTEGER", "seed"),
)


def _log_value(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return repr(v) if np.isfinite(v) else ""
    return str(v)


def write_benchmark_log(
    path: Any,
    *,
    experiment: str,
    planners: dict[str, list[dict[str, Any]]],
    time_limit_s: float,
    total_time_s: float,
    setup: str = "",
    settings: dict[str, Any] | None = None,
    seed: int = 0,
) -> None:
    """Write runs in OMPL's benchmark log text format (what ``ompl_benchmark_statistics.py`` parses).

    ``planners`` maps a planner name to its runs, each a dict with ``time_s``, ``solved``, ``tree_size``,
    ``path_length``, ``collision_checks`` and ``seed``; missing or non-finite values are left empty (NULL).
    """
    import socket
    from datetime import datetime
    from pathlib import Path

    lines = [
        "brrt version 0.1.0",
        f"Experiment {experiment}",
        "0 experiment properties",
        f"Running on {socket.gethostname()}",
        f"Starting at {datetime.now().strftime('%Y-%m-%d %H:%M:%S')}",
        "<<<|",
        setup,
        "|>>>",
        "<<<|",
        f"{os.cpu_count()} CPUs",
        "|>>>",
        f"{int(seed)} is the random seed",
        f"{float(time_limit_s)} seconds per run",
        "0 MB per run",
        f"{max((len(r) for r in planners.values()), default=0)} runs per planner",
        f"{float(total_time_s)} seconds spent to collect the data",
        "0 enum types",
        f"{len(planners)} planners",
    ]
    common = settings or {}
    for name, runs in planners.items():
        lines.append(name)
        lines.append(f"{len(common)} common properties")
        lines += [f"{k} = {v}" for k, v in common.items()]
        lines.append(f"{len(_LOG_PROPERTIES)} properties for each run")
        lines += [f"{n} {t}" for n, t, _ in _LOG_PROPERTIES]
        lines.append(f"{len(runs)} runs")
        for r in runs:
            lines.append("".join(f"{_log_value(r.get(k))}; " for _, _, k in _LOG_PROPERTIES))
        lines.append(".")
    Path(path).write_text("\n".join(lines) + "\n")
