"""Online adaptation: fly a plan in a world the planner only partly knows, and re-plan.

A scenario can say that the world differs from what the planner believes (thesis section
1.2's "online adaptation of the robots planned trajectory"):

* a target or obstacle with ``known = false`` is invisible to the planner until an agent
  detects it: a target when it is within an agent's sensing range (and in sight, with
  ``line_of_sight``), an obstacle when its edge is;
* a target's ``believed_growth_rate`` is what the planner assumes until it detects the
  target; on detection it observes the target's uncertainty, and since ``Q`` grows linearly
  while no agent sees it, the observation reveals the true rate.

:func:`simulate` runs the mission in closed loop: plan on the belief, fly the plan, update
the belief on every detection, and re-optimize, warm-started from the current plan, when
something new is learned (a discovery, or a growth rate other than believed) and every
``replan_every`` seconds. A new plan is a curve of the agent's family that begins where the
agent is (:class:`~persistmon.trajectories.pinned.PinnedStart`), so the flown path is
continuous in position, and for an agent with a ``max_acceleration`` it continues the flown
heading (``start_heading``: the acceleration of the first step counts against the limit,
:class:`~persistmon.costs.AccelerationPenalty`); it covers the rest of the horizon, from the
targets' current uncertainty as the planner believes it.

The realized J of the true world is reported next to two references: the plan made with
full knowledge from the start, and the first plan flown without re-planning.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
from numba import njit

from .costs import Coverage, feasibility
from .polygons import (
    Shapes,
    as_shapes,
    clearances,
    from_discs,
    obstacle_shapes,
    shape_distance,
    sight_mask,
)
from .problem import Problem
from .results import Result
from .scenario import Scenario, Target
from .sensing import Team, pack, team, travel_headings
from .trajectories.pinned import shifted

#: a growth rate counts as learned (a surprise worth a re-plan) when it differs from the
#: belief by more than this fraction
RATE_TOLERANCE = 1e-9


@dataclass
class Belief:
    """What the planner knows at one step: which targets and obstacles, the growth rates,
    and the targets' uncertainty (observed at the last detection, grown since)."""

    known_targets: np.ndarray  # (M,) bool
    known_obstacles: np.ndarray  # (O,) bool
    rates: np.ndarray  # (M,) believed growth rates
    last_seen: np.ndarray  # (M,) step of the last detection, -1: never
    observed: np.ndarray  # (M,) Q at the last detection
    #: exploration: centres of the cells ``(C, 2)`` and whether an agent has sensed each
    cells: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    explored: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))
    #: growth rate the planner gives an unexplored cell (0: no exploration)
    explore_rate: float = 0.0

    def uncertainty(self, truth: Scenario, step: int) -> np.ndarray:
        """The believed Q of every target at ``step``."""
        dt = truth.mission.time_step
        never = self.last_seen < 0
        q = np.where(never, truth.initial_uncertainty + self.rates * step * dt,
                     self.observed + self.rates * (step - self.last_seen) * dt)
        return np.maximum(q, 0.0)


def exploration_cells(truth: Scenario) -> np.ndarray:
    """Centres ``(C, 2)`` of a grid of cells over the mission, spaced by the smallest
    sensing radius: an agent that flies over a centre senses all of its cell. With a
    ``boundary``, only the cells whose centre lies in the area (nothing hides outside it)."""
    m = truth.mission
    r = min(a.sensing_radius for a in truth.agents)
    nx, ny = max(1, int(np.ceil(m.width / r))), max(1, int(np.ceil(m.height / r)))
    xs = (np.arange(nx) + 0.5) * m.width / nx
    ys = (np.arange(ny) + 0.5) * m.height / ny
    cells = np.array([(x, y) for y in ys for x in xs], dtype=float).reshape(-1, 2)
    if m.boundary is not None:
        from shapely import intersects_xy

        from .geometry import area

        cells = cells[intersects_xy(area(truth), cells[:, 0], cells[:, 1])]
    return cells


