"""The Fourier family's compiled kernels: the series and its first two rho-derivatives at
many points, the tangents on the motion's panels, and the vector-Jacobian products, with the
harmonics by the angle-addition recurrence and the fundamental by rotations
(:class:`persistmon.trajectories.fourier.FourierFamily` is the family built on them)."""

from __future__ import annotations

import numpy as np
from numba import njit

# The fundamental's sin and cos along a sequence of points, ``trig[k] = (s1x, c1x, s1y, c1y)``
# at the angles ``2 pi fx rho_k`` and ``2 pi rho_k``. Along a flight rho grows by small steps,
# and a libm sin/cos pair per angle and point was most of the cost: from one point to the
# next the angles are turned by their increments, whose sin and cos - 1 come from the Taylor
# polynomials below (evaluated for a block of points at a time, in a loop the compiler
# vectorizes; the rotations, one after the other, in a second loop). Exact np.sin / np.cos
# at every _EVERY-th point (by index) and wherever an increment is larger than _SMALL in size
# or not finite, so any order or spacing of rho is correct (a random one is evaluated
# directly): the rounding of at most _EVERY - 1 rotations builds up, ~1e-15 at most (measured).
_EVERY = 32  # a power of two
_SMALL = 0.1
_BLOCK = 256  # points per block of increments, a multiple of _EVERY
_S3, _S5, _S7, _S9 = -1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362880.0
_C2, _C4, _C6, _C8, _C10 = -0.5, 1.0 / 24.0, -1.0 / 720.0, 1.0 / 40320.0, -1.0 / 3628800.0


@njit(cache=True, nogil=True, inline="always")
def _small_turn(t):
    """``sin(t), cos(t) - 1`` for ``|t| <= _SMALL`` by Taylor polynomials to ``t^9`` and
    ``t^10`` (the first terms left out are below ``2.6e-19`` and ``2.1e-21``)."""
    t2 = t * t
    return (t + t * t2 * (_S3 + t2 * (_S5 + t2 * (_S7 + t2 * _S9))),
            t2 * (_C2 + t2 * (_C4 + t2 * (_C6 + t2 * (_C8 + t2 * _C10)))))


@njit(cache=True, nogil=True)
def fundamental(fx, rho):
    """``trig`` (as :func:`eval_pair`) at every rho."""
    return _fundamental_into(fx, rho, np.empty((rho.shape[0], 4)))


