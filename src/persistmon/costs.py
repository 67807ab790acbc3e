"""Cost terms: each gives its value and its exact derivative in the agents' positions.

Every term is a function of the positions ``s_n(t_k)`` alone, so one sensitivity pullback
(:meth:`persistmon.motion.Motion.sensitivity_pullback`) turns any weighted sum of terms into
an exact gradient in the trajectory parameters (pymoo's ``_evaluate(x, out)`` in spirit).
"""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
from numba import njit

from .motion import Motion
from .plugins import GROUPS, Registry, target_of
from .polygons import Shapes, closest_clearance, depth_penalty, from_discs, shape_distance
from .trajectories.base import Array
from .workspace import Workspace, take, work_kw


class CostTerm(ABC):
    """One term of an objective: ``value, dvalue/dpositions`` from positions ``(N, K+1, 2)``."""

    name: str = "term"

    @abstractmethod
    def evaluate(self, problem, positions: Array, gradient: bool) -> tuple[float, Array | None]:
        """The value, and (if ``gradient``) its derivative in the positions."""


@dataclass(frozen=True)
class Coverage(CostTerm):
    """The uncertainty cost ``J = int_0^T sum_m Q_m dt`` (eq. 3.10).

    ``radius_scale`` widens every sensing radius (a continuation: far targets then give a
    gradient signal; 1 is the real problem).
    """

    radius_scale: float = 1.0
    name: str = "uncertainty"

    def evaluate(self, problem, positions, gradient, work: Workspace | None = None,
                 headings=None):
        """J and (if ``gradient``) ``dJ/ds``, ``work``'s array if a workspace is given. A
        model with heading (a camera) sees ``headings`` ``(N, K+1, 2)`` (the curves' unit
        tangents) if given, and then, with ``gradient``, the third value is ``dJ/dh`` (the
        caller pulls it back); else it sees the paths' direction of travel, and ``dJ/ds``
        includes its share."""
        sensing = problem.sensing(self.radius_scale)
        if not gradient:
            return sensing.cost(positions, headings), None
        J, G, GH = sensing.cost_and_gradients(positions, headings, work)
        return (J, G) if GH is None else (J, G, GH)


def obstacle_shapes(problem) -> Shapes:
    """A problem's obstacles as a :class:`~persistmon.polygons.Shapes` pack (its
    ``obstacle_shapes``, else its disc rows ``obstacles``)."""
    shapes = getattr(problem, "obstacle_shapes", None)
    return shapes if shapes is not None else from_discs(problem.obstacles)


def area_shapes(problem) -> Shapes | None:
    """A problem's area (boundary and holes) as a pack, or None for the rectangle."""
    return getattr(problem, "area_shapes", None)


_NO_GRADIENT = np.zeros((0, 0, 2))


def shape_penalty(positions: Array, shapes: Shapes, margin: float, sign: float,
                  gradient: bool) -> tuple[float, Array | None]:
    """``sum_{n,k,s} max(0, margin - c_s(s_{n,k}))^2`` and its derivative in the positions,
    ``c = sign * sd`` the clearance from each shape (docs/model.md#polygon-penalties)."""
    pos = np.ascontiguousarray(positions, dtype=float)
    G = np.zeros_like(pos) if gradient else _NO_GRADIENT
    value = depth_penalty(pos, shapes, float(margin), float(sign), G, gradient)
    return float(value), (G if gradient else None)


