"""Every registered optimizer decreases J and returns a feasible plan; seeds reproduce."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

import persistmon as pm
from persistmon.costs import inside_mission
from persistmon.optimize import OPTIMIZERS, method_names, optimize
from persistmon.problem import Problem


@pytest.fixture(scope="module")
def small():
    """The thesis two-agent grid on a short horizon (fast)."""
    scn = pm.load_scenario("examples/thesis-multi-agent.toml")
    return dataclasses.replace(scn, mission=dataclasses.replace(scn.mission, horizon=20.0,
                                                                time_step=0.02))


@pytest.mark.parametrize("method", sorted(OPTIMIZERS))
def test_every_local_method_decreases_cost_and_stays_inside(small, method):
    res = optimize(small, method, iterations=8, seed=1)
    assert res.cost < res.initial_cost
    assert res.feasible
    ok, worst = inside_mission(Problem(small), res.positions)
    assert ok, worst
    # the reported cost is the cost of the returned parameters
    assert res.cost == pytest.approx(pm.cost(small, res.parameters), rel=1e-12)
    assert len(res.history) >= 2
    assert res.history[0]["cost"] == pytest.approx(res.initial_cost, rel=1e-12)


def test_method_names_cover_registry():
    names = method_names()
    assert "default" in names and "stochastic-comparison" in names
    assert set(OPTIMIZERS) <= set(names)


def test_unknown_method():
    scn = pm.load_scenario("examples/thesis-single-agent.toml")
    with pytest.raises(ValueError, match="unknown method"):
        optimize(scn, "newton-raphson-magic")


@pytest.mark.slow
def test_same_seed_same_result_any_workers(small):
    a = optimize(small, "lbfgsb", iterations=6, starts=3, seed=4, workers=1)
    b = optimize(small, "lbfgsb", iterations=6, starts=3, seed=4, workers=2)
    c = optimize(small, "lbfgsb", iterations=6, starts=3, seed=5, workers=1)
    np.testing.assert_array_equal(a.parameters, b.parameters)
    assert a.cost == b.cost
    assert [s["cost"] for s in a.starts] == [s["cost"] for s in b.starts]
    assert not np.array_equal(a.parameters, c.parameters)


@pytest.mark.slow
def test_dask_executor_gives_the_same_result(small):
    import distributed
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        a = optimize(small, "lbfgsb", iterations=5, starts=2, seed=2,
                     executor=client.get_executor())
    b = optimize(small, "lbfgsb", iterations=5, starts=2, seed=2)
    np.testing.assert_array_equal(a.parameters, b.parameters)


def test_stochastic_comparison_keeps_the_better(small):
    res = optimize(small, "stochastic-comparison", iterations=4, starts=3, seed=0)
    log = res.extra["comparisons"]
    assert len(log) == 3
    costs = [s["cost"] for s in res.starts]
    assert res.cost == pytest.approx(min(costs))  # exact J: p is 0 or 1
    for entry in log:
        assert entry["p"] in (0.0, 1.0)
        assert entry["replaced"] == (entry["candidate_cost"] < entry["incumbent_cost"])


def test_stochastic_comparison_noisy_frequency(small):
    res = optimize(small, "stochastic-comparison", iterations=3, starts=2, seed=0,
                   options={"repeats": 5, "noise": 0.3})
    for entry in res.extra["comparisons"]:
        assert 0.0 <= entry["p"] <= 1.0
        assert entry["p"] * 5 == pytest.approx(round(entry["p"] * 5))


@pytest.mark.slow
def test_continuation_helps_from_random_starts():
    """Targets far from a random start give no gradient: the continuation in the sensing
    radius reaches a lower J than plain L-BFGS-B from the same starts (median of 3)."""
    rng = np.random.default_rng(1)
    targets = tuple(pm.Target(float(x), float(y), 0.1, 1.0) for x, y in rng.uniform(1, 19, (30, 2)))
    scn = pm.Scenario(pm.Mission(20, 20, 100, 0.05), targets,
                      tuple(pm.Agent(1.0, 1.0, "fourier", {"order": 3}) for _ in range(3)), 3.0)
    plain = [optimize(scn, "lbfgsb", iterations=60, seed=s).cost for s in range(3)]
    cont = [optimize(scn, "continuation", iterations=60, seed=s).cost for s in range(3)]
    assert np.median(cont) < np.median(plain)


def test_result_json_roundtrip(small, tmp_path):
    import json

    res = optimize(small, "gd-normalized", iterations=3)
    path = res.write_json(tmp_path / "out" / "result.json")
    data = json.loads(path.read_text())
    assert data["format"] == "persistmon-result/1"
    assert data["cost"] == pytest.approx(res.cost)
    assert data["mean_uncertainty"] == pytest.approx(res.cost / small.mission.horizon)
    assert data["parameter_names"] == pm.parameter_names(small)
    pos = np.array(data["trajectory"]["positions"])
    assert pos.shape == (2, small.mission.steps + 1, 2)
    assert data["feasibility"]["inside_mission"] is True
    assert set(data["history"][0]) >= {"iteration", "cost", "gradient_norm", "step", "seconds"}
    assert not list(path.parent.glob(".*tmp"))


# -- degenerate starts (issue 12) ----------------------------------------------------------------

STRIP = """
name = "strip"
[mission]
width = 45.0
height = 1.0
horizon = 40.0
time_step = 0.1
[uncertainty]
growth_rate = 0.1
reduction_rate = 3.0
initial = 1.0
""" + "".join(f"[[targets]]\nx = {x}\ny = 0.5\n" for x in (2.0, 10.0, 20.0, 30.0, 43.0)) + (
    "[[agents]]\nsensing_radius = 1.0\nspeed = 1.0\ntrajectory = \"fourier\"\norder = 2\n" * 3)

#: one Fourier agent whose scenario `initial` has zero amplitudes: a curve of zero length
ZERO = """
name = "zero"
[mission]
width = 6.0
height = 6.0
horizon = 10.0
time_step = 0.05
[uncertainty]
growth_rate = 0.1
reduction_rate = 3.0
initial = 1.0
[[targets]]
x = 2.0
y = 2.0
[[targets]]
x = 4.0
y = 4.0
[[agents]]
sensing_radius = 1.0
speed = 1.0
trajectory = "fourier"
order = 1
initial = { ax_0 = 3.0, ay_0 = 3.0, ax_1 = 0.0, ay_1 = 0.0 }
"""


@pytest.fixture(scope="module")
def strip(tmp_path_factory):
    """A long thin strip, its targets on one line, three Fourier agents: the default's
    "partitioned (fitted to targets)" start gives an agent a zero-amplitude curve."""
    path = tmp_path_factory.mktemp("strip") / "strip.toml"
    path.write_text(STRIP)
    return pm.load_scenario(path)


def test_a_degenerate_start_is_skipped_and_reported(strip):
    import json

    res = optimize(strip, iterations=5, starts=4, workers=1)
    by_label = {s["label"]: s for s in res.starts}
    skipped = by_label["partitioned (fitted to targets)"]
    assert skipped["skipped"] is True
    assert skipped["feasible"] is False
    assert skipped["cost"] == np.inf
    assert "degenerate" in skipped["message"]
    # the best of the others
    others = [s for s in res.starts if not s.get("skipped")]
    assert others
    assert res.cost == min(s["cost"] for s in others if s["feasible"])
    assert res.starts[res.extra["chosen_start"]]["label"] != skipped["label"]
    assert np.isfinite(res.cost) and res.feasible
    # valid JSON: the skipped start's cost is null, not Infinity
    data = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    (stored,) = [s for s in data["starts"] if s["label"] == skipped["label"]]
    assert stored["cost"] is None and stored["skipped"] is True


@pytest.mark.slow
def test_a_degenerate_start_gives_the_same_result_on_workers(strip):
    a = optimize(strip, iterations=3, starts=4, workers=1)
    b = optimize(strip, iterations=3, starts=4, workers=2)
    np.testing.assert_array_equal(a.parameters, b.parameters)
    assert [s["message"] for s in a.starts] == [s["message"] for s in b.starts]


def test_a_start_that_cannot_be_made_is_skipped(strip, monkeypatch):
    import persistmon.starts

    def degenerate(*args, **kwargs):
        raise pm.DegenerateTrajectoryError("the fourier curve has zero length (got 0)")

    monkeypatch.setattr(persistmon.starts, "tour_starts", degenerate)
    res = optimize(strip, iterations=3, starts=2, workers=1)
    assert [s["label"].split(" ")[0] for s in res.starts] == ["random", "random", "tour"]
    tours = res.starts[-1]
    assert tours["skipped"] is True and tours["cost"] is None and not tours["feasible"]
    assert "zero length" in tours["message"]
    assert np.isfinite(res.cost)


def test_every_start_degenerate_is_one_clear_error(tmp_path):
    path = tmp_path / "zero.toml"
    path.write_text(ZERO)
    scn = pm.load_scenario(path)
    with pytest.raises(pm.DegenerateTrajectoryError, match="every start .* is degenerate "
                       r"\(scenario initial: the fourier curve"):
        optimize(scn, "lbfgsb", iterations=3)


def _one_line(capsys, *words):
    captured = capsys.readouterr()
    assert "Traceback" not in captured.err
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


def test_cli_degenerate_input_is_one_line_exit_2(tmp_path, capsys):
    from persistmon.cli import main

    zero = tmp_path / "zero.toml"
    zero.write_text(ZERO)
    assert main(["evaluate", str(zero)]) == 2
    _one_line(capsys, "persistmon: error: ", str(zero), "fourier curve")
    out = tmp_path / "run"
    assert main(["optimize", str(zero), "--method", "lbfgsb", "--iterations", "2", "--quiet",
                 "--out", str(out)]) == 2
    _one_line(capsys, "persistmon: error: ", str(zero), "every start")
    assert not out.exists()  # the folder made for the run is removed again
    # 1e6 steps of the thesis' Fourier agents need more panels than the cap
    text = open("examples/thesis-multi-agent.toml").read()
    text = text.replace("horizon = 100.0", "horizon = 1e5").replace("time_step = 0.01",
                                                                    "time_step = 0.1")
    long = tmp_path / "long.toml"
    long.write_text(text)
    assert main(["evaluate", str(long)]) == 2
    _one_line(capsys, "persistmon: error: ", str(long), "fourier curve")


# -- an exception in the parent ends the pool's workers at once (issue 12) ---------------------

def _sleeper(ctx, z0):
    """A local "search": start 0 ends at once (or raises, ``fail``); the others sleep, then
    leave a marker file, which they never reach if their worker is ended."""
    import os
    import time
    from pathlib import Path

    from persistmon.optimize import LocalResult

    (Path(ctx.options["pids"]) / str(os.getpid())).touch()
    if ctx.start == 0:
        if ctx.options.get("fail"):
            raise RuntimeError("start 0 failed")
    else:
        time.sleep(ctx.options["sleep"])
        (Path(ctx.options["markers"]) / str(ctx.start)).write_text("finished")
    return LocalResult(z=np.asarray(z0, dtype=float), cost=1.0, snapshots=[], evaluations=1,
                       history=[{"iteration": 0, "cost": 1.0, "gradient_norm": 0.0,
                                 "step": 0.0}])


def _running(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (Linux /proc)."""
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"


