"""The one RRT* core: a pure ``solve`` with the problem, checker, sampler, settings and generator passed in.

RRT* and b-RRT* are the same loop with different samplers (``GoalBiasedSampler`` vs ``BottleneckSampler``).

Per iteration: draw a sample (in blocks, see :mod:`brrt.planning.samplers`), find the nearest vertex (vectorised,
:class:`~brrt.planning.nearest.NearestIndex`), steer toward the sample by at most ``step``, and keep the new point
only if the nearest vertex's edge to it is free. Among the ``k`` nearest vertices of the new point, choose the
cheapest parent, checking edges lazily in cost order (only candidates cheaper than the nearest vertex), then
rewire neighbours that become cheaper through the new vertex, checking only those edges (known results are
reused: edges are symmetric). Every check is the checker's exact swept-sphere test. A rewired vertex's
descendants get the cost change through per-vertex children lists. A new vertex within ``goal_radius`` of the
goal tries a direct free edge to the exact goal. The search stops at the first path (default), or keeps
optimising for ``extra_time_s``, or runs to the iteration/time budget (``stop_at_first=False``).

The loop runs compiled (:mod:`brrt.planning._rrtcore`, built by ``make install``): the tree, the nearest-neighbour
scans (exact squared distances, ties to the lowest index) and the cost propagation are C, and it calls back into
Python only for the sample blocks, the checker's ``segment_free`` (a :class:`SceneChecker` hands over its compiled
narrow phase instead, so only fcl's leftovers come back to Python) and a non-convex domain's point test (a reach
map's voxel table is read in C). :func:`_solve_python` is the same loop in
plain Python, kept as the reference the tests compare the compiled one against (same seed: the same tree).
"""

from __future__ import annotations

import gc
import math
import numbers
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from brrt.errors import BrrtTypeError
from brrt.planning.collision import CollisionChecker, _rrtcore
from brrt.planning.nearest import NearestIndex
from brrt.planning.problem import PlanningProblem
from brrt.planning.samplers import Sampler
from brrt.planning.settings import RRTStarSettings

_SAMPLE_BLOCK = 256  # also the C loop's block size
_TINY = 1e-12
_REASONS = ("iteration budget exhausted", "time limit reached", "solved")


@dataclass
class PlanResult:
    """Outcome of one :func:`solve` call.

    ``tree_size`` and ``iterations_to_first`` are taken when the first path was found (the paper's metrics);
    ``final_tree_size``/``iterations`` at the end of the search. ``planning_time_s`` is the search's wall time
    (``time.perf_counter``), excluding the clearance evaluation of the returned path. ``tree_parents[i]`` is the
    parent index of vertex ``i`` (-1 for the root) and ``tree_positions[i]`` its position, for visualisation.
    """

    solved: bool
    waypoints: np.ndarray
    path_length: float
    tree_size: int
    iterations: int
    collision_checks: int
    planning_time_s: float
    min_clearance: float
    final_cost: float
    time_to_first_s: float
    iterations_to_first: int
    final_tree_size: int
    tree_parents: np.ndarray = field(repr=False)
    tree_positions: np.ndarray = field(repr=False)
    tree_costs: np.ndarray = field(repr=False)
    goal_index: int = -1
    message: str = ""

    def summary(self) -> dict[str, Any]:
        """Scalar metrics as plain Python values (for JSON reports)."""
        return {
            "solved": self.solved,
            "path_length": self.path_length,
            "tree_size": self.tree_size,
            "iterations": self.iterations,
            "iterations_to_first": self.iterations_to_first,
            "final_tree_size": self.final_tree_size,
            "collision_checks": self.collision_checks,
            "planning_time_s": self.planning_time_s,
            "time_to_first_s": self.time_to_first_s,
            "min_clearance": self.min_clearance,
            "final_cost": self.final_cost,
            "n_waypoints": int(len(self.waypoints)),
            "message": self.message,
        }


