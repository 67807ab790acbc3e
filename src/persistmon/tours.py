"""Shortest tours through targets, target partitions, and closed polylines.

The numerical helpers behind the tour-shaped starting points (:mod:`persistmon.starts`, the
thesis' second open problem: starts that do not depend on luck) and the TSP-patrol baselines
(:mod:`persistmon.baselines`). Tours come from Google OR-Tools' routing solver, run without a
time limit so that the same points always give the same tour.

With obstacles the distances and the paths flown come from :mod:`persistmon.obstacle_paths`
(the shortest paths around the discs, :func:`obstacle_distances` and :func:`expand_tour`;
:func:`problem_paths` picks those or :func:`persistmon.routing.free_paths`'), whose public
names this module re-exports.
"""

from __future__ import annotations

import hashlib
import threading
import warnings
from collections import OrderedDict

import numpy as np
from numpy.typing import ArrayLike, NDArray

# the obstacle part (module obstacle_paths), re-exported: callers import it from here
from .obstacle_paths import (
    POLYGON_SIDES,
    UNREACHABLE_FACTOR,
    ObstaclePaths,
    default_clearance,
    expand_tour,
    obstacle_array,
    obstacle_distances,
    obstacle_gap,
    problem_obstacles,
    problem_paths,
    segment_gaps,
)
from .obstacle_paths import as_points as _as_points

Array = NDArray[np.float64]

#: distances are rounded to integers of this many units per length unit for OR-Tools
DISTANCE_SCALE = 1e4

#: tours already solved, by a digest of their integer distance matrix (the solver's only
#: input, so the same digest gives the same tour): the starts, the baselines and the
#: partitions' scores ask for the same groups' tours several times (on a 1,000-target,
#: 10-agent mission, 252 solves of which most were repeats)
_SOLVED: OrderedDict[bytes, NDArray[np.int64]] = OrderedDict()
#: how many solved tours are kept (least recently used dropped first)
SOLVED_KEPT = 256
_SOLVED_LOCK = threading.Lock()
#: the tour split's budget (:func:`_tour_split`): rotations x positions x run lengths x groups
SPLIT_WORK = 200_000_000


def _canonical(order: Array) -> NDArray[np.int64]:
    """Rotate a closed tour to start at its smallest index, and fix its direction so that the
    second entry is smaller than the last (a tour and its reverse are the same tour)."""
    order = np.asarray(order, dtype=np.int64)
    order = np.roll(order, -int(np.argmin(order)))
    if order.size > 2 and order[1] > order[-1]:
        order = np.concatenate([order[:1], order[:0:-1]])
    return order


def _distance_matrix(pts: Array, distances: ArrayLike | None) -> Array:
    M = pts.shape[0]
    if distances is None:
        return np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    dist = np.asarray(distances, dtype=float)
    if dist.shape != (M, M):
        raise ValueError(f"distances must have shape ({M}, {M}), got {dist.shape}")
    return dist


def shortest_tour(points: ArrayLike, distances: ArrayLike | None = None) -> NDArray[np.int64]:
    """A short closed tour through all ``points`` ``(M, 2)``, as indices (the first not repeated).

    OR-Tools routing: cheapest-arc first solution, then greedy descent to a local optimum of
    its neighbourhoods (2-opt, or-opt, relocate, exchange, ...). No time limit, so the result
    is deterministic. The tour starts at index 0.

    ``distances``: an ``(M, M)`` matrix to use instead of the straight-line distances (e.g.
    the obstacle-aware ones of :func:`obstacle_distances`; finite, symmetric).
    """
    pts = _as_points(points)
    M = pts.shape[0]
    dist = _distance_matrix(pts, distances)
    if M <= 3:
        return np.arange(M, dtype=np.int64)
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    ints = np.ascontiguousarray(np.rint(dist * DISTANCE_SCALE).astype(np.int64))
    key = hashlib.blake2b(ints.tobytes(), digest_size=20, key=str(M).encode()).digest()
    with _SOLVED_LOCK:
        if key in _SOLVED:
            _SOLVED.move_to_end(key)
            return _SOLVED[key].copy()
    matrix = ints.tolist()
    manager = pywrapcp.RoutingIndexManager(M, 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitMatrix(matrix)
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GREEDY_DESCENT)
    solution = routing.SolveWithParameters(params)
    if solution is None:  # pragma: no cover - a TSP without side constraints always solves
        raise RuntimeError("OR-Tools found no tour")
    order = []
    index = routing.Start(0)
    while not routing.IsEnd(index):
        order.append(manager.IndexToNode(index))
        index = solution.Value(routing.NextVar(index))
    tour = _canonical(np.array(order))
    with _SOLVED_LOCK:
        _SOLVED[key] = tour.copy()
        while len(_SOLVED) > SOLVED_KEPT:
            _SOLVED.popitem(last=False)
    return tour


