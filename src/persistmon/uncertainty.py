"""Uncertainty dynamics, the cost J and its exact gradient in the agents' positions.

Discrete time (docs/model.md#discrete-time), with ``P_{m,k} = 1 - prod_n (1 - p_n)`` the
joint detection at ``t_k`` of the agents' detection models (:mod:`persistmon.sensing`; the compiled
:func:`~persistmon.sensing.miss_slope` gives each ``1 - p_n`` and ``dp_n/dD``):

* Lindley recursion with the trapezoid rule in P,
  ``Q_{m,k+1} = max(0, Q_{m,k} + dt (A_m - B (P_{m,k} + P_{m,k+1}) / 2))`` (eq. 3.9: Q never
  goes negative and stays at 0 while ``A_m <= B P_m``); second order in dt, and the scheme of
  the independent values of docs/model.md#reference-values;
* trapezoid rule ``J = dt sum_m (Q_{m,0}/2 + Q_{m,1} + ... + Q_{m,K-1} + Q_{m,K}/2)`` (eq. 3.10).

The gradient is the IPA of docs/model.md#reverse-pass: ``grad Q`` resets to 0 where the
max clips (eq. 3.40-3.41), so ``dJ/dQ_{m,k} = lam_{m,k}`` obeys
``lam_{m,k} = dt w_k + lam_{m,k+1} [not clipped at k+1]``, and ``P_{m,k}`` enters the steps
into ``k`` and ``k+1``: ``dJ/dP_{m,k} = -B dt/2 (mu_{m,k} + mu_{m,k+1})`` with
``mu_{m,j} = lam_{m,j} [not clipped at j]`` (0 outside ``1..K``). The loop only needs the
(target, agent) pairs within sensing range, which the forward pass records, and the clips, as
runs of consecutive steps (:func:`_close_runs`): between two clips ``mu`` has a closed form
(a sum of ``dt w_k``), so the reverse pass costs O(records + runs + K), not O(K M). The pairs
do not depend on Q: on two threads, one finds them while the other steps Q, and the reverse
pass shares its steps out (:mod:`persistmon.parallel`; the same numbers). The result is
``dJ/ds`` for every agent and step, which :mod:`persistmon.motion` pulls back to the
trajectory parameters: ``grad J = sum_k dJ/ds_k . ds_k/dz`` (eq. 3.44 in discrete form).

Targets are ``(M, 2)`` (static) or ``(K+1, M, 2)`` (moving: ``w_m(t_k)`` at every step). The
kernels see both as ``(S, M, 2)`` and read step ``k``'s row ``k * stride`` (stride 0 or 1), so
static targets cost nothing extra. Target paths do not depend on the agents' parameters, so
``dJ/ds`` keeps its form with ``w_m`` replaced by ``w_m(t_k)``, and stays exact.

Static targets (from ``_GRID_MIN_TARGETS`` of them on) go through :func:`_grid_pass`, which
culls the pairs with a grid of cells wider than every agent's detection support and steps Q
only where a target is detected (in closed form in between); it finds the same pairs and
clips as the plain loop that moving targets keep (in another order within a step), and J, Q
and the records to rounding.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from . import parallel, workspace
from .polygons import as_shapes, cache_with_models_and_shapes, segment_blocked
from .sensing import (
    cache_with_models,
    general,
    miss_gradient,
    miss_slope,
    pack,
    sensor,
    travel_headings,
    travel_headings_vjp,
    uses_heading,
)


@njit(cache=True, nogil=True, inline="always")
def _visible(ax, ay, tx, ty, obs):
    """Whether the segment from the agent ``(ax, ay)`` to the target ``(tx, ty)`` misses every
    obstacle of the :class:`~persistmon.polygons.Shapes` pack ``obs``, discs and polygons
    (line of sight: :func:`persistmon.polygons.segment_blocked`, the one kernel for every
    caller)."""
    return not segment_blocked(ax, ay, tx, ty, obs)


def _sight(obs):
    """The obstacles the kernels test line of sight against (a
    :class:`~persistmon.polygons.Shapes` pack), or None. The kernels are compiled separately
    for None (``if obs is not None`` is pruned at compile time): without visibility code the
    hot loop stays as tight as a plain cost loop (3x faster)."""
    return obs if obs.count else None


# -- spatial culling for static targets -----------------------------------------------------
# Detection has compact support (p = 0 beyond the model's support, sensing.pack's reach), so
# with static targets binned once into a uniform grid of cells wider than every support plus
# a skin, the targets within reach + skin of an agent are in the 3 x 3 cells around its own
# (a target two cells away is more than a cell width away). Each agent keeps those as a
# neighbour list (a Verlet list) until it has moved a skin away, so the kernels test a few
# targets per agent and step instead of all M, and find exactly the pairs the plain loop
# finds; each target's miss product is formed in agent order n = 0..N-1 as in the plain loop.

#: use the grid for static targets from this many targets on (tests set 0 or a huge value)
_GRID_MIN_TARGETS = 8
_GRID_MARGIN = 1.01  # cell width / (largest support + skin): room for the cell index' rounding
#: the neighbour lists' skin, in units of the largest support: lists hold the targets within
#: reach + skin and last until the agent has moved that far (at speed 1, dt 0.01 and r 1: 25 steps)
_SKIN = 0.25


_grid_cache: dict[tuple, tuple | None] = {}


def _grid(tgt, stride, reach):
    """:func:`_make_grid`, remembered for the last few target sets (a problem's targets and
    supports are the same from call to call)."""
    if stride != 0 or tgt.shape[1] < max(1, _GRID_MIN_TARGETS):  # moving or few targets
        return None
    key = (tgt.tobytes(), tgt.shape, reach.tobytes(), _GRID_MIN_TARGETS, _SKIN, _GRID_MARGIN)
    grid = _grid_cache.get(key, False)
    if grid is False:
        if len(_grid_cache) >= 8:
            _grid_cache.clear()
        grid = _grid_cache[key] = _make_grid(tgt, stride, reach)
    return grid


def _make_grid(tgt, stride, reach):
    """``(order, cell_start, params)`` binning static targets, or None (moving targets, few
    targets, or supports the grid cannot use: an unbounded one, say).
    ``params = (x0, y0, 1/width, nx, ny, skin)``; the targets of cell ``c = iy * nx + ix``
    are ``order[cell_start[c]:cell_start[c + 1]]``, ascending."""
    M = tgt.shape[1]
    if stride != 0 or M < max(1, _GRID_MIN_TARGETS) or reach.size == 0:
        return None
    rmax = float(np.abs(reach).max())  # inf (unbounded): no grid
    xy = tgt[0]
    if not (np.isfinite(rmax) and rmax > 0.0 and np.all(np.isfinite(xy))):
        return None
    lo = xy.min(axis=0)
    span = xy.max(axis=0) - lo
    skin = _SKIN * rmax
    width = _GRID_MARGIN * (rmax + skin)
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
    return order, cell_start, np.array([lo[0], lo[1], inv, nx, ny, skin], dtype=np.float64)


@njit(cache=True, nogil=True)
def _grid_pass(pos, targets, growth, reduction, q0, sensors, dt, grid, obs, pairs, clips, pm, pn,
               pg, runs, start, history, dense, heading, ph):
    """J (and, if ``pairs``, the in-range pairs as :func:`_forward`, if ``clips`` its clips; if
    ``history``, Q at every step as :func:`_simulate`) for static targets through the grid,
    stepping Q only where the detection is not zero. The pairs do not depend on Q: with
    ``pairs`` alone it does not step Q (and J is nan), so that another thread can step Q
    and find the clips meanwhile.

    Each agent keeps a neighbour list: the targets within ``reach + skin`` of where it was
    when the list was made (from the 3 x 3 cells around it), remade once it has moved
    ``skin`` away; until then every target within its support ``reach`` is on the list, so
    only those are tested (a few, where the cells hold many more).

    A target undetected at ``t_{k-1}`` and ``t_k`` grows by ``a = dt A_m`` over the step and
    cannot clip (``Q >= 0`` and ``a > 0``, which the caller ensures: :func:`_lazy_ok`), so
    only the detected targets can clip. With ``dense`` every target steps at every step (a
    loop that vectorizes: the cheaper way for a few dozen targets); otherwise Q steps only
    where the target is detected at ``k - 1`` or ``k``, and over a run of ``n`` undetected
    steps from ``Q_j`` it is ``Q_j + i a`` with part ``n Q_j + a n (n + 1) / 2`` of J, in
    closed form, so J and its records cost O(K N + pairs), not O(K M).

    The pairs and the clips are the plain loop's (a clip could differ only where Q lands
    within rounding of 0); J, Q and the records agree with it to rounding, not bit for bit
    (sums grouped otherwise; the other agents' miss product is the whole product over the
    agent's factor, or, where that factor is 0 or nearly, their factors' product).

    ``heading`` ``(N, K+1, 2)`` (the agents' unit headings) is None on the fast path (every
    model of :data:`~persistmon.sensing.FAST_KINDS`), whose loop then has no code of the
    general one; else the models go through :func:`~persistmon.sensing.miss_gradient`, and
    with ``ph`` (a model with heading: a camera) the records also hold ``dP/dh``."""
    n_agents, n_points, _ = pos.shape
    K = n_points - 1
    M = targets.shape[1]
    kind, const, reach2 = sensors
    stepping = clips or history or not pairs
    # start (if pairs): K + 2 entries, all written. The clip runs (if clips): see _close_runs
    n_run = 0
    run_cap = runs.shape[0]
    head = np.full(M, -1, dtype=np.int64)
    clip_at = np.full(M, -2, dtype=np.int64)
    Q = np.empty((n_points if history else 0, M))
    count = 0
    cap = pm.shape[0]
    order, cell_start, params = grid
    x0 = params[0]
    y0 = params[1]
    inv = params[2]
    nx = int(params[3])
    ny = int(params[4])
    skin = params[5]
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
                            if dx * dx + dy * dy < listed2[n]:
                                near[n, c] = m
                                near_x[n, c] = tx
                                near_y[n, c] = ty
                                c += 1
                n_near[n] = c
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
                    seen = seen and _visible(ax, ay, tx, ty, obs)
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
            # target, as in _record)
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
                if heading is not None:  # (compiled away without headings)
                    rare = False
                    for e in range(min(n_pairs, cap - first)):
                        ne = pair_n[e]
                        dx = pair_dx[e]
                        dy = pair_dy[e]
                        d = np.sqrt(dx * dx + dy * dy)
                        _, f, gx, gy, qx, qy = miss_gradient(sensor(kind, const, ne), dx, dy, d,
                                                             heading[ne, k, 0], heading[ne, k, 1])
                        if f > 1e-200:
                            continue
                        others = 1.0
                        for j in range(n_pairs):
                            if pair_m[j] == pair_m[e] and j != e:
                                nj = pair_n[j]
                                ex = pair_dx[j]
                                ey = pair_dy[j]
                                ej = np.sqrt(ex * ex + ey * ey)
                                others *= miss_gradient(sensor(kind, const, nj), ex, ey, ej,
                                                        heading[nj, k, 0], heading[nj, k, 1])[1]
                        pg[first + e, 0] = others * gx
                        pg[first + e, 1] = others * gy
                        if ph is not None:
                            ph[first + e, 0] = others * qx
                            ph[first + e, 1] = others * qy
            if rare:
                rare = False
                for e in range(min(n_pairs, cap - first)):
                    dx = pair_dx[e]
                    dy = pair_dy[e]
                    d = np.sqrt(dx * dx + dy * dy)
                    f, slope = miss_slope(sensor(kind, const, pair_n[e]), d)
                    if f * d > 1e-200 or not d > 0.0:
                        continue
                    others = 1.0
                    for j in range(n_pairs):
                        if pair_m[j] == pair_m[e] and j != e:
                            ex = pair_dx[j]
                            ey = pair_dy[j]
                            others *= miss_slope(sensor(kind, const, pair_n[j]),
                                                 np.sqrt(ex * ex + ey * ey))[0]
                    c = others * slope / d
                    pg[first + e, 0] = c * dx
                    pg[first + e, 1] = c * dy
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
                # the new-run block is written out here, below and in _forward: as an inlined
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
        _close_runs(runs, head, clip_at)
    return dt * total if stepping else np.nan, count, n_run, head, start, Q


@njit(cache=True, nogil=True)
def _close_runs(runs, head, clip_at):
    """Every target's latest clip run ends at its last clip.

    The runs of clips (the steps where the max clips Q to 0, which come in long stretches
    while an agent lingers) are ``runs[r] = (first, last, previous)``: the run's first and
    last step and the target's run before it (-1 if none), in order of their first step;
    ``head[m]`` is target m's latest. A run's ``last`` is written when the target's next one
    begins, or here."""
    for m in range(head.shape[0]):
        hm = head[m]
        if 0 <= hm < runs.shape[0]:
            runs[hm, 1] = clip_at[m]


@njit(cache=True, nogil=True, inline="always")
def _detect_row(pos, k, targets, stride, sensors, out, obs, heading):
    """Joint detection ``P_m`` of every target at step ``k`` into ``out``. Inlined: called,
    it reads the agents' models from memory at every step (10% of the plain J loop)."""
    n_agents = pos.shape[0]
    kind, const, reach2 = sensors
    row = k * stride
    for m in range(targets.shape[1]):
        tx = targets[row, m, 0]
        ty = targets[row, m, 1]
        miss = 1.0
        for n in range(n_agents):
            dx = pos[n, k, 0] - tx
            dy = pos[n, k, 1] - ty
            d2 = dx * dx + dy * dy
            seen = d2 < reach2[n]
            if obs is not None:
                seen = seen and _visible(pos[n, k, 0], pos[n, k, 1], tx, ty, obs)
            if seen:
                if heading is None:
                    miss *= miss_slope(sensor(kind, const, n), np.sqrt(d2))[0]
                else:
                    miss *= miss_gradient(sensor(kind, const, n), dx, dy, np.sqrt(d2),
                                          heading[n, k, 0], heading[n, k, 1])[1]
        out[m] = 1.0 - miss


