"""What every optimizer shares: the registry (with the options each method accepts), the
per-iteration trace, and the standard objective (the chosen cost plus the penalties that keep
a plan feasible)."""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from ..costs import (
    COSTS,
    AccelerationPenalty,
    Coverage,
    MissionBoundary,
    Objective,
    ObstacleAvoidance,
    ObstaclePenalty,
    SeparationPenalty,
    acceleration_limits,
    feasibility,
)
from ..plugins import GROUPS, Registry
from ..problem import Problem
from ..results import count_iterations  # noqa: F401  (re-exported for the optimizers)
from ..trajectories.base import Array

#: the acceleration penalty is zero below ``(1 - ACCELERATION_MARGIN) max_acceleration``:
#: the optimizer aims a little inside the limit, which leaves a tracking controller room
ACCELERATION_MARGIN = 0.05

#: the modules that register the built-in methods when imported (``persistmon.optimize``
#: imports them; the registry imports them too before it asks the entry points)
BUILTIN_MODULES = tuple(f"persistmon.optimize.{m}"
                        for m in ("alternatives", "continuation", "descent", "lbfgs"))


def _adopt(name: str, fn: Any) -> None:
    """Register a method found by its entry point ``name``: a function decorated with
    :func:`register` (whose module was imported before, so the decorator does not run
    again)."""
    registered = getattr(fn, "optimizer_name", None)
    if registered is None or not callable(fn):
        raise TypeError(f"expected a function decorated with persistmon.optimize.register, "
                        f"got {fn!r}")
    if registered != name:
        raise ValueError(f"it is registered as {registered!r}, not as the entry point's name "
                         f"{name!r}")
    register(name, fn.description, fn.options)(fn)


#: name -> optimizer function ``f(context, z0) -> LocalResult`` (see :func:`register`): the
#: built-ins, and the methods of the ``persistmon.methods`` entry points (looked up when a
#: name is not known yet, in any process; :mod:`persistmon.plugins`)
OPTIMIZERS: Registry[Callable[..., LocalResult]] = Registry(
    GROUPS["methods"], "method", adopt=_adopt, builtins=BUILTIN_MODULES)
#: name -> one-line description (for ``--help`` and docs); follows :data:`OPTIMIZERS`
DESCRIPTIONS: Registry[str] = Registry(GROUPS["methods"], "method", owner=OPTIMIZERS)
#: name -> the options the method accepts and their defaults (``None``: chosen at run time,
#: see the method), besides :data:`COMMON_OPTIONS`; follows :data:`OPTIMIZERS`
OPTIONS: Registry[Mapping[str, Any]] = Registry(GROUPS["methods"], "method",
                                                owner=OPTIMIZERS)

#: options every method accepts: they shape the objective all methods share
#: (:meth:`Context.objective`): the penalty weights' factor, and the weight (in units of the
#: start's J) of the thesis' obstacle term (eq. 3.53-3.56), 0 for none
COMMON_OPTIONS: Mapping[str, Any] = MappingProxyType({"penalty_scale": 1.0,
                                                      "obstacle_weight": 0.0})


def register(name: str, description: str, options: Mapping[str, Any] | None = None):
    """Register an optimizer under ``name`` (Nevergrad-style registry), with the options it
    accepts and their defaults (``None``: chosen at run time); the method reads them with
    :meth:`Context.settings`. Every method also accepts :data:`COMMON_OPTIONS`. Outside the
    package, also declare the function as an entry point of the group ``persistmon.methods``
    under ``name``, so that every process finds it (``docs/extending.md``)."""

    def deco(fn):
        OPTIMIZERS[name] = fn
        DESCRIPTIONS[name] = description
        OPTIONS[name] = MappingProxyType(dict(options or {}))
        fn.optimizer_name = name
        fn.description = description
        fn.options = OPTIONS[name]
        return fn

    return deco


def _show(value: Any) -> str:
    return "auto" if value is None else repr(value)


