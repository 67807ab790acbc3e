"""Scenarios: frozen dataclasses, and TOML loading with validation (schema version 1).

Every error is a :class:`~persistmon.errors.ScenarioError` whose one-line message names the
file and the field, e.g. ``mission.toml: agents[1].sensing_radius must be > 0 (got -1.0)``.
Besides types and ranges, a scenario is refused when it cannot be simulated as written: a
horizon that is not a whole number of steps, a start inside an obstacle, a target motion or
an ``initial`` curve that overflows, a J beyond the float range, and sizes (steps, targets,
a family's order) whose evaluation would need more memory than the machine has available
(:func:`memory_estimate`, :func:`check_memory`).
"""

from __future__ import annotations

import math
import numbers
import os
import re
import stat
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from importlib.resources import files
from pathlib import Path
from types import MappingProxyType
from typing import Any, NoReturn

import numpy as np

from .errors import ScenarioError
from .frame import (
    IDENTITY,
    Frame,
    FrameError,
    check_coordinate,
    geographic_frame,
    parse_crs,
    shift_frame,
)
from .sensing import LINEAR, MODELS, SensingModel, make_model
from .trajectories import FAMILIES
from .trajectories.fourier import fourier_layout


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


# -- loading ---------------------------------------------------------------------------------

#: the known keys of each table, in the order they are listed in messages
TOP_KEYS = ("name", "description", "mission", "uncertainty", "sensing", "targets",
            "target_grid", "agents", "obstacles")
MISSION_KEYS = ("width", "height", "boundary", "holes", "horizon", "time_step", "min_separation",
                "crs")
#: ``[sensing]``'s own keys; the team's default model's parameters sit beside them
SENSING_KEYS = ("line_of_sight", "model")
UNCERTAINTY_KEYS = ("growth_rate", "reduction_rate", "initial")
TARGET_KEYS = ("x", "y", "growth_rate", "initial", "motion", "known", "believed_growth_rate")
MOTION_KEYS = {"linear": ("kind", "velocity"), "circle": ("kind", "center", "period")}
GRID_KEYS = ("x", "y", "shape")
AGENT_KEYS = ("sensing_radius", "speed", "trajectory", "initial", "max_acceleration", "start",
              "start_heading", "sensing", "sensing_model")
OBSTACLE_KEYS = ("x", "y", "radius", "polygon", "known")

DEFAULT_SCENARIO = "thesis-multi-agent.toml"

#: how far ``K dt`` may be from the horizon, relative to it (``100 / 0.01`` is 10000 within
#: rounding, ``1.0 / 0.6`` is not)
STEP_TOLERANCE = 1e-9
#: the most steps a mission may have at all (an index in an int64 array); the memory check
#: (:func:`check_memory`) refuses far fewer on any real machine
MAX_STEPS = 2**53

#: the largest mission side: squared distances and curve speeds (a Fourier harmonic's
#: 2 pi G fx a, squared) stay far inside the floating-point range
MAX_LENGTH = 1e100
#: the smallest mission side, sensing or obstacle radius (its square stays a normal float)
MIN_LENGTH = 1e-100

#: the largest J a scenario may reach (with no detection at all): far inside the float range,
#: so that J, its gradient and their sums stay finite
MAX_COST = 1e250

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
    raw = _read_bounded(source, Path(path))
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        _raise(f"{source}: invalid TOML: not UTF-8 text ({exc})")
    except tomllib.TOMLDecodeError as exc:
        _raise(f"{source}: invalid TOML: {exc}")
    except ValueError as exc:  # an integer of more than 4300 digits
        _raise(f"{source}: invalid TOML: {exc}")
    return _parse(data, source, source=source, default_name=Path(path).stem)


#: the parsed TOML takes up to about this many bytes per byte of text (measured: ~25 for an
#: array of empty tables, the worst case found; ~7 for a list of targets), with the text and
#: its decoded copy
TOML_BYTES_PER_BYTE = 32


def max_file_bytes() -> int:
    """The largest scenario file :func:`load_scenario` reads: what its parsed form leaves of
    :func:`available_memory` (at ~32 bytes per byte of text)."""
    return available_memory() // TOML_BYTES_PER_BYTE


def _read_bounded(source: str, path: Path) -> bytes:
    """The file's bytes, at most :func:`max_file_bytes` of them: a regular file or a pipe
    (``<(...)``), not a device (``/dev/zero`` would be read forever)."""
    limit = max_file_bytes()
    try:
        with open(path, "rb") as fh:
            mode = os.fstat(fh.fileno()).st_mode
            if not (stat.S_ISREG(mode) or stat.S_ISFIFO(mode)):
                kind = ("a directory" if stat.S_ISDIR(mode) else
                        "a character device" if stat.S_ISCHR(mode) else
                        "a block device" if stat.S_ISBLK(mode) else
                        "a socket" if stat.S_ISSOCK(mode) else "not a regular file")
                _raise(f"{source}: cannot read scenario file (it is {kind}, not a file)")
            raw = fh.read(limit + 1)
    except OSError as exc:
        _raise(f"{source}: cannot read scenario file ({exc.strerror or exc})")
    if len(raw) > limit:
        _raise(f"{source}: cannot read scenario file (larger than {_bytes(limit)}: its parsed "
               f"form would not fit in the {_bytes(available_memory())} of memory available)")
    return raw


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
    try:
        text = _digits(value) if isinstance(value, int) else repr(value)
    except ValueError:  # holds an integer too long to convert to text
        text = "a value too long to show"
    return text if len(text) <= 80 else text[:77] + "..."


def _digits(value: int) -> str:
    """An integer as text, or about how many digits it has if that would be long."""
    if abs(value) < 10**40:
        return repr(value)
    return f"an integer of about {int(abs(value).bit_length() * math.log10(2)) + 1} digits"


