"""An optimization method outside persistmon: a few steps of normalized gradient descent.

Each step moves ``eta`` (parameter units) against the objective's gradient and is accepted
only if the objective decreases; otherwise ``eta`` is halved and the step tried again.
"""

from __future__ import annotations

import numpy as np

from persistmon.errors import DegenerateTrajectoryError
from persistmon.optimize.base import Context, LocalResult, finish, register

#: the method's options and their defaults: the first step length and the smallest one
OPTIONS = {"eta": 0.1, "min_eta": 1e-6}


@register("normalized-steps", "normalized gradient steps of length eta, halved until the "
                              "objective decreases (test plug-in)", options=OPTIONS)
def normalized_steps(ctx: Context, z0: np.ndarray) -> LocalResult:
    opts = ctx.settings(OPTIONS)
    eta, min_eta = float(opts["eta"]), float(opts["min_eta"])
    obj = ctx.objective(z_scale=z0)  # the chosen cost plus the feasibility penalties
    trace = ctx.trace()
    z = ctx.project(np.asarray(z0, dtype=float))
    ev = obj.evaluate(z)
    value, g = ev.value, ev.gradient
    trace.record(z, ctx.true_cost(ev), float(np.linalg.norm(g)), 0.0, ev.positions,
                 "normalized-steps", value, start=True)
    message = f"reached {ctx.iterations} iterations"
    for _ in range(ctx.iterations):
        norm = float(np.linalg.norm(g))
        if norm == 0.0:
            message = "zero gradient"
            break
        while eta >= min_eta:
            trial = ctx.project(z - eta * g / norm)
            try:
                ev = obj.evaluate(trial)
            except DegenerateTrajectoryError:
                eta /= 2
                continue
            if ev.value < value:
                break
            eta /= 2
        else:
            message = f"no decrease with a step of {min_eta:g}"
            break
        step = float(np.linalg.norm(trial - z))
        z, value, g = trial, ev.value, ev.gradient
        trace.record(z, ctx.true_cost(ev), float(np.linalg.norm(g)), step, ev.positions,
                     "normalized-steps", value)
    return finish(ctx, trace, z, obj.evaluations, message, label="normalized-steps")
