"""Obstacle-aware shortest paths, tours, tour-shaped starts and TSP patrols."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import persistmon as pm
from persistmon.baselines import patrol_loops, tsp_patrol_cost, tsp_patrol_positions
from persistmon.scenario import Obstacle
from persistmon.starts import fit_family, tour_starts
from persistmon.tours import (
    POLYGON_SIDES,
    closed_cumulative,
    default_clearance,
    expand_tour,
    group_loop,
    obstacle_distances,
    obstacle_gap,
    partition_candidates,
    polyline_points,
    problem_paths,
    segment_gaps,
    shortest_tour,
    tour_length,
)
from persistmon.trajectories import SplineFamily

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def open_polyline_samples(poly, per_edge=2000):
    t = np.linspace(0.0, 1.0, per_edge)[:, None]
    return np.concatenate([a + t * (b - a) for a, b in zip(poly[:-1], poly[1:], strict=True)])


def gaps(points, obstacles):
    """Distance of each point to each disc's edge, shape (P, O)."""
    obs = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    return np.hypot(*(points[:, None, :] - obs[None, :, :2]).transpose(2, 0, 1)) - obs[:, 2]


def curve_gap(problem, z, samples=20001):
    rho = np.linspace(0.0, 1.0, samples)
    curves = [f.curve(p, rho, 0) for f, p in zip(problem.families, problem.split(z), strict=True)]
    return obstacle_gap(np.concatenate(curves), problem.obstacles)


def with_family(scenario, kind, **options):
    agents = tuple(dataclasses.replace(a, trajectory=kind, options=dict(options), initial={})
                   for a in scenario.agents)
    return dataclasses.replace(scenario, agents=agents)


@pytest.fixture(scope="module")
def thesis():
    return pm.load_scenario(EXAMPLES / "thesis-multi-agent.toml")


@pytest.fixture(scope="module")
def thesis_obstacle():
    return pm.load_scenario(EXAMPLES / "thesis-obstacle.toml")


#: on the obstacle-free shortest tour of the 5 x 5 grid (its edge (1, 2) - (1, 3))
ON_TOUR = (Obstacle(1.0, 2.5, 0.2),)


# -- shortest paths ---------------------------------------------------------------------------

def test_detour_around_a_disc():
    pts = np.array([[2.0, 5.0], [8.0, 5.0]])
    obs = np.array([[5.0, 5.0, 1.0]])
    c = 0.25
    D, paths = obstacle_distances(pts, obs, c, 10.0, 10.0)
    path = paths[0][1]
    np.testing.assert_array_equal(path[0], pts[0])
    np.testing.assert_array_equal(path[-1], pts[1])
    length = float(np.hypot(*np.diff(path, axis=0).T).sum())
    assert D[0, 1] == pytest.approx(length, abs=1e-12) and D[1, 0] == D[0, 1]
    # never inside the inflated disc (dense samples, and exactly per segment)
    samples = open_polyline_samples(path)
    assert gaps(samples, obs).min() >= c - 1e-9
    assert segment_gaps(path[:-1], path[1:], obs[:, :2]).min() >= 1.0 + c - 1e-9
    # longer than the straight line, no shorter than the exact way round the inflated disc
    # (tangents and arc), at most the circumscribed polygon's excess over it
    R, d = 1.0 + c, 3.0
    exact = 2 * np.sqrt(d**2 - R**2) + R * (np.pi - 2 * np.arccos(R / d))
    assert 6.0 < exact - 1e-9 <= length <= exact / np.cos(np.pi / POLYGON_SIDES)
    # and shorter than going round the mission's edge
    assert length < 3.0 + 10.0 + 3.0 + 2 * 5.0
    # the reverse path is the same path
    np.testing.assert_array_equal(paths[1][0], path[::-1])
    np.testing.assert_array_equal(paths[1, 0], path[::-1])