def tour_length(points: ArrayLike, order: ArrayLike, distances: ArrayLike | None = None) -> float:
    """Length of the closed tour visiting ``points[order]`` and returning to the first
    (by the ``(M, M)`` matrix ``distances`` when given, else in straight lines)."""
    order = np.asarray(order, dtype=np.int64)
    if distances is not None:
        if order.size < 2:
            return 0.0
        dist = np.asarray(distances, dtype=float)
        return float(dist[order, np.roll(order, -1)].sum())
    pts = _as_points(points)[order]
    if len(pts) < 2:
        return 0.0
    return float(np.hypot(*(np.roll(pts, -1, axis=0) - pts).T).sum())


def partition_targets(points: ArrayLike, n_groups: int, seed: int = 0,
                      weights: ArrayLike | None = None, restarts: int = 16,
                      max_size: int | None = None,
                      distances: ArrayLike | None = None) -> list[NDArray[np.int64]]:
    """Split the targets into ``n_groups`` spatially compact groups of target indices.

    The best of :func:`partition_candidates` by ``sum_g W_g L_g`` (``W_g`` the group's total
    weight, e.g. growth rates ``A_m``, default 1 each; ``L_g`` its shortest-tour length:
    roughly the uncertainty a patrol of each group's tour leaves), preferring partitions whose
    groups have at most ``max_size`` targets.

    Every group is non-empty: with ``M >= n_groups`` they partition the targets (each target in
    exactly one group); with ``M < n_groups`` group ``g`` holds target ``g mod M``. Groups are
    sorted by their smallest index; each is sorted. Same inputs and seed, same groups.
    ``distances``: see :func:`partition_candidates`.
    """
    return partition_candidates(points, n_groups, seed, weights, restarts, max_size,
                                distances)[0]


def partition_candidates(points: ArrayLike, n_groups: int, seed: int = 0,
                         weights: ArrayLike | None = None, restarts: int = 16,
                         max_size: int | None = None,
                         distances: ArrayLike | None = None) -> list[list[NDArray[np.int64]]]:
    """Distinct candidate partitions of the targets into ``n_groups`` groups, best first.

    Candidates: k-means (``scipy.cluster.vq.kmeans2``, k-means++ seeding) from ``restarts``
    seeded starts, empty clusters repaired by moving into them the point farthest from its
    centroid in the largest group; when ``max_size`` is given and a cluster is larger, also the
    balanced assignment to the same centres (each centre takes at most ``max_size`` targets);
    and the best cut of the shortest tour through all targets into ``n_groups`` runs (groups of
    at most ``max_size`` where possible). Ordered by ``(any group larger than max_size,
    sum_g W_g L_g)``. See :func:`partition_targets` for the form of a partition.

    ``distances``: an ``(M, M)`` matrix (e.g. :func:`obstacle_distances`) for the tours and
    their lengths, instead of straight lines; the k-means clustering stays Euclidean.
    """
    pts = _as_points(points)
    M = pts.shape[0]
    dist = None if distances is None else _distance_matrix(pts, distances)
    n_groups = int(n_groups)
    if n_groups < 1:
        raise ValueError(f"n_groups must be >= 1 (got {n_groups})")
    if M == 0:
        raise ValueError("no targets to partition")
    if M <= n_groups:
        return [[np.array([g % M], dtype=np.int64) for g in range(n_groups)]]
    if n_groups == 1:
        return [[np.arange(M, dtype=np.int64)]]
    w = np.ones(M) if weights is None else np.asarray(weights, dtype=float).reshape(M)
    cap = None if max_size is None or max_size * n_groups < M else int(max_size)

    from scipy.cluster.vq import kmeans2

    rng = np.random.default_rng(seed)
    labellings = []
    for _ in range(max(1, int(restarts))):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, labels = kmeans2(pts, n_groups, minit="++", seed=rng)
        labels = _repair_empty(pts, np.asarray(labels, dtype=np.int64), n_groups)
        labellings.append(labels)
        if cap is not None and np.bincount(labels, minlength=n_groups).max() > cap:
            labellings.append(_balanced(pts, labels, n_groups, cap))
    labellings.append(_tour_split(pts, w, n_groups, cap, dist))

    found: dict[tuple[int, ...], tuple[tuple[bool, float], list[NDArray[np.int64]]]] = {}
    for labels in labellings:
        groups = sorted((np.flatnonzero(labels == g) for g in range(n_groups)),
                        key=lambda idx: int(idx[0]))
        key = tuple(int(g) for grp in groups for g in (-1, *grp))
        if key in found:
            continue
        score = sum(w[g].sum() * _group_length(pts, g, dist) for g in groups)
        too_big = cap is not None and max(len(g) for g in groups) > cap
        found[key] = ((too_big, float(score)), [g.astype(np.int64) for g in groups])
    ranked = sorted(found.values(), key=lambda item: item[0])  # stable: ties keep first seen
    return [groups for _, groups in ranked]


