"""Agents on threads and the scratch workspace: the same numbers, and no array shared that
should not be."""

from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest

import persistmon as pm
from persistmon import Agent, Mission, Problem, Scenario, Target, parallel, workspace
from persistmon.errors import DegenerateTrajectoryError

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def mixed():
    """Four agents of four families (one pinned to a start), more agents than threads."""
    targets = tuple(Target(float(x), float(y), 0.1, 1.0) for y in range(1, 6) for x in range(1, 6))
    agents = (Agent(1.0, 1.0, "fourier", options={"order": 3}), Agent(0.8, 1.2, "ellipse"),
              Agent(1.0, 0.9, "lissajous", options={"frequencies": [3, 2]}),
              Agent(1.1, 1.0, "spline", options={"control_points": 7}, start=(1.0, 1.0)))
    return Scenario(Mission(6.0, 6.0, 20.0, 0.01), targets=targets, agents=agents,
                    reduction_rate=3.0)


@pytest.mark.parametrize("threads", [2, 3, 8])
def test_threads_give_the_same_numbers(mixed, threads):
    P = Problem(mixed)
    z = P.initial(5)
    with parallel.limited(1):
        J1, g1 = P.cost_and_gradient(z)
        c1 = P.cost(z)
        ev1 = P.evaluate(z)
    with parallel.limited(threads):
        Jn, gn = P.cost_and_gradient(z)
        cn = P.cost(z)
        evn = P.evaluate(z)
    assert J1 == Jn and c1 == cn and ev1.cost == evn.cost
    np.testing.assert_array_equal(g1, gn)
    np.testing.assert_array_equal(ev1.gradient, evn.gradient)
    np.testing.assert_array_equal(ev1.positions, evn.positions)


def test_workspace_and_fresh_arrays_agree(mixed):
    """cost_and_gradient (scratch arrays) gives evaluate's numbers (fresh arrays), call after
    call, and the motions evaluate returned stay as they were."""
    P = Problem(mixed)
    z = P.initial(1)
    ev = P.evaluate(z)
    kept = ev.positions.copy()
    rho = [m.rho.copy() for m in ev.motions]
    for seed in (1, 2, 1):
        zs = P.initial(seed)
        J, g = P.cost_and_gradient(zs)
        ref = P.evaluate(zs)
        assert J == ref.cost and P.cost(zs) == ref.cost
        np.testing.assert_array_equal(g, ref.gradient)
    np.testing.assert_array_equal(ev.positions, kept)
    for m, r in zip(ev.motions, rho, strict=True):
        np.testing.assert_array_equal(m.rho, r)


def test_workspace_reuses_and_grows():
    work = workspace.Workspace()
    a = work.take("a", (10, 2))
    a[:] = 1.0
    b = work.take("a", (4, 2))
    assert np.shares_memory(a, b) and b.flags.c_contiguous
    c = work.take("a", (100, 2))  # larger: new memory
    assert c.shape == (100, 2) and not np.shares_memory(a, c)
    assert work.take("a", 5, np.int64).dtype == np.int64  # a name per dtype
    assert work.part("x") is work.part("x") and work.part("x") is not work.part("y")
    assert work.nbytes > 0


def test_each_thread_has_its_own_workspace():
    seen = []
    t = threading.Thread(target=lambda: seen.append(workspace.local()))
    t.start()
    t.join()
    assert seen[0] is not workspace.local()


def test_run_each_keeps_order_and_raises_the_first_error():
    with parallel.limited(3):
        assert parallel.run_each(lambda a, b: a * b, [(i, i + 1) for i in range(7)]) == \
            [i * (i + 1) for i in range(7)]

        def job(i):
            if i in (2, 4):
                raise ValueError(f"job {i}")
            return i

        with pytest.raises(ValueError, match="job 2"):
            parallel.run_each(job, [(i,) for i in range(6)])


def test_a_degenerate_agent_raises_on_threads_as_serially(mixed):
    P = Problem(mixed)
    z = P.initial(0)
    z[P.slices[1]] = 0.0  # the ellipse shrinks to a point
    for n in (1, 4):
        with parallel.limited(n), pytest.raises(DegenerateTrajectoryError):
            P.cost_and_gradient(z)


def test_thread_settings(monkeypatch):
    assert pm.threads() >= 1
    with parallel.limited(2):
        assert pm.threads() == 2
    monkeypatch.setenv("PERSISTMON_THREADS", "3")
    previous = pm.set_threads(None)
    try:
        assert pm.threads() == 3
        monkeypatch.setenv("PERSISTMON_THREADS", "many")
        with pytest.raises(ValueError, match="PERSISTMON_THREADS"):
            pm.threads()
    finally:
        pm.set_threads(previous)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match="threads"):
            pm.set_threads(bad)


def test_limited_is_the_calling_threads_own():
    """A thread's ``limited(1)`` (the optimizer's workers on a thread executor) leaves the
    other threads' setting alone."""
    before = pm.threads()
    inside, release = threading.Event(), threading.Event()
    seen = []

    def worker():
        with parallel.limited(1):
            seen.append(pm.threads())
            inside.set()
            release.wait(5)

    t = threading.Thread(target=worker)
    t.start()
    inside.wait(5)
    assert pm.threads() == before  # while the other thread is limited
    release.set()
    t.join()
    assert seen == [1] and pm.threads() == before


def test_a_replaced_pool_still_takes_jobs():
    small = parallel._get_pool(1)
    parallel._get_pool(3)
    assert small.submit(lambda: 7).result() == 7


def test_families_without_a_work_argument(mixed):
    """A family of another package that overrides curve_and_tangent / tangent_on_panels
    without ``work``: the workspace path leaves it out, with the same numbers."""
    from persistmon.trajectories.ellipse import EllipseFamily

    class Old(EllipseFamily):
        def curve_and_tangent(self, z, rho):
            return self.curve(z, rho, 0), self.curve(z, rho, 1), None

        def tangent_on_panels(self, z, first, count, h, nodes):
            rho = (np.arange(first, first + count)[:, None] + nodes[None, :]) * h
            return self.curve(z, rho.ravel(), 1).reshape(count, len(nodes), 2), None

    P = Problem(mixed)
    z = P.initial(2)
    ev = P.evaluate(z)
    fams = list(P.families)
    fams[1] = Old()
    P.families = tuple(fams)
    J, g = P.cost_and_gradient(z)
    assert J == pytest.approx(ev.cost, rel=1e-12)
    np.testing.assert_allclose(g, ev.gradient, rtol=1e-9, atol=1e-9 * np.abs(g).max())


@pytest.mark.parametrize("value", ["0", "-3"])
def test_nonpositive_thread_counts_are_refused(monkeypatch, value):
    monkeypatch.setenv("PERSISTMON_THREADS", value)
    previous = pm.set_threads(None)
    try:
        with pytest.raises(ValueError, match="PERSISTMON_THREADS"):
            pm.threads()
    finally:
        pm.set_threads(previous)
