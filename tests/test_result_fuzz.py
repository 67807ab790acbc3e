"""Generated bad result files: a valid ``result.json`` mutated (keys dropped, retyped, NaN,
huge, nested garbage, truncated, binary bytes) is either read or refused with one line that
names the file and the field, by the Python reader (``load_result`` for ``animate``,
``result_parameters`` for ``evaluate --params``) and by the command line."""

from __future__ import annotations

import copy
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import persistmon as pm
from persistmon.errors import DegenerateTrajectoryError, ScenarioError
from persistmon.optimize import optimize
from persistmon.plotting import animate
from persistmon.results import ResultFileError, load_result, result_parameters

TINY = """\
name = "tiny"
[mission]
width = 4.0
height = 4.0
horizon = 2.0
time_step = 0.05
[uncertainty]
growth_rate = 0.2
reduction_rate = 3.0
[[targets]]
x = 1.0
y = 1.0
[[targets]]
x = 3.0
y = 2.5
known = false
[[agents]]
sensing_radius = 1.0
trajectory = "fourier"
order = 1
[[obstacles]]
x = 3.0
y = 1.0
radius = 0.3
"""

#: the top-level keys whose values ``animate`` draws (None: the whole file)
DRAWN = {None, "format", "scenario", "method", "cost", "initial_cost", "trajectory", "events"}

#: keys a reader may look at, also where the valid file has none (so garbage is added there)
EXTRA_KEYS = ("events", "extra", "timing", "feasibility", "history", "seed", "method")


@pytest.fixture(scope="module")
def valid(tmp_path_factory) -> tuple[Path, dict]:
    """A valid result (with closed-loop style events, so they are mutated too) and its data."""
    folder = tmp_path_factory.mktemp("valid")
    scn_path = folder / "tiny.toml"
    scn_path.write_text(TINY, encoding="utf-8")
    res = optimize(pm.load_scenario(scn_path), "lbfgsb", iterations=2)
    res.events = {"replans": [{"step": 4, "seconds": 0.1}],
                  "discoveries": [{"kind": "target", "index": 1, "step": 7},
                                  {"kind": "obstacle", "index": 0, "step": 9}]}
    path = res.write(folder / "run")
    return path, json.loads(path.read_text(encoding="utf-8"))


def _one_line_naming(exc: Exception, path: Path, field: str | None) -> None:
    msg = str(exc)
    assert "\n" not in msg, msg
    assert msg.startswith(f"{path}: "), msg
    if field is not None:
        assert field in msg, (field, msg)


def check_readers(path: Path, field: str | None) -> None:
    """Both readers read the file or refuse it with one line naming the file and ``field``
    (the top-level key that was changed); what they read animates and evaluates."""
    try:
        res = load_result(path)
    except (ResultFileError, ScenarioError) as exc:
        _one_line_naming(exc, path, field)
        event("load_result refused")
    else:
        event("load_result read")
        assert res.positions.shape == (1, 41, 2)
        if field in DRAWN:  # (matplotlib is slow: only where what is drawn was changed)
            animate(res, path.with_name("check.gif"), frames=2, fps=1)
    try:
        x, res = result_parameters(path)
    except (ResultFileError, ScenarioError) as exc:
        _one_line_naming(exc, path, field)
    else:
        try:
            J, g = pm.cost_and_gradient(res.scenario, x)
        except DegenerateTrajectoryError:  # evaluate names the file and parameters (tested)
            return
        assert math.isfinite(J) and g.shape == x.shape


SPECIAL = [None, True, False, 0, -1, 7, 2**70, 10**400, 1e308, -1e308, 1e-320, math.nan,
           math.inf, -math.inf, "", "x", "persistmon-result/1", [], {}, [[[]]], [1.0, "a"],
           {"a": {"b": [1, None]}}, [math.nan] * 3]

json_values = st.recursive(
    st.none() | st.booleans() | st.integers(-(10**30), 10**30)
    | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=4)
    | st.sampled_from(SPECIAL),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=3), inner,
                                                                max_size=3),
    max_leaves=8)


@st.composite
def mutated(draw, data: dict) -> tuple[bytes, str | None]:
    """The bytes of a mutated result file and the top-level key that was changed (None: the
    whole file)."""
    kind = draw(st.sampled_from(["field", "field", "field", "field", "truncate", "binary",
                                 "document"]))
    text = json.dumps(data)
    if kind == "truncate":
        return text.encode()[:draw(st.integers(0, len(text) - 1))], None
    if kind == "binary":
        junk = draw(st.binary(min_size=1, max_size=64))
        at = draw(st.integers(0, len(text)))
        return text.encode()[:at] + junk + text.encode()[at:], None
    if kind == "document":
        return json.dumps(draw(json_values)).encode(), None
    doc = copy.deepcopy(data)
    top = draw(st.sampled_from(sorted(set(doc) | set(EXTRA_KEYS))))
    parent, key = doc, top
    while isinstance(parent.get(key) if isinstance(parent, dict) else parent[key],
                     dict | list) and draw(st.booleans()):
        child = parent[key]
        if not child:
            break
        parent = child
        key = draw(st.sampled_from(sorted(child))) if isinstance(child, dict) else draw(
            st.integers(0, len(child) - 1))
    op = draw(st.sampled_from(["drop", "value", "nan", "huge", "nest"]))
    if op == "drop":
        if isinstance(parent, dict):
            parent.pop(key, None)
        else:
            del parent[key]
    elif op == "nan":
        parent[key] = math.nan
    elif op == "huge":
        parent[key] = draw(st.sampled_from([1e308, -1e308, 10**400, 2**63, "9" * 5000]))
    elif op == "nest":
        parent[key] = [[[{"x": parent.get(key) if isinstance(parent, dict) else parent[key]}]]]
    else:
        parent[key] = draw(json_values)
    body = json.dumps(doc)  # NaN and Infinity as Python writes them
    if op == "huge" and parent[key] == "9" * 5000:
        body = body.replace('"' + "9" * 5000 + '"', "9" * 5000)  # a 5000-digit integer
    return body.encode(), top