def exploration_rate(truth: Scenario, explore: float | str = "auto") -> float:
    """The growth rate of unexplored cells :func:`simulate` uses for ``explore``."""
    if explore == "auto":
        if all(t.known for t in truth.targets):
            return 0.0
        known = [t.belief_growth_rate for t in truth.targets if t.known]
        believed = [t.belief_growth_rate for t in truth.targets]
        return float(np.mean(known if known else believed))
    if isinstance(explore, str) or not float(explore) >= 0:
        raise ValueError(f"explore must be >= 0 or 'auto' (got {explore!r})")
    return float(explore)


def initial_belief(truth: Scenario, explore: float = 0.0) -> Belief:
    """What the planner knows at the start; ``explore > 0`` adds an unexplored cell of that
    growth rate wherever no agent has sensed yet (:func:`exploration_cells`)."""
    M, n_obstacles = len(truth.targets), len(truth.obstacles)
    cells = exploration_cells(truth) if explore > 0 else np.zeros((0, 2))
    return Belief(
        known_targets=np.array([t.known for t in truth.targets], dtype=bool).reshape(M),
        known_obstacles=np.array([o.known for o in truth.obstacles],
                                 dtype=bool).reshape(n_obstacles),
        rates=np.array([t.belief_growth_rate for t in truth.targets], dtype=float).reshape(M),
        last_seen=np.full(M, -1, dtype=np.int64),
        observed=np.zeros(M),
        cells=cells, explored=np.zeros(len(cells), dtype=bool), explore_rate=float(explore),
    )


def full_knowledge(truth: Scenario) -> Scenario:
    """The scenario as a planner that knew everything would see it."""
    targets = tuple(dataclasses.replace(t, known=True, believed_growth_rate=None)
                    for t in truth.targets)
    obstacles = tuple(dataclasses.replace(o, known=True) for o in truth.obstacles)
    return dataclasses.replace(truth, targets=targets, obstacles=obstacles)


def belief_scenario(truth: Scenario, belief: Belief, step: int,
                    starts: np.ndarray | None = None,
                    warm: list[dict[str, float]] | None = None,
                    headings: np.ndarray | None = None) -> tuple[Scenario, np.ndarray]:
    """The planning problem at ``step``: the known targets with their believed rates and
    uncertainty, the unexplored cells (exploration), the known obstacles, the rest of the
    horizon, agents beginning at
    ``starts`` ``(N, 2)`` (None: free, as at the mission's start) with ``warm`` starting
    parameters (public names); agents with a ``max_acceleration`` continue their flown
    heading ``headings`` (degrees). Returns it and the indices of its targets in ``truth``
    (-1 for an unexplored cell)."""
    m = truth.mission
    index = np.flatnonzero(belief.known_targets)
    if index.size == 0 and not (belief.explore_rate > 0 and not belief.explored.all()):
        raise ValueError(f"{truth.source or truth.name}: targets: the planner knows no target "
                         "(set known = true on at least one, or explore)")
    q = belief.uncertainty(truth, step)
    now = step * m.time_step
    targets = tuple(dataclasses.replace(truth.targets[i].advanced(now, m.width, m.height),
                                        growth_rate=float(belief.rates[i]),
                                        initial=float(q[i]), known=True,
                                        believed_growth_rate=None) for i in index)
    # unexplored cells: what might be there grows at the exploration rate since t = 0
    a = belief.explore_rate
    cells = belief.cells[~belief.explored] if a > 0 else np.zeros((0, 2))
    targets += tuple(Target(x=float(x), y=float(y), growth_rate=a, initial=a * now)
                     for x, y in cells)
    index = np.concatenate([index, np.full(len(cells), -1)])
    obstacles = tuple(dataclasses.replace(o, known=True)
                      for o, k in zip(truth.obstacles, belief.known_obstacles, strict=True) if k)
    remaining = m.steps - step
    mission = dataclasses.replace(m, horizon=remaining * m.time_step)
    agents = []
    for n, agent in enumerate(truth.agents):
        start = agent.start if starts is None else (float(starts[n, 0]), float(starts[n, 1]))
        initial = agent.initial if warm is None else MappingProxyType(dict(warm[n]))
        heading = agent.start_heading
        if headings is not None and agent.max_acceleration is not None:
            heading = float(headings[n])
        agents.append(dataclasses.replace(agent, start=start, initial=initial,
                                          start_heading=heading))
    return (dataclasses.replace(truth, mission=mission, targets=targets, obstacles=obstacles,
                                agents=tuple(agents)), index)


