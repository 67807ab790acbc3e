"""The arc length's inversion: the panel and the point in it where the flown length is
``v t_k`` (docs/model.md#constant-speed-motion).

``rho_k`` solves ``L(rho_k) = v t_k`` to machine precision: one Chebyshev step from a
third-order inverse Taylor guess off the previous step, accepted where its error bound is
below round-off, else Halley steps safeguarded by bisection. :func:`invert` is the kernel;
the rest are its pieces (the evaluation of a polynomial, one step, the safeguarded solve).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, inline="always")
def _horner2(c, j, v):
    """``F_j(v)``, ``F_j'(v)`` and ``F_j''(v)`` of ``F_j(v) = sum_q c[j, q] v^q``."""
    deg = c.shape[1]
    val = c[j, deg - 1]
    d1 = 0.0
    d2 = 0.0
    for q in range(deg - 2, -1, -1):
        d2 = d2 * v + 2.0 * d1
        d1 = d1 * v + val
        val = val * v + c[j, q]
    return val, d1, d2


@njit(cache=True, nogil=True)
def _safe_root(coef, j, target, length, v):
    """The root of ``F_j(v) = target`` by safeguarded Halley steps from the guess ``v``
    (bisection where a step leaves the bracket), and ``F'``, ``F''`` there. Stops once the
    step is below 1e-8 and small against the curvature of ``F`` (the next error is then
    ~1e-24), or when the bracket is down to round-off."""
    if not (-1.0 <= v <= 1.0):  # also catches nan
        v = min(1.0, max(-1.0, 2.0 * target / length - 1.0)) if length > 0.0 else 0.0
    lo = -1.0
    hi = 1.0
    for _ in range(100):
        val, d1, d2 = _horner2(coef, j, v)
        val -= target
        if val > 0.0:
            hi = v
        elif val < 0.0:
            lo = v
        else:
            return v, d1, d2
        den = 2.0 * d1 * d1 - val * d2
        halley = d1 > 0.0 and den > 0.0
        nv = v - 2.0 * val * d1 / den if halley else 0.5 * (lo + hi)
        if not (lo <= nv <= hi):  # also catches nan
            nv = 0.5 * (lo + hi)
            halley = False
        step = nv - v
        v = nv
        if halley and abs(step) <= 1e-8 and abs(step * d2) <= 1e-8 * d1:
            return v, d1 + d2 * step, d2
        if hi - lo <= 4e-16:
            break
    val, d1, d2 = _horner2(coef, j, v)
    return v, d1, d2


@njit(cache=True, nogil=True, inline="always")
def _horner3(c, j, v):
    """``F_j(v)`` and its Taylor coefficients ``F_j'(v)``, ``F_j''(v) / 2``, ``F_j'''(v) / 6``."""
    deg = c.shape[1]
    val = c[j, deg - 1]
    t1 = 0.0
    t2 = 0.0
    t3 = 0.0
    for q in range(deg - 2, -1, -1):
        t3 = t3 * v + t2
        t2 = t2 * v + t1
        t1 = t1 * v + val
        val = val * v + c[j, q]
    return val, t1, t2, t3


@njit(cache=True, nogil=True, inline="always")
def _horner3_step(val, t1, t2, t3, v, c):
    """One coefficient of :func:`_horner3`."""
    return val * v + c, t1 * v + val, t2 * v + t1, t3 * v + t2


#: the largest error in v (of the root, |v| <= 1) the one-step solve of :func:`_invert` leaves
_ROOT_TOL = 1e-18


@njit(cache=True, nogil=True, inline="always")
def _one_step(v, val, t1, t2, t3):
    """Chebyshev's step from ``v`` for ``F(v) - target = val`` (``t_i = F^(i) / i!`` at ``v``):
    ``v - u - (t2 / t1) u^2``, ``u = val / t1`` the Newton step, whose error is
    ``(2 (t2/t1)^2 - t3/t1) u^3`` to leading order. Returns the new point, ``F'`` there, ``1 / t1``
    and whether the error bound ``(2 (t2/t1)^2 + |t3/t1|) |u|^3`` is below :data:`_ROOT_TOL`, ``u``
    below 1e-4 (well inside the expansion's range) and the point in the panel."""
    inv = 1.0 / t1
    u = val * inv
    b = t2 * inv
    s = -u * (1.0 + b * u)
    root = v + s
    ok = ((2.0 * b * b + abs(t3 * inv)) * (u * u) * abs(u) <= _ROOT_TOL
          and t1 > 0.0 and abs(u) <= 1e-4 and -1.0 <= root <= 1.0)
    return root, t1 + s * (2.0 * t2 + 3.0 * s * t3), inv, ok


@njit(cache=True, nogil=True, inline="always")
def _guess(v, dr, inv, t2, t3):
    """The third-order inverse Taylor step off ``v`` (``1 / F'``, ``F''/2``, ``F'''/6`` there)
    to where ``F`` is ``dr`` larger; its error is fourth order in the step."""
    dv = dr * inv
    b = t2 * inv
    return v + dv * (1.0 + dv * (-b + dv * (2.0 * b * b - t3 * inv)))


