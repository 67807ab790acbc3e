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
                            "(known: width, height, boundary, holes, horizon, time_step, "
                            "min_separation, crs)"),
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
    # hardening (issue 12)
    "huge integer": (replace("width = 6.0", "width = 1" + "0" * 400),
                     "mission.width is too large (beyond the range of floating-point numbers) "
                     "(got an integer of about 401 digits)"),
    "integer beyond TOML's digit limit": (replace("width = 6.0", "width = 1" + "0" * 5000),
                                          "invalid TOML: Exceeds the limit"),
    "huge integer in a list": (replace("order = 1", "order = 1\nstart = [1, 1" + "0" * 400 + "]"),
                               "agents[0].start is too large"),
    "horizon not a multiple of time_step": (
        replace("horizon = 10.0\ntime_step = 0.1", "horizon = 1.0\ntime_step = 0.6"),
        "mission.horizon must be a whole number of mission.time_step (the simulation has "
        "K = horizon / time_step steps; nearest: 0.6 or 1.2) (got 1.0 / 0.6 = 1.66667 steps)"),
    "horizon just short of a multiple": (
        replace("horizon = 10.0", "horizon = 10.05"), "nearest: 10 or 10.1"),
    "too many steps for any machine": (replace("horizon = 10.0", "horizon = 1e11"),
                                       "mission.horizon / mission.time_step is too large for "
                                       "this machine's memory: about "),
    "steps beyond int64": (replace("horizon = 10.0\ntime_step = 0.1",
                                   "horizon = 1e300\ntime_step = 1e-300"),
                           "mission.horizon / mission.time_step is too many steps"),
    "order too large for any machine": (replace("order = 1", "order = 1000000000"),
                                        "agents[0].order is too large for this machine's memory"),
    "grid too large for any machine": (NO_TARGETS + GRID.replace("shape = [3, 2]",
                                                                 "shape = [100000, 100000]"),
                                       "target_grid.shape is too large for this machine's "
                                       "memory"),
    "spline too large for any machine": (replace('"fourier"\norder = 1',
                                                 '"spline"\ncontrol_points = 10000000'),
                                         "agents[0].control_points is too large"),
    "start_heading without max_acceleration": (
        replace("order = 1", "order = 1\nstart = [1.0, 1.0]\nstart_heading = 90.0"),
        "agents[0].start_heading needs max_acceleration"),
    "max_acceleration too small for any closed patrol": (
        replace("order = 1", "order = 1\nmax_acceleration = 1e-300"),
        "agents[0].max_acceleration is too small for any closed patrol in the mission: at "
        "speed 1 the agent turns no tighter than a radius of 1e+300, and a closed path inside "
        "needs one of at most 3.61 (max_acceleration >= 0.277)"),
    "start inside an obstacle": (
        replace("order = 1", "order = 1\nstart = [3.0, 2.0]") + AGENT
        + "[[obstacles]]\nx = 1.0\ny = 3.0\nradius = 0.5\n"
        + "[[obstacles]]\nx = 3.2\ny = 2.0\nradius = 0.5\n",
        "agents[0].start is inside obstacles[1] (centre 3.2, 2, radius 0.5; the start is 0.2 "
        "from its centre) (got [3.0, 2.0])"),
    "second agent's start inside an obstacle": (
        BASE + AGENT + "start = [1.0, 3.1]\n[[obstacles]]\nx = 1.0\ny = 3.0\nradius = 0.5\n",
        "agents[1].start is inside obstacles[0]"),
    "linear motion that overflows": (
        replace("x = 1.0\ny = 1.0", "x = 1.0\ny = 1.0\n"
                "motion = { kind = \"linear\", velocity = [1e308, 0.0] }"),
        "targets[0].motion.velocity makes the target's position overflow within the horizon"),
    "circle motion with a subnormal period": (
        replace("x = 1.0\ny = 1.0", "x = 1.0\ny = 1.0\n"
                "motion = { kind = \"circle\", center = [1.5, 1.0], period = 5e-324 }"),
        "targets[0].motion.period makes the target's position overflow"),
    "mission too large to square": (replace("width = 6.0", "width = 1e200"),
                                    "mission.width must be in [1e-100, 1e+100] (lengths are "
                                    "squared in the simulation"),
    "sensing radius too small to square": (replace("sensing_radius = 1.0",
                                                   "sensing_radius = 5e-324"),
                                           "agents[0].sensing_radius must be in [1e-100, "),
    "obstacle radius too large": (BASE + "[[obstacles]]\nx = 1.0\ny = 1.0\nradius = 1e200\n",
                                  "obstacles[0].radius must be in [1e-100, 1e+100]"),
    "J beyond float range": (replace("initial = 1.0", "initial = 1e300"),
                             "uncertainty.initial is too large for mission.horizon: the cost J "
                             "(up to sum Q(0) T + A T^2 / 2 = 1e+301) must stay below 1e+250"),
    "a target's growth beyond float range": (
        replace("reduction_rate = 3.0", "reduction_rate = 1e300").replace(
            "x = 1.0\ny = 1.0", "x = 1.0\ny = 1.0\ngrowth_rate = 1e299"),
        "targets[0].growth_rate is too large for mission.horizon"),
    "initial values whose curve overflows": (
        replace("order = 1", "order = 1\ninitial = { fx = -1e308 }"),
        "agents[0].initial.fx makes the curve overflow (its points or speed are not finite, or "
        "beyond 1e100) (got -1e+308)"),
    "a flight no curve can be tabulated for": (
        replace("order = 1", "order = 1\nspeed = 1e100"),
        "agents[0].speed is too fast for mission.horizon: the flight of 1e+101 length units "
        "is longer than any order-1 curve in this mission can be tabulated for"),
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


