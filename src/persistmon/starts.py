"""Tour-shaped starting points: starts that do not depend on luck (the thesis' second open
problem, section 3.6 / chapter 4).

Split the targets among the agents, build a short tour for each, and fit each agent's
trajectory family to its tour: for the spline its control points on the tour (every target
one of them when there are enough), for Fourier a least-squares fit of the harmonics, for the
ellipse the first harmonic's ellipse, for Lissajous its box and best phases. Fourier agents
are also fitted to the targets they serve, for a model of the cost rather than for the
tour's shape (:func:`fit_fourier_to_targets`). These go besides the seeded random starts of
:meth:`Problem.initial`.

With obstacles the tours are the shortest by the obstacle-aware distances and are flown along
their detours around the obstacles (:func:`~persistmon.tours.obstacle_distances`), and of the
fits those whose flown positions keep out of every obstacle are preferred.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import minimize

from .errors import DegenerateTrajectoryError
from .sensing import LINEAR, SensingModel
from .tours import (
    POLYGON_SIDES,
    ObstaclePaths,
    assign_groups,
    closed_cumulative,
    closed_polyline_resample,
    group_loop,
    obstacle_array,
    obstacle_gap,
    partition_candidates,
    points_at_arc,
    problem_paths,
    segment_gaps,
)
from .trajectories import EllipseFamily, FourierFamily, LissajousFamily, SplineFamily
from .trajectories.base import Array, TrajectoryFamily
from .trajectories.pinned import PinnedStart

if TYPE_CHECKING:
    from .problem import Problem

TWO_PI = 2.0 * np.pi
#: the curve keeps this fraction of the mission's larger side from its edges
MARGIN = 1e-3
#: samples of the closed polyline for the least-squares fits
FIT_SAMPLES = 256
#: Fourier fits: weight of the vertices (targets) against the whole polyline's
VERTEX_WEIGHT = 10.0
#: candidate partitions whose fitted starts :func:`tour_starts` evaluates
PARTITION_TRIALS = 4
#: Fourier fits to the targets (:func:`fit_fourier_to_targets`): rounds of parameter
#: correction, weight of the vertices against the polyline's, and the smoothing weight (of
#: the mean squared rho-derivative against the squared misfits; scale-free)
CORRECTION_ROUNDS = 50
CORRECTION_VERTEX_WEIGHT = 10.0
CORRECTION_SMOOTHING = 1e-3
#: samples of the curve and descent iterations of the steady-state patrol cost
PATROL_SAMPLES = 512
PATROL_ITERATIONS = 200


def fit_family(family: TrajectoryFamily, waypoints: Array, width: float, height: float,
               offset: float = 0.0, speed_hint: float | None = None,
               hit_targets: bool = False, obstacles: object = None,
               clearance: float = 0.0) -> Array:
    """Internal parameters ``z`` of a curve of ``family`` that follows a closed polyline.

    The curve starts (``rho = 0``) at fraction ``offset`` of the polyline's arc length and is
    flown in the polyline's direction. It is kept inside ``[0, width] x [0, height]``: if it
    leaves the mission, its deviations from its centroid are shrunk until it fits, then it is
    shifted in; ``z`` is finally clipped to ``family.bounds``.

    Args:
        family: the agent's trajectory family (spline, Fourier, ellipse or Lissajous).
        waypoints: ``(V, 2)`` vertices of the closed polyline, in flight order.
        offset: where on the polyline the curve starts, a fraction of its length.
        speed_hint: accepted for a uniform signature; the fits do not depend on the speed.
        hit_targets: favour passing through the vertices (the targets) over following the
            polyline between them: a spline with more vertices than control points puts them
            on the most salient vertices instead of equally spaced by arc length; Fourier and
            ellipse fits weigh the vertices :data:`VERTEX_WEIGHT` against the whole polyline.
        obstacles: discs ``(O, 3)`` (or :class:`~persistmon.scenario.Obstacle` s) the
            polyline goes around (e.g. :func:`~persistmon.tours.expand_tour`'s detours).
            A spline with more vertices than control points then keeps the detour vertices
            it needs (those whose shortcut would pass nearer an obstacle than its radius
            plus half of ``clearance``), then (``hit_targets``) the most salient others, or
            control points spread by arc length between them; finally the control points
            next to where the spline still swings nearer than that are pushed outwards.
        clearance: the clearance the detours keep (:func:`~persistmon.tours.obstacle_distances`).
    """
    del speed_hint  # the shape, not the timing, is fitted: motion flies at full speed
    verts = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    if isinstance(family, PinnedStart):
        # the curve is translated to begin at the agent's start: begin the tour nearest it
        offset = _fraction_of(verts, family.anchor)
        family = family.base
    obs = obstacle_array(obstacles)
    if isinstance(family, SplineFamily):
        z = _spline_points(verts, family.K, offset, hit_targets, obs, clearance).ravel()
    elif isinstance(family, FourierFamily):
        z = _fit_fourier(verts, family.order, offset, VERTEX_WEIGHT if hit_targets else 0.0)
    elif isinstance(family, EllipseFamily):
        z = _fit_ellipse(verts, offset, VERTEX_WEIGHT if hit_targets else 0.0)
    elif isinstance(family, LissajousFamily):
        z = _fit_lissajous(verts, family.frequencies, offset)
    else:
        raise TypeError(f"no tour fit for the {family.kind!r} trajectory family")
    z = _keep_inside(family, z, width, height)
    if isinstance(family, SplineFamily) and len(obs):
        margin = MARGIN * max(width, height)
        lo_box = np.array([margin, margin])
        hi_box = np.array([width - margin, height - margin])
        z = _push_out_spline(family, z, obs, 0.5 * clearance, lo_box, hi_box)
        z = _keep_inside(family, z, width, height)
    lo, hi = family.bounds(width, height)
    return np.clip(z, lo, hi)


def tour_starts(problem: Problem, seed: int = 0,
                clearance: float | None = None) -> list[tuple[str, Array]]:
    """Labelled tour-shaped starts (internal ``z`` for the whole problem, agents in order).

    * ``"partitioned"``: the targets split into one compact group per agent, each agent's
      family fitted to its own group's shortest tour (a lone target: a circle of half the
      sensing radius about it). Of the first :data:`PARTITION_TRIALS` candidate partitions
      (:func:`~persistmon.tours.partition_candidates`, groups no larger than the smallest
      spline's control-point count where possible; heaviest workload to the fastest agent),
      the one whose fitted start has the lowest J;
    * ``"shared"`` (only with two or more agents): one shortest tour through all targets, agent
      ``n`` starting at fraction ``n / N`` of it, so the agents fly it evenly spaced.

    Each is the lower-J of the plain fit and the ``hit_targets`` fit (:func:`fit_family`),
    and, for Fourier agents, the fit to the targets each agent serves
    (:func:`fit_fourier_to_targets`).

    With obstacles, tours, partitions and workloads use the shortest paths around the
    obstacles inflated by ``clearance`` (``None``: :func:`~persistmon.tours.default_clearance`
    of the sensing radii), the loops follow those detours, and a start whose positions keep
    out of every obstacle beats one that enters an obstacle, whatever their J.
    """
    targets = np.asarray(problem.targets, dtype=float)
    N = len(problem.families)
    W, H = problem.width, problem.height
    radius = np.asarray(problem.radius, dtype=float)
    paths = problem_paths(problem, clearance)
    dist = None if paths is None else paths.distances
    sizes = [getattr(f, "base", f).K for f in problem.families
             if isinstance(getattr(f, "base", f), SplineFamily)]
    candidates = partition_candidates(targets, N, seed=seed, weights=problem.growth,
                                      max_size=min(sizes) if sizes else None, distances=dist)
    # the fits that follow the tour's shape, and (Fourier agents) those fitted to the targets,
    # are kept as separate starts: a lower J at the start does not always descend lower
    kinds = [("", ("plain", "hit"))]
    if any(isinstance(f, FourierFamily) for f in problem.families):
        kinds.append((" (fitted to targets)", ("targets",)))
    best: dict[str, tuple[tuple[bool, float], Array]] = {}
    for groups in candidates[:PARTITION_TRIALS]:
        groups = assign_groups(groups, targets, problem.speed, weights=problem.growth,
                               distances=dist)
        loops = [group_loop(targets, groups[n], 0.5 * radius[n], W, H, paths=paths)
                 for n in range(N)]
        for suffix, modes in kinds:
            trial = _best_fit(problem, loops, [0.0] * N, paths, modes=modes, served=groups,
                              share=1)
            if suffix not in best or trial[0] < best[suffix][0]:
                best[suffix] = trial
    starts = [(f"partitioned{suffix}", best[suffix][1]) for suffix, _ in kinds]
    if N > 1:
        loop = group_loop(targets, np.arange(len(targets)), 0.5 * radius.min(), W, H,
                          paths=paths)
        every = [np.arange(len(targets))] * N
        for suffix, modes in kinds:
            starts.append((f"shared{suffix}",
                           _best_fit(problem, [loop] * N, [n / N for n in range(N)], paths,
                                     modes=modes, served=every, share=N)[1]))
    return starts


def _best_fit(problem: Problem, loops: list[Array], offsets: list[float],
              paths: ObstaclePaths | None = None, modes: tuple[str, ...] = ("plain", "hit"),
              served: list[Array] | None = None, share: int = 1
              ) -> tuple[tuple[bool, float], Array]:
    """``((enters, J), z)`` of the best fit of every agent to its loop, of the ``modes``:
    following the loops (``"plain"``), favouring their vertices (``"hit"``, tried only where
    it changes a fit), or (``"targets"``, tried only with a Fourier agent) Fourier agents
    fitted to the targets they serve (``served``: indices per agent, each shared by
    ``share`` agents; :func:`fit_fourier_to_targets`), the others favouring the vertices.
    Best: the lower J, of those that keep out of the obstacles (``enters`` false) if any do."""
    best: tuple[tuple[bool, float], Array] | None = None
    agents = list(zip(problem.families, loops, offsets, problem.speed, strict=True))
    obs = None if paths is None else paths.obstacles
    clearance = 0.0 if paths is None else paths.clearance
    targets = np.asarray(problem.targets, dtype=float)
    growth = np.broadcast_to(np.asarray(problem.growth, dtype=float), (len(targets),))
    horizon = float(problem.times[-1])
    cache: dict[tuple, tuple[Array, float]] = {}
    for mode in modes:
        if mode == "hit" and not any(_hit_changes(fam, loop) for fam, loop, _, _ in agents):
            continue
        if mode == "targets" and (served is None or not any(
                isinstance(fam, FourierFamily) for fam in problem.families)):
            continue
        parts = []
        for n, (fam, loop, off, v) in enumerate(agents):
            if mode == "targets" and isinstance(fam, FourierFamily):
                assert served is not None
                group = np.asarray(served[n], dtype=np.int64)
                parts.append(fit_fourier_to_targets(
                    fam, loop, problem.width, problem.height, targets[group], growth[group],
                    problem.reduction, float(problem.radius[n]), horizon, float(v), share,
                    offset=off, cache=cache, sensing=problem.sensors[n]))
            else:
                parts.append(fit_family(fam, loop, problem.width, problem.height, offset=off,
                                        speed_hint=v, hit_targets=mode != "plain",
                                        obstacles=obs, clearance=clearance))
        z = np.concatenate(parts)
        try:
            J = problem.cost(z)
            enters = obs is not None and obstacle_gap(problem.positions(z), obs) < 0.0
        except DegenerateTrajectoryError:
            J, enters = np.inf, obs is not None
        key = (bool(enters), float(J))
        if best is None or key < best[0]:
            best = (key, z)
    assert best is not None
    return best


def _hit_changes(family: TrajectoryFamily, loop: Array) -> bool:
    """Whether ``hit_targets`` changes the fit of ``family`` to ``loop``."""
    family = getattr(family, "base", family)  # a PinnedStart fits its wrapped family
    if isinstance(family, SplineFamily):
        return len(loop) > family.K
    return isinstance(family, FourierFamily | EllipseFamily)


# -- the fits -----------------------------------------------------------------------------------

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
    return _through_vertices(simple, K, _fraction_of(simple, start))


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


def _fraction_of(verts: Array, point: Array) -> float:
    """Arc-length fraction of the point of the closed polyline nearest ``point``."""
    a = verts
    ab = np.roll(verts, -1, axis=0) - a
    t = np.clip(np.einsum("ij,ij->i", point - a, ab)
                / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-300), 0.0, 1.0)
    e = int(np.argmin(np.hypot(*(a + t[:, None] * ab - point).T)))
    cum = closed_cumulative(verts)
    return float((cum[e] + t[e] * (cum[e + 1] - cum[e])) / cum[-1])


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


def _harmonics(verts: Array, order: int, offset: float,
               vertex_weight: float = 0.0) -> tuple[Array, Array]:
    """Least-squares ``[c0, s_1..G, c_1..G]`` per axis, shape ``(1 + 2G, 2)``, of the polyline
    against ``u``, its arc-length fraction from ``offset``; the vertices (targets) weigh
    ``vertex_weight`` in all against 1 for the whole polyline."""
    count = max(FIT_SAMPLES, 32 * order)
    u = np.arange(count) / count
    pts = closed_polyline_resample(verts, count, offset)
    weight = np.full(count, 1.0 / count)
    if vertex_weight > 0.0 and len(verts) > 1:
        cum = closed_cumulative(verts)
        u = np.concatenate([u, (cum[:-1] / cum[-1] - offset) % 1.0])
        pts = np.concatenate([pts, verts])
        weight = np.concatenate([weight, np.full(len(verts), vertex_weight / len(verts))])
    g = np.arange(1, order + 1)
    arg = TWO_PI * np.outer(u, g)
    design = np.column_stack([np.ones(u.size), np.sin(arg), np.cos(arg)])
    root = np.sqrt(weight)[:, None]
    coef, *_ = np.linalg.lstsq(design * root, pts * root, rcond=None)
    return coef, pts


def _fit_fourier(verts: Array, order: int, offset: float, vertex_weight: float = 0.0) -> Array:
    coef, _ = _harmonics(verts, order, offset, vertex_weight)
    G = order
    x, y = coef[:, 0], coef[:, 1]
    return np.concatenate([[x[0], y[0]], x[1 : 1 + G], x[1 + G :], y[1 : 1 + G], y[1 + G :],
                           [1.0]])


def _fit_ellipse(verts: Array, offset: float, vertex_weight: float = 0.0) -> Array:
    """The first harmonic ``c0 + M (cos t, sin t)`` as ``R(rot) diag(a, b) R(phase)``."""
    coef, _ = _harmonics(verts, 1, offset, vertex_weight)
    # rows: x, y; columns: cos t, sin t
    Mx = np.array([[coef[2, 0], coef[1, 0]], [coef[2, 1], coef[1, 1]]])
    U, S, Vt = np.linalg.svd(Mx)
    du, dv = np.sign(np.linalg.det(U)), np.sign(np.linalg.det(Vt))
    du = du if du != 0 else 1.0
    dv = dv if dv != 0 else 1.0
    U = U @ np.diag([1.0, du])
    Vt = np.diag([1.0, dv]) @ Vt
    a, b = S[0], S[1] * du * dv
    rot = np.arctan2(U[1, 0], U[0, 0])
    phase = np.arctan2(Vt[1, 0], Vt[0, 0])
    return np.array([coef[0, 0], coef[0, 1], a, b, rot, phase])


def _fit_lissajous(verts: Array, frequencies: tuple[int, int], offset: float) -> Array:
    """Centre and amplitudes from the polyline's box; each phase by a grid search (the
    squared distance to the arc-length resampled polyline separates into x and y parts)."""
    count = FIT_SAMPLES
    u = np.arange(count) / count
    pts = closed_polyline_resample(verts, count, offset)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = (lo + hi) / 2
    amp = np.maximum((hi - lo) / 2, 1e-9)
    phases = np.linspace(-np.pi, np.pi, 720, endpoint=False)
    best = []
    for axis, freq in enumerate(frequencies):
        curve = centre[axis] + amp[axis] * np.sin(TWO_PI * freq * u[None, :] + phases[:, None])
        err = ((curve - pts[None, :, axis]) ** 2).sum(axis=1)
        best.append(phases[int(np.argmin(err))])
    return np.array([centre[0], centre[1], amp[0], amp[1], best[0], best[1]])


# -- Fourier curves fitted to the targets they serve -----------------------------------------

def fit_fourier_to_targets(family: FourierFamily, waypoints: Array, width: float, height: float,
                           targets: Array, growth: Array, reduction: float, radius: float,
                           horizon: float, speed: float = 1.0, share: int = 1,
                           offset: float = 0.0, cache: dict | None = None,
                           sensing: SensingModel = LINEAR) -> Array:
    """Internal ``z`` of a Fourier curve (``fx = 1``) that patrols ``targets`` along the closed
    polyline ``waypoints`` (their tour), fitted for what the cost sees rather than for the
    shape.

    A least-squares fit by arc length (:func:`fit_family`) rounds a tour's corners off and so
    misses its targets by a good part of the sensing radius, where every tenth of it costs
    much sensing; it is also flown at constant speed, so only the curve's shape counts, not
    its parametrization. Two steps:

    1. *parameter correction* (:func:`_corrected_harmonics`): the harmonics fitted to the
       vertices (weight :data:`CORRECTION_VERTEX_WEIGHT`) and the polyline, each point's
       parameter moved to its nearest point on the curve, :data:`CORRECTION_ROUNDS` times, with
       a little smoothing against wiggles; the curve passes nearer the vertices than a fit by
       arc length (but a Fourier curve of a few harmonics cannot turn every corner of a long
       tour: this is only the start of step 2);
    2. *steady-state patrol cost* (:func:`_patrol_cost`): L-BFGS on a smooth model of J
       for ``share`` agents evenly spaced on the curve: each pass of a target reduces its
       uncertainty by ``B`` times its sensing dose, each revisit period lets it grow by ``A``
       times the period; this trades the curve's length against the dose of each target by
       its growth rate (and may give up a slow-growing target to pass nearer fast ones).

    The curve starts (``rho = 0``) at fraction ``offset`` of its own arc length from the
    point fitted to ``waypoints[0]``, so ``share`` agents with offsets ``n / share`` fly it
    evenly spaced. Kept inside the mission and within ``family.bounds`` as
    :func:`fit_family` does. ``cache`` (a dict) keeps the fitted harmonics for further calls
    that differ only in ``offset``. ``sensing``: the agent's detection model (with
    ``radius``), whose dose the patrol cost counts.
    """
    verts = np.asarray(waypoints, dtype=float).reshape(-1, 2)
    G = family.order
    tgt = np.asarray(targets, dtype=float).reshape(-1, 2)
    rates = np.asarray(growth, dtype=float).reshape(-1)
    key = (verts.tobytes(), G, tgt.tobytes(), rates.tobytes(), float(reduction),
           float(radius), float(horizon), float(speed), int(share), sensing.key)
    if cache is not None and key in cache:
        coef, u0 = cache[key]
    else:
        coef, u0 = _corrected_harmonics(verts, G)
        if len(tgt):
            coef = _patrol_polish(coef, G, tgt, rates, float(reduction), float(radius),
                                  float(horizon), float(speed), int(share), sensing)
        if cache is not None:
            cache[key] = (coef, u0)
    z = _z_of_harmonics(coef, G, _arc_parameter(coef, G, u0, offset))
    z = _keep_inside(family, z, width, height)
    lo, hi = family.bounds(width, height)
    return np.clip(z, lo, hi)


def _design(u: Array, order: int, d: int = 0) -> Array:
    """Rows ``[1, sin(2 pi g u), cos(2 pi g u)]`` (g = 1..order) or their ``d``-th
    u-derivative (``d`` 0, 1 or 2), the layout of :func:`_harmonics`' coefficients."""
    w = TWO_PI * np.arange(1, order + 1)
    arg = np.outer(u, w)
    sin, cos = np.sin(arg), np.cos(arg)
    if d == 0:
        return np.column_stack([np.ones(u.size), sin, cos])
    if d == 1:
        return np.column_stack([np.zeros(u.size), w * cos, -w * sin])
    return np.column_stack([np.zeros(u.size), -w * w * sin, -w * w * cos])


