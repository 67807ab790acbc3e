"""The sensing schema (issue 14): ``[sensing] model = ...`` as the team's default,
``[[agents]].sensing = { model = ..., ... }`` per agent, the deprecated ``sensing_model``,
one-line errors naming the field, and the write-back that re-loads to the same models."""

from __future__ import annotations

import dataclasses
import json
import pickle
import tomllib
from pathlib import Path

import pytest

from persistmon.errors import ScenarioError
from persistmon.results import scenario_toml
from persistmon.scenario import load_scenario, model_table, parse_scenario
from persistmon.sensing import LINEAR, MODELS, QUADRATIC, make_model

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
trajectory = "ellipse"
"""

SECOND = """
[[agents]]
sensing_radius = 0.8
trajectory = "ellipse"
"""

#: the models built from a table by make_model, and which ones this checkout has
HAS_GAUSSIAN = "gaussian" in MODELS
HAS_CAMERA = "camera" in MODELS
needs_gaussian = pytest.mark.skipif(not HAS_GAUSSIAN, reason="no gaussian model yet")
needs_camera = pytest.mark.skipif(not HAS_CAMERA, reason="no camera model yet")


def load(tmp_path: Path, text: str):
    path = tmp_path / "s.toml"
    path.write_text(text, encoding="utf-8")
    return load_scenario(path)


def error(tmp_path: Path, text: str) -> str:
    path = tmp_path / "s.toml"
    path.write_text(text, encoding="utf-8")
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "\n" not in message
    prefix = f"{path}: "
    assert message.startswith(prefix), message
    return message[len(prefix):]


def agent_sensing(line: str, text: str = BASE + SECOND) -> str:
    """``text`` with ``line`` in its second agent's table."""
    return text + line + "\n"


# -- defaults and overrides -----------------------------------------------------------------

def test_the_default_is_linear(tmp_path):
    s = load(tmp_path, BASE + SECOND)
    assert [a.sensing for a in s.agents] == [LINEAR, LINEAR]
    assert [a.sensing_model for a in s.agents] == ["linear", "linear"]
    s = load(tmp_path, "[sensing]\nline_of_sight = true\n" + BASE)
    assert s.agents[0].sensing == LINEAR and s.line_of_sight


def test_the_team_default_and_an_agents_override(tmp_path):
    s = load(tmp_path, "[sensing]\nmodel = \"quadratic\"\nline_of_sight = false\n"
             + agent_sensing('sensing = { model = "linear" }'))
    assert [a.sensing for a in s.agents] == [QUADRATIC, LINEAR]
    s = load(tmp_path, agent_sensing('sensing = { model = "quadratic" }'))
    assert [a.sensing for a in s.agents] == [LINEAR, QUADRATIC]


def test_the_deprecated_key_gives_the_same_model(tmp_path):
    old = load(tmp_path, agent_sensing('sensing_model = "quadratic"'))
    new = load(tmp_path, agent_sensing('sensing = { model = "quadratic" }'))
    assert old.agents == new.agents
    assert old.agents[1].sensing == QUADRATIC
    # it overrides the team's default as the new key does
    old = load(tmp_path, '[sensing]\nmodel = "quadratic"\n'
               + agent_sensing('sensing_model = "linear"'))
    assert [a.sensing for a in old.agents] == [QUADRATIC, LINEAR]


def test_the_problem_uses_each_agents_model(tmp_path):
    from persistmon.problem import Problem

    s = load(tmp_path, agent_sensing('sensing = { model = "quadratic" }'))
    assert Problem(s).sensors == (LINEAR, QUADRATIC)


@needs_gaussian
def test_the_team_default_takes_its_parameters(tmp_path):
    s = load(tmp_path, '[sensing]\nmodel = "gaussian"\nsigma = 0.5\n' + BASE + SECOND)
    assert [a.sensing for a in s.agents] == [make_model("gaussian", sigma=0.5)] * 2
    # an agent's table replaces the default whole, parameters and all
    s = load(tmp_path, '[sensing]\nmodel = "gaussian"\nsigma = 0.5\npeak = 0.9\n'
             + agent_sensing('sensing = { model = "gaussian", sigma = 0.7 }'))
    assert s.agents[0].sensing == make_model("gaussian", sigma=0.5, peak=0.9)
    assert s.agents[1].sensing == make_model("gaussian", sigma=0.7)


@needs_camera
def test_a_camera_agent(tmp_path):
    s = load(tmp_path, agent_sensing('sensing = { model = "camera", half_angle = 35.0, '
                                     'range_model = "gaussian", sigma = 0.8 }'))
    cam = s.agents[1].sensing
    assert cam == make_model("camera", half_angle=35.0, range_model="gaussian", sigma=0.8)
    assert cam.uses_heading and cam.half_angle == 35.0
    assert cam.range_model == make_model("gaussian", sigma=0.8)
    assert not s.agents[0].sensing.uses_heading