def detections(positions: np.ndarray, points: np.ndarray, radius: np.ndarray,
               sight=None, sensing: Team = None,
               headings: np.ndarray | None = None) -> np.ndarray:
    """Whether any agent detects each point at each step: ``(S, P)`` bool for positions
    ``(N, S, 2)`` and points ``(P, 2)`` (or ``(S, P, 2)``, moving); ``sight`` obstacles
    block the view (disc rows ``(O, 3)`` or a :class:`~persistmon.polygons.Shapes` pack).
    Detected: a positive detection probability of the agent's ``sensing`` model
    (:mod:`persistmon.sensing`; None: the thesis' linear one) within its support, as the
    uncertainty kernels count it; a camera looks along ``headings`` ``(N, S, 2)`` (None: the
    positions' direction of travel)."""
    pts = points[None] if points.ndim == 2 else points  # (1 or S, P, 2)
    d = positions[:, :, None, :] - pts[None]  # (N, S, P, 2)
    d2 = np.einsum("nspa,nspa->nsp", d, d)
    radius = np.asarray(radius, dtype=float).reshape(-1)
    reach2 = pack(sensing, radius)[0][2]
    models = team(sensing, len(radius))
    seen = d2 < reach2[:, None, None]
    if headings is None and any(m.uses_heading for m in models):
        headings = travel_headings(positions)
    for n, model in enumerate(models):
        head = None if headings is None else headings[n][:, None, :]
        seen[n] &= model.probability(-d[n], head, radius[n]) > 0.0
    shapes = as_shapes(sight)
    if shapes is not None and shapes.count:
        # the segment agent -> point meets an obstacle (disc or polygon): blocked; the same
        # kernel as the uncertainty's line of sight
        stride = 1 if pts.shape[0] > 1 else 0
        seen &= ~sight_mask(np.ascontiguousarray(positions, dtype=float),
                            np.ascontiguousarray(pts, dtype=float), stride, shapes)
    return seen.any(axis=0)


@njit(cache=True, nogil=True)
def _nearest(points, sh):
    """Signed distance of every point ``(P, 2)`` to every shape and the unit direction from
    the point to the shape's nearest edge point: ``(P, S, 3)``."""
    out = np.empty((points.shape[0], sh.discs.shape[0], 3))
    for i in range(points.shape[0]):
        for s in range(sh.discs.shape[0]):
            sd, gx, gy = shape_distance(points[i, 0], points[i, 1], s, sh)
            # the gradient points away from the nearest point outside, towards it inside
            sign = -1.0 if sd > 0.0 else 1.0
            out[i, s, 0] = sd
            out[i, s, 1] = sign * gx
            out[i, s, 2] = sign * gy
    return out


def edge_detections(positions: np.ndarray, obstacles, radius: np.ndarray,
                    sensing: Team = None, headings: np.ndarray | None = None) -> np.ndarray:
    """Whether an obstacle's edge is within an agent's sensing range (the support of its
    ``sensing`` model; for a camera, its nearest edge point also in the sector about
    ``headings``, None: the direction of travel; or the agent inside): ``(S, O)`` bool.
    ``obstacles``: disc rows ``(O, 3)``, :class:`~persistmon.scenario.Obstacle` s (discs and
    polygons) or a :class:`~persistmon.polygons.Shapes` pack; the distance is the signed
    distance of :mod:`persistmon.polygons` (negative inside)."""
    if isinstance(obstacles, Shapes):
        shapes = obstacles
    elif len(obstacles) and hasattr(obstacles[0], "radius"):
        shapes = obstacle_shapes(obstacles)
    else:
        shapes = from_discs(obstacles)
    N, S, _ = positions.shape
    flat = np.ascontiguousarray(np.reshape(positions, (-1, 2)), dtype=float)
    reach = pack(sensing, radius)[1]
    models = team(sensing, len(np.asarray(radius).reshape(-1)))
    if not any(m.uses_heading for m in models):
        c = clearances(flat, shapes, 1.0).reshape(N, S, shapes.count)
        return (c < reach[:, None, None]).any(axis=0)
    near = _nearest(flat, shapes).reshape(N, S, shapes.count, 3)
    seen = near[..., 0] < reach[:, None, None]
    if headings is None:
        headings = travel_headings(positions)
    for n, model in enumerate(models):
        if model.uses_heading:
            cos_b = np.sum(headings[n][:, None, :] * near[n, ..., 1:], axis=-1)
            seen[n] &= (near[n, ..., 0] <= 0.0) | (
                cos_b > np.cos(np.deg2rad(model.half_angle)))
    return seen.any(axis=0)


