"""Optimizers, registered by name, and :func:`optimize`, the main entry point.

Every registered method is a local search ``f(context, z0) -> LocalResult``; :func:`optimize`
runs it from one or several starts (in parallel over any ``concurrent.futures.Executor``) and
keeps the best. ``"default"`` is the method that needs no tuning: starts from target tours
and seeded random starts, each descended by L-BFGS-B with a sensing-radius continuation.
``"stochastic-comparison"`` is the thesis' chapter 4 global search.

Every method declares the options it accepts with their defaults where it is registered
(:func:`register`; :func:`method_options` lists them), and :func:`optimize` rejects any other
option with a ``ValueError`` that lists the known ones. The cost comes from the registry
:data:`COSTS` (:func:`register_cost`), by name, as the methods do. Every L-BFGS-B run goes
through one driver, :func:`persistmon.optimize.lbfgs.run_lbfgsb`, whatever gives the
gradient.
"""

from __future__ import annotations

import multiprocessing
import sys
import time
import warnings
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor
from typing import Any

import numpy as np

from .. import parallel
from ..costs import COSTS, CostSpec, cost_names, feasibility, register_cost
from ..problem import Problem
from ..results import Result
from ..scenario import Scenario
from . import alternatives, continuation, descent, lbfgs  # noqa: F401  (register the methods)
from .base import (
    COMMON_OPTIONS,
    DESCRIPTIONS,
    OPTIMIZERS,
    OPTIONS,
    Context,
    LocalResult,
    Progress,
    check_options,
    count_iterations,
    register,
)
from .stochastic import stochastic_comparison

#: methods that :func:`optimize` accepts besides the local ones
GLOBAL_METHODS = {
    "default": "multi-start from target tours and random starts, L-BFGS-B with a "
               "sensing-radius continuation (no step size, no hand-picked start)",
    "stochastic-comparison": "thesis chapter 4: local descents from two seeded sample sets, "
                             "incumbent replaced with probability P[J(candidate) < J(incumbent)]",
}

#: the global methods' own options (besides their local method's): the stochastic
#: comparison's noisy comparisons (see :mod:`persistmon.optimize.stochastic`)
GLOBAL_OPTIONS = {
    "default": {},
    "stochastic-comparison": {"repeats": 0, "noise": 0.0},
}

#: (local method, starts, iterations, tour starts) when the user gives none
_DEFAULTS = {
    "default": ("continuation", 8, 150, True),
    "stochastic-comparison": ("lbfgsb", 8, 60, False),
}


def method_names() -> list[str]:
    """Every name :func:`optimize` accepts."""
    return list(GLOBAL_METHODS) + list(OPTIMIZERS)


def describe(name: str) -> str:
    return GLOBAL_METHODS.get(name) or DESCRIPTIONS[name]


def method_options(method: str) -> dict[str, Any]:
    """The options ``method`` accepts and their defaults (``None``: chosen at run time),
    :data:`~persistmon.optimize.base.COMMON_OPTIONS` included, the cost's options not."""
    if method in GLOBAL_METHODS:
        own = {**OPTIONS[_DEFAULTS[method][0]], **GLOBAL_OPTIONS[method]}
    else:
        own = dict(OPTIONS[method])
    return {**COMMON_OPTIONS, **own}


def _start_seeds(seed: int, count: int) -> list[int]:
    ss = np.random.SeedSequence(seed)
    return [int(s.generate_state(1)[0]) for s in ss.spawn(count)]


def make_starts(problem: Problem, count: int, seed: int = 0, tours: bool = True
                ) -> list[tuple[str, np.ndarray]]:
    """``count`` labelled starting points (internal coordinates): the scenario's own
    ``initial`` values if it gives them, tours through the targets (``tours``), then seeded
    random starts. The first start for ``count == 1`` is ``problem.initial(seed)``."""
    out: list[tuple[str, np.ndarray]] = []
    if count <= 1 and not tours:
        given = all(a.initial for a in problem.scenario.agents)
        return [("scenario initial" if given else f"random (seed {seed})", problem.initial(seed))]
    if all(a.initial for a in problem.scenario.agents):
        out.append(("scenario initial", problem.initial(seed)))
    if tours:
        from ..starts import tour_starts

        out.extend(tour_starts(problem, seed=seed))
    seeds = _start_seeds(seed, max(count, 1))
    i = 0
    while len(out) < count:
        out.append((f"random (seed {seeds[i]})", problem.initial(seeds[i], use_scenario=False)))
        i += 1
    return out[:max(count, 1)]


#: how many times the penalty weights grow tenfold when a run ends infeasible
PENALTY_ROUNDS = 4


