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
from typing import Any

import numpy as np
from numba import njit

from .base import Array, TrajectoryFamily, _check_known, _require_int

TWO_PI = 2.0 * np.pi


@njit(cache=True)
def _eval(x0, y0, xs, xc, ys, yc, fx, rho, d):
    """The d-th rho-derivative at every rho; harmonics by the angle-addition recurrence."""
    G = xs.shape[0]
    out = np.empty((rho.shape[0], 2))
    for k in range(rho.shape[0]):
        ax = 2.0 * np.pi * fx * rho[k]
        ay = 2.0 * np.pi * rho[k]
        s1x, c1x, s1y, c1y = np.sin(ax), np.cos(ax), np.sin(ay), np.cos(ay)
        sx, cx, sy, cy = s1x, c1x, s1y, c1y
        vx = x0 if d == 0 else 0.0
        vy = y0 if d == 0 else 0.0
        for g in range(G):
            wx = 2.0 * np.pi * (g + 1) * fx
            wy = 2.0 * np.pi * (g + 1)
            if d == 0:
                vx += xs[g] * sx + xc[g] * cx
                vy += ys[g] * sy + yc[g] * cy
            elif d == 1:
                vx += wx * (xs[g] * cx - xc[g] * sx)
                vy += wy * (ys[g] * cy - yc[g] * sy)
            else:
                vx -= wx * wx * (xs[g] * sx + xc[g] * cx)
                vy -= wy * wy * (ys[g] * sy + yc[g] * cy)
            sx, cx = sx * c1x + cx * s1x, cx * c1x - sx * s1x
            sy, cy = sy * c1y + cy * s1y, cy * c1y - sy * s1y
        out[k, 0] = vx
        out[k, 1] = vy
    return out


@njit(cache=True)
def _eval_pair(x0, y0, xs, xc, ys, yc, fx, rho):
    """Position and first rho-derivative at every rho in one pass (shared harmonics), and the
    fundamental's ``sin, cos`` of both axes, ``trig[k] = (s1x, c1x, s1y, c1y)``."""
    G = xs.shape[0]
    pos = np.empty((rho.shape[0], 2))
    vel = np.empty((rho.shape[0], 2))
    trig = np.empty((rho.shape[0], 4))
    for k in range(rho.shape[0]):
        ax = 2.0 * np.pi * fx * rho[k]
        ay = 2.0 * np.pi * rho[k]
        s1x, c1x, s1y, c1y = np.sin(ax), np.cos(ax), np.sin(ay), np.cos(ay)
        trig[k, 0] = s1x
        trig[k, 1] = c1x
        trig[k, 2] = s1y
        trig[k, 3] = c1y
        sx, cx, sy, cy = s1x, c1x, s1y, c1y
        px = x0
        py = y0
        vx = 0.0
        vy = 0.0
        for g in range(G):
            wx = 2.0 * np.pi * (g + 1) * fx
            wy = 2.0 * np.pi * (g + 1)
            px += xs[g] * sx + xc[g] * cx
            py += ys[g] * sy + yc[g] * cy
            vx += wx * (xs[g] * cx - xc[g] * sx)
            vy += wy * (ys[g] * cy - yc[g] * sy)
            sx, cx = sx * c1x + cx * s1x, cx * c1x - sx * s1x
            sy, cy = sy * c1y + cy * s1y, cy * c1y - sy * s1y
        pos[k, 0] = px
        pos[k, 1] = py
        vel[k, 0] = vx
        vel[k, 1] = vy
    return pos, vel, trig


@njit(cache=True)
def _tangent_panels(xs, xc, ys, yc, fx, first, count, h, nodes):
    """c' at ``rho = (j + nodes[i]) h``, ``j = first .. first + count - 1``, and the
    fundamental's ``sin, cos`` there (as :func:`_eval_pair`). The angles are the panel's
    start plus the node's offset, added with the angle-addition formulas: four sines and
    cosines per panel and per node offset instead of four per node."""
    G = xs.shape[0]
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
    vel = np.empty((count, n_nodes, 2))
    trig = np.empty((count, n_nodes, 4))
    for p in range(count):
        start = (first + p) * h
        ax = 2.0 * np.pi * fx * start
        ay = 2.0 * np.pi * start
        sbx, cbx, sby, cby = np.sin(ax), np.cos(ax), np.sin(ay), np.cos(ay)
        for i in range(n_nodes):
            s1x = sbx * ocx[i] + cbx * osx[i]
            c1x = cbx * ocx[i] - sbx * osx[i]
            s1y = sby * ocy[i] + cby * osy[i]
            c1y = cby * ocy[i] - sby * osy[i]
            trig[p, i, 0] = s1x
            trig[p, i, 1] = c1x
            trig[p, i, 2] = s1y
            trig[p, i, 3] = c1y
            sx, cx, sy, cy = s1x, c1x, s1y, c1y
            vx = 0.0
            vy = 0.0
            for g in range(G):
                wx = 2.0 * np.pi * (g + 1) * fx
                wy = 2.0 * np.pi * (g + 1)
                vx += wx * (xs[g] * cx - xc[g] * sx)
                vy += wy * (ys[g] * cy - yc[g] * sy)
                sx, cx = sx * c1x + cx * s1x, cx * c1x - sx * s1x
                sy, cy = sy * c1y + cy * s1y, cy * c1y - sy * s1y
            vel[p, i, 0] = vx
            vel[p, i, 1] = vy
    return vel, trig.reshape(count * n_nodes, 4)


