"""The fast forward pass for static targets: a grid culls the (target, agent) pairs and Q
steps only where a target is detected (in closed form in between).

It finds the pairs and clips of :func:`persistmon.kernels.reference.forward` (the
specification) and agrees with it to rounding; :mod:`persistmon.uncertainty` builds the grid.
A step of :func:`grid_pass` is pair finding (the targets each agent detects, from its
neighbour list, remade by :func:`relist`; their miss products; the step's pairs and their
``dP_m/ds_n`` into the records, :func:`fix_rare` where an agent's factor is 0), then Q
stepping (every target with ``dense``, else the detected ones) and the clips. Pair finding
does not depend on Q: with ``pairs`` alone it does not step Q, so that another thread can
step Q and find the clips meanwhile.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from ..sensing import miss_gradient, miss_slope, sensor
from . import Pass, salt
from .reference import close_runs, visible


class Mode(NamedTuple):
    """What :func:`grid_pass` computes: the records' pairs, the clips, Q at every step, and
    whether every target steps at every step (``dense``, else only the detected ones)."""

    pairs: bool
    clips: bool
    history: bool
    dense: bool


@njit(cache=True, nogil=True)
def relist(n, ax, ay, targets, grid, listed2, home, size, near, near_x, near_y):
    """Remake agent ``n``'s list at ``(ax, ay)``: the targets within ``sqrt(listed2)`` (reach +
    skin) from the 3 x 3 cells around it. Called once the agent has moved ``skin`` away (every
    ~25 steps at speed 1, dt 0.01, r 1): not inlined, a call costs nothing here."""
    order, cell_start, params = grid
    x0, y0, inv = params[0], params[1], params[2]
    nx = int(params[3])
    ny = int(params[4])
    home[n, 0] = ax
    home[n, 1] = ay
    c = 0
    u = (ax - x0) * inv
    v = (ay - y0) * inv
    # more than a cell outside the targets' box (or nan): none within reach
    if u > -1.0 and u < nx + 1.0 and v > -1.0 and v < ny + 1.0:
        cx = int(np.floor(u))
        cy = int(np.floor(v))
        x_lo = max(cx - 1, 0)
        x_hi = min(cx + 1, nx - 1)
        for jy in range(max(cy - 1, 0), min(cy + 1, ny - 1) + 1):
            base = jy * nx
            for e in range(cell_start[base + x_lo], cell_start[base + x_hi + 1]):
                m = order[e]
                tx = targets[0, m, 0]
                ty = targets[0, m, 1]
                dx = ax - tx
                dy = ay - ty
                if dx * dx + dy * dy < listed2:
                    near[n, c] = m
                    near_x[n, c] = tx
                    near_y[n, c] = ty
                    c += 1
    size[n] = c


@njit(cache=True, nogil=True)
def fix_rare(k, n_pairs, pair_m, pair_n, pair_dx, pair_dy, sensors, heading, pg, ph, first):
    """The records of the step's pairs whose ``(1 - p_n) D_n`` is (nearly) 0, with the other
    agents' product formed as such (rare: as a branch in the main loop it cost 10%)."""
    kind, const, _ = sensors
    cap = pg.shape[0]
    for e in range(min(n_pairs, cap - first)):
        ne = pair_n[e]
        dx = pair_dx[e]
        dy = pair_dy[e]
        d = np.sqrt(dx * dx + dy * dy)
        if heading is not None:
            _, f, gx, gy, qx, qy = miss_gradient(sensor(kind, const, ne), dx, dy, d,
                                                 heading[ne, k, 0], heading[ne, k, 1])
            if f > 1e-200:
                continue
        else:
            f, slope = miss_slope(sensor(kind, const, ne), d)
            if f * d > 1e-200 or not d > 0.0:
                continue
        others = 1.0
        for j in range(n_pairs):
            if pair_m[j] == pair_m[e] and j != e:
                nj = pair_n[j]
                ex = pair_dx[j]
                ey = pair_dy[j]
                ej = np.sqrt(ex * ex + ey * ey)
                if heading is not None:
                    others *= miss_gradient(sensor(kind, const, nj), ex, ey, ej,
                                            heading[nj, k, 0], heading[nj, k, 1])[1]
                else:
                    others *= miss_slope(sensor(kind, const, nj), ej)[0]
        if heading is not None:
            pg[first + e, 0] = others * gx
            pg[first + e, 1] = others * gy
            if ph is not None:
                ph[first + e, 0] = others * qx
                ph[first + e, 1] = others * qy
        else:
            c = others * slope / d
            pg[first + e, 0] = c * dx
            pg[first + e, 1] = c * dy


