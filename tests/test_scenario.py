"""Scenario loading: the example files, and one clear one-line error per kind of bad input."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import MappingProxyType

import pytest

from persistmon.errors import ScenarioError
from persistmon.scenario import (
    Scenario,
    default_scenario_path,
    load_default_scenario,
    load_scenario,
    parse_scenario,
)

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

# a small valid scenario; the bad cases below each change one thing in it
BASE = """\
[mission]
width = 6.0
height = 4.0
horizon = 10.0
time_step = 0.1

[uncertainty]
growth_rate = 0.1
reduction_rate = 3.0
initial = 1.0

[[targets]]
x = 1.0
y = 1.0

[[agents]]
sensing_radius = 1.0
trajectory = "fourier"
order = 1
"""

AGENT = """
[[agents]]
sensing_radius = 1.0
"""


def write(tmp_path: Path, text: str, name: str = "s.toml") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def replace(old: str, new: str) -> str:
    assert old in BASE, old
    return BASE.replace(old, new, 1)


# -- the example files ----------------------------------------------------------------------------

def test_single_agent_example():
    s = load_scenario(EXAMPLES / "thesis-single-agent.toml")
    assert s.name == "thesis-single-agent"
    assert s.mission.width == s.mission.height == 6.0
    assert (s.mission.horizon, s.mission.time_step, s.mission.steps) == (100.0, 0.01, 10000)
    assert s.reduction_rate == 3.0
    assert len(s.targets) == 25
    assert (s.targets[0].x, s.targets[0].y) == (1.0, 1.0)
    assert (s.targets[1].x, s.targets[1].y) == (2.0, 1.0)
    assert (s.targets[5].x, s.targets[5].y) == (1.0, 2.0)
    assert (s.targets[24].x, s.targets[24].y) == (5.0, 5.0)
    assert s.target_positions.shape == (25, 2)
    assert set(s.growth_rates) == {0.1}
    assert set(s.initial_uncertainty) == {1.0}
    (agent,) = s.agents
    assert (agent.sensing_radius, agent.speed, agent.trajectory) == (1.0, 1.0, "fourier")
    assert dict(agent.options) == {"order": 1}
    assert agent.initial["ax_0"] == 3.0
    assert set(agent.initial) == {"ax_0", "ay_0", "ax_1", "ay_1", "phx_1", "phy_1", "fx"}
    assert s.obstacles == ()


def test_multi_agent_example():
    s = load_scenario(EXAMPLES / "thesis-multi-agent.toml")
    assert s.name == "thesis-multi-agent"
    assert len(s.targets) == 25
    assert len(s.agents) == 2
    assert all(dict(a.options) == {"order": 2} for a in s.agents)
    assert all(a.sensing_radius == 1.0 and a.speed == 1.0 for a in s.agents)


def test_obstacle_example():
    s = load_scenario(EXAMPLES / "thesis-obstacle.toml")
    assert len(s.targets) == 25
    assert len(s.agents) == 1
    assert [(o.x, o.y, o.radius) for o in s.obstacles] == [(3.5, 3.5, 0.4)]
    single = load_scenario(EXAMPLES / "thesis-single-agent.toml")
    assert (s.mission, s.targets, s.agents) == (single.mission, single.targets, single.agents)


def test_packaged_default_is_the_example():
    path = default_scenario_path()
    example = EXAMPLES / "thesis-multi-agent.toml"
    assert path.read_bytes() == example.read_bytes()
    default = load_default_scenario()
    assert default.source == str(path)
    assert dataclasses.replace(default, source=None) == dataclasses.replace(
        load_scenario(example), source=None)


def test_source_and_default_name(tmp_path):
    path = write(tmp_path, BASE, "my-mission.toml")
    s = load_scenario(str(path))
    assert s.source == str(path)
    assert s.name == "my-mission"
    assert s.description == ""
    assert load_scenario(path) == s


def test_parse_scenario_without_a_file():
    import tomllib

    s = parse_scenario(tomllib.loads(BASE))
    assert isinstance(s, Scenario)
    assert (s.name, s.source) == ("scenario", None)
    with pytest.raises(ScenarioError, match=r"^<scenario>: mission\.width is required$"):
        parse_scenario({"mission": {}})


def test_defaults(tmp_path):
    text = replace("time_step = 0.1\n", "").replace("initial = 1.0\n", "")
    text = text.replace('trajectory = "fourier"\norder = 1\n', "")
    s = load_scenario(write(tmp_path, text))
    assert s.mission.time_step == 0.01
    assert s.targets[0].initial == 1.0
    (agent,) = s.agents
    assert (agent.speed, agent.trajectory) == (1.0, "fourier")
    assert isinstance(agent.options, MappingProxyType) and dict(agent.options) == {}
    assert isinstance(agent.initial, MappingProxyType) and dict(agent.initial) == {}


def test_integers_become_floats(tmp_path):
    s = load_scenario(write(tmp_path, replace("width = 6.0", "width = 6")))
    assert s.mission.width == 6.0 and isinstance(s.mission.width, float)


def test_targets_come_before_grid_targets_and_overrides(tmp_path):
    text = BASE + """