@njit(cache=True, nogil=True)
def _simulate(pos, targets, stride, growth, reduction, q0, sensors, dt, history, obs, heading):
    """J, and Q at every step if ``history`` (else an empty array)."""
    n_points = pos.shape[1]
    K = n_points - 1
    M = targets.shape[1]
    q = q0.copy()
    Q = np.empty((n_points if history else 0, M))
    if history:
        for m in range(M):
            Q[0, m] = q[m]
    p_now = np.empty(M)
    p_next = np.empty(M)
    _detect_row(pos, 0, targets, stride, sensors, p_now, obs, heading)
    total = 0.5 * q.sum()
    for k in range(K):
        _detect_row(pos, k + 1, targets, stride, sensors, p_next, obs, heading)
        for m in range(M):
            nq = q[m] + dt * (growth[m] - 0.5 * reduction * (p_now[m] + p_next[m]))
            q[m] = nq if nq > 0.0 else 0.0
        if history:
            for m in range(M):
                Q[k + 1, m] = q[m]
        w = 0.5 if k + 1 == K else 1.0
        total += w * q.sum()
        p_now, p_next = p_next, p_now
    return dt * total, Q


@njit(cache=True, nogil=True, inline="always")
def _record(pos, k, m, tx, ty, sensors, pm, pn, pg, count, obs, heading, ph):
    """Record ``dP_m/ds_n`` at step ``k`` for every agent ``n`` in range of target ``m``.

    ``P = 1 - prod_i (1 - p_i(D_i))`` over the agents in range, so
    ``dP/ds_n = prod_{i != n} (1 - p_i) p_n'(D_n) (s_n - w_m) / D_n`` (the others' product
    formed as such: no division by ``1 - p_n``, which may be 0). Kept out of the main
    loop so that loop stays as tight as the plain cost loop. Past the buffers' capacity it
    only counts, and the caller retries with room for all. Inlined: a call per pair costs
    more than the work. With ``heading`` (models that need it), ``dP/ds_n`` and ``dP/dh_n``
    from :func:`~persistmon.sensing.miss_gradient`, the latter into ``ph``.
    """
    n_agents = pos.shape[0]
    cap = pm.shape[0]
    kind, const, reach2 = sensors
    if heading is not None:
        for n in range(n_agents):
            dx = pos[n, k, 0] - tx
            dy = pos[n, k, 1] - ty
            d2 = dx * dx + dy * dy
            if not d2 < reach2[n]:
                continue
            if obs is not None:
                if not _visible(pos[n, k, 0], pos[n, k, 1], tx, ty, obs):
                    continue
            on, _, gx, gy, qx, qy = miss_gradient(sensor(kind, const, n), dx, dy, np.sqrt(d2),
                                                  heading[n, k, 0], heading[n, k, 1])
            if not on:
                continue
            if count < cap:
                others = 1.0
                for i in range(n_agents):
                    if i != n:
                        ex = pos[i, k, 0] - tx
                        ey = pos[i, k, 1] - ty
                        e2 = ex * ex + ey * ey
                        seen = e2 < reach2[i]
                        if obs is not None:
                            seen = seen and _visible(pos[i, k, 0], pos[i, k, 1], tx, ty, obs)
                        if seen:
                            others *= miss_gradient(sensor(kind, const, i), ex, ey, np.sqrt(e2),
                                                    heading[i, k, 0], heading[i, k, 1])[1]
                pm[count] = m
                pn[count] = n
                pg[count, 0] = others * gx
                pg[count, 1] = others * gy
                if ph is not None:
                    ph[count, 0] = others * qx
                    ph[count, 1] = others * qy
            count += 1
        return count
    for n in range(n_agents):
        dx = pos[n, k, 0] - tx
        dy = pos[n, k, 1] - ty
        d2 = dx * dx + dy * dy
        if not d2 < reach2[n]:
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
                    seen = e2 < reach2[i]
                    if obs is not None:
                        seen = seen and _visible(pos[i, k, 0], pos[i, k, 1], tx, ty, obs)
                    if seen:
                        others *= miss_slope(sensor(kind, const, i), np.sqrt(e2))[0]
            d = np.sqrt(d2)
            c = others * miss_slope(sensor(kind, const, n), d)[1] / d if d > 0.0 else 0.0
            pm[count] = m
            pn[count] = n
            pg[count, 0] = c * dx
            pg[count, 1] = c * dy
        count += 1
    return count


