"""Start/goal problems in a scene: both ends free and reachable, the straight segment between them blocked.

Collision checking and reachability are passed in (``checker`` with ``points_free`` and ``segments_free`` or
``segment_free``, e.g. :class:`brrt.planning.collision.SceneChecker`; ``reachable(points) -> bool mask``, e.g.
:func:`ik_reachable`), so this module knows neither fcl nor the robot model.

Shortfall policy: :func:`sample_problems` returns the problems it found within ``max_tries`` candidate pairs.
If that is fewer than ``n`` it emits a :class:`ProblemSamplingWarning` and returns the shorter list (the
caller, e.g. the synthesis stage, regenerates the scene), or raises :class:`ProblemSamplingError` with
``strict=True``.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np

from brrt.errors import BrrtInputError
from brrt.geometry.scene import Scene

Reachable = Callable[[np.ndarray], np.ndarray]


class ProblemSamplingWarning(UserWarning):
    """Fewer problems than asked for were found within ``max_tries``."""


class ProblemSamplingError(RuntimeError):
    """Raised by ``sample_problems(..., strict=True)`` when fewer than ``n`` problems were found."""


def _xyz(value: Any, what: str) -> tuple[float, float, float]:
    try:
        out = tuple(float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise BrrtInputError(f"{what}: expected 3 numbers, got {value!r}") from exc
    if len(out) != 3 or not all(math.isfinite(v) for v in out):
        raise BrrtInputError(f"{what}: expected 3 finite numbers, got {value!r}")
    return out  # type: ignore[return-value]


@dataclass(frozen=True)
class Problem:
    """One planning query: tool-centre ``start`` and ``goal`` (base frame, m) in scene ``scene_id``.

    ``seed`` is the problem's own seed for whatever runs on it (planner, sampler), drawn at sampling time.
    """

    id: str
    scene_id: str
    family: str
    start: tuple[float, float, float]
    goal: tuple[float, float, float]
    seed: int

    _KEYS = ("id", "scene_id", "family", "start", "goal", "seed")

    def __post_init__(self) -> None:
        for key in ("id", "scene_id", "family"):
            if not isinstance(getattr(self, key), str) or not getattr(self, key):
                raise BrrtInputError(f"problem key {key!r}: expected a non-empty string, got {getattr(self, key)!r}")
        object.__setattr__(self, "start", _xyz(self.start, f"problem {self.id!r} key 'start'"))
        object.__setattr__(self, "goal", _xyz(self.goal, f"problem {self.id!r} key 'goal'"))
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise BrrtInputError(f"problem {self.id!r} key 'seed': expected an integer >= 0, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))

    @property
    def distance(self) -> float:
        return float(np.linalg.norm(np.subtract(self.goal, self.start)))

    def to_dict(self) -> dict[str, Any]:
        return {
            "id": self.id,
            "scene_id": self.scene_id,
            "family": self.family,
            "start": list(self.start),
            "goal": list(self.goal),
            "seed": self.seed,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any], *, what: str = "problem") -> "Problem":
        """Inverse of :meth:`to_dict`. ``"scene"`` is accepted as an alias of ``"scene_id"`` (they must agree);
        any other unknown key, or a missing one, is a :class:`~brrt.errors.BrrtInputError` naming it."""
        if not isinstance(d, dict):
            raise BrrtInputError(f"{what}: expected a mapping, got {type(d).__name__}")
        d = dict(d)
        if "scene" in d:
            alias = d.pop("scene")
            if "scene_id" in d and d["scene_id"] != alias:
                raise BrrtInputError(f"{what}: keys 'scene' ({alias!r}) and 'scene_id' ({d['scene_id']!r}) disagree")
            d.setdefault("scene_id", alias)
        unknown = sorted(set(d) - set(cls._KEYS))
        if unknown:
            raise BrrtInputError(f"{what}: unknown keys {unknown}")
        missing = [k for k in cls._KEYS if k not in d]
        if missing:
            raise BrrtInputError(f"{what}: missing keys {missing}")
        return cls(**{k: d[k] for k in cls._KEYS})


# ------------------------------------------------------------------------------------------------ sampling
def _box(value: Any, what: str) -> tuple[np.ndarray, np.ndarray]:
    try:
        lo, hi = (np.asarray(v, dtype=float).reshape(3) for v in value)
    except (TypeError, ValueError) as exc:
        raise BrrtInputError(f"{what}: expected [[lo x, y, z], [hi x, y, z]], got {value!r}") from exc
    if not (np.all(np.isfinite(lo)) and np.all(np.isfinite(hi)) and np.all(hi > lo)):
        raise BrrtInputError(f"{what}: need finite lo < hi, got {value!r}")
    return lo, hi


def sampling_regions(scene: Scene) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
    """The two boxes endpoints are drawn from: ``start_region``/``goal_region`` of the scene's metadata, each
    falling back to ``workspace`` where missing (random clutter has neither region)."""
    meta = scene.metadata or {}
    ws = meta.get("workspace")
    out = []
    for key in ("start_region", "goal_region"):
        reg = meta.get(key)
        if reg is not None:
            out.append(_box(reg, f"scene {scene.name!r} metadata {key!r}"))
        elif ws is not None:
            out.append(_box(ws, f"scene {scene.name!r} metadata 'workspace'"))
        else:
            raise BrrtInputError(
                f"scene {scene.name!r}: metadata has no {key!r} and no 'workspace' to sample problems from"
            )
    return out[0], out[1]


def _segments_free(checker: Any, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    if hasattr(checker, "segments_free"):
        return np.asarray(checker.segments_free(a, b), dtype=bool).reshape(len(a))
    return np.array([bool(checker.segment_free(p, q)) for p, q in zip(a, b)], dtype=bool)


def sample_problems(
    scene: Scene,
    n: int,
    rng: np.random.Generator,
    *,
    checker: Any,
    reachable: Reachable,
    tool_radius: float,
    min_distance: float = 0.2,
    max_tries: int | None = None,
    scene_id: str | None = None,
    batch: int = 64,
    strict: bool = False,
    require_passage: bool = False,
    passage_resolution: float = 0.02,
    connectivity: "PassageConnectivity | None" = None,
) -> list[Problem]:
    """Up to ``n`` problems in ``scene``; deterministic given ``rng``'s state (and deterministic callables).

    Candidates are drawn in batches: one end uniformly in ``start_region``, the other in ``goal_region`` (which
    is the start is a fair coin per pair), see :func:`sampling_regions`. A pair is kept when both ends are free
    (``checker.points_free``: the tool sphere of ``tool_radius`` touches nothing), at least ``min_distance``
    apart, the straight swept segment between them is *not* free, and both ends are ``reachable``. The
    checks run cheapest first, each only on the survivors of the previous one. ``max_tries`` (default
    ``max(2000, 500 n)``) bounds the number of candidate pairs. See the module docstring for the shortfall
    policy. Problem ids are ``f"{scene_id}-{k:03d}"`` (``scene_id`` defaults to ``scene.name``).

    ``require_passage=True`` also keeps only pairs that can be joined only through one of the scene's passages
    (:class:`PassageConnectivity` at ``passage_resolution``, built once, on the first pair that gets that far,
    from ``checker`` -- or pass a prebuilt ``connectivity``); it runs after the blocked-segment test and before
    reachability. A scene with no passages in its metadata (random clutter) ignores it.
    """
    if not isinstance(scene, Scene):
        raise BrrtInputError(f"sample_problems: expected a Scene, got {type(scene).__name__}")
    if isinstance(n, bool) or int(n) != n or n < 0:
        raise BrrtInputError(f"sample_problems: n must be an integer >= 0, got {n!r}")
    n = int(n)
    if not (math.isfinite(min_distance) and min_distance >= 0):
        raise BrrtInputError(f"sample_problems: min_distance must be finite and >= 0, got {min_distance!r}")
    r_checker = getattr(checker, "tool_radius", None)
    if r_checker is not None and abs(float(r_checker) - float(tool_radius)) > 1e-9:
        raise BrrtInputError(
            f"sample_problems: tool_radius {tool_radius} differs from the checker's tool_radius {r_checker}"
        )
    max_tries = max(2000, 500 * n) if max_tries is None else int(max_tries)
    if max_tries < 1:
        raise BrrtInputError(f"sample_problems: max_tries must be >= 1, got {max_tries}")
    (a_lo, a_hi), (b_lo, b_hi) = sampling_regions(scene)
    sid = scene_id or scene.name
    family = str((scene.metadata or {}).get("family", "unknown"))
    found: list[Problem] = []
    tries = 0
    conn = connectivity
    use_passages = bool(require_passage) and (
        bool((scene.metadata or {}).get("passages")) or bool((scene.metadata or {}).get("passage_plugs"))
        or (conn is not None and conn.has_passages)
    )

    def passage_test(i: np.ndarray) -> np.ndarray:
        nonlocal conn
        if conn is None:
            conn = PassageConnectivity(scene, checker, resolution=passage_resolution)
        return conn.filter(S[i], G[i])

    while len(found) < n and tries < max_tries:
        m = min(int(batch), max_tries - tries)
        tries += m
        a = rng.uniform(a_lo, a_hi, size=(m, 3))
        b = rng.uniform(b_lo, b_hi, size=(m, 3))
        swap = (rng.random(m) < 0.5)[:, None]
        S, G = np.where(swap, b, a), np.where(swap, a, b)
        idx = np.flatnonzero(np.linalg.norm(G - S, axis=1) >= min_distance)
        for test in (
            lambda i: np.asarray(checker.points_free(S[i]), dtype=bool) & np.asarray(checker.points_free(G[i]), bool),
            lambda i: ~_segments_free(checker, S[i], G[i]),
            *((passage_test,) if use_passages else ()),
            lambda i: np.asarray(reachable(np.concatenate([S[i], G[i]])), dtype=bool).reshape(2, -1).all(axis=0),
        ):
            if len(idx) == 0:
                break
            idx = idx[test(idx)]
        for i in idx.tolist():
            if len(found) == n:
                break
            found.append(
                Problem(
                    id=f"{sid}-{len(found):03d}",
                    scene_id=sid,
                    family=family,
                    start=tuple(S[i]),
                    goal=tuple(G[i]),
                    seed=int(rng.integers(0, 2**31 - 1)),
                )
            )
    if len(found) < n:
        msg = (
            f"scene {sid!r} ({family}): found {len(found)} of {n} problems in {max_tries} tries "
            f"(free, reachable, >= {min_distance} m apart, straight segment blocked"
            + (", only through a passage)" if use_passages else ")")
        )
        if strict:
            raise ProblemSamplingError(msg)
        warnings.warn(msg, ProblemSamplingWarning, stacklevel=2)
    return found


def ik_reachable(
    robot: Any, rotation: Any = None, q0: Any = None, *, rng_seed: int = 0, batch: bool = True
) -> Reachable:
    """A ``reachable(points (N, 3)) -> bool (N,)`` predicate: IK for the tool at each point with the fixed tool
    ``rotation`` (default ``robot.default_tool_rotation()``), warm-started from ``q0``.

    Uses ``robot.ik_batch(points, rotation, q0)`` when the robot has it, else ``robot.ik_position`` per point.
    Each call seeds IK restarts with ``default_rng(rng_seed)``, so equal inputs give equal answers.
    """
    if rotation is None:
        rotation = robot.default_tool_rotation()
    rotation = np.asarray(rotation, dtype=float)
    q0 = None if q0 is None else np.asarray(q0, dtype=float)
    use_batch = batch and hasattr(robot, "ik_batch")

    def reachable(points: Any) -> np.ndarray:
        P = np.asarray(points, dtype=float).reshape(-1, 3)
        if len(P) == 0:
            return np.zeros(0, dtype=bool)
        rng = np.random.default_rng(rng_seed)
        if use_batch:
            _, ok = robot.ik_batch(P, rotation, q0, rng=rng)
            return np.asarray(ok, dtype=bool).reshape(len(P))
        return np.array([bool(robot.ik_position(p, rotation, q0=q0, rng=rng)[1]) for p in P], dtype=bool)

    return reachable


def problem_stats(problems: Sequence[Problem]) -> dict[str, Any]:
    """Summary for reports: counts (total, scenes, per family) and start-goal distance mean/median/min/max
    (``None`` when there are no problems, so the result stays valid JSON)."""
    probs = list(problems)
    d = np.array([p.distance for p in probs], dtype=float)
    fams: dict[str, int] = {}
    for p in probs:
        fams[p.family] = fams.get(p.family, 0) + 1

    def stat(f: Callable[[np.ndarray], Any]) -> float | None:
        return float(f(d)) if len(d) else None

    return {
        "count": len(probs),
        "n_scenes": len({p.scene_id for p in probs}),
        "families": dict(sorted(fams.items())),
        "distance_mean": stat(np.mean),
        "distance_median": stat(np.median),
        "distance_min": stat(np.min),
        "distance_max": stat(np.max),
    }


# ------------------------------------------------------------------------------------------ passage necessity
Plug = tuple[np.ndarray, np.ndarray, float, "np.ndarray | None"]


def _passage_plugs(scene: Scene, checker: Any) -> list[Plug]:
    """``(a, b, radius, path)`` capsules that close the scene's openings, from its metadata.

    ``passage_plugs`` (``[{"a": [x, y, z], "b": [x, y, z], "radius": rho, "path": [[x, y, z], ...]}, ...]``:
    every opening the generator made, reachable or not, each closed by the points within ``rho`` of the segment
    ``a -> b``; ``path``, optional, a polyline through the opening that is free for the tool by construction)
    where the scene has it; else a ball of radius ``passage_widths[i] / 2`` round each of the ``passages``; else
    (older scenes) a ball round each passage whose radius is its distance to the nearest obstacle surface
    (clearance + tool radius, from ``checker.clearances``).
    """
    meta = scene.metadata or {}
    plugs = meta.get("passage_plugs")
    what = f"scene {scene.name!r} metadata"
    if plugs is not None:
        out = []
        for i, pl in enumerate(plugs):
            try:
                a = np.asarray(_xyz(pl["a"], f"{what} 'passage_plugs'[{i}].a"))
                b = np.asarray(_xyz(pl["b"], f"{what} 'passage_plugs'[{i}].b"))
                rad = float(pl["radius"])
                path = pl.get("path")
                path = None if path is None else np.array(
                    [_xyz(q, f"{what} 'passage_plugs'[{i}].path") for q in path], dtype=float).reshape(-1, 3)
            except (KeyError, TypeError, AttributeError) as exc:
                raise BrrtInputError(f"{what} 'passage_plugs'[{i}]: expected {{'a', 'b', 'radius'}}, "
                                     f"got {pl!r}") from exc
            if not (math.isfinite(rad) and rad > 0):
                raise BrrtInputError(f"{what} 'passage_plugs'[{i}].radius: expected a positive number, got {rad!r}")
            out.append((a, b, rad, path))
        return out
    P = np.asarray(meta.get("passages") or np.zeros((0, 3)), dtype=float).reshape(-1, 3)
    if len(P) == 0:
        return []
    widths = meta.get("passage_widths")
    if widths is not None:
        if len(widths) != len(P):
            raise BrrtInputError(f"{what}: {len(widths)} 'passage_widths' for {len(P)} 'passages'")
        radii = 0.5 * np.asarray(widths, dtype=float)
    else:
        radii = np.asarray(checker.clearances(P), dtype=float) + float(getattr(checker, "tool_radius", 0.0))
    return [(p, p, float(rho), None) for p, rho in zip(P, radii) if math.isfinite(rho) and rho > 0]


def _segment_distances(P: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ab = b - a
    L2 = float(ab @ ab)
    if L2 <= 0.0:
        return np.linalg.norm(P - a, axis=1)
    t = np.clip((P - a) @ ab / L2, 0.0, 1.0)
    return np.linalg.norm(P - a - t[:, None] * ab, axis=1)


class PassageConnectivity:
    """Which start/goal pairs of a scene can only be joined through one of its passages (cached per scene).

    On a grid of voxel centres over ``bounds`` (default: the box round the scene's ``workspace``,
    ``start_region`` and ``goal_region``, padded by one voxel) at ``resolution``, a voxel is *free* when the tool
    sphere centred there touches nothing (``checker.points_free``, vectorized: about 80k points, 0.06-0.3 s for
    the UR5 families on this project's machine). Every opening of the scene is then *plugged* (see
    :func:`_passage_plugs`: the voxels within the opening's half-width of its centre or axis are blocked) and the
    free voxels of both grids are split into 6-connected components (``scipy.ndimage.label``). A pair *requires a
    passage* when its two ends are in the same component with the openings open and in different components with
    them plugged. Both labelings depend only on the scene, so checking many pairs costs two array lookups each.

    An end point is mapped to the nearest free voxel centre among the 27 round its own voxel (an end that is free
    may have a voxel centre that is not); an end with none, or outside the grid, requires nothing (``False``).

    **An approximation at** ``resolution``. The free grid under-approximates the tool's free space: a corridor
    whose free width for the tool centre is narrower than about a voxel can hold no 6-connected chain of free
    voxel centres and is missed (a corridor with clearance of at least half a voxel diagonal, ``resolution *
    sqrt(3) / 2``, beyond the tool radius is never missed). So the test errs towards *disconnected*: (a) it can call
    a pair "requires a passage" when a sneaky way round exists that is less than about a voxel wider than the tool
    -- itself a narrow passage, just not a listed one -- and (b) it can call a feasible pair "not connected with
    the openings open" (a listed opening narrower than about a voxel for the tool centre), which rejects the pair.
    For a test that errs the other way (never a false "requires"), pass a ``checker`` with the tool radius reduced
    by ``resolution * sqrt(3) / 2``: then every free path of the real tool maps to a 6-connected chain of free
    voxels, and "disconnected once plugged" proves that every path crosses a plug. Ways out of ``bounds`` are not
    seen: the test answers for paths that stay inside the grid's box (the planner's workspace box domain).
    """

    def __init__(
        self,
        scene: Scene,
        checker: Any,
        *,
        resolution: float = 0.02,
        bounds: Any = None,
    ) -> None:
        from scipy import ndimage

        if not isinstance(scene, Scene):
            raise BrrtInputError(f"PassageConnectivity: expected a Scene, got {type(scene).__name__}")
        res = float(resolution)
        if not (math.isfinite(res) and res > 0):
            raise BrrtInputError(f"PassageConnectivity: resolution must be a positive number, got {resolution!r}")
        if bounds is None:
            meta = scene.metadata or {}
            boxes = [_box(meta[k], f"scene {scene.name!r} metadata {k!r}")
                     for k in ("workspace", "start_region", "goal_region") if meta.get(k) is not None]
            if not boxes:
                raise BrrtInputError(f"scene {scene.name!r}: no 'workspace' or sampling regions to grid; pass bounds")
            lo = np.min([b[0] for b in boxes], axis=0) - res
            hi = np.max([b[1] for b in boxes], axis=0) + res
        else:
            lo, hi = _box(bounds, "PassageConnectivity bounds")
        shape = tuple(int(v) for v in np.maximum(1, np.ceil((hi - lo) / res - 1e-9)))
        self.resolution = res
        self.origin = lo
        self.shape = shape
        axes = [lo[i] + res * (np.arange(shape[i]) + 0.5) for i in range(3)]
        centres = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        self.free = np.asarray(checker.points_free(centres), dtype=bool).reshape(shape)
        self.plugs = _passage_plugs(scene, checker)
        for *_, path in self.plugs:  # an opening's own free path is never lost to the resolution
            if path is not None and len(path):
                self.free.reshape(-1)[self._path_voxels(path)] = True
        plug = np.zeros(len(centres), dtype=bool)
        for a, b, rad, _ in self.plugs:
            # only the voxels in the plug's bounding box are measured
            blo, bhi = np.minimum(a, b) - rad, np.maximum(a, b) + rad
            near = np.all((centres >= blo) & (centres <= bhi), axis=1).nonzero()[0]
            if len(near):
                plug[near[_segment_distances(centres[near], a, b) <= rad]] = True
        self.plugged = self.free & ~plug.reshape(shape)
        self.labels_open, self.n_open = ndimage.label(self.free)
        self.labels_plugged, self.n_plugged = ndimage.label(self.plugged)

    def _path_voxels(self, path: np.ndarray) -> np.ndarray:
        """Flat indices of a 6-connected chain of voxels along the polyline ``path`` (inside the grid)."""
        res = self.resolution
        pts = [path[:1]]
        for a, b in zip(path[:-1], path[1:]):
            k = max(1, int(math.ceil(float(np.linalg.norm(b - a)) / (0.25 * res))))
            pts.append(a + (b - a) * (np.arange(1, k + 1) / k)[:, None])
        ijk = np.floor((np.concatenate(pts) - self.origin) / res).astype(np.int64)
        chain = [ijk[0]]
        for v in ijk[1:]:
            while not np.array_equal(chain[-1], v):  # one axis step at a time: 6-connected
                w = chain[-1].copy()
                ax = int(np.argmax(np.abs(v - w)))
                w[ax] += int(np.sign(v[ax] - w[ax]))
                chain.append(w)
        C = np.array(chain)
        C = C[np.all((C >= 0) & (C < np.asarray(self.shape)), axis=1)]
        return np.ravel_multi_index(C.T, self.shape) if len(C) else np.zeros(0, dtype=np.int64)

    @property
    def has_passages(self) -> bool:
        return len(self.plugs) > 0

    def voxels(self, points: Any) -> np.ndarray:
        """Flat index (N,) of the free voxel each point is mapped to (the nearest free voxel centre among the 27
        round the point's voxel), ``-1`` where there is none."""
        P = np.asarray(points, dtype=float).reshape(-1, 3)
        res, shape = self.resolution, np.asarray(self.shape)
        base = np.floor((P - self.origin) / res).astype(np.int64)  # (N, 3)
        off = np.stack(np.meshgrid(*([np.arange(-1, 2)] * 3), indexing="ij"), axis=-1).reshape(-1, 3)
        cand = base[:, None, :] + off[None]  # (N, 27, 3)
        inside = np.all((cand >= 0) & (cand < shape), axis=2)
        cc = np.where(inside[..., None], cand, 0)
        flat = np.ravel_multi_index((cc[..., 0], cc[..., 1], cc[..., 2]), self.shape)
        ok = inside & self.free.reshape(-1)[flat]
        d2 = np.sum((self.origin + res * (cand + 0.5) - P[:, None, :]) ** 2, axis=2)
        d2 = np.where(ok, d2, np.inf)
        best = np.argmin(d2, axis=1)
        out = flat[np.arange(len(P)), best]
        return np.where(np.isfinite(d2[np.arange(len(P)), best]), out, -1)

    def filter(self, starts: Any, goals: Any) -> np.ndarray:
        """Bool mask (N,): pair ``i`` is connected with the openings open and disconnected with them plugged."""
        vs, vg = self.voxels(starts), self.voxels(goals)
        if len(vs) != len(vg):
            raise BrrtInputError(f"PassageConnectivity.filter: {len(vs)} starts but {len(vg)} goals")
        ok = (vs >= 0) & (vg >= 0)
        vs, vg = np.where(ok, vs, 0), np.where(ok, vg, 0)
        lo, lp = self.labels_open.reshape(-1), self.labels_plugged.reshape(-1)
        connected = (lo[vs] == lo[vg]) & (lo[vs] > 0)
        split = (lp[vs] > 0) & (lp[vg] > 0) & (lp[vs] != lp[vg])
        return ok & connected & split

    def requires_passage(self, start: Any, goal: Any) -> bool:
        return bool(self.filter(np.reshape(np.asarray(start, dtype=float), (1, 3)),
                                np.reshape(np.asarray(goal, dtype=float), (1, 3)))[0])


def requires_passage(
    scene: Scene, start: Any, goal: Any, checker: Any, *, resolution: float = 0.02, bounds: Any = None
) -> bool:
    """True iff ``start`` and ``goal`` are joined in the scene's free space only through one of its passages (at
    ``resolution``; see :class:`PassageConnectivity`, which this builds once: keep one of those to check many
    pairs of one scene)."""
    conn = PassageConnectivity(scene, checker, resolution=resolution, bounds=bounds)
    return conn.requires_passage(start, goal)



def opening_points(
    scene: Scene, contains: Callable[[np.ndarray], np.ndarray] | None = None, *, through: bool = True
) -> np.ndarray:
    """Oracle bottleneck points for every opening the scene's generator made (``passage_plugs``), ``(K, 3)``.

    Per opening, its narrowest cross-section: a hole's (or tube's) centre for a plug that is a ball (``a ==
    b``), else, for a slot closed along the axis ``a -> b`` (the gap between two people or two table items, equally
    narrow all along that axis), the middle of the plug's free ``path`` through it (the generator's passage
    height), or the axis midpoint where it gives no path. With ``through=True`` (default) also the two ends of
    each opening's free ``path`` (where a way through enters and leaves the passage: just outside a person's
    funnel-shaped slot, in front of and behind the table row, either side of a wall or tube): a passage has
    length, and a single point in the middle of a long one (the short-cluttered row, a tube) draws the tree into
    it but not out of it. Points shared by several openings (one path through two walls) are listed once.

    Unlike ``metadata["passages"]``, which lists only the openings within 0.85 reach of the shoulder (those an
    arm can use), this lists every opening and keeps the points for which ``contains(points)`` (the planner's
    sampling domain, e.g. a workspace box) is true: an oracle for a planner whose domain is not the arm's reach
    must not miss an opening that the domain lets the planner use. Scenes without ``passage_plugs`` (older ones)
    give their ``passages``.
    """
    meta = scene.metadata or {}
    if meta.get("passage_plugs") is None:
        P = np.asarray(meta.get("passages") or np.zeros((0, 3)), dtype=float).reshape(-1, 3)
    else:
        pts: list[np.ndarray] = []
        for a, b, _, path in _passage_plugs(scene, None):
            has_path = path is not None and len(path) >= 2
            if np.array_equal(a, b):
                mid = a
            elif has_path:
                mid = 0.5 * (path[0] + path[-1])
            else:
                mid = 0.5 * (a + b)
            for q in ([path[0], mid, path[-1]] if (through and has_path) else [mid]):
                if not any(np.allclose(q, o, atol=1e-9) for o in pts):
                    pts.append(np.asarray(q, dtype=float))
        P = np.array(pts, dtype=float).reshape(-1, 3)
    if contains is not None and len(P):
        P = P[np.asarray(contains(P), dtype=bool).reshape(len(P))]
    return P
