"""Reference patrols to compare optimized trajectories against.

* TSP-tour patrol: the agents fly one shortest closed tour through all targets at their own
  speeds, evenly spaced along it, the reference a practitioner would try first; or, in the
  partitioned variant, each agent loops the tour of its own share of the targets.
* Lawnmower sweep: a boustrophedon over the targets' bounding box, lanes one sensing radius
  apart, closed into a loop, the agents evenly spaced along it (in a polygonal area, the
  lanes clipped to the free space and joined by free paths: :func:`persistmon.routing.sweep`).

Positions are exact by arc length along the tour at ``t_k = k dt``, so they go straight into
:func:`~persistmon.uncertainty.cost_from_positions`. Without obstacles the tour is flown in
straight lines between the targets; with obstacles it is the shortest by the distances around
the obstacles inflated by a clearance, flown along those detours
(:func:`~persistmon.tours.obstacle_distances`), so no position enters an obstacle.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from . import routing
from .tours import (
    assign_groups,
    closed_cumulative,
    default_clearance,
    expand_tour,
    group_loop,
    obstacle_distances,
    partition_candidates,
    points_at_arc,
    problem_paths,
)
from .trajectories.base import Array

if TYPE_CHECKING:
    from .problem import Problem


def patrol_loops(problem: Problem, partitioned: bool = False, seed: int = 0,
                 clearance: float | None = None) -> list[tuple[Array, float]]:
    """Each agent's closed polyline and its starting fraction of it.

    Shared: one shortest tour through all targets, agent ``n`` at fraction ``n / N``.
    Partitioned: each agent from the start of its own group's shortest tour (a lone target is
    circled at half the sensing radius); of the candidate partitions of
    :func:`~persistmon.tours.partition_candidates` (heaviest workload to the fastest agent),
    the one whose patrol has the lowest J.

    With obstacles, the tours (and the partitions' and workloads' lengths) go around the
    obstacles inflated by ``clearance`` (``None``: :func:`~persistmon.tours.default_clearance`
    of the sensing radii), and the loops include the detours.
    """
    targets = np.asarray(problem.targets, dtype=float)
    N = len(problem.families)
    W, H = problem.width, problem.height
    radius = np.asarray(problem.radius, dtype=float)
    paths = problem_paths(problem, clearance)
    dist = None if paths is None else paths.distances
    if not partitioned:
        loop = group_loop(targets, np.arange(len(targets)), 0.5 * radius.min(), W, H,
                          paths=paths)
        return [(loop, n / N) for n in range(N)]
    best: tuple[float, list[tuple[Array, float]]] | None = None
    for groups in partition_candidates(targets, N, seed=seed, weights=problem.growth,
                                       distances=dist):
        groups = assign_groups(groups, targets, problem.speed, weights=problem.growth,
                               distances=dist)
        loops = [(group_loop(targets, groups[n], 0.5 * radius[n], W, H, paths=paths), 0.0)
                 for n in range(N)]
        J = _cost(problem, _fly_loops(problem, loops))
        if best is None or J < best[0]:
            best = (J, loops)
    assert best is not None
    return best[1]


def _fly_loops(problem: Problem, loops: list[tuple[Array, float]]) -> Array:
    times = np.asarray(problem.times, dtype=float)
    out = np.empty((len(loops), times.size, 2))
    for n, (loop, start) in enumerate(loops):
        cum = closed_cumulative(loop)
        total = cum[-1]
        s = np.mod(start * total + problem.speed[n] * times, total)
        out[n] = points_at_arc(loop, cum, s)
    return out


def _cost(problem: Problem, positions: Array) -> float:
    """J of the patrol's positions, by the problem's own sensing (models, line of sight)."""
    return problem.sensing().cost(positions)


def tsp_patrol_positions(problem: Problem, partitioned: bool = False, seed: int = 0,
                         clearance: float | None = None) -> Array:
    """Agent positions ``(N, K+1, 2)`` at ``t_k = k dt`` of the TSP-tour patrol.

    Each agent moves at its own speed ``v_n`` along its closed tour (see
    :func:`patrol_loops`: straight lines, or around the obstacles), looping it as often as
    the horizon takes.
    """
    return _fly_loops(problem, patrol_loops(problem, partitioned, seed, clearance))


def tsp_patrol_cost(problem: Problem, partitioned: bool = False, seed: int = 0,
                    clearance: float | None = None) -> float:
    """J (eq. 3.10) of the TSP-tour patrol, on the problem's time grid."""
    return _cost(problem, tsp_patrol_positions(problem, partitioned, seed, clearance))