@njit(cache=True, nogil=True)
def _forward(pos, targets, stride, growth, reduction, q0, sensors, dt, pm, pn, pg, runs, start,
             obs, heading, ph):
    """J, the in-range pairs (offsets ``start`` by step) and the clip runs (``runs[:n_run]``
    and ``head``, as :func:`_close_runs` tells)."""
    n_agents, n_points, _ = pos.shape
    K = n_points - 1
    M = targets.shape[1]
    kind, const, reach2 = sensors
    n_run = 0  # start: K + 2 entries, all written
    run_cap = runs.shape[0]
    head = np.full(M, -1, dtype=np.int64)
    clip_at = np.full(M, -2, dtype=np.int64)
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
                seen = d2 < reach2[n]
                if obs is not None:
                    seen = seen and _visible(pos[n, k, 0], pos[n, k, 1], tx, ty, obs)
                if seen:
                    if heading is None:
                        miss *= miss_slope(sensor(kind, const, n), np.sqrt(d2))[0]
                        hit = True
                    else:
                        on, f, _, _, _, _ = miss_gradient(sensor(kind, const, n), dx, dy,
                                                          np.sqrt(d2), heading[n, k, 0],
                                                          heading[n, k, 1])
                        if on:
                            miss *= f
                            hit = True
            if hit:
                count = _record(pos, k, m, tx, ty, sensors, pm, pn, pg, count, obs, heading, ph)
            p = 1.0 - miss
            if k > 0:
                nq = q[m] + dt * (growth[m] - 0.5 * reduction * (prev[m] + p))
                if nq > 0.0:
                    q[m] = nq
                else:
                    q[m] = 0.0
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
            prev[m] = p
        if k > 0:
            total += (0.5 if k == K else 1.0) * q.sum()
    start[n_points] = count
    _close_runs(runs, head, clip_at)
    return dt * total, count, n_run, head, start


