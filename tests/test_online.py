"""Online adaptation: hidden targets and obstacles, believed growth rates, agents pinned to
where they are, closed-loop re-planning (``persistmon simulate``) and animations."""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

import persistmon as pm
from persistmon.cli import main
from persistmon.errors import ScenarioError
from persistmon.online import (
    belief_scenario,
    detections,
    edge_detections,
    full_knowledge,
    initial_belief,
    simulate,
)
from persistmon.problem import Problem
from persistmon.results import load_result
from persistmon.scenario import parse_scenario
from persistmon.trajectories import make_family
from persistmon.trajectories.pinned import PinnedStart, shifted

GIF = b"GIF8"

# a small world: the planner knows 4 targets (one with a wrong growth rate); one target and
# one obstacle are hidden next to the known targets' tour
SMALL = """\
name = "small-hidden"
[mission]
width = 6.0
height = 6.0
horizon = 24.0
time_step = 0.05

[uncertainty]
growth_rate = 0.1
reduction_rate = 3.0

[[targets]]
x = 1.5
y = 1.5
[[targets]]
x = 4.5
y = 1.5
growth_rate = 0.4
believed_growth_rate = 0.05
[[targets]]
x = 4.5
y = 4.5
[[targets]]
x = 1.5
y = 4.5
[[targets]]
x = 3.0
y = 1.0
growth_rate = 0.3
known = false

[[obstacles]]
x = 3.0
y = 5.2
radius = 0.3
known = false

[[agents]]
sensing_radius = 1.0
trajectory = "fourier"
order = 2
"""


def _parse(text: str, name: str = "small.toml"):
    return parse_scenario(tomllib.loads(text), source=name)


@pytest.fixture(scope="module")
def small():
    return _parse(SMALL)


@pytest.fixture(scope="module")
def sim(small):
    return simulate(small, iterations=15, starts=2, replan_iterations=10, explore=0.0)


# -- the scenario fields -----------------------------------------------------------------

@pytest.mark.parametrize("old, new, message", [
    ("x = 3.0\ny = 1.0\ngrowth_rate = 0.3\nknown = false",
     "x = 3.0\ny = 1.0\ngrowth_rate = 0.3\nknown = 1", "targets[4].known must be true or false"),
    ("believed_growth_rate = 0.05", "believed_growth_rate = -1.0",
     "targets[1].believed_growth_rate must be > 0"),
    ("believed_growth_rate = 0.05", "believed_growth_rate = 3.5",
     "targets[1].believed_growth_rate must be < uncertainty.reduction_rate"),
    ("radius = 0.3\nknown = false", "radius = 0.3\nknown = \"no\"",
     "obstacles[0].known must be true or false"),
    ("order = 2", "order = 2\nstart = [1.0]", "agents[0].start must be two numbers [x, y]"),
    ("order = 2", "order = 2\nstart = [7.0, 1.0]", "agents[0].start must lie in the mission"),
    ("order = 2", "order = 2\nstart = [1.0, \"a\"]", "agents[0].start must be a number"),
    ("order = 2", "order = 2\nstart_heading = 90.0", "agents[0].start_heading needs start"),
    ("order = 2", "order = 2\nstart = [1.0, 1.0]\nstart_heading = \"north\"",
     "agents[0].start_heading must be a number"),
])
def test_bad_online_fields_name_the_field(old, new, message):
    assert old in SMALL
    with pytest.raises(ScenarioError) as info:
        _parse(SMALL.replace(old, new, 1))
    text = str(info.value)
    assert text.startswith("small.toml: ") and message in text and "\n" not in text


def test_online_fields_parse(small):
    assert [t.known for t in small.targets] == [True] * 4 + [False]
    assert small.targets[1].believed_growth_rate == 0.05
    assert small.targets[1].belief_growth_rate == 0.05
    assert small.targets[0].belief_growth_rate == 0.1
    assert small.obstacles[0].known is False
    start = _parse(SMALL.replace("order = 2", "order = 2\nstart = [1.0, 2.0]"))
    assert start.agents[0].start == (1.0, 2.0)


# -- pinned starts -----------------------------------------------------------------------

@pytest.mark.parametrize("kind, options", [("fourier", {"order": 2}),
                                           ("spline", {"control_points": 6}),
                                           ("ellipse", {}), ("lissajous", {})])
