"""Generated bad scenarios: every valid scenario we ship, mutated at every level (a key dropped,
a value retyped, negated, zeroed, NaN, infinite, huge, tiny; unknown keys), either loads and
then evaluates to a finite J, or is refused with one ScenarioError line that names the field.
And the real command line on a fixed sample of them: one line on stderr, exit 2, no traceback.
"""

from __future__ import annotations

import copy
import json
import math
import os
import re
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, note, settings
from hypothesis import strategies as st

import persistmon as pm
from persistmon.errors import DegenerateTrajectoryError, ScenarioError
from persistmon.scenario import default_scenario_path, memory_estimate, parse_scenario

ROOT = Path(__file__).resolve().parents[1]
FILES = sorted((ROOT / "examples").glob("*.toml")) + sorted(
    (ROOT / "examples" / "thesis").glob("*.toml")) + [default_scenario_path()]

#: a short mission, so that what loads can be evaluated in the test: 40 steps
SHORT = {"horizon": 2.0, "time_step": 0.05}
#: what a scenario that loads may take to be evaluated here (else only the loading is tested)
CHEAP_BYTES = 64 * 2**20


def _short(data: dict) -> dict:
    data = copy.deepcopy(data)
    data["mission"].update(SHORT)
    return data


#: the fields no shipped example uses: sensing, min_separation, an agent's start, heading and
#: acceleration limit, every family, a circling target
EVERYTHING = """
name = "everything"
[mission]
width = 8.0
height = 6.0
horizon = 2.0
time_step = 0.05
min_separation = 0.2
[uncertainty]
growth_rate = 0.1
reduction_rate = 3.0
[sensing]
line_of_sight = true
[[targets]]
x = 2.0
y = 2.0
known = false
believed_growth_rate = 0.05
[[targets]]
x = 6.0
y = 3.0
motion = { kind = "circle", center = [5.0, 3.0], period = -20.0 }
[[targets]]
x = 1.0
y = 5.0
motion = { kind = "linear", velocity = [0.3, -0.2] }
[target_grid]
x = [1.0, 7.0]
y = [1.0, 5.0]
shape = [3, 2]
[[obstacles]]
x = 4.0
y = 3.0
radius = 0.5
known = false
[[agents]]
sensing_radius = 1.0
trajectory = "fourier"
order = 2
start = [1.5, 1.5]
start_heading = 45.0
max_acceleration = 2.0
[[agents]]
sensing_radius = 0.8
speed = 1.5
trajectory = "lissajous"
frequencies = [1, 2]
initial = { cx = 4.0, cy = 3.0, ax = 2.0, ay = 1.5 }
[[agents]]
sensing_radius = 0.8
trajectory = "ellipse"
[[agents]]
sensing_radius = 0.8
trajectory = "spline"
control_points = 5
"""

SOURCES = {path.name if path.parent.name != "thesis" else f"thesis/{path.name}":
           _short(tomllib.loads(path.read_text(encoding="utf-8"))) for path in FILES}
SOURCES["everything"] = tomllib.loads(EVERYTHING)

#: the values a field is replaced with: other types, and numbers at the edges
REPLACEMENTS = {
    "a string": "text",
    "a list": [1.0, 2.0],
    "an empty list": [],
    "a table": {"a": 1},
    "a bool": True,
    "zero": 0,
    "NaN": math.nan,
    "inf": math.inf,
    "-inf": -math.inf,
    "1e308": 1e308,
    "-1e308": -1e308,
    "10**400": 10**400,
    "tiny": 5e-324,
    "1e-300": 1e-300,
    "a large integer": 10**9,
}


def _paths(value, path=()):
    """Every path into the parsed TOML: table keys and list indices, at every level."""
    out = []
    if isinstance(value, dict):
        for key, item in value.items():
            out.append(path + (key,))
            out += _paths(item, path + (key,))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            out.append(path + (i,))
            out += _paths(item, path + (i,))
    return out


def _tables(value, path=()):
    """The paths of every table (where an unknown key can go)."""
    out = [path] if isinstance(value, dict) else []
    if isinstance(value, dict):
        for key, item in value.items():
            out += _tables(item, path + (key,))
    elif isinstance(value, list):
        for i, item in enumerate(value):
            out += _tables(item, path + (i,))
    return out