def path_length(path: np.ndarray) -> float:
    p = np.asarray(path, dtype=np.float64)
    if len(p) < 2:
        return 0.0
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum())


def densify(path: np.ndarray, spacing: float) -> np.ndarray:
    """Points along a polyline, at most ``spacing`` apart, including every vertex."""
    p = np.asarray(path, dtype=np.float64)
    if len(p) < 2:
        return p.copy()
    out = [p[:1]]
    for a, b in zip(p[:-1], p[1:]):
        n = max(1, int(math.ceil(float(np.linalg.norm(b - a)) / spacing)))
        t = (np.arange(1, n + 1) / n)[:, None]
        out.append(a + t * (b - a))
    return np.concatenate(out)


def path_min_clearance(path: np.ndarray, checker: CollisionChecker, spacing: float) -> float:
    """Smallest ``checker.clearance`` over the path sampled every ``spacing`` metres."""
    if len(path) == 0:
        return float("nan")
    return float(np.min(checker.clearances(densify(path, spacing))))


def solve(
    problem: PlanningProblem,
    checker: CollisionChecker,
    sampler: Sampler,
    settings: RRTStarSettings,
    rng: np.random.Generator,
    *,
    clearance_spacing: float | None = None,
) -> PlanResult:
    """Plan a tool-sphere path from ``problem.start`` to ``problem.goal`` with RRT* (deterministic given ``rng``).

    ``clearance_spacing`` (default ``min(step / 4, 0.01)``) is the sampling of the returned path for
    ``min_clearance``. A start or goal in collision is not an error here: the result is unsolved, with the
    message ``"start in collision"`` or ``"goal in collision"`` (:func:`brrt.planning.pipeline.plan_scene`, the
    usual entry point, raises :class:`BrrtInputError` for them instead).

    Python's cyclic garbage collector is paused for the search (the loop makes no reference cycles; reference
    counting still frees everything at once) and restored after: otherwise its collections, triggered by the
    loop's small allocations, scan every object of the calling process (a benchmark's or a pipeline stage's
    whole heap) and cost a large share of a short search.
    """
    if not isinstance(problem, PlanningProblem):
        raise BrrtTypeError(f"solve problem: expected a PlanningProblem(start, goal, domain), got "
                             f"{type(problem).__name__}")  # fmt: skip
    lacks = [m for m in ("point_free", "segment_free", "clearance", "clearances")
             if not callable(getattr(checker, m, None))]  # fmt: skip
    count = getattr(checker, "n_checks", None)
    if lacks or isinstance(count, bool) or not isinstance(count, numbers.Integral):
        raise BrrtTypeError(f"solve checker: expected a collision checker (SceneChecker, OctreeChecker: point_free, "
                             f"segment_free, clearance(s) and an n_checks count), got {type(checker).__name__} "
                             + (f"without {', '.join(lacks)}" if lacks else "without an integer n_checks"))  # fmt: skip
    if not callable(getattr(sampler, "sample_n", None)):
        raise BrrtTypeError(f"solve sampler: expected a sampler (UniformSampler, GoalBiasedSampler, "
                             f"BottleneckSampler: sample_n(rng, n)), got {type(sampler).__name__}")  # fmt: skip
    if not isinstance(settings, RRTStarSettings):
        raise BrrtTypeError(f"solve settings: expected RRTStarSettings (RRTStarSettings.from_dict(...) for a "
                             f"mapping), got {type(settings).__name__}")  # fmt: skip
    if not isinstance(rng, np.random.Generator):
        raise BrrtTypeError(f"solve rng: expected a numpy Generator (np.random.default_rng(seed)), got "
                             f"{type(rng).__name__}")  # fmt: skip
    return _gc_paused(problem, checker, sampler, settings, rng, clearance_spacing, compiled=True)


