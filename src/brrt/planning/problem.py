"""A planning problem: start and goal tool-sphere centres (base frame, m) and the sampling domain.

A *domain* is any object with ``sample(rng, n) -> (n, 3)`` points; it may also have ``contains(P) -> bool (N,)``,
in which case the planner rejects new vertices outside it (unless it declares ``convex = True``: a point steered
between two points of a convex domain cannot leave it). A non-convex domain may add ``contains_point(x, y, z) ->
bool``, the same test for one point as plain floats, which the planner then uses for its steered points (it must
agree with ``contains``). :class:`BoxDomain` is the axis-aligned box; the reachability stage provides a voxel
reach-map domain with all three methods.
"""

from __future__ import annotations

from dataclasses import InitVar, dataclass
from typing import Any, Protocol, runtime_checkable

import numpy as np

from brrt.errors import BrrtInputError


@runtime_checkable
class Domain(Protocol):
    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray: ...


def as_point(value: Any, what: str) -> np.ndarray:
    """A finite float64 3-vector, or :class:`BrrtInputError` naming ``what``."""
    try:
        p = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise BrrtInputError(f"{what}: expected 3 numbers, got {value!r}") from exc
    if p.shape != (3,):
        if p.ndim == 0:  # NumPy reads None as NaN: name what was given (a NumPy scalar as its number)
            got = repr(value.item() if isinstance(value, (np.generic, np.ndarray)) else value)
        else:
            got = f"shape {p.shape}"
        raise BrrtInputError(f"{what}: expected 3 numbers, got {got}")
    if not np.all(np.isfinite(p)):
        raise BrrtInputError(f"{what}: non-finite value in {p.tolist()}")
    return p


def as_count(value: Any, what: str, minimum: int = 0) -> int:
    """An integer >= ``minimum`` (a NumPy integer too; not a bool, a float or a string) as an ``int``, or
    :class:`BrrtInputError` naming ``what``: a seed (``minimum`` 0), a number of iterations or branches."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise BrrtInputError(f"{what}: expected an integer >= {minimum}, got {value!r}")
    return int(value)


class BoxDomain:
    """Axis-aligned box ``[lo, hi]`` sampled uniformly (convex: the planner skips ``contains`` on steered points)."""

    convex = True

    def __init__(self, lo: Any, hi: Any) -> None:
        self.lo = as_point(lo, "box domain lo")
        self.hi = as_point(hi, "box domain hi")
        if np.any(self.hi <= self.lo):
            raise BrrtInputError(f"box domain: hi {self.hi.tolist()} must exceed lo {self.lo.tolist()} on every axis")
        self._span = self.hi - self.lo
        self.lo.setflags(write=False)
        self.hi.setflags(write=False)

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return self.lo + rng.random((int(n), 3)) * self._span

    def contains(self, points: np.ndarray) -> np.ndarray:
        p = np.atleast_2d(np.asarray(points, dtype=np.float64))
        return np.all((p >= self.lo) & (p <= self.hi), axis=1)

    def outside_reason(self, point: Any) -> str | None:
        """None for a point inside the box, else why not: the first failing coordinate and its bound, unrounded
        (a rounded one could look inside), then the box to the millimetre: ``z = -1e-05 is below 0.0 (the box
        [-0.95, -0.95, 0.0] to [0.95, 0.95, 1.039] m)``."""
        p = as_point(point, "box domain point")
        for i in range(3):
            if p[i] < self.lo[i] or p[i] > self.hi[i]:
                side, bound = ("below", self.lo[i]) if p[i] < self.lo[i] else ("above", self.hi[i])
                return (f"{'xyz'[i]} = {float(p[i])!r} is {side} {float(bound)!r} (the box "
                        f"{np.round(self.lo, 3).tolist()} to {np.round(self.hi, 3).tolist()} m)")  # fmt: skip
        return None

    @property
    def volume(self) -> float:
        return float(np.prod(self._span))

    def __repr__(self) -> str:
        return f"BoxDomain(lo={self.lo.tolist()}, hi={self.hi.tolist()})"


def check_endpoints(domain: Any, start: np.ndarray, goal: np.ndarray, names: tuple[str, str] = ("start", "goal")
                    ) -> None:  # fmt: skip
    """BrrtInputError when the ``start`` or ``goal`` point lies outside an exact (convex) ``domain`` such as a box,
    named by ``names``, with the domain's ``outside_reason`` when it has one (a box's), else its repr.

    A voxelized domain (the reach map) is only where samples come from: its voxel centres were tested by IK, and an
    endpoint in a boundary voxel may still be reachable by exact IK, which is the caller's check
    (planning.pipeline, synth_scenes); it is not checked here."""
    contains = getattr(domain, "contains", None)
    if not (callable(contains) and getattr(domain, "convex", False)):
        return
    inside = np.asarray(contains(np.stack([start, goal])), dtype=bool)
    reason = getattr(domain, "outside_reason", None)
    for what, p, ok in ((names[0], start, inside[0]), (names[1], goal, inside[1])):
        if not ok:
            why = reason(p) if callable(reason) else None
            raise BrrtInputError(f"{what} {p.tolist()} is outside the sampling domain: {why or repr(domain)}")


@dataclass(frozen=True, eq=False)
class PlanningProblem:
    """Start and goal sphere centres and the sampling domain (validated: finite 3-vectors, a sampling domain;
    inside it when the domain is convex, i.e. exact). ``names`` is what the messages call the start and goal (a
    caller passes its own, e.g. a CLI's option names); it is not stored."""

    start: np.ndarray
    goal: np.ndarray
    domain: Domain
    names: InitVar[tuple[str, str] | None] = None

    def __post_init__(self, names: tuple[str, str] | None) -> None:
        if names is None:
            names = ("planning problem start", "planning problem goal")
        if not (isinstance(names, (tuple, list)) and len(names) == 2 and all(isinstance(n, str) and n for n in names)):
            raise BrrtInputError(f"planning problem: names must be two non-empty strings (start, goal), got {names!r}")
        s = as_point(self.start, names[0])
        g = as_point(self.goal, names[1])
        s.setflags(write=False)
        g.setflags(write=False)
        object.__setattr__(self, "start", s)
        object.__setattr__(self, "goal", g)
        if not callable(getattr(self.domain, "sample", None)):
            raise BrrtInputError(f"planning problem domain: {type(self.domain).__name__} has no sample(rng, n) method")
        check_endpoints(self.domain, s, g, tuple(names))
