"""A small mixed team (a quadratic, a camera and a linear agent) through every command:
``evaluate``, ``optimize``, ``baseline``, ``compare``, ``simulate`` and ``animate``; and the
worked example examples/mixed-team.toml."""

from __future__ import annotations

import dataclasses
import json
import os
import tomllib
from pathlib import Path

import pytest

import persistmon as pm
from persistmon.cli import main
from persistmon.results import load_result
from persistmon.scenario import model_table
from persistmon.sensing import LINEAR, MODELS

ROOT = Path(__file__).resolve().parents[1]
GIF = b"GIF8"
HAS_CAMERA = "camera" in MODELS
needs_camera = pytest.mark.skipif(not HAS_CAMERA, reason="no camera model yet")

CAMERA = ('sensing = { model = "camera", half_angle = 40.0, range_model = "linear" }'
          if HAS_CAMERA else 'sensing = { model = "quadratic" }')

SMALL = f"""\
name = "small-mixed"
description = "a quadratic, a camera with a turn limit and a linear agent"
[mission]
width = 6.0
height = 5.0
horizon = 12.0
time_step = 0.1

[uncertainty]
growth_rate = 0.1
reduction_rate = 3.0

[[targets]]
x = 1.5
y = 1.5
[[targets]]
x = 4.5
y = 3.5
[[targets]]
x = 3.0
y = 2.5
[[targets]]
x = 1.0
y = 4.0
known = false

[[agents]]
sensing_radius = 1.0
trajectory = "fourier"
order = 1
sensing = {{ model = "quadratic" }}

[[agents]]
sensing_radius = 1.5
speed = 1.3
max_acceleration = 1.2
trajectory = "fourier"
order = 1
{CAMERA}

[[agents]]
sensing_radius = 0.8
speed = 0.6
trajectory = "ellipse"
"""


@pytest.fixture
def small(tmp_path) -> Path:
    path = tmp_path / "small.toml"
    path.write_text(SMALL, encoding="utf-8")
    return path


def _tables() -> list[dict]:
    from persistmon.scenario import parse_scenario

    return [model_table(a.sensing) for a in parse_scenario(tomllib.loads(SMALL)).agents]


def _check_run(out: Path, code: int | None = None) -> dict:
    """The run's result.json; ``code``: the command's exit status, 0 for a feasible plan and
    1 for one that is not (a baseline's corners, a re-plan, can exceed the camera agent's
    max_acceleration)."""
    data = json.loads((out / "result.json").read_text())
    if code is not None:
        assert code == (0 if data["feasibility"]["feasible"] else 1)
    assert data["sensing"] == _tables()
    # the scenario beside the result re-loads to the same models
    res = load_result(out / "result.json")
    assert [model_table(a.sensing) for a in res.scenario.agents] == _tables()
    return data


