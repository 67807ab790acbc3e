"""Scenario frames (persistmon.frame): a geographic scenario plans in a local azimuthal
equidistant projection of its area, a shifted one from its bounding box's corner; every
coordinate read goes through the frame, results and written scenarios come back in the
scenario's own coordinates."""

from __future__ import annotations

import dataclasses
import json
import pickle
import tomllib

import numpy as np
import pytest
import shapely
from pyproj import CRS, Geod, Transformer

import persistmon as pm
from persistmon.compare import baseline
from persistmon.errors import ScenarioError
from persistmon.frame import (
    IDENTITY,
    Geographic,
    Shift,
    geographic_frame,
    max_scale_error,
    to_scenario_short,
)
from persistmon.results import load_result, scenario_toml
from persistmon.scenario import load_scenario, parse_scenario

#: an area of about 10 x 10 km around Freiburg im Breisgau (lon, lat)
AREA = [[7.78, 47.95], [7.914, 47.95], [7.914, 48.04], [7.78, 48.04]]


def _inside(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = np.min(AREA, axis=0), np.max(AREA, axis=0)
    return lo + (hi - lo) * rng.random((n, 2))


def test_round_trips_at_a_nanometre_and_a_picodegree():
    frame = geographic_frame("EPSG:4326", AREA)
    lonlat = _inside(200)
    local = frame.to_local(lonlat)
    assert np.abs(frame.to_scenario(local) - lonlat).max() < 1e-12
    assert np.abs(frame.to_lonlat(local) - lonlat).max() < 1e-12
    assert np.abs(frame.to_scenario(local) - lonlat).max() < 1e-13  # measured 2.3e-14
    # metres -> degrees -> metres: a latitude's last bit is 0.8 nm here, PROJ's ellipsoidal
    # azimuthal equidistant (geodesics) adds a little; measured 2.8e-9 m at most
    back = frame.to_local(frame.to_scenario(local))
    assert np.abs(back - local).max() < 5e-9
    assert np.abs(back - local).mean() < 1e-9
    # the planning frame starts at the area's bounding box (its edges densified: the southern
    # parallel's projection sags 2.2 m below its corners over 10 km)
    outline = frame.to_local(frame.densify(AREA))
    assert outline.min(axis=0).tolist() == [0.0, 0.0]
    assert 2.1 < frame.to_local(AREA)[:, 1].min() < 2.3
    assert 9000 < outline[:, 0].max() < 11000 and 9000 < outline[:, 1].max() < 11000


def test_long_edges_follow_their_parallels_within_a_centimetre():
    from shapely.geometry import LineString

    frame = geographic_frame("EPSG:4326", AREA)
    dense = frame.densify(AREA)
    assert len(dense) > len(AREA) and dense[:1] == [(7.78, 47.95)]
    assert all(p in dense for p in map(tuple, AREA))
    # points along every edge in lon/lat, against the planning polygon's edges
    ring = LineString(list(map(tuple, frame.to_local(dense + dense[:1]))))
    t = np.linspace(0.0, 1.0, 101)[:, None]
    corners = np.array(AREA + AREA[:1])
    along = np.concatenate([a + t * (b - a) for a, b in
                            zip(corners[:-1], corners[1:], strict=True)])
    gaps = [ring.distance(shapely.Point(p)) for p in frame.to_local(along)]
    assert max(gaps) < 0.01
    # a short edge (a building) is kept as it is, and so is a frame's densified outline
    house = [(7.8, 47.98), (7.8003, 47.98), (7.8003, 47.9802), (7.8, 47.9802)]
    assert frame.densify(house) == house
    assert frame.densify(dense) == dense
    assert IDENTITY.densify(house) == house


def test_a_projected_crs_round_trips_and_reports_lonlat():
    utm = Transformer.from_crs(CRS.from_epsg(4326), CRS.from_epsg(32632), always_xy=True)
    east, north = utm.transform(*np.array(AREA).T)
    outline = np.stack([east, north], axis=-1)
    frame = geographic_frame("EPSG:32632", outline)
    assert frame.geographic
    pts = np.stack(utm.transform(*_inside(50).T), axis=-1)
    local = frame.to_local(pts)
    assert np.abs(frame.to_scenario(local) - pts).max() < 1e-6  # metres of UTM
    expected = np.stack(utm.transform(*pts.T, direction="INVERSE"), axis=-1)
    assert np.abs(frame.to_lonlat(local) - expected).max() < 1e-11


def test_local_distances_are_geodesic_within_the_projections_distortion():
    frame = geographic_frame("EPSG:4326", AREA)
    a, b = _inside(300, 1), _inside(300, 2)
    planar = np.linalg.norm(frame.to_local(a) - frame.to_local(b), axis=-1)
    _, _, geodesic = Geod(ellps="WGS84").inv(a[:, 0], a[:, 1], b[:, 0], b[:, 1])
    relative = np.abs(planar - geodesic) / geodesic
    # the projection's scale error over the area bounds the distance error
    bound = frame.scale_error(AREA)
    radius = np.linalg.norm(np.ptp(frame.to_local(AREA), axis=0)) / 2
    # the ellipsoid's Tissot scale at the corners (7.1 km out) is the sphere's c / sin c - 1
    # to 1%: 2.05e-7, 0.2 mm per km
    assert bound == pytest.approx(max_scale_error(radius), rel=0.01) and bound < 3e-7
    assert relative.max() <= bound  # measured 1.24e-7: 0.6 mm over 10 km at most
    # distances from the centre are geodesic exactly (azimuthal equidistant)
    centre = frame.to_local(np.array([frame.center]))
    _, _, from_centre = Geod(ellps="WGS84").inv(np.full(300, frame.center[0]),
                                                np.full(300, frame.center[1]), a[:, 0], a[:, 1])
    assert np.abs(np.linalg.norm(frame.to_local(a) - centre, axis=-1) - from_centre).max() < 1e-6


def test_the_frame_is_deterministic_and_pickles():
    one, two = geographic_frame("EPSG:4326", AREA), geographic_frame("EPSG:4326", AREA)
    assert one == two and hash(one) == hash(two)
    assert one.to_local(AREA).tobytes() == two.to_local(AREA).tobytes()
    copy = pickle.loads(pickle.dumps(one))
    assert copy == one and copy.to_local(AREA).tobytes() == one.to_local(AREA).tobytes()
    assert one.describe()["kind"] == "geographic"
    assert one.describe()["center"] == [0.5 * (7.78 + 7.914), 0.5 * (47.95 + 48.04)]
    assert json.dumps(one.describe())  # plain JSON


def test_an_area_across_the_antimeridian_is_centred_there():
    frame = geographic_frame("EPSG:4326", [[179.99, -17.0], [-179.99, -17.0],
                                           [-179.99, -16.98]])
    assert abs(abs(frame.center[0]) - 180.0) < 1e-9
    assert np.ptp(frame.to_local([[179.99, -17.0], [-179.99, -17.0]])[:, 0]) < 2200


def test_a_shift_round_trips_and_short_decimals_come_back_exactly():
    shift = Shift(origin=(412345.5, 5312345.25))
    xy = np.array([[412400.1, 5312399.7], [412345.5, 5312345.25]])
    assert np.allclose(shift.to_scenario(shift.to_local(xy)), xy, rtol=0, atol=1e-9)
    assert to_scenario_short(shift, shift.to_local(xy)).tolist() == xy.tolist()
    frame = geographic_frame("EPSG:4326", AREA)
    assert to_scenario_short(frame, frame.to_local(AREA)).tolist() == AREA
    assert IDENTITY.to_lonlat([[1.0, 2.0]]) is None


# -- scenarios ------------------------------------------------------------------------------------

GEO = """\
name = "geo"
[mission]
crs = "EPSG:4326"
boundary = [[7.80, 47.98], [7.812, 47.98], [7.812, 47.988], [7.80, 47.988]]
holes = [[[7.803, 47.985], [7.805, 47.985], [7.805, 47.986], [7.803, 47.986]]]
horizon = 20.0
time_step = 0.1
[uncertainty]
growth_rate = 0.1
reduction_rate = 2.0
[[targets]]
x = 7.802
y = 47.982
growth_rate = 0.3
[[targets]]
x = 7.810
y = 47.9865
[[agents]]
sensing_radius = 80.0
speed = 20.0
trajectory = "fourier"
order = 2
start = [7.806, 47.983]
[[obstacles]]
x = 7.809
y = 47.982
radius = 40.0
[[obstacles]]
polygon = [[7.8065, 47.9845], [7.8075, 47.9845], [7.8075, 47.9852], [7.8065, 47.9852]]
"""


def geo_scenario(text: str = GEO):
    return parse_scenario(tomllib.loads(text), "geo.toml")


def in_metres(scn) -> str:
    """The same scenario written in its planning coordinates (metres, no crs)."""
    m = scn.mission

    def pts(points):
        return "[" + ", ".join(f"[{x!r}, {y!r}]" for x, y in points) + "]"

    lines = ['name = "metres"', "[mission]", f"boundary = {pts(m.boundary)}",
             "holes = [" + ", ".join(pts(h) for h in m.holes) + "]",
             f"horizon = {m.horizon!r}", f"time_step = {m.time_step!r}",
             "[uncertainty]", "growth_rate = 0.1", f"reduction_rate = {scn.reduction_rate!r}"]
    for t in scn.targets:
        lines += ["[[targets]]", f"x = {t.x!r}", f"y = {t.y!r}",
                  f"growth_rate = {t.growth_rate!r}"]
    for a in scn.agents:
        lines += ["[[agents]]", f"sensing_radius = {a.sensing_radius!r}",
                  f"speed = {a.speed!r}", 'trajectory = "fourier"', "order = 2",
                  f"start = [{a.start[0]!r}, {a.start[1]!r}]"]
    for o in scn.obstacles:
        lines.append("[[obstacles]]")
        lines += ([f"polygon = {pts(o.polygon)}"] if o.polygon is not None else
                  [f"x = {o.x!r}", f"y = {o.y!r}", f"radius = {o.radius!r}"])
    return "\n".join(lines) + "\n"


def test_every_coordinate_goes_through_the_frame():
    scn = geo_scenario()
    frame = scn.frame
    assert isinstance(frame, Geographic)
    m = scn.mission
    given = [[7.80, 47.98], [7.812, 47.98], [7.812, 47.988], [7.80, 47.988]]
    assert len(m.boundary) == 6  # the 900 m parallels cut in two (an 18 mm sagitta)
    assert np.array(m.boundary).tolist() == frame.to_local(frame.densify(given)).tolist()
    assert (m.width, m.height) == tuple(np.array(m.boundary).max(axis=0))
    assert 850 < m.width < 950 and 850 < m.height < 950  # metres
    assert np.array(m.holes[0]) == pytest.approx(frame.to_local(
        [[7.803, 47.985], [7.805, 47.985], [7.805, 47.986], [7.803, 47.986]]), abs=0)
    assert scn.target_positions.tolist() == frame.to_local([[7.802, 47.982],
                                                            [7.810, 47.9865]]).tolist()
    assert list(scn.agents[0].start) == frame.to_local([7.806, 47.983]).tolist()
    disc, poly = scn.obstacles
    assert [disc.x, disc.y] == frame.to_local([7.809, 47.982]).tolist()
    assert disc.radius == 40.0 and scn.agents[0].sensing_radius == 80.0  # metres stay metres
    assert np.array(poly.polygon).tolist() == frame.to_local(
        [[7.8065, 47.9845], [7.8075, 47.9845], [7.8075, 47.9852], [7.8065, 47.9852]]).tolist()


def test_a_geographic_scenario_and_its_metres_give_the_same_cost():
    geo = geo_scenario()
    metres = parse_scenario(tomllib.loads(in_metres(geo)), "metres.toml")
    assert metres.frame == IDENTITY
    assert metres.mission.width == geo.mission.width
    x = pm.initial_parameters(geo, seed=3)
    assert np.array_equal(x, pm.initial_parameters(metres, seed=3))
    J1, g1 = pm.cost_and_gradient(geo, x)
    J2, g2 = pm.cost_and_gradient(metres, x)
    assert J1 == pytest.approx(J2, rel=1e-9) and J1 > 0
    assert np.allclose(g1, g2, rtol=1e-9, atol=1e-12 * np.abs(g1).max())


def test_a_written_geographic_scenario_reloads_to_the_same_problem():
    scn = geo_scenario()
    text = scenario_toml(scn)
    assert 'crs = "EPSG:4326"' in text and "width" not in text
    assert "boundary = [[7.8, 47.98], [7.806, 47.98], [7.812, 47.98]" in text  # short decimals
    again = parse_scenario(tomllib.loads(text), "again.toml")
    same = dataclasses.replace(again, name=scn.name, source=scn.source)
    assert same == scn  # bit for bit: the frame, every planning coordinate
    # a moved target (not a short decimal) reloads within a few nm (a latitude bit is 0.8 nm)
    moved = dataclasses.replace(scn, targets=(dataclasses.replace(scn.targets[0], x=123.456789,
                                                                  y=300.987654321),
                                              scn.targets[1]))
    back = parse_scenario(tomllib.loads(scenario_toml(moved)), "moved.toml")
    assert back.frame == scn.frame
    assert np.abs(back.target_positions - moved.target_positions).max() < 5e-9


def test_a_boundary_far_from_the_origin_is_shifted_and_written_back_so():
    text = """\
[mission]
boundary = [[412000.0, 5312000.0], [412050.0, 5312000.0], [412050.0, 5312040.0],
            [412000.0, 5312040.0]]
horizon = 10.0
time_step = 0.1
[uncertainty]
growth_rate = 0.1
reduction_rate = 2.0
[[targets]]
x = 412010.5
y = 5312020.25
[[agents]]
sensing_radius = 5.0
start = [412030.0, 5312010.0]
"""
    scn = parse_scenario(tomllib.loads(text), "utm.toml")
    assert scn.frame == Shift(origin=(412000.0, 5312000.0))
    assert (scn.mission.width, scn.mission.height) == (50.0, 40.0)
    assert (scn.targets[0].x, scn.targets[0].y) == (10.5, 20.25)
    assert scn.agents[0].start == (30.0, 10.0)
    written = scenario_toml(scn)
    assert "x = 412010.5" in written and "start = [412030.0, 5312010.0]" in written
    again = parse_scenario(tomllib.loads(written), "utm.toml")
    assert dataclasses.replace(again, name=scn.name) == scn
    # near the origin a boundary is taken as is (the identity)
    near = text.replace("412000.0", "1.0").replace("412050.0", "51.0").replace(
        "5312000.0", "0.0").replace("5312040.0", "40.0").replace("412010.5", "2.0").replace(
        "5312020.25", "3.0").replace("412030.0", "4.0").replace("5312010.0", "5.0")
    assert parse_scenario(tomllib.loads(near)).frame == IDENTITY
    # and a negative coordinate is shifted away
    negative = near.replace("[[1.0, 0.0]", "[[-1.0, 0.0]", 1)
    scn = parse_scenario(tomllib.loads(negative))
    assert scn.frame == Shift(origin=(-1.0, 0.0)) and scn.mission.boundary[0] == (0.0, 0.0)
    assert (scn.targets[0].x, scn.mission.width) == (3.0, 52.0)


def test_a_target_grid_is_uniform_in_the_scenarios_coordinates():
    text = GEO.replace("""[[targets]]
x = 7.802
y = 47.982
growth_rate = 0.3
[[targets]]
x = 7.810
y = 47.9865
""", """[target_grid]
x = [7.801, 7.811]
y = [47.981, 47.987]
shape = [3, 2]
""")
    scn = geo_scenario(text)
    grid = [[x, y] for y in (47.981, 47.987) for x in (7.801, 7.806, 7.811)]
    assert scn.target_positions.tolist() == scn.frame.to_local(grid).tolist()
    # a grid over the whole box keeps its points in the area (the rest are outside it or in
    # the hole, or on an edge by millimetres)
    whole = geo_scenario(text.replace("x = [7.801, 7.811]", "x = [7.80, 7.812]").replace(
        "y = [47.981, 47.987]", "y = [47.98, 47.988]").replace("shape = [3, 2]",
                                                               "shape = [13, 9]"))
    area = shapely.Polygon(whole.mission.boundary, [list(h) for h in whole.mission.holes])
    kept = whole.target_positions
    assert 13 * 9 - 2 * 13 - 2 * 9 < len(kept) < 13 * 9
    assert all(area.intersects(shapely.Point(p)) for p in kept)
    every = whole.frame.to_local([[x, y] for y in np.linspace(47.98, 47.988, 9)
                                  for x in np.linspace(7.80, 7.812, 13)])
    inner = [p for p in every if area.buffer(-0.01).contains(shapely.Point(p))]
    assert all(any(np.array_equal(p, q) for q in kept) for p in inner)


def test_result_json_reports_the_scenarios_coordinates(tmp_path):
    scn = geo_scenario()
    res = baseline(scn, "tsp")
    path = res.write(tmp_path)
    data = json.loads(path.read_text())
    assert data["frame"] == scn.frame.describe()
    traj = data["trajectory"]
    pos = np.array(traj["positions"])
    lonlat = np.array(traj["positions_lonlat"])
    assert np.abs(lonlat - scn.frame.to_lonlat(pos)).max() < 1e-11
    assert np.array_equal(np.array(traj["positions_scenario"]), lonlat)  # EPSG:4326
    assert np.abs(np.array(data["targets"]["positions_lonlat"])
                  - [[7.802, 47.982], [7.810, 47.9865]]).max() < 1e-12
    # it reads back, with the scenario written beside it
    back = load_result(path)
    assert back.scenario.frame == scn.frame and back.cost == res.cost
    # a scenario in planning coordinates keeps its result.json as before
    plain = baseline(parse_scenario(tomllib.loads(in_metres(scn))), "tsp")
    data = json.loads(plain.write(tmp_path / "plain").read_text())
    assert data["frame"] == {"kind": "identity"}
    assert "positions_scenario" not in data["trajectory"] and "targets" not in data


BAD = {
    "unknown crs": (('crs = "EPSG:4326"', 'crs = "EPSG:99999"'),
                    "mission.crs unknown CRS 'EPSG:99999'"),
    "crs not a string": (('crs = "EPSG:4326"', "crs = 4326"), "mission.crs must be a string"),
    "geocentric crs": (('crs = "EPSG:4326"', 'crs = "EPSG:4978"'),
                       "mission.crs CRS 'EPSG:4978' (WGS 84) is not a 2D geographic or "
                       "projected CRS"),
    "crs with width": (("horizon = 20.0", "width = 100.0\nhorizon = 20.0"),
                       "mission.width must not be given with mission.crs"),
    "start longitude": (("start = [7.806, 47.983]", "start = [200.0, 47.983]"),
                        "agents[0].start longitude 200.0 is not in [-180, 180]"),
    "target latitude": (("y = 47.982\n", "y = 95.0\n"),
                        "targets[0].y latitude 95.0 is not in [-90, 90]"),
    "boundary longitude": (("[[7.80, 47.98], [7.812", "[[-181.0, 47.98], [7.812"),
                           "mission.boundary[0] longitude -181.0 is not in [-180, 180]"),
    "obstacle centre longitude": (("x = 7.809", "x = 190.0"),
                                  "obstacles[0].x longitude 190.0 is not in [-180, 180]"),
    "target outside": (("x = 7.802\n", "x = 7.9\n"), "targets[0] must lie in the mission"),
    "start outside": (("start = [7.806, 47.983]", "start = [7.9, 47.983]"),
                      "agents[0].start must lie in the mission"),
    "polygon vertex": (("[[7.8065, 47.9845],", "[[7.8065, 147.9845],"),
                       "obstacles[1].polygon[0] latitude 147.9845 is not in [-90, 90]"),
    "area too large": (("[7.812, 47.988], [7.80, 47.988]]", "[7.812, 47.988], [7.80, 65.0]]"),
                       "mission.boundary the area is too large for one local frame"),
}


@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
def test_bad_geographic_fields_are_named(case):
    (old, new), expected = BAD[case]
    assert old in GEO
    with pytest.raises(ScenarioError) as info:
        geo_scenario(GEO.replace(old, new, 1))
    message = str(info.value)
    assert "\n" not in message and message.startswith("geo.toml: ")
    assert expected in message, message


def test_crs_without_a_boundary_is_refused():
    text = GEO.replace("boundary = [[7.80, 47.98], [7.812, 47.98], [7.812, 47.988], "
                       "[7.80, 47.988]]\n", "").replace(
        "holes = [[[7.803, 47.985], [7.805, 47.985], [7.805, 47.986], [7.803, 47.986]]]\n", "")
    with pytest.raises(ScenarioError, match="mission.crs needs mission.boundary"):
        geo_scenario(text)


def test_the_example_scenarios_keep_the_identity_frame():
    from persistmon.scenario import default_scenario_path

    assert load_scenario(default_scenario_path()).frame == IDENTITY


def test_a_scenario_in_a_projected_crs_plans_in_true_metres():
    """UTM coordinates (scale 0.9996 and more off the zone's centre) are re-projected: the
    planning frame's distances are geodesic, not UTM's."""
    geo = geo_scenario()
    utm = Transformer.from_crs(CRS.from_epsg(4326), CRS.from_epsg(32632), always_xy=True)

    def east_north(match) -> str:
        lon, lat = float(match.group(1)), float(match.group(2))
        x, y = utm.transform(lon, lat)
        return f"[{x!r}, {y!r}]"

    import re

    text = re.sub(r"\[(7\.\d+), (47\.\d+)\]", east_north, GEO).replace("EPSG:4326", "EPSG:32632")
    text = re.sub(r"x = (7\.\d+)\ny = (47\.\d+)",
                  lambda m: "x = {!r}\ny = {!r}".format(*utm.transform(float(m.group(1)),
                                                                       float(m.group(2)))),
                  text)
    scn = geo_scenario(text)
    assert scn.frame.geographic and scn.frame.crs == "EPSG:32632"
    # the same places as the lon/lat scenario, to a millimetre (the frames' centres differ
    # by the UTM grid's curvature: compare distances, not coordinates)
    a, b = scn.target_positions, geo.target_positions
    assert abs(np.linalg.norm(a[0] - a[1]) - np.linalg.norm(b[0] - b[1])) < 1e-3
    lonlat = scn.frame.to_lonlat(scn.target_positions)
    assert np.abs(lonlat - [[7.802, 47.982], [7.810, 47.9865]]).max() < 1e-9
    # UTM's own distance is off by its scale, about 4e-4 here
    x, y = utm.transform([7.802, 7.810], [47.982, 47.9865])
    assert abs(np.hypot(x[0] - x[1], y[0] - y[1]) / np.linalg.norm(a[0] - a[1]) - 1) > 1e-4


def test_the_geographic_example_is_deterministic_and_written_back_bit_for_bit():
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "examples" / "search-and-rescue-geo.toml"
    one, two = load_scenario(path), load_scenario(path)
    assert one == two and one.frame == two.frame
    assert np.array(one.mission.holes[0]).tobytes() == np.array(two.mission.holes[0]).tobytes()
    again = parse_scenario(tomllib.loads(scenario_toml(one)), str(path))
    assert again == one  # every planning coordinate, the frame, the densified outlines
