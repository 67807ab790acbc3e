"""Motion at full speed along a curve, and its exact parameter sensitivities.

An agent flies its curve ``c(rho; z)`` at speed ``v`` (thesis eq. 3.18 with the errata of
docs/model.md#constant-speed-motion), so at ``t_k = k dt`` it is where the arc length
``L(rho) = int_0^rho ||c'||`` equals ``v t_k``. Rather than stepping ``d rho/dt = v / ||c'||``
(which explodes at cusps and is not smooth in ``z``), we invert the arc length:

* ``rho`` is cut into fixed panels of width ``h = 1 / family.panels_per_unit``; on each panel
  ``||c'||`` is sampled at the 8 Gauss-Legendre nodes, and ``L`` inside the panel is the
  integral of the degree-7 interpolant through those samples (a degree-8 polynomial, exact
  for the Gauss rule at the panel's end, so ``L`` is continuous and smooth in ``z``);
* ``rho_k`` solves ``L(rho_k) = v t_k`` to machine precision (one Chebyshev step from a
  third-order inverse Taylor guess off the previous step, accepted where its error bound is
  below round-off, else Halley steps safeguarded by bisection);
* the position sensitivity (docs/model.md#position-sensitivity) is
  ``ds/dz = dc/dz - c'(rho) / L'(rho) * dL/dz``, with
  ``L'`` and ``dL/dz`` the exact derivatives of the ``L`` computed here, so the gradient is the
  exact derivative of the positions the code returns.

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
from .trajectories.base import Array, TrajectoryFamily
from .workspace import Workspace, take, work_kw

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

assert _LAM.shape == (9, 8)  # the kernels below write the panel polynomials' 9 terms out

#: the largest number of panels an aperiodic curve may need before it counts as degenerate
MAX_PANELS = 400_000


@njit(cache=True, nogil=True, inline="always")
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


@njit(cache=True, nogil=True)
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


@njit(cache=True, nogil=True, inline="always")
def _horner3(c, j, v):
    """``F_j(v)`` and its Taylor coefficients ``F_j'(v)``, ``F_j''(v) / 2``, ``F_j'''(v) / 6``."""
    deg = c.shape[1]
    val = c[j, deg - 1]
    t1 = 0.0
    t2 = 0.0
    t3 = 0.0
    for q in range(deg - 2, -1, -1):
        t3 = t3 * v + t2
        t2 = t2 * v + t1
        t1 = t1 * v + val
        val = val * v + c[j, q]
    return val, t1, t2, t3


@njit(cache=True, nogil=True, inline="always")
def _horner3_step(val, t1, t2, t3, v, c):
    """One coefficient of :func:`_horner3`."""
    return val * v + c, t1 * v + val, t2 * v + t1, t3 * v + t2


#: the largest error in v (of the root, |v| <= 1) the one-step solve of :func:`_invert` leaves
_ROOT_TOL = 1e-18


@njit(cache=True, nogil=True, inline="always")
def _one_step(v, val, t1, t2, t3):
    """Chebyshev's step from ``v`` for ``F(v) - target = val`` (``t_i = F^(i) / i!`` at ``v``):
    ``v - u - (t2 / t1) u^2``, ``u = val / t1`` the Newton step, whose error is
    ``(2 (t2/t1)^2 - t3/t1) u^3`` to leading order. Returns the new point, ``F'`` there, ``1 / t1``
    and whether the error bound ``(2 (t2/t1)^2 + |t3/t1|) |u|^3`` is below :data:`_ROOT_TOL`, ``u``
    below 1e-4 (well inside the expansion's range) and the point in the panel."""
    inv = 1.0 / t1
    u = val * inv
    b = t2 * inv
    s = -u * (1.0 + b * u)
    root = v + s
    ok = ((2.0 * b * b + abs(t3 * inv)) * (u * u) * abs(u) <= _ROOT_TOL
          and t1 > 0.0 and abs(u) <= 1e-4 and -1.0 <= root <= 1.0)
    return root, t1 + s * (2.0 * t2 + 3.0 * s * t3), inv, ok


@njit(cache=True, nogil=True, inline="always")
def _guess(v, dr, inv, t2, t3):
    """The third-order inverse Taylor step off ``v`` (``1 / F'``, ``F''/2``, ``F'''/6`` there)
    to where ``F`` is ``dr`` larger; its error is fourth order in the step."""
    dv = dr * inv
    b = t2 * inv
    return v + dv * (1.0 + dv * (-b + dv * (2.0 * b * b - t3 * inv)))


@njit(cache=True, nogil=True)
def _bisect(cum, r):
    """The last panel ``j`` with ``cum[j] <= r`` (0 if none)."""
    lo = 0
    hi = cum.shape[0] - 2
    while lo < hi:
        mid = (lo + hi + 1) >> 1
        if cum[mid] <= r:
            lo = mid
        else:
            hi = mid - 1
    return lo


@njit(cache=True, nogil=True)
def _repair(cum, coef, j, v, target, guess):
    """The root of ``F_j = target`` where the first step (to ``v``, from ``guess``) was not
    accepted: one more step from ``v`` under the same test, else :func:`_safe_root` from the
    guess. Returns the root, ``F'`` there, and the point, ``F - target``, ``1 / F'``, ``F''/2``
    and ``F'''/6`` to predict the next step from."""
    val, t1, t2, t3 = _horner3(coef, j, v)
    val -= target
    root, rate, inv, ok = _one_step(v, val, t1, t2, t3)
    if ok:
        return root, rate, v, val, inv, t2, t3
    root, rate, _ = _safe_root(coef, j, target, cum[j + 1] - cum[j], guess)
    val, t1, t2, t3 = _horner3(coef, j, root)
    return root, rate, root, val - target, 1.0 / t1, t2, t3


#: independent runs of steps :func:`_invert` solves side by side (written out below)
LANES = 4


# a zero F' gives inf / nan guesses, caught below
@njit(cache=True, nogil=True, error_model="numpy")
def _invert(cum, coef, rem, h, offset, panel, local, rate, rho):
    """For each arc length ``rem[k]`` find the panel ``j`` and ``v`` in [-1, 1] with
    ``cum[j] + F_j(v) = rem[k]``, ``F_j(v) = sum_q coef[j, q] v^q`` increasing; also
    ``dL/drho = (2/h) F_j'(v)`` at the root and ``rho = offset + (j + (v + 1) / 2) h``, into
    ``panel``, ``local``, ``rate`` and ``rho``.

    Each step takes one evaluation of ``F`` and its first three derivatives, at the guess:
    the third-order inverse Taylor step off the previous step's guess (where the same were
    evaluated), continued into the next panel when the step crosses one (the panels'
    polynomials join smoothly; a new lap starts off the panel's start). From it one
    Chebyshev step (:func:`_one_step`) gives the root, accepted if its error bound is below
    round-off; otherwise :func:`_repair` solves the step. ``F'`` at the root is the guess'
    moved along the Taylor expansion, exact to round-off.

    The steps are cut into ``LANES`` contiguous runs solved side by side: each step depends
    on the one before (the guess), a chain of dependent arithmetic, and the runs' chains
    overlap. The evaluations of the four runs are written out, interleaved, so that they do.
    """
    n_panels, deg = coef.shape
    if deg < 4:  # the evaluation below takes its first three coefficients out of the loop
        padded = np.zeros((n_panels, 4))
        for j in range(n_panels):  # a loop, not a slice assignment: numba compiles the
            for q in range(deg):  # latter's shape-mismatch message, ~3 s on a first run
                padded[j, q] = coef[j, q]
        coef = padded
        deg = 4
    n = rem.shape[0]
    if n == 0:
        return panel, local, rate, rho
    size = (n + LANES - 1) // LANES
    # per run: the step's panel, guess and target F_j(v) = tg
    js = np.empty(LANES, dtype=np.int64)
    gs = np.empty(LANES)
    tg = np.empty(LANES)
    ev = np.empty((4, LANES))  # F, F', F''/2, F'''/6 at the guesses
    for lane in range(LANES):
        r = rem[min(lane * size, n - 1)]
        j = _bisect(cum, r)
        val, t1, t2, t3 = _horner3(coef, j, -1.0)
        js[lane] = j
        gs[lane] = _guess(-1.0, r - cum[j] - val, 1.0 / t1, t2, t3)
        tg[lane] = r - cum[j]
    two_h = 2.0 / h
    for i in range(size):
        ja = js[0]
        jb = js[1]
        jc = js[2]
        jd = js[3]
        xa = gs[0]
        xb = gs[1]
        xc = gs[2]
        xd = gs[3]
        # _horner3 of the four runs, the first three coefficients' steps (on zeros) skipped
        ca = coef[ja, deg - 1]
        cb = coef[jb, deg - 1]
        cc = coef[jc, deg - 1]
        cd = coef[jd, deg - 1]
        pa = ca * xa + coef[ja, deg - 2]
        pb = cb * xb + coef[jb, deg - 2]
        pc = cc * xc + coef[jc, deg - 2]
        pd = cd * xd + coef[jd, deg - 2]
        qa1 = ca * xa + pa
        qb1 = cb * xb + pb
        qc1 = cc * xc + pc
        qd1 = cd * xd + pd
        pa = pa * xa + coef[ja, deg - 3]
        pb = pb * xb + coef[jb, deg - 3]
        pc = pc * xc + coef[jc, deg - 3]
        pd = pd * xd + coef[jd, deg - 3]
        qa3 = ca
        qb3 = cb
        qc3 = cc
        qd3 = cd
        qa2 = ca * xa + qa1
        qb2 = cb * xb + qb1
        qc2 = cc * xc + qc1
        qd2 = cd * xd + qd1
        qa1 = qa1 * xa + pa
        qb1 = qb1 * xb + pb
        qc1 = qc1 * xc + pc
        qd1 = qd1 * xd + pd
        pa = pa * xa + coef[ja, deg - 4]
        pb = pb * xb + coef[jb, deg - 4]
        pc = pc * xc + coef[jc, deg - 4]
        pd = pd * xd + coef[jd, deg - 4]
        for q in range(deg - 5, -1, -1):
            pa, qa1, qa2, qa3 = _horner3_step(pa, qa1, qa2, qa3, xa, coef[ja, q])
            pb, qb1, qb2, qb3 = _horner3_step(pb, qb1, qb2, qb3, xb, coef[jb, q])
            pc, qc1, qc2, qc3 = _horner3_step(pc, qc1, qc2, qc3, xc, coef[jc, q])
            pd, qd1, qd2, qd3 = _horner3_step(pd, qd1, qd2, qd3, xd, coef[jd, q])
        ev[0, 0] = pa
        ev[1, 0] = qa1
        ev[2, 0] = qa2
        ev[3, 0] = qa3
        ev[0, 1] = pb
        ev[1, 1] = qb1
        ev[2, 1] = qb2
        ev[3, 1] = qb3
        ev[0, 2] = pc
        ev[1, 2] = qc1
        ev[2, 2] = qc2
        ev[3, 2] = qc3
        ev[0, 3] = pd
        ev[1, 3] = qd1
        ev[2, 3] = qd2
        ev[3, 3] = qd3
        for lane in range(LANES):
            j = js[lane]
            x = gs[lane]
            target = tg[lane]
            val = ev[0, lane] - target
            t2 = ev[2, lane]
            t3 = ev[3, lane]
            root, a1, inv, ok = _one_step(x, val, ev[1, lane], t2, t3)
            if not ok:
                root, a1, x, val, inv, t2, t3 = _repair(cum, coef, j, root, target, x)
            k = lane * size + i
            if k < n:
                panel[k] = j
                local[k] = root
                rate[k] = a1 * two_h
                rho[k] = offset[k] + (j + (root + 1.0) / 2.0) * h
            # the next step: its panel, and the guess off x (where F = rem[k] + val)
            r = rem[min(k + 1, n - 1)]
            dr = r - rem[min(k, n - 1)] - val
            if r < cum[j]:  # a new lap: off the start of its panel
                j = _bisect(cum, r)
                val, t1, t2, t3 = _horner3(coef, j, -1.0)
                x = -1.0
                inv = 1.0 / t1
                dr = r - cum[j] - val
            else:
                jn = j
                while jn < n_panels - 1 and cum[jn + 1] <= r:
                    jn += 1
                x -= 2.0 * (jn - j)  # into the new panel's coordinate
                j = jn
            js[lane] = j
            gs[lane] = _guess(x, dr, inv, t2, t3)
            tg[lane] = r - cum[j]
    return panel, local, rate, rho


@njit(cache=True, nogil=True, error_model="numpy")  # L' = 0 gives inf / nan, as numpy did before
def _pullback_steps(G, velocity, rate, panel, local, lap, periodic, h, weights, lam_coef,
                    node_velocity, node_speed, rho, aux, active, mom, rho_a, Ga, aux_a, cot,
                    extra):
    """The steps' part of the pullback of ``G`` (``(K+1, 2)``), in one pass over the steps
    (``lap`` is read only if ``periodic``) and one over the panels; ``active`` to ``cot`` are
    the scratch arrays (as many rows as steps, or panels for ``mom`` and ``cot``; ``aux_a``
    none if ``aux`` has none) whose leading rows it returns.

    Returns ``rho``, ``G_k`` and the rows of ``aux`` (2-D, or no columns) at the active steps
    (``G_k != 0``), and the cotangent of ``c'`` at the
    panel nodes, ``W[j, i] T_hat(node_ji)``, where ``W[j, i]`` is the weight with
    ``sum_k beta_k dL(rho_k)/dz = sum_{j,i} W[j, i] d||c'(node_ji)||/dz``,
    ``beta_k = G_k . c'(rho_k) / L'(rho_k)``: whole panels (and periods) flown before step k,
    and the partial panel it is in, ``h sum_k beta_k Lambda_i(v_k)``, gathered as moments
    ``sum_k beta_k v_k^q`` per panel (``q = 0 .. 8``; the 0-th is the panel's sum of
    ``beta_k``). Only the panels up to the last one with a nonzero weight are returned.

    The moments of the panel the steps are in are summed in registers and added to the table
    when the panel changes (the steps come in order of time, so a panel's steps are
    consecutive but for laps).

    ``extra`` (one per step, or empty) is added to ``beta_k``: a heading's share
    ``v_k . c''(rho_k) / L'(rho_k)`` (docs/model.md#heading-gradient); a step with a
    nonzero ``extra`` is active too."""
    n = G.shape[0]
    more = extra.shape[0] > 0
    n_panels, n_nodes = node_speed.shape
    deg = lam_coef.shape[0]  # 9: the moments below are written out
    width = aux.shape[1]
    mom[:] = 0.0
    laps = 0.0
    count = 0
    last = -1
    cur = 0
    m0 = m1 = m2 = m3 = m4 = m5 = m6 = m7 = m8 = 0.0
    for k in range(n):
        gx = G[k, 0]
        gy = G[k, 1]
        if gx == 0.0 and gy == 0.0:
            if not more:
                continue
            if extra[k] == 0.0:
                continue
        active[count] = k
        count += 1
        b = (gx * velocity[k, 0] + gy * velocity[k, 1]) / rate[k]
        if more:
            b += extra[k]
        j = panel[k]
        if j != cur:  # flush the moments of the panel left
            mom[cur, 0] += m0
            mom[cur, 1] += m1
            mom[cur, 2] += m2
            mom[cur, 3] += m3
            mom[cur, 4] += m4
            mom[cur, 5] += m5
            mom[cur, 6] += m6
            mom[cur, 7] += m7
            mom[cur, 8] += m8
            m0 = m1 = m2 = m3 = m4 = m5 = m6 = m7 = m8 = 0.0
            cur = j
        if periodic:  # lap is all zeros else
            laps += b * lap[k]
        v = local[k]
        p = b
        m0 += p
        p *= v
        m1 += p
        p *= v
        m2 += p
        p *= v
        m3 += p
        p *= v
        m4 += p
        p *= v
        m5 += p
        p *= v
        m6 += p
        p *= v
        m7 += p
        p *= v
        m8 += p
        if j > last:
            last = j
    if count:
        mom[cur, 0] += m0
        mom[cur, 1] += m1
        mom[cur, 2] += m2
        mom[cur, 3] += m3
        mom[cur, 4] += m4
        mom[cur, 5] += m5
        mom[cur, 6] += m6
        mom[cur, 7] += m7
        mom[cur, 8] += m8
    for c in range(count):
        k = active[c]
        rho_a[c] = rho[k]
        Ga[c, 0] = G[k, 0]
        Ga[c, 1] = G[k, 1]
    if aux.shape[0]:
        for c in range(count):
            k = active[c]
            for w in range(width):
                aux_a[c, w] = aux[k, w]
    if laps != 0.0:
        last = n_panels - 1
    hw = np.empty(n_nodes)
    hl = np.empty((n_nodes, deg))
    for i in range(n_nodes):
        hw[i] = h * weights[i]
        for q in range(deg):
            hl[i, q] = h * lam_coef[q, i]
    after = laps  # the sum of beta_k over the steps after the panel's end
    for j in range(n_panels - 1, -1, -1):
        if j <= last:
            m0 = mom[j, 0]
            m1 = mom[j, 1]
            m2 = mom[j, 2]
            m3 = mom[j, 3]
            m4 = mom[j, 4]
            m5 = mom[j, 5]
            m6 = mom[j, 6]
            m7 = mom[j, 7]
            m8 = mom[j, 8]
            for i in range(n_nodes):
                w = hw[i] * after
                w += hl[i, 0] * m0
                w += hl[i, 1] * m1
                w += hl[i, 2] * m2
                w += hl[i, 3] * m3
                w += hl[i, 4] * m4
                w += hl[i, 5] * m5
                w += hl[i, 6] * m6
                w += hl[i, 7] * m7
                w += hl[i, 8] * m8
                sp = node_speed[j, i]
                ws = w / sp if sp > 0.0 else 0.0
                cot[j, i, 0] = ws * node_velocity[j, i, 0]
                cot[j, i, 1] = ws * node_velocity[j, i, 1]
        after += mom[j, 0]
    return rho_a[:count], Ga[:count], aux_a[:count if aux.shape[0] else 0], cot[:last + 1]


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
        rho, Ga, aux, cot = _pullback_steps(
            np.ascontiguousarray(G, dtype=float), self.velocity, self.arc_rate, self.panel,
            self.local, self.lap, fam.period is not None, self.h, WEIGHTS, _LAM,
            self.node_velocity, self.node_speed, self.rho, aux,
            take(work, "active", n, np.int64), take(work, "moments", (n_panels, _LAM.shape[0])),
            take(work, "rho_a", n), take(work, "G_a", (n, 2)),
            take(work, "aux_a", (n if aux.shape[0] else 0, aux.shape[1])),
            take(work, "cotangent", (n_panels, N_NODES, 2)), extra)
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


@njit(cache=True, nogil=True)
def _table(vel, first, h, nodes, weights, lam_coef, node_rho, speed, cum, coef):
    """From ``c'`` at the nodes ``(P, 8, 2)`` of panels ``first ..``: the nodes' ``rho``,
    ``||c'||`` there ``(P, 8)``, the cumulative lengths ``cum`` ``(P+1,)`` (a panel's length is
    ``h sum_i w_i ||c'_i||``) and the panel polynomials ``coef[j, q]``, the integral of the
    interpolant of ``||c'||`` over ``[a_j, rho]`` in powers of v (``q = 0 .. 8``: the sums
    below are written out), into the arrays given."""
    n_panels, n_nodes, _ = vel.shape
    m = n_panels * n_nodes
    flat = vel.reshape(m, 2)
    sp = speed.reshape(m)
    for k in range(m):  # the square roots in a loop of their own vectorize
        vx = flat[k, 0]
        vy = flat[k, 1]
        sp[k] = vx * vx + vy * vy
    for k in range(m):
        sp[k] = np.sqrt(sp[k])  # np.hypot is 7x slower
    cum[0] = 0.0
    for j in range(n_panels):
        acc = 0.0
        c0 = c1 = c2 = c3 = c4 = c5 = c6 = c7 = c8 = 0.0
        for i in range(n_nodes):
            node_rho[j, i] = (first + j + nodes[i]) * h
            hs = h * speed[j, i]
            acc += hs * weights[i]
            c0 += hs * lam_coef[0, i]
            c1 += hs * lam_coef[1, i]
            c2 += hs * lam_coef[2, i]
            c3 += hs * lam_coef[3, i]
            c4 += hs * lam_coef[4, i]
            c5 += hs * lam_coef[5, i]
            c6 += hs * lam_coef[6, i]
            c7 += hs * lam_coef[7, i]
            c8 += hs * lam_coef[8, i]
        cum[j + 1] = cum[j] + acc
        coef[j, 0] = c0
        coef[j, 1] = c1
        coef[j, 2] = c2
        coef[j, 3] = c3
        coef[j, 4] = c4
        coef[j, 5] = c5
        coef[j, 6] = c6
        coef[j, 7] = c7
        coef[j, 8] = c8
    return node_rho, speed, cum, coef


def _panel_table(family: TrajectoryFamily, z: Array, count: int, h: float,
                 work: Workspace | None = None):
    """The panels ``0 .. count - 1``: ``c'`` at their nodes (and the family's data there),
    then :func:`_table` of it."""
    kw = work_kw(family, "tangent_on_panels", work)
    vel, aux = family.tangent_on_panels(z, 0, count, h, NODES, **kw)
    node_rho, speed, cum, coef = _table(
        np.ascontiguousarray(vel, dtype=float), 0, h, NODES, WEIGHTS, _LAM,
        take(work, "node_rho", (count, N_NODES)), take(work, "node_speed", (count, N_NODES)),
        take(work, "cum", count + 1), take(work, "coef", (count, _LAM.shape[0])))
    return node_rho, vel, speed, cum, coef, aux


def arc_length(family: TrajectoryFamily, z: Array, extent: float) -> float:
    """The arc length of the curve over ``rho`` in ``[0, extent]`` by the motion's own
    quadrature (so a lap flown at constant speed ends where it began); ``extent`` a whole
    number of panels (``1 / family.panels_per_unit``)."""
    h = 1.0 / family.panels_per_unit
    return float(_panel_table(family, z, int(round(extent / h)), h)[3][-1])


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
        node_rho, node_vel, node_speed, cum, coef, node_aux = _panel_table(family, z, n_panels,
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
            node_rho, node_vel, node_speed, cum, coef, node_aux = _panel_table(family, z, count,
                                                                               h, work)
            total = cum[-1]
            if total >= s_end:
                break
            if count == MAX_PANELS or not total > 0:
                raise _too_short(family, s_end, total / (count * h))
            count = min(MAX_PANELS, max(count + ppu, int(np.ceil(1.1 * count * s_end / total))))
        _arc_targets(sdt, 0.0, 0.0, rem, lap, offset)

    j, v, arc_rate, rho = _invert(cum, coef, rem, h, offset, take(work, "panel", n, np.int64),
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
