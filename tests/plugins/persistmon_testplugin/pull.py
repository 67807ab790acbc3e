"""A cost term outside persistmon: a quadratic pull of every agent towards a point.

``J_pull = dt sum_{n,k} ||s_n(t_k) - p||^2``, exact gradient ``2 dt (s_n(t_k) - p)`` in the
positions; persistmon's pullback turns it into the gradient in the trajectory parameters.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from persistmon.costs import CostTerm, register_cost


@dataclass(frozen=True)
class Pull(CostTerm):
    """``dt sum ||s - p||^2`` with ``p = (x, y)`` (None: the mission's centre)."""

    x: float | None = None
    y: float | None = None
    name: str = "pull"

    def point(self, problem):
        return np.array([problem.width / 2 if self.x is None else self.x,
                         problem.height / 2 if self.y is None else self.y])

    def evaluate(self, problem, positions, gradient):
        rel = positions - self.point(problem)
        dt = problem.time_step
        value = float(dt * np.sum(rel * rel))
        return value, (2.0 * dt * rel if gradient else None)


@register_cost("pull", "every agent pulled towards a point (options x, y; default: the "
                       "mission's centre), dt sum ||s - p||^2", options={"x": None, "y": None})
def pull(options, radius_scale):
    """The cost ``pull`` from its options (it has no sensing radius to widen)."""
    return Pull(options["x"], options["y"])
