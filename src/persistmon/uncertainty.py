"""Uncertainty dynamics, the cost J and its exact gradient in the agents' positions.

Discrete time (MODEL.md), with ``P_{m,k}`` the joint detection at ``t_k``:

* Lindley recursion with the trapezoid rule in P,
  ``Q_{m,k+1} = max(0, Q_{m,k} + dt (A_m - B (P_{m,k} + P_{m,k+1}) / 2))`` (eq. 3.9: Q never
  goes negative and stays at 0 while ``A_m <= B P_m``); second order in dt, and the scheme of
  REFERENCE.md's independent values;
* trapezoid rule ``J = dt sum_m (Q_{m,0}/2 + Q_{m,1} + ... + Q_{m,K-1} + Q_{m,K}/2)`` (eq. 3.10).

The gradient is the IPA of MODEL.md computed in reverse: ``grad Q`` resets to 0 where the
max clips (eq. 3.40-3.41), so ``dJ/dQ_{m,k} = lam_{m,k}`` obeys
``lam_{m,k} = dt w_k + lam_{m,k+1} [not clipped at k+1]``, and ``P_{m,k}`` enters the steps
into ``k`` and ``k+1``: ``dJ/dP_{m,k} = -B dt/2 (mu_{m,k} + mu_{m,k+1})`` with
``mu_{m,j} = lam_{m,j} [not clipped at j]`` (0 outside ``1..K``). The loop only needs the
(target, agent) pairs within sensing range, which the forward pass records. The result is
``dJ/ds`` for every agent and step, which :mod:`persistmon.motion` pulls back to the
trajectory parameters: ``grad J = sum_k dJ/ds_k . ds_k/dz`` (eq. 3.44 in discrete form).

Targets are ``(M, 2)`` (static) or ``(K+1, M, 2)`` (moving: ``w_m(t_k)`` at every step). The
kernels see both as ``(S, M, 2)`` and read step ``k``'s row ``k * stride`` (stride 0 or 1), so
static targets cost nothing extra. Target paths do not depend on the agents' parameters, so
``dJ/ds`` keeps its form with ``w_m`` replaced by ``w_m(t_k)``, and stays exact.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _visible(ax, ay, tx, ty, obs):
    """Whether the segment from the agent ``(ax, ay)`` to the target ``(tx, ty)`` misses every
    obstacle disc ``obs[o] = (x, y, radius)`` (line of sight; no obstacles: always)."""
    ux = tx - ax
    uy = ty - ay
    uu = ux * ux + uy * uy
    for o in range(obs.shape[0]):
        cx = obs[o, 0] - ax
        cy = obs[o, 1] - ay
        t = (cx * ux + cy * uy) / uu if uu > 0.0 else 0.0
        t = min(1.0, max(0.0, t))
        dx = t * ux - cx
        dy = t * uy - cy
        if dx * dx + dy * dy < obs[o, 2] * obs[o, 2]:
            return False
    return True


def _sight(obs):
    """The obstacles the kernels test line of sight against, or None. The kernels are
    compiled separately for None (``if obs is not None`` is pruned at compile time): without
    visibility code the hot loop stays as tight as a plain cost loop (3x faster)."""
    return obs if obs.shape[0] else None


@njit(cache=True)
def _detect_row(pos, k, targets, stride, radius, r2, out, obs):
    """Joint detection ``P_m`` of every target at step ``k`` into ``out``."""
    n_agents = pos.shape[0]
    row = k * stride
    for m in range(targets.shape[1]):
        tx = targets[row, m, 0]
        ty = targets[row, m, 1]
        miss = 1.0
        for n in range(n_agents):
            dx = pos[n, k, 0] - tx
            dy = pos[n, k, 1] - ty
            d2 = dx * dx + dy * dy
            seen = d2 < r2[n]
            if obs is not None:
                seen = seen and _visible(pos[n, k, 0], pos[n, k, 1], tx, ty, obs)
            if seen:
                miss *= np.sqrt(d2) / radius[n]
        out[m] = 1.0 - miss


@njit(cache=True)
def _simulate(pos, targets, stride, growth, reduction, q0, radius, dt, history, obs):
    """J, and Q at every step if ``history`` (else an empty array)."""
    n_points = pos.shape[1]
    K = n_points - 1
    M = targets.shape[1]
    r2 = radius * radius
    q = q0.copy()
    Q = np.empty((n_points if history else 0, M))
    if history:
        Q[0] = q
    p_now = np.empty(M)
    p_next = np.empty(M)
    _detect_row(pos, 0, targets, stride, radius, r2, p_now, obs)
    total = 0.5 * q.sum()
    for k in range(K):
        _detect_row(pos, k + 1, targets, stride, radius, r2, p_next, obs)
        for m in range(M):
            nq = q[m] + dt * (growth[m] - 0.5 * reduction * (p_now[m] + p_next[m]))
            q[m] = nq if nq > 0.0 else 0.0
        if history:
            Q[k + 1] = q
        w = 0.5 if k + 1 == K else 1.0
        total += w * q.sum()
        p_now, p_next = p_next, p_now
    return dt * total, Q


@njit(cache=True, inline="always")
def _record(pos, k, m, tx, ty, radius, r2, pm, pn, pg, count, obs):
    """Record ``dP_m/ds_n`` at step ``k`` for every agent ``n`` in range of target ``m``.

    ``P = 1 - prod_i D_i / r_i`` over the agents in range, so
    ``dP/ds_n = -prod_{i != n} (D_i / r_i) (s_n - w_m) / (r_n D_n)``. Kept out of the main
    loop so that loop stays as tight as the plain cost loop. Past the buffers' capacity it
    only counts, and the caller retries with room for all. Inlined: a call per pair costs
    more than the work.
    """
    n_agents = pos.shape[0]
    cap = pm.shape[0]
    for n in range(n_agents):
        dx = pos[n, k, 0] - tx
        dy = pos[n, k, 1] - ty
        d2 = dx * dx + dy * dy
        if d2 >= r2[n]:
            continue
        if obs is not None:
            if not _visible(pos[n, k, 0], pos[n, k, 1], tx, ty, obs):
                continue
        if count < cap:
            others = 1.0
            for i in range(n_agents):
                if i != n:
                    ex = pos[i, k, 0] - tx
                    ey = pos[i, k, 1] - ty
                    e2 = ex * ex + ey * ey
                    seen = e2 < r2[i]
                    if obs is not None:
                        seen = seen and _visible(pos[i, k, 0], pos[i, k, 1], tx, ty, obs)
                    if seen:
                        others *= np.sqrt(e2) / radius[i]
            d = np.sqrt(d2)
            c = -others / (radius[n] * d) if d > 0.0 else 0.0
            pm[count] = m
            pn[count] = n
            pg[count, 0] = c * dx
            pg[count, 1] = c * dy
        count += 1
    return count


@njit(cache=True)
def _forward(pos, targets, stride, growth, reduction, q0, radius, dt, pm, pn, pg, obs):
    """J, the clip flags, and the in-range pairs (offsets ``start`` by step)."""
    n_agents, n_points, _ = pos.shape
    K = n_points - 1
    M = targets.shape[1]
    r2 = radius * radius
    clipped = np.zeros((n_points, M), dtype=np.uint8)
    start = np.zeros(n_points + 1, dtype=np.int64)
    count = 0
    prev = np.empty(M)
    q = q0.copy()
    total = 0.5 * q.sum()
    for k in range(n_points):
        start[k] = count
        row = k * stride
        for m in range(M):
            tx = targets[row, m, 0]
            ty = targets[row, m, 1]
            miss = 1.0
            hit = False
            for n in range(n_agents):
                dx = pos[n, k, 0] - tx
                dy = pos[n, k, 1] - ty
                d2 = dx * dx + dy * dy
                seen = d2 < r2[n]
                if obs is not None:
                    seen = seen and _visible(pos[n, k, 0], pos[n, k, 1], tx, ty, obs)
                if seen:
                    miss *= np.sqrt(d2) / radius[n]
                    hit = True
            if hit:
                count = _record(pos, k, m, tx, ty, radius, r2, pm, pn, pg, count, obs)
            p = 1.0 - miss
            if k > 0:
                nq = q[m] + dt * (growth[m] - 0.5 * reduction * (prev[m] + p))
                if nq > 0.0:
                    q[m] = nq
                else:
                    q[m] = 0.0
                    clipped[k, m] = 1
            prev[m] = p
        if k > 0:
            total += (0.5 if k == K else 1.0) * q.sum()
    start[n_points] = count
    return dt * total, count, clipped, start


@njit(cache=True)
def _reverse(n_agents, n_points, reduction, dt, clipped, start, pm, pn, pg, weights):
    """d(sum_m weights_m J_m)/ds from the forward pass' records: lam_k = dJ/dQ_k =
    dt w_k weights_m + mu_{k+1}, mu_k = lam_k [not clipped at k] (mu_0 = 0),
    dJ/dP_{m,k} = -B dt/2 (mu_k + mu_{k+1})."""
    K = n_points - 1
    M = clipped.shape[1]
    grad = np.zeros((n_agents, n_points, 2))
    mu_next = np.zeros(M)
    mu = np.zeros(M)
    half = 0.5 * reduction * dt
    for k in range(K, -1, -1):
        w = 0.5 if (k == 0 or k == K) else 1.0
        for m in range(M):
            lam = w * dt * weights[m] + mu_next[m]
            mu[m] = 0.0 if (k == 0 or clipped[k, m]) else lam
        for e in range(start[k], start[k + 1]):
            m = pm[e]
            g = -half * (mu[m] + mu_next[m])
            if g != 0.0:
                n = pn[e]
                grad[n, k, 0] += g * pg[e, 0]
                grad[n, k, 1] += g * pg[e, 1]
        mu, mu_next = mu_next, mu
    return grad



def _targets(targets, n_points):
    """Targets as ``(S, M, 2)`` and the row stride per step: ``(M, 2)`` static targets as one
    row read at every step (stride 0), ``(K+1, M, 2)`` moving ones row by row (stride 1)."""
    tgt = np.asarray(targets, dtype=np.float64)
    if tgt.ndim == 3:
        if tgt.shape[0] != n_points or tgt.shape[2] != 2:
            raise ValueError(f"moving targets must have shape (K+1, M, 2) = ({n_points}, M, 2)"
                             f" (got {tgt.shape})")
        return np.ascontiguousarray(tgt), 1
    return np.ascontiguousarray(np.reshape(tgt, (1, -1, 2))), 0


def _prepare(positions, targets, growth, q0, radius, obstacles):
    obs = np.zeros((0, 3)) if obstacles is None else obstacles
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    return (pos, _targets(targets, pos.shape[1]),
            np.ascontiguousarray(growth, dtype=np.float64),
            np.ascontiguousarray(q0, dtype=np.float64),
            np.ascontiguousarray(radius, dtype=np.float64),
            np.ascontiguousarray(np.reshape(obs, (-1, 3)), dtype=np.float64))


def cost_from_positions(positions, targets, growth_rate, reduction_rate, initial, radius,
                        time_step, obstacles=None):
    """J for agent ``positions`` ``(N, K+1, 2)`` at ``t_k = k dt`` and ``targets`` ``(M, 2)``
    or, moving, ``(K+1, M, 2)``; ``obstacles`` ``(O, 3)`` block the line of sight (None:
    sensing sees through everything)."""
    pos, tgt, growth, q0, rad, obs = _prepare(positions, targets, growth_rate, initial, radius,
                                              obstacles)
    J, _ = _simulate(pos, *tgt, growth, float(reduction_rate), q0, rad, float(time_step), False,
                     _sight(obs))
    return float(J)


def uncertainty_history(positions, targets, growth_rate, reduction_rate, initial, radius,
                        time_step, obstacles=None):
    """Q of every target at every step, shape ``(K+1, M)``."""
    pos, tgt, growth, q0, rad, obs = _prepare(positions, targets, growth_rate, initial, radius,
                                              obstacles)
    _, Q = _simulate(pos, *tgt, growth, float(reduction_rate), q0, rad, float(time_step), True,
                     _sight(obs))
    return Q


#: pair-buffer sizes seen before, by (agents, steps, targets): spares a retry next call
_capacity_hint: dict[tuple[int, int, int], int] = {}


def _forward_records(pos, tgt, growth, reduction, q0, rad, dt, obs):
    n_agents, n_points, _ = pos.shape
    key = (n_agents, n_points, tgt[0].shape[1])
    cap = max(2 * n_agents * n_points, _capacity_hint.get(key, 0))
    while True:
        pm = np.empty(cap, dtype=np.int32)
        pn = np.empty(cap, dtype=np.int32)
        pg = np.empty((cap, 2))
        J, count, clipped, start = _forward(pos, *tgt, growth, reduction, q0, rad, dt, pm, pn, pg,
                                            _sight(obs))
        if count <= cap:
            break
        cap = int(count * 1.25)
    _capacity_hint[key] = max(_capacity_hint.get(key, 0), int(count * 1.25))
    return J, (clipped, start, pm, pn, pg)


def cost_and_position_gradient(positions, targets, growth_rate, reduction_rate, initial, radius,
                               time_step, obstacles=None):
    """J and ``dJ/ds`` of shape ``(N, K+1, 2)``."""
    pos, tgt, growth, q0, rad, obs = _prepare(positions, targets, growth_rate, initial, radius,
                                              obstacles)
    J, rec = _forward_records(pos, tgt, growth, float(reduction_rate), q0, rad, float(time_step),
                              obs)
    G = _reverse(pos.shape[0], pos.shape[1], float(reduction_rate), float(time_step), *rec,
                 np.ones(tgt[0].shape[1]))
    return float(J), G


def per_target_position_gradients(positions, targets, growth_rate, reduction_rate, initial,
                                  radius, time_step, obstacles=None):
    """``dJ_m/ds`` for every target m (``J_m = int Q_m dt``): a list of ``(N, K+1, 2)``
    arrays, one forward pass and one reverse pass per target (thesis eq. 3.57, sec. 5.2)."""
    pos, tgt, growth, q0, rad, obs = _prepare(positions, targets, growth_rate, initial, radius,
                                              obstacles)
    _, rec = _forward_records(pos, tgt, growth, float(reduction_rate), q0, rad, float(time_step),
                              obs)
    M = tgt[0].shape[1]
    out = []
    for m in range(M):
        onehot = np.zeros(M)
        onehot[m] = 1.0
        out.append(_reverse(pos.shape[0], pos.shape[1], float(reduction_rate), float(time_step),
                            *rec, onehot))
    return out
