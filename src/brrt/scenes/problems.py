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
) -> list[Problem]:
    """Up to ``n`` problems in ``scene``; deterministic given ``rng``'s state (and deterministic callables).

    Candidates are drawn in batches: one end uniformly in ``start_region``, the other in ``goal_region`` (which
    is the start is a fair coin per pair), see :func:`sampling_regions`. A pair is kept when both ends are free
    (``checker.points_free``: the tool sphere of ``tool_radius`` touches nothing), at least ``min_distance``
    apart, the straight swept segment between them is *not* free, and both ends are ``reachable``. The
    checks run cheapest first, each only on the survivors of the previous one. ``max_tries`` (default
    ``max(2000, 500 n)``) bounds the number of candidate pairs. See the module docstring for the shortfall
    policy. Problem ids are ``f"{scene_id}-{k:03d}"`` (``scene_id`` defaults to ``scene.name``).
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
            f"(free, reachable, >= {min_distance} m apart, straight segment blocked)"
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