class _Checker:
    """Builds one-line messages ``<where>: <field path> <problem> (got <value>)``."""

    def __init__(self, where: str):
        self.where = where
        #: the scenario's frame and its pyproj CRS (None: not geographic), set by
        #: :func:`_mission` before any coordinate is read (:func:`_local`)
        self.frame: Frame = IDENTITY
        self.crs: Any = None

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
        try:
            number = float(value)
        except OverflowError:  # an integer beyond the float range
            self.fail(path, "is too large (beyond the range of floating-point numbers)",
                      _Raw(_digits(value)))
        if not math.isfinite(number):
            self.fail(path, "must be finite", value)
        return number

    def positive(self, value: float, path: str) -> float:
        if not value > 0:
            self.fail(path, "must be > 0", value)
        return value

    def length(self, value: float, path: str) -> float:
        """A length the simulation squares: within ``[MIN_LENGTH, MAX_LENGTH]``."""
        if not MIN_LENGTH <= value <= MAX_LENGTH:
            self.fail(path, f"must be in [{MIN_LENGTH:g}, {MAX_LENGTH:g}] (lengths are squared "
                      "in the simulation: beyond, they overflow or vanish)", value)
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
    agent_tables = check.tables(data.get("agents", []), "agents")

    def precheck(count: int, moving: bool) -> None:
        # before the grid's targets and the families are built: they may be what is large
        _check_memory(check, _estimate_raw(mission, count, agent_tables, moving,
                                           "target_grid" in data))

    targets = _targets(check, data, mission, growth, initial, precheck)
    for i, (target, overridden) in enumerate(targets):
        if not reduction > target.growth_rate:
            at = f"targets[{i}].growth_rate" if overridden else "uncertainty.growth_rate"
            check.fail("uncertainty.reduction_rate", "must be > every growth rate",
                       _Raw(f"{reduction!r} <= {target.growth_rate!r} at {at}"))
        if target.believed_growth_rate is not None and not reduction > target.believed_growth_rate:
            check.fail(f"targets[{i}].believed_growth_rate", "must be < uncertainty.reduction_rate",
                       _Raw(f"{target.believed_growth_rate!r} >= {reduction!r}"))
    _cost_in_range(check, mission, [t for t, _ in targets], initial, growth)
    team_model = _team_model(check, data)
    agents = tuple(_agent(check, table, f"agents[{i}]", mission, team_model)
                   for i, table in enumerate(agent_tables))
    if not agents:
        check.fail("agents", "must have at least one agent ([[agents]])")
    obstacles = tuple(_obstacle(check, table, f"obstacles[{i}]", mission, check.frame)
                      for i, table in enumerate(check.tables(data.get("obstacles", []),
                                                             "obstacles")))
    kept = _in_area(check, mission, [t for t, _ in targets],
                    len(data.get("targets", [])), agents, obstacles)
    for i, agent in enumerate(agents):
        if agent.start is None:
            continue
        for j, obstacle in enumerate(obstacles):
            if obstacle.polygon is not None:
                continue  # checked against its outline (_in_area)
            gap = math.hypot(agent.start[0] - obstacle.x, agent.start[1] - obstacle.y)
            if gap < obstacle.radius:
                check.fail(f"agents[{i}].start", f"is inside obstacles[{j}] (centre "
                           f"{obstacle.x:g}, {obstacle.y:g}, radius {obstacle.radius:g}; the "
                           f"start is {gap:.3g} from its centre)", list(agent.start))
    line_of_sight = _sensing(check, data)
    scenario = Scenario(mission=mission, targets=tuple(kept), agents=agents,
                        reduction_rate=reduction, obstacles=obstacles,
                        line_of_sight=line_of_sight, name=name, description=description,
                        source=source, frame=check.frame)
    _check_memory(check, memory_estimate(scenario))
    return scenario


class _Raw(str):
    """A value shown in a message as is, not as its ``repr``."""

    def __repr__(self) -> str:
        return str(self)


def _mission(check: _Checker, data: Mapping[str, Any]) -> Mission:
    if "mission" not in data:
        check.fail("mission", "is required (a [mission] table with width, height (or boundary), "
                   "horizon)")
    table = check.table(data["mission"], "mission")
    check.known(table, "mission", MISSION_KEYS)
    frame = _frame(check, table)  # before any coordinate is read
    boundary, holes = _area(check, table, frame)
    if boundary is None:
        width = check.positive(check.number(table, "mission", "width"), "mission.width")
        height = check.positive(check.number(table, "mission", "height"), "mission.height")
    else:  # the boundary's bounding box from the origin
        width = max(x for x, _ in boundary)
        height = max(y for _, y in boundary)
    for key, value in (("width", width), ("height", height)):
        check.length(value, f"mission.{key}")
    horizon = check.positive(check.number(table, "mission", "horizon"), "mission.horizon")
    dt = check.positive(check.number(table, "mission", "time_step", 0.01), "mission.time_step")
    if dt > horizon:
        check.fail("mission.time_step", "must be <= mission.horizon",
                   _Raw(f"{dt!r} > {horizon!r}"))
    ratio = horizon / dt
    if not ratio <= MAX_STEPS:
        check.fail("mission.horizon / mission.time_step",
                   f"is too many steps (at most {MAX_STEPS:.3g}; the memory check refuses far "
                   "fewer)", _Raw(f"{ratio:.3g} steps"))
    steps = round(ratio)
    if abs(steps * dt - horizon) > STEP_TOLERANCE * horizon:
        lower, upper = max(1, math.floor(ratio)) * dt, math.ceil(ratio) * dt
        nearest = f"{lower:.12g} or {upper:.12g}" if lower != upper else f"{upper:.12g}"
        check.fail("mission.horizon", "must be a whole number of mission.time_step (the "
                   f"simulation has K = horizon / time_step steps; nearest: {nearest})",
                   _Raw(f"{horizon!r} / {dt!r} = {ratio:.6g} steps"))
    sep = check.non_negative(check.number(table, "mission", "min_separation", 0.0),
                             "mission.min_separation")
    if sep >= min(width, height):
        check.fail("mission.min_separation", "must be smaller than the mission", sep)
    return Mission(width=width, height=height, horizon=horizon, time_step=dt,
                   min_separation=sep, boundary=boundary, holes=holes)  # K >= 1


def _area(check: _Checker, table: Mapping[str, Any], frame: Frame):
    """``mission.boundary`` and ``mission.holes`` (planning frame), or ``(None, ())``."""
    if "boundary" not in table:
        if "holes" in table:
            check.fail("mission.holes", "needs mission.boundary (holes are cut out of it)")
        return None, ()
    for key in ("width", "height"):
        if key in table:
            check.fail(f"mission.{key}", "must not be given with mission.boundary (the "
                       "mission's width and height are the boundary's bounding box)")
    boundary = _outline(check, table["boundary"], "mission.boundary", frame)
    value = table.get("holes", [])
    if not isinstance(value, list | tuple):
        check.fail("mission.holes", "must be an array of outlines [[[x, y], ...], ...]", value)
    holes = tuple(_outline(check, h, f"mission.holes[{i}]", frame) for i, h in enumerate(value))
    from shapely.geometry import Polygon

    shell = Polygon(boundary)
    cut = [Polygon(h) for h in holes]
    for i, hole in enumerate(cut):
        if not shell.contains(hole):
            check.fail(f"mission.holes[{i}]", "must lie inside mission.boundary (it crosses or "
                       "leaves it)")
        _shares_no_edge(check, hole, shell, f"mission.holes[{i}]", "mission.boundary")
        for j in range(i):
            if hole.intersects(cut[j]) and not hole.touches(cut[j]):
                check.fail(f"mission.holes[{i}]", f"overlaps mission.holes[{j}]")
            _shares_no_edge(check, hole, cut[j], f"mission.holes[{i}]", f"mission.holes[{j}]")
    whole = Polygon(boundary, list(holes))
    if not whole.is_valid:
        check.fail("mission.holes", _validity(whole))
    return boundary, holes


def _shares_no_edge(check: _Checker, hole, other, path: str, other_path: str) -> None:
    """Refuse a hole whose outline runs along ``other``'s (a hole may touch the boundary or
    another hole at single points only: shapely's validity calls that a self-intersection)."""
    shared = hole.exterior.intersection(other.exterior)
    if shared.length > 0.0:
        at = shared.interpolate(0.5, normalized=True) if shared.geom_type == "LineString" \
            else shared.representative_point()
        check.fail(path, f"shares an edge with {other_path} near ({at.x:g}, {at.y:g}) (holes "
                   "may touch it at single points only)")