# the workers are forked so they inherit the test's registration; with JAX loaded by another
# test, Python warns that forking a multithreaded process may deadlock. The workers only
# sleep (they never touch JAX), so the warning does not apply to them.
@pytest.mark.filterwarnings(r"ignore:os\.fork\(\) was called:RuntimeWarning")
@pytest.mark.parametrize("where", ["a worker raises", "Ctrl-C in the parent"])
def test_an_exception_ends_the_pending_starts_and_their_workers(small, tmp_path, monkeypatch,
                                                                where):
    import sys

    from persistmon.optimize.base import DESCRIPTIONS, OPTIONS

    monkeypatch.setitem(OPTIMIZERS, "test-sleeper", _sleeper)
    monkeypatch.setitem(DESCRIPTIONS, "test-sleeper", "test only")
    monkeypatch.setitem(OPTIONS, "test-sleeper", {"fail": False, "sleep": 0.0, "markers": None,
                                                  "pids": None})
    # forked workers inherit the registration (with JAX loaded they would be started fresh)
    monkeypatch.delitem(sys.modules, "jax", raising=False)

    def interrupt(progress):
        raise KeyboardInterrupt

    fail = where == "a worker raises"
    markers, pids = tmp_path / "markers", tmp_path / "pids"
    markers.mkdir()
    pids.mkdir()
    with pytest.raises(RuntimeError if fail else KeyboardInterrupt):
        optimize(small, "test-sleeper", starts=5, workers=2, seed=0,
                 callback=None if fail else interrupt,
                 options={"fail": fail, "sleep": 30.0, "markers": str(markers),
                          "pids": str(pids)})
    # every worker that ran a start is gone from the system (asked of the OS: a Process object
    # whose pid another thread of the executor reaped can still say it is alive)
    workers = [int(p.name) for p in pids.iterdir()]
    assert workers
    assert [w for w in workers if _running(w)] == []
    # no sleeping start lived to its end (the old pool waited for every one of them)
    assert list(markers.iterdir()) == []


def test_the_manager_thread_race_is_quiet_and_nothing_else(monkeypatch):
    """_stop_pool's hook drops the InvalidStateError that a ProcessPoolExecutor's manager
    thread raises when it fails a cancelled future (CPython gh-107219), and passes every
    other thread exception on to the hook it found."""
    import threading
    from concurrent.futures import InvalidStateError
    from concurrent.futures.process import _ExecutorManagerThread

    from persistmon.optimize import _quiet_manager_race

    seen = []
    monkeypatch.setattr(threading, "excepthook", seen.append)
    _quiet_manager_race()
    _quiet_manager_race()  # installed once
    manager = _ExecutorManagerThread.__new__(_ExecutorManagerThread)
    other = threading.Thread()

    def args(exc, thread):
        return threading.ExceptHookArgs([type(exc), exc, None, thread])

    threading.excepthook(args(InvalidStateError("CANCELLED"), manager))
    assert seen == []
    for exc, thread in ((InvalidStateError("x"), other), (RuntimeError("boom"), manager)):
        threading.excepthook(args(exc, thread))
    assert [type(a.exc_value) for a in seen] == [InvalidStateError, RuntimeError]
