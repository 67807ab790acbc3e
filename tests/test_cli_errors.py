"""The command line's own options, result files and run folders: one line and exit 2 for
bad input, never a traceback; a run folder holds the scenario it used; the Python API
refuses parameters that are not a finite vector of the right shape."""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import persistmon as pm
from persistmon.cli import build_parser, main
from persistmon.compare import baseline
from persistmon.costs import feasibility
from persistmon.optimize import optimize
from persistmon.problem import Problem
from persistmon.results import dumps, load_result, scenario_bytes, scenario_toml
from persistmon.scenario import default_scenario_path, parse_scenario

ROOT = Path(__file__).resolve().parents[1]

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
[[agents]]
sensing_radius = 1.0
trajectory = "fourier"
order = 1
"""
#: the same parameters, another mission (an obstacle)
OTHER = TINY.replace('name = "tiny"', 'name = "other"') + """\
[[obstacles]]
x = 2.0
y = 3.4
radius = 0.5
"""


def error_line(capsys) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    return lines[0]


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> Path:
    """A folder with tiny.toml and other.toml and an optimize run of tiny in run/."""
    folder = tmp_path_factory.mktemp("cli")
    (folder / "tiny.toml").write_text(TINY, encoding="utf-8")
    (folder / "other.toml").write_text(OTHER, encoding="utf-8")
    assert main(["optimize", str(folder / "tiny.toml"), "--method", "lbfgsb", "--iterations",
                 "2", "--quiet", "--workers", "1", "--out", str(folder / "run")]) == 0
    return folder


# -- options --------------------------------------------------------------------------------

@pytest.mark.parametrize("command", ["evaluate", "optimize", "baseline", "compare", "simulate"])
@pytest.mark.parametrize("seed", ["-1", "x", "1.5", ""])
def test_a_bad_seed_is_one_line(command, seed, capsys):
    assert main([command, "--seed", seed]) == 2
    line = error_line(capsys)
    assert line == (f"persistmon: error: {command}: argument --seed: must be an integer >= 0 "
                    f"(got {seed!r})" if seed != "-1" else
                    f"persistmon: error: {command}: argument --seed: must be an integer >= 0 "
                    "(got -1)")


def test_seeds_parse():
    for command in ("evaluate", "optimize", "baseline", "compare", "simulate"):
        assert build_parser().parse_args([command, "--seed", "12"]).seed == 12
        assert build_parser().parse_args([command, "--seed", str(2**80)]).seed == 2**80


def test_usage_errors_have_one_prefix_and_name_the_command(capsys):
    assert main(["optimize", "--iterations", "-1"]) == 2
    assert error_line(capsys) == ("persistmon: error: optimize: argument --iterations: must be "
                                  ">= 0 (got -1)")
    assert main(["frobnicate"]) == 2
    line = error_line(capsys)
    assert line.startswith("persistmon: error: argument COMMAND: invalid choice")
    assert line.count("persistmon") == 1
    assert main(["animate"]) == 2
    line = error_line(capsys)
    assert line.startswith("persistmon: error: animate: ") and line.count("persistmon") == 1


@pytest.mark.parametrize("value", ["inf", "-inf", "nan", "-1", "lots", "1e400"])
def test_explore_must_be_finite(value, capsys):
    assert main(["simulate", f"--explore={value}"]) == 2
    assert error_line(capsys) == ("persistmon: error: simulate: argument --explore: must be a "
                                  f"finite number >= 0 or auto (got {value!r})")


def test_explore_parses():
    assert build_parser().parse_args(["simulate"]).explore == "auto"
    assert build_parser().parse_args(["simulate", "--explore", "auto"]).explore == "auto"
    assert build_parser().parse_args(["simulate", "--explore", "0.25"]).explore == 0.25


@pytest.mark.slow
def test_a_bad_seed_in_a_real_process_has_no_traceback():
    proc = subprocess.run([sys.executable, "-m", "persistmon", "optimize", "--seed", "-1"],
                          capture_output=True, text=True, cwd=ROOT)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert proc.stderr.strip() == ("persistmon: error: optimize: argument --seed: must be an "
                                   "integer >= 0 (got -1)")


# -- evaluate --params ------------------------------------------------------------------------

def test_binary_params_file_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bin.json"
    bad.write_bytes(b"\x89PNG\r\n\x1a\n\xff\xfe\x00")
    assert main(["evaluate", "--params", str(bad)]) == 2
    assert error_line(capsys).startswith(f"persistmon: error: {bad}: not a JSON file")


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="needs /dev/zero")
def test_an_endless_params_file_is_refused_at_once(capsys):
    assert main(["evaluate", "--params", "/dev/zero"]) == 2
    assert error_line(capsys) == ("persistmon: error: /dev/zero: not a JSON file (it does not "
                                  "begin with '{')")


@pytest.mark.slow
def test_parameter_names_of_the_wrong_type_are_named(run, tmp_path, capsys):
    data = json.loads((run / "run" / "result.json").read_text())
    data["parameter_names"] = 5
    bad = run / "run" / "names.json"  # beside the scenario copy
    bad.write_text(json.dumps(data))
    for argv in (["evaluate", "--params", str(bad)], ["animate", str(bad)]):
        assert main(argv) == 2
        assert error_line(capsys) == (f"persistmon: error: {bad}: parameter_names must be a "
                                      "list (got 5)")


def test_evaluate_params_that_cannot_be_flown_is_one_line(run, capsys):
    data = json.loads((run / "run" / "result.json").read_text())
    names = data["parameter_names"]
    for amplitude in ("agent0.ax_1", "agent0.ay_1"):
        data["parameters"][names.index(amplitude)] = 0.0
    bad = run / "run" / "flat.json"
    bad.write_text(json.dumps(data))
    assert main(["evaluate", "--params", str(bad)]) == 2
    assert error_line(capsys).startswith(f"persistmon: error: {bad}: parameters: ")


def test_evaluate_params_uses_the_results_scenario(run, capsys):
    assert main(["evaluate", "--params", str(run / "run" / "result.json")]) == 0
    out = capsys.readouterr().out
    assert "scenario    tiny" in out and "result.scenario.toml" in out
    data = json.loads((run / "run" / "result.json").read_text())
    J = float(out.split("J           ")[1].split()[0])
    assert J == pytest.approx(data["cost"], rel=1e-6)


def test_evaluate_params_of_another_scenario_is_refused(run, capsys):
    result = run / "run" / "result.json"
    assert main(["evaluate", str(run / "other.toml"), "--params", str(result)]) == 2
    line = error_line(capsys)
    assert line.startswith(f"persistmon: error: {result}: scenario: the result was made for "
                           "scenario 'tiny'")
    assert "'other'" in line and "--ignore-scenario-mismatch" in line
    # the same scenario file is not a mismatch, nor the same mission written differently
    assert main(["evaluate", str(run / "tiny.toml"), "--params", str(result)]) == 0
    capsys.readouterr()
    respaced = run / "respaced.toml"
    respaced.write_text("# the same mission\n" + TINY.replace(" = ", "="), encoding="utf-8")
    assert main(["evaluate", str(respaced), "--params", str(result)]) == 0
    capsys.readouterr()
    # the option overrides, and the plan is then not feasible there
    assert main(["evaluate", str(run / "other.toml"), "--params", str(result),
                 "--ignore-scenario-mismatch", "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert summary["scenario"] == "other"
    other = pm.load_scenario(run / "other.toml")
    x = np.array(json.loads(result.read_text())["parameters"])
    expected = feasibility(Problem(other), pm.positions(other, x))
    assert summary["feasibility"] == json.loads(dumps(expected))
    assert summary["cost"] == pytest.approx(pm.cost(other, x), rel=1e-12)


def test_evaluate_prints_feasibility_and_counts(tmp_path, capsys):
    path = tmp_path / "tiny.toml"
    path.write_text(TINY, encoding="utf-8")
    assert main(["evaluate", str(path)]) == 0
    out = capsys.readouterr().out
    assert "2 targets, 1 agent, T = 2 s" in out
    assert "feasible    yes  (inside mission: True)" in out
    two = tmp_path / "two.toml"
    two.write_text(OTHER.replace("[[obstacles]]", "[[agents]]\nsensing_radius = 1.0\n"
                                 "[[obstacles]]"), encoding="utf-8")
    assert main(["evaluate", str(two), "--seed", "3"]) == 0
    out = capsys.readouterr().out
    assert "2 targets, 2 agents" in out
    assert "feasible    " in out and "min obstacle clearance" in out
    one = tmp_path / "one.toml"
    one.write_text(TINY.replace("[[targets]]\nx = 3.0\ny = 2.5\n", ""), encoding="utf-8")
    assert main(["evaluate", str(one), "--json"]) == 0
    summary = json.loads(capsys.readouterr().out)
    assert set(summary["feasibility"]) >= {"inside_mission", "min_obstacle_clearance",
                                           "min_agent_separation", "max_acceleration_ratio",
                                           "violated", "feasible"}
    assert summary["feasible"] == summary["feasibility"]["feasible"]


def test_json_output_is_strict():
    def refuse(name):
        raise AssertionError(name)

    text = dumps({"a": math.inf, "b": [np.float64(-np.inf), np.nan], "c": np.int64(3)})
    assert json.loads(text, parse_constant=refuse) == {"a": None, "b": [None, None], "c": 3}


# -- self-contained run folders ----------------------------------------------------------------

@pytest.mark.slow
def test_a_run_folder_holds_its_scenario(tmp_path, capsys):
    src = tmp_path / "tiny.toml"
    src.write_text("# my mission\n" + TINY, encoding="utf-8")
    out = tmp_path / "run"
    assert main(["optimize", str(src), "--method", "lbfgsb", "--iterations", "1", "--quiet",
                 "--workers", "1", "--out", str(out)]) == 0
    assert main(["baseline", str(src), "--out", str(tmp_path / "base")]) in (0, 1)
    capsys.readouterr()
    for folder in (out, tmp_path / "base"):
        copy = folder / "result.scenario.toml"
        assert copy.read_bytes() == src.read_bytes()  # the exact source text
        info = json.loads((folder / "result.json").read_text())["scenario"]
        assert info["copy"] == "result.scenario.toml" and info["path"] == str(src)
    src.unlink()  # e.g. a reinstall removed the packaged scenario
    assert main(["animate", str(out / "result.json"), "--frames", "2"]) == 0
    assert (out / "mission.gif").exists()
    assert main(["evaluate", "--params", str(out / "result.json")]) == 0
    assert "scenario    tiny" in capsys.readouterr().out
    # without the copy, the recorded path is gone: one line
    (out / "result.scenario.toml").unlink()
    assert main(["animate", str(out / "result.json")]) == 2
    assert "does not exist and there is no result.scenario.toml beside it" in error_line(capsys)


def test_the_default_scenario_is_copied(tmp_path):
    scn = pm.load_scenario(default_scenario_path())
    res = baseline(scn, "tsp")
    path = res.write(tmp_path / "run")
    assert (tmp_path / "run" / "result.scenario.toml").read_bytes() == \
        default_scenario_path().read_bytes()
    assert load_result(path).scenario.name == "thesis-multi-agent"


def test_a_copy_without_a_name_keeps_the_scenario_name(tmp_path):
    src = tmp_path / "unnamed-mission.toml"
    src.write_text(TINY.replace('name = "tiny"\n', ""), encoding="utf-8")
    scn = pm.load_scenario(src)
    assert scn.name == "unnamed-mission"
    path = optimize(scn, "lbfgsb", iterations=1).write(tmp_path / "run")
    src.unlink()
    assert load_result(path).scenario.name == "unnamed-mission"


def test_a_scenario_built_in_code_is_written_as_toml(tmp_path):
    import tomllib

    scn = parse_scenario(tomllib.loads(TINY))
    assert scn.source is None
    path = optimize(scn, "lbfgsb", iterations=1).write(tmp_path / "run")
    res = load_result(path)
    assert dataclasses.replace(res.scenario, source=None) == scn


def test_a_scenario_toml_cannot_hold_still_writes_the_result(tmp_path):
    import tomllib
    from types import MappingProxyType

    scn = parse_scenario(tomllib.loads(TINY))
    res = optimize(scn, "lbfgsb", iterations=1)
    agent = dataclasses.replace(scn.agents[0], options=MappingProxyType({"order": 1,
                                                                          "tag": {1, 2}}))
    res.scenario = dataclasses.replace(scn, agents=(agent,))
    path = res.write(tmp_path / "run")
    assert "copy" not in json.loads(path.read_text())["scenario"]
    assert [p.name for p in path.parent.iterdir()] == ["result.json"]


def test_an_edited_source_is_not_copied(tmp_path):
    """The copy is the scenario that was used, not the file as it is now."""
    src = tmp_path / "tiny.toml"
    src.write_text(TINY, encoding="utf-8")
    scn = pm.load_scenario(src)
    res = optimize(scn, "lbfgsb", iterations=1)
    src.write_text(TINY.replace("horizon = 2.0", "horizon = 3.0"), encoding="utf-8")
    path = res.write(tmp_path / "run")
    assert load_result(path).scenario.mission.horizon == 2.0


EXAMPLES = sorted((ROOT / "examples").glob("*.toml")) + [default_scenario_path()]


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.name for p in EXAMPLES])
def test_scenario_toml_round_trips(path):
    import tomllib

    scn = pm.load_scenario(path)
    assert scenario_bytes(scn) == path.read_bytes()
    again = parse_scenario(tomllib.loads(scenario_toml(scn)), str(path))
    assert again == scn


def test_scenario_toml_escapes_strings():
    import tomllib

    scn = parse_scenario(tomllib.loads(TINY))
    odd = dataclasses.replace(scn, name='a "quoted"\\name\x7f\n\u00e9\U0001f600',
                              description="tab\there")
    again = parse_scenario(tomllib.loads(scenario_toml(odd)))
    assert again.name == odd.name and again.description == odd.description


# -- the Python API -----------------------------------------------------------------------------

@pytest.fixture(scope="module")
def single():
    return pm.load_scenario(ROOT / "examples" / "thesis-single-agent.toml")


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("function", ["cost", "cost_and_gradient", "positions",
                                      "simulate_uncertainty"])
def test_api_refuses_non_finite_parameters(single, function, bad):
    x = pm.initial_parameters(single, seed=0)
    x[3] = bad
    name = pm.parameter_names(single)[3]
    with pytest.raises(ValueError, match=rf"^parameter {name} \(index 3\) must be finite"):
        getattr(pm, function)(single, x)


@pytest.mark.parametrize("shape", [(6,), (8,), (1, 7), (7, 1), ()])
def test_api_refuses_the_wrong_shape(single, shape):
    with pytest.raises(ValueError, match=r"parameters must have shape \(7,\)"):
        pm.cost_and_gradient(single, np.ones(shape))


@pytest.mark.parametrize("bad", [["a"] * 7, [1j] * 7, [True] * 7, [None] * 7])
def test_api_refuses_what_is_not_numbers(single, bad):
    with pytest.raises(ValueError):
        pm.cost(single, bad)


def test_api_still_evaluates_lists_and_ints(single):
    x = pm.initial_parameters(single, seed=0)
    J = pm.cost(single, list(x))
    J2, g = pm.cost_and_gradient(single, x)
    assert J == J2 and g.shape == x.shape and np.all(np.isfinite(g))
    assert pm.positions(single, x).shape == (1, single.mission.steps + 1, 2)