def test_paths_are_consistent_and_clear():
    rng = np.random.default_rng(3)
    obs = np.column_stack([rng.uniform(3, 17, (6, 2)), rng.uniform(0.5, 1.5, 6)])
    c = 0.3
    pts = rng.uniform(0, 20, (40, 2))
    pts = pts[gaps(pts, obs).min(axis=1) > c + 0.05]  # every point outside the inflated discs
    M = len(pts)
    D, paths = obstacle_distances(pts, obs, c, 20.0, 20.0)
    assert D.shape == (M, M) and np.all(np.isfinite(D))
    np.testing.assert_array_equal(D, D.T)
    euclid = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
    assert np.all(D >= euclid - 1e-9)
    detoured = 0
    for i in range(M):
        for j in range(i + 1, M):
            path = paths[i][j]
            assert np.hypot(*np.diff(path, axis=0).T).sum() == pytest.approx(D[i, j], abs=1e-9)
            gap = segment_gaps(path[:-1], path[1:], obs[:, :2]) - obs[:, 2]
            assert gap.min() >= c - 1e-9
            assert np.all(path >= 0) and np.all(path <= 20.0)
            detoured += len(path) > 2
            if len(path) == 2:  # in sight: the straight line
                assert D[i, j] == euclid[i, j]
    assert detoured > 0


def test_obstacles_out_of_the_way_change_nothing():
    pts = np.random.default_rng(7).uniform(0, 10, (20, 2))
    D0, _ = obstacle_distances(pts, np.zeros((0, 3)), 0.1, 10.0, 10.0)
    euclid = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
    np.testing.assert_array_equal(D0, euclid)
    D, paths = obstacle_distances(pts, [Obstacle(20.0, 20.0, 1.0)], 0.1, 30.0, 30.0)
    np.testing.assert_array_equal(D, euclid)
    order = shortest_tour(pts)
    np.testing.assert_array_equal(shortest_tour(pts, D), order)
    np.testing.assert_array_equal(expand_tour(pts, order, paths), pts[order])
    assert tour_length(pts, order, D) == pytest.approx(tour_length(pts, order), abs=1e-12)


def test_targets_inside_obstacles_and_unreachable():
    pts = np.array([[1.0, 1.0], [5.0, 5.0], [3.0, 3.0], [8.0, 8.0]])
    ring = [[8 + 1.2 * np.cos(a), 8 + 1.2 * np.sin(a), 0.6]
            for a in np.linspace(0, 2 * np.pi, 9)[:-1]]
    obs = np.array([[3.0, 3.0, 0.5], *ring])  # point 2 inside a disc, point 3 fenced in
    D, paths = obstacle_distances(pts, obs, 0.1, 10.0, 10.0)
    assert np.all(np.isfinite(D))
    assert D[0, 3] > 100 * D[0, 1]  # unreachable: a large finite distance
    # the way from 0 to 1 goes round the disc, not through the point inside it
    path = paths[0][1]
    assert not np.any(np.all(np.isclose(path, pts[2]), axis=1))
    assert segment_gaps(path[:-1], path[1:], obs[:1, :2]).min() >= 0.6 - 1e-9
    # the point inside can be reached (leaving the disc outwards)
    assert D[0, 2] < 10 and D[1, 2] < 10
    order = shortest_tour(pts, D)
    assert sorted(order.tolist()) == [0, 1, 2, 3]
    loop = expand_tour(pts, order, paths)
    assert len(loop) >= 4 and np.all(np.isfinite(loop))


def test_obstacle_at_the_wall_is_passed_on_its_free_side():
    pts = np.array([[0.2, 5.0], [0.2, 1.0]])
    obs = np.array([[0.5, 3.0, 0.6]])
    D, paths = obstacle_distances(pts, obs, 0.1, 10.0, 10.0)
    path = paths[0][1]
    assert np.all(path >= 0.0) and np.all(path <= 10.0)
    assert gaps(open_polyline_samples(path), obs).min() >= 0.1 - 1e-9
    assert path[:, 0].max() > 0.5 + 0.7  # round the right of the disc
    assert D[0, 1] < 5.0


