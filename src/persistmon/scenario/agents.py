"""The ``[[agents]]`` (trajectory family, speed, start, acceleration limit) and the detection
models of the ``[sensing]`` table and of each agent's ``sensing``.
"""

from __future__ import annotations

import math
import numbers
import re
from collections.abc import Mapping
from types import MappingProxyType
from typing import Any

import numpy as np

from ..frame import IDENTITY
from ..sensing import LINEAR, MODELS, SensingModel, make_model
from ..trajectories import FAMILIES
from .area import local_point
from .checker import MAX_LENGTH, Checker, join, pair, raise_error
from .data import Agent, Mission
from .memory import MAX_PANELS

#: ``[sensing]``'s own keys; the team's default model's parameters sit beside them
SENSING_KEYS = ("line_of_sight", "model")


AGENT_KEYS = ("sensing_radius", "speed", "trajectory", "initial", "max_acceleration", "start",
              "start_heading", "sensing", "sensing_model")


def read_line_of_sight(check: Checker, data: Mapping[str, Any]) -> bool:
    if "sensing" not in data:
        return False
    table = check.table(data["sensing"], "sensing")  # its other keys: read_team_model
    value = table.get("line_of_sight", False)
    if not isinstance(value, bool):
        check.fail("sensing.line_of_sight", "must be true or false", value)
    return value


def read_team_model(check: Checker, data: Mapping[str, Any]) -> SensingModel:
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


def _model(check: Checker, table: Mapping[str, Any], path: str,
           own: tuple[str, ...] = ("model",)) -> SensingModel:
    """The detection model of a ``sensing`` table ``{model = NAME, PARAMETER = VALUE}``
    (:func:`persistmon.sensing.make_model`); ``own``: the table's keys that are not the
    model's parameters (named in the message about an unknown key)."""
    if "model" not in table:
        if own != ("model",):  # [sensing] without a model: only its own keys
            check.known(table, path, own)
        check.fail(join(path, "model"), f"is required (one of: {', '.join(MODELS)})")
    name = table["model"]
    if not isinstance(name, str) or name not in MODELS:
        check.fail(join(path, "model"), f"must be one of: {', '.join(MODELS)}", name)
    params: dict[str, Any] = {}
    for key, value in table.items():
        if key == "model" or key in own:
            continue
        if key in _NAME_KEYS:
            if not isinstance(value, str):
                check.fail(join(path, key), "must be a string (a model's name)", value)
            params[key] = value
        elif isinstance(value, bool) or not isinstance(value, numbers.Real):
            # a typo's value may be anything: say that the key is unknown, if it is
            unknown = _model_error(name, {**params, key: 1.0}, key, path)
            if unknown is not None:
                raise_error(f"{check.where}: {unknown}")
            check.fail(join(path, key), "must be a number", value)
        else:
            params[key] = check.as_number(value, join(path, key))
    try:
        return make_model(name, **params)
    except (ValueError, TypeError) as exc:
        raise_error(f"{check.where}: {_named(str(exc), params, path)}")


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


def read_agent(check: Checker, table: Mapping[str, Any], path: str, mission: Mission,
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
        raise_error(f"{check.where}: {path}.{exc}")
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
        start = pair(check, table, path, "start")
        if check.frame is not IDENTITY:
            start = local_point(check, start, f"{path}.start", mission)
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
            raise_error(f"{check.where}: {path}.sensing_model: {exc}")
    return Agent(sensing_radius=radius, speed=speed, trajectory=kind,
                 options=MappingProxyType(options), initial=MappingProxyType(initial),
                 max_acceleration=max_acc, start=start, start_heading=heading,
                 sensing=model)


def _flight_fits(check: Checker, family, speed: float, path: str, mission: Mission) -> None:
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


def _flyable(check: Checker, family, initial: Mapping[str, float], path: str,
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


def _frozen(value: Any) -> Any:
    """TOML arrays as tuples, so a frozen scenario holds no mutable lists."""
    if isinstance(value, list | tuple):
        return tuple(_frozen(v) for v in value)
    return value