@njit(cache=True, nogil=True)
def _reverse(n_agents, n_points, reduction, dt, runs, head, start, pm, pn, pg, ph, weights, grad,
             grad_h, lo, hi):
    """d(sum_m weights_m J_m)/ds at the steps ``lo .. hi - 1`` into ``grad`` ``(N, K+1, 2)``
    from the forward pass' records: lam_k = dJ/dQ_k = dt w_k weights_m + mu_{k+1},
    mu_k = lam_k [not clipped at k] (mu_0 = mu_{K+1} = 0), dJ/dP_{m,k} = -B dt/2 (mu_k +
    mu_{k+1}).

    In closed form ``mu_k = dt weights_m sum_{i=k}^{c-1} w_i`` with ``c`` the first clip of
    target m at or after k (K + 1 if none), so the pass only visits the records and the clip
    runs (:func:`_close_runs`; each target's walked back from its latest as the steps go
    back), not every (step, target). The steps' results do not depend on ``lo, hi``: two
    calls can share the steps out. With heading records ``ph`` (else None), ``dJ/dh`` into
    ``grad_h`` the same way."""
    K = n_points - 1
    M = weights.shape[0]
    grad[:, lo:hi] = 0.0
    if ph is not None:
        grad_h[:, lo:hi] = 0.0
    cur = head.copy()  # per target: its latest run that starts at or before the step
    after = np.full(M, K + 1, dtype=np.int64)  # and the first step of the run after that one
    top = hi - 1
    for m in range(M):
        r = cur[m]
        while r >= 0 and runs[r, 0] > top:
            after[m] = runs[r, 0]
            r = runs[r, 2]
        cur[m] = r
    half = 0.5 * reduction * dt
    for k in range(top, lo - 1, -1):
        for e in range(start[k], start[k + 1]):
            m = pm[e]
            r = cur[m]
            while r >= 0 and runs[r, 0] > k:
                after[m] = runs[r, 0]
                r = runs[r, 2]
            cur[m] = r
            inside = r >= 0 and runs[r, 1] >= k  # clipped at k
            c = k + 1 if inside and k < runs[r, 1] else after[m]  # the first clip after k
            scale = dt * weights[m]
            # mu_{k+1}: sum_{i=k+1}^{c-1} w_i, w_K = 1/2 (0 if k = K)
            mu_next = scale * ((c - k - 1) - (0.5 if (c == K + 1 and k < K) else 0.0))
            if k == 0 or inside:
                mu = 0.0
            else:
                mu = scale * ((c - k) - (0.5 if c == K + 1 else 0.0))
            g = -half * (mu + mu_next)
            if g != 0.0:
                n = pn[e]
                grad[n, k, 0] += g * pg[e, 0]
                grad[n, k, 1] += g * pg[e, 1]
                if ph is not None:
                    grad_h[n, k, 0] += g * ph[e, 0]
                    grad_h[n, k, 1] += g * ph[e, 1]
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


