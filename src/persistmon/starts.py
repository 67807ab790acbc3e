"""Tour-shaped starting points: starts that do not depend on luck (the thesis' second open
problem, section 3.6 / chapter 4).

Split the targets among the agents, build a short tour for each, and fit each agent's
trajectory family to its tour (the family's own ``fit_polyline``): for the spline its control
points on the tour (every target one of them when there are enough), for Fourier a
least-squares fit of the harmonics, for the ellipse the first harmonic's ellipse, for
Lissajous its box and best phases, for any other family least squares on its curve. Fourier agents
are also fitted to the targets they serve, for a model of the cost rather than for the
tour's shape (:func:`fit_fourier_to_targets`). These go besides the seeded random starts of
:meth:`Problem.initial`.

With obstacles the tours are the shortest by the obstacle-aware distances and are flown along
their detours around the obstacles (:func:`~persistmon.tours.obstacle_distances`; in a
polygonal area or among polygon obstacles the free paths of
:func:`persistmon.routing.free_paths`, which also stay in the area), and of the fits those
whose flown positions keep out of every obstacle (and in the area) are preferred.
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np
from scipy.optimize import minimize

from .errors import DegenerateTrajectoryError
from .sensing import LINEAR, SensingModel
from .tours import (
    ObstaclePaths,
    assign_groups,
    closed_cumulative,
    closed_polyline_resample,
    group_loop,
    obstacle_array,
    partition_candidates,
    problem_paths,
)
from .trajectories import FourierFamily
from .trajectories.base import FIT_SAMPLES, MARGIN, VERTEX_WEIGHT, Array, TrajectoryFamily

if TYPE_CHECKING:
    from .problem import Problem

TWO_PI = 2.0 * np.pi
# MARGIN (the curve's distance from the mission's edges), FIT_SAMPLES and VERTEX_WEIGHT (of
# the fits to a polyline) are the trajectories' (trajectories/base.py)
__all__ = ["FIT_SAMPLES", "MARGIN", "VERTEX_WEIGHT", "fit_family", "fit_fourier_to_targets",
           "tour_starts"]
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
    shifted in; ``z`` is finally clipped to ``family.bounds``. The family fits itself
    (:meth:`~persistmon.trajectories.base.TrajectoryFamily.fit_polyline`: exact fits for the
    package's families, least squares for any other); a family pinned to a start
    (:class:`~persistmon.trajectories.pinned.PinnedStart`) begins the polyline nearest it.

    Args:
        family: the agent's trajectory family.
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
    z = family.fit_polyline(verts, width, height, offset, hit_targets=hit_targets,
                            obstacles=obstacle_array(obstacles), clearance=clearance)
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
    sizes = [f.vertex_capacity() for f in problem.families
             if f.vertex_capacity() is not None]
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
        if mode == "hit" and not any(fam.hit_targets_changes_fit(loop)
                                     for fam, loop, _, _ in agents):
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
            enters = paths is not None and paths.enters(problem.positions(z))
        except DegenerateTrajectoryError:
            J, enters = np.inf, paths is not None
        key = (bool(enters), float(J))
        if best is None or key < best[0]:
            best = (key, z)
    assert best is not None
    return best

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
    z = family.from_harmonics(coef, _arc_parameter(coef, G, u0, offset))
    z = family.keep_inside(z, width, height)
    lo, hi = family.bounds(width, height)
    return np.clip(z, lo, hi)


def _design(u: Array, order: int, d: int = 0) -> Array:
    """Rows ``[1, sin(2 pi g u), cos(2 pi g u)]`` (g = 1..order) or their ``d``-th
    u-derivative (``d`` 0, 1 or 2), the layout of
    :func:`~persistmon.trajectories.fourier.polyline_harmonics`' coefficients."""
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
    agent's ``sensing`` model with ``radius``, by default the thesis' linear one; a camera
    looks along the curve's tangent ``c' / ||c'||``, the direction the tour is flown). A target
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
    head = c1 / sp[:, None]  # the direction of flight
    # p and its derivatives in the offset w_m - c and in the heading, (M, K) and (M, K, 2)
    h, g_off, g_head = sensing.probability_gradient(targets[:, None, :] - c[None], head[None],
                                                    radius)
    dose = (h * sp[None]).mean(axis=1) / speed
    over = growth - reduction * dose / P
    active = over > 0
    T = horizon
    value = float(np.sum(T * (growth * P / 2 + np.where(active, over, 0.0) * T / 2)))
    d_P = np.sum(T * growth / 2) + np.sum(np.where(active, T * T / 2 * reduction * dose / P**2,
                                                    0.0))
    d_dose = np.where(active, -T * T / 2 * reduction / P, 0.0)  # (M,)
    wgt = d_dose[:, None] * sp[None] / (K * speed)
    g_c = -np.einsum("mk,mkj->kj", wgt, g_off)
    g_sp = (d_dose[:, None] * h).sum(axis=0) / (K * speed) + d_P / (share * speed * K)
    g_c1 = g_sp[:, None] * head
    if sensing.uses_heading:  # dh/dc' = (I - h h^T) / ||c'||
        g_h = np.einsum("mk,mkj->kj", wgt, g_head)
        g_c1 += (g_h - np.sum(g_h * head, axis=1, keepdims=True) * head) / sp[:, None]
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
