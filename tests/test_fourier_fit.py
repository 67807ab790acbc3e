"""Fourier curves fitted to the targets they serve (starts.fit_fourier_to_targets)."""

from __future__ import annotations

import numpy as np
import pytest

import persistmon as pm
from persistmon.scenario import parse_scenario
from persistmon.starts import (
    PATROL_SAMPLES,
    _corrected_harmonics,
    _descend,
    _design,
    _patrol_cost,
    fit_family,
    fit_fourier_to_targets,
    tour_starts,
)
from persistmon.tours import group_loop, shortest_tour
from persistmon.trajectories import FourierFamily

RHO = np.linspace(0.0, 1.0, 4001)


def random_mission(seed, targets=20, agents=2, size=15.0, order=6):
    """bench/quality.py's random missions: targets uniform in the square less 1, growth
    rates in [0.05, 0.2], B = 3, sensing radius 1, speed 1, T = 200 s."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(1.0, size - 1.0, size=(targets, 2))
    growth = rng.uniform(0.05, 0.2, size=targets)
    return parse_scenario({
        "mission": {"width": size, "height": size, "horizon": 200.0, "time_step": 0.02},
        "uncertainty": {"growth_rate": 0.1, "reduction_rate": 3.0, "initial": 1.0},
        "targets": [{"x": float(x), "y": float(y), "growth_rate": float(a)}
                    for (x, y), a in zip(xy, growth, strict=True)],
        "agents": [{"sensing_radius": 1.0, "speed": 1.0, "trajectory": "fourier",
                    "order": order} for _ in range(agents)],
    }, source="<random mission>")


def misses(points, curve):
    return np.hypot(*(points[:, None, :] - curve[None]).transpose(2, 0, 1)).min(axis=1)


def test_shifted_harmonics_are_the_curve_shifted():
    rng = np.random.default_rng(0)
    G = 4
    coef = rng.normal(size=(1 + 2 * G, 2))
    fam = FourierFamily(G)
    for shift in (0.0, 0.13, 0.5, 0.91):
        z = fam.from_harmonics(coef, shift)
        assert z[-1] == 1.0  # fx
        np.testing.assert_allclose(fam.curve(z, RHO, 0), _design(RHO + shift, G) @ coef,
                                   atol=1e-12)
        np.testing.assert_allclose(fam.curve(z, RHO, 1), _design(RHO + shift, G, 1) @ coef,
                                   atol=1e-9)


PATROL_MODELS = {"linear": {}, "quadratic": {}, "gaussian": {"sigma": 0.8, "peak": 0.9},
                 "camera": {"half_angle": 70.0},
                 "camera-gaussian": {"half_angle": 50.0, "range_model": "gaussian", "sigma": 1.2}}


@pytest.mark.parametrize("model", sorted(PATROL_MODELS))
def test_patrol_cost_gradient_matches_finite_differences(model):
    """The steady-state patrol cost's gradient, a camera's heading (the curve's tangent)
    included."""
    from persistmon.sensing import make_model

    sensing = make_model(model.split("-")[0], **PATROL_MODELS[model])
    rng = np.random.default_rng(1)
    G = 3
    targets = rng.uniform(2.0, 8.0, size=(8, 2))
    growth = rng.uniform(0.05, 0.2, size=8)
    coef = np.zeros((1 + 2 * G, 2))
    coef[0] = [5.0, 5.0]
    coef[1, 0], coef[1 + G, 1] = 3.0, 3.0  # a circle of radius 3 through the targets' area
    coef[2:G + 1] = rng.normal(scale=0.5, size=(G - 1, 2))
    x = coef.ravel()
    args = (G, targets, growth, 3.0, 2.0, 200.0, 1.0, 2, PATROL_SAMPLES, sensing)
    value, grad = _patrol_cost(x, *args)
    assert np.isfinite(value) and np.abs(grad).max() > 0
    eps = 1e-6
    fd = np.array([(_patrol_cost(x + eps * e, *args)[0] - _patrol_cost(x - eps * e, *args)[0])
                   / (2 * eps) for e in np.eye(x.size)])
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-6 * np.abs(grad).max())


def test_descend_minimizes_and_never_goes_up():
    def rosenbrock(v):
        a, b = v
        f = (1 - a) ** 2 + 100 * (b - a * a) ** 2
        return f, np.array([-2 * (1 - a) - 400 * a * (b - a * a), 200 * (b - a * a)])

    x0 = np.array([-1.2, 1.0])
    x = _descend(rosenbrock, x0, 500)
    np.testing.assert_allclose(x, [1.0, 1.0], atol=1e-3)
    for its in (0, 1, 3, 10):  # every iterate is at least as good as the start
        assert rosenbrock(_descend(rosenbrock, x0, its))[0] <= rosenbrock(x0)[0]

    def nan_after_start(v):  # a function that fails away from the start
        return (rosenbrock(v) if np.array_equal(v, x0) else (np.nan, np.zeros(2)))

    assert np.array_equal(_descend(nan_after_start, x0, 5), x0)


@pytest.mark.parametrize("seed", range(6))
def test_parameter_correction_passes_nearer_the_vertices(seed):
    """Parameters moved to the nearest points: the curve passes within 0.4 of every vertex of
    a random 10-target tour, nearer than the least-squares fit by arc length."""
    pts = np.random.default_rng(seed).uniform(1.0, 14.0, size=(10, 2))
    tour = pts[shortest_tour(pts)]
    coef, u0 = _corrected_harmonics(tour, 6)
    corrected = misses(tour, _design(RHO, 6) @ coef)
    fam = FourierFamily(6)
    plain = misses(tour, fam.curve(fit_family(fam, tour, 15.0, 15.0), RHO))
    assert corrected.max() < 0.4
    assert corrected.max() < plain.max() and corrected.mean() < plain.mean()
    # u0 is the parameter of the point fitted to the tour's first vertex
    assert np.hypot(*(_design(np.array([u0]), 6) @ coef - tour[0])[0]) < 0.4


@pytest.mark.parametrize("seed", [2, 6])
@pytest.mark.slow
def test_fit_to_targets_beats_the_least_squares_fits(seed):
    """bench/quality.py's rand-20t2a-fourier6 (seed 2) and another seed: two agents on one
    shared tour, Fourier order 6. The least-squares fits round the corners off and miss
    targets; the fit to the targets has a J at least 10% lower, and the two agents fly the
    one curve half its length apart."""
    P = pm.Problem(random_mission(seed))
    targets, growth = np.asarray(P.targets), np.asarray(P.growth)
    fam = P.families[0]
    loop = group_loop(targets, np.arange(len(targets)), 0.5, P.width, P.height)
    least = [P.cost(np.concatenate([fit_family(fam, loop, P.width, P.height, offset=n / 2,
                                               hit_targets=hit) for n in range(2)]))
             for hit in (False, True)]
    zs = [fit_fourier_to_targets(fam, loop, P.width, P.height, targets, growth, P.reduction,
                                 1.0, P.times[-1], 1.0, 2, offset=n / 2) for n in range(2)]
    J = P.cost(np.concatenate(zs))
    assert J < 0.9 * min(least)
    assert not np.allclose(zs[0], zs[1])  # the same curve, not the same start
    curve = fam.curve(zs[0], RHO)
    arc = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(curve, axis=0).T))])
    ahead = int(np.argmin(np.hypot(*(curve - fam.curve(zs[1], [0.0])[0]).T)))
    assert abs(arc[ahead] / arc[-1] - 0.5) < 0.01
    lo, hi = fam.bounds(P.width, P.height)
    assert all(np.all(z >= lo) and np.all(z <= hi) for z in zs)
    assert all(P._inside(fam, z) for z in zs)


@pytest.mark.slow
def test_tour_starts_use_the_fit_to_targets():
    """rand-20t2a-fourier6: both tour starts now begin below 1.1 times the TSP patrol's J
    (the least-squares fits began 20% and more above it)."""
    from persistmon.baselines import tsp_patrol_cost

    P = pm.Problem(random_mission(2))
    reference = tsp_patrol_cost(P)
    starts = dict(tour_starts(P))
    fitted = {"partitioned (fitted to targets)", "shared (fitted to targets)"}
    assert set(starts) == {"partitioned", "shared"} | fitted
    for label in fitted:
        assert P.cost(starts[label]) < 1.1 * reference
        assert P.cost(starts[label]) < P.cost(starts[label.split(" (")[0]])
