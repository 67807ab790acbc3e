"""The frozen dataclasses a scenario is made of: the mission, its targets (and how they move),
agents and obstacles, and the :class:`Scenario` that holds them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any

import numpy as np

from ..frame import IDENTITY, Frame
from ..sensing import LINEAR, SensingModel


@dataclass(frozen=True)
class Mission:
    """The mission: the rectangle ``[0, width] x [0, height]`` (or, with a ``boundary``, that
    polygon less its ``holes``, the rectangle its bounding box), horizon ``T`` and step
    ``dt``."""

    width: float
    height: float
    horizon: float
    time_step: float = 0.01
    #: the smallest distance every pair of agents keeps at every step (0: none)
    min_separation: float = 0.0
    #: the area's outline ``((x, y), ...)`` in the planning frame (a simple polygon inside
    #: ``[0, width] x [0, height]``), or None for the whole rectangle
    boundary: tuple[tuple[float, float], ...] | None = None
    #: holes in the area (no-go zones cut out of it), each an outline like ``boundary``
    holes: tuple[tuple[tuple[float, float], ...], ...] = ()

    @property
    def steps(self) -> int:
        """K = round(T / dt): positions are at ``t_k = k dt`` for ``k = 0..K``."""
        return int(round(self.horizon / self.time_step))


@dataclass(frozen=True)
class TargetMotion:
    """How a target moves; its position at ``t = 0`` is the target's ``(x, y)``.

    * ``kind="linear"``: at constant ``velocity`` ``(vx, vy)``, bouncing off the mission's
      edges (each coordinate reflects like a billiard ball: a triangle wave in ``t``);
    * ``kind="circle"``: around ``center`` ``(cx, cy)`` on the circle through ``(x, y)``,
      once every ``|period|`` seconds, counter-clockwise for ``period > 0`` and clockwise for
      ``period < 0``.

    Positions are closed-form functions of time (:meth:`positions`), so the simulation, J and
    its gradient in the agents' parameters account for the motion exactly.
    """

    kind: str
    velocity: tuple[float, float] = (0.0, 0.0)
    center: tuple[float, float] = (0.0, 0.0)
    period: float = 0.0

    def positions(self, x: float, y: float, times, width: float, height: float) -> np.ndarray:
        """Positions ``(len(times), 2)`` of a target that is at ``(x, y)`` at ``t = 0``."""
        t = np.asarray(times, dtype=float).reshape(-1)
        if self.kind == "linear":
            return np.stack([_bounce(x + self.velocity[0] * t, width),
                             _bounce(y + self.velocity[1] * t, height)], axis=-1)
        if self.kind == "circle":
            cx, cy = self.center
            radius = math.hypot(x - cx, y - cy)
            angle = math.atan2(y - cy, x - cx) + (2.0 * math.pi / self.period) * t
            return np.stack([cx + radius * np.cos(angle), cy + radius * np.sin(angle)], axis=-1)
        raise ValueError(f"unknown target motion kind {self.kind!r}")


def _bounce(u: np.ndarray, length: float) -> np.ndarray:
    """An unbounded coordinate ``u`` folded into ``[0, length]`` by reflection at both ends
    (the triangle wave of period ``2 length``); exactly ``u`` where it is inside already."""
    folded = length - np.abs(np.mod(u, 2.0 * length) - length)
    return np.where((u >= 0.0) & (u <= length), u, folded)


@dataclass(frozen=True)
class Target:
    """A point of interest ``w_m = (x, y)`` with growth rate ``A_m`` and ``Q_m(0)``; with a
    ``motion``, ``(x, y)`` is where it is at ``t = 0``."""

    x: float
    y: float
    growth_rate: float
    initial: float
    motion: TargetMotion | None = None
    #: False: the planner does not know of the target until an agent detects it
    known: bool = True
    #: the growth rate the planner assumes until it detects the target (None: the true one)
    believed_growth_rate: float | None = None

    @property
    def belief_growth_rate(self) -> float:
        """What the planner assumes ``growth_rate`` is before it detects the target."""
        return self.growth_rate if self.believed_growth_rate is None else self.believed_growth_rate

    def advanced(self, time: float, width: float, height: float) -> Target:
        """The target as it is at ``time``: a target whose motion, started then, continues
        this one's (its ``(x, y)`` moved, a bouncing velocity's signs after the reflections)."""
        if self.motion is None or time == 0.0:
            return self
        motion = self.motion
        x, y = motion.positions(self.x, self.y, [time], width, height)[0]
        if motion.kind == "linear":
            velocity = []
            for start, v, length in ((self.x, motion.velocity[0], width),
                                     (self.y, motion.velocity[1], height)):
                bounces = math.floor((start + v * time) / length)
                velocity.append(-v if bounces % 2 else v)
            motion = replace(motion, velocity=(float(velocity[0]), float(velocity[1])))
        return replace(self, x=float(x), y=float(y), motion=motion)


@dataclass(frozen=True)
class Agent:
    """An agent: sensing radius ``r_n``, speed ``v_n`` and its trajectory family.

    ``options`` are the family's own settings (``order``, ``control_points``, ...);
    ``initial`` optional starting parameters by public name.
    """

    sensing_radius: float
    speed: float = 1.0
    trajectory: str = "fourier"
    options: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    initial: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))
    #: the largest acceleration the agent can make, ``v^2 kappa`` on its curve (None: no limit)
    max_acceleration: float | None = None
    #: where the agent is at t = 0: its curve is translated to begin there (None: free)
    start: tuple[float, float] | None = None
    #: with ``start`` and ``max_acceleration``: the direction of flight just before t = 0 in
    #: degrees; the first step then turns no faster than the limit allows
    start_heading: float | None = None
    #: the detection model (:mod:`persistmon.sensing`): ``[[agents]].sensing``, else the
    #: team's ``[sensing]`` default, else the thesis' linear one
    sensing: SensingModel = LINEAR

    @property
    def sensing_model(self) -> str:
        """The name of :attr:`sensing` (what the deprecated key ``sensing_model`` gave)."""
        return self.sensing.name

    def __reduce__(self):
        # MappingProxyType does not pickle; worker processes need scenarios
        return (_make_agent, (self.sensing_radius, self.speed, self.trajectory,
                              dict(self.options), dict(self.initial), self.max_acceleration,
                              self.start, self.start_heading, self.sensing))


def _make_agent(sensing_radius, speed, trajectory, options, initial,
                max_acceleration=None, start=None, start_heading=None,
                sensing=LINEAR) -> Agent:
    return Agent(sensing_radius, speed, trajectory, MappingProxyType(options),
                 MappingProxyType(initial), max_acceleration, start, start_heading,
                 sensing)


def model_table(model: SensingModel) -> dict[str, Any]:
    """The table ``{model = NAME, PARAMETER = VALUE, ...}`` that
    :func:`~persistmon.sensing.make_model` builds ``model`` from (the inverse of the
    ``sensing`` schema): a camera's ``half_angle``, ``range_model`` and its range model's
    parameters, any other model's own parameters."""
    range_model = getattr(model, "range_model", None)
    if isinstance(range_model, SensingModel):
        return {"model": model.name, "half_angle": float(model.half_angle),
                "range_model": range_model.name, **dict(range_model.params)}
    return {"model": model.name, **dict(model.params)}


