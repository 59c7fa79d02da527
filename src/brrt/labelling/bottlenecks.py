"""Expert bottleneck labels: the lowest-clearance points of an expert RRT*'s first feasible path.

The paper labels each training problem with the three points of least clearance on the path a 10 % goal-biased
RRT* finds first. Here:

* :func:`clearance_profile` samples a path every ``spacing`` metres and returns the samples, their arc length
  from the start and their clearance (``checker.clearances``: distance from the tool-sphere centre to the
  nearest obstacle surface minus the tool radius).
* :func:`select_bottlenecks` picks ``k`` distinct low-clearance samples, ordered from start to goal.
* :func:`label_problem` runs the expert (``GoalBiasedSampler`` with ``p_goal``, the exact scene geometry through
  :class:`~brrt.planning.collision.SceneChecker`, the tool sphere, stop at the first path) and labels its path.

Selection policy (:func:`select_bottlenecks`), in three passes that all respect the separation rule
(``|s_i - s_j| >= min_separation`` in arc length between any two chosen samples):

1. *Local minima* of the clearance profile (interior samples; a plateau counts once, at its middle), lowest
   first, greedily: take the lowest, drop candidates within ``min_separation`` of a chosen one, repeat. A path
   through two holes gives one point per hole, not three samples of the deepest dip.
2. If fewer than ``k`` minima survive, the *next-lowest samples* of the profile that lie at least
   ``min_separation`` from both path ends (a label at the start or goal would repeat the network's inputs),
   still greedily under the separation rule.
3. If the path is too short for ``k`` separated samples, the remaining points are *spread evenly*: each is the
   sample farthest in arc length from the points chosen so far and from both path ends (the middle of the largest
   gap; ties to the lower clearance), so separation is then as large as the path allows.

Several runs (``runs > 1``): each run has its own generator (``rng.spawn``); the label is the *medoid* run's
triple, the solved run whose ordered bottleneck triple has the least summed distance (mean of the ``k`` matched
point distances, matched by their start-to-goal order) to the other solved runs' triples (ties: the shorter path,
then the earlier run). A medoid is an actual run's labels, so every point lies on a feasible path (an average of
matched points could fall inside an obstacle), and it ignores an outlier run that went round another way.
With ``consensus="cluster"`` (:func:`consensus_labels`) the labels are instead the ``k`` points that the most
runs agree on: every solved run's ``k`` bottlenecks are pooled, a point's support is the number of runs with a
bottleneck within ``consensus_radius`` of it, and the best-supported points (each the most central of its
cluster, an actual path sample) are taken greedily, distinct, ordered start to goal by their median path
fraction. A scene's real bottleneck is on every run's path; a minimum one random path happened to graze is not,
so the cluster labels keep the former and drop the latter. ``LabelResult.runs`` keeps every solved run's
bottlenecks (``runs > 1``), so the other consensus can be recomputed from the stage's cache.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from typing import Any, Mapping, Sequence

import numpy as np

from brrt.errors import BrrtInputError, SettingsError
from brrt.geometry.scene import Scene
from brrt.planning.collision import CollisionChecker, SceneChecker
from brrt.planning.problem import Domain, PlanningProblem, as_point
from brrt.planning.rrt_star import densify, solve
from brrt.planning.samplers import GoalBiasedSampler
from brrt.planning.settings import RRTStarSettings

__all__ = [
    "ExpertSettings",
    "LabelResult",
    "clearance_profile",
    "label_problem",
    "local_minima",
    "consensus_labels",
    "combine_runs",
    "medoid_run",
    "select_bottleneck_indices",
    "select_bottlenecks",
]

CONSENSUS = ("medoid", "cluster")
_PLATEAU_TOL = 1e-12
_SEP_TOL = 1e-9  # arc lengths are sums of float steps: 0.1 m apart may come out as 0.0999999999


# ----------------------------------------------------------------------------------------- clearance profile
def clearance_profile(
    path: Any, checker: CollisionChecker, spacing: float = 0.005
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(points (K, 3), s (K,), clearance (K,))`` of ``path`` (M, 3) sampled at most ``spacing`` m apart.

    Every waypoint is a sample; ``s`` is the arc length from the first waypoint.
    """
    p = np.asarray(path, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) == 0:
        raise BrrtInputError(f"clearance_profile path: expected a non-empty (M, 3) array, got shape {p.shape}")
    if not np.all(np.isfinite(p)):
        raise BrrtInputError("clearance_profile path: non-finite waypoint")
    if not (math.isfinite(spacing) and spacing > 0):
        raise BrrtInputError(f"clearance_profile spacing: must be positive, got {spacing!r}")
    pts = densify(p, float(spacing))
    s = np.zeros(len(pts))
    if len(pts) > 1:
        s[1:] = np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))
    return pts, s, np.asarray(checker.clearances(pts), dtype=np.float64)


