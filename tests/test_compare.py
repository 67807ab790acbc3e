"""Baselines as results, persistmon baseline / compare, and the CLI's error handling."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys

import numpy as np
import pytest

import persistmon as pm
from persistmon.cli import main
from persistmon.compare import BASELINE_KINDS, baseline, compare
from persistmon.costs import feasibility
from persistmon.problem import Problem


@pytest.fixture(scope="module")
def short():
    scn = pm.load_scenario("examples/thesis-obstacle.toml")
    return dataclasses.replace(scn, mission=dataclasses.replace(scn.mission, horizon=30.0))


@pytest.mark.parametrize("kind", BASELINE_KINDS)
def test_baselines_are_feasible_results(short, kind):
    res = baseline(short, kind)
    prob = Problem(short)
    assert res.positions.shape == (1, short.mission.steps + 1, 2)
    assert res.feasible, res.feasibility
    assert feasibility(prob, res.positions)["min_obstacle_clearance"] > 0
    step = np.linalg.norm(np.diff(res.positions, axis=1), axis=-1)
    assert step.max() <= short.mission.time_step * (1 + 1e-9)
    T = short.mission.horizon
    never_seen = sum(t.initial * T + t.growth_rate * T * T / 2 for t in short.targets)
    assert 0 < res.cost < 0.8 * never_seen


def test_lawnmower_sweeps_every_target():
    scn = pm.load_scenario("examples/thesis-single-agent.toml")
    res = baseline(scn, "lawnmower")
    d = np.linalg.norm(res.positions[0][:, None, :] - scn.target_positions[None], axis=-1)
    assert np.all(d.min(axis=0) < scn.agents[0].sensing_radius)


def test_compare_writes_table_and_plots(short, tmp_path):
    comp = compare(short, ["tsp", "lawnmower", "gd-normalized", "lbfgsb"], iterations=4)
    files = comp.write(tmp_path)
    rows = comp.rows()
    assert [r["method"] for r in rows] == ["tsp", "lawnmower", "gd-normalized", "lbfgsb"]
    assert min(r["relative"] for r in rows if r["feasible"]) == pytest.approx(1.0)
    text = (tmp_path / "comparison.csv").read_text().splitlines()
    assert text[0] == "method,J,J/T,relative,seconds,evaluations,feasible"
    assert len(text) == 5
    assert "| method | J |" in (tmp_path / "comparison.md").read_text()
    for key in ("convergence", "trajectories"):
        assert files[key].read_bytes()[:4] == b"\x89PNG"


def test_cli_baseline_writes_result_schema(tmp_path):
    out = tmp_path / "b"
    assert main(["baseline", "examples/thesis-single-agent.toml", "--kind", "tsp",
                 "--out", str(out)]) == 0
    data = json.loads((out / "result.json").read_text())
    assert data["format"] == "persistmon-result/1"
    assert data["method"] == "tsp"
    assert data["feasibility"]["feasible"] is True


@pytest.mark.slow
def test_cli_optimize_and_evaluate_roundtrip(tmp_path):
    out = tmp_path / "o"
    args = ["optimize", "examples/thesis-single-agent.toml", "--method", "lbfgsb",
            "--iterations", "3", "--quiet", "--out", str(out), "--workers", "1"]
    assert main(args) == 0
    data = json.loads((out / "result.json").read_text())
    for name in ("result.json", "trajectories.png", "cost.png", "uncertainty.png"):
        assert (out / name).exists()
    proc = subprocess.run([sys.executable, "-m", "persistmon", "evaluate",
                           "examples/thesis-single-agent.toml", "--params",
                           str(out / "result.json"), "--json"],
                          capture_output=True, text=True, check=True)
    assert json.loads(proc.stdout)["cost"] == pytest.approx(data["cost"], rel=1e-12)


@pytest.mark.parametrize("argv, needle", [
    (["optimize", "examples/missing.toml"], "examples/missing.toml: cannot read"),
    (["optimize", "--method", "magic"], "--method"),
    (["optimize", "--iterations", "-1"], "--iterations"),
    (["optimize", "--starts", "0"], "--starts"),
    (["compare", "--methods", "tsp,magic"], "magic"),
    (["baseline", "--kind", "spiral"], "--kind"),
    (["evaluate", "--params", "nope.json"], "nope.json: cannot read result file"),
])
@pytest.mark.slow
def test_cli_bad_input_is_one_line_exit_2(argv, needle, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "persistmon", *argv, "--out", str(tmp_path)]
                          if argv[0] != "evaluate" else [sys.executable, "-m", "persistmon", *argv],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert needle in lines[0]
    assert "Traceback" not in proc.stderr
