"""The run figures: valid PNGs written atomically, baselines without parameters, and
matplotlib kept out of ``import persistmon``."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import persistmon as pm
from persistmon import Obstacle
from persistmon.optimize import optimize
from persistmon.plotting import plot_trajectories, save_figure, write_run_plots

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
PNG = b"\x89PNG\r\n\x1a\n"


def _short(scn, horizon=20.0):
    return dataclasses.replace(scn, mission=dataclasses.replace(scn.mission, horizon=horizon))


@pytest.fixture(scope="module")
def run():
    scn = _short(pm.load_scenario(EXAMPLES / "thesis-multi-agent.toml"))
    return optimize(scn, "gd-normalized", iterations=12)


@pytest.fixture(scope="module")
def baseline(run):
    """Positions only (as a baseline may give), in a scenario with an obstacle."""
    scn = dataclasses.replace(run.scenario, obstacles=(Obstacle(3.0, 3.0, 0.5),))
    return dataclasses.replace(
        run, scenario=scn, method="baseline", parameters=np.array([]), parameter_names=[],
        initial_parameters=np.array([]), history=[], snapshots=[])


def _check_pngs(paths: dict[str, Path], out: Path) -> None:
    assert set(paths) == {"trajectories", "cost", "uncertainty"}
    for name, path in paths.items():
        assert path == out / f"{name}.png"
        data = path.read_bytes()
        assert data.startswith(PNG)
        assert 5_000 < len(data) < 200_000, (name, len(data))
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in paths.values())


def test_write_run_plots(run, tmp_path):
    assert run.snapshots and run.history
    _check_pngs(write_run_plots(run, tmp_path / "plots"), tmp_path / "plots")


def test_baseline_positions_only(baseline, tmp_path):
    _check_pngs(write_run_plots(baseline, tmp_path), tmp_path)


def test_without_snapshots_and_every_one(run, tmp_path):
    plain = dataclasses.replace(run, snapshots=[])
    assert plot_trajectories(plain, tmp_path / "a.png").read_bytes().startswith(PNG)
    assert plot_trajectories(run, tmp_path / "b.png", every=1).read_bytes().startswith(PNG)
    with pytest.raises(ValueError, match="every"):
        plot_trajectories(run, tmp_path / "c.png", every=0)


def test_overwrite_keeps_no_temp_files(run, tmp_path):
    target = tmp_path / "trajectories.png"
    target.write_bytes(b"old")
    plot_trajectories(run, target)
    assert target.read_bytes().startswith(PNG)
    assert [p.name for p in tmp_path.iterdir()] == ["trajectories.png"]


def test_save_figure_removes_temp_file_on_error(tmp_path):
    from matplotlib.figure import Figure

    class Boom(RuntimeError):
        pass

    fig = Figure()

    def fail(fh, **kwargs):
        fh.write(b"partial")
        raise Boom

    fig.savefig = fail
    with pytest.raises(Boom):
        save_figure(fig, tmp_path / "x.png")
    assert list(tmp_path.iterdir()) == []


def test_import_does_not_load_matplotlib():
    code = "import persistmon, sys; assert 'matplotlib' not in sys.modules"
    subprocess.run([sys.executable, "-c", code], check=True)


def test_first_lap_cuts_only_a_repeating_path():
    from persistmon.plotting import _first_lap

    t = np.arange(0.0, 2.0 * 2.0 * np.pi, 0.01)  # two laps of the unit circle at unit speed
    circle = np.c_[np.cos(t), np.sin(t)]
    lap = _first_lap(circle, tol=0.6)
    assert 620 <= len(lap) <= 632
    spiral = circle * (1.0 + 0.02 * t)[:, None]  # never returns to the start
    assert len(_first_lap(spiral, tol=0.6)) == len(spiral)


# -- what the figures say: names, legend, agents that share a path ------------------------

def _figure_of(monkeypatch, draw, *args):
    """The Figure ``draw`` saves (and still writes it)."""
    from persistmon import plotting

    seen = []
    real = plotting.save_figure

    def keep(fig, path):
        seen.append(fig)
        return real(fig, path)

    monkeypatch.setattr(plotting.figures, "save_figure", keep)
    draw(*args)
    assert len(seen) == 1
    return seen[0]


def _legend_labels(fig) -> list[str]:
    return [t.get_text() for legend in fig.legends for t in legend.get_texts()]


def test_agents_named_as_their_parameters_and_discs_in_legend(run, tmp_path, monkeypatch):
    fig = _figure_of(monkeypatch, plot_trajectories, run, tmp_path / "t.png")
    labels = _legend_labels(fig)
    agents = [label.split()[0] for label in labels if label.startswith("agent")]
    assert agents == sorted({name.split(".")[0] for name in run.parameter_names})
    assert agents == ["agent0", "agent1"]
    assert "sensing disc (start)" in labels and "sensing disc (on the path)" in labels


def test_flown_plot_names_agents_as_parameters(run, tmp_path, monkeypatch):
    from persistmon.plotting import plot_flown

    fig = _figure_of(monkeypatch, plot_flown, run, tmp_path / "f.png")
    agents = [label.split()[0] for label in _legend_labels(fig) if label.startswith("agent")]
    assert agents == sorted({name.split(".")[0] for name in run.parameter_names})


def _display_paths(fig, n_agents):
    """Each agent's final path in display coordinates (pixels), as drawn."""
    from matplotlib.colors import same_color

    from persistmon.plotting import _agent_colour

    ax = fig.axes[0]
    out = []
    for n in range(n_agents):
        lines = [ln for ln in ax.get_lines() if same_color(ln.get_color(), _agent_colour(n))]
        longest = max(lines, key=lambda ln: len(ln.get_xydata()))
        out.append(longest.get_transform().transform(longest.get_xydata()))
    return out


