"""``persistmon import``: a GeoJSON FeatureCollection as a geographic scenario.

The features, in WGS 84 longitude and latitude (RFC 7946), are read as:

* the area: the one Polygon whose property ``role`` is ``"area"`` (its interior rings are
  holes: a river, a lake, a no-fly zone); a Polygon with ``role = "hole"`` is one more hole
  (a river drawn as a feature of its own), inside the area;
* obstacles: every other Polygon (``role = "obstacle"`` or no role; a MultiPolygon gives one
  obstacle per part; an obstacle's own interior rings are dropped: it covers its courtyard),
  with an optional boolean ``known`` property; each inside the area's outline (a building
  across the edge is refused: clip it first);
* targets: every Point (``role = "target"`` or no role; a MultiPoint gives one target per
  point) with optional ``growth_rate``, ``initial``, ``known`` and ``believed_growth_rate``
  properties (the defaults are the scenario's ``[uncertainty]``, as in a TOML scenario);
  each must lie in the area.

The scenario written has ``[mission] crs = "EPSG:4326"`` and the area as its ``boundary``;
agents, the horizon and the uncertainty come from the options or a template scenario
(:func:`import_geojson`). Every error is a :class:`GeoJSONError` whose one-line message names
the file and the feature, e.g. ``map.geojson: features[4]: the target [13.5, 52.6] lies
outside the area (features[0])``.
"""

from __future__ import annotations

import json
import math
import numbers
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

from .errors import ScenarioError

#: the GeoJSON file's CRS: RFC 7946 coordinates are WGS 84 longitude, latitude
CRS = "EPSG:4326"
#: the ``role`` values a feature may have
ROLES = ("area", "hole", "obstacle", "target")
#: the target properties carried into the scenario (others, e.g. ``name``, are ignored)
TARGET_PROPERTIES = ("growth_rate", "initial", "known", "believed_growth_rate")
#: the largest GeoJSON file read
MAX_BYTES = 256 * 2**20
#: defaults without a template (the thesis' A and B, the schema's Q(0) and speed)
DEFAULT_GROWTH_RATE = 0.1
DEFAULT_REDUCTION_RATE = 3.0


class GeoJSONError(ScenarioError):
    """A GeoJSON file, template or option that cannot be imported (one line naming the file
    and the feature, or the option)."""


@dataclass
class Options:
    """What the scenario takes from the command line (None: from the template, or the
    default). ``agents``: how many; the others apply to every agent."""

    agents: int | None = None
    speed: float | None = None
    sensing_radius: float | None = None
    trajectory: str | None = None
    order: int | None = None
    horizon: float | None = None
    time_step: float | None = None
    growth_rate: float | None = None
    reduction_rate: float | None = None
    name: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)


@dataclass
class Collection:
    """The features of a FeatureCollection, sorted by role (coordinates ``[lon, lat]``)."""

    area: list[list[list[float]]]  # the outer ring, then the holes (not closed)
    area_index: int
    obstacles: list[tuple[int, list[list[float]], dict[str, Any]]]
    targets: list[tuple[int, list[float], dict[str, Any]]]
    #: the holes given as features of their own (``role = "hole"``): (index, outer ring)
    holes: list[tuple[int, list[list[float]]]] = field(default_factory=list)
    #: the collection's own ``name`` and ``description`` members, if strings
    name: str | None = None
    description: str | None = None


class _Reader:
    """One-line messages ``<file>: <where>: <problem>``."""

    def __init__(self, where: str):
        self.where = where

    def fail(self, at: str, problem: str) -> NoReturn:
        text = f"{self.where}: {at}: {problem}" if at else f"{self.where}: {problem}"
        raise GeoJSONError(" ".join(text.splitlines())) from None