# -- the write-back -------------------------------------------------------------------------

def _models() -> list:
    out = [LINEAR, QUADRATIC]
    if HAS_GAUSSIAN:
        out += [make_model("gaussian", sigma=0.8), make_model("gaussian", sigma=1.5, peak=0.7)]
    if HAS_CAMERA:
        out += [make_model("camera", half_angle=35.0),
                make_model("camera", half_angle=180.0, range_model="quadratic")]
        if HAS_GAUSSIAN:
            out.append(make_model("camera", half_angle=40.0, range_model="gaussian",
                                  sigma=0.8, peak=0.9))
    return out


@pytest.mark.parametrize("model", _models(), ids=lambda m: repr(m))
def test_model_table_rebuilds_the_model(model):
    table = model_table(model)
    params = {k: v for k, v in table.items() if k != "model"}
    assert make_model(table["model"], **params) == model
    # a table of names and numbers only: TOML and JSON hold it
    assert all(isinstance(v, str | float) for v in table.values())


def test_the_written_scenario_reloads_to_the_same_models(tmp_path):
    models = _models()
    s = load(tmp_path, BASE + SECOND * (len(models) - 1))
    s = dataclasses.replace(s, agents=tuple(dataclasses.replace(a, sensing=m)
                                            for a, m in zip(s.agents, models, strict=True)))
    text = scenario_toml(s)
    again = parse_scenario(tomllib.loads(text))
    assert [a.sensing for a in again.agents] == models
    assert again.agents == s.agents
    # a linear agent needs no line, and no agent writes the deprecated key
    assert text.count("sensing = {") == len(models) - 1
    assert "sensing_model" not in text


def test_the_team_default_is_written_per_agent(tmp_path):
    s = load(tmp_path, '[sensing]\nmodel = "quadratic"\n' + BASE + SECOND)
    again = parse_scenario(tomllib.loads(scenario_toml(s)))
    assert [a.sensing for a in again.agents] == [QUADRATIC, QUADRATIC]


def test_an_agent_pickles_with_its_model(tmp_path):
    s = load(tmp_path, agent_sensing('sensing = { model = "quadratic" }'))
    assert pickle.loads(pickle.dumps(s)).agents == s.agents


def test_result_json_records_each_agents_model(tmp_path):
    from persistmon.optimize import optimize
    from persistmon.results import load_result

    s = load(tmp_path, agent_sensing('sensing = { model = "quadratic" }'))
    res = optimize(s, "lbfgsb", iterations=2)
    data = json.loads(json.dumps(res.to_dict()))
    assert data["sensing"] == [{"model": "linear"}, {"model": "quadratic"}]
    path = res.write(tmp_path / "run")
    back = load_result(path)
    assert [a.sensing for a in back.scenario.agents] == [LINEAR, QUADRATIC]


# -- errors: one line naming the field --------------------------------------------------------

KNOWN = ", ".join(MODELS)