def _gc_paused(*args: Any, compiled: bool) -> PlanResult:
    gc_was_enabled = gc.isenabled()
    gc.disable()
    try:
        return _solve(*args, compiled=compiled)
    finally:
        if gc_was_enabled:
            gc.enable()


def _solve(
    problem: PlanningProblem,
    checker: CollisionChecker,
    sampler: Sampler,
    settings: RRTStarSettings,
    rng: np.random.Generator,
    clearance_spacing: float | None,
    *,
    compiled: bool = True,
) -> PlanResult:
    """The search; ``compiled=False`` runs :func:`_solve_python`'s plain-Python loop instead of the C one."""
    t0 = time.perf_counter()
    checks0 = checker.n_checks
    start = np.array(problem.start, dtype=np.float64)
    goal = np.array(problem.goal, dtype=np.float64)
    gx, gy, gz = (float(v) for v in goal)
    step = float(settings.step)
    k = int(settings.k_nearest)
    goal_radius = float(settings.goal_radius)
    max_it = int(settings.max_iterations)
    do_rewire = bool(settings.rewire)
    contains = getattr(problem.domain, "contains", None)
    if getattr(problem.domain, "convex", False):
        contains = None  # steering between two points of a convex domain cannot leave it
    inside: Any = None  # inside(x, y, z) -> bool for a steered point; None: every point is inside
    if callable(getattr(problem.domain, "contains_point", None)) and contains is not None:
        inside = problem.domain.contains_point  # a domain's scalar fast path (the reach map has one)
    elif contains is not None:
        inside = lambda x, y, z: bool(contains(np.array([[x, y, z]]))[0])  # noqa: E731

    index = NearestIndex(max_it + 2)
    PT: list[tuple[float, float, float]] = []  # the same positions as plain floats (no small numpy arrays)
    parent: list[int] = []
    cost: list[float] = []
    children: list[list[int]] = []

    def add_vertex(x: Any, par: int, c: float) -> int:
        i = index.add(x)
        PT.append((float(x[0]), float(x[1]), float(x[2])))
        parent.append(par)
        cost.append(c)
        children.append([])
        if par >= 0:
            children[par].append(i)
        return i

    def reparent(m: int, new_par: int, new_cost: float) -> None:
        children[parent[m]].remove(m)
        parent[m] = new_par
        children[new_par].append(m)
        delta = new_cost - cost[m]
        cost[m] = new_cost
        stack = list(children[m])
        while stack:
            q = stack.pop()
            cost[q] += delta
            stack.extend(children[q])

    def finish(goal_idx: int, it: int, message: str, first: tuple[float, int, int] | None,
               tree: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None) -> PlanResult:
        """The result; ``tree`` = ``(points, parents, costs)`` from the compiled loop (else this loop's lists)."""
        t_end = time.perf_counter()
        if tree is None:
            n = index.n
            pts = index.points[:n].copy()
            par = np.array(parent, dtype=np.int64)
            cst = np.array(cost, dtype=np.float64)
        else:
            pts, par, cst = tree
            n = len(pts)
        if goal_idx >= 0:
            chain = [goal_idx]
            while par[chain[-1]] >= 0:
                chain.append(int(par[chain[-1]]))
            wp = pts[np.array(chain[::-1])].copy()
            wp[-1] = goal
            final_cost = float(cst[goal_idx])
        else:
            wp = np.zeros((0, 3))
            final_cost = float("inf")
        spacing = clearance_spacing if clearance_spacing is not None else min(step / 4.0, 0.01)
        min_clear = path_min_clearance(wp, checker, spacing) if len(wp) else float("nan")
        t_first, tree_first, it_first = first if first is not None else (float("nan"), n, it)
        return PlanResult(
            solved=goal_idx >= 0,
            waypoints=wp,
            path_length=path_length(wp) if len(wp) else float("inf"),
            tree_size=int(tree_first),
            iterations=int(it),
            collision_checks=int(checker.n_checks - checks0),
            planning_time_s=t_end - t0,
            min_clearance=min_clear,
            final_cost=final_cost,
            time_to_first_s=t_first,
            iterations_to_first=int(it_first),
            final_tree_size=int(n),
            tree_parents=par,
            tree_positions=pts,
            tree_costs=cst,
            goal_index=goal_idx,
            message=message,
        )

    if not checker.point_free(start):
        add_vertex(start, -1, 0.0)
        return finish(-1, 0, "start in collision", None)
    if not checker.point_free(goal):
        add_vertex(start, -1, 0.0)
        return finish(-1, 0, "goal in collision", None)
    add_vertex(start, -1, 0.0)
    goal_idx = -1
    first: tuple[float, int, int] | None = None
    d0 = float(np.linalg.norm(goal - start))
    if d0 <= _TINY:
        goal_idx = 0
        first = (time.perf_counter() - t0, 1, 0)
        return finish(goal_idx, 0, "start equals goal", first)
    if d0 <= goal_radius and checker.segment_free(start, goal):
        goal_idx = add_vertex(goal, 0, d0)
        first = (time.perf_counter() - t0, 2, 0)
        if settings.stop_at_first and settings.extra_time_s <= 0.0:
            return finish(goal_idx, 0, "solved", first)

    deadline = t0 + float(settings.time_limit_s)
    if first is not None and settings.extra_time_s > 0.0:
        deadline = min(deadline, t0 + first[0] + settings.extra_time_s)
    if compiled:
        inside_fn = grid = None
        if contains is not None:
            lookup = getattr(problem.domain, "voxel_lookup", None)  # a reach map: the C loop reads its voxels
            if isinstance(lookup, tuple) and len(lookup) == 8:
                grid = lookup
            else:
                inside_fn = inside

        def sample_block(m: int) -> np.ndarray:
            block = np.ascontiguousarray(sampler.sample_n(rng, m), dtype=np.float64)
            if block.shape != (m, 3):
                raise ValueError(f"sampler.sample_n(rng, {m}) returned shape {block.shape}, expected ({m}, 3)")
            return block

        native = getattr(checker, "native_narrow_phase", None)
        prims, fallback = (native() if callable(native) else None) or (None, None)
        out = _rrtcore.search(
            (float(start[0]), float(start[1]), float(start[2])), (gx, gy, gz), step, k, goal_radius, max_it,
            do_rewire, bool(settings.stop_at_first), float(settings.extra_time_s), t0, deadline, first is not None,
            first[0] if first is not None else float("nan"), sample_block, checker.segment_free, inside_fn, grid,
            prims, fallback,
        )
        checker.n_checks += int(out["n_checks"])  # the checks the loop made natively, in the checker's counters
        if prims is not None:
            checker.n_narrow += int(out["n_narrow"])
        n = int(out["n"])
        tree = (np.frombuffer(out["points"], dtype=np.float64).reshape(n, 3).copy(),
                np.frombuffer(out["parents"], dtype=np.int64).copy(),
                np.frombuffer(out["costs"], dtype=np.float64).copy())
        goal_idx = int(out["goal_index"])
        if first is None and goal_idx >= 0:
            first = (float(out["first_time"]), int(out["first_tree_size"]), int(out["first_iterations"]))
        it = int(out["iterations"])
        message = "solved" if goal_idx >= 0 else _REASONS[int(out["reason"])]
        return finish(goal_idx, it, message, first, tree)

    samples_h = np.empty((0, 4))
    sample_list: list[list[float]] = []
    it = 0
    message = "iteration budget exhausted"
    perf = time.perf_counter
    sqrt = math.sqrt
    segment_free = checker.segment_free
    nearest, k_nearest, k_nearest_last = index.nearest_h, index.k_nearest_h, index.k_nearest_last
    while it < max_it:
        j = it % _SAMPLE_BLOCK
        if j == 0:
            samples = sampler.sample_n(rng, min(_SAMPLE_BLOCK, max_it - it))
            sample_list = samples.tolist()
            samples_h = np.ones((len(samples), 4))  # homogeneous (x, y, z, 1): the NN index's query form
            samples_h[:, :3] = samples
        it += 1
        if perf() > deadline:
            it -= 1
            message = "time limit reached"
            break
        i_near = nearest(samples_h[j])
        rx, ry, rz = sample_list[j]
        px, py, pz = PT[i_near]
        dx, dy, dz = rx - px, ry - py, rz - pz
        d = sqrt(dx * dx + dy * dy + dz * dz)
        if d <= _TINY:
            continue
        if d > step:
            f = step / d
            x_new = (px + dx * f, py + dy * f, pz + dz * f)
            if inside is not None and not inside(*x_new):
                continue
            nb = k_nearest(np.array((x_new[0], x_new[1], x_new[2], 1.0)), k)
        else:  # the sample itself: its neighbours come from the scores nearest() just computed
            x_new = (rx, ry, rz)
            if inside is not None and not inside(rx, ry, rz):
                continue
            nb = k_nearest_last(k)
        if i_near not in nb:
            nb.append(i_near)
        nx, ny, nz = x_new
        Dl = []
        for m in nb:
            qx, qy, qz = PT[m]
            qx -= nx
            qy -= ny
            qz -= nz
            Dl.append(sqrt(qx * qx + qy * qy + qz * qz))
        if min(Dl) <= _TINY:
            continue  # already a vertex
        # Lazy edge checks (each an exact swept-sphere test): the nearest edge first (RRT*'s ObstacleFree
        # (x_nearest, x_new)); then candidates cheaper than it, in cost order, until one is free; then only the
        # neighbours that rewiring would improve.
        if not segment_free(PT[i_near], x_new):
            continue
        known = {i_near: True}
        best, c_new = i_near, cost[i_near] + Dl[nb.index(i_near)]
        if len(nb) > 1:
            cands = sorted((cost[m] + dm, m) for m, dm in zip(nb, Dl))
            for c, m in cands:
                if m == i_near or c >= c_new:
                    break
                ok = segment_free(PT[m], x_new)
                known[m] = ok
                if ok:
                    best, c_new = m, c
                    break
        new = add_vertex(x_new, best, c_new)
        if do_rewire:
            for m, dm in zip(nb, Dl):
                if m != best and c_new + dm < cost[m] - _TINY:
                    ok = known.get(m)
                    if ok is None:
                        ok = segment_free(PT[m], x_new)
                    if ok:
                        reparent(m, new, c_new + dm)
        ex, ey, ez = nx - gx, ny - gy, nz - gz
        dg = sqrt(ex * ex + ey * ey + ez * ez)
        if dg <= goal_radius:
            if dg <= _TINY:
                if goal_idx < 0:
                    goal_idx = new
            elif goal_idx < 0:
                if checker.segment_free(x_new, goal):
                    goal_idx = add_vertex(goal, new, c_new + dg)
            elif c_new + dg < cost[goal_idx] - _TINY and checker.segment_free(x_new, goal):
                reparent(goal_idx, new, c_new + dg)
        if goal_idx >= 0 and first is None:
            now = perf()
            first = (now - t0, index.n, it)
            if settings.extra_time_s > 0.0:
                deadline = min(deadline, now + settings.extra_time_s)
            elif settings.stop_at_first:
                break
    return finish(goal_idx, it, "solved" if goal_idx >= 0 else message, first)


def _solve_python(
    problem: PlanningProblem,
    checker: CollisionChecker,
    sampler: Sampler,
    settings: RRTStarSettings,
    rng: np.random.Generator,
    *,
    clearance_spacing: float | None = None,
) -> PlanResult:
    """:func:`solve` with the loop in plain Python: the reference for the compiled loop (tests only)."""
    return _gc_paused(problem, checker, sampler, settings, rng, clearance_spacing, compiled=False)