def _prepare(positions, targets, growth, q0, radius, obstacles, models):
    """The kernels' arguments; ``sen`` is :func:`persistmon.sensing.pack`'s
    ``(sensors, reach)`` of the team's models and radii."""
    obs = as_shapes(np.zeros((0, 3)) if obstacles is None else obstacles)
    pos = np.ascontiguousarray(positions, dtype=np.float64)
    return (pos, _targets(targets, pos.shape[1]),
            np.ascontiguousarray(growth, dtype=np.float64),
            np.ascontiguousarray(q0, dtype=np.float64),
            pack(models, radius), obs)


def _headings(pos, models, headings):
    """The kernels' ``heading`` and whether they record ``dP/dh``: None (the fast path, its
    code compiled without the general one) where every model is of
    :data:`~persistmon.sensing.FAST_KINDS`; else the agents' unit headings ``(N, K+1, 2)``,
    ``headings`` if given, else the paths' direction of travel
    (:func:`~persistmon.sensing.travel_headings`), read only where a model needs one (zeros
    where none does). Returns it, whether some model needs it, and whether it is the
    direction of travel."""
    N = pos.shape[0]
    if not general(models, N):
        return None, False, False
    if not uses_heading(models, N):
        return _zero_headings(pos.shape), False, False
    if headings is None:
        return np.ascontiguousarray(travel_headings(pos)), True, True
    head = np.ascontiguousarray(headings, dtype=np.float64)
    if head.shape != pos.shape:
        raise ValueError(f"headings must have the positions' shape {pos.shape} (got "
                         f"{head.shape})")
    return head, True, False


