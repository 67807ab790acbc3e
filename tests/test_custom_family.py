"""A trajectory family defined outside the package, with only the protocol's required methods,
works with every method: tour starts (generic fit), optimize (default and lbfgsb), simulate
(re-plans pinned to where the agent is, warm-started by the generic shift)."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

import persistmon as pm
from persistmon.optimize import optimize
from persistmon.scenario import parse_scenario
from persistmon.starts import fit_family, tour_starts
from persistmon.trajectories import FAMILIES

TWO_PI = 2.0 * np.pi


class CircleFamily(pm.TrajectoryFamily):
    """``c(rho) = (cx, cy) + r (cos(2 pi rho + phase), sin(2 pi rho + phase))``: the four
    required methods and nothing else."""

    names = ("cx", "cy", "r", "phase")

    def curve(self, z, rho, d=0):
        cx, cy, r, ph = np.asarray(z, dtype=float)
        t = TWO_PI * np.asarray(rho, dtype=float) + ph + d * np.pi / 2  # d-th derivative
        out = r * TWO_PI**d * np.stack([np.cos(t), np.sin(t)], axis=-1)
        return out + np.array([cx, cy]) if d == 0 else out

    def jacobian(self, z, rho, d=0):
        cx, cy, r, ph = np.asarray(z, dtype=float)
        t = TWO_PI * np.asarray(rho, dtype=float) + ph + d * np.pi / 2
        w = TWO_PI**d
        jac = np.zeros(np.shape(rho) + (2, 4))
        if d == 0:
            jac[..., 0, 0] = jac[..., 1, 1] = 1.0
        jac[..., 0, 2], jac[..., 1, 2] = w * np.cos(t), w * np.sin(t)
        jac[..., 0, 3], jac[..., 1, 3] = -r * w * np.sin(t), r * w * np.cos(t)
        return jac

    def bounds(self, width, height):
        side = min(width, height)
        return (np.array([0.0, 0.0, 0.05 * side, -2 * np.pi]),
                np.array([width, height, 0.5 * side, 2 * np.pi]))

    def default(self, width, height, rng):
        cx, cy = rng.uniform(0.4, 0.6) * width, rng.uniform(0.4, 0.6) * height
        r = rng.uniform(0.3, 0.8) * min(cx, width - cx, cy, height - cy)
        return np.array([cx, cy, r, rng.uniform(-np.pi, np.pi)])


SCENARIO = """
[mission]
width = 6.0
height = 6.0
horizon = 20.0
time_step = 0.05

[uncertainty]
growth_rate = 0.1
reduction_rate = 3.0

[[targets]]
x = 1.5
y = 1.5
[[targets]]
x = 4.5
y = 1.5
[[targets]]
x = 4.5
y = 4.5
[[targets]]
x = 1.5
y = 4.5
{hidden}

[[agents]]
sensing_radius = 1.0
trajectory = "circle"
{agent}
"""

HIDDEN = """[[targets]]
x = 3.0
y = 1.2
growth_rate = 0.4
known = false
"""


@pytest.fixture
def circle():
    """The circle family registered as ``"circle"`` (as the package's own are), for a test."""
    assert "circle" not in FAMILIES
    pm.register_family("circle", CircleFamily)
    try:
        yield CircleFamily
    finally:
        FAMILIES.pop("circle", None)


def _scenario(hidden: str = "", agent: str = ""):
    text = SCENARIO.format(hidden=hidden, agent=agent)
    return parse_scenario(tomllib.loads(text), source="circle.toml")


def test_registration(circle):
    assert FAMILIES["circle"] is circle and circle.kind == "circle"
    pm.register_family("circle", circle)  # the same class again: fine
    with pytest.raises(ValueError, match="already registered"):
        pm.register_family("circle", type("Other", (circle,), {"kind": ""}))
    with pytest.raises(TypeError, match="does not implement"):
        pm.register_family("half", type("Half", (pm.TrajectoryFamily,), {}))
    with pytest.raises(ValueError, match="agents\\[0\\].trajectory"):
        parse_scenario(tomllib.loads(SCENARIO.format(hidden="", agent="").replace(
            '"circle"', '"square"')), source="circle.toml")
    assert _scenario().agents[0].trajectory == "circle"


def test_gradient_matches_central_differences(circle):
    scn = _scenario()
    x = np.array([3.1, 2.8, 1.6, 0.4])
    J, g = pm.cost_and_gradient(scn, x)
    assert np.isfinite(J) and np.abs(g).max() > 0
    eps = 1e-6
    fd = np.array([(pm.cost(scn, x + eps * e) - pm.cost(scn, x - eps * e)) / (2 * eps)
                   for e in np.eye(4)])
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6 * np.abs(g).max())


def test_pinned_gradient_matches_central_differences(circle):
    """With a known start the curve is translated to begin there (``family.pinned``)."""
    scn = _scenario(agent="start = [2.0, 1.0]")
    problem = pm.Problem(scn)
    z = np.array([3.1, 2.8, 1.6, 0.4])
    np.testing.assert_allclose(problem.positions(z)[0, 0], [2.0, 1.0], atol=1e-9)
    J, g = problem.cost_and_gradient(z)
    eps = 1e-6
    fd = np.array([(problem.cost(z + eps * e) - problem.cost(z - eps * e)) / (2 * eps)
                   for e in np.eye(4)])
    np.testing.assert_allclose(g, fd, rtol=1e-5, atol=1e-6 * np.abs(g).max())
    assert abs(g[0]) < 1e-9 * np.abs(g).max()  # the centre only translates the curve