def test_lawnmower_agents_sharing_a_path_are_both_visible(tmp_path, monkeypatch):
    from persistmon.compare import baseline
    from persistmon.plotting import _lanes

    scn = pm.load_scenario(EXAMPLES / "thesis-multi-agent.toml")
    result = baseline(scn, "lawnmower")
    paths = list(np.asarray(result.positions))
    assert _lanes(paths, 6.0) == [-1, 1]  # the two agents fly one sweep
    fig = _figure_of(monkeypatch, plot_trajectories, result, tmp_path / "lawn.png")
    a, b = _display_paths(fig, 2)
    # along every leg the other agent's line is at least a line width away (in pixels)
    lw = max(ln.get_linewidth() for ln in fig.axes[0].get_lines()) * fig.dpi / 72.0
    gaps = np.linalg.norm(a[::25, None, :] - b[None, :, :], axis=2).min(axis=1)
    assert np.median(gaps) >= 0.9 * lw


def test_paths_of_their_own_keep_their_place():
    from persistmon.plotting import _lanes

    t = np.linspace(0.0, 2.0 * np.pi, 400)
    one = np.c_[2 + np.cos(t), 2 + np.sin(t)]
    assert _lanes([one, one + 2.0], 6.0) == [0, 0]
    assert _lanes([one, one[::-1], one + 2.0], 6.0) == [-1, 1, 0]
    assert _lanes([one, one + 2.0, one.copy(), one], 6.0) == [-2, 0, 0, 2]


def test_a_huge_sensing_radius_is_drawn_as_a_disc_over_the_whole_picture(tmp_path):
    """A footprint far larger than the mission is capped (matplotlib took minutes to clip a
    circle of radius 1e90), and the baseline's plots are written."""
    from persistmon.compare import baseline
    from persistmon.plotting import _footprint
    from persistmon.problem import Problem
    from persistmon.scenario import default_scenario_path, load_scenario

    scn = load_scenario(default_scenario_path())
    scn = dataclasses.replace(scn, agents=tuple(dataclasses.replace(a, sensing_radius=1e90)
                                                for a in scn.agents))
    m = scn.mission
    assert _footprint(Problem(scn), 0) == pytest.approx(2 * np.hypot(m.width, m.height))
    assert _footprint(Problem(load_scenario(default_scenario_path())), 0) == 1.0
    result = baseline(scn, "lawnmower")
    assert plot_trajectories(result, tmp_path / "t.png").stat().st_size > 0
