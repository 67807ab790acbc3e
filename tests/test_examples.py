"""The example scenarios load, and the thesis reproduction script runs (its quick mode)."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

import persistmon as pm

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SCENARIOS = sorted(EXAMPLES.glob("*.toml")) + sorted((EXAMPLES / "thesis").glob("*.toml"))
THESIS = ("5.1-single-agent", "5.2-point-to-point", "5.3-multi-agent", "5.4-nearest-point",
          "5.5-obstacle")


def test_examples_are_found():
    names = {p.stem for p in SCENARIOS}
    assert set(THESIS) <= names
    assert "search-and-rescue" in names


@pytest.mark.parametrize("path", SCENARIOS, ids=lambda p: p.name)
def test_example_loads(path):
    scn = pm.load_scenario(path)
    assert scn.description
    x = pm.initial_parameters(scn, seed=0)
    assert x.shape == (len(pm.parameter_names(scn)),)


@pytest.mark.parametrize("stem", THESIS)
def test_thesis_setting(stem):
    """Chapter 5's setting: 6 x 6, the 5 x 5 grid from (1, 1), r = 1, A = 0.1, B = 3, T = 100."""
    scn = pm.load_scenario(EXAMPLES / "thesis" / f"{stem}.toml")
    m = scn.mission
    assert (m.width, m.height, m.horizon) == (6.0, 6.0, 100.0)
    grid = np.array([[x, y] for y in range(1, 6) for x in range(1, 6)], dtype=float)
    np.testing.assert_array_equal(scn.target_positions, grid)
    assert np.all(scn.growth_rates == 0.1) and scn.reduction_rate == 3.0
    assert np.all(scn.initial_uncertainty == 1.0)
    assert all(a.sensing_radius == 1.0 and a.trajectory == "fourier" for a in scn.agents)
    assert all(a.initial for a in scn.agents)  # a given, non-optimal start
    two = stem.startswith("5.3")
    assert len(scn.agents) == (2 if two else 1)
    assert all(a.options["order"] == (2 if two else 1) for a in scn.agents)
    assert [(o.x, o.y, o.radius) for o in scn.obstacles] == (
        [(3.5, 3.5, 0.4)] if stem.startswith("5.5") else [])
    # the start is feasible: inside the mission and clear of the obstacle
    from persistmon.costs import feasibility
    from persistmon.problem import Problem

    p = Problem(scn)
    assert feasibility(p, p.positions(p.initial(0)))["feasible"]


def test_search_and_rescue():
    scn = pm.load_scenario(EXAMPLES / "search-and-rescue.toml")
    assert scn.mission.width >= 20 and scn.mission.height >= 20
    assert len(scn.agents) == 3 and len(scn.targets) >= 40 and len(scn.obstacles) >= 6
    assert scn.reduction_rate > scn.growth_rates.max()
    tp, ob = scn.target_positions, scn.obstacle_array
    gap = np.hypot(tp[:, None, 0] - ob[None, :, 0], tp[:, None, 1] - ob[None, :, 1]) - ob[:, 2]
    assert gap.min() > 0  # no target inside a building
    # the prior: higher near the buildings
    near = gap.min(axis=1)
    assert np.corrcoef(near, scn.growth_rates)[0, 1] < -0.9


def test_search_and_rescue_is_regenerated(tmp_path):
    out = tmp_path / "sar.toml"
    subprocess.run([sys.executable, str(EXAMPLES / "make_search_and_rescue.py"), str(out)],
                   check=True, capture_output=True)
    assert out.read_text() == (EXAMPLES / "search-and-rescue.toml").read_text()


@pytest.mark.slow
def test_reproduce_thesis_quick(tmp_path):
    t0 = time.perf_counter()
    run = subprocess.run([sys.executable, str(EXAMPLES / "reproduce_thesis.py"), str(tmp_path),
                          "--quick", "--docs", str(tmp_path / "docs")],
                         capture_output=True, text=True, timeout=120)
    seconds = time.perf_counter() - t0
    assert run.returncode == 0, run.stderr
    assert seconds < 60
    for stem in THESIS:
        for name in ("trajectories-thesis.png", "trajectories-default.png", "cost.png",
                     "thesis.json", "default.json"):
            path = tmp_path / stem / name
            assert path.stat().st_size > 0, path
    for key in ("5.1", "5.3"):
        folder = tmp_path / f"comparison-{key}"
        for name in ("comparison.md", "convergence.png", "convergence-selected.png"):
            assert (folder / name).stat().st_size > 0
        assert "| default |" in (folder / "comparison.md").read_text()
    summary = (tmp_path / "summary.md").read_text()
    assert all(f"| {k} " in summary for k in ("5.1", "5.2", "5.3", "5.4", "5.5"))
    assert "TSP patrol J" in run.stdout
    docs = sorted((tmp_path / "docs").glob("*.png"))
    assert len(docs) == 6 and all(p.stat().st_size < 150_000 for p in docs)
