"""The exact IPA gradient (docs/model.md#ipa-gradient) against central finite differences of
the J the code computes.

J has kinks at the true events (a sample entering or leaving a sensing disc, an uncertainty
reaching zero), and a finite-difference step sometimes crosses one: a single sample entering a
disc can move dJ by several per cent. So each check asks the gradient to agree in most
directions (and in the median), and in *every* direction whose FD segment crosses no event
(the event signature, which samples are in range and which Q are 0, is the same at both ends).
Seeded starts that lie within ~1e-5 of an event along several directions are skipped for the
next seed (see ``start``). Horizons are short (T = 10..15 s), where J is smooth along most
directions (docs/model.md#where-j-is-not-smooth).
"""

from __future__ import annotations

import numpy as np
import pytest

import persistmon as pm
from persistmon import Agent, Mission, Problem, Scenario, Target
from persistmon import uncertainty as unc

TOL = 1e-5
STEP = 1e-6

FAMILY_CASES = {
    "fourier-1": ("fourier", {"order": 1}),
    "fourier-3": ("fourier", {"order": 3}),
    "lissajous-1-2": ("lissajous", {"frequencies": [1, 2]}),
    "lissajous-3-2": ("lissajous", {"frequencies": [3, 2]}),
    "ellipse": ("ellipse", {}),
    "spline-5": ("spline", {"control_points": 5}),
    "spline-12": ("spline", {"control_points": 12}),
}
ONE_PER_FAMILY = ["fourier-3", "lissajous-1-2", "ellipse", "spline-5"]


def grid_scenario(agents, horizon=15.0, time_step=0.01, initial=1.0):
    """The thesis grid: 6 x 6, 25 targets (1..5) x (1..5), A = 0.1, B = 3."""
    q0 = np.broadcast_to(np.asarray(initial, dtype=float), (25,))
    targets = tuple(Target(float(x), float(y), 0.1, float(q0[5 * (y - 1) + (x - 1)]))
                    for y in range(1, 6) for x in range(1, 6))
    return Scenario(Mission(6.0, 6.0, horizon, time_step), targets=targets,
                    agents=tuple(agents), reduction_rate=3.0)


def agents_of(case, n, radius=1.0, speed=1.0):
    kind, options = FAMILY_CASES[case]
    return [Agent(radius, speed, kind, options=dict(options)) for _ in range(n)]


def unit_directions(size, count, seed):
    d = np.random.default_rng(seed).normal(size=(count, size))
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def event_signature(in_range, zero):
    """What fixes the smooth piece of J: which samples are in a sensing disc, which Q are 0."""
    return np.concatenate([np.ravel(in_range), np.ravel(zero)])


class Signature:
    """``signature(x)``: the event signature of a scenario's J at public ``x`` (one flight)."""

    def __init__(self, scn, internal=False):
        self.prob = Problem(scn)
        self.internal = internal

    def __call__(self, x):
        prob = self.prob
        z = x if self.internal else prob.to_internal(x)
        pos = prob.positions(z)
        diff = pos[:, :, None, :] - prob.targets
        in_range = np.einsum("nkma,nkma->nkm", diff, diff) < (prob.radius**2)[:, None, None]
        Q = unc.uncertainty_history(pos, prob.targets, prob.growth, prob.reduction,
                                    prob.initial_q, prob.radius, prob.time_step)
        return event_signature(in_range, Q == 0.0)


def crosses_event(sig, x, d, step=STEP):
    """Whether the segment [x - step d, x + step d] crosses a true event of J."""
    return not np.array_equal(sig(x + step * d), sig(x - step * d))


def relative_errors(f, x, grad, directions, step=STEP):
    """|FD - g.d| / max(|g.d|, 1e-2 |g|) along each direction (the floor keeps a direction
    nearly orthogonal to the gradient from counting round-off as an error)."""
    floor = 1e-2 * np.linalg.norm(grad)
    out = []
    for d in directions:
        fd = (f(x + step * d) - f(x - step * d)) / (2 * step)
        exact = float(grad @ d)
        out.append(abs(fd - exact) / max(abs(exact), floor, 1e-300))
    return np.array(out)