@njit(cache=True, nogil=True)
def _bisect(cum, r):
    """The last panel ``j`` with ``cum[j] <= r`` (0 if none)."""
    lo = 0
    hi = cum.shape[0] - 2
    while lo < hi:
        mid = (lo + hi + 1) >> 1
        if cum[mid] <= r:
            lo = mid
        else:
            hi = mid - 1
    return lo


@njit(cache=True, nogil=True)
def _repair(cum, coef, j, v, target, guess):
    """The root of ``F_j = target`` where the first step (to ``v``, from ``guess``) was not
    accepted: one more step from ``v`` under the same test, else :func:`_safe_root` from the
    guess. Returns the root, ``F'`` there, and the point, ``F - target``, ``1 / F'``, ``F''/2``
    and ``F'''/6`` to predict the next step from."""
    val, t1, t2, t3 = _horner3(coef, j, v)
    val -= target
    root, rate, inv, ok = _one_step(v, val, t1, t2, t3)
    if ok:
        return root, rate, v, val, inv, t2, t3
    root, rate, _ = _safe_root(coef, j, target, cum[j + 1] - cum[j], guess)
    val, t1, t2, t3 = _horner3(coef, j, root)
    return root, rate, root, val - target, 1.0 / t1, t2, t3


#: independent runs of steps :func:`_invert` solves side by side (written out below)
LANES = 4


@njit(cache=True, nogil=True, inline="always")
def _pad_cubic(coef):
    """``coef`` with at least 4 columns (zeros appended): :func:`_eval_lanes` takes the first
    three coefficients' steps out of its loop."""
    n_panels, deg = coef.shape
    if deg >= 4:
        return coef
    padded = np.zeros((n_panels, 4))
    for j in range(n_panels):  # a loop, not a slice assignment: numba compiles the
        for q in range(deg):  # latter's shape-mismatch message, ~3 s on a first run
            padded[j, q] = coef[j, q]
    return padded


@njit(cache=True, nogil=True, error_model="numpy", inline="always")  # F'(-1) = 0: inf
def _start_lanes(cum, coef, rem, size, js, gs, tg):
    """Each run's first step (``rem[lane * size]``): its panel, the guess off the panel's start
    and the target ``F_j(v)``, into ``js``, ``gs`` and ``tg``."""
    n = rem.shape[0]
    for lane in range(js.shape[0]):
        r = rem[min(lane * size, n - 1)]
        j = _bisect(cum, r)
        val, t1, t2, t3 = _horner3(coef, j, -1.0)
        js[lane] = j
        gs[lane] = _guess(-1.0, r - cum[j] - val, 1.0 / t1, t2, t3)
        tg[lane] = r - cum[j]


@njit(cache=True, nogil=True, inline="always")
def _eval_lanes(coef, js, gs, ev):
    """:func:`_horner3` of the four runs' panels at their guesses, into ``ev`` (``F``, ``F'``,
    ``F''/2``, ``F'''/6`` by run), ``coef`` with at least 4 columns.

    Written out, the four runs interleaved, and the first three coefficients' steps (on
    zeros) skipped: each run's evaluation is a chain of dependent multiply-adds, and the four
    chains overlap only so. Kept monolithic for speed; the loop over runs it replaces is the
    reason :func:`invert` solves ``LANES`` runs at all."""
    deg = coef.shape[1]
    ja = js[0]
    jb = js[1]
    jc = js[2]
    jd = js[3]
    xa = gs[0]
    xb = gs[1]
    xc = gs[2]
    xd = gs[3]
    ca = coef[ja, deg - 1]
    cb = coef[jb, deg - 1]
    cc = coef[jc, deg - 1]
    cd = coef[jd, deg - 1]
    pa = ca * xa + coef[ja, deg - 2]
    pb = cb * xb + coef[jb, deg - 2]
    pc = cc * xc + coef[jc, deg - 2]
    pd = cd * xd + coef[jd, deg - 2]
    qa1 = ca * xa + pa
    qb1 = cb * xb + pb
    qc1 = cc * xc + pc
    qd1 = cd * xd + pd
    pa = pa * xa + coef[ja, deg - 3]
    pb = pb * xb + coef[jb, deg - 3]
    pc = pc * xc + coef[jc, deg - 3]
    pd = pd * xd + coef[jd, deg - 3]
    qa3 = ca
    qb3 = cb
    qc3 = cc
    qd3 = cd
    qa2 = ca * xa + qa1
    qb2 = cb * xb + qb1
    qc2 = cc * xc + qc1
    qd2 = cd * xd + qd1
    qa1 = qa1 * xa + pa
    qb1 = qb1 * xb + pb
    qc1 = qc1 * xc + pc
    qd1 = qd1 * xd + pd
    pa = pa * xa + coef[ja, deg - 4]
    pb = pb * xb + coef[jb, deg - 4]
    pc = pc * xc + coef[jc, deg - 4]
    pd = pd * xd + coef[jd, deg - 4]
    for q in range(deg - 5, -1, -1):
        pa, qa1, qa2, qa3 = _horner3_step(pa, qa1, qa2, qa3, xa, coef[ja, q])
        pb, qb1, qb2, qb3 = _horner3_step(pb, qb1, qb2, qb3, xb, coef[jb, q])
        pc, qc1, qc2, qc3 = _horner3_step(pc, qc1, qc2, qc3, xc, coef[jc, q])
        pd, qd1, qd2, qd3 = _horner3_step(pd, qd1, qd2, qd3, xd, coef[jd, q])
    ev[0, 0] = pa
    ev[1, 0] = qa1
    ev[2, 0] = qa2
    ev[3, 0] = qa3
    ev[0, 1] = pb
    ev[1, 1] = qb1
    ev[2, 1] = qb2
    ev[3, 1] = qb3
    ev[0, 2] = pc
    ev[1, 2] = qc1
    ev[2, 2] = qc2
    ev[3, 2] = qc3
    ev[0, 3] = pd
    ev[1, 3] = qd1
    ev[2, 3] = qd2
    ev[3, 3] = qd3


