"""J against independent numbers: the circles of docs/model.md#reference-values, convergence
in dt, a stored value for a fixed scenario, and a pure-numpy fine-step evaluation of the same
curves."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import persistmon as pm
from persistmon import Agent, Mission, Scenario, Target
from persistmon import uncertainty as unc

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

GRID = np.array([[x, y] for y in range(1, 6) for x in range(1, 6)], dtype=float)
GROWTH = np.full(25, 0.1)
REDUCTION = 3.0
Q0 = np.ones(25)
HORIZON = 100.0

#: docs/model.md#reference-values: J at dt = 0.01, at dt = 0.001, and converged
SINGLE = (5793.668, 5793.714, 5793.715)
MULTI = (3292.236, 3292.298, 3292.298)

#: the first agent of docs/model.md#reference-values in the thesis' Fourier form (order 1, fy = 1)
CIRCLE_FOURIER = [3.0, 3.0, 2.0, 2.0, np.pi / 2, 0.0, 1.0]
#: the second one as an ellipse: centre (3, 3), radius 1, clockwise, starting at angle pi
CIRCLE_ELLIPSE = [3.0, 3.0, 1.0, -1.0, 0.0, np.pi]


def circle(centre, radius, th0, direction, dt, horizon=HORIZON):
    """Exact positions on a circle flown at speed 1, shape (K+1, 2)."""
    t = np.arange(int(round(horizon / dt)) + 1) * dt
    th = th0 + direction * t / radius
    return np.column_stack([centre[0] + radius * np.cos(th), centre[1] + radius * np.sin(th)])


def exact_cost(dt, agents):
    pos = np.stack([circle((3.0, 3.0), *a, dt) for a in agents])
    return unc.cost_from_positions(pos, GRID, GROWTH, REDUCTION, Q0, np.ones(len(agents)), dt)


ONE = [(2.0, 0.0, +1)]
TWO = [(2.0, 0.0, +1), (1.0, np.pi, -1)]


def grid_scenario(agents, horizon=HORIZON, time_step=0.01):
    targets = tuple(Target(float(x), float(y), 0.1, 1.0) for x, y in GRID)
    return Scenario(Mission(6.0, 6.0, horizon, time_step), targets=targets,
                    agents=tuple(agents), reduction_rate=REDUCTION)


FOURIER_1 = Agent(1.0, 1.0, "fourier", options={"order": 1})
ELLIPSE = Agent(1.0, 1.0, "ellipse")


# -- docs/model.md#reference-values, from exact positions ---------------------------------------

def test_reference_single_circle_exact_positions():
    assert exact_cost(0.01, ONE) == pytest.approx(SINGLE[0], abs=1e-3)
    assert exact_cost(0.001, ONE) == pytest.approx(SINGLE[1], abs=2e-3)


def test_reference_two_circles_exact_positions():
    assert exact_cost(0.01, TWO) == pytest.approx(MULTI[0], abs=1e-3)
    assert exact_cost(0.001, TWO) == pytest.approx(MULTI[1], abs=2e-3)


def test_reference_circles_reach_zero_uncertainty():
    """The cases of docs/model.md#reference-values exercise the boundary Q = 0."""
    pos = circle((3.0, 3.0), 2.0, 0.0, 1, 0.01)[None]
    Q = unc.uncertainty_history(pos, GRID, GROWTH, REDUCTION, Q0, np.ones(1), 0.01)
    assert np.sum(np.any(Q == 0.0, axis=0)) >= 8


# -- docs/model.md#reference-values, through the engine -----------------------------------------

def test_reference_single_circle_through_the_engine():
    scn = grid_scenario([FOURIER_1])
    assert pm.cost(scn, CIRCLE_FOURIER) == pytest.approx(SINGLE[0], abs=0.01)
    # the positions are the circle's, to the accuracy of the arc-length inversion
    np.testing.assert_allclose(pm.positions(scn, CIRCLE_FOURIER)[0],
                               circle((3.0, 3.0), 2.0, 0.0, 1, 0.01), atol=1e-9)


def test_reference_two_circles_through_the_engine():
    scn = grid_scenario([FOURIER_1, ELLIPSE])
    x = CIRCLE_FOURIER + CIRCLE_ELLIPSE
    assert pm.cost(scn, x) == pytest.approx(MULTI[0], abs=0.02)
    np.testing.assert_allclose(pm.positions(scn, x)[1],
                               circle((3.0, 3.0), 1.0, np.pi, -1, 0.01), atol=1e-9)


def test_cost_converges_at_second_order():
    """Differences to the converged 5793.715 shrink monotonically, by about 4 per halving."""
    errors = []
    for dt in (0.04, 0.02, 0.01, 0.005):
        J = pm.cost(grid_scenario([FOURIER_1], time_step=dt), CIRCLE_FOURIER)
        errors.append(abs(J - SINGLE[2]))
    errors = np.array(errors)
    assert np.all(np.diff(errors) < 0), errors
    ratios = errors[:-1] / errors[1:]
    assert np.all((ratios > 3.0) & (ratios < 5.5)), ratios


