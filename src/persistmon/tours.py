"""Shortest tours through targets, target partitions, and closed polylines.

The numerical helpers behind the tour-shaped starting points (:mod:`persistmon.starts`, the
thesis' second open problem: starts that do not depend on luck) and the TSP-patrol baselines
(:mod:`persistmon.baselines`). Tours come from Google OR-Tools' routing solver, run without a
time limit so that the same points always give the same tour.

With obstacles (discs the agents must not enter), the distance between two points is the
length of the shortest path around the discs inflated by a clearance (:func:`obstacle_distances`,
a visibility graph), and a tour is flown along those paths (:func:`expand_tour`). In a
polygonal area or among polygon obstacles the paths are :func:`persistmon.routing.free_paths`'
instead (same interface; :func:`problem_paths` picks).
"""

from __future__ import annotations

import hashlib
import threading
import warnings
from collections import OrderedDict
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from .problem import Problem
    from .routing import FreePaths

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


def _as_points(points: ArrayLike) -> Array:
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must have shape (M, 2), got {pts.shape}")
    return pts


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


# -- obstacles ------------------------------------------------------------------------------

#: sides of the regular polygon circumscribing each inflated obstacle disc
POLYGON_SIDES = 16
#: an unreachable pair's distance: this times ``M (width + height)``
UNREACHABLE_FACTOR = 10.0


def default_clearance(sensing_radius: ArrayLike, width: float, height: float) -> float:
    """The clearance paths keep from the obstacles by default: a quarter of the smallest
    sensing radius, at least ``1e-3`` of the mission's larger side."""
    r = float(np.min(np.asarray(sensing_radius, dtype=float)))
    return max(0.25 * r, 1e-3 * max(float(width), float(height)))


def obstacle_array(obstacles: object) -> Array:
    """Obstacle discs as rows ``(x, y, radius)``, shape ``(O, 3)``: from such an array, or from
    objects with ``x``, ``y`` and ``radius`` (:class:`~persistmon.scenario.Obstacle`)."""
    if obstacles is None:
        return np.zeros((0, 3))
    if isinstance(obstacles, np.ndarray):
        return np.asarray(obstacles, dtype=float).reshape(-1, 3)
    rows = [[o.x, o.y, o.radius] if hasattr(o, "radius") else list(o) for o in obstacles]
    return np.array(rows, dtype=float).reshape(-1, 3)


class ObstaclePaths:
    """Shortest obstacle-avoiding paths between the points given to :func:`obstacle_distances`.

    ``paths[i][j]`` (or ``paths[i, j]``): the path from point ``i`` to point ``j`` as a
    polyline ``(V, 2)``, both ends included (a straight segment for an unreachable pair).
    ``paths[j][i]`` is ``paths[i][j]`` reversed. Attributes: ``distances`` ``(M, M)``,
    ``obstacles`` ``(O, 3)``, ``clearance``, ``width``, ``height``.
    """

    def __init__(self, points: Array, nodes: Array, pred: NDArray[np.int64],
                 source: NDArray[np.int64], routed: NDArray[np.bool_], distances: Array,
                 obstacles: Array, clearance: float, width: float, height: float):
        self.points = points
        self.nodes = nodes  # graph nodes: points, polygon vertices, copies of trapped points
        self._pred = pred  # Dijkstra predecessors, from each point's source node
        self._source = source
        self._routed = routed  # pairs joined through the graph (not in sight, reachable)
        self.distances = distances
        self.obstacles = obstacles
        self.clearance = float(clearance)
        self.width = float(width)
        self.height = float(height)

    def __len__(self) -> int:
        return len(self.points)

    def enters(self, positions: ArrayLike) -> bool:
        """Whether any of the positions ``(..., 2)`` is inside an obstacle disc."""
        return obstacle_gap(positions, self.obstacles) < 0.0

    def clear_loop(self, centre: ArrayLike, radius: float) -> Array:
        """A lone target's loop about ``centre`` (:func:`circle_loop`), shrunk to keep the
        clearance from the obstacles."""
        return _clear_circle(np.asarray(centre, dtype=float), radius, self.width, self.height,
                             self)

    def __getitem__(self, key: int | tuple[int, int]) -> Array | _PathRow:
        if isinstance(key, tuple):
            return self.path(*key)
        return _PathRow(self, int(key))

    def path(self, i: int, j: int) -> Array:
        i, j = int(i), int(j)
        if i == j:
            return self.points[[i]].copy()
        if i > j:
            return self.path(j, i)[::-1].copy()
        if not self._routed[i, j]:  # unreachable, or in sight: straight
            return self.points[[i, j]].copy()
        chain = [j]
        node = j
        while node != self._source[i]:
            node = int(self._pred[i, node])
            chain.append(node)
        return self.nodes[chain[::-1]].copy()


