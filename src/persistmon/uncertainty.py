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
(target, agent) pairs within sensing range, which the forward pass records, and the clips:
between two clips ``mu`` has a closed form (a sum of ``dt w_k``), so the reverse pass costs
O(records + clips + K), not O(K M). The result is
``dJ/ds`` for every agent and step, which :mod:`persistmon.motion` pulls back to the
trajectory parameters: ``grad J = sum_k dJ/ds_k . ds_k/dz`` (eq. 3.44 in discrete form).

Targets are ``(M, 2)`` (static) or ``(K+1, M, 2)`` (moving: ``w_m(t_k)`` at every step). The
kernels see both as ``(S, M, 2)`` and read step ``k``'s row ``k * stride`` (stride 0 or 1), so
static targets cost nothing extra. Target paths do not depend on the agents' parameters, so
``dJ/ds`` keeps its form with ``w_m`` replaced by ``w_m(t_k)``, and stays exact.

Static targets (from ``_GRID_MIN_TARGETS`` of them on) go through :func:`_grid_pass`, which
culls the pairs with a grid of cells wider than every sensing radius and updates Q in blocks
of steps; it gives the same J, Q and records, bit for bit, as the plain loop that moving
targets keep.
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


# -- spatial culling for static targets -----------------------------------------------------
# Detection has compact support (p = 0 beyond r), so with static targets binned once into a
# uniform grid of cells wider than every sensing radius an agent can only see the targets of
# the 3 x 3 cells around its own: the kernels visit those instead of all M. The pairs found
# are exactly the pairs the plain loop finds (a target two cells away is more than a cell
# width, so more than r, away: d2 < r2 fails there too), each target's miss product is formed
# in agent order n = 0..N-1 as in the plain loop, and the touched targets are processed in
# ascending m, so J, Q and the records (hence the gradient) are bit-identical.

#: use the grid for static targets from this many targets on (tests set 0 or a huge value)
_GRID_MIN_TARGETS = 8
_GRID_MARGIN = 1.01  # cell width / largest radius: room for the rounding of the cell index


def _grid(tgt, stride, radius):
    """``(order, cell_start, params)`` binning static targets, or None (moving targets, few
    targets, or radii the grid cannot use). ``params = (x0, y0, 1/width, nx, ny)``; the
    targets of cell ``c = iy * nx + ix`` are ``order[cell_start[c]:cell_start[c + 1]]``,
    ascending."""
    M = tgt.shape[1]
    if stride != 0 or M < max(1, _GRID_MIN_TARGETS) or radius.size == 0:
        return None
    rmax = float(np.abs(radius).max())  # |r|: r2 = r * r is what the kernels test
    xy = tgt[0]
    if not (np.isfinite(rmax) and rmax > 0.0 and np.all(np.isfinite(xy))):
        return None
    lo = xy.min(axis=0)
    span = xy.max(axis=0) - lo
    width = _GRID_MARGIN * rmax
    max_cells = max(64, 4 * M)
    while (np.floor(span[0] / width) + 1) * (np.floor(span[1] / width) + 1) > max_cells:
        width *= 2.0
    inv = 1.0 / width
    nx = int(np.floor(span[0] * inv)) + 1
    ny = int(np.floor(span[1] * inv)) + 1
    ix = np.clip(np.floor((xy[:, 0] - lo[0]) * inv).astype(np.int64), 0, nx - 1)
    iy = np.clip(np.floor((xy[:, 1] - lo[1]) * inv).astype(np.int64), 0, ny - 1)
    cell = iy * nx + ix
    order = np.argsort(cell, kind="stable").astype(np.int64)
    cell_start = np.zeros(nx * ny + 1, dtype=np.int64)
    np.cumsum(np.bincount(cell, minlength=nx * ny), out=cell_start[1:])
    return order, cell_start, np.array([lo[0], lo[1], inv, nx, ny], dtype=np.float64)


#: steps per block of the grid kernels' Lindley update (a multiple of 4)
_BLOCK = 16


