"""Routing in a polygonal mission: shortest free paths (a visibility graph) and a
boustrophedon sweep, for scenarios whose area is a polygon (with holes) or whose obstacles
include polygons (:func:`polygonal`).

A rectangle with disc obstacles (or none) keeps the exact disc-based graph of
:func:`persistmon.tours.obstacle_distances`; :func:`persistmon.tours.problem_paths` picks.

*The routing space.* Paths keep a ``clearance`` ``c`` from the obstacles and the area's
edges: the area is shrunk by ``c`` and every obstacle grown by ``c`` (mitred joins, so a
polygon keeps its vertex count), a disc ``(x, y, r)`` as the regular
:data:`~persistmon.tours.POLYGON_SIDES`-gon circumscribing the disc of radius ``r + c`` (as
the disc graph does): a path along its sides stays at least ``r + c`` from the centre,
exactly, where a polygon inscribed in the disc would cut into it by up to
``(r + c)(1 - cos(pi / sides))``. The clearance (by default a quarter of the smallest
sensing radius, :func:`~persistmon.tours.default_clearance`) is what lets a fitted smooth
curve round a corner without entering the obstacle.

*The graph.* Its nodes are the points, and the vertices of the routing space where its
outline turns away from the free side (a shortest path bends only there); two nodes are
joined when the segment between them lies in the routing space (``covers`` on the space
grown by ``1e-9`` of the mission's size, so that segments along its outline count; one
vectorized shapely call on prepared geometry). A point outside the routing space (within
the clearance of an edge, or inside an obstacle) is joined to its nearest point of the
space only, and to the other points it sees in the free space itself (the area less the
obstacles, no clearance). Shortest paths by Dijkstra (``scipy.sparse.csgraph``). When the
clearance closes a passage so that some points cannot reach each other, the clearance is
quartered (at most :data:`CLEARANCE_RETRIES` times); pairs still apart get the finite
distance ``UNREACHABLE_FACTOR M (width + height)`` and a straight path, like the disc graph.
"""

from __future__ import annotations

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry import LineString, Point, Polygon, box
from shapely.geometry.polygon import orient
from shapely.ops import substring

from . import geometry
from .obstacle_paths import PathTable
from .tours import POLYGON_SIDES, UNREACHABLE_FACTOR, default_clearance

Array = NDArray[np.float64]

#: how often the clearance is quartered when it disconnects points that the free space joins
CLEARANCE_RETRIES = 3
#: the tolerance of the containment tests, times the mission's larger side
TOLERANCE = 1e-9


#: whether the scenario needs this module (:func:`persistmon.geometry.polygonal`; a rectangle
#: with discs keeps :func:`persistmon.tours.obstacle_distances`)
polygonal = geometry.polygonal


def disc_array(scenario) -> Array:
    """The scenario's disc obstacles (not its polygons) as rows ``(x, y, radius)``."""
    rows = [[o.x, o.y, o.radius] for o in scenario.obstacles if o.polygon is None]
    return np.array(rows, dtype=float).reshape(-1, 3)


def _scale(scenario) -> float:
    m = scenario.mission
    return max(float(m.width), float(m.height), 1.0)


def _disc_gon(x: float, y: float, reach: float, sides: int) -> Polygon:
    """The regular ``sides``-gon circumscribing the disc of radius ``reach`` about (x, y)."""
    th = 2.0 * np.pi * np.arange(sides) / sides
    R = reach / np.cos(np.pi / sides)
    return Polygon(np.column_stack([x + R * np.cos(th), y + R * np.sin(th)]))


def routing_space(scenario, clearance: float, sides: int = POLYGON_SIDES):
    """Where paths run: the area shrunk by ``clearance`` less the obstacles grown by it
    (discs as circumscribed ``sides``-gons of radius ``r + clearance``; module doc)."""
    c = float(clearance)
    shapes = []
    for o in scenario.obstacles:
        if o.polygon is None:
            shapes.append(_disc_gon(o.x, o.y, o.radius + c, sides))
        else:
            poly = Polygon(o.polygon)
            shapes.append(poly.buffer(c, join_style="mitre") if c > 0 else poly)
    region = geometry.area(scenario)
    if c > 0:
        region = region.buffer(-c, join_style="mitre")
    if shapes:
        region = region.difference(shapely.union_all(shapes))
    return region


