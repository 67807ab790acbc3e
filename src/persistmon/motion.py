"""Motion at full speed along a curve, and its exact parameter sensitivities.

An agent flies its curve ``c(rho; z)`` at speed ``v`` (thesis eq. 3.18 with MODEL.md's
errata), so at ``t_k = k dt`` it is where the arc length ``L(rho) = int_0^rho ||c'||`` equals
``v t_k``. Rather than stepping ``d rho/dt = v / ||c'||`` (which explodes at cusps and is
not smooth in ``z``), we invert the arc length:

* ``rho`` is cut into fixed panels of width ``h = 1 / family.panels_per_unit``; on each panel
  ``||c'||`` is sampled at the 8 Gauss-Legendre nodes, and ``L`` inside the panel is the
  integral of the degree-7 interpolant through those samples (a degree-8 polynomial, exact
  for the Gauss rule at the panel's end, so ``L`` is continuous and smooth in ``z``);
* ``rho_k`` solves ``L(rho_k) = v t_k`` to machine precision (safeguarded Newton);
* the position sensitivity is ``ds/dz = dc/dz - c'(rho) / L'(rho) * dL/dz`` (MODEL.md), with
  ``L'`` and ``dL/dz`` the exact derivatives of the ``L`` computed here, so the gradient is the
  exact derivative of the positions the code returns.

The panel grid does not depend on ``z``, so ``J`` has no kinks beyond the true events but
for jumps in ``dL/drho`` at panel ends of the size of the quadrature error (~1e-12).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numba import njit

from .errors import DegenerateTrajectoryError
from .trajectories.base import Array, TrajectoryFamily

N_NODES = 8
_gx, _gw = np.polynomial.legendre.leggauss(N_NODES)
#: Gauss-Legendre nodes and weights on [0, 1] (weights sum to 1)
NODES = (_gx + 1.0) / 2.0
WEIGHTS = _gw / 2.0
# Lagrange basis on the nodes, in powers of v = 2u - 1:  ell_i(v) = sum_p _LAG[p, i] v^p
_LAG = np.linalg.inv(np.vander(_gx, N_NODES, increasing=True))
# antiderivatives Lambda_i(u) = int_0^u ell_i, in powers of v (degree N_NODES)
_LAM = np.zeros((N_NODES + 1, N_NODES))
for _p in range(N_NODES):
    _LAM[_p + 1] = _LAG[_p] / (2.0 * (_p + 1))
    _LAM[0] -= _LAG[_p] * (-1.0) ** (_p + 1) / (2.0 * (_p + 1))

#: the largest number of panels an aperiodic curve may need before it counts as degenerate
MAX_PANELS = 400_000


@njit(cache=True, inline="always")
def _horner2(c, j, v):
    """``F_j(v)``, ``F_j'(v)`` and ``F_j''(v)`` of ``F_j(v) = sum_q c[j, q] v^q``."""
    deg = c.shape[1]
    val = c[j, deg - 1]
    d1 = 0.0
    d2 = 0.0
    for q in range(deg - 2, -1, -1):
        d2 = d2 * v + 2.0 * d1
        d1 = d1 * v + val
        val = val * v + c[j, q]
    return val, d1, d2


