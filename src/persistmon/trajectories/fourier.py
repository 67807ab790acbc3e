"""Fourier-series trajectories (thesis eq. 3.3-3.4).

Public (thesis) form, order G, with ``fy = 1``::

    x = ax_0 + sum_g ax_g sin(2 pi g fx rho + phx_g)
    y = ay_0 + sum_g ay_g sin(2 pi g    rho + phy_g)

Amplitude-and-phase is singular at zero amplitude (the phase has no effect there), so the
internal coordinates are the sine/cosine form ``ax_g sin(t + ph) = xs_g sin t + xc_g cos t``
with ``xs_g = ax_g cos ph``, ``xc_g = ax_g sin ph``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np
from numba import njit

from ..tours import closed_cumulative, closed_polyline_resample
from ..workspace import Workspace, take
from .base import FIT_SAMPLES, VERTEX_WEIGHT, Array, TrajectoryFamily, check_known, require_int

TWO_PI = 2.0 * np.pi


class FourierLayout(NamedTuple):
    """Where the parts of a Fourier series' internal ``z`` (order ``G``) lie: the centre
    ``x0, y0``, the harmonics' sine and cosine coefficients per axis (``G`` each) and ``fx``;
    ``size = 2 + 4 G + 1``. The only place that knows the order of the parameters."""

    x0: int
    y0: int
    xs: slice
    xc: slice
    ys: slice
    yc: slice
    fx: int
    size: int


def fourier_layout(order: int) -> FourierLayout:
    """The :class:`FourierLayout` of order ``order``."""
    G = int(order)
    return FourierLayout(0, 1, slice(2, 2 + G), slice(2 + G, 2 + 2 * G),
                         slice(2 + 2 * G, 2 + 3 * G), slice(2 + 3 * G, 2 + 4 * G), 2 + 4 * G,
                         3 + 4 * G)


def polyline_harmonics(verts: Array, order: int, offset: float,
                       vertex_weight: float = 0.0) -> tuple[Array, Array]:
    """Least-squares ``[c0, s_1..G, c_1..G]`` per axis, shape ``(1 + 2G, 2)``, of the closed
    polyline against ``u``, its arc-length fraction from ``offset``; the vertices (targets)
    weigh ``vertex_weight`` in all against 1 for the whole polyline. Returns the harmonics
    and the resampled polyline."""
    count = max(FIT_SAMPLES, 32 * order)
    u = np.arange(count) / count
    pts = closed_polyline_resample(verts, count, offset)
    weight = np.full(count, 1.0 / count)
    if vertex_weight > 0.0 and len(verts) > 1:
        cum = closed_cumulative(verts)
        u = np.concatenate([u, (cum[:-1] / cum[-1] - offset) % 1.0])
        pts = np.concatenate([pts, verts])
        weight = np.concatenate([weight, np.full(len(verts), vertex_weight / len(verts))])
    g = np.arange(1, order + 1)
    arg = TWO_PI * np.outer(u, g)
    design = np.column_stack([np.ones(u.size), np.sin(arg), np.cos(arg)])
    root = np.sqrt(weight)[:, None]
    coef, *_ = np.linalg.lstsq(design * root, pts * root, rcond=None)
    return coef, pts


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
def _fundamental(fx, rho):
    """``trig`` (as :func:`_eval_pair`) at every rho."""
    return _fundamental_into(fx, rho, np.empty((rho.shape[0], 4)))


@njit(cache=True, nogil=True)
def _fundamental_into(fx, rho, trig):
    """:func:`_fundamental` into ``trig``."""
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
    w[g, 3] cos ty_g)`` at the points of ``trig`` (the fundamental, as :func:`_eval_pair`),
    the harmonics ``tx_g = g tx_1`` by the angle-addition recurrence; the same with ``w2``
    (and no ``x0, y0``) into ``out2`` unless it is empty. Two harmonics per pass over the
    points (:func:`_series_pass`)."""
    if out2.shape[0] > 0:
        _series_passes(trig, w, x0, y0, out, w2, out2, True)
    else:
        _series_passes(trig, w, x0, y0, out, w2, out2, False)


