"""Shortest tours, target partitions, tour-shaped starts and the TSP-patrol baselines."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import persistmon as pm
from persistmon.baselines import tsp_patrol_cost, tsp_patrol_positions
from persistmon.starts import fit_family, tour_starts
from persistmon.tours import (
    closed_polyline_resample,
    partition_candidates,
    partition_targets,
    shortest_tour,
    tour_length,
)
from persistmon.trajectories import (
    EllipseFamily,
    FourierFamily,
    LissajousFamily,
    SplineFamily,
)

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def nearest_neighbour_tour(points):
    left = list(range(1, len(points)))
    order = [0]
    while left:
        d = np.hypot(*(points[left] - points[order[-1]]).T)
        order.append(left.pop(int(np.argmin(d))))
    return np.array(order)


def polyline_distance(points, vertices):
    """Distance of each point to the closed polyline."""
    a = vertices
    ab = np.roll(vertices, -1, axis=0) - a
    rel = points[:, None, :] - a[None]
    t = np.clip(np.einsum("kij,ij->ki", rel, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
    return np.hypot(*(rel - t[..., None] * ab[None]).transpose(2, 0, 1)).min(axis=1)


@pytest.fixture(scope="module")
def thesis():
    return pm.load_scenario(EXAMPLES / "thesis-multi-agent.toml")


def with_family(scenario, kind, **options):
    agents = tuple(dataclasses.replace(a, trajectory=kind, options=dict(options), initial={})
                   for a in scenario.agents)
    return dataclasses.replace(scenario, agents=agents)


# -- tours ----------------------------------------------------------------------------------

def test_shortest_tour_on_grid_is_optimal():
    grid = np.array([[x, y] for y in range(5) for x in range(5)], dtype=float)
    order = shortest_tour(grid)
    assert sorted(order.tolist()) == list(range(25))
    assert order[0] == 0
    # 25 points, odd: the optimum is 24 unit steps and one diagonal
    assert tour_length(grid, order) <= 24 + np.sqrt(2) + 1e-9


@pytest.mark.parametrize("seed", range(4))
def test_shortest_tour_deterministic_and_beats_nearest_neighbour(seed):
    pts = np.random.default_rng(seed).uniform(0, 20, (40, 2))
    order = shortest_tour(pts)
    assert np.array_equal(order, shortest_tour(pts.copy()))
    assert sorted(order.tolist()) == list(range(40))
    assert tour_length(pts, order) <= tour_length(pts, nearest_neighbour_tour(pts)) + 1e-9


def test_shortest_tour_trivial_sizes():
    for m in (1, 2, 3):
        pts = np.random.default_rng(m).uniform(0, 1, (m, 2))
        assert shortest_tour(pts).tolist() == list(range(m))
    assert tour_length(np.zeros((1, 2)), [0]) == 0.0
    assert tour_length(np.array([[0.0, 0.0], [3.0, 4.0]]), [0, 1]) == pytest.approx(10.0)


# -- partitions -----------------------------------------------------------------------------

@pytest.mark.parametrize("n_groups", [1, 2, 3, 5])
def test_partition_covers_each_target_once(n_groups):
    pts = np.random.default_rng(1).uniform(0, 20, (30, 2))
    groups = partition_targets(pts, n_groups, seed=3)
    assert len(groups) == n_groups
    assert all(len(g) > 0 for g in groups)
    assert sorted(np.concatenate(groups).tolist()) == list(range(30))
    again = partition_targets(pts, n_groups, seed=3)
    assert all(np.array_equal(a, b) for a, b in zip(groups, again, strict=True))


def test_partition_respects_max_size_and_few_targets():
    pts = np.random.default_rng(0).uniform(0, 20, (30, 2))
    groups = partition_targets(pts, 3, max_size=10)
    assert max(len(g) for g in groups) <= 10
    assert sorted(np.concatenate(groups).tolist()) == list(range(30))
    # every candidate is a partition too
    for cand in partition_candidates(pts, 3, max_size=10):
        assert sorted(np.concatenate(cand).tolist()) == list(range(30))
    # fewer targets than groups: every group still gets one
    few = partition_targets(pts[:2], 3)
    assert [g.tolist() for g in few] == [[0], [1], [0]]


# -- polylines ------------------------------------------------------------------------------

def test_resample_is_equally_spaced_by_arc_length():
    square = np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 2.0], [0.0, 2.0]])
    pts = closed_polyline_resample(square, 8)
    expected = [[0, 0], [1, 0], [2, 0], [2, 1], [2, 2], [1, 2], [0, 2], [0, 1]]
    np.testing.assert_allclose(pts, expected, atol=1e-12)
    shifted = closed_polyline_resample(square, 16, offset=0.3)  # perimeter 8: starts at 2.4
    np.testing.assert_allclose(shifted[0], [2.0, 0.4], atol=1e-12)
    arc = np.hypot(*np.diff(np.vstack([shifted, shifted[:1]]), axis=0).T)
    # chords equal the 0.5 spacing except across the corners
    assert np.sum(np.isclose(arc, 0.5)) >= 12
    assert np.all(arc <= 0.5 + 1e-12)


# -- fits -----------------------------------------------------------------------------------

FAMILIES = [SplineFamily(12), FourierFamily(6), FourierFamily(2), EllipseFamily(),
            LissajousFamily(), LissajousFamily((3, 2))]


@pytest.mark.parametrize("family", FAMILIES, ids=lambda f: f"{f.kind}{f.size}")
@pytest.mark.parametrize("offset", [0.0, 0.37])
def test_fit_family_stays_inside(family, offset):
    rng = np.random.default_rng(5)
    pts = rng.uniform(0, 10, (9, 2))  # targets up to the mission's edges
    tour = pts[shortest_tour(pts)]
    for hit in (False, True):
        z = fit_family(family, tour, 10.0, 10.0, offset=offset, hit_targets=hit)
        lo, hi = family.bounds(10.0, 10.0)
        assert np.all(z >= lo) and np.all(z <= hi)
        c = family.curve(z, np.linspace(0, 1, 4001), 0)
        assert np.all(c >= 0) and np.all(c <= 10.0)


@pytest.mark.parametrize("offset", [0.0, 0.25, 0.61])
def test_spline_fit_passes_through_every_vertex(offset):
    rng = np.random.default_rng(2)
    pts = rng.uniform(2, 8, (8, 2))
    tour = pts[shortest_tour(pts)]
    fam = SplineFamily(12)
    z = fit_family(fam, tour, 10.0, 10.0, offset=offset)
    knots = fam.curve(z, np.arange(fam.K) / fam.K, 0)  # the curve at its control points
    gaps = np.hypot(*(tour[:, None, :] - knots[None]).transpose(2, 0, 1)).min(axis=1)
    assert gaps.max() < 1e-6
    # it starts at fraction `offset` of the tour, flown in the tour's direction
    np.testing.assert_allclose(fam.curve(z, [0.0], 0)[0],
                               closed_polyline_resample(tour, 1, offset)[0], atol=1e-9)
    ahead = closed_polyline_resample(tour, 1, offset + 0.01)[0] - knots[0]
    assert np.dot(fam.curve(z, [0.0], 1)[0], ahead) > 0


def test_fourier_fit_follows_a_convex_tour():
    th = np.sort(np.random.default_rng(4).uniform(0, 2 * np.pi, 9))
    tour = np.column_stack([5 + 3 * np.cos(th), 5 + 2.5 * np.sin(th)])
    fam = FourierFamily(6)
    z = fit_family(fam, tour, 10.0, 10.0, offset=0.2)
    c = fam.curve(z, np.linspace(0, 1, 2001), 0)
    assert polyline_distance(c, tour).max() < 0.3
    assert polyline_distance(tour, c[:-1]).max() < 0.3
    assert z[-1] == 1.0  # fx


def test_ellipse_fit_recovers_a_circle_and_its_direction():
    th = 2 * np.pi * np.arange(64) / 64
    for sign in (1.0, -1.0):
        tour = np.column_stack([4 + 2 * np.cos(th), 5 + sign * 2 * np.sin(th)])
        z = fit_family(EllipseFamily(), tour, 10.0, 10.0, offset=0.25)
        cx, cy, a, b, _, _ = z
        np.testing.assert_allclose([cx, cy, abs(a), abs(b)], [4, 5, 2, 2], atol=0.01)
        assert np.sign(a * b) == sign  # counter-clockwise tour, counter-clockwise ellipse
        start = EllipseFamily().curve(z, [0.0], 0)[0]
        np.testing.assert_allclose(start, [4, 5 + sign * 2], atol=0.02)


# -- baselines and starts on scenarios --------------------------------------------------------

@pytest.mark.parametrize("partitioned", [False, True])
def test_tsp_patrol_positions_move_at_full_speed(thesis, partitioned):
    scn = dataclasses.replace(thesis, agents=(
        dataclasses.replace(thesis.agents[0], speed=1.0),
        dataclasses.replace(thesis.agents[1], speed=1.7)))
    P = pm.Problem(scn)
    pos = tsp_patrol_positions(P, partitioned=partitioned)
    assert pos.shape == (2, P.steps + 1, 2)
    steps = np.hypot(*np.diff(pos, axis=1).transpose(2, 0, 1))  # (N, K)
    limit = P.speed[:, None] * P.time_step * (1 + 1e-9)
    assert np.all(steps <= limit)
    total = steps.sum(axis=1)
    np.testing.assert_allclose(total, P.speed * P.times[-1], rtol=0.01)
    assert np.all(pos >= 0) and np.all(pos <= [P.width, P.height])
    if not partitioned:  # evenly spaced along one tour: agent 1 starts half way round
        tour = P.targets[shortest_tour(P.targets)]
        np.testing.assert_allclose(pos[1, 0], closed_polyline_resample(tour, 1, 0.5)[0])


def test_tsp_patrol_beats_random_start(thesis):
    P = pm.Problem(thesis)
    random_J = P.cost(P.initial(0))
    for partitioned in (False, True):
        J = tsp_patrol_cost(P, partitioned=partitioned)
        assert np.isfinite(J) and 0 < J < random_J
        assert J == tsp_patrol_cost(P, partitioned=partitioned)  # deterministic


@pytest.mark.parametrize("kind, options", [("fourier", {"order": 2}), ("fourier", {"order": 6}),
                                           ("ellipse", {}), ("lissajous", {}),
                                           ("spline", {"control_points": 8})])
@pytest.mark.slow
def test_tour_starts_are_feasible(thesis, kind, options):
    P = pm.Problem(with_family(thesis, kind, **options))
    starts = tour_starts(P)
    labels = ["partitioned", "shared"]
    if kind == "fourier":  # the fits to the targets are starts of their own
        labels = ["partitioned", "partitioned (fitted to targets)", "shared",
                  "shared (fitted to targets)"]
    assert [label for label, _ in starts] == labels
    lo, hi = P.bounds()
    for _, z in starts:
        assert z.shape == (P.size,)
        assert np.all(z >= lo) and np.all(z <= hi)
        assert all(P._inside(f, p) for f, p in zip(P.families, P.split(z), strict=True))
        assert np.isfinite(P.cost(z))
    again = tour_starts(P)
    assert all(np.array_equal(a[1], b[1]) for a, b in zip(starts, again, strict=True))


def test_tour_starts_single_agent(thesis):
    scn = dataclasses.replace(thesis, agents=thesis.agents[:1])
    P = pm.Problem(with_family(scn, "spline", control_points=25))
    starts = tour_starts(P)
    assert [label for label, _ in starts] == ["partitioned"]
    # one agent, 25 control points: the spline flies through all 25 targets
    assert P.cost(starts[0][1]) <= 1.1 * tsp_patrol_cost(P)


def test_spline_tour_start_matches_tsp_patrol(thesis):
    """Spline with K >= M / N control points: a tour start is as good as the TSP patrol."""
    P = pm.Problem(with_family(thesis, "spline", control_points=13))
    best = min(P.cost(z) for _, z in tour_starts(P))
    reference = min(tsp_patrol_cost(P), tsp_patrol_cost(P, partitioned=True))
    assert best <= 1.1 * reference
    assert best < P.cost(P.initial(0))