_zero_cache: dict[tuple, np.ndarray] = {}


def _zero_headings(shape):
    """Read-only zeros of ``shape`` (the general path's headings that no model reads)."""
    z = _zero_cache.get(shape)
    if z is None:
        if len(_zero_cache) >= 8:
            _zero_cache.clear()
        z = _zero_cache[shape] = np.zeros(shape)
        z.flags.writeable = False
    return z


def _lazy_ok(growth, reduction, q0, dt):
    """Whether :func:`_grid_pass` applies: undetected targets grow (``dt A_m > 0``) from
    ``Q_0 >= 0``, so they never clip, and B is finite (true of every valid scenario)."""
    return bool(np.isfinite(reduction) and np.all(dt * growth > 0.0) and np.all(q0 >= 0.0))


#: step every target at every step (dense) up to this many targets, else only the detected
#: ones (on bench/cost_gradient.py's two cases, dense is 1.3x faster for J at 25 targets and
#: 1.3x slower at 100)
_DENSE_MAX_TARGETS = 48


def _dense(q0) -> bool:
    return q0.shape[0] <= _DENSE_MAX_TARGETS


def _grid_for(tgt, growth, reduction, q0, sen, dt):
    """The grid of :func:`_grid`, or None where :func:`_grid_pass` does not apply."""
    return _grid(*tgt, sen[1]) if _lazy_ok(growth, reduction, q0, dt) else None


_NO_RUNS = np.empty((0, 3), dtype=np.int64)


def _run_simulate(pos, tgt, growth, reduction, q0, sen, dt, history, obs, head=None):
    grid = _grid_for(tgt, growth, reduction, q0, sen, dt)
    if grid is None:
        return _simulate(pos, *tgt, growth, reduction, q0, sen[0], dt, history, _sight(obs),
                         head)
    none = np.empty(0, dtype=np.int32)
    no_steps = np.empty(0, dtype=np.int64)
    J, _, _, _, _, Q = _grid_pass(pos, tgt[0], growth, reduction, q0, sen[0], dt, grid,
                                  _sight(obs), False, False, none, none, np.empty((0, 2)),
                                  _NO_RUNS, no_steps, history, _dense(q0), head, None)
    return J, Q


