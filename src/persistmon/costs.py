"""Cost terms: each gives its value and its exact derivative in the agents' positions.

Every term is a function of the positions ``s_n(t_k)`` alone, so one sensitivity pullback
(:meth:`persistmon.motion.Motion.sensitivity_pullback`) turns any weighted sum of terms into
an exact gradient in the trajectory parameters (pymoo's ``_evaluate(x, out)`` in spirit).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import DegenerateTrajectoryError
from .motion import Motion
from .trajectories.base import Array
from .uncertainty import cost_and_position_gradient, cost_from_positions


class CostTerm(ABC):
    """One term of an objective: ``value, dvalue/dpositions`` from positions ``(N, K+1, 2)``."""

    name: str = "term"

    @abstractmethod
    def evaluate(self, problem, positions: Array, gradient: bool) -> tuple[float, Array | None]:
        """The value, and (if ``gradient``) its derivative in the positions."""


@dataclass(frozen=True)
class Coverage(CostTerm):
    """The uncertainty cost ``J = int_0^T sum_m Q_m dt`` (eq. 3.10).

    ``radius_scale`` widens every sensing radius (a continuation: far targets then give a
    gradient signal; 1 is the real problem).
    """

    radius_scale: float = 1.0
    name: str = "uncertainty"

    def evaluate(self, problem, positions, gradient):
        args, kw = problem.sensing(self.radius_scale)
        if not gradient:
            return cost_from_positions(positions, *args, **kw), None
        return cost_and_position_gradient(positions, *args, **kw)


@dataclass(frozen=True)
class MissionBoundary(CostTerm):
    """Penalty ``dt sum_{n,k} d_{n,k}^2``, ``d`` how far ``s_n(t_k)`` is outside the mission
    shrunk by ``margin`` (zero inside): keeps trajectories in the mission (section 3.3)."""

    margin: float = 0.0
    name: str = "boundary"

    def evaluate(self, problem, positions, gradient):
        lo = self.margin
        hi = np.array([problem.width, problem.height]) - self.margin
        below = np.minimum(positions - lo, 0.0)
        above = np.maximum(positions - hi, 0.0)
        viol = below + above
        dt = problem.time_step
        value = float(dt * np.sum(viol * viol))
        return value, (2.0 * dt * viol if gradient else None)


@dataclass
class ObjectiveValue:
    value: float
    gradient: Array | None
    parts: dict[str, float]
    positions: Array
    motions: tuple[Motion, ...] = field(repr=False, default=())


class Objective:
    """``sum_i w_i term_i`` of a :class:`~persistmon.problem.Problem`'s trajectories, with its
    exact gradient in the internal parameters; counts evaluations."""

    def __init__(self, problem, terms: Sequence[tuple[float, CostTerm]]):
        self.problem = problem
        self.terms = list(terms)
        self.evaluations = 0

    def evaluate(self, z: Array, gradient: bool = True) -> ObjectiveValue:
        self.evaluations += 1
        motions = self.problem.fly(z)
        pos = np.stack([m.position for m in motions])
        total = 0.0
        parts: dict[str, float] = {}
        G = np.zeros_like(pos) if gradient else None
        for w, term in self.terms:
            if w == 0.0:
                continue
            v, g = term.evaluate(self.problem, pos, gradient)
            parts[term.name] = v
            total += w * v
            if gradient:
                G += w * g
        grad = self.problem.pullback(motions, G) if gradient else None
        return ObjectiveValue(total, grad, parts, pos, motions)

    def value_and_gradient(self, z: Array) -> tuple[float, Array]:
        ev = self.evaluate(z, True)
        return ev.value, ev.gradient

    def safe_value_and_gradient(self, z: Array, fallback: float) -> tuple[float, Array]:
        """As :meth:`value_and_gradient`, but a degenerate curve (zero length) gives
        ``fallback`` and a zero gradient, so line searches back off instead of failing."""
        try:
            return self.value_and_gradient(z)
        except DegenerateTrajectoryError:
            return float(fallback), np.zeros(self.problem.size)


def inside_mission(problem, positions: Array, tol: float = 1e-9) -> tuple[bool, float]:
    """Whether every position lies in the mission rectangle, and the worst violation."""
    hi = np.array([problem.width, problem.height])
    worst = float(max(np.max(-positions), np.max(positions - hi), 0.0))
    return worst <= tol, worst
