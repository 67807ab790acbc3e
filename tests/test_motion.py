"""Motion at full speed: step lengths, path length, the arc rate, degenerate curves, shapes."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import persistmon as pm
from persistmon import Agent, DegenerateTrajectoryError, Mission, Problem, Scenario, Target
from persistmon.motion import fly
from persistmon.trajectories import make_family

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"

CASES = {
    "fourier-1": ("fourier", {"order": 1}),
    "fourier-3": ("fourier", {"order": 3}),
    "lissajous-1-2": ("lissajous", {"frequencies": [1, 2]}),
    "lissajous-3-2": ("lissajous", {"frequencies": [3, 2]}),
    "ellipse": ("ellipse", {}),
    "spline-5": ("spline", {"control_points": 5}),
    "spline-12": ("spline", {"control_points": 12}),
}


def scenario(agents, horizon=20.0, time_step=0.01):
    targets = (Target(1.0, 1.0, 0.1, 1.0), Target(4.0, 3.0, 0.1, 1.0))
    return Scenario(Mission(6.0, 6.0, horizon, time_step), targets=targets,
                    agents=tuple(agents), reduction_rate=3.0)


def agent(case, speed=1.0):
    kind, options = CASES[case]
    return Agent(1.0, speed, kind, options=dict(options))


def check_flight(pos, speed, dt, horizon):
    steps = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    assert np.all(steps <= speed * dt * (1 + 1e-6)), steps.max() / (speed * dt)
    assert steps.sum() == pytest.approx(speed * horizon, rel=1e-2)


@pytest.mark.parametrize("speed", [1.0, 2.0, 0.5])
@pytest.mark.parametrize("case", list(CASES))
def test_agents_fly_at_their_speed(case, speed):
    scn = scenario([agent(case, speed), agent(case, speed)])
    for seed in (0, 1):
        pos = pm.positions(scn, pm.initial_parameters(scn, seed=seed))
        for p in pos:
            check_flight(p, speed, 0.01, 20.0)


@pytest.mark.parametrize("name", ["thesis-single-agent", "thesis-multi-agent",
                                  "thesis-obstacle"])
def test_example_starts_fly_at_their_speed(name):
    scn = pm.load_scenario(EXAMPLES / f"{name}.toml")
    pos = pm.positions(scn, pm.initial_parameters(scn, seed=0))
    for p, a in zip(pos, scn.agents, strict=True):
        check_flight(p, a.speed, scn.mission.time_step, scn.mission.horizon)


def test_mixed_speeds_in_one_scenario():
    scn = scenario([agent("fourier-3", 0.5), agent("ellipse", 2.0), agent("spline-5", 1.3)])
    pos = pm.positions(scn, pm.initial_parameters(scn, seed=4))
    for p, v in zip(pos, (0.5, 2.0, 1.3), strict=True):
        check_flight(p, v, 0.01, 20.0)


def test_the_flown_arc_length_is_exact():
    """On a curve whose arc length is known in closed form (a circle of radius 2), the agent
    is where the arc length equals v t, to round-off."""
    scn = scenario([Agent(1.0, 1.5, "ellipse")], horizon=30.0)
    x = [3.0, 3.0, 2.0, 2.0, 0.3, 0.7]
    pos = pm.positions(scn, x)[0]
    th = 0.7 + 1.5 * np.arange(3001) * 0.01 / 2.0
    R = np.array([[np.cos(0.3), -np.sin(0.3)], [np.sin(0.3), np.cos(0.3)]])
    exact = 3.0 + 2.0 * np.column_stack([np.cos(th), np.sin(th)]) @ R.T
    np.testing.assert_allclose(pos, exact, atol=1e-9)


@pytest.mark.parametrize("case", list(CASES))
def test_arc_rate_is_the_curve_speed(case):
    scn = scenario([agent(case)])
    prob = Problem(scn)
    (motion,) = prob.fly(prob.initial(seed=2))
    speed = np.linalg.norm(motion.velocity, axis=1)
    assert speed.min() > 0.0
    np.testing.assert_allclose(motion.arc_rate, speed, rtol=1e-6)
    # and the stored rho are where the positions are
    np.testing.assert_array_equal(motion.position, prob.families[0].curve(motion.z, motion.rho))
    assert np.all(np.diff(motion.rho) > 0)


# -- degenerate curves ---------------------------------------------------------------------------

DEGENERATE = {
    "fourier-point": ("fourier", {"order": 2}, [3, 3, 0, 0, 0, 0, 0, 0, 0, 0, 1.0]),
    "fourier-tiny": ("fourier", {"order": 1}, [3, 3, 1e-13, 1e-13, 0, 0, 1.0]),
    "ellipse-point": ("ellipse", {}, [3, 3, 0, 0, 0, 0]),
    "ellipse-tiny": ("ellipse", {}, [3, 3, 1e-13, -1e-13, 0.2, 0.1]),
    "lissajous-point": ("lissajous", {}, [3, 3, 0, 0, 0, 0]),
    "spline-point": ("spline", {"control_points": 4}, [2.0, 5.0] * 4),
}


@pytest.mark.parametrize("kind, options, x", DEGENERATE.values(), ids=DEGENERATE.keys())
def test_degenerate_curve_raises(kind, options, x):
    scn = scenario([Agent(1.0, 1.0, kind, options=options)], horizon=15.0)
    with pytest.raises(DegenerateTrajectoryError):
        pm.cost(scn, x)
    with pytest.raises(DegenerateTrajectoryError):
        pm.positions(scn, x)
    with pytest.raises(ValueError):  # it is a ValueError, too
        pm.cost_and_gradient(scn, x)


def test_degenerate_error_from_fly():
    family = make_family("ellipse")
    with pytest.raises(DegenerateTrajectoryError, match="zero length"):
        fly(family, np.array([3.0, 3.0, 0.0, 0.0, 0.0, 0.0]), 1.0, 0.01, 100)


def outputs(n):
    """The arrays :func:`persistmon.motion.invert` fills."""
    return np.empty(n, dtype=np.int64), np.empty(n), np.empty(n), np.empty(n)


def test_a_short_but_real_curve_is_flown():
    """A small circle (perimeter ~0.06) is not degenerate: the agent laps it many times."""
    scn = scenario([Agent(1.0, 1.0, "ellipse")], horizon=5.0)
    pos = pm.positions(scn, [3.0, 3.0, 0.01, 0.01, 0.0, 0.0])[0]
    np.testing.assert_allclose(np.linalg.norm(pos - 3.0, axis=1), 0.01, rtol=1e-9)
    # each step turns by v dt / R = 1 radian: the chords are 2 R sin(1/2)
    steps = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    np.testing.assert_allclose(steps, 0.02 * np.sin(0.5), rtol=1e-6)


# -- shapes --------------------------------------------------------------------------------------

@pytest.mark.parametrize("horizon, time_step", [(15.0, 0.01), (10.0, 0.03), (2.0, 0.25)])
def test_positions_shape_and_start(horizon, time_step):
    agents = [agent("fourier-3"), agent("ellipse"), agent("lissajous-3-2"), agent("spline-5")]
    scn = scenario(agents, horizon=horizon, time_step=time_step)
    x = pm.initial_parameters(scn, seed=3)
    pos = pm.positions(scn, x)
    K = round(horizon / time_step)
    assert pos.shape == (4, K + 1, 2)
    prob = Problem(scn)
    z = prob.to_internal(x)
    for n, (fam, part) in enumerate(zip(prob.families, prob.split(z), strict=True)):
        np.testing.assert_allclose(pos[n, 0], fam.curve(part, np.array([0.0]))[0], atol=1e-12)
    assert pm.simulate_uncertainty(scn, x).shape == (K + 1, 2)


# -- the arc-length inversion --------------------------------------------------------------------

def check_roots(cum, coef, rem, h, panel, local, rate, rho, offset):
    assert np.all((local >= -1.0) & (local <= 1.0))
    for k in range(rem.size):
        F = np.polynomial.Polynomial(coef[panel[k]])
        assert cum[panel[k]] + F(local[k]) == pytest.approx(rem[k], abs=1e-13 * max(1, rem[k]))
        # F' to round-off: relative, and absolute on the scale of its terms (where F' nearly
        # vanishes, F is flat and the root is only defined to ~eps^(1/3) in v)
        dF = F.deriv()
        scale = 1e-15 * np.abs(dF.coef).sum()
        assert rate[k] == pytest.approx(2.0 * dF(local[k]) / h, rel=1e-13, abs=2.0 * scale / h)
    np.testing.assert_array_equal(rho, offset + (panel + (local + 1.0) / 2.0) * h)


@pytest.mark.parametrize("n", [1, 2, 3, 5, 17, 64, 1001])
def test_inversion_roots_for_any_number_of_steps(n):
    """The steps are solved in interleaved runs: every count of steps, laps included."""
    from persistmon.motion import invert as _invert

    motion = fly(make_family("ellipse"), np.array([3.0, 3.0, 2.0, -1.0, 0.3, 0.2]), 1.0, 0.01, 10)
    sp = motion.node_speed
    cum = np.concatenate([[0.0], np.cumsum(motion.h * sp @ pm.motion.WEIGHTS)])
    coef = motion.h * sp @ pm.motion.ANTIDERIVATIVES.T
    s = np.linspace(0.0, 2.5 * cum[-1], n)  # two and a half laps
    lap = np.floor(s / cum[-1])
    rem = s - lap * cum[-1]
    panel, local, rate, rho = _invert(cum, coef, rem, motion.h, lap, *outputs(rem.size))
    check_roots(cum, coef, rem, motion.h, panel, local, rate, rho, lap)


def test_inversion_where_the_speed_vanishes():
    """F'(-1) = 0 (a cusp at a panel's start): the guess is not finite, the safeguarded
    solver takes over."""
    from persistmon.motion import invert as _invert

    coef = np.array([[1.0, 3.0, 3.0, 1.0], [1.0, 3.0, 3.0, 1.0]])  # (v + 1)^3 on both panels
    cum = np.array([0.0, 8.0, 16.0])
    rem = np.concatenate([np.linspace(0.0, 16.0, 41), [0.0, 8.0, 1e-3, 8.0 + 1e-3]])
    h = 0.5
    panel, local, rate, rho = _invert(cum, coef, rem, h, np.zeros_like(rem),
                                      *outputs(rem.size))
    check_roots(cum, coef, rem, h, panel, local, rate, rho, np.zeros_like(rem))


def test_inversion_of_low_degree_panels():
    """Panel polynomials of fewer than four terms (the kernel pads them with zeros):
    ``F = (v + 1)^2`` on both panels, every root to round-off."""
    from persistmon.motion import invert

    coef = np.array([[1.0, 2.0, 1.0], [1.0, 2.0, 1.0]])
    cum = np.array([0.0, 4.0, 8.0])
    rem = np.concatenate([np.linspace(0.1, 7.9, 23), [0.5, 4.5]])
    h = 0.25
    panel, local, rate, rho = invert(cum, coef, rem, h, np.zeros_like(rem), *outputs(rem.size))
    check_roots(cum, coef, rem, h, panel, local, rate, rho, np.zeros_like(rem))


def test_inversion_roots_on_slow_stretches():
    """Fourier curves that nearly stop (thesis-multi-agent's starts): the one-step solve is
    declined where the guess is poor and the step is solved again; every root to round-off."""
    scn = pm.load_scenario(EXAMPLES / "thesis-multi-agent.toml")
    prob = Problem(scn)
    for motion in prob.fly(prob.initial(seed=0)):
        cum = np.concatenate([[0.0], np.cumsum(motion.h * motion.node_speed @ pm.motion.WEIGHTS)])
        coef = motion.h * motion.node_speed @ pm.motion.ANTIDERIVATIVES.T
        s = motion.rho.size
        rem = scn.agents[0].speed * scn.mission.time_step * np.arange(s)
        j, v = motion.panel, motion.local
        F = np.polynomial.polynomial.polyval(v, coef[j].T, tensor=False)
        dF = np.polynomial.polynomial.polyval(v, (coef[:, 1:] * np.arange(1, 9)).T[:, j],
                                              tensor=False)
        assert np.all((v >= -1.0) & (v <= 1.0))
        assert np.abs(cum[j] + F - rem).max() <= 1e-13 * rem[-1]
        np.testing.assert_allclose(motion.arc_rate, 2.0 * dF / motion.h, rtol=1e-13)
        np.testing.assert_array_equal(motion.rho, (j + (v + 1.0) / 2.0) * motion.h)


@pytest.mark.parametrize("margin", [0.3, 3.0])
def test_the_table_size_does_not_change_the_flight(monkeypatch, margin):
    """An aperiodic curve's panel table is sized from an estimate (too small: tabulated again;
    larger: panels left unused): the flight and its gradient are the same to the bit."""
    scn = pm.load_scenario(EXAMPLES / "thesis-multi-agent.toml")
    prob = Problem(scn)
    z = prob.initial(seed=1)
    G = np.random.default_rng(0).normal(size=(prob.steps + 1, 2))
    G[::3] = 0.0
    before = prob.fly(z)
    monkeypatch.setattr(pm.motion, "_MARGIN", margin)
    after = prob.fly(z)
    for a, b in zip(before, after, strict=True):
        assert b.node_speed.shape[0] != a.node_speed.shape[0]
        for name in ("rho", "position", "arc_rate", "panel", "local"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
        np.testing.assert_array_equal(a.sensitivity_pullback(G), b.sensitivity_pullback(G))
