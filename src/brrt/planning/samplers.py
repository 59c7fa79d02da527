"""Samplers for the one RRT* core: uniform, goal-biased (RRT*) and bottleneck-guided (b-RRT*).

Every sampler has ``sample(rng) -> (3,)`` and a batched ``sample_n(rng, n) -> (n, 3)``; the planner draws in
blocks with ``sample_n`` (the sequence is a pure function of the generator's state, so results are deterministic
given the seed). A *domain* is any object with ``sample(rng, n) -> (n, 3)`` (see :mod:`brrt.planning.problem`).
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from brrt.errors import BrrtInputError
from brrt.planning.problem import BoxDomain, Domain, as_point
from brrt.planning.settings import BottleneckSettings, GoalBiasedSettings

__all__ = [
    "BoxDomain",
    "Sampler",
    "UniformSampler",
    "GoalBiasedSampler",
    "BottleneckSampler",
    "BRANCH_UNIFORM",
    "BRANCH_GOAL",
    "BRANCH_BOTTLENECK",
    "project_to_free",
]

BRANCH_UNIFORM, BRANCH_GOAL, BRANCH_BOTTLENECK = 0, 1, 2


@runtime_checkable
class Sampler(Protocol):
    def sample(self, rng: np.random.Generator) -> np.ndarray: ...

    def sample_n(self, rng: np.random.Generator, n: int) -> np.ndarray: ...


def _check_domain(domain: Any) -> Domain:
    if not callable(getattr(domain, "sample", None)):
        raise BrrtInputError(f"sampler domain: {type(domain).__name__} has no sample(rng, n) method")
    return domain


class UniformSampler:
    """Uniform samples from the domain."""

    def __init__(self, domain: Domain) -> None:
        self.domain = _check_domain(domain)

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        return self.sample_n(rng, 1)[0]

    def sample_n(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return np.asarray(self.domain.sample(rng, int(n)), dtype=np.float64).reshape(int(n), 3)

    def branches(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        """``(samples, branch)``: the samples and which branch drew each (for tests and diagnostics)."""
        return self.sample_n(rng, n), np.full(int(n), BRANCH_UNIFORM)


class BottleneckSampler:
    """b-RRT*'s sampler (the paper's Algorithm 2).

    The paper writes the branch thresholds as ``p <= p1`` (goal), ``p1 < p <= p2`` (bottleneck), else uniform.
    We read ``p1`` and ``p2`` as the *probabilities of each branch*, not cumulative thresholds: with ``u ~ U[0,1)``
    the sample is the goal when ``u < p_goal`` (probability 0.2 by default), one of the ``K`` bottleneck points
    chosen uniformly when ``p_goal <= u < p_goal + p_bottleneck`` (probability 0.4), else uniform in the domain
    (probability 0.4). ``sigma > 0`` adds isotropic Gaussian noise to bottleneck samples. With no bottleneck
    points, the bottleneck branch falls back to uniform samples (so K=0 is plain goal-biased sampling).
    """

    def __init__(
        self,
        domain: Domain,
        goal: Any,
        bottlenecks: Any,
        p_goal: float = 0.2,
        p_bottleneck: float = 0.4,
        sigma: float = 0.0,
    ) -> None:
        self.domain = _check_domain(domain)
        self.goal = as_point(goal, "sampler goal")
        s = BottleneckSettings(p_goal=p_goal, p_bottleneck=p_bottleneck, sigma=sigma)
        self.settings = s
        b = np.asarray(bottlenecks if bottlenecks is not None else np.zeros((0, 3)), dtype=np.float64)
        if b.size == 0:
            b = np.zeros((0, 3))
        if b.ndim == 1 and b.shape == (3,):
            b = b[None]
        if b.ndim != 2 or b.shape[1] != 3:
            raise BrrtInputError(f"sampler bottlenecks: expected a (K, 3) array, got shape {b.shape}")
        if not np.all(np.isfinite(b)):
            raise BrrtInputError("sampler bottlenecks: non-finite value")
        self.bottlenecks = b

    @classmethod
    def from_settings(
        cls, domain: Domain, goal: Any, bottlenecks: Any, settings: BottleneckSettings
    ) -> "BottleneckSampler":
        """The sampler of ``settings``' probabilities and spread. ``settings.project_radius`` is not applied here:
        :func:`brrt.planning.pipeline.plan_scene` moves blocked bottlenecks into free space (:func:`project_to_free`)
        before it builds the sampler; a caller of this constructor projects them itself."""
        return cls(domain, goal, bottlenecks, settings.p_goal, settings.p_bottleneck, settings.sigma)

    def sample(self, rng: np.random.Generator) -> np.ndarray:
        return self.sample_n(rng, 1)[0]

    def sample_n(self, rng: np.random.Generator, n: int) -> np.ndarray:
        return self.branches(rng, n)[0]

    def branches(self, rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
        n = int(n)
        s = self.settings
        out = np.asarray(self.domain.sample(rng, n), dtype=np.float64).reshape(n, 3).copy()
        u = rng.random(n)
        branch = np.full(n, BRANCH_UNIFORM)
        goal = u < s.p_goal
        out[goal] = self.goal
        branch[goal] = BRANCH_GOAL
        if len(self.bottlenecks):
            bn = (u >= s.p_goal) & (u < s.p_goal + s.p_bottleneck)
            m = int(bn.sum())
            pick = rng.integers(0, len(self.bottlenecks), size=m)
            pts = self.bottlenecks[pick]
            if s.sigma > 0.0:
                pts = pts + rng.normal(0.0, s.sigma, size=pts.shape)
            out[bn] = pts
            branch[bn] = BRANCH_BOTTLENECK
        return out, branch


class GoalBiasedSampler(BottleneckSampler):
    """RRT*'s goal-biased sampler: the goal with probability ``p_goal`` (0.1), else uniform in the domain.

    It is the bottleneck sampler with no bottleneck points (a variant is configuration, not a copy).
    """

    def __init__(self, domain: Domain, goal: Any, p_goal: float = 0.1) -> None:
        super().__init__(domain, goal, None, p_goal=p_goal, p_bottleneck=0.0, sigma=0.0)

    @classmethod
    def from_goal_settings(cls, domain: Domain, goal: Any, settings: GoalBiasedSettings) -> "GoalBiasedSampler":
        return cls(domain, goal, settings.p_goal)


def _sphere_directions(n: int) -> np.ndarray:
    """``n`` unit vectors spread evenly over the sphere (a Fibonacci lattice; deterministic)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = np.pi * (1.0 + 5.0**0.5) * i
    rho = np.sqrt(1.0 - z * z)
    return np.stack([rho * np.cos(phi), rho * np.sin(phi), z], axis=1)


