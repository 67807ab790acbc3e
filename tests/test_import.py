"""``persistmon import``: a GeoJSON FeatureCollection as a geographic scenario that loads and
evaluates; every error one line naming the file and the feature (or the option), exit 2."""

from __future__ import annotations

import copy
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

import persistmon as pm
from persistmon.cli import main
from persistmon.errors import ScenarioError
from persistmon.geojson import GeoJSONError, Options, import_geojson, read_collection, scenario_text
from persistmon.scenario import load_scenario

AREA = [[13.400, 52.500], [13.410, 52.500], [13.410, 52.506], [13.400, 52.506], [13.400, 52.500]]
POND = [[13.402, 52.5045], [13.404, 52.5045], [13.404, 52.5055], [13.402, 52.5055],
        [13.402, 52.5045]]
HALL = [[13.406, 52.502], [13.407, 52.502], [13.407, 52.503], [13.406, 52.503], [13.406, 52.502]]


def feature(kind: str, coordinates, **properties) -> dict:
    return {"type": "Feature", "properties": properties or None,
            "geometry": {"type": kind, "coordinates": coordinates}}


def collection() -> dict:
    return {"type": "FeatureCollection", "name": "small-map", "features": [
        feature("Polygon", [AREA, POND], role="area"),
        feature("Polygon", [HALL], role="obstacle", name="hall"),
        feature("Point", [13.402, 52.501], growth_rate=0.2),
        feature("Point", [13.408, 52.505], initial=2.0),
        feature("Point", [13.405, 52.5035, 41.0]),  # an altitude is dropped
    ]}


def write(tmp_path: Path, data, name: str = "map.geojson") -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return path


OPTIONS = Options(agents=2, speed=10.0, sensing_radius=60.0, order=2, horizon=30.0,
                  time_step=0.1)


def test_a_feature_collection_imports_loads_and_evaluates(tmp_path):
    src = write(tmp_path, collection())
    out = import_geojson(src, tmp_path / "map.toml", OPTIONS)
    scn = load_scenario(out)
    assert scn.name == "small-map" and scn.frame.geographic
    assert [t.growth_rate for t in scn.targets] == [0.2, 0.1, 0.1]  # default: [uncertainty]
    assert [t.initial for t in scn.targets] == [1.0, 2.0, 1.0]
    lonlat = scn.frame.to_lonlat(scn.target_positions)
    assert np.abs(lonlat - [[13.402, 52.501], [13.408, 52.505], [13.405, 52.5035]]).max() < 1e-12
    assert len(scn.mission.holes) == 1 and len(scn.mission.holes[0]) == 4  # closing one dropped
    assert len(scn.mission.boundary) == 6  # the 680 m parallels cut in two (a 12 mm sagitta)
    (hall,) = scn.obstacles
    assert np.abs(scn.frame.to_lonlat(np.array(hall.polygon)) - HALL[:-1]).max() < 1e-12
    assert 600 < scn.mission.width < 700 and 600 < scn.mission.height < 700  # metres
    assert [(a.speed, a.sensing_radius, a.options["order"]) for a in scn.agents] == [
        (10.0, 60.0, 2)] * 2
    J, g = pm.cost_and_gradient(scn, pm.initial_parameters(scn, seed=0))
    assert np.isfinite(J) and J > 0 and np.all(np.isfinite(g))
    assert not list(tmp_path.glob(".*.tmp"))  # written atomically: no temporary file left


def test_a_hole_may_be_a_feature_of_its_own(tmp_path):
    data = collection()
    area = data["features"][0]
    area["geometry"]["coordinates"] = [AREA]
    data["features"].append(feature("Polygon", [POND], role="hole", name="pond"))
    scn = load_scenario(import_geojson(write(tmp_path, data), tmp_path / "h.toml", OPTIONS))
    assert len(scn.mission.holes) == 1
    assert np.abs(scn.frame.to_lonlat(np.array(scn.mission.holes[0])) - POND[:-1]).max() < 1e-12
    # a target in it is outside the area
    data["features"][3]["geometry"]["coordinates"] = [13.403, 52.505]
    with pytest.raises(GeoJSONError, match=r"features\[3\]: the target .* lies outside"):
        import_geojson(write(tmp_path, data), tmp_path / "h.toml", OPTIONS)