def _corrected_harmonics(verts: Array, order: int) -> tuple[Array, float]:
    """Harmonics ``(1 + 2G, 2)`` fitted to the closed polyline by parameter correction, and
    the parameter of the point fitted to its first vertex.

    Points: the vertices (weight :data:`CORRECTION_VERTEX_WEIGHT` in all) and
    :data:`FIT_SAMPLES` points by arc length (weight 1 in all), first parametrized by their
    arc-length fraction. Each round solves the weighted least squares with the smoothing
    :data:`CORRECTION_SMOOTHING` times the mean of ``||c'||^2`` (scale-free: both sides
    grow as the square of the tour's size), then moves each parameter by one Newton step
    towards its point's nearest point on the curve (at most half a vertex spacing).
    """
    V = len(verts)
    cum = closed_cumulative(verts)
    count = max(FIT_SAMPLES, 32 * order)
    if cum[-1] <= 0.0:
        u = np.arange(count) / count
        pts = np.repeat(verts[:1], count, axis=0)
    else:
        u = np.concatenate([cum[:-1] / cum[-1], np.arange(count) / count])
        pts = np.concatenate([verts, closed_polyline_resample(verts, count, 0.0)])
    weight = np.concatenate([np.full(len(u) - count, CORRECTION_VERTEX_WEIGHT / V),
                             np.full(count, 1.0 / count)])
    w2 = (TWO_PI * np.arange(1, order + 1)) ** 2 / 2.0  # mean ||c'||^2 per squared coefficient
    smooth = CORRECTION_SMOOTHING * np.diag(np.concatenate([[0.0], w2, w2]))
    step = 0.5 / max(V, 1)
    coef = np.zeros((1 + 2 * order, 2))
    for rnd in range(CORRECTION_ROUNDS + 1):
        A = _design(u, order)
        coef = np.linalg.solve(A.T @ (A * weight[:, None]) + smooth,
                               A.T @ (pts * weight[:, None]))
        if rnd == CORRECTION_ROUNDS:
            break
        r = A @ coef - pts
        c1 = _design(u, order, 1) @ coef
        c2 = _design(u, order, 2) @ coef
        slope = np.einsum("ij,ij->i", r, c1)
        speed2 = np.einsum("ij,ij->i", c1, c1)
        curv = speed2 + np.einsum("ij,ij->i", r, c2)
        curv = np.where(curv > 1e-12, curv, speed2 + 1e-12)
        u = u + np.clip(-slope / curv, -step, step)
    return coef, float(u[0])


