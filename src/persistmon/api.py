"""The public functions: cost, gradient and positions of a scenario's trajectories.

The parameter vector ``x`` is flat float64: agent 0's public parameters, then agent 1's, ...,
named by :func:`parameter_names`. Fourier parameters are in the thesis' amplitude-and-phase
form (eq. 3.3-3.4). A vector of the wrong shape, or with a NaN or infinite value, is a
``ValueError`` that names the first bad parameter.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .problem import Problem
from .scenario import Scenario


def _problem(scenario: Scenario) -> Problem:
    return Problem(scenario)


def parameter_names(scenario: Scenario) -> list[str]:
    """Names of the parameters, in vector order, e.g. ``"agent0.ax_1"``."""
    return _problem(scenario).public_names


def initial_parameters(scenario: Scenario, seed: int | None = 0) -> NDArray[np.float64]:
    """A seeded start that keeps every curve inside the mission (scenario ``initial`` values
    are used where given)."""
    prob = _problem(scenario)
    return prob.to_public(prob.initial(seed))


def cost(scenario: Scenario, x: ArrayLike) -> float:
    """``J = int_0^T sum_m Q_m dt`` (eq. 3.10) of the trajectories with parameters ``x``."""
    prob = _problem(scenario)
    return prob.cost(prob.to_internal(prob.check_public(x)))


def cost_and_gradient(scenario: Scenario, x: ArrayLike) -> tuple[float, NDArray[np.float64]]:
    """``J`` and its exact gradient in ``x`` (IPA, docs/model.md#ipa-gradient);
    ``g.shape == x.shape``."""
    prob = _problem(scenario)
    x = prob.check_public(x)
    J, gz = prob.cost_and_gradient(prob.to_internal(x))
    return J, prob.gradient_to_public(x, gz)


def positions(scenario: Scenario, x: ArrayLike) -> NDArray[np.float64]:
    """Agent positions at ``t_k = k dt``, shape ``(N, K+1, 2)``, ``K = round(T/dt)``."""
    prob = _problem(scenario)
    return prob.positions(prob.to_internal(prob.check_public(x)))


def simulate_uncertainty(scenario: Scenario, x: ArrayLike) -> NDArray[np.float64]:
    """Every target's uncertainty ``Q_m(t_k)``, shape ``(K+1, M)``."""
    prob = _problem(scenario)
    return prob.uncertainty(prob.to_internal(prob.check_public(x)))