@dataclass
class Simulation:
    """A closed-loop mission: the flown paths, what was learned when, and the references."""

    scenario: Scenario
    positions: np.ndarray  # (N, K+1, 2) flown
    cost: float  # realized J of the true world
    first_plan: Result  # planned on the initial belief
    first_plan_cost: float  # J of the true world, the first plan flown without re-planning
    full_knowledge: Result | None  # planned knowing everything (None: not computed)
    replans: list[dict[str, Any]]
    discoveries: list[dict[str, Any]]
    final_parameters: np.ndarray
    parameter_names: list[str]
    seconds: float
    seed: int = 0
    replan_every: float | None = None
    feasibility: dict[str, Any] = field(default_factory=dict)
    explore: float = 0.0

    @property
    def full_knowledge_cost(self) -> float | None:
        return None if self.full_knowledge is None else self.full_knowledge.cost

    @property
    def recovered(self) -> float | None:
        """The fraction of the gap between the first plan and the full-knowledge plan that
        re-planning closes (1: all of it; None without the reference or without a gap)."""
        ref = self.full_knowledge_cost
        if ref is None or not self.first_plan_cost > ref:
            return None
        return (self.first_plan_cost - self.cost) / (self.first_plan_cost - ref)

    def to_result(self) -> Result:
        """The run in the ``persistmon-result/1`` form, the re-planning in ``events``."""
        first = self.first_plan
        return Result(
            scenario=self.scenario, method="simulate", seed=self.seed, cost=self.cost,
            initial_cost=self.first_plan_cost, parameters=self.final_parameters,
            parameter_names=self.parameter_names, initial_parameters=first.parameters,
            history=first.history, positions=self.positions,
            time_step=self.scenario.mission.time_step, feasibility=self.feasibility,
            seconds=self.seconds, evaluations=first.evaluations + sum(
                r.get("evaluations", 0) for r in self.replans),
            message=f"{len(self.replans)} re-plan(s), {len(self.discoveries)} discovery(ies)",
            events={"replans": self.replans, "discoveries": self.discoveries},
            extra={"references": {
                "first_plan": self.first_plan_cost,
                "full_knowledge": self.full_knowledge_cost,
                "recovered": self.recovered},
                "replan_every": self.replan_every, "explore": self.explore,
                "initial_parameters_are": "the first plan's"},
        )


def _warm_parameters(problem: Problem, z: np.ndarray, offset: int) -> list[dict[str, float]]:
    """Each agent's current curve from where it is ``offset`` steps into its plan (public
    parameters by name), to warm-start the next plan."""
    motions = problem.fly(z)
    out = []
    for fam, part, motion in zip(problem.families, problem.split(z), motions, strict=True):
        zs = shifted(fam, part, float(motion.rho[offset]))
        out.append(dict(zip(fam.get_public_names(), map(float, fam.to_public(zs)), strict=True)))
    return out