def _patrol_cost(coef: Array, order: int, targets: Array, growth: Array, reduction: float,
                 radius: float, horizon: float, speed: float, share: int,
                 samples: int = PATROL_SAMPLES,
                 sensing: SensingModel = LINEAR) -> tuple[float, Array]:
    """A smooth model of J for ``share`` agents evenly spaced on the curve, and its gradient
    in the harmonics (flattened).

    With ``L`` the curve's length, the revisit period is ``P = L / (share v)``; a pass gives
    target m the dose ``D_m = integral of p(||c - w_m||)`` over the flight time (``p`` the
    agent's ``sensing`` model with ``radius``; by default the thesis' linear one). A target
    whose growth ``A_m P`` beats its reduction ``B D_m`` per period accumulates uncertainty
    at the rate ``A_m - B D_m / P``; every target's uncertainty also saws up to about
    ``A_m P`` between visits. Over the horizon ``T``:
    ``sum_m T (A_m P / 2 + max(0, A_m - B D_m / P) T / 2)``.
    """
    K = samples
    x = coef.reshape(1 + 2 * order, 2)
    D0, D1 = _sample_designs(order, K)
    c, c1 = D0 @ x, D1 @ x
    sp = np.maximum(np.hypot(c1[:, 0], c1[:, 1]), 1e-12)
    L = sp.mean()
    P = L / (share * speed)
    rel = c[None] - targets[:, None, :]  # (M, K, 2)
    dist = np.maximum(np.hypot(rel[..., 0], rel[..., 1]), 1e-12)
    h = sensing.detection(dist, radius)
    dose = (h * sp[None]).mean(axis=1) / speed
    over = growth - reduction * dose / P
    active = over > 0
    T = horizon
    value = float(np.sum(T * (growth * P / 2 + np.where(active, over, 0.0) * T / 2)))
    d_P = np.sum(T * growth / 2) + np.sum(np.where(active, T * T / 2 * reduction * dose / P**2,
                                                    0.0))
    d_dose = np.where(active, -T * T / 2 * reduction / P, 0.0)  # (M,)
    wgt = d_dose[:, None] * sensing.slope(dist, radius) * sp[None] / (K * speed)
    g_c = np.einsum("mk,mkj->kj", wgt, rel / dist[..., None])
    g_sp = (d_dose[:, None] * h).sum(axis=0) / (K * speed) + d_P / (share * speed * K)
    g_c1 = g_sp[:, None] * c1 / sp[:, None]
    return value, (D0.T @ g_c + D1.T @ g_c1).ravel()


