"""Second-order dynamics: ``max_acceleration`` on an agent, the discrete-acceleration penalty
(exact gradient), the feasibility check, and a double integrator that flies the result."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest
from scipy.interpolate import CubicSpline

from persistmon.costs import (
    AccelerationPenalty,
    Objective,
    acceleration_ratio,
    discrete_acceleration,
    feasibility,
    max_acceleration_ratio,
)
from persistmon.errors import ScenarioError
from persistmon.optimize import optimize
from persistmon.problem import Problem
from persistmon.scenario import parse_scenario


def _data(max_acceleration=None, horizon=20.0, time_step=0.01, trajectory="spline",
          agents=1, **family):
    family = family or ({"control_points": 8} if trajectory == "spline" else {})
    agent = {"sensing_radius": 1.0, "speed": 1.0, "trajectory": trajectory, **family}
    if max_acceleration is not None:
        agent["max_acceleration"] = max_acceleration
    return {"mission": {"width": 6.0, "height": 6.0, "horizon": horizon, "time_step": time_step},
            "uncertainty": {"growth_rate": 0.1, "reduction_rate": 3.0, "initial": 1.0},
            "target_grid": {"x": [1.0, 5.0], "y": [1.0, 5.0], "shape": [3, 3]},
            "agents": [dict(agent) for _ in range(agents)]}


def _with_limit(scn, limit):
    """The same scenario, every agent limited to ``limit``."""
    return dataclasses.replace(scn, agents=tuple(dataclasses.replace(a, max_acceleration=limit)
                                                 for a in scn.agents))


# -- the scenario field ----------------------------------------------------------------------

def test_max_acceleration_is_read_defaults_to_none_and_pickles():
    scn = parse_scenario(_data(max_acceleration=2.5), "m.toml")
    assert scn.agents[0].max_acceleration == 2.5
    assert parse_scenario(_data()).agents[0].max_acceleration is None
    assert "max_acceleration" not in scn.agents[0].options
    again = pickle.loads(pickle.dumps(scn))
    assert again == scn and again.agents[0].max_acceleration == 2.5


@pytest.mark.parametrize("value, problem", [(0.0, "must be > 0"), (-1.0, "must be > 0"),
                                            ("fast", "must be a number"),
                                            (float("inf"), "must be finite"),
                                            (True, "must be a number")])
def test_max_acceleration_is_validated(value, problem):
    with pytest.raises(ScenarioError) as err:
        parse_scenario(_data(max_acceleration=value), "m.toml")
    message = str(err.value)
    assert message.startswith("m.toml: agents[0].max_acceleration ")
    assert problem in message and "\n" not in message


# -- the measure -----------------------------------------------------------------------------

@pytest.mark.parametrize("radius, speed", [(1.5, 1.0), (0.8, 2.0)])
def test_acceleration_on_a_circle_is_v2_over_r_to_second_order(radius, speed):
    """Points a step ``theta = v dt / R`` apart on a circle: ``|a| = v^2/R (1 - theta^2/12 +
    ...)``; the error falls four-fold when dt halves."""
    errors = []
    for dt in (0.02, 0.01):
        data = _data(max_acceleration=1.0, horizon=6.0, time_step=dt, trajectory="ellipse")
        data["agents"][0]["speed"] = speed
        prob = Problem(parse_scenario(data))
        z = prob.to_internal(np.array([3.0, 3.0, radius, radius, 0.3, 0.0]))
        pos = prob.positions(z)
        a = np.linalg.norm(discrete_acceleration(pos, dt), axis=-1)
        exact = speed**2 / radius
        err = np.max(np.abs(a / exact - 1.0))
        theta = speed * dt / radius
        assert err <= theta**2 / 12 * 1.01 + 1e-8
        assert err >= theta**2 / 12 * 0.99  # the O(dt^2) term is really there
        errors.append(err)
        # the ratio the feasibility check reports
        assert max_acceleration_ratio(prob, pos) == pytest.approx(exact, rel=2 * theta**2)
    assert errors[0] / errors[1] == pytest.approx(4.0, rel=0.02)


def test_no_limit_no_term_and_nothing_reported():
    prob = Problem(parse_scenario(_data()))
    pos = prob.positions(prob.initial(0))
    assert acceleration_ratio(prob, pos) is None
    f = feasibility(prob, pos)
    assert f["max_acceleration_ratio"] is None and f["acceleration_ok"]
    value, grad = AccelerationPenalty().evaluate(prob, pos, True)
    assert value == 0.0 and not grad.any()


def test_an_agent_without_a_limit_is_not_checked():
    scn = parse_scenario(_data(agents=2))
    scn = dataclasses.replace(scn, agents=(dataclasses.replace(scn.agents[0],
                                                                max_acceleration=0.01),
                                           scn.agents[1]))
    prob = Problem(scn)
    pos = prob.positions(prob.initial(0))
    ratio = acceleration_ratio(prob, pos)
    # column k is step k; step 0 counts only for an agent with a start_heading
    assert ratio.shape == (2, prob.steps)
    assert ratio[0].max() > 1 and not ratio[1].any() and not ratio[:, 0].any()
    f = feasibility(prob, pos)
    assert not f["acceleration_ok"] and "acceleration" in f["violated"] and not f["feasible"]


# -- the penalty's exact gradient ------------------------------------------------------------

def _active_problem(agents=2, horizon=12.0):
    """Short horizon (J and the positions are smooth in z); the limit is set so the penalty
    is active on part of the curves only."""
    prob = Problem(parse_scenario(_data(horizon=horizon, agents=agents)))
    z = prob.initial(3)
    pos = prob.positions(z)
    a = np.linalg.norm(discrete_acceleration(pos, prob.time_step), axis=-1)
    limit = float(np.percentile(a, 60))
    prob = Problem(_with_limit(prob.scenario, limit))
    return prob, z, pos


def _rel(fd, an):
    return abs(fd - an) / max(abs(fd), abs(an))


def test_penalty_gradient_in_positions_matches_central_differences():
    prob, _, pos = _active_problem()
    term = AccelerationPenalty(margin=0.05)
    value, G = term.evaluate(prob, pos, True)
    assert value > 0
    active = np.mean(acceleration_ratio(prob, pos) > 0.95)
    assert 0.2 < active < 0.8  # active on part of the curves: the max(0, .) kinks are tested
    # smooth directions (a few harmonics over the horizon, like a parameter change): white
    # noise moves every a_k by ~h / dt^2 and puts central differences across the max(0, .)
    # kinks of many steps at once, which says nothing about the gradient
    # (h = 1e-4 spreads over all steps: ~1e-6 per entry; smaller h only adds round-off)
    rng = np.random.default_rng(0)
    h = 1e-4
    phase = np.linspace(0.0, 2 * np.pi, pos.shape[1])[None, :, None]
    for _ in range(6):
        c = rng.normal(size=(5,) + pos.shape[:1] + (1, 2))
        p = rng.uniform(0, 2 * np.pi, size=c.shape)
        d = sum(c[j] * np.sin((j + 1) * phase + p[j]) for j in range(5))
        d /= np.linalg.norm(d)
        fd = (term.evaluate(prob, pos + h * d, False)[0]
              - term.evaluate(prob, pos - h * d, False)[0]) / (2 * h)
        assert _rel(fd, float(np.sum(G * d))) <= 1e-5
    # single entries, including the first and last steps (one-sided stencil); one entry
    # moves a_k by h / dt^2, so h is small (the cubic term is ~h^2 / dt^6)
    h = 1e-9
    n, K = 0, pos.shape[1] - 1
    k_active = int(np.argmax(acceleration_ratio(prob, pos)[n]))  # column k is step k
    scale = np.abs(G).max()
    for k in (0, 1, k_active - 1, k_active, k_active + 1, K - 1, K):
        for c in (0, 1):
            e = np.zeros_like(pos)
            e[n, k, c] = 1.0
            fd = (term.evaluate(prob, pos + h * e, False)[0]
                  - term.evaluate(prob, pos - h * e, False)[0]) / (2 * h)
            an = G[n, k, c]
            assert abs(fd - an) <= 1e-5 * max(abs(fd), abs(an)) + 1e-7 * scale, (k, c, fd, an)


def test_penalty_gradient_in_parameters_matches_central_differences():
    prob, z, _ = _active_problem()
    obj = Objective(prob, [(1.0, AccelerationPenalty(margin=0.05))])
    value, g = obj.value_and_gradient(z)
    assert value > 0
    rng = np.random.default_rng(1)
    h = 1e-6
    errors = []
    for _ in range(6):
        d = rng.normal(size=z.shape)
        d /= np.linalg.norm(d)
        fd = (obj.evaluate(z + h * d, False).value - obj.evaluate(z - h * d, False).value) / (2 * h)
        errors.append(_rel(fd, float(g @ d)))
    assert max(errors) <= 1e-5, errors


def test_objective_has_the_acceleration_term_only_with_a_limit():
    from persistmon.optimize.base import Context

    free = Problem(parse_scenario(_data()))
    names = [t.name for _, t in Context(free).objective().terms]
    assert "acceleration" not in names
    limited = Problem(parse_scenario(_data(max_acceleration=1.0)))
    terms = dict((t.name, (w, t)) for w, t in Context(limited).objective().terms)
    w, term = terms["acceleration"]
    assert w > 0 and 0 < term.margin < 0.5


@pytest.mark.slow
def test_jax_objective_has_the_same_acceleration_penalty():
    """lbfgsb-jax differentiates its own copy of the objective: same value and gradient."""
    from persistmon.optimize import alternatives as alt
    from persistmon.optimize.base import Context

    data = _data(horizon=8.0, trajectory="fourier", agents=2, order=2)
    prob = Problem(parse_scenario(data))
    z = prob.initial(3)
    a = np.linalg.norm(discrete_acceleration(prob.positions(z), prob.time_step), axis=-1)
    scn = prob.scenario
    # agent 0 limited so the penalty is active, agent 1 unlimited
    scn = dataclasses.replace(scn, agents=(dataclasses.replace(
        scn.agents[0], max_acceleration=float(np.percentile(a[0], 60))), scn.agents[1]))
    prob = Problem(scn)
    obj = Context(prob).objective(z_scale=z)
    ev = obj.evaluate(z)
    assert ev.parts["acceleration"] > 0
    value, grad, _, _ = alt.JaxObjective(prob, obj.terms, z).evaluate(z)
    assert value == pytest.approx(ev.value, rel=1e-10)
    assert np.linalg.norm(grad - ev.gradient) <= 1e-8 * np.linalg.norm(ev.gradient)


# -- an optimized plan, and a double integrator that flies it ---------------------------------

A_MAX = 1.0


@pytest.fixture(scope="module")
def plans():
    """The optimum without a limit, and with ``max_acceleration = 1`` (one agent, spline)."""
    free = parse_scenario(_data())
    limited = parse_scenario(_data(max_acceleration=A_MAX))
    return optimize(free, "default", seed=0, starts=1), optimize(limited, "default", seed=0,
                                                                 starts=1)


@pytest.mark.slow
def test_the_limit_binds_and_the_optimized_plan_respects_it(plans):
    free, limited = plans
    # measured against the same limit, the unconstrained optimum is not flyable...
    check = Problem(_with_limit(free.scenario, A_MAX))
    free_ratio = max_acceleration_ratio(check, free.positions)
    assert free_ratio > 2.0
    assert not feasibility(check, free.positions)["feasible"]
    # ...the constrained one is, at every simulation step, and says so
    ratio = limited.feasibility["max_acceleration_ratio"]
    assert ratio == max_acceleration_ratio(Problem(limited.scenario), limited.positions)
    assert ratio <= 1.0 + 1e-6
    assert limited.feasible and limited.feasibility["acceleration_ok"]
    # and it pays a bounded price in coverage
    assert limited.cost <= 1.25 * free.cost
    data = limited.to_dict()["feasibility"]
    assert data["max_acceleration_ratio"] == ratio and data["acceleration_ok"] is True


def track(positions: np.ndarray, dt: float, a_max: float, substeps: int = 10,
          omega: float = 4.0, zeta: float = 1.0) -> tuple[float, float]:
    """Fly a point mass ``x'' = u``, ``|u| <= a_max`` (the command saturated to that norm),
    along a plan ``positions`` ``(K+1, 2)`` at ``t_k = k dt``: PD on the reference (a cubic
    spline through the plan) plus the plan's discrete acceleration as feedforward, started on
    the plan, semi-implicit Euler with step ``dt / substeps``. Returns the largest distance
    from the reference and the share of substeps where the command saturated."""
    K = positions.shape[0] - 1
    ref = CubicSpline(np.arange(K + 1) * dt, positions)
    h = dt / substeps
    t = np.arange(K * substeps + 1) * h
    s, sdot = ref(t), ref(t, 1)
    a = discrete_acceleration(positions[None], dt)[0]
    a = np.vstack([a[:1], a, a[-1:]])  # steps 0..K
    ff = np.column_stack([np.interp(t / dt, np.arange(K + 1), a[:, c]) for c in (0, 1)])
    kp, kd = omega**2, 2.0 * zeta * omega
    x, v = s[0].copy(), sdot[0].copy()
    worst, saturated = 0.0, 0
    for i in range(K * substeps):
        u = ff[i] + kp * (s[i] - x) + kd * (sdot[i] - v)
        norm = float(np.hypot(u[0], u[1]))
        if norm > a_max:
            u *= a_max / norm
            saturated += 1
        v = v + h * u
        x = x + h * v
        worst = max(worst, float(np.hypot(*(x - s[i + 1]))))
    return worst, saturated / (K * substeps)


def test_a_double_integrator_flies_the_constrained_plan_and_not_the_free_one(plans):
    free, limited = plans
    dt, r = limited.time_step, limited.scenario.agents[0].sensing_radius
    error, saturated = track(limited.positions[0], dt, A_MAX)
    assert error < 0.05 * r
    assert saturated < 0.01
    # the contrast: the same controller, same limit, on the unconstrained optimum
    free_error, free_saturated = track(free.positions[0], dt, A_MAX)
    assert free_error > 0.25 * r and free_error > 20 * error
    assert free_saturated > 0.1