@dataclass(frozen=True)
class MissionBoundary(CostTerm):
    """Penalty ``dt sum_{n,k} d_{n,k}^2``, ``d`` how far ``s_n(t_k)`` is outside the mission
    shrunk by ``margin`` (zero inside): keeps trajectories in the mission (section 3.3). A
    mission with a ``boundary`` is that polygon less its holes, ``d = max(0, margin - c)``
    with ``c`` the signed distance inside it (docs/model.md#polygon-penalties)."""

    margin: float = 0.0
    name: str = "boundary"

    def evaluate(self, problem, positions, gradient):
        dt = problem.time_step
        area = area_shapes(problem)
        if area is not None:
            value, G = shape_penalty(positions, area, self.margin, -1.0, gradient)
            return dt * value, (dt * G if gradient else None)
        lo = self.margin
        hi = np.array([problem.width, problem.height]) - self.margin
        below = np.minimum(positions - lo, 0.0)
        above = np.maximum(positions - hi, 0.0)
        viol = below + above
        value = float(dt * np.sum(viol * viol))
        return value, (2.0 * dt * viol if gradient else None)


@njit(cache=True)
def _closest(pos, points, stride, scale):
    """For every point m: the smallest ``||s_{n,k} - w_m|| / scale_n`` over agents and steps,
    and where it is reached (n, k); ``points`` ``(S, M, 2)``, step k's row ``k * stride``."""
    n_agents, n_points, _ = pos.shape
    M = points.shape[1]
    best = np.full(M, np.inf)
    arg_n = np.zeros(M, dtype=np.int64)
    arg_k = np.zeros(M, dtype=np.int64)
    for m in range(M):
        for n in range(n_agents):
            inv = 1.0 / (scale[n] * scale[n])
            for k in range(n_points):
                dx = pos[n, k, 0] - points[k * stride, m, 0]
                dy = pos[n, k, 1] - points[k * stride, m, 1]
                d2 = (dx * dx + dy * dy) * inv
                if d2 < best[m]:
                    best[m] = d2
                    arg_n[m] = n
                    arg_k[m] = k
    return np.sqrt(best), arg_n, arg_k


def closest_approach(positions: Array, points: Array, scale: Array | None = None):
    """``min_{n,k} ||s_{n,k} - w_m|| / scale_n`` for every point, with the argmin ``(n, k)``;
    ``points`` ``(M, 2)``, or ``(K+1, M, 2)`` for points that move (``w_m(t_k)``)."""
    pos = np.ascontiguousarray(positions, dtype=float)
    scale = np.ones(pos.shape[0]) if scale is None else np.asarray(scale, dtype=float)
    pts = np.asarray(points, dtype=float)
    stride = 1 if pts.ndim == 3 else 0
    pts = np.ascontiguousarray(pts if stride else np.reshape(pts, (1, -1, 2)))
    return _closest(pos, pts, stride, scale)


@dataclass(frozen=True)
class NearestPoint(CostTerm):
    """The nearest-point cost (eq. 3.47-3.52): ``sum_m max(0, (D_m / r)^2 - 1/2)^2``, ``D_m``
    the closest approach of any agent to target m over the horizon (distances in units of
    each agent's sensing radius). ``aggregate="worst"`` takes the largest term instead of the
    sum (the thesis prints ``max_m``). The gradient goes through the minimizing step only
    (envelope theorem), exactly the derivative of this discrete minimum where it is unique.
    """

    aggregate: str = "sum"
    name: str = "nearest_point"

    def evaluate(self, problem, positions, gradient):
        tgt = problem.sensed_targets  # (M, 2), or (K+1, M, 2) for moving targets
        D, an, ak = closest_approach(positions, tgt, problem.radius)
        u = np.maximum(0.0, D * D - 0.5)
        terms = u * u
        if self.aggregate == "worst":
            pick = np.array([int(np.argmax(terms))]) if len(terms) else np.array([], dtype=int)
            value = float(terms[pick].sum())
        else:
            pick = np.arange(len(terms))
            value = float(terms.sum())
        if not gradient:
            return value, None
        G = np.zeros_like(positions)
        for m in pick:
            if u[m] > 0.0:
                n, k = an[m], ak[m]
                r = problem.radius[n]
                w = tgt[k, m] if tgt.ndim == 3 else tgt[m]
                G[n, k] += 2.0 * u[m] * 2.0 * (positions[n, k] - w) / (r * r)
        return value, G


