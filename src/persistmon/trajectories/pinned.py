"""A family whose curve begins at a given point: an agent's known start (``start = [x, y]``).

``c~(rho; z) = anchor + c(rho; z) - c(0; z)`` translates the wrapped family's curve so that
``rho = 0`` is at ``anchor``. A translation changes neither the speed along the curve nor its
arc length, so the motion is that of the wrapped family; the derivatives in ``z`` gain the
term ``-dc(0)/dz`` for the position alone. Re-planning uses it: a new plan starts where each
agent is, so the flown path is continuous in position.
"""

from __future__ import annotations

import numpy as np

from ..tours import polyline_fraction
from ..workspace import Workspace, take, work_kw
from .base import Array, TrajectoryFamily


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

    # -- fits and shifts: the wrapped family's ------------------------------------------
    def fit_polyline(self, waypoints: Array, width: float, height: float, offset: float = 0.0,
                     *, hit_targets: bool = False, obstacles: Array | None = None,
                     clearance: float = 0.0) -> Array:
        """The wrapped family's fit, begun where the polyline passes nearest the anchor (the
        curve is translated to begin there; ``offset`` is not used)."""
        verts = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        return self.base.fit_polyline(verts, width, height, polyline_fraction(verts, self.anchor),
                                      hit_targets=hit_targets, obstacles=obstacles,
                                      clearance=clearance)

    def hit_targets_changes_fit(self, waypoints: Array) -> bool:
        return self.base.hit_targets_changes_fit(waypoints)

    def vertex_capacity(self) -> int | None:
        return self.base.vertex_capacity()

    def shifted(self, z: Array, rho0: float) -> Array:
        """The wrapped family's shift: a re-plan pins the shifted curve to where the agent is
        then."""
        return self.base.shifted(z, rho0)

    def __repr__(self) -> str:  # pragma: no cover - cosmetic
        return f"PinnedStart({self.base!r}, anchor={self.anchor.tolist()})"


def shifted(family: TrajectoryFamily, z: Array, rho0: float) -> Array:
    """Parameters ``z'`` of the same family with ``c(rho; z') = c(rho + rho0; z)``: the curve
    from where an agent is now, a warm start for re-planning
    (:meth:`~persistmon.trajectories.base.TrajectoryFamily.shifted`: exact for Fourier,
    ellipse and Lissajous curves; a spline's control points resampled on the curve; least
    squares for any other family)."""
    return family.shifted(z, rho0)