def _group_length(pts: Array, group: NDArray[np.int64], dist: Array | None) -> float:
    """Length of the shortest tour of ``pts[group]`` (by ``dist`` when given)."""
    if dist is None:
        return tour_length(pts[group], shortest_tour(pts[group]))
    sub = dist[np.ix_(group, group)]
    return tour_length(pts[group], shortest_tour(pts[group], sub), sub)


def _balanced(pts: Array, labels: NDArray[np.int64], n_groups: int,
              cap: int) -> NDArray[np.int64]:
    """Labels of the least-squared-distance assignment to the clusters' centroids with at
    most ``cap`` targets per centroid (``linear_sum_assignment`` on ``cap`` slots each)."""
    from scipy.optimize import linear_sum_assignment

    centres = np.array([pts[labels == g].mean(axis=0) for g in range(n_groups)])
    sq = ((pts[:, None, :] - centres[None, :, :]) ** 2).sum(axis=2)  # (M, groups)
    rows, cols = linear_sum_assignment(np.repeat(sq, cap, axis=1))
    out = np.empty(len(pts), dtype=np.int64)
    out[rows] = cols // cap
    return out


def _tour_split(pts: Array, w: Array, n_groups: int, cap: int | None,
                dist: Array | None = None) -> NDArray[np.int64]:
    """Labels of the best cut of the shortest tour into ``n_groups`` runs of consecutive
    targets, each run's cost its weight times its closed length (run plus closing edge),
    over every rotation of the tour (dynamic programming, vectorized over rotations), or
    over :data:`SPLIT_WORK` / (M x longest run x groups) evenly spaced rotations where that
    is fewer (the DP's work is that product per rotation: 138 s over all 1,000 rotations
    of a 1,000-target, 10-group tour). Lengths by the matrix ``dist`` when given, else in
    straight lines."""
    M = len(pts)
    order = shortest_tour(pts, dist)
    seq = pts[order]
    ws = w[order]
    if dist is None:
        step = np.hypot(*(np.roll(seq, -1, axis=0) - seq).T)  # seq[i] -> seq[i+1]
    else:
        step = dist[order, np.roll(order, -1)]
    longest = M - n_groups + 1 if cap is None else min(cap, M - n_groups + 1)
    # cost[s, l]: the run of l targets starting at tour position s (cyclic), l = 1..longest
    cum_step = np.concatenate([[0.0], np.cumsum(np.tile(step, 2))])
    cum_w = np.concatenate([[0.0], np.cumsum(np.tile(ws, 2))])
    s = np.arange(M)[:, None]
    lens = np.arange(1, longest + 1)[None, :]
    path = cum_step[s + lens - 1] - cum_step[s]
    if dist is None:
        chord = np.hypot(*(seq[(s + lens - 1) % M] - seq[s]).transpose(2, 0, 1))
    else:
        chord = dist[order[(s + lens - 1) % M], order[s]]
    cost = np.full((M, M + 1), np.inf)
    cost[:, 1 : longest + 1] = (cum_w[s + lens] - cum_w[s]) * (path + chord)
    # f[i, j]: best cost of covering the first j positions after rotation rot[i] with k runs
    R = max(1, min(M, SPLIT_WORK // (M * longest * n_groups)))
    rot = (np.arange(R) * M) // R  # every rotation where R == M
    rows = np.arange(R)
    f = np.full((R, M + 1), np.inf)
    f[:, 0] = 0.0
    choice = np.zeros((n_groups, R, M + 1), dtype=np.int64)
    for k in range(n_groups):
        g = np.full((R, M + 1), np.inf)
        for j in range(1, M + 1):
            ls = np.arange(1, min(j, longest) + 1)
            cand = f[:, j - ls] + cost[(rot[:, None] + j - ls[None, :]) % M, ls[None, :]]
            best = np.argmin(cand, axis=1)
            g[:, j] = cand[rows, best]
            choice[k, :, j] = ls[best]
        f = g
    i = int(np.argmin(f[:, M]))  # first best rotation: deterministic
    a = int(rot[i])
    labels = np.empty(M, dtype=np.int64)
    j = M
    for k in range(n_groups - 1, -1, -1):
        length = int(choice[k, i, j])
        labels[order[(a + np.arange(j - length, j)) % M]] = k
        j -= length
    return labels


def _repair_empty(pts: Array, labels: NDArray[np.int64], n_groups: int) -> NDArray[np.int64]:
    labels = labels.copy()
    while True:
        counts = np.bincount(labels, minlength=n_groups)
        empty = np.flatnonzero(counts == 0)
        if empty.size == 0:
            return labels
        donor = int(np.argmax(counts))
        members = np.flatnonzero(labels == donor)
        centre = pts[members].mean(axis=0)
        far = members[int(np.argmax(np.hypot(*(pts[members] - centre).T)))]
        labels[far] = empty[0]


def assign_groups(groups: list[NDArray[np.int64]], points: ArrayLike, speeds: ArrayLike,
                  weights: ArrayLike | None = None,
                  distances: ArrayLike | None = None) -> list[NDArray[np.int64]]:
    """Give each agent one group: the heaviest workload ``W_g L_g`` to the fastest agent.

    Returns the groups in agent order. Ties keep the given order (stable sorts), so with
    equal speeds agent ``n`` gets the ``n``-th heaviest group. ``L_g`` by the ``(M, M)``
    matrix ``distances`` when given.
    """
    pts = _as_points(points)
    speeds = np.asarray(speeds, dtype=float).ravel()
    if len(groups) != speeds.size:
        raise ValueError(f"{len(groups)} groups for {speeds.size} agents")
    w = np.ones(len(pts)) if weights is None else np.asarray(weights, dtype=float).ravel()
    dist = None if distances is None else _distance_matrix(pts, distances)
    work = np.array([w[g].sum() * _group_length(pts, np.asarray(g, dtype=np.int64), dist)
                     for g in groups])
    by_work = np.argsort(-work, kind="stable")
    by_speed = np.argsort(-speeds, kind="stable")
    out: list[NDArray[np.int64]] = [np.empty(0, dtype=np.int64)] * speeds.size
    for agent, group in zip(by_speed, by_work, strict=True):
        out[int(agent)] = groups[int(group)]
    return out


def closed_polyline_resample(vertices: ArrayLike, count: int, offset: float = 0.0) -> Array:
    """``count`` points equally spaced by arc length along the closed polyline ``vertices``
    ``(V, 2)`` (the last joined back to the first), the first at fraction ``offset`` of its
    length from ``vertices[0]``, in the polyline's direction."""
    verts = _as_points(vertices)
    fractions = (offset + np.arange(int(count)) / int(count)) % 1.0
    return polyline_points(verts, fractions)


def polyline_points(vertices: ArrayLike, fractions: ArrayLike) -> Array:
    """Points at the arc-length ``fractions`` (taken modulo 1) of the closed polyline."""
    verts = _as_points(vertices)
    frac = np.asarray(fractions, dtype=float) % 1.0
    if len(verts) == 1:
        return np.repeat(verts, frac.size, axis=0).reshape(frac.shape + (2,))
    cum = closed_cumulative(verts)
    total = cum[-1]
    if total <= 0.0:
        return np.broadcast_to(verts[0], frac.shape + (2,)).copy()
    return points_at_arc(verts, cum, frac * total)


def closed_cumulative(vertices: Array) -> Array:
    """Arc length at each vertex of the closed polyline, then its total: shape ``(V+1,)``."""
    edges = np.roll(vertices, -1, axis=0) - vertices
    return np.concatenate([[0.0], np.cumsum(np.hypot(edges[:, 0], edges[:, 1]))])


def polyline_fraction(verts: Array, point: Array) -> float:
    """Arc-length fraction of the point of the closed polyline nearest ``point``."""
    a = verts
    ab = np.roll(verts, -1, axis=0) - a
    t = np.clip(np.einsum("ij,ij->i", point - a, ab)
                / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0.0, 1.0)
    e = int(np.argmin(np.hypot(*(a + t[:, None] * ab - point).T)))
    cum = closed_cumulative(verts)
    return float((cum[e] + t[e] * (cum[e + 1] - cum[e])) / cum[-1])


def points_at_arc(verts: Array, cum: Array, s: Array) -> Array:
    """Points at arc lengths ``s`` in ``[0, total)`` on the closed polyline (vectorized)."""
    V = len(verts)
    e = np.clip(np.searchsorted(cum, s, side="right") - 1, 0, V - 1)
    length = cum[e + 1] - cum[e]
    t = np.divide(s - cum[e], length, out=np.zeros_like(s), where=length > 0)
    a = verts[e]
    b = verts[(e + 1) % V]
    return a + t[..., None] * (b - a)


def circle_loop(centre: ArrayLike, radius: float, width: float, height: float,
                count: int = 64) -> Array:
    """A counter-clockwise ``count``-gon of ``radius`` about ``centre``, shifted (and if need
    be shrunk) to lie inside ``[0, width] x [0, height]``; the loop for a lone target."""
    c = np.asarray(centre, dtype=float).copy()
    r = min(float(radius), 0.45 * width, 0.45 * height)
    margin = 1e-3 * max(width, height)
    c[0] = np.clip(c[0], r + margin, width - r - margin)
    c[1] = np.clip(c[1], r + margin, height - r - margin)
    th = 2.0 * np.pi * np.arange(count) / count
    return c + r * np.column_stack([np.cos(th), np.sin(th)])


def group_loop(points: ArrayLike, group: ArrayLike, radius: float, width: float,
               height: float, paths: ObstaclePaths | None = None) -> Array:
    """The closed polyline an agent patrols for the targets ``points[group]``: their shortest
    tour, or a circle of ``radius`` about them when the tour has (almost) no length.

    With ``paths`` (:func:`obstacle_distances` of all the ``points``) the tour is the shortest
    by the obstacle-aware distances, flown along the detours (:func:`expand_tour`), and the
    circle is shrunk where it would come nearer an obstacle than the clearance.
    """
    group = np.asarray(group, dtype=np.int64)
    allpts = _as_points(points)
    pts = allpts[group]
    if paths is None:
        verts = pts[shortest_tour(pts)]
    else:
        sub = paths.distances[np.ix_(group, group)]
        verts = expand_tour(allpts, group[shortest_tour(pts, sub)], paths)
    if len(verts) < 2 or closed_cumulative(verts)[-1] < 1e-9 * max(width, height):
        if paths is None:
            return circle_loop(pts.mean(axis=0), radius, width, height)
        return paths.clear_loop(pts.mean(axis=0), radius)
    return verts


__all__ = [
    "DISTANCE_SCALE",
    "SOLVED_KEPT",
    "SPLIT_WORK",
    "shortest_tour",
    "tour_length",
    "partition_targets",
    "partition_candidates",
    "assign_groups",
    "closed_polyline_resample",
    "polyline_points",
    "closed_cumulative",
    "polyline_fraction",
    "points_at_arc",
    "circle_loop",
    "group_loop",
    "POLYGON_SIDES",
    "UNREACHABLE_FACTOR",
    "ObstaclePaths",
    "default_clearance",
    "expand_tour",
    "obstacle_array",
    "obstacle_distances",
    "obstacle_gap",
    "problem_obstacles",
    "problem_paths",
    "segment_gaps",
]