def test_default_clearance():
    assert default_clearance([1.0, 0.6], 6.0, 6.0) == pytest.approx(0.15)
    assert default_clearance([1e-4], 10.0, 5.0) == pytest.approx(1e-2)


# -- tours, loops, partitions -----------------------------------------------------------------

def test_thesis_obstacle_tour_goes_around(thesis_obstacle):
    P = pm.Problem(thesis_obstacle)
    paths = problem_paths(P)
    assert paths is not None and paths.clearance == pytest.approx(0.25)
    loop = group_loop(P.targets, np.arange(25), 0.5, P.width, P.height, paths=paths)
    samples = polyline_points(loop, np.linspace(0, 1, 100001))
    assert obstacle_gap(samples, P.obstacles) >= 0.25 - 1e-9
    # every target on it, in the order of a shortest tour by the obstacle-aware distances
    on = np.hypot(*(P.targets[:, None] - loop[None]).transpose(2, 0, 1)).min(axis=1)
    assert on.max() == 0.0
    order = shortest_tour(P.targets, paths.distances)
    length = closed_cumulative(loop)[-1]
    assert length == pytest.approx(tour_length(P.targets, order, paths.distances))
    plain = tour_length(P.targets, shortest_tour(P.targets))
    assert plain <= length <= plain + 0.2


def test_partitions_with_distances_cover_the_targets(thesis):
    scn = dataclasses.replace(thesis, obstacles=ON_TOUR)
    P = pm.Problem(scn)
    paths = problem_paths(P)
    for cand in partition_candidates(P.targets, 3, distances=paths.distances, max_size=9):
        assert sorted(np.concatenate(cand).tolist()) == list(range(25))


# -- TSP patrols ------------------------------------------------------------------------------

@pytest.mark.parametrize("partitioned", [False, True])
def test_tsp_patrol_keeps_out_of_the_obstacle(thesis_obstacle, partitioned):
    P = pm.Problem(thesis_obstacle)
    pos = tsp_patrol_positions(P, partitioned=partitioned)
    assert pos.shape == (1, P.steps + 1, 2)
    assert obstacle_gap(pos, P.obstacles) >= 0.25 - 1e-9  # radius + clearance from the centre
    assert np.all(pos >= 0) and np.all(pos <= [P.width, P.height])
    steps = np.hypot(*np.diff(pos, axis=1).transpose(2, 0, 1))
    assert np.all(steps <= P.speed[:, None] * P.time_step * (1 + 1e-9))
    J = tsp_patrol_cost(P, partitioned=partitioned)
    assert np.isfinite(J) and J == tsp_patrol_cost(P, partitioned=partitioned)


@pytest.mark.parametrize("partitioned", [False, True])
def test_tsp_patrol_detours_round_an_obstacle_on_its_tour(thesis, partitioned):
    scn = dataclasses.replace(thesis, obstacles=ON_TOUR)
    P = pm.Problem(scn)
    P0 = pm.Problem(dataclasses.replace(scn, obstacles=()))
    if not partitioned:  # the obstacle-free patrol flies through it
        assert obstacle_gap(tsp_patrol_positions(P0), P.obstacles) < 0
    pos = tsp_patrol_positions(P, partitioned=partitioned)
    assert obstacle_gap(pos, P.obstacles) >= default_clearance(P.radius, 6, 6) - 1e-9
    assert np.all(pos >= 0) and np.all(pos <= [P.width, P.height])
    # a smaller clearance: closer, still outside
    pos = tsp_patrol_positions(P, partitioned=partitioned, clearance=0.01)
    assert 0.01 - 1e-9 <= obstacle_gap(pos, P.obstacles)
    assert len(patrol_loops(P, partitioned)) == 2


# -- starts -----------------------------------------------------------------------------------

