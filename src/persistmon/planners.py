"""A discrete-time, discrete-space planner: the dynamic-programming kind of approach the
thesis compares itself with (its section 1.3), on the same J.

The agents move on a grid graph over the mission (nodes ``spacing`` apart, 4- or
8-neighbour edges, nodes in or edges through an obstacle removed), one edge or a stay per
planning step of ``plan_dt = longest edge / slowest speed``. At every step a receding-horizon
search looks ``horizon_steps`` moves ahead: each agent in turn (sequential, greedy
coordination: the agents before it with their new plans, the agents after it with their
previous plans shifted by one step) enumerates all its move sequences of that depth,
simulates the uncertainty of every target forward over the look-ahead with the same
detection model and Lindley recursion as J, and keeps the sequence of least

    int_window sum_m Q_m dt  -  c sum_m Q_m(end) exp(-d_m(end) / l)

(the second term, weight ``terminal_weight``, a tie-breaker that draws an agent with no
target within reach of its look-ahead towards the largest uncertainties; ``d_m`` the
distance from the sequence's last node to target m). Every agent then makes the first move
of its plan, and the search repeats until T.

The positions at the scenario's ``t_k = k dt`` interpolate linearly along the edges, one
edge per ``plan_dt`` (at most the agent's speed), so they never leave the mission or enter
an obstacle, and :func:`persistmon.uncertainty.cost_from_positions` gives their J exactly.

Moving targets: each search sees the targets where they are at its decision time, held
still over its short look-ahead (a heuristic of the search only; the returned J is exact,
with the targets moving).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import shapely
from numba import njit

from . import routing
from .costs import feasibility
from .polygons import EMPTY, cache_with_models_and_shapes, segment_blocked
from .sensing import cache_with_models, general, miss_gradient, miss_slope, pack, sensor

if TYPE_CHECKING:
    from .problem import Problem

#: move offsets in grid units: stay, then the 4 axis moves, then the 4 diagonals
MOVES = np.array([(0, 0), (1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)])


# --------------------------------------------------------------------------------------
# the grid graph
# --------------------------------------------------------------------------------------
def _segment_hits_disc(a: np.ndarray, b: np.ndarray, c: np.ndarray, r: float) -> bool:
    """Whether the segment a-b comes closer than r to c."""
    ab = b - a
    L2 = float(ab @ ab)
    t = 0.0 if L2 == 0 else float(np.clip((c - a) @ ab / L2, 0.0, 1.0))
    d = a + t * ab - c
    return bool(d @ d < r * r)


def grid_graph(problem: Problem, spacing: float, neighbours: int = 4,
               clearance: float | None = None):
    """Nodes ``(V, 2)``, the neighbour table ``(V, 1 + neighbours)`` (column 0 the stay, -1
    where a move leaves the grid or meets an obstacle) and the grid shape ``(nx, ny)``.

    The nodes are ``spacing`` apart and centred in the mission; a node closer than
    ``clearance`` (default ``1e-6`` times the mission size) to an obstacle's disc is removed,
    and so is an edge whose segment comes that close. In a polygonal area or among polygon
    obstacles (:func:`persistmon.routing.polygonal`) so are the nodes and edges outside the
    area shrunk by ``clearance`` less the polygons grown by it
    (:func:`persistmon.routing.clear_space`)."""
    if neighbours not in (4, 8):
        raise ValueError(f"neighbours must be 4 or 8 (got {neighbours!r})")
    W, H = problem.width, problem.height
    if not spacing > 0:
        raise ValueError(f"spacing must be > 0 (got {spacing!r})")
    nx = int(np.floor(W / spacing + 1e-9)) + 1
    ny = int(np.floor(H / spacing + 1e-9)) + 1
    ox = 0.5 * (W - (nx - 1) * spacing)
    oy = 0.5 * (H - (ny - 1) * spacing)
    clearance = 1e-6 * min(W, H) if clearance is None else float(clearance)
    obs = np.reshape(problem.obstacles, (-1, 3))
    scenario = getattr(problem, "scenario", None)
    space = None  # a polygonal area or polygon obstacles: the area less them, by shapely
    if scenario is not None and routing.polygonal(scenario):
        obs = routing.disc_array(scenario)  # the discs stay exact; the polygons go in space
        space = routing.clear_space(scenario, clearance)
    ii, jj = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    xy = np.stack([ox + ii.ravel() * spacing, oy + jj.ravel() * spacing], -1)
    free = np.ones(len(xy), dtype=bool)
    for cx, cy, R in obs:
        free &= np.hypot(xy[:, 0] - cx, xy[:, 1] - cy) >= R + clearance
    if space is not None:
        free &= np.asarray(shapely.covers(space, shapely.points(xy)), dtype=bool)
    index = -np.ones((nx, ny), dtype=np.int64)
    cells = np.flatnonzero(free)
    index.ravel()[cells] = np.arange(len(cells))
    nodes = xy[cells]
    gi, gj = ii.ravel()[cells], jj.ravel()[cells]
    moves = MOVES[: 1 + neighbours]
    nbr = -np.ones((len(nodes), len(moves)), dtype=np.int64)
    for d, (di, dj) in enumerate(moves):
        ti, tj = gi + di, gj + dj
        ok = (ti >= 0) & (ti < nx) & (tj >= 0) & (tj < ny)
        tgt = np.where(ok, index[np.clip(ti, 0, nx - 1), np.clip(tj, 0, ny - 1)], -1)
        nbr[:, d] = tgt
    if space is not None:  # a move along a segment that leaves the space is no move
        v, d = np.nonzero(nbr[:, 1:] >= 0)
        u = nbr[v, d + 1]
        ok = np.asarray(shapely.covers(space, shapely.linestrings(
            np.stack([nodes[v], nodes[u]], axis=1))), dtype=bool) if len(v) else v > 0
        nbr[v[~ok], d[~ok] + 1] = -1
    if len(obs):
        for v in range(len(nodes)):
            for d in range(1, len(moves)):
                u = nbr[v, d]
                if u >= 0 and any(_segment_hits_disc(nodes[v], nodes[u], np.array([cx, cy]),
                                                     R + clearance) for cx, cy, R in obs):
                    nbr[v, d] = -1
    return nodes, nbr, (nx, ny)


# --------------------------------------------------------------------------------------
# the look-ahead
# --------------------------------------------------------------------------------------
@njit(cache=True)
def _sample_path(path_xy, frac):
    """Positions at the look-ahead samples of a node path ``(H+1, 2)``: the start, then
    ``len(frac)`` points along every edge."""
    H = path_xy.shape[0] - 1
    sub = frac.shape[0]
    out = np.empty((H * sub + 1, 2))
    out[0] = path_xy[0]
    for e in range(H):
        for i in range(sub):
            f = frac[i]
            out[1 + e * sub + i, 0] = (1.0 - f) * path_xy[e, 0] + f * path_xy[e + 1, 0]
            out[1 + e * sub + i, 1] = (1.0 - f) * path_xy[e, 1] + f * path_xy[e + 1, 1]
    return out


@njit(cache=True, inline="always")
def _heading(pos, k, hx, hy):
    """The heading at sample ``k`` of a sampled path: the direction of the move into it, or
    ``(hx, hy)`` (the heading before) where it does not move: the path's direction of travel."""
    if k > 0:
        ex = pos[k, 0] - pos[k - 1, 0]
        ey = pos[k, 1] - pos[k - 1, 1]
        el = np.sqrt(ex * ex + ey * ey)
        if el > 0.0:
            return ex / el, ey / el
    return hx, hy