def test_pinned_curve_begins_at_anchor_and_gradient_is_exact(small, kind, options):
    agent = dataclasses.replace(small.agents[0], trajectory=kind, options=options,
                                start=(2.0, 1.0))
    scn = dataclasses.replace(full_knowledge(small), agents=(agent,),
                              mission=dataclasses.replace(small.mission, horizon=6.0))
    P = Problem(scn)
    assert isinstance(P.families[0], PinnedStart)
    z = P.initial(3)
    pos = P.positions(z)
    assert np.allclose(pos[0, 0], [2.0, 1.0], atol=1e-12)
    # the translation keeps the speed: the same steps as the free curve
    free = Problem(dataclasses.replace(scn, agents=(dataclasses.replace(agent, start=None),)))
    assert np.allclose(np.diff(pos[0], axis=0), np.diff(free.positions(z)[0], axis=0),
                       atol=1e-12)
    J, g = P.cost_and_gradient(z)
    h = 1e-6
    fd = np.array([(P.cost(z + h * e) - P.cost(z - h * e)) / (2 * h) for e in np.eye(z.size)])
    assert np.linalg.norm(fd - g) <= 1e-5 * np.linalg.norm(g)


@pytest.mark.parametrize("kind, options, exact", [("fourier", {"order": 3}, True),
                                                  ("ellipse", {}, True),
                                                  ("lissajous", {"frequencies": [2, 3]}, True),
                                                  ("spline", {"control_points": 8}, False)])
def test_shifted_curve_continues_from_rho0(kind, options, exact):
    fam = make_family(kind, options)
    z = fam.default(6.0, 6.0, np.random.default_rng(1))
    rho = np.linspace(0.0, 1.0, 101)
    for rho0 in (0.25, 0.37):
        err = np.max(np.abs(fam.curve(shifted(fam, z, rho0), rho) - fam.curve(z, rho + rho0)))
        if exact:
            assert err < 1e-12
        elif rho0 == 0.25:  # a knot multiple: the spline's own control points
            assert err < 1e-12
        else:
            assert err < 0.05 * np.ptp(fam.curve(z, rho), axis=0).max()


# -- detection and belief ----------------------------------------------------------------

def test_detections_with_and_without_line_of_sight():
    pos = np.array([[[0.0, 0.0], [2.0, 0.0]]])  # one agent, two steps
    pts = np.array([[0.9, 0.0], [2.0, 0.5]])
    hit = detections(pos, pts, np.array([1.0]))
    assert hit.tolist() == [[True, False], [False, True]]
    wall = np.array([[0.5, 0.0, 0.1]])
    assert detections(pos, pts, np.array([1.0]), wall).tolist() == [[False, False],
                                                                     [False, True]]
    edge = edge_detections(pos, np.array([[3.5, 0.0, 0.6]]), np.array([1.0]))
    assert edge.tolist() == [[False], [True]]


def test_belief_scenario_is_what_the_planner_knows(small):
    belief = initial_belief(small)
    scn, index = belief_scenario(small, belief, 40, np.array([[1.0, 1.0]]))
    assert index.tolist() == [0, 1, 2, 3]
    assert [t.growth_rate for t in scn.targets] == [0.1, 0.05, 0.1, 0.1]
    # never seen: Q(0) plus the believed growth over the 40 steps flown
    assert scn.targets[1].initial == pytest.approx(1.0 + 0.05 * 40 * 0.05)
    assert scn.obstacles == ()
    assert scn.mission.steps == small.mission.steps - 40
    assert scn.agents[0].start == (1.0, 1.0)


# -- the closed loop ---------------------------------------------------------------------

def test_simulation_learns_and_replans(sim, small):
    kinds = {(d["kind"], d["index"]) for d in sim.discoveries}
    assert ("target", 4) in kinds and ("growth_rate", 1) in kinds
    assert sim.replans and all(r["seconds"] >= 0 for r in sim.replans)
    # every re-plan follows something learned (no --replan-every), at its step or later
    learned = sorted(d["step"] for d in sim.discoveries)
    assert all(any(s <= r["step"] for s in learned) for r in sim.replans)
    # the new plans start where the agent is: the flown path never jumps
    steps = np.linalg.norm(np.diff(sim.positions, axis=1), axis=-1)
    speed_dt = small.agents[0].speed * small.mission.time_step
    assert steps.max() <= speed_dt * (1 + 1e-6)
    assert sim.positions.shape == (1, small.mission.steps + 1, 2)
    # realized J is J of the flown positions in the true world
    world = Problem(full_knowledge(small))
    args, kw = world.sensing().arguments()
    from persistmon.uncertainty import cost_from_positions

    assert sim.cost == pytest.approx(cost_from_positions(sim.positions, *args, **kw), rel=1e-12)
    assert sim.feasibility["feasible"]