def lawnmower_loop(problem: Problem, clearance: float | None = None) -> Array:
    """The closed boustrophedon polyline: horizontal lanes over the targets' bounding box
    (widened by half a lane), one (smallest) sensing radius apart (a camera's reach across
    its flight, :meth:`~persistmon.sensing.SensingModel.swath`), then back to the start;
    with obstacles, waypoints inside an inflated disc are pushed to its edge and every leg
    goes around the obstacles. In a polygonal area or among polygon obstacles
    (:func:`persistmon.routing.polygonal`) the same lanes are clipped to the free space less
    a ``clearance`` and flown as :func:`persistmon.routing.sweep` orders them (greedily, by
    free paths, with the outline pieces no lane passes near)."""
    targets = np.asarray(problem.targets, dtype=float)
    W, H = problem.width, problem.height
    sensors = getattr(problem, "sensors", None) or [None] * len(problem.radius)
    # lanes one swath of the narrowest footprint apart (the sensing radius of a disc model)
    spacing = float(min(float(r) if m is None else float(m.swath(float(r)))
                        for m, r in zip(sensors, problem.radius, strict=True)))
    lo = np.clip(targets.min(axis=0) - 0.5 * spacing, 0.0, [W, H])
    hi = np.clip(targets.max(axis=0) + 0.5 * spacing, 0.0, [W, H])
    lanes = max(1, int(np.ceil((hi[1] - lo[1]) / spacing - 1e-9)) + 1)
    ys = np.linspace(lo[1], hi[1], lanes) if lanes > 1 else np.array([0.5 * (lo[1] + hi[1])])
    way = []
    for i, y in enumerate(ys):
        xs = (lo[0], hi[0]) if i % 2 == 0 else (hi[0], lo[0])
        way += [(xs[0], y), (xs[1], y)]
    way = np.array(way, dtype=float)
    if len(way) >= 2 and lanes % 2 == 1:  # odd lanes end on the far side: come back along x
        way = np.vstack([way, [[lo[0], ys[-1]]]])
    scenario = getattr(problem, "scenario", None)
    if scenario is not None and routing.polygonal(scenario):
        c = default_clearance(problem.radius, W, H) if clearance is None else float(clearance)
        return routing.sweep(scenario, lo, hi, ys, spacing, c)
    obs = np.asarray(problem.obstacles, dtype=float).reshape(-1, 3)
    if len(obs) == 0:
        return way
    c = default_clearance(problem.radius, W, H) if clearance is None else float(clearance)
    for x, y, r in obs:
        rel = way - (x, y)
        d = np.hypot(rel[:, 0], rel[:, 1])
        inside = d < r + c
        if np.any(inside):
            safe = np.where(d > 0, d, 1.0)[:, None]
            way[inside] = np.clip((x, y) + rel[inside] / safe[inside] * (r + c) * 1.0001,
                                  0.0, [W, H])
    _, paths = obstacle_distances(way, obs, c, W, H)
    return expand_tour(way, np.arange(len(way)), paths)


def lawnmower_positions(problem: Problem, clearance: float | None = None) -> Array:
    """Agent positions ``(N, K+1, 2)`` sweeping the lawnmower loop, evenly spaced along it."""
    loop = lawnmower_loop(problem, clearance)
    N = len(problem.families)
    return _fly_loops(problem, [(loop, n / N) for n in range(N)])
