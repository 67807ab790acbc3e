"""The pullback of a position cotangent through the flight: the steps' part of
``sum_k G_k . ds_k/dz`` (docs/model.md#position-sensitivity).

``ds_k/dz = dc/dz(rho_k) - c'(rho_k) / L'(rho_k) dL(rho_k)/dz``, and ``dL(rho_k)/dz`` is a
weighted sum of ``d||c'||/dz`` at the panel nodes: whole panels (and periods) flown before
step k, and the partial panel it is in. :func:`pullback_steps` gathers the weights in one pass
over the steps (:func:`_moments`) and one over the panels (:func:`_node_cotangent`); the family's
vjp then takes ``dc/dz`` at the active steps and ``dc'/dz`` at the nodes.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit


class Steps(NamedTuple):
    """One agent's steps, as the pullback reads them (``K+1`` rows each)."""

    velocity: np.ndarray  # (K+1, 2) c'(rho_k)
    rate: np.ndarray  # (K+1,) L'(rho_k)
    panel: np.ndarray  # (K+1,) int64, the step's panel
    local: np.ndarray  # (K+1,) v in [-1, 1] inside the panel
    lap: np.ndarray  # (K+1,) completed periods (read only if periodic)
    rho: np.ndarray  # (K+1,)
    aux: np.ndarray  # (K+1, w) the family's data at the steps, or (0, 0)
    periodic: bool


class Panels(NamedTuple):
    """The panel table, as the pullback reads it (``P`` panels of ``n`` nodes)."""

    h: float  # panel width in rho
    weights: np.ndarray  # (n,) the quadrature weights on [0, 1]
    antiderivatives: np.ndarray  # (9, n) panels.ANTIDERIVATIVES
    node_velocity: np.ndarray  # (P, n, 2) c' at the nodes
    node_speed: np.ndarray  # (P, n) ||c'|| at the nodes


class Scratch(NamedTuple):
    """The arrays the pullback writes (a row per step, or per panel for ``moments`` and
    ``cotangent``; ``aux`` no rows if the steps have no aux)."""

    active: np.ndarray  # (K+1,) int64
    moments: np.ndarray  # (P, 9)
    rho: np.ndarray  # (K+1,)
    G: np.ndarray  # (K+1, 2)
    aux: np.ndarray  # (K+1, w) or (0, w)
    cotangent: np.ndarray  # (P, n, 2)


class Pulled(NamedTuple):
    """What :func:`pullback_steps` returns: leading rows of the scratch arrays."""

    rho: np.ndarray  # rho_k at the active steps
    G: np.ndarray  # G_k there
    aux: np.ndarray  # the rows of Steps.aux there (no rows if none)
    cotangent: np.ndarray  # (last + 1, n, 2) the cotangent of c' at the nodes


@njit(cache=True, nogil=True, error_model="numpy")  # L' = 0 gives inf / nan, as numpy did
def _moments(G, extra, steps, active, mom):
    """One pass over the steps: the active ones (``G_k != 0``, or ``extra[k] != 0``) into
    ``active``, and per panel the moments ``sum_k beta_k v_k^q`` (``q = 0 .. 8``) of
    ``beta_k = G_k . c'(rho_k) / L'(rho_k) + extra[k]`` into ``mom``. Returns the number of
    active steps, the last panel with a step, and ``sum_k beta_k lap_k``.

    The moments of the panel the steps are in are summed in registers and added to the table
    when the panel changes (the steps come in order of time, so a panel's steps are
    consecutive but for laps); the nine are written out, as the table is ``(P, 9)``. Kept
    written out for speed: as a loop over ``q`` into a 9-array, a whole sensitivity pullback
    (thesis-multi-agent's two agents at ``P.initial(0)``, family vjp included) took 374-386 us
    against 354-361 us (best of 300, one process per variant, 2026-12-17)."""
    velocity, rate, panel, local, lap = (steps.velocity, steps.rate, steps.panel, steps.local,
                                         steps.lap)
    periodic = steps.periodic
    n = G.shape[0]
    more = extra.shape[0] > 0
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
    return count, last, laps


@njit(cache=True, nogil=True)
def _gather(G, steps, active, count, scratch):
    """``rho``, ``G`` and the aux rows at the ``count`` active steps, into the scratch's."""
    rho_a, Ga, aux_a, rho, aux = scratch.rho, scratch.G, scratch.aux, steps.rho, steps.aux
    for c in range(count):
        k = active[c]
        rho_a[c] = rho[k]
        Ga[c, 0] = G[k, 0]
        Ga[c, 1] = G[k, 1]
    if aux.shape[0]:
        width = aux.shape[1]
        for c in range(count):
            k = active[c]
            for w in range(width):
                aux_a[c, w] = aux[k, w]


@njit(cache=True, nogil=True)
def _node_cotangent(panels, mom, laps, last, cot):
    """One pass over the panels ``0 .. last``, from the end: the cotangent of ``c'`` at the
    nodes, ``W[j, i] T_hat(node_ji)`` into ``cot``, with ``W[j, i] = h (w_i after_j +
    sum_q Lambda_iq mom[j, q])`` (``after_j`` the sum of ``beta_k`` over the steps past the
    panel's end, plus ``laps``). The nine moments are written out, as in :func:`_moments`."""
    node_speed, node_velocity, h = panels.node_speed, panels.node_velocity, panels.h
    weights, lam_coef = panels.weights, panels.antiderivatives
    n_panels, n_nodes = node_speed.shape
    deg = lam_coef.shape[0]  # 9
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


@njit(cache=True, nogil=True, error_model="numpy")
def pullback_steps(G, extra, steps, panels, scratch):
    """The steps' part of the pullback of ``G`` (``(K+1, 2)``): ``rho``, ``G_k`` and the aux
    rows at the active steps (``G_k != 0``, or ``extra[k] != 0``), and the cotangent of ``c'``
    at the panel nodes, ``W[j, i] T_hat(node_ji)``, where ``W[j, i]`` is the weight with
    ``sum_k beta_k dL(rho_k)/dz = sum_{j,i} W[j, i] d||c'(node_ji)||/dz``,
    ``beta_k = G_k . c'(rho_k) / L'(rho_k)``: whole panels (and periods) flown before step k,
    and the partial panel it is in, ``h sum_k beta_k Lambda_i(v_k)``. Only the panels up to
    the last one with a nonzero weight are returned.

    ``extra`` (one per step, or empty) is added to ``beta_k``: a heading's share
    ``v_k . c''(rho_k) / L'(rho_k)`` (docs/model.md#heading-gradient).

    Args:
        G: ``(K+1, 2)`` the position cotangent.
        extra: ``(K+1,)`` or ``(0,)``.
        steps: the agent's :class:`Steps`.
        panels: its :class:`Panels`.
        scratch: the :class:`Scratch` arrays written (their leading rows are returned).

    Returns:
        :class:`Pulled`.
    """
    count, last, laps = _moments(G, extra, steps, scratch.active, scratch.moments)
    _gather(G, steps, scratch.active, count, scratch)
    if laps != 0.0:
        last = panels.node_speed.shape[0] - 1
    _node_cotangent(panels, scratch.moments, laps, last, scratch.cotangent)
    return Pulled(scratch.rho[:count], scratch.G[:count],
                  scratch.aux[:count if steps.aux.shape[0] else 0],
                  scratch.cotangent[:last + 1])