def test_replanning_beats_the_first_plan(sim):
    # the first plan ignores the hidden fast target and believes target 1 slow
    assert sim.cost < sim.first_plan_cost
    assert sim.full_knowledge_cost is not None and sim.full_knowledge_cost < sim.first_plan_cost
    assert sim.recovered is not None and sim.recovered > 0.5


def test_known_world_needs_no_replan(small):
    known = full_knowledge(small)
    sim = simulate(known, iterations=5, starts=1, reference=False)
    assert sim.replans == [] and sim.discoveries == []
    assert sim.cost == pytest.approx(sim.first_plan_cost, rel=1e-12)
    assert np.array_equal(sim.positions, sim.first_plan.positions)


def test_periodic_replanning(small):
    known = full_knowledge(small)
    sim = simulate(known, replan_every=6.0, iterations=5, starts=1, replan_iterations=3,
                   reference=False)
    assert [r["time"] for r in sim.replans] == pytest.approx([6.0, 12.0, 18.0])
    assert all(r["reason"] == "period" for r in sim.replans)


@pytest.mark.slow
def test_simulation_is_reproducible_across_workers(small):
    a = simulate(small, iterations=8, starts=2, replan_iterations=5, reference=False, workers=1)
    b = simulate(small, iterations=8, starts=2, replan_iterations=5, reference=False, workers=2)
    assert np.array_equal(a.positions, b.positions) and a.cost == b.cost


# -- command line, result file, animation ------------------------------------------------

@pytest.mark.slow
def test_cli_simulate_and_animate(small, tmp_path, capsys):
    scn_path = tmp_path / "small.toml"
    scn_path.write_text(SMALL, encoding="utf-8")
    out = tmp_path / "run"
    code = main(["simulate", str(scn_path), "--iterations", "5", "--starts", "1",
                 "--replan-iterations", "3", "--out", str(out), "--quiet", "--workers", "1"])
    text = capsys.readouterr().out
    assert code == 0, text
    assert "closed loop J" in text and "first plan J" in text and "full knowledge" in text
    data = json.loads((out / "result.json").read_text())
    assert data["format"] == "persistmon-result/1" and data["method"] == "simulate"
    assert data["events"]["replans"] and data["events"]["discoveries"]
    assert set(data["extra"]["references"]) == {"first_plan", "full_knowledge", "recovered"}
    assert (out / "mission.gif").read_bytes()[:4] == GIF
    assert (out / "trajectories.png").stat().st_size > 0
    # a stored result reads back, and animates again
    res = load_result(out / "result.json")
    assert res.cost == pytest.approx(data["cost"]) and res.events == data["events"]
    assert main(["animate", str(out / "result.json"), "--out", str(tmp_path / "a.gif"),
                 "--frames", "5"]) == 0
    assert (tmp_path / "a.gif").read_bytes()[:4] == GIF
    assert not [p for p in tmp_path.rglob("*.tmp*")]


