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

from ..tours import closed_cumulative, closed_polyline_resample
from ..workspace import Workspace, take
from .base import FIT_SAMPLES, VERTEX_WEIGHT, Array, TrajectoryFamily, check_known, require_int
from .fourier_kernels import NO_TRIG, eval_curve, eval_pair, tangent_panels, vjp_sums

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
        out = eval_curve(float(x0), float(y0), np.ascontiguousarray(xs), np.ascontiguousarray(xc),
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
        pos, vel, trig = eval_pair(*self._coefficients(z), np.ascontiguousarray(rho.ravel()),
                                    take(work, "position", (n, 2)),
                                    take(work, "velocity", (n, 2)), take(work, "trig", (n, 4)))
        return pos.reshape(rho.shape + (2,)), vel.reshape(rho.shape + (2,)), trig

    def tangent_on_panels(self, z: Array, first: int, count: int, h: float,
                          nodes: Array, work: Workspace | None = None) -> tuple[Array, Array]:
        _, _, xs, xc, ys, yc, fx = self._coefficients(z)
        nodes = np.ascontiguousarray(nodes, dtype=float)
        n = int(count) * nodes.shape[0]
        vel, trig = tangent_panels(xs, xc, ys, yc, fx, int(first), int(count), float(h), nodes,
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
        trig = NO_TRIG if aux is None else np.ascontiguousarray(aux, dtype=float).reshape(-1, 4)
        if trig.shape[0] not in (0, rho.shape[0]):
            raise ValueError("aux must have one row per point")
        return vjp_sums(xs, xc, ys, yc, fx, rho, cot, d, trig)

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
