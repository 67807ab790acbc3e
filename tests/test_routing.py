"""Routing in polygonal missions (persistmon.routing): free paths against hand-computed
lengths and a brute-force graph, paths and sweeps in the free space, the sweep's coverage,
tours, baselines and the grid planner on a polygonal scenario, and the rectangle cases
unchanged."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
import shapely
from scipy.sparse.csgraph import shortest_path
from shapely.geometry import LineString, Polygon

import persistmon as pm
from persistmon import baselines, geometry, routing, starts
from persistmon.planners import grid_graph, grid_plan
from persistmon.scenario import Agent, Mission, Obstacle, Scenario, Target
from persistmon.tours import (
    ObstaclePaths,
    closed_cumulative,
    obstacle_distances,
    problem_paths,
    shortest_tour,
    tour_length,
)

SQUARE = ((4.0, 4.0), (6.0, 4.0), (6.0, 6.0), (4.0, 6.0))
#: a U: the notch x in [3, 7], y in [3, 10] is outside the area
U = ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (7.0, 10.0), (7.0, 3.0), (3.0, 3.0), (3.0, 10.0),
     (0.0, 10.0))


def polygon_obstacle(outline) -> Obstacle:
    pts = np.asarray(outline, dtype=float)
    cx, cy = Polygon(outline).centroid.coords[0]
    return Obstacle(cx, cy, float(np.max(np.hypot(*(pts - (cx, cy)).T))),
                    polygon=tuple(map(tuple, outline)))


def scenario(boundary=None, holes=(), obstacles=(), targets=((1.0, 1.0),), agents=None,
             width=10.0, height=10.0, horizon=40.0, dt=0.05) -> Scenario:
    agents = agents or (Agent(1.0),)
    return Scenario(
        mission=Mission(width, height, horizon, dt, boundary=boundary, holes=holes),
        targets=tuple(Target(x, y, 0.1, 1.0) for x, y in targets), agents=tuple(agents),
        reduction_rate=3.0, obstacles=tuple(obstacles))


def polyline_length(p) -> float:
    p = np.asarray(p, dtype=float)
    return float(np.hypot(*np.diff(p, axis=0).T).sum())


def keeps_clear(line, scn, clearance) -> bool:
    """Whether the polyline stays in the area and ``clearance`` (less 1e-6) from its edges
    and the obstacles (discs exactly)."""
    geom = LineString(line) if len(line) > 1 else shapely.Point(line[0])
    area = geometry.area(scn)
    if not area.covers(geom) or area.exterior.distance(geom) < clearance - 1e-6:
        return False
    if any(h.distance(geom) < clearance - 1e-6 for h in area.interiors):
        return False
    for o in scn.obstacles:
        if o.polygon is not None:
            if Polygon(o.polygon).distance(geom) < clearance - 1e-6:
                return False
        elif shapely.Point(o.x, o.y).distance(geom) < o.radius + clearance - 1e-6:
            return False
    return True


# -- free paths ---------------------------------------------------------------------------

@pytest.mark.parametrize("c", [0.0, 0.3])
def test_path_round_a_square_has_its_known_length(c):
    scn = scenario(obstacles=[polygon_obstacle(SQUARE)])
    paths = routing.free_paths([(2.0, 5.0), (8.0, 5.0)], scn, clearance=c)
    # over (or under) the square grown by c (mitred: its corners stay corners)
    expected = 2.0 * np.hypot(2.0 - c, 1.0 + c) + 2.0 + 2.0 * c
    assert paths.distances[0, 1] == pytest.approx(expected, rel=1e-9)
    assert paths.distances[1, 0] == paths.distances[0, 1]
    line = paths.path(0, 1)
    assert polyline_length(line) == pytest.approx(expected, rel=1e-9)
    np.testing.assert_array_equal(paths.path(1, 0), line[::-1])
    assert keeps_clear(line, scn, c)
    # with no obstacle in the way the path is straight
    assert routing.distance_matrix([(1.0, 1.0), (9.0, 2.0)], scn, c)[0, 1] == pytest.approx(
        np.hypot(8.0, 1.0))


def test_path_in_a_u_shaped_area_goes_round_the_notch():
    scn = scenario(boundary=U)
    a, b = (1.5, 9.0), (8.5, 9.0)
    line = routing.path(a, b, scn, clearance=0.0)
    assert polyline_length(line) == pytest.approx(2.0 * np.hypot(1.5, 6.0) + 4.0, rel=1e-9)
    np.testing.assert_allclose(line[1:-1], [(3.0, 3.0), (7.0, 3.0)], atol=1e-12)
    c = 0.5
    line = routing.path(a, b, scn, clearance=c)
    np.testing.assert_allclose(line[1:-1], [(3.0 - c, 3.0 - c), (7.0 + c, 3.0 - c)],
                               atol=1e-9)
    assert keeps_clear(line, scn, c)


def brute_distances(points, scn, c):
    """Shortest paths in the graph of the points and every vertex of the routing space
    (not only the turning ones), each segment tested on its own."""
    region = routing.routing_space(scn, c)
    test = region.buffer(1e-8, join_style="mitre")
    verts = [np.asarray(r.coords)[:-1] for p in routing._polygons(region)
             for r in (p.exterior, *p.interiors)]
    nodes = np.concatenate([np.asarray(points, dtype=float), *verts])
    n = len(nodes)
    G = np.zeros((n, n))
    for i, j in itertools.combinations(range(n), 2):
        if test.covers(LineString([nodes[i], nodes[j]])):
            G[i, j] = G[j, i] = max(np.hypot(*(nodes[i] - nodes[j])), 1e-300)
    return shortest_path(G, directed=False)[: len(points), : len(points)]


def test_distances_match_a_brute_force_graph():
    rng = np.random.default_rng(3)
    obstacles = [polygon_obstacle(((2, 2), (4, 2.5), (3.5, 4), (2.2, 3.6))),
                 polygon_obstacle(((6, 5), (8.5, 5), (8.5, 5.6), (6.6, 5.6), (6.6, 8),
                                   (6, 8))),  # an L
                 Obstacle(4.5, 7.5, 0.8)]
    holes = (((1.0, 6.0), (2.5, 6.0), (2.5, 8.5), (1.0, 8.5)),)
    boundary = ((0, 0), (10, 0), (10, 10), (5, 9), (0, 10))
    scn = scenario(boundary=boundary, holes=holes, obstacles=obstacles)
    free = geometry.free_space(scn).buffer(-0.3)
    pts = []
    while len(pts) < 12:
        p = rng.uniform(0, 10, 2)
        if free.contains(shapely.Point(p)):
            pts.append(p)
    pts = np.array(pts)
    c = 0.2
    paths = routing.free_paths(pts, scn, clearance=c)
    np.testing.assert_allclose(paths.distances, brute_distances(pts, scn, c), rtol=1e-9)
    for i, j in itertools.combinations(range(len(pts)), 2):
        line = paths.path(i, j)
        np.testing.assert_allclose(line[[0, -1]], pts[[i, j]])
        assert polyline_length(line) == pytest.approx(paths.distances[i, j], rel=1e-9)
        assert keeps_clear(line, scn, c)


def test_a_rectangle_given_as_a_polygon_routes_like_the_disc_graph():
    thesis = pm.load_scenario("examples/thesis-obstacle.toml")
    W, H = thesis.mission.width, thesis.mission.height
    poly = dataclasses.replace(thesis, mission=dataclasses.replace(
        thesis.mission, boundary=((0.0, 0.0), (W, 0.0), (W, H), (0.0, H))))
    assert routing.polygonal(poly) and not routing.polygonal(thesis)
    pts = thesis.target_positions
    D_disc, _ = obstacle_distances(pts, thesis.obstacles, 0.25, W, H)
    # the area's edges take the clearance too: no target is within 0.25 of them
    D_poly = routing.distance_matrix(pts, poly, clearance=0.25)
    np.testing.assert_allclose(D_poly, D_disc, rtol=1e-7)
    assert np.any(D_disc > np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1)) + 1e-6)


def test_a_point_in_an_obstacle_or_near_an_edge_leaves_by_the_nearest_way():
    scn = scenario(obstacles=[polygon_obstacle(SQUARE)])
    paths = routing.free_paths([(5.0, 4.3), (5.0, 0.1), (5.0, 9.0)], scn, clearance=0.5)
    out = paths.path(0, 2)  # from inside the square: straight down out of it first
    np.testing.assert_allclose(out[1], (5.0, 3.5), atol=1e-9)
    assert keeps_clear(out[1:], scn, 0.5)
    edge = paths.path(1, 2)  # from 0.1 off the area's edge: up to 0.5 off it first
    np.testing.assert_allclose(edge[1], (5.0, 0.5), atol=1e-9)
    assert keeps_clear(edge[1:], scn, 0.5)


def test_a_closed_passage_is_passed_with_less_clearance_or_called_unreachable():
    # a wall across the area with a gap 0.3 wide at x in [4.85, 5.15]
    left = polygon_obstacle(((0.0, 4.0), (4.85, 4.0), (4.85, 6.0), (0.0, 6.0)))
    right = polygon_obstacle(((5.15, 4.0), (10.0, 4.0), (10.0, 6.0), (5.15, 6.0)))
    scn = scenario(obstacles=[left, right])
    paths = routing.free_paths([(5.0, 1.0), (5.0, 9.0)], scn, clearance=0.5)
    assert paths.clearance < 0.15  # quartered until the gap lets the path through
    assert paths.distances[0, 1] == pytest.approx(8.0)
    assert keeps_clear(paths.path(0, 1), scn, paths.clearance)
    closed = dataclasses.replace(scn, obstacles=(polygon_obstacle(
        ((0.0, 4.0), (10.0, 4.0), (10.0, 6.0), (0.0, 6.0))),))
    far = routing.free_paths([(5.0, 1.0), (5.0, 9.0)], closed, clearance=0.5)
    assert far.distances[0, 1] == pytest.approx(10.0 * 2 * 20.0)  # UNREACHABLE_FACTOR M (W + H)
    assert len(far.path(0, 1)) == 2


def test_enters_and_clear_loop():
    scn = scenario(boundary=U, obstacles=[Obstacle(1.5, 5.0, 0.5),
                                          polygon_obstacle(((8, 4), (9, 4), (9, 5), (8, 5)))])
    paths = routing.free_paths([(1.0, 1.0)], scn, clearance=0.2)
    assert not paths.enters([(1.0, 1.0), (5.0, 2.0), (0.0, 0.0)])
    assert paths.enters([(5.0, 5.0)])  # in the notch
    assert paths.enters([(1.5, 5.3)])  # in the disc
    assert paths.enters([(8.5, 4.5)])  # in the square
    loop = paths.clear_loop((1.5, 6.0), 1.0)  # 0.5 from the disc: shrunk to 0.3
    np.testing.assert_allclose(np.hypot(*(loop - (1.5, 6.0)).T), 0.3)
    assert keeps_clear(np.vstack([loop, loop[:1]]), scn, 0.2 - 1e-3)


# -- the sweep ------------------------------------------------------------------------------

SWEEP_OBSTACLES = [polygon_obstacle(((4.5, 0.8), (5.5, 0.8), (5.5, 2.2), (4.5, 2.2))),
                   Obstacle(8.5, 6.0, 0.6)]
SWEEP_HOLES = (((1.0, 5.0), (2.0, 5.6), (1.2, 7.0)),)
SWEEP_TARGETS = [(0.5, 0.5), (9.5, 9.5), (1.5, 5.0), (8.5, 5.0), (5.0, 2.6), (1.0, 9.0)]


def sweep_scenario():
    return scenario(boundary=U, holes=SWEEP_HOLES, obstacles=SWEEP_OBSTACLES,
                    targets=SWEEP_TARGETS, agents=(Agent(1.0), Agent(1.0)))


def test_sweep_covers_the_free_space_and_keeps_out_of_obstacles():
    scn = sweep_scenario()
    P = pm.Problem(scn)
    loop = baselines.lawnmower_loop(P)
    ring = np.vstack([loop, loop[:1]])
    c = 0.25  # default_clearance: a quarter of the sensing radius
    assert keeps_clear(ring, scn, c)
    free = geometry.free_space(scn)
    xy = np.random.default_rng(0).uniform(0.0, 10.0, (40000, 2))
    xy = xy[shapely.contains_xy(free, xy[:, 0], xy[:, 1])]
    gap = shapely.distance(LineString(ring), shapely.points(xy))
    # every free point within half a lane of the sweep, or of the routing space it sweeps
    # (which keeps the clearance from every edge)
    assert gap.max() <= 0.5 + c + 1e-6
    far = xy[gap > 0.5 + 1e-6]
    assert np.all(free.boundary.distance(shapely.points(far)) < c + 1e-6)
    pos = baselines.lawnmower_positions(P)
    assert not routing.free_paths(P.targets, scn).enters(pos)


def test_sweep_of_a_rectangle_polygon_is_the_rectangle_sweep():
    thesis = pm.load_scenario("examples/thesis-multi-agent.toml")
    W, H = thesis.mission.width, thesis.mission.height
    poly = dataclasses.replace(thesis, mission=dataclasses.replace(
        thesis.mission, boundary=((0.0, 0.0), (W, 0.0), (W, H), (0.0, H))))
    rect = baselines.lawnmower_loop(pm.Problem(thesis))
    # today's sweep: 6 lanes 1 apart over [0.5, 5.5]^2, left to right first
    expected = [(x, y) for i, y in enumerate(np.linspace(0.5, 5.5, 6))
                for x in ((0.5, 5.5) if i % 2 == 0 else (5.5, 0.5))]
    np.testing.assert_array_equal(rect, expected)
    np.testing.assert_allclose(baselines.lawnmower_loop(pm.Problem(poly)), rect, atol=1e-9)


# -- tours, baselines and planners on a polygonal scenario -----------------------------------

def polygon_problem():
    scn = scenario(boundary=U, obstacles=SWEEP_OBSTACLES[:1],
                   targets=[(1, 1), (1.5, 5), (1, 9), (5, 2.6), (9, 1), (8.5, 5), (9, 9),
                            (2, 2), (8, 2)],
                   agents=(Agent(1.0, trajectory="spline",
                                 options={"control_points": 12}),
                           Agent(1.0, trajectory="fourier", options={"order": 3})),
                   horizon=30.0)
    return pm.Problem(scn)


@pytest.mark.parametrize("partitioned", [False, True])
def test_tsp_patrol_in_a_polygonal_area_stays_free(partitioned):
    P = polygon_problem()
    loops = baselines.patrol_loops(P, partitioned)
    for loop, _ in loops:  # every target on a loop, the loop clear of every edge
        assert keeps_clear(np.vstack([loop, loop[:1]]), P.scenario, 0.25)
    on = {tuple(v) for loop, _ in loops for v in loop}
    assert all(tuple(t) in on for t in P.targets)
    pos = baselines.tsp_patrol_positions(P, partitioned)
    assert not routing.free_paths(P.targets, P.scenario).enters(pos)
    if not partitioned:  # the straight tour would cross the notch: the free one is longer
        straight = tour_length(P.targets, shortest_tour(P.targets))
        assert closed_cumulative(loops[0][0])[-1] > straight + 1.0


def test_tour_starts_in_a_polygonal_area_follow_free_tours():
    P = polygon_problem()
    labelled = starts.tour_starts(P)
    assert [name for name, _ in labelled][:2] == ["partitioned", "partitioned (fitted to targets)"]
    paths = routing.free_paths(P.targets, P.scenario)
    costs = [P.cost(z) for _, z in labelled]
    assert all(np.isfinite(costs))
    # the partitioned start keeps out (its loops go round the notch and the obstacle)
    assert not paths.enters(P.positions(labelled[0][1]))


def test_grid_planner_in_a_polygonal_area_moves_in_free_space():
    P = polygon_problem()
    nodes, nbr, _ = grid_graph(P, 0.5)
    free = geometry.free_space(P.scenario)
    assert np.all(free.covers(shapely.points(nodes)))
    v, d = np.nonzero(nbr[:, 1:] >= 0)
    moves = shapely.linestrings(np.stack([nodes[v], nodes[nbr[v, d + 1]]], axis=1))
    assert np.all(free.covers(moves))
    # the node (5, 5) is in the notch and (5, 1.5) in the obstacle; (5, 0.5) is free
    assert not np.any(np.all(np.isclose(nodes, (5.0, 5.0)), axis=1))
    assert not np.any(np.all(np.isclose(nodes, (5.0, 1.5)), axis=1))
    assert np.any(np.all(np.isclose(nodes, (5.0, 0.5)), axis=1))
    pos, info = grid_plan(P, horizon_steps=2)
    assert np.isfinite(info["cost"])
    assert np.all(free.covers(shapely.points(pos.reshape(-1, 2))))


def test_rectangles_keep_the_disc_graph_and_polygons_get_free_paths():
    thesis = pm.Problem(pm.load_scenario("examples/thesis-obstacle.toml"))
    assert isinstance(problem_paths(thesis), ObstaclePaths)
    assert problem_paths(pm.Problem(pm.load_scenario("examples/thesis-multi-agent.toml"))) is None
    assert isinstance(problem_paths(polygon_problem()), routing.FreePaths)
    # a polygonal area with no obstacle still routes (round the notch)
    assert isinstance(problem_paths(pm.Problem(scenario(boundary=U))), routing.FreePaths)
