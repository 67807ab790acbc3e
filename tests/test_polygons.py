"""Polygonal areas and obstacles: the signed distance against shapely, every penalty's
gradient against central differences (near vertices and concave corners, off the tie set),
feasibility, line of sight against shapely, the scenario schema, and the CLI on the example."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from shapely.geometry import LineString, Point, Polygon

import persistmon as pm
from persistmon.cli import main
from persistmon.costs import (
    MissionBoundary,
    Objective,
    ObstacleAvoidance,
    ObstaclePenalty,
    feasibility,
    inside_mission,
    min_obstacle_clearance,
)
from persistmon.errors import ScenarioError
from persistmon.online import detections, edge_detections
from persistmon.polygons import (
    area_shapes,
    closest_clearance,
    obstacle_shapes,
    pack,
    segment_blocked,
    shape_distance,
)
from persistmon.problem import Problem
from persistmon.scenario import Mission, Obstacle, parse_scenario
from persistmon.uncertainty import cost_from_positions

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "examples" / "polygon-area.toml"

#: an L-shaped area (a concave corner at (6, 5)) with a pentagonal hole
BOUNDARY = ((0.0, 0.0), (10.0, 0.0), (10.0, 5.0), (6.0, 5.0), (6.0, 8.0), (0.0, 8.0))
HOLE = ((2.0, 5.2), (3.2, 4.8), (3.8, 5.8), (3.0, 6.8), (2.0, 6.4))
#: a non-convex building (an L, concave corner at (7.5, 2.5)) and a quadrilateral
BUILDING = ((6.5, 1.5), (8.5, 1.5), (8.5, 2.5), (7.5, 2.5), (7.5, 3.5), (6.5, 3.5))
SHED = ((1.5, 1.8), (3.0, 1.5), (3.4, 2.9), (2.0, 3.2))
DISC = (4.5, 2.5, 0.6)

MISSION = Mission(width=10.0, height=8.0, horizon=1.0, time_step=0.1, boundary=BOUNDARY,
                  holes=(HOLE,))
OBSTACLES = (Obstacle(7.3, 2.3, 1.5, polygon=BUILDING), Obstacle(*DISC),
             Obstacle(2.5, 2.3, 1.2, polygon=SHED))
AREA_SHAPE = Polygon(BOUNDARY, [HOLE])
OBSTACLE_SHAPES = [Polygon(BUILDING), Point(DISC[:2]).buffer(DISC[2], quad_segs=256),
                   Polygon(SHED)]


def _fake_problem(margin_radius=1.0, dt=0.1):
    """What the cost terms read of a problem: the packs, dt and the sensing radii."""
    return SimpleNamespace(area_shapes=area_shapes(MISSION),
                           obstacle_shapes=obstacle_shapes(OBSTACLES), time_step=dt,
                           radius=np.array([margin_radius, 1.4]), width=10.0, height=8.0,
                           obstacles=np.array([[o.x, o.y, o.radius] for o in OBSTACLES]))


def _rings(polygon_rings):
    """Every edge ``(a, b)`` of a set of rings."""
    for ring in polygon_rings:
        pts = np.asarray(ring, dtype=float)
        for i in range(len(pts)):
            yield pts[i - 1], pts[i]


def _features(rings, p):
    """Distances from ``p`` to every edge and the nearest point on each."""
    out = []
    for a, b in _rings(rings):
        e = b - a
        t = np.clip((p - a) @ e / (e @ e), 0.0, 1.0)
        q = a + t * e
        out.append((float(np.hypot(*(p - q))), q))
    return out


def _off_ties(rings, p, gap=1e-3):
    """Whether the nearest feature of ``p`` is unique by ``gap`` (edges that share the nearest
    vertex give the same point: no tie)."""
    feats = sorted(_features(rings, p), key=lambda f: f[0])
    d0, q0 = feats[0]
    return all(d - d0 > gap or np.allclose(q, q0, atol=1e-12) for d, q in feats[1:])


# -- the signed distance ------------------------------------------------------------------------

def test_signed_distance_matches_shapely():
    sh = pack([("polygon", [BOUNDARY, HOLE]), ("polygon", [BUILDING]), ("disc", DISC)])
    shapes = [AREA_SHAPE, Polygon(BUILDING), None]
    rng = np.random.default_rng(1)
    for x, y in rng.uniform([-1, -1], [11, 9], size=(3000, 2)):
        for s, poly in enumerate(shapes):
            sd, _, _ = shape_distance(x, y, s, sh)
            if poly is None:
                expect = np.hypot(x - DISC[0], y - DISC[1]) - DISC[2]
            else:
                d = poly.exterior.distance(Point(x, y))
                for hole in poly.interiors:
                    d = min(d, hole.distance(Point(x, y)))
                expect = -d if poly.contains(Point(x, y)) else d
            assert sd == pytest.approx(expect, abs=1e-12)


def _near_corners(rng, vertices, count, spread=0.3):
    pts = np.asarray(vertices, dtype=float)
    return pts[rng.integers(len(pts), size=count)] + rng.normal(scale=spread, size=(count, 2))


@pytest.mark.parametrize("which", ["area", "building", "shed"])
def test_signed_distance_gradient_near_vertices(which):
    """Central differences of the signed distance at points near every vertex, concave ones
    included (the area's (6, 5), the building's (7.5, 2.5)), inside and outside."""
    rings = {"area": [BOUNDARY, HOLE], "building": [BUILDING], "shed": [SHED]}[which]
    sh = pack([("polygon", rings)])
    rng = np.random.default_rng(2)
    verts = [v for ring in rings for v in ring]
    h = 1e-6
    checked = 0
    for p in _near_corners(rng, verts, 400):
        if not _off_ties(rings, p) or abs(shape_distance(p[0], p[1], 0, sh)[0]) < 1e-3:
            continue
        _, gx, gy = shape_distance(p[0], p[1], 0, sh)
        fx = (shape_distance(p[0] + h, p[1], 0, sh)[0]
              - shape_distance(p[0] - h, p[1], 0, sh)[0]) / (2 * h)
        fy = (shape_distance(p[0], p[1] + h, 0, sh)[0]
              - shape_distance(p[0], p[1] - h, 0, sh)[0]) / (2 * h)
        np.testing.assert_allclose([gx, gy], [fx, fy], rtol=1e-6, atol=1e-7)
        assert np.hypot(gx, gy) == pytest.approx(1.0)
        checked += 1
    assert checked > 250


def test_vertex_gradient_is_radial():
    """Beyond a convex vertex the nearest feature is the vertex: the gradient points from it."""
    sh = pack([("polygon", [BUILDING])])
    p = np.array([8.9, 1.1])  # beyond the corner (8.5, 1.5)
    sd, gx, gy = shape_distance(p[0], p[1], 0, sh)
    r = p - (8.5, 1.5)
    assert sd == pytest.approx(np.hypot(*r))
    np.testing.assert_allclose([gx, gy], r / np.hypot(*r))


# -- the penalties' gradients ---------------------------------------------------------------------

def _positions_near_edges(rng, n_agents=2, steps=40):
    """Positions near the area's and the obstacles' vertices and edges, off the tie sets."""
    rings = [[BOUNDARY, HOLE], [BUILDING], [SHED]]
    out = []
    while len(out) < n_agents * steps:
        ring = rings[rng.integers(3)]
        verts = [v for r in ring for v in r]
        p = _near_corners(rng, verts, 1, spread=0.35)[0]
        if not all(_off_ties(r, p) for r in rings):
            continue
        if abs(np.hypot(p[0] - DISC[0], p[1] - DISC[1]) - DISC[2]) < 1e-3:
            continue
        out.append(p)
    return np.array(out).reshape(n_agents, steps, 2)


TERMS = {
    "area": lambda: MissionBoundary(margin=0.4),
    "obstacles": lambda: ObstaclePenalty(margin=0.3),
    "obstacle-avoidance": lambda: ObstacleAvoidance(),
}


@pytest.mark.parametrize("name", sorted(TERMS))
def test_penalty_gradient_matches_central_differences(name):
    prob = _fake_problem()
    term = TERMS[name]()
    rng = np.random.default_rng(3)
    for _ in range(3):
        pos = _positions_near_edges(rng)
        value, G = term.evaluate(prob, pos, True)
        assert value > 0.0
        assert term.evaluate(prob, pos, False)[0] == value
        h = 1e-6
        fd = np.zeros_like(pos)
        for idx in np.ndindex(pos.shape):
            up, down = pos.copy(), pos.copy()
            up[idx] += h
            down[idx] -= h
            fd[idx] = (term.evaluate(prob, up, False)[0]
                       - term.evaluate(prob, down, False)[0]) / (2 * h)
        np.testing.assert_allclose(G, fd, rtol=1e-5, atol=1e-7 * np.abs(G).max())
        assert np.count_nonzero(G) > 0


def test_penalty_values_match_shapely():
    """The penalties' values from shapely's distances (an independent computation)."""
    prob = _fake_problem()
    rng = np.random.default_rng(4)
    pos = rng.uniform([-1, -1], [11, 9], size=(2, 200, 2))
    flat = pos.reshape(-1, 2)
    margin = 0.3
    expect = 0.0
    for shape in (Polygon(BUILDING), Polygon(SHED)):
        for p in flat:
            d = shape.exterior.distance(Point(p))
            c = -d if shape.contains(Point(p)) else d
            expect += max(0.0, margin - c) ** 2
    disc = np.hypot(flat[:, 0] - DISC[0], flat[:, 1] - DISC[1]) - DISC[2]
    expect += float(np.sum(np.maximum(0.0, margin - disc) ** 2))
    value, _ = ObstaclePenalty(margin).evaluate(prob, pos, False)
    assert value == pytest.approx(prob.time_step * expect, rel=1e-9)
    area = 0.0
    for p in flat:
        d = min(AREA_SHAPE.exterior.distance(Point(p)),
                AREA_SHAPE.interiors[0].distance(Point(p)))
        c = d if AREA_SHAPE.contains(Point(p)) else -d
        area += max(0.0, margin - c) ** 2
    value, _ = MissionBoundary(margin).evaluate(prob, pos, False)
    assert value == pytest.approx(prob.time_step * area, rel=1e-9)


def test_disc_penalty_is_the_disc_formula():
    """Discs go through the same kernel and give the disc formula (as before polygons)."""
    discs = np.array([[3.0, 3.0, 0.8], [1.5, 4.5, 0.5]])
    prob = SimpleNamespace(obstacles=discs, time_step=0.01, radius=np.array([1.0]))
    rng = np.random.default_rng(5)
    pos = rng.uniform(0, 6, size=(2, 300, 2))
    value, G = ObstaclePenalty(0.2).evaluate(prob, pos, True)
    expect, EG = 0.0, np.zeros_like(pos)
    for cx, cy, R in discs:
        rel = pos - (cx, cy)
        dist = np.hypot(rel[..., 0], rel[..., 1])
        depth = np.maximum(0.0, R + 0.2 - dist)
        expect += float(np.sum(depth * depth))
        EG -= (2.0 * depth / dist)[..., None] * rel
    assert value == pytest.approx(0.01 * expect, rel=1e-12)
    np.testing.assert_allclose(G, 0.01 * EG, rtol=1e-12, atol=1e-15)


def test_objective_gradient_in_parameters():
    """The penalties through the pullback: the gradient in the trajectory parameters of the
    example's boundary, obstacle and thesis obstacle terms against central differences."""
    scn = pm.load_scenario(EXAMPLE)
    scn = dataclasses.replace(scn, mission=dataclasses.replace(scn.mission, horizon=6.0))
    prob = Problem(scn)
    obj = Objective(prob, [(1.0, MissionBoundary(0.8)), (1.0, ObstaclePenalty(0.8)),
                           (0.3, ObstacleAvoidance())])
    rng = np.random.default_rng(6)
    z = prob.initial(4)
    ev = obj.evaluate(z)
    assert ev.parts["boundary"] > 0 and ev.parts["obstacles"] > 0
    h = 1e-6
    for _ in range(6):
        d = rng.normal(size=z.shape)
        d /= np.linalg.norm(d)
        fd = (obj.evaluate(z + h * d, False).value - obj.evaluate(z - h * d, False).value) / (2 * h)
        tol = 1e-8 * np.linalg.norm(ev.gradient)
        assert ev.gradient @ d == pytest.approx(fd, rel=1e-5, abs=tol)


