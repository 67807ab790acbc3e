"""L-BFGS-B (scipy) on the exact IPA gradient, within the families' bounds."""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from .base import Context, LocalResult, finish, register


def run_lbfgsb(ctx: Context, z0: np.ndarray, radius_scale: float = 1.0,
               iterations: int | None = None,
               trace=None, stage: str = "lbfgsb", boundary_weight: float | None = None):
    """One L-BFGS-B run; returns (z, trace, evaluations, message)."""
    iterations = ctx.iterations if iterations is None else int(iterations)
    obj = ctx.objective(radius_scale=radius_scale, boundary_weight=boundary_weight, z_scale=z0)
    trace = ctx.trace() if trace is None else trace
    z0 = ctx.project(np.asarray(z0, dtype=float))
    cache: dict[bytes, object] = {}
    ev0 = obj.evaluate(z0)
    fallback = 10.0 * abs(ev0.value) + 1.0

    def fun(z):
        key = z.tobytes()
        ev = cache.get(key)
        if ev is None:
            try:
                ev = obj.evaluate(z)
            except Exception:  # degenerate curve: a large value makes the search back off
                return fallback, np.zeros_like(z)
            cache.clear()
            cache[key] = ev
        return ev.value, ev.gradient

    def true_J(ev):
        return ctx.true_cost(ev, radius_scale)

    last = {"z": z0}
    trace.record(z0, true_J(ev0), np.linalg.norm(ev0.gradient), 0.0, ev0.positions, stage,
                 ev0.value)
    cache[z0.tobytes()] = ev0

    def callback(xk):
        ev = cache.get(xk.tobytes())
        if ev is None:
            ev = obj.evaluate(xk)
        step = float(np.linalg.norm(xk - last["z"]))
        last["z"] = np.array(xk)
        trace.record(xk, true_J(ev), np.linalg.norm(ev.gradient), step, ev.positions, stage,
                     ev.value)

    if iterations <= 0:
        return z0, trace, obj.evaluations, "no iterations"
    res = minimize(fun, z0, jac=True, method="L-BFGS-B",
                   bounds=list(zip(ctx.lower, ctx.upper, strict=True)), callback=callback,
                   options={"maxiter": iterations, "maxcor": 20, "ftol": 1e-12, "gtol": 1e-9})
    return np.asarray(res.x), trace, obj.evaluations, str(res.message)


@register("lbfgsb", "L-BFGS-B (scipy) with the family bounds, from one start")
def lbfgsb(ctx: Context, z0: np.ndarray) -> LocalResult:
    z, trace, evals, message = run_lbfgsb(ctx, z0, float(ctx.options.get("radius_scale", 1.0)))
    return finish(ctx, trace, z, evals, message, label="lbfgsb")
