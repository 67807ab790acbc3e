"""The ``[mission]`` table: its size, horizon and steps, the area's boundary and holes, and the
frame that maps the scenario's coordinates (a CRS, a shift) to the planning frame.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..frame import (
    IDENTITY,
    Frame,
    FrameError,
    check_coordinate,
    geographic_frame,
    parse_crs,
    shift_frame,
)
from .checker import MAX_LENGTH, Checker, Raw
from .data import Mission

MISSION_KEYS = ("width", "height", "boundary", "holes", "horizon", "time_step", "min_separation",
                "crs")


#: how far ``K dt`` may be from the horizon, relative to it (``100 / 0.01`` is 10000 within
#: rounding, ``1.0 / 0.6`` is not)
STEP_TOLERANCE = 1e-9
#: the most steps a mission may have at all (an index in an int64 array); the memory check
#: (:func:`check_memory`) refuses far fewer on any real machine
MAX_STEPS = 2**53


def read_mission(check: Checker, data: Mapping[str, Any]) -> Mission:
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
                   Raw(f"{dt!r} > {horizon!r}"))
    ratio = horizon / dt
    if not ratio <= MAX_STEPS:
        check.fail("mission.horizon / mission.time_step",
                   f"is too many steps (at most {MAX_STEPS:.3g}; the memory check refuses far "
                   "fewer)", Raw(f"{ratio:.3g} steps"))
    steps = round(ratio)
    if abs(steps * dt - horizon) > STEP_TOLERANCE * horizon:
        lower, upper = max(1, math.floor(ratio)) * dt, math.ceil(ratio) * dt
        nearest = f"{lower:.12g} or {upper:.12g}" if lower != upper else f"{upper:.12g}"
        check.fail("mission.horizon", "must be a whole number of mission.time_step (the "
                   f"simulation has K = horizon / time_step steps; nearest: {nearest})",
                   Raw(f"{horizon!r} / {dt!r} = {ratio:.6g} steps"))
    sep = check.non_negative(check.number(table, "mission", "min_separation", 0.0),
                             "mission.min_separation")
    if sep >= min(width, height):
        check.fail("mission.min_separation", "must be smaller than the mission", sep)
    return Mission(width=width, height=height, horizon=horizon, time_step=dt,
                   min_separation=sep, boundary=boundary, holes=holes)  # K >= 1


def _area(check: Checker, table: Mapping[str, Any], frame: Frame):
    """``mission.boundary`` and ``mission.holes`` (planning frame), or ``(None, ())``."""
    if "boundary" not in table:
        if "holes" in table:
            check.fail("mission.holes", "needs mission.boundary (holes are cut out of it)")
        return None, ()
    for key in ("width", "height"):
        if key in table:
            check.fail(f"mission.{key}", "must not be given with mission.boundary (the "
                       "mission's width and height are the boundary's bounding box)")
    boundary = read_outline(check, table["boundary"], "mission.boundary", frame)
    value = table.get("holes", [])
    if not isinstance(value, list | tuple):
        check.fail("mission.holes", "must be an array of outlines [[[x, y], ...], ...]", value)
    holes = tuple(read_outline(check, h, f"mission.holes[{i}]", frame) for i, h in enumerate(value))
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


def _shares_no_edge(check: Checker, hole, other, path: str, other_path: str) -> None:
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


def read_outline(check: Checker, value: Any, path: str, frame: Frame = IDENTITY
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


def _frame(check: Checker, table: Mapping[str, Any]) -> Frame:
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


def _raw_points(check: Checker, value: Any, path: str) -> list[tuple[float, float]]:
    """An outline's points as read (the scenario's coordinates), each a place in its CRS."""
    if not isinstance(value, list | tuple) or len(value) < 3:
        check.fail(path, "must be an array of at least 3 points [[x, y], ...]", value)
    raw = []
    for i, point in enumerate(value):
        if not isinstance(point, list | tuple) or len(point) != 2:
            check.fail(f"{path}[{i}]", "must be two numbers [x, y]", point)
        xy = tuple(check.as_number(v, f"{path}[{i}]") for v in point)
        check_place(check, xy, f"{path}[{i}]")
        raw.append(xy)
    return raw


def check_place(check: Checker, xy: tuple[float, float], path: str,
                axes: tuple[str, str] | None = None) -> None:
    """Refuse a point that is no place in the scenario's CRS (a longitude beyond 180, ...);
    ``axes`` name the fields of its two coordinates (default: ``path`` for both)."""
    bad = check_coordinate(check.crs, xy)
    if bad is not None:
        axis, reason = bad
        check.fail(path if axes is None else axes[axis], reason)


def local_points(check: Checker, points: list[tuple[float, float]],
                 path: str) -> tuple[tuple[float, float], ...]:
    """Scenario points to planning coordinates (finite, or the error naming ``path``)."""
    local = check.frame.to_local(np.array(points, dtype=float).reshape(-1, 2))
    if not np.all(np.isfinite(local)):
        i = int(np.flatnonzero(~np.all(np.isfinite(local), axis=-1))[0])
        check.fail(f"{path}[{i}]", "cannot be projected to the planning frame", list(points[i]))
    return tuple((float(x), float(y)) for x, y in local)


def local_point(check: Checker, xy: tuple[float, float], path: str, mission: Mission,
                axes: tuple[str, str] | None = None) -> tuple[float, float]:
    """A point in the scenario's coordinates as planning coordinates, inside the mission's
    rectangle; ``axes`` name the fields of its two coordinates (default: ``path``)."""
    check_place(check, xy, path, axes)
    x, y = local_points(check, [xy], path)[0]
    if not (0.0 <= x <= mission.width and 0.0 <= y <= mission.height):
        where = (f"[{x:.6g}, {y:.6g}] in the planning frame [0, {mission.width:.6g}] x "
                 f"[0, {mission.height:.6g}]")
        check.fail(path, f"must lie in the mission (it is at {where})", list(xy))
    return x, y


def read_xy(check: Checker, table: Mapping[str, Any], path: str,
            mission: Mission) -> tuple[float, float]:
    """A point given as ``x = ..., y = ...`` keys, in planning coordinates."""
    x, y = check.number(table, path, "x"), check.number(table, path, "y")
    if check.frame is IDENTITY:
        return (check.inside(x, f"{path}.x", mission.width),
                check.inside(y, f"{path}.y", mission.height))
    return local_point(check, (x, y), path, mission, axes=(f"{path}.x", f"{path}.y"))
