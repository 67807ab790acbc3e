"""Shortest paths around disc obstacles: the distances and detours the tours fly.

With obstacles (discs the agents must not enter), the distance between two points is the
length of the shortest path around the discs inflated by a clearance (:func:`obstacle_distances`,
a visibility graph), and a tour is flown along those paths (:func:`expand_tour`). In a
polygonal area or among polygon obstacles the paths are :func:`persistmon.routing.free_paths`'
instead (same interface; :func:`problem_paths` picks). :mod:`persistmon.tours` re-exports
every public name here.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:
    from .problem import Problem
    from .routing import FreePaths

Array = NDArray[np.float64]

#: sides of the regular polygon circumscribing each inflated obstacle disc
POLYGON_SIDES = 16
#: an unreachable pair's distance: this times ``M (width + height)``
UNREACHABLE_FACTOR = 10.0


def as_points(points: ArrayLike) -> Array:
    """``points`` as a float array ``(M, 2)`` (a ValueError naming the shape otherwise)."""
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise ValueError(f"points must have shape (M, 2), got {pts.shape}")
    return pts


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


class PathTable:
    """Shortest paths between ``points`` from a graph's Dijkstra predecessors: ``paths[i][j]``
    (or ``paths[i, j]``, :meth:`path`) the polyline ``(V, 2)`` from point ``i`` to point
    ``j``, both ends included, ``paths[j][i]`` its reverse; a pair not ``routed`` (in sight,
    or unreachable) is the straight segment. ``pred[i]`` are the predecessors from point
    ``i``'s graph node ``source[i]`` among ``nodes``. :class:`ObstaclePaths` (discs) and
    :class:`persistmon.routing.FreePaths` (polygons) are built on it."""

    def __init__(self, points: Array, nodes: Array, pred: NDArray[np.int64],
                 source: NDArray[np.int64], routed: NDArray[np.bool_], distances: Array):
        self.points = points
        self.nodes = nodes
        self._pred = pred
        self._source = source
        self._routed = routed
        self.distances = distances

    def __len__(self) -> int:
        return len(self.points)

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


class ObstaclePaths(PathTable):
    """Shortest obstacle-avoiding paths between the points given to :func:`obstacle_distances`.

    ``paths[i][j]`` (or ``paths[i, j]``): the path from point ``i`` to point ``j`` as a
    polyline ``(V, 2)``, both ends included (a straight segment for an unreachable pair).
    ``paths[j][i]`` is ``paths[i][j]`` reversed. Attributes: ``distances`` ``(M, M)``,
    ``obstacles`` ``(O, 3)``, ``clearance``, ``width``, ``height``.
    """

    def __init__(self, points: Array, nodes: Array, pred: NDArray[np.int64],
                 source: NDArray[np.int64], routed: NDArray[np.bool_], distances: Array,
                 obstacles: Array, clearance: float, width: float, height: float):
        # nodes: points, polygon vertices, copies of trapped points; pred: Dijkstra's from
        # each point's source node; routed: pairs joined through the graph
        super().__init__(points, nodes, pred, source, routed, distances)
        self.obstacles = obstacles
        self.clearance = float(clearance)
        self.width = float(width)
        self.height = float(height)

    def enters(self, positions: ArrayLike) -> bool:
        """Whether any of the positions ``(..., 2)`` is inside an obstacle disc."""
        return obstacle_gap(positions, self.obstacles) < 0.0

    def clear_loop(self, centre: ArrayLike, radius: float) -> Array:
        """A lone target's loop about ``centre`` (:func:`circle_loop`), shrunk to keep the
        clearance from the obstacles."""
        return _clear_circle(np.asarray(centre, dtype=float), radius, self.width, self.height,
                             self)


class _PathRow:
    def __init__(self, owner: PathTable, i: int):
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

    pts = as_points(points)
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
    pts = as_points(points)
    order = np.asarray(order, dtype=np.int64)
    if paths is None or len(order) < 2:
        return pts[order]
    legs = [paths.path(a, b)[:-1] for a, b in zip(order, np.roll(order, -1), strict=True)]
    return np.concatenate(legs)


def _clear_circle(centre: Array, radius: float, width: float, height: float,
                  paths: ObstaclePaths) -> Array:
    """:func:`circle_loop`, shrunk to keep the clearance from the obstacles (or, when the
    centre is that near one, half its distance to the obstacle itself)."""
    from .tours import circle_loop  # tours imports this module: not at its top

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
