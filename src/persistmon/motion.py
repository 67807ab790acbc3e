"""Motion at full speed along a curve, and its exact parameter sensitivities.

An agent flies its curve ``c(rho; z)`` at speed ``v`` (thesis eq. 3.18 with the errata of
docs/model.md#constant-speed-motion), so at ``t_k = k dt`` it is where the arc length
``L(rho) = int_0^rho ||c'||`` equals ``v t_k``. Rather than stepping ``d rho/dt = v / ||c'||``
(which explodes at cusps and is not smooth in ``z``), we invert the arc length:

* ``rho`` is cut into fixed panels of width ``h = 1 / family.panels_per_unit``; on each panel
  ``||c'||`` is sampled at the 8 Gauss-Legendre nodes, and ``L`` inside the panel is the
  integral of the degree-7 interpolant through those samples (a degree-8 polynomial, exact
  for the Gauss rule at the panel's end, so ``L`` is continuous and smooth in ``z``;
  :mod:`persistmon.panels`);
* ``rho_k`` solves ``L(rho_k) = v t_k`` to machine precision (one Chebyshev step from a
  third-order inverse Taylor guess off the previous step, accepted where its error bound is
  below round-off, else Halley steps safeguarded by bisection; :mod:`persistmon.inversion`);
* the position sensitivity (docs/model.md#position-sensitivity) is
  ``ds/dz = dc/dz - c'(rho) / L'(rho) * dL/dz``, with
  ``L'`` and ``dL/dz`` the exact derivatives of the ``L`` computed here, so the gradient is the
  exact derivative of the positions the code returns (:mod:`persistmon.pullback`).

The panel grid does not depend on ``z``, so ``J`` has no kinks beyond the true events but
for jumps in ``dL/drho`` at panel ends of the size of the quadrature error (~1e-12). How many
panels an aperiodic curve tabulates does depend on ``z`` (an estimate of the length needed),
but a panel's data do not depend on the count, and the flown steps use the same panels
whatever it is: the flight is the same to the bit.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .errors import DegenerateTrajectoryError
from .inversion import LANES, invert
from .panels import ANTIDERIVATIVES, N_NODES, NODES, WEIGHTS, panel_table
from .pullback import Panels, Scratch, Steps, pullback_steps
from .trajectories.base import Array, TrajectoryFamily
from .workspace import Workspace, take, work_kw

__all__ = ["ANTIDERIVATIVES", "LANES", "MAX_PANELS", "N_NODES", "NODES", "WEIGHTS", "Motion",
           "arc_length", "fly", "invert"]

#: the largest number of panels an aperiodic curve may need before it counts as degenerate
MAX_PANELS = 400_000


_NO_AUX = np.zeros((0, 0))
_NO_EXTRA = np.zeros(0)


@dataclass
class Motion:
    """One agent's flight over the horizon, with what the sensitivities need."""

    family: TrajectoryFamily
    z: Array
    rho: Array  # (K+1,) curve parameter at t_k
    position: Array  # (K+1, 2)
    velocity: Array  # (K+1, 2) c'(rho_k), the curve's tangent (not d/dt)
    arc_rate: Array  # (K+1,) dL/drho at rho_k as computed (= ||c'|| to ~1e-12)
    panel: Array  # (K+1,) panel index within the panel table
    local: Array  # (K+1,) v in [-1, 1] inside the panel
    lap: Array  # (K+1,) completed periods (periodic families), else 0
    h: float  # panel width in rho
    node_rho: Array  # (P, 8) nodes
    node_velocity: Array  # (P, 8, 2) c' at the nodes
    node_speed: Array  # (P, 8) ||c'|| at the nodes
    aux: Array | None = None  # the family's data at the steps for its vjp (or None)
    node_aux: Array | None = None  # the same at the nodes, a row per node (P * 8 rows)

    @property
    def heading(self) -> Array:
        """``(K+1, 2)``: the unit tangent ``h_k = c'(rho_k) / ||c'(rho_k)||``, the direction the
        agent flies at ``t_k`` (0 where the curve stands still): what a camera looks along."""
        v = self.velocity
        sp = np.hypot(v[:, 0], v[:, 1])[:, None]
        return np.divide(v, sp, out=np.zeros_like(v), where=sp > 0.0)

    def _heading_terms(self, GH: Array) -> tuple[Array, Array, Array]:
        """A heading cotangent ``GH`` ``(K+1, 2)`` as the cotangent of ``c'(rho_k)``,
        ``v_k = (I - h_k h_k^T) GH_k / ||c'_k||``, and its share of ``beta_k`` (the weight of
        ``dL(rho_k)/dz``), ``v_k . c''(rho_k) / L'(rho_k)``, through ``drho_k/dz =
        -dL(rho_k)/dz / L'(rho_k)`` (docs/model.md#heading-gradient). Returns ``v``, the
        share and the steps where ``v != 0``."""
        vel = self.velocity
        sp = np.hypot(vel[:, 0], vel[:, 1])[:, None]
        h = np.divide(vel, sp, out=np.zeros_like(vel), where=sp > 0.0)
        g = np.asarray(GH, dtype=float)
        v = np.divide(g - np.sum(g * h, axis=1, keepdims=True) * h, sp,
                      out=np.zeros_like(vel), where=sp > 0.0)
        act = np.flatnonzero(np.any(v != 0.0, axis=1))
        extra = np.zeros(vel.shape[0])
        if act.size:
            acc = self.family.curve(self.z, self.rho[act], 2)
            extra[act] = np.sum(v[act] * acc, axis=1) / self.arc_rate[act]
        return v, extra, act

    def sensitivity_pullback(self, G: Array, work: Workspace | None = None,
                             GH: Array | None = None) -> Array:
        """``sum_k G_k . ds_k/dz (+ GH_k . dh_k/dz)`` for ``G`` of shape ``(K+1, 2)`` (and a
        heading cotangent ``GH``, the same shape, or None): the gradient of a cost whose
        derivative in the positions is ``G`` and in the headings :attr:`heading` is ``GH``
        (intermediates from ``work`` if given).

        ``ds_k/dz = dc/dz(rho_k) - c'(rho_k) / L'(rho_k) dL(rho_k)/dz``, and ``dL/dz`` is a
        weighted sum of ``d||c'||/dz = T_hat . dc'/dz`` at the panel nodes;
        ``dh_k/dz = (I - h h^T) / ||c'|| (dc'/dz(rho_k) + c''(rho_k) drho_k/dz)`` with
        ``drho_k/dz = -dL(rho_k)/dz / L'(rho_k)`` (docs/model.md#heading-gradient)."""
        fam, z = self.family, self.z
        n = self.rho.shape[0]
        n_panels = self.node_speed.shape[0]
        aux = _NO_AUX if self.aux is None else self.aux
        extra = _NO_EXTRA
        if GH is not None:
            v, extra, act = self._heading_terms(GH)
            if not act.size:
                extra = _NO_EXTRA
        n_aux = n if aux.shape[0] else 0
        steps = Steps(self.velocity, self.arc_rate, self.panel, self.local, self.lap, self.rho,
                      aux, fam.period is not None)
        panels = Panels(self.h, WEIGHTS, ANTIDERIVATIVES, self.node_velocity, self.node_speed)
        scratch = Scratch(
            take(work, "active", n, np.int64),
            take(work, "moments", (n_panels, ANTIDERIVATIVES.shape[0])),
            take(work, "rho_a", n), take(work, "G_a", (n, 2)),
            take(work, "aux_a", (n_aux, aux.shape[1])),
            take(work, "cotangent", (n_panels, N_NODES, 2)))
        rho, Ga, aux, cot = pullback_steps(np.ascontiguousarray(G, dtype=float), extra, steps,
                                           panels, scratch)
        if rho.size == 0:
            return np.zeros(fam.size)
        grad = fam.vjp(z, rho, Ga, 0, aux=None if self.aux is None else aux)
        if extra.size:  # the heading's dc'/dz at the steps
            grad += fam.vjp(z, self.rho[act], v[act], 1)
        last = cot.shape[0]
        if last:
            aux = None if self.node_aux is None else self.node_aux[: last * N_NODES]
            grad -= fam.vjp(z, self.node_rho[:last].ravel(), cot.reshape(-1, 2), 1, aux=aux)
        return grad