def test_dev_zero_is_not_read(tmp_path):
    # a device would be read forever: refused by its kind, before any byte is read
    with pytest.raises(ScenarioError, match=r"^/dev/zero: cannot read scenario file \(it is a "
                                            r"character device, not a file\)$"):
        load_scenario("/dev/zero")


def test_a_pipe_is_read(tmp_path):
    # process substitution, <(...), gives a FIFO: read like a file
    import os
    import threading

    fifo = tmp_path / "pipe.toml"
    os.mkfifo(fifo)
    writer = threading.Thread(target=fifo.write_text, args=(BASE,), kwargs={"encoding": "utf-8"})
    writer.start()
    try:
        assert load_scenario(fifo).mission.width == 6.0
    finally:
        writer.join()


def test_a_file_larger_than_memory_allows_is_refused(tmp_path, monkeypatch):
    import persistmon.scenario as sc
    import persistmon.scenario.memory as mem

    path = write(tmp_path, BASE)
    monkeypatch.setattr(mem, "available_memory", lambda: sc.TOML_BYTES_PER_BYTE * 100)
    assert sc.max_file_bytes() == 100 < path.stat().st_size
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    assert str(info.value) == (f"{path}: cannot read scenario file (larger than 100 bytes: its "
                               "parsed form would not fit in the 3.2 kB of memory available)")
    monkeypatch.setattr(mem, "available_memory", lambda: sc.TOML_BYTES_PER_BYTE * 10**6)
    assert load_scenario(path).mission.width == 6.0


# -- memory ---------------------------------------------------------------------------------------

def _parsed(text: str):
    import tomllib

    return tomllib.loads(text)


def test_available_memory_reads_the_system_and_falls_back(monkeypatch):
    import builtins

    import persistmon.scenario as sc
    import persistmon.scenario.memory as mem

    found = sc.available_memory()
    assert isinstance(found, int) and found > 0
    real_open = builtins.open

    def no_proc(path, *args, **kwargs):
        if str(path).startswith(("/proc/", "/sys/")):
            raise OSError("no such file")
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr(builtins, "open", no_proc)
    monkeypatch.setattr(mem.os, "sysconf", lambda name: 1000)
    assert sc.available_memory() == 1000 * 1000

    def no_sysconf(name):
        raise ValueError(name)

    monkeypatch.setattr(mem.os, "sysconf", no_sysconf)
    assert sc.available_memory() == sc.FALLBACK_MEMORY