@dataclass(frozen=True)
class Obstacle:
    """A disc (``x``, ``y``, ``radius``) or a polygon (``polygon``) the agents must not enter."""

    x: float
    y: float
    radius: float
    #: False: the planner does not know of the obstacle until an agent senses its edge
    known: bool = True
    #: the outline ``((x, y), ...)`` of a polygonal obstacle in the planning frame, or None for
    #: a disc (for a polygon, ``x, y`` is its centroid and ``radius`` the largest distance
    #: from there to a vertex: a disc that holds it)
    polygon: tuple[tuple[float, float], ...] | None = None


@dataclass(frozen=True)
class Scenario:
    """A whole mission description; build it with :func:`load_scenario` or directly."""

    mission: Mission
    targets: tuple[Target, ...]
    agents: tuple[Agent, ...]
    reduction_rate: float
    obstacles: tuple[Obstacle, ...] = ()
    #: a target behind an obstacle is not detected (``[sensing] line_of_sight = true``)
    line_of_sight: bool = False
    name: str = "scenario"
    description: str = ""
    #: the file it was read from, if any (used in messages and results)
    source: str | None = None
    #: how the scenario's coordinates map to the planning frame (persistmon.frame): the
    #: identity, a shift, or a projection of longitude and latitude
    frame: Frame = IDENTITY

    @property
    def target_positions(self) -> np.ndarray:
        """Target coordinates, shape ``(M, 2)``."""
        return np.array([[t.x, t.y] for t in self.targets], dtype=float).reshape(-1, 2)

    @property
    def moving_targets(self) -> bool:
        """Whether any target has a ``motion``."""
        return any(t.motion is not None for t in self.targets)

    def target_positions_at(self, times) -> np.ndarray:
        """Target coordinates at ``times``, shape ``(len(times), M, 2)`` (a static target
        stays at its ``(x, y)``)."""
        t = np.asarray(times, dtype=float).reshape(-1)
        out = np.empty((t.size, len(self.targets), 2))
        m = self.mission
        for i, target in enumerate(self.targets):
            if target.motion is None:
                out[:, i] = (target.x, target.y)
            else:
                out[:, i] = target.motion.positions(target.x, target.y, t, m.width, m.height)
        return out

    @property
    def obstacle_array(self) -> np.ndarray:
        """Obstacles as rows ``(x, y, radius)``, shape ``(O, 3)``."""
        return np.array([[o.x, o.y, o.radius] for o in self.obstacles], dtype=float).reshape(-1, 3)

    @property
    def growth_rates(self) -> np.ndarray:
        return np.array([t.growth_rate for t in self.targets], dtype=float)

    @property
    def initial_uncertainty(self) -> np.ndarray:
        return np.array([t.initial for t in self.targets], dtype=float)