# -- feasibility --------------------------------------------------------------------------------

def test_feasibility_of_polygons():
    prob = _fake_problem()
    inside = np.array([[[1.0, 1.0], [5.0, 4.0], [9.0, 4.5], [4.0, 7.5]]])
    assert inside_mission(prob, inside) == (True, 0.0)
    # in the hole, and beyond the concave corner (outside the L)
    for p, depth in (((3.0, 5.8), None), ((7.0, 6.0), 1.0)):
        ok, worst = inside_mission(prob, np.array([[p]]))
        assert not ok
        expect = (depth if depth is not None
                  else AREA_SHAPE.interiors[0].distance(Point(p)))
        assert worst == pytest.approx(expect)
    # clearance: the distance to the nearest obstacle's edge, negative inside
    rng = np.random.default_rng(7)
    pos = rng.uniform([0, 0], [10, 5], size=(2, 50, 2))
    expect = np.inf
    for p in pos.reshape(-1, 2):
        for shape in OBSTACLE_SHAPES:
            d = shape.exterior.distance(Point(p))
            expect = min(expect, -d if shape.contains(Point(p)) else d)
    assert min_obstacle_clearance(prob, pos) == pytest.approx(expect, abs=1e-4)  # disc ~ 256-gon
    in_building = np.array([[[8.0, 2.0], [1.0, 1.0]]])
    assert min_obstacle_clearance(prob, in_building) == pytest.approx(-0.5)
    prob.min_separation = 0.0
    report = feasibility(prob, in_building)
    assert report["violated"] == ["obstacles"] and not report["feasible"]


