"""Signed distances to the mission's shapes (discs and polygons with holes), compiled.

One formula for every part that asks how far a position is from the area's edge or an
obstacle (docs/model.md#polygon-penalties): the penalties of :mod:`persistmon.costs`
(mission boundary, obstacles, the thesis' obstacle term), the feasibility checks, and, with
:func:`segment_blocked`, the line of sight of :mod:`persistmon.uncertainty`.

A :class:`Shapes` pack holds shapes of two kinds, side by side:

* a disc ``(x, y, radius)``: signed distance ``|p - c| - radius``;
* a polygon made of rings (an outline and its holes, or any set of closed rings), inside by
  the even-odd rule: signed distance ``+-min_e dist(p, e)`` over its edges ``e``, negative
  inside. The distance to a segment is that to its nearest point ``q`` (an interior point
  or a vertex), and its gradient ``(p - q) / |p - q|``: exact everywhere except where two
  features tie (a measure-zero set); on an edge, the edge's outward normal.

The mission area is one polygon shape (the boundary and its holes) whose clearance is the
negated signed distance (positive inside the area); an obstacle's clearance is its signed
distance (positive outside).
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import NamedTuple

import numpy as np
from numba import njit

#: the bounding discs are widened by this (relative) so that culling by them never skips a
#: polygon whose edge is nearer than the disc says (rounding)
BOUND_SLACK = 1e-9


#: this file's digest: kernels elsewhere that inline these are salted with it
DIGEST = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()


def models_and_shapes_digest() -> str:
    """The digest of sensing.py's and this file's digests together."""
    from .sensing import _DIGEST

    return hashlib.sha256((_DIGEST + DIGEST).encode()).hexdigest()


def cache_with_models_and_shapes(*dispatchers) -> None:
    """Salt the cache of kernels that inline both :func:`persistmon.sensing.miss_slope` and
    this file's kernels (line of sight) with :func:`models_and_shapes_digest` (numba checks
    only the stamp of the kernel's own file)."""
    from .sensing import salt_cache

    salt_cache(dispatchers, models_and_shapes_digest())


class Shapes(NamedTuple):
    """Discs and polygons packed for the kernels.

    Shape ``s`` is a disc if ``first[s] == first[s + 1]`` (``discs[s]`` is it), else a
    polygon made of the rings ``first[s] .. first[s + 1] - 1``, ring ``r`` the vertices
    ``verts[rings[r]:rings[r + 1]]`` (closed implicitly); ``discs[s]`` is then a disc that
    holds the polygon (culling)."""

    discs: np.ndarray  # (S, 3) float64
    first: np.ndarray  # (S + 1,) int64: the shapes' first ring
    rings: np.ndarray  # (R + 1,) int64: the rings' first vertex
    verts: np.ndarray  # (V, 2) float64

    @property
    def count(self) -> int:
        return int(self.discs.shape[0])


def pack(shapes) -> Shapes:
    """A :class:`Shapes` from a sequence of ``("disc", (x, y, r))`` or ``("polygon",
    [ring, ...])`` items, each ring a sequence of ``(x, y)``."""
    discs, first, rings, verts = [], [0], [0], []
    for kind, data in shapes:
        if kind == "disc":
            discs.append([float(v) for v in data])
        else:
            pts = np.concatenate([np.asarray(r, dtype=float).reshape(-1, 2) for r in data])
            lo, hi = pts.min(axis=0), pts.max(axis=0)
            centre = 0.5 * (lo + hi)
            radius = float(np.max(np.hypot(*(pts - centre).T)))
            discs.append([centre[0], centre[1], radius * (1 + BOUND_SLACK) + BOUND_SLACK *
                          float(np.max(np.abs(pts)))])
            for ring in data:
                ring = _open(np.asarray(ring, dtype=float).reshape(-1, 2))
                verts.extend(ring.tolist())
                rings.append(len(verts))
        first.append(len(rings) - 1)
    return Shapes(np.array(discs, dtype=float).reshape(-1, 3),
                  np.array(first, dtype=np.int64), np.array(rings, dtype=np.int64),
                  np.array(verts, dtype=float).reshape(-1, 2))


def _open(ring: np.ndarray) -> np.ndarray:
    """A ring without its closing vertex (if it repeats the first)."""
    if len(ring) > 1 and np.array_equal(ring[0], ring[-1]):
        return ring[:-1]
    return ring