def test_evaluate(small, capsys):
    assert main(["evaluate", str(small), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    J = pm.cost(pm.load_scenario(small), pm.initial_parameters(pm.load_scenario(small), 0))
    assert data["cost"] == pytest.approx(J, rel=1e-12)


def test_optimize_then_animate(small, tmp_path, capsys):
    out = tmp_path / "run"
    assert main(["optimize", str(small), "--method", "lbfgsb", "--iterations", "3",
                 "--out", str(out), "--quiet"]) == 0
    data = _check_run(out)
    assert data["cost"] <= data["initial_cost"]
    assert (out / "trajectories.png").stat().st_size > 0
    gif = tmp_path / "m.gif"
    assert main(["animate", str(out / "result.json"), "--out", str(gif), "--frames", "4"]) == 0
    assert gif.read_bytes()[:4] == GIF


@pytest.mark.parametrize("kind", ["tsp", "tsp-partitioned", "lawnmower"])
def test_baseline(small, tmp_path, kind):
    out = tmp_path / kind
    data = _check_run(out, main(["baseline", str(small), "--kind", kind, "--out", str(out)]))
    # its J is that of its positions under the agents' own models, not under linear ones
    from persistmon.problem import Problem

    res = load_result(out / "result.json")
    linear = dataclasses.replace(res.scenario, agents=tuple(
        dataclasses.replace(a, sensing=LINEAR) for a in res.scenario.agents))
    true_cost = Problem(res.scenario).sensing().cost(res.positions)
    assert data["cost"] == pytest.approx(true_cost, rel=1e-9)
    assert data["cost"] != pytest.approx(Problem(linear).sensing().cost(res.positions), rel=1e-6)


@pytest.mark.slow
def test_compare(small, tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", str(small), "--methods", "lbfgsb,gd-normalized", "--iterations", "2",
                 "--out", str(out), "--quiet", "--workers", "1"]) == 0
    import csv

    rows = {r["method"]: r for r in csv.DictReader((out / "comparison.csv").open())}
    assert set(rows) == {"lbfgsb", "gd-normalized"}
    from persistmon.optimize import optimize

    # compare's J is the J optimize finds, under the agents' own models
    alone = optimize(pm.load_scenario(small), "lbfgsb", iterations=2, seed=0)
    assert float(rows["lbfgsb"]["J"]) == pytest.approx(alone.cost, rel=1e-12)
    assert (out / "trajectories.png").stat().st_size > 0


@pytest.mark.slow
def test_simulate(small, tmp_path, capsys):
    out = tmp_path / "sim"
    code = main(["simulate", str(small), "--iterations", "3", "--starts", "1",
                 "--replan-iterations", "2", "--out", str(out), "--quiet", "--workers", "1",
                 "--no-reference"])
    data = _check_run(out, code)
    assert data["events"]["discoveries"]  # the hidden target, found by its agent's model
    assert (out / "mission.gif").read_bytes()[:4] == GIF


# -- the worked example -----------------------------------------------------------------------

@needs_camera
def test_the_worked_example():
    scn = pm.load_scenario(ROOT / "examples" / "mixed-team.toml")
    models = [model_table(a.sensing)["model"] for a in scn.agents]
    assert models == ["quadratic", "camera", "camera", "linear"]
    for a in scn.agents[1:3]:
        assert a.max_acceleration is not None and 35.0 <= a.sensing.half_angle <= 45.0
        assert a.speed > scn.agents[0].speed
    assert scn.agents[3].speed < min(a.speed for a in scn.agents[:3])


@pytest.mark.slow
def test_the_comparison_script(small, tmp_path):
    """examples/mixed_team_comparison.py: both plans' J under the true models, the pictures."""
    import subprocess
    import sys

    from persistmon.optimize import optimize

    proc = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "mixed_team_comparison.py"), "--scenario",
         str(small), "--method", "lbfgsb", "--iterations", "2", "--pictures", str(tmp_path)],
        capture_output=True, text=True, env={**os.environ,
                                             "PYTHONPATH": str(ROOT / "src")})
    assert proc.returncode == 0, proc.stderr
    rows = [line.split("|")[1:-1] for line in proc.stdout.splitlines()
            if line.startswith("| mixed") or line.startswith("| all-linear")]
    assert [r[0].strip() for r in rows] == ["mixed", "all-linear"]
    true = pm.load_scenario(small)
    linear = dataclasses.replace(true, agents=tuple(dataclasses.replace(a, sensing=LINEAR)
                                                    for a in true.agents))
    mixed = optimize(true, "lbfgsb", iterations=2, seed=0)
    flat = optimize(linear, "lbfgsb", iterations=2, seed=0)
    assert float(rows[0][2]) == pytest.approx(mixed.cost, rel=1e-3)
    assert float(rows[1][2]) == pytest.approx(pm.cost(true, flat.parameters), rel=1e-3)
    assert float(rows[1][4]) == pytest.approx(flat.cost, rel=1e-3)
    for name in ("mixed-team.png", "mixed-team-linear.png"):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"