def clear_space(scenario, clearance: float):
    """The area shrunk by ``clearance`` less the polygon obstacles grown by it (round joins,
    so exactly the points that keep ``clearance`` from them, to shapely's arcs), prepared;
    the disc obstacles are left out (for exact tests by the caller)."""
    c = float(clearance)
    region = geometry.area(scenario)
    if c > 0:
        region = region.buffer(-c)
    polys = [Polygon(o.polygon) for o in scenario.obstacles if o.polygon is not None]
    if polys:
        grown = shapely.union_all(polys)
        region = region.difference(grown.buffer(c) if c > 0 else grown)
    shapely.prepare(region)
    return region


def free_region(scenario, sides: int = POLYGON_SIDES):
    """The free space without clearance: the area less the obstacles, a disc as the
    circumscribed ``sides``-gon of its radius (so that whatever is in it is out of the disc)."""
    return routing_space(scenario, 0.0, sides)


def _polygons(geom) -> list[Polygon]:
    if geom.is_empty:
        return []
    if isinstance(geom, Polygon):
        return [geom]
    return [g for g in getattr(geom, "geoms", []) if isinstance(g, Polygon) and not g.is_empty]


def turning_vertices(region, tol: float = 0.0) -> Array:
    """The vertices ``(V, 2)`` where the outline of ``region`` turns away from its inside
    (reflex corners of the free space, the convex corners of the obstacles): the only places
    a shortest path in it bends."""
    out = []
    for poly in _polygons(region):
        poly = orient(poly, 1.0)  # exterior counter-clockwise, holes clockwise: inside on the left
        for ring in (poly.exterior, *poly.interiors):
            v = np.asarray(ring.coords, dtype=float)[:-1]
            if len(v) < 3:
                continue
            prev, nxt = np.roll(v, 1, axis=0), np.roll(v, -1, axis=0)
            a, b = v - prev, nxt - v
            cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
            out.append(v[cross < -tol * np.hypot(*a.T) * np.hypot(*b.T)])
    return np.concatenate(out) if out else np.zeros((0, 2))


def _segments_in(space, a: Array, b: Array) -> NDArray[np.bool_]:
    """Whether each segment ``a[e] -> b[e]`` lies in the (prepared) geometry ``space``."""
    if len(a) == 0:
        return np.zeros(0, dtype=bool)
    lines = shapely.linestrings(np.stack([a, b], axis=1))
    return np.asarray(shapely.covers(space, lines), dtype=bool)


class FreePaths(PathTable):
    """Shortest free paths between the points given to :func:`free_paths`, with the interface
    of :class:`~persistmon.tours.ObstaclePaths`: ``path(i, j)`` (or ``paths[i][j]``) the
    polyline ``(V, 2)`` from point ``i`` to point ``j``, both ends included (``path(j, i)``
    its reverse); ``distances`` ``(M, M)``; ``obstacles`` the disc obstacles ``(O, 3)``
    (the polygons are ``region``'s business); ``clearance``, ``width``, ``height``;
    ``region`` the routing space and ``free`` the free space (shapely, prepared)."""

    def __init__(self, points: Array, nodes: Array, pred: NDArray[np.int64],
                 routed: NDArray[np.bool_], distances: Array, scenario, clearance: float,
                 region, free):
        # the graph's nodes begin with the points: point i's source node is i
        super().__init__(points, nodes, pred, np.arange(len(points)), routed, distances)
        self.scenario = scenario
        self.obstacles = disc_array(scenario)
        self.clearance = float(clearance)
        self.width = float(scenario.mission.width)
        self.height = float(scenario.mission.height)
        self.region = region
        self.free = free
        self._area = geometry.area(scenario)
        self._polys = [Polygon(o.polygon) for o in scenario.obstacles if o.polygon is not None]
        for g in (self._area, *self._polys):
            shapely.prepare(g)

    def enters(self, positions: ArrayLike) -> bool:
        """Whether any of the positions ``(..., 2)`` is outside the area or inside an
        obstacle (a disc exactly, a polygon by shapely; its outline counts as outside it)."""
        pts = np.asarray(positions, dtype=float).reshape(-1, 2)
        if len(pts) == 0:
            return False
        x, y = pts[:, 0], pts[:, 1]
        if not np.all(shapely.intersects_xy(self._area, x, y)):
            return True
        if any(np.any(shapely.contains_xy(p, x, y)) for p in self._polys):
            return True
        return any(np.any(np.hypot(x - cx, y - cy) < r) for cx, cy, r in self.obstacles)

    def clear_loop(self, centre: ArrayLike, radius: float, count: int = 64) -> Array:
        """A counter-clockwise ``count``-gon about ``centre`` (a lone target's loop) of
        ``radius``, shrunk to keep the clearance from the obstacles and the area's edges (or,
        when the centre is that near them, half its distance to them); about the nearest point
        of the routing space when the centre is not free."""
        c = np.asarray(centre, dtype=float).reshape(2)
        point = Point(c)
        if not self.free.covers(point) and not self.region.is_empty:
            c = np.asarray(shapely.shortest_line(point, self.region).coords[1], dtype=float)
            point = Point(c)
        room = float(self._area.boundary.distance(point))  # to the edges, the obstacles
        for poly in self._polys:
            room = min(room, float(poly.distance(point)))
        for cx, cy, R in self.obstacles:
            room = min(room, max(0.0, float(np.hypot(c[0] - cx, c[1] - cy)) - R))
        r = float(radius)
        if r > room - self.clearance:
            r = room - self.clearance if room - self.clearance > 0.1 * r else 0.5 * room
        r = max(r, 1e-6 * _scale(self.scenario))
        th = 2.0 * np.pi * np.arange(count) / count
        return c + r * np.column_stack([np.cos(th), np.sin(th)])