# ----------------------------------------------------------------------------------------- selection
def local_minima(clearance: Any) -> np.ndarray:
    """Indices of the interior local minima of a 1-D profile (a flat run counts once, at its middle index).

    A run of equal values (within 1e-12) is a minimum when the runs on both sides are higher; the first and last
    runs (the path's ends) are never minima here.
    """
    c = np.asarray(clearance, dtype=np.float64)
    if len(c) < 3:
        return np.zeros(0, dtype=np.int64)
    # runs of (nearly) equal consecutive values
    brk = np.flatnonzero(np.abs(np.diff(c)) > _PLATEAU_TOL) + 1
    starts = np.concatenate([[0], brk])
    ends = np.concatenate([brk, [len(c)]])  # exclusive
    vals = c[starts]
    out = []
    for r in range(1, len(starts) - 1):
        if vals[r] < vals[r - 1] and vals[r] < vals[r + 1]:
            out.append((starts[r] + ends[r] - 1) // 2)
    return np.asarray(out, dtype=np.int64)


def _greedy(order: np.ndarray, s: np.ndarray, chosen: list[int], k: int, min_sep: float) -> None:
    for i in order.tolist():
        if len(chosen) >= k:
            return
        if all(abs(s[i] - s[j]) >= min_sep - _SEP_TOL for j in chosen):
            chosen.append(i)


def select_bottleneck_indices(s: Any, clearance: Any, k: int = 3, min_separation: float = 0.1) -> np.ndarray:
    """Indices (k,) into the profile of the selected bottlenecks, increasing (start to goal).

    See the module docstring for the three passes (local minima, next-lowest samples, even spread).
    """
    s = np.asarray(s, dtype=np.float64)
    c = np.asarray(clearance, dtype=np.float64)
    if s.ndim != 1 or c.shape != s.shape or len(s) == 0:
        raise BrrtInputError("select_bottlenecks: s and clearance must be equal-length 1-D arrays, "
                             f"got {s.shape}, {c.shape}")
    if np.any(np.isnan(c)):
        raise BrrtInputError("select_bottlenecks: NaN clearance")
    k = int(k)
    if k < 1:
        raise BrrtInputError(f"select_bottlenecks k: must be >= 1, got {k}")
    min_sep = float(min_separation)
    if not (math.isfinite(min_sep) and min_sep >= 0):
        raise BrrtInputError(f"select_bottlenecks min_separation: must be a finite number >= 0, got {min_separation!r}")
    idx = np.arange(len(c))
    chosen: list[int] = []
    # 1. local minima, lowest first (stable: ties go to the earlier sample)
    mins = local_minima(c)
    _greedy(mins[np.argsort(c[mins], kind="stable")], s, chosen, k, min_sep)
    # 2. the next-lowest samples, away from the path's ends (the start and goal are the network's inputs already)
    if len(chosen) < k:
        order = idx[np.argsort(c, kind="stable")]
        inner = (s[order] - s[0] >= min_sep - _SEP_TOL) & (s[-1] - s[order] >= min_sep - _SEP_TOL)
        _greedy(order[inner], s, chosen, k, min_sep)
    # 3. even spread: the sample farthest (in arc length) from the chosen ones and from both ends
    while len(chosen) < k:
        ref = np.array([s[0], s[-1], *[s[j] for j in chosen]])
        gap = np.min(np.abs(s[:, None] - ref[None, :]), axis=1)
        if chosen:
            gap[np.asarray(chosen)] = -1.0  # never the same sample twice while others remain
        best = np.flatnonzero(gap >= gap.max() - 1e-12)
        i = int(best[np.argmin(c[best])])  # tie: the lower clearance (then the earlier sample)
        chosen.append(i)
    return np.sort(np.asarray(chosen, dtype=np.int64))


def select_bottlenecks(
    points: Any, s: Any, clearance: Any, k: int = 3, min_separation: float = 0.1
) -> np.ndarray:
    """The ``k`` bottleneck points (k, 3) of a clearance profile, ordered from start to goal.

    ``points``, ``s`` and ``clearance`` are :func:`clearance_profile`'s outputs. Chosen points are at least
    ``min_separation`` apart in arc length whenever the path is long enough (see the module docstring).
    """
    P = np.asarray(points, dtype=np.float64)
    if P.ndim != 2 or P.shape[1] != 3 or len(P) != len(np.asarray(s)):
        raise BrrtInputError(f"select_bottlenecks points: expected ({len(np.asarray(s))}, 3), got shape {P.shape}")
    return P[select_bottleneck_indices(s, clearance, k, min_separation)].copy()


# ----------------------------------------------------------------------------------------- the expert
@dataclass(frozen=True)
class ExpertSettings:
    """The expert labeller: RRT* budget, goal bias, and the label selection.

    step, max_iterations, time_limit_s: the planner's (:class:`~brrt.planning.settings.RRTStarSettings`; the
    search stops at the first feasible path, k_nearest is the planner default).
    p_goal:            goal bias of the expert's sampler (the paper: 0.1).
    n_labels:          bottleneck points per problem (the paper: 3).
    min_separation:    least arc-length distance (m) between two labels of one path.
    clearance_spacing: sampling (m) of the path for its clearance profile.
    """

    step: float = 0.05
    max_iterations: int = 20000
    time_limit_s: float = 10.0
    p_goal: float = 0.1
    n_labels: int = 3
    min_separation: float = 0.1
    clearance_spacing: float = 0.005

    def __post_init__(self) -> None:
        self.planner()  # validates step / max_iterations / time_limit_s
        if not 0.0 <= float(self.p_goal) <= 1.0:
            raise SettingsError("ExpertSettings", "p_goal", f"must be in [0, 1], got {self.p_goal!r}")
        if int(self.n_labels) < 1:
            raise SettingsError("ExpertSettings", "n_labels", f"must be >= 1, got {self.n_labels!r}")
        if not (math.isfinite(self.min_separation) and self.min_separation >= 0):
            raise SettingsError("ExpertSettings", "min_separation", f"must be >= 0, got {self.min_separation!r}")
        if not (math.isfinite(self.clearance_spacing) and self.clearance_spacing > 0):
            raise SettingsError(
                "ExpertSettings", "clearance_spacing", f"must be positive, got {self.clearance_spacing!r}"
            )

    def planner(self) -> RRTStarSettings:
        return RRTStarSettings(
            step=self.step, max_iterations=self.max_iterations, time_limit_s=self.time_limit_s, stop_at_first=True
        )

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass
class LabelResult:
    """Outcome of :func:`label_problem`. ``labels`` (k, 3) and ``label_clearance`` (k,) are empty on failure.

    Scalar statistics (``path_length``, ``tree_size``, ``iterations``, ``planning_time_s``, ``min_clearance``,
    ``path``) are the chosen run's; ``total_time_s`` covers all runs (planning and clearance profiles).
    """

    success: bool
    labels: np.ndarray
    label_clearance: np.ndarray
    label_s: np.ndarray
    path: np.ndarray
    path_length: float
    tree_size: int
    iterations: int
    planning_time_s: float
    min_clearance: float
    total_time_s: float
    n_runs: int
    n_solved: int
    chosen_run: int
    message: str
    runs: list[dict[str, Any]] = dataclasses.field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON types; non-finite floats as ``None``."""

        def f(x: float) -> float | None:
            return float(x) if math.isfinite(float(x)) else None

        return {
            "success": bool(self.success),
            "labels": np.asarray(self.labels, dtype=float).tolist(),
            "label_clearance": [f(v) for v in np.asarray(self.label_clearance, dtype=float)],
            "label_s": [f(v) for v in np.asarray(self.label_s, dtype=float)],
            "path": np.asarray(self.path, dtype=float).tolist(),
            "path_length": f(self.path_length),
            "tree_size": int(self.tree_size),
            "iterations": int(self.iterations),
            "planning_time_s": f(self.planning_time_s),
            "min_clearance": f(self.min_clearance),
            "total_time_s": f(self.total_time_s),
            "n_runs": int(self.n_runs),
            "n_solved": int(self.n_solved),
            "chosen_run": int(self.chosen_run),
            "message": str(self.message),
            "runs": [_run_record(r) for r in self.runs],
        }

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> "LabelResult":
        def f(x: Any) -> float:
            return float("nan") if x is None else float(x)

        return cls(
            success=bool(d["success"]),
            labels=np.asarray(d["labels"], dtype=float).reshape(-1, 3),
            label_clearance=np.asarray([f(v) for v in d["label_clearance"]], dtype=float),
            label_s=np.asarray([f(v) for v in d["label_s"]], dtype=float),
            path=np.asarray(d["path"], dtype=float).reshape(-1, 3),
            path_length=f(d["path_length"]),
            tree_size=int(d["tree_size"]),
            iterations=int(d["iterations"]),
            planning_time_s=f(d["planning_time_s"]),
            min_clearance=f(d["min_clearance"]),
            total_time_s=f(d["total_time_s"]),
            n_runs=int(d["n_runs"]),
            n_solved=int(d["n_solved"]),
            chosen_run=int(d["chosen_run"]),
            message=str(d["message"]),
            runs=[dict(r) for r in d.get("runs", [])],
        )


def _run_record(r: Mapping[str, Any]) -> dict[str, Any]:
    return {"run": int(r["run"]), "labels": np.asarray(r["labels"], dtype=float).tolist(),
            "clearance": np.asarray(r["clearance"], dtype=float).tolist(),
            "s": np.asarray(r["s"], dtype=float).tolist(), "path_length": float(r["path_length"])}  # fmt: skip


def medoid_run(triples: list[np.ndarray], lengths: list[float]) -> int:
    """Index of the medoid of ``triples`` (each (k, 3), matched by order); ties: shorter path, earlier run."""
    n = len(triples)
    if n == 0:
        raise BrrtInputError("medoid_run: no triples")
    T = np.stack([np.asarray(t, dtype=float) for t in triples])  # (n, k, 3)
    D = np.linalg.norm(T[:, None] - T[None, :], axis=-1).mean(axis=-1)  # (n, n)
    cost = D.sum(axis=1)
    keys = sorted(range(n), key=lambda i: (round(float(cost[i]), 12), float(lengths[i]), i))
    return keys[0]


def consensus_labels(
    candidates: list[np.ndarray],
    fractions: list[np.ndarray],
    clearances: list[np.ndarray],
    k: int = 3,
    radius: float = 0.05,
    min_separation: float = 0.1,
) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` best-supported bottlenecks of several runs: ``(indices (k, 2) [run, candidate], order)``.

    ``candidates[r]`` (m_r, 3) are run ``r``'s bottleneck points (its :func:`select_bottleneck_indices` picks),
    ``fractions[r]`` their arc length over the path length, ``clearances[r]`` their clearance. The *support* of a
    candidate is the number of distinct runs with a candidate within ``radius`` of it. Greedily: take the
    candidate of highest support (ties: the smallest summed distance to its supporting neighbours, i.e. the most
    central one, then the lower clearance, then the earlier run), consume every candidate within ``radius`` of
    it, recount, repeat; a candidate closer than ``min_separation`` (Euclidean) to a chosen one is never taken
    while another remains. Every label is an actual path sample (feasible); they are returned ordered from start
    to goal by the median path fraction of the candidates each one consumed.
    """
    k = int(k)
    pts = [np.asarray(c, dtype=np.float64).reshape(-1, 3) for c in candidates]
    if not pts or sum(len(c) for c in pts) < k:
        raise BrrtInputError(f"consensus_labels: {sum(len(c) for c in pts)} candidate(s) for {k} labels")
    X = np.concatenate(pts)
    run = np.concatenate([np.full(len(c), r) for r, c in enumerate(pts)])
    loc = np.concatenate([np.arange(len(c)) for c in pts])
    f = np.concatenate([np.asarray(v, dtype=np.float64).reshape(-1) for v in fractions])
    cl = np.concatenate([np.asarray(v, dtype=np.float64).reshape(-1) for v in clearances])
    if not (len(f) == len(cl) == len(X)):
        raise BrrtInputError("consensus_labels: candidates, fractions and clearances differ in length")
    D = np.linalg.norm(X[:, None] - X[None, :], axis=-1)
    near = D <= float(radius)
    alive = np.ones(len(X), dtype=bool)
    chosen: list[int] = []
    order_key: list[float] = []
    for strict in (True, False):
        while len(chosen) < k:
            ok = alive.copy()
            if strict and chosen:
                ok &= np.min(D[:, chosen], axis=1) >= float(min_separation) - _SEP_TOL
            if chosen:
                ok[chosen] = False
            cand = np.flatnonzero(ok)
            if len(cand) == 0:
                break
            nb = near[np.ix_(cand, np.flatnonzero(alive))]
            alive_runs = run[alive]
            support = np.array([len(np.unique(alive_runs[row])) for row in nb])
            spread = np.array([D[i, np.flatnonzero(alive)][row].sum() for i, row in zip(cand, nb)])
            best = sorted(range(len(cand)),
                          key=lambda j: (-support[j], round(float(spread[j]), 12), cl[cand[j]], cand[j]))[0]
            i = int(cand[best])
            members = np.flatnonzero(alive & near[i])
            chosen.append(i)
            order_key.append(float(np.median(f[members])) if len(members) else float(f[i]))
            alive[members] = False
            alive[i] = False
    if len(chosen) < k:  # only when the candidates hold fewer than k distinct points
        rest = [i for i in range(len(X)) if i not in chosen]
        for i in rest[: k - len(chosen)]:
            chosen.append(i)
            order_key.append(float(f[i]))
    srt = np.argsort(np.asarray(order_key), kind="stable")
    sel = np.asarray(chosen)[srt]
    return np.stack([run[sel], loc[sel]], axis=1), np.asarray(order_key)[srt]


def combine_runs(runs: Sequence[Mapping[str, Any]], consensus: str, k: int, *, radius: float,
                 min_separation: float) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
    """One problem's labels from its solved runs (``label_problem``'s last step; the label-noise benchmark's too).

    ``runs``: dicts with ``labels`` (k, 3), ``clearance`` (k,), ``s`` (k,) arc lengths along the path and
    ``path_length`` (m). Returns ``(medoid run index, labels (k, 3), clearances (k,), arc lengths (k,))``: the
    medoid run's labels (:func:`medoid_run`), or with ``consensus`` "cluster" and several runs the best-supported
    points (:func:`consensus_labels`, arc lengths at the median path length).
    """
    if not runs:
        raise BrrtInputError("combine_runs: no solved runs")
    if consensus not in CONSENSUS:
        raise BrrtInputError(f"combine_runs consensus: one of {', '.join(CONSENSUS)}, got {consensus!r}")
    L = [np.asarray(r["labels"], dtype=float) for r in runs]
    lengths = [float(r["path_length"]) for r in runs]
    m = medoid_run(L, lengths)
    labels, clear, s = L[m], np.asarray(runs[m]["clearance"], dtype=float), np.asarray(runs[m]["s"], dtype=float)
    if consensus == "cluster" and len(runs) > 1:
        idx, frac = consensus_labels(
            L, [np.asarray(r["s"], dtype=float) / max(n, 1e-12) for r, n in zip(runs, lengths)],
            [np.asarray(r["clearance"], dtype=float) for r in runs], k, radius=radius, min_separation=min_separation,
        )  # fmt: skip
        labels = np.stack([L[a][b] for a, b in idx])
        clear = np.array([float(np.asarray(runs[a]["clearance"])[b]) for a, b in idx])
        s = np.asarray(frac, dtype=float) * float(np.median(lengths))
    return m, labels, clear, s


def label_problem(
    problem: Any,
    scene: Scene,
    domain: Domain,
    tool_radius: float,
    settings: ExpertSettings,
    rng: np.random.Generator,
    runs: int = 1,
    consensus: str = "medoid",
    consensus_radius: float = 0.05,
) -> LabelResult:
    """Label one problem: run the expert RRT* ``runs`` times and label its first path's bottlenecks.

    ``problem`` is anything with ``start`` and ``goal`` (a :class:`~brrt.scenes.problems.Problem`, a
    :class:`~brrt.planning.problem.PlanningProblem`, a mapping with those keys). ``domain`` is the planner's
    sampling domain (the reach map in the pipeline; a :class:`~brrt.planning.problem.BoxDomain` in tests).
    Deterministic given ``rng``, unless the wall-clock ``time_limit_s`` cuts a search short.
    """
    t0 = time.perf_counter()
    get = problem.get if isinstance(problem, Mapping) else (lambda key: getattr(problem, key))
    start = as_point(get("start"), "label problem start")
    goal = as_point(get("goal"), "label problem goal")
    runs = int(runs)
    if runs < 1:
        raise BrrtInputError(f"label_problem runs: must be >= 1, got {runs}")
    if consensus not in CONSENSUS:
        raise BrrtInputError(f"label_problem consensus: one of {', '.join(CONSENSUS)}, got {consensus!r}")
    pp = PlanningProblem(start, goal, domain)
    checker = SceneChecker(scene, tool_radius)
    planner = settings.planner()
    solved: list[dict[str, Any]] = []
    messages: list[str] = []
    for r, run_rng in enumerate(rng.spawn(runs)):
        sampler = GoalBiasedSampler(domain, goal, p_goal=settings.p_goal)
        res = solve(pp, checker, sampler, planner, run_rng, clearance_spacing=settings.clearance_spacing)
        messages.append(res.message)
        if not res.solved:
            continue
        pts, s, c = clearance_profile(res.waypoints, checker, settings.clearance_spacing)
        sel = select_bottleneck_indices(s, c, settings.n_labels, settings.min_separation)
        solved.append(
            {"run": r, "res": res, "labels": pts[sel], "clearance": c[sel], "s": s[sel], "s_end": float(s[-1]),
             "min_clearance": float(c.min())}
        )
    total = time.perf_counter() - t0
    if not solved:
        k = settings.n_labels
        last = messages[-1] if messages else ""
        return LabelResult(
            success=False, labels=np.zeros((0, 3)), label_clearance=np.zeros(0), label_s=np.zeros(0),
            path=np.zeros((0, 3)), path_length=float("inf"), tree_size=0, iterations=0,
            planning_time_s=float("nan"), min_clearance=float("nan"), total_time_s=total, n_runs=runs, n_solved=0,
            chosen_run=-1, message=f"no path in {runs} run(s) ({last}; {k} labels wanted)",
        )  # fmt: skip
    kept = [{"run": d["run"], "labels": d["labels"], "clearance": d["clearance"], "s": d["s"],
             "path_length": d["s_end"]} for d in solved]  # fmt: skip
    m, labels, clear, lab_s = combine_runs(kept, consensus, settings.n_labels, radius=consensus_radius,
                                           min_separation=settings.min_separation)  # fmt: skip
    best = solved[m]
    res = best["res"]
    return LabelResult(
        success=True,
        labels=np.asarray(labels, dtype=float),
        label_clearance=np.asarray(clear, dtype=float),
        label_s=np.asarray(lab_s, dtype=float),
        path=np.asarray(res.waypoints, dtype=float),
        path_length=float(res.path_length),
        tree_size=int(res.tree_size),
        iterations=int(res.iterations),
        planning_time_s=float(res.planning_time_s),
        min_clearance=float(best["min_clearance"]),
        total_time_s=total,
        n_runs=runs,
        n_solved=len(solved),
        chosen_run=int(best["run"]),
        message="solved",
        runs=kept if runs > 1 else [],
    )



# ----------------------------------------------------------------------------------------- one pipeline job
def problem_rng(seed: int, problem_id: str) -> np.random.Generator:
    """The generator of one problem, from ``(seed, problem id)`` only: independent of workers and order."""
    import hashlib

    words = np.frombuffer(hashlib.sha256(str(problem_id).encode("utf-8")).digest()[:16], dtype="<u4")
    return np.random.default_rng([int(seed), *(int(w) for w in words)])


def workspace_box_domain(scene: Scene, start: Any, goal: Any) -> Any:
    """A :class:`BoxDomain` from the scene metadata's ``workspace`` box, grown to hold the ``start_region`` and
    ``goal_region`` boxes and the start and goal (start regions can lie outside the workspace box, e.g. inside
    an arc of people close to the base). A stand-in for the reach map; ``BrrtInputError`` without ``workspace``."""
    from brrt.planning.problem import BoxDomain

    md = scene.metadata or {}
    ws = md.get("workspace")
    if ws is None:
        raise BrrtInputError(f"scene {scene.name!r}: metadata has no 'workspace' box (needed by domain=workspace_box)")
    boxes = [ws] + [md[k] for k in ("start_region", "goal_region") if md.get(k) is not None]
    pts = np.concatenate([np.asarray(b, dtype=np.float64).reshape(2, 3) for b in boxes] + [np.stack([start, goal])])
    return BoxDomain(pts.min(axis=0), pts.max(axis=0))


_JOB_CACHE: dict[str, Any] = {}  # per worker process: loaded scenes and reach maps


def _cached(key: str, make: Any) -> Any:
    if key not in _JOB_CACHE:
        if len(_JOB_CACHE) > 64:
            _JOB_CACHE.clear()
        _JOB_CACHE[key] = make()
    return _JOB_CACHE[key]


def label_job(job: Mapping[str, Any]) -> dict[str, Any]:
    """Label one problem of the pipeline (picklable; runs in a worker process). Returns plain JSON types.

    ``job``: ``problem`` (``id``, ``start``, ``goal``, ...), ``scene_path`` (a brrt scene file), ``domain``
    (``["workspace_box"]`` or ``["reach_map", path]``), ``tool_radius``, ``settings`` (:class:`ExpertSettings`
    as a dict), ``runs``, ``seed``. The result is :meth:`LabelResult.to_dict` plus ``passage_distance``: the
    least distance from a label to one of the scene's known passage points (``None`` where it lists none).
    """
    from brrt.geometry.scene_io import load_scene

    prob = job["problem"]
    scene = _cached("scene:" + str(job["scene_path"]), lambda: load_scene(job["scene_path"]))
    start, goal = as_point(prob["start"], "problem start"), as_point(prob["goal"], "problem goal")
    kind = job["domain"][0]
    if kind == "workspace_box":
        domain = workspace_box_domain(scene, start, goal)
    elif kind == "reach_map":
        from brrt.reachability.reach_map import load_reach_map

        path = str(job["domain"][1])
        domain = _cached("reach:" + path, lambda: load_reach_map(path))
    else:
        raise BrrtInputError(f"label job: unknown domain kind {kind!r} (reach_map | workspace_box)")
    settings = ExpertSettings(**job["settings"])
    rng = problem_rng(int(job["seed"]), str(prob["id"]))
    try:
        res = label_problem(prob, scene, domain, float(job["tool_radius"]), settings, rng, runs=int(job["runs"]),
                            consensus=str(job.get("consensus", "medoid")),
                            consensus_radius=float(job.get("consensus_radius", 0.05)))  # fmt: skip
    except BrrtInputError as exc:  # e.g. start or goal outside the domain: a recorded failure, not a crash
        res = LabelResult(
            success=False, labels=np.zeros((0, 3)), label_clearance=np.zeros(0), label_s=np.zeros(0),
            path=np.zeros((0, 3)), path_length=float("inf"), tree_size=0, iterations=0,
            planning_time_s=float("nan"), min_clearance=float("nan"), total_time_s=0.0, n_runs=int(job["runs"]),
            n_solved=0, chosen_run=-1, message=f"invalid problem: {exc}",
        )  # fmt: skip
    out = res.to_dict()
    passages = np.asarray((scene.metadata or {}).get("passages") or [], dtype=np.float64).reshape(-1, 3)
    if res.success and len(passages):
        d = np.linalg.norm(res.labels[:, None, :] - passages[None, :, :], axis=-1)
        out["passage_distance"] = float(d.min())
    else:
        out["passage_distance"] = None
    return out