def _run_local(scenario: Scenario, method: str, z0: np.ndarray, iterations: int, seed: int,
               options: dict[str, Any], index: int, label: str,
               callback: Callable[[Progress], None] | None = None) -> LocalResult:
    """One local search; a top-level function so worker processes can run it.

    A run that ends with no feasible iterate (outside the mission, in an obstacle, agents too
    close) is resumed from where it stopped with penalty weights ten times larger, up to
    :data:`PENALTY_ROUNDS` times: a penalty alone guarantees nothing, the final check does.
    """
    problem = Problem(scenario)
    options = dict(options)
    best: LocalResult | None = None
    history: list[dict[str, Any]] = []
    snapshots: list[tuple[int, np.ndarray]] = []
    evaluations = 0
    z = np.asarray(z0, dtype=float)
    for _ in range(PENALTY_ROUNDS + 1):
        ctx = Context(problem, iterations=iterations, seed=seed, callback=callback,
                      options=options, start=index)
        run = OPTIMIZERS[method](ctx, z)
        offset = history[-1]["iteration"] + 1 if history else 0
        for h in run.history:
            h["iteration"] += offset
        history += run.history
        snapshots += [(i + offset, s) for i, s in run.snapshots]
        evaluations += run.evaluations
        if run.feasible and (best is None or not best.feasible or run.cost < best.cost):
            best = run
        elif best is None:
            best = run
        # a run whose search ended outside the feasible set (its best feasible point may be
        # only the start) resumes from where it ended with penalties ten times larger
        ended_feasible = bool(run.history[-1].get("feasible", True)) if run.history else True
        if ended_feasible:
            break
        options["penalty_scale"] = float(options.get("penalty_scale", 1.0)) * 10.0
        z = run.z_last
        best.message += f"; ended infeasible, penalties x{options['penalty_scale']:g}"
    res = best
    res.history, res.snapshots, res.evaluations = history, snapshots, evaluations
    res.label = label
    return res


def _start_options(method: str, label: str, options: dict[str, Any]) -> dict[str, Any]:
    """A start that already follows the targets (a tour, or the scenario's own) needs no
    widened sensing: the continuation would only pull it off its targets first."""
    if method == "continuation" and "stages" not in options and not label.startswith("random"):
        return {**options, "stages": ((1.0, 1.0),)}
    return options


def _run_local_alone(*job) -> LocalResult:
    """:func:`_run_local` on one thread: the workers already fill the cores (the result is
    the same for any number of threads)."""
    with parallel.limited(1):
        return _run_local(*job)


def _map_local(scenario, method, starts, iterations, seeds, options, workers, executor,
               callback) -> list[LocalResult]:
    """Run every start; in order, whatever executes them, so the result never depends on
    the number of workers."""
    jobs = [(scenario, method, z0, iterations, s, _start_options(method, label, options), i, label)
            for i, ((label, z0), s) in enumerate(zip(starts, seeds, strict=True))]
    if executor is None and workers <= 1:
        return [_run_local(*job, callback=callback) for job in jobs]
    own = executor is None
    if own:
        # JAX's runtime is multithreaded and must not be forked; start fresh workers then
        ctx = multiprocessing.get_context("forkserver") if "jax" in sys.modules else None
        pool: Executor = ProcessPoolExecutor(max_workers=workers, mp_context=ctx)
    else:
        pool = executor
    try:
        futures = [pool.submit(_run_local_alone, *job) for job in jobs]
        results = []
        for i, fut in enumerate(futures):
            res = fut.result()
            results.append(res)
            if callback is not None and res.history:
                h = res.history[-1]
                callback(Progress(i, h["iteration"], res.cost, h["gradient_norm"], h["step"],
                                  "done"))
        return results
    finally:
        if own:
            pool.shutdown()