@njit(cache=True, nogil=True)
def _pass(pos, targets, growth, reduction, q0, sensors, dt, grid, obs, pairs, clips, pm, pn, pg,
          runs, start, history, dense, heading, ph, head):
    """:func:`grid_pass` with its mode and records as arguments (``heading is None`` and
    ``ph is None`` are compiled away: numba prunes a branch on an argument, not on a field).

    Monolithic for speed: split into per-step functions (pair finding, records, Q stepping)
    that take the per-target state as named tuples, J+grad on thesis-multi-agent took
    1.96x as long (bench/ab_cost_gradient.py, 4 rounds on a loaded machine, median of the
    processes' medians 12.5 -> 24.7 ms; 1.6-2.0x in three runs), inlined or not. Kept whole,
    with only the rare blocks (:func:`relist`, :func:`fix_rare`) as calls of their own, it
    is 0.95x main's (6 rounds: J+grad median 2.95 -> 2.80 ms)."""
    n_agents, n_points, _ = pos.shape
    K = n_points - 1
    M = targets.shape[1]
    kind, const, reach2 = sensors
    stepping = clips or history or not pairs
    # start (if pairs): K + 2 entries, all written. The clip runs (if clips): see close_runs
    n_run = 0
    run_cap = runs.shape[0]
    for m in range(M if clips else 0):  # (the pairs-only thread leaves it to the other)
        head[m] = -1
    clip_at = np.full(M, -2, dtype=np.int64)
    Q = np.empty((n_points if history else 0, M))
    count = 0
    cap = pm.shape[0]
    skin = grid[2][5]
    moved2 = (0.99 * skin) ** 2  # remake the list past this (squared) displacement
    listed2 = (np.sqrt(reach2) + skin) ** 2
    # per agent: where its list was made (nan: not yet), the list, and its coordinates
    home = np.full((n_agents, 2), np.nan)
    n_near = np.zeros(n_agents, dtype=np.int64)
    near = np.empty((n_agents, M), dtype=np.int64)
    near_x = np.empty((n_agents, M))
    near_y = np.empty((n_agents, M))
    # the step's pairs (if pairs): target, agent, s_n - w_m and w (below)
    n_pairs = 0
    rare = False  # a pair whose (1 - p_n) D_n is (nearly) 0 at this step
    pair_m = np.empty(n_agents * M, dtype=np.int64)
    pair_n = np.empty(n_agents * M, dtype=np.int64)
    pair_dx = np.empty(n_agents * M)
    pair_dy = np.empty(n_agents * M)
    pair_w = np.empty(n_agents * M)
    if heading is None:
        n_head = 0
    else:
        n_head = n_agents * M
    # with headings: dp_n/ds_n and dp_n/dh_n over 1 - p_n (x, y)
    pair_gx = np.empty(n_head)
    pair_gy = np.empty(n_head)
    pair_hx = np.empty(n_head)
    pair_hy = np.empty(n_head)
    miss = np.empty(M)
    stamp = np.full(M, -1, dtype=np.int64)  # == k: in range at step k
    hits = np.empty(M, dtype=np.int64)
    prev_hits = np.empty(M, dtype=np.int64)
    touched = np.empty(M, dtype=np.int64)
    n_prev = 0
    p_now = np.zeros(M)  # P_{m,k}: zero but at the hits
    p_prev = np.zeros(M)  # P_{m,k-1}
    q = q0.copy()  # Q_m at step last[m]
    last = np.zeros(M, dtype=np.int64)
    part = np.zeros(M)  # dt^-1 J_m up to last[m], without Q_{m,0} / 2
    a = dt * growth
    cut = 0.5 * reduction * dt
    if history:
        for m in range(M):
            Q[0, m] = q[m]
    for k in range(n_points):
        if pairs:
            start[k] = count
        n_hits = 0
        n_pairs = 0
        for n in range(n_agents):
            ax = pos[n, k, 0]
            ay = pos[n, k, 1]
            hx = ax - home[n, 0]
            hy = ay - home[n, 1]
            if not hx * hx + hy * hy < moved2:  # moved away (or nan): a new list
                relist(n, ax, ay, targets, grid, listed2[n], home, n_near, near, near_x,
                       near_y)
            model = sensor(kind, const, n)  # in registers through the loop
            if heading is not None:
                h0 = heading[n, k, 0]
                h1 = heading[n, k, 1]
            for i in range(n_near[n]):
                tx = near_x[n, i]
                ty = near_y[n, i]
                dx = ax - tx
                dy = ay - ty
                d2 = dx * dx + dy * dy
                seen = d2 < reach2[n]
                if obs is not None:
                    seen = seen and visible(ax, ay, tx, ty, obs)
                if seen:
                    m = near[n, i]
                    d = np.sqrt(d2)
                    if heading is None:
                        f, slope = miss_slope(model, d)
                    else:
                        on, f, gx, gy, qx, qy = miss_gradient(model, dx, dy, d, h0, h1)
                        if not on:  # outside a camera's sector: p = 0
                            continue
                    if stamp[m] != k:
                        stamp[m] = k
                        miss[m] = f
                        hits[n_hits] = m
                        n_hits += 1
                    else:
                        miss[m] *= f
                    if pairs:
                        # dP/ds_n = prod_{i != n} (1 - p_i) p_n'(D_n) (s_n - w_m) / D_n: the
                        # others' product is the whole one (known after the step's agents)
                        # over 1 - p_n, so w = p_n' / ((1 - p_n) D_n) now, and c = miss w
                        # below; where (1 - p_n) D_n is (nearly) 0, the factors' product in
                        # a rare second loop (as a branch there, it cost 10%)
                        if heading is None:
                            fd = f * d
                            if fd > 1e-200:
                                pair_w[n_pairs] = slope / fd
                            else:
                                pair_w[n_pairs] = 0.0
                                rare = True
                        else:  # the same with the gradients as vectors
                            if f > 1e-200:
                                fi = 1.0 / f
                                pair_gx[n_pairs] = gx * fi
                                pair_gy[n_pairs] = gy * fi
                                pair_hx[n_pairs] = qx * fi
                                pair_hy[n_pairs] = qy * fi
                            else:
                                pair_gx[n_pairs] = 0.0
                                pair_gy[n_pairs] = 0.0
                                pair_hx[n_pairs] = 0.0
                                pair_hy[n_pairs] = 0.0
                                rare = True
                        pair_m[n_pairs] = m
                        pair_n[n_pairs] = n
                        pair_dx[n_pairs] = dx
                        pair_dy[n_pairs] = dy
                        n_pairs += 1
        if pairs:
            # the records: c (s_n - w_m) with c = dP/dD_n / D_n (0 where an agent is on the
            # target, as in record)
            first = count
            for e in range(n_pairs):
                if count < cap:
                    pm[count] = pair_m[e]
                    pn[count] = pair_n[e]
                    if heading is None:
                        c = miss[pair_m[e]] * pair_w[e]
                        pg[count, 0] = c * pair_dx[e]
                        pg[count, 1] = c * pair_dy[e]
                    else:
                        c = miss[pair_m[e]]
                        pg[count, 0] = c * pair_gx[e]
                        pg[count, 1] = c * pair_gy[e]
                        if ph is not None:
                            ph[count, 0] = c * pair_hx[e]
                            ph[count, 1] = c * pair_hy[e]
                count += 1
            if rare:
                fix_rare(k, n_pairs, pair_m, pair_n, pair_dx, pair_dy, sensors, heading, pg, ph,
                         first)
                rare = False
        if not stepping:
            continue
        for i in range(n_hits):
            m = hits[i]
            p_now[m] = 1.0 - miss[m]
        # the targets detected at k or at k - 1: the only ones that can clip into k
        n_touched = n_hits
        for i in range(n_hits):  # (a slice copy compiles numba's str formatting in)
            touched[i] = hits[i]
        for i in range(n_prev):
            m = prev_hits[i]
            if stamp[m] != k:
                touched[n_touched] = m
                n_touched += 1
        if k > 0 and dense:
            # every target steps (a loop without a reduction: it vectorizes)
            w = 0.5 if k == K else 1.0
            for m in range(M):
                nq = q[m] + (a[m] - cut * (p_prev[m] + p_now[m]))
                nq = nq if nq > 0.0 else 0.0
                q[m] = nq
                part[m] += w * nq
            if history:
                for m in range(M):
                    Q[k, m] = q[m]
            if clips:
                # the new-run block is written out here, below and in forward: as an inlined
                # helper taking the arrays it made the pass ~2x slower (numba 0.68)
                for i in range(n_touched):
                    m = touched[i]
                    zero = q[m] == 0.0
                    if zero & (clip_at[m] != k - 1):  # a new run (& : one, rare, branch)
                        hm = head[m]
                        if 0 <= hm < run_cap:
                            runs[hm, 1] = clip_at[m]
                        if n_run < run_cap:
                            runs[n_run, 0] = k
                            runs[n_run, 2] = hm
                        head[m] = n_run
                        n_run += 1
                    clip_at[m] = k if zero else clip_at[m]
        elif k > 0:
            w = 0.5 if k == K else 1.0
            # the Lindley step into k of the targets detected at k - 1 or k, after their
            # closed-form run up to k - 1
            for i in range(n_touched):
                m = touched[i]
                n = k - 1 - last[m]  # 0 but after a run undetected: adds 0 then
                qm = q[m]
                if history:
                    for e in range(1, n + 1):
                        Q[last[m] + e, m] = qm + e * a[m]
                part[m] += n * qm + a[m] * (0.5 * n * (n + 1))
                qm += n * a[m]
                nq = qm + (a[m] - cut * (p_prev[m] + p_now[m]))
                if not nq > 0.0:  # the max clips (also catches nan, as the plain loop)
                    nq = 0.0
                    if clips:
                        if clip_at[m] != k - 1:  # a new run
                            hm = head[m]
                            if 0 <= hm < run_cap:
                                runs[hm, 1] = clip_at[m]
                            if n_run < run_cap:
                                runs[n_run, 0] = k
                                runs[n_run, 2] = hm
                            head[m] = n_run
                            n_run += 1
                        clip_at[m] = k
                q[m] = nq
                last[m] = k
                part[m] += w * nq
                if history:
                    Q[k, m] = nq
        for i in range(n_prev):
            p_prev[prev_hits[i]] = 0.0
        for i in range(n_hits):
            m = hits[i]
            p_prev[m] = p_now[m]
            p_now[m] = 0.0
            prev_hits[i] = m
        n_prev = n_hits
    total = 0.0
    for m in range(M):
        n = K - last[m]
        if n > 0 and not dense:  # the run up to K, whose last step weighs 1/2
            if history:
                for e in range(1, n + 1):
                    Q[last[m] + e, m] = q[m] + e * a[m]
            part[m] += n * q[m] + a[m] * (0.5 * n * (n + 1)) - 0.5 * (q[m] + n * a[m])
        total += 0.5 * q0[m] + part[m]
    if pairs:
        start[n_points] = count
    if clips:
        close_runs(runs, head, clip_at)
    return Pass(dt * total if stepping else np.nan, count, n_run, Q)