[[targets]]
x = 2.0
y = 3.0
growth_rate = 0.5
initial = 0.25

[target_grid]
x = [1.0, 5.0]
y = [1.0, 3.0]
shape = [3, 2]
"""
    s = load_scenario(write(tmp_path, text))
    assert [(t.x, t.y) for t in s.targets] == [
        (1.0, 1.0), (2.0, 3.0),
        (1.0, 1.0), (3.0, 1.0), (5.0, 1.0), (1.0, 3.0), (3.0, 3.0), (5.0, 3.0),
    ]
    assert [(t.growth_rate, t.initial) for t in s.targets[:3]] == [
        (0.1, 1.0), (0.5, 0.25), (0.1, 1.0)]


def test_grid_with_a_single_column(tmp_path):
    text = replace("[[targets]]\nx = 1.0\ny = 1.0\n",
                   "[target_grid]\nx = [2.0, 2.0]\ny = [1.0, 3.0]\nshape = [1, 3]\n")
    s = load_scenario(write(tmp_path, text))
    assert [(t.x, t.y) for t in s.targets] == [(2.0, 1.0), (2.0, 2.0), (2.0, 3.0)]


def test_family_options_and_initial(tmp_path):
    text = BASE + """
[[agents]]
sensing_radius = 0.5
speed = 2
trajectory = "lissajous"
frequencies = [2, 3]
initial = { cx = 3.0, ax = 1 }

[[agents]]
sensing_radius = 0.5
trajectory = "spline"
control_points = 5