def optimize(scenario: Scenario, method: str = "default", *, iterations: int | None = None,
             starts: int | None = None, seed: int = 0, workers: int = 1,
             executor: Executor | None = None, callback: Callable[[Progress], None] | None = None,
             options: dict[str, Any] | None = None, cost: str = "uncertainty") -> Result:
    """Optimize the scenario's trajectories.

    Args:
        method: a name from :func:`method_names` (``"default"`` needs no tuning).
        iterations: iterations per local search (method-dependent default).
        starts: number of starting points (default: 8 for ``default``, else 1).
        seed: every random choice derives from it; same seed, same result.
        workers: worker processes for the starts (ignored when ``executor`` is given).
        executor: any ``concurrent.futures.Executor`` (e.g. ``dask.distributed``'s
            ``Client.get_executor()``) to run the starts on.
        callback: called with a :class:`Progress` after every iteration (in-process runs)
            or every finished start (parallel runs).
        options: the method's options (:func:`method_options` lists them with their
            defaults, e.g. ``eta``, ``epsilon``, ``stages``, ``repeats``, ``noise``), and the
            cost's (``aggregate`` for ``nearest-point``). An unknown option is a
            ``ValueError`` that lists the known ones.
        cost: a name from :func:`persistmon.costs.cost_names`: ``"uncertainty"`` (J,
            eq. 3.10, the default) or ``"nearest-point"`` (eq. 3.47-3.52; option
            ``aggregate="worst"``). The reported ``cost`` is always J; the optimized
            objective is in ``history``. ``"point-to-point"`` is a deprecated alias of
            ``method="point-to-point"`` (section 5.2's update rule, which descends J): it
            warns (``FutureWarning``) and runs that method on J.
    """
    if method not in method_names():
        raise ValueError(f"unknown method {method!r}; choose one of: {', '.join(method_names())}")
    spec = COSTS.get(cost)
    if spec is None:
        raise ValueError(f"unknown cost {cost!r}; choose one of: {', '.join(cost_names())}")
    if spec.alias_of_method is not None:
        alias = spec.alias_of_method
        if method not in ("default", alias):
            raise ValueError(f"cost {cost!r} is not a cost but the update rule of method "
                             f"{alias!r}: use method={alias!r} (--method {alias}) with cost "
                             "'uncertainty'")
        warnings.warn(f"cost {cost!r} is a deprecated alias of method {alias!r} (an update "
                      f"rule, not a cost): use method={alias!r} (--method {alias}); it "
                      "descends J", FutureWarning, stacklevel=2)
        method, cost = alias, "uncertainty"
    t0 = time.perf_counter()
    options = dict(options or {})
    check_options(method, options, cost, accepted=method_options(method))
    if cost != "uncertainty":
        options["cost"] = cost
    problem = Problem(scenario)
    local, n_starts, n_iter, tours = _DEFAULTS.get(method, (method, 1, 100, False))
    n_starts = int(starts) if starts is not None else n_starts
    n_iter = int(iterations) if iterations is not None else n_iter
    if n_starts < 1:
        raise ValueError(f"starts must be >= 1 (got {n_starts})")
    if n_iter < 0:
        raise ValueError(f"iterations must be >= 0 (got {n_iter})")
    log: list[dict[str, Any]] = []
    if method == "stochastic-comparison":
        # sample set psi_y gives the incumbent, psi_z the candidates (thesis chapter 4)
        start_list = make_starts(problem, n_starts + 1, seed, tours=False)
        seeds = _start_seeds(seed + 1, len(start_list))
        runs = _map_local(scenario, local, start_list, n_iter, seeds, options, workers, executor,
                          callback)
        rng = np.random.default_rng(seed)
        own = {**GLOBAL_OPTIONS[method], **options}
        best, log = stochastic_comparison(problem, runs[0], runs[1:], rng,
                                          repeats=int(own["repeats"]), noise=float(own["noise"]))
    else:
        start_list = make_starts(problem, n_starts, seed, tours=tours)
        seeds = _start_seeds(seed + 1, len(start_list))
        runs = _map_local(scenario, local, start_list, n_iter, seeds, options, workers, executor,
                          callback)
        feasible = [r for r in runs if r.feasible] or runs
        best = min(feasible, key=lambda r: r.cost)  # min keeps the first of equals
    index = next(i for i, r in enumerate(runs) if r is best)
    z0 = start_list[index][1]
    positions = problem.positions(best.z)
    return Result(
        scenario=scenario, method=method, seed=seed, cost=problem.cost(best.z),
        initial_cost=problem.cost(z0),
        parameters=problem.to_public(best.z), parameter_names=problem.public_names,
        initial_parameters=problem.to_public(z0), history=best.history, positions=positions,
        time_step=problem.time_step, feasibility=feasibility(problem, positions),
        seconds=time.perf_counter() - t0, evaluations=sum(r.evaluations for r in runs),
        snapshots=[(i, problem.to_public(z)) for i, z in best.snapshots],
        starts=[{"index": i, "label": r.label, "cost": r.cost, "feasible": r.feasible,
                 "iterations": count_iterations(r.history), "evaluations": r.evaluations,
                 "message": r.message, "ended_normally": r.ended_normally}
                for i, r in enumerate(runs)],
        message=best.message,
        extra={"local_method": local, "chosen_start": index, "cost_function": cost,
               "ended_normally": best.ended_normally, **({"comparisons": log} if log else {})},
    )


__all__ = ["COMMON_OPTIONS", "COSTS", "DESCRIPTIONS", "GLOBAL_METHODS", "GLOBAL_OPTIONS",
           "OPTIMIZERS", "OPTIONS", "Context", "CostSpec", "LocalResult", "Progress",
           "cost_names", "describe", "make_starts", "method_names", "method_options",
           "optimize", "register", "register_cost"]
