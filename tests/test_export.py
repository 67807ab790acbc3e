"""``persistmon export``: every format read back by an independent reader (pymavlink's
waypoint loader, json + shapely, ElementTree, csv) and compared with the plan; the waypoints
within the tolerance of a finely flown plan; the loop; the command line's errors."""

from __future__ import annotations

import csv
import dataclasses
import json
import math
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, shape

from persistmon import export as ex
from persistmon.cli import main
from persistmon.frame import Frame
from persistmon.geometry import free_space
from persistmon.motion import fly
from persistmon.problem import Problem
from persistmon.results import load_result

SCENARIO = """\
name = "export-test"

[mission]
width = 60.0
height = 40.0
horizon = 200.0
time_step = 0.05

[uncertainty]
growth_rate = 0.1
reduction_rate = 3.0
initial = 1.0

[[targets]]
x = 10.0
y = 10.0

[[targets]]
x = 45.0
y = 30.0

# a closed ellipse flown counter-clockwise from (32, 20), past an obstacle inside it
[[agents]]
sensing_radius = 3.0
speed = 2.0
trajectory = "ellipse"
initial = { cx = 20.0, cy = 20.0, a = 12.0, b = 8.0, rot = 0.0, phase = 0.0 }

# a Fourier curve with fx = 1: it closes every unit of its parameter
[[agents]]
sensing_radius = 2.5
speed = 1.5
trajectory = "fourier"
order = 1
[agents.initial]
ax_0 = 46.0
ay_0 = 20.0
ax_1 = 10.0
ay_1 = 12.0
phx_1 = 1.5707963
phy_1 = 0.0
fx = 1.0

# a Fourier curve with fx = 1.2345: it does not close
[[agents]]
sensing_radius = 2.0
speed = 1.0
trajectory = "fourier"
order = 1
initial = { ax_0 = 30.0, ay_0 = 8.0, ax_1 = 6.0, ay_1 = 5.0, phx_1 = 0.3, phy_1 = 0.0, fx = 1.2345 }

[[obstacles]]
x = 30.0
y = 21.5
radius = 0.8
"""

LON0, LAT0 = 8.5, 47.4


class Equirectangular(Frame):
    """The test's own geographic frame: planning metres east and north of (LON0, LAT0), by
    the equirectangular map with the ellipsoid's radii there (independent of
    persistmon.frame's projection, which test_a_geographic_scenario_round_trips uses)."""

    # WGS 84's radii of curvature at LAT0: along the meridian (M) and across it (N)
    _A, _E2 = 6_378_137.0, 0.00669437999014
    _S = math.sin(math.radians(LAT0)) ** 2
    M = _A * (1 - _E2) / (1 - _E2 * _S) ** 1.5
    N = _A / math.sqrt(1 - _E2 * _S)

    @property
    def geographic(self) -> bool:
        return True

    def to_lonlat(self, xy):
        xy = np.asarray(xy, dtype=float)
        lat = LAT0 + np.degrees(xy[..., 1] / self.M)
        lon = LON0 + np.degrees(xy[..., 0] / (self.N * math.cos(math.radians(LAT0))))
        return np.stack([lon, lat], axis=-1)

    def __eq__(self, other):
        return isinstance(other, Equirectangular)

    def __hash__(self):
        return 1


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """A result of the scenario above (its initial curves, no iteration), written to disk."""
    from persistmon.optimize import optimize
    from persistmon.scenario import load_scenario

    folder = tmp_path_factory.mktemp("export")
    (folder / "scenario.toml").write_text(SCENARIO)
    result = optimize(load_scenario(folder / "scenario.toml"), "lbfgsb", iterations=0,
                      starts=1)
    assert result.feasible, result.feasibility
    path = result.write(folder / "run")
    return path, load_result(path)


@pytest.fixture(scope="module")
def geo(run):
    """The same result with a geographic frame."""
    _, result = run
    scn = dataclasses.replace(result.scenario, frame=Equirectangular())
    return dataclasses.replace(result, scenario=scn)