# a zero F' gives inf / nan guesses, caught by _one_step's test and _safe_root
@njit(cache=True, nogil=True, error_model="numpy")
def invert(cum, coef, rem, h, offset, panel, local, rate, rho):
    """For each arc length ``rem[k]`` find the panel ``j`` and ``v`` in [-1, 1] with
    ``cum[j] + F_j(v) = rem[k]``, ``F_j(v) = sum_q coef[j, q] v^q`` increasing; also
    ``dL/drho = (2/h) F_j'(v)`` at the root and ``rho = offset + (j + (v + 1) / 2) h``, into
    ``panel``, ``local``, ``rate`` and ``rho``.

    Each step takes one evaluation of ``F`` and its first three derivatives, at the guess:
    the third-order inverse Taylor step off the previous step's guess (where the same were
    evaluated), continued into the next panel when the step crosses one (the panels'
    polynomials join smoothly; a new lap starts off the panel's start). From it one
    Chebyshev step (:func:`_one_step`) gives the root, accepted if its error bound is below
    round-off; otherwise :func:`_repair` solves the step. ``F'`` at the root is the guess'
    moved along the Taylor expansion, exact to round-off.

    The steps are cut into ``LANES`` contiguous runs solved side by side: each step depends
    on the one before (the guess), a chain of dependent arithmetic, and the runs' chains
    overlap where their evaluations are written out together (:func:`_eval_lanes`).

    A step's accept-or-repair and its next guess stay written into the loop: moved into
    functions (numba ``inline="always"``), the accept-or-repair alone made this kernel 2.2x
    slower (best of 300: 652 us against 302 us for thesis-multi-agent's two flights of 10001
    steps, /tmp microbenchmark of ``invert`` in one process per tree, 2026-12-17).
    """
    coef = _pad_cubic(coef)
    n_panels, deg = coef.shape
    n = rem.shape[0]
    if n == 0:
        return panel, local, rate, rho
    size = (n + LANES - 1) // LANES
    js = np.empty(LANES, dtype=np.int64)  # per run: the step's panel,
    gs = np.empty(LANES)  # guess
    tg = np.empty(LANES)  # and target F_j(v)
    ev = np.empty((4, LANES))  # F, F', F''/2, F'''/6 at the guesses
    _start_lanes(cum, coef, rem, size, js, gs, tg)
    two_h = 2.0 / h
    for i in range(size):
        _eval_lanes(coef, js, gs, ev)
        for lane in range(LANES):
            j = js[lane]
            x = gs[lane]
            target = tg[lane]
            val = ev[0, lane] - target
            t2 = ev[2, lane]
            t3 = ev[3, lane]
            root, a1, inv, ok = _one_step(x, val, ev[1, lane], t2, t3)
            if not ok:
                root, a1, x, val, inv, t2, t3 = _repair(cum, coef, j, root, target, x)
            k = lane * size + i
            if k < n:
                panel[k] = j
                local[k] = root
                rate[k] = a1 * two_h
                rho[k] = offset[k] + (j + (root + 1.0) / 2.0) * h
            # the next step: its panel, and the guess off x (where F = rem[k] + val)
            r = rem[min(k + 1, n - 1)]
            dr = r - rem[min(k, n - 1)] - val
            if r < cum[j]:  # a new lap: off the start of its panel
                j = _bisect(cum, r)
                val, t1, t2, t3 = _horner3(coef, j, -1.0)
                x = -1.0
                inv = 1.0 / t1
                dr = r - cum[j] - val
            else:
                jn = j
                while jn < n_panels - 1 and cum[jn + 1] <= r:
                    jn += 1
                x -= 2.0 * (jn - j)  # into the new panel's coordinate
                j = jn
            js[lane] = j
            gs[lane] = _guess(x, dr, inv, t2, t3)
            tg[lane] = r - cum[j]
    return panel, local, rate, rho