@njit(cache=True)
def _headings(pos, h0):
    """:func:`_heading` at every sample of ``pos`` ``(L+1, 2)`` from the heading ``h0``."""
    out = np.empty(pos.shape)
    hx, hy = h0[0], h0[1]
    for k in range(pos.shape[0]):
        hx, hy = _heading(pos, k, hx, hy)
        out[k, 0] = hx
        out[k, 1] = hy
    return out


@njit(cache=True)
def _miss(pos, targets, sensors, n, obs, head):
    """``prod`` factor ``1 - p(w_m, s)`` of agent ``n`` (of the team's ``sensors``,
    :func:`persistmon.sensing.pack`) at every sample ``pos``, ``(L+1, M)``, heading ``head``
    ``(L+1, 2)`` (the general path, :func:`persistmon.sensing.general`; None: the fast
    path, compiled without it)."""
    L1 = pos.shape[0]
    M = targets.shape[0]
    out = np.ones((L1, M))
    kind, const, reach2 = sensors
    model = sensor(kind, const, n)
    shaded = obs.discs.shape[0] > 0  # no shape: skip the call (passing the pack costs more)
    for k in range(L1):
        for m in range(M):
            dx = pos[k, 0] - targets[m, 0]
            dy = pos[k, 1] - targets[m, 1]
            d2 = dx * dx + dy * dy
            if d2 < reach2[n] and not (shaded and segment_blocked(
                    pos[k, 0], pos[k, 1], targets[m, 0], targets[m, 1], obs)):
                if head is None:
                    out[k, m] = miss_slope(model, np.sqrt(d2))[0]
                else:
                    out[k, m] = miss_gradient(model, dx, dy, np.sqrt(d2), head[k, 0],
                                              head[k, 1])[1]
    return out


