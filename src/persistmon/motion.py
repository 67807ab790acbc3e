"""Motion at full speed along a curve, and its exact parameter sensitivities.

An agent flies its curve ``c(rho; z)`` at speed ``v`` (thesis eq. 3.18 with MODEL.md's
errata), so at ``t_k = k dt`` it is where the arc length ``L(rho) = int_0^rho ||c'||`` equals
``v t_k``. Rather than stepping ``d rho/dt = v / ||c'||`` (which explodes at cusps and is
not smooth in ``z``), we invert the arc length:

* ``rho`` is cut into fixed panels of width ``h = 1 / family.panels_per_unit``; on each panel
  ``||c'||`` is sampled at the 8 Gauss-Legendre nodes, and ``L`` inside the panel is the
  integral of the degree-7 interpolant through those samples (a degree-8 polynomial, exact
  for the Gauss rule at the panel's end, so ``L`` is continuous and smooth in ``z``);
* ``rho_k`` solves ``L(rho_k) = v t_k`` to machine precision (Halley steps from a
  second-order Taylor guess off the previous root, safeguarded by bisection);
* the position sensitivity is ``ds/dz = dc/dz - c'(rho) / L'(rho) * dL/dz`` (MODEL.md), with
  ``L'`` and ``dL/dz`` the exact derivatives of the ``L`` computed here, so the gradient is the
  exact derivative of the positions the code returns.

The panel grid does not depend on ``z``, so ``J`` has no kinks beyond the true events but
for jumps in ``dL/drho`` at panel ends of the size of the quadrature error (~1e-12).
"""

from __future__ import annotations

from dataclasses import dataclass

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
def _safe_root(coef, j, target, length, v):
    """The root of ``F_j(v) = target`` by safeguarded Halley steps from the guess ``v``
    (bisection where a step leaves the bracket), and ``F'``, ``F''`` there. Stops once the
    step is below 1e-8 and small against the curvature of ``F`` (the next error is then
    ~1e-24), or when the bracket is down to round-off."""
    if not (-1.0 <= v <= 1.0):  # also catches nan
        v = min(1.0, max(-1.0, 2.0 * target / length - 1.0)) if length > 0.0 else 0.0
    lo = -1.0
    hi = 1.0
    for _ in range(100):
        val, d1, d2 = _horner2(coef, j, v)
        val -= target
        if val > 0.0:
            hi = v
        elif val < 0.0:
            lo = v
        else:
            return v, d1, d2
        den = 2.0 * d1 * d1 - val * d2
        halley = d1 > 0.0 and den > 0.0
        nv = v - 2.0 * val * d1 / den if halley else 0.5 * (lo + hi)
        if not (lo <= nv <= hi):  # also catches nan
            nv = 0.5 * (lo + hi)
            halley = False
        step = nv - v
        v = nv
        if halley and abs(step) <= 1e-8 and abs(step * d2) <= 1e-8 * d1:
            return v, d1 + d2 * step, d2
        if hi - lo <= 4e-16:
            break
    val, d1, d2 = _horner2(coef, j, v)
    return v, d1, d2


#: independent runs of steps :func:`_invert` solves side by side
LANES = 4