def assert_gradient(errors, kinked, at_least, tol=TOL):
    """Most directions (and the median) agree; every direction that crosses no event agrees."""
    good = int(np.sum(errors < tol))
    shown = np.array2string(errors, precision=2)
    assert good >= at_least and np.median(errors) < tol, (
        f"{good}/{errors.size} within {tol:g}: {shown}, crossing an event: {kinked}")
    assert np.all((errors < tol) | kinked), f"errors {shown} away from events ({kinked})"


def start(scn, seed, directions):
    """The seeded start, unless it lies so close to true events that more than one of the FD
    segments, widened ten times, crosses one; then the next seed. Only the events are looked
    at, never the gradient, so this picks no favourable points."""
    sig = Signature(scn)
    for attempt in range(10):
        x = pm.initial_parameters(scn, seed=seed + 1000 * attempt)
        if sum(crosses_event(sig, x, d, 10 * STEP) for d in directions) <= 1:
            return x
    raise AssertionError("no start away from the events")


def check_directions(scn, x=None, count=6, at_least=5, seed=0):
    """cost_and_gradient against central differences of cost along ``count`` random unit
    directions; ``x`` defaults to a seeded start away from the events."""
    dirs = unit_directions(Problem(scn).size, count, seed)
    if x is None:
        x = start(scn, seed, dirs)
    J, g = pm.cost_and_gradient(scn, x)
    assert g.shape == x.shape and np.all(np.isfinite(g))
    assert J == pytest.approx(pm.cost(scn, x), rel=1e-14)
    errors = relative_errors(lambda y: pm.cost(scn, y), x, g, dirs)
    sig = Signature(scn)
    assert_gradient(errors, np.array([crosses_event(sig, x, d) for d in dirs]), at_least)
    return x, J


# -- every family, one to three agents ----------------------------------------------------------

@pytest.mark.parametrize("n_agents", [1, 2, 3])
@pytest.mark.parametrize("case", list(FAMILY_CASES))
def test_gradient_along_random_directions(case, n_agents):
    check_directions(grid_scenario(agents_of(case, n_agents)), seed=n_agents)


@pytest.mark.parametrize("case", ONE_PER_FAMILY)
def test_gradient_component_wise(case):
    scn = grid_scenario(agents_of(case, 2))
    eye = np.eye(Problem(scn).size)
    x = start(scn, 5, eye[::3])
    _, g = pm.cost_and_gradient(scn, x)
    errors = relative_errors(lambda y: pm.cost(scn, y), x, g, eye)
    sig = Signature(scn)
    kinked = np.array([crosses_event(sig, x, e) for e in eye])
    assert_gradient(errors, kinked, at_least=int(np.ceil(0.85 * x.size)))


def test_gradient_of_mixed_families():
    agents = [agent for case in ONE_PER_FAMILY for agent in agents_of(case, 1)]
    check_directions(grid_scenario(agents), count=8, at_least=7, seed=3)


# -- the boundary Q = 0 -------------------------------------------------------------------------

@pytest.fixture(scope="module")
def zero_case():
    """A circle of radius 2 around the centre (docs/model.md#reference-values), slightly perturbed,
    with Q(0) = 0.05 for the 12 targets within 0.5 of it, which then reach Q = 0."""
    rng = np.random.default_rng(4)
    x = np.array([3.0, 3.0, 2.0, 2.0, np.pi / 2, 0.0, 1.0]) + 0.02 * rng.normal(size=7)
    grid = np.array([[i, j] for j in range(1, 6) for i in range(1, 6)], dtype=float)
    near = np.abs(np.hypot(grid[:, 0] - 3, grid[:, 1] - 3) - 2.0) < 0.5
    scn = grid_scenario(agents_of("fourier-1", 1), initial=np.where(near, 0.05, 1.0))
    return scn, x, near


def test_zero_uncertainty_is_reached(zero_case):
    scn, x, near = zero_case
    Q = pm.simulate_uncertainty(scn, x)
    assert Q.shape == (scn.mission.steps + 1, 25)
    assert np.all(Q >= 0.0)
    hit = np.any(Q[1:] == 0.0, axis=0)
    assert np.sum(hit & near) >= 8
    # and it stays there for a while (a boundary arc, not a touch)
    assert np.max(np.sum(Q == 0.0, axis=0)) > 50