def test_the_text_written(tmp_path):
    c = read_collection(collection(), "map.geojson")
    text = scenario_text(c, "map.geojson", OPTIONS)
    data = tomllib.loads(text)
    assert data["mission"]["crs"] == "EPSG:4326"
    assert data["mission"]["boundary"] == [p for p in AREA[:-1]]
    assert data["mission"]["holes"] == [POND[:-1]]
    assert data["mission"]["horizon"] == 30.0 and data["mission"]["time_step"] == 0.1
    assert data["uncertainty"] == {"growth_rate": 0.1, "reduction_rate": 3.0}
    assert data["obstacles"] == [{"polygon": HALL[:-1]}]
    assert data["targets"] == [{"x": 13.402, "y": 52.501, "growth_rate": 0.2},
                               {"x": 13.408, "y": 52.505, "initial": 2.0},
                               {"x": 13.405, "y": 52.5035}]
    assert "# features[2]" in text  # each target says which feature it came from


def test_agents_come_from_a_template(tmp_path):
    template = tmp_path / "template.toml"
    template.write_text("""\
name = "drones"
description = "two drones"
[mission]
width = 100.0
height = 100.0
horizon = 40.0
time_step = 0.2
[uncertainty]
growth_rate = 0.05
reduction_rate = 2.5
[sensing]
line_of_sight = true
[[targets]]
x = 1.0
y = 1.0
[[agents]]
sensing_radius = 50.0
speed = 8.0
trajectory = "spline"
control_points = 6
start = [10.0, 10.0]
[[agents]]
sensing_radius = 70.0
speed = 12.0
trajectory = "fourier"
order = 1
""")
    src = write(tmp_path, collection())
    out = import_geojson(src, tmp_path / "a.toml", Options(agents=3), template=template)
    scn = load_scenario(out)
    assert (scn.mission.horizon, scn.mission.time_step) == (40.0, 0.2)
    assert scn.line_of_sight and scn.reduction_rate == 2.5
    assert [t.growth_rate for t in scn.targets] == [0.2, 0.05, 0.05]
    assert [(a.trajectory, a.speed) for a in scn.agents] == [("spline", 8.0), ("fourier", 12.0),
                                                             ("spline", 8.0)]
    assert all(a.start is None for a in scn.agents)  # a start in metres is no place here
    assert scn.description == "two drones"
    # the options override the template's
    out = import_geojson(src, tmp_path / "b.toml", Options(speed=5.0, trajectory="fourier",
                                                           order=3, horizon=20.0),
                         template=template)
    scn = load_scenario(out)
    assert [(a.trajectory, a.speed, a.options["order"]) for a in scn.agents] == [
        ("fourier", 5.0, 3)] * 2
    assert scn.mission.horizon == 20.0


