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
import signal
import sys
import threading
import time
import warnings
from collections.abc import Callable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor
from contextlib import contextmanager
from typing import Any, NamedTuple

import numpy as np

from .. import parallel
from ..costs import COSTS, CostSpec, cost_names, feasibility, register_cost
from ..errors import DegenerateTrajectoryError
from ..problem import Problem
from ..results import Result
from ..scenario import Scenario
from . import alternatives, continuation, descent, lbfgs, schedule  # noqa: F401  (register)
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
    is_degenerate,
    register,
)
from .stochastic import stochastic_comparison

#: methods that :func:`optimize` accepts besides the local ones
GLOBAL_METHODS = {
    "default": "multi-start from target tours and random starts, L-BFGS-B with a "
               "sensing-radius continuation, raced on a coarse time grid (a fifth of the "
               "budget for every start, the full budget for the better half), the best two "
               "polished on the scenario's grid (no step size, no hand-picked start)",
    "default-fine": "the default's race on the scenario's own time grid, no polish",
    "default-v1": "the default before successive halving: every start descended to the end "
                  "(kept for comparison, bench/time_to_plan.py)",
    "stochastic-comparison": "thesis chapter 4: local descents from two seeded sample sets, "
                             "incumbent replaced with probability P[J(candidate) < J(incumbent)]",
}

#: the global methods' own options (besides their local method's): the stochastic
#: comparison's noisy comparisons (see :mod:`persistmon.optimize.stochastic`)
GLOBAL_OPTIONS = {
    "default": {},
    "default-fine": {},
    "default-v1": {},
    "stochastic-comparison": {"repeats": 0, "noise": 0.0},
}

class Preset(NamedTuple):
    """What a method runs when the user gives no ``starts`` or ``iterations``."""

    #: the local method each start descends with
    local: str
    #: starting points
    starts: int
    #: iterations per local search
    iterations: int
    #: whether tours through the targets are among the starts
    tours: bool


#: the global methods' presets; a local method runs one random start for 100 iterations
PRESETS = {
    "default": Preset("continuation", 8, 150, True),
    "default-fine": Preset("continuation", 8, 150, True),
    "default-v1": Preset("continuation", 8, 150, True),
    "stochastic-comparison": Preset("lbfgsb", 8, 60, False),
}


def preset(method: str) -> Preset:
    """:data:`PRESETS`' entry of ``method``, or a local method's (one start, 100 iterations)."""
    return PRESETS.get(method, Preset(method, 1, 100, False))


def method_names() -> list[str]:
    """Every name :func:`optimize` accepts (the plug-ins' too: it loads every entry point of
    ``persistmon.methods``)."""
    return list(GLOBAL_METHODS) + list(OPTIMIZERS)


def describe(name: str) -> str:
    return GLOBAL_METHODS.get(name) or DESCRIPTIONS[name]


def method_options(method: str) -> dict[str, Any]:
    """The options ``method`` accepts and their defaults (``None``: chosen at run time),
    :data:`~persistmon.optimize.base.COMMON_OPTIONS` included, the cost's options not."""
    if method in GLOBAL_METHODS:
        own = {**OPTIONS[PRESETS[method].local], **GLOBAL_OPTIONS[method]}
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
    return _make_starts(problem, count, seed, tours)[0]


def _make_starts(problem: Problem, count: int, seed: int, tours: bool
                 ) -> tuple[list[tuple[str, np.ndarray]], list[tuple[str, str]]]:
    """:func:`make_starts`, and the ``(label, message)`` of the starts that could not be made
    (a :class:`DegenerateTrajectoryError` while fitting the tours: random starts take their
    places)."""
    out: list[tuple[str, np.ndarray]] = []
    skipped: list[tuple[str, str]] = []
    if count <= 1 and not tours:
        given = all(a.initial for a in problem.scenario.agents)
        return [("scenario initial" if given else f"random (seed {seed})",
                 problem.initial(seed))], skipped
    if all(a.initial for a in problem.scenario.agents):
        out.append(("scenario initial", problem.initial(seed)))
    if tours:
        from ..starts import tour_starts

        try:
            out.extend(tour_starts(problem, seed=seed))
        except DegenerateTrajectoryError as exc:
            skipped.append(("tour starts", str(exc)))
    seeds = _start_seeds(seed, max(count, 1))
    i = 0
    while len(out) < count:
        out.append((f"random (seed {seeds[i]})", problem.initial(seeds[i], use_scenario=False)))
        i += 1
    return out[:max(count, 1)], skipped


