"""The plain loops: the readable specification of J, Q and the forward pass' records.

Every (step, target, agent) is visited, in the order of docs/model.md#discrete-time; the fast
kernels (:mod:`persistmon.kernels.grid`) must find the same pairs and clips and agree with
these to rounding (tests/test_culling.py holds them to it). Moving targets always take these
loops. Line of sight and the detection models are inlined from
:mod:`persistmon.polygons` and :mod:`persistmon.sensing`.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..polygons import segment_blocked
from ..sensing import miss_gradient, miss_slope, sensor
from . import Pass, salt


@njit(cache=True, nogil=True, inline="always")
def visible(ax, ay, tx, ty, obs):
    """Whether the segment from the agent ``(ax, ay)`` to the target ``(tx, ty)`` misses every
    obstacle of the :class:`~persistmon.polygons.Shapes` pack ``obs``, discs and polygons
    (line of sight: :func:`persistmon.polygons.segment_blocked`, the one kernel for every
    caller)."""
    return not segment_blocked(ax, ay, tx, ty, obs)


@njit(cache=True, nogil=True)
def close_runs(runs, head, clip_at):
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
def detect_row(pos, k, targets, stride, sensors, out, obs, heading):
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
                seen = seen and visible(pos[n, k, 0], pos[n, k, 1], tx, ty, obs)
            if seen:
                if heading is None:
                    miss *= miss_slope(sensor(kind, const, n), np.sqrt(d2))[0]
                else:
                    miss *= miss_gradient(sensor(kind, const, n), dx, dy, np.sqrt(d2),
                                          heading[n, k, 0], heading[n, k, 1])[1]
        out[m] = 1.0 - miss


@njit(cache=True, nogil=True)
def simulate(pos, targets, stride, growth, reduction, q0, sensors, dt, history, obs, heading):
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
    detect_row(pos, 0, targets, stride, sensors, p_now, obs, heading)
    total = 0.5 * q.sum()
    for k in range(K):
        detect_row(pos, k + 1, targets, stride, sensors, p_next, obs, heading)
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
def _others_miss(pos, k, n, tx, ty, sensors, obs, heading):
    """``prod_{i != n} (1 - p_i)`` at step ``k`` for the target at ``(tx, ty)``: the other
    agents' miss product of :func:`record` (with their headings where a model needs them;
    ``heading is None`` is pruned at compile time)."""
    kind, const, reach2 = sensors
    others = 1.0
    for i in range(pos.shape[0]):
        if i != n:
            ex = pos[i, k, 0] - tx
            ey = pos[i, k, 1] - ty
            e2 = ex * ex + ey * ey
            seen = e2 < reach2[i]
            if obs is not None:
                seen = seen and visible(pos[i, k, 0], pos[i, k, 1], tx, ty, obs)
            if seen:
                if heading is None:
                    others *= miss_slope(sensor(kind, const, i), np.sqrt(e2))[0]
                else:
                    others *= miss_gradient(sensor(kind, const, i), ex, ey, np.sqrt(e2),
                                            heading[i, k, 0], heading[i, k, 1])[1]
    return others


@njit(cache=True, nogil=True, inline="always")
def record(pos, k, m, tx, ty, sensors, pm, pn, pg, count, obs, heading, ph):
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
                if not visible(pos[n, k, 0], pos[n, k, 1], tx, ty, obs):
                    continue
            on, _, gx, gy, qx, qy = miss_gradient(sensor(kind, const, n), dx, dy, np.sqrt(d2),
                                                  heading[n, k, 0], heading[n, k, 1])
            if not on:
                continue
            if count < cap:
                others = _others_miss(pos, k, n, tx, ty, sensors, obs, heading)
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
            if not visible(pos[n, k, 0], pos[n, k, 1], tx, ty, obs):
                continue
        if count < cap:
            others = _others_miss(pos, k, n, tx, ty, sensors, obs, heading)
            d = np.sqrt(d2)
            c = others * miss_slope(sensor(kind, const, n), d)[1] / d if d > 0.0 else 0.0
            pm[count] = m
            pn[count] = n
            pg[count, 0] = c * dx
            pg[count, 1] = c * dy
        count += 1
    return count


def forward(pos, targets, stride, growth, reduction, q0, sensors, dt, obs, heading, rec):
    """J, the in-range pairs and the clip runs into ``rec``
    (:class:`~persistmon.kernels.Records`): a :class:`~persistmon.kernels.Pass` (Q empty)."""
    return _forward(pos, targets, stride, growth, reduction, q0, sensors, dt, rec.pm, rec.pn,
                    rec.pg, rec.runs, rec.start, obs, heading, rec.ph, rec.head)


@njit(cache=True, nogil=True)
def _forward(pos, targets, stride, growth, reduction, q0, sensors, dt, pm, pn, pg, runs, start,
             obs, heading, ph, head):
    """:func:`forward` with the records as arrays (``ph`` None is compiled away)."""
    n_agents, n_points, _ = pos.shape
    K = n_points - 1
    M = targets.shape[1]
    kind, const, reach2 = sensors
    n_run = 0  # start: K + 2 entries, all written
    run_cap = runs.shape[0]
    for m in range(M):
        head[m] = -1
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
                    seen = seen and visible(pos[n, k, 0], pos[n, k, 1], tx, ty, obs)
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
                count = record(pos, k, m, tx, ty, sensors, pm, pn, pg, count, obs, heading, ph)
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
    close_runs(runs, head, clip_at)
    return Pass(dt * total, count, n_run, np.empty((0, M)))


salt(simulate, _forward, detect_row, close_runs)
