"""A trajectory family written against persistmon's protocol only: a circle.

``c(rho) = (cx + R cos(theta), cy + R sin(theta))``, ``theta = 2 pi rho + phase``. It gives
the four required methods (:meth:`curve`, :meth:`jacobian`, :meth:`bounds`, :meth:`default`)
and nothing else; motion, the exact gradient, the optimizers and the plots are persistmon's.
"""

from __future__ import annotations

import numpy as np

from persistmon.trajectories import TrajectoryFamily

TWO_PI = 2.0 * np.pi


class CircleFamily(TrajectoryFamily):
    """Parameters ``cx, cy, radius, phase``; counter-clockwise, one lap per unit of rho."""

    kind = "circle"  # the scenario's `trajectory = "circle"`, and the entry point's name
    names = ("cx", "cy", "radius", "phase")

    def curve(self, z, rho, d=0):
        cx, cy, R, phase = np.asarray(z, dtype=float)
        th = TWO_PI * np.asarray(rho, dtype=float) + phase
        out = np.empty(np.shape(rho) + (2,))
        if d == 0:
            out[..., 0], out[..., 1] = cx + R * np.cos(th), cy + R * np.sin(th)
        elif d == 1:
            out[..., 0], out[..., 1] = -TWO_PI * R * np.sin(th), TWO_PI * R * np.cos(th)
        elif d == 2:
            out[..., 0], out[..., 1] = -TWO_PI**2 * R * np.cos(th), -TWO_PI**2 * R * np.sin(th)
        else:
            raise ValueError("d must be 0, 1 or 2")
        return out

    def jacobian(self, z, rho, d=0):
        _, _, R, phase = np.asarray(z, dtype=float)
        th = TWO_PI * np.asarray(rho, dtype=float) + phase
        c, s = np.cos(th), np.sin(th)
        jac = np.zeros(np.shape(rho) + (2, 4))
        if d == 0:
            jac[..., 0, 0] = 1.0
            jac[..., 1, 1] = 1.0
            jac[..., 0, 2], jac[..., 1, 2] = c, s
            jac[..., 0, 3], jac[..., 1, 3] = -R * s, R * c
        elif d == 1:
            jac[..., 0, 2], jac[..., 1, 2] = -TWO_PI * s, TWO_PI * c
            jac[..., 0, 3], jac[..., 1, 3] = -TWO_PI * R * c, -TWO_PI * R * s
        else:
            raise ValueError("d must be 0 or 1")
        return jac

    def bounds(self, width, height):
        size = min(width, height)
        lo = np.array([0.0, 0.0, 0.02 * size, -TWO_PI])
        hi = np.array([width, height, size / 2, TWO_PI])
        return lo, hi

    def default(self, width, height, rng):
        R = rng.uniform(0.15, 0.35) * min(width, height)
        return np.array([rng.uniform(R, width - R), rng.uniform(R, height - R), R,
                         rng.uniform(0.0, TWO_PI)])