# -- a stored number: any change that moves J is seen ---------------------------------------------

STORED_X = [2.5, 3.0, 1.5, 0.3, 1.8, 0.2, 1.6, 0.4, 0.0, 1.1, 1.0,
            3.6, 3.2, 1.2, 0.25, 1.4, 0.15, -0.5, 2.0, 0.7, -1.2, 1.3]
STORED_J = 373.230625560
STORED_GRADIENT = [14.62201607, -1.64541188, -64.688679, 17.36804478, -49.20930609,
                   52.91105444, -14.35896532, -11.70019551, 58.50383141, -5.6397864,
                   -106.27818951, -80.82110294, 48.78384818, 5.4137289, 16.92815215,
                   16.94175403, 5.27437413, 9.45633122, 3.03048494, -42.99910523,
                   -3.74481984, 73.37237492]


@pytest.fixture(scope="module")
def stored_scenario():
    fourier_2 = Agent(1.0, 1.0, "fourier", options={"order": 2})
    return grid_scenario([fourier_2, fourier_2], horizon=20.0)


def test_stored_cost(stored_scenario):
    assert pm.parameter_names(stored_scenario)[:4] == [
        "agent0.ax_0", "agent0.ay_0", "agent0.ax_1", "agent0.ax_2"]
    assert pm.cost(stored_scenario, STORED_X) == pytest.approx(STORED_J, rel=1e-9)


def test_stored_gradient(stored_scenario):
    J, g = pm.cost_and_gradient(stored_scenario, STORED_X)
    assert J == pytest.approx(STORED_J, rel=1e-9)
    np.testing.assert_allclose(g, STORED_GRADIENT, rtol=1e-6, atol=1e-6)


# -- an independent fine-step evaluation ---------------------------------------------------------

def numpy_cost(positions, targets, growth, reduction, q0, radius, dt):
    """J by plain numpy: joint detection ``P = 1 - prod_n max(0, 1 - D/r)`` complement, the
    Lindley recursion with the trapezoid rule in P, the trapezoid rule in time.

    The recursion ``Q_{k+1} = max(0, Q_k + x_k)`` is evaluated in closed form,
    ``Q_k = S_k - min(-Q_0, min_{j <= k} S_j)`` with ``S_k = x_0 + ... + x_{k-1}``
    (Lindley's identity), vectorized over the targets and the steps.
    """
    d = np.sqrt(((positions[:, :, None, :] - targets[None, None]) ** 2).sum(-1))  # (N, K+1, M)
    miss = np.prod(np.minimum(1.0, d / radius[:, None, None]), axis=0)  # (K+1, M)
    P = 1.0 - miss
    x = dt * (growth - reduction * 0.5 * (P[:-1] + P[1:]))  # (K, M)
    S = np.vstack([np.zeros(len(targets)), np.cumsum(x, axis=0)])
    Q = S - np.minimum(-q0, np.minimum.accumulate(S, axis=0))
    return dt * (Q.sum() - 0.5 * (Q[0].sum() + Q[-1].sum())), Q


def numpy_args(scn):
    return (scn.target_positions, scn.growth_rates, scn.reduction_rate,
            scn.initial_uncertainty, np.array([a.sensing_radius for a in scn.agents]),
            scn.mission.time_step)


def test_numpy_cost_is_the_kernel():
    """The numpy evaluation is the scheme of the compiled kernel (same dt, same positions)."""
    scn = grid_scenario([FOURIER_1, ELLIPSE], horizon=30.0)
    x = CIRCLE_FOURIER + [3.2, 2.9, 1.1, -0.9, 0.3, 2.0]
    pos = pm.positions(scn, x)
    J, Q = numpy_cost(pos, *numpy_args(scn))
    assert J == pytest.approx(pm.cost(scn, x), rel=1e-9)
    np.testing.assert_allclose(Q, pm.simulate_uncertainty(scn, x), atol=1e-9)
    assert np.any(Q[1:] == 0.0)


@pytest.mark.slow
def test_fine_step_numpy_agrees():
    scn = pm.load_scenario(EXAMPLES / "thesis-multi-agent.toml")
    assert (scn.mission.horizon, scn.mission.time_step, len(scn.agents)) == (100.0, 0.01, 2)
    x = pm.initial_parameters(scn, seed=0)
    J = pm.cost(scn, x)
    fine = dataclasses.replace(scn, mission=dataclasses.replace(scn.mission, time_step=0.001))
    pos = pm.positions(fine, x)
    assert pos.shape == (2, 100_001, 2)
    J_fine, _ = numpy_cost(pos, *numpy_args(fine))
    assert J == pytest.approx(J_fine, rel=5e-3)
