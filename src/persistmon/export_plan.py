"""A result's plan as waypoints: what :mod:`persistmon.export` writes in every format.

Each agent's waypoints are its flown path over one period of its closed curve, sampled finely
at constant speed and decimated by Douglas-Peucker to a tolerance, with every chord kept in the
mission's free space (module :mod:`persistmon.export` says more; it re-exports the public
names here).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .frame import Frame
from .results import Result

#: fine samples per lap at most (the decimation's input)
MAX_SAMPLES = 2_000_000
#: sample spacing as a fraction of the tolerance
SPACING = 0.25
#: the largest integer period (in the curve parameter) a curve without a fixed period is
#: tried for: a Fourier curve closes when ``fx = p / q`` with ``q`` at most this
MAX_INTEGER_PERIOD = 16


class ExportError(ValueError):
    """An export that cannot be made (one line naming the option or the file)."""


@dataclass(frozen=True)
class AgentPath:
    """One agent's waypoints: planning-frame ``xy`` ``(n, 2)``, the plan's times ``t`` (s) at
    them, the heading of the plan there (degrees clockwise from north, ``[0, 360)``), the
    agent's ``speed``; ``closed``: the path is one lap, its last waypoint the first, and it
    repeats every ``period`` seconds; else ``period`` is None and ``note`` says why."""

    agent: int
    xy: np.ndarray
    t: np.ndarray
    heading: np.ndarray
    speed: float
    closed: bool
    period: float | None
    sensing_radius: float
    footprint_radius: float
    #: the fine samples of the plan the waypoints were decimated from ``(m, 2)``
    samples: np.ndarray = field(repr=False)
    #: the largest distance of the plan between two samples from the chord joining them
    sampling_error: float = 0.0
    note: str = ""


@dataclass(frozen=True)
class Plan:
    """What the export writes: every agent's :class:`AgentPath`, the frame to report them in,
    the decimation tolerance (m), the scenario's horizon (s) and name."""

    agents: tuple[AgentPath, ...]
    frame: Frame
    tolerance: float
    horizon: float
    name: str

    def laps(self, path: AgentPath) -> int:
        """How many laps of a closed path fill the horizon (at least 1)."""
        if not path.closed or not path.period:
            return 1
        return max(1, math.ceil(self.horizon / path.period - 1e-9))


# -- the frame a plan is reported in --------------------------------------------------------

class PlacedFrame(Frame):
    """A non-geographic scenario placed on the Earth: its coordinates are metres east (x)
    and north (y) of ``origin`` (longitude, latitude), by an azimuthal equidistant projection
    about it (exact distances and bearings from the origin)."""

    def __init__(self, base: Frame, origin: tuple[float, float]):
        from pyproj import Transformer

        self.base = base
        self.origin = (float(origin[0]), float(origin[1]))
        lon, lat = self.origin
        self._inverse = Transformer.from_crs(
            f"+proj=aeqd +lat_0={lat!r} +lon_0={lon!r} +datum=WGS84 +units=m", "EPSG:4326",
            always_xy=True)

    def to_local(self, xy):
        return self.base.to_local(xy)

    def to_scenario(self, xy):
        return self.base.to_scenario(xy)

    @property
    def geographic(self) -> bool:
        return True

    def to_lonlat(self, xy):
        s = np.asarray(self.base.to_scenario(xy), dtype=float)
        lon, lat = self._inverse.transform(s[..., 0], s[..., 1])
        return np.stack([np.asarray(lon, dtype=float), np.asarray(lat, dtype=float)], axis=-1)

    def describe(self) -> dict:
        return {"kind": "placed", "origin": list(self.origin), "base": self.base.describe()}

    def __eq__(self, other: object) -> bool:
        return (isinstance(other, PlacedFrame) and other.origin == self.origin
                and other.base == self.base)

    def __hash__(self) -> int:
        return hash(("placed", self.origin))


def parse_origin(text: str) -> tuple[float, float]:
    """``LON,LAT`` in degrees; a ``ValueError`` saying what is wrong."""
    parts = text.split(",")
    try:
        lon, lat = (float(p) for p in parts)
    except ValueError:
        raise ValueError(f"must be LON,LAT in degrees (got {text!r})") from None
    if not (math.isfinite(lon) and -180.0 <= lon <= 180.0 and math.isfinite(lat)
            and -85.0 <= lat <= 85.0):
        raise ValueError(f"must be LON,LAT with LON in [-180, 180] and LAT in [-85, 85] "
                         f"(got {text!r})")
    return lon, lat