def simulate(scenario: Scenario, *, replan_every: float | None = None,
             min_interval: float | None = None, seed: int = 0, workers: int = 1,
             iterations: int | None = None, starts: int | None = None,
             replan_iterations: int = 60, reference: bool = True,
             explore: float | str = "auto",
             callback: Callable[[str], None] | None = None) -> Simulation:
    """Fly ``scenario``'s mission in closed loop (see the module docstring).

    Args:
        replan_every: also re-plan every this many seconds (None: only when something new
            is learned).
        min_interval: at least this many seconds between two re-plans (default: 1% of the
            horizon); a discovery within it is acted on when it ends, but an obstacle at
            once.
        seed, workers, iterations, starts: for the first plan and the full-knowledge plan
            (:func:`persistmon.optimize`'s default method).
        replan_iterations: L-BFGS-B iterations of a re-plan, from the warm start.
        reference: also plan with full knowledge (the reference; one more optimization).
        explore: growth rate the planner gives each cell of the mission no agent has sensed
            yet (a prior that something may be hidden there; 0: none). Unexplored cells are
            targets of the belief only, dropped at the next re-plan once sensed; they draw
            the agents to where hidden targets and obstacles can be found, at the price of
            time away from the known targets (bench/online.py: it pays on most random
            worlds, not on every one). ``"auto"`` (default): the mean believed growth rate
            of the known targets when the scenario hides targets (it says the world has
            unknowns, not where), else 0.
        callback: called with a one-line message at every re-plan.
    """
    from .optimize import optimize

    t0 = time.perf_counter()
    truth = scenario
    m = truth.mission
    K, dt = m.steps, m.time_step
    if replan_every is not None and not replan_every > 0:
        raise ValueError(f"replan_every must be > 0 (got {replan_every!r})")
    every = None if replan_every is None else max(1, int(round(replan_every / dt)))
    gap = max(1, int(round((0.01 * m.horizon if min_interval is None else min_interval) / dt)))
    world = Problem(full_knowledge(truth))
    env = _world_env(truth, world)

    explore = exploration_rate(truth, explore)
    belief = initial_belief(truth, explore)
    plan_scn, _ = belief_scenario(truth, belief, 0)
    first = optimize(plan_scn, seed=seed, workers=workers, iterations=iterations, starts=starts)
    plan = _plan_of(plan_scn, first, 0)
    first_cost = Coverage().evaluate(world, first.positions, False)[0]

    flown = np.empty((len(truth.agents), K + 1, 2))
    replans: list[dict[str, Any]] = []
    discoveries: list[dict[str, Any]] = []
    k = 0
    last_replan = 0
    flown[:, 0] = plan.positions[:, 0]
    while k < K:
        # fly the plan to the next event: something learned, the period, or the end
        stop = _next_stop(truth, belief, plan, k, K, every, gap, last_replan, env)
        flown[:, k:stop + 1] = plan.positions[:, k - plan.step:stop - plan.step + 1]
        news = _update_belief(truth, belief, world, flown[:, :stop + 1], k, stop, *env)
        discoveries.extend(news)
        k = stop
        if k >= K:
            break
        # re-plan from here, warm-started from the current plan
        tr = time.perf_counter()
        plan_scn, res = _replan(truth, belief, plan, flown, k, seed + len(replans) + 1,
                                replan_iterations, workers)
        seconds = time.perf_counter() - tr
        plan = _plan_of(plan_scn, res, k)
        last_replan = k
        what = ", ".join(f"{d['kind']} {d['index']}" for d in news) or "period"
        replans.append(_replan_record(res, belief, k, dt, what, seconds))
        if callback is not None:
            callback(f"t = {k * dt:g}: re-planned ({what}) in {seconds:.1f} s")
    cost = Coverage().evaluate(world, flown, False)[0]
    full = None
    if reference:
        full = optimize(full_knowledge(truth), seed=seed, workers=workers, iterations=iterations,
                        starts=starts)
    return Simulation(
        scenario=truth, positions=flown, cost=float(cost), first_plan=first,
        first_plan_cost=float(first_cost), full_knowledge=full, replans=replans,
        discoveries=discoveries, final_parameters=plan.problem.to_public(plan.z),
        parameter_names=plan.problem.public_names, seconds=time.perf_counter() - t0,
        seed=seed, replan_every=replan_every, feasibility=feasibility(world, flown),
        explore=explore)


