"""Each agent's footprint in the figures (issue 14): a disc of its sensing radius, a camera's
sector of half-angle alpha along its direction of travel, turning with it in ``animate``."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import pytest

from persistmon.optimize import optimize
from persistmon.plotting import (
    _agent_colour,
    _headings,
    _mission_frames,
    animate,
    plot_trajectories,
)
from persistmon.scenario import parse_scenario
from persistmon.sensing import MODELS, QUADRATIC, Linear, make_model

ALPHA = 40.0

SCENARIO = {
    "mission": {"width": 6.0, "height": 5.0, "horizon": 12.0, "time_step": 0.1},
    "uncertainty": {"growth_rate": 0.1, "reduction_rate": 3.0, "initial": 1.0},
    "targets": [{"x": 1.5, "y": 1.5}, {"x": 4.5, "y": 3.5}, {"x": 3.0, "y": 2.5}],
    "agents": [{"sensing_radius": 1.2, "trajectory": "ellipse"},
               {"sensing_radius": 1.5, "trajectory": "ellipse", "speed": 1.3}],
}


@dataclass(frozen=True)
class _StandIn(Linear):
    """A linear model that says it is a camera, for the figures only (before the camera
    model exists in this checkout)."""

    half_angle: float = ALPHA
    uses_heading: ClassVar[bool] = True


def _camera():
    if "camera" in MODELS:
        return make_model("camera", half_angle=ALPHA)
    return _StandIn()


@pytest.fixture(scope="module")
def result():
    scn = parse_scenario(SCENARIO)
    a, b = scn.agents
    scn = dataclasses.replace(scn, agents=(dataclasses.replace(a, sensing=QUADRATIC),
                                           dataclasses.replace(b, sensing=_camera())))
    return optimize(scn, "lbfgsb", iterations=2)


def _patches(ax, kind, colour):
    from matplotlib.colors import same_color

    return [p for p in ax.patches if type(p).__name__ == kind
            and same_color(p.get_edgecolor()[:3], colour)]


def _mid(wedge) -> float:
    return 0.5 * (wedge.theta1 + wedge.theta2)


def _angle_gap(a, b) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)


def test_headings_are_the_direction_of_travel():
    t = np.linspace(0.0, 2.0 * np.pi, 200)
    circle = np.c_[np.cos(t), np.sin(t)]  # counter-clockwise: heading = angle + 90
    h = _headings(circle)
    expected = np.degrees(t) + 90.0
    assert max(_angle_gap(a, b) for a, b in zip(h, expected, strict=True)) < 1.0
    # standing still keeps the last heading; before any motion, 0
    still = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [0.0, 1.0], [0.0, 1.0], [0.0, 1.0]])
    np.testing.assert_allclose(_headings(still), [0.0, 0.0, 90.0, 90.0, 90.0, 90.0])


def test_the_plan_draws_a_disc_and_a_sector(result, tmp_path, monkeypatch):
    from persistmon import plotting

    figs = []
    real = plotting.save_figure
    monkeypatch.setattr(plotting.figures, "save_figure", lambda fig, path: (figs.append(fig),
                                                                     real(fig, path))[1])
    plot_trajectories(result, tmp_path / "t.png")
    ax = figs[0].axes[0]
    discs = _patches(ax, "Circle", _agent_colour(0))
    sectors = _patches(ax, "Wedge", _agent_colour(1))
    assert discs and not _patches(ax, "Wedge", _agent_colour(0))
    assert sectors and not _patches(ax, "Circle", _agent_colour(1))
    assert {d.radius for d in discs} == {1.2}
    for w in sectors:
        assert w.r == 1.5 and w.theta2 - w.theta1 == pytest.approx(2 * ALPHA)
    # the sector at the start sits on the agent and looks the way it flies
    pos = result.positions[1]
    start = [w for w in sectors if np.allclose(w.center, pos[0])]
    assert len(start) == 1
    d = pos[1] - pos[0]
    assert _angle_gap(_mid(start[0]), np.degrees(np.arctan2(d[1], d[0]))) < 3.0
    # the sectors along the path point different ways (the ellipse turns)
    assert np.ptp([_mid(w) % 360.0 for w in sectors]) > 45.0
    labels = [t.get_text() for lg in figs[0].legends for t in lg.get_texts()]
    assert "camera sector (start)" in labels and "sensing disc (start)" in labels


def test_animate_turns_the_sector_with_the_agent(result):
    fig, steps, draw, footprints = _mission_frames(result, 8)
    disc, sector = footprints
    assert type(disc).__name__ == "Circle" and type(sector).__name__ == "Wedge"
    pos = result.positions
    seen = []
    for k in steps:
        draw(int(k))
        assert np.allclose(disc.center, pos[0, k]) and np.allclose(sector.center, pos[1, k])
        assert sector.theta2 - sector.theta1 == pytest.approx(2 * ALPHA)
        k = int(k)
        d = pos[1, min(k + 1, pos.shape[1] - 1)] - pos[1, max(k - 1, 0)]
        assert _angle_gap(_mid(sector), np.degrees(np.arctan2(d[1], d[0]))) < 3.0
        seen.append(_mid(sector) % 360.0)
    assert len(set(np.round(seen, 3))) == len(steps)  # it turned at every frame shown
    fig.canvas.draw()  # the turned patches render


def test_animate_writes_a_gif(result, tmp_path):
    path = animate(result, tmp_path / "m.gif", frames=3)
    assert path.read_bytes()[:6] in (b"GIF87a", b"GIF89a")


@pytest.mark.parametrize("draw", ["plot_flown", "plot_comparison_trajectories"])
def test_the_flown_and_comparison_plots_draw_the_start_footprint(result, tmp_path,
                                                                  monkeypatch, draw):
    from persistmon import plotting

    figs = []
    real = plotting.save_figure
    monkeypatch.setattr(plotting.figures, "save_figure", lambda fig, path: (figs.append(fig),
                                                                     real(fig, path))[1])
    arg = {"lbfgsb": result} if draw == "plot_comparison_trajectories" else result
    getattr(plotting, draw)(arg, tmp_path / "p.png")
    ax = figs[0].axes[0]
    pos = result.positions
    (disc,) = _patches(ax, "Circle", _agent_colour(0))
    (sector,) = _patches(ax, "Wedge", _agent_colour(1))
    assert np.allclose(disc.center, pos[0, 0]) and disc.radius == 1.2
    assert np.allclose(sector.center, pos[1, 0]) and sector.r == 1.5
    assert sector.theta2 - sector.theta1 == pytest.approx(2 * ALPHA)
    d = pos[1, 1] - pos[1, 0]
    assert _angle_gap(_mid(sector), np.degrees(np.arctan2(d[1], d[0]))) < 1e-6