@pytest.mark.slow
def test_no_obstacles_same_starts_and_patrols_as_far_obstacles(thesis):
    """Obstacles that no tour, loop or fitted curve comes near leave everything as it was."""
    far = dataclasses.replace(thesis, obstacles=(Obstacle(0.1, 5.9, 0.02),))
    for kind, options in [("spline", {"control_points": 8}), ("fourier", {"order": 3})]:
        P0 = pm.Problem(with_family(thesis, kind, **options))
        P1 = pm.Problem(with_family(far, kind, **options))
        for (a, za), (b, zb) in zip(tour_starts(P0), tour_starts(P1), strict=True):
            assert a == b
            np.testing.assert_array_equal(za, zb)
    P0, P1 = pm.Problem(thesis), pm.Problem(far)
    for partitioned in (False, True):
        np.testing.assert_array_equal(tsp_patrol_positions(P0, partitioned),
                                      tsp_patrol_positions(P1, partitioned))


@pytest.mark.parametrize("agents, K", [(1, 13), (1, 25), (2, 8), (2, 13)])
def test_spline_tour_starts_detour_round_an_obstacle_on_the_tour(thesis, agents, K):
    scn = dataclasses.replace(thesis, obstacles=ON_TOUR, agents=thesis.agents[:agents])
    P = pm.Problem(with_family(scn, "spline", control_points=K))
    P0 = pm.Problem(with_family(dataclasses.replace(scn, obstacles=()), "spline",
                                control_points=K))
    starts = tour_starts(P)
    assert len(starts) == agents
    entered = min(curve_gap(P, z) for _, z in tour_starts(P0))
    lo, hi = P.bounds()
    for _, z in starts:
        assert curve_gap(P, z) > 0.05  # the obstacle-free starts enter it (below)
        assert obstacle_gap(P.positions(z), P.obstacles) > 0.05
        assert np.all(z >= lo) and np.all(z <= hi)
        assert all(P._inside(f, p) for f, p in zip(P.families, P.split(z), strict=True))
        assert np.isfinite(P.cost(z))
    if (agents, K) != (2, 8):
        assert entered < 0


@pytest.mark.parametrize("K", [8, 13, 25, 30])
def test_spline_starts_keep_out_of_thesis_obstacle(thesis_obstacle, K):
    P = pm.Problem(with_family(thesis_obstacle, "spline", control_points=K))
    (label, z), = tour_starts(P)
    assert label == "partitioned"
    assert curve_gap(P, z) > 0.1


def test_spline_fit_follows_detour_with_fewer_control_points():
    """A loop with a detour round a disc, more vertices than control points: the fit keeps
    the detour vertex it needs and stays out of the disc."""
    pts = np.concatenate([np.column_stack([np.linspace(1, 9, 9), np.full(9, 1.0)]),
                          np.column_stack([np.full(7, 9.0), np.linspace(2, 8, 7)]),
                          np.column_stack([np.linspace(9, 1, 9), np.full(9, 9.0)]),
                          np.column_stack([np.full(7, 1.0), np.linspace(8, 2, 7)])])
    obs = np.array([[5.5, 1.0, 0.2]])  # on the edge (5, 1) - (6, 1) of the square
    D, paths = obstacle_distances(pts, obs, 0.2, 10.0, 10.0)
    loop = expand_tour(pts, shortest_tour(pts, D), paths)
    assert len(loop) > len(pts)
    fam = SplineFamily(16)
    for hit in (False, True):
        z = fit_family(fam, loop, 10.0, 10.0, hit_targets=hit, obstacles=obs, clearance=0.2)
        c = fam.curve(z, np.linspace(0, 1, 20001), 0)
        assert obstacle_gap(c, obs) > 0.05
        assert np.all(c >= 0) and np.all(c <= 10)
        # without the obstacles the same fit cuts through the disc
        z0 = fit_family(fam, loop, 10.0, 10.0, hit_targets=hit)
        assert obstacle_gap(fam.curve(z0, np.linspace(0, 1, 20001), 0), obs) < 0
