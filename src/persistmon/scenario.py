"""Scenarios: frozen dataclasses, and TOML loading with validation (schema version 1).

Every error is a :class:`~persistmon.errors.ScenarioError` whose one-line message names the
file and the field, e.g. ``mission.toml: agents[1].sensing_radius must be > 0 (got -1.0)``.
"""

from __future__ import annotations

import math
import numbers
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from importlib.resources import files
from pathlib import Path
from types import MappingProxyType
from typing import Any, NoReturn

import numpy as np

from .errors import ScenarioError
from .trajectories import FAMILIES


@dataclass(frozen=True)
class Mission:
    """The mission: the rectangle ``[0, width] x [0, height]``, horizon ``T`` and step ``dt``."""

    width: float
    height: float
    horizon: float
    time_step: float = 0.01
    #: the smallest distance every pair of agents keeps at every step (0: none)
    min_separation: float = 0.0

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

    def __reduce__(self):
        # MappingProxyType does not pickle; worker processes need scenarios
        return (_make_agent, (self.sensing_radius, self.speed, self.trajectory,
                              dict(self.options), dict(self.initial), self.max_acceleration,
                              self.start, self.start_heading))


def _make_agent(sensing_radius, speed, trajectory, options, initial,
                max_acceleration=None, start=None, start_heading=None) -> Agent:
    return Agent(sensing_radius, speed, trajectory, MappingProxyType(options),
                 MappingProxyType(initial), max_acceleration, start, start_heading)


@dataclass(frozen=True)
class Obstacle:
    """A disc the agents must not enter."""

    x: float
    y: float
    radius: float
    #: False: the planner does not know of the obstacle until an agent senses its edge
    known: bool = True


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


# -- loading ---------------------------------------------------------------------------------

#: the known keys of each table, in the order they are listed in messages
TOP_KEYS = ("name", "description", "mission", "uncertainty", "sensing", "targets",
            "target_grid", "agents", "obstacles")
MISSION_KEYS = ("width", "height", "horizon", "time_step", "min_separation")
SENSING_KEYS = ("line_of_sight",)
UNCERTAINTY_KEYS = ("growth_rate", "reduction_rate", "initial")
TARGET_KEYS = ("x", "y", "growth_rate", "initial", "motion", "known", "believed_growth_rate")
MOTION_KEYS = {"linear": ("kind", "velocity"), "circle": ("kind", "center", "period")}
GRID_KEYS = ("x", "y", "shape")
AGENT_KEYS = ("sensing_radius", "speed", "trajectory", "initial", "max_acceleration", "start",
              "start_heading")
OBSTACLE_KEYS = ("x", "y", "radius", "known")

DEFAULT_SCENARIO = "thesis-multi-agent.toml"

