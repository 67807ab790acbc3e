"""Same seed, same result: starts, costs, positions; and the parameter names."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import persistmon as pm
from persistmon import Agent, Mission, Scenario, Target

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def multi():
    return pm.load_scenario(EXAMPLES / "thesis-multi-agent.toml")


@pytest.fixture(scope="module")
def mixed():
    targets = tuple(Target(float(x), float(y), 0.1, 1.0) for y in range(1, 6) for x in range(1, 6))
    agents = (Agent(1.0, 1.0, "fourier", options={"order": 3}), Agent(0.8, 1.2, "ellipse"),
              Agent(1.0, 0.9, "lissajous", options={"frequencies": [3, 2]}),
              Agent(1.1, 1.0, "spline", options={"control_points": 7}))
    return Scenario(Mission(6.0, 6.0, 15.0, 0.01), targets=targets, agents=agents,
                    reduction_rate=3.0)


@pytest.mark.parametrize("which", ["multi", "mixed"])
def test_initial_parameters_are_seeded(which, request):
    scn = request.getfixturevalue(which)
    a = pm.initial_parameters(scn, seed=3)
    b = pm.initial_parameters(scn, seed=3)
    np.testing.assert_array_equal(a, b)
    assert a.shape == (len(pm.parameter_names(scn)),)
    others = [pm.initial_parameters(scn, seed=s) for s in (0, 1, 2, 4)]
    for c in others:
        assert not np.array_equal(a, c)
    # a Generator works as a seed too, and gives the same as its integer seed
    np.testing.assert_array_equal(pm.initial_parameters(scn, seed=np.random.default_rng(3)), a)


def test_initial_parameters_do_not_touch_the_global_random_state(multi):
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    pm.initial_parameters(multi, seed=5)
    np.testing.assert_array_equal(np.random.get_state()[1], before)


def test_example_initial_values_are_used():
    scn = pm.load_scenario(EXAMPLES / "thesis-single-agent.toml")
    x = pm.initial_parameters(scn, seed=0)
    names = pm.parameter_names(scn)
    expected = {"ax_0": 3.0, "ay_0": 3.0, "ax_1": 1.5, "ay_1": 1.0, "phx_1": 1.5707963,
                "phy_1": 0.0, "fx": 1.0}
    for key, value in expected.items():
        assert x[names.index(f"agent0.{key}")] == pytest.approx(value, abs=1e-12)
    np.testing.assert_array_equal(pm.initial_parameters(scn, seed=7), x)


@pytest.mark.parametrize("which", ["multi", "mixed"])
def test_cost_and_positions_are_identical_across_calls(which, request):
    scn = request.getfixturevalue(which)
    x = pm.initial_parameters(scn, seed=1)
    assert pm.cost(scn, x) == pm.cost(scn, x)
    J1, g1 = pm.cost_and_gradient(scn, x)
    J2, g2 = pm.cost_and_gradient(scn, x)
    assert J1 == J2
    np.testing.assert_array_equal(g1, g2)
    np.testing.assert_array_equal(pm.positions(scn, x), pm.positions(scn, x))
    np.testing.assert_array_equal(pm.simulate_uncertainty(scn, x),
                                  pm.simulate_uncertainty(scn, x))
    # a list and an array of the same numbers give the same J
    assert pm.cost(scn, list(x)) == pm.cost(scn, x)


def test_cost_does_not_depend_on_history(multi):
    """Evaluating other points in between changes nothing (no state carried between calls)."""
    x = pm.initial_parameters(multi, seed=2)
    J, g = pm.cost_and_gradient(multi, x)
    for s in (5, 6):
        pm.cost_and_gradient(multi, pm.initial_parameters(multi, seed=s))
    J2, g2 = pm.cost_and_gradient(multi, x)
    assert J2 == J
    np.testing.assert_array_equal(g2, g)


def test_parameter_names_of_the_thesis_scenario(multi):
    names = pm.parameter_names(multi)
    x = pm.initial_parameters(multi, seed=0)
    assert len(names) == x.size == 2 * (2 + 4 * 2 + 1)
    assert names[0] == "agent0.ax_0"
    assert "agent0.ax_1" in names
    assert "agent1.fx" in names
    assert len(set(names)) == len(names)
    assert all(n.startswith(("agent0.", "agent1.")) for n in names)


def test_parameter_names_of_mixed_families(mixed):
    names = pm.parameter_names(mixed)
    assert len(names) == pm.initial_parameters(mixed, seed=0).size == 15 + 6 + 6 + 14
    assert names[15:17] == ["agent1.cx", "agent1.cy"]
    assert names[-2:] == ["agent3.x_6", "agent3.y_6"]
