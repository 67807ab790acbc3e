"""The optimize layer's seams: methods and costs registered by name, every method's options
declared and checked, one L-BFGS-B driver, one evaluation path, scipy's result names."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import persistmon as pm
from persistmon.cli import main
from persistmon.costs import COSTS, Coverage, Objective, cost_names, register_cost
from persistmon.errors import DegenerateTrajectoryError
from persistmon.optimize import (
    COMMON_OPTIONS,
    GLOBAL_METHODS,
    OPTIMIZERS,
    method_names,
    method_options,
    optimize,
)
from persistmon.optimize import lbfgs as lbfgs_module
from persistmon.optimize.base import Context
from persistmon.problem import Problem


@pytest.fixture(scope="module")
def tiny():
    """The thesis two-agent grid on a 6 s horizon, coarse steps: an optimizer call is cheap."""
    scn = pm.load_scenario("examples/thesis-multi-agent.toml")
    return dataclasses.replace(scn, mission=dataclasses.replace(scn.mission, horizon=6.0,
                                                                time_step=0.05))


# -- options --------------------------------------------------------------------------------
@pytest.mark.parametrize("method", method_names())
def test_unknown_option_is_an_error_listing_the_known_ones(tiny, method):
    known = method_options(method)
    assert set(COMMON_OPTIONS) <= set(known)
    with pytest.raises(ValueError, match="unknown option 'no_such_option'") as info:
        optimize(tiny, method, iterations=1, options={"no_such_option": 1})
    text = str(info.value)
    assert f"method {method!r}" in text
    for name in known:
        assert f"{name} (default " in text


@pytest.mark.parametrize("method", method_names())
@pytest.mark.slow
def test_declared_defaults_are_the_defaults(tiny, method):
    """Giving every declared option its declared default (leaving out the run-time ones,
    None) is accepted and changes nothing: the declaration is what the method uses."""
    defaults = {k: v for k, v in method_options(method).items() if v is not None}
    # left out: a start that follows the targets (the scenario's own here) gets a single x1
    # stage unless stages are given
    defaults.pop("stages", None)
    kw = {"iterations": 1, "starts": 1, "seed": 2}
    plain = optimize(tiny, method, **kw)
    given = optimize(tiny, method, options=defaults, **kw)
    assert given.cost == plain.cost
    np.testing.assert_array_equal(given.parameters, plain.parameters)


def test_the_cost_is_an_argument_not_an_option(tiny):
    with pytest.raises(ValueError, match="cost= argument"):
        optimize(tiny, "lbfgsb", iterations=1, options={"cost": "nearest-point"})


def test_cost_options_belong_to_their_cost(tiny):
    with pytest.raises(ValueError, match="unknown option 'aggregate'"):
        optimize(tiny, "lbfgsb", iterations=1, options={"aggregate": "worst"})
    with pytest.raises(ValueError, match="aggregate must be 'sum' or 'worst'"):
        optimize(tiny, "lbfgsb", iterations=1, cost="nearest-point",
                 options={"aggregate": "mean"})
    res = optimize(tiny, "lbfgsb", iterations=1, cost="nearest-point",
                   options={"aggregate": "worst"})
    assert res.extra["cost_function"] == "nearest-point"


def test_every_method_declares_its_options():
    for name in OPTIMIZERS:
        assert isinstance(OPTIMIZERS[name].options, type(COMMON_OPTIONS))
    assert method_options("gd-fixed") == {**COMMON_OPTIONS, "eta": None, "epsilon": None}
    assert method_options("stochastic-comparison")["repeats"] == 0
    assert set(GLOBAL_METHODS) <= set(method_names())


# -- costs ----------------------------------------------------------------------------------
def test_cost_registry_names_and_unknown_cost(tiny):
    assert cost_names() == ["uncertainty", "nearest-point"]
    assert all(COSTS[n].description for n in COSTS)
    with pytest.raises(ValueError, match="unknown cost 'entropy'; choose one of: "
                                         "uncertainty, nearest-point"):
        optimize(tiny, "lbfgsb", cost="entropy")


def test_a_registered_cost_is_optimized(tiny):
    """A cost registered from outside is chosen by name: here J with every radius shrunk,
    a cost in other units than J, so it is weighed to equal J at the start."""

    @register_cost("small-radius", "J with every sensing radius shrunk",
                   options={"fraction": 0.5})
    def _small(options, radius_scale):
        return Coverage(radius_scale * options["fraction"])

    try:
        P = Problem(tiny)
        z = P.initial(0)
        obj = Context(P, options={"cost": "small-radius", "fraction": 0.6}).objective(z_scale=z)
        weight, term = obj.terms[0]
        assert term == Coverage(0.6)
        assert weight * term.evaluate(P, P.positions(z), False)[0] == pytest.approx(P.cost(z))
        res = optimize(tiny, "lbfgsb", iterations=3, cost="small-radius",
                       options={"fraction": 0.6})
        assert res.extra["cost_function"] == "small-radius"
        # the objective is the other cost; the reported cost is J
        assert res.cost == pytest.approx(pm.cost(tiny, res.parameters), rel=1e-12)
        assert res.history[-1]["objective"] != pytest.approx(res.history[-1]["cost"])
        with pytest.raises(ValueError, match="unknown option 'fraction'"):
            optimize(tiny, "lbfgsb", iterations=1, options={"fraction": 0.6})
    finally:
        del COSTS["small-radius"]


def test_point_to_point_cost_is_a_deprecated_alias_of_the_method(tiny):
    with pytest.warns(FutureWarning, match="deprecated alias of method 'point-to-point'"):
        alias = optimize(tiny, cost="point-to-point", iterations=2)
    method = optimize(tiny, "point-to-point", iterations=2)
    assert alias.method == "point-to-point"
    assert alias.cost == method.cost
    np.testing.assert_array_equal(alias.parameters, method.parameters)
    with pytest.raises(ValueError, match="use method='point-to-point'"):
        optimize(tiny, "lbfgsb", cost="point-to-point")


def test_cli_cost_choices_come_from_the_registry(capsys):
    assert main(["optimize", "--cost", "entropy"]) == 2
    err = capsys.readouterr().err
    assert "invalid choice: 'entropy'" in err and "'nearest-point'" in err


@pytest.mark.slow
def test_cli_point_to_point_cost_warns_and_runs(tmp_path, capsys):
    with pytest.warns(FutureWarning, match="--method point-to-point"):
        code = main(["optimize", "examples/thesis-single-agent.toml", "--cost", "point-to-point",
                     "--iterations", "1", "--workers", "1", "--quiet", "--out",
                     str(tmp_path / "out")])
    assert code == 0
    assert "method      point-to-point" in capsys.readouterr().out


# -- one evaluation path --------------------------------------------------------------------
def test_objective_paths_agree_bit_for_bit(tiny):
    """The workspace-reusing objective, the allocating one and Problem's J and gradient are
    the same numbers; the reusing one really reuses its arrays."""
    P = Problem(tiny)
    z = P.initial(1)
    J, g = P.cost_and_gradient(z)
    for reuse in (False, True):
        ev = Objective(P, [(1.0, Coverage())], reuse=reuse).evaluate(z)
        assert ev.value == J
        np.testing.assert_array_equal(ev.gradient, g)
    terms = Context(P).objective(z_scale=z).terms
    fresh = Objective(P, terms)
    reusing = Objective(P, terms, reuse=True)
    a, b = fresh.evaluate(z), reusing.evaluate(z)
    assert a.value == b.value and a.parts == b.parts
    np.testing.assert_array_equal(a.gradient, b.gradient)
    np.testing.assert_array_equal(a.positions, b.positions)
    positions = b.positions.copy()
    c = reusing.evaluate(P.initial(2))
    assert np.shares_memory(b.positions, c.positions)  # the same arrays, refilled
    assert not np.shares_memory(b.gradient, c.gradient)  # the gradient is the caller's
    assert not np.array_equal(b.positions, positions)
    assert not np.shares_memory(a.positions, fresh.evaluate(z).positions)


def test_optimizer_objectives_reuse_the_workspace(tiny):
    P = Problem(tiny)
    obj = Context(P).objective()
    assert obj.work is not None
    a, b = obj.evaluate(P.initial(0)), obj.evaluate(P.initial(1))
    assert np.shares_memory(a.positions, b.positions)  # refilled, not allocated again


# -- one L-BFGS-B driver --------------------------------------------------------------------
def _failing_source(obj, error, after):
    """The IPA gradient of ``obj`` that raises ``error`` from its ``after``-th call on."""
    inner = lbfgs_module.ipa(obj)
    calls = {"n": 0}

    def source(z):
        calls["n"] += 1
        if calls["n"] > after:
            raise error
        return inner(z)

    return source, calls


def test_driver_backs_off_a_degenerate_curve(tiny):
    """Points farther than 0.05 from the start cannot be flown (here): the search backs off
    them and never accepts one."""
    ctx = Context(Problem(tiny), iterations=8)
    z0 = ctx.project(ctx.problem.initial(0))
    obj = ctx.objective(z_scale=z0)
    inner = lbfgs_module.ipa(obj)
    failed = []

    def source(z):
        if np.linalg.norm(z - z0) > 0.05:
            failed.append(z)
            raise DegenerateTrajectoryError("too short")
        return inner(z)

    run = lbfgs_module.run_lbfgsb(ctx, z0, obj, source)
    assert failed  # the search did try such points
    assert len(run.trace.history) > 1
    for _, z in run.trace.snapshots:
        assert np.linalg.norm(z - z0) <= 0.05
    assert np.all(np.isfinite([h["cost"] for h in run.trace.history]))
    assert run.trace.history[0]["start"] is True


@pytest.mark.parametrize("error", [ZeroDivisionError("a bug"), KeyError("a bug"),
                                   FloatingPointError("overflow")])
def test_driver_lets_real_errors_raise(tiny, error):
    ctx = Context(Problem(tiny), iterations=5)
    z0 = ctx.problem.initial(0)
    obj = ctx.objective(z_scale=z0)
    source, _ = _failing_source(obj, error, 2)
    with pytest.raises(type(error), match="a bug|overflow"):
        lbfgs_module.run_lbfgsb(ctx, z0, obj, source)


def test_driver_treats_non_finite_values_as_degenerate(tiny):
    ctx = Context(Problem(tiny), iterations=4)
    z0 = ctx.problem.initial(0)
    obj = ctx.objective(z_scale=z0)
    inner = lbfgs_module.ipa(obj)
    seen = []

    def source(z):
        value, grad, ev = inner(z)
        seen.append(value)
        return (np.nan if len(seen) == 2 else value), grad, ev

    run = lbfgs_module.run_lbfgsb(ctx, z0, obj, source)
    assert len(seen) > 2
    assert all(np.isfinite(h["objective"]) for h in run.trace.history)


@pytest.mark.slow
def test_every_lbfgsb_method_runs_the_one_driver(tiny, monkeypatch):
    """lbfgsb, continuation, lbfgsb-fd and lbfgsb-jax all call the driver (and so scipy's
    L-BFGS-B with the same options)."""
    from persistmon.optimize import alternatives, continuation

    calls = []
    real = lbfgs_module.run_lbfgsb

    def spy(*args, **kw):
        calls.append(kw.get("stage", "lbfgsb"))
        return real(*args, **kw)

    for module in (lbfgs_module, continuation, alternatives):
        monkeypatch.setattr(module, "run_lbfgsb", spy)
    for method in ("lbfgsb", "continuation", "lbfgsb-fd", "lbfgsb-jax"):
        calls.clear()
        optimize(tiny, method, iterations=2)
        assert calls, method
    assert calls == ["lbfgsb-jax"]


# -- scipy's result names -------------------------------------------------------------------
def test_result_offers_scipy_names(tiny):
    res = optimize(tiny, "continuation", iterations=6, seed=1,
                   options={"stages": ((2.0, 0.5), (1.0, 0.5))})
    assert "ended infeasible" not in res.message  # one penalty round
    np.testing.assert_array_equal(res.x, res.parameters)
    assert res.fun == res.cost
    assert res.nfev == res.evaluations > 0
    chosen = res.starts[res.extra["chosen_start"]]
    assert res.nit == chosen["iterations"]
    # two stages: two start points, the rest iterations (at most the budget)
    starts = [h for h in res.history if h.get("start")]
    assert len(starts) == 2
    assert 0 < res.nit == len(res.history) - 2 <= 6
    assert res.success is (res.feasible and res.extra["ended_normally"])
    assert res.message == chosen["message"]
    for name in ("x", "fun", "success", "nit", "nfev"):
        with pytest.raises(AttributeError):
            setattr(res, name, 0)


def test_success_needs_feasibility_and_a_normal_end(tiny):
    res = optimize(tiny, "lbfgsb", iterations=3)
    assert res.success
    stopped = dataclasses.replace(res, extra={**res.extra, "ended_normally": False})
    assert not stopped.success
    infeasible = dataclasses.replace(res, feasibility={**res.feasibility, "feasible": False})
    assert not infeasible.success
    baseline = dataclasses.replace(res, extra={}, history=[])
    assert baseline.success and baseline.nit == 0


def test_a_failed_line_search_is_not_a_normal_end(tiny):
    """The driver follows scipy's status: an ascent direction (the gradient's sign flipped)
    makes the line search fail (status 2), which is not a normal end."""
    ctx = Context(Problem(tiny), iterations=5)
    z0 = ctx.problem.initial(0)
    obj = ctx.objective(z_scale=z0)
    inner = lbfgs_module.ipa(obj)

    def wrong(z):
        value, grad, ev = inner(z)
        return value, -grad, ev

    run = lbfgs_module.run_lbfgsb(ctx, z0, obj, wrong)
    assert "ABNORMAL" in run.message and not run.ended_normally
    good = lbfgs_module.run_lbfgsb(ctx, z0, obj)
    assert good.ended_normally and "ABNORMAL" not in good.message


def test_driver_runs_blas_on_one_thread(tiny):
    """scipy's L-BFGS-B (and the evaluations it calls) see one BLAS thread; outside, the
    pools are as they were."""
    from threadpoolctl import threadpool_info

    before = [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]
    ctx = Context(Problem(tiny), iterations=2)
    z0 = ctx.problem.initial(0)
    obj = ctx.objective(z_scale=z0)
    inner = lbfgs_module.ipa(obj)
    seen = []

    def source(z):
        seen.extend(p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas")
        return inner(z)

    lbfgs_module.run_lbfgsb(ctx, z0, obj, source)
    assert seen[0] == before[0]  # the start is evaluated before the search
    assert set(seen[len(before):]) == {1}
    assert [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"] == before
