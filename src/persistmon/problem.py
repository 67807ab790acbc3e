"""The monitoring problem as a function of one flat parameter vector.

:class:`Problem` ties a :class:`~persistmon.scenario.Scenario` to one trajectory family per
agent and lays their parameters end to end: agent 0's, then agent 1's, ... It works in the
families' *internal* coordinates ``z`` (what optimizers see); :meth:`to_public` and
:meth:`to_internal` convert to the *public* ones ``x`` of the Python API and the results.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from . import workspace
from .errors import ScenarioError
from .motion import Motion, fly
from .parallel import run_each
from .polygons import area_shapes, obstacle_shapes
from .scenario import Scenario
from .sensing import SensingModel, make_model
from .trajectories import TrajectoryFamily, make_family
from .trajectories.base import Array
from .uncertainty import (
    cost_and_gradients,
    cost_from_positions,
    per_target_gradients,
    uncertainty_history,
)
from .workspace import Workspace, take


def agent_model(agent) -> SensingModel:
    """An agent's detection model: its ``sensing`` (a
    :class:`~persistmon.sensing.SensingModel`, the scenario's ``[[agents]].sensing`` or the
    team's default) where it has one, else the model its ``sensing_model`` names."""
    model = getattr(agent, "sensing", None)
    if isinstance(model, SensingModel):
        return model
    return make_model(getattr(agent, "sensing_model", "linear"))


def _part(work: Workspace | None, n: int) -> Workspace | None:
    """Agent ``n``'s part of ``work`` (its own names, for a thread of its own)."""
    return None if work is None else work.part(f"agent{n}")


@dataclass(frozen=True)
class Sensing:
    """What J of a set of positions depends on besides them (:meth:`Problem.sensing`): the
    targets (``(M, 2)``, or ``(K+1, M, 2)`` when they move), their growth rates, the
    reduction rate B, Q(0), every agent's sensing radius and model, the time step, and the
    obstacles that block the line of sight (or None). Its methods are J, Q, and their
    gradients of positions ``(N, K+1, 2)`` (:mod:`persistmon.uncertainty`); ``headings`` the
    agents' unit headings where a model needs them (None: the direction of travel)."""

    targets: Array
    growth: Array
    reduction: float
    initial: Array
    radius: Array
    time_step: float
    obstacles: Any
    models: tuple[SensingModel, ...]

    def replace(self, **changes: Any) -> Sensing:
        """A copy with some fields changed (a run's own time step, the targets' flown track)."""
        return dataclasses.replace(self, **changes)

    def _args(self) -> tuple:
        return (self.targets, self.growth, self.reduction, self.initial, self.radius,
                self.time_step)

    def arguments(self) -> tuple[tuple, dict[str, Any]]:
        """``(args, keywords)`` of :mod:`persistmon.uncertainty`'s functions after the
        positions, for calling them directly: ``cost_from_positions(pos, *args, **kw)``."""
        return self._args(), {"obstacles": self.obstacles, "sensing": self.models}

    def cost(self, positions: Array, headings: Array | None = None) -> float:
        """J of the positions."""
        return cost_from_positions(positions, *self._args(), obstacles=self.obstacles,
                                   sensing=self.models, headings=headings)

    def cost_and_gradients(self, positions: Array, headings: Array | None = None,
                           work: Workspace | None = None):
        """``(J, dJ/ds, dJ/dh)`` (:func:`persistmon.uncertainty.cost_and_gradients`)."""
        return cost_and_gradients(positions, *self._args(), obstacles=self.obstacles, work=work,
                                  sensing=self.models, headings=headings)

    def per_target_gradients(self, positions: Array, headings: Array | None = None):
        """Every target's ``(dJ_m/ds, dJ_m/dh)``
        (:func:`persistmon.uncertainty.per_target_gradients`)."""
        return per_target_gradients(positions, *self._args(), obstacles=self.obstacles,
                                    sensing=self.models, headings=headings)

    def history(self, positions: Array, headings: Array | None = None) -> Array:
        """Q of every target at every step ``(K+1, M)``."""
        return uncertainty_history(positions, *self._args(), obstacles=self.obstacles,
                                   sensing=self.models, headings=headings)


