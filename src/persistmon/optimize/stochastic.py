"""The stochastic comparison algorithm (thesis chapter 4; Bao & Cassandras, JOTA 91(3), 1996).

Two seeded sample sets of starts: the first gives the incumbent, the second the candidates.
Each start is descended locally; a candidate replaces the incumbent with probability
``p = P[J(candidate) < J(incumbent)]``: 1 or 0 when J is exact (``repeats = 0``), or the
observed frequency over ``repeats`` noisy comparisons when J is estimated with noise
(``noise = sigma``: every comparison redraws each target's growth rate as
``A_m exp(sigma xi)``, ``xi ~ N(0, 1)``, the two trajectories sharing the draw).
"""

from __future__ import annotations

import numpy as np

from ..problem import Problem
from .base import LocalResult


def noisy_cost(problem: Problem, z: np.ndarray, growth: np.ndarray) -> float:
    p = replace_growth(problem, growth)
    return p.cost(z)


def replace_growth(problem: Problem, growth: np.ndarray) -> Problem:
    other = object.__new__(Problem)
    other.__dict__.update(problem.__dict__)
    other.growth = np.asarray(growth, dtype=float)
    return other


def compare(problem: Problem, incumbent: LocalResult, candidate: LocalResult,
            rng: np.random.Generator, repeats: int, noise: float) -> float:
    """``p = P[J(candidate) < J(incumbent)]``."""
    if repeats <= 0 or noise <= 0:
        return 1.0 if candidate.cost < incumbent.cost else 0.0
    wins = 0
    for _ in range(repeats):
        growth = problem.growth * np.exp(noise * rng.standard_normal(problem.growth.shape))
        wins += noisy_cost(problem, candidate.z, growth) < noisy_cost(problem, incumbent.z, growth)
    return wins / repeats


def stochastic_comparison(problem: Problem, incumbent: LocalResult, candidates: list[LocalResult],
                          rng: np.random.Generator, repeats: int = 0, noise: float = 0.0):
    """Run the comparisons in order; returns the final incumbent and the decision log."""
    log = []
    for i, cand in enumerate(candidates):
        p = compare(problem, incumbent, cand, rng, repeats, noise)
        take = bool(rng.random() < p) if 0.0 < p < 1.0 else p >= 1.0
        log.append({"comparison": i, "incumbent_cost": incumbent.cost,
                    "candidate_cost": cand.cost, "p": p, "replaced": take})
        if take and cand.feasible:
            incumbent = cand
    return incumbent, log


__all__ = ["compare", "noisy_cost", "replace_growth", "stochastic_comparison"]