def project_to_free(points: Any, checker: Any, radius: float, *, domain: Any = None, start: Any = None,
                    goal: Any = None, shell: float = 0.01, directions: int = 64,
                    blocked: Any = None) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Move each point where the tool sphere collides to the nearest free point within ``radius`` (m).

    The search is on shells ``shell, 2 shell, ...`` m around the point, ``directions`` evenly spread points each
    (one batched ``checker.points_free`` call for all of them); the first shell with a free point that lies in
    ``domain`` (when it has ``contains``) wins, and of its free points the one nearest the start-goal segment
    (when given; a bottleneck lies between them), else the first. A point with no free candidate is kept as it
    is. ``blocked`` (K,): which points collide, when the caller has checked already (else checked here).
    Returns ``(points (K, 3), moved (K,) distances in m, 0 for the points left alone)``.
    """
    b = np.array(points, dtype=np.float64).reshape(-1, 3)
    moved = np.zeros(len(b))
    if len(b) == 0 or not radius > 0:
        return b, moved
    if blocked is None:
        bad = ~np.asarray(checker.points_free(b), dtype=bool)
    else:
        bad = np.asarray(blocked, dtype=bool).reshape(-1)
        if bad.shape != (len(b),):
            raise ValueError(f"project_to_free: blocked has {bad.size} flags for {len(b)} points")
    if not bad.any():
        return b, moved
    radii = np.arange(1, int(np.floor(radius / shell + 1e-9)) + 1) * shell
    offsets = (radii[:, None, None] * _sphere_directions(int(directions))[None]).reshape(-1, 3)
    segment = None
    if start is not None and goal is not None:
        s0, g0 = np.asarray(start, dtype=np.float64).reshape(3), np.asarray(goal, dtype=np.float64).reshape(3)
        segment = (s0, g0 - s0)
    for i in np.nonzero(bad)[0]:
        cand = b[i] + offsets
        ok = np.asarray(checker.points_free(cand), dtype=bool)
        if domain is not None and callable(getattr(domain, "contains", None)):
            ok &= np.asarray(domain.contains(cand), dtype=bool)
        if not ok.any():
            continue
        first_shell = int(np.nonzero(ok)[0][0]) // int(directions)
        sel = np.nonzero(ok[first_shell * directions : (first_shell + 1) * directions])[0] + first_shell * directions
        j = int(sel[0])
        if segment is not None:
            s0, d = segment
            t = np.clip((cand[sel] - s0) @ d / max(float(d @ d), 1e-12), 0.0, 1.0)
            j = int(sel[np.argmin(np.linalg.norm(cand[sel] - (s0 + t[:, None] * d), axis=1))])
        moved[i] = float(np.linalg.norm(cand[j] - b[i]))
        b[i] = cand[j]
    return b, moved