def from_discs(discs) -> Shapes:
    """Disc rows ``(O, 3)`` ``(x, y, radius)`` as a :class:`Shapes`."""
    rows = np.asarray(discs, dtype=float).reshape(-1, 3)
    return pack([("disc", row) for row in rows])


def obstacle_shapes(obstacles) -> Shapes:
    """The :class:`~persistmon.scenario.Obstacle` s (discs and polygons) as a pack, in order."""
    return pack([("polygon", [o.polygon]) if getattr(o, "polygon", None) is not None
                 else ("disc", (o.x, o.y, o.radius)) for o in obstacles])


def area_shapes(mission) -> Shapes | None:
    """The mission's area (its boundary and holes) as a one-shape pack, or None for the
    rectangle ``[0, width] x [0, height]`` (kept by its own penalty)."""
    if getattr(mission, "boundary", None) is None:
        return None
    return pack([("polygon", [mission.boundary, *mission.holes])])


def as_shapes(obstacles) -> Shapes | None:
    """``obstacles`` as a pack: a :class:`Shapes` as it is, disc rows ``(O, 3)`` converted;
    None (or nothing) stays None."""
    if obstacles is None:
        return None
    if isinstance(obstacles, Shapes):
        return obstacles
    if np.size(obstacles) == 0:
        return EMPTY
    return from_discs(obstacles)


#: no shapes at all
EMPTY = pack([])


# -- the kernels -------------------------------------------------------------------------------

@njit(cache=True, nogil=True, inline="always")
def _crosses(px, py, ax, ay, bx, by):
    """Whether the edge ``a b`` crosses the ray from ``p`` to the right (even-odd rule)."""
    return ((ay > py) != (by > py)) and px < ax + (py - ay) * (bx - ax) / (by - ay)


@njit(cache=True, nogil=True)
def _inside(px, py, s, sh):
    """Whether ``(px, py)`` is inside polygon shape ``s`` of ``sh`` (even-odd rule)."""
    inside = False
    for r in range(sh.first[s], sh.first[s + 1]):
        j = sh.rings[r + 1] - 1
        for i in range(sh.rings[r], sh.rings[r + 1]):
            if _crosses(px, py, sh.verts[j, 0], sh.verts[j, 1], sh.verts[i, 0], sh.verts[i, 1]):
                inside = not inside
            j = i
    return inside


#: a position nearer a polygon's outline than this (times its distance from the origin plus
#: one) is on it, to rounding: its gradient is then the nearest edge's outward normal
#: (:func:`_outward_normal`), not the direction of the rounding error
ON_EDGE = 1e-9
#: how far off an edge's midpoint (relative to its length) its outward side is looked for
SIDE_PROBE = 1e-6


@njit(cache=True, nogil=True)
def _outward_normal(px, py, s, sh):
    """The outward normal of the edge of polygon shape ``s`` nearest ``(px, py)`` (the first
    of those that tie): the side of it whose point just off its midpoint is outside."""
    verts = sh.verts
    best = np.inf
    nx = ny = 0.0
    for r in range(sh.first[s], sh.first[s + 1]):
        j = sh.rings[r + 1] - 1
        for i in range(sh.rings[r], sh.rings[r + 1]):
            ax = verts[j, 0]
            ay = verts[j, 1]
            ex = verts[i, 0] - ax
            ey = verts[i, 1] - ay
            j = i
            ee = ex * ex + ey * ey
            if ee == 0.0:
                continue
            t = min(1.0, max(0.0, ((px - ax) * ex + (py - ay) * ey) / ee))
            d2 = (px - ax - t * ex) ** 2 + (py - ay - t * ey) ** 2
            if d2 < best:
                best = d2
                el = np.sqrt(ee)
                nx = ey / el
                ny = -ex / el
                h = SIDE_PROBE * el
                if _inside(ax + 0.5 * ex + h * nx, ay + 0.5 * ey + h * ny, s, sh):
                    nx = -nx
                    ny = -ny
    return nx, ny