@dataclass(frozen=True)
class ObstacleAvoidance(CostTerm):
    """The thesis' obstacle term (eq. 3.53-3.56), generalized to discs and polygons:
    ``sum_o f(D_o / r)``, ``D_o`` the trajectories' closest approach to the edge of obstacle
    o (its signed distance, negative inside; docs/model.md#polygon-penalties),
    ``f(d) = 1 - d^2`` for ``0 <= d < 1``, ``1 + d^2`` inside (our extension, so a path
    inside is pushed out), 0 beyond the sensing radius ``r``. The gradient goes through the
    closest step (as :class:`NearestPoint`'s)."""

    name: str = "obstacle_avoidance"

    def evaluate(self, problem, positions, gradient):
        shapes = obstacle_shapes(problem)
        if shapes.count == 0:
            return 0.0, (np.zeros_like(positions) if gradient else None)
        r = float(np.min(problem.radius))
        pos = np.ascontiguousarray(positions, dtype=float)
        best, an, ak = closest_clearance(pos, shapes, 1.0)
        d = best / r
        value = float(np.sum(np.where(d < 0, 1 + d * d, np.where(d < 1, 1 - d * d, 0.0))))
        if not gradient:
            return value, None
        G = np.zeros_like(positions)
        for o in range(shapes.count):
            if d[o] < 1.0:
                n, k = an[o], ak[o]
                _, gx, gy = shape_distance(pos[n, k, 0], pos[n, k, 1], o, shapes)
                dfdd = 2 * d[o] if d[o] < 0 else -2 * d[o]
                G[n, k, 0] += dfdd / r * gx
                G[n, k, 1] += dfdd / r * gy
        return value, G


@dataclass(frozen=True)
class ObstaclePenalty(CostTerm):
    """Penalty ``dt sum_{n,k,o} max(0, margin - c_o(s_{n,k}))^2``, ``c_o`` the signed distance
    to obstacle o (``||s - c_o|| - R_o`` for a disc, to the edges for a polygon, negative
    inside; docs/model.md#polygon-penalties): zero on a path that keeps ``margin`` from
    every obstacle, growing smoothly inside it."""

    margin: float = 0.0
    name: str = "obstacles"

    def evaluate(self, problem, positions, gradient):
        shapes = obstacle_shapes(problem)
        if shapes.count == 0:
            return 0.0, (np.zeros_like(positions) if gradient else None)
        value, G = shape_penalty(positions, shapes, self.margin, 1.0, gradient)
        dt = problem.time_step
        return dt * value, (dt * G if gradient else None)


@dataclass(frozen=True)
class SeparationPenalty(CostTerm):
    """Penalty ``dt sum_k sum_{n<n'} max(0, d + margin - ||s_n - s_n'||)^2`` for the
    scenario's ``min_separation`` d between agents."""

    distance: float
    margin: float = 0.0
    name: str = "separation"

    def evaluate(self, problem, positions, gradient):
        N = positions.shape[0]
        G = np.zeros_like(positions) if gradient else None
        value = 0.0
        for a in range(N):
            for b in range(a + 1, N):
                rel = positions[a] - positions[b]
                dist = np.hypot(rel[:, 0], rel[:, 1])
                depth = np.maximum(0.0, self.distance + self.margin - dist)
                value += float(np.sum(depth * depth))
                if gradient:
                    safe = np.where(dist > 0, dist, 1.0)
                    g = -(2.0 * depth / safe)[:, None] * rel
                    G[a] += g
                    G[b] -= g
        dt = problem.time_step
        return dt * value, (dt * G if gradient else None)


def acceleration_limits(problem) -> Array | None:
    """Every agent's ``max_acceleration`` (``inf`` where it has none), or None if no agent
    has a limit."""
    scenario = getattr(problem, "scenario", None)
    limits = [getattr(a, "max_acceleration", None) for a in getattr(scenario, "agents", ())]
    if not any(v is not None for v in limits):
        return None
    return np.array([np.inf if v is None else float(v) for v in limits], dtype=float)