def _show(value: Any) -> str:
    text = json.dumps(value) if not isinstance(value, float) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def read_collection(data: Any, where: str) -> Collection:
    """The area, obstacles and targets of a parsed GeoJSON FeatureCollection; ``where``
    names it in messages."""
    r = _Reader(where)
    if not isinstance(data, Mapping) or data.get("type") != "FeatureCollection":
        kind = data.get("type") if isinstance(data, Mapping) else type(data).__name__
        r.fail("", f"is not a GeoJSON FeatureCollection (its type is {_show(kind)})")
    crs = data.get("crs")
    if crs is not None:  # the 2008 draft's crs member: only WGS 84 longitude, latitude
        name = crs.get("properties", {}).get("name") if isinstance(crs, Mapping) else None
        if not isinstance(name, str) or not any(k in name.upper() for k in ("CRS84", "4326")):
            r.fail("crs", f"must be WGS 84 longitude, latitude (RFC 7946), not {_show(crs)}")
    features = data.get("features")
    if not isinstance(features, list):
        r.fail("features", "must be a list of Features")
    area: list[list[list[float]]] | None = None
    area_index = -1
    obstacles: list[tuple[int, list[list[float]], dict[str, Any]]] = []
    targets: list[tuple[int, list[float], dict[str, Any]]] = []
    holes: list[tuple[int, list[list[float]]]] = []
    for i, feature in enumerate(features):
        at = f"features[{i}]"
        if not isinstance(feature, Mapping) or feature.get("type") != "Feature":
            r.fail(at, "must be a Feature (an object with type \"Feature\")")
        props = feature.get("properties") or {}
        if not isinstance(props, Mapping):
            r.fail(f"{at}.properties", "must be an object or null")
        geometry = feature.get("geometry")
        if not isinstance(geometry, Mapping):
            r.fail(f"{at}.geometry", "must be a geometry object")
        kind = geometry.get("type")
        role = props.get("role")
        if role is not None and role not in ROLES:
            r.fail(f"{at}.properties.role", f"must be one of {', '.join(ROLES)} (got "
                   f"{_show(role)})")
        coords = geometry.get("coordinates")
        gat = f"{at}.geometry.coordinates"
        if kind in ("Polygon", "MultiPolygon"):
            if role == "target":
                r.fail(at, f"a target must be a Point, not a {kind}")
            polygons = ([coords] if kind == "Polygon" else
                        coords if isinstance(coords, list) else r.fail(gat, "must be a list"))
            for j, polygon in enumerate(polygons):
                pat = gat if kind == "Polygon" else f"{gat}[{j}]"
                rings = _rings(r, polygon, pat)
                if role == "area":
                    if kind != "Polygon":
                        r.fail(at, "the area must be one Polygon, not a MultiPolygon")
                    if area is not None:
                        r.fail(at, f"is a second area (features[{area_index}] is one already)")
                    area, area_index = rings, i
                elif role == "hole":
                    holes.append((i, rings[0]))
                else:
                    obstacles.append((i, rings[0], dict(props)))
        elif kind in ("Point", "MultiPoint"):
            if role in ("area", "hole", "obstacle"):
                article = "a" if role == "hole" else "an"
                r.fail(at, f"{article} {role} must be a Polygon, not a {kind}")
            points = ([coords] if kind == "Point" else
                      coords if isinstance(coords, list) else r.fail(gat, "must be a list"))
            for j, point in enumerate(points):
                pat = gat if kind == "Point" else f"{gat}[{j}]"
                targets.append((i, _position(r, point, pat), dict(props)))
        else:
            r.fail(f"{at}.geometry.type", f"must be a Polygon (the area, an obstacle) or a Point "
                   f"(a target), not {_show(kind)}")
    if area is None:
        r.fail("", 'has no area (a Polygon feature with the property role = "area")')
    if not targets:
        r.fail("", "has no targets (Point features)")
    name, description = (data.get(k) if isinstance(data.get(k), str) else None
                         for k in ("name", "description"))
    return Collection(area=area, area_index=area_index, obstacles=obstacles, targets=targets,
                      holes=holes, name=name, description=description)