def _validity(polygon) -> str:
    """Shapely's reason a polygon is not valid, as a message: ``self-intersects near (x, y)``."""
    import re

    from shapely.validation import explain_validity

    text = explain_validity(polygon)
    found = re.match(r"\s*([^\[]*)\[\s*(\S+)\s+(\S+)\s*\]", text)
    if not found:
        return f"is not a valid polygon ({text})"
    reason, x, y = found.group(1).strip(), float(found.group(2)), float(found.group(3))
    words = {"Self-intersection": "self-intersects", "Ring Self-intersection": "self-intersects",
             "Hole lies outside shell": "has a hole outside its outline",
             "Interior is disconnected": "is cut in pieces by its holes",
             "Nested holes": "has nested holes", "Too few points": "has too few points"}
    return f"{words.get(reason, reason.lower())} near ({x:g}, {y:g})"


def _outline(check: _Checker, value: Any, path: str, frame: Frame = IDENTITY
             ) -> tuple[tuple[float, float], ...]:
    """A simple polygon ``[[x, y], ...]`` (at least 3 distinct vertices, the closing vertex
    optional), through ``frame.to_local``, checked with shapely: valid (no self-intersection),
    of non-zero area, its coordinates >= 0 in the planning frame."""
    raw = _raw_points(check, value, path)
    local = frame.to_local(raw)
    if not np.all(np.isfinite(local)):
        check.fail(path, "has coordinates that are not finite in the planning frame")
    pts = [(float(x), float(y)) for x, y in local]
    if len(pts) > 1 and pts[0] == pts[-1]:
        pts = pts[:-1]
    for i, (x, y) in enumerate(pts):
        if not (x >= 0.0 and y >= 0.0):
            check.fail(f"{path}[{i}]", "must have coordinates >= 0 (the planning frame starts "
                       "at the origin)", [x, y])
        if not (x <= MAX_LENGTH and y <= MAX_LENGTH):
            check.fail(f"{path}[{i}]", f"must have coordinates <= {MAX_LENGTH:g}", [x, y])
    if len(set(pts)) < 3:
        check.fail(path, "must have at least 3 distinct vertices", value)
    from shapely.geometry import Polygon

    xy = np.array(pts)
    if np.linalg.matrix_rank(xy - xy.mean(axis=0)) < 2:
        check.fail(path, "has zero area (its vertices are collinear)")
    polygon = Polygon(pts)
    if not polygon.is_valid:
        check.fail(path, _validity(polygon))
    if not polygon.area > 0.0:
        check.fail(path, "has zero area")
    dense = frame.densify(raw)  # a geographic outline's long edges follow its lon/lat lines
    if len(dense) != len(raw):
        pts = [(float(x), float(y)) for x, y in frame.to_local(dense)]
        if len(pts) > 1 and pts[0] == pts[-1]:
            pts = pts[:-1]
    return tuple(pts)


def _frame(check: _Checker, table: Mapping[str, Any]) -> Frame:
    """The scenario's frame from ``[mission]`` ``crs`` and ``boundary``, also set on
    ``check`` (and the pyproj CRS as ``check.crs``), before any coordinate is read:

    * ``crs = "EPSG:4326"`` (or another 2D CRS pyproj knows): every coordinate is in that CRS;
      the frame is :func:`persistmon.frame.geographic_frame` of the boundary, which is
      required (its extent in metres is the mission's width and height);
    * a boundary far from the origin (a coordinate < 0, or a margin to an axis larger than the
      boundary's own extent, e.g. UTM eastings): a shift to its bounding box's lower-left
      corner (:func:`persistmon.frame.shift_frame`);
    * otherwise the identity.
    """
    if "crs" in table:
        text = table["crs"]
        if not isinstance(text, str):
            check.fail("mission.crs", 'must be a string such as "EPSG:4326"', text)
        try:
            check.crs = parse_crs(text)
        except FrameError as exc:
            check.fail("mission.crs", str(exc))
        if "boundary" not in table:
            check.fail("mission.crs", "needs mission.boundary (a geographic area is given by "
                       "its outline, [[longitude, latitude], ...] for EPSG:4326)")
        for key in ("width", "height"):
            if key in table:
                check.fail(f"mission.{key}", "must not be given with mission.crs (the area is "
                           "mission.boundary; its extent in the planning frame, in metres, is "
                           "the mission's width and height)")
    if "boundary" not in table:
        return IDENTITY
    raw = _raw_points(check, table["boundary"], "mission.boundary")
    if check.crs is not None:
        try:
            check.frame = geographic_frame(table["crs"], raw)
        except FrameError as exc:
            check.fail("mission.boundary", str(exc))
        return check.frame
    points = np.array(raw, dtype=float)
    low, extent = points.min(axis=0), np.ptp(points, axis=0)
    if np.any(low < 0.0) or np.any(low > extent):
        check.frame = shift_frame(raw)
    return check.frame


def _raw_points(check: _Checker, value: Any, path: str) -> list[tuple[float, float]]:
    """An outline's points as read (the scenario's coordinates), each a place in its CRS."""
    if not isinstance(value, list | tuple) or len(value) < 3:
        check.fail(path, "must be an array of at least 3 points [[x, y], ...]", value)
    raw = []
    for i, point in enumerate(value):
        if not isinstance(point, list | tuple) or len(point) != 2:
            check.fail(f"{path}[{i}]", "must be two numbers [x, y]", point)
        xy = tuple(check.as_number(v, f"{path}[{i}]") for v in point)
        _place(check, xy, f"{path}[{i}]")
        raw.append(xy)
    return raw


def _place(check: _Checker, xy: tuple[float, float], path: str,
           axes: tuple[str, str] | None = None) -> None:
    """Refuse a point that is no place in the scenario's CRS (a longitude beyond 180, ...);
    ``axes`` name the fields of its two coordinates (default: ``path`` for both)."""
    bad = check_coordinate(check.crs, xy)
    if bad is not None:
        axis, reason = bad
        check.fail(path if axes is None else axes[axis], reason)


def _local_points(check: _Checker, points: list[tuple[float, float]],
                  path: str) -> tuple[tuple[float, float], ...]:
    """Scenario points to planning coordinates (finite, or the error naming ``path``)."""
    local = check.frame.to_local(np.array(points, dtype=float).reshape(-1, 2))
    if not np.all(np.isfinite(local)):
        i = int(np.flatnonzero(~np.all(np.isfinite(local), axis=-1))[0])
        check.fail(f"{path}[{i}]", "cannot be projected to the planning frame", list(points[i]))
    return tuple((float(x), float(y)) for x, y in local)