def discrete_acceleration(positions: Array, dt: float) -> Array:
    """``a_k = (s_{k+1} - 2 s_k + s_{k-1}) / dt^2`` at the interior steps ``k = 1..K-1``,
    shape ``(N, K-1, 2)``. At constant speed v along a curve of curvature kappa its norm is
    ``v^2 kappa (1 + O(dt^2))``."""
    return (positions[:, 2:] - 2.0 * positions[:, 1:-1] + positions[:, :-2]) / (dt * dt)


def _with_heading(problem, positions: Array) -> tuple[Array, Array]:
    """The positions with, for agents that have a ``start_heading``, the point one step
    behind the start along that heading (``s_{-1} = s_0 - v dt (cos h, sin h)``), so the
    first step's acceleration counts too: a new plan continues the flown heading. Returns
    ``(N, K+2, 2)`` positions and the ``(N, K)`` mask of the accelerations that count."""
    agents = getattr(getattr(problem, "scenario", None), "agents", ())
    N, n_points, _ = positions.shape
    ext = np.empty((N, n_points + 1, 2))
    ext[:, 1:] = positions
    mask = np.ones((N, n_points - 1), dtype=bool)
    for n in range(N):
        heading = getattr(agents[n], "start_heading", None) if n < len(agents) else None
        if heading is None:
            ext[n, 0] = 2.0 * positions[n, 0] - positions[n, 1]  # no acceleration: masked
            mask[n, 0] = False
        else:
            step = agents[n].speed * problem.time_step
            h = np.deg2rad(heading)
            ext[n, 0] = positions[n, 0] - step * np.array([np.cos(h), np.sin(h)])
    return ext, mask


def acceleration_ratio(problem, positions: Array) -> Array | None:
    """``|a_k| / max_acceleration_n`` at every interior step, shape ``(N, K-1)`` (0 for an
    agent without a limit), or None if no agent has a limit; for an agent with a
    ``start_heading``, also at step 0 (first column; 0 without a heading)."""
    limits = acceleration_limits(problem)
    if limits is None:
        return None
    ext, mask = _with_heading(problem, positions)
    a = discrete_acceleration(ext, problem.time_step)
    return np.where(mask, np.hypot(a[..., 0], a[..., 1]), 0.0) / limits[:, None]


@dataclass(frozen=True)
class AccelerationPenalty(CostTerm):
    """Penalty ``dt sum_{n,k} max(0, |a_{n,k}| / a_max_n - (1 - margin))^2`` on the discrete
    acceleration ``a_k = (s_{k+1} - 2 s_k + s_{k-1}) / dt^2`` (interior steps) of every agent
    with a ``max_acceleration`` ``a_max_n``: zero on a plan whose acceleration stays within
    ``(1 - margin) a_max`` at every step. Measured in units of each agent's limit, so agents
    with different limits weigh the same. Exact derivative by the 3-point stencil."""

    margin: float = 0.0
    name: str = "acceleration"

    def evaluate(self, problem, positions, gradient):
        limits = acceleration_limits(problem)
        if limits is None:
            return 0.0, (np.zeros_like(positions) if gradient else None)
        dt = problem.time_step
        ext, mask = _with_heading(problem, positions)
        a = discrete_acceleration(ext, dt)
        norm = np.hypot(a[..., 0], a[..., 1])
        excess = np.where(mask, np.maximum(0.0, norm / limits[:, None] - (1.0 - self.margin)),
                          0.0)
        value = float(dt * np.sum(excess * excess))
        if not gradient:
            return value, None
        # d value / d a_k = 2 dt excess_k / a_max * a_k / |a_k|, nonzero only where |a_k| > 0
        safe = np.where(norm > 0, norm, 1.0)
        ga = (2.0 * dt * excess / (limits[:, None] * safe))[..., None] * a / (dt * dt)
        G = np.zeros_like(ext)
        G[:, 2:] += ga
        G[:, 1:-1] -= 2.0 * ga
        G[:, :-2] += ga
        return value, G[:, 1:]  # the point behind the start is fixed


