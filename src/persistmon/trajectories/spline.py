"""Closed periodic cubic splines through K control points.

Beyond the thesis: a low-order Fourier curve cannot express a route through many scattered
targets; an interpolating spline can, and it can be started from a tour (its control points
on the tour). The curve is linear in the control points: ``c(rho) = sum_i w_i(rho) P_i``
with the cardinal weights of the periodic spline on the uniform knots ``rho_i = i / K``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from scipy.linalg import solve_circulant

from ..tours import (
    POLYGON_SIDES,
    closed_cumulative,
    closed_polyline_resample,
    points_at_arc,
    polyline_fraction,
    segment_gaps,
)
from .base import MARGIN, Array, TrajectoryFamily, check_known, require_int


class SplineFamily(TrajectoryFamily):
    """Parameters ``x_0, y_0, x_1, y_1, ...``: the K control points, in flight order."""

    kind = "spline"
    period = 1.0

    def __init__(self, control_points: int = 8):
        if control_points < 3:
            raise ValueError(f"control_points must be an integer >= 3 (got {control_points!r})")
        self.K = K = int(control_points)
        self.names = tuple(f"{axis}_{i}" for i in range(K) for axis in "xy")
        self.panels_per_unit = 16 * K  # 16 panels per knot interval, aligned with the knots
        h = 1.0 / K
        # second derivatives at the knots, M = C @ P: M_{i-1} + 4 M_i + M_{i+1} = 6/h^2 (D2 P)_i
        col_a = np.zeros(K)
        col_a[0], col_a[1], col_a[-1] = 4.0, 1.0, 1.0
        d2 = np.zeros((K, K))
        for i in range(K):
            d2[i, (i - 1) % K] += 1.0
            d2[i, i] -= 2.0
            d2[i, (i + 1) % K] += 1.0
        self._C = solve_circulant(col_a, 6.0 / h**2 * d2)

    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        return ("control_points",)

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> SplineFamily:
        check_known(options, cls.option_names(), cls.kind)
        return cls(control_points=require_int(options, "control_points", 8, 3))

    def weights(self, rho: Array, d: int = 0) -> Array:
        """Cardinal weights ``w_i`` of the ``d``-th ``rho``-derivative, shape ``(len(rho), K)``."""
        K, h = self.K, 1.0 / self.K
        rho = np.atleast_1d(np.asarray(rho, dtype=float))
        s = rho * K
        seg = np.floor(s)
        t = s - seg
        j = seg.astype(np.int64) % K
        j1 = (j + 1) % K
        u = 1.0 - t
        if d == 0:
            cj, cj1 = u, t
            mj, mj1 = h * h / 6 * (u**3 - u), h * h / 6 * (t**3 - t)
        elif d == 1:
            cj, cj1 = -np.ones_like(t) / h, np.ones_like(t) / h
            mj, mj1 = -h / 6 * (3 * u**2 - 1), h / 6 * (3 * t**2 - 1)
        elif d == 2:
            cj, cj1 = np.zeros_like(t), np.zeros_like(t)
            mj, mj1 = u, t
        else:
            raise ValueError("d must be 0, 1 or 2")
        w = mj[:, None] * self._C[j] + mj1[:, None] * self._C[j1]
        rows = np.arange(len(rho))
        w[rows, j] += cj
        w[rows, j1] += cj1
        return w

    def curve(self, z: Array, rho: Array, d: int = 0) -> Array:
        pts = np.asarray(z, dtype=float).reshape(self.K, 2)
        out = self.weights(rho, d) @ pts
        return out.reshape(np.shape(rho) + (2,))

    def jacobian(self, z: Array, rho: Array, d: int = 0) -> Array:
        if d not in (0, 1):
            raise ValueError("d must be 0 or 1")
        w = self.weights(rho, d)
        jac = np.zeros((w.shape[0], 2, 2 * self.K))
        jac[:, 0, 0::2] = w
        jac[:, 1, 1::2] = w
        return jac.reshape(np.shape(rho) + (2, 2 * self.K))

    def vjp(self, z: Array, rho: Array, cotangent: Array, d: int = 0,
            aux: Array | None = None) -> Array:
        if d not in (0, 1):
            raise ValueError("d must be 0 or 1")
        rho = np.asarray(rho, dtype=float).ravel()
        cot = np.asarray(cotangent, dtype=float).reshape(-1, 2)
        out = np.zeros((self.K, 2))
        for s in range(0, rho.size, 16384):
            out += self.weights(rho[s : s + 16384], d).T @ cot[s : s + 16384]
        return out.ravel()

    def bounds(self, width: float, height: float) -> tuple[Array, Array]:
        lo = np.zeros(2 * self.K)
        hi = np.tile([width, height], self.K)
        return lo, hi

    def default(self, width: float, height: float, rng: np.random.Generator) -> Array:
        """Control points on a random ellipse well inside the mission (the spline overshoots
        its control points a little, so they keep a margin)."""
        cx = rng.uniform(0.4, 0.6) * width
        cy = rng.uniform(0.4, 0.6) * height
        rx = rng.uniform(0.4, 0.7) * min(cx, width - cx)
        ry = rng.uniform(0.4, 0.7) * min(cy, height - cy)
        th0 = rng.uniform(0, 2 * np.pi)  # drawn first: keeps the seeded starts as they were
        th = th0 + rng.choice([-1.0, 1.0]) * 2 * np.pi * np.arange(self.K) / self.K
        pts = np.column_stack([cx + rx * np.cos(th), cy + ry * np.sin(th)])
        return pts.ravel()

    # -- fits and transforms ------------------------------------------------------------
    def fit_polyline(self, waypoints: Array, width: float, height: float, offset: float = 0.0,
                     *, hit_targets: bool = False, obstacles: Array | None = None,
                     clearance: float = 0.0) -> Array:
        """Control points on the polyline (:func:`_spline_points`; every vertex one of them
        when there are at most K), kept inside; with ``obstacles`` the control points next to
        where the spline still swings nearer one than its radius plus half of ``clearance``
        are then pushed outwards (:func:`_push_out_spline`), and the curve kept inside again.
        """
        verts = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        obs = (np.zeros((0, 3)) if obstacles is None
               else np.asarray(obstacles, dtype=float).reshape(-1, 3))
        z = _spline_points(verts, self.K, offset, hit_targets, obs, clearance).ravel()
        z = self.keep_inside(z, width, height)
        if len(obs):
            margin = MARGIN * max(width, height)
            lo_box = np.array([margin, margin])
            hi_box = np.array([width - margin, height - margin])
            z = _push_out_spline(self, z, obs, 0.5 * clearance, lo_box, hi_box)
            z = self.keep_inside(z, width, height)
        return z

    def hit_targets_changes_fit(self, waypoints: Array) -> bool:
        return len(waypoints) > self.K

    def vertex_capacity(self) -> int | None:
        return self.K

    def keep_inside(self, z: Array, width: float, height: float) -> Array:
        """First push in the control points next to where the spline overshoots
        (:func:`_push_in_spline`, a local fix that keeps the other targets on the curve),
        then the generic shrink and shift of what still sticks out."""
        margin = MARGIN * max(width, height)
        lo = np.array([margin, margin])
        hi = np.array([width - margin, height - margin])
        return super().keep_inside(_push_in_spline(self, z, lo, hi), width, height)

    def transformed(self, z: Array, scale: Array, centre: Array, shift: Array) -> Array:
        """Exact: the curve is linear in its control points."""
        pts = np.array(z, dtype=float).reshape(-1, 2)
        return (centre + scale * (pts - centre) + shift).ravel()

    def shifted(self, z: Array, rho0: float) -> Array:
        """The control points resampled on the curve at ``rho0 + i / K`` (the same curve when
        ``rho0 K`` is an integer, close to it otherwise)."""
        rho = rho0 + np.arange(self.K) / self.K
        return self.curve(z, rho, 0).ravel()


# -- fitting control points to a polyline (the tour starts) --------------------------------

def _spline_points(verts: Array, K: int, offset: float, salient: bool = False,
                   obstacles: Array | None = None, clearance: float = 0.0) -> Array:
    """K control points on the closed polyline, the first at fraction ``offset``.

    With at most K vertices every vertex is a control point (the spline interpolates them, so
    it passes through every target). With more, K points equally spaced by arc length, or
    (``salient``) the polyline's K - 1 most salient vertices and the starting point. With
    ``obstacles``, the vertices the polyline needs to keep clear of them (:func:`_needed`)
    come first: the other points are spread by arc length between them, or (``salient``)
    the most salient other vertices are added to them.
    """
    if closed_cumulative(verts)[-1] <= 0.0:
        return closed_polyline_resample(verts, K, offset)
    if len(verts) <= K:
        return _through_vertices(verts, K, offset)
    need = None
    if obstacles is not None and len(obstacles):
        need = _needed(verts, obstacles, clearance)
        if not need.any():
            need = None
    if not salient:
        if need is None:
            return closed_polyline_resample(verts, K, offset)
        if need.sum() <= K - 1:
            return _arc_spread(verts, need, K, offset)
    simple = _simplify(verts, K - 1, need)
    start = closed_polyline_resample(verts, 1, offset)[0]
    return _through_vertices(simple, K, polyline_fraction(simple, start))


def _salience(pts: Array) -> Array:
    """Distance of each vertex of the closed polyline to the segment joining its neighbours."""
    a, b = np.roll(pts, 1, axis=0), np.roll(pts, -1, axis=0)
    ab = b - a
    t = np.clip(np.einsum("ij,ij->i", pts - a, ab)
                / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0.0, 1.0)
    return np.hypot(*(a + t[:, None] * ab - pts).T)


def _simplify(verts: Array, keep: int, protect: Array | None = None) -> Array:
    """The closed polyline with only ``keep`` vertices: drop, one at a time, the vertex
    nearest the segment joining its neighbours (the least salient one); the ``protect`` ed
    vertices (a mask) only when no other is left."""
    idx = list(range(len(verts)))
    big = 0.0
    if protect is not None:
        big = 1e6 * float(np.ptp(verts, axis=0).max() + 1.0)
    while len(idx) > max(keep, 2):
        dist = _salience(verts[idx])
        if protect is not None:
            dist = dist + big * protect[idx]
        del idx[int(np.argmin(dist))]
    return verts[idx]


def _shortcut_free(pts: Array, obstacles: Array, clearance: float) -> Array:
    """Whether dropping each vertex of the closed polyline keeps the shortcut between its
    neighbours at least ``radius + clearance / 2`` from every obstacle centre."""
    a, b = np.roll(pts, 1, axis=0), np.roll(pts, -1, axis=0)
    gaps = segment_gaps(a, b, obstacles[:, :2])
    return np.all(gaps >= obstacles[None, :, 2] + 0.5 * clearance, axis=1)


def _needed(verts: Array, obstacles: Array, clearance: float) -> Array:
    """Mask of the detour vertices the closed polyline needs to keep clear of the obstacles.

    Detour vertices: those on the polygons :func:`~persistmon.tours.obstacle_distances` puts
    about the obstacles inflated by ``clearance`` (no farther from a centre than their
    vertices). Drop, one at a time, the least salient detour vertex whose shortcut keeps
    ``radius + clearance / 2`` from every obstacle (:func:`_shortcut_free`); the detour
    vertices left are needed.
    """
    centres = obstacles[:, :2]
    reach = (obstacles[:, 2] + clearance) / np.cos(np.pi / POLYGON_SIDES)
    tol = 1e-6 * float(np.abs(verts).max() + reach.max())
    gap = np.hypot(*(verts[:, None, :] - centres[None]).transpose(2, 0, 1))
    detour = np.any(gap <= reach[None, :] + tol, axis=1)
    idx = np.arange(len(verts))
    while len(idx) > 3:
        pts = verts[idx]
        droppable = detour[idx] & _shortcut_free(pts, obstacles, clearance)
        if not droppable.any():
            break
        idx = np.delete(idx, int(np.argmin(np.where(droppable, _salience(pts), np.inf))))
    mask = np.zeros(len(verts), dtype=bool)
    mask[idx[detour[idx]]] = True
    return mask


def _arc_spread(verts: Array, fixed: Array, K: int, offset: float) -> Array:
    """K points on the closed polyline: the ``fixed`` vertices (a mask, fewer than K), the
    point at fraction ``offset`` (first), and the rest spread by arc length between them
    (each spare to the gap whose pieces are longest so far, equally spaced in each gap)."""
    cum = closed_cumulative(verts)
    total = cum[-1]
    s0 = (offset % 1.0) * total
    rel = np.sort((cum[:-1][fixed] - s0) % total)
    rel = rel[(rel > 1e-9 * total) & (rel < total * (1 - 1e-9))]
    rel = np.concatenate([[0.0], rel])
    gaps = np.diff(np.concatenate([rel, [total]]))
    spare = np.zeros(len(rel), dtype=np.int64)
    for _ in range(K - len(rel)):
        spare[int(np.argmax(gaps / (spare + 1)))] += 1
    s = np.concatenate([r + gaps[i] * np.arange(spare[i] + 1) / (spare[i] + 1)
                        for i, r in enumerate(rel)])
    return points_at_arc(verts, cum, (s0 + s) % total)


def _through_vertices(verts: Array, K: int, offset: float) -> Array:
    """K control points: every vertex (at most K of them), the point at fraction ``offset``
    if one is spare, the rest on the longest edges (each spare to the edge whose pieces are
    longest so far); rotated so the one at (or nearest) ``offset`` comes first."""
    V = len(verts)
    cum = closed_cumulative(verts)
    total = cum[-1]
    s0 = (offset % 1.0) * total
    # the starting point: an existing vertex, or a new one when a control point is spare
    near = int(np.argmin(np.abs((cum[:V] - s0 + total / 2) % total - total / 2)))
    on_vertex = abs((cum[near] - s0 + total / 2) % total - total / 2) <= 1e-9 * total
    if not on_vertex and V < K:
        e = int(np.clip(np.searchsorted(cum, s0, side="right") - 1, 0, V - 1))
        t = (s0 - cum[e]) / (cum[e + 1] - cum[e])
        point = verts[e] + t * (verts[(e + 1) % V] - verts[e])
        verts = np.insert(verts, e + 1, point, axis=0)
        start = e + 1
    else:
        start = near
    Va = len(verts)
    lengths = np.diff(closed_cumulative(verts))
    spare = np.zeros(Va, dtype=np.int64)
    for _ in range(K - Va):
        spare[int(np.argmax(lengths / (spare + 1)))] += 1
    out = []
    first = 0
    for i in range(Va):
        if i == start:
            first = len(out)
        a, b = verts[i], verts[(i + 1) % Va]
        out.append(a)
        for j in range(1, spare[i] + 1):
            out.append(a + j / (spare[i] + 1) * (b - a))
    return np.roll(np.array(out), -first, axis=0)


def _push_in_spline(family: SplineFamily, z: Array, lo: Array, hi: Array,
                    rounds: int = 60) -> Array:
    """Move the two control points around each knot interval where the spline leaves the box
    ``[lo, hi]`` by the amount it sticks out there (and back into the box), a few rounds."""
    K = family.K
    per = 32
    rho = (np.arange(K * per) + 0.5) / (K * per)
    pts = np.clip(np.array(z, dtype=float).reshape(K, 2), lo, hi)
    for _ in range(rounds):
        c = family.curve(pts.ravel(), rho, 0).reshape(K, per, 2)
        under = np.maximum(lo - c.min(axis=1), 0.0)  # (K, 2) per knot interval
        over = np.maximum(c.max(axis=1) - hi, 0.0)
        if not (under.any() or over.any()):
            break
        push = under - over  # interval j lies between control points j and j + 1
        move = np.zeros_like(pts)
        for side in (push, np.roll(push, 1, axis=0)):
            move = np.where(np.abs(side) > np.abs(move), side, move)
        pts = np.clip(pts + 1.5 * move, lo, hi)
    return pts.ravel()


def _push_out_spline(family: SplineFamily, z: Array, obstacles: Array, margin: float,
                     lo: Array, hi: Array, rounds: int = 60) -> Array:
    """Move the two control points around each knot interval where the spline comes nearer
    an obstacle than its radius plus ``margin`` outwards (away from the centre, by how far it
    is in), a few rounds, keeping them in the box ``[lo, hi]``; the spline's version of
    following the detours where its uniform knots make it swing into an obstacle."""
    K = family.K
    per = 32
    rho = (np.arange(K * per) + 0.5) / (K * per)
    pts = np.array(z, dtype=float).reshape(K, 2)
    reach = obstacles[:, 2] + margin
    for _ in range(rounds):
        c = family.curve(pts.ravel(), rho, 0)  # (K per, 2)
        rel = c[:, None, :] - obstacles[None, :, :2]  # (K per, O, 2)
        dist = np.hypot(rel[..., 0], rel[..., 1])
        depth = reach[None, :] - dist
        if not (depth > 0).any():
            break
        worst = np.argmax(depth, axis=1)  # per sample, its deepest obstacle
        rows = np.arange(len(c))
        d = depth[rows, worst]
        away = rel[rows, worst] / np.maximum(dist[rows, worst], 1e-12)[:, None]
        d = d.reshape(K, per)
        at = np.argmax(d, axis=1)  # the deepest sample of each knot interval
        push = np.where((d[np.arange(K), at] > 0)[:, None],
                        d[np.arange(K), at][:, None] * away.reshape(K, per, 2)[np.arange(K), at],
                        0.0)
        move = np.zeros_like(pts)  # interval j lies between control points j and j + 1
        for side in (push, np.roll(push, 1, axis=0)):
            bigger = np.hypot(*side.T) > np.hypot(*move.T)
            move = np.where(bigger[:, None], side, move)
        pts = np.clip(pts + 1.5 * move, lo, hi)
    return pts.ravel()