@njit(cache=True)
def _vjp(xs, xc, ys, yc, fx, rho, cot, d, trig):
    """sum_k cot_k . d c^(d)(rho_k)/dz in the internal layout; ``trig`` the fundamental's
    ``sin, cos`` at the points (as :func:`_eval_pair`), or empty (computed here)."""
    G = xs.shape[0]
    out = np.zeros(2 + 4 * G + 1)
    cached = trig.shape[0] > 0
    for k in range(rho.shape[0]):
        gx = cot[k, 0]
        gy = cot[k, 1]
        if gx == 0.0 and gy == 0.0:
            continue
        if cached:
            s1x, c1x, s1y, c1y = trig[k, 0], trig[k, 1], trig[k, 2], trig[k, 3]
        else:
            ax = 2.0 * np.pi * fx * rho[k]
            ay = 2.0 * np.pi * rho[k]
            s1x, c1x, s1y, c1y = np.sin(ax), np.cos(ax), np.sin(ay), np.cos(ay)
        sx, cx, sy, cy = s1x, c1x, s1y, c1y
        dfx = 0.0
        if d == 0:
            out[0] += gx
            out[1] += gy
        for g in range(G):
            tg = 2.0 * np.pi * (g + 1)  # d(w_g)/d(fx); w_g = tg fx
            wx = tg * fx
            if d == 0:
                out[2 + g] += gx * sx
                out[2 + G + g] += gx * cx
                out[2 + 2 * G + g] += gy * sy
                out[2 + 3 * G + g] += gy * cy
                dfx += tg * rho[k] * (xs[g] * cx - xc[g] * sx)
            else:
                out[2 + g] += gx * wx * cx
                out[2 + G + g] -= gx * wx * sx
                out[2 + 2 * G + g] += gy * tg * cy
                out[2 + 3 * G + g] -= gy * tg * sy
                dfx += (tg * (xs[g] * cx - xc[g] * sx)
                        - wx * tg * rho[k] * (xs[g] * sx + xc[g] * cx))
            sx, cx = sx * c1x + cx * s1x, cx * c1x - sx * s1x
            sy, cy = sy * c1y + cy * s1y, cy * c1y - sy * s1y
        out[-1] += gx * dfx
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
        _check_known(options, cls.option_names(), cls.kind)
        return cls(order=_require_int(options, "order", 1, 1))

    # -- internal layout ----------------------------------------------------------------
    def _split(self, z: Array):
        G = self.order
        z = np.asarray(z, dtype=float)
        return (z[0], z[1], z[2 : 2 + G], z[2 + G : 2 + 2 * G], z[2 + 2 * G : 2 + 3 * G],
                z[2 + 3 * G : 2 + 4 * G], z[2 + 4 * G])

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

    def curve_and_tangent(self, z: Array, rho: Array) -> tuple[Array, Array, Array]:
        rho = np.asarray(rho, dtype=float)
        pos, vel, trig = _eval_pair(*self._coefficients(z), np.ascontiguousarray(rho.ravel()))
        return pos.reshape(rho.shape + (2,)), vel.reshape(rho.shape + (2,)), trig

    def tangent_on_panels(self, z: Array, first: int, count: int, h: float,
                          nodes: Array) -> tuple[Array, Array]:
        _, _, xs, xc, ys, yc, fx = self._coefficients(z)
        return _tangent_panels(xs, xc, ys, yc, fx, int(first), int(count), float(h),
                               np.ascontiguousarray(nodes, dtype=float))

    def jacobian(self, z: Array, rho: Array, d: int = 0) -> Array:
        G = self.order
        x0, y0, xs, xc, ys, yc, fx = self._split(z)
        rho = np.asarray(rho, dtype=float)
        wx = TWO_PI * self._g * fx
        wy = TWO_PI * self._g
        tx = np.multiply.outer(rho, wx)
        ty = np.multiply.outer(rho, wy)
        sx, cx, sy, cy = np.sin(tx), np.cos(tx), np.sin(ty), np.cos(ty)
        dtx = np.multiply.outer(rho, TWO_PI * self._g)  # d(tx)/d(fx)
        jac = np.zeros(rho.shape + (2, self.size))
        ixs, ixc = slice(2, 2 + G), slice(2 + G, 2 + 2 * G)
        iys, iyc = slice(2 + 2 * G, 2 + 3 * G), slice(2 + 3 * G, 2 + 4 * G)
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