def test_closest_clearance_culls_exactly():
    """Culling by the bounding discs changes nothing: the minimum equals the plain one."""
    sh = obstacle_shapes(OBSTACLES)
    rng = np.random.default_rng(8)
    pos = rng.uniform([0, 0], [10, 5], size=(3, 200, 2))
    best, an, ak = closest_clearance(pos, sh, 1.0)
    for s in range(sh.count):
        plain = np.array([[shape_distance(p[0], p[1], s, sh)[0] for p in row] for row in pos])
        assert best[s] == plain.min()
        assert plain[an[s], ak[s]] == plain.min()


# -- line of sight ----------------------------------------------------------------------------

def test_segment_blocked_matches_shapely():
    sh = obstacle_shapes(OBSTACLES)
    rng = np.random.default_rng(9)
    blocked = 0
    for a in rng.uniform([0, 0, 0, 0], [10, 5, 10, 5], size=(4000, 4)):
        line = LineString([a[:2], a[2:]])
        expect = (line.intersects(Polygon(BUILDING)) or line.intersects(Polygon(SHED))
                  or line.distance(Point(DISC[:2])) < DISC[2])
        assert segment_blocked(*a, sh) == expect, a
        blocked += expect
    assert 500 < blocked < 3500
    # a segment inside a polygon meets no edge and is blocked
    assert segment_blocked(7.0, 2.0, 7.2, 3.0, sh)