def arc_length(family: TrajectoryFamily, z: Array, extent: float) -> float:
    """The arc length of the curve over ``rho`` in ``[0, extent]`` by the motion's own
    quadrature (so a lap flown at constant speed ends where it began); ``extent`` a whole
    number of panels (``1 / family.panels_per_unit``)."""
    h = 1.0 / family.panels_per_unit
    return float(panel_table(family, z, int(round(extent / h)), h)[3][-1])


@njit(cache=True, nogil=True)
def _arc_targets(sdt, period_length, period, rem, lap, offset):
    """Step k's arc length ``s_k = sdt k`` as completed periods ``lap`` (of length
    ``period_length``, if > 0; else none) and the rest ``rem``, and ``offset = lap period``."""
    for k in range(rem.shape[0]):
        s = sdt * k
        if period_length > 0.0:
            laps = np.floor(s / period_length)
            lap[k] = laps
            rem[k] = s - laps * period_length
            offset[k] = laps * period
        else:
            lap[k] = 0.0
            rem[k] = s
            offset[k] = 0.0


def _too_short(family: TrajectoryFamily, s_end: float, total: float) -> DegenerateTrajectoryError:
    return DegenerateTrajectoryError(
        f"the {family.kind} curve is too short to fly {s_end:g} length units "
        f"(about {total:.3g} per unit of rho)")