def test_the_command_line(tmp_path, capsys):
    src = write(tmp_path, collection())
    out = tmp_path / "runs" / "map.toml"
    assert main(["import", str(src), "--out", str(out), "--sensing-radius", "60",
                 "--horizon", "30", "--time-step", "0.1", "--agents", "2"]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    assert len(load_scenario(out).agents) == 2
    assert main(["evaluate", str(out)]) == 0


def _mutate(change):
    data = collection()
    change(data)
    return data


def _drop_area(d):
    del d["features"][0]


def _two_areas(d):
    d["features"].append(copy.deepcopy(d["features"][0]))


def _outside(d):
    d["features"][3]["geometry"]["coordinates"] = [13.5, 52.505]


def _in_hole(d):
    d["features"][3]["geometry"]["coordinates"] = [13.403, 52.505]


def _line(d):
    d["features"][2]["geometry"] = {"type": "LineString", "coordinates": [[13.401, 52.501],
                                                                          [13.402, 52.502]]}


def _open_ring(d):
    d["features"][1]["geometry"]["coordinates"][0] = HALL[:-1]


def _longitude(d):
    d["features"][2]["geometry"]["coordinates"] = [213.4, 52.501]


def _role(d):
    d["features"][1]["properties"]["role"] = "building"


def _growth(d):
    d["features"][2]["properties"]["growth_rate"] = "high"


def _point_area(d):
    d["features"][2]["properties"] = {"role": "area"}


def _no_targets(d):
    del d["features"][2:]


def _not_a_feature(d):
    d["features"][1] = {"type": "Polygon", "coordinates": [HALL]}


def _obstacle_across(d):
    d["features"][1]["geometry"]["coordinates"][0] = [
        [13.409, 52.502], [13.411, 52.502], [13.411, 52.503], [13.409, 52.502]]


def _obstacle_outside(d):
    d["features"][1]["geometry"]["coordinates"][0] = [
        [13.5, 52.502], [13.51, 52.502], [13.51, 52.503], [13.5, 52.502]]


def _hole_outside(d):
    d["features"].append(feature("Polygon", [[[13.5, 52.502], [13.51, 52.502], [13.51, 52.503],
                                              [13.5, 52.502]]], role="hole"))


def _point_hole(d):
    d["features"][2]["properties"] = {"role": "hole"}


def _known(d):
    d["features"][2]["properties"]["known"] = "no"


BAD = {
    "not a collection": (lambda d: d.update(type="Feature"),
                         'is not a GeoJSON FeatureCollection (its type is "Feature")'),
    "no area": (_drop_area, 'has no area (a Polygon feature with the property role = "area")'),
    "two areas": (_two_areas, "features[5]: is a second area (features[0] is one already)"),
    "target outside": (_outside, "features[3]: the target [13.5, 52.505] lies outside the area "
                                 "(features[0])"),
    "target in a hole": (_in_hole, "features[3]: the target [13.403, 52.505] lies outside"),
    "a line": (_line, 'features[2].geometry.type: must be a Polygon (the area, an obstacle) or '
                      'a Point (a target), not "LineString"'),
    "open ring": (_open_ring, "features[1].geometry.coordinates[0]: must be closed"),
    "longitude": (_longitude, "features[2].geometry.coordinates: longitude 213.4 is not in "
                              "[-180, 180]"),
    "role": (_role, 'features[1].properties.role: must be one of area, hole, obstacle, target (got '
                    '"building")'),
    "growth rate": (_growth, 'features[2].properties.growth_rate: must be a finite number '
                             '(got "high")'),
    "a point as the area": (_point_area, "features[2]: an area must be a Polygon, not a Point"),
    "no targets": (_no_targets, "has no targets (Point features)"),
    "not a feature": (_not_a_feature, 'features[1]: must be a Feature'),
    "obstacle across the edge": (_obstacle_across, "features[1]: the obstacle crosses the edge "
                                                   "of the area (features[0])"),
    "obstacle outside": (_obstacle_outside, "features[1]: the obstacle lies outside the area"),
    "hole outside": (_hole_outside, "features[5]: the hole is not inside the area (features[0])"),
    "a point as a hole": (_point_hole, "features[2]: a hole must be a Polygon, not a Point"),
    "known": (_known, 'features[2].properties.known: must be true or false (got "no")'),
}


@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
def test_bad_geojson_is_one_line_naming_the_file_and_feature(case, tmp_path, capsys):
    change, expected = BAD[case]
    src = write(tmp_path, _mutate(change))
    out = tmp_path / "map.toml"
    out.write_text("# an older scenario\n")
    status = main(["import", str(src), "--out", str(out), "--sensing-radius", "60",
                   "--horizon", "30"])
    err = capsys.readouterr().err
    assert status == 2
    assert err.count("\n") == 1 and "Traceback" not in err
    assert err.startswith(f"persistmon: error: {src}: "), err
    assert expected in err, err
    assert out.read_text() == "# an older scenario\n"  # untouched


@pytest.mark.parametrize("text, expected", [
    ("{not json", "not a GeoJSON file (Expecting property name"),
    ("[1, 2]", "is not a GeoJSON FeatureCollection (its type is \"list\")"),
])
def test_a_file_that_is_no_geojson(tmp_path, text, expected):
    src = write(tmp_path, text)
    with pytest.raises(GeoJSONError, match=r"^" + str(src).replace(".", r"\.")) as info:
        import_geojson(src, tmp_path / "x.toml", OPTIONS)
    assert expected in str(info.value)


def test_a_missing_file(tmp_path, capsys):
    assert main(["import", str(tmp_path / "none.geojson"), "--out", str(tmp_path / "x.toml"),
                 "--sensing-radius", "1", "--horizon", "1"]) == 2
    assert "none.geojson: cannot read the GeoJSON file (No such file" in capsys.readouterr().err


@pytest.mark.parametrize("args, expected", [
    (["--horizon", "30"], "--sensing-radius is required without --template"),
    (["--sensing-radius", "60"], "--horizon is required without --template"),
    (["--sensing-radius", "-1", "--horizon", "30"],
     "import: argument --sensing-radius: must be a number > 0 (got '-1')"),
    (["--sensing-radius", "60", "--horizon", "30", "--trajectory", "spline", "--order", "2"],
     "--order: only the fourier trajectory has an order (the agents fly 'spline')"),
    (["--sensing-radius", "60", "--horizon", "30", "--agents", "0"],
     "import: argument --agents: must be >= 1 (got 0)"),
    (["--sensing-radius", "60", "--horizon", "30", "--time-step", "60"],
     "x.toml: mission.time_step must be <= mission.horizon (got 60.0 > 30.0) (in the scenario "
     "made from"),
])
def test_bad_options_are_one_line(tmp_path, capsys, args, expected):
    src = write(tmp_path, collection())
    assert main(["import", str(src), "--out", str(tmp_path / "x.toml"), *args]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and expected in err, err
    assert not (tmp_path / "x.toml").exists()


def test_a_target_on_the_edge_is_refused_as_the_loader_would(tmp_path):
    data = collection()
    # on the area's southern edge in lon/lat: a millimetre outside the planning polygon, whose
    # edge is cut at 1 cm from the parallel (this point is not one of its vertices)
    data["features"][3]["geometry"]["coordinates"] = [13.4025, 52.5]
    with pytest.raises(GeoJSONError, match=r"features\[3\]: the target \[13.4025, 52.5\] "
                                           r"lies on the edge of the area or a hole"):
        import_geojson(write(tmp_path, data), tmp_path / "x.toml", OPTIONS)


def test_what_the_loader_refuses_is_named_by_its_feature(tmp_path):
    data = collection()
    data["features"][3]["properties"]["growth_rate"] = 5.0  # above the reduction rate
    with pytest.raises(GeoJSONError) as info:
        import_geojson(write(tmp_path, data), tmp_path / "x.toml", OPTIONS)
    message = str(info.value)
    assert "uncertainty.reduction_rate must be > every growth rate" in message
    assert "targets[1] is features[3]: not written" in message


def test_a_bad_template_names_the_template(tmp_path, capsys):
    template = tmp_path / "t.toml"
    template.write_text("[mission]\nwidth = 1.0\nheight = 1.0\n")
    src = write(tmp_path, collection())
    with pytest.raises(ScenarioError, match=r"t\.toml: mission\.horizon is required"):
        import_geojson(src, tmp_path / "x.toml", Options(), template=template)


# -- the example ---------------------------------------------------------------------------------

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
#: the command examples/make_search_and_rescue_geo.py documents
SAR_IMPORT = ["--template", str(EXAMPLES / "search-and-rescue.toml"), "--speed", "12",
              "--sensing-radius", "40"]


def test_the_search_and_rescue_map_is_regenerated(tmp_path):
    import subprocess
    import sys

    out = tmp_path / "sar.geojson"
    subprocess.run([sys.executable, str(EXAMPLES / "make_search_and_rescue_geo.py"), str(out)],
                   check=True, capture_output=True)
    assert out.read_text() == (EXAMPLES / "search-and-rescue.geojson").read_text()


def test_the_search_and_rescue_scenario_is_the_import_of_its_map(tmp_path):
    out = tmp_path / "search-and-rescue-geo.toml"
    assert main(["import", str(EXAMPLES / "search-and-rescue.geojson"), "--out", str(out),
                 *SAR_IMPORT]) == 0
    assert out.read_text() == (EXAMPLES / "search-and-rescue-geo.toml").read_text()


def test_the_search_and_rescue_scenario():
    from shapely.geometry import Point, Polygon
    from shapely.ops import unary_union

    scn = load_scenario(EXAMPLES / "search-and-rescue-geo.toml")
    assert scn.frame.geographic and scn.mission.holes  # the river
    assert 400 < scn.mission.width < 1000 and 400 < scn.mission.height < 1000  # metres
    assert len(scn.agents) == 3 and all(a.speed == 12.0 and a.sensing_radius == 40.0
                                        for a in scn.agents)
    assert len(scn.targets) == 48 and len(scn.obstacles) == 7
    assert all(o.polygon is not None for o in scn.obstacles)
    rubble = unary_union([Polygon(o.polygon) for o in scn.obstacles])
    river = Polygon(scn.mission.holes[0])
    gaps = np.array([rubble.distance(Point(t.x, t.y)) for t in scn.targets])
    assert gaps.min() >= 7.99  # metres clear of the rubble
    assert min(river.distance(Point(t.x, t.y)) for t in scn.targets) >= 7.99
    # the prior: A = 0.02 + 0.15 exp(-d / 75 m), d in the planning frame's metres
    assert np.allclose(scn.growth_rates, 0.02 + 0.15 * np.exp(-gaps / 75.0), atol=6e-5)