def grid_pass(pos, targets, growth, reduction, q0, sensors, dt, grid, obs, heading, mode, rec):
    """J (and, if ``pairs``, the in-range pairs as :func:`~persistmon.kernels.reference.forward`,
    if ``clips`` its clips; if
    ``history``, Q at every step as :func:`~persistmon.kernels.reference.simulate`) for static
    targets through the grid,
    stepping Q only where the detection is not zero. The pairs do not depend on Q: with
    ``pairs`` alone it does not step Q (and J is nan), so that another thread can step Q
    and find the clips meanwhile.

    Each agent keeps a neighbour list: the targets within ``reach + skin`` of where it was
    when the list was made (from the 3 x 3 cells around it), remade once it has moved
    ``skin`` away; until then every target within its support ``reach`` is on the list, so
    only those are tested (a few, where the cells hold many more).

    A target undetected at ``t_{k-1}`` and ``t_k`` grows by ``a = dt A_m`` over the step and
    cannot clip (``Q >= 0`` and ``a > 0``, which the caller ensures:
    :func:`persistmon.uncertainty._lazy_ok`), so only the detected targets can clip. With
    ``dense`` every target steps at every step (a loop that vectorizes: the cheaper way for a
    few dozen targets); otherwise Q steps only where the target is detected at ``k - 1`` or
    ``k``, and over a run of ``n`` undetected steps from ``Q_j`` it is ``Q_j + i a`` with part
    ``n Q_j + a n (n + 1) / 2`` of J, in closed form, so J and its records cost O(K N + pairs),
    not O(K M).

    The pairs and the clips are the plain loop's (a clip could differ only where Q lands
    within rounding of 0); J, Q and the records agree with it to rounding, not bit for bit
    (sums grouped otherwise; the other agents' miss product is the whole product over the
    agent's factor, or, where that factor is 0 or nearly, their factors' product).

    ``mode`` (:class:`Mode`) says what to compute, ``rec``
    (:class:`~persistmon.kernels.Records`) the buffers the records go to; returns a
    :class:`~persistmon.kernels.Pass`.

    ``heading`` ``(N, K+1, 2)`` (the agents' unit headings) is None on the fast path (every
    model of :data:`~persistmon.sensing.FAST_KINDS`), whose loop then has no code of the
    general one; else the models go through :func:`~persistmon.sensing.miss_gradient`, and
    with ``ph`` (a model with heading: a camera) the records also hold ``dP/dh``."""
    return _pass(pos, targets, growth, reduction, q0, sensors, dt, grid, obs, mode.pairs,
                 mode.clips, rec.pm, rec.pn, rec.pg, rec.runs, rec.start, mode.history,
                 mode.dense, heading, rec.ph, rec.head)


salt(_pass, relist, fix_rare)