BAD = {
    "agent sensing not a table": (agent_sensing('sensing = "quadratic"'),
                                  "agents[1].sensing must be a table (got 'quadratic')"),
    "agent model missing": (agent_sensing("sensing = { }"),
                            f"agents[1].sensing.model is required (one of: {KNOWN})"),
    "agent model unknown": (agent_sensing('sensing = { model = "cone" }'),
                            f"agents[1].sensing.model must be one of: {KNOWN} (got 'cone')"),
    "agent model not a string": (agent_sensing("sensing = { model = 3 }"),
                                 f"agents[1].sensing.model must be one of: {KNOWN} (got 3)"),
    "a parameter linear does not take": (
        agent_sensing('sensing = { model = "linear", sigma = 1.0 }'), "agents[1].sensing.sigma"),
    "a parameter of the wrong type": (
        agent_sensing('sensing = { model = "quadratic", sigma = "wide" }'),
        "agents[1].sensing.sigma"),
    "range_model not a string": (
        agent_sensing('sensing = { model = "linear", range_model = 1.0 }'),
        "agents[1].sensing.range_model must be a string (a model's name) (got 1.0)"),
    "both keys": (agent_sensing('sensing = { model = "linear" }\nsensing_model = "linear"'),
                  "agents[1].sensing_model cannot be given with agents[1].sensing"),
    "deprecated key unknown": (agent_sensing('sensing_model = "cone"'),
                               f"agents[1].sensing_model must be one of: {KNOWN} (got 'cone')"),
    "team model unknown": ('[sensing]\nmodel = "cone"\n' + BASE,
                           f"sensing.model must be one of: {KNOWN} (got 'cone')"),
    "team parameter without a model": (
        "[sensing]\nsigma = 1.0\n" + BASE,
        "sensing.sigma is not a known field (known: line_of_sight, model)"),
    "team parameter linear does not take": ('[sensing]\nmodel = "linear"\nsigma = 1.0\n' + BASE,
                                            "sensing.sigma"),
    "team sensing not a table": ("sensing = 1\n" + BASE, "sensing must be a table (got 1)"),
}
if HAS_GAUSSIAN:
    BAD.update({
        "sigma <= 0": (agent_sensing('sensing = { model = "gaussian", sigma = -1 }'),
                       "agents[1].sensing.sigma must be > 0 (got -1)"),
        "sigma zero in the team default": ('[sensing]\nmodel = "gaussian"\nsigma = 0\n' + BASE,
                                           "sensing.sigma must be > 0 (got 0)"),
        "sigma missing": (agent_sensing('sensing = { model = "gaussian" }'),
                          "agents[1].sensing.sigma must be given for the gaussian model"),
        "sigma not a number": (agent_sensing('sensing = { model = "gaussian", sigma = "a" }'),
                               "agents[1].sensing.sigma must be a number (got 'a')"),
        "sigma infinite": (agent_sensing('sensing = { model = "gaussian", sigma = inf }'),
                           "agents[1].sensing.sigma must be finite (got inf)"),
        "peak > 1": (agent_sensing('sensing = { model = "gaussian", sigma = 1, peak = 1.5 }'),
                     "agents[1].sensing.peak must be in (0, 1] (got 1.5)"),
        "peak 0": (agent_sensing('sensing = { model = "gaussian", sigma = 1, peak = 0 }'),
                   "agents[1].sensing.peak must be in (0, 1] (got 0)"),
        "the deprecated key naming a model with parameters": (
            agent_sensing('sensing_model = "gaussian"'),
            "agents[1].sensing_model: sigma must be given for the gaussian model"),
        "an unknown parameter": (
            agent_sensing('sensing = { model = "gaussian", sigma = 1, zz = 2 }'),
            "agents[1].sensing.zz: unknown parameter 'zz' of the gaussian model"),
        "a range_model where there is none": (
            agent_sensing('sensing = { model = "gaussian", sigma = 1, range_model = "linear" }'),
            "agents[1].sensing.range_model: unknown parameter 'range_model' of the gaussian"),
    })
if HAS_CAMERA:
    RANGES = "agents[1].sensing.range_model must be one of linear, quadratic, gaussian"
    BAD.update({
        "half_angle 0": (agent_sensing('sensing = { model = "camera", half_angle = 0 }'),
                         "agents[1].sensing.half_angle must be in (0, 180] (got 0)"),
        "half_angle > 180": (agent_sensing('sensing = { model = "camera", half_angle = 181 }'),
                             "agents[1].sensing.half_angle must be in (0, 180] (got 181)"),
        "half_angle missing": (agent_sensing('sensing = { model = "camera" }'),
                               "agents[1].sensing.half_angle must be given for the camera"),
        "half_angle not a number": (
            agent_sensing('sensing = { model = "camera", half_angle = true }'),
            "agents[1].sensing.half_angle must be a number (got True)"),
        "range_model unknown": (
            agent_sensing('sensing = { model = "camera", half_angle = 30, range_model = "x" }'),
            RANGES + " (got 'x')"),
        "range_model camera": (
            agent_sensing('sensing = { model = "camera", half_angle = 30, '
                          'range_model = "camera" }'), RANGES + " (got 'camera')"),
        "camera range parameter out of range": (
            agent_sensing('sensing = { model = "camera", half_angle = 30, '
                          'range_model = "gaussian", sigma = -2 }'),
            "agents[1].sensing.sigma must be > 0 (got -2)"),
        "camera range parameter missing": (
            agent_sensing('sensing = { model = "camera", half_angle = 30, '
                          'range_model = "gaussian" }'),
            "agents[1].sensing.sigma must be given for the gaussian model"),
        "a range parameter without its range model": (
            agent_sensing('sensing = { model = "camera", half_angle = 30, sigma = 1 }'),
            "agents[1].sensing.sigma: unknown parameter 'sigma' of the camera model"),
    })


@pytest.mark.parametrize("text, expected", BAD.values(), ids=BAD.keys())
def test_bad_sensing(tmp_path, text, expected):
    message = error(tmp_path, text)
    assert message.startswith(expected), message


def test_a_bad_model_on_the_command_line_is_one_line_and_exit_2(tmp_path, capsys):
    from persistmon.cli import main

    path = tmp_path / "s.toml"
    path.write_text(agent_sensing('sensing = { model = "cone" }'), encoding="utf-8")
    assert main(["evaluate", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err and len(err.splitlines()) == 1
    assert err.endswith(f"{path}: agents[1].sensing.model must be one of: {KNOWN} (got 'cone')")