@dataclass
class _Plan:
    """The plan being flown: its problem, internal parameters, and positions from ``step``."""

    problem: Problem
    z: np.ndarray
    positions: np.ndarray  # (N, K+1-step, 2): steps step .. K
    step: int


def _plan_of(plan_scn: Scenario, res: Result, step: int) -> _Plan:
    """The plan ``res`` made on ``plan_scn`` at ``step``, ready to fly and to warm-start."""
    problem = Problem(plan_scn)
    return _Plan(problem, problem.to_internal(res.parameters), res.positions, step)


def _world_env(truth: Scenario, world: Problem) -> tuple:
    """What the true world shows the agents: target positions at every step ``(K+1, M, 2)``
    (moving or not), the obstacles (an object array, indexable by masks), the sensing radii,
    every obstacle's sight shapes, known or not (None: no line of sight), and the sensors."""
    K = truth.mission.steps
    targets = (world.target_track if world.target_track is not None
               else np.broadcast_to(world.targets, (K + 1, *world.targets.shape)))
    obstacles = np.empty(len(truth.obstacles), dtype=object)
    obstacles[:] = truth.obstacles
    return targets, obstacles, world.radius, world.sight_shapes, world.sensors


def _next_stop(truth, belief, plan: _Plan, k, K, every, gap, last_replan, env) -> int:
    """The step to fly ``plan`` to from ``k``: the first one something is learned at (not
    sooner than ``gap`` steps after the last re-plan, but at once on an obstacle ahead), the
    re-planning period, or the end."""
    seg = plan.positions[:, k - plan.step:]  # steps k .. K
    stop = K
    if every is not None:
        stop = min(stop, last_replan + every)
    learned_at, obstacle_at = _first_news(truth, belief, seg, k, *env)
    if learned_at is not None and learned_at < stop:
        # act on it, but not sooner than min_interval after the last re-plan ...
        stop = min(K, max(learned_at, last_replan + gap))
    if obstacle_at is not None and obstacle_at < stop:
        stop = obstacle_at  # ... except on an obstacle ahead: at once
    return stop


def _replan(truth, belief, plan: _Plan, flown, k, seed, replan_iterations, workers):
    """Re-plan at step ``k`` on the belief, warm-started from the current plan and continuing
    the flown heading; returns the belief scenario and the optimizer's result."""
    from .optimize import optimize

    warm = _warm_parameters(plan.problem, plan.z, k - plan.step)
    last = flown[:, k] - flown[:, k - 1]
    headings = np.degrees(np.arctan2(last[:, 1], last[:, 0]))
    plan_scn, _ = belief_scenario(truth, belief, k, flown[:, k], warm, headings)
    res = optimize(plan_scn, "continuation", starts=1, seed=seed, iterations=replan_iterations)
    if not res.feasible:
        # the warm start could not be made feasible (an obstacle just found ahead, say):
        # the default's multi-start, the warm start first, then tours around obstacles
        retry = optimize(plan_scn, starts=4, seed=seed,
                         iterations=max(150, 3 * replan_iterations), workers=workers)
        if retry.feasible:
            res = retry
    return plan_scn, res


def _replan_record(res: Result, belief: Belief, k: int, dt: float, what: str,
                   seconds: float) -> dict[str, Any]:
    """One re-plan as :attr:`Simulation.replans` lists it."""
    return {"time": k * dt, "step": k, "reason": what, "seconds": seconds,
            "belief_cost": res.cost, "warm_start_cost": res.initial_cost,
            "evaluations": res.evaluations, "feasible": res.feasible,
            "known_targets": int(belief.known_targets.sum()),
            "known_obstacles": int(belief.known_obstacles.sum())}


def _travel(path: np.ndarray, sensors) -> np.ndarray:
    """The direction of travel of the paths ``(N, S, 2)`` where some model needs a heading,
    else zeros (not read)."""
    n = path.shape[0]
    if sensors is None or not any(m.uses_heading for m in team(sensors, n)):
        return np.zeros_like(path)
    return travel_headings(path)