def check_options(method: str, options: Mapping[str, Any], cost: str = "uncertainty",
                  accepted: Mapping[str, Any] | None = None) -> None:
    """Raise ``ValueError`` naming every unknown option and listing the known ones (the
    method's, :data:`COMMON_OPTIONS` and the cost's), the way scipy's ``minimize`` reports
    unknown solver options. ``accepted``: the method's own options if it is not in
    :data:`OPTIONS` (a global method)."""
    own = OPTIONS[method] if accepted is None else accepted
    known = {**COMMON_OPTIONS, **own, **COSTS[cost].options}
    unknown = [k for k in options if k not in known]
    if unknown:
        listing = ", ".join(f"{k} (default {_show(v)})" for k, v in sorted(known.items()))
        what = "option" if len(unknown) == 1 else "options"
        hint = "; the cost is optimize()'s cost= argument" if "cost" in unknown else ""
        raise ValueError(f"unknown {what} {', '.join(map(repr, unknown))} for method "
                         f"{method!r} with cost {cost!r}; known options: {listing}{hint}")


@dataclass
class Progress:
    """One iteration, as the trace reports it to a progress callback."""

    start: int
    iteration: int
    cost: float
    gradient_norm: float
    step: float
    stage: str = ""


@dataclass(eq=False)
class LocalResult:
    """What a run of an optimizer returns (internal coordinates)."""

    z: Array
    cost: float  # the true coverage J of z
    history: list[dict[str, Any]]
    snapshots: list[tuple[int, Array]]
    evaluations: int
    message: str = ""
    feasible: bool = True
    label: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    z_last: Array | None = None  # the last iterate (where a resumed run continues)
    #: the search converged or used its budget (False: it stopped on a failure, e.g. a line
    #: search that found no decrease or a degenerate curve); ``Result.success`` reads it
    ended_normally: bool = True


class Trace:
    """Records the history of a run, keeps the best *feasible* iterate (inside the mission),
    and reports progress. ``cost`` in the history is always the true coverage J."""

    def __init__(self, problem: Problem, start: int = 0,
                 callback: Callable[[Progress], None] | None = None):
        self.problem = problem
        self.start = start
        self.callback = callback
        self.history: list[dict[str, Any]] = []
        self.snapshots: list[tuple[int, Array]] = []
        self.best_z: Array | None = None
        self.best_cost = np.inf
        self.t0 = time.perf_counter()
        self.iteration = 0

    def record(self, z: Array, cost: float, gradient_norm: float, step: float,
               positions: Array, stage: str = "", objective: float | None = None,
               start: bool = False) -> None:
        """Record one iterate; ``start``: the point a run (or a stage of one) starts from,
        not an iteration (marked ``"start": True`` in the history; see
        :func:`count_iterations`)."""
        ok = feasibility(self.problem, positions)["feasible"]
        self.history.append({
            "iteration": self.iteration, "cost": float(cost),
            "gradient_norm": float(gradient_norm), "step": float(step),
            "seconds": time.perf_counter() - self.t0, "stage": stage, "feasible": ok,
            **({"objective": float(objective)} if objective is not None else {}),
            **({"start": True} if start else {}),
        })
        self.snapshots.append((self.iteration, np.array(z, dtype=float)))
        if ok and cost < self.best_cost:
            self.best_cost = float(cost)
            self.best_z = np.array(z, dtype=float)
        if self.callback is not None:
            self.callback(Progress(self.start, self.iteration, float(cost), float(gradient_norm),
                                   float(step), stage))
        self.iteration += 1


def is_degenerate(run: LocalResult) -> bool:
    """Whether ``run`` stands in for a start skipped for a degenerate curve."""
    return bool(run.extra.get("degenerate"))