def _graph_paths(pts: Array, scenario, c: float, sides: int):
    """One attempt of :func:`free_paths` at clearance ``c``: (paths, every pair reachable)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import shortest_path

    M = len(pts)
    m = scenario.mission
    W, H = float(m.width), float(m.height)
    tol = TOLERANCE * _scale(scenario)
    region = routing_space(scenario, c, sides)
    free = free_region(scenario, sides)
    test = region.buffer(tol, join_style="mitre") if not region.is_empty else region
    free_test = free.buffer(tol, join_style="mitre") if not free.is_empty else free
    shapely.prepare(test)
    shapely.prepare(free_test)
    verts = turning_vertices(region, 1e-12)
    inside = (np.asarray(shapely.covers(test, shapely.points(pts)), dtype=bool) if M
              else np.zeros(0, dtype=bool))
    outside = np.flatnonzero(~inside)
    if len(outside) and not region.is_empty:
        lines = shapely.shortest_line(shapely.points(pts[outside]), region)
        snaps = shapely.get_coordinates(lines).reshape(-1, 2, 2)[:, 1]
    else:
        snaps = np.zeros((0, 2))
        outside = outside[:0]
    # nodes: the points, the snaps of the outside points, the turning vertices
    nodes = np.concatenate([pts, snaps, verts])
    S = len(snaps)
    graph_nodes = np.concatenate([np.flatnonzero(inside), M + np.arange(S + len(verts))])
    iu, ju = np.triu_indices(len(graph_nodes), k=1)
    iu, ju = graph_nodes[iu], graph_nodes[ju]
    ok = _segments_in(test, nodes[iu], nodes[ju])
    src, dst = [iu[ok]], [ju[ok]]
    # an outside point: to its snap, and to the points it sees in the free space
    src.append(outside)
    dst.append(M + np.arange(S))
    if len(outside):
        oi, oj = np.meshgrid(outside, np.arange(M), indexing="ij")
        oi, oj = oi.ravel(), oj.ravel()
        keep = (oi != oj) & ~(np.isin(oj, outside) & (oj < oi))
        oi, oj = oi[keep], oj[keep]
        seen = _segments_in(free_test, pts[oi], pts[oj])
        src.append(oi[seen])
        dst.append(oj[seen])
    src_a, dst_a = np.concatenate(src), np.concatenate(dst)
    length = np.maximum(np.hypot(*(nodes[dst_a] - nodes[src_a]).T), 1e-300)
    graph = coo_matrix((length, (src_a, dst_a)), shape=(len(nodes), len(nodes))).tocsr()
    dist, pred = shortest_path(graph, method="D", directed=False, indices=np.arange(M),
                               return_predecessors=True)
    D = np.triu(dist[:, :M], k=1)
    D = D + D.T
    direct = np.zeros((M, M), dtype=bool)
    pair = (src_a < M) & (dst_a < M)
    direct[src_a[pair], dst_a[pair]] = True
    direct |= direct.T
    euclid = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    reachable = np.isfinite(D)
    np.fill_diagonal(reachable, True)
    D = np.where(direct, euclid, D)
    np.fill_diagonal(D, 0.0)
    D = np.where(reachable, D, UNREACHABLE_FACTOR * max(M, 1) * (W + H))
    paths = FreePaths(pts, nodes, np.asarray(pred, dtype=np.int64), reachable & ~direct, D,
                      scenario, c, region, free_test)
    return paths, bool(np.all(reachable))


def free_paths(points: ArrayLike, scenario, clearance: float | None = None,
               sides: int = POLYGON_SIDES) -> FreePaths:
    """Shortest paths between ``points`` ``(M, 2)`` that stay in the scenario's area and out
    of its obstacles, keeping ``clearance`` from both (``None``:
    :func:`~persistmon.tours.default_clearance` of the agents' sensing radii); module doc.
    All obstacles count, known or not (as :class:`~persistmon.problem.Problem` sees them)."""
    pts = np.asarray(points, dtype=float).reshape(-1, 2)
    m = scenario.mission
    if clearance is None:
        radii = [a.sensing_radius for a in scenario.agents] or [0.0]
        clearance = default_clearance(radii, m.width, m.height)
    c = float(clearance)
    if c < 0:
        raise ValueError(f"clearance must be >= 0 (got {c})")
    paths, connected = _graph_paths(pts, scenario, c, int(sides))
    for _ in range(CLEARANCE_RETRIES):
        if connected or c <= 1e-6 * _scale(scenario):
            break
        c *= 0.25
        trial, ok = _graph_paths(pts, scenario, c, int(sides))
        if ok or trial.distances.sum() < paths.distances.sum():
            paths, connected = trial, ok
    return paths


def distance_matrix(points: ArrayLike, scenario, clearance: float | None = None) -> Array:
    """Shortest free-path lengths ``(M, M)`` between ``points`` (:func:`free_paths`)."""
    return free_paths(points, scenario, clearance).distances


def path(a: ArrayLike, b: ArrayLike, scenario, clearance: float | None = None) -> Array:
    """The shortest free path from ``a`` to ``b``, a polyline ``(V, 2)`` from ``a`` to ``b``."""
    return free_paths(np.array([a, b], dtype=float), scenario, clearance).path(0, 1)


# -- the sweep --------------------------------------------------------------------------------

def _lines(geom) -> list[Array]:
    """The line pieces of a shapely intersection result, as coordinate arrays."""
    if geom.is_empty:
        return []
    if isinstance(geom, LineString):
        return [np.asarray(geom.coords, dtype=float)]
    out = []
    for g in getattr(geom, "geoms", []):
        out += _lines(g)
    return out


def sweep_segments(region, ys: Array, spacing: float, tol: float) -> list[Array]:
    """The lanes (horizontal lines at ``ys`` clipped to ``region``, each piece left to right,
    lane by lane) and the pieces of ``region``'s outline between the lanes' ends that are
    not within ``spacing / 2`` (to 0.2 %) of a lane (a part of the outline no lane passes
    near, such as an edge parallel to the lanes): the polylines a sweep must fly."""
    x0, _, x1, _ = region.bounds
    lanes: list[Array] = []
    for y in ys:
        cut = LineString([(x0 - 1.0, y), (x1 + 1.0, y)]).intersection(region)
        pieces = [p for p in _lines(cut) if np.hypot(*(p[-1] - p[0])) > tol]
        pieces = [p if p[0, 0] <= p[-1, 0] else p[::-1] for p in pieces]
        lanes += sorted(pieces, key=lambda p: float(p[0, 0]))
    if not lanes:
        return lanes
    ends = np.concatenate([[p[0], p[-1]] for p in lanes])
    # within spacing / 2 of a lane: the buffer's arcs as polygons circumscribing them (a
    # buffer's are inscribed), so that a piece just spacing / 2 away counts as near
    segs = 16
    reach = shapely.union_all([LineString(p) for p in lanes]).buffer(
        (0.5 * spacing + tol) / np.cos(np.pi / (4 * segs)), quad_segs=segs)
    shapely.prepare(reach)
    extra: list[Array] = []
    for poly in _polygons(region):
        for ring in (poly.exterior, *poly.interiors):
            line = LineString(ring.coords)
            total = line.length
            on = shapely.distance(line, shapely.points(ends)) <= 10 * tol
            cuts = np.unique(np.asarray(line.project(shapely.points(ends[on])), dtype=float))
            if len(cuts) == 0:
                pieces = [np.asarray(ring.coords, dtype=float)]
            else:
                bounds = np.concatenate([cuts, [cuts[0] + total]])
                pieces = []
                for s0, s1 in zip(bounds[:-1], bounds[1:], strict=True):
                    if s1 - s0 <= tol:
                        continue
                    if s1 <= total:
                        piece = substring(line, s0, s1)
                        pieces.append(np.asarray(piece.coords, dtype=float))
                    else:  # across the ring's start
                        a = np.asarray(substring(line, s0, total).coords)
                        b = np.asarray(substring(line, 0.0, s1 - total).coords)
                        pieces.append(np.concatenate([a, b[1:]]))
            for piece in pieces:
                if len(piece) >= 2 and not reach.covers(LineString(piece)):
                    extra.append(piece)
    return lanes + extra


def sweep(scenario, lo: ArrayLike, hi: ArrayLike, ys: ArrayLike, spacing: float,
          clearance: float) -> Array:
    """A closed boustrophedon polyline over the free space within the box ``[lo, hi]``.

    The lanes at heights ``ys`` are clipped to the routing space (:func:`routing_space`,
    ``clearance`` from the obstacles and the area's edges) within the box; with them go the
    pieces of the space's outline that no lane passes within ``spacing / 2`` of
    (:func:`sweep_segments`). They are flown in the order of a short closed tour through
    their ends that goes along every segment (:func:`_segment_order`), joined by free paths
    (:func:`free_paths`), from the first lane's left end. Where no hole or obstacle splits
    the lanes this is the usual alternating sweep; where one does, the lanes on either side
    are swept in turn (cells, as a boustrophedon decomposition would have them).
    """
    lo = np.asarray(lo, dtype=float)
    hi = np.asarray(hi, dtype=float)
    tol = TOLERANCE * _scale(scenario)
    # the box (a hair taller, so that the first and last lanes are inside it)
    frame = box(lo[0], lo[1] - 10 * tol, hi[0], hi[1] + 10 * tol)
    region = routing_space(scenario, clearance).intersection(frame)
    segments = sweep_segments(region, np.asarray(ys, dtype=float), spacing, tol)
    if not segments:  # nothing free in the box: circle its centre
        paths = free_paths(np.array([0.5 * (lo + hi)]), scenario, clearance)
        return paths.clear_loop(0.5 * (lo + hi), 0.5 * spacing)
    ends = np.concatenate([[s[0], s[-1]] for s in segments])
    paths = free_paths(ends, scenario, clearance)
    order = _segment_order(paths.distances, len(segments))
    out = []
    for k in range(0, len(order), 2):  # ends 2 s, 2 s + 1 of segment s: in order[k], [k + 1]
        a, b = int(order[k]), int(order[k + 1])
        out.append(segments[a // 2] if a % 2 == 0 else segments[a // 2][::-1])
        out.append(paths.path(b, int(order[(k + 2) % len(order)]))[1:-1])
    loop = np.concatenate([o for o in out if len(o)])
    step = np.hypot(*(np.roll(loop, -1, axis=0) - loop).T)
    return loop[step > tol] if np.any(step > tol) else loop[:1]


def _segment_order(D: Array, S: int) -> NDArray[np.int64]:
    """The order ``(2 S,)`` in which a closed tour visits the ends of ``S`` segments (ends
    ``2 s`` and ``2 s + 1`` of segment ``s``, free-path distances ``D``), each segment's two
    ends one after the other, starting ``0, 1``.

    The shortest tour (:func:`~persistmon.tours.shortest_tour`) by ``D`` plus a constant
    larger than any tour between different segments' ends and 0 between a segment's own:
    every tour then has ``S`` such constants, and keeping a segment's ends together saves
    one, so the local search keeps them together and shortens the connections. Should a
    segment be split all the same, the greedy order (each time the nearest free end) is used.
    """
    from .tours import shortest_tour

    if S == 1:
        return np.array([0, 1], dtype=np.int64)
    big = 2.0 * float(np.max(D)) + 1.0
    cost = D + big
    idx = np.arange(S)
    cost[2 * idx, 2 * idx + 1] = cost[2 * idx + 1, 2 * idx] = 0.0
    np.fill_diagonal(cost, 0.0)
    order = shortest_tour(np.zeros((2 * S, 2)), cost)
    if order[1] != 1:
        order = np.concatenate([order[:1], order[:0:-1]])
    pos = np.empty(2 * S, dtype=np.int64)
    pos[order] = np.arange(2 * S)
    if np.all(np.abs(pos[2 * idx] - pos[2 * idx + 1]) == 1) and order[1] == 1:
        first = np.minimum(pos[2 * idx], pos[2 * idx + 1])
        if np.all(first % 2 == 0):
            return order
    left = np.ones(S, dtype=bool)
    left[0] = False
    out = [0, 1]
    for _ in range(S - 1):
        cand = np.flatnonzero(np.repeat(left, 2))
        e = int(cand[np.argmin(D[out[-1], cand])])
        out += [e, e ^ 1]
        left[e // 2] = False
    return np.array(out, dtype=np.int64)


__all__ = ["FreePaths", "clear_space", "disc_array", "distance_matrix", "free_paths",
           "free_region", "path", "polygonal", "routing_space", "sweep", "sweep_segments",
           "turning_vertices"]