def _local(check: _Checker, xy: tuple[float, float], path: str, mission: Mission,
           axes: tuple[str, str] | None = None) -> tuple[float, float]:
    """A point in the scenario's coordinates as planning coordinates, inside the mission's
    rectangle; ``axes`` name the fields of its two coordinates (default: ``path``)."""
    _place(check, xy, path, axes)
    x, y = _local_points(check, [xy], path)[0]
    if not (0.0 <= x <= mission.width and 0.0 <= y <= mission.height):
        where = (f"[{x:.6g}, {y:.6g}] in the planning frame [0, {mission.width:.6g}] x "
                 f"[0, {mission.height:.6g}]")
        check.fail(path, f"must lie in the mission (it is at {where})", list(xy))
    return x, y


def _xy(check: _Checker, table: Mapping[str, Any], path: str,
        mission: Mission) -> tuple[float, float]:
    """A point given as ``x = ..., y = ...`` keys, in planning coordinates."""
    x, y = check.number(table, path, "x"), check.number(table, path, "y")
    if check.frame is IDENTITY:
        return (check.inside(x, f"{path}.x", mission.width),
                check.inside(y, f"{path}.y", mission.height))
    return _local(check, (x, y), path, mission, axes=(f"{path}.x", f"{path}.y"))


def _cost_in_range(check: _Checker, mission: Mission, targets: list[Target], initial: float,
                   growth: float) -> None:
    """Refuse targets whose J cannot be a float: J is at most ``sum_m Q_m(0) T + A_m T^2 / 2``
    (no agent ever detects them), and must stay finite (with room for its gradient)."""
    T = mission.horizon
    worst, at, bound = -1.0, None, 0.0
    for i, target in enumerate(targets):
        for value, key, default in ((target.initial * T, "initial", initial),
                                    (target.growth_rate * T * T / 2, "growth_rate", growth)):
            bound += value
            if value > worst:
                field_ = (f"uncertainty.{key}" if getattr(target, key) == default
                          else f"targets[{i}].{key}")
                worst, at = value, field_
    if not bound < MAX_COST:
        check.fail(at, f"is too large for mission.horizon: the cost J (up to sum Q(0) T + "
                   f"A T^2 / 2 = {bound:.3g}) must stay below {MAX_COST:g}")


def _sensing(check: _Checker, data: Mapping[str, Any]) -> bool:
    if "sensing" not in data:
        return False
    table = check.table(data["sensing"], "sensing")  # its other keys: _team_model
    value = table.get("line_of_sight", False)
    if not isinstance(value, bool):
        check.fail("sensing.line_of_sight", "must be true or false", value)
    return value


def _team_model(check: _Checker, data: Mapping[str, Any]) -> SensingModel:
    """The team's default detection model: ``[sensing] model = NAME`` and its parameters
    beside it (``linear`` without one)."""
    if "sensing" not in data:
        return LINEAR
    table = check.table(data["sensing"], "sensing")
    spec = {k: v for k, v in table.items() if k != "line_of_sight"}
    if not spec:
        return LINEAR
    return _model(check, spec, "sensing", SENSING_KEYS)


#: the keys of a model's table whose value is a model's name, not a number
_NAME_KEYS = ("model", "range_model")


def _model(check: _Checker, table: Mapping[str, Any], path: str,
           own: tuple[str, ...] = ("model",)) -> SensingModel:
    """The detection model of a ``sensing`` table ``{model = NAME, PARAMETER = VALUE}``
    (:func:`persistmon.sensing.make_model`); ``own``: the table's keys that are not the
    model's parameters (named in the message about an unknown key)."""
    if "model" not in table:
        if own != ("model",):  # [sensing] without a model: only its own keys
            check.known(table, path, own)
        check.fail(_join(path, "model"), f"is required (one of: {', '.join(MODELS)})")
    name = table["model"]
    if not isinstance(name, str) or name not in MODELS:
        check.fail(_join(path, "model"), f"must be one of: {', '.join(MODELS)}", name)
    params: dict[str, Any] = {}
    for key, value in table.items():
        if key == "model" or key in own:
            continue
        if key in _NAME_KEYS:
            if not isinstance(value, str):
                check.fail(_join(path, key), "must be a string (a model's name)", value)
            params[key] = value
        elif isinstance(value, bool) or not isinstance(value, numbers.Real):
            # a typo's value may be anything: say that the key is unknown, if it is
            unknown = _model_error(name, {**params, key: 1.0}, key, path)
            if unknown is not None:
                _raise(f"{check.where}: {unknown}")
            check.fail(_join(path, key), "must be a number", value)
        else:
            params[key] = check.as_number(value, _join(path, key))
    try:
        return make_model(name, **params)
    except (ValueError, TypeError) as exc:
        _raise(f"{check.where}: {_named(str(exc), params, path)}")


def _model_error(name: str, params: Mapping[str, Any], key: str, path: str) -> str | None:
    """make_model's message about ``key`` for ``params`` (:func:`_named`), or None if it
    accepts ``key``."""
    try:
        make_model(name, **params)
    except (ValueError, TypeError) as exc:
        if key in _words(str(exc)):
            return _named(str(exc), params, path)
    return None


def _words(message: str) -> set[str]:
    return {w.strip("'\"(),:;.") for w in message.split()}


def _named(message: str, params: Mapping[str, Any], path: str) -> str:
    """make_model's ``message`` after the field it names: ``sigma must be > 0 (got -1)``
    (it begins with the parameter) as ``<path>.sigma must be > 0 (got -1)``, one that names
    one parameter elsewhere as ``<path>.sigma: <message>``, any other as ``<path>: <message>``."""
    first = re.match(r"([A-Za-z_]\w*) (must|is|cannot) ", message)
    if first is not None and (first.group(1) in params or first.group(2) == "must"):
        return f"{path}.{message}"
    quoted = [k for k in params if f"'{k}'" in message or f'"{k}"' in message]
    named = quoted or [k for k in params if k in _words(message)]
    return f"{path}.{named[0]}: {message}" if len(named) == 1 else f"{path}: {message}"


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
             initial: float, precheck) -> list[tuple[Target, bool]]:
    """Explicit ``[[targets]]`` in file order, then the ``[target_grid]`` row by row.

    Each target comes with whether it sets its own growth rate (for messages).
    ``precheck(count, moving)`` is called with the number of targets before the grid is
    built.
    """
    out: list[tuple[Target, bool]] = []
    for i, table in enumerate(check.tables(data.get("targets", []), "targets")):
        path = f"targets[{i}]"
        check.known(table, path, TARGET_KEYS)
        x, y = _xy(check, table, path, mission)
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
    grid = None
    if "target_grid" in data:
        grid = check.table(data["target_grid"], "target_grid")
        shape = _grid_shape(check, grid)
        precheck(len(out) + shape[0] * shape[1], any(t.motion is not None for t, _ in out))
        for x, y in _grid(check, grid, mission, shape):
            out.append((Target(x=x, y=y, growth_rate=growth, initial=initial), False))
    else:
        precheck(len(out), any(t.motion is not None for t, _ in out))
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
        return _simulable(check, TargetMotion(kind="linear", velocity=(vx, vy)),
                          f"{path}.velocity", x, y, mission)
    cx, cy = _pair(check, table, path, "center")
    if check.frame is not IDENTITY:
        _place(check, (cx, cy), f"{path}.center")
        cx, cy = _local_points(check, [(cx, cy)], f"{path}.center")[0]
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
    return _simulable(check, TargetMotion(kind="circle", center=(cx, cy), period=period),
                      f"{path}.period", x, y, mission)


