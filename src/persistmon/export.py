"""Plans a robot can fly: a result's trajectories as waypoint files (``persistmon export``).

Each agent's waypoints are its flown path over one period of its closed curve (the plan
repeats with that period: a persistent patrol loops), sampled finely at constant speed and
decimated by Douglas-Peucker to a tolerance, so that the polyline through the waypoints stays
within the tolerance of the plan. A curve that does not close (a Fourier curve whose ``fx`` is
no ratio of small integers) and a result that holds positions only (a baseline, a
closed-loop ``simulate`` run) are exported as the path flown over the horizon, without a loop.

Positions are planned in the local metric frame; the files give them in the scenario's
coordinates (:meth:`~persistmon.frame.Frame.to_scenario`) and, for a geographic scenario or
with an ``origin``, as longitude and latitude (:meth:`~persistmon.frame.Frame.to_lonlat`).

Formats (:data:`FORMATS`): ``geojson`` (a LineString per agent, its sensing footprint as a
Polygon on request), ``csv`` (a row per waypoint), ``kml`` (Google Earth), ``qgc-wpl`` (the
"QGC WPL 110" text of ArduPilot and PX4 ground stations, a file per agent) and ``plan``
(QGroundControl's ``.plan`` JSON, a file per agent). The mission files express the loop with a
``MAV_CMD_DO_JUMP`` back to the first patrol waypoint; see docs/export.md.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape

import numpy as np

from .frame import Frame
from .results import Result, dumps, write_atomic

#: the export formats, in the order ``--help`` lists them
FORMATS = ("geojson", "csv", "kml", "qgc-wpl", "plan")
#: formats that write one file per agent
PER_AGENT = ("qgc-wpl", "plan")
#: formats that need longitude and latitude
NEEDS_LONLAT = ("kml", "qgc-wpl", "plan")
#: the file suffix of each format (a file per agent: ``<stem>.agent<n><suffix>``)
SUFFIX = {"geojson": ".geojson", "csv": ".csv", "kml": ".kml", "qgc-wpl": ".waypoints",
          "plan": ".plan"}

MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_DO_JUMP = 177
MAV_CMD_DO_CHANGE_SPEED = 178
#: DO_CHANGE_SPEED's param 1: the speed given is the ground speed
SPEED_TYPE_GROUND = 1.0
MAV_FRAME_GLOBAL = 0
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
#: MAV_AUTOPILOT_GENERIC and MAV_TYPE_GENERIC in a ``.plan``: the file names no firmware or
#: vehicle (the plan is the same for any)
MAV_AUTOPILOT_GENERIC = 0
MAV_TYPE_GENERIC = 0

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


# -- the formats --------------------------------------------------------------------------

def _coords(plan: Plan, xy: np.ndarray, lonlat: bool) -> np.ndarray:
    if lonlat:
        out = plan.frame.to_lonlat(xy)
        if out is None:  # pragma: no cover - a geographic frame always maps
            raise ExportError("the scenario's frame gives no longitude and latitude")
        return np.asarray(out, dtype=float)
    return np.asarray(plan.frame.to_scenario(xy), dtype=float)


def _rounded(values: np.ndarray, lonlat: bool) -> list:
    """Coordinates rounded to 1e-9 degree (about 0.1 mm), else to 1e-6 units."""
    return np.round(values, 9 if lonlat else 6).tolist()


def _footprint(path: AgentPath, tolerance: float):
    """The sensing footprint: the waypoints' polyline buffered by the footprint radius, its
    outline simplified to ``tolerance``, exterior rings counter-clockwise and holes clockwise
    (RFC 7946's right-hand rule; x east and y north keep the sense in lon and lat)."""
    from shapely.geometry import LineString, MultiPolygon, Point
    from shapely.geometry.polygon import orient

    geom = (LineString(path.xy) if len(path.xy) > 1 else Point(path.xy[0]))
    shape = geom.buffer(path.footprint_radius, quad_segs=16).simplify(tolerance)
    if shape.geom_type == "MultiPolygon":
        return MultiPolygon([orient(p, 1.0) for p in shape.geoms])
    return orient(shape, 1.0)


def _ring_coords(plan: Plan, ring, lonlat: bool) -> list:
    return _rounded(_coords(plan, np.asarray(ring.coords, dtype=float), lonlat), lonlat)


def _loop_text(plan: Plan, path: AgentPath) -> str:
    if path.closed:
        return f"repeats every {path.period:.6g} s"
    return "flown once, no loop"


def geojson(plan: Plan, footprint: bool = False) -> dict[str, Any]:
    """A GeoJSON FeatureCollection: a LineString per agent (``properties.times``: the plan's
    time at each vertex, s; ``period``: s of a lap, null for a path flown once), and with
    ``footprint`` its sensing footprint as a Polygon (or MultiPolygon). Coordinates are
    ``[lon, lat]`` for a geographic scenario (RFC 7946), else the scenario's own."""
    lonlat = plan.frame.geographic
    features = []
    for p in plan.agents:
        features.append({
            "type": "Feature",
            "geometry": {"type": "LineString",
                         "coordinates": _rounded(_coords(plan, p.xy, lonlat), lonlat)},
            "properties": {
                "kind": "path", "agent": p.agent, "times": np.round(p.t, 6).tolist(),
                "period": p.period, "closed": p.closed, "loop": _loop_text(plan, p),
                "laps": plan.laps(p), "speed": p.speed, "tolerance": plan.tolerance,
                "sensing_radius": p.sensing_radius,
            },
        })
        if footprint:
            shape = _footprint(p, plan.tolerance)
            polys = [shape] if shape.geom_type == "Polygon" else list(shape.geoms)
            rings = [[_ring_coords(plan, poly.exterior, lonlat)]
                     + [_ring_coords(plan, r, lonlat) for r in poly.interiors] for poly in polys]
            geom = ({"type": "Polygon", "coordinates": rings[0]} if len(rings) == 1
                    else {"type": "MultiPolygon", "coordinates": rings})
            features.append({"type": "Feature", "geometry": geom,
                             "properties": {"kind": "footprint", "agent": p.agent,
                                            "radius": p.footprint_radius}})
    return {"type": "FeatureCollection", "name": plan.name, "features": features}


#: the CSV columns (``lon``, ``lat`` only for a geographic scenario or with ``--origin``)
CSV_COLUMNS = ("agent", "t", "x", "y", "lon", "lat", "heading", "speed")


def csv_text(plan: Plan) -> str:
    """A row per waypoint: agent, t (s from the start of the plan), x, y (the scenario's
    coordinates; the planning frame's metres where those are longitude and latitude), lon,
    lat (degrees, geographic scenarios or with an origin), heading (degrees clockwise from
    north, the scenario's +y axis when it is not geographic), speed (the agent's, m/s)."""
    lonlat = plan.frame.geographic
    columns = [c for c in CSV_COLUMNS if lonlat or c not in ("lon", "lat")]
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for p in plan.agents:
        xy = _coords(plan, p.xy, False)
        ll = _coords(plan, p.xy, True) if lonlat else None
        if ll is not None and np.allclose(xy, ll, rtol=0.0, atol=1e-12):
            xy = p.xy  # the scenario's coordinates are lon and lat: x, y its local metres
        for k in range(len(p.xy)):
            row = [p.agent, f"{p.t[k]:.6f}", f"{xy[k, 0]:.6f}", f"{xy[k, 1]:.6f}"]
            if ll is not None:
                row += [f"{ll[k, 0]:.9f}", f"{ll[k, 1]:.9f}"]
            row += [f"{p.heading[k]:.3f}", f"{p.speed:g}"]
            writer.writerow(row)
    return buf.getvalue()


def _lonlat_error(name: str, fmt: str) -> ExportError:
    return ExportError(f"--origin: --format {fmt} needs longitude and latitude, and the "
                       f"scenario {name!r} is not geographic (no [mission] crs): give "
                       "--origin LON,LAT to place its (0, 0) there (x east, y north, "
                       "metres), or use --format geojson or csv")


def _need_lonlat(plan: Plan, fmt: str) -> None:
    if not plan.frame.geographic:
        raise _lonlat_error(plan.name, fmt)


def check_options(scenario, fmt: str, *, origin: tuple[float, float] | None = None,
                  altitude: float | None = None) -> None:
    """Refuse, before any work, options that cannot make ``fmt`` for ``scenario``: an unknown
    format, a format that needs longitude and latitude for a non-geographic scenario without
    ``origin``, an ``origin`` for a geographic one, a mission format without ``altitude``."""
    if fmt not in FORMATS:
        raise ExportError(f"--format: must be one of {', '.join(FORMATS)} (got {fmt!r})")
    geographic = scenario.frame.geographic
    if origin is not None and geographic:
        raise ExportError(f"--origin: the scenario {scenario.name!r} is geographic already "
                          "(its coordinates are longitude and latitude)")
    if fmt in NEEDS_LONLAT and not geographic and origin is None:
        raise _lonlat_error(scenario.name, fmt)
    if fmt in PER_AGENT and altitude is None:
        raise ExportError(f"--altitude: --format {fmt} needs the altitude to fly at (metres "
                          "above home)")


def kml_text(plan: Plan, altitude: float | None = None, footprint: bool = False) -> str:
    """A KML document: a Placemark LineString per agent (``lon,lat[,alt]``; at ``altitude``
    m above the ground if given, else on it), and with ``footprint`` its footprint Polygon."""
    _need_lonlat(plan, "kml")
    mode = "clampToGround" if altitude is None else "relativeToGround"

    def coords(xy: np.ndarray) -> str:
        ll = _coords(plan, xy, True)
        alt = "" if altitude is None else f",{altitude:g}"
        return " ".join(f"{lon:.9f},{lat:.9f}{alt}" for lon, lat in ll)

    out = ['<?xml version="1.0" encoding="UTF-8"?>',
           '<kml xmlns="http://www.opengis.net/kml/2.2">', "<Document>",
           f"<name>{escape(plan.name)}</name>"]
    for p in plan.agents:
        out += ["<Placemark>", f"<name>agent {p.agent}</name>",
                f"<description>{escape(_loop_text(plan, p))}; speed {p.speed:g} m/s; "
                f"waypoints within {plan.tolerance:g} m of the plan</description>",
                "<ExtendedData>",
                f'<Data name="agent"><value>{p.agent}</value></Data>',
                f'<Data name="period"><value>{"" if p.period is None else repr(p.period)}'
                "</value></Data>",
                f'<Data name="speed"><value>{p.speed!r}</value></Data>',
                "</ExtendedData>",
                "<LineString>", "<tessellate>1</tessellate>",
                f"<altitudeMode>{mode}</altitudeMode>",
                f"<coordinates>{coords(p.xy)}</coordinates>", "</LineString>", "</Placemark>"]
        if footprint:
            shape = _footprint(p, plan.tolerance)
            polys = [shape] if shape.geom_type == "Polygon" else list(shape.geoms)
            for poly in polys:
                ring = ["<Polygon>", "<outerBoundaryIs><LinearRing><coordinates>"
                        + " ".join(f"{lon:.9f},{lat:.9f}" for lon, lat in
                                   _coords(plan, np.asarray(poly.exterior.coords), True))
                        + "</coordinates></LinearRing></outerBoundaryIs>"]
                for hole in poly.interiors:
                    ring.append("<innerBoundaryIs><LinearRing><coordinates>"
                                + " ".join(f"{lon:.9f},{lat:.9f}" for lon, lat in
                                           _coords(plan, np.asarray(hole.coords), True))
                                + "</coordinates></LinearRing></innerBoundaryIs>")
                ring.append("</Polygon>")
                out += ["<Placemark>", f"<name>agent {p.agent} footprint</name>", *ring,
                        "</Placemark>"]
    out += ["</Document>", "</kml>"]
    return "\n".join(out) + "\n"


def _repeat_count(plan: Plan, path: AgentPath, repeat: int | None) -> int:
    """The DO_JUMP's repeat count: ``repeat`` if given, else the laps that fill the horizon
    less the first."""
    return plan.laps(path) - 1 if repeat is None else int(repeat)


def mission_items(plan: Plan, path: AgentPath, altitude: float,
                  repeat: int | None = None, fmt: str = "qgc-wpl") -> list[dict[str, Any]]:
    """The MAVLink mission of one agent: home (seq 0: the first waypoint, at the ground,
    frame MAV_FRAME_GLOBAL); a MAV_CMD_DO_CHANGE_SPEED to the agent's ground speed (seq 1);
    a MAV_CMD_NAV_WAYPOINT per waypoint at ``altitude`` m above home
    (MAV_FRAME_GLOBAL_RELATIVE_ALT, from seq 2); and, for a closed path, a MAV_CMD_DO_JUMP to
    seq 2 (the first patrol waypoint) repeated ``repeat`` times (default: the laps that fill
    the horizon less one; the vehicle flies 1 + repeat laps). Each item: ``seq``,
    ``command``, ``frame``, ``params`` (1 to 4), ``lat``, ``lon``, ``alt``."""
    _need_lonlat(plan, fmt)
    ll = _coords(plan, path.xy, True)
    items = [{"seq": 0, "command": MAV_CMD_NAV_WAYPOINT, "frame": MAV_FRAME_GLOBAL,
              "params": [0.0, 0.0, 0.0, 0.0], "lat": ll[0, 1], "lon": ll[0, 0], "alt": 0.0},
             {"seq": 1, "command": MAV_CMD_DO_CHANGE_SPEED, "frame": MAV_FRAME_MISSION,
              "params": [SPEED_TYPE_GROUND, float(path.speed), -1.0, 0.0],
              "lat": 0.0, "lon": 0.0, "alt": 0.0}]
    first = len(items)
    for lon, lat in ll:
        items.append({"seq": len(items), "command": MAV_CMD_NAV_WAYPOINT,
                      "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT, "params": [0.0, 0.0, 0.0, 0.0],
                      "lat": lat, "lon": lon, "alt": float(altitude)})
    if path.closed:
        items.append({"seq": len(items), "command": MAV_CMD_DO_JUMP, "frame": MAV_FRAME_MISSION,
                      "params": [float(first), float(_repeat_count(plan, path, repeat)), 0.0,
                                 0.0],
                      "lat": 0.0, "lon": 0.0, "alt": 0.0})
    return items


def qgc_wpl_text(plan: Plan, path: AgentPath, altitude: float,
                 repeat: int | None = None) -> str:
    """The "QGC WPL 110" text of one agent's mission (:func:`mission_items`): tab-separated
    seq, current (1 for home), frame, command, params 1-4, lat, lon, alt, autocontinue."""
    lines = ["QGC WPL 110"]
    for it in mission_items(plan, path, altitude, repeat):
        p = it["params"]
        lines.append("\t".join([
            str(it["seq"]), "1" if it["seq"] == 0 else "0", str(it["frame"]),
            str(it["command"]), *(f"{v:.8g}" for v in p), f"{it['lat']:.10f}",
            f"{it['lon']:.10f}", f"{it['alt']:.6f}", "1"]))
    return "\n".join(lines) + "\n"


def qgc_plan(plan: Plan, path: AgentPath, altitude: float,
             repeat: int | None = None) -> dict[str, Any]:
    """QGroundControl's ``.plan`` JSON of one agent's mission (:func:`mission_items`, home as
    ``plannedHomePosition``): SimpleItems of MAV_CMD_NAV_WAYPOINT in
    MAV_FRAME_GLOBAL_RELATIVE_ALT, params ``[0, 0, 0, null, lat, lon, alt]``, after a
    MAV_CMD_DO_CHANGE_SPEED (doJumpId 1), and for a closed path a MAV_CMD_DO_JUMP whose param
    1 is the ``doJumpId`` of the first waypoint (2)."""
    items = mission_items(plan, path, altitude, repeat, "plan")
    home, rest = items[0], items[1:]
    out = []
    for it in rest:
        jump_id = it["seq"]  # QGroundControl numbers its items 1, 2, ... (home is not one)
        if it["command"] == MAV_CMD_NAV_WAYPOINT:
            out.append({"AMSLAltAboveTerrain": None, "Altitude": it["alt"], "AltitudeMode": 1,
                        "autoContinue": True, "command": MAV_CMD_NAV_WAYPOINT,
                        "doJumpId": jump_id, "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT,
                        "params": [0, 0, 0, None, round(float(it["lat"]), 10),
                                   round(float(it["lon"]), 10), it["alt"]],
                        "type": "SimpleItem"})
        else:  # DO_CHANGE_SPEED, DO_JUMP (param 1: the doJumpId of the first waypoint)
            out.append({"autoContinue": True, "command": it["command"], "doJumpId": jump_id,
                        "frame": MAV_FRAME_MISSION,
                        "params": [*it["params"], 0, 0, 0], "type": "SimpleItem"})
    return {
        "fileType": "Plan", "version": 1, "groundStation": "persistmon",
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {
            "version": 2, "firmwareType": MAV_AUTOPILOT_GENERIC, "vehicleType": MAV_TYPE_GENERIC,
            "globalPlanAltitudeMode": 1, "cruiseSpeed": path.speed, "hoverSpeed": path.speed,
            "plannedHomePosition": [round(float(home["lat"]), 10),
                                    round(float(home["lon"]), 10), 0],
            "items": out,
        },
    }


# -- writing ------------------------------------------------------------------------------

def output_paths(fmt: str, out: str | Path, agents: int) -> list[Path]:
    """The files a format writes for ``out``: ``out`` itself, or for a format of a file
    per agent and more than one agent ``<stem>.agent<n><suffix>`` beside it."""
    out = Path(out)
    if fmt not in PER_AGENT or agents == 1:
        return [out]
    return [out.with_name(f"{out.stem}.agent{n}{out.suffix}") for n in range(agents)]


def default_out(fmt: str, result_path: str | Path) -> Path:
    """Without ``--out``: ``<result stem><suffix>`` beside the result (``result.geojson``)."""
    p = Path(result_path)
    return p.with_name(p.stem + SUFFIX[fmt])


def write(plan: Plan, fmt: str, out: str | Path, *, altitude: float | None = None,
          footprint: bool = False, repeat: int | None = None) -> list[Path]:
    """Write ``plan`` as ``fmt`` to ``out`` (see :func:`output_paths`), each file
    atomically; returns the paths written."""
    if fmt not in FORMATS:
        raise ExportError(f"--format: must be one of {', '.join(FORMATS)} (got {fmt!r})")
    if fmt in NEEDS_LONLAT:
        _need_lonlat(plan, fmt)
    if fmt in PER_AGENT and altitude is None:
        raise ExportError(f"--altitude: --format {fmt} needs the altitude to fly at (metres "
                          "above home)")
    paths = output_paths(fmt, out, len(plan.agents))
    if fmt == "geojson":
        blobs = [dumps(geojson(plan, footprint), indent=1)]
    elif fmt == "csv":
        blobs = [csv_text(plan)]
    elif fmt == "kml":
        blobs = [kml_text(plan, altitude, footprint)]
    elif fmt == "qgc-wpl":
        blobs = [qgc_wpl_text(plan, p, altitude, repeat) for p in plan.agents]
    else:
        blobs = [json.dumps(qgc_plan(plan, p, altitude, repeat), indent=4, allow_nan=False)
                 for p in plan.agents]
    return [write_atomic(path, blob.encode("utf-8")) for path, blob in zip(paths, blobs,
                                                                              strict=True)]