@njit(cache=True)
def _grid_pass(pos, targets, growth, reduction, q0, radius, dt, grid, obs, record, pm, pn, pg,
               clip_m, history, sparse_clips):
    """J (and, if ``record``, the clips and in-range pairs as :func:`_forward`; if
    ``history``, Q at every step as :func:`_simulate`) for static targets through the grid.

    Bit-identical to the plain kernels: the same pairs (see above) and the same arithmetic in
    the same order. The Lindley update runs over blocks of ``_BLOCK`` steps: first the
    detection of the block's steps (only the touched targets), then the update of all targets
    step by step (a loop over m without a reduction, so it vectorizes), then the sums
    ``sum_m Q_{m,k}``, each accumulated in m order as before but for all the block's steps at
    once, which takes the add latency out of the way."""
    n_agents, n_points, _ = pos.shape
    K = n_points - 1
    M = targets.shape[1]
    L = _BLOCK
    r2 = radius * radius
    clip_start = np.zeros(n_points + 1 if record else 0, dtype=np.int64)
    n_clip = 0
    start = np.zeros(n_points + 1 if record else 0, dtype=np.int64)
    Q = np.empty((n_points if history else 0, M))
    count = 0
    order, cell_start, params = grid
    x0 = params[0]
    y0 = params[1]
    inv = params[2]
    nx = int(params[3])
    ny = int(params[4])
    # per agent: the targets of the 3 x 3 cells around its cell (-2: none yet), coordinates
    # copied contiguous; agents move little per step, so most steps test only these
    cell = np.full((n_agents, 2), -2, dtype=np.int64)
    n_cand = np.zeros(n_agents, dtype=np.int64)
    cand = np.empty((n_agents, M), dtype=np.int64)
    cand_x = np.empty((n_agents, M))
    cand_y = np.empty((n_agents, M))
    miss = np.empty(M)
    stamp = np.full(M, -1, dtype=np.int64)
    hits = np.empty(M, dtype=np.int64)
    hit_rows = np.empty((L + 1, M), dtype=np.int64)  # the hits by block row (as pblk)
    n_hit_rows = np.zeros(L + 1, dtype=np.int64)
    pblk = np.zeros((L + 1, M))  # row 0: P at the step before the block
    qblk = np.zeros((L, M))
    acc = np.empty(L)
    q = q0.copy()
    if history:
        Q[0] = q
    total = 0.5 * q.sum()
    for k0 in range(0, n_points, L):
        k1 = min(k0 + L, n_points)
        for k in range(k0, k1):
            if record:
                start[k] = count
            # the targets in range of some agent: miss products prod_n D_n / r_n (in agent
            # order) into miss, the targets into hits, marked by stamp[m] == k
            n_hits = 0
            for n in range(n_agents):
                ax = pos[n, k, 0]
                ay = pos[n, k, 1]
                u = (ax - x0) * inv
                v = (ay - y0) * inv
                # more than a cell outside the targets' box (or nan): no target in range
                if not (u > -1.0 and u < nx + 1.0 and v > -1.0 and v < ny + 1.0):
                    continue
                cx = int(np.floor(u))
                cy = int(np.floor(v))
                if cell[n, 0] != cx or cell[n, 1] != cy:
                    cell[n, 0] = cx
                    cell[n, 1] = cy
                    x_lo = max(cx - 1, 0)
                    x_hi = min(cx + 1, nx - 1)
                    c = 0
                    for jy in range(max(cy - 1, 0), min(cy + 1, ny - 1) + 1):
                        base = jy * nx
                        for e in range(cell_start[base + x_lo], cell_start[base + x_hi + 1]):
                            m = order[e]
                            cand[n, c] = m
                            cand_x[n, c] = targets[0, m, 0]
                            cand_y[n, c] = targets[0, m, 1]
                            c += 1
                    n_cand[n] = c
                for i in range(n_cand[n]):
                    tx = cand_x[n, i]
                    ty = cand_y[n, i]
                    dx = ax - tx
                    dy = ay - ty
                    d2 = dx * dx + dy * dy
                    seen = d2 < r2[n]
                    if obs is not None:
                        seen = seen and _visible(ax, ay, tx, ty, obs)
                    if seen:
                        m = cand[n, i]
                        if stamp[m] != k:
                            stamp[m] = k
                            miss[m] = 1.0
                            hits[n_hits] = m
                            n_hits += 1
                        miss[m] *= np.sqrt(d2) / radius[n]
            # ascending m, as the plain loop meets them (few: insertion sort)
            for i in range(1, n_hits):
                m = hits[i]
                e = i - 1
                while e >= 0 and hits[e] > m:
                    hits[e + 1] = hits[e]
                    e -= 1
                hits[e + 1] = m
            j = k - k0 + 1
            n_hit_rows[j] = n_hits
            for i in range(n_hits):
                m = hits[i]
                hit_rows[j, i] = m
                if record:
                    count = _record(pos, k, m, targets[0, m, 0], targets[0, m, 1], radius, r2,
                                    pm, pn, pg, count, obs)
                pblk[j, m] = 1.0 - miss[m]
        # step k0 = 0 has no update: its row is only the next block's previous P
        j0 = 1 if k0 == 0 else 0
        nb = k1 - k0
        for j in range(j0, nb):
            for m in range(M):
                nq = q[m] + dt * (growth[m] - 0.5 * reduction * (pblk[j, m] + pblk[j + 1, m]))
                nq = nq if nq > 0.0 else 0.0
                q[m] = nq
                qblk[j, m] = nq
        # the clips: where the max clipped, and only there, Q is exactly 0 (nq > 0 else).
        # With sparse_clips (dt A_m > 0, B finite) a target undetected at k-1 and k cannot
        # clip at k >= 2 (Q_{k-1} >= 0, so Q_{k-1} + dt A_m > 0): only the hits are checked.
        if record:
            for j in range(nb):
                k = k0 + j
                clip_start[k] = n_clip
                if j < j0:
                    continue
                if k == 1 or not sparse_clips:
                    for m in range(M):
                        if qblk[j, m] == 0.0:
                            if n_clip < clip_m.shape[0]:
                                clip_m[n_clip] = m
                            n_clip += 1
                else:
                    # hits at k-1, then those at k with P_{k-1} = 0 (a duplicate, a hit at
                    # k-1 with P = 0, is harmless: the reverse pass only marks the clip)
                    for r in range(j, j + 2):
                        for i in range(n_hit_rows[r]):
                            m = hit_rows[r, i]
                            if qblk[j, m] == 0.0 and (r == j or pblk[j, m] == 0.0):
                                if n_clip < clip_m.shape[0]:
                                    clip_m[n_clip] = m
                                n_clip += 1
        if history:
            for j in range(j0, nb):
                Q[k0 + j] = qblk[j]
        # sum_m Q_{m,k} in m order for every step of the block, four steps at a time
        for j in range(0, L, 4):
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            s3 = 0.0
            for m in range(M):
                s0 += qblk[j, m]
                s1 += qblk[j + 1, m]
                s2 += qblk[j + 2, m]
                s3 += qblk[j + 3, m]
            acc[j] = s0
            acc[j + 1] = s1
            acc[j + 2] = s2
            acc[j + 3] = s3
        for j in range(j0, nb):
            k = k0 + j
            total += (0.5 if k == K else 1.0) * acc[j]
        pblk[0] = pblk[k1 - k0]
        n_hit_rows[0] = n_hit_rows[k1 - k0]
        hit_rows[0, :n_hit_rows[0]] = hit_rows[k1 - k0, :n_hit_rows[0]]
        pblk[1:] = 0.0
    if record:
        start[n_points] = count
        clip_start[n_points] = n_clip
    return dt * total, count, n_clip, clip_start, start, Q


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
def _forward(pos, targets, stride, growth, reduction, q0, radius, dt, pm, pn, pg, clip_m,
             obs):
    """J, the clips (targets ``clip_m[clip_start[k]:clip_start[k + 1]]`` clip at step k,
    ascending) and the in-range pairs (offsets ``start`` by step)."""
    n_agents, n_points, _ = pos.shape
    K = n_points - 1
    M = targets.shape[1]
    r2 = radius * radius
    clip_start = np.zeros(n_points + 1, dtype=np.int64)
    n_clip = 0
    start = np.zeros(n_points + 1, dtype=np.int64)
    count = 0
    prev = np.empty(M)
    q = q0.copy()
    total = 0.5 * q.sum()
    for k in range(n_points):
        start[k] = count
        clip_start[k] = n_clip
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
                    if n_clip < clip_m.shape[0]:
                        clip_m[n_clip] = m
                    n_clip += 1
            prev[m] = p
        if k > 0:
            total += (0.5 if k == K else 1.0) * q.sum()
    start[n_points] = count
    clip_start[n_points] = n_clip
    return dt * total, count, n_clip, clip_start, start


