"""Finite differences, JAX and CMA-ES as alternatives to the IPA gradient (comparison study)."""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest

import persistmon as pm
from persistmon.costs import Coverage, Objective, inside_mission
from persistmon.optimize import alternatives as alt
from persistmon.optimize import optimize
from persistmon.optimize.base import Context
from persistmon.problem import Problem


def shortened(horizon, time_step=0.01, path="examples/thesis-multi-agent.toml"):
    scn = pm.load_scenario(path)
    return dataclasses.replace(scn, mission=dataclasses.replace(scn.mission, horizon=horizon,
                                                                time_step=time_step))


@pytest.fixture(scope="module")
def short():
    """The thesis two-agent grid, T = 10 s: J is smooth along most directions
    (docs/model.md#where-j-is-not-smooth)."""
    return shortened(10.0)


@pytest.fixture(scope="module")
def small():
    return shortened(20.0, 0.02)


def test_fd_gradient_matches_ipa(short):
    P = Problem(short)
    z = P.initial(0)
    obj = Objective(P, [(1.0, Coverage())])
    g_fd = alt.fd_gradient(obj, z)
    assert obj.evaluations == 2 * P.size
    _, g_ipa = P.cost_and_gradient(z)
    assert np.linalg.norm(g_fd - g_ipa) <= 1e-5 * np.linalg.norm(g_ipa)


def test_fd_gradient_of_the_penalized_objective(short):
    """The objective the optimizers see (J + boundary penalty), from a start that leaves the
    mission so the penalty is active."""
    P = Problem(short)
    z = P.initial(3)
    z[0] = P.width - 0.1  # agent 0's centre at the edge: half its curve is outside
    ctx = Context(P)
    obj = ctx.objective(z_scale=P.initial(3))
    ev = obj.evaluate(z)
    assert ev.parts["boundary"] > 0
    g_fd = alt.fd_gradient(obj, z)
    assert np.linalg.norm(g_fd - ev.gradient) <= 1e-5 * np.linalg.norm(ev.gradient)


@pytest.mark.slow
def test_gradient_comparison_table(small):
    P = Problem(small)
    out = alt.gradient_comparison(P, P.initial(0), repeats=1)
    assert out["parameters"] == P.size
    assert out["fd"]["rel_error"] < 1e-5
    assert out["fd"]["evaluations"] == 2 * P.size
    assert out["ipa"]["seconds"] > 0 and out["fd"]["seconds"] > 0
    # JAX is a test dependency: the cross-check always runs
    assert out["jax"]["rel_error"] < 1e-9
    assert out["jax"]["J"] == pytest.approx(out["J"], rel=1e-12)


@pytest.mark.parametrize("method", ["lbfgsb-fd", "cmaes", "lbfgsb-jax"])
@pytest.mark.slow
def test_alternative_decreases_cost_and_stays_feasible(small, method):
    res = optimize(small, method, iterations=6, seed=1)
    assert res.cost < res.initial_cost
    assert res.feasible
    ok, worst = inside_mission(Problem(small), res.positions)
    assert ok, worst
    assert res.cost == pytest.approx(pm.cost(small, res.parameters), rel=1e-12)
    assert res.evaluations > 0


@pytest.mark.parametrize("method", ["lbfgsb-fd", "lbfgsb-jax"])
def test_same_descent_as_ipa(small, method):
    """The gradients agree to many digits, so L-BFGS-B follows the same path."""
    ref = optimize(small, "lbfgsb", iterations=5, seed=1)
    res = optimize(small, method, iterations=5, seed=1)
    assert res.cost == pytest.approx(ref.cost, rel=1e-5)
    assert len(res.history) == len(ref.history)


def test_fd_counts_its_evaluations(small):
    res = optimize(small, "lbfgsb-fd", iterations=3, seed=1)
    ref = optimize(small, "lbfgsb", iterations=3, seed=1)
    P = Problem(small)
    # at least 2P + 1 evaluations per gradient where lbfgsb spends one
    assert res.evaluations >= (2 * P.size + 1) * (ref.evaluations - 1)


def test_cmaes_is_deterministic_for_a_seed(small):
    state = np.random.get_state()[1].copy()
    a = optimize(small, "cmaes", iterations=4, seed=3)
    b = optimize(small, "cmaes", iterations=4, seed=3)
    c = optimize(small, "cmaes", iterations=4, seed=4)
    np.testing.assert_array_equal(a.parameters, b.parameters)
    assert a.cost == b.cost
    assert [h["cost"] for h in a.history] == [h["cost"] for h in b.history]
    assert not np.array_equal(a.parameters, c.parameters)
    # one trace entry per generation (and the start), never worse than the last: the trace
    # follows the best so far by the ranked objective
    assert len(a.history) == 5
    ranked = [h.get("objective", h["cost"]) for h in a.history]
    assert all(b <= a_ for a_, b in zip(ranked, ranked[1:], strict=False)), ranked
    # cma seeds numpy's global generator: the run puts it back
    np.testing.assert_array_equal(np.random.get_state()[1], state)


def test_cma_seed_is_positive():
    for s in (0, 1, 2**32 - 1, 2**63, 123456789):
        assert 0 < alt.cma_seed(s) < 2**31


def test_jax_rejects_other_families():
    scn = pm.Scenario(pm.Mission(6.0, 6.0, 5.0, 0.05), (pm.Target(3.0, 3.0, 0.1, 1.0),),
                      (pm.Agent(1.0, 1.0, "ellipse"),), 3.0)
    with pytest.raises(ValueError, match="Fourier agents only"):
        optimize(scn, "lbfgsb-jax", iterations=2)


def test_jax_missing_says_how_to_install(monkeypatch):
    monkeypatch.setitem(sys.modules, "jax", None)
    with pytest.raises(ImportError, match=r"pip install 'persistmon\[jax\]'"):
        alt.import_jax()
    assert not alt.jax_available()