@njit(cache=True)
def _score(seqs, nbr, nodes, start, frac, others_miss, others_pos, q0, targets, growth, B,
           sensors, n, dl, obs, terminal, length, separation, h0):
    """The look-ahead score of every move sequence (``inf`` where a move is not allowed;
    ``1e200 (1 + violations)`` where it comes closer than ``separation`` to another agent);
    the agent's heading is its direction of travel (``h0`` where it has not moved yet; None:
    the fast path, no heading)."""
    S, H = seqs.shape
    M = targets.shape[0]
    sub = frac.shape[0]
    L = H * sub
    kind, const, reach2 = sensors
    model = sensor(kind, const, n)
    r2 = reach2[n]
    sep2 = separation * separation
    shaded = obs.discs.shape[0] > 0  # no shape: skip the call (passing the pack costs more)
    n_others = others_pos.shape[0]
    scores = np.empty(S)
    path = np.empty((H + 1, 2))
    q = np.empty(M)
    p_prev = np.empty(M)
    for s in range(S):
        v = start
        ok = True
        path[0] = nodes[v]
        for e in range(H):
            v = nbr[v, seqs[s, e]]
            if v < 0:
                ok = False
                break
            path[e + 1] = nodes[v]
        if not ok:
            scores[s] = np.inf
            continue
        pos = _sample_path(path, frac)
        clash = 0
        if separation > 0.0:
            for k in range(1, L + 1):
                for o in range(n_others):
                    dx = pos[k, 0] - others_pos[o, k, 0]
                    dy = pos[k, 1] - others_pos[o, k, 1]
                    if dx * dx + dy * dy < sep2:
                        clash += 1
        for m in range(M):
            q[m] = q0[m]
        total = 0.5 * q.sum()
        if h0 is not None:
            hx, hy = h0[0], h0[1]
        for k in range(L + 1):
            if h0 is not None:
                hx, hy = _heading(pos, k, hx, hy)
            for m in range(M):
                dx = pos[k, 0] - targets[m, 0]
                dy = pos[k, 1] - targets[m, 1]
                d2 = dx * dx + dy * dy
                own = 1.0
                if d2 < r2 and not (shaded and segment_blocked(
                        pos[k, 0], pos[k, 1], targets[m, 0], targets[m, 1], obs)):
                    if h0 is None:
                        own = miss_slope(model, np.sqrt(d2))[0]
                    else:
                        own = miss_gradient(model, dx, dy, np.sqrt(d2), hx, hy)[1]
                p = 1.0 - own * others_miss[k, m]
                if k > 0:
                    nq = q[m] + dl * (growth[m] - 0.5 * B * (p_prev[m] + p))
                    q[m] = nq if nq > 0.0 else 0.0
                p_prev[m] = p
            if k > 0:
                total += (0.5 if k == L else 1.0) * q.sum()
        value = dl * total
        if terminal > 0.0:
            pull = 0.0
            for m in range(M):
                dx = pos[L, 0] - targets[m, 0]
                dy = pos[L, 1] - targets[m, 1]
                d = np.sqrt(dx * dx + dy * dy)
                mine = True  # a target another agent ends closer to is that agent's
                for o in range(n_others):
                    ex = others_pos[o, L, 0] - targets[m, 0]
                    ey = others_pos[o, L, 1] - targets[m, 1]
                    if ex * ex + ey * ey < d * d:
                        mine = False
                if mine:
                    pull = max(pull, q0[m] * np.exp(-d / length))
            value -= terminal * pull
        scores[s] = value if clash == 0 else 1e200 * (1.0 + clash)
    return scores