@njit(cache=True)
def _invert(cum, coef, rem, h):
    """For each arc length ``rem[k]`` find the panel ``j`` and ``v`` in [-1, 1] with
    ``cum[j] + F_j(v) = rem[k]``, ``F_j(v) = sum_q coef[j, q] v^q`` increasing.

    Safeguarded Halley iteration (bisection where it leaves the bracket), started from the
    second-order inverse Taylor step off the previous root (or off the panel's start): the
    error of that guess is third order in the step, so two Halley steps reach round-off.
    Stops once the step is below 1e-8 (and small against the curvature of ``F``): the next
    error is then ~1e-24. Also returns ``dL/drho = (2/h) F_j'(v)`` at the root (the
    derivative at the last iterate moved along ``F''`` by the last step, exact to round-off).
    """
    n_panels = coef.shape[0]
    n = rem.shape[0]
    panel = np.empty(n, dtype=np.int64)
    local = np.empty(n)
    rate = np.empty(n)
    j = -1
    v0 = -1.0  # the last root, its arc length and F', F'' there
    r0 = 0.0
    f1 = 0.0
    f2 = 0.0
    for k in range(n):
        r = rem[k]
        jn = j
        if jn < 0 or r < cum[jn]:  # the first step, or a new lap: search from the start
            jn = 0
        while jn < n_panels - 1 and cum[jn + 1] <= r:
            jn += 1
        target = r - cum[jn]
        if jn != j:  # a new panel: predict off its start
            j = jn
            val, f1, f2 = _horner2(coef, j, -1.0)
            v0 = -1.0
            r0 = cum[j] + val
        # predictor: v(r) = v0 + dv - (F''/2F') dv^2 + O(dv^3), dv = (r - r0) / F'
        if f1 > 0.0:
            dv = (r - r0) / f1
            v = v0 + dv - 0.5 * (f2 / f1) * dv * dv
        else:
            length = cum[j + 1] - cum[j]
            v = 2.0 * target / length - 1.0 if length > 0.0 else 0.0
        v = min(1.0, max(-1.0, v))
        lo = -1.0
        hi = 1.0
        exact = False
        for _ in range(100):
            val, d1, d2 = _horner2(coef, j, v)
            val -= target
            if val > 0.0:
                hi = v
            elif val < 0.0:
                lo = v
            else:
                f1 = d1
                f2 = d2
                exact = True
                break
            den = 2.0 * d1 * d1 - val * d2
            halley = d1 > 0.0 and den > 0.0
            nv = v - 2.0 * val * d1 / den if halley else 0.5 * (lo + hi)
            if not (lo <= nv <= hi):  # also catches nan
                nv = 0.5 * (lo + hi)
                halley = False
            step = nv - v
            v = nv
            if halley and abs(step) <= 1e-8 and abs(step * d2) <= 1e-8 * d1:
                f1 = d1 + d2 * step
                f2 = d2
                exact = True
                break
            if hi - lo <= 4e-16:
                break
        if not exact:
            val, f1, f2 = _horner2(coef, j, v)
        panel[k] = j
        local[k] = v
        rate[k] = 2.0 * f1 / h
        v0 = v
        r0 = r
    return panel, local, rate


@njit(cache=True)
def _panel_weights(n_panels, panel, local, beta, lap, h, weights, lam_coef):
    """W[j, i] with ``sum_k beta_k dL(rho_k)/dz = sum_{j,i} W[j, i] d||c'(node_ji)||/dz``:
    whole panels (and periods) flown before step k, and the partial panel it is in."""
    n_nodes = weights.shape[0]
    deg = lam_coef.shape[0]
    per_panel = np.zeros(n_panels)
    laps = 0.0
    W = np.zeros((n_panels, n_nodes))
    for a in range(panel.shape[0]):
        j = panel[a]
        b = beta[a]
        per_panel[j] += b
        laps += b * lap[a]
        v = local[a]
        for i in range(n_nodes):  # Lambda_i(v) = int_0^u ell_i
            acc = lam_coef[deg - 1, i]
            for q in range(deg - 2, -1, -1):
                acc = acc * v + lam_coef[q, i]
            W[j, i] += h * b * acc
    after = laps
    for j in range(n_panels - 1, -1, -1):
        for i in range(n_nodes):
            W[j, i] += h * weights[i] * after
        after += per_panel[j]
    return W


@dataclass
class Motion:
    """One agent's flight over the horizon, with what the sensitivities need."""

    family: TrajectoryFamily
    z: Array
    rho: Array  # (K+1,) curve parameter at t_k
    position: Array  # (K+1, 2)
    arc_rate: Array  # (K+1,) dL/drho at rho_k as computed (= ||c'|| to ~1e-12)
    panel: Array  # (K+1,) panel index within the panel table
    local: Array  # (K+1,) v in [-1, 1] inside the panel
    lap: Array  # (K+1,) completed periods (periodic families), else 0
    h: float  # panel width in rho
    node_rho: Array  # (P, 8) nodes
    node_velocity: Array  # (P, 8, 2) c' at the nodes
    node_speed: Array  # (P, 8) ||c'|| at the nodes

    @cached_property
    def velocity(self) -> Array:
        """``c'(rho_k)``, shape ``(K+1, 2)`` (the curve's tangent, not d/dt)."""
        return self.family.curve(self.z, self.rho, 1)

    def sensitivity_pullback(self, G: Array) -> Array:
        """``sum_k G_k . ds_k/dz`` for ``G`` of shape ``(K+1, 2)``: the gradient of a cost
        whose derivative in the positions is ``G``."""
        fam, z = self.family, self.z
        act = np.flatnonzero(np.any(G != 0.0, axis=1))
        grad = np.zeros(fam.size)
        if act.size == 0:
            return grad
        Ga = G[act]
        grad += fam.vjp(z, self.rho[act], Ga, 0)
        # - beta_k dL(rho_k)/dz, beta_k = G_k . c'(rho_k) / L'(rho_k)
        vel = self.family.curve(z, self.rho[act], 1)
        beta = np.einsum("ka,ka->k", Ga, vel) / self.arc_rate[act]
        W = _panel_weights(self.node_speed.shape[0], self.panel[act], self.local[act], beta,
                           self.lap[act], self.h, WEIGHTS, _LAM)
        used = np.flatnonzero(np.any(W != 0.0, axis=1))
        if used.size:
            last = used[-1] + 1
            nodes = self.node_rho[:last].ravel()
            tang = (self.node_velocity[:last] / np.where(self.node_speed[:last] > 0,
                                                         self.node_speed[:last], np.inf)[..., None])
            tang = tang.reshape(-1, 2)
            w_flat = W[:last].ravel()
            # d||c'||/dz = T_hat . dc'/dz at the nodes, weighted by W
            grad -= fam.vjp(z, nodes, tang * w_flat[:, None], 1)
        return grad