#: a node per panel at its midpoint: the cheap estimate of the first unit's length
_MIDPOINT = np.array([0.5])
#: how many more panels than the first unit's length suggests an aperiodic curve tabulates
#: (the lengths of its units differ by up to ~11%; short of it the table is tabulated again)
_MARGIN = 1.12


def fly(family: TrajectoryFamily, z: Array, speed: float, time_step: float, steps: int,
        work: Workspace | None = None) -> Motion:
    """Fly ``family`` with parameters ``z`` at ``speed`` for ``steps`` steps of ``time_step``;
    the motion's arrays are ``work``'s (valid until it is used again) if given."""
    z = np.asarray(z, dtype=float)
    h = 1.0 / family.panels_per_unit
    sdt = speed * time_step
    s_end = sdt * float(steps)
    n = steps + 1
    rem, lap, offset = take(work, "rem", n), take(work, "lap", n), take(work, "offset", n)
    if family.period is not None:
        n_panels = int(round(family.period / h))
        node_rho, node_vel, node_speed, cum, coef, node_aux = panel_table(family, z, n_panels,
                                                                           h, work)
        period_length = cum[-1]
        if not period_length > 1e-9 * max(1.0, s_end):
            raise DegenerateTrajectoryError(
                f"the {family.kind} curve has zero length (got {period_length:.3g})")
        _arc_targets(sdt, float(period_length), float(family.period), rem, lap, offset)
    else:
        # panels 0 .. count - 1 until the flown arc length is covered: the count estimated
        # from the first unit's length (midpoint rule), with a margin; tabulated again with
        # more if that falls short. The panels' data do not depend on how many there are.
        ppu = family.panels_per_unit
        vel, _ = family.tangent_on_panels(z, 0, ppu, h, _MIDPOINT)
        per_unit = h * float(np.sqrt((np.asarray(vel) ** 2).sum(axis=-1)).sum())
        need = max(0.0, s_end) / per_unit * ppu if per_unit > 0 else np.inf
        if not need <= MAX_PANELS:
            raise _too_short(family, s_end, per_unit)
        count = min(MAX_PANELS, int(np.ceil(_MARGIN * need)) + 2)
        while True:
            node_rho, node_vel, node_speed, cum, coef, node_aux = panel_table(family, z, count,
                                                                               h, work)
            total = cum[-1]
            if total >= s_end:
                break
            if count == MAX_PANELS or not total > 0:
                raise _too_short(family, s_end, total / (count * h))
            count = min(MAX_PANELS, max(count + ppu, int(np.ceil(1.1 * count * s_end / total))))
        _arc_targets(sdt, 0.0, 0.0, rem, lap, offset)

    j, v, arc_rate, rho = invert(cum, coef, rem, h, offset, take(work, "panel", n, np.int64),
                                 take(work, "local", n), take(work, "arc_rate", n),
                                 take(work, "rho", n))
    position, velocity, aux = family.curve_and_tangent(z, rho,
                                                       **work_kw(family, "curve_and_tangent", work))
    return Motion(
        family=family, z=z, rho=rho, position=position, velocity=velocity, aux=aux,
        node_aux=node_aux,
        arc_rate=arc_rate, panel=j, local=v, lap=lap, h=h,
        node_rho=node_rho, node_velocity=node_vel, node_speed=node_speed,
    )