def test_line_of_sight_hides_a_target_behind_a_building():
    """An agent next to a target with a building between sees nothing: J is as if no agent
    were there; without the building in the way it sees the target."""
    target = np.array([[7.0, 0.8]])
    wall = obstacle_shapes((Obstacle(7.0, 1.25, 1.0, polygon=((5.0, 1.2), (9.0, 1.2),
                                                               (9.0, 1.3), (5.0, 1.3))),))
    behind = np.full((1, 11, 2), (7.0, 1.7))  # 0.9 from the target, the wall between
    args = (target, np.array([0.1]), 3.0, np.array([1.0]), np.array([1.0]), 0.1)
    far = np.full((1, 11, 2), (100.0, 100.0))
    blind = cost_from_positions(far, *args)
    assert cost_from_positions(behind, *args, obstacles=wall) == blind
    assert cost_from_positions(behind, *args) < blind
    # its bounding disc alone would block a view that the polygon leaves open
    beside = np.full((1, 11, 2), (7.0, 0.2))
    assert cost_from_positions(beside, *args, obstacles=wall) < blind
    assert cost_from_positions(beside, *args, obstacles=wall.discs) == blind


def test_grid_planner_sight_uses_the_polygons():
    """The grid planner's detection factor goes through the same line of sight."""
    from persistmon.planners import _miss
    from persistmon.sensing import pack as pack_sensors

    wall = obstacle_shapes((Obstacle(7.0, 1.25, 1.0, polygon=((5.0, 1.2), (9.0, 1.2),
                                                               (9.0, 1.3), (5.0, 1.3))),))
    sensors = pack_sensors(None, np.array([1.0]))[0]
    target = np.array([[7.0, 0.8]])
    behind, beside = np.array([[7.0, 1.7]]), np.array([[7.0, 0.2]])
    east = np.array([[1.0, 0.0]])  # the heading (a camera's; the linear model ignores it)
    assert _miss(behind, target, sensors, 0, wall, east)[0, 0] == 1.0  # hidden: never detected
    assert _miss(beside, target, sensors, 0, wall, east)[0, 0] < 1.0
    assert _miss(beside, target, sensors, 0, pack([("disc", wall.discs[0])]), east)[0, 0] == 1.0


def test_online_detections_use_the_polygons():
    sh = obstacle_shapes(OBSTACLES)
    rng = np.random.default_rng(10)
    pos = rng.uniform([0, 0], [10, 5], size=(2, 30, 2))
    pts = rng.uniform([0, 0], [10, 5], size=(15, 2))
    seen = detections(pos, pts, np.array([20.0, 20.0]), sh)
    for k in range(30):
        for m in range(15):
            lines = [LineString([pos[n, k], pts[m]]) for n in range(2)]
            clear = [not (ln.intersects(Polygon(BUILDING)) or ln.intersects(Polygon(SHED))
                          or ln.distance(Point(DISC[:2])) < DISC[2]) for ln in lines]
            assert seen[k, m] == any(clear)
    # an obstacle is found when its edge (not its bounding disc) comes in range
    near = np.array([[[9.3, 3.0]]])  # 0.8 from the building's edge, 0.8 + from its disc
    edge = edge_detections(near, list(OBSTACLES[:1]), np.array([1.0]))
    assert edge.tolist() == [[True]]
    assert not edge_detections(np.array([[[9.7, 3.8]]]), list(OBSTACLES[:1]),
                               np.array([1.0])).any()


def test_exploration_cells_lie_in_the_area():
    from persistmon.online import exploration_cells

    scn = pm.load_scenario(EXAMPLE)
    cells = exploration_cells(scn)
    square = exploration_cells(dataclasses.replace(
        scn, mission=dataclasses.replace(scn.mission, boundary=None, holes=())))
    assert 0 < len(cells) < len(square)
    assert all(AREA_SHAPE.intersects(Point(c)) for c in cells)
    assert sum(AREA_SHAPE.intersects(Point(c)) for c in square) == len(cells)


# -- the scenario -------------------------------------------------------------------------------