def _position(r: _Reader, value: Any, at: str) -> list[float]:
    """A GeoJSON position ``[lon, lat]`` (an altitude, if any, dropped)."""
    if not isinstance(value, list) or len(value) not in (2, 3):
        r.fail(at, f"must be a position [longitude, latitude] (got {_show(value)})")
    out = []
    for v in value[:2]:
        if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
            r.fail(at, f"must be finite numbers [longitude, latitude] (got {_show(value)})")
        out.append(float(v))
    lon, lat = out
    if not -180.0 <= lon <= 180.0:
        r.fail(at, f"longitude {lon!r} is not in [-180, 180]")
    if not -90.0 <= lat <= 90.0:
        r.fail(at, f"latitude {lat!r} is not in [-90, 90]")
    return out


def _rings(r: _Reader, value: Any, at: str) -> list[list[list[float]]]:
    """A Polygon's linear rings, each without its closing position (RFC 7946: at least four
    positions, the last equal to the first)."""
    if not isinstance(value, list) or not value:
        r.fail(at, "must be a list of linear rings")
    rings = []
    for k, ring in enumerate(value):
        rat = f"{at}[{k}]"
        if not isinstance(ring, list) or len(ring) < 4:
            r.fail(rat, "must be a linear ring of at least 4 positions (the last the first)")
        points = [_position(r, p, f"{rat}[{m}]") for m, p in enumerate(ring)]
        if points[0] != points[-1]:
            r.fail(rat, "must be closed (its last position equal to its first)")
        rings.append(points[:-1])
    return rings


def _number(r: _Reader, props: Mapping[str, Any], key: str, at: str) -> float | None:
    if key not in props or props[key] is None:
        return None
    v = props[key]
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not math.isfinite(v):
        r.fail(f"{at}.properties.{key}", f"must be a finite number (got {_show(v)})")
    return float(v)


def _check_targets(r: _Reader, c: Collection) -> None:
    """Every target in the area (on its edge counts), every obstacle inside the area's
    outline, and their properties' types."""
    from shapely.geometry import Point, Polygon

    shell = Polygon(c.area[0])
    for i, ring in c.holes:
        if not shell.contains(Polygon(ring)):
            r.fail(f"features[{i}]", f"the hole is not inside the area (features[{c.area_index}]"
                   ")")
    area = Polygon(c.area[0], c.area[1:] + [ring for _, ring in c.holes])
    if not area.is_valid:
        from shapely.validation import explain_validity

        r.fail(f"features[{c.area_index}]", f"the area is not a valid polygon "
               f"({explain_validity(area)})")
    planned = _planning_area(c)
    for i, (lon, lat), props in c.targets:
        at = f"features[{i}]"
        if not area.covers(Point(lon, lat)):
            r.fail(at, f"the target [{lon!r}, {lat!r}] lies outside the area "
                   f"(features[{c.area_index}])")
        frame, local = planned
        if not local.intersects(Point(*frame.to_local([lon, lat]))):
            r.fail(at, f"the target [{lon!r}, {lat!r}] lies on the edge of the area or a hole, "
                   "a little outside it as planned (edges follow their longitude-latitude lines "
                   "within 1 cm): move it inside")
        for key in ("growth_rate", "initial", "believed_growth_rate"):
            _number(r, props, key, at)
        if "known" in props and not isinstance(props["known"], bool):
            r.fail(f"{at}.properties.known", f"must be true or false (got "
                   f"{_show(props['known'])})")
    for i, outline, props in c.obstacles:
        obstacle = Polygon(outline)
        if not obstacle.is_valid:
            from shapely.validation import explain_validity

            r.fail(f"features[{i}]", f"the obstacle is not a valid polygon "
                   f"({explain_validity(obstacle)})")
        if not shell.covers(obstacle):
            how = "lies outside" if not shell.intersects(obstacle) else "crosses the edge of"
            r.fail(f"features[{i}]", f"the obstacle {how} the area (features[{c.area_index}]): "
                   "clip it to the area, or leave it out")
        if "known" in props and not isinstance(props["known"], bool):
            r.fail(f"features[{i}].properties.known", f"must be true or false (got "
                   f"{_show(props['known'])})")