class _PathRow:
    def __init__(self, owner: ObstaclePaths, i: int):
        self._owner, self._i = owner, i

    def __getitem__(self, j: int) -> Array:
        return self._owner.path(self._i, j)

    def __len__(self) -> int:
        return len(self._owner)


def segment_gaps(a: Array, b: Array, centres: Array) -> Array:
    """Distance of each segment ``a[e] -> b[e]`` to each centre, shape ``(E, O)``."""
    d = b - a  # (E, 2)
    dd = np.einsum("ij,ij->i", d, d)
    rel = centres[None, :, :] - a[:, None, :]  # (E, O, 2)
    t = np.einsum("ijk,ik->ij", rel, d) / np.where(dd > 0, dd, 1.0)[:, None]
    t = np.clip(t, 0.0, 1.0)
    off = rel - t[..., None] * d[:, None, :]
    return np.hypot(off[..., 0], off[..., 1])


def _visible(a: Array, b: Array, centres: Array, reach: Array, tol: float) -> NDArray[np.bool_]:
    """Whether each segment keeps out of every inflated disc (``reach`` its radii). An end
    inside a disc (a target there) may leave it, not get nearer its centre: the segment must
    keep ``min(reach, |end - centre|)`` from it."""
    if len(centres) == 0:
        return np.ones(len(a), dtype=bool)
    out = np.empty(len(a), dtype=bool)
    chunk = max(1, 2**20 // max(1, len(centres)))
    for lo in range(0, len(a), chunk):
        sa, sb = a[lo : lo + chunk], b[lo : lo + chunk]
        ra = np.hypot(*(sa[:, None, :] - centres[None]).transpose(2, 0, 1))
        rb = np.hypot(*(sb[:, None, :] - centres[None]).transpose(2, 0, 1))
        need = np.minimum(reach[None, :], np.minimum(ra, rb)) - tol
        out[lo : lo + chunk] = np.all(segment_gaps(sa, sb, centres) >= need, axis=1)
    return out


def obstacle_distances(points: ArrayLike, obstacles: object, clearance: float | None,
                       width: float, height: float,
                       sides: int = POLYGON_SIDES) -> tuple[Array, ObstaclePaths]:
    """Shortest-path distances ``(M, M)`` between ``points`` around disc obstacles, and the paths.

    A visibility graph: each obstacle disc ``(x, y, r)`` is inflated to radius ``r + clearance``
    and circumscribed by a regular ``sides``-gon (its vertices, moved into the mission
    rectangle ``[0, width] x [0, height]``, are nodes unless they fall in another inflated
    disc), the points are the other nodes, and two nodes are joined when the segment between
    them keeps at least the inflated radius from every disc centre (exact segment distance;
    the gon's own sides touch the inflated disc from outside). Shortest paths by Dijkstra
    (``scipy.sparse.csgraph.shortest_path``).

    A point inside an inflated disc stays where it is: its segments may leave the disc but not
    get nearer its centre. Unreachable pairs get the finite distance
    ``UNREACHABLE_FACTOR * M * (width + height)`` and a straight path. Mutually visible
    points are at their straight-line distance, so obstacles off the way change nothing.

    ``obstacles``: ``(O, 3)`` rows or :class:`~persistmon.scenario.Obstacle` s; ``clearance``
    ``None``: ``1e-3 * max(width, height)`` (see :func:`default_clearance`).
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import shortest_path

    pts = _as_points(points)
    M = len(pts)
    W, H = float(width), float(height)
    obs = obstacle_array(obstacles)
    c = 1e-3 * max(W, H) if clearance is None else float(clearance)
    if c < 0:
        raise ValueError(f"clearance must be >= 0 (got {c})")
    if int(sides) < 3:
        raise ValueError(f"sides must be >= 3 (got {sides})")
    if M == 0:
        empty = np.zeros((0, 0))
        return empty, ObstaclePaths(pts, pts, np.zeros((0, 0), dtype=np.int64),
                                    np.zeros(0, dtype=np.int64), empty.astype(bool), empty,
                                    obs, c, W, H)
    scale = max(W, H, 1.0)
    tol = 1e-9 * scale
    centres = obs[:, :2]
    reach = obs[:, 2] + c
    euclid = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    # polygon vertices, just outside the inflated discs
    n = int(sides)
    th = 2.0 * np.pi * np.arange(n) / n
    ring = np.column_stack([np.cos(th), np.sin(th)]) / np.cos(np.pi / n)
    verts = (centres[:, None, :] + (reach[:, None, None] + 2 * tol) * ring[None]).reshape(-1, 2)
    verts = np.clip(verts, [0.0, 0.0], [W, H])
    if len(obs):
        gap = np.hypot(*(verts[:, None, :] - centres[None]).transpose(2, 0, 1))
        verts = verts[np.all(gap >= reach[None, :], axis=1)]
    # a point in an inflated disc ("trapped") is only ever an end of a path, never passed
    # through: in the directed graph it is a sink, and a copy of it at the end the source
    if len(obs):
        trapped = np.any(np.hypot(*(pts[:, None, :] - centres[None]).transpose(2, 0, 1))
                         < reach[None, :] - tol, axis=1)
    else:
        trapped = np.zeros(M, dtype=bool)
    nodes = np.concatenate([pts, verts, pts[trapped]])
    V = M + len(verts)
    out_of = np.arange(M)
    out_of[trapped] = V + np.arange(int(trapped.sum()))
    iu, ju = np.triu_indices(V, k=1)
    ok = _visible(nodes[iu], nodes[ju], centres, reach, tol)
    iu, ju = iu[ok], ju[ok]
    length = np.maximum(np.hypot(*(nodes[ju] - nodes[iu]).T), 1e-300)
    # u -> v for every visible pair, except out of a trapped point (from its copy instead)
    is_trapped = np.concatenate([trapped, np.zeros(len(verts), dtype=bool)])
    src = np.concatenate([iu, ju])
    dst = np.concatenate([ju, iu])
    w = np.concatenate([length, length])
    src = np.where(is_trapped[src], out_of[np.minimum(src, M - 1)], src)
    graph = coo_matrix((w, (src, dst)), shape=(len(nodes), len(nodes))).tocsr()
    dist, pred = shortest_path(graph, method="D", directed=True, indices=out_of,
                               return_predecessors=True)
    D = np.triu(dist[:, :M], k=1)
    D = D + D.T
    direct = np.zeros((M, M), dtype=bool)
    pair = ju < M
    direct[iu[pair], ju[pair]] = True
    direct |= direct.T
    reachable = np.isfinite(D)
    np.fill_diagonal(reachable, True)
    D = np.where(direct, euclid, D)
    np.fill_diagonal(D, 0.0)
    D = np.where(reachable, D, UNREACHABLE_FACTOR * max(M, 1) * (W + H))
    paths = ObstaclePaths(pts, nodes, np.asarray(pred, dtype=np.int64), out_of,
                          reachable & ~direct, D, obs, c, W, H)
    return D, paths


def problem_paths(problem: Problem, clearance: float | None = None
                  ) -> ObstaclePaths | FreePaths | None:
    """:func:`obstacle_distances` between a :class:`~persistmon.problem.Problem`'s targets
    around its obstacles (``clearance`` ``None``: :func:`default_clearance` of its sensing
    radii), or ``None`` when it has no obstacles. A scenario with a polygonal area or polygon
    obstacles gets the free paths of :func:`persistmon.routing.free_paths` instead (the
    same interface), which stay in the area too."""
    scenario = getattr(problem, "scenario", None)
    if scenario is not None:
        from . import routing

        if routing.polygonal(scenario):
            W, H = problem.width, problem.height
            c = default_clearance(problem.radius, W, H) if clearance is None else float(clearance)
            return routing.free_paths(problem.targets, scenario, c)
    obs = problem_obstacles(problem)
    if len(obs) == 0:
        return None
    W, H = problem.width, problem.height
    c = default_clearance(problem.radius, W, H) if clearance is None else float(clearance)
    return obstacle_distances(problem.targets, obs, c, W, H)[1]


def problem_obstacles(problem: Problem) -> Array:
    """A problem's obstacle discs ``(O, 3)`` (its ``obstacles``, else its scenario's)."""
    obs = getattr(problem, "obstacles", None)
    if obs is None:
        scenario = getattr(problem, "scenario", None)
        obs = getattr(scenario, "obstacles", ())
    return obstacle_array(obs)


def obstacle_gap(positions: ArrayLike, obstacles: object) -> float:
    """The smallest ``|p - centre| - radius`` over the positions ``(..., 2)`` and the obstacle
    discs (negative: inside one); ``inf`` without obstacles or positions."""
    obs = obstacle_array(obstacles)
    pts = np.asarray(positions, dtype=float).reshape(-1, 2)
    if len(obs) == 0 or len(pts) == 0:
        return float("inf")
    gap = np.inf
    for x, y, r in obs:
        gap = min(gap, float(np.min(np.hypot(pts[:, 0] - x, pts[:, 1] - y))) - r)
    return float(gap)


def expand_tour(points: ArrayLike, order: ArrayLike,
                paths: ObstaclePaths | None = None) -> Array:
    """The closed polyline ``(V, 2)`` flying the tour ``order`` through ``points``: the points
    themselves (``paths`` ``None``) or, with :func:`obstacle_distances`' ``paths``, each leg's
    detour waypoints in between. It starts at ``points[order[0]]``, which is not repeated."""
    pts = _as_points(points)
    order = np.asarray(order, dtype=np.int64)
    if paths is None or len(order) < 2:
        return pts[order]
    legs = [paths.path(a, b)[:-1] for a, b in zip(order, np.roll(order, -1), strict=True)]
    return np.concatenate(legs)


def _clear_circle(centre: Array, radius: float, width: float, height: float,
                  paths: ObstaclePaths) -> Array:
    """:func:`circle_loop`, shrunk to keep the clearance from the obstacles (or, when the
    centre is that near one, half its distance to the obstacle itself)."""
    loop = circle_loop(centre, radius, width, height)
    obs = paths.obstacles
    r = float(radius)
    for _ in range(4):
        if len(obs) == 0:
            return loop
        mid = loop.mean(axis=0)
        gap = np.hypot(*(obs[:, :2] - mid).T) - obs[:, 2]
        room = float(np.min(gap - paths.clearance))
        if r <= room:
            return loop
        r = room if room > 0.1 * r else 0.5 * float(np.min(gap))
        if r <= 0:
            return loop
        loop = circle_loop(centre, r, width, height)
    return loop
