"""The reverse pass: dJ/ds (and dJ/dh) from the forward pass' records."""

from __future__ import annotations

import numpy as np
from numba import njit

from . import salt


def reverse(rec, reduction, dt, weights, grad, grad_h, lo, hi):
    """d(sum_m weights_m J_m)/ds at the steps ``lo .. hi - 1`` into ``grad`` ``(N, K+1, 2)``
    (and d/dh into ``grad_h`` where ``rec.ph`` is not None) from the forward pass' records
    ``rec`` (:class:`~persistmon.kernels.Records`), as :func:`_reverse` tells."""
    return _reverse(grad.shape[0], grad.shape[1], reduction, dt, rec.runs, rec.head, rec.start,
                    rec.pm, rec.pn, rec.pg, rec.ph, weights, grad, grad_h, lo, hi)


@njit(cache=True, nogil=True)
def _reverse(n_agents, n_points, reduction, dt, runs, head, start, pm, pn, pg, ph, weights, grad,
             grad_h, lo, hi):
    """d(sum_m weights_m J_m)/ds at the steps ``lo .. hi - 1`` into ``grad`` ``(N, K+1, 2)``
    from the forward pass' records: lam_k = dJ/dQ_k = dt w_k weights_m + mu_{k+1},
    mu_k = lam_k [not clipped at k] (mu_0 = mu_{K+1} = 0), dJ/dP_{m,k} = -B dt/2 (mu_k +
    mu_{k+1}).

    In closed form ``mu_k = dt weights_m sum_{i=k}^{c-1} w_i`` with ``c`` the first clip of
    target m at or after k (K + 1 if none), so the pass only visits the records and the clip
    runs (:func:`close_runs`; each target's walked back from its latest as the steps go
    back), not every (step, target). The steps' results do not depend on ``lo, hi``: two
    calls can share the steps out. With heading records ``ph`` (else None), ``dJ/dh`` into
    ``grad_h`` the same way."""
    K = n_points - 1
    M = weights.shape[0]
    grad[:, lo:hi] = 0.0
    if ph is not None:
        grad_h[:, lo:hi] = 0.0
    cur = head.copy()  # per target: its latest run that starts at or before the step
    after = np.full(M, K + 1, dtype=np.int64)  # and the first step of the run after that one
    top = hi - 1
    for m in range(M):
        r = cur[m]
        while r >= 0 and runs[r, 0] > top:
            after[m] = runs[r, 0]
            r = runs[r, 2]
        cur[m] = r
    half = 0.5 * reduction * dt
    for k in range(top, lo - 1, -1):
        for e in range(start[k], start[k + 1]):
            m = pm[e]
            r = cur[m]
            while r >= 0 and runs[r, 0] > k:
                after[m] = runs[r, 0]
                r = runs[r, 2]
            cur[m] = r
            inside = r >= 0 and runs[r, 1] >= k  # clipped at k
            c = k + 1 if inside and k < runs[r, 1] else after[m]  # the first clip after k
            scale = dt * weights[m]
            # mu_{k+1}: sum_{i=k+1}^{c-1} w_i, w_K = 1/2 (0 if k = K)
            mu_next = scale * ((c - k - 1) - (0.5 if (c == K + 1 and k < K) else 0.0))
            if k == 0 or inside:
                mu = 0.0
            else:
                mu = scale * ((c - k) - (0.5 if c == K + 1 else 0.0))
            g = -half * (mu + mu_next)
            if g != 0.0:
                n = pn[e]
                grad[n, k, 0] += g * pg[e, 0]
                grad[n, k, 1] += g * pg[e, 1]
                if ph is not None:
                    grad_h[n, k, 0] += g * ph[e, 0]
                    grad_h[n, k, 1] += g * ph[e, 1]
    return grad


salt(_reverse)