@functools.lru_cache(maxsize=16)
def _sample_designs(order: int, samples: int) -> tuple[Array, Array]:
    """:func:`_design` and its derivative at ``samples`` equally spaced parameters (read-only,
    kept for the next call)."""
    u = np.arange(samples) / samples
    out = (_design(u, order), _design(u, order, 1))
    for a in out:
        a.flags.writeable = False
    return out


def _patrol_polish(coef: Array, order: int, targets: Array, growth: Array, reduction: float,
                   radius: float, horizon: float, speed: float, share: int,
                   sensing: SensingModel = LINEAR) -> Array:
    """The harmonics after :data:`PATROL_ITERATIONS` of :func:`_descend` on
    :func:`_patrol_cost` from ``coef``."""
    args = (order, targets, growth, reduction, radius, horizon, speed, share, PATROL_SAMPLES,
            sensing)
    x = _descend(lambda v: _patrol_cost(v, *args), np.asarray(coef, dtype=float).ravel(),
                 PATROL_ITERATIONS)
    return x.reshape(np.shape(coef))


def _descend(fun, x0: Array, iterations: int) -> Array:
    """At most ``iterations`` of scipy's L-BFGS-B on ``fun`` (value and gradient) from
    ``x0``; never a point of higher value than ``x0``."""
    x0 = np.asarray(x0, dtype=float)
    f0 = fun(x0)[0]
    res = minimize(fun, x0, jac=True, method="L-BFGS-B", options={"maxiter": int(iterations)})
    return res.x if np.isfinite(res.fun) and res.fun <= f0 else x0


