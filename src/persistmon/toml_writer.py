"""A scenario written back as TOML: the file a result keeps beside it
(``result.scenario.toml``) and the file ``persistmon import`` writes.

:func:`scenario_bytes` is the scenario's source file's exact bytes when they still describe it,
else :func:`scenario_toml`, a TOML rendering that :func:`~persistmon.scenario.load_scenario`
reads back as the same scenario; :func:`toml_value` and its helpers write one TOML value.
"""

from __future__ import annotations

import dataclasses
import json
import math
import numbers
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ScenarioError
from .scenario import Scenario, model_table
from .sensing import LINEAR


def same_scenario(a: Scenario, b: Scenario) -> bool:
    """Whether two scenarios describe the same mission (their name and source aside)."""
    return (dataclasses.replace(a, name="", source=None)
            == dataclasses.replace(b, name="", source=None))


def parse_scenario_bytes(raw: bytes, source: str) -> Scenario | None:
    """The scenario a TOML file's bytes describe, or ``None`` if they are no valid scenario."""
    from .scenario import parse_scenario

    try:
        return parse_scenario(tomllib.loads(raw.decode("utf-8")), source)
    except (UnicodeDecodeError, tomllib.TOMLDecodeError, ScenarioError):
        return None


def scenario_bytes(scenario: Scenario) -> bytes:
    """The scenario as a TOML file: its source file's exact bytes when they still describe
    this scenario, else :func:`scenario_toml`."""
    if scenario.source:
        try:
            raw = Path(scenario.source).read_bytes()
        except OSError:
            raw = None
        if raw is not None:
            parsed = parse_scenario_bytes(raw, scenario.source)
            if parsed is not None and same_scenario(parsed, scenario):
                return raw
    return scenario_toml(scenario).encode("utf-8")


_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def toml_string(text: str) -> str:
    """``text`` as a TOML basic string."""
    # JSON's escapes are TOML's (ensure_ascii=False: no surrogate pairs); DEL must be escaped
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007F")


def toml_key(key: str) -> str:
    """``key`` as a TOML key: bare when it can be, else quoted."""
    return key if _BARE_KEY.match(key) else toml_string(key)


def toml_value(value: Any) -> str:
    """A TOML value: a bool, integer, float (``nan``, ``inf`` too), string, inline table
    (a mapping) or array (a list, tuple or numpy array) of them; else a ``TypeError``."""
    if isinstance(value, bool | np.bool_):
        return "true" if value else "false"
    if isinstance(value, numbers.Integral):
        return str(int(value))
    if isinstance(value, numbers.Real):
        v = float(value)
        return repr(v) if math.isfinite(v) else ("nan" if v != v else ("inf" if v > 0 else "-inf"))
    if isinstance(value, str):
        return toml_string(value)
    if isinstance(value, Mapping):
        return "{ " + ", ".join(f"{toml_key(str(k))} = {toml_value(v)}"
                                for k, v in value.items()) + " }" if value else "{}"
    if isinstance(value, list | tuple | np.ndarray):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} as TOML")


def scenario_toml(scenario: Scenario) -> str:
    """A TOML file that :func:`~persistmon.scenario.load_scenario` reads back as
    ``scenario`` (every target written out, with its own growth rate and initial value).

    Coordinates are written in the scenario's own (``scenario.frame.to_scenario``: longitude
    and latitude for ``crs = "EPSG:4326"``), so the file reloads to the same planning problem
    (a point that is no short decimal in degrees to within a few nanometres: the last bit of
    a latitude is about 1 nm)."""
    from .frame import to_scenario_short

    m = scenario.mission
    frame = scenario.frame
    identity = frame.describe().get("kind") == "identity"

    def outline(points) -> list[list[float]]:
        if identity:
            return [[float(x), float(y)] for x, y in points]
        return [[float(x), float(y)] for x, y in to_scenario_short(frame, points)]

    def point(xy) -> list[float]:
        return outline([xy])[0]

    lines = [f"name = {toml_string(scenario.name)}"]
    if scenario.description:
        lines.append(f"description = {toml_string(scenario.description)}")
    lines += ["", "[mission]"]
    if frame.geographic:
        lines.append(f"crs = {toml_string(frame.crs)}")
    if m.boundary is None:
        lines += [f"width = {toml_value(m.width)}", f"height = {toml_value(m.height)}"]
    else:  # the mission is the boundary's bounding box
        lines.append(f"boundary = {toml_value(outline(m.boundary))}")
        if m.holes:
            lines.append(f"holes = {toml_value([outline(h) for h in m.holes])}")
    lines += [f"horizon = {toml_value(m.horizon)}",
              f"time_step = {toml_value(m.time_step)}",
              f"min_separation = {toml_value(m.min_separation)}"]
    default_growth = (scenario.targets[0].growth_rate if scenario.targets
                      else scenario.reduction_rate / 2)
    lines += ["", "[uncertainty]", f"growth_rate = {toml_value(default_growth)}",
              f"reduction_rate = {toml_value(scenario.reduction_rate)}"]
    lines += ["", "[sensing]", f"line_of_sight = {toml_value(scenario.line_of_sight)}"]
    for t in scenario.targets:
        x, y = point((t.x, t.y))
        lines += ["", "[[targets]]", f"x = {toml_value(x)}", f"y = {toml_value(y)}",
                  f"growth_rate = {toml_value(t.growth_rate)}",
                  f"initial = {toml_value(t.initial)}", f"known = {toml_value(t.known)}"]
        if t.believed_growth_rate is not None:
            lines.append(f"believed_growth_rate = {toml_value(t.believed_growth_rate)}")
        if t.motion is not None:
            mo = t.motion
            motion: dict[str, Any] = {"kind": mo.kind}
            if mo.kind == "linear":
                motion["velocity"] = mo.velocity
            else:
                motion.update(center=point(mo.center), period=mo.period)
            lines.append(f"motion = {toml_value(motion)}")
    for a in scenario.agents:
        lines += ["", "[[agents]]", f"sensing_radius = {toml_value(a.sensing_radius)}",
                  f"speed = {toml_value(a.speed)}", f"trajectory = {toml_value(a.trajectory)}"]
        lines += [f"{toml_key(str(k))} = {toml_value(v)}" for k, v in a.options.items()]
        if a.initial:
            lines.append(f"initial = {toml_value(dict(a.initial))}")
        for key in ("max_acceleration", "start", "start_heading"):
            if getattr(a, key) is not None:
                value = point(a.start) if key == "start" else getattr(a, key)
                lines.append(f"{key} = {toml_value(value)}")
        if a.sensing != LINEAR:
            lines.append(f"sensing = {toml_value(model_table(a.sensing))}")
    for o in scenario.obstacles:
        if o.polygon is not None:
            lines += ["", "[[obstacles]]", f"polygon = {toml_value(outline(o.polygon))}",
                      f"known = {toml_value(o.known)}"]
            continue
        x, y = point((o.x, o.y))
        lines += ["", "[[obstacles]]", f"x = {toml_value(x)}", f"y = {toml_value(y)}",
                  f"radius = {toml_value(o.radius)}", f"known = {toml_value(o.known)}"]
    return "\n".join(lines) + "\n"
