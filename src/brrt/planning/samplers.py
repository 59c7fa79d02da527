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