def _simulable(check: _Checker, motion: TargetMotion, path: str, x: float, y: float,
               mission: Mission) -> TargetMotion:
    """``motion`` if its positions are finite over the whole horizon, else the error naming
    ``path`` (the velocity or period that makes them overflow)."""
    T = mission.horizon
    with np.errstate(all="ignore"):
        if motion.kind == "linear":
            ends = (x + motion.velocity[0] * T, y + motion.velocity[1] * T)
        else:
            rate = 2.0 * math.pi / motion.period
            ends = (rate, rate * T)
        ok = all(math.isfinite(e) for e in ends)
        if ok:  # and at a sample of times (the unfolded coordinate is monotonic in t)
            times = np.linspace(0.0, T, 257)
            ok = bool(np.all(np.isfinite(motion.positions(x, y, times, mission.width,
                                                          mission.height))))
    if not ok:
        value = list(motion.velocity) if motion.kind == "linear" else motion.period
        check.fail(path, "makes the target's position overflow within the horizon (not "
                   "finite by t = mission.horizon)", value)
    return motion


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


def _grid_shape(check: _Checker, table: Mapping[str, Any]) -> tuple[int, int]:
    """The grid's ``shape = [columns, rows]``, checked."""
    check.known(table, "target_grid", GRID_KEYS)
    if "shape" not in table:
        check.fail("target_grid.shape", "is required")
    shape = table["shape"]
    if (not isinstance(shape, list | tuple) or len(shape) != 2
            or any(isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1
                   for n in shape)):
        check.fail("target_grid.shape", "must be two integers >= 1 [columns, rows]", shape)
    return int(shape[0]), int(shape[1])


def _grid(check: _Checker, table: Mapping[str, Any], mission: Mission,
          shape: tuple[int, int]) -> list[tuple[float, float]]:
    """Points of a uniform grid, y outer and x inner, in planning coordinates (uniform in the
    scenario's coordinates: for a geographic scenario, in longitude and latitude)."""
    identity = check.frame is IDENTITY
    axes = []
    for key, count, upper in (("x", shape[0], mission.width), ("y", shape[1], mission.height)):
        path = f"target_grid.{key}"
        if key not in table:
            check.fail(path, "is required")
        ends = table[key]
        if not isinstance(ends, list | tuple) or len(ends) != 2:
            check.fail(path, "must be two numbers [first, last]", ends)
        first, last = (check.as_number(v, path) for v in ends)
        if identity:
            first, last = (check.inside(v, path, upper) for v in (first, last))
        if count == 1 and first != last:
            check.fail(path, "must have first == last when its count in shape is 1", ends)
        axes.append(np.linspace(first, last, int(count)))
    xs, ys = axes
    if identity:
        return [(float(x), float(y)) for y in ys for x in xs]
    for x in (xs[0], xs[-1]):  # a corner that is no place (a longitude of 200)
        for y in (ys[0], ys[-1]):
            _place(check, (float(x), float(y)), "target_grid",
                   axes=("target_grid.x", "target_grid.y"))
    points = [(float(x), float(y)) for y in ys for x in xs]
    local = _local_points(check, points, "target_grid")
    # a grid uniform in longitude and latitude is no rectangle in the planning frame: its
    # points outside the mission's box are outside the boundary too, and left out like those
    # (persistmon.scenario._in_area)
    return [(x, y) for x, y in local if 0.0 <= x <= mission.width and 0.0 <= y <= mission.height]


def _agent(check: _Checker, table: Mapping[str, Any], path: str, mission: Mission,
           team_model: SensingModel = LINEAR) -> Agent:
    kind = table.get("trajectory", "fourier")
    if not isinstance(kind, str) or kind not in FAMILIES:
        check.fail(f"{path}.trajectory", f"must be one of: {', '.join(FAMILIES)}", kind)
    cls = FAMILIES[kind]
    check.known(table, path, AGENT_KEYS + cls.option_names())
    radius = check.length(check.positive(check.number(table, path, "sensing_radius"),
                                         f"{path}.sensing_radius"), f"{path}.sensing_radius")
    speed = check.positive(check.number(table, path, "speed", 1.0), f"{path}.speed")
    max_acc = None
    if "max_acceleration" in table:
        max_acc = check.positive(check.number(table, path, "max_acceleration"),
                                 f"{path}.max_acceleration")
        # a closed curve in the mission lies in the disc of half its diagonal about its centre;
        # where the curve is farthest from that centre its curvature is at least 1 / (half the
        # diagonal), so an agent that cannot turn tighter than v^2 / a_max flies none
        half_diagonal = 0.5 * math.hypot(mission.width, mission.height)
        least = speed * speed / half_diagonal
        if max_acc < least:
            check.fail(f"{path}.max_acceleration",
                       f"is too small for any closed patrol in the mission: at speed {speed:g} "
                       f"the agent turns no tighter than a radius of {speed * speed / max_acc:.3g}"
                       f", and a closed path inside needs one of at most {half_diagonal:.3g} "
                       f"(max_acceleration >= {least:.3g})", max_acc)
    options = {key: _frozen(value) for key, value in table.items() if key not in AGENT_KEYS}
    try:
        family = cls.from_options(options)
    except ValueError as exc:
        _raise(f"{check.where}: {path}.{exc}")
    if getattr(family, "period", 1.0) is None:  # tabulated for the flown length
        _flight_fits(check, family, speed, path, mission)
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
        _flyable(check, family, initial, path, mission)
    start = None
    if "start" in table:
        start = _pair(check, table, path, "start")
        if check.frame is not IDENTITY:
            start = _local(check, start, f"{path}.start", mission)
        elif not (0.0 <= start[0] <= mission.width and 0.0 <= start[1] <= mission.height):
            check.fail(f"{path}.start", f"must lie in the mission [0, {mission.width:g}] x "
                                        f"[0, {mission.height:g}]", table["start"])
    heading = None
    if "start_heading" in table:
        if start is None:
            check.fail(f"{path}.start_heading", "needs start = [x, y]")
        heading = check.number(table, path, "start_heading")
        if max_acc is None:
            # the heading only limits how fast the first step may turn (the acceleration
            # penalty); without a limit it would change nothing
            check.fail(f"{path}.start_heading", "needs max_acceleration (the heading only "
                       "limits the first step's turn to the agent's max_acceleration)")
    model = team_model
    if "sensing" in table:
        if "sensing_model" in table:
            check.fail(f"{path}.sensing_model", f"cannot be given with {path}.sensing (it is "
                       "the deprecated form of sensing = { model = NAME })")
        model = _model(check, check.table(table["sensing"], f"{path}.sensing"),
                       f"{path}.sensing")
    elif "sensing_model" in table:  # deprecated: sensing = { model = NAME }
        name = table["sensing_model"]
        if not isinstance(name, str) or name not in MODELS:
            check.fail(f"{path}.sensing_model", f"must be one of: {', '.join(MODELS)}", name)
        try:
            model = make_model(name)
        except (ValueError, TypeError) as exc:
            # a model that needs parameters (they go in sensing = { model = NAME, ... })
            _raise(f"{check.where}: {path}.sensing_model: {exc}")
    return Agent(sensing_radius=radius, speed=speed, trajectory=kind,
                 options=MappingProxyType(options), initial=MappingProxyType(initial),
                 max_acceleration=max_acc, start=start, start_heading=heading,
                 sensing=model)


