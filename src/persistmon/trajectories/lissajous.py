"""Lissajous curves: ``x = cx + ax sin(2 pi p rho + phx)``, ``y = cy + ay sin(2 pi q rho + phy)``.

The integer frequencies ``p : q`` (option ``frequencies = [p, q]``, default ``[1, 2]``, a
figure eight) fix the shape's topology and keep the curve closed with period 1; centre,
amplitudes and phases are the parameters.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from ..tours import closed_polyline_resample
from .base import FIT_SAMPLES, Array, TrajectoryFamily, check_known
from .ellipse import wrap_phase

TWO_PI = 2.0 * np.pi


class LissajousFamily(TrajectoryFamily):
    """Parameters ``cx, cy, ax, ay, phx, phy``."""

    kind = "lissajous"
    names = ("cx", "cy", "ax", "ay", "phx", "phy")
    period = 1.0

    def __init__(self, frequencies: tuple[int, int] = (1, 2)):
        p, q = (int(f) for f in frequencies)
        self.frequencies = (p, q)
        self.panels_per_unit = 64 * max(p, q, 2)

    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        return ("frequencies",)

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> LissajousFamily:
        check_known(options, cls.option_names(), cls.kind)
        freq = options.get("frequencies", [1, 2])
        if (not isinstance(freq, list | tuple) or len(freq) != 2
                or any(isinstance(f, bool) or not isinstance(f, int) or f < 1 for f in freq)):
            raise ValueError(f"frequencies must be two integers >= 1 (got {freq!r})")
        return cls(frequencies=(freq[0], freq[1]))

    def _angles(self, z: Array, rho: Array):
        cx, cy, ax, ay, phx, phy = np.asarray(z, dtype=float)
        p, q = self.frequencies
        rho = np.asarray(rho, dtype=float)
        tx = TWO_PI * p * rho + phx
        ty = TWO_PI * q * rho + phy
        return cx, cy, ax, ay, TWO_PI * p, TWO_PI * q, tx, ty

    def curve(self, z: Array, rho: Array, d: int = 0) -> Array:
        cx, cy, ax, ay, wx, wy, tx, ty = self._angles(z, rho)
        out = np.empty(np.shape(rho) + (2,))
        if d == 0:
            out[..., 0] = cx + ax * np.sin(tx)
            out[..., 1] = cy + ay * np.sin(ty)
        elif d == 1:
            out[..., 0] = ax * wx * np.cos(tx)
            out[..., 1] = ay * wy * np.cos(ty)
        elif d == 2:
            out[..., 0] = -ax * wx**2 * np.sin(tx)
            out[..., 1] = -ay * wy**2 * np.sin(ty)
        else:
            raise ValueError("d must be 0, 1 or 2")
        return out

    def jacobian(self, z: Array, rho: Array, d: int = 0) -> Array:
        cx, cy, ax, ay, wx, wy, tx, ty = self._angles(z, rho)
        jac = np.zeros(np.shape(rho) + (2, 6))
        if d == 0:
            jac[..., 0, 0] = 1.0
            jac[..., 1, 1] = 1.0
            jac[..., 0, 2] = np.sin(tx)
            jac[..., 1, 3] = np.sin(ty)
            jac[..., 0, 4] = ax * np.cos(tx)
            jac[..., 1, 5] = ay * np.cos(ty)
        elif d == 1:
            jac[..., 0, 2] = wx * np.cos(tx)
            jac[..., 1, 3] = wy * np.cos(ty)
            jac[..., 0, 4] = -ax * wx * np.sin(tx)
            jac[..., 1, 5] = -ay * wy * np.sin(ty)
        else:
            raise ValueError("d must be 0 or 1")
        return jac

    def bounds(self, width: float, height: float) -> tuple[Array, Array]:
        lo = np.array([0.0, 0.0, -width / 2, -height / 2, -2 * np.pi, -2 * np.pi])
        hi = np.array([width, height, width / 2, height / 2, 2 * np.pi, 2 * np.pi])
        return lo, hi

    def default(self, width: float, height: float, rng: np.random.Generator) -> Array:
        cx = rng.uniform(0.4, 0.6) * width
        cy = rng.uniform(0.4, 0.6) * height
        ax = rng.uniform(0.5, 0.9) * min(cx, width - cx)
        ay = rng.uniform(0.5, 0.9) * min(cy, height - cy)
        return np.array([cx, cy, ax, ay, rng.uniform(-np.pi, np.pi), rng.uniform(-np.pi, np.pi)])

    # -- fits and transforms ------------------------------------------------------------
    def fit_polyline(self, waypoints: Array, width: float, height: float, offset: float = 0.0,
                     *, hit_targets: bool = False, obstacles: Array | None = None,
                     clearance: float = 0.0) -> Array:
        """Centre and amplitudes from the polyline's box; each phase by a grid search (the
        squared distance to the arc-length resampled polyline separates into x and y
        parts); kept inside."""
        verts = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        count = FIT_SAMPLES
        u = np.arange(count) / count
        pts = closed_polyline_resample(verts, count, offset)
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        centre = (lo + hi) / 2
        amp = np.maximum((hi - lo) / 2, 1e-9)
        phases = np.linspace(-np.pi, np.pi, 720, endpoint=False)
        best = []
        for axis, freq in enumerate(self.frequencies):
            curve = centre[axis] + amp[axis] * np.sin(TWO_PI * freq * u[None, :]
                                                      + phases[:, None])
            err = ((curve - pts[None, :, axis]) ** 2).sum(axis=1)
            best.append(phases[int(np.argmin(err))])
        z = np.array([centre[0], centre[1], amp[0], amp[1], best[0], best[1]])
        return self.keep_inside(z, width, height)

    def hit_targets_changes_fit(self, waypoints: Array) -> bool:
        return False  # the box and the phases do not weigh the vertices

    def transformed(self, z: Array, scale: Array, centre: Array, shift: Array) -> Array:
        """Exact: the centre moves, the amplitudes scale."""
        z = np.array(z, dtype=float)
        z[:2] = centre + scale * (z[:2] - centre) + shift
        z[2:4] *= scale
        return z

    def shifted(self, z: Array, rho0: float) -> Array:
        """Exact: both phases advance (wrapped into ``[-pi, pi)``)."""
        z = np.array(z, dtype=float)
        p, q = self.frequencies
        z[4] = wrap_phase(z[4] + TWO_PI * p * rho0)
        z[5] = wrap_phase(z[5] + TWO_PI * q * rho0)
        return z
