"""How much memory a scenario's evaluation needs (:func:`memory_estimate`), what the machine
has (:func:`available_memory`), and the refusal of a scenario that would not fit
(:func:`check_memory`; :func:`max_file_bytes` for the file itself).
"""

from __future__ import annotations

import math
import numbers
import os
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from ..trajectories import FAMILIES
from ..trajectories.fourier import fourier_layout
from .checker import Checker
from .data import Mission, Scenario

#: the parsed TOML takes up to about this many bytes per byte of text (measured: ~25 for an
#: array of empty tables, the worst case found; ~7 for a list of targets), with the text and
#: its decoded copy
TOML_BYTES_PER_BYTE = 32


def max_file_bytes() -> int:
    """The largest scenario file :func:`load_scenario` reads: what its parsed form leaves of
    :func:`available_memory` (at ~32 bytes per byte of text)."""
    return available_memory() // TOML_BYTES_PER_BYTE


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


def show_bytes(n: float) -> str:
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


def estimate_raw(mission: Mission, targets: int, tables: list[Mapping[str, Any]],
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
    return check_estimate(Checker(where), memory_estimate(scenario), copies)


def check_estimate(check: Checker, estimate: MemoryEstimate, copies: int = 1) -> MemoryEstimate:
    need = estimate.total * copies
    available = available_memory()
    if need > available:
        times = f" for {copies} evaluations at once" if copies > 1 else ""
        check.fail(estimate.field, f"is too large for this machine's memory: about "
                   f"{show_bytes(need)} needed{times} ({estimate.what}), {show_bytes(available)} "
                   "available")
    return estimate