def cost_from_positions(positions, targets, growth_rate, reduction_rate, initial, radius,
                        time_step, obstacles=None, sensing=None, headings=None):
    """J for agent ``positions`` ``(N, K+1, 2)`` at ``t_k = k dt`` and ``targets`` ``(M, 2)``
    or, moving, ``(K+1, M, 2)``; ``obstacles`` block the line of sight, disc rows ``(O, 3)``
    or a :class:`~persistmon.polygons.Shapes` pack of discs and polygons (None:
    sensing sees through everything); ``sensing`` the agents' detection models (a
    :class:`~persistmon.sensing.SensingModel`, one per agent, or None: the thesis' linear
    model), each with its agent's ``radius``; ``headings`` ``(N, K+1, 2)`` the agents' unit
    headings for models that need one (a camera; None: the paths' direction of travel)."""
    pos, tgt, growth, q0, sen, obs = _prepare(positions, targets, growth_rate, initial, radius,
                                              obstacles, sensing)
    head, _, _ = _headings(pos, sensing, headings)
    J, _ = _run_simulate(pos, tgt, growth, float(reduction_rate), q0, sen, float(time_step),
                         False, obs, head)
    return float(J)


def uncertainty_history(positions, targets, growth_rate, reduction_rate, initial, radius,
                        time_step, obstacles=None, sensing=None, headings=None):
    """Q of every target at every step, shape ``(K+1, M)``."""
    pos, tgt, growth, q0, sen, obs = _prepare(positions, targets, growth_rate, initial, radius,
                                              obstacles, sensing)
    head, _, _ = _headings(pos, sensing, headings)
    _, Q = _run_simulate(pos, tgt, growth, float(reduction_rate), q0, sen, float(time_step),
                         True, obs, head)
    return Q


#: pair- and run-buffer sizes seen before, by (agents, steps, targets): spares a retry
_capacity_hint: dict[tuple[int, int, int], tuple[int, int]] = {}


def _forward_records(pos, tgt, growth, reduction, q0, sen, dt, obs, head=None,
                     want_h=False):
    """J and the records of the forward pass, in this thread's workspace (valid until its
    next call): the records are large and only live through one gradient.

    On two threads or more, static targets' pairs are found on one (:func:`_grid_pass`
    with ``pairs`` alone) while Q steps and clips on the other; the records are the same.
    With ``head`` (the general path) and ``want_h`` (a model with heading), the records also
    hold ``dP/dh`` (``ph``)."""
    n_agents, n_points, _ = pos.shape
    key = (n_agents, n_points, tgt[0].shape[1])
    hint = _capacity_hint.get(key, (0, 0))
    cap = max(2 * n_agents * n_points, hint[0])
    run_cap = max(1024, hint[1])
    grid = _grid_for(tgt, growth, reduction, q0, sen, dt)
    sensors = sen[0]
    work = workspace.local().part("uncertainty")
    start = work.take("start", n_points + 1, np.int64)
    split = grid is not None and parallel.threads() > 1
    sight = _sight(obs)
    while True:
        pm = work.take("pm", cap, np.int32)
        pn = work.take("pn", cap, np.int32)
        pg = work.take("pg", (cap, 2))
        ph = work.take("ph", (cap, 2)) if want_h else None
        runs = work.take("runs", (run_cap, 3), np.int64)
        if grid is None:
            J, count, n_run, head_runs, start = _forward(pos, *tgt, growth, reduction, q0,
                                                         sensors, dt, pm, pn, pg, runs, start,
                                                         sight, head, ph)
        elif split:
            args = (pos, tgt[0], growth, reduction, q0, sensors, dt, grid, sight)
            flags = ((False, True), (True, False))  # (pairs, clips): Q and clips, then pairs
            (J, _, n_run, head_runs, _, _), (_, count, _, _, _, _) = parallel.run_each(
                _grid_pass, [(*args, p, c, pm, pn, pg, runs, start, False, _dense(q0), head,
                              ph) for p, c in flags])
        else:
            J, count, n_run, head_runs, start, _ = _grid_pass(
                pos, tgt[0], growth, reduction, q0, sensors, dt, grid, sight, True, True, pm, pn,
                pg, runs, start, False, _dense(q0), head, ph)
        if count <= cap and n_run <= run_cap:
            break
        cap = max(cap, int(count * 1.25))
        run_cap = max(run_cap, int(n_run * 1.25))
    hint = _capacity_hint.get(key, (0, 0))
    _capacity_hint[key] = (max(hint[0], int(count * 1.25)), max(hint[1], int(n_run * 1.25)))
    return J, (runs, head_runs, start, pm, pn, pg, ph)


def _gradient(pos, reduction, dt, rec, weights, grad, grad_h=None):
    """:func:`_reverse` over all steps, the steps shared out over two threads if there are
    (the same numbers); ``dJ/dh`` into ``grad_h`` where the records have heading terms."""
    n_agents, n_points, _ = pos.shape
    runs, head_runs, start, pm, pn, pg, ph = rec
    args = (n_agents, n_points, reduction, dt, runs, head_runs, start, pm, pn, pg, ph, weights,
            grad, grad_h if ph is not None else None)
    if parallel.threads() > 1 and n_points >= 1024:
        mid = n_points // 2
        parallel.run_each(_reverse, [(*args, mid, n_points), (*args, 0, mid)])
    else:
        _reverse(*args, 0, n_points)
    return grad


