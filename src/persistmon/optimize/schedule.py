"""The default's schedule: race the starts (successive halving) on a coarse time grid,
polish the best on the scenario's own.

Most of the evaluations of a multi-start went to starts that end far from the best, and
most of the time to evaluations on a time grid finer than the search needs. The default
(``"default"``):

1. descends every start for :data:`FIRST_SHARE` of the iteration budget (the sensing-radius
   continuation for random starts, as before);
2. keeps the better half (feasible first, then the lower J; ties by start order) and
   descends it on for the shares of :data:`LATER_SHARES` more, halving again before each;
3. polishes the :data:`POLISHED` best on the scenario's own grid (L-BFGS-B, a third of the
   budget); J and feasibility are the fine grid's, for every start.

Rounds 1 and 2 run on a coarse grid: a step of :data:`COARSE_FRACTION` of the time an agent
flies its sensing radius (``dt = 0.05`` on the thesis missions, whose ``dt`` is 0.01; 0.1 on
search-and-rescue, whose is 0.05), used only if it is at least :data:`COARSE_MIN_RATIO`
times the scenario's. J on the coarse grid tracks J on the fine one at the same point
(thesis 5.1: 3,072.2 against 3,072.4), but it is rougher (the detections are counted in
steps five times longer), so a descent may stop in another local minimum: from thesis 5.1's
own start L-BFGS-B ends at 3,152 at ``dt = 0.05`` and 2,775 at 0.01. Over seeds the
multi-start absorbs it (5.1 seeds 0-4: median 2,769.0, worst 2,893.7, against 2,775.7 for
every seed before, the TSP patrol 2,976.4), and the time falls to a half or a third
(bench/time_to_plan.py). ``"default-fine"`` runs the same race on the scenario's grid,
without the polish.

With one start (``starts=1``) there is nothing to race: :func:`persistmon.optimize.optimize`
descends it as before, the whole budget on the scenario's grid.

A start stopped early is reported with its J on the scenario's grid where it stopped. Every
round runs its starts in start order on the executor, and each start's result depends only
on its own inputs, so the result is the same for any number of workers.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import numpy as np

from ..costs import feasibility
from ..problem import Problem
from ..scenario import Scenario
from .base import LocalResult, is_degenerate

#: the coarse step, in units of the time an agent takes to fly its sensing radius
#: (``min_n r_n / v_n``): 0.05 s on the thesis missions (r = 1, v = 1)
COARSE_FRACTION = 0.05
#: a coarse grid is used only if its step is at least this many times the scenario's
COARSE_MIN_RATIO = 2.0
#: share of the iteration budget of the first round (every start)
FIRST_SHARE = 0.2
#: shares of the iteration budget of the later rounds, each for the better half of the
#: starts the round before kept
LATER_SHARES: tuple[float, ...] = (1.0,)
#: share of the iteration budget of the polish on the fine grid
POLISH_SHARE = 1.0 / 3.0
#: how many starts are polished on the scenario's own grid
POLISHED = 2


def coarse_scenario(scenario: Scenario) -> Scenario:
    """The scenario on the coarse time grid (the same simulated horizon ``K dt``), or the
    scenario itself if its grid is already about as coarse."""
    m = scenario.mission
    radius = np.array([a.sensing_radius for a in scenario.agents], dtype=float)
    speed = np.array([a.speed for a in scenario.agents], dtype=float)
    step = COARSE_FRACTION * float(np.min(radius / speed))
    if step < COARSE_MIN_RATIO * m.time_step:
        return scenario
    horizon = m.steps * m.time_step
    steps = max(1, int(round(horizon / step)))
    return dataclasses.replace(scenario, mission=dataclasses.replace(
        m, time_step=horizon / steps, horizon=horizon))


def _rank(runs: list[LocalResult], alive: list[int]) -> list[int]:
    """``alive`` best first: feasible before infeasible, then by J; ties keep the start
    order (a stable sort), so the ranking never depends on who computed what."""
    return sorted(alive, key=lambda i: (not runs[i].feasible, runs[i].cost))


def _chain(first: LocalResult, then: LocalResult, stage: str) -> LocalResult:
    """``then`` continued from ``first``: one history, the evaluations of both, the best
    of the two (``then``'s if it is on another grid: ``stage`` names it)."""
    offset = first.history[-1]["iteration"] + 1 if first.history else 0
    for h in then.history:
        h["iteration"] += offset
        h["stage"] = f"{stage} {h.get('stage', '')}".strip()
    then.history = first.history + then.history
    then.snapshots = first.snapshots + [(i + offset, z) for i, z in then.snapshots]
    then.evaluations += first.evaluations
    then.extra = {**first.extra, **then.extra}
    return then


def race(scenario: Scenario, starts: list[tuple[str, np.ndarray]], seeds: list[int],
         options: dict[str, Any], iterations: int, map_local: Callable[..., list[LocalResult]],
         workers: int, executor, callback, coarse: bool = False) -> list[LocalResult]:
    """Every start's :class:`LocalResult` (in start order, costs and feasibility on the
    scenario's own grid) after the schedule of the module docstring. ``map_local`` is
    :func:`persistmon.optimize._map_local`."""
    grid = coarse_scenario(scenario) if coarse else scenario
    on_coarse = grid is not scenario
    n = len(starts)
    first = max(1, int(round(FIRST_SHARE * iterations)))
    polish = max(1, int(round(POLISH_SHARE * iterations))) if on_coarse else 0

    def run(scn, method, idx, z, its):
        return map_local(scn, method, [(starts[i][0], z[i]) for i in idx], its,
                         [seeds[i] for i in idx], options, workers, executor, callback,
                         indices=idx)

    everyone = list(range(n))
    runs: list[LocalResult] = run(grid, "continuation", everyone,
                                  [z for _, z in starts], first)
    for r in runs:
        r.extra["round"] = 1
        r.extra["coarse_evaluations"] = r.evaluations if on_coarse else 0
    alive = [i for i in everyone if not is_degenerate(runs[i])]
    for k, share in enumerate(LATER_SHARES, start=2):
        its = max(0, int(round(share * iterations)))
        alive = _rank(runs, alive)[:max(1, (len(alive) + 1) // 2)]  # the better half
        if its <= 0 or not alive:
            break
        more = run(grid, "lbfgsb", alive, {i: runs[i].z for i in alive}, its)
        for i, r in zip(alive, more, strict=True):
            if is_degenerate(r):  # a continued run that became degenerate keeps the last
                continue
            r.extra["round"] = k
            r.extra["coarse_evaluations"] = (runs[i].extra["coarse_evaluations"]
                                             + (r.evaluations if on_coarse else 0))
            runs[i] = _chain(runs[i], r, "")
    alive = _rank(runs, alive)
    if on_coarse and alive:
        alive = alive[:POLISHED]
        fine = run(scenario, "lbfgsb", alive, {i: runs[i].z for i in alive}, polish)
        for i, r in zip(alive, fine, strict=True):
            if is_degenerate(r):
                continue
            r.extra["round"] = runs[i].extra["round"]
            r.extra["polished"] = True
            r.extra["coarse_evaluations"] = runs[i].extra["coarse_evaluations"]
            runs[i] = _chain(runs[i], r, "fine")
    problem = Problem(scenario) if on_coarse else None
    last = max((r.extra.get("round", 1) for r in runs), default=1)
    for r in runs:
        if r.extra.get("polished") or is_degenerate(r):
            continue
        if problem is not None:  # stopped on the coarse grid: J, feasibility on the fine one
            r.cost = problem.cost(r.z)
            r.feasible = bool(feasibility(problem, problem.positions(r.z))["feasible"])
        if r.extra["round"] < last or problem is not None:
            where = " (coarse grid)" if problem is not None else ""
            r.message = f"stopped after round {r.extra['round']}{where}; {r.message}"
    return runs