@njit(cache=True, error_model="numpy")  # a zero F' gives inf / nan guesses, caught below
def _invert(cum, coef, rem, h, offset):
    """For each arc length ``rem[k]`` find the panel ``j`` and ``v`` in [-1, 1] with
    ``cum[j] + F_j(v) = rem[k]``, ``F_j(v) = sum_q coef[j, q] v^q`` increasing; also
    ``dL/drho = (2/h) F_j'(v)`` at the root and ``rho = offset + (j + (v + 1) / 2) h``.

    The guess is the second-order inverse Taylor step off the previous root (or off the
    panel's start), ``v0 + dv - (F''/2F') dv^2``, ``dv = (r - r0) / F'``: its error is third
    order in the step, so two Halley steps reach round-off. Those two steps are taken
    unguarded and accepted if the last one is below 1e-8 and small against the curvature of
    ``F`` (the next error is then ~1e-24; ``F'`` at the root is the last iterate's moved along
    ``F''``, exact to round-off); otherwise :func:`_safe_root` solves that step.

    Each root depends on the previous one (the guess), a chain of dependent arithmetic; the
    steps are cut into ``LANES`` contiguous runs whose Halley steps are taken side by side,
    so the processor overlaps the chains.
    """
    n_panels = coef.shape[0]
    n = rem.shape[0]
    panel = np.empty(n, dtype=np.int64)
    local = np.empty(n)
    rate = np.empty(n)
    rho = np.empty(n)
    lanes = LANES
    size = (n + lanes - 1) // lanes
    # per run: the panel, the last root, its arc length and F', F'' there
    js = np.full(lanes, -1, dtype=np.int64)
    v0 = np.full(lanes, -1.0)
    r0 = np.zeros(lanes)
    f1 = np.zeros(lanes)
    f2 = np.zeros(lanes)
    guess = np.zeros(lanes)
    v = np.zeros(lanes)
    target = np.zeros(lanes)
    last = np.zeros(lanes)
    d1s = np.zeros(lanes)
    d2s = np.zeros(lanes)
    for i in range(size):
        for lane in range(lanes):
            k = min(lane * size + i, n - 1)  # past the end: repeat the last step, discarded
            r = rem[k]
            j = js[lane]
            jn = j
            if jn < 0 or r < cum[jn]:  # the run's first step, or a new lap: from the start
                jn = 0
            while jn < n_panels - 1 and cum[jn + 1] <= r:
                jn += 1
            if jn != j:  # a new panel: predict off its start
                js[lane] = jn
                val, f1[lane], f2[lane] = _horner2(coef, jn, -1.0)
                v0[lane] = -1.0
                r0[lane] = cum[jn] + val
            target[lane] = r - cum[jn]
            inv = 1.0 / f1[lane]
            dv = (r - r0[lane]) * inv
            guess[lane] = v0[lane] + dv - 0.5 * (f2[lane] * inv) * dv * dv
            v[lane] = guess[lane]
        for _ in range(2):
            for lane in range(lanes):
                val, d1, d2 = _horner2(coef, js[lane], v[lane])
                val -= target[lane]
                step = -2.0 * val * d1 / (2.0 * d1 * d1 - val * d2)
                v[lane] += step
                last[lane] = step
                d1s[lane] = d1
                d2s[lane] = d2
        for lane in range(lanes):
            k = lane * size + i
            if k >= n:
                continue
            j = js[lane]
            step = last[lane]
            d1 = d1s[lane]
            d2 = d2s[lane]
            root = v[lane]
            if (d1 > 0.0 and abs(step) <= 1e-8 and abs(step * d2) <= 1e-8 * d1
                    and -1.0 <= root <= 1.0):
                a1 = d1 + d2 * step
                a2 = d2
            else:
                root, a1, a2 = _safe_root(coef, j, target[lane], cum[j + 1] - cum[j],
                                          guess[lane])
            v0[lane] = root
            r0[lane] = rem[k]
            f1[lane] = a1
            f2[lane] = a2
            panel[k] = j
            local[k] = root
            rate[k] = 2.0 * a1 / h
            rho[k] = offset[k] + (j + (root + 1.0) / 2.0) * h
    return panel, local, rate, rho