@njit(cache=True, nogil=True)
def _fundamental_into(fx, rho, trig):
    """:func:`fundamental` into ``trig``."""
    n = rho.shape[0]
    wx = 2.0 * np.pi * fx
    wy = 2.0 * np.pi
    # per point of a block: sin and cos - 1 of the increments in x and y, whether to use them
    turn = np.empty((5, _BLOCK))
    vx_, ux_, vy_, uy_, ok_ = turn[0], turn[1], turn[2], turn[3], turn[4]
    exact = np.empty((4, _BLOCK // _EVERY))  # at the block's every _EVERY-th point
    sx = cx = sy = cy = 0.0
    for k0 in range(0, n, _BLOCK):
        m = min(_BLOCK, n - k0)
        lo = 1 if k0 == 0 else 0  # point 0 has no increment
        ok_[0] = 0.0
        now = rho[k0 + lo : k0 + m]
        before = rho[k0 + lo - 1 : k0 + m - 1]
        for i in range(m - lo):
            tx = wx * now[i] - wx * before[i]
            ty = wy * now[i] - wy * before[i]
            v, u = _small_turn(tx)
            vx_[i + lo] = v
            ux_[i + lo] = u
            v, u = _small_turn(ty)
            vy_[i + lo] = v
            uy_[i + lo] = u
            ok_[i + lo] = 1.0 if (abs(tx) <= _SMALL and abs(ty) <= _SMALL) else 0.0
        for i in range(0, m, _EVERY):  # the exact points, ahead of the loop of turns
            ax = wx * rho[k0 + i]
            ay = wy * rho[k0 + i]
            j = i // _EVERY
            exact[0, j], exact[1, j], exact[2, j], exact[3, j] = (np.sin(ax), np.cos(ax),
                                                                  np.sin(ay), np.cos(ay))
        for i in range(m):
            k = k0 + i
            if (i & (_EVERY - 1)) == 0:
                j = i // _EVERY
                sx, cx, sy, cy = exact[0, j], exact[1, j], exact[2, j], exact[3, j]
            elif ok_[i] != 0.0:
                v = vx_[i]
                u = ux_[i]
                sx, cx = sx + (sx * u + cx * v), cx + (cx * u - sx * v)
                v = vy_[i]
                u = uy_[i]
                sy, cy = sy + (sy * u + cy * v), cy + (cy * u - sy * v)
            else:
                ax = wx * rho[k]
                ay = wy * rho[k]
                sx, cx, sy, cy = np.sin(ax), np.cos(ax), np.sin(ay), np.cos(ay)
            trig[k, 0] = sx
            trig[k, 1] = cx
            trig[k, 2] = sy
            trig[k, 3] = cy
    return trig


@njit(cache=True, nogil=True)
def _weights(xs, xc, ys, yc, fx, d):
    """The coefficients of the d-th rho-derivative on the harmonics' ``sin, cos``, a row per
    harmonic: ``x^(d) = sum_g wxs_g sin tx_g + wxc_g cos tx_g`` (``x0`` aside), the same in y."""
    G = xs.shape[0]
    w = np.empty((G, 4))
    for g in range(G):
        wx = 2.0 * np.pi * (g + 1) * fx
        wy = 2.0 * np.pi * (g + 1)
        if d == 0:
            w[g, 0], w[g, 1], w[g, 2], w[g, 3] = xs[g], xc[g], ys[g], yc[g]
        elif d == 1:
            w[g, 0], w[g, 1], w[g, 2], w[g, 3] = -wx * xc[g], wx * xs[g], -wy * yc[g], wy * ys[g]
        else:
            wx2 = wx * wx
            wy2 = wy * wy
            w[g, 0], w[g, 1], w[g, 2], w[g, 3] = (-wx2 * xs[g], -wx2 * xc[g], -wy2 * ys[g],
                                                  -wy2 * yc[g])
    return w


@njit(cache=True, nogil=True, inline="always")
def _series_pass(trig, h, w, x0, y0, out, w2, out2, g, first, two, more, both):
    """One pass of :func:`_series` over the points: harmonic ``g + 1`` (and ``g + 2`` if
    ``two``) from the fundamental if ``first`` (then ``out`` starts at ``x0, y0``, else it is
    added to) or from harmonic ``g`` kept in ``h``; the last harmonic reached kept there if
    ``more``; ``out2`` too (with ``w2``) if ``both``. Inlined with literal flags (as
    :func:`_vjp_pass`) in the four combinations :func:`_series_passes` uses, where one for
    every way a count of harmonics can end took 6 s more to compile: an odd count above one
    is padded with a zero harmonic instead (runs as fast to the microsecond, bench line in
    the commit)."""
    a, b, c, d = w[g, 0], w[g, 1], w[g, 2], w[g, 3]
    a2, b2, c2, d2 = w2[g, 0], w2[g, 1], w2[g, 2], w2[g, 3]
    if two:
        e, f, p, q = w[g + 1, 0], w[g + 1, 1], w[g + 1, 2], w[g + 1, 3]
        e2, f2, p2, q2 = w2[g + 1, 0], w2[g + 1, 1], w2[g + 1, 2], w2[g + 1, 3]
    else:
        e = f = p = q = e2 = f2 = p2 = q2 = 0.0
    for k in range(trig.shape[0]):
        s1x, c1x, s1y, c1y = trig[k, 0], trig[k, 1], trig[k, 2], trig[k, 3]
        if first:
            sx, cx, sy, cy = s1x, c1x, s1y, c1y
            px = x0
            py = y0
            vx = 0.0
            vy = 0.0
        else:
            hx, hcx, hy, hcy = h[k, 0], h[k, 1], h[k, 2], h[k, 3]
            sx, cx = hx * c1x + hcx * s1x, hcx * c1x - hx * s1x
            sy, cy = hy * c1y + hcy * s1y, hcy * c1y - hy * s1y
            px = out[k, 0]
            py = out[k, 1]
            if both:
                vx = out2[k, 0]
                vy = out2[k, 1]
        px += a * sx + b * cx
        py += c * sy + d * cy
        if both:
            vx += a2 * sx + b2 * cx
            vy += c2 * sy + d2 * cy
        if two:
            sx, cx = sx * c1x + cx * s1x, cx * c1x - sx * s1x
            sy, cy = sy * c1y + cy * s1y, cy * c1y - sy * s1y
            px += e * sx + f * cx
            py += p * sy + q * cy
            if both:
                vx += e2 * sx + f2 * cx
                vy += p2 * sy + q2 * cy
        if both:
            out2[k, 0] = vx
            out2[k, 1] = vy
        if more:
            h[k, 0] = sx
            h[k, 1] = cx
            h[k, 2] = sy
            h[k, 3] = cy
        out[k, 0] = px
        out[k, 1] = py


@njit(cache=True, nogil=True, inline="always")
def _series_passes(trig, w, x0, y0, out, w2, out2, both):
    G = w.shape[0]
    if G == 1:  # the thesis' order 1: not padded (a zero harmonic costs 40% here)
        _series_pass(trig, np.empty((0, 4)), w, x0, y0, out, w2, out2, 0, True, False, False,
                     both)
        return
    if G % 2:  # a zero harmonic after the last, so that every pass takes two
        w = np.vstack((w, np.zeros((1, 4))))
        w2 = np.vstack((w2, np.zeros((1, 4)))) if both else w
    h = np.empty((trig.shape[0] if G > 2 else 0, 4))
    if G <= 2:
        _series_pass(trig, h, w, x0, y0, out, w2, out2, 0, True, True, False, both)
    else:
        _series_pass(trig, h, w, x0, y0, out, w2, out2, 0, True, True, True, both)
        for g in range(2, G, 2):
            _series_pass(trig, h, w, x0, y0, out, w2, out2, g, False, True, True, both)


@njit(cache=True, nogil=True)
def _series(trig, w, x0, y0, out, out2, w2):
    """``out[k] = (x0, y0) + sum_g (w[g, 0] sin tx_g + w[g, 1] cos tx_g, w[g, 2] sin ty_g +
    w[g, 3] cos ty_g)`` at the points of ``trig`` (the fundamental, as :func:`eval_pair`),
    the harmonics ``tx_g = g tx_1`` by the angle-addition recurrence; the same with ``w2``
    (and no ``x0, y0``) into ``out2`` unless it is empty. Two harmonics per pass over the
    points (:func:`_series_pass`)."""
    if out2.shape[0] > 0:
        _series_passes(trig, w, x0, y0, out, w2, out2, True)
    else:
        _series_passes(trig, w, x0, y0, out, w2, out2, False)


@njit(cache=True, nogil=True)
def eval_curve(x0, y0, xs, xc, ys, yc, fx, rho, d):
    """The d-th rho-derivative at every rho; the fundamental as :func:`fundamental`, the
    harmonics as :func:`_series` (the same values as :func:`eval_pair`)."""
    trig = fundamental(fx, rho)
    w = _weights(xs, xc, ys, yc, fx, d)
    out = np.empty((rho.shape[0], 2))
    if d == 0:
        _series(trig, w, x0, y0, out, np.empty((0, 2)), w)
    else:
        _series(trig, w, 0.0, 0.0, out, np.empty((0, 2)), w)
    return out


@njit(cache=True, nogil=True)
def eval_pair(x0, y0, xs, xc, ys, yc, fx, rho, pos, vel, trig):
    """Position and first rho-derivative at every rho in one pass (shared harmonics), and the
    fundamental's ``sin, cos`` of both axes, ``trig[k] = (s1x, c1x, s1y, c1y)`` (as
    :func:`fundamental`), into the arrays given."""
    _fundamental_into(fx, rho, trig)
    # d as an int64 (a literal 0 or 1 would compile _weights twice more, once per value)
    _series(trig, _weights(xs, xc, ys, yc, fx, np.int64(0)), x0, y0, pos, vel,
            _weights(xs, xc, ys, yc, fx, np.int64(1)))
    return pos, vel, trig


@njit(cache=True, nogil=True)
def tangent_panels(xs, xc, ys, yc, fx, first, count, h, nodes, vel, trig):
    """c' at ``rho = (j + nodes[i]) h``, ``j = first .. first + count - 1``, and the
    fundamental's ``sin, cos`` there (as :func:`eval_pair`). The angles are the panel's
    start plus the node's offset, added with the angle-addition formulas; the panels' starts
    are equally spaced, so each is the one before turned by the fixed step ``2 pi fx h``
    (``2 pi h``), with exact sines and cosines at the first panel and every _EVERY-th ``j``.
    Into ``vel`` ``(count * len(nodes), 2)`` and ``trig``."""
    n_nodes = nodes.shape[0]
    osx = np.empty(n_nodes)
    ocx = np.empty(n_nodes)
    osy = np.empty(n_nodes)
    ocy = np.empty(n_nodes)
    for i in range(n_nodes):
        osx[i] = np.sin(2.0 * np.pi * fx * (nodes[i] * h))
        ocx[i] = np.cos(2.0 * np.pi * fx * (nodes[i] * h))
        osy[i] = np.sin(2.0 * np.pi * (nodes[i] * h))
        ocy[i] = np.cos(2.0 * np.pi * (nodes[i] * h))
    # the step's sin and cos - 1 (= -2 sin^2(t / 2), without cancellation)
    stx = 2.0 * np.pi * fx * h
    sty = 2.0 * np.pi * h
    vx = np.sin(stx)
    vy = np.sin(sty)
    ux = -2.0 * np.sin(0.5 * stx) ** 2
    uy = -2.0 * np.sin(0.5 * sty) ** 2
    sbx = cbx = sby = cby = 0.0
    for p in range(count):
        j = first + p
        if p == 0 or (j & (_EVERY - 1)) == 0:
            start = j * h
            ax = 2.0 * np.pi * fx * start
            ay = 2.0 * np.pi * start
            sbx, cbx, sby, cby = np.sin(ax), np.cos(ax), np.sin(ay), np.cos(ay)
        else:
            sbx, cbx = sbx + (sbx * ux + cbx * vx), cbx + (cbx * ux - sbx * vx)
            sby, cby = sby + (sby * uy + cby * vy), cby + (cby * uy - sby * vy)
        f = trig[p * n_nodes : (p + 1) * n_nodes]
        for i in range(n_nodes):
            f[i, 0] = sbx * ocx[i] + cbx * osx[i]
            f[i, 1] = cbx * ocx[i] - sbx * osx[i]
            f[i, 2] = sby * ocy[i] + cby * osy[i]
            f[i, 3] = cby * ocy[i] - sby * osy[i]
    w = _weights(xs, xc, ys, yc, fx, np.int64(1))  # int64, as in eval_pair
    _series(trig, w, 0.0, 0.0, vel, np.empty((0, 2)), w)
    return vel.reshape(count, n_nodes, 2), trig


@njit(cache=True, nogil=True, inline="always")
def _vjp_pass(rho, cot, trig, h, g, first, two, more, sums, total):
    """One pass of :func:`vjp_sums` over the points: the sums of harmonic ``g + 1`` (and of
    ``g + 2`` if ``two``) into ``sums[g]`` (``sums[g + 1]``), from the fundamental if
    ``first`` (and then ``sum cot`` into ``total``) or else from the harmonic ``g`` kept in
    ``h``; the last harmonic reached kept there for the next pass if ``more``. Inlined with
    literal flags, so each combination compiles to a loop without their tests."""
    a = b = c = q = e = f = 0.0
    a2 = b2 = c2 = q2 = e2 = f2 = 0.0
    tx = ty = 0.0
    for k in range(rho.shape[0]):
        gx = cot[k, 0]
        gy = cot[k, 1]
        if gx == 0.0 and gy == 0.0:
            continue
        s1x, c1x, s1y, c1y = trig[k, 0], trig[k, 1], trig[k, 2], trig[k, 3]
        if first:
            sx, cx, sy, cy = s1x, c1x, s1y, c1y
            tx += gx
            ty += gy
        else:
            px, pcx, py, pcy = h[k, 0], h[k, 1], h[k, 2], h[k, 3]
            sx, cx = px * c1x + pcx * s1x, pcx * c1x - px * s1x
            sy, cy = py * c1y + pcy * s1y, pcy * c1y - py * s1y
        gr = gx * rho[k]
        a += gx * cx
        b += gx * sx
        c += gy * cy
        q += gy * sy
        e += gr * sx
        f += gr * cx
        if two:
            sx, cx = sx * c1x + cx * s1x, cx * c1x - sx * s1x
            sy, cy = sy * c1y + cy * s1y, cy * c1y - sy * s1y
            a2 += gx * cx
            b2 += gx * sx
            c2 += gy * cy
            q2 += gy * sy
            e2 += gr * sx
            f2 += gr * cx
        if more:
            h[k, 0] = sx
            h[k, 1] = cx
            h[k, 2] = sy
            h[k, 3] = cy
    sums[g, 0], sums[g, 1], sums[g, 2], sums[g, 3], sums[g, 4], sums[g, 5] = a, b, c, q, e, f
    if two:
        sums[g + 1, 0], sums[g + 1, 1], sums[g + 1, 2] = a2, b2, c2
        sums[g + 1, 3], sums[g + 1, 4], sums[g + 1, 5] = q2, e2, f2
    if first:
        total[0] = tx
        total[1] = ty


@njit(cache=True, nogil=True)
def vjp_sums(xs, xc, ys, yc, fx, rho, cot, d, trig):
    """sum_k cot_k . d c^(d)(rho_k)/dz in the internal layout; ``trig`` the fundamental's
    ``sin, cos`` at the points (as :func:`eval_pair`), or empty (computed here).

    With ``t = w rho`` (``w = 2 pi g fx`` in x, ``2 pi g`` in y) both derivatives are made of
    the harmonics' sums ``A = sum gx cos tx``, ``B = sum gx sin tx``, ``C = sum gy cos ty``,
    ``D = sum gy sin ty``, ``E = sum gx rho sin tx``, ``F = sum gx rho cos tx`` (zero rows of
    ``cot`` left out), gathered two harmonics per pass over the points (:func:`_vjp_pass`),
    the sums in registers."""
    G = xs.shape[0]
    if trig.shape[0] == 0:
        trig = fundamental(fx, rho)
    h = np.empty((rho.shape[0] if G > 2 else 0, 4))
    sums = np.empty((G, 6))
    total = np.zeros(2)
    if G == 1:
        _vjp_pass(rho, cot, trig, h, 0, True, False, False, sums, total)
    elif G == 2:
        _vjp_pass(rho, cot, trig, h, 0, True, True, False, sums, total)
    else:
        _vjp_pass(rho, cot, trig, h, 0, True, True, True, sums, total)
        for g in range(2, G, 2):
            if g + 1 == G:
                _vjp_pass(rho, cot, trig, h, g, False, False, False, sums, total)
            elif g + 2 == G:
                _vjp_pass(rho, cot, trig, h, g, False, True, False, sums, total)
            else:
                _vjp_pass(rho, cot, trig, h, g, False, True, True, sums, total)
    out = np.zeros(2 + 4 * G + 1)
    if d == 0:
        out[0] = total[0]
        out[1] = total[1]
    dfx = 0.0
    for g in range(G):
        a, b, c, q, e, f = sums[g, 0], sums[g, 1], sums[g, 2], sums[g, 3], sums[g, 4], sums[g, 5]
        tg = 2.0 * np.pi * (g + 1)  # d(w_g)/d(fx); w_g = tg fx
        wx = tg * fx
        if d == 0:
            out[2 + g] = b
            out[2 + G + g] = a
            out[2 + 2 * G + g] = q
            out[2 + 3 * G + g] = c
            dfx += tg * (xs[g] * f - xc[g] * e)
        else:
            out[2 + g] = wx * a
            out[2 + G + g] = -(wx * b)
            out[2 + 2 * G + g] = tg * c
            out[2 + 3 * G + g] = -(tg * q)
            dfx += tg * (xs[g] * a - xc[g] * b) - wx * tg * (xs[g] * e + xc[g] * f)
    out[-1] = dfx
    return out


NO_TRIG = np.zeros((0, 4))
