"""Frozen settings for the planner and its samplers: defaults in one place, unknown keys are errors.

Every settings class has ``from_dict(d)`` which rejects unknown keys and invalid values with a
:class:`brrt.errors.BrrtInputError` naming the key, so a typo in a config never silently falls back to a default.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Mapping, TypeVar

from brrt.errors import BrrtInputError, SettingsError

T = TypeVar("T")


def _number(cls_name: str, key: str, value: Any) -> float:
    if isinstance(value, bool):
        raise SettingsError(cls_name, key, f"expected a number, got {value!r}")
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise SettingsError(cls_name, key, f"expected a number, got {value!r}") from exc
    if math.isnan(v):
        raise SettingsError(cls_name, key, "NaN is not allowed")
    return v


def _integer(cls_name: str, key: str, value: Any) -> int:
    if isinstance(value, bool) or not (isinstance(value, int) or (isinstance(value, float) and value.is_integer())):
        raise SettingsError(cls_name, key, f"expected an integer, got {value!r}")
    return int(value)


def _boolean(cls_name: str, key: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise SettingsError(cls_name, key, f"expected true/false, got {value!r}")
    return value


def _from_dict(cls: type[T], d: Mapping[str, Any] | None) -> T:
    if d is None:
        return cls()
    if not isinstance(d, Mapping):
        raise BrrtInputError(f"{cls.__name__}: expected a mapping of settings, got {type(d).__name__}")
    names = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(str(k) for k in d if k not in names)
    if unknown:
        raise BrrtInputError(f"{cls.__name__}: unknown setting(s) {unknown}; known: {sorted(names)}")
    return cls(**dict(d))


def _check_probability(cls_name: str, key: str, v: float) -> None:
    if not 0.0 <= v <= 1.0:
        raise SettingsError(cls_name, key, f"must be a probability in [0, 1], got {v!r}")


@dataclass(frozen=True)
class RRTStarSettings:
    """Settings of the one RRT* core (:func:`brrt.planning.rrt_star.solve`).

    step:            extension step d (m): a new vertex is at most ``step`` from its nearest tree vertex.
    k_nearest:       neighbours considered for choose-parent and rewiring (the paper uses 3).
    max_iterations:  sampling iterations budget.
    time_limit_s:    wall-clock budget of the search (s).
    stop_at_first:   stop at the first feasible path (the paper's setting) unless ``extra_time_s`` > 0.
    goal_tolerance:  a new vertex within this distance of the goal tries a direct edge to the exact goal;
                     ``None`` means ``step``.
    extra_time_s:    after the first solution, keep optimising (sampling and rewiring) this long (s).
    rewire:          rewire neighbours through a new vertex (False gives RRT with choose-parent only).
    """

    step: float = 0.05
    k_nearest: int = 3
    max_iterations: int = 20000
    time_limit_s: float = 10.0
    stop_at_first: bool = True
    goal_tolerance: float | None = None
    extra_time_s: float = 0.0
    rewire: bool = True

    def __post_init__(self) -> None:
        n = type(self).__name__
        step = _number(n, "step", self.step)
        if not math.isfinite(step) or step <= 0:
            raise SettingsError(n, "step", f"must be a positive finite number, got {self.step!r}")
        k = _integer(n, "k_nearest", self.k_nearest)
        if k < 1:
            raise SettingsError(n, "k_nearest", f"must be >= 1, got {self.k_nearest!r}")
        it = _integer(n, "max_iterations", self.max_iterations)
        if it < 1:
            raise SettingsError(n, "max_iterations", f"must be >= 1, got {self.max_iterations!r}")
        tl = _number(n, "time_limit_s", self.time_limit_s)
        if tl <= 0:
            raise SettingsError(n, "time_limit_s", f"must be positive, got {self.time_limit_s!r}")
        gt = None
        if self.goal_tolerance is not None:
            gt = _number(n, "goal_tolerance", self.goal_tolerance)
            if not math.isfinite(gt) or gt <= 0:
                why = f"must be a positive finite number, got {self.goal_tolerance!r}"
                raise SettingsError(n, "goal_tolerance", why)
        et = _number(n, "extra_time_s", self.extra_time_s)
        if not math.isfinite(et) or et < 0:
            raise SettingsError(n, "extra_time_s", f"must be a finite number >= 0, got {self.extra_time_s!r}")
        object.__setattr__(self, "step", step)
        object.__setattr__(self, "k_nearest", k)
        object.__setattr__(self, "max_iterations", it)
        object.__setattr__(self, "time_limit_s", tl)
        object.__setattr__(self, "goal_tolerance", gt)
        object.__setattr__(self, "extra_time_s", et)
        object.__setattr__(self, "stop_at_first", _boolean(n, "stop_at_first", self.stop_at_first))
        object.__setattr__(self, "rewire", _boolean(n, "rewire", self.rewire))

    @property
    def goal_radius(self) -> float:
        return self.step if self.goal_tolerance is None else float(self.goal_tolerance)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None) -> "RRTStarSettings":
        return _from_dict(cls, d)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class GoalBiasedSettings:
    """Goal-biased sampling (plain RRT*): the goal with probability ``p_goal``, else uniform in the domain."""

    p_goal: float = 0.1

    def __post_init__(self) -> None:
        n = type(self).__name__
        p = _number(n, "p_goal", self.p_goal)
        _check_probability(n, "p_goal", p)
        object.__setattr__(self, "p_goal", p)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None) -> "GoalBiasedSettings":
        return _from_dict(cls, d)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class BottleneckSettings:
    """Bottleneck-guided sampling (b-RRT*, the paper's Algorithm 2).

    p_goal:        probability of sampling the goal.
    p_bottleneck:  probability of sampling one of the bottleneck points (chosen uniformly).
    sigma:         std-dev (m) of isotropic Gaussian noise added to a bottleneck sample (0: the point itself).
    project_radius: a bottleneck point where the tool sphere collides (a prediction inside an obstacle) is moved
                   to the nearest free point of the planner's own map within this distance, m, before planning
                   (:func:`brrt.planning.samplers.project_to_free`); one with no free point that near is kept.
                   0 (the default) keeps every point as given (the paper's algorithm).
    The remaining ``1 - p_goal - p_bottleneck`` is uniform in the domain.
    """

    p_goal: float = 0.2
    p_bottleneck: float = 0.4
    sigma: float = 0.0
    project_radius: float = 0.0

    def __post_init__(self) -> None:
        n = type(self).__name__
        pg = _number(n, "p_goal", self.p_goal)
        pb = _number(n, "p_bottleneck", self.p_bottleneck)
        s = _number(n, "sigma", self.sigma)
        _check_probability(n, "p_goal", pg)
        _check_probability(n, "p_bottleneck", pb)
        if pg + pb > 1.0 + 1e-12:
            raise BrrtInputError(f"{n}: p_goal + p_bottleneck must be <= 1, got {pg} + {pb}")
        if not math.isfinite(s) or s < 0:
            raise SettingsError(n, "sigma", f"must be a finite number >= 0, got {self.sigma!r}")
        pr = _number(n, "project_radius", self.project_radius)
        if not math.isfinite(pr) or pr < 0:
            raise SettingsError(n, "project_radius", f"must be a finite number >= 0, got {self.project_radius!r}")
        object.__setattr__(self, "project_radius", pr)
        object.__setattr__(self, "p_goal", pg)
        object.__setattr__(self, "p_bottleneck", pb)
        object.__setattr__(self, "sigma", s)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any] | None) -> "BottleneckSettings":
        return _from_dict(cls, d)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)
