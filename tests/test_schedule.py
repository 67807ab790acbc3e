"""The default's race (successive halving on a coarse time grid, polished on the scenario's):
as good as the default before it on the thesis two-agent mission, in fewer evaluations; the
same result for any number of workers; J reported on the scenario's own grid."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import persistmon as pm
from persistmon.optimize import optimize, schedule
from persistmon.problem import Problem


@pytest.fixture(scope="module")
def multi():
    return pm.load_scenario("examples/thesis-multi-agent.toml")


@pytest.fixture(scope="module")
def small(multi):
    """The thesis two-agent grid on a short horizon (fast)."""
    return dataclasses.replace(multi, mission=dataclasses.replace(multi.mission, horizon=20.0,
                                                                  time_step=0.02))


def test_default_is_no_worse_than_the_old_default_on_thesis_multi_agent(multi):
    new = optimize(multi, "default", seed=0, workers=2)
    old = optimize(multi, "default-v1", seed=0, workers=2)
    assert new.feasible and old.feasible
    assert new.cost <= old.cost
    assert new.evaluations < old.evaluations
    # the reported J is the J of the returned parameters on the scenario's grid
    assert new.cost == pytest.approx(pm.cost(multi, new.parameters), rel=1e-12)


def test_the_race_stops_the_worse_half_after_the_first_round(small):
    res = optimize(small, "default-fine", seed=0, iterations=12, workers=1)
    rounds = [s["round"] for s in res.starts]
    assert rounds.count(2) == len(rounds) // 2
    chosen = res.starts[res.extra["chosen_start"]]
    assert chosen["round"] == 2
    stopped = [s for s in res.starts if s["round"] == 1]
    assert all("stopped after round 1" in s["message"] for s in stopped)
    # a stopped start was worse after round 1 than the chosen one, which only improved since
    assert all(s["cost"] >= chosen["cost"] for s in stopped if s["feasible"])
    # every start's J is its J on the scenario's grid (no coarse grid here)
    assert all(s["coarse_evaluations"] == 0 for s in res.starts)


@pytest.mark.parametrize("method", ["default", "default-fine"])
def test_same_seed_same_result_any_workers(small, method):
    a = optimize(small, method, seed=3, iterations=9, workers=1)
    b = optimize(small, method, seed=3, iterations=9, workers=2)
    np.testing.assert_array_equal(a.parameters, b.parameters)
    assert a.cost == b.cost
    assert [s["cost"] for s in a.starts] == [s["cost"] for s in b.starts]


def test_the_default_reports_the_cost_on_the_scenarios_grid(multi):
    short = dataclasses.replace(multi, mission=dataclasses.replace(multi.mission, horizon=20.0))
    coarse = schedule.coarse_scenario(short)
    assert coarse.mission.time_step == pytest.approx(0.05)
    assert coarse.mission.steps * coarse.mission.time_step == pytest.approx(20.0)
    res = optimize(short, "default", seed=0, iterations=9, workers=1)
    assert res.cost == pytest.approx(pm.cost(short, res.parameters), rel=1e-12)
    assert res.time_step == short.mission.time_step
    polished = [s for s in res.starts if s.get("round") and s["coarse_evaluations"] < s[
        "evaluations"]]
    assert len(polished) == schedule.POLISHED
    # every start's J is on the scenario's grid, so the best of them is the one returned
    assert all(np.isfinite(s["cost"]) for s in res.starts)
    assert res.cost == min(s["cost"] for s in res.starts if s["feasible"])
    assert len(res.parameters) == Problem(short).size


def test_a_grid_about_as_coarse_as_the_coarse_one_is_kept(small):
    m = small.mission
    near = dataclasses.replace(small, mission=dataclasses.replace(m, time_step=0.03))
    assert schedule.coarse_scenario(near) is near  # 0.05 is not twice 0.03
    assert schedule.coarse_scenario(small).mission.time_step == pytest.approx(0.05)


@pytest.mark.parametrize("method", ["default", "default-fine"])
def test_no_iterations_means_no_iterations(small, method):
    """``iterations=0`` is honoured by the race as by every other method: the starts are
    evaluated, none is descended."""
    res = optimize(small, method, iterations=0, seed=0)
    assert all(s["iterations"] == 0 for s in res.starts)
    assert res.cost == res.initial_cost