def _arc_parameter(coef: Array, order: int, u0: float, fraction: float,
                   samples: int = 4096) -> float:
    """The parameter where the curve's arc length from ``u0`` is ``fraction`` of its length."""
    fraction = fraction % 1.0
    if fraction == 0.0:
        return u0
    u = u0 + np.arange(samples + 1) / samples
    sp = np.hypot(*(_design(u, order, 1) @ coef).T)
    arc = np.concatenate([[0.0], np.cumsum((sp[1:] + sp[:-1]) / (2 * samples))])
    if arc[-1] <= 0.0:
        return u0 + fraction
    return float(np.interp(fraction * arc[-1], arc, u))


def _z_of_harmonics(coef: Array, order: int, shift: float = 0.0) -> Array:
    """Internal Fourier parameters (``fx = 1``) of ``rho -> c(rho + shift)``, ``c`` the curve
    of the harmonics ``coef`` (:func:`_harmonics`' layout)."""
    ph = TWO_PI * np.arange(1, order + 1) * shift
    cos, sin = np.cos(ph), np.sin(ph)
    out = [coef[0, 0], coef[0, 1]]
    parts = []
    for axis in range(2):
        s, c = coef[1 : 1 + order, axis], coef[1 + order :, axis]
        parts += [s * cos - c * sin, s * sin + c * cos]
    return np.concatenate([out, *parts, [1.0]])


