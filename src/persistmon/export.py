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
from pathlib import Path
from typing import Any
from xml.sax.saxutils import escape

import numpy as np

# the plan building (module export_plan), re-exported: callers import it from here
from .export_plan import (
    MAX_INTEGER_PERIOD,
    MAX_SAMPLES,
    SPACING,
    AgentPath,
    ExportError,
    FreeSpace,
    PlacedFrame,
    Plan,
    douglas_peucker,
    parse_origin,
    plan_from_result,
)
from .results import dumps, write_atomic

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
    """The sensing footprint: the waypoints' polyline buffered by the footprint radius (16
    segments a quarter circle: within 0.5% of the radius inside the true buffer; not
    simplified, which would cut its outline inwards and under-report the area covered by
    up to a quarter), exterior rings counter-clockwise and holes clockwise (RFC 7946's
    right-hand rule; x east and y north keep the sense in lon and lat)."""
    from shapely.geometry import LineString, MultiPolygon, Point
    from shapely.geometry.polygon import orient

    geom = (LineString(path.xy) if len(path.xy) > 1 else Point(path.xy[0]))
    shape = geom.buffer(path.footprint_radius, quad_segs=16)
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


__all__ = [
    "FORMATS",
    "PER_AGENT",
    "NEEDS_LONLAT",
    "SUFFIX",
    "MAV_CMD_NAV_WAYPOINT",
    "MAV_CMD_DO_JUMP",
    "MAV_CMD_DO_CHANGE_SPEED",
    "SPEED_TYPE_GROUND",
    "MAV_FRAME_GLOBAL",
    "MAV_FRAME_MISSION",
    "MAV_FRAME_GLOBAL_RELATIVE_ALT",
    "MAV_AUTOPILOT_GENERIC",
    "MAV_TYPE_GENERIC",
    "CSV_COLUMNS",
    "MAX_INTEGER_PERIOD",
    "MAX_SAMPLES",
    "SPACING",
    "AgentPath",
    "ExportError",
    "FreeSpace",
    "PlacedFrame",
    "Plan",
    "douglas_peucker",
    "parse_origin",
    "plan_from_result",
    "geojson",
    "csv_text",
    "check_options",
    "kml_text",
    "mission_items",
    "qgc_wpl_text",
    "qgc_plan",
    "output_paths",
    "default_out",
    "write",
]