def _planning_area(c: Collection):
    """The frame the scenario will have and its area as the loader makes it (densified
    outlines in the planning frame), as ``(frame, shapely Polygon)``."""
    from shapely.geometry import Polygon

    from .frame import geographic_frame

    frame = geographic_frame(CRS, c.area[0])
    rings = [frame.to_local(frame.densify(ring)) for ring in c.area[1:] + [h for _, h in c.holes]]
    return frame, Polygon(frame.to_local(frame.densify(c.area[0])), rings)


# -- the scenario --------------------------------------------------------------------------------

def _template(path: str | Path) -> dict[str, Any]:
    """The template scenario's tables as read (checked first: a scenario that loads)."""
    from .scenario import load_scenario

    load_scenario(path)  # its own one-line errors name the template and the field
    with open(path, "rb") as fh:
        return tomllib.load(fh)


def _agents(options: Options, template: Mapping[str, Any] | None) -> list[dict[str, Any]]:
    """The agents' tables: the template's (cycled to ``options.agents``), or made from the
    options; ``speed``, ``sensing_radius``, ``trajectory`` and ``order`` override every
    agent's. A start is a place in the template's coordinates: kept only from a geographic
    template (same CRS)."""
    if template is not None:
        base = [dict(a) for a in template.get("agents", [])]
        if template.get("mission", {}).get("crs") != CRS:
            for a in base:
                a.pop("start", None)
                a.pop("start_heading", None)
    else:
        if options.sensing_radius is None:
            raise GeoJSONError("--sensing-radius is required without --template (the agents' "
                               "sensing radius, metres)")
        base = [{"sensing_radius": options.sensing_radius, "speed": 1.0,
                 "trajectory": "fourier"}]
    count = options.agents if options.agents is not None else len(base)
    agents = [dict(base[n % len(base)]) for n in range(count)]
    family_keys = ("trajectory", "order", "control_points", "frequencies", "initial")
    for a in agents:
        if options.trajectory is not None and options.trajectory != a.get("trajectory",
                                                                            "fourier"):
            for key in family_keys:  # the old family's options do not fit the new one
                a.pop(key, None)
            a["trajectory"] = options.trajectory
        if options.order is not None:
            if a.get("trajectory", "fourier") != "fourier":
                raise GeoJSONError(f"--order: only the fourier trajectory has an order (the "
                                   f"agents fly {a.get('trajectory')!r})")
            a["order"] = options.order
        if options.speed is not None:
            a["speed"] = options.speed
        if options.sensing_radius is not None:
            a["sensing_radius"] = options.sensing_radius
    return agents


def scenario_text(collection: Collection, source: str, options: Options,
                  template: Mapping[str, Any] | None = None,
                  template_name: str | None = None) -> str:
    """The TOML text of the scenario (see the module's docstring)."""
    from .toml_writer import toml_key, toml_string, toml_value

    c = collection
    t_mission = dict(template.get("mission", {})) if template is not None else {}
    horizon = options.horizon if options.horizon is not None else t_mission.get("horizon")
    if horizon is None:
        raise GeoJSONError("--horizon is required without --template (the mission's horizon "
                           "T, seconds)")
    time_step = options.time_step if options.time_step is not None else t_mission.get(
        "time_step")
    uncertainty = dict(template.get("uncertainty", {})) if template is not None else {
        "growth_rate": DEFAULT_GROWTH_RATE, "reduction_rate": DEFAULT_REDUCTION_RATE}
    if options.growth_rate is not None:
        uncertainty["growth_rate"] = options.growth_rate
    if options.reduction_rate is not None:
        uncertainty["reduction_rate"] = options.reduction_rate
    name = options.name or c.name or Path(source).stem
    origin = f" and the template {template_name}" if template_name else ""
    lines = [f"# Imported by `persistmon import` from {Path(source).name}{origin}.",
             f"# The area is features[{c.area_index}]; coordinates are [longitude, latitude] "
             "(WGS 84);",
             "# distances, speeds and radii are metres.",
             f"name = {toml_string(name)}"]
    description = c.description or (template or {}).get("description")
    if isinstance(description, str):
        lines.append(f"description = {toml_string(description)}")
    lines += ["", "[mission]", f"crs = {toml_string(CRS)}",
              f"boundary = {toml_value(c.area[0])}"]
    holes = c.area[1:] + [ring for _, ring in c.holes]
    if holes:
        lines.append(f"holes = {toml_value(holes)}")
    lines.append(f"horizon = {toml_value(float(horizon))}")
    if time_step is not None:
        lines.append(f"time_step = {toml_value(float(time_step))}")
    if "min_separation" in t_mission:
        lines.append(f"min_separation = {toml_value(t_mission['min_separation'])}")
    lines += ["", "[uncertainty]"]
    lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in uncertainty.items()]
    if template is not None and "sensing" in template:
        lines += ["", "[sensing]"]
        lines += [f"{toml_key(k)} = {toml_value(v)}" for k, v in template["sensing"].items()]
    for a in _agents(options, template):
        lines += ["", "[[agents]]"] + [f"{toml_key(k)} = {toml_value(v)}"
                                       for k, v in a.items()]
    for i, outline, props in c.obstacles:
        lines += ["", f"[[obstacles]]  # features[{i}]", f"polygon = {toml_value(outline)}"]
        if "known" in props:
            lines.append(f"known = {toml_value(props['known'])}")
    for i, (lon, lat), props in c.targets:
        lines += ["", f"[[targets]]  # features[{i}]", f"x = {toml_value(lon)}",
                  f"y = {toml_value(lat)}"]
        for key in TARGET_PROPERTIES:
            if props.get(key) is not None:
                value = props[key] if key == "known" else float(props[key])
                lines.append(f"{key} = {toml_value(value)}")
    return "\n".join(lines) + "\n"