def test_memory_estimate_grows_with_each_size(monkeypatch):
    import persistmon.scenario.memory as mem
    from persistmon.scenario import memory_estimate

    monkeypatch.setattr(mem, "available_memory", lambda: 10**30)  # load them all

    def estimate(old, new):
        return memory_estimate(parse_scenario(_parsed(replace(old, new))))

    base = memory_estimate(parse_scenario(_parsed(BASE)))
    assert base.total > 0 and base.parts[0][2] >= base.parts[-1][2]
    assert sum(b for _, _, b in base.parts) >= base.total
    # steps: about linear in K = T / dt (T = 10 -> 1e4: 1000 times the steps)
    long = estimate("horizon = 10.0", "horizon = 10000.0")
    assert long.field in ("mission.horizon / mission.time_step", "mission.horizon")
    assert 200 * base.total < long.total < 1000 * base.total
    # a Fourier order G: the dense (4G + 3)^2 Jacobian and the tour start's fit
    order = estimate("order = 1", "order = 10000")
    assert order.field == "agents[0].order"
    assert ("agents[0].order", "a dense 40003 x 40003 Jacobian", 8 * 40003**2 + 120 * 40003) \
        in order.parts
    assert order.total >= 6 * 8 * 320001 * 20001
    # Lissajous frequencies: 64 max(p, q) arc-length panels per period
    liss = estimate('"fourier"\norder = 1', '"lissajous"\nfrequencies = [1, 100000]')
    assert liss.field == "agents[0].frequencies" and liss.what == "6.4e+06 arc-length panels"
    assert liss.total > 6.4e6 * 400
    # the targets: per target, and the tour starts' M x M tables
    grid = memory_estimate(parse_scenario(_parsed(NO_TARGETS + GRID)))
    many = memory_estimate(parse_scenario(_parsed(
        NO_TARGETS + GRID.replace("shape = [3, 2]", "shape = [300, 200]"))))
    assert many.field == "target_grid.shape" and many.total > 6 * 8 * 60000**2 > grid.total


@pytest.mark.parametrize("old, new, field_, what", [
    ("horizon = 10.0\ntime_step = 0.1", "horizon = 1e5\ntime_step = 0.01",
     "mission.horizon / mission.time_step", "1e+07 steps"),
    ("order = 1", "order = 10000", "agents[0].order", "a 320001 x 20001 least-squares fit"),
    ('"fourier"\norder = 1', '"lissajous"\nfrequencies = [1, 100000]',
     "agents[0].frequencies", "6.4e+06 arc-length panels"),
    ("[[targets]]\nx = 1.0\ny = 1.0\n",
     "[target_grid]\nx = [0.0, 6.0]\ny = [0.0, 4.0]\nshape = [10000, 10000]\n",
     "target_grid.shape", "the tours through 100000000 targets"),
])
def test_a_size_beyond_available_memory_is_refused_naming_its_field(tmp_path, monkeypatch, old,
                                                                    new, field_, what):
    import persistmon.scenario as sc
    import persistmon.scenario.memory as mem

    path = write(tmp_path, replace(old, new))
    monkeypatch.setattr(mem, "available_memory", lambda: 2 * 10**9)  # 2 GB
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(f"{path}: {field_} is too large for this machine's memory: "
                              "about "), message
    assert f"({what}" in message and message.endswith("), 2 GB available"), message
    if "target_grid" not in new:  # with the memory it needs, it loads
        monkeypatch.setattr(mem, "available_memory", lambda: 10**30)
        need = sc.memory_estimate(sc.parse_scenario(_parsed(replace(old, new)))).total
        assert need > 2 * 10**9
        monkeypatch.setattr(mem, "available_memory", lambda: need)
        assert load_scenario(path).agents


def test_check_memory_counts_copies(monkeypatch):
    import persistmon.scenario as sc
    import persistmon.scenario.memory as mem

    s = parse_scenario(_parsed(BASE))
    need = sc.memory_estimate(s).total
    monkeypatch.setattr(mem, "available_memory", lambda: 3 * need)
    assert sc.check_memory(s, copies=3).total == need
    with pytest.raises(ScenarioError, match=r"^<scenario>: .* for 4 evaluations at once \("):
        sc.check_memory(s, copies=4)


def test_memory_estimate_bounds_what_an_evaluation_allocates():
    """The estimate is at least what numpy allocates in a first evaluation (tracemalloc sees
    numpy's arrays, not numba's; a new thread has a workspace of its own), and not much more."""
    import threading
    import tracemalloc

    import persistmon as pm
    from persistmon.scenario import memory_estimate

    warm = parse_scenario(_parsed(BASE))
    pm.cost_and_gradient(warm, pm.initial_parameters(warm))  # the kernels compiled
    for old, new in (("horizon = 10.0", "horizon = 2000.0"),
                     ('"fourier"\norder = 1', '"lissajous"\nfrequencies = [1, 2000]'),
                     ('"fourier"\norder = 1', '"spline"\ncontrol_points = 40'),
                     ("order = 1", "order = 100")):
        s = parse_scenario(_parsed(replace(old, new)))
        x = pm.initial_parameters(s)
        tracemalloc.start()
        try:
            thread = threading.Thread(target=pm.cost_and_gradient, args=(s, x))
            thread.start()
            thread.join()
            _, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        estimate = memory_estimate(s)
        assert peak <= estimate.evaluation <= 2 * peak + 2e6, (new, peak, estimate)
        assert estimate.evaluation <= estimate.total
