"""A family whose curve begins at a given point: an agent's known start (``start = [x, y]``).

``c~(rho; z) = anchor + c(rho; z) - c(0; z)`` translates the wrapped family's curve so that
``rho = 0`` is at ``anchor``. A translation changes neither the speed along the curve nor its
arc length, so the motion is that of the wrapped family; the derivatives in ``z`` gain the
term ``-dc(0)/dz`` for the position alone. Re-planning uses it: a new plan starts where each
agent is, so the flown path is continuous in position.
"""

from __future__ import annotations

import numpy as np

from ..workspace import Workspace, take, work_kw
from .base import Array, TrajectoryFamily
from .ellipse import EllipseFamily
from .fourier import FourierFamily
from .lissajous import LissajousFamily
from .spline import SplineFamily

TWO_PI = 2.0 * np.pi


class PinnedStart(TrajectoryFamily):
    """``base``'s curve translated to begin (``rho = 0``) at ``anchor``.

    The parameters, their names, bounds and public form are the wrapped family's; those that
    only translate the curve (a Fourier series' ``ax_0, ay_0``, a spline's mean) no longer
    move it.
    """

    def __init__(self, base: TrajectoryFamily, anchor):
        if isinstance(base, PinnedStart):
            base = base.base
        self.base = base
        self.anchor = np.asarray(anchor, dtype=float).reshape(2)
        self.kind = base.kind
        self.names = base.names
        self.public_names = base.get_public_names()
        self.panels_per_unit = base.panels_per_unit
        self.period = base.period

    @property
    def size(self) -> int:
        return self.base.size

    def curve(self, z: Array, rho: Array, d: int = 0) -> Array:
        out = self.base.curve(z, rho, d)
        return out + self._offset(z) if d == 0 else out

    def jacobian(self, z: Array, rho: Array, d: int = 0) -> Array:
        jac = self.base.jacobian(z, rho, d)
        if d == 0:
            jac = jac - self.base.jacobian(z, np.zeros(1), 0)[0]
        return jac

    def _offset(self, z: Array) -> Array:
        return self.anchor - self.base.curve(z, np.zeros(1), 0)[0]

    def curve_and_tangent(self, z: Array, rho: Array,
                          work: Workspace | None = None) -> tuple[Array, Array, Array | None]:
        kw = work_kw(self.base, "curve_and_tangent", work)
        position, tangent, aux = self.base.curve_and_tangent(z, rho, **kw)
        out = take(work, "pinned_position", np.shape(position))
        np.add(position, self._offset(z), out=out)  # not in place: the array is the base's
        return out, tangent, aux

    def tangent_on_panels(self, z: Array, first: int, count: int, h: float,
                          nodes: Array,
                          work: Workspace | None = None) -> tuple[Array, Array | None]:
        kw = work_kw(self.base, "tangent_on_panels", work)
        return self.base.tangent_on_panels(z, first, count, h, nodes, **kw)

    def vjp(self, z: Array, rho: Array, cotangent: Array, d: int = 0,
            aux: Array | None = None) -> Array:
        out = self.base.vjp(z, rho, cotangent, d, aux=aux)
        if d == 0:
            total = np.asarray(cotangent, dtype=float).reshape(-1, 2).sum(axis=0)
            out = out - self.base.vjp(z, np.zeros(1), total[None, :], 0)
        return out

    def bounds(self, width: float, height: float) -> tuple[Array, Array]:
        return self.base.bounds(width, height)

    def default(self, width: float, height: float, rng: np.random.Generator) -> Array:
        return self.base.default(width, height, rng)

    def to_internal(self, x: Array) -> Array:
        return self.base.to_internal(x)

    def to_public(self, z: Array) -> Array:
        return self.base.to_public(z)

    def internal_jacobian(self, x: Array) -> Array:
        return self.base.internal_jacobian(x)

    def __repr__(self) -> str:  # pragma: no cover - cosmetic
        return f"PinnedStart({self.base!r}, anchor={self.anchor.tolist()})"


def _wrap(phase: float) -> float:
    """The same angle in [-pi, pi): a phase stays inside the family's bounds."""
    return float((phase + np.pi) % TWO_PI - np.pi)


def shifted(family: TrajectoryFamily, z: Array, rho0: float) -> Array:
    """Parameters ``z'`` of the same family with ``c(rho; z') = c(rho + rho0; z)``: the curve
    from where an agent is now, a warm start for re-planning.

    Exact for Fourier, ellipse and Lissajous curves; a spline's control points are resampled
    on the curve at ``rho0 + i / K`` (the same curve when ``rho0 K`` is an integer, close to
    it otherwise).
    """
    if isinstance(family, PinnedStart):
        family = family.base
    z = np.array(z, dtype=float)
    if isinstance(family, FourierFamily):
        G = family.order
        g = np.arange(1, G + 1)
        fx = z[2 + 4 * G]
        for axis, freq in ((0, fx), (1, 1.0)):
            s_idx = slice(2 + 2 * axis * G, 2 + (2 * axis + 1) * G)
            c_idx = slice(2 + (2 * axis + 1) * G, 2 + (2 * axis + 2) * G)
            b = TWO_PI * g * freq * rho0
            s, c = z[s_idx].copy(), z[c_idx].copy()
            # s sin(a + b) + c cos(a + b) = (s cos b - c sin b) sin a + (s sin b + c cos b) cos a
            z[s_idx] = s * np.cos(b) - c * np.sin(b)
            z[c_idx] = s * np.sin(b) + c * np.cos(b)
        return z
    if isinstance(family, EllipseFamily):
        z[5] = _wrap(z[5] + TWO_PI * rho0)
        return z
    if isinstance(family, LissajousFamily):
        p, q = family.frequencies
        z[4] = _wrap(z[4] + TWO_PI * p * rho0)
        z[5] = _wrap(z[5] + TWO_PI * q * rho0)
        return z
    if isinstance(family, SplineFamily):
        rho = rho0 + np.arange(family.K) / family.K
        return family.curve(z, rho, 0).ravel()
    raise TypeError(f"no shift for the {family.kind!r} trajectory family")