def _first_news(truth, belief, seg, k, targets, obstacles, radius, sight,
                sensors=None) -> tuple[int | None, int | None]:
    """The first step after ``k`` at which flying ``seg`` (steps k..) teaches the planner
    something (a hidden target or obstacle detected, or a growth rate other than believed),
    and the first at which it senses a hidden obstacle (None: never)."""
    first = None
    obstacle_at = None
    surprise = ~belief.known_targets | (
        np.abs(truth.growth_rates - belief.rates) > RATE_TOLERANCE * truth.growth_rates)
    surprise &= belief.last_seen < 0
    if surprise.any():
        # line of sight is blocked by every obstacle, known or not: the world decides
        hit = detections(seg[:, 1:], targets[k + 1:k + seg.shape[1], surprise], radius, sight,
                         sensors, _travel(seg, sensors)[:, 1:])
        rows = np.flatnonzero(hit.any(axis=1))
        if rows.size:
            first = k + 1 + int(rows[0])
    hidden = ~belief.known_obstacles
    if hidden.any():
        rows = np.flatnonzero(edge_detections(seg[:, 1:], obstacles[hidden], radius, sensors,
                                              _travel(seg, sensors)[:, 1:]).any(axis=1))
        if rows.size:
            obstacle_at = k + 1 + int(rows[0])
            first = obstacle_at if first is None else min(first, obstacle_at)
    return first, obstacle_at


def _update_belief(truth, belief, world, flown, k, stop, targets, obstacles, radius,
                   sight, sensors=None) -> list[dict[str, Any]]:
    """Learn from the steps ``k+1 .. stop`` flown: detections reveal targets, their
    uncertainty and growth rate; sensed edges reveal obstacles. Returns what was new."""

    dt = truth.mission.time_step
    news: list[dict[str, Any]] = []
    seg = flown[:, k + 1:stop + 1]
    if seg.shape[1] == 0:
        return news
    heads = _travel(flown[:, :stop + 1], sensors)[:, k + 1:stop + 1]  # the flown headings
    hit = detections(seg, targets[k + 1:stop + 1], radius, sight, sensors, heads)  # (S, M)
    seen = hit.any(axis=0)
    if seen.any():
        sensing = world.sensing()
        if world.target_track is not None:  # moving: the track of the steps flown
            sensing = sensing.replace(targets=world.target_track[:flown.shape[1]])
        Q = sensing.history(flown)  # (stop+1, M) true uncertainty
        for i in np.flatnonzero(seen):
            steps = np.flatnonzero(hit[:, i])
            first_step, last_step = k + 1 + int(steps[0]), k + 1 + int(steps[-1])
            true_rate = float(truth.growth_rates[i])
            if not belief.known_targets[i]:
                news.append({"kind": "target", "index": int(i), "time": first_step * dt,
                             "step": first_step})
            elif belief.last_seen[i] < 0 and abs(true_rate - belief.rates[i]) > \
                    RATE_TOLERANCE * true_rate:
                news.append({"kind": "growth_rate", "index": int(i), "time": first_step * dt,
                             "step": first_step, "believed": float(belief.rates[i]),
                             "true": true_rate})
            # observed one step after the last detection (its trapezoid step), when flown
            after = min(last_step + 1, stop)
            belief.known_targets[i] = True
            belief.rates[i] = true_rate
            belief.last_seen[i] = after
            belief.observed[i] = Q[after, i]
    if len(belief.cells):
        belief.explored |= detections(seg, belief.cells, radius, sensing=sensors,
                                      headings=heads).any(axis=0)
    hidden = np.flatnonzero(~belief.known_obstacles)
    if hidden.size:
        edge = edge_detections(seg, obstacles[hidden], radius, sensors, heads)
        for j, o in enumerate(hidden):
            rows = np.flatnonzero(edge[:, j])
            if rows.size:
                step = k + 1 + int(rows[0])
                news.append({"kind": "obstacle", "index": int(o), "time": step * dt,
                             "step": step})
                belief.known_obstacles[o] = True
    return news