def _degenerate(z0: np.ndarray, label: str, exc: DegenerateTrajectoryError) -> LocalResult:
    """The stand-in result of a start skipped for a degenerate curve: never chosen, cost inf
    (``null`` in ``result.json``), its reason in the message."""
    return LocalResult(z=np.asarray(z0, dtype=float), cost=np.inf, history=[], snapshots=[],
                       evaluations=0, message=f"skipped, degenerate start: {exc}",
                       feasible=False, label=label, extra={"degenerate": True},
                       ended_normally=False)


#: how many times the penalty weights grow tenfold when a run ends infeasible
PENALTY_ROUNDS = 4


def _run_local(scenario: Scenario, method: str, z0: np.ndarray, iterations: int, seed: int,
               options: dict[str, Any], index: int, label: str,
               callback: Callable[[Progress], None] | None = None) -> LocalResult:
    """One local search; a top-level function so worker processes can run it.

    A run that ends with no feasible iterate (outside the mission, in an obstacle, agents too
    close) is resumed from where it stopped with penalty weights ten times larger, up to
    :data:`PENALTY_ROUNDS` times: a penalty alone guarantees nothing, the final check does.

    A start whose curve is degenerate (:class:`DegenerateTrajectoryError`: zero length, too
    short to fly) returns a skipped result (:func:`_degenerate`) instead of raising; a resumed
    round that becomes degenerate ends the run with the rounds before it.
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
        try:
            run = OPTIMIZERS[method](ctx, z)
        except DegenerateTrajectoryError as exc:
            if best is None:
                return _degenerate(z0, label, exc)
            best.message += f"; a resumed round was degenerate ({exc})"
            break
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


def _worker_init() -> None:
    """Set up a worker process: Ctrl-C is the parent's to handle (a process-group SIGINT
    would otherwise print a traceback from every worker), SIGTERM kills at once (the
    parent's handlers are not inherited), and the signals :func:`_signals_held` held while
    the worker was started are let through again."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})


@contextmanager
def _signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM held back (delivered at the end of the block) while worker
    processes are started, so that a forked worker never runs a moment with the parent's
    handlers: it starts with them blocked, and :func:`_worker_init` ignores SIGINT and
    unblocks them. Only in the main thread (the only one Python delivers signals to)."""
    if not hasattr(signal, "pthread_sigmask") or threading.current_thread() is not \
            threading.main_thread():
        yield
        return
    held = {signal.SIGINT, signal.SIGTERM}
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, held)
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


#: seconds a worker is given to end after SIGTERM before it is killed
_TERMINATE_GRACE = 0.5


def _quiet_manager_race() -> None:
    """A pool's manager thread that finds its workers ended sets an exception on every
    pending future, cancelled ones included, and dies printing a traceback of the
    ``InvalidStateError`` that raises (CPython gh-107219, a race fixed upstream in
    September 2023; Python 3.11.7 has it: seen once in a CI run of tests/test_signals.py).
    Ending the workers of a pool whose pending starts were cancelled is what
    :func:`_stop_pool` does on purpose, so that one exception of that one thread is dropped
    (any other goes to the hook as before)."""
    from concurrent.futures import InvalidStateError
    from concurrent.futures.process import _ExecutorManagerThread

    previous = threading.excepthook
    if getattr(previous, "quiets_manager_race", False):
        return

    def hook(args: threading.ExceptHookArgs) -> None:
        if issubclass(args.exc_type, InvalidStateError) and isinstance(
                args.thread, _ExecutorManagerThread):
            return
        previous(args)

    hook.quiets_manager_race = True  # type: ignore[attr-defined]
    threading.excepthook = hook


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Cancel the pool's pending starts and end its worker processes now (on Ctrl-C, SIGTERM
    or an error in the parent), instead of waiting for the running starts to finish."""
    if hasattr(pool, "terminate_workers"):  # Python >= 3.14
        pool.terminate_workers()
        return
    _quiet_manager_race()
    # before 3.14 the executor has no public way to end its workers; its process table is
    # read before shutdown() drops it
    processes = list((getattr(pool, "_processes", None) or {}).values())
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in processes:
        if proc.is_alive():
            proc.terminate()
    deadline = time.monotonic() + _TERMINATE_GRACE
    for proc in processes:
        proc.join(max(0.0, deadline - time.monotonic()))
        if proc.is_alive():
            proc.kill()
            proc.join()


def _map_local(scenario, method, starts, iterations, seeds, options, workers, executor,
               callback, indices=None) -> list[LocalResult]:
    """Run every start; in order, whatever executes them, so the result never depends on
    the number of workers.

    On any exception in the parent (Ctrl-C, SIGTERM turned into an exception, a start that
    raised) the pending starts are cancelled and, for the pool made here, its worker
    processes are ended before the exception goes on: nothing keeps running. ``indices``
    numbers the starts in progress reports (default 0, 1, ...)."""
    indices = list(range(len(starts))) if indices is None else list(indices)
    jobs = [(scenario, method, z0, iterations, s, _start_options(method, label, options), i, label)
            for i, (label, z0), s in zip(indices, starts, seeds, strict=True)]
    if executor is None and workers <= 1:
        return [_run_local(*job, callback=callback) for job in jobs]
    own = executor is None
    if own:
        # JAX's runtime is multithreaded and must not be forked; start fresh workers then
        ctx = multiprocessing.get_context("forkserver") if "jax" in sys.modules else None
        pool: Executor = ProcessPoolExecutor(max_workers=workers, mp_context=ctx,
                                             initializer=_worker_init)
    else:
        pool = executor
    futures: list[Future] = []
    try:
        with _signals_held():
            futures += [pool.submit(_run_local_alone, *job) for job in jobs]
        results = []
        for i, fut in enumerate(futures):
            res = fut.result()
            results.append(res)
            if callback is not None and res.history:
                h = res.history[-1]
                callback(Progress(indices[i], h["iteration"], res.cost, h["gradient_norm"],
                                  h["step"], "done"))
    except BaseException:
        # a second Ctrl-C or a SIGTERM now waits until the workers are ended
        with _signals_held():
            for fut in futures:
                fut.cancel()
            if own:
                assert isinstance(pool, ProcessPoolExecutor)
                _stop_pool(pool)
        raise
    if own:
        pool.shutdown()
    return results


def _resolve(method: str, cost: str) -> tuple[str, str]:
    """``(method, cost)`` checked against the registries, with the deprecated cost alias
    ``point-to-point`` turned into its method (a ``FutureWarning``)."""
    if method not in GLOBAL_METHODS and method not in OPTIMIZERS:  # a plug-in is found by name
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
                      "descends J", FutureWarning, stacklevel=3)
        method, cost = alias, "uncertainty"
    return method, cost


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
    method, cost = _resolve(method, cost)
    t0 = time.perf_counter()
    options = dict(options or {})
    check_options(method, options, cost, accepted=method_options(method))
    if cost != "uncertainty":
        options["cost"] = cost
    problem = Problem(scenario)
    local, n_starts, n_iter, tours = preset(method)
    n_starts = int(starts) if starts is not None else n_starts
    n_iter = int(iterations) if iterations is not None else n_iter
    if n_starts < 1:
        raise ValueError(f"starts must be >= 1 (got {n_starts})")
    if n_iter < 0:
        raise ValueError(f"iterations must be >= 0 (got {n_iter})")
    log: list[dict[str, Any]] = []
    stochastic = method == "stochastic-comparison"
    # stochastic comparison: sample set psi_y gives the incumbent, psi_z the candidates
    # (thesis chapter 4)
    with lbfgs.one_blas_thread():  # the tour fits' own L-BFGS-B runs (see lbfgs)
        start_list, not_made = _make_starts(problem, n_starts + 1 if stochastic else n_starts,
                                            seed, tours=tours and not stochastic)
    seeds = _start_seeds(seed + 1, len(start_list))
    if method in ("default", "default-fine") and len(start_list) > 1 and n_iter > 0:
        # one start, or no iterations: no race
        runs = schedule.race(scenario, start_list, seeds, options, n_iter, _map_local, workers,
                             executor, callback, coarse=method == "default")
    else:
        runs = _map_local(scenario, local, start_list, n_iter, seeds, options, workers,
                          executor, callback)
    usable = [r for r in runs if not is_degenerate(r)]
    if not usable:
        reasons = "; ".join(f"{r.label}: {r.message.removeprefix('skipped, degenerate start: ')}"
                            for r in runs)
        raise DegenerateTrajectoryError(
            f"every start of the optimization is degenerate ({reasons})")
    if stochastic:
        rng = np.random.default_rng(seed)
        own = {**GLOBAL_OPTIONS[method], **options}
        best, log = stochastic_comparison(problem, usable[0], usable[1:], rng,
                                          repeats=int(own["repeats"]), noise=float(own["noise"]))
    else:
        feasible = [r for r in usable if r.feasible] or usable
        best = min(feasible, key=lambda r: r.cost)  # min keeps the first of equals
    return _result(problem, method, seed, cost, local, start_list, runs, best, not_made, log, t0)