@njit(cache=True, nogil=True)
def _eval(x0, y0, xs, xc, ys, yc, fx, rho, d):
    """The d-th rho-derivative at every rho; the fundamental as :func:`_fundamental`, the
    harmonics as :func:`_series` (the same values as :func:`_eval_pair`)."""
    trig = _fundamental(fx, rho)
    w = _weights(xs, xc, ys, yc, fx, d)
    out = np.empty((rho.shape[0], 2))
    if d == 0:
        _series(trig, w, x0, y0, out, np.empty((0, 2)), w)
    else:
        _series(trig, w, 0.0, 0.0, out, np.empty((0, 2)), w)
    return out


@njit(cache=True, nogil=True)
def _eval_pair(x0, y0, xs, xc, ys, yc, fx, rho, pos, vel, trig):
    """Position and first rho-derivative at every rho in one pass (shared harmonics), and the
    fundamental's ``sin, cos`` of both axes, ``trig[k] = (s1x, c1x, s1y, c1y)`` (as
    :func:`_fundamental`), into the arrays given."""
    _fundamental_into(fx, rho, trig)
    # d as an int64 (a literal 0 or 1 would compile _weights twice more, once per value)
    _series(trig, _weights(xs, xc, ys, yc, fx, np.int64(0)), x0, y0, pos, vel,
            _weights(xs, xc, ys, yc, fx, np.int64(1)))
    return pos, vel, trig


