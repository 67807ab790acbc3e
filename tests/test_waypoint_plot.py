"""plotting.plot_waypoints: the exported waypoints drawn over the plan on the map, in
longitude and latitude for a geographic scenario, in metres otherwise."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import persistmon as pm
from persistmon import export, plotting
from persistmon.compare import baseline

ROOT = Path(__file__).resolve().parents[1]


def _figure(result, plan, tmp_path, monkeypatch):
    figs = []
    real = plotting.save_figure
    monkeypatch.setattr(plotting.figures, "save_figure",
                        lambda fig, path: (figs.append(fig), real(fig, path))[1])
    path = plotting.plot_waypoints(result, plan, tmp_path / "w.png")
    assert path.exists() and path.stat().st_size > 0
    return figs[0].axes[0]


def _waypoint_lines(ax):
    return [ln for ln in ax.get_lines() if ln.get_marker() == "o"]


def test_geographic_waypoints_are_drawn_in_longitude_and_latitude(tmp_path, monkeypatch):
    scn = pm.load_scenario(ROOT / "examples" / "search-and-rescue-geo.toml")
    result = baseline(scn, "tsp")
    plan = export.plan_from_result(result, tolerance=2.0)
    ax = _figure(result, plan, tmp_path, monkeypatch)
    assert ax.get_xlabel().startswith("longitude") and ax.get_ylabel().startswith("latitude")
    lines = _waypoint_lines(ax)
    assert len(lines) == len(scn.agents)
    for line, agent in zip(lines, plan.agents, strict=True):
        drawn = np.column_stack([line.get_xdata(), line.get_ydata()])
        assert np.allclose(drawn, scn.frame.to_lonlat(agent.xy))
        assert f"{len(agent.xy)} waypoints" in line.get_label()
    # the area, the river (a hole) and the seven buildings are patches in degrees
    assert len(ax.patches) == 1 + len(scn.mission.holes) + len(scn.obstacles)
    lon, lat = ax.patches[0].get_xy().T
    assert 7.9 < lon.min() < lon.max() < 8.1 and 48.3 < lat.min() < lat.max() < 48.5


def test_metric_waypoints_are_drawn_in_the_planning_frame(tmp_path, monkeypatch):
    scn = pm.load_scenario(ROOT / "examples" / "polygon-area.toml")
    result = baseline(scn, "tsp")
    plan = export.plan_from_result(result, tolerance=0.05)
    ax = _figure(result, plan, tmp_path, monkeypatch)
    assert ax.get_xlabel() == "x [m]"
    lines = _waypoint_lines(ax)
    assert [len(ln.get_xdata()) for ln in lines] == [len(a.xy) for a in plan.agents]
    assert np.allclose(np.column_stack([lines[0].get_xdata(), lines[0].get_ydata()]),
                       plan.agents[0].xy)


@pytest.mark.slow
def test_the_example_script_runs_quick(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / "search_and_rescue_geo.py"),
                           str(out), "--quick", "--workers", "1"], capture_output=True, text=True,
                          timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "| TSP patrol |" in proc.stdout
    for name in ("result.json", "waypoints.png", "plan.geojson", "plan.csv",
                 "drone.agent0.waypoints"):
        assert (out / name).stat().st_size > 0