BASE = """\
[mission]
boundary = [[0, 0], [10, 0], [10, 5], [6, 5], [6, 8], [0, 8]]
holes = [[[2.0, 5.2], [3.2, 4.8], [3.8, 5.8], [3.0, 6.8], [2.0, 6.4]]]
horizon = 4.0
time_step = 0.1

[uncertainty]
growth_rate = 0.1
reduction_rate = 3.0

[[targets]]
x = 1.0
y = 1.0

[[agents]]
sensing_radius = 1.0
order = 1

[[obstacles]]
polygon = [[6.5, 1.5], [8.5, 1.5], [8.5, 2.5], [7.5, 2.5], [7.5, 3.5], [6.5, 3.5]]
"""


def _load(text: str, source="s.toml"):
    import tomllib

    return parse_scenario(tomllib.loads(text), source)


def test_scenario_with_a_boundary():
    scn = _load(BASE)
    m = scn.mission
    assert (m.width, m.height) == (10.0, 8.0)
    assert m.boundary[3] == (6.0, 5.0) and len(m.holes) == 1
    ob = scn.obstacles[0]
    assert ob.polygon[0] == (6.5, 1.5) and ob.known
    c = Polygon(ob.polygon).centroid
    assert (ob.x, ob.y) == pytest.approx((c.x, c.y))
    assert ob.radius == pytest.approx(max(np.hypot(x - c.x, y - c.y) for x, y in ob.polygon))
    # a closing vertex that repeats the first is dropped
    closed = _load(BASE.replace("[6, 8], [0, 8]]", "[6, 8], [0, 8], [0, 0]]"))
    assert closed.mission.boundary == m.boundary


def test_polygon_obstacles_can_be_hidden():
    scn = _load(BASE.replace("[[obstacles]]\n", "[[obstacles]]\nknown = false\n"))
    assert not scn.obstacles[0].known and scn.obstacles[0].polygon is not None


def test_outlines_go_through_the_frame():
    """Every coordinate of an outline passes through the scenario's frame (``to_local``)."""
    from persistmon.frame import Shift
    from persistmon.scenario.area import read_outline
    from persistmon.scenario.checker import Checker

    shift = Shift(origin=(100.0, 200.0))
    out = read_outline(Checker("s.toml"), [[100, 200], [104, 200], [104, 203]],
                       "mission.boundary", shift)
    assert out == ((0.0, 0.0), (4.0, 0.0), (4.0, 3.0))
    with pytest.raises(ScenarioError, match=r"mission.boundary\[0\] must have coordinates >= 0"):
        read_outline(Checker("s.toml"), [[99, 200], [104, 200], [104, 203]],
                     "mission.boundary", shift)


def test_grid_points_outside_the_area_are_left_out():
    text = BASE.replace("[[targets]]\nx = 1.0\ny = 1.0\n",
                        "[target_grid]\nx = [0.5, 9.5]\ny = [0.5, 7.5]\nshape = [10, 8]\n")
    scn = _load(text)
    inside = [Point(x, y) for y in np.linspace(0.5, 7.5, 8) for x in np.linspace(0.5, 9.5, 10)
              if AREA_SHAPE.intersects(Point(x, y))]
    assert len(scn.targets) == len(inside) < 80
    assert all(AREA_SHAPE.intersects(Point(t.x, t.y)) for t in scn.targets)