# -- from a result to waypoints ----------------------------------------------------------

def douglas_peucker(points: np.ndarray, tolerance: float,
                    allowed: Callable[[np.ndarray, np.ndarray], bool] | None = None
                    ) -> np.ndarray:
    """The indices (ascending, the first and the last among them) of the points the
    Douglas-Peucker algorithm keeps: every point dropped lies within ``tolerance`` of the
    segment between the kept points around it. A closed path (its last point its first) is
    split first at the point farthest from its start. ``allowed(a, b)``: whether the segment
    from ``a`` to ``b`` may be flown (e.g. it stays in the free space); a segment that may
    not is split at its farthest point too, whatever the tolerance."""
    points = np.asarray(points, dtype=float)
    n = len(points)
    if n <= 2:
        return np.arange(n)
    keep = np.zeros(n, dtype=bool)
    keep[0] = keep[-1] = True
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        a, b = points[i], points[j]
        inner = points[i + 1:j]
        ab = b - a
        denom = float(ab @ ab)
        if denom > 0.0:
            u = np.clip((inner - a) @ ab / denom, 0.0, 1.0)
            d = np.hypot(*(inner - a - u[:, None] * ab).T)
        else:
            d = np.hypot(*(inner - a).T)
        k = int(np.argmax(d))
        if d[k] > tolerance or (allowed is not None and not allowed(a, b)):
            k += i + 1
            keep[k] = True
            stack.append((i, k))
            stack.append((k, j))
    return np.flatnonzero(keep)


def _chord_error(samples: np.ndarray, tangents: np.ndarray) -> float:
    """A bound on how far the plan strays from the chords between its samples: a chord of
    length ``s`` whose end tangents turn by ``theta`` (< 90 degrees) departs from an arc of
    that turn by at most ``s tan(theta / 2) / 2``."""
    if len(samples) < 2:
        return 0.0
    s = np.hypot(*np.diff(samples, axis=0).T)
    unit = tangents / np.maximum(np.hypot(*tangents.T), 1e-300)[:, None]
    cos = np.clip(np.sum(unit[:-1] * unit[1:], axis=1), -1.0, 1.0)
    theta = np.arccos(cos)
    if np.any(theta >= np.pi / 2):
        return float(np.max(s))  # a cusp between two samples: no better bound than the step
    return float(np.max(s * np.tan(theta / 2) / 2))


def _integer_period(family, z: np.ndarray) -> int | None:
    """The smallest integer ``q <= MAX_INTEGER_PERIOD`` with ``c(rho + q) = c(rho)`` (to
    round-off) for a family without a fixed period, else None."""
    rho = np.linspace(0.0, 1.0, 97)
    base = np.asarray(family.curve(z, rho, 0), dtype=float)
    scale = 1.0 + float(np.max(np.abs(base)))
    for q in range(1, MAX_INTEGER_PERIOD + 1):
        shifted = np.asarray(family.curve(z, rho + q, 0), dtype=float)
        if float(np.max(np.abs(shifted - base))) <= 1e-9 * scale:
            return q
    return None


def _lap_length(family, z: np.ndarray, extent: float) -> float:
    """The arc length of the curve over ``rho`` in ``[0, extent]`` (the motion's own
    quadrature, so a lap flown at constant speed ends where it began)."""
    from .motion import arc_length

    return arc_length(family, z, extent)


def _headings(frame: Frame, xy: np.ndarray, tangent: np.ndarray) -> np.ndarray:
    """Degrees clockwise from north (``[0, 360)``) of the direction ``tangent`` at ``xy``:
    true north for a geographic frame, else the +y axis of the scenario's coordinates."""
    unit = tangent / np.maximum(np.hypot(*tangent.T), 1e-300)[:, None]
    step = 0.5  # metres along the tangent
    if frame.geographic:
        from pyproj import Geod

        a = frame.to_lonlat(xy)
        b = frame.to_lonlat(xy + step * unit)
        azimuth, _, _ = Geod(ellps="WGS84").inv(a[:, 0], a[:, 1], b[:, 0], b[:, 1])
        return np.mod(np.asarray(azimuth, dtype=float), 360.0)
    d = np.asarray(frame.to_scenario(xy + step * unit)) - np.asarray(frame.to_scenario(xy))
    return np.mod(np.degrees(np.arctan2(d[:, 0], d[:, 1])), 360.0)