# -- keeping the curve inside ----------------------------------------------------------------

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


def _transform(family: TrajectoryFamily, z: Array, scale: Array, centre: Array,
               shift: Array) -> Array:
    """Parameters of ``centre + scale * (c - centre) + shift`` for the curve ``c`` of ``z``
    (``scale`` per axis; the ellipse takes the smaller, its axes being rotated)."""
    z = np.array(z, dtype=float)
    if isinstance(family, SplineFamily):
        pts = z.reshape(-1, 2)
        return (centre + scale * (pts - centre) + shift).ravel()
    if isinstance(family, EllipseFamily):
        scale = np.full(2, scale.min())
    z[:2] = centre + scale * (z[:2] - centre) + shift
    if isinstance(family, FourierFamily):
        G = family.order
        z[2 : 2 + 2 * G] *= scale[0]
        z[2 + 2 * G : 2 + 4 * G] *= scale[1]
    else:  # ellipse (cx, cy, a, b, ...) and Lissajous (cx, cy, ax, ay, ...)
        z[2:4] *= scale
    return z


def _keep_inside(family: TrajectoryFamily, z: Array, width: float, height: float) -> Array:
    """Keep the curve in the mission less a margin: a spline first pushes in the control
    points next to where it overshoots (a local fix that keeps the other targets on the curve);
    what still sticks out is handled by shrinking the curve's deviations from its centroid (per
    axis) until it fits, then shifting it in."""
    margin = MARGIN * max(width, height)
    lo = np.array([margin, margin])
    hi = np.array([width - margin, height - margin])
    if isinstance(family, SplineFamily):
        z = _push_in_spline(family, z, lo, hi)
    rho = np.linspace(0.0, 1.0, 4097)
    for _ in range(4):
        c = family.curve(z, rho, 0)
        cmin, cmax = c.min(axis=0), c.max(axis=0)
        if np.all(cmin >= lo - 1e-12) and np.all(cmax <= hi + 1e-12):
            break
        scale = np.minimum(1.0, (hi - lo) / np.maximum(cmax - cmin, 1e-300))
        scale = np.where(scale < 1.0, scale * (1.0 - 1e-9), 1.0)
        if isinstance(family, EllipseFamily):
            scale = np.full(2, scale.min())
        centroid = c.mean(axis=0)
        new_min = centroid + scale * (cmin - centroid)
        new_max = centroid + scale * (cmax - centroid)
        shift = np.maximum(lo - new_min, 0.0) - np.maximum(new_max - hi, 0.0)
        z = _transform(family, z, scale, centroid, shift)
    return z
