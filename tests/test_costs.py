"""Every cost term: value and exact gradient against central differences; feasibility."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import persistmon as pm
from persistmon.costs import (
    Coverage,
    MissionBoundary,
    NearestPoint,
    Objective,
    ObstacleAvoidance,
    ObstaclePenalty,
    SeparationPenalty,
    feasibility,
)
from persistmon.problem import Problem


def _scenario(obstacles=(), line_of_sight=False, min_separation=0.0, horizon=12.0, agents=2):
    scn = pm.load_scenario("examples/thesis-multi-agent.toml")
    mission = dataclasses.replace(scn.mission, horizon=horizon, min_separation=min_separation)
    return dataclasses.replace(scn, mission=mission, agents=scn.agents[:agents],
                               obstacles=tuple(pm.Obstacle(*o) for o in obstacles),
                               line_of_sight=line_of_sight)


def _check_gradient(obj: Objective, z: np.ndarray, rng, directions=6, h=1e-6, tol=1e-5):
    _, g = obj.value_and_gradient(z)
    ok = 0
    for _ in range(directions):
        d = rng.normal(size=z.shape)
        d /= np.linalg.norm(d)
        fd = (obj.evaluate(z + h * d, False).value - obj.evaluate(z - h * d, False).value) / (2 * h)
        an = g @ d
        ok += abs(fd - an) <= tol * max(abs(fd), abs(an), 1e-8 * np.linalg.norm(g) + 1e-12)
    return ok


TERMS = {
    "boundary": lambda p: MissionBoundary(margin=1.2),  # margin inside: the term is active
    "nearest-point": lambda p: NearestPoint(),
    "nearest-point-worst": lambda p: NearestPoint("worst"),
    "obstacle-avoidance": lambda p: ObstacleAvoidance(),
    "obstacle-penalty": lambda p: ObstaclePenalty(margin=0.6),
    "separation": lambda p: SeparationPenalty(distance=3.0),
}


@pytest.mark.parametrize("name", sorted(TERMS))
def test_term_gradient_matches_central_differences(name):
    scn = _scenario(obstacles=[(3.0, 3.0, 0.8), (1.5, 4.5, 0.5)])
    prob = Problem(scn)
    rng = np.random.default_rng(7)
    z = prob.initial(3)
    term = TERMS[name](prob)
    obj = Objective(prob, [(1.0, term)])
    value = obj.evaluate(z, False).value
    assert value > 0, "the term must be active at the test point"
    assert _check_gradient(obj, z, rng) >= 5


def test_line_of_sight_gradient_and_blocking():
    obstacles = [(3.0, 3.0, 0.8), (1.5, 4.5, 0.5)]
    rng = np.random.default_rng(3)
    scn = _scenario(obstacles=obstacles, line_of_sight=True)
    prob = Problem(scn)
    z = prob.initial(1)
    obj = Objective(prob, [(1.0, Coverage())])
    assert _check_gradient(obj, z, rng) >= 5
    # sensing through the obstacle is blocked: J is higher than without line of sight
    open_J = Problem(_scenario(obstacles=obstacles)).cost(z)
    assert prob.cost(z) > open_J


def test_line_of_sight_hides_a_target_behind_a_disc():
    # one target at (5, 3); the agent circles at x <= 4.2 around (3, 3); a disc at (4.6, 3)
    # sits between the target and every point of the circle near it
    targets = (pm.Target(5.0, 3.0, 0.1, 1.0),)
    agent = pm.Agent(1.0, 1.0, "ellipse")
    base = pm.Scenario(pm.Mission(6, 6, 20.0, 0.01), targets, (agent,), 3.0,
                       obstacles=(pm.Obstacle(4.55, 3.0, 0.3),))
    x = np.array([3.0, 3.0, 1.2, 1.2, 0.0, 0.0])
    seen = pm.cost(base, x)
    hidden = pm.cost(dataclasses.replace(base, line_of_sight=True), x)
    T, A, Q0 = 20.0, 0.1, 1.0
    assert hidden == pytest.approx(T * Q0 + A * T * T / 2, rel=1e-9)  # never detected
    assert seen < hidden


def test_feasibility_reports_each_violation():
    scn = _scenario(obstacles=[(3.0, 3.0, 5.0)], min_separation=5.0)
    prob = Problem(scn)
    pos = prob.positions(prob.initial(0))
    f = feasibility(prob, pos)
    assert not f["feasible"]
    assert f["min_obstacle_clearance"] < 0
    assert set(f["violated"]) == {"obstacles", "separation"}
    outside = pos + 100.0
    assert "mission" in feasibility(prob, outside)["violated"]


def test_obstacle_on_the_optimal_path_is_avoided():
    """Optimize without the obstacle, put a disc on that path, optimize again: the plan
    never enters it, and its J is the same function as the obstacle-free one's.

    (Not asserted: that the blocked J is above the free J. Both are local searches with a
    25-iteration budget, and here the blocked one ends lower.)"""
    from persistmon.optimize import optimize

    free = _scenario(horizon=20.0)
    res_free = optimize(free, "lbfgsb", iterations=25, seed=0)
    k = res_free.positions.shape[1] // 3
    cx, cy = res_free.positions[0, k]
    blocked = dataclasses.replace(free, obstacles=(pm.Obstacle(float(cx), float(cy), 0.35),))
    prob = Problem(blocked)
    assert feasibility(prob, res_free.positions)["min_obstacle_clearance"] < 0
    res = optimize(blocked, "lbfgsb", iterations=25, seed=0)
    f = res.feasibility
    assert f["feasible"] and f["min_obstacle_clearance"] >= 0
    # the reported cost is J alone (no obstacle penalty in it), so the two are comparable side
    # by side: the blocked plan's J is the free scenario's J of the same parameters
    assert res.cost == pytest.approx(pm.cost(free, res.parameters), rel=1e-12)
    assert res_free.cost == pytest.approx(pm.cost(blocked, res_free.parameters), rel=1e-12)


def test_separation_is_kept():
    from persistmon.optimize import optimize

    scn = _scenario(horizon=15.0, min_separation=1.5)
    res = optimize(scn, "lbfgsb", iterations=20, seed=0)
    assert res.feasible
    assert res.feasibility["min_agent_separation"] >= 1.5


def test_infeasible_scenario_fails_plainly(tmp_path):
    """A disc covering the whole mission cannot be avoided: a plain failure, not a bad plan."""
    from persistmon.cli import main

    text = open("examples/thesis-single-agent.toml").read()
    text += "\n[[obstacles]]\nx = 3.0\ny = 3.0\nradius = 5.0\n"
    path = tmp_path / "blocked.toml"
    path.write_text(text)
    out = tmp_path / "run"
    code = main(["optimize", str(path), "--method", "lbfgsb", "--iterations", "3", "--quiet",
                 "--out", str(out)])
    assert code != 0
    import json

    data = json.loads((out / "result.json").read_text())
    assert data["feasibility"]["feasible"] is False
    assert "obstacles" in data["feasibility"]["violated"]


def test_nearest_point_cost_optimizes(tmp_path):
    from persistmon.optimize import optimize

    scn = _scenario(horizon=15.0)
    res = optimize(scn, "lbfgsb", iterations=15, seed=0, cost="nearest-point")
    hist = [h["objective"] for h in res.history]
    assert min(hist) < hist[0]
    assert res.extra["cost_function"] == "nearest-point"


def test_thesis_obstacle_term_in_a_weighted_objective():
    """options["obstacle_weight"] adds the thesis' J_obs to the objective of L-BFGS-B/Armijo:
    with it the plan keeps more clearance from the disc than without."""
    from persistmon.optimize import optimize

    scn = _scenario(horizon=20.0, obstacles=[(3.0, 3.0, 0.5)])
    plain = optimize(scn, "lbfgsb", iterations=15, seed=0)
    weighted = optimize(scn, "lbfgsb", iterations=15, seed=0, options={"obstacle_weight": 0.5})
    assert weighted.feasible and plain.feasible
    assert weighted.history[0]["objective"] > plain.history[0]["objective"]
    assert (weighted.feasibility["min_obstacle_clearance"]
            >= plain.feasibility["min_obstacle_clearance"])