def test_gradient_with_zero_uncertainty(zero_case):
    scn, x, _ = zero_case
    check_directions(scn, x, count=6, at_least=5, seed=1)


def test_gradient_with_zero_uncertainty_two_agents():
    agents = agents_of("fourier-1", 1) + agents_of("ellipse", 1)
    scn = grid_scenario(agents, initial=0.05)
    x = np.concatenate([[3.0, 3.0, 2.0, 2.0, np.pi / 2, 0.0, 1.0],
                        [3.0, 3.0, 1.0, -1.0, 0.1, np.pi]])
    x = x + 0.01 * np.random.default_rng(0).normal(size=x.size)
    assert np.sum(np.any(pm.simulate_uncertainty(scn, x) == 0.0, axis=0)) >= 8
    check_directions(scn, x, count=6, at_least=5, seed=2)


# -- agents that differ --------------------------------------------------------------------------

def test_gradient_with_unequal_speeds_and_radii():
    agents = [Agent(1.3, 1.6, "fourier", options={"order": 2}),
              Agent(0.7, 0.6, "ellipse"),
              Agent(1.0, 2.2, "spline", options={"control_points": 6})]
    scn = grid_scenario(agents)
    x, J = check_directions(scn, count=8, at_least=7, seed=9)
    # the speeds and radii are really used: equal ones give another J
    same = grid_scenario([Agent(1.0, 1.0, a.trajectory, options=dict(a.options)) for a in agents])
    assert pm.cost(same, x) != pytest.approx(J, rel=1e-3)


# -- internal coordinates -----------------------------------------------------------------------

@pytest.mark.parametrize("case", ["fourier-3", "spline-5"])
def test_internal_gradient(case):
    scn = grid_scenario(agents_of(case, 2))
    prob = Problem(scn)
    dirs = unit_directions(prob.size, 6, 7)
    sig = Signature(scn, internal=True)
    for attempt in range(10):  # a start away from the events, as in start()
        z = prob.initial(seed=2 + 1000 * attempt)
        if sum(crosses_event(sig, z, d, 10 * STEP) for d in dirs) <= 1:
            break
    J, g = prob.cost_and_gradient(z)
    assert g.shape == z.shape == (prob.size,)
    assert J == pytest.approx(prob.cost(z), rel=1e-14)
    errors = relative_errors(prob.cost, z, g, dirs)
    assert_gradient(errors, np.array([crosses_event(sig, z, d) for d in dirs]), at_least=5)
    # the public gradient is the chain rule of the internal one
    x = prob.to_public(z)
    _, gx = pm.cost_and_gradient(scn, x)
    np.testing.assert_allclose(gx, prob.gradient_to_public(x, g), rtol=1e-9,
                               atol=1e-12 * np.abs(gx).max())


# -- smoothness: J has no kinks but at true events ----------------------------------------------

@pytest.mark.parametrize("case", ONE_PER_FAMILY)
def test_cost_is_smooth(case):
    """Central differences with steps 1e-6 and 1e-7 agree: J has no kinks of its scheme's
    making (a table of the curve, a step count that moves with the parameters)."""
    scn = grid_scenario(agents_of(case, 2), horizon=10.0)
    x = pm.initial_parameters(scn, seed=6)
    sig = Signature(scn)
    diffs, kinked = [], []
    for d in unit_directions(x.size, 10, 8):
        a = (pm.cost(scn, x + 1e-6 * d) - pm.cost(scn, x - 1e-6 * d)) / 2e-6
        b = (pm.cost(scn, x + 1e-7 * d) - pm.cost(scn, x - 1e-7 * d)) / 2e-7
        diffs.append(abs(a - b) / max(abs(a), abs(b), 1e-300))
        kinked.append(crosses_event(sig, x, d))
    diffs = np.array(diffs)
    kinked = np.array(kinked)
    shown = np.array2string(diffs, precision=2)
    assert np.sum(diffs < 1e-4) >= 7, f"{shown}, crossing an event: {kinked}"
    assert np.all((diffs < 1e-4) | kinked), f"{shown}, crossing an event: {kinked}"