def _sample_curve(family, z: np.ndarray, speed: float, duration: float, length: float,
                  tolerance: float, agent: int):
    """The plan at constant speed over ``duration`` s (``length`` of arc): times, positions
    and tangents at spacing about ``SPACING * tolerance``."""
    from .motion import fly

    steps = max(1000, math.ceil(length / (SPACING * tolerance)))
    if steps > MAX_SAMPLES:
        need = length / (SPACING * MAX_SAMPLES)
        raise ExportError(f"--tolerance: {tolerance:g} is too small for agent {agent}'s "
                          f"path of length {length:.6g}: give at least {need:.3g}")
    motion = fly(family, z, speed, duration / steps, steps)
    t = np.arange(steps + 1) * (duration / steps)
    return t, np.array(motion.position), np.array(motion.velocity)


def _agent_path(problem, n: int, z: np.ndarray, frame: Frame, tolerance: float,
                horizon: float, free: FreeSpace) -> AgentPath:
    """Agent ``n``'s waypoints from its curve ``z`` (internal parameters)."""
    family = problem.families[n]
    speed = float(problem.speed[n])
    note = ""
    extent = family.period
    if extent is None:
        q = _integer_period(family, z)
        extent = None if q is None else float(q)
        if q is None:
            note = (f"agent {n}'s {family.kind} curve does not close (it has no period of "
                    f"at most {MAX_INTEGER_PERIOD} in its parameter): exported as flown over "
                    f"the horizon ({horizon:g} s), without a loop (a spline, ellipse or "
                    "lissajous trajectory always loops)")
    if extent is not None:
        length = _lap_length(family, z, extent)
        duration = length / speed
    else:
        duration = horizon
        length = speed * horizon
    t, samples, tangents = _sample_curve(family, z, speed, duration, length, tolerance, n)
    closed = extent is not None
    if closed:
        samples[-1] = samples[0]  # the lap ends where it began (to round-off already)
    return _decimate(problem, n, frame, tolerance, t, samples, tangents, speed, closed,
                     duration if closed else None, note, free)


def _decimate(problem, n, frame, tolerance, t, samples, tangents, speed, closed, period,
              note, free: FreeSpace) -> AgentPath:
    error = _chord_error(samples, tangents)
    if error >= 0.5 * tolerance:
        raise ExportError(f"--tolerance: {tolerance:g} is too small for agent {n}'s path "
                          f"sampled at {len(samples)} points (between them it strays "
                          f"{error:.3g} from its chords)")
    allowed, excursion = free.segments_for(samples)
    if excursion > 0.0:
        note = "; ".join(filter(None, [note, _outside_note(n, excursion)]))
    keep = douglas_peucker(samples, tolerance - error, allowed)
    radius = float(problem.radius[n])
    reach = problem.sensors[n].support(radius)
    return AgentPath(
        agent=n, xy=samples[keep], t=t[keep], heading=_headings(frame, samples[keep],
                                                                tangents[keep]),
        speed=speed, closed=closed, period=period, sensing_radius=radius,
        footprint_radius=radius if reach is None else float(reach), samples=samples,
        sampling_error=error, note=note)


def _positions_path(problem, n: int, result: Result, frame: Frame, tolerance: float,
                    free: FreeSpace) -> AgentPath:
    """Agent ``n``'s waypoints from the positions a result stores (no curve to fly)."""
    pos = np.asarray(result.positions[n], dtype=float)
    t = np.arange(len(pos)) * float(result.time_step)
    tangents = np.gradient(pos, axis=0)
    still = np.hypot(*tangents.T) == 0
    tangents[still] = [0.0, 1.0]
    # a polyline through the stored positions: what lies between them is not known, so the
    # positions themselves are the plan
    allowed, excursion = free.segments_for(pos)
    keep = douglas_peucker(pos, tolerance, allowed)
    radius = float(problem.radius[n])
    reach = problem.sensors[n].support(radius)
    what = "closed-loop run" if result.method == "simulate" else f"{result.method} result"
    note = (f"agent {n}: a {what} holds positions only: exported as flown over the horizon, "
            "without a loop")
    if excursion > 0.0:
        note += "; " + _outside_note(n, excursion)
    return AgentPath(
        agent=n, xy=pos[keep], t=t[keep], heading=_headings(frame, pos[keep], tangents[keep]),
        speed=float(problem.speed[n]), closed=False, period=None, sensing_radius=radius,
        footprint_radius=radius if reach is None else float(reach), samples=pos, note=note)