def test_cli_bad_input_is_one_line(tmp_path, capsys):
    bad = tmp_path / "bad.json"
    bad.write_text("{}", encoding="utf-8")
    assert main(["animate", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("persistmon: error: ") and str(bad) in err and "\n" not in err
    assert main(["simulate", "--replan-every", "x"]) == 2
    assert "\n" not in capsys.readouterr().err.strip()
    assert main(["simulate", "--explore", "lots"]) == 2
    assert "--explore: must be a finite number >= 0 or auto" in capsys.readouterr().err
    hidden = SMALL.replace("growth_rate = 0.3\nknown = false", "growth_rate = 0.3")
    hidden = hidden.replace("[[targets]]\n", "[[targets]]\nknown = false\n")
    path = tmp_path / "none.toml"
    path.write_text(hidden, encoding="utf-8")
    assert main(["simulate", str(path), "--explore", "0", "--out", str(tmp_path / "x")]) == 2
    err = capsys.readouterr().err.strip()
    assert "knows no target" in err and "\n" not in err
    assert not (tmp_path / "x").exists()


def test_animate_an_optimize_result(tmp_path):
    scn = pm.load_scenario(Path(__file__).resolve().parents[1] / "examples"
                           / "thesis-single-agent.toml")
    scn = dataclasses.replace(scn, mission=dataclasses.replace(scn.mission, horizon=5.0))
    from persistmon.optimize import optimize
    from persistmon.plotting import animate

    res = optimize(scn, "lbfgsb", iterations=2)
    path = animate(res, tmp_path / "m.gif", frames=4)
    assert path.read_bytes()[:4] == GIF


@pytest.mark.slow
def test_heading_continues_with_an_acceleration_limit(small):
    """With max_acceleration, the step where a new plan starts turns no faster than the
    limit allows: the flown path's acceleration stays within it at every step, re-plans
    included (and the start_heading term has an exact gradient)."""
    limited = dataclasses.replace(small, agents=(dataclasses.replace(
        small.agents[0], max_acceleration=1.0),))
    sim = simulate(limited, iterations=15, starts=2, replan_iterations=15, reference=False)
    assert sim.replans
    from persistmon.costs import discrete_acceleration

    a = np.linalg.norm(discrete_acceleration(sim.positions, small.mission.time_step), axis=-1)
    at_replans = [a[0, r["step"] - 1] for r in sim.replans]
    assert max(at_replans) <= 1.0 + 1e-6, at_replans
    assert sim.feasibility["acceleration_ok"], sim.feasibility


def test_start_heading_term_gradient(small):
    from persistmon.costs import AccelerationPenalty

    agent = dataclasses.replace(small.agents[0], start=(2.0, 1.0), start_heading=90.0,
                                max_acceleration=0.5)
    scn = dataclasses.replace(full_knowledge(small), agents=(agent,),
                              mission=dataclasses.replace(small.mission, horizon=4.0))
    P = Problem(scn)
    z = P.initial(2)
    term = AccelerationPenalty()

    def value(z):
        return term.evaluate(P, P.positions(z), False)[0]

    motions = P.fly(z)
    pos = np.stack([m.position for m in motions])
    v, G = term.evaluate(P, pos, True)
    # heading 90 degrees (north) against a curve that starts elsewhere: the first step counts
    free = dataclasses.replace(agent, start_heading=None)
    assert v > term.evaluate(Problem(dataclasses.replace(scn, agents=(free,))), pos, False)[0]
    g = P.pullback(motions, G)
    h = 1e-6
    fd = np.array([(value(z + h * e) - value(z - h * e)) / (2 * h) for e in np.eye(z.size)])
    assert np.linalg.norm(fd - g) <= 1e-5 * np.linalg.norm(g)


@pytest.mark.parametrize("motion", [
    {"kind": "linear", "velocity": (0.7, -1.3)},
    {"kind": "circle", "center": (3.0, 3.0), "period": -7.0},
])
def test_advanced_target_continues_its_motion(motion):
    from persistmon.scenario import Target, TargetMotion

    m = TargetMotion(**motion)
    target = Target(x=2.0, y=3.5, growth_rate=0.1, initial=1.0, motion=m)
    times = np.linspace(0.0, 40.0, 801)
    for t0 in (3.3, 17.77):
        later = target.advanced(t0, 6.0, 5.0)
        got = later.motion.positions(later.x, later.y, times, 6.0, 5.0)
        assert np.allclose(got, m.positions(2.0, 3.5, times + t0, 6.0, 5.0), atol=1e-12)


@pytest.mark.slow
def test_simulation_with_a_hidden_moving_target(small):
    from persistmon.scenario import TargetMotion

    mover = dataclasses.replace(small.targets[4], motion=TargetMotion("circle", center=(3.0, 3.0),
                                                                      period=12.0))
    scn = dataclasses.replace(small, targets=small.targets[:4] + (mover,))
    sim = simulate(scn, iterations=10, starts=1, replan_iterations=5, reference=False)
    found = [d for d in sim.discoveries if d["kind"] == "target"]
    assert found, sim.discoveries
    # it was found where it was then, within sensing range of the agent
    k = found[0]["step"]
    where = scn.target_positions_at([k * scn.mission.time_step])[0, 4]
    assert np.linalg.norm(sim.positions[0, k] - where) < scn.agents[0].sensing_radius
    # the re-plan after it knows where the target is now
    world = Problem(full_knowledge(scn))
    args, kw = world.sensing().arguments()
    from persistmon.uncertainty import cost_from_positions

    assert sim.cost == pytest.approx(cost_from_positions(sim.positions, *args, **kw), rel=1e-12)


def test_animation_of_moving_targets(tmp_path):
    scn = pm.load_scenario(Path(__file__).resolve().parents[1] / "examples"
                           / "moving-targets.toml")
    scn = dataclasses.replace(scn, mission=dataclasses.replace(scn.mission, horizon=5.0))
    from persistmon.compare import baseline
    from persistmon.plotting import animate, plot_flown

    res = baseline(scn, "tsp")
    assert animate(res, tmp_path / "m.gif", frames=3).read_bytes()[:4] == GIF
    assert plot_flown(res, tmp_path / "f.png").stat().st_size > 0


def test_default_method_with_pinned_starts(small):
    """Tour starts fit the wrapped family, and the pinned curve begins at the start."""
    from persistmon.optimize import optimize

    agent = dataclasses.replace(small.agents[0], start=(0.5, 0.5))
    scn = dataclasses.replace(full_knowledge(small), agents=(agent,))
    res = optimize(scn, starts=3, iterations=5)
    assert np.allclose(res.positions[0, 0], [0.5, 0.5], atol=1e-12)
    assert any(s["label"] == "partitioned" for s in res.starts)


@pytest.mark.slow
def test_exploration_finds_what_the_plan_would_miss():
    """A hidden target far from every known one: without exploration no plan goes near it;
    with unexplored cells in the belief the agent finds it (whether that pays depends on
    the horizon and the rate: bench/online.py measures it)."""
    text = SMALL.replace("x = 3.0\ny = 1.0\ngrowth_rate = 0.3\nknown = false",
                         "x = 5.6\ny = 3.0\ngrowth_rate = 0.3\nknown = false")
    text = text.replace("[[targets]]\nx = 4.5\ny = 1.5", "[[targets]]\nx = 3.0\ny = 1.5")
    text = text.replace("[[targets]]\nx = 4.5\ny = 4.5", "[[targets]]\nx = 3.0\ny = 4.5")
    text = text.replace("horizon = 24.0\ntime_step = 0.05", "horizon = 80.0\ntime_step = 0.1")
    scn = _parse(text)
    from persistmon.online import exploration_cells, exploration_rate

    assert exploration_rate(scn) == pytest.approx(np.mean([0.1, 0.05, 0.1, 0.1]))
    assert exploration_rate(full_knowledge(scn)) == 0.0
    cells = exploration_cells(scn)
    assert len(cells) == 36 and cells.min() > 0 and cells.max() < 6
    kw = dict(iterations=15, starts=2, replan_iterations=10, reference=False, replan_every=10.0)
    blind = simulate(scn, explore=0.0, **kw)
    seeing = simulate(scn, explore="auto", **kw)
    found = [{d["index"] for d in s.discoveries if d["kind"] == "target"}
             for s in (blind, seeing)]
    assert 4 not in found[0] and 4 in found[1]
    assert blind.explore == 0.0 and seeing.explore == pytest.approx(0.0875)
    # the unexplored cells are the planner's alone: J is of the true world
    world = Problem(full_knowledge(scn))
    args, kw2 = world.sensing().arguments()
    from persistmon.uncertainty import cost_from_positions

    assert seeing.cost == pytest.approx(cost_from_positions(seeing.positions, *args, **kw2),
                                        rel=1e-12)


@pytest.mark.slow
def test_review_fixes(tmp_path, capsys):
    """Phases of shifted ellipses stay in bounds; bad --replan-every is one line; a simulate
    result's parameters are not a whole-mission plan; a changed scenario is refused."""
    fam = make_family("ellipse", {})
    z = fam.default(6.0, 6.0, np.random.default_rng(0))
    zs = shifted(fam, z, 3.4)
    lo, hi = fam.bounds(6.0, 6.0)
    assert lo[5] <= zs[5] <= hi[5]
    rho = np.linspace(0, 1, 50)
    assert np.allclose(fam.curve(zs, rho), fam.curve(z, rho + 3.4), atol=1e-9)
    for bad in ("0", "-1", "nan"):
        assert main(["simulate", "--replan-every", bad]) == 2
        err = capsys.readouterr().err.strip()
        assert "--replan-every" in err and "\n" not in err
    scn_path = tmp_path / "small.toml"
    scn_path.write_text(SMALL, encoding="utf-8")
    out = tmp_path / "run"
    assert main(["simulate", str(scn_path), "--iterations", "2", "--starts", "1",
                 "--replan-iterations", "1", "--no-reference", "--no-animation", "--quiet",
                 "--workers", "1", "--out", str(out)]) == 0
    capsys.readouterr()
    assert main(["evaluate", str(scn_path), "--params", str(out / "result.json")]) == 2
    assert "last re-plan" in capsys.readouterr().err
    # the run folder holds the scenario it used: an edited source file does not matter, an
    # edited copy is refused
    scn_path.write_text(SMALL.replace("horizon = 24.0", "horizon = 24.0 "), encoding="utf-8")
    assert main(["animate", str(out / "result.json"), "--frames", "2"]) == 0
    copy = out / "result.scenario.toml"
    copy.write_text(copy.read_text(encoding="utf-8") + "\n", encoding="utf-8")
    capsys.readouterr()
    assert main(["animate", str(out / "result.json")]) == 2
    assert "changed since" in capsys.readouterr().err