BAD = {
    "self-intersecting obstacle": (
        ("polygon = [[6.5, 1.5], [8.5, 1.5], [8.5, 2.5], [7.5, 2.5], [7.5, 3.5], [6.5, 3.5]]",
         "polygon = [[1, 1], [4, 4], [4, 1], [1, 4]]"),
        "s.toml: obstacles[0].polygon self-intersects near (2.5, 2.5)"),
    "self-intersecting boundary": (
        ("[[0, 0], [10, 0], [10, 5], [6, 5], [6, 8], [0, 8]]",
         "[[0, 0], [10, 0], [0, 8], [10, 8]]"),
        "mission.boundary self-intersects near (5, 4)"),
    "too few vertices": (("[6, 8], [0, 8]]", "[6, 8], [6, 8]]\nnothing = 0"), None),
    "two vertices": (("[[0, 0], [10, 0], [10, 5], [6, 5], [6, 8], [0, 8]]", "[[0, 0], [10, 0]]"),
                     "mission.boundary must be an array of at least 3 points"),
    "repeated vertices": (("[[0, 0], [10, 0], [10, 5], [6, 5], [6, 8], [0, 8]]",
                           "[[0, 0], [10, 0], [10, 0], [0, 0]]"),
                          "mission.boundary must have at least 3 distinct vertices"),
    "collinear": (("[[0, 0], [10, 0], [10, 5], [6, 5], [6, 8], [0, 8]]",
                   "[[0, 0], [5, 0], [10, 0]]"), "mission.boundary has zero area"),
    # a boundary with a negative coordinate is shifted to start at the origin (test_frame.py)
    "not a point": (("[6, 8], [0, 8]]", "[6, 8], [0]]"),
                    "mission.boundary[5] must be two numbers [x, y]"),
    "not a number": (("[6, 8], [0, 8]]", '[6, 8], [0, "8"]]'),
                     "mission.boundary[5] must be a number"),
    "width with a boundary": (("horizon = 4.0", "horizon = 4.0\nwidth = 10.0"),
                              "mission.width must not be given with mission.boundary"),
    "holes without a boundary": (
        ("boundary = [[0, 0], [10, 0], [10, 5], [6, 5], [6, 8], [0, 8]]",
         "width = 10.0\nheight = 8.0"), "mission.holes needs mission.boundary"),
    "hole outside": (("[[2.0, 5.2], [3.2, 4.8]", "[[2.0, 5.2], [13.2, 4.8]"),
                     "mission.holes[0] must lie inside mission.boundary"),
    "overlapping holes": (("[3.0, 6.8], [2.0, 6.4]]]",
                           "[3.0, 6.8], [2.0, 6.4]], [[2.5, 5.5], [3.0, 5.5], [3.0, 6.0]]]"),
                          "mission.holes[1] overlaps mission.holes[0]"),
    "hole along the boundary": (
        ("[[2.0, 5.2], [3.2, 4.8], [3.8, 5.8], [3.0, 6.8], [2.0, 6.4]]",
         "[[0.0, 5.0], [1.0, 5.0], [1.0, 6.0], [0.0, 6.0]]"),
        "mission.holes[0] shares an edge with mission.boundary near (0, 5.5)"),
    "holes along each other": (
        ("[3.0, 6.8], [2.0, 6.4]]]",
         "[3.0, 6.8], [2.0, 6.4]], [[1.0, 1.0], [2.0, 1.0], [2.0, 2.0], [1.0, 2.0]], "
         "[[2.0, 1.0], [3.0, 1.0], [3.0, 2.0], [2.0, 2.0]]]"),
        "mission.holes[2] shares an edge with mission.holes[1] near (2, 1.5)"),
    "holes not an array": ((f"holes = [{list(map(list, HOLE))}]".replace("'", ""),
                            'holes = "pond"'), "mission.holes must be an array of outlines"),
    "huge coordinate": (("[6, 8], [0, 8]]", "[6, 8], [0, 1e120]]"),
                        "mission.boundary[5] must have coordinates <= 1e+100"),
    "x with polygon": (("[[obstacles]]\n", "[[obstacles]]\nx = 1.0\n"),
                       "obstacles[0].x must not be given with polygon"),
    "polygon not an array": ((f"polygon = {list(map(list, BUILDING))}", "polygon = 3"),
                             "obstacles[0].polygon must be an array of at least 3 points"),
    "grid outside the area": (("[[targets]]\nx = 1.0\ny = 1.0\n",
                               "[target_grid]\nx = [8, 9]\ny = [6, 7]\nshape = [2, 2]\n"),
                              "target_grid has no point inside mission.boundary"),
    "target outside": (("x = 1.0\ny = 1.0", "x = 8.0\ny = 7.0"),
                       "targets[0] must lie inside mission.boundary (not in a hole)"),
    "target in a hole": (("x = 1.0\ny = 1.0", "x = 3.0\ny = 5.8"),
                         "targets[0] must lie inside mission.boundary (not in a hole)"),
    "moving target": (("x = 1.0\ny = 1.0", "x = 1.0\ny = 1.0\n"
                       "motion = { kind = \"linear\", velocity = [1, 0] }"),
                      "targets[0].motion is not supported with mission.boundary"),
    "start outside": (("order = 1", "order = 1\nstart = [8.0, 7.0]"),
                      "agents[0].start must lie inside mission.boundary (not in a hole)"),
    "start in a polygon": (("order = 1", "order = 1\nstart = [7.0, 3.0]"),
                           "agents[0].start is inside obstacles[0] (a polygon)"),
    "polygon and radius": (("[[obstacles]]\n", "[[obstacles]]\nradius = 1.0\n"),
                           "obstacles[0].radius must not be given with polygon"),
    "obstacle beyond the box": (("[6.5, 3.5]]\n", "[6.5, 30.5]]\n"),
                                "obstacles[0].polygon[5] must lie in the mission [0, 10] x [0, 8]"),
}


@pytest.mark.parametrize("edit, expected", BAD.values(), ids=BAD.keys())
def test_bad_polygon_scenario(edit, expected):
    old, new = edit
    assert old in BASE, old
    text = BASE.replace(old, new, 1)
    if expected is None:  # the edit makes only two distinct points: refused as such
        expected = "mission.boundary"
        text = BASE.replace("[[0, 0], [10, 0], [10, 5], [6, 5], [6, 8], [0, 8]]",
                            "[[0, 0], [10, 0], [0, 0]]")
    with pytest.raises(ScenarioError) as info:
        _load(text)
    message = str(info.value)
    assert "\n" not in message and message.startswith("s.toml: "), message
    assert expected in message, message