# -- the position-gradient kernel ---------------------------------------------------------------

#: the kernel's directions spread over ~1000 coordinates, each of which moves by only
#: ~ step / 30: a larger step keeps the round-off of J (~1e-12) out of the comparison
KERNEL_STEP = 1e-5


def _kernel_args(initial):
    targets = np.array([[i, j] for j in range(1, 6) for i in range(1, 6)], dtype=float)
    return targets, np.full(25, 0.1), 3.0, np.full(25, initial)


def _kernel_signature(pos, args):
    targets, _, _, _, radius, _ = args
    dist = np.linalg.norm(pos[:, :, None, :] - targets, axis=-1)
    return event_signature(dist < radius[:, None, None],
                           unc.uncertainty_history(pos, *args) == 0.0)


@pytest.mark.parametrize("initial", [1.0, 0.02])
@pytest.mark.parametrize("walk", [False, True], ids=["scattered", "walk"])
def test_position_gradient_kernel(walk, initial):
    rng = np.random.default_rng(int(walk) + 10 * int(initial == 1.0))
    n_agents, n_points, dt = 2, 401, 0.025
    if walk:  # a path flown at speed 1 with a wandering heading
        heading = np.cumsum(rng.normal(0, 0.2, (n_agents, n_points)), axis=1)
        step = dt * np.stack([np.cos(heading), np.sin(heading)], axis=-1)
        pos = np.cumsum(step, axis=1) + rng.uniform(2, 4, (n_agents, 1, 2))
    else:
        pos = rng.uniform(0.0, 6.0, (n_agents, n_points, 2))
    radius = np.array([1.0, 0.8])
    targets, growth, reduction, q0 = _kernel_args(initial)
    args = (targets, growth, reduction, q0, radius, dt)
    dist = np.linalg.norm(pos[:, :, None, :] - targets, axis=-1)
    assert dist.min() > 1e-3  # away from D = 0, where p is not differentiable

    J, G = unc.cost_and_position_gradient(pos, *args)
    assert G.shape == pos.shape
    assert J == pytest.approx(unc.cost_from_positions(pos, *args), rel=1e-14)
    assert np.any(G != 0.0)
    # no gradient where an agent is out of range of every target
    out_of_range = np.all(dist >= radius[:, None, None], axis=-1)
    assert np.all(G[out_of_range] == 0.0)
    if initial < 0.1:  # the boundary Q = 0 is exercised
        assert np.sum(unc.uncertainty_history(pos, *args) == 0.0) > 50

    f = lambda p: unc.cost_from_positions(p.reshape(pos.shape), *args)  # noqa: E731
    sig = lambda p: _kernel_signature(p.reshape(pos.shape), args)  # noqa: E731
    dirs = unit_directions(pos.size, 8, 3)
    errors = relative_errors(f, pos.ravel(), G.ravel(), dirs, KERNEL_STEP)
    kinked = np.array([crosses_event(sig, pos.ravel(), d, KERNEL_STEP) for d in dirs])
    assert_gradient(errors, kinked, at_least=7)


def test_position_gradient_kernel_single_coordinates():
    """One coordinate of one agent at one step at a time, for a sample of them."""
    rng = np.random.default_rng(5)
    pos = rng.uniform(0.5, 5.5, (3, 201, 2))
    targets, growth, reduction, q0 = _kernel_args(0.3)
    args = (targets, growth, reduction, q0, np.array([1.0, 1.2, 0.9]), 0.05)
    _, G = unc.cost_and_position_gradient(pos, *args)
    idx = np.flatnonzero(G.ravel() != 0.0)
    idx = rng.choice(idx, size=min(40, idx.size), replace=False)
    eye = np.zeros((idx.size, pos.size))
    eye[np.arange(idx.size), idx] = 1.0
    f = lambda p: unc.cost_from_positions(p.reshape(pos.shape), *args)  # noqa: E731
    sig = lambda p: _kernel_signature(p.reshape(pos.shape), args)  # noqa: E731
    errors = relative_errors(f, pos.ravel(), G.ravel(), eye)
    kinked = np.array([crosses_event(sig, pos.ravel(), e) for e in eye])
    assert_gradient(errors, kinked, at_least=int(0.9 * idx.size))
