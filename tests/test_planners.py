"""The discrete grid planner (receding horizon on a grid graph) on the same J."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import persistmon as pm
from persistmon.costs import inside_mission, min_obstacle_clearance
from persistmon.planners import grid_graph, grid_plan
from persistmon.problem import Problem
from persistmon.uncertainty import cost_from_positions


def check_plan(P, positions, info):
    N = len(P.families)
    assert positions.shape == (N, P.steps + 1, 2)
    step = np.linalg.norm(np.diff(positions, axis=1), axis=-1)
    assert np.all(step <= P.speed[:, None] * P.time_step * (1 + 1e-9))
    ok, worst = inside_mission(P, positions)
    assert ok, worst
    if len(P.obstacles):
        assert min_obstacle_clearance(P, positions) >= 0.0
    args, kw = P.sensing().arguments()
    J = cost_from_positions(positions, *args, **kw)
    assert np.isfinite(J) and J == pytest.approx(info["cost"], rel=1e-12)
    assert info["feasibility"]["feasible"]
    # better than staying where it starts
    still = np.repeat(positions[:, :1], P.steps + 1, axis=1)
    assert J < cost_from_positions(still, *args, **kw)
    return J


@pytest.fixture(scope="module")
def thesis():
    return Problem(pm.load_scenario("examples/thesis-multi-agent.toml"))


def test_grid_plan_thesis_multi_agent(thesis):
    positions, info = grid_plan(thesis)
    J = check_plan(thesis, positions, info)
    assert info["spacing"] == pytest.approx(0.5)
    assert info["plan_dt"] == pytest.approx(0.5)
    assert info["decisions"] == 200
    # every plan step moves at most one edge
    moves = np.linalg.norm(np.diff(info["node_paths"], axis=1), axis=-1)
    assert np.all(moves <= info["spacing"] * (1 + 1e-12))
    # deterministic
    again, info2 = grid_plan(thesis)
    np.testing.assert_array_equal(positions, again)
    assert info2["seconds"] < 20  # compiled (the first call may include numba's compilation)
    assert J < 0.9 * float(np.sum(thesis.initial_q + thesis.growth * 100.0) * 100.0)


def test_grid_plan_obstacle_and_line_of_sight():
    scn = pm.load_scenario("examples/thesis-obstacle.toml")
    scn = dataclasses.replace(scn, line_of_sight=True,
                              mission=dataclasses.replace(scn.mission, horizon=40.0))
    P = Problem(scn)
    positions, info = grid_plan(P, horizon_steps=3, seed=2)
    check_plan(P, positions, info)


def test_grid_plan_options_and_speeds():
    """Different speeds, 8 neighbours, a spacing that does not divide the mission."""
    scn = pm.load_scenario("examples/thesis-multi-agent.toml")
    agents = (dataclasses.replace(scn.agents[0], speed=1.0),
              dataclasses.replace(scn.agents[1], speed=0.5))
    scn = dataclasses.replace(scn, agents=agents,
                              mission=dataclasses.replace(scn.mission, horizon=30.0,
                                                          time_step=0.02))
    P = Problem(scn)
    positions, info = grid_plan(P, spacing=0.7, horizon_steps=2, neighbours=8, seed=1)
    check_plan(P, positions, info)
    assert info["plan_dt"] == pytest.approx(0.7 * np.sqrt(2) / 0.5)


def test_grid_graph_avoids_obstacles():
    P = Problem(pm.load_scenario("examples/thesis-obstacle.toml"))
    nodes, nbr, (nx, ny) = grid_graph(P, 0.25, neighbours=8)
    assert (nx, ny) == (25, 25)
    (cx, cy, R), = P.obstacles
    assert np.all(np.hypot(nodes[:, 0] - cx, nodes[:, 1] - cy) >= R)
    assert len(nodes) < nx * ny
    assert np.all(nbr[:, 0] == np.arange(len(nodes)))  # stay
    for v, u in zip(*np.nonzero(nbr[:, 1:] >= 0), strict=True):
        a, b = nodes[v], nodes[nbr[v, u + 1]]
        t = np.linspace(0, 1, 50)[:, None]
        seg = a + t * (b - a)
        assert np.all(np.hypot(seg[:, 0] - cx, seg[:, 1] - cy) >= R)


def test_grid_plan_rejects_bad_options(thesis):
    with pytest.raises(ValueError, match="neighbours"):
        grid_plan(thesis, neighbours=6)
    with pytest.raises(ValueError, match="horizon_steps"):
        grid_plan(thesis, horizon_steps=0)


def test_grid_plan_keeps_agents_apart():
    scn = pm.load_scenario("examples/thesis-multi-agent.toml")
    scn = dataclasses.replace(scn, mission=dataclasses.replace(scn.mission, horizon=30.0,
                                                               min_separation=1.0))
    P = Problem(scn)
    # both agents asked to start at the same point
    positions, info = grid_plan(P, start=np.array([[3.0, 3.0], [3.0, 3.0]]))
    check_plan(P, positions, info)
    assert info["feasibility"]["min_agent_separation"] >= 1.0