@dataclass(frozen=True)
class Evaluation:
    """Everything one evaluation of the cost computed."""

    cost: float
    gradient: Array | None  # internal coordinates
    motions: tuple[Motion, ...]

    @property
    def positions(self) -> Array:
        return np.stack([m.position for m in self.motions])


class Problem:
    """The cost ``J(z)`` of a scenario and its exact gradient, ``z`` the stacked parameters."""

    def __init__(self, scenario: Scenario):
        self.scenario = scenario
        src = scenario.source or scenario.name
        families: list[TrajectoryFamily] = []
        for i, agent in enumerate(scenario.agents):
            try:
                family = make_family(agent.trajectory, dict(agent.options))
            except ValueError as exc:
                raise ScenarioError(f"{src}: agents[{i}].{exc}") from None
            if agent.start is not None:  # the curve begins where the agent is
                family = family.pinned(agent.start)
            families.append(family)
        self.families = tuple(families)
        sizes = [f.size for f in self.families]
        edges = np.concatenate([[0], np.cumsum(sizes)]).astype(int)
        self.slices = tuple(slice(int(a), int(b))
                            for a, b in zip(edges[:-1], edges[1:], strict=True))
        self.size = int(edges[-1])
        m = scenario.mission
        self.width, self.height = float(m.width), float(m.height)
        self.time_step = float(m.time_step)
        self.steps = m.steps
        self.times = np.arange(self.steps + 1) * self.time_step
        self.targets = scenario.target_positions  # (M, 2): where the targets are at t = 0
        #: moving targets: their positions at every step ``(K+1, M, 2)``; None if all static
        self.target_track = (scenario.target_positions_at(self.times)
                             if scenario.moving_targets else None)
        self.growth = scenario.growth_rates
        self.initial_q = scenario.initial_uncertainty
        self.reduction = float(scenario.reduction_rate)
        self.radius = np.array([a.sensing_radius for a in scenario.agents], dtype=float)
        #: every agent's detection model (:mod:`persistmon.sensing`), with its radius
        sensors = []
        for i, agent in enumerate(scenario.agents):
            try:
                sensors.append(agent_model(agent))
            except ValueError as exc:  # a model named without its required parameters
                raise ScenarioError(f"{src}: agents[{i}].sensing_model: {exc}") from None
        self.sensors: tuple[SensingModel, ...] = tuple(sensors)
        self.speed = np.array([a.speed for a in scenario.agents], dtype=float)
        #: every obstacle as a disc ``(O, 3)`` (a polygon as the disc that holds it, see
        #: :class:`~persistmon.scenario.Obstacle`)
        self.obstacles = scenario.obstacle_array
        #: obstacles that block sensing (line of sight) as discs, or None
        self.sight = self.obstacles if scenario.line_of_sight and len(self.obstacles) else None
        #: the obstacles' exact shapes (discs and polygons) for the penalties, feasibility
        #: and line of sight (:mod:`persistmon.polygons`)
        self.obstacle_shapes = obstacle_shapes(scenario.obstacles)
        #: the mission area's boundary and holes, or None for the rectangle
        self.area_shapes = area_shapes(m)
        #: :attr:`obstacle_shapes` if they block sensing, else None
        self.sight_shapes = self.obstacle_shapes if self.sight is not None else None
        self.min_separation = float(m.min_separation)

    def sensing(self, radius_scale: float = 1.0) -> Sensing:
        """What J of positions depends on besides them (:class:`Sensing`), with the sensing
        radii scaled by ``radius_scale`` (the continuation's widened radius)."""
        return Sensing(self.sensed_targets, self.growth, self.reduction, self.initial_q,
                       self.radius * radius_scale, self.time_step, self.sight_shapes,
                       self.sensors)

    @property
    def uses_heading(self) -> bool:
        """Whether some agent's model depends on its heading (a camera)."""
        return any(m.uses_heading for m in self.sensors)

    def headings(self, motions: tuple[Motion, ...]) -> Array | None:
        """The agents' unit headings ``(N, K+1, 2)`` (each curve's unit tangent,
        :attr:`~persistmon.motion.Motion.heading`) if some model needs them, else None: the
        ``headings`` of :mod:`persistmon.uncertainty`'s functions."""
        if not self.uses_heading:
            return None
        return np.stack([m.heading for m in motions])

    @property
    def sensed_targets(self) -> Array:
        """The targets as the sensing sees them: ``(M, 2)``, or ``(K+1, M, 2)`` when they move."""
        return self.targets if self.target_track is None else self.target_track

    # -- names, bounds, coordinates -----------------------------------------------------
    @property
    def names(self) -> list[str]:
        """Internal parameter names, ``agent{n}.{name}``."""
        return [f"agent{n}.{p}" for n, f in enumerate(self.families) for p in f.names]

    @property
    def public_names(self) -> list[str]:
        """Public parameter names, ``agent{n}.{name}``."""
        return [f"agent{n}.{p}" for n, f in enumerate(self.families) for p in f.get_public_names()]

    def check_public(self, x: object) -> Array:
        """``x`` as this problem's public parameter vector (float64, shape ``(n,)``, ``n =
        len(public_names)``), refused with a ``ValueError`` naming the first bad parameter."""
        arr = np.asarray(x)
        if arr.dtype.kind not in "iuf":
            try:
                if arr.dtype.kind in "bcUSV":
                    raise TypeError(f"dtype {arr.dtype}")
                arr = arr.astype(float)
            except (TypeError, ValueError) as exc:
                raise ValueError(f"parameters must be real numbers ({exc})") from None
        arr = arr.astype(float, copy=False)
        n = len(self.public_names)
        if arr.shape != (n,):
            raise ValueError(f"parameters must have shape ({n},), one value per "
                             f"parameter_names entry (got shape {arr.shape})")
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            i = int(bad[0])
            more = f"; {bad.size} values are not" if bad.size > 1 else ""
            raise ValueError(f"parameter {self.public_names[i]} (index {i}) must be finite "
                             f"(got {float(arr[i])!r}){more}")
        return arr

    def bounds(self) -> tuple[Array, Array]:
        lo, hi = zip(*(f.bounds(self.width, self.height) for f in self.families), strict=True)
        return np.concatenate(lo), np.concatenate(hi)

    def split(self, z: Array) -> list[Array]:
        z = np.asarray(z, dtype=float)
        if z.shape != (self.size,):
            raise ValueError(f"expected {self.size} parameters, got shape {z.shape}")
        return [z[s] for s in self.slices]

    def to_public(self, z: Array) -> Array:
        pairs = zip(self.families, self.split(z), strict=True)
        return np.concatenate([f.to_public(p) for f, p in pairs])

    def to_internal(self, x: Array) -> Array:
        pairs = zip(self.families, self.split(x), strict=True)
        return np.concatenate([f.to_internal(p) for f, p in pairs])

    def gradient_to_public(self, x: Array, grad_z: Array) -> Array:
        """Chain rule ``dJ/dx = (dz/dx)^T dJ/dz``."""
        parts = [f.internal_jacobian(p).T @ g
                 for f, p, g in zip(self.families, self.split(x), self.split(grad_z), strict=True)]
        return np.concatenate(parts)

    # -- starts -------------------------------------------------------------------------
    def initial(self, seed: int | np.random.Generator | None = 0,
                use_scenario: bool = True) -> Array:
        """A seeded start (internal ``z``): each family's random default inside the mission,
        with the scenario's ``initial`` values (public names) put over it unless
        ``use_scenario`` is False (random starts of a multi-start)."""
        rng = np.random.default_rng(seed)
        parts = []
        for fam, agent in zip(self.families, self.scenario.agents, strict=True):
            given = agent.initial if use_scenario else {}
            for _ in range(100):
                z = fam.default(self.width, self.height, rng)
                if given:
                    x = fam.to_public(z)
                    names = fam.get_public_names()
                    for key, value in given.items():
                        x[names.index(key)] = float(value)
                    z = fam.to_internal(x)
                if given or self._inside(fam, z):
                    break
            parts.append(z)
        return np.concatenate(parts)

    def _inside(self, fam: TrajectoryFamily, z: Array, samples: int = 2048) -> bool:
        extent = 1.0 if fam.period is not None else 4.0
        c = fam.curve(z, np.linspace(0.0, extent, samples), 0)
        return bool(np.all((c >= 0) & (c <= [self.width, self.height])))

    # -- evaluation ---------------------------------------------------------------------
    def fly(self, z: Array, work: Workspace | None = None) -> tuple[Motion, ...]:
        """Every agent's :class:`~persistmon.motion.Motion` (the agents side by side on
        :func:`persistmon.parallel.threads` threads; the same result for any number), its
        arrays ``work``'s if given (valid until it is used again)."""
        jobs = [(f, p, float(v), self.time_step, self.steps, _part(work, n))
                for n, (f, p, v) in enumerate(zip(self.families, self.split(z), self.speed,
                                                  strict=True))]
        return tuple(run_each(fly, jobs))

    def positions(self, z: Array) -> Array:
        """Agent positions at ``t_k = k dt``, shape ``(N, K+1, 2)``."""
        return np.stack([m.position for m in self.fly(z)])

    def evaluate(self, z: Array, gradient: bool = True) -> Evaluation:
        """J, its gradient (if ``gradient``) and the motions, all the caller's."""
        return self._evaluate(z, gradient, None)

    def _evaluate(self, z: Array, gradient: bool, work: Workspace | None) -> Evaluation:
        motions = self.fly(z, work)
        pos = take(work, "positions", (len(motions), self.steps + 1, 2))
        np.stack([m.position for m in motions], out=pos)
        sensing = self.sensing()
        heads = self.headings(motions)
        if not gradient:
            return Evaluation(sensing.cost(pos, heads), None, motions)
        J, G, GH = sensing.cost_and_gradients(pos, heads, work)
        return Evaluation(J, self.pullback(motions, G, work, GH), motions)

    def pullback(self, motions: tuple[Motion, ...], G: Array,
                 work: Workspace | None = None, GH: Array | None = None) -> Array:
        """The gradient in ``z`` of a cost whose gradient in the positions is ``G`` (and in the
        headings :meth:`headings` ``GH``, if not None; the agents side by side, as
        :meth:`fly`; intermediates from ``work`` if given)."""
        jobs = [(m, G[n], _part(work, n), None if GH is None else GH[n])
                for n, m in enumerate(motions)]
        return np.concatenate(run_each(Motion.sensitivity_pullback, jobs))

    def per_target_gradients(self, motions: tuple[Motion, ...]) -> Array:
        """``grad J_m`` for every target m (internal coordinates), shape ``(M, P)``, of the
        flown ``motions`` (thesis eq. 3.57, sec. 5.2), headings included."""
        pos = np.stack([m.position for m in motions])
        parts = self.sensing().per_target_gradients(pos, self.headings(motions))
        return np.stack([self.pullback(motions, G, None, GH) for G, GH in parts])

    def cost(self, z: Array) -> float:
        """J at ``z`` (its intermediates in the calling thread's workspace)."""
        return self._evaluate(z, False, workspace.local()).cost

    def cost_and_gradient(self, z: Array) -> tuple[float, Array]:
        """J and its exact gradient at ``z`` (the intermediates in the calling thread's
        :class:`~persistmon.workspace.Workspace`: no per-call allocation of the per-step
        arrays)."""
        ev = self._evaluate(z, True, workspace.local())
        return ev.cost, ev.gradient

    def uncertainty(self, z: Array) -> Array:
        """Q of every target at every step, shape ``(K+1, M)``."""
        motions = self.fly(z)
        return self.sensing().history(np.stack([m.position for m in motions]),
                                      self.headings(motions))
