"""The ``[uncertainty]`` table, the ``[[targets]]`` (and their motions) and the
``[target_grid]``, and the bound that keeps their cost J a float.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..frame import IDENTITY
from .area import check_place, local_points, read_xy
from .checker import Checker, Raw, pair, show
from .data import Mission, Target, TargetMotion

UNCERTAINTY_KEYS = ("growth_rate", "reduction_rate", "initial")


TARGET_KEYS = ("x", "y", "growth_rate", "initial", "motion", "known", "believed_growth_rate")


MOTION_KEYS = {"linear": ("kind", "velocity"), "circle": ("kind", "center", "period")}


GRID_KEYS = ("x", "y", "shape")


#: the largest J a scenario may reach (with no detection at all): far inside the float range,
#: so that J, its gradient and their sums stay finite
MAX_COST = 1e250


def read_uncertainty(check: Checker, data: Mapping[str, Any]) -> tuple[float, float, float]:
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


def check_cost(check: Checker, mission: Mission, targets: list[Target], initial: float,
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


def read_targets(check: Checker, data: Mapping[str, Any], mission: Mission, growth: float,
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
        x, y = read_xy(check, table, path, mission)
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


def _motion(check: Checker, value: Any, path: str, x: float, y: float,
            mission: Mission) -> TargetMotion:
    """A target's ``motion = { kind = "linear", velocity = [vx, vy] }`` or
    ``{ kind = "circle", center = [cx, cy], period = P }`` (see :class:`TargetMotion`)."""
    table = check.table(value, path)
    if "kind" not in table:
        check.fail(f"{path}.kind", 'is required ("linear" or "circle")')
    kind = table["kind"]
    if not isinstance(kind, str) or kind not in MOTION_KEYS:
        check.fail(f"{path}.kind", 'must be "linear" or "circle"', Raw(_quoted(kind)))
    check.known(table, path, MOTION_KEYS[kind])
    if kind == "linear":
        vx, vy = pair(check, table, path, "velocity")
        return _simulable(check, TargetMotion(kind="linear", velocity=(vx, vy)),
                          f"{path}.velocity", x, y, mission)
    cx, cy = pair(check, table, path, "center")
    if check.frame is not IDENTITY:
        check_place(check, (cx, cy), f"{path}.center")
        cx, cy = local_points(check, [(cx, cy)], f"{path}.center")[0]
    period = check.number(table, path, "period")
    if period == 0.0:
        check.fail(f"{path}.period", "must not be 0 (> 0: counter-clockwise, < 0: clockwise)",
                   period)
    radius = math.hypot(x - cx, y - cy)
    if (cx - radius < 0.0 or cx + radius > mission.width or cy - radius < 0.0
            or cy + radius > mission.height):
        check.fail(f"{path}.center", "must leave the whole circle (radius: the distance from "
                   "the target's x, y) inside the mission",
                   Raw(f"center {[cx, cy]!r}, radius {radius:g}"))
    return _simulable(check, TargetMotion(kind="circle", center=(cx, cy), period=period),
                      f"{path}.period", x, y, mission)


def _simulable(check: Checker, motion: TargetMotion, path: str, x: float, y: float,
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
    return f'"{value}"' if isinstance(value, str) else show(value)


def _grid_shape(check: Checker, table: Mapping[str, Any]) -> tuple[int, int]:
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


def _grid(check: Checker, table: Mapping[str, Any], mission: Mission,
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
            check_place(check, (float(x), float(y)), "target_grid",
                        axes=("target_grid.x", "target_grid.y"))
    points = [(float(x), float(y)) for y in ys for x in xs]
    local = local_points(check, points, "target_grid")
    # a grid uniform in longitude and latitude is no rectangle in the planning frame: its
    # points outside the mission's box are outside the boundary too, and left out like those
    # (persistmon.scenario.obstacles.in_area)
    return [(x, y) for x, y in local if 0.0 <= x <= mission.width and 0.0 <= y <= mission.height]