@dataclass
class ObjectiveValue:
    """One evaluation of an :class:`Objective`: the weighted sum, its gradient in the internal
    parameters, every term's value by name, and the positions and motions it was computed
    on. From an objective built with ``reuse=True``, ``positions`` and ``motions`` are views
    of its workspace, valid until the objective evaluates again (copy what you keep);
    ``value``, ``gradient`` and ``parts`` are always the caller's."""

    value: float
    gradient: Array | None
    parts: dict[str, float]
    positions: Array
    motions: tuple[Motion, ...] = field(repr=False, default=())


def evaluate_terms(problem, terms: Sequence[tuple[float, CostTerm]], z: Array, gradient: bool,
                   work: Workspace | None) -> ObjectiveValue:
    """``sum_i w_i term_i`` at ``z`` and its exact gradient: fly, weigh the terms' position
    gradients, one pullback (terms of weight 0 are skipped). The motions, the positions and
    the intermediates are ``work``'s if given (the same names as
    :meth:`Problem.cost_and_gradient <persistmon.problem.Problem.cost_and_gradient>` uses),
    else fresh; the gradient is always a fresh array."""
    motions = problem.fly(z, work)
    pos = take(work, "positions", (len(motions), problem.steps + 1, 2))
    np.stack([m.position for m in motions], out=pos)
    total = 0.0
    parts: dict[str, float] = {}
    live = [(w, term) for w, term in terms if w != 0.0]
    G = None
    GH = None  # the terms' derivative in the headings (a camera's coverage), if any
    heads = problem.headings(motions) if hasattr(problem, "headings") else None
    if gradient and not (len(live) == 1 and live[0][0] == 1.0):
        G = take(work, "objective_G", pos.shape)
        G.fill(0.0)
    for w, term in live:
        kw = work_kw(term, "evaluate", work)
        if heads is not None and "headings" in inspect.signature(term.evaluate).parameters:
            kw["headings"] = heads
        v, g, *gh = term.evaluate(problem, pos, gradient, **kw)
        parts[term.name] = v
        total += w * v
        if gradient:
            if G is None:  # one term of weight 1: its gradient as it is
                G = g
            else:
                G += w * g
            if gh:
                GH = w * gh[0] if GH is None else GH + w * gh[0]
    if gradient and G is None:  # no live term
        G = take(work, "objective_G", pos.shape)
        G.fill(0.0)
    grad = problem.pullback(motions, G, work, GH) if gradient else None
    return ObjectiveValue(total, grad, parts, pos, motions)


class Objective:
    """``sum_i w_i term_i`` of a :class:`~persistmon.problem.Problem`'s trajectories, with its
    exact gradient in the internal parameters; counts evaluations.

    With ``reuse=True`` (the optimizers' objectives) every evaluation takes its per-step
    arrays from the objective's own :class:`~persistmon.workspace.Workspace` instead of fresh
    memory: the returned positions and motions then live until the next evaluation of this
    objective (see :class:`ObjectiveValue`). Not for two threads at once."""

    def __init__(self, problem, terms: Sequence[tuple[float, CostTerm]], *, reuse: bool = False):
        self.problem = problem
        self.terms = list(terms)
        self.evaluations = 0
        self.work = Workspace() if reuse else None

    def evaluate(self, z: Array, gradient: bool = True) -> ObjectiveValue:
        self.evaluations += 1
        return evaluate_terms(self.problem, self.terms, z, gradient, self.work)

    def value_and_gradient(self, z: Array) -> tuple[float, Array]:
        ev = self.evaluate(z, True)
        return ev.value, ev.gradient