def _flight_fits(check: _Checker, family, speed: float, path: str, mission: Mission) -> None:
    """Refuse a flight (``speed`` times the horizon) longer than any curve of an aperiodic
    family (a Fourier series: its frequency ``fx`` is a parameter) can tabulate in
    MAX_PANELS arc-length panels: even the longest curve inside the bounds, each harmonic
    ``g`` at the full amplitude the mission allows, would need more."""
    order = getattr(family, "order", None)
    fx_max = getattr(family, "fx_bounds", (0.0, 1.0))[1]
    if order is None:
        return
    harmonics = order * (order + 1) / 2  # sum of g
    longest = 2.0 * math.pi * harmonics * math.hypot(fx_max * mission.width, mission.height)
    flown = speed * mission.horizon
    need = flown / longest * family.panels_per_unit
    if not need <= MAX_PANELS:
        check.fail(f"{path}.speed", f"is too fast for mission.horizon: the flight of "
                   f"{flown:.3g} length units is longer than any order-{order} curve in this "
                   f"mission can be tabulated for ({MAX_PANELS} arc-length panels)", speed)


def _flyable(check: _Checker, family, initial: Mapping[str, float], path: str,
             mission: Mission) -> None:
    """Refuse ``initial`` values that make the curve or its squared speed overflow (checked
    over one unit of rho, the family's default for the parameters not given)."""
    with np.errstate(all="ignore"):
        z = family.default(mission.width, mission.height, np.random.default_rng(0))
        x = family.to_public(z)
        names = family.get_public_names()
        for key, value in initial.items():
            x[names.index(key)] = value
        z = family.to_internal(x)
        rho = np.linspace(0.0, 1.0, 257)
        c, dc = family.curve(z, rho, 0), family.curve(z, rho, 1)
        ok = bool(np.all(np.isfinite(z)) and np.all(np.isfinite(c))
                  and np.all(np.isfinite((dc * dc).sum(axis=-1)))
                  and np.all(np.abs(c) < MAX_LENGTH))
    if not ok:
        key = max(initial, key=lambda k: abs(initial[k]))
        check.fail(f"{path}.initial.{key}", "makes the curve overflow (its points or speed are "
                   "not finite, or beyond 1e100)", initial[key])


def _obstacle(check: _Checker, table: Mapping[str, Any], path: str,
              mission: Mission, frame: Frame = IDENTITY) -> Obstacle:
    check.known(table, path, OBSTACLE_KEYS)
    known = check.boolean(table, path, "known", True)
    if "polygon" in table:
        for key in ("x", "y", "radius"):
            if key in table:
                check.fail(f"{path}.{key}", "must not be given with polygon (a polygonal "
                           "obstacle is its outline)")
        outline = _outline(check, table["polygon"], f"{path}.polygon", frame)
        for i, (x, y) in enumerate(outline):
            if not (x <= mission.width and y <= mission.height):
                check.fail(f"{path}.polygon[{i}]", f"must lie in the mission [0, "
                           f"{mission.width:g}] x [0, {mission.height:g}]", [x, y])
        from shapely.geometry import Polygon

        c = Polygon(outline).centroid
        radius = max(math.hypot(x - c.x, y - c.y) for x, y in outline)
        return Obstacle(x=float(c.x), y=float(c.y), radius=float(radius), known=known,
                        polygon=outline)
    x, y = _xy(check, table, path, mission)
    radius = check.length(check.positive(check.number(table, path, "radius"), f"{path}.radius"),
                          f"{path}.radius")
    return Obstacle(x=x, y=y, radius=radius, known=known)


def _in_area(check: _Checker, mission: Mission, targets: list[Target], explicit: int,
             agents: tuple[Agent, ...], obstacles: tuple[Obstacle, ...]) -> list[Target]:
    """With a ``mission.boundary``: refuse explicit targets and agent starts outside the area
    (or in a hole) and moving targets (their motion bounces off the rectangle), and leave out
    the ``[target_grid]``'s points outside the area. Agent starts inside a polygonal
    obstacle are refused, with or without a boundary (as inside a disc)."""
    from shapely import intersects_xy
    from shapely.geometry import Polygon

    for i, agent in enumerate(agents):
        if agent.start is None:
            continue
        for j, obstacle in enumerate(obstacles):
            if obstacle.polygon is not None and intersects_xy(Polygon(obstacle.polygon),
                                                              *agent.start):
                check.fail(f"agents[{i}].start", f"is inside obstacles[{j}] (a polygon)",
                           list(agent.start))
    if mission.boundary is None:
        return targets
    area = Polygon(mission.boundary, [list(h) for h in mission.holes])
    xy = np.array([[t.x, t.y] for t in targets], dtype=float).reshape(-1, 2)
    inside = intersects_xy(area, xy[:, 0], xy[:, 1])
    for i in range(explicit):
        if not inside[i]:
            check.fail(f"targets[{i}]", "must lie inside mission.boundary (not in a hole)",
                       [targets[i].x, targets[i].y])
        if targets[i].motion is not None:
            check.fail(f"targets[{i}].motion", "is not supported with mission.boundary yet (a "
                       "moving target bounces off the bounding rectangle)")
    for i, agent in enumerate(agents):
        if agent.start is not None and not intersects_xy(area, *agent.start):
            check.fail(f"agents[{i}].start", "must lie inside mission.boundary (not in a hole)",
                       list(agent.start))
    kept = targets[:explicit] + [t for t, ok in zip(targets[explicit:], inside[explicit:],
                                                    strict=True) if ok]
    if not kept:
        check.fail("target_grid", "has no point inside mission.boundary")
    return kept


# -- memory ----------------------------------------------------------------------------------
#
# A scenario's sizes set how much memory its evaluation takes: every step of every agent's
# flight keeps its motion and gradient records, every arc-length panel of its curve its
# tabulated speed, every target its sensing state; a Fourier curve's public-to-internal
# Jacobian is dense in its 4 G + 3 parameters, a spline's construction dense in its control
# points, and the tour starts of ``optimize`` fit a Fourier curve by least squares on a dense
# design of 32 G samples by 2 G + 1 harmonics. :func:`memory_estimate` adds these up (the
# constants below were measured: what a first evaluation allocates is 0.75 to 0.9 times the
# evaluation's estimate, its peak resident memory 0.5 to 0.7 times; the tour start's fit of
# order 600 0.8 times its) and :func:`check_memory` refuses a scenario whose estimate exceeds
# the memory available.