@njit(cache=True)
def _reverse(n_agents, n_points, reduction, dt, clip_start, clip_m, start, pm, pn, pg, weights):
    """d(sum_m weights_m J_m)/ds from the forward pass' records: lam_k = dJ/dQ_k =
    dt w_k weights_m + mu_{k+1}, mu_k = lam_k [not clipped at k] (mu_0 = mu_{K+1} = 0),
    dJ/dP_{m,k} = -B dt/2 (mu_k + mu_{k+1}).

    In closed form ``mu_k = dt weights_m sum_{i=k}^{c-1} w_i`` with ``c`` the first clip of
    target m at or after k (K + 1 if none), so the pass only visits the records and the clips
    (the next clip of every target is tracked backwards), not every (step, target)."""
    K = n_points - 1
    M = weights.shape[0]
    grad = np.zeros((n_agents, n_points, 2))
    next_clip = np.full(M, K + 1, dtype=np.int64)  # first clip after the current step
    clip_now = np.full(M, -1, dtype=np.int64)  # == k: clipped at step k
    half = 0.5 * reduction * dt
    for k in range(K, -1, -1):
        for e in range(clip_start[k], clip_start[k + 1]):
            clip_now[clip_m[e]] = k
        for e in range(start[k], start[k + 1]):
            m = pm[e]
            scale = dt * weights[m]
            c = next_clip[m]
            # mu_{k+1}: sum_{i=k+1}^{c-1} w_i, w_K = 1/2 (0 if k = K)
            mu_next = scale * ((c - k - 1) - (0.5 if (c == K + 1 and k < K) else 0.0))
            if k == 0 or clip_now[m] == k:
                mu = 0.0
            else:
                mu = scale * ((c - k) - (0.5 if c == K + 1 else 0.0))
            g = -half * (mu + mu_next)
            if g != 0.0:
                n = pn[e]
                grad[n, k, 0] += g * pg[e, 0]
                grad[n, k, 1] += g * pg[e, 1]
        for e in range(clip_start[k], clip_start[k + 1]):
            next_clip[clip_m[e]] = k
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