def test_generic_shift_transform_and_fit(circle):
    fam = circle()
    z = np.array([3.0, 2.5, 1.2, 2.9])
    rho = np.linspace(0.0, 1.0, 101)
    for rho0 in (0.0, 0.3, 0.55, 2.8):  # 0.55: more than half a turn, followed step by step
        zs = fam.shifted(z, rho0)
        np.testing.assert_allclose(fam.curve(zs, rho), fam.curve(z, rho + rho0), atol=1e-8)
    centre, shift = np.array([1.0, 2.0]), np.array([0.3, -0.2])
    zt = fam.transformed(z, np.array([0.5, 0.5]), centre, shift)
    np.testing.assert_allclose(fam.curve(zt, rho), centre + 0.5 * (fam.curve(z, rho) - centre)
                               + shift, atol=1e-8)
    # a 64-gon on a circle: the fit recovers it, starting at the given fraction of it
    th = TWO_PI * np.arange(64) / 64
    ring = np.column_stack([2.5 + 1.5 * np.cos(th), 3.0 + 1.5 * np.sin(th)])
    zf = fit_family(fam, ring, 6.0, 6.0, offset=0.25)
    np.testing.assert_allclose(zf[:3], [2.5, 3.0, 1.5], atol=2e-3)
    np.testing.assert_allclose(fam.curve(zf, np.zeros(1))[0], [2.5, 4.5], atol=5e-3)
    # a ring sticking out of the mission is kept inside
    zo = fit_family(fam, ring + [2.5, 0.0], 6.0, 6.0)
    c = fam.curve(zo, rho)
    assert c.min() >= 0.0 and c[:, 0].max() <= 6.0


def test_tour_starts_and_optimize_default(circle):
    scn = _scenario()
    problem = pm.Problem(scn)
    starts = tour_starts(problem)
    assert [label for label, _ in starts] == ["partitioned"]
    assert np.isfinite(problem.cost(starts[0][1]))
    res = optimize(scn, iterations=15, starts=2, seed=0)
    assert res.starts[0]["label"] == "partitioned" and not res.starts[0].get("skipped")
    assert np.isfinite(res.cost) and res.cost < res.initial_cost
    assert res.feasibility["feasible"], res.feasibility


def test_optimize_lbfgsb(circle):
    scn = _scenario()
    res = optimize(scn, "lbfgsb", iterations=20, seed=1)
    assert np.isfinite(res.cost) and res.cost < res.initial_cost
    assert res.feasibility["feasible"], res.feasibility


def test_simulate_replans_pinned(circle):
    scn = _scenario(hidden=HIDDEN)
    sim = pm.simulate(scn, iterations=10, starts=2, replan_iterations=10, reference=False,
                      explore=0.0)
    assert sim.replans, "the hidden target should have been found and re-planned for"
    assert any("target 4" in r["reason"] for r in sim.replans)
    for r in sim.replans:
        assert r["belief_cost"] <= r["warm_start_cost"]  # each re-plan descends J
    assert np.isfinite(sim.cost)
    assert sim.feasibility["feasible"], sim.feasibility
    # the flown path is continuous where each re-plan takes over (pinned to the agent)
    steps = np.linalg.norm(np.diff(sim.positions[0], axis=0), axis=1)
    assert steps.max() <= 1.0 * scn.mission.time_step * (1 + 1e-6)


@pytest.mark.parametrize("kind, options, rho0", [
    ("fourier", {"order": 2}, 0.37), ("ellipse", {}, 0.61), ("lissajous", {}, 0.23),
    ("spline", {"control_points": 8}, 3 / 8),  # a whole number of knots: the shift is exact
])
def test_generic_versions_agree_with_the_exact_ones(kind, options, rho0):
    """The least-squares fallbacks of the protocol give the curves of the families' own
    closed-form shifts and transforms."""
    from persistmon.trajectories import make_family

    fam = make_family(kind, options)
    z = fam.default(10.0, 8.0, np.random.default_rng(4))
    rho = np.linspace(0.0, 1.0, 201)
    generic = pm.TrajectoryFamily.shifted(fam, z, rho0)
    np.testing.assert_allclose(fam.curve(generic, rho), fam.curve(fam.shifted(z, rho0), rho),
                               atol=1e-7)
    np.testing.assert_allclose(fam.curve(fam.shifted(z, rho0), rho), fam.curve(z, rho + rho0),
                               atol=1e-9)
    scale = np.array([0.8, 0.8]) if fam.uniform_scale else np.array([0.7, 0.9])
    args = (scale, np.array([4.0, 3.0]), np.array([0.2, -0.1]))
    np.testing.assert_allclose(fam.curve(pm.TrajectoryFamily.transformed(fam, z, *args), rho),
                               fam.curve(fam.transformed(z, *args), rho), atol=1e-7)


def test_commands(circle, tmp_path, capsys):
    """The command line (in this process, where the family is registered): optimize,
    evaluate its result, simulate."""
    from persistmon.cli import main

    path = tmp_path / "circle.toml"
    path.write_text(SCENARIO.format(hidden=HIDDEN, agent=""), encoding="utf-8")
    out = tmp_path / "run"
    assert main(["optimize", str(path), "--iterations", "5", "--starts", "2", "--quiet",
                 "--workers", "1", "--out", str(out)]) == 0
    result = next(out.glob("*.json"))
    assert main(["evaluate", str(path), "--params", str(result), "--json"]) == 0
    assert main(["simulate", str(path), "--iterations", "5", "--starts", "1",
                 "--replan-iterations", "5", "--no-reference", "--no-animation", "--quiet",
                 "--workers", "1", "--out", str(tmp_path / "sim")]) == 0
    assert "Traceback" not in capsys.readouterr().err