@njit(cache=True, nogil=True)
def shape_distance(px, py, s, sh):
    """Signed distance from ``(px, py)`` to shape ``s`` of the pack ``sh`` (negative inside),
    and its gradient ``(gx, gy)`` (docs/model.md#polygon-penalties); on a polygon's outline
    (to rounding) the nearest edge's outward normal: on an edge the gradient (the signed
    distance is differentiable there), on a vertex one of its one-sided derivatives."""
    lo = sh.first[s]
    hi = sh.first[s + 1]
    if lo == hi:  # a disc
        dx = px - sh.discs[s, 0]
        dy = py - sh.discs[s, 1]
        d = np.sqrt(dx * dx + dy * dy)
        if d > 0.0:
            return d - sh.discs[s, 2], dx / d, dy / d
        return -sh.discs[s, 2], 0.0, 0.0
    verts = sh.verts
    best = np.inf
    qx = px
    qy = py
    inside = False
    for r in range(lo, hi):
        a = sh.rings[r]
        b = sh.rings[r + 1]
        j = b - 1
        for i in range(a, b):
            ax = verts[j, 0]
            ay = verts[j, 1]
            bx = verts[i, 0]
            by = verts[i, 1]
            j = i
            if _crosses(px, py, ax, ay, bx, by):
                inside = not inside
            ex = bx - ax
            ey = by - ay
            ee = ex * ex + ey * ey
            t = ((px - ax) * ex + (py - ay) * ey) / ee if ee > 0.0 else 0.0
            t = min(1.0, max(0.0, t))
            cx = ax + t * ex
            cy = ay + t * ey
            d2 = (px - cx) * (px - cx) + (py - cy) * (py - cy)
            if d2 < best:
                best = d2
                qx = cx
                qy = cy
    d = np.sqrt(best)
    if d <= ON_EDGE * (abs(px) + abs(py) + 1.0):
        gx, gy = _outward_normal(px, py, s, sh)
        return (-d if inside else d), gx, gy
    gx = (px - qx) / d
    gy = (py - qy) / d
    if inside:
        return -d, -gx, -gy
    return d, gx, gy


@njit(cache=True, nogil=True)
def depth_penalty(pos, sh, margin, sign, grad, want):
    """``sum_{n,k,s} max(0, margin - c_s(s_{n,k}))^2`` with the clearance ``c = sign * sd``
    (sign +1: obstacles, positive outside; -1: the area, positive inside); with ``want``,
    adds its derivative in the positions to ``grad`` ``(N, K+1, 2)``."""
    n_agents, n_points, _ = pos.shape
    value = 0.0
    for s in range(sh.discs.shape[0]):
        for n in range(n_agents):
            for k in range(n_points):
                px = pos[n, k, 0]
                py = pos[n, k, 1]
                if sign > 0.0:  # outside the bounding disc by margin: no depth
                    dx = px - sh.discs[s, 0]
                    dy = py - sh.discs[s, 1]
                    reach = sh.discs[s, 2] + margin
                    if dx * dx + dy * dy >= reach * reach:
                        continue
                sd, gx, gy = shape_distance(px, py, s, sh)
                depth = margin - sign * sd
                if depth > 0.0:
                    value += depth * depth
                    if want:
                        grad[n, k, 0] -= 2.0 * depth * sign * gx
                        grad[n, k, 1] -= 2.0 * depth * sign * gy
    return value


@njit(cache=True, nogil=True)
def closest_clearance(pos, sh, sign):
    """For every shape: the smallest clearance ``sign * sd`` over agents and steps, and where
    it is reached ``(n, k)`` (the first such step)."""
    n_agents, n_points, _ = pos.shape
    S = sh.discs.shape[0]
    best = np.full(S, np.inf)
    arg_n = np.zeros(S, dtype=np.int64)
    arg_k = np.zeros(S, dtype=np.int64)
    for s in range(S):
        for n in range(n_agents):
            for k in range(n_points):
                px = pos[n, k, 0]
                py = pos[n, k, 1]
                if sign > 0.0:  # the clearance is at least the distance to the bounding disc
                    dx = px - sh.discs[s, 0]
                    dy = py - sh.discs[s, 1]
                    if np.sqrt(dx * dx + dy * dy) - sh.discs[s, 2] >= best[s]:
                        continue
                c = sign * shape_distance(px, py, s, sh)[0]
                if c < best[s]:
                    best[s] = c
                    arg_n[s] = n
                    arg_k[s] = k
    return best, arg_n, arg_k