#: bytes per step of each agent for its flight and gradient: the motion's arrays (rho, arc
#: rate, panel, position, velocity, ...), the positions, their gradient, the pullback's
#: scratch, the sensing's pair records (2 per step and agent, 24 bytes each)
STEP_BYTES = 300
#: bytes per step (not per agent): the step times, the sensing's run starts
STEP_SHARED_BYTES = 16
#: bytes per arc-length panel of each agent's curve: 8 nodes' rho, c', ||c'||, the panel
#: polynomial, the pullback's moments and cotangents (536 bytes, and the workspace's 25%
#: spare)
PANEL_BYTES = 670
#: bytes per target: its Target object and the arrays the problem and the sensing keep
TARGET_BYTES = 700
#: bytes per target and agent: the sensing's neighbour lists and pair buffers
TARGET_AGENT_BYTES = 72
#: bytes per detection (an agent, a step and a target in range) in the forward records,
#: with the 25% spare they are allocated with
PAIR_BYTES = 32
#: bytes per step and target when a target moves: every target's position at every step
TRACK_BYTES = 16
#: what :func:`available_memory` assumes when the system does not say
FALLBACK_MEMORY = 4 * 2**30

_STEPS_FIELD = "mission.horizon / mission.time_step"
#: sizes (an order, a number of targets) are counted up to this in estimates: beyond, any
#: estimate is far beyond any machine already, and the arithmetic stays in floats' range
SIZE_CAP = 10**15
#: the most arc-length panels an aperiodic curve tabulates (persistmon.motion.MAX_PANELS;
#: not imported: the scenario is the first stage of the pipeline)
MAX_PANELS = 400_000


@dataclass(frozen=True)
class MemoryEstimate:
    """The bytes one evaluation of J and its gradient needs (:func:`memory_estimate`).

    ``parts`` are ``(field, what, bytes)``, largest first: the scenario field that drives each
    part, what it is, and its size. ``total`` is the larger of the evaluation (the sum of the
    parts that live together) and the largest one-off allocation (a tour-start fit, a spline's
    construction) beside the scenario's own arrays.
    """

    total: int
    parts: tuple[tuple[str, str, int], ...]
    #: the field that drives ``total`` most
    field: str
    #: what that field makes large, e.g. ``"1e+12 steps"``
    what: str
    #: the evaluation's part of it (the parts that live together)
    evaluation: int = 0


def available_memory() -> int:
    """Bytes of memory the machine can give now: ``MemAvailable`` of ``/proc/meminfo``, or
    ``os.sysconf``'s available pages, capped by a cgroup (container) limit, with
    :data:`FALLBACK_MEMORY` if neither says."""
    found = None
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    found = int(line.split()[1]) * 1024
                    break
    except (OSError, ValueError, IndexError):
        pass
    if found is None:
        try:
            found = int(os.sysconf("SC_AVPHYS_PAGES")) * int(os.sysconf("SC_PAGE_SIZE"))
        except (AttributeError, OSError, ValueError):
            found = None
    if found is None or found <= 0:
        found = FALLBACK_MEMORY
    try:  # cgroup v2: the limit less what the group uses
        with open("/sys/fs/cgroup/memory.max", encoding="ascii") as fh:
            limit = fh.read().strip()
        with open("/sys/fs/cgroup/memory.current", encoding="ascii") as fh:
            used = int(fh.read().strip())
        if limit != "max":
            found = min(found, max(0, int(limit) - used))
    except (OSError, ValueError):
        pass
    return found