# --------------------------------------------------------------------------------------
# the cost registry: what ``optimize(cost=...)`` and ``--cost`` choose from
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CostSpec:
    """A cost the optimizers can minimize, registered by name (:func:`register_cost`).

    ``make(options, radius_scale)`` builds its :class:`CostTerm` from the cost's options (the
    declared defaults with the caller's over them) and the continuation's sensing-radius
    scale (a cost may ignore it). ``scaled``: the term is in other units than J, so the
    optimizers weigh it to equal J at the start (the penalties are priced in units of J).
    ``alias_of_method``: the name is kept for compatibility only and selects that method
    (deprecated); such an entry has no ``make``."""

    name: str
    description: str
    make: Callable[[Mapping[str, Any], float], CostTerm] | None
    options: Mapping[str, Any] = field(default_factory=dict)
    scaled: bool = True
    alias_of_method: str | None = None

    def term(self, options: Mapping[str, Any] | None = None,
             radius_scale: float = 1.0) -> CostTerm:
        """The cost term, ``options`` over the declared defaults."""
        if self.make is None:
            raise ValueError(f"{self.name!r} is not a cost: use method {self.alias_of_method!r}")
        opts = {k: v for k, v in (options or {}).items() if k in self.options}
        return self.make({**self.options, **opts}, float(radius_scale))


def _adopt_cost(name: str, obj: Any) -> None:
    """Register a cost found by its entry point ``name``: a ``make`` function decorated with
    :func:`register_cost` (whose module was imported before, so the decorator does not run
    again), or a :class:`CostSpec`."""
    spec = obj if isinstance(obj, CostSpec) else getattr(obj, "cost_spec", None)
    if not isinstance(spec, CostSpec):
        raise TypeError(f"expected a function decorated with persistmon.costs.register_cost "
                        f"or a CostSpec, got {obj!r}")
    if spec.name != name:
        raise ValueError(f"it is registered as {spec.name!r}, not as the entry point's name "
                         f"{name!r}")
    COSTS[name] = spec


#: name -> :class:`CostSpec`, in registration order (``--cost``'s choices): the built-ins,
#: and the costs of the ``persistmon.costs`` entry points (looked up when a name is not known
#: yet; :mod:`persistmon.plugins`)
COSTS: Registry[CostSpec] = Registry(GROUPS["costs"], "cost", adopt=_adopt_cost,
                                     target=lambda spec: target_of(spec.make))


def register_cost(name: str, description: str, *, options: Mapping[str, Any] | None = None,
                  scaled: bool = True):
    """Register ``make(options, radius_scale) -> CostTerm`` as the cost ``name`` (the way
    :func:`persistmon.optimize.register` registers a method); ``options`` the option names
    it accepts with their defaults. Outside the package, also declare ``make`` as an entry
    point of the group ``persistmon.costs`` under ``name``, so that every process finds it
    (``docs/extending.md``)."""

    def deco(make):
        spec = CostSpec(name, description, make, MappingProxyType(dict(options or {})), scaled)
        COSTS[name] = spec
        make.cost_spec = spec
        return make

    return deco


@register_cost("uncertainty", "J, the integral of the total uncertainty (eq. 3.10)",
               scaled=False)
def _uncertainty(options: Mapping[str, Any], radius_scale: float) -> CostTerm:
    return Coverage(radius_scale)


@register_cost("nearest-point", "how close the agents come to each target, summed "
                                "(eq. 3.47-3.52; option aggregate='worst': the largest)",
               options={"aggregate": "sum"})
def _nearest_point(options: Mapping[str, Any], radius_scale: float) -> CostTerm:
    aggregate = str(options["aggregate"])
    if aggregate not in ("sum", "worst"):
        raise ValueError(f"option aggregate must be 'sum' or 'worst' (got {aggregate!r})")
    return NearestPoint(aggregate)