def _get(data, path):
    for key in path:
        data = data[key]
    return data


def _dotted(path) -> str:
    """``("agents", 0, "start", 1)`` as ``agents[0].start[1]``."""
    text = ""
    for key in path:
        text += f"[{key}]" if isinstance(key, int) else (f".{key}" if text else key)
    return text


def _mutate(data: dict, draw) -> tuple[dict, tuple, str]:
    """One mutation of a copy of ``data``: the path it is at and what was done."""
    data = copy.deepcopy(data)
    kind = draw(st.sampled_from(["drop", "replace", "replace", "negate", "unknown key"]))
    if kind == "unknown key":
        path = draw(st.sampled_from(_tables(data)))
        _get(data, path)["zz_unknown"] = 1
        return data, path + ("zz_unknown",), kind
    paths = _paths(data)
    path = draw(st.sampled_from(paths))
    parent, key = _get(data, path[:-1]), path[-1]
    if kind == "drop":
        del parent[key]
    elif kind == "negate":
        value = parent[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            return _mutate(data, draw)
        parent[key] = -value
    else:
        name = draw(st.sampled_from(sorted(REPLACEMENTS)))
        parent[key] = copy.deepcopy(REPLACEMENTS[name])
        kind = f"replace with {name}"
    return data, path, kind


def _names(path) -> list[str]:
    """What a message about ``path`` may name: the dotted path and its prefixes but the
    top-level key alone (``agents[0].start[1]``: ``agents[0].start``, ``agents[0]``), or the
    key itself (``time_step`` in ``mission.horizon / mission.time_step``)."""
    out = [key for key in path if isinstance(key, str)][-1:]
    for n in range(len(path), 1 if len(path) > 1 else 0, -1):
        out.append(_dotted(path[:n]))
    return out


def _named(message: str, names: list[str]) -> bool:
    """Whether ``message`` names one of ``names`` as a whole field (not ``x`` in ``max``)."""
    return any(re.search(rf"(?<![\w.\]]){re.escape(name)}(?!\w)", message)
               or re.search(rf"\.{re.escape(name)}(?!\w)", message) for name in names)


def _check(data: dict, path, kind: str) -> None:
    try:
        scenario = parse_scenario(data)
    except ScenarioError as exc:
        message = str(exc)
        assert "\n" not in message and message.startswith("<scenario>: "), message
        assert _named(message, _names(path)), (kind, _dotted(path), message)
        return
    if memory_estimate(scenario).evaluation > CHEAP_BYTES:
        return  # loads; too large to evaluate in the test suite
    _evaluate(scenario, kind, path)


def _evaluate(scenario, *context) -> None:
    x = pm.initial_parameters(scenario)
    try:
        J, g = pm.cost_and_gradient(scenario, x)
    except DegenerateTrajectoryError as exc:
        # a valid scenario whose start cannot be flown (the command line: one line, exit 1)
        assert "\n" not in str(exc), context
        return
    assert math.isfinite(J) and np.all(np.isfinite(g)), (context, J)


@settings(max_examples=200, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_a_mutated_scenario_loads_and_evaluates_or_names_the_field(data):
    name = data.draw(st.sampled_from(sorted(SOURCES)), label="source")
    source = SOURCES[name]
    mutated, path, kind = _mutate(source, data.draw)
    note(f"{name}: {kind} at {_dotted(path)}")
    _check(mutated, path, kind)


@settings(max_examples=100, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.data())
def test_two_mutations_load_and_evaluate_or_name_a_field(data):
    name = data.draw(st.sampled_from(sorted(SOURCES)), label="source")
    source = SOURCES[name]
    once, first, kind1 = _mutate(source, data.draw)
    twice, second, kind2 = _mutate(once, data.draw)
    note(f"{name}: {kind1} at {_dotted(first)}, {kind2} at {_dotted(second)}")
    try:
        scenario = parse_scenario(twice)
    except ScenarioError as exc:
        message = str(exc)
        assert "\n" not in message and message.startswith("<scenario>: "), message
        assert _named(message, _names(first) + _names(second)), message
        return
    if memory_estimate(scenario).evaluation <= CHEAP_BYTES:
        _evaluate(scenario, kind1, first, kind2, second)


# -- the command line --------------------------------------------------------------------------

def _toml(value) -> str:
    """A table as TOML text (sub-tables as inline tables, so any nesting writes)."""
    lines = []
    for key, item in value.items():
        lines.append(f"{_key(key)} = {_value(item)}")
    return "\n".join(lines) + "\n"


def _key(key: str) -> str:
    return key if key.replace("_", "").replace("-", "").isalnum() else f'"{key}"'


def _value(item) -> str:
    if isinstance(item, bool):
        return "true" if item else "false"
    if isinstance(item, int):
        return str(item)
    if isinstance(item, float):
        return "nan" if math.isnan(item) else ("inf" if item > 0 else "-inf") \
            if math.isinf(item) else repr(item)
    if isinstance(item, str):
        return json.dumps(item)  # a JSON string is a TOML basic string
    if isinstance(item, list):
        return "[" + ", ".join(_value(v) for v in item) + "]"
    return "{ " + ", ".join(f"{_key(k)} = {_value(v)}" for k, v in item.items()) + " }"


#: (source file, path, replacement) of the command-line sample: each a bad value
CLI_CASES = [
    ("thesis-multi-agent.toml", ("mission", "width"), 10**400),
    ("thesis-multi-agent.toml", ("mission", "horizon"), 1e12),
    ("thesis-multi-agent.toml", ("mission", "time_step"), 0.6),
    ("thesis-multi-agent.toml", ("target_grid", "shape"), [10**6, 10**6]),
    ("thesis-multi-agent.toml", ("agents", 0, "order"), 10**9),
    ("thesis-multi-agent.toml", ("agents", 1, "sensing_radius"), "text"),
    ("thesis-single-agent.toml", ("agents", 0, "initial", "ax_1"), math.nan),
    ("thesis-obstacle.toml", ("obstacles", 0, "radius"), -1.0),
    ("moving-targets.toml", ("targets", 0, "motion", "velocity"), [1e308, 0.0]),
    ("moving-targets.toml", ("targets", 1, "motion", "period"), 5e-324),
    ("hidden-world.toml", ("agents", 0, "zz_unknown"), 1),
    ("search-and-rescue.toml", ("uncertainty", "reduction_rate"), {"a": 1}),
]


def _write(tmp_path: Path, i: int, source: str, path, value) -> Path:
    data = tomllib.loads((ROOT / "examples" / source).read_text(encoding="utf-8"))
    _get(data, path[:-1])[path[-1]] = value
    out = tmp_path / f"case{i}.toml"
    out.write_text(_toml(data), encoding="utf-8")
    # written as mutated (repr: NaN, one of the mutations, is not equal to itself)
    assert repr(tomllib.loads(out.read_text(encoding="utf-8"))) == repr(data)
    return out


def test_every_source_loads_and_evaluates():
    for name, data in SOURCES.items():
        _evaluate(parse_scenario(data), name)


@pytest.mark.slow
def test_the_command_line_refuses_mutated_files_with_one_line(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT / "src") + os.pathsep
               + os.environ.get("PYTHONPATH", ""))
    files = [_write(tmp_path, i, *case) for i, case in enumerate(CLI_CASES)]
    files.append(Path("/dev/zero"))
    for start in range(0, len(files), 4):  # four at a time
        runs = [(f, subprocess.Popen([sys.executable, "-m", "persistmon", "evaluate", str(f)],
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env,
                                     text=True)) for f in files[start:start + 4]]
        for f, proc in runs:
            out, err = proc.communicate(timeout=600)
            lines = err.splitlines()
            assert proc.returncode == 2, (f, proc.returncode, err)
            assert len(lines) == 1 and "Traceback" not in err, (f, err)
            assert lines[0].startswith(f"persistmon: error: {f}: "), lines[0]
            assert out == ""


@pytest.mark.parametrize("source, path, value", CLI_CASES)
def test_the_command_line_sample_names_its_field(source, path, value):
    data = tomllib.loads((ROOT / "examples" / source).read_text(encoding="utf-8"))
    _get(data, path[:-1])[path[-1]] = value
    with pytest.raises(ScenarioError) as info:
        parse_scenario(data)
    assert _named(str(info.value), _names(path)), str(info.value)