def _panel_table(family: TrajectoryFamily, z: Array, first: int, count: int, h: float):
    rho = (np.arange(first, first + count)[:, None] + NODES[None, :]) * h
    vel = family.curve(z, rho.ravel(), 1).reshape(count, N_NODES, 2)
    speed = np.hypot(vel[..., 0], vel[..., 1])
    return rho, vel, speed


def fly(family: TrajectoryFamily, z: Array, speed: float, time_step: float, steps: int) -> Motion:
    """Fly ``family`` with parameters ``z`` at ``speed`` for ``steps`` steps of ``time_step``."""
    z = np.asarray(z, dtype=float)
    h = 1.0 / family.panels_per_unit
    s = speed * time_step * np.arange(steps + 1)
    s_end = s[-1]
    if family.period is not None:
        n_panels = int(round(family.period / h))
        node_rho, node_vel, node_speed = _panel_table(family, z, 0, n_panels, h)
        lengths = h * node_speed @ WEIGHTS
        cum = np.concatenate([[0.0], np.cumsum(lengths)])
        period_length = cum[-1]
        if not period_length > 1e-9 * max(1.0, s_end):
            raise DegenerateTrajectoryError(
                f"the {family.kind} curve has zero length (got {period_length:.3g})")
        lap = np.floor(s / period_length)
        rem = s - lap * period_length
        offset = lap * family.period
    else:
        node_rho, node_vel, node_speed = _panel_table(family, z, 0, family.panels_per_unit, h)
        lengths = h * node_speed @ WEIGHTS
        # extend panel by panel-block until the flown arc length is covered
        while lengths.sum() < s_end:
            per_unit = lengths[-family.panels_per_unit:].sum()
            missing = s_end - lengths.sum()
            units = int(np.ceil(1.1 * missing / per_unit)) + 1 if per_unit > 0 else np.inf
            more = units * family.panels_per_unit
            if not np.isfinite(more) or len(lengths) + more > MAX_PANELS:
                raise DegenerateTrajectoryError(
                    f"the {family.kind} curve is too short to fly {s_end:g} length units "
                    f"(about {lengths.sum():.3g} per unit of rho)")
            r2, v2, sp2 = _panel_table(family, z, len(lengths), int(more), h)
            node_rho = np.concatenate([node_rho, r2])
            node_vel = np.concatenate([node_vel, v2])
            node_speed = np.concatenate([node_speed, sp2])
            lengths = h * node_speed @ WEIGHTS
        cum = np.concatenate([[0.0], np.cumsum(lengths)])
        lap = np.zeros_like(s)
        rem = s
        offset = np.zeros_like(s)
        n_panels = len(lengths)

    coef = h * node_speed @ _LAM.T  # (panels, 9): int over [a_j, rho] in powers of v
    j, v, arc_rate = _invert(cum, coef, rem, h)
    rho = offset + (j + (v + 1.0) / 2.0) * h
    return Motion(
        family=family, z=z, rho=rho,
        position=family.curve(z, rho, 0),
        arc_rate=arc_rate, panel=j, local=v, lap=lap, h=h,
        node_rho=node_rho, node_velocity=node_vel, node_speed=node_speed,
    )