#: section 5.2's one-target-at-a-time update was once offered as a cost; it is an update
#: rule (the method ``point-to-point``), and the cost name stays only as a deprecated alias
COSTS["point-to-point"] = CostSpec(
    "point-to-point", "deprecated alias of --method point-to-point (an update rule, not a "
                      "cost)", None, MappingProxyType({}), False, "point-to-point")


def cost_names() -> list[str]:
    """The registered costs (deprecated aliases left out)."""
    return [n for n, c in COSTS.items() if c.alias_of_method is None]


def inside_mission(problem, positions: Array, tol: float = 1e-9) -> tuple[bool, float]:
    """Whether every position lies in the mission (the rectangle, or the boundary polygon
    less its holes), and the worst violation (the largest distance outside)."""
    area = area_shapes(problem)
    if area is not None:
        best, _, _ = closest_clearance(np.ascontiguousarray(positions, dtype=float), area, -1.0)
        worst = float(max(-best[0], 0.0)) if positions.size else 0.0
        return worst <= tol, worst
    hi = np.array([problem.width, problem.height])
    worst = float(max(np.max(-positions), np.max(positions - hi), 0.0))
    return worst <= tol, worst


def min_obstacle_clearance(problem, positions: Array) -> float | None:
    """The smallest distance from any agent at any step to any obstacle's edge (negative:
    inside), or None without obstacles; discs and polygons alike (their signed distance)."""
    shapes = obstacle_shapes(problem)
    if shapes.count == 0:
        return None
    best, _, _ = closest_clearance(np.ascontiguousarray(positions, dtype=float), shapes, 1.0)
    return float(np.min(best))


def min_agent_separation(positions: Array) -> float | None:
    """The smallest distance between two agents at the same step, or None for one agent."""
    N = positions.shape[0]
    if N < 2:
        return None
    best = np.inf
    for a in range(N):
        for b in range(a + 1, N):
            best = min(best, float(np.min(np.linalg.norm(positions[a] - positions[b], axis=1))))
    return best


#: how far above 1 the acceleration ratio may be and still count as feasible (round-off of
#: the second difference, ~1e-16 / dt^2 relative)
ACCELERATION_TOLERANCE = 1e-6


def max_acceleration_ratio(problem, positions: Array) -> float | None:
    """The largest ``|a_k| / max_acceleration_n`` over agents with a limit and interior
    steps, or None if no agent has a limit."""
    ratio = acceleration_ratio(problem, positions)
    if ratio is None:
        return None
    return float(np.max(ratio)) if ratio.size else 0.0


def feasibility(problem, positions: Array) -> dict:
    """What a returned plan must satisfy, checked on every simulation step: inside the
    mission (its boundary polygon, out of its holes), outside every obstacle (disc or
    polygon), agents apart by ``min_separation``, and (agents with a ``max_acceleration``)
    the discrete acceleration within the limit at every interior step."""
    inside, worst = inside_mission(problem, positions)
    clearance = min_obstacle_clearance(problem, positions)
    separation = min_agent_separation(positions)
    clear = clearance is None or clearance >= 0.0
    need = problem.min_separation
    apart = need <= 0 or separation is None or separation >= need
    ratio = max_acceleration_ratio(problem, positions)
    flyable = ratio is None or ratio <= 1.0 + ACCELERATION_TOLERANCE
    violated = [name for name, ok in (("mission", inside), ("obstacles", clear),
                                      ("separation", apart), ("acceleration", flyable))
                if not ok]
    return {"inside_mission": inside, "max_outside": worst,
            "min_obstacle_clearance": clearance, "obstacles_clear": clear,
            "min_separation": problem.min_separation or None,
            "min_agent_separation": separation, "separation_ok": apart,
            "max_acceleration_ratio": ratio, "acceleration_ok": flyable,
            "violated": violated, "feasible": not violated}
