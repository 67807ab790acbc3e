"""Closed periodic cubic splines through K control points.

Beyond the thesis: a low-order Fourier curve cannot express a route through many scattered
targets; an interpolating spline can, and it can be started from a tour (its control points
on the tour). The curve is linear in the control points: ``c(rho) = sum_i w_i(rho) P_i``
with the cardinal weights of the periodic spline on the uniform knots ``rho_i = i / K``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.linalg import solve_circulant

from .base import Array, TrajectoryFamily, _check_known, _require_int


class SplineFamily(TrajectoryFamily):
    """Parameters ``x_0, y_0, x_1, y_1, ...``: the K control points, in flight order."""

    kind = "spline"
    period = 1.0

    def __init__(self, control_points: int = 8):
        if control_points < 3:
            raise ValueError(f"control_points must be an integer >= 3 (got {control_points!r})")
        self.K = K = int(control_points)
        self.names = tuple(f"{axis}_{i}" for i in range(K) for axis in "xy")
        self.panels_per_unit = 16 * K  # 16 panels per knot interval, aligned with the knots
        h = 1.0 / K
        # second derivatives at the knots, M = C @ P: M_{i-1} + 4 M_i + M_{i+1} = 6/h^2 (D2 P)_i
        col_a = np.zeros(K)
        col_a[0], col_a[1], col_a[-1] = 4.0, 1.0, 1.0
        d2 = np.zeros((K, K))
        for i in range(K):
            d2[i, (i - 1) % K] += 1.0
            d2[i, i] -= 2.0
            d2[i, (i + 1) % K] += 1.0
        self._C = solve_circulant(col_a, 6.0 / h**2 * d2)

    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        return ("control_points",)

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> SplineFamily:
        _check_known(options, cls.option_names(), cls.kind)
        return cls(control_points=_require_int(options, "control_points", 8, 3))

    def weights(self, rho: Array, d: int = 0) -> Array:
        """Cardinal weights ``w_i`` of the ``d``-th ``rho``-derivative, shape ``(len(rho), K)``."""
        K, h = self.K, 1.0 / self.K
        rho = np.atleast_1d(np.asarray(rho, dtype=float))
        s = rho * K
        seg = np.floor(s)
        t = s - seg
        j = seg.astype(np.int64) % K
        j1 = (j + 1) % K
        u = 1.0 - t
        if d == 0:
            cj, cj1 = u, t
            mj, mj1 = h * h / 6 * (u**3 - u), h * h / 6 * (t**3 - t)
        elif d == 1:
            cj, cj1 = -np.ones_like(t) / h, np.ones_like(t) / h
            mj, mj1 = -h / 6 * (3 * u**2 - 1), h / 6 * (3 * t**2 - 1)
        elif d == 2:
            cj, cj1 = np.zeros_like(t), np.zeros_like(t)
            mj, mj1 = u, t
        else:
            raise ValueError("d must be 0, 1 or 2")
        w = mj[:, None] * self._C[j] + mj1[:, None] * self._C[j1]
        rows = np.arange(len(rho))
        w[rows, j] += cj
        w[rows, j1] += cj1
        return w

    def curve(self, z: Array, rho: Array, d: int = 0) -> Array:
        pts = np.asarray(z, dtype=float).reshape(self.K, 2)
        out = self.weights(rho, d) @ pts
        return out.reshape(np.shape(rho) + (2,))

    def jacobian(self, z: Array, rho: Array, d: int = 0) -> Array:
        if d not in (0, 1):
            raise ValueError("d must be 0 or 1")
        w = self.weights(rho, d)
        jac = np.zeros((w.shape[0], 2, 2 * self.K))
        jac[:, 0, 0::2] = w
        jac[:, 1, 1::2] = w
        return jac.reshape(np.shape(rho) + (2, 2 * self.K))

    def vjp(self, z: Array, rho: Array, cotangent: Array, d: int = 0,
            aux: Array | None = None) -> Array:
        if d not in (0, 1):
            raise ValueError("d must be 0 or 1")
        rho = np.asarray(rho, dtype=float).ravel()
        cot = np.asarray(cotangent, dtype=float).reshape(-1, 2)
        out = np.zeros((self.K, 2))
        for s in range(0, rho.size, 16384):
            out += self.weights(rho[s : s + 16384], d).T @ cot[s : s + 16384]
        return out.ravel()

    def bounds(self, width: float, height: float) -> tuple[Array, Array]:
        lo = np.zeros(2 * self.K)
        hi = np.tile([width, height], self.K)
        return lo, hi

    def default(self, width: float, height: float, rng: np.random.Generator) -> Array:
        """Control points on a random ellipse well inside the mission (the spline overshoots
        its control points a little, so they keep a margin)."""
        cx = rng.uniform(0.4, 0.6) * width
        cy = rng.uniform(0.4, 0.6) * height
        rx = rng.uniform(0.4, 0.7) * min(cx, width - cx)
        ry = rng.uniform(0.4, 0.7) * min(cy, height - cy)
        th0 = rng.uniform(0, 2 * np.pi)  # drawn first: keeps the seeded starts as they were
        th = th0 + rng.choice([-1.0, 1.0]) * 2 * np.pi * np.arange(self.K) / self.K
        pts = np.column_stack([cx + rx * np.cos(th), cy + ry * np.sin(th)])
        return pts.ravel()
