"""The panel quadrature behind the motion's arc length (docs/model.md#constant-speed-motion).

``rho`` is cut into fixed panels of width ``h = 1 / family.panels_per_unit``; on each panel
``||c'||`` is sampled at the 8 Gauss-Legendre nodes, and the arc length inside the panel is the
integral of the degree-7 interpolant through those samples: a degree-8 polynomial in
``v = 2u - 1`` (``u`` the position in the panel), exact for the Gauss rule at the panel's end.
This module holds the rule and tabulates the panels; :mod:`persistmon.inversion` solves for the
steps and :mod:`persistmon.pullback` takes the sensitivities back through the table.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .trajectories.base import Array, TrajectoryFamily
from .workspace import Workspace, take, work_kw

N_NODES = 8
_gx, _gw = np.polynomial.legendre.leggauss(N_NODES)
#: Gauss-Legendre nodes and weights on [0, 1] (weights sum to 1)
NODES = (_gx + 1.0) / 2.0
WEIGHTS = _gw / 2.0
# Lagrange basis on the nodes, in powers of v = 2u - 1:  ell_i(v) = sum_p _LAG[p, i] v^p
_LAG = np.linalg.inv(np.vander(_gx, N_NODES, increasing=True))
#: ``(9, 8)``: the antiderivatives ``Lambda_i(u) = int_0^u ell_i`` of the nodes' Lagrange basis,
#: in powers of ``v = 2u - 1`` (``ANTIDERIVATIVES[q, i]`` the ``v^q`` coefficient of
#: ``Lambda_i``): a panel's arc length polynomial is ``h sum_i ||c'_i|| Lambda_i``
ANTIDERIVATIVES = np.zeros((N_NODES + 1, N_NODES))
for _p in range(N_NODES):
    ANTIDERIVATIVES[_p + 1] = _LAG[_p] / (2.0 * (_p + 1))
    ANTIDERIVATIVES[0] -= _LAG[_p] * (-1.0) ** (_p + 1) / (2.0 * (_p + 1))

assert ANTIDERIVATIVES.shape == (9, 8)  # the kernels write the panel polynomials' 9 terms out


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


def panel_table(family: TrajectoryFamily, z: Array, count: int, h: float,
                work: Workspace | None = None):
    """The panels ``0 .. count - 1``: ``c'`` at their nodes (and the family's data there),
    then :func:`_table` of it. Returns the nodes' ``rho``, ``c'`` and ``||c'||`` there, the
    cumulative lengths, the panel polynomials and the family's data (or None)."""
    kw = work_kw(family, "tangent_on_panels", work)
    vel, aux = family.tangent_on_panels(z, 0, count, h, NODES, **kw)
    node_rho, speed, cum, coef = _table(
        np.ascontiguousarray(vel, dtype=float), 0, h, NODES, WEIGHTS, ANTIDERIVATIVES,
        take(work, "node_rho", (count, N_NODES)), take(work, "node_speed", (count, N_NODES)),
        take(work, "cum", count + 1), take(work, "coef", (count, ANTIDERIVATIVES.shape[0])))
    return node_rho, vel, speed, cum, coef, aux