def fine_plan(result, n: int, duration: float, steps: int = 40_000) -> np.ndarray:
    """Agent ``n`` flown over ``duration`` s at ``steps`` steps (finer than the export's)."""
    prob = Problem(result.scenario)
    z = prob.split(prob.to_internal(result.parameters))[n]
    return fly(prob.families[n], z, float(prob.speed[n]), duration / steps, steps).position


def _to_polyline(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """The distance of each of ``points`` to the polyline through ``line``."""
    a, b = line[:-1], line[1:]
    ab = b - a
    best = np.full(len(points), np.inf)
    for i in range(len(a)):  # a loop over the (few) segments, vectorized over the points
        den = float(ab[i] @ ab[i])
        u = np.clip((points - a[i]) @ ab[i] / den, 0, 1) if den > 0 else np.zeros(len(points))
        best = np.minimum(best, np.hypot(*(points - a[i] - u[:, None] * ab[i]).T))
    return best


def distance_both_ways(coarse: np.ndarray, fine: np.ndarray) -> float:
    """The Hausdorff distance between a polyline of few vertices ``coarse`` and a finely
    sampled path ``fine``: exact from every vertex of ``fine`` to ``coarse``, and from
    ``coarse`` cut to 1 mm to the nearest vertex of ``fine`` (an upper bound)."""
    from scipy.spatial import cKDTree

    there = _to_polyline(fine, coarse).max()
    dense = np.asarray(shapely.segmentize(LineString(coarse), 0.001).coords)
    back = cKDTree(fine).query(dense)[0].max()
    return float(max(there, back))


# -- the decimation --------------------------------------------------------------------------

def test_douglas_peucker_is_shapely_simplify_on_an_open_line():
    rng = np.random.default_rng(3)
    pts = np.cumsum(rng.normal(size=(400, 2)), axis=0)
    for tol in (0.5, 2.0, 6.0):
        keep = ex.douglas_peucker(pts, tol)
        ref = np.asarray(LineString(pts).simplify(tol, preserve_topology=False).coords)
        np.testing.assert_array_equal(pts[keep], ref)
        # every dropped point lies within tol of the chord that replaces it
        assert _to_polyline(pts, pts[keep]).max() <= tol
        assert len(keep) < len(pts)


def test_douglas_peucker_keeps_out_of_the_forbidden():
    # a half circle about a disc of radius 0.5: the chord from end to end crosses it
    from shapely.geometry import Point

    th = np.linspace(0, np.pi, 501)
    pts = np.column_stack([np.cos(th), np.sin(th)])
    disc = Point(0.0, 0.0).buffer(0.5)
    plain = ex.douglas_peucker(pts, 10.0)
    assert len(plain) == 2 and LineString(pts[plain]).intersects(disc)
    kept = ex.douglas_peucker(pts, 10.0, lambda a, b: not LineString([a, b]).intersects(disc))
    assert len(kept) > 2 and not LineString(pts[kept]).intersects(disc)


@pytest.mark.parametrize("tol", [0.05, 0.5, 2.0])
def test_waypoints_within_tolerance_of_the_finely_flown_plan(run, tol):
    _, result = run
    plan = ex.plan_from_result(result, tol)
    for p in plan.agents:
        duration = p.period if p.closed else plan.horizon
        fine = fine_plan(result, p.agent, duration)
        assert distance_both_ways(p.xy, fine) <= tol
        # the waypoints are points of the plan, at the plan's times
        grid = np.linspace(0.0, duration, len(fine))
        at = np.column_stack([np.interp(p.t, grid, fine[:, 0]), np.interp(p.t, grid, fine[:, 1])])
        np.testing.assert_allclose(p.xy, at, atol=1e-3)
        assert np.all(np.diff(p.t) > 0) and len(p.xy) < len(p.samples)
    # a finer tolerance needs more waypoints
    if tol > 0.05:
        finer = ex.plan_from_result(result, tol / 10)
        assert all(len(f.xy) > len(c.xy) for f, c in zip(finer.agents, plan.agents,
                                                          strict=True))


def test_one_period_of_a_closed_curve(run):
    _, result = run
    plan = ex.plan_from_result(result, 0.5)
    closed = [p.closed for p in plan.agents]
    assert closed == [True, True, False]
    prob = Problem(result.scenario)
    for p in plan.agents[:2]:
        # a lap: the path returns to where it began, at the period, after speed * period
        np.testing.assert_allclose(p.xy[0], p.xy[-1])
        assert p.t[0] == 0.0 and p.t[-1] == pytest.approx(p.period)
        fine = fine_plan(result, p.agent, p.period)
        np.testing.assert_allclose(fine[-1], fine[0], atol=1e-6)
        length = float(np.sum(np.hypot(*np.diff(fine, axis=0).T)))
        assert length == pytest.approx(p.speed * p.period, rel=1e-6)
        # ...and it is the first return (half a lap is far from the start)
        half = fine_plan(result, p.agent, p.period / 2, 1000)[-1]
        assert np.hypot(*(half - fine[0])) > 5.0
        assert p.speed == prob.speed[p.agent]
    # the ellipse of semi-axes 12 and 8: its perimeter (Ramanujan) / 2 m/s
    a, b = 12.0, 8.0
    h = ((a - b) / (a + b)) ** 2
    perimeter = math.pi * (a + b) * (1 + 3 * h / (10 + math.sqrt(4 - 3 * h)))
    assert plan.agents[0].period == pytest.approx(perimeter / 2.0, rel=1e-6)
    open_ = plan.agents[2]
    assert open_.period is None and open_.t[-1] == pytest.approx(plan.horizon)
    assert "does not close" in open_.note


def test_waypoints_do_not_cut_across_the_obstacle(run):
    _, result = run
    plan = ex.plan_from_result(result, 4.0)
    p = plan.agents[0]
    free = free_space(result.scenario)
    assert free.covers(LineString(p.xy))
    # plain Douglas-Peucker at that tolerance would cut the obstacle
    plain = p.samples[ex.douglas_peucker(p.samples, 4.0 - p.sampling_error)]
    assert not free.covers(LineString(plain))
    assert distance_both_ways(p.xy, fine_plan(result, 0, p.period)) <= 4.0


L_AREA = """\
name = "l-area"

[mission]
boundary = [[0.0, 0.0], [10.0, 0.0], [10.0, 5.0], [6.0, 5.0], [6.0, 8.0], [0.0, 8.0]]
horizon = 30.0
time_step = 0.02

[uncertainty]
growth_rate = 0.1
reduction_rate = 3.0

[[targets]]
x = 9.0
y = 2.0

[[agents]]
sensing_radius = 1.0
trajectory = "spline"
control_points = 6
# an L-shaped loop turning round the area's inner corner (6, 5)

[agents.initial]
x_0 = 2.0
y_0 = 2.0
x_1 = 8.0
y_1 = 2.0
x_2 = 8.5
y_2 = 4.0
x_3 = 5.5
y_3 = 4.3
x_4 = 5.0
y_4 = 6.8
x_5 = 2.0
y_5 = 6.3
"""


def test_waypoints_stay_in_a_polygonal_area(tmp_path):
    from persistmon.optimize import optimize
    from persistmon.scenario import load_scenario

    (tmp_path / "l.toml").write_text(L_AREA)
    result = optimize(load_scenario(tmp_path / "l.toml"), "lbfgsb", iterations=0, starts=1)
    assert result.feasible
    plan = ex.plan_from_result(result, 2.0)
    p = plan.agents[0]
    free = free_space(result.scenario)
    assert p.closed and free.covers(LineString(p.xy)) and not p.note
    plain = p.samples[ex.douglas_peucker(p.samples, 2.0 - p.sampling_error)]
    assert not free.covers(LineString(plain))  # it would cut across the missing corner
    assert distance_both_ways(p.xy, fine_plan(result, 0, p.period)) <= 2.0


def test_a_plan_that_dips_outside_holds_its_waypoints_to_that_depth(run):
    _, result = run
    free = ex.FreeSpace(result.scenario)
    # a path along y = 20.75 grazes the obstacle (its disc's lowest point at y = 20.7)
    x = np.linspace(28.0, 32.0, 401)
    samples = np.column_stack([x, np.full_like(x, 20.75)])
    allowed, excursion = free.segments_for(samples)
    assert 0.04 < excursion < 0.06
    assert allowed(np.array([28.0, 20.74]), np.array([32.0, 20.74]))
    assert not allowed(np.array([28.0, 20.9]), np.array([32.0, 20.9]))
    inside, zero = free.segments_for(samples - [0.0, 1.0])
    assert zero == 0.0 and not inside(np.array([28.0, 20.74]), np.array([32.0, 20.74]))


# -- each format, read back ----------------------------------------------------------------

def test_geojson_read_back_with_json_and_shapely(run, tmp_path):
    _, result = run
    plan = ex.plan_from_result(result, 0.5)
    (out,) = ex.write(plan, "geojson", tmp_path / "plan.geojson", footprint=True)
    data = json.loads(out.read_text())
    assert data["type"] == "FeatureCollection"
    paths = [f for f in data["features"] if f["properties"]["kind"] == "path"]
    prints = [f for f in data["features"] if f["properties"]["kind"] == "footprint"]
    assert len(paths) == len(prints) == 3
    for f, g, p in zip(paths, prints, plan.agents, strict=True):
        line = shape(f["geometry"])
        assert line.geom_type == "LineString"
        np.testing.assert_allclose(np.asarray(line.coords), p.xy, atol=1e-6)
        np.testing.assert_allclose(f["properties"]["times"], p.t, atol=1e-6)
        assert f["properties"]["period"] == (pytest.approx(p.period) if p.closed else None)
        assert f["properties"]["closed"] == p.closed
        duration = p.period if p.closed else plan.horizon
        assert distance_both_ways(np.asarray(line.coords),
                                  fine_plan(result, p.agent, duration)) <= 0.5
        poly = shape(g["geometry"])
        assert poly.is_valid and poly.geom_type in ("Polygon", "MultiPolygon")
        for part in getattr(poly, "geoms", [poly]):  # the right-hand rule
            assert part.exterior.is_ccw and not any(r.is_ccw for r in part.interiors)
        # the footprint holds the path with its sensing radius around it (to the buffer's
        # polygonal arcs, not cut inwards by a simplification), and no more
        r = p.footprint_radius  # the model's reach: the sensing radius for these discs
        assert poly.covers(line.buffer(0.99 * r))
        assert poly.area >= 0.995 * line.buffer(r).area
        assert line.buffer(r + 0.01).covers(poly)  # the coordinates are rounded
    assert not list(tmp_path.glob(".*.tmp"))  # written atomically: no temporary file left


def test_csv_read_back(run, tmp_path):
    _, result = run
    plan = ex.plan_from_result(result, 0.5)
    (out,) = ex.write(plan, "csv", tmp_path / "plan.csv")
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["agent", "t", "x", "y", "heading", "speed"]
    for p in plan.agents:
        mine = [r for r in rows if int(r["agent"]) == p.agent]
        xy = np.array([[float(r["x"]), float(r["y"])] for r in mine])
        np.testing.assert_allclose(xy, p.xy, atol=1e-6)
        np.testing.assert_allclose([float(r["t"]) for r in mine], p.t, atol=1e-6)
        assert {float(r["speed"]) for r in mine} == {p.speed}
        # heading: degrees clockwise from +y (north) of the plan's direction there, from a
        # finite difference of the finely flown plan
        duration = p.period if p.closed else plan.horizon
        steps = 40_000
        fine = fine_plan(result, p.agent, duration, steps)
        k = np.clip(np.round(p.t / duration * steps).astype(int), 1, steps - 1)
        d = fine[k + 1] - fine[k - 1]
        expected = np.degrees(np.arctan2(d[:, 0], d[:, 1])) % 360
        got = np.array([float(r["heading"]) for r in mine])
        diff = (got - expected + 180) % 360 - 180
        assert np.abs(diff).max() < 1.0
    # the ellipse starts at its right end flying north (counter-clockwise)
    assert float(rows[0]["heading"]) == pytest.approx(0.0, abs=1e-3)


def test_csv_geographic_columns(geo, tmp_path):
    plan = ex.plan_from_result(geo, 0.5)
    (out,) = ex.write(plan, "csv", tmp_path / "plan.csv")
    with open(out, newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert list(rows[0]) == ["agent", "t", "x", "y", "lon", "lat", "heading", "speed"]
    first = [r for r in rows if r["agent"] == "0"]
    ll = np.array([[float(r["lon"]), float(r["lat"])] for r in first])
    np.testing.assert_allclose(ll, Equirectangular().to_lonlat(plan.agents[0].xy), atol=1e-9)
    xy = np.array([[float(r["x"]), float(r["y"])] for r in first])  # the planning metres
    np.testing.assert_allclose(xy, plan.agents[0].xy, atol=1e-6)
    # true north: the ellipse starts heading north
    assert float(first[0]["heading"]) == pytest.approx(0.0, abs=1e-3)
    assert float(first[0]["heading"]) >= 0


class LonLatScenario(Equirectangular):
    """A scenario whose own coordinates are longitude and latitude (as ``EPSG:4326``)."""

    def to_scenario(self, xy):
        return self.to_lonlat(xy)


def test_csv_x_y_are_metres_when_the_scenario_is_in_degrees(geo, tmp_path):
    scn = dataclasses.replace(geo.scenario, frame=LonLatScenario())
    plan = ex.plan_from_result(dataclasses.replace(geo, scenario=scn), 0.5)
    (out,) = ex.write(plan, "csv", tmp_path / "plan.csv")
    with open(out, newline="") as fh:
        first = [r for r in csv.DictReader(fh) if r["agent"] == "0"]
    xy = np.array([[float(r["x"]), float(r["y"])] for r in first])
    np.testing.assert_allclose(xy, plan.agents[0].xy, atol=1e-6)
    ll = np.array([[float(r["lon"]), float(r["lat"])] for r in first])
    np.testing.assert_allclose(ll, LonLatScenario().to_lonlat(plan.agents[0].xy), atol=1e-9)


def test_kml_read_back_with_elementtree(geo, tmp_path):
    plan = ex.plan_from_result(geo, 0.5)
    (out,) = ex.write(plan, "kml", tmp_path / "plan.kml", altitude=25.0, footprint=True)
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    root = ET.parse(out).getroot()
    marks = root.findall(".//k:Placemark", ns)
    lines = [m for m in marks if m.find("k:LineString", ns) is not None]
    assert len(lines) == 3 and len(marks) > 3
    frame = Equirectangular()
    for m, p in zip(lines, plan.agents, strict=True):
        ls = m.find("k:LineString", ns)
        assert ls.find("k:altitudeMode", ns).text == "relativeToGround"
        pts = np.array([[float(v) for v in c.split(",")]
                        for c in ls.find("k:coordinates", ns).text.split()])
        np.testing.assert_allclose(pts[:, :2], frame.to_lonlat(p.xy), atol=1e-9)
        np.testing.assert_allclose(pts[:, 2], 25.0)


def test_kml_refused_for_a_planar_scenario_without_origin(run, tmp_path):
    _, result = run
    plan = ex.plan_from_result(result, 1.0)
    with pytest.raises(ex.ExportError, match="--origin"):
        ex.write(plan, "kml", tmp_path / "plan.kml")


def _geodesic_steps(lat, lon):
    from pyproj import Geod

    _, _, dist = Geod(ellps="WGS84").inv(lon[:-1], lat[:-1], lon[1:], lat[1:])
    return np.asarray(dist)


def test_qgc_wpl_read_back_with_pymavlink(geo, tmp_path):
    from pymavlink import mavwp

    plan = ex.plan_from_result(geo, 0.5)
    files = ex.write(plan, "qgc-wpl", tmp_path / "drone.waypoints", altitude=30.0)
    assert [f.name for f in files] == [f"drone.agent{n}.waypoints" for n in range(3)]
    frame = Equirectangular()
    for f, p in zip(files, plan.agents, strict=True):
        assert f.read_text().splitlines()[0] == "QGC WPL 110"
        loader = mavwp.MAVWPLoader()
        count = loader.load(str(f))
        items = [loader.wp(i) for i in range(count)]
        assert [w.seq for w in items] == list(range(count))
        home, speed, rest = items[0], items[1], items[2:]
        assert home.command == 16 and home.current == 1 and home.frame == 0
        assert speed.command == 178 and (speed.param1, speed.param2) == (1, p.speed)
        wps = [w for w in rest if w.command == 16]
        assert all(w.frame == 3 and w.z == 30.0 and w.autocontinue == 1 for w in wps)
        ll = np.array([[w.y, w.x] for w in wps])  # x latitude, y longitude
        np.testing.assert_allclose(ll, frame.to_lonlat(p.xy), atol=1e-9)
        assert (home.x, home.y) == (wps[0].x, wps[0].y)
        # the geodesic lengths of the legs are the planar ones (lat and lon not swapped)
        legs = np.hypot(*np.diff(p.xy, axis=0).T)
        np.testing.assert_allclose(_geodesic_steps(ll[:, 1], ll[:, 0]), legs, rtol=1e-4)
        jumps = [w for w in rest if w.command == 177]
        if p.closed:
            assert len(jumps) == 1 and jumps[0] is rest[-1]
            target = int(jumps[0].param1)
            assert target == 2 and items[target] is wps[0]
            # laps flown: 1 + repeat, filling the horizon
            laps = 1 + int(jumps[0].param2)
            assert (laps - 1) * p.period < plan.horizon <= laps * p.period
            assert (wps[-1].x, wps[-1].y) == (wps[0].x, wps[0].y)  # the lap closes
        else:
            assert not jumps
    # --repeat
    (f,) = ex.write(plan, "qgc-wpl", tmp_path / "one.waypoints", altitude=30.0,
                    repeat=-1)[:1]
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(f))
    assert loader.wp(n - 1).command == 177 and loader.wp(n - 1).param2 == -1


def test_plan_read_back_with_json(geo, tmp_path):
    plan = ex.plan_from_result(geo, 0.5)
    files = ex.write(plan, "plan", tmp_path / "drone.plan", altitude=40.0, repeat=3)
    frame = Equirectangular()
    for f, p in zip(files, plan.agents, strict=True):
        data = json.loads(f.read_text())
        assert data["fileType"] == "Plan" and data["version"] == 1
        assert data["geoFence"]["polygons"] == [] and data["rallyPoints"]["points"] == []
        mission = data["mission"]
        assert mission["cruiseSpeed"] == p.speed and mission["hoverSpeed"] == p.speed
        items = mission["items"]
        assert all(it["type"] == "SimpleItem" for it in items)
        assert items[0]["command"] == 178 and items[0]["params"][:2] == [1, p.speed]
        wps = [it for it in items if it["command"] == 16]
        assert all(it["frame"] == 3 and it["params"][:4] == [0, 0, 0, None]
                   and it["params"][6] == 40.0 for it in wps)
        ll = np.array([[it["params"][5], it["params"][4]] for it in wps])
        np.testing.assert_allclose(ll, frame.to_lonlat(p.xy), atol=1e-9)
        home = mission["plannedHomePosition"]
        assert home[:2] == wps[0]["params"][4:6]
        ids = [it["doJumpId"] for it in items]
        assert ids == list(range(1, len(items) + 1))
        jumps = [it for it in items if it["command"] == 177]
        if p.closed:
            assert len(jumps) == 1 and jumps[0] is items[-1]
            assert jumps[0]["params"][0] == wps[0]["doJumpId"] and jumps[0]["params"][1] == 3
        else:
            assert not jumps


def test_origin_places_a_planar_scenario(run, tmp_path):
    _, result = run
    plan = ex.plan_from_result(result, 0.5, origin=(LON0, LAT0))
    (f,) = ex.write(plan, "plan", tmp_path / "a.plan", altitude=10.0)[:1]
    wps = [it for it in json.loads(f.read_text())["mission"]["items"] if it["command"] == 16]
    ll = np.array([[it["params"][5], it["params"][4]] for it in wps])
    # metres east and north of the origin: the test's own map to a millimetre (1e-8 degree)
    # on so small an area
    np.testing.assert_allclose(ll, Equirectangular().to_lonlat(plan.agents[0].xy), atol=1e-8)
    # the azimuthal equidistant projection keeps the distance and bearing from the origin
    from pyproj import Geod

    xy = plan.agents[0].xy
    az, _, dist = Geod(ellps="WGS84").inv(np.full(len(ll), LON0), np.full(len(ll), LAT0),
                                          ll[:, 0], ll[:, 1])
    np.testing.assert_allclose(dist, np.hypot(xy[:, 0], xy[:, 1]), atol=1e-4)  # 1e-10 deg
    np.testing.assert_allclose(np.radians(az), np.arctan2(xy[:, 0], xy[:, 1]), atol=1e-5)
    with pytest.raises(ex.ExportError, match="--origin"):
        ex.plan_from_result(dataclasses.replace(
            result, scenario=dataclasses.replace(result.scenario, frame=Equirectangular())),
            1.0, origin=(LON0, LAT0))


def test_output_paths():
    assert ex.output_paths("plan", "d/x.plan", 1) == [Path("d/x.plan")]
    assert ex.output_paths("qgc-wpl", "d/x.txt", 2) == [Path("d/x.agent0.txt"),
                                                        Path("d/x.agent1.txt")]
    assert ex.output_paths("geojson", "d/x.json", 3) == [Path("d/x.json")]
    assert ex.default_out("qgc-wpl", "runs/a/result.json") == Path("runs/a/result.waypoints")


def test_positions_only_result_is_exported_open(run):
    _, result = run
    base = dataclasses.replace(result, method="tsp", parameters=np.zeros(0))
    plan = ex.plan_from_result(base, 0.5)
    for p in plan.agents:
        assert not p.closed and "positions only" in p.note
        np.testing.assert_allclose(p.xy[0], result.positions[p.agent, 0])
        assert distance_both_ways(p.xy, result.positions[p.agent]) <= 0.5


GEO_SCENARIO = """\
name = "geo-export-test"

[mission]
crs = "EPSG:4326"
boundary = [[8.5000, 47.4000], [8.5030, 47.4000], [8.5030, 47.4015], [8.5000, 47.4015]]
horizon = 120.0
time_step = 0.05

[uncertainty]
growth_rate = 0.1
reduction_rate = 3.0

[[targets]]
x = 8.5010
y = 47.4007

[[agents]]
sensing_radius = 20.0
speed = 5.0
trajectory = "ellipse"
initial = { cx = 110.0, cy = 80.0, a = 70.0, b = 45.0, rot = 0.4, phase = 0.0 }
"""


def test_a_geographic_scenario_round_trips(tmp_path, capsys):
    """A scenario in longitude and latitude (the frame of persistmon.frame): the mission
    files hold the plan's longitude and latitude, inside the scenario's own outline, at the
    geodesic distances of the planning frame's metres."""
    from pymavlink import mavwp
    from pyproj import Geod
    from shapely.geometry import Point, Polygon

    from persistmon.optimize import optimize
    from persistmon.scenario import load_scenario

    (tmp_path / "g.toml").write_text(GEO_SCENARIO)
    scn = load_scenario(tmp_path / "g.toml")
    assert scn.frame.geographic
    path = optimize(scn, "lbfgsb", iterations=0, starts=1).write(tmp_path / "run")
    out = tmp_path / "g.waypoints"
    assert main(["export", str(path), "--format", "qgc-wpl", "--altitude", "15",
                 "--out", str(out)]) == 0
    loader = mavwp.MAVWPLoader()
    wps = [loader.wp(i) for i in range(loader.load(str(out))) if loader.wp(i).command == 16]
    lonlat = np.array([[w.y, w.x] for w in wps[1:]])
    outline = Polygon([(8.5000, 47.4000), (8.5030, 47.4000), (8.5030, 47.4015),
                       (8.5000, 47.4015)])
    assert all(outline.contains(Point(*ll)) for ll in lonlat)
    # the start: the ellipse's end (cx + a cos rot, cy + a sin rot) in planning metres; its
    # geodesic distance to the target is the planar one
    start = np.array([110.0 + 70.0 * math.cos(0.4), 80.0 + 70.0 * math.sin(0.4)])
    target = load_result(path).scenario.target_positions[0]
    _, _, d = Geod(ellps="WGS84").inv(lonlat[0, 0], lonlat[0, 1], 8.5010, 47.4007)
    assert d == pytest.approx(float(np.hypot(*(start - target))), abs=1e-3)
    # ...and it flies counter-clockwise, perpendicular to the major axis: a heading of
    # 90 - (rot + 90) degrees from true north
    assert main(["export", str(path), "--format", "csv", "--out", str(tmp_path / "g.csv")]) == 0
    with open(tmp_path / "g.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert float(rows[0]["heading"]) == pytest.approx(-math.degrees(0.4) % 360, abs=0.01)
    np.testing.assert_allclose([float(rows[0]["x"]), float(rows[0]["y"])], start, atol=1e-5)
    np.testing.assert_allclose([float(rows[0]["lon"]), float(rows[0]["lat"])], lonlat[0],
                               atol=1e-9)
    # an origin for a scenario on the map already is refused
    assert main(["export", str(path), "--format", "kml", "--origin", "8.5,47.4"]) == 2
    assert "geographic already" in capsys.readouterr().err


# -- the command line ------------------------------------------------------------------------

def test_cli_writes_every_format(run, tmp_path, capsys):
    path, _ = run
    for fmt in ex.FORMATS:
        out = tmp_path / f"x{ex.SUFFIX[fmt]}"
        args = [str(path), "--format", fmt, "--out", str(out), "--tolerance", "0.5"]
        if fmt in ex.NEEDS_LONLAT:
            args += ["--origin", f"{LON0},{LAT0}"]
        if fmt in ex.PER_AGENT:
            args += ["--altitude", "20"]
        assert main(["export", *args]) == 0, capsys.readouterr().err
    captured = capsys.readouterr()
    assert "does not close" in captured.err
    names = sorted(p.name for p in tmp_path.iterdir())
    assert names == sorted(["x.geojson", "x.csv", "x.kml"]
                           + [f"x.agent{n}{s}" for n in range(3)
                              for s in (".waypoints", ".plan")])
    # the default output is beside the result
    assert main(["export", str(path), "--format", "csv"]) == 0
    assert (Path(path).parent / "result.csv").is_file()


@pytest.mark.parametrize("args, names", [
    (["{missing}", "--format", "csv"], "missing.json"),
    (["{corrupt}", "--format", "csv"], "corrupt.json"),
    (["{result}", "--format", "gpx"], "--format"),
    (["{result}", "--format", "csv", "--tolerance", "0"], "--tolerance"),
    (["{result}", "--format", "csv", "--tolerance", "-1"], "--tolerance"),
    (["{result}", "--format", "csv", "--tolerance", "nan"], "--tolerance"),
    (["{result}", "--format", "kml"], "--origin"),
    (["{result}", "--format", "qgc-wpl", "--altitude", "10"], "--origin"),
    (["{result}", "--format", "plan", "--altitude", "10"], "--origin"),
    (["{result}", "--format", "plan", "--origin", "8.5,47.4"], "--altitude"),
    (["{result}", "--format", "kml", "--origin", "8.5"], "--origin"),
    (["{result}", "--format", "kml", "--origin", "8.5,95"], "--origin"),
    (["{result}", "--format", "plan", "--origin", "8.5,47.4", "--altitude", "-3"],
     "--altitude"),
    (["{result}", "--format", "plan", "--origin", "8.5,47.4", "--altitude", "5",
      "--repeat", "-2"], "--repeat"),
    (["{result}", "--format", "csv", "--tolerance", "1e-9"], "--tolerance"),
])
def test_cli_errors(run, tmp_path, capsys, args, names):
    path, _ = run
    (tmp_path / "corrupt.json").write_text('{"format": "persistmon-result/1", ')
    subs = {"result": str(path), "missing": str(tmp_path / "missing.json"),
            "corrupt": str(tmp_path / "corrupt.json")}
    args = [a.format(**subs) for a in args]
    assert main(["export", *args]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert err.startswith("persistmon: error: ") and names in err
    assert not list(tmp_path.glob("*.csv")) and not list(tmp_path.glob(".*.tmp"))


def test_cli_refuses_an_infeasible_plan(run, tmp_path, capsys):
    path, result = run
    bad = dataclasses.replace(result, feasibility={**result.feasibility, "feasible": False,
                                                   "violated": ["obstacles"]})
    written = bad.write(tmp_path / "bad")
    assert main(["export", str(written), "--format", "csv"]) == 2
    err = capsys.readouterr().err
    assert "feasibility" in err and str(written) in err