_REQUIRED = object()
_NO_VALUE = object()


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file (schema version 1).

    Messages name the file by ``path`` as given; ``Scenario.name`` defaults to the file's stem
    and ``Scenario.source`` is ``str(path)``.

    Raises:
        ScenarioError: the file cannot be read, is not TOML, or a field is wrong.
    """
    source = str(path)
    try:
        raw = Path(path).read_bytes()
    except OSError as exc:
        _raise(f"{source}: cannot read scenario file ({exc.strerror or exc})")
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        _raise(f"{source}: invalid TOML: not UTF-8 text ({exc})")
    except tomllib.TOMLDecodeError as exc:
        _raise(f"{source}: invalid TOML: {exc}")
    return _parse(data, source, source=source, default_name=Path(path).stem)


def parse_scenario(data: Mapping[str, Any], source: str | None = None) -> Scenario:
    """Validate an already-parsed TOML mapping (schema version 1).

    Args:
        data: the mapping, as ``tomllib`` gives it.
        source: names the data in error messages (``"<scenario>"`` if ``None``) and is kept as
            ``Scenario.source``. ``Scenario.name`` defaults to ``"scenario"``.
    """
    where = "<scenario>" if source is None else source
    return _parse(data, where, source=source, default_name="scenario")


def default_scenario_path() -> Path:
    """The packaged thesis scenario (two agents, 25 targets; thesis section 5.3)."""
    resource = files("persistmon") / "scenarios" / DEFAULT_SCENARIO
    return resource if isinstance(resource, Path) else Path(str(resource))


def load_default_scenario() -> Scenario:
    """Load :func:`default_scenario_path`."""
    return load_scenario(default_scenario_path())


# -- validation helpers --------------------------------------------------------------------------

def _raise(message: str) -> NoReturn:
    """Raise a :class:`ScenarioError` whose message is one line."""
    raise ScenarioError(" ".join(message.splitlines())) from None


def _show(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


class _Checker:
    """Builds one-line messages ``<where>: <field path> <problem> (got <value>)``."""

    def __init__(self, where: str):
        self.where = where

    def fail(self, path: str, problem: str, value: Any = _NO_VALUE) -> NoReturn:
        got = "" if value is _NO_VALUE else f" (got {_show(value)})"
        _raise(f"{self.where}: {path} {problem}{got}")

    def table(self, value: Any, path: str) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            self.fail(path, "must be a table", value)
        return value

    def tables(self, value: Any, path: str) -> list[Mapping[str, Any]]:
        if not isinstance(value, list | tuple):
            self.fail(path, f"must be an array of tables ([[{path}]])", value)
        return [self.table(item, f"{path}[{i}]") for i, item in enumerate(value)]

    def known(self, table: Mapping[str, Any], path: str, known: tuple[str, ...]) -> None:
        for key in table:
            if key not in known:
                self.fail(_join(path, str(key)),
                          f"is not a known field (known: {', '.join(known)})")

    def number(self, table: Mapping[str, Any], path: str, key: str,
               default: Any = _REQUIRED) -> float:
        full = _join(path, key)
        if key not in table:
            if default is _REQUIRED:
                self.fail(full, "is required")
            return float(default)
        return self.as_number(table[key], full)

    def as_number(self, value: Any, path: str) -> float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            self.fail(path, "must be a number", value)
        if not math.isfinite(value):
            self.fail(path, "must be finite", value)
        return float(value)

    def positive(self, value: float, path: str) -> float:
        if not value > 0:
            self.fail(path, "must be > 0", value)
        return value

    def non_negative(self, value: float, path: str) -> float:
        if not value >= 0:
            self.fail(path, "must be >= 0", value)
        return value

    def inside(self, value: float, path: str, upper: float) -> float:
        if not 0.0 <= value <= upper:
            self.fail(path, f"must be in [0, {upper!r}] (inside the mission)", value)
        return value

    def boolean(self, table: Mapping[str, Any], path: str, key: str, default: bool) -> bool:
        value = table.get(key, default)
        if not isinstance(value, bool):
            self.fail(_join(path, key), "must be true or false", value)
        return value

    def string(self, table: Mapping[str, Any], key: str, default: str) -> str:
        value = table.get(key, default)
        if not isinstance(value, str):
            self.fail(key, "must be a string", value)
        return value


def _join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


def _frozen(value: Any) -> Any:
    """TOML arrays as tuples, so a frozen scenario holds no mutable lists."""
    if isinstance(value, list | tuple):
        return tuple(_frozen(v) for v in value)
    return value


# -- the schema ----------------------------------------------------------------------------------

def _parse(data: Mapping[str, Any], where: str, *, source: str | None,
           default_name: str) -> Scenario:
    check = _Checker(where)
    data = check.table(data, "scenario")
    check.known(data, "", TOP_KEYS)
    name = check.string(data, "name", default_name)
    description = check.string(data, "description", "")

    mission = _mission(check, data)
    growth, reduction, initial = _uncertainty(check, data)
    targets = _targets(check, data, mission, growth, initial)
    for i, (target, overridden) in enumerate(targets):
        if not reduction > target.growth_rate:
            at = f"targets[{i}].growth_rate" if overridden else "uncertainty.growth_rate"
            check.fail("uncertainty.reduction_rate", "must be > every growth rate",
                       _Raw(f"{reduction!r} <= {target.growth_rate!r} at {at}"))
        if target.believed_growth_rate is not None and not reduction > target.believed_growth_rate:
            check.fail(f"targets[{i}].believed_growth_rate", "must be < uncertainty.reduction_rate",
                       _Raw(f"{target.believed_growth_rate!r} >= {reduction!r}"))
    agents = tuple(_agent(check, table, f"agents[{i}]", mission)
                   for i, table in enumerate(check.tables(data.get("agents", []), "agents")))
    if not agents:
        check.fail("agents", "must have at least one agent ([[agents]])")
    obstacles = tuple(_obstacle(check, table, f"obstacles[{i}]", mission) for i, table
                      in enumerate(check.tables(data.get("obstacles", []), "obstacles")))
    line_of_sight = _sensing(check, data)
    return Scenario(mission=mission, targets=tuple(t for t, _ in targets), agents=agents,
                    reduction_rate=reduction, obstacles=obstacles, line_of_sight=line_of_sight,
                    name=name, description=description, source=source)


class _Raw(str):
    """A value shown in a message as is, not as its ``repr``."""

    def __repr__(self) -> str:
        return str(self)


def _mission(check: _Checker, data: Mapping[str, Any]) -> Mission:
    if "mission" not in data:
        check.fail("mission", "is required (a [mission] table with width, height, horizon)")
    table = check.table(data["mission"], "mission")
    check.known(table, "mission", MISSION_KEYS)
    width = check.positive(check.number(table, "mission", "width"), "mission.width")
    height = check.positive(check.number(table, "mission", "height"), "mission.height")
    horizon = check.positive(check.number(table, "mission", "horizon"), "mission.horizon")
    dt = check.positive(check.number(table, "mission", "time_step", 0.01), "mission.time_step")
    if dt > horizon:
        check.fail("mission.time_step", "must be <= mission.horizon",
                   _Raw(f"{dt!r} > {horizon!r}"))
    sep = check.non_negative(check.number(table, "mission", "min_separation", 0.0),
                             "mission.min_separation")
    if sep >= min(width, height):
        check.fail("mission.min_separation", "must be smaller than the mission", sep)
    return Mission(width=width, height=height, horizon=horizon, time_step=dt,
                   min_separation=sep)  # K >= 1


def _sensing(check: _Checker, data: Mapping[str, Any]) -> bool:
    if "sensing" not in data:
        return False
    table = check.table(data["sensing"], "sensing")
    check.known(table, "sensing", SENSING_KEYS)
    value = table.get("line_of_sight", False)
    if not isinstance(value, bool):
        check.fail("sensing.line_of_sight", "must be true or false", value)
    return value


def _uncertainty(check: _Checker, data: Mapping[str, Any]) -> tuple[float, float, float]:
    if "uncertainty" not in data:
        check.fail("uncertainty",
                   "is required (an [uncertainty] table with growth_rate, reduction_rate)")
    table = check.table(data["uncertainty"], "uncertainty")
    check.known(table, "uncertainty", UNCERTAINTY_KEYS)
    path = "uncertainty"
    growth = check.positive(check.number(table, path, "growth_rate"), f"{path}.growth_rate")
    reduction = check.positive(check.number(table, path, "reduction_rate"),
                               f"{path}.reduction_rate")
    initial = check.non_negative(check.number(table, path, "initial", 1.0), f"{path}.initial")
    return growth, reduction, initial


def _targets(check: _Checker, data: Mapping[str, Any], mission: Mission, growth: float,
             initial: float) -> list[tuple[Target, bool]]:
    """Explicit ``[[targets]]`` in file order, then the ``[target_grid]`` row by row.

    Each target comes with whether it sets its own growth rate (for messages).
    """
    out: list[tuple[Target, bool]] = []
    for i, table in enumerate(check.tables(data.get("targets", []), "targets")):
        path = f"targets[{i}]"
        check.known(table, path, TARGET_KEYS)
        x = check.inside(check.number(table, path, "x"), f"{path}.x", mission.width)
        y = check.inside(check.number(table, path, "y"), f"{path}.y", mission.height)
        a = check.positive(check.number(table, path, "growth_rate", growth),
                           f"{path}.growth_rate")
        q0 = check.non_negative(check.number(table, path, "initial", initial), f"{path}.initial")
        motion = (_motion(check, table["motion"], f"{path}.motion", x, y, mission)
                  if "motion" in table else None)
        known = check.boolean(table, path, "known", True)
        believed = None
        if "believed_growth_rate" in table:
            believed = check.positive(check.number(table, path, "believed_growth_rate"),
                                      f"{path}.believed_growth_rate")
        out.append((Target(x=x, y=y, growth_rate=a, initial=q0, motion=motion, known=known,
                           believed_growth_rate=believed), "growth_rate" in table))
    if "target_grid" in data:
        for x, y in _grid(check, check.table(data["target_grid"], "target_grid"), mission):
            out.append((Target(x=x, y=y, growth_rate=growth, initial=initial), False))
    if not out:
        check.fail("targets", "must have at least one target ([[targets]] or [target_grid])")
    return out


def _motion(check: _Checker, value: Any, path: str, x: float, y: float,
            mission: Mission) -> TargetMotion:
    """A target's ``motion = { kind = "linear", velocity = [vx, vy] }`` or
    ``{ kind = "circle", center = [cx, cy], period = P }`` (see :class:`TargetMotion`)."""
    table = check.table(value, path)
    if "kind" not in table:
        check.fail(f"{path}.kind", 'is required ("linear" or "circle")')
    kind = table["kind"]
    if not isinstance(kind, str) or kind not in MOTION_KEYS:
        check.fail(f"{path}.kind", 'must be "linear" or "circle"', _Raw(_quoted(kind)))
    check.known(table, path, MOTION_KEYS[kind])
    if kind == "linear":
        vx, vy = _pair(check, table, path, "velocity")
        return TargetMotion(kind="linear", velocity=(vx, vy))
    cx, cy = _pair(check, table, path, "center")
    period = check.number(table, path, "period")
    if period == 0.0:
        check.fail(f"{path}.period", "must not be 0 (> 0: counter-clockwise, < 0: clockwise)",
                   period)
    radius = math.hypot(x - cx, y - cy)
    if (cx - radius < 0.0 or cx + radius > mission.width or cy - radius < 0.0
            or cy + radius > mission.height):
        check.fail(f"{path}.center", "must leave the whole circle (radius: the distance from "
                   "the target's x, y) inside the mission",
                   _Raw(f"center {[cx, cy]!r}, radius {radius:g}"))
    return TargetMotion(kind="circle", center=(cx, cy), period=period)


def _quoted(value: Any) -> str:
    """A TOML-like rendering of a value for messages: strings in double quotes."""
    return f'"{value}"' if isinstance(value, str) else _show(value)


def _pair(check: _Checker, table: Mapping[str, Any], path: str,
          key: str) -> tuple[float, float]:
    full = f"{path}.{key}"
    if key not in table:
        check.fail(full, "is required")
    value = table[key]
    if not isinstance(value, list | tuple) or len(value) != 2:
        check.fail(full, "must be two numbers [x, y]", value)
    a, b = (check.as_number(v, full) for v in value)
    return a, b


def _grid(check: _Checker, table: Mapping[str, Any],
          mission: Mission) -> list[tuple[float, float]]:
    """Points of a uniform grid, y outer and x inner."""
    check.known(table, "target_grid", GRID_KEYS)
    if "shape" not in table:
        check.fail("target_grid.shape", "is required")
    shape = table["shape"]
    if (not isinstance(shape, list | tuple) or len(shape) != 2
            or any(isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1
                   for n in shape)):
        check.fail("target_grid.shape", "must be two integers >= 1 [columns, rows]", shape)
    axes = []
    for key, count, upper in (("x", shape[0], mission.width), ("y", shape[1], mission.height)):
        path = f"target_grid.{key}"
        if key not in table:
            check.fail(path, "is required")
        ends = table[key]
        if not isinstance(ends, list | tuple) or len(ends) != 2:
            check.fail(path, "must be two numbers [first, last]", ends)
        first, last = (check.inside(check.as_number(v, path), path, upper) for v in ends)
        if count == 1 and first != last:
            check.fail(path, "must have first == last when its count in shape is 1", ends)
        axes.append(np.linspace(first, last, int(count)))
    xs, ys = axes
    return [(float(x), float(y)) for y in ys for x in xs]


def _agent(check: _Checker, table: Mapping[str, Any], path: str, mission: Mission) -> Agent:
    kind = table.get("trajectory", "fourier")
    if not isinstance(kind, str) or kind not in FAMILIES:
        check.fail(f"{path}.trajectory", f"must be one of: {', '.join(FAMILIES)}", kind)
    cls = FAMILIES[kind]
    check.known(table, path, AGENT_KEYS + cls.option_names())
    radius = check.positive(check.number(table, path, "sensing_radius"), f"{path}.sensing_radius")
    speed = check.positive(check.number(table, path, "speed", 1.0), f"{path}.speed")
    max_acc = None
    if "max_acceleration" in table:
        max_acc = check.positive(check.number(table, path, "max_acceleration"),
                                 f"{path}.max_acceleration")
    options = {key: _frozen(value) for key, value in table.items() if key not in AGENT_KEYS}
    try:
        family = cls.from_options(options)
    except ValueError as exc:
        _raise(f"{check.where}: {path}.{exc}")
    initial: dict[str, float] = {}
    if "initial" in table:
        given = check.table(table["initial"], f"{path}.initial")
        names = family.get_public_names()
        for key, value in given.items():
            full = f"{path}.initial.{key}"
            if key not in names:
                check.fail(full, f"is not a parameter of the {kind!r} trajectory "
                                 f"(parameters: {', '.join(names)})")
            initial[key] = check.as_number(value, full)
    start = None
    if "start" in table:
        start = _pair(check, table, path, "start")
        if not (0.0 <= start[0] <= mission.width and 0.0 <= start[1] <= mission.height):
            check.fail(f"{path}.start", f"must lie in the mission [0, {mission.width:g}] x "
                                        f"[0, {mission.height:g}]", table["start"])
    heading = None
    if "start_heading" in table:
        if start is None:
            check.fail(f"{path}.start_heading", "needs start = [x, y]")
        heading = check.number(table, path, "start_heading")
    return Agent(sensing_radius=radius, speed=speed, trajectory=kind,
                 options=MappingProxyType(options), initial=MappingProxyType(initial),
                 max_acceleration=max_acc, start=start, start_heading=heading)


def _obstacle(check: _Checker, table: Mapping[str, Any], path: str,
              mission: Mission) -> Obstacle:
    check.known(table, path, OBSTACLE_KEYS)
    x = check.inside(check.number(table, path, "x"), f"{path}.x", mission.width)
    y = check.inside(check.number(table, path, "y"), f"{path}.y", mission.height)
    radius = check.positive(check.number(table, path, "radius"), f"{path}.radius")
    known = check.boolean(table, path, "known", True)
    return Obstacle(x=x, y=y, radius=radius, known=known)