@settings(max_examples=100, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow,
                                 HealthCheck.data_too_large])
@given(st.data())
@pytest.mark.slow
def test_mutated_result_is_read_or_refused_in_one_line(valid, data):
    path, doc = valid
    body, field = data.draw(mutated(doc))
    bad = path.with_name("mutated.json")
    bad.write_bytes(body)
    check_readers(bad, field)


def test_the_valid_result_reads_back(valid):
    path, doc = valid
    res = load_result(path)
    assert res.cost == doc["cost"]
    assert res.events["discoveries"][1]["kind"] == "obstacle"
    x, _ = result_parameters(path)
    assert pm.cost(res.scenario, x) == pytest.approx(doc["cost"], rel=1e-12)


def _write(path: Path, doc: dict, **changes) -> Path:
    doc = copy.deepcopy(doc)
    for dotted, value in changes.items():
        *parents, last = dotted.split("__")
        target = doc
        for p in parents:
            target = target[int(p)] if isinstance(target, list) else target[p]
        if value is _DROP:
            del target[last]
        elif isinstance(target, list):
            target[int(last)] = value
        else:
            target[last] = value
    path.write_text(json.dumps(doc), encoding="utf-8")
    return path


_DROP = object()

#: (changes, the field the one line must name)
FIXED = [
    ({"parameter_names": 5}, "parameter_names"),
    ({"parameters": [1.0, "x"]}, "parameters[1]"),
    ({"parameters": [math.nan] * 7}, "parameters[0]"),
    ({"trajectory__positions": [[[0.0, 0.0]]]}, "trajectory.positions"),
    ({"trajectory__time_step": "0.05"}, "trajectory.time_step"),
    ({"trajectory": _DROP}, "trajectory"),
    ({"events__replans": [{"step": 10**9}]}, "events.replans[0].step"),
    ({"events__discoveries": [{"kind": "target", "index": -3, "step": 1}]},
     "events.discoveries[0].index"),
    ({"history": [{"iteration": "one"}]}, "history[0].iteration"),
    ({"format": 2}, "format"),
]


@pytest.mark.parametrize("changes, field", FIXED, ids=[f for _, f in FIXED])
def test_fixed_bad_fields_are_named(valid, tmp_path, changes, field):
    path, doc = valid
    bad = _write(path.with_name(f"fixed-{field}.json"), doc, **changes)
    with pytest.raises(ResultFileError) as err:
        result_parameters(bad)
    _one_line_naming(err.value, bad, field)


@pytest.mark.slow
def test_cli_on_bad_results_is_one_line_exit_2(valid, tmp_path):
    """``python -m persistmon evaluate --params F`` and ``animate F``, real processes."""
    path, doc = valid
    files = [_write(path.with_name(f"cli-{i}.json"), doc, **changes)
             for i, (changes, _) in enumerate(FIXED[:8])]
    files.append(path.with_name("cli-binary.json"))
    files[-1].write_bytes(b"\x89PNG\r\n\x1a\n\x00\xff" * 8)
    files.append(path.with_name("cli-truncated.json"))
    files[-1].write_bytes(path.read_bytes()[:200])
    for i, f in enumerate(files):
        argv = (["evaluate", "--params", str(f)] if i % 2 == 0
                else ["animate", str(f), "--out", str(tmp_path / "x.gif")])
        proc = subprocess.run([sys.executable, "-m", "persistmon", *argv],
                              capture_output=True, text=True)
        assert proc.returncode == 2, (argv, proc.stdout, proc.stderr)
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in proc.stderr, proc.stderr
        assert str(f) in lines[0]
    assert not (tmp_path / "x.gif").exists()


def test_strict_json_written(valid, tmp_path):
    """Non-finite numbers are written as null: result.json is strict JSON."""
    path, _ = valid
    res = load_result(path)
    res.cost = math.inf
    res.feasibility = {**res.feasibility, "min_obstacle_clearance": np.float64(np.nan)}
    out = res.write(tmp_path / "inf")

    def refuse(name):
        raise AssertionError(f"{name} in result.json")

    data = json.loads(out.read_text(encoding="utf-8"), parse_constant=refuse)
    assert data["cost"] is None and data["feasibility"]["min_obstacle_clearance"] is None
    assert math.isnan(load_result(out).cost)