class Context:
    """A run's fixed inputs: the problem, the budget, the randomness and the reporting."""

    def __init__(self, problem: Problem, *, iterations: int = 100, seed: int = 0,
                 callback: Callable[[Progress], None] | None = None,
                 options: dict[str, Any] | None = None, start: int = 0):
        self.problem = problem
        self.iterations = int(iterations)
        self.seed = seed
        self.rng = np.random.default_rng(seed)
        self.callback = callback
        self.options = dict(options or {})
        self.start = start
        self.lower, self.upper = problem.bounds()

    @property
    def cost_name(self) -> str:
        """The cost being minimized: a name of :data:`persistmon.costs.COSTS` (``optimize``
        passes it as the internal option ``cost``; default ``uncertainty``, J)."""
        return str(self.options.get("cost", "uncertainty"))

    def settings(self, declared: Mapping[str, Any]) -> dict[str, Any]:
        """The run's options: :data:`COMMON_OPTIONS` and the method's ``declared`` defaults
        (what it was registered with) with the given options over them."""
        return {**COMMON_OPTIONS, **declared, **self.options}

    def objective(self, radius_scale: float = 1.0, boundary_weight: float | None = None,
                  z_scale: Array | None = None) -> Objective:
        """The cost (J with optionally widened sensing, or the nearest-point cost) plus the
        penalties that keep a plan feasible: mission boundary, obstacles, separation,
        acceleration. The penalty weights scale with the problem and grow with
        ``options["penalty_scale"]``."""
        p = self.problem
        w = self.boundary_weight(z_scale) if boundary_weight is None else boundary_weight
        opts = self.settings({})
        w *= float(opts["penalty_scale"])
        size = min(p.width, p.height)
        margin = 1e-3 * size
        spec = COSTS[self.cost_name]
        main = spec.term(self.options, radius_scale)
        if spec.scaled:
            # scale the cost to the size of J, so the penalties weigh the same
            ref = p.cost(z_scale) if z_scale is not None else 1.0
            value = main.evaluate(p, p.positions(z_scale), False)[0] if z_scale is not None else 1.0
            main_weight = ref / max(value, 1e-3 * len(p.targets), 1e-12)
        else:
            main_weight = 1.0
        terms = [(main_weight, main), (w, MissionBoundary(margin))]
        if len(p.obstacles):
            terms.append((w, ObstaclePenalty(margin)))
            # the thesis' obstacle term (eq. 3.53-3.56) as part of one weighted objective:
            # options["obstacle_weight"] = eta, in units of the start's cost J
            eta = float(opts["obstacle_weight"])
            if eta > 0:
                ref = p.cost(z_scale) if z_scale is not None else 1.0
                terms.append((eta * ref, ObstacleAvoidance()))
        if p.min_separation > 0:
            terms.append((w, SeparationPenalty(p.min_separation, margin)))
        if acceleration_limits(p) is not None:
            # the boundary weight prices a length excess of 1% of the mission size; the
            # acceleration term is in units of the limit: the same price for a 1% excess
            scale = (0.01 * size) ** 2 / 0.01 ** 2
            terms.append((w * scale, AccelerationPenalty(ACCELERATION_MARGIN)))
        # every optimizer uses an evaluation at once or copies what it keeps: the per-step
        # arrays come from the objective's own workspace
        return Objective(p, terms, reuse=True)

    def true_cost(self, ev, radius_scale: float = 1.0) -> float:
        """The coverage J of an evaluated point (re-evaluated when the objective is another
        cost or has widened sensing)."""
        if self.cost_name == "uncertainty" and radius_scale == 1.0:
            return ev.parts["uncertainty"]
        # a camera sees the curves' tangents, as in the objective (not the direction of travel)
        heads = (self.problem.headings(ev.motions)
                 if ev.motions and hasattr(self.problem, "headings") else None)
        return Coverage().evaluate(self.problem, ev.positions, False, headings=heads)[0]

    def boundary_weight(self, z: Array | None = None) -> float:
        """Penalty weight scaled to the problem: a path 1% of the mission size outside over
        the whole horizon costs about as much as the uncertainty cost of the start."""
        p = self.problem
        J0 = p.cost(z) if z is not None else float(np.sum(p.initial_q + p.growth * p.times[-1])
                                                    * p.times[-1])
        size = min(p.width, p.height)
        horizon = p.times[-1]
        return float(J0 / (len(p.families) * horizon * (0.01 * size) ** 2))

    def trace(self) -> Trace:
        return Trace(self.problem, self.start, self.callback)

    def project(self, z: Array) -> Array:
        return np.clip(z, self.lower, self.upper)


def finish(ctx: Context, trace: Trace, z_last: Array, evaluations: int, message: str,
           label: str = "", ended_normally: bool = True) -> LocalResult:
    """The run's result: the best feasible iterate (the start is feasible), or the last."""
    if trace.best_z is not None:
        z, J, feasible = trace.best_z, trace.best_cost, True
    else:
        z = z_last
        J = ctx.problem.cost(z)
        feasible = feasibility(ctx.problem, ctx.problem.positions(z))["feasible"]
    return LocalResult(z=z, cost=float(J), history=trace.history, snapshots=trace.snapshots,
                       evaluations=evaluations, message=message, feasible=feasible, label=label,
                       z_last=np.array(z_last, dtype=float), ended_normally=ended_normally)
