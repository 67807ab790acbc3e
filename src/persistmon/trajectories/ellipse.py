"""Ellipses (Lin & Cassandras, 2015): centre, semi-axes, rotation and starting phase.

``c(rho) = (cx, cy) + R(rot) (a cos(2 pi rho + phase), b sin(2 pi rho + phase))``;
a negative ``b`` flies the ellipse clockwise.
"""

from __future__ import annotations

import numpy as np

from .base import VERTEX_WEIGHT, Array, TrajectoryFamily
from .fourier import polyline_harmonics

TWO_PI = 2.0 * np.pi


class EllipseFamily(TrajectoryFamily):
    """Parameters ``cx, cy, a, b, rot, phase``."""

    kind = "ellipse"
    names = ("cx", "cy", "a", "b", "rot", "phase")
    panels_per_unit = 128
    period = 1.0
    uniform_scale = True  # its axes are rotated

    def _parts(self, z: Array, rho: Array):
        cx, cy, a, b, rot, phase = np.asarray(z, dtype=float)
        th = TWO_PI * np.asarray(rho, dtype=float) + phase
        return cx, cy, a, b, np.cos(rot), np.sin(rot), np.cos(th), np.sin(th)

    def curve(self, z: Array, rho: Array, d: int = 0) -> Array:
        cx, cy, a, b, cr, sr, ct, st = self._parts(z, rho)
        if d == 0:
            u, v = a * ct, b * st
        elif d == 1:
            u, v = -TWO_PI * a * st, TWO_PI * b * ct
        elif d == 2:
            u, v = -(TWO_PI**2) * a * ct, -(TWO_PI**2) * b * st
        else:
            raise ValueError("d must be 0, 1 or 2")
        out = np.empty(np.shape(rho) + (2,))
        out[..., 0] = cr * u - sr * v + (cx if d == 0 else 0.0)
        out[..., 1] = sr * u + cr * v + (cy if d == 0 else 0.0)
        return out

    def jacobian(self, z: Array, rho: Array, d: int = 0) -> Array:
        cx, cy, a, b, cr, sr, ct, st = self._parts(z, rho)
        jac = np.zeros(np.shape(rho) + (2, 6))
        if d == 0:
            u, v = a * ct, b * st
            du_a, dv_b = ct, st
            du_ph, dv_ph = -a * st, b * ct
            jac[..., 0, 0] = 1.0
            jac[..., 1, 1] = 1.0
        elif d == 1:
            u, v = -TWO_PI * a * st, TWO_PI * b * ct
            du_a, dv_b = -TWO_PI * st, TWO_PI * ct
            du_ph, dv_ph = -TWO_PI * a * ct, -TWO_PI * b * st
        else:
            raise ValueError("d must be 0 or 1")
        jac[..., 0, 2] = cr * du_a
        jac[..., 1, 2] = sr * du_a
        jac[..., 0, 3] = -sr * dv_b
        jac[..., 1, 3] = cr * dv_b
        jac[..., 0, 4] = -sr * u - cr * v
        jac[..., 1, 4] = cr * u - sr * v
        jac[..., 0, 5] = cr * du_ph - sr * dv_ph
        jac[..., 1, 5] = sr * du_ph + cr * dv_ph
        return jac

    def bounds(self, width: float, height: float) -> tuple[Array, Array]:
        half = max(width, height) / 2
        lo = np.array([0.0, 0.0, -half, -half, -2 * np.pi, -2 * np.pi])
        hi = np.array([width, height, half, half, 2 * np.pi, 2 * np.pi])
        return lo, hi

    def default(self, width: float, height: float, rng: np.random.Generator) -> Array:
        cx = rng.uniform(0.35, 0.65) * width
        cy = rng.uniform(0.35, 0.65) * height
        room = min(cx, width - cx, cy, height - cy)  # rotation-proof
        a = rng.uniform(0.4, 0.9) * room
        b = rng.uniform(0.4, 0.9) * room * rng.choice([-1.0, 1.0])
        return np.array([cx, cy, a, b, rng.uniform(-np.pi, np.pi), rng.uniform(-np.pi, np.pi)])

    # -- fits and transforms ------------------------------------------------------------
    def fit_polyline(self, waypoints: Array, width: float, height: float, offset: float = 0.0,
                     *, hit_targets: bool = False, obstacles: Array | None = None,
                     clearance: float = 0.0) -> Array:
        """The first harmonic's ellipse (:func:`fit_first_harmonic`), kept inside."""
        verts = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        z = fit_first_harmonic(verts, offset, VERTEX_WEIGHT if hit_targets else 0.0)
        return self.keep_inside(z, width, height)

    def hit_targets_changes_fit(self, waypoints: Array) -> bool:
        return True

    def transformed(self, z: Array, scale: Array, centre: Array, shift: Array) -> Array:
        """Exact for a scale alike in x and y (the smaller of ``scale`` is taken)."""
        z = np.array(z, dtype=float)
        scale = np.full(2, scale.min())
        z[:2] = centre + scale * (z[:2] - centre) + shift
        z[2:4] *= scale
        return z

    def shifted(self, z: Array, rho0: float) -> Array:
        """Exact: the phase advances (wrapped into ``[-pi, pi)``, inside the bounds)."""
        z = np.array(z, dtype=float)
        z[5] = wrap_phase(z[5] + TWO_PI * rho0)
        return z


def wrap_phase(phase: float) -> float:
    """The same angle in [-pi, pi): a phase stays inside the family's bounds."""
    return float((phase + np.pi) % TWO_PI - np.pi)


def fit_first_harmonic(verts: Array, offset: float, vertex_weight: float = 0.0) -> Array:
    """The ellipse of the polyline's first harmonic (:func:`polyline_harmonics`)
    ``c0 + M (cos t, sin t)``, ``M = R(rot) diag(a, b) R(phase)``."""
    coef, _ = polyline_harmonics(verts, 1, offset, vertex_weight)
    # rows: x, y; columns: cos t, sin t
    Mx = np.array([[coef[2, 0], coef[1, 0]], [coef[2, 1], coef[1, 1]]])
    U, S, Vt = np.linalg.svd(Mx)
    du, dv = np.sign(np.linalg.det(U)), np.sign(np.linalg.det(Vt))
    du = du if du != 0 else 1.0
    dv = dv if dv != 0 else 1.0
    U = U @ np.diag([1.0, du])
    Vt = np.diag([1.0, dv]) @ Vt
    a, b = S[0], S[1] * du * dv
    rot = np.arctan2(U[1, 0], U[0, 0])
    phase = np.arctan2(Vt[1, 0], Vt[0, 0])
    return np.array([coef[0, 0], coef[0, 1], a, b, rot, phase])