@njit(cache=True)
def _advance(q, pos_all, targets, growth, B, sensors, dl, obs, head):
    """Q after the samples ``pos_all`` ``(N, L+1, 2)`` with headings ``head`` (the same shape,
    or None: the fast path; Lindley, trapezoid in P)."""
    N, L1, _ = pos_all.shape
    M = targets.shape[0]
    kind, const, reach2 = sensors
    shaded = obs.discs.shape[0] > 0  # no shape: skip the call (passing the pack costs more)
    q = q.copy()
    p_prev = np.empty(M)
    for k in range(L1):
        for m in range(M):
            miss = 1.0
            for n in range(N):
                dx = pos_all[n, k, 0] - targets[m, 0]
                dy = pos_all[n, k, 1] - targets[m, 1]
                d2 = dx * dx + dy * dy
                if d2 < reach2[n] and not (shaded and segment_blocked(
                        pos_all[n, k, 0], pos_all[n, k, 1], targets[m, 0], targets[m, 1], obs)):
                    if head is None:
                        miss *= miss_slope(sensor(kind, const, n), np.sqrt(d2))[0]
                    else:
                        miss *= miss_gradient(sensor(kind, const, n), dx, dy, np.sqrt(d2),
                                              head[n, k, 0], head[n, k, 1])[1]
            p = 1.0 - miss
            if k > 0:
                nq = q[m] + dl * (growth[m] - 0.5 * B * (p_prev[m] + p))
                q[m] = nq if nq > 0.0 else 0.0
            p_prev[m] = p
    return q


def _interpolate(paths_xy: np.ndarray, plan_dt: float, times: np.ndarray) -> np.ndarray:
    """Positions ``(N, K+1, 2)`` at ``times`` along node paths ``(N, J+1, 2)`` visited at
    ``j plan_dt``, linearly along each edge."""
    J = paths_xy.shape[1] - 1
    u = times / plan_dt
    j = np.clip(np.floor(u).astype(np.int64), 0, J - 1)
    f = np.clip(u - j, 0.0, 1.0)[None, :, None]
    return (1.0 - f) * paths_xy[:, j] + f * paths_xy[:, j + 1]