[[agents]]
sensing_radius = 0.5
trajectory = "ellipse"
initial = { cx = 3.0, cy = 2.0 }
"""
    s = load_scenario(write(tmp_path, text))
    assert [a.trajectory for a in s.agents] == ["fourier", "lissajous", "spline", "ellipse"]
    assert s.agents[1].speed == 2.0
    assert dict(s.agents[1].options) == {"frequencies": (2, 3)}
    assert dict(s.agents[1].initial) == {"cx": 3.0, "ax": 1.0}
    assert dict(s.agents[2].options) == {"control_points": 5}
    assert dict(s.agents[3].initial) == {"cx": 3.0, "cy": 2.0}


def test_scenario_is_frozen():
    s = load_default_scenario()
    with pytest.raises(dataclasses.FrozenInstanceError):
        s.name = "other"  # type: ignore[misc]
    with pytest.raises(TypeError):
        s.agents[0].options["order"] = 3  # type: ignore[index]


# -- bad input: one case per kind of mistake ------------------------------------------------------

GRID = "\n[target_grid]\nx = [1.0, 5.0]\ny = [1.0, 3.0]\nshape = [3, 2]\n"
NO_TARGETS = replace("[[targets]]\nx = 1.0\ny = 1.0\n", "")
NO_MISSION = "[uncertainty]" + BASE.split("[uncertainty]", 1)[1]

BAD = {
    # the options of the obstacle issue
    "negative min_separation": (replace("width = 6.0", "width = 6.0\nmin_separation = -1.0"),
                                "mission.min_separation must be >= 0"),
    "huge min_separation": (replace("width = 6.0", "width = 6.0\nmin_separation = 9.0"),
                            "mission.min_separation must be smaller than the mission"),
    "line_of_sight not a bool": ("[sensing]\nline_of_sight = 1\n" + BASE,
                                 "sensing.line_of_sight must be true or false"),
    "unknown sensing key": ("[sensing]\nlos = true\n" + BASE,
                            "sensing.los is not a known field"),
    # unknown keys, at every level
    "unknown top-level key": ("version = 1\n" + BASE, "version is not a known field"),
    "unknown mission key": (replace("width = 6.0", "widht = 6.0"),
                            "mission.widht is not a known field "
                            "(known: width, height, horizon, time_step, min_separation)"),
    "unknown uncertainty key": (replace("initial = 1.0", "inital = 1.0"),
                                "uncertainty.inital is not a known field"),
    "unknown target key": (replace("x = 1.0\ny = 1.0", "x = 1.0\ny = 1.0\nz = 0.0"),
                           "targets[0].z is not a known field"),
    "unknown target_grid key": (BASE + GRID + "step = 1.0\n",
                                "target_grid.step is not a known field"),
    "unknown agent key": (replace("order = 1", "order = 1\nradius = 1.0"),
                          "agents[0].radius is not a known field"),
    "unknown obstacle key": (BASE + "[[obstacles]]\nx = 1.0\ny = 1.0\nradius = 0.1\nr = 1\n",
                             "obstacles[0].r is not a known field"),
    # missing required fields
    "missing mission table": (NO_MISSION, "mission is required"),
    "missing width": (replace("width = 6.0\n", ""), "mission.width is required"),
    "missing height": (replace("height = 4.0\n", ""), "mission.height is required"),
    "missing horizon": (replace("horizon = 10.0\n", ""), "mission.horizon is required"),
    "missing uncertainty table": (
        replace("[uncertainty]\ngrowth_rate = 0.1\nreduction_rate = 3.0\ninitial = 1.0\n", ""),
        "uncertainty is required"),
    "missing growth_rate": (replace("growth_rate = 0.1\n", ""),
                            "uncertainty.growth_rate is required"),
    "missing reduction_rate": (replace("reduction_rate = 3.0\n", ""),
                               "uncertainty.reduction_rate is required"),
    "missing target x": (replace("x = 1.0\ny = 1.0", "y = 1.0"), "targets[0].x is required"),
    "missing target y": (replace("x = 1.0\ny = 1.0", "x = 1.0"), "targets[0].y is required"),
    "no targets": (NO_TARGETS, "targets must have at least one target"),
    "missing grid shape": (NO_TARGETS + GRID.replace("shape = [3, 2]\n", ""),
                           "target_grid.shape is required"),
    "missing grid y": (NO_TARGETS + GRID.replace("y = [1.0, 3.0]\n", ""),
                       "target_grid.y is required"),
    "no agents": (BASE.split("[[agents]]")[0], "agents must have at least one agent"),
    "missing sensing_radius": (replace("sensing_radius = 1.0\n", ""),
                               "agents[0].sensing_radius is required"),
    "missing obstacle radius": (BASE + "[[obstacles]]\nx = 1.0\ny = 1.0\n",
                                "obstacles[0].radius is required"),
    # wrong types
    "string number": (replace("width = 6.0", 'width = "six"'),
                      "mission.width must be a number (got 'six')"),
    "bool number": (replace("reduction_rate = 3.0", "reduction_rate = true"),
                    "uncertainty.reduction_rate must be a number (got True)"),
    "infinite number": (replace("horizon = 10.0", "horizon = inf"),
                        "mission.horizon must be finite (got inf)"),
    "nan number": (replace("x = 1.0\ny = 1.0", "x = nan\ny = 1.0"),
                   "targets[0].x must be finite (got nan)"),
    "mission not a table": ("mission = 3\n" + NO_MISSION,
                            "mission must be a table (got 3)"),
    "targets not an array": (NO_TARGETS.replace("[mission]", "targets = 1\n[mission]"),
                             "targets must be an array of tables"),
    "agents not an array": (BASE.split("[[agents]]")[0] + "[agents]\nsensing_radius = 1.0\n",
                            "agents must be an array of tables"),
    "name not a string": ("name = 3\n" + BASE, "name must be a string (got 3)"),
    "description not a string": ("description = [1]\n" + BASE,
                                 "description must be a string (got [1])"),
    "initial not a table": (replace("order = 1", "order = 1\ninitial = 3.0"),
                            "agents[0].initial must be a table (got 3.0)"),
    "initial value not a number": (replace("order = 1", 'order = 1\ninitial = { fx = "one" }'),
                                   "agents[0].initial.fx must be a number (got 'one')"),
    "grid ends not a pair": (NO_TARGETS + GRID.replace("x = [1.0, 5.0]", "x = 1.0"),
                             "target_grid.x must be two numbers [first, last] (got 1.0)"),
    "grid end not a number": (NO_TARGETS + GRID.replace("x = [1.0, 5.0]", 'x = [1.0, "5"]'),
                              "target_grid.x must be a number (got '5')"),
    # ranges
    "width <= 0": (replace("width = 6.0", "width = 0.0"), "mission.width must be > 0 (got 0.0)"),
    "height <= 0": (replace("height = 4.0", "height = -4.0"),
                    "mission.height must be > 0 (got -4.0)"),
    "horizon <= 0": (replace("horizon = 10.0", "horizon = 0"),
                     "mission.horizon must be > 0 (got 0.0)"),
    "time_step <= 0": (replace("time_step = 0.1", "time_step = -0.1"),
                       "mission.time_step must be > 0 (got -0.1)"),
    "time_step > horizon": (replace("time_step = 0.1", "time_step = 20.0"),
                            "mission.time_step must be <= mission.horizon (got 20.0 > 10.0)"),
    "growth_rate <= 0": (replace("growth_rate = 0.1", "growth_rate = 0.0"),
                         "uncertainty.growth_rate must be > 0 (got 0.0)"),
    "reduction_rate <= 0": (replace("reduction_rate = 3.0", "reduction_rate = -3.0"),
                            "uncertainty.reduction_rate must be > 0 (got -3.0)"),
    "initial < 0": (replace("initial = 1.0", "initial = -1.0"),
                    "uncertainty.initial must be >= 0 (got -1.0)"),
    "reduction_rate <= default growth": (
        replace("growth_rate = 0.1", "growth_rate = 3.0"),
        "uncertainty.reduction_rate must be > every growth rate "
        "(got 3.0 <= 3.0 at uncertainty.growth_rate)"),
    "reduction_rate <= target growth": (
        BASE + "[[targets]]\nx = 2.0\ny = 2.0\n[[targets]]\nx = 1.0\ny = 2.0\ngrowth_rate = 4.0\n",
        "uncertainty.reduction_rate must be > every growth rate "
        "(got 3.0 <= 4.0 at targets[2].growth_rate)"),
    "target growth_rate <= 0": (replace("x = 1.0\ny = 1.0", "x = 1.0\ny = 1.0\ngrowth_rate = 0"),
                                "targets[0].growth_rate must be > 0 (got 0.0)"),
    "target initial < 0": (replace("x = 1.0\ny = 1.0", "x = 1.0\ny = 1.0\ninitial = -0.5"),
                           "targets[0].initial must be >= 0 (got -0.5)"),
    "target x outside": (replace("x = 1.0\ny = 1.0", "x = 7.0\ny = 1.0"),
                         "targets[0].x must be in [0, 6.0] (inside the mission) (got 7.0)"),
    "target y outside": (replace("x = 1.0\ny = 1.0", "x = 1.0\ny = -0.5"),
                         "targets[0].y must be in [0, 4.0]"),
    "grid shape zero": (NO_TARGETS + GRID.replace("shape = [3, 2]", "shape = [0, 2]"),
                        "target_grid.shape must be two integers >= 1"),
    "grid shape not integers": (NO_TARGETS + GRID.replace("shape = [3, 2]", "shape = [3.0, 2]"),
                                "target_grid.shape must be two integers >= 1"),
    "grid shape one number": (NO_TARGETS + GRID.replace("shape = [3, 2]", "shape = [3]"),
                              "target_grid.shape must be two integers >= 1"),
    "grid count 1 with distinct ends": (
        NO_TARGETS + GRID.replace("shape = [3, 2]", "shape = [1, 2]"),
        "target_grid.x must have first == last"),
    "grid outside": (NO_TARGETS + GRID.replace("y = [1.0, 3.0]", "y = [1.0, 5.0]"),
                     "target_grid.y must be in [0, 4.0] (inside the mission) (got 5.0)"),
    "sensing_radius <= 0": (replace("sensing_radius = 1.0", "sensing_radius = -1.0"),
                            "agents[0].sensing_radius must be > 0 (got -1.0)"),
    "second agent sensing_radius <= 0": (BASE + AGENT.replace("1.0", "-1.0"),
                                         "agents[1].sensing_radius must be > 0 (got -1.0)"),
    "speed <= 0": (replace("order = 1", "order = 1\nspeed = 0"),
                   "agents[0].speed must be > 0 (got 0.0)"),
    "obstacle radius <= 0": (BASE + "[[obstacles]]\nx = 1.0\ny = 1.0\nradius = 0.0\n",
                             "obstacles[0].radius must be > 0 (got 0.0)"),
    "obstacle outside": (BASE + "[[obstacles]]\nx = 1.0\ny = 9.0\nradius = 0.5\n",
                         "obstacles[0].y must be in [0, 4.0]"),
    # trajectory families
    "bad trajectory name": (replace('"fourier"', '"circle"'),
                            "agents[0].trajectory must be one of: fourier, ellipse, lissajous, "
                            "spline (got 'circle')"),
    "trajectory not a string": (replace('"fourier"', "1"),
                                "agents[0].trajectory must be one of"),
    "bad family option value": (replace("order = 1", "order = 0"),
                                "agents[0].order must be an integer >= 1 (got 0)"),
    "bad lissajous option": (replace('"fourier"\norder = 1', '"lissajous"\nfrequencies = [1]'),
                             "agents[0].frequencies must be two integers >= 1"),
    "option of another family": (replace("order = 1", "control_points = 5"),
                                 "agents[0].control_points is not a known field"),
    "bad initial name": (replace("order = 1", "order = 1\ninitial = { ax_9 = 3.0 }"),
                         "agents[0].initial.ax_9 is not a parameter of the 'fourier' trajectory "
                         "(parameters: ax_0, ay_0, ax_1, ay_1, phx_1, phy_1, fx)"),
    "internal name as initial": (replace("order = 1", "order = 1\ninitial = { xs_1 = 3.0 }"),
                                 "agents[0].initial.xs_1 is not a parameter"),
    # the file itself
    "bad TOML": (BASE + "[mission\n", "invalid TOML"),
    "duplicate key TOML": (replace("width = 6.0", "width = 6.0\nwidth = 5.0"), "invalid TOML"),
}


@pytest.mark.parametrize("text, expected", BAD.values(), ids=BAD.keys())
def test_bad_scenario(tmp_path, text, expected):
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: "), message
    assert expected in message, message


def test_missing_file(tmp_path):
    path = tmp_path / "nowhere.toml"
    with pytest.raises(ScenarioError) as info:
        load_scenario(str(path))
    message = str(info.value)
    assert "\n" not in message
    assert message.startswith(f"{path}: cannot read scenario file ("), message


def test_directory_is_not_a_file(tmp_path):
    with pytest.raises(ScenarioError, match="cannot read scenario file"):
        load_scenario(tmp_path)


def test_not_utf8(tmp_path):
    path = tmp_path / "s.toml"
    path.write_bytes(b"name = '\xff'\n")
    with pytest.raises(ScenarioError, match=r"s\.toml: invalid TOML"):
        load_scenario(path)


def test_error_is_a_value_error(tmp_path):
    with pytest.raises(ValueError):
        load_scenario(write(tmp_path, replace("width = 6.0", "width = -1")))