def test_disc_targets_inside_obstacles_are_allowed_as_before():
    """A target inside an obstacle is allowed, polygon or disc (as discs always were)."""
    scn = _load(BASE.replace("x = 1.0\ny = 1.0", "x = 7.0\ny = 2.0"))
    assert (scn.targets[0].x, scn.targets[0].y) == (7.0, 2.0)


# -- the example on the command line ------------------------------------------------------------

def test_example_evaluates_and_optimizes_feasibly(tmp_path, capsys):
    assert main(["evaluate", str(EXAMPLE), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert set(report["feasibility"]) >= {"inside_mission", "min_obstacle_clearance"}
    out = tmp_path / "run"
    assert main(["optimize", str(EXAMPLE), "--iterations", "15", "--starts", "2", "--quiet",
                 "--workers", "1", "--out", str(out)]) == 0
    result = json.loads((out / "result.json").read_text())
    assert result["feasibility"]["feasible"]
    pos = np.asarray(result["trajectory"]["positions"], dtype=float)
    flat = pos.reshape(-1, 2)
    assert all(AREA_SHAPE.intersects(Point(p)) for p in flat)
    assert not any(Polygon(BUILDING).contains(Point(p)) or Polygon(SHED).contains(Point(p))
                   for p in flat)
    assert main(["evaluate", str(EXAMPLE), "--params", str(out / "result.json")]) == 0


def test_an_infeasible_plan_fails_plainly(tmp_path, capsys):
    """A plan that leaves the area (a start across the L's missing corner, no iterations to
    mend it) is returned as it is and the run says so plainly: exit status 1, the
    violation named, by how much recorded."""
    text = EXAMPLE.read_text(encoding="utf-8").replace(
        "order = 2", "order = 1\ninitial = { ax_0 = 6.0, ay_0 = 4.5, ax_1 = 3.0, ay_1 = 2.5, "
        "phx_1 = 1.5707963, phy_1 = 0.0, fx = 1.0 }")
    scenario = tmp_path / "leaves.toml"
    scenario.write_text(text, encoding="utf-8")
    out = tmp_path / "run"
    assert main(["optimize", str(scenario), "--method", "lbfgsb", "--iterations", "0",
                 "--quiet", "--workers", "1", "--out", str(out)]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(
        "persistmon: error: no feasible trajectory was found: violates mission"), err
    result = json.loads((out / "result.json").read_text())
    assert "mission" in result["feasibility"]["violated"]
    flat = np.asarray(result["trajectory"]["positions"], dtype=float).reshape(-1, 2)
    outside = max(AREA_SHAPE.distance(Point(p)) for p in flat)
    assert outside > 0.5
    assert result["feasibility"]["max_outside"] == pytest.approx(outside)


# -- on the outline itself ----------------------------------------------------------------------

#: points exactly on an edge (not a vertex) of the area (boundary and hole) and of the
#: building, with the outward normal there (where the signed distance is differentiable)
ON_EDGES = [
    ("area", (10.0, 2.5), (1.0, 0.0)),
    ("area", (3.0, 0.0), (0.0, -1.0)),
    ("area", (8.0, 5.0), (0.0, 1.0)),  # the L's inner edge
    ("area", (2.0, 5.8), (1.0, 0.0)),  # the hole's left edge: outward is into the hole
    ("building", (8.5, 2.0), (1.0, 0.0)),
    ("building", (7.0, 3.5), (0.0, 1.0)),
    ("building", (7.5, 3.0), (1.0, 0.0)),  # the edge at the L's concave corner
]


@pytest.mark.parametrize("which, p, normal", ON_EDGES)
def test_gradient_on_an_edge_is_its_outward_normal(which, p, normal):
    """On an edge the signed distance is differentiable (it crosses 0 linearly along the
    normal): its gradient is the outward normal, as its central differences say, not 0."""
    rings = {"area": [BOUNDARY, HOLE], "building": [BUILDING]}[which]
    sh = pack([("polygon", rings)])
    sd, gx, gy = shape_distance(p[0], p[1], 0, sh)
    assert sd == 0.0
    h = 1e-6
    fx = (shape_distance(p[0] + h, p[1], 0, sh)[0]
          - shape_distance(p[0] - h, p[1], 0, sh)[0]) / (2 * h)
    fy = (shape_distance(p[0], p[1] + h, 0, sh)[0]
          - shape_distance(p[0], p[1] - h, 0, sh)[0]) / (2 * h)
    np.testing.assert_allclose([fx, fy], normal, atol=1e-9)
    np.testing.assert_allclose([gx, gy], normal, atol=1e-12)


def test_gradient_on_an_oblique_edge_is_its_normal():
    """A point on an oblique edge (the shed's, the hole's) up to rounding: the gradient is
    the edge's outward normal, not the direction of the rounding error."""
    for rings, (a, b) in (([SHED], (SHED[0], SHED[1])), ([BOUNDARY, HOLE], (HOLE[0], HOLE[1])),
                          ([BOUNDARY, HOLE], (HOLE[2], HOLE[3]))):
        sh = pack([("polygon", rings)])
        a, b = np.asarray(a), np.asarray(b)
        e = b - a
        n = np.array([e[1], -e[0]]) / np.hypot(*e)
        probe = 0.5 * (a + b) + 1e-4 * n  # which side of the edge n points to
        if Polygon(*([rings[0]] if len(rings) == 1 else [rings[0], rings[1:]])).contains(
                Point(probe)):
            n = -n
        for t in np.linspace(0.05, 0.95, 19):
            p = a + t * e
            _, gx, gy = shape_distance(p[0], p[1], 0, sh)
            np.testing.assert_allclose([gx, gy], n, atol=1e-9)


def test_area_penalty_gradient_on_the_boundary():
    """The area penalty with a margin at positions exactly on the boundary: its gradient
    (through the signed distance's) matches central differences."""
    prob = _fake_problem()
    term = MissionBoundary(margin=0.4)
    pos = np.array([[p for w, p, _ in ON_EDGES if w == "area"]], dtype=float)
    value, G = term.evaluate(prob, pos, True)
    h = 1e-6
    fd = np.zeros_like(pos)
    for idx in np.ndindex(pos.shape):
        up, down = pos.copy(), pos.copy()
        up[idx] += h
        down[idx] -= h
        fd[idx] = (term.evaluate(prob, up, False)[0]
                   - term.evaluate(prob, down, False)[0]) / (2 * h)
    assert np.abs(fd).min(axis=-1).max() < 1e-6 and np.abs(fd).max() > 0.05
    np.testing.assert_allclose(G, fd, rtol=1e-6, atol=1e-9)


# -- degenerate input -------------------------------------------------------------------------

def test_signed_distance_on_degenerate_rings():
    """Clockwise rings, a hole touching the outline at a vertex, and points level with the
    vertices (the even-odd ray through them) or on them: the signed distance is shapely's."""
    outer = ((0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0))
    hole = ((0.0, 5.0), (3.0, 4.0), (3.0, 6.0))  # touches the outline at (0, 5)
    area = Polygon(outer, [hole])
    assert area.is_valid
    points = [(x, y) for y in (0.0, 4.0, 5.0, 6.0, 10.0) for x in np.linspace(-1, 11, 49)]
    points += [(x, y) for x, y in np.random.default_rng(11).uniform(-1, 11, (500, 2))]
    for rings in ([outer, hole], [outer[::-1], hole[::-1]], [outer[::-1], hole]):
        sh = pack([("polygon", rings)])
        for x, y in points:
            d = area.boundary.distance(Point(x, y))
            expect = -d if area.contains(Point(x, y)) else d
            assert shape_distance(x, y, 0, sh)[0] == pytest.approx(expect, abs=1e-12), (x, y)


def test_segment_blocked_through_vertices_and_along_edges():
    """Segments that touch a polygon at a vertex, run along an edge, end on it or lie
    inside it are blocked exactly when shapely says they meet it."""
    square = ((0.0, 0.0), (4.0, 0.0), (4.0, 4.0), (0.0, 4.0))
    sh = pack([("polygon", [square])])
    cases = [((-1, -1), (5, 5)), ((-1, 1), (1, -1)), ((-1, 0), (5, 0)), ((0, -1), (0, 5)),
             ((-1, -1), (0, 0)), ((-1, 5), (5, -1)), ((5, 5), (6, 6)), ((1, 1), (2, 2)),
             ((-1, 4), (5, 4)), ((-2, 0), (-1, 0)), ((4, -1), (5, 0)), ((2, 2), (2, 2)),
             ((5, 5), (5, 5)), ((4, 4), (4, 4)), ((-1, 2), (0, 2)), ((5, 2), (4.5, 6))]
    for a, b in cases:
        expect = LineString([a, b]).intersects(Polygon(square)) if a != b else \
            Point(a).intersects(Polygon(square))
        assert segment_blocked(*a, *b, sh) == expect, (a, b)


def test_an_infeasible_baseline_fails_plainly(tmp_path, capsys):
    """A wall across the area that no tour can route around (it joins the area's edges): the
    TSP patrol goes through it, and ``baseline`` says so as ``optimize`` does: exit 1, one
    line on stderr naming the violation (it used to print only "feasible NO")."""
    text = EXAMPLE.read_text(encoding="utf-8").replace(
        "polygon = [[1.5, 1.8], [3.0, 1.5], [3.4, 2.9], [2.0, 3.2]]",
        "polygon = [[0, 3.7], [10, 3.7], [10, 3.8], [0, 3.8]]")
    scenario = tmp_path / "wall.toml"
    scenario.write_text(text, encoding="utf-8")
    assert main(["baseline", str(scenario), "--kind", "tsp", "--out", str(tmp_path / "b")]) == 1
    captured = capsys.readouterr()
    err = captured.err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(
        "persistmon: error: the tsp patrol is not feasible: violates obstacles"), err
    assert "feasible    NO" in captured.out
