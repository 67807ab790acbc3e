"""L-BFGS-B (scipy) within the families' bounds: one driver for every gradient.

:func:`run_lbfgsb` runs scipy's L-BFGS-B on any value-and-gradient of the penalized objective
(the exact IPA gradient by default; finite differences and JAX in
:mod:`persistmon.optimize.alternatives`) and records the true J of every iterate in the
trace. ``lbfgsb``, ``continuation``, ``lbfgsb-fd`` and ``lbfgsb-jax`` all run it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from threadpoolctl import ThreadpoolController

from ..costs import Objective, ObjectiveValue
from ..errors import DegenerateTrajectoryError
from ..trajectories.base import Array
from .base import Context, LocalResult, Trace, finish, register

#: scipy's L-BFGS-B options besides ``maxiter``, the same whatever gives the gradient
LBFGSB_OPTIONS = {"maxcor": 20, "ftol": 1e-12, "gtol": 1e-9}

_blas: ThreadpoolController | None = None


def one_blas_thread():
    """A context in which BLAS runs on one thread. L-BFGS-B calls BLAS on vectors and
    ``maxcor``-square matrices, far too small for a thread pool, whose wake-ups and
    spinning then cost more than the whole evaluation: on two busy cores
    ``optimize(thesis-multi-agent, "lbfgsb")`` took 2.5x as long per evaluation (the same
    numbers either way)."""
    global _blas
    if _blas is None:
        _blas = ThreadpoolController()
    return _blas.limit(limits=1, user_api="blas")

#: a gradient source: ``z -> (value, gradient, evaluation)``, the penalized objective's value
#: and gradient at ``z`` and the engine's :class:`~persistmon.costs.ObjectiveValue` of ``z``
#: if it made one on the way (None: the driver evaluates ``z`` for the trace when it needs it)
Gradient = Callable[[Array], tuple[float, Array, ObjectiveValue | None]]


def ipa(objective: Objective) -> Gradient:
    """The exact IPA gradient: the objective's own evaluation."""

    def value_and_gradient(z: Array):
        ev = objective.evaluate(z, True)
        return ev.value, ev.gradient, ev

    return value_and_gradient


@dataclass
class LbfgsbRun:
    """What :func:`run_lbfgsb` returns."""

    z: Array  # scipy's final point
    trace: Trace
    message: str
    ended_normally: bool  # converged or reached the iteration limit (not a line-search failure)
    gradients: int  # successful calls of the gradient source
    trace_evaluations: int  # engine evaluations made only to record an iterate
    evaluations: int  # the objective's evaluations, all told


def run_lbfgsb(ctx: Context, z0: Array, objective: Objective | None = None,
               gradient: Gradient | None = None, *, radius_scale: float = 1.0,
               iterations: int | None = None, trace: Trace | None = None,
               stage: str = "lbfgsb") -> LbfgsbRun:
    """One L-BFGS-B run from ``z0`` (projected into the bounds) on ``objective`` (default:
    ``ctx.objective(radius_scale)`` scaled at ``z0``) with the derivative from ``gradient``
    (default: :func:`ipa`), at most ``iterations`` (default ``ctx.iterations``) iterations,
    each recorded in ``trace`` (a new one by default) with its true J.

    A point where a curve cannot be flown (:class:`~persistmon.errors.DegenerateTrajectoryError`)
    or where the value or gradient is not finite gets the value ``10 |f(z0)| + 1`` and a
    zero gradient, so the line search backs off; every other error propagates.
    """
    iterations = ctx.iterations if iterations is None else int(iterations)
    obj = (ctx.objective(radius_scale=radius_scale, z_scale=z0) if objective is None
           else objective)
    source = ipa(obj) if gradient is None else gradient
    trace = ctx.trace() if trace is None else trace
    z0 = ctx.project(np.asarray(z0, dtype=float))
    # the last point the source evaluated, which scipy's callback mostly asks for again (an
    # earlier point is evaluated anew): an evaluation of a reusing objective is valid only
    # until its next one, so no other is kept
    point: dict = {}
    counts = {"gradients": 0, "trace_evaluations": 0}

    def evaluate(z: Array) -> dict:
        key = z.tobytes()
        if point.get("key") != key:
            point.clear()
            value, grad, ev = source(z)
            counts["gradients"] += 1
            point.update(key=key, value=float(value), gradient=np.asarray(grad, dtype=float),
                         ev=ev)
        return point

    def engine(z: Array) -> ObjectiveValue:
        """The engine's evaluation of ``z`` (for the trace)."""
        evaluate(z)
        if point["ev"] is None:
            point["ev"] = obj.evaluate(z, False)
            counts["trace_evaluations"] += 1
        return point["ev"]

    ev0 = engine(z0)  # a start that cannot be flown is an error, not a fallback
    fallback = 10.0 * abs(ev0.value) + 1.0

    def fun(z: Array):
        try:
            p = evaluate(z)
        except DegenerateTrajectoryError:  # a large value makes the line search back off
            return fallback, np.zeros_like(z)
        if not (np.isfinite(p["value"]) and np.all(np.isfinite(p["gradient"]))):
            return fallback, np.zeros_like(z)
        return p["value"], p["gradient"]

    def record(z: Array, step: float, start: bool = False) -> None:
        value, grad = fun(z)
        ev = engine(z)
        trace.record(z, ctx.true_cost(ev, radius_scale), np.linalg.norm(grad), step,
                     ev.positions, stage, value, start=start)

    last = {"z": z0}
    record(z0, 0.0, start=True)

    def callback(xk):
        xk = np.asarray(xk, dtype=float)
        step = float(np.linalg.norm(xk - last["z"]))
        last["z"] = np.array(xk)
        record(xk, step)

    def done(z, message, ended_normally):
        return LbfgsbRun(np.asarray(z, dtype=float), trace, message, ended_normally,
                         counts["gradients"], counts["trace_evaluations"], obj.evaluations)

    if iterations <= 0:
        return done(z0, "no iterations", True)
    with one_blas_thread():
        res = minimize(fun, z0, jac=True, method="L-BFGS-B",
                       bounds=list(zip(ctx.lower, ctx.upper, strict=True)), callback=callback,
                       options={"maxiter": iterations, **LBFGSB_OPTIONS})
    # scipy's status: 0 converged, 1 iteration or evaluation limit, 2 line search failed
    return done(res.x, str(res.message), int(res.status) in (0, 1))


LBFGSB = {"radius_scale": 1.0}


@register("lbfgsb", "L-BFGS-B (scipy) with the family bounds, from one start "
                    "(option radius_scale: widen every sensing radius)", options=LBFGSB)
def lbfgsb(ctx: Context, z0: np.ndarray) -> LocalResult:
    opts = ctx.settings(LBFGSB)
    run = run_lbfgsb(ctx, z0, radius_scale=float(opts["radius_scale"]))
    return finish(ctx, run.trace, run.z, run.evaluations, run.message, label="lbfgsb",
                  ended_normally=run.ended_normally)