@njit(cache=True, error_model="numpy")  # L' = 0 gives inf / nan, as numpy did before
def _pullback_steps(G, velocity, rate, panel, local, lap, h, weights, lam_coef, node_velocity,
                    node_speed, rho, aux):
    """The steps' part of the pullback of ``G`` (``(K+1, 2)``) in one pass.

    Returns ``rho``, ``G_k`` and the rows of ``aux`` (2-D, or no columns) at the active steps
    (``G_k != 0``), and the cotangent of ``c'`` at the
    panel nodes, ``W[j, i] T_hat(node_ji)``, where ``W[j, i]`` is the weight with
    ``sum_k beta_k dL(rho_k)/dz = sum_{j,i} W[j, i] d||c'(node_ji)||/dz``,
    ``beta_k = G_k . c'(rho_k) / L'(rho_k)``: whole panels (and periods) flown before step k,
    and the partial panel it is in, ``h sum_k beta_k Lambda_i(v_k)``, gathered as moments
    ``sum_k beta_k v_k^q`` per panel. Only the panels up to the last one with a nonzero
    weight are returned."""
    n = G.shape[0]
    n_panels, n_nodes = node_speed.shape
    deg = lam_coef.shape[0]
    width = aux.shape[1]
    rho_a = np.empty(n)
    Ga = np.empty((n, 2))
    aux_a = np.empty((n if aux.shape[0] else 0, width))
    mom = np.zeros((n_panels, deg))
    per_panel = np.zeros(n_panels)
    laps = 0.0
    count = 0
    last = -1
    for k in range(n):
        gx = G[k, 0]
        gy = G[k, 1]
        if gx == 0.0 and gy == 0.0:
            continue
        rho_a[count] = rho[k]
        if aux.shape[0]:
            for c in range(width):
                aux_a[count, c] = aux[k, c]
        Ga[count, 0] = gx
        Ga[count, 1] = gy
        count += 1
        b = (gx * velocity[k, 0] + gy * velocity[k, 1]) / rate[k]
        j = panel[k]
        per_panel[j] += b
        laps += b * lap[k]
        v = local[k]
        p = b
        for q in range(deg):
            mom[j, q] += p
            p *= v
        if j > last:
            last = j
    if laps != 0.0:
        last = n_panels - 1
    cot = np.zeros((last + 1, n_nodes, 2))
    after = laps
    for j in range(n_panels - 1, -1, -1):
        if j <= last:
            for i in range(n_nodes):
                w = h * weights[i] * after
                for q in range(deg):
                    w += h * lam_coef[q, i] * mom[j, q]
                sp = node_speed[j, i]
                if w != 0.0 and sp > 0.0:
                    cot[j, i, 0] = w * node_velocity[j, i, 0] / sp
                    cot[j, i, 1] = w * node_velocity[j, i, 1] / sp
        after += per_panel[j]
    return rho_a[:count], Ga[:count], aux_a[:count], cot


_NO_AUX = np.zeros((0, 0))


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

    def sensitivity_pullback(self, G: Array) -> Array:
        """``sum_k G_k . ds_k/dz`` for ``G`` of shape ``(K+1, 2)``: the gradient of a cost
        whose derivative in the positions is ``G``.

        ``ds_k/dz = dc/dz(rho_k) - c'(rho_k) / L'(rho_k) dL(rho_k)/dz``, and ``dL/dz`` is a
        weighted sum of ``d||c'||/dz = T_hat . dc'/dz`` at the panel nodes."""
        fam, z = self.family, self.z
        rho, Ga, aux, cot = _pullback_steps(
            np.ascontiguousarray(G, dtype=float), self.velocity, self.arc_rate, self.panel,
            self.local, self.lap, self.h, WEIGHTS, _LAM, self.node_velocity, self.node_speed,
            self.rho, _NO_AUX if self.aux is None else self.aux)
        if rho.size == 0:
            return np.zeros(fam.size)
        grad = fam.vjp(z, rho, Ga, 0, aux=None if self.aux is None else aux)
        last = cot.shape[0]
        if last:
            aux = None if self.node_aux is None else self.node_aux[: last * N_NODES]
            grad -= fam.vjp(z, self.node_rho[:last].ravel(), cot.reshape(-1, 2), 1, aux=aux)
        return grad


@njit(cache=True)
def _speeds(vel, h, weights):
    """``||c'||`` at the nodes ``(P, 8)`` and the panels' lengths ``h sum_i w_i ||c'_i||``."""
    n_panels, n_nodes, _ = vel.shape
    speed = np.empty((n_panels, n_nodes))
    lengths = np.empty(n_panels)
    for j in range(n_panels):
        acc = 0.0
        for i in range(n_nodes):
            vx = vel[j, i, 0]
            vy = vel[j, i, 1]
            sp = np.sqrt(vx * vx + vy * vy)  # np.hypot is 7x slower
            speed[j, i] = sp
            acc += h * sp * weights[i]
        lengths[j] = acc
    return speed, lengths


@njit(cache=True)
def _polynomials(speed, lengths, h, lam_coef):
    """Cumulative lengths ``cum`` ``(P+1,)`` and the panel polynomials ``coef[j, q]``, the
    integral of the interpolant of ``||c'||`` over ``[a_j, rho]`` in powers of v."""
    n_panels, n_nodes = speed.shape
    deg = lam_coef.shape[0]
    cum = np.empty(n_panels + 1)
    cum[0] = 0.0
    coef = np.empty((n_panels, deg))
    for j in range(n_panels):
        cum[j + 1] = cum[j] + lengths[j]
        for q in range(deg):
            acc = 0.0
            for i in range(n_nodes):
                acc += h * speed[j, i] * lam_coef[q, i]
            coef[j, q] = acc
    return cum, coef