def _bytes(n: float) -> str:
    """``n`` bytes in a unit a reader takes in at once, e.g. ``12.8 GB``."""
    for unit, size in (("EB", 1e18), ("PB", 1e15), ("TB", 1e12), ("GB", 1e9), ("MB", 1e6),
                       ("kB", 1e3)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{int(n)} bytes"


def _family_size(kind: str, options: Mapping[str, Any]) -> int | None:
    """The option that sizes a family (Fourier ``order``, Lissajous ``max(frequencies)``,
    spline ``control_points``) if it is a plain integer, else None (the family then reports
    what is wrong with it)."""
    def plain(v: Any) -> bool:
        return isinstance(v, int) and not isinstance(v, bool) and v >= 1

    if kind == "fourier":
        value = options.get("order", 1)
        return min(value, SIZE_CAP) if plain(value) else None
    if kind == "spline":
        value = options.get("control_points", 8)
        return min(value, SIZE_CAP) if plain(value) else None
    if kind == "lissajous":
        value = options.get("frequencies", [1, 2])
        if isinstance(value, list | tuple) and value and all(plain(v) for v in value):
            return min(max(max(value), 2), SIZE_CAP)
        return None
    return None


#: the option :func:`_family_size` reads, by family
_SIZE_OPTION = {"fourier": "order", "spline": "control_points", "lissajous": "frequencies"}


def _agent_parts(path: str, kind: str, size: int | None, points: int, targets: int,
                 rho: float) -> tuple[list[tuple[str, str, int]], list[tuple[str, str, int]]]:
    """One agent's ``(evaluation parts, one-off parts)``, each ``(field, what, bytes)``;
    ``points`` = K + 1 steps, ``size`` as :func:`_family_size` (None: the default), ``rho``
    how far in the curve parameter it flies (its flown length over a typical curve's length
    per unit of rho)."""
    evaluation = [(_STEPS_FIELD, f"{points - 1:.3g} steps", points * STEP_BYTES)]
    once: list[tuple[str, str, int]] = []
    field_ = f"{path}.{_SIZE_OPTION.get(kind, 'trajectory')}"
    if kind == "fourier":
        G = 1 if size is None else size
        P = fourier_layout(G).size
        # not periodic in rho (fx is a parameter): panels for the flown length, as motion.fly
        # tabulates them (16 G max(1, fx_max = 3) per unit of rho, 12% spare), at most
        # MAX_PANELS
        per_unit = 48 * G
        need = 1.12 * rho * per_unit
        panels = MAX_PANELS if not need < MAX_PANELS else min(MAX_PANELS,
                                                               math.ceil(need) + 2 + per_unit)
        per_step, per_node = 80, 40  # trig at the steps (and the pullback's copy), at nodes
        # dz/dx is dense P x P; the names are 2 (4 G + 3) strings
        evaluation.append((field_, f"a dense {P} x {P} Jacobian", 8 * P * P + 120 * P))
        samples = max(256, 32 * G) + targets
        # the tour-start fit: its design (samples x 2G+1), weighted copy and derivatives, and
        # the sin, cos and angle arrays (samples x G) they are built from
        once.append((field_, f"a {samples} x {2 * G + 1} least-squares fit of a tour start",
                     6 * 8 * samples * (2 * G + 1)))
        once.append(("targets", f"the patrol model of {targets} targets for a tour start",
                     targets * 512 * 112))
    elif kind == "spline":
        K = 8 if size is None else size
        panels = 16 * K
        # weights (points x K) of the curve and its tangent, four arrays at a time
        per_step, per_node = 32 * K, 32 * K
        once.append((field_, f"dense {K} x {K} spline matrices", 112 * K * K + 2048 * 32 * K))
    elif kind == "lissajous":
        panels = 64 * (2 if size is None else size)
        per_step, per_node = 16, 8  # the angles and curve arrays of the plain evaluation
    else:  # ellipse
        panels = 128
        per_step, per_node = 16, 8
    evaluation.append((field_ if kind != "ellipse" else _STEPS_FIELD,
                       f"{points - 1:.3g} steps of its curve's data", points * per_step))
    # a Fourier curve of order 1 tabulates panels for the length flown: the horizon drives them
    by = "mission.horizon" if kind == "fourier" and (size or 1) == 1 else field_
    evaluation.append((by, f"{panels:.3g} arc-length panels",
                       panels * (PANEL_BYTES + 8 * per_node)))
    return evaluation, once


def memory_estimate(scenario: Scenario) -> MemoryEstimate:
    """About how many bytes one evaluation of J and its gradient (and the largest one-off
    allocation: a tour-start fit, a spline's construction) needs; see :class:`MemoryEstimate`.
    """
    m = scenario.mission
    points = m.steps + 1
    agents = [(f"agents[{i}]", a.trajectory, _family_size(a.trajectory, a.options),
               _flown_rho(m, a.speed)) for i, a in enumerate(scenario.agents)]
    densities = [_in_range(len(scenario.targets), a.sensing_radius, m)
                 for a in scenario.agents]
    moving = scenario.moving_targets
    return _estimate(points, len(scenario.targets), agents, densities, moving,
                     "target_grid.shape" if len(scenario.targets) > 1000 else "targets")


def _estimate_raw(mission: Mission, targets: int, tables: list[Mapping[str, Any]],
                  moving: bool, grid: bool) -> MemoryEstimate:
    """:func:`memory_estimate` from the agents' tables as read (before their families are
    built): what is not a valid value yet counts as the default."""
    agents: list[tuple[str, str, int | None]] = []
    in_range = []
    targets = min(targets, SIZE_CAP)
    for i, table in enumerate(tables):
        kind = table.get("trajectory", "fourier")
        if not isinstance(kind, str) or kind not in FAMILIES:
            kind = "fourier"
        v = table.get("speed", 1.0)
        v = v if isinstance(v, float | int) and not isinstance(v, bool) else 1.0
        agents.append((f"agents[{i}]", kind, _family_size(kind, table), _flown_rho(mission, v)))
        r = table.get("sensing_radius", 0.0)
        try:
            r = float(r) if isinstance(r, numbers.Real) and not isinstance(r, bool) else 0.0
        except OverflowError:
            r = math.inf
        in_range.append(_in_range(targets, r, mission))
    return _estimate(mission.steps + 1, targets, agents, in_range, moving,
                     "target_grid.shape" if grid else "targets")


def _in_range(targets: int, radius: float, mission: Mission) -> float:
    """About how many targets an agent of sensing ``radius`` has in range at a step, if they
    are spread evenly: the disc's share of the mission, at most all."""
    if not radius > 0:  # and NaN
        return 0.0
    r = min(radius, mission.width + mission.height)
    return min(1.0, math.pi * r * r / (mission.width * mission.height)) * targets


def _flown_rho(mission: Mission, speed: float) -> float:
    """How far in rho an agent at ``speed`` flies over the horizon on a curve of a typical
    length per unit of rho, the mission's half perimeter (an ellipse spanning about half of
    it each way; a shorter curve needs more panels, up to MAX_PANELS)."""
    try:
        flown = abs(float(speed)) * mission.horizon / ((mission.width + mission.height) / 2)
    except OverflowError:
        return math.inf
    return flown if math.isfinite(flown) else math.inf


def _estimate(points: int, targets: int, agents: list[tuple[str, str, int | None, float]],
              in_range: list[float], moving: bool, target_field: str) -> MemoryEstimate:
    """:func:`memory_estimate` from the sizes: ``agents`` are ``(path, kind, size, rho)``,
    ``in_range`` how many targets each agent has in range at a step."""
    targets = min(targets, SIZE_CAP)
    in_range = [min(n, SIZE_CAP) for n in in_range]
    evaluation: list[tuple[str, str, int]] = []
    once: list[tuple[str, str, int]] = []
    for path, kind, size, rho in agents:
        e, o = _agent_parts(path, kind, size, points, targets, rho)
        evaluation += e
        once += o
    evaluation.append((_STEPS_FIELD, f"{points - 1:.3g} steps", points * STEP_SHARED_BYTES))
    own = [(target_field, f"{targets} targets",
            targets * (TARGET_BYTES + TARGET_AGENT_BYTES * len(agents)))]
    if moving:
        own.append((_STEPS_FIELD, f"{targets} moving targets' positions at {points - 1:.3g} "
                    "steps", points * targets * TRACK_BYTES))
    if agents and targets > 1:
        # the tour starts' shortest tour and partition: M x M distances (and the (M, M, 2)
        # differences they are made of), the split's cost tables, one per agent
        once.append((target_field, f"the tours through {targets} targets of a tour start",
                     (5 + len(agents)) * 8 * targets * targets))
    pairs = sum(int(points * n) for n in in_range)
    evaluation.append((target_field, f"{pairs:.3g} detections of targets in sensing range",
                       pairs * PAIR_BYTES))
    evaluation += own
    merged: dict[tuple[str, str], int] = {}
    for field_, what, size in evaluation:
        merged[(field_, what)] = merged.get((field_, what), 0) + size
    parts = sorted(((f, w, b) for (f, w), b in merged.items()), key=lambda p: -p[2])
    eval_total = sum(b for _, _, b in parts)
    by_field: dict[str, int] = {}
    for f, _, b in parts:
        by_field[f] = by_field.get(f, 0) + b
    top_field = max(by_field, key=lambda f: by_field[f])
    top_what = next(w for f, w, _ in parts if f == top_field)
    total, field_, what = eval_total, top_field, top_what
    if once:
        f, w, b = max(once, key=lambda p: p[2])
        peak = b + sum(size for _, _, size in own)
        if peak > total:
            total, field_, what = peak, f, w
        parts = sorted(parts + once, key=lambda p: -p[2])
    return MemoryEstimate(total=int(total), parts=tuple(parts), field=field_, what=what,
                          evaluation=int(eval_total))


def check_memory(scenario: Scenario, copies: int = 1) -> MemoryEstimate:
    """:func:`memory_estimate`, or a :class:`ScenarioError` naming the field that drives it
    if ``copies`` evaluations at once (e.g. one per worker process) need more than
    :func:`available_memory`."""
    where = scenario.source or "<scenario>"
    return _check_memory(_Checker(where), memory_estimate(scenario), copies)


def _check_memory(check: _Checker, estimate: MemoryEstimate, copies: int = 1) -> MemoryEstimate:
    need = estimate.total * copies
    available = available_memory()
    if need > available:
        times = f" for {copies} evaluations at once" if copies > 1 else ""
        check.fail(estimate.field, f"is too large for this machine's memory: about "
                   f"{_bytes(need)} needed{times} ({estimate.what}), {_bytes(available)} "
                   "available")
    return estimate