# --------------------------------------------------------------------------------------
# the planner
# --------------------------------------------------------------------------------------
def grid_plan(problem: Problem, spacing: float | None = None, horizon_steps: int = 3,
              seed: int = 0, *, neighbours: int = 4, substeps: int | None = None,
              terminal_weight: float = 1.0, length_scale: float | None = None,
              start: np.ndarray | None = None) -> tuple[np.ndarray, dict[str, Any]]:
    """Plan the agents' moves on a grid graph by a receding-horizon search (module doc).

    Args:
        spacing: distance between grid nodes (default: half the smallest sensing radius).
        horizon_steps: moves looked ahead (``(1 + neighbours) ** horizon_steps`` sequences
            per agent and step).
        seed: the agents start at the grid node nearest the start of
            ``problem.initial(seed)``'s curves (unless ``start`` ``(N, 2)`` is given), or
            the nearest at least ``min_separation`` from the agents before. With a
            ``min_separation`` no move sequence that comes closer to another agent's plan
            (at the look-ahead samples) is chosen while another one is left.
        neighbours: 4 (axis moves) or 8 (and diagonals; ``plan_dt`` is then a diagonal's
            length over the slowest speed, so axis moves go slower than that speed).
        substeps: look-ahead samples per move (default: ``plan_dt / dt``, at most 10).
        terminal_weight: ``c`` of the tie-breaking term, in units of the look-ahead window.
        length_scale: ``l`` of that term (default: a quarter of the mission's diagonal).

    Returns:
        positions ``(N, K+1, 2)`` at the scenario's ``t_k = k dt``, and an info dict with
        the cost J (exact, :func:`~persistmon.uncertainty.cost_from_positions`), the grid,
        ``plan_dt``, the node paths, the feasibility check and the seconds it took.
    """
    t0 = time.perf_counter()
    p = problem
    N = len(p.families)
    radius = np.asarray(p.radius, dtype=float)
    spacing = 0.5 * float(radius.min()) if spacing is None else float(spacing)
    H = int(horizon_steps)
    if H < 1:
        raise ValueError(f"horizon_steps must be >= 1 (got {horizon_steps!r})")
    nodes, nbr, shape = grid_graph(p, spacing, neighbours)
    if len(nodes) == 0:
        raise ValueError("no grid node is free of obstacles: use a smaller spacing")
    edge = spacing * (np.sqrt(2.0) if neighbours == 8 else 1.0)
    plan_dt = edge / float(np.asarray(p.speed, dtype=float).min())
    T = float(p.times[-1])
    n_plan = max(1, int(np.ceil(T / plan_dt - 1e-9)))
    sub = int(substeps) if substeps is not None else int(
        min(10, max(1, round(plan_dt / p.time_step))))
    length = (0.25 * np.hypot(p.width, p.height) if length_scale is None
              else float(length_scale))
    search = _Search(
        nodes=nodes, nbr=nbr, frac=np.arange(1, sub + 1) / sub, dl=plan_dt / sub,
        # what blocks the view: the exact shapes, discs and polygons
        # (docs/model.md#line-of-sight)
        obs=p.sight_shapes if p.sight_shapes is not None else EMPTY,
        growth=np.ascontiguousarray(p.growth, dtype=float), B=float(p.reduction),
        sensors=pack(p.sensors, radius)[0], terminal=float(terminal_weight) * H * plan_dt,
        length=length, sep=float(p.min_separation),
        seqs=_sequences(nbr.shape[1], H))

    # starts: the nearest free node to each agent's given or seeded start
    if start is None:
        start = p.positions(p.initial(seed))[:, 0] if N else np.zeros((0, 2))
    cur = _start_nodes(nodes, np.asarray(start, dtype=float).reshape(N, 2), search.sep)
    visited = _receding_horizon(p, search, cur, H, sub, n_plan, plan_dt)

    paths_xy = nodes[np.stack(visited, axis=1)]  # (N, n_plan+1, 2)
    times = np.asarray(p.times, dtype=float)
    positions = _interpolate(paths_xy, plan_dt, times)
    J = p.sensing().cost(positions)
    info = {
        "cost": float(J), "mean_uncertainty": float(J / T) if T > 0 else float("nan"),
        "spacing": spacing, "neighbours": neighbours, "grid_shape": shape,
        "nodes": int(len(nodes)), "plan_dt": plan_dt, "horizon_steps": H,
        "sequences_per_agent": int(len(search.seqs)), "substeps": sub, "decisions": n_plan,
        "terminal_weight": float(terminal_weight), "length_scale": length,
        "start_nodes": nodes[np.stack(visited, axis=1)[:, 0]],
        "node_paths": paths_xy, "feasibility": feasibility(p, positions),
        "seconds": time.perf_counter() - t0,
    }
    return positions, info


@dataclass(frozen=True)
class _Search:
    """What every look-ahead of :func:`grid_plan` shares: the grid graph, the samples per
    move (``frac``, ``dl`` apart), what blocks the view, the targets' rates, the team's
    sensors, the tie-breaking term, the separation and every move sequence."""

    nodes: np.ndarray
    nbr: np.ndarray
    frac: np.ndarray
    dl: float
    obs: Any
    growth: np.ndarray
    B: float
    sensors: Any
    terminal: float
    length: float
    sep: float
    seqs: np.ndarray


def _sequences(D: int, H: int) -> np.ndarray:
    """Every sequence of ``H`` moves out of ``D`` (column indices of the neighbour table),
    ``(D**H, H)``."""
    return np.ascontiguousarray(
        np.stack(np.meshgrid(*[np.arange(D)] * H, indexing="ij"), -1).reshape(-1, H))


def _start_nodes(nodes: np.ndarray, start: np.ndarray, sep: float) -> np.ndarray:
    """Each agent's start node: the nearest to its ``start`` at least ``sep`` from the
    agents' before (the nearest, if none is)."""
    chosen: list[int] = []
    for s0 in start:
        order = np.argsort(np.sum((nodes - s0) ** 2, 1), kind="stable")
        pick = next((int(v) for v in order
                     if all(np.hypot(*(nodes[v] - nodes[c])) >= sep for c in chosen)),
                    int(order[0]))
        chosen.append(pick)
    return np.array(chosen, dtype=np.int64)