def _result(problem: Problem, method: str, seed: int, cost: str, local: str,
            start_list: list[tuple[str, np.ndarray]], runs: list[LocalResult],
            best: LocalResult, not_made: list[tuple[str, str]], log: list[dict[str, Any]],
            t0: float) -> Result:
    """The :class:`Result` of a run begun at ``perf_counter() == t0``: the best start's plan,
    and every start's account."""
    index = next(i for i, r in enumerate(runs) if r is best)
    z0 = start_list[index][1]
    positions = problem.positions(best.z)
    return Result(
        scenario=problem.scenario, method=method, seed=seed, cost=problem.cost(best.z),
        initial_cost=problem.cost(z0),
        parameters=problem.to_public(best.z), parameter_names=problem.public_names,
        initial_parameters=problem.to_public(z0), history=best.history, positions=positions,
        time_step=problem.time_step, feasibility=feasibility(problem, positions),
        seconds=time.perf_counter() - t0, evaluations=sum(r.evaluations for r in runs),
        snapshots=[(i, problem.to_public(z)) for i, z in best.snapshots],
        starts=[{"index": i, "label": r.label, "cost": r.cost, "feasible": r.feasible,
                 "iterations": count_iterations(r.history), "evaluations": r.evaluations,
                 "message": r.message, "ended_normally": r.ended_normally,
                 **({"skipped": True} if is_degenerate(r) else {}),
                 **{k: r.extra[k] for k in ("coarse_evaluations", "round") if k in r.extra}}
                for i, r in enumerate(runs)]
        + [{"index": None, "label": label, "cost": None, "feasible": False, "iterations": 0,
            "evaluations": 0, "message": f"skipped, could not be made: {message}",
            "ended_normally": False, "skipped": True} for label, message in not_made],
        message=best.message,
        extra={"local_method": local, "chosen_start": index, "cost_function": cost,
               "ended_normally": best.ended_normally, **({"comparisons": log} if log else {})},
    )


__all__ = ["COMMON_OPTIONS", "COSTS", "DESCRIPTIONS", "GLOBAL_METHODS", "GLOBAL_OPTIONS",
           "OPTIMIZERS", "OPTIONS", "PRESETS", "Context", "CostSpec", "LocalResult", "Progress",
           "cost_names", "describe", "make_starts", "method_names", "method_options",
           "optimize", "preset", "register", "register_cost", "Preset"]
