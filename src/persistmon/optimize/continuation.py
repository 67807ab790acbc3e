"""The default local method: L-BFGS-B with a continuation in the sensing radius.

Far from every target the uncertainty gradient is zero, so a curve that misses a target
gets no pull towards it. Widening every sensing radius (x3, then x1.7) lets distant targets
pull first; the last stage optimizes the real problem (x1). Each stage warm-starts the next.
"""

from __future__ import annotations

import numpy as np

from .base import Context, LocalResult, finish, register
from .lbfgs import run_lbfgsb

#: radius scales and the share of the iteration budget of each stage
DEFAULT_STAGES = ((3.0, 0.25), (1.7, 0.25), (1.0, 0.5))


CONTINUATION = {"stages": DEFAULT_STAGES}


@register("continuation", "L-BFGS-B in stages of shrinking sensing radius (x3, x1.7, x1; "
                          "option stages: (radius scale, share of the iterations) pairs)",
          options=CONTINUATION)
def continuation(ctx: Context, z0: np.ndarray) -> LocalResult:
    stages = ctx.settings(CONTINUATION)["stages"]
    trace = ctx.trace()
    z = np.asarray(z0, dtype=float)
    evaluations = 0
    message = ""
    ended_normally = True
    total = ctx.iterations
    used = 0
    for i, (scale, share) in enumerate(stages):
        its = total - used if i == len(stages) - 1 else int(round(share * total))
        used += its
        run = run_lbfgsb(ctx, z, radius_scale=float(scale), iterations=its, trace=trace,
                         stage=f"r x{scale:g}")
        z, trace, message = run.z, run.trace, run.message
        evaluations += run.evaluations
        ended_normally = run.ended_normally  # the last stage's, whose result is kept
    return finish(ctx, trace, z, evaluations, message, label="continuation",
                  ended_normally=ended_normally)