@njit(cache=True, nogil=True)
def clearances(points, sh, sign):
    """The clearance ``sign * sd`` of every point ``(P, 2)`` from every shape: ``(P, S)``."""
    P = points.shape[0]
    out = np.empty((P, sh.discs.shape[0]))
    for i in range(P):
        for s in range(sh.discs.shape[0]):
            out[i, s] = sign * shape_distance(points[i, 0], points[i, 1], s, sh)[0]
    return out


@njit(cache=True, nogil=True, inline="always")
def _orient(ax, ay, bx, by, cx, cy):
    return (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)


@njit(cache=True, nogil=True, inline="always")
def _on(ax, ay, bx, by, cx, cy):
    """Whether ``c``, collinear with ``a b``, lies on the segment ``a b``."""
    return (min(ax, bx) <= cx <= max(ax, bx)) and (min(ay, by) <= cy <= max(ay, by))


@njit(cache=True, nogil=True)
def segments_meet(ax, ay, bx, by, cx, cy, dx, dy):
    """Whether the closed segments ``a b`` and ``c d`` have a point in common."""
    d1 = _orient(cx, cy, dx, dy, ax, ay)
    d2 = _orient(cx, cy, dx, dy, bx, by)
    d3 = _orient(ax, ay, bx, by, cx, cy)
    d4 = _orient(ax, ay, bx, by, dx, dy)
    if ((d1 > 0.0 and d2 < 0.0) or (d1 < 0.0 and d2 > 0.0)) and \
            ((d3 > 0.0 and d4 < 0.0) or (d3 < 0.0 and d4 > 0.0)):
        return True
    if d1 == 0.0 and _on(cx, cy, dx, dy, ax, ay):
        return True
    if d2 == 0.0 and _on(cx, cy, dx, dy, bx, by):
        return True
    if d3 == 0.0 and _on(ax, ay, bx, by, cx, cy):
        return True
    if d4 == 0.0 and _on(ax, ay, bx, by, dx, dy):
        return True
    return False


@njit(cache=True, nogil=True)
def segment_blocked(ax, ay, tx, ty, sh):
    """Whether the segment from ``(ax, ay)`` to ``(tx, ty)`` meets any shape of ``sh``: a
    disc it passes through (nearer its centre than the radius), a polygon whose edge it
    meets or that holds it (shapely's ``LineString.intersects``, up to touching)."""
    ux = tx - ax
    uy = ty - ay
    uu = ux * ux + uy * uy
    for s in range(sh.discs.shape[0]):
        cx = sh.discs[s, 0] - ax
        cy = sh.discs[s, 1] - ay
        t = (cx * ux + cy * uy) / uu if uu > 0.0 else 0.0
        t = min(1.0, max(0.0, t))
        ex = t * ux - cx
        ey = t * uy - cy
        if ex * ex + ey * ey >= sh.discs[s, 2] * sh.discs[s, 2]:
            continue  # misses the (bounding) disc
        lo = sh.first[s]
        hi = sh.first[s + 1]
        if lo == hi:
            return True
        inside = False
        for r in range(lo, hi):
            a = sh.rings[r]
            b = sh.rings[r + 1]
            j = b - 1
            for i in range(a, b):
                px = sh.verts[j, 0]
                py = sh.verts[j, 1]
                qx = sh.verts[i, 0]
                qy = sh.verts[i, 1]
                j = i
                if segments_meet(ax, ay, tx, ty, px, py, qx, qy):
                    return True
                if _crosses(ax, ay, px, py, qx, qy):
                    inside = not inside
        if inside:  # no edge met: the whole segment is on the agent's side
            return True
    return False


@njit(cache=True, nogil=True)
def sight_mask(positions, points, stride, sh):
    """``blocked[n, k, m]``: whether the segment from agent n at step k to point m (row
    ``k * stride`` of ``points`` ``(S, M, 2)``) meets a shape of ``sh``."""
    N, K, _ = positions.shape
    M = points.shape[1]
    out = np.zeros((N, K, M), dtype=np.bool_)
    for n in range(N):
        for k in range(K):
            for m in range(M):
                out[n, k, m] = segment_blocked(positions[n, k, 0], positions[n, k, 1],
                                               points[k * stride, m, 0],
                                               points[k * stride, m, 1], sh)
    return out
