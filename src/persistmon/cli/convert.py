"""The commands that convert to and from other formats: ``export`` (a result's plan as
waypoint files) and ``import`` (a GeoJSON map as a scenario), each declared next to its
handler."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from .common import UsageError, positive_float, positive_int
from .folders import output_dir


def _altitude(text: str) -> float:
    """argparse type of ``--altitude``: a finite number >= 0 (metres)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a number >= 0, metres (got {text!r})")
    return value


def _repeat(text: str) -> int:
    """argparse type of ``--repeat``: an integer >= -1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= -1 (got {text!r})") from None
    if value < -1:
        raise argparse.ArgumentTypeError(f"must be an integer >= -1 (got {value})")
    return value


def _cmd_export(args: argparse.Namespace) -> int:
    from .. import export
    from ..results import ResultFileError, load_result

    origin = None
    if args.origin is not None:
        try:
            origin = export.parse_origin(args.origin)
        except ValueError as exc:
            raise UsageError(f"--origin: {exc}") from None
    out = Path(args.out) if args.out else export.default_out(args.format, args.result)
    output_dir(out.parent, given=bool(args.out), file=str(out))
    try:
        result = load_result(args.result)
    except ResultFileError as exc:
        raise UsageError(str(exc)) from None
    try:
        export.check_options(result.scenario, args.format, origin=origin,
                             altitude=args.altitude)
    except export.ExportError as exc:
        raise UsageError(str(exc)) from None
    if not result.feasible:
        raise UsageError(f"{args.result}: feasibility: the plan is not feasible (violates "
                         f"{', '.join(result.feasibility.get('violated', [])) or 'a limit'}); "
                         "not exported for a robot to fly")
    try:
        plan = export.plan_from_result(result, args.tolerance, origin)
        written = export.write(plan, args.format, out, altitude=args.altitude,
                               footprint=args.footprint, repeat=args.repeat)
    except export.ExportError as exc:
        raise UsageError(str(exc)) from None
    for p in plan.agents:
        if p.note:
            print(f"note: {p.note}", file=sys.stderr)
    for p in plan.agents:
        loop = (f"a lap of {p.period:.6g} s, {plan.laps(p)} lap(s) fill the horizon"
                if p.closed else "flown once")
        print(f"agent {p.agent}   {len(p.xy)} waypoints within {plan.tolerance:g} of the plan "
              f"({loop})")
    print(f"wrote     {', '.join(str(p) for p in written)}")
    return 0


def add_export(sub) -> None:
    """Declare the ``export`` command on the subparsers ``sub``."""
    from ..export import FORMATS

    ex = sub.add_parser(
        "export", help="a result's plan as files robots fly (GeoJSON, CSV, KML, QGC WPL, .plan)",
        description="Write each agent's plan as waypoints: its flown path over one lap of its "
                    "closed curve (the loop repeats every lap), decimated by Douglas-Peucker "
                    "so that the polyline through the waypoints stays within --tolerance of "
                    "the plan. geojson: a LineString per agent (times as a property); csv: a "
                    "row per waypoint (agent, t, x, y, lon, lat, heading in degrees clockwise "
                    "from north, speed); kml: Google Earth; qgc-wpl, plan: a mission per agent "
                    "(QGC WPL 110 text, QGroundControl .plan) that loops with a DO_JUMP. A "
                    "curve that does not close, or a result of positions only, is exported "
                    "as flown over the horizon, without a loop. See docs/export.md.",
    )
    ex.add_argument("result", metavar="RESULT.json", help="a result.json of optimize, "
                    "baseline or simulate (its scenario read beside it)")
    ex.add_argument("--format", required=True, choices=FORMATS, metavar="F",
                    help="one of " + ", ".join(FORMATS))
    ex.add_argument("--out", metavar="FILE",
                    help="output file (default: <result stem>.<format suffix> beside the "
                         "result); qgc-wpl and plan with several agents write "
                         "<stem>.agent<n><suffix>")
    ex.add_argument("--tolerance", type=positive_float, default=1.0, metavar="M",
                    help="how far the waypoints' polyline may stray from the plan, in the "
                         "scenario's length unit (metres; default 1)")
    ex.add_argument("--altitude", type=_altitude, metavar="M",
                    help="altitude above home, metres (needed by qgc-wpl and plan; kml: "
                         "above the ground, default on it)")
    ex.add_argument("--footprint", action="store_true",
                    help="geojson, kml: add each agent's sensing footprint (its path buffered "
                         "by the sensing radius) as a polygon")
    ex.add_argument("--origin", metavar="LON,LAT",
                    help="place a non-geographic scenario's (0, 0) at this longitude and "
                         "latitude (x east, y north, metres); kml, qgc-wpl and plan need it "
                         "for such a scenario; a negative longitude after an equals sign: "
                         "--origin=-122.1,47.6")
    ex.add_argument("--repeat", type=_repeat, metavar="N",
                    help="qgc-wpl, plan: the DO_JUMP's repeat count, the vehicle flies 1 + N "
                         "laps (default: the laps that fill the scenario's horizon, less one; "
                         "-1: for ever, on ArduPilot)")
    ex.set_defaults(func=_cmd_export)


def _cmd_import(args: argparse.Namespace) -> int:
    from ..geojson import Options, import_geojson

    out = Path(args.out)
    output_dir(out.parent if str(out.parent) else Path("."), given=True, file=args.out)
    options = Options(agents=args.agents, speed=args.speed, sensing_radius=args.sensing_radius,
                      trajectory=args.trajectory, order=args.order, horizon=args.horizon,
                      time_step=args.time_step, growth_rate=args.growth_rate,
                      reduction_rate=args.reduction_rate, name=args.name)
    path = import_geojson(args.geojson, out, options, template=args.template)
    print(f"wrote {path}")
    return 0


def add_import(sub) -> None:
    """Declare the ``import`` command on the subparsers ``sub``."""
    from ..trajectories import FAMILIES

    im = sub.add_parser(
        "import", help="a GeoJSON map (area, obstacles, targets) as a geographic scenario",
        description="Turn a GeoJSON FeatureCollection into a scenario with crs = EPSG:4326: the "
                    "Polygon with the property role = \"area\" is the area (its interior "
                    "rings holes), the other Polygons obstacles, the Points targets (optional "
                    "properties growth_rate, initial). Agents, horizon and uncertainty come "
                    "from the options, else a --template scenario (its [[agents]], [sensing], "
                    "[uncertainty], horizon and time step). Lengths are metres, speeds m/s.",
    )
    im.add_argument("geojson", metavar="GEOJSON", help="the GeoJSON file")
    im.add_argument("--out", required=True, metavar="SCENARIO.toml",
                    help="the scenario file to write")
    im.add_argument("--template", metavar="TEMPLATE.toml",
                    help="a scenario whose agents, sensing, uncertainty, horizon and time step "
                         "are copied (the options below override them)")
    im.add_argument("--agents", type=positive_int(1), metavar="N",
                    help="number of agents (default: the template's, else 1)")
    im.add_argument("--speed", type=positive_float, metavar="V",
                    help="every agent's speed, m/s (default: the template's, else 1)")
    im.add_argument("--sensing-radius", type=positive_float, metavar="R",
                    help="every agent's sensing radius, metres (required without --template)")
    im.add_argument("--trajectory", choices=list(FAMILIES), metavar="NAME",
                    help=f"every agent's trajectory family ({', '.join(FAMILIES)}; default: "
                         "the template's, else fourier)")
    im.add_argument("--order", type=positive_int(1), metavar="G",
                    help="the Fourier trajectories' order")
    im.add_argument("--horizon", type=positive_float, metavar="T",
                    help="the mission's horizon, seconds (required without --template)")
    im.add_argument("--time-step", type=positive_float, metavar="DT",
                    help="the simulation's time step, seconds (default: the template's, else "
                         "the schema's 0.01)")
    im.add_argument("--growth-rate", type=positive_float, metavar="A",
                    help="the targets' growth rate where a Point has none (default: the "
                         "template's, else 0.1)")
    im.add_argument("--reduction-rate", type=positive_float, metavar="B",
                    help="the agents' reduction rate (default: the template's, else 3)")
    im.add_argument("--name", help="the scenario's name (default: the FeatureCollection's "
                                   "name, else the GeoJSON file's stem)")
    im.set_defaults(func=_cmd_import)