def _receding_horizon(p: Problem, sr: _Search, cur: np.ndarray, H: int, sub: int,
                      n_plan: int, plan_dt: float) -> list[np.ndarray]:
    """The nodes the agents visit from ``cur``, one per decision: at each, every agent in
    turn keeps its best look-ahead, then all make its first move and Q follows."""
    N = len(cur)
    nodes, frac = sr.nodes, sr.frac
    targets = np.ascontiguousarray(p.targets, dtype=float)
    # every agent's heading (its direction of travel; before its first move, east), for the
    # general path (a gaussian or a camera in the team), else not followed
    slow = general(p.sensors, N)
    heading = np.tile([1.0, 0.0], (N, 1))
    plans = np.repeat(cur[:, None], H + 1, axis=1)  # node paths, (N, H+1)
    visited = [cur.copy()]
    q = np.ascontiguousarray(p.initial_q, dtype=float).copy()
    moving = getattr(p, "target_track", None) is not None
    for step_index in range(n_plan):
        if moving:  # the targets where they are now, held still over the look-ahead
            targets = np.ascontiguousarray(
                p.scenario.target_positions_at([step_index * plan_dt])[0])
        plans[:, 0] = cur
        samples = np.stack([_sample_path(nodes[plans[n]], frac) for n in range(N)])
        heads = (np.stack([_headings(samples[n], heading[n]) for n in range(N)]) if slow
                 else None)
        misses = np.stack([_miss(samples[n], targets, sr.sensors, n, sr.obs,
                                 None if heads is None else heads[n]) for n in range(N)])
        for n in range(N):
            _choose(sr, n, cur, plans, samples, heads, misses, q, targets,
                    heading[n] if slow else None)
        # every agent makes its first move; Q follows at the look-ahead resolution
        step = np.ascontiguousarray(samples[:, : sub + 1])
        q = _advance(q, step, targets, sr.growth, sr.B, sr.sensors, sr.dl, sr.obs,
                     None if heads is None else np.ascontiguousarray(heads[:, : sub + 1]))
        if heads is not None:
            heading = heads[:, sub].copy()
        cur = plans[:, 1].copy()
        visited.append(cur.copy())
        plans = np.concatenate([plans[:, 1:], plans[:, -1:]], axis=1)  # shift, then stay
    return visited


def _choose(sr: _Search, n: int, cur, plans, samples, heads, misses, q, targets, h0) -> None:
    """Agent ``n``'s best move sequence, the other agents' plans as they stand: updates its
    row of ``plans``, ``samples``, ``heads`` (None: not followed) and ``misses`` in place."""
    N = len(cur)
    L1 = samples.shape[1]
    others = [i for i in range(N) if i != n]
    om = (np.prod(misses[others], axis=0) if others else np.ones((L1, len(targets))))
    opos = samples[others] if others else np.zeros((0, L1, 2))
    scores = _score(sr.seqs, sr.nbr, sr.nodes, int(cur[n]), sr.frac, np.ascontiguousarray(om),
                    np.ascontiguousarray(opos), q, targets, sr.growth, sr.B, sr.sensors, n,
                    sr.dl, sr.obs, sr.terminal, sr.length, sr.sep, h0)
    best = int(np.argmin(scores))
    path = [int(cur[n])]
    for d in sr.seqs[best]:
        path.append(int(sr.nbr[path[-1], d]))
    plans[n] = path
    samples[n] = _sample_path(sr.nodes[plans[n]], sr.frac)
    if heads is not None:
        heads[n] = _headings(samples[n], h0)
    misses[n] = _miss(samples[n], targets, sr.sensors, n, sr.obs,
                      None if heads is None else heads[n])


# the kernels inline sensing.miss_slope: their cache goes stale with sensing.py too
cache_with_models(_miss, _score, _advance, _headings)
# ... and with polygons.py's: they inline its line-of-sight kernel (through segment_blocked)
cache_with_models_and_shapes(_miss, _score, _advance)


__all__ = ["MOVES", "grid_graph", "grid_plan"]