def _panel_table(family: TrajectoryFamily, z: Array, first: int, count: int, h: float):
    rho = (np.arange(first, first + count)[:, None] + NODES[None, :]) * h
    vel, aux = family.tangent_on_panels(z, first, count, h, NODES)
    speed, lengths = _speeds(vel, h, WEIGHTS)
    return rho, vel, speed, lengths, aux


def _too_short(family: TrajectoryFamily, s_end: float, total: float) -> DegenerateTrajectoryError:
    return DegenerateTrajectoryError(
        f"the {family.kind} curve is too short to fly {s_end:g} length units "
        f"(about {total:.3g} per unit of rho)")


def fly(family: TrajectoryFamily, z: Array, speed: float, time_step: float, steps: int) -> Motion:
    """Fly ``family`` with parameters ``z`` at ``speed`` for ``steps`` steps of ``time_step``."""
    z = np.asarray(z, dtype=float)
    h = 1.0 / family.panels_per_unit
    s = speed * time_step * np.arange(steps + 1)
    s_end = s[-1]
    if family.period is not None:
        n_panels = int(round(family.period / h))
        node_rho, node_vel, node_speed, lengths, node_aux = _panel_table(family, z, 0, n_panels,
                                                                         h)
        cum, coef = _polynomials(node_speed, lengths, h, _LAM)
        period_length = cum[-1]
        if not period_length > 1e-9 * max(1.0, s_end):
            raise DegenerateTrajectoryError(
                f"the {family.kind} curve has zero length (got {period_length:.3g})")
        lap = np.floor(s / period_length)
        rem = s - lap * period_length
        offset = lap * family.period
    else:
        # the panels (blocks of whole units of rho) until the flown arc length is covered: a
        # first unit, then an estimate from its length; tabulated in one go (the first unit
        # twice: its nodes are the same in either call), extended if that falls short
        ppu = family.panels_per_unit
        count = ppu
        _, _, _, lengths, _ = _panel_table(family, z, 0, ppu, h)
        total = lengths.sum()
        if total < s_end:
            per_unit = total
            if not per_unit > 0:
                raise _too_short(family, s_end, total)
            count += (int(np.ceil(1.1 * (s_end - total) / per_unit)) + 1) * ppu
            if count > MAX_PANELS:
                raise _too_short(family, s_end, total)
        blocks = [_panel_table(family, z, 0, count, h)]
        lengths = blocks[0][3]
        total = lengths.sum()
        while total < s_end:  # the estimate fell short: extend as before
            per_unit = lengths[-ppu:].sum()
            missing = s_end - total
            units = int(np.ceil(1.1 * missing / per_unit)) + 1 if per_unit > 0 else np.inf
            more = units * ppu
            if not np.isfinite(more) or count + more > MAX_PANELS:
                raise _too_short(family, s_end, total)
            blocks.append(_panel_table(family, z, count, int(more), h))
            count += int(more)
            lengths = np.concatenate([b[3] for b in blocks])
            total = lengths.sum()
        if len(blocks) == 1:
            node_rho, node_vel, node_speed, lengths, node_aux = blocks[0]
        else:
            node_rho, node_vel, node_speed, lengths = (
                np.concatenate([b[i] for b in blocks]) for i in range(4))
            node_aux = (None if any(b[4] is None for b in blocks)
                        else np.concatenate([b[4] for b in blocks]))
        cum, coef = _polynomials(node_speed, lengths, h, _LAM)
        lap = np.zeros_like(s)
        rem = s
        offset = lap

    j, v, arc_rate, rho = _invert(cum, coef, rem, h, offset)
    position, velocity, aux = family.curve_and_tangent(z, rho)
    return Motion(
        family=family, z=z, rho=rho, position=position, velocity=velocity, aux=aux,
        node_aux=node_aux,
        arc_rate=arc_rate, panel=j, local=v, lap=lap, h=h,
        node_rho=node_rho, node_velocity=node_vel, node_speed=node_speed,
    )