def _feature_of(message: str, c: Collection) -> str:
    """``"; targets[3] is features[7]"`` for the first target or obstacle a loader's message
    names, else ``""``."""
    import re

    found = re.search(r"\b(targets|obstacles)\[(\d+)\]", message)
    if not found:
        return ""
    items = c.targets if found.group(1) == "targets" else c.obstacles
    k = int(found.group(2))
    return f"; {found.group(0)} is features[{items[k][0]}]" if k < len(items) else ""


def read_geojson(path: str | Path) -> Any:
    """The parsed JSON of a GeoJSON file (a one-line :class:`GeoJSONError` if unreadable)."""
    where = str(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read(MAX_BYTES + 1)
    except OSError as exc:
        raise GeoJSONError(f"{where}: cannot read the GeoJSON file ({exc.strerror or exc})"
                           ) from None
    if len(raw) > MAX_BYTES:
        raise GeoJSONError(f"{where}: cannot read the GeoJSON file (larger than "
                           f"{MAX_BYTES >> 20} MiB)")
    try:
        return json.loads(raw.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise GeoJSONError(f"{where}: not a GeoJSON file (not UTF-8 text: {exc})") from None
    except (json.JSONDecodeError, RecursionError, ValueError) as exc:
        raise GeoJSONError(f"{where}: not a GeoJSON file ({' '.join(str(exc).split())})"
                           ) from None


def import_geojson(path: str | Path, out: str | Path, options: Options | None = None,
                   template: str | Path | None = None) -> Path:
    """Turn the GeoJSON file ``path`` into the scenario file ``out`` (written atomically),
    after checking that it loads. Returns ``out``.

    Raises:
        GeoJSONError: the GeoJSON file, an option or the template is wrong (one line naming
            the file and the feature, or the option).
        ScenarioError: the scenario written would not load (one line naming ``out`` and the
            field).
    """
    from .results import write_atomic
    from .scenario import parse_scenario

    options = options or Options()
    collection = read_collection(read_geojson(path), str(path))
    _check_targets(_Reader(str(path)), collection)
    tables = _template(template) if template is not None else None
    text = scenario_text(collection, str(path), options, tables,
                         None if template is None else Path(template).name)
    try:  # refuse to write what would not load
        parse_scenario(tomllib.loads(text), str(out))
    except ScenarioError as exc:
        raise GeoJSONError(f"{exc} (in the scenario made from {path}, its options and "
                           f"template{_feature_of(str(exc), collection)}: not written)"
                           ) from None
    return write_atomic(out, text.encode("utf-8"))