@njit(cache=True, nogil=True)
def _tangent_panels(xs, xc, ys, yc, fx, first, count, h, nodes, vel, trig):
    """c' at ``rho = (j + nodes[i]) h``, ``j = first .. first + count - 1``, and the
    fundamental's ``sin, cos`` there (as :func:`_eval_pair`). The angles are the panel's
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
    w = _weights(xs, xc, ys, yc, fx, np.int64(1))  # int64, as in _eval_pair
    _series(trig, w, 0.0, 0.0, vel, np.empty((0, 2)), w)
    return vel.reshape(count, n_nodes, 2), trig


@njit(cache=True, nogil=True, inline="always")
def _vjp_pass(rho, cot, trig, h, g, first, two, more, sums, total):
    """One pass of :func:`_vjp` over the points: the sums of harmonic ``g + 1`` (and of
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
def _vjp(xs, xc, ys, yc, fx, rho, cot, d, trig):
    """sum_k cot_k . d c^(d)(rho_k)/dz in the internal layout; ``trig`` the fundamental's
    ``sin, cos`` at the points (as :func:`_eval_pair`), or empty (computed here).

    With ``t = w rho`` (``w = 2 pi g fx`` in x, ``2 pi g`` in y) both derivatives are made of
    the harmonics' sums ``A = sum gx cos tx``, ``B = sum gx sin tx``, ``C = sum gy cos ty``,
    ``D = sum gy sin ty``, ``E = sum gx rho sin tx``, ``F = sum gx rho cos tx`` (zero rows of
    ``cot`` left out), gathered two harmonics per pass over the points (:func:`_vjp_pass`),
    the sums in registers."""
    G = xs.shape[0]
    if trig.shape[0] == 0:
        trig = _fundamental(fx, rho)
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


_NO_TRIG = np.zeros((0, 4))


class FourierFamily(TrajectoryFamily):
    """Fourier series of order ``G`` per axis; parameters ``ax_0, ay_0, ax_g, ay_g, phx_g,
    phy_g, fx`` (public) or ``ax_0, ay_0, xs_g, xc_g, ys_g, yc_g, fx`` (internal)."""

    kind = "fourier"
    period = None  # fx is a free parameter: the curve is periodic only for rational fx

    def __init__(self, order: int = 1, fx_bounds: tuple[float, float] = (0.25, 3.0)):
        if order < 1:
            raise ValueError(f"order must be an integer >= 1 (got {order!r})")
        self.order = G = int(order)
        self.layout = fourier_layout(G)
        self.fx_bounds = (float(fx_bounds[0]), float(fx_bounds[1]))
        g = range(1, G + 1)
        self.names = (
            ("ax_0", "ay_0")
            + tuple(f"xs_{i}" for i in g)
            + tuple(f"xc_{i}" for i in g)
            + tuple(f"ys_{i}" for i in g)
            + tuple(f"yc_{i}" for i in g)
            + ("fx",)
        )
        self.public_names = (
            ("ax_0", "ay_0")
            + tuple(f"ax_{i}" for i in g)
            + tuple(f"ay_{i}" for i in g)
            + tuple(f"phx_{i}" for i in g)
            + tuple(f"phy_{i}" for i in g)
            + ("fx",)
        )
        # ||c'|| carries frequencies up to about 2 G max(fx, 1) per unit of rho: 16 panels
        # (128 nodes) per highest harmonic resolve it, and sharp turns where ||c'|| dips.
        self.panels_per_unit = int(16 * G * max(1.0, self.fx_bounds[1]))
        self._g = np.arange(1, G + 1, dtype=float)

    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        return ("order",)

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> FourierFamily:
        check_known(options, cls.option_names(), cls.kind)
        return cls(order=require_int(options, "order", 1, 1))

    # -- internal layout ----------------------------------------------------------------
    def _split(self, z: Array):
        lay = self.layout
        z = np.asarray(z, dtype=float)
        return z[lay.x0], z[lay.y0], z[lay.xs], z[lay.xc], z[lay.ys], z[lay.yc], z[lay.fx]

    def pack(self, x0: float, y0: float, xs: Array, xc: Array, ys: Array, yc: Array,
             fx: float) -> Array:
        """Internal ``z`` of the parts :meth:`_split` returns (the inverse of it)."""
        return np.concatenate([[x0, y0], xs, xc, ys, yc, [fx]])

    def from_harmonics(self, coef: Array, shift: float = 0.0) -> Array:
        """Internal parameters (``fx = 1``) of ``rho -> c(rho + shift)``, ``c`` the curve of
        the harmonics ``coef`` (``(1 + 2G, 2)``: per axis ``[c0, s_1..G, c_1..G]``, the
        layout of :func:`polyline_harmonics`)."""
        order = self.order
        ph = TWO_PI * np.arange(1, order + 1) * shift
        cos, sin = np.cos(ph), np.sin(ph)
        parts = []
        for axis in range(2):
            s, c = coef[1 : 1 + order, axis], coef[1 + order :, axis]
            parts += [s * cos - c * sin, s * sin + c * cos]
        return self.pack(coef[0, 0], coef[0, 1], *parts, 1.0)

    # -- fits and transforms ------------------------------------------------------------
    def fit_polyline(self, waypoints: Array, width: float, height: float, offset: float = 0.0,
                     *, hit_targets: bool = False, obstacles: Array | None = None,
                     clearance: float = 0.0) -> Array:
        """A least-squares fit of the harmonics (``fx = 1``) to the polyline by arc length
        (:func:`polyline_harmonics`), kept inside."""
        verts = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        coef, _ = polyline_harmonics(verts, self.order, offset,
                                     VERTEX_WEIGHT if hit_targets else 0.0)
        G = self.order
        x, y = coef[:, 0], coef[:, 1]
        z = self.pack(x[0], y[0], x[1 : 1 + G], x[1 + G :], y[1 : 1 + G], y[1 + G :], 1.0)
        return self.keep_inside(z, width, height)

    def hit_targets_changes_fit(self, waypoints: Array) -> bool:
        return True

    def transformed(self, z: Array, scale: Array, centre: Array, shift: Array) -> Array:
        """Exact: the centre moves, the harmonics of each axis scale."""
        z = np.array(z, dtype=float)
        lay = self.layout
        z[:2] = centre + scale * (z[:2] - centre) + shift
        z[lay.xs.start : lay.xc.stop] *= scale[0]
        z[lay.ys.start : lay.yc.stop] *= scale[1]
        return z

    def shifted(self, z: Array, rho0: float) -> Array:
        """Exact: each harmonic's sine and cosine coefficients turn by its phase advance."""
        lay = self.layout
        g = np.arange(1, self.order + 1)
        z = np.array(z, dtype=float)
        fx = z[lay.fx]
        for s_idx, c_idx, freq in ((lay.xs, lay.xc, fx), (lay.ys, lay.yc, 1.0)):
            b = TWO_PI * g * freq * rho0
            s, c = z[s_idx].copy(), z[c_idx].copy()
            # s sin(a + b) + c cos(a + b) = (s cos b - c sin b) sin a + (s sin b + c cos b) cos a
            z[s_idx] = s * np.cos(b) - c * np.sin(b)
            z[c_idx] = s * np.sin(b) + c * np.cos(b)
        return z

    def curve(self, z: Array, rho: Array, d: int = 0) -> Array:
        if d not in (0, 1, 2):
            raise ValueError("d must be 0, 1 or 2")
        x0, y0, xs, xc, ys, yc, fx = self._split(z)
        rho = np.asarray(rho, dtype=float)
        out = _eval(float(x0), float(y0), np.ascontiguousarray(xs), np.ascontiguousarray(xc),
                    np.ascontiguousarray(ys), np.ascontiguousarray(yc), float(fx),
                    np.ascontiguousarray(rho.ravel()), d)
        return out.reshape(rho.shape + (2,))

    def _coefficients(self, z: Array):
        x0, y0, xs, xc, ys, yc, fx = self._split(z)
        return (float(x0), float(y0), np.ascontiguousarray(xs), np.ascontiguousarray(xc),
                np.ascontiguousarray(ys), np.ascontiguousarray(yc), float(fx))

    def curve_and_tangent(self, z: Array, rho: Array,
                          work: Workspace | None = None) -> tuple[Array, Array, Array]:
        rho = np.asarray(rho, dtype=float)
        n = rho.size
        pos, vel, trig = _eval_pair(*self._coefficients(z), np.ascontiguousarray(rho.ravel()),
                                    take(work, "position", (n, 2)),
                                    take(work, "velocity", (n, 2)), take(work, "trig", (n, 4)))
        return pos.reshape(rho.shape + (2,)), vel.reshape(rho.shape + (2,)), trig

    def tangent_on_panels(self, z: Array, first: int, count: int, h: float,
                          nodes: Array, work: Workspace | None = None) -> tuple[Array, Array]:
        _, _, xs, xc, ys, yc, fx = self._coefficients(z)
        nodes = np.ascontiguousarray(nodes, dtype=float)
        n = int(count) * nodes.shape[0]
        vel, trig = _tangent_panels(xs, xc, ys, yc, fx, int(first), int(count), float(h), nodes,
                                    take(work, "node_velocity", (n, 2)),
                                    take(work, "node_trig", (n, 4)))
        return vel, trig

    def jacobian(self, z: Array, rho: Array, d: int = 0) -> Array:
        x0, y0, xs, xc, ys, yc, fx = self._split(z)
        rho = np.asarray(rho, dtype=float)
        wx = TWO_PI * self._g * fx
        wy = TWO_PI * self._g
        tx = np.multiply.outer(rho, wx)
        ty = np.multiply.outer(rho, wy)
        sx, cx, sy, cy = np.sin(tx), np.cos(tx), np.sin(ty), np.cos(ty)
        dtx = np.multiply.outer(rho, TWO_PI * self._g)  # d(tx)/d(fx)
        jac = np.zeros(rho.shape + (2, self.size))
        ixs, ixc, iys, iyc = self.layout.xs, self.layout.xc, self.layout.ys, self.layout.yc
        if d == 0:
            jac[..., 0, 0] = 1.0
            jac[..., 1, 1] = 1.0
            jac[..., 0, ixs] = sx
            jac[..., 0, ixc] = cx
            jac[..., 1, iys] = sy
            jac[..., 1, iyc] = cy
            jac[..., 0, -1] = (cx * dtx) @ xs - (sx * dtx) @ xc
        elif d == 1:
            jac[..., 0, ixs] = cx * wx
            jac[..., 0, ixc] = -sx * wx
            jac[..., 1, iys] = cy * wy
            jac[..., 1, iyc] = -sy * wy
            # x' = sum w (xs cos t - xc sin t); w = 2 pi g fx and t = w rho both move with fx
            dw = TWO_PI * self._g
            jac[..., 0, -1] = (cx @ (dw * xs) - sx @ (dw * xc)
                               - (sx * dtx) @ (wx * xs) - (cx * dtx) @ (wx * xc))
        else:
            raise ValueError("d must be 0 or 1")
        return jac

    def vjp(self, z: Array, rho: Array, cotangent: Array, d: int = 0,
            aux: Array | None = None) -> Array:
        if d not in (0, 1):
            raise ValueError("d must be 0 or 1")
        _, _, xs, xc, ys, yc, fx = self._coefficients(z)
        rho = np.ascontiguousarray(np.asarray(rho, dtype=float).ravel())
        cot = np.ascontiguousarray(np.asarray(cotangent, dtype=float).reshape(-1, 2))
        trig = _NO_TRIG if aux is None else np.ascontiguousarray(aux, dtype=float).reshape(-1, 4)
        if trig.shape[0] not in (0, rho.shape[0]):
            raise ValueError("aux must have one row per point")
        return _vjp(xs, xc, ys, yc, fx, rho, cot, d, trig)

    def bounds(self, width: float, height: float) -> tuple[Array, Array]:
        G = self.order
        lo = np.concatenate([[0.0, 0.0], np.full(2 * G, -width / 2), np.full(2 * G, -height / 2),
                             [self.fx_bounds[0]]])
        hi = np.concatenate([[width, height], np.full(2 * G, width / 2), np.full(2 * G, height / 2),
                             [self.fx_bounds[1]]])
        return lo, hi

    def default(self, width: float, height: float, rng: np.random.Generator) -> Array:
        """A random ellipse-like start (first harmonic, quarter-phase apart) inside the mission,
        small higher harmonics, ``fx = 1``."""
        G = self.order
        cx = rng.uniform(0.35, 0.65) * width
        cy = rng.uniform(0.35, 0.65) * height
        room_x = min(cx, width - cx)
        room_y = min(cy, height - cy)
        ax = np.zeros(G)
        ay = np.zeros(G)
        ax[0] = rng.uniform(0.4, 0.7) * room_x
        ay[0] = rng.uniform(0.4, 0.7) * room_y
        if G > 1:
            # keep the total amplitude within the room left
            ax[1:] = rng.uniform(0.0, 0.25, G - 1) * (room_x - ax[0]) / (G - 1)
            ay[1:] = rng.uniform(0.0, 0.25, G - 1) * (room_y - ay[0]) / (G - 1)
        phase0 = rng.uniform(0, 2 * np.pi)
        phx = rng.uniform(0, 2 * np.pi, G)
        phy = rng.uniform(0, 2 * np.pi, G)
        phx[0] = phase0 + np.pi / 2
        phy[0] = phase0
        x = np.concatenate([[cx, cy], ax, ay, phx, phy, [1.0]])
        return self.to_internal(x)

    # -- public (amplitude, phase) <-> internal (sine, cosine) ---------------------------
    def to_internal(self, x: Array) -> Array:
        G = self.order
        x = np.asarray(x, dtype=float)
        ax, ay = x[2 : 2 + G], x[2 + G : 2 + 2 * G]
        phx, phy = x[2 + 2 * G : 2 + 3 * G], x[2 + 3 * G : 2 + 4 * G]
        return np.concatenate([x[:2], ax * np.cos(phx), ax * np.sin(phx),
                               ay * np.cos(phy), ay * np.sin(phy), x[-1:]])

    def to_public(self, z: Array) -> Array:
        x0, y0, xs, xc, ys, yc, fx = self._split(z)
        return np.concatenate([[x0, y0], np.hypot(xs, xc), np.hypot(ys, yc),
                               np.arctan2(xc, xs), np.arctan2(yc, ys), [fx]])

    def internal_jacobian(self, x: Array) -> Array:
        G = self.order
        x = np.asarray(x, dtype=float)
        jac = np.zeros((self.size, self.size))
        jac[0, 0] = jac[1, 1] = jac[-1, -1] = 1.0
        for axis in range(2):  # 0: x, 1: y
            amp = x[2 + axis * G : 2 + (axis + 1) * G]
            ph = x[2 + (2 + axis) * G : 2 + (3 + axis) * G]
            for g in range(G):
                ia = 2 + axis * G + g          # public amplitude index
                ip = 2 + (2 + axis) * G + g    # public phase index
                js = 2 + 2 * axis * G + g      # internal sine index
                jc = 2 + (2 * axis + 1) * G + g  # internal cosine index
                jac[js, ia] = np.cos(ph[g])
                jac[js, ip] = -amp[g] * np.sin(ph[g])
                jac[jc, ia] = np.sin(ph[g])
                jac[jc, ip] = amp[g] * np.cos(ph[g])
        return jac