def cost_and_gradients(positions, targets, growth_rate, reduction_rate, initial, radius,
                       time_step, obstacles=None, work=None, sensing=None, headings=None):
    """J, ``dJ/ds`` ``(N, K+1, 2)`` and ``dJ/dh``, the derivative in the agents' headings
    ``(N, K+1, 2)`` (None where no model needs a heading), at the given ``headings`` held
    fixed (``work``'s arrays if a :class:`~persistmon.workspace.Workspace` is given). The
    caller pulls ``dJ/dh`` back through what the headings depend on (a curve's tangent:
    :meth:`persistmon.motion.Motion.sensitivity_pullback`). Without ``headings`` the headings
    are the paths' direction of travel, and ``dJ/ds`` includes their share (``dJ/dh`` is then
    None): the derivative of J as a function of the positions alone."""
    pos, tgt, growth, q0, sen, obs = _prepare(positions, targets, growth_rate, initial, radius,
                                              obstacles, sensing)
    head, want_h, travel = _headings(pos, sensing, headings)
    J, rec = _forward_records(pos, tgt, growth, float(reduction_rate), q0, sen, float(time_step),
                              obs, head, want_h)
    GH = workspace.take(work, "GH", pos.shape) if want_h else None
    G = _gradient(pos, float(reduction_rate), float(time_step), rec, np.ones(tgt[0].shape[1]),
                  workspace.take(work, "G", pos.shape), GH)
    if travel:
        G += travel_headings_vjp(pos, GH)
        GH = None
    return float(J), G, GH


def cost_and_position_gradient(positions, targets, growth_rate, reduction_rate, initial, radius,
                               time_step, obstacles=None, work=None, sensing=None):
    """J and ``dJ/ds`` of shape ``(N, K+1, 2)`` (``work``'s if a
    :class:`~persistmon.workspace.Workspace` is given): J as a function of the positions
    alone (a model with heading sees the paths' direction of travel, whose share the
    gradient includes; :func:`cost_and_gradients` for given headings)."""
    J, G, _ = cost_and_gradients(positions, targets, growth_rate, reduction_rate, initial,
                                 radius, time_step, obstacles, work, sensing)
    return J, G


def per_target_gradients(positions, targets, growth_rate, reduction_rate, initial, radius,
                         time_step, obstacles=None, sensing=None, headings=None):
    """``(dJ_m/ds, dJ_m/dh)`` for every target m (``J_m = int Q_m dt``), as
    :func:`cost_and_gradients` gives them (``dJ_m/dh`` None without heading models, or
    without ``headings``: then folded into ``dJ_m/ds``); one forward pass and one reverse
    pass per target (thesis eq. 3.57, sec. 5.2)."""
    pos, tgt, growth, q0, sen, obs = _prepare(positions, targets, growth_rate, initial, radius,
                                              obstacles, sensing)
    head, want_h, travel = _headings(pos, sensing, headings)
    _, rec = _forward_records(pos, tgt, growth, float(reduction_rate), q0, sen, float(time_step),
                              obs, head, want_h)
    M = tgt[0].shape[1]
    out = []
    for m in range(M):
        onehot = np.zeros(M)
        onehot[m] = 1.0
        GH = np.empty(pos.shape) if want_h else None
        G = _gradient(pos, float(reduction_rate), float(time_step), rec, onehot,
                      np.empty(pos.shape), GH)
        if travel:
            G += travel_headings_vjp(pos, GH)
            GH = None
        out.append((G, GH))
    return out


def per_target_position_gradients(positions, targets, growth_rate, reduction_rate, initial,
                                  radius, time_step, obstacles=None, sensing=None):
    """``dJ_m/ds`` for every target m (``J_m = int Q_m dt``): a list of ``(N, K+1, 2)``
    arrays, one forward pass and one reverse pass per target (thesis eq. 3.57, sec. 5.2);
    positions alone, as :func:`cost_and_position_gradient`."""
    return [G for G, _ in per_target_gradients(positions, targets, growth_rate, reduction_rate,
                                                initial, radius, time_step, obstacles, sensing)]


# the kernels inline sensing.miss_slope: their cache goes stale with sensing.py too
cache_with_models(_grid_pass, _forward, _simulate, _detect_row)
# ... and with polygons.py's: they inline its line-of-sight kernel
cache_with_models_and_shapes(_grid_pass, _forward, _simulate, _detect_row)