def _run_simulate(pos, tgt, growth, reduction, q0, rad, dt, history, obs):
    grid = _grid(*tgt, rad)
    if grid is None:
        return _simulate(pos, *tgt, growth, reduction, q0, rad, dt, history, _sight(obs))
    none = np.empty(0, dtype=np.int32)
    J, _, _, _, _, Q = _grid_pass(pos, tgt[0], growth, reduction, q0, rad, dt, grid, _sight(obs),
                                  False, none, none, np.empty((0, 2)), np.empty(0, np.int64),
                                  history, False)
    return J, Q


def cost_from_positions(positions, targets, growth_rate, reduction_rate, initial, radius,
                        time_step, obstacles=None):
    """J for agent ``positions`` ``(N, K+1, 2)`` at ``t_k = k dt`` and ``targets`` ``(M, 2)``
    or, moving, ``(K+1, M, 2)``; ``obstacles`` ``(O, 3)`` block the line of sight (None:
    sensing sees through everything)."""
    pos, tgt, growth, q0, rad, obs = _prepare(positions, targets, growth_rate, initial, radius,
                                              obstacles)
    J, _ = _run_simulate(pos, tgt, growth, float(reduction_rate), q0, rad, float(time_step),
                         False, obs)
    return float(J)


def uncertainty_history(positions, targets, growth_rate, reduction_rate, initial, radius,
                        time_step, obstacles=None):
    """Q of every target at every step, shape ``(K+1, M)``."""
    pos, tgt, growth, q0, rad, obs = _prepare(positions, targets, growth_rate, initial, radius,
                                              obstacles)
    _, Q = _run_simulate(pos, tgt, growth, float(reduction_rate), q0, rad, float(time_step),
                         True, obs)
    return Q


#: pair- and clip-buffer sizes seen before, by (agents, steps, targets): spares a retry
_capacity_hint: dict[tuple[int, int, int], tuple[int, int]] = {}


def _forward_records(pos, tgt, growth, reduction, q0, rad, dt, obs):
    n_agents, n_points, _ = pos.shape
    key = (n_agents, n_points, tgt[0].shape[1])
    hint = _capacity_hint.get(key, (0, 0))
    cap = max(2 * n_agents * n_points, hint[0])
    clip_cap = max(n_points, hint[1])
    grid = _grid(*tgt, rad)
    while True:
        pm = np.empty(cap, dtype=np.int32)
        pn = np.empty(cap, dtype=np.int32)
        pg = np.empty((cap, 2))
        clip_m = np.empty(clip_cap, dtype=np.int64)
        if grid is None:
            J, count, n_clip, clip_start, start = _forward(pos, *tgt, growth, reduction, q0, rad,
                                                           dt, pm, pn, pg, clip_m, _sight(obs))
        else:
            J, count, n_clip, clip_start, start, _ = _grid_pass(
                pos, tgt[0], growth, reduction, q0, rad, dt, grid, _sight(obs), True, pm, pn, pg,
                clip_m, False, bool(np.isfinite(reduction) and np.all(dt * growth > 0.0)))
        if count <= cap and n_clip <= clip_cap:
            break
        cap = max(cap, int(count * 1.25))
        clip_cap = max(clip_cap, int(n_clip * 1.25))
    hint = _capacity_hint.get(key, (0, 0))
    _capacity_hint[key] = (max(hint[0], int(count * 1.25)), max(hint[1], int(n_clip * 1.25)))
    return J, (clip_start, clip_m, start, pm, pn, pg)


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