class FreeSpace:
    """Where the waypoints' segments may go: the mission's free space, the area less every
    obstacle (hidden ones too: they are there, only the planner does not know them
    beforehand), grown by a hair so that a plan along an edge counts as inside."""

    def __init__(self, scenario):
        import shapely

        from .geometry import free_space

        m = scenario.mission
        self.slack = 1e-9 * max(1.0, float(m.width), float(m.height))
        self.shape = free_space(scenario, known_only=False)
        self.grown = self.shape.buffer(self.slack)
        shapely.prepare(self.grown)

    def segments_for(self, samples: np.ndarray
                     ) -> tuple[Callable[[np.ndarray, np.ndarray], bool], float]:
        """The test of a segment for a path sampled at ``samples``, and how far the polyline
        through the samples leaves the free space (0 for a plan that keeps inside). A plan
        that leaves it by ``e`` between the result's time steps (feasibility is checked at
        the steps) may have segments out by ``e``, no more: so the decimation need not split
        down to the samples there."""
        import shapely
        from shapely.geometry import LineString

        excursion = 0.0
        if len(samples) > 1:
            # the parts of the sampled polyline outside, cut fine: how deep they go
            outside = LineString(samples).difference(self.grown)
            if not outside.is_empty:
                step = max(self.slack, 1e-3 * float(np.max(np.hypot(*np.diff(samples,
                                                                              axis=0).T))))
                pts = shapely.points(shapely.get_coordinates(shapely.segmentize(outside,
                                                                                 step)))
                excursion = float(shapely.distance(self.shape, pts).max())
        free = self.grown
        if excursion > 0.0:
            free = self.shape.buffer(excursion + 2.0 * self.slack)
            shapely.prepare(free)

        def allowed(a: np.ndarray, b: np.ndarray) -> bool:
            return bool(free.covers(LineString([a, b])))

        return allowed, excursion


def _outside_note(n: int, excursion: float) -> str:
    return (f"agent {n}'s plan comes up to {excursion:.3g} outside the free space (a plan "
            "checked feasible, between the result's time steps only); its waypoints keep "
            "within that depth")


def plan_from_result(result: Result, tolerance: float = 1.0,
                     origin: tuple[float, float] | None = None) -> Plan:
    """Every agent's waypoints (:class:`AgentPath`) of ``result``, decimated to
    ``tolerance`` (m); ``origin`` ``(lon, lat)`` places a non-geographic scenario's (0, 0)
    there.

    Raises:
        ExportError: a non-positive tolerance, an ``origin`` for a geographic scenario, or a
            tolerance too small to sample the plan at.
    """
    from .problem import Problem

    if not (math.isfinite(tolerance) and tolerance > 0):
        raise ExportError(f"--tolerance: must be a number > 0 (got {tolerance!r})")
    scn = result.scenario
    frame = scn.frame
    if origin is not None:
        if frame.geographic:
            raise ExportError(f"--origin: the scenario {scn.name!r} is geographic already "
                              "(its coordinates are longitude and latitude)")
        frame = PlacedFrame(frame, origin)
    problem = Problem(scn)
    horizon = float(scn.mission.horizon)
    curves = result.parameters.size > 0 and result.method != "simulate"
    free = FreeSpace(scn)
    paths = []
    if curves:
        parts = problem.split(problem.to_internal(problem.check_public(result.parameters)))
        for n, z in enumerate(parts):
            paths.append(_agent_path(problem, n, z, frame, tolerance, horizon, free))
    else:
        for n in range(len(scn.agents)):
            paths.append(_positions_path(problem, n, result, frame, tolerance, free))
    return Plan(agents=tuple(paths), frame=frame, tolerance=float(tolerance), horizon=horizon,
                name=scn.name)
