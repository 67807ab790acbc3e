"""Reading a result back: :func:`load_result` and :func:`result_parameters`.

Every field a reader uses is checked, and a wrong one is a :class:`ResultFileError` whose
one-line message names the file and the field. The scenario of a result is the copy written
beside it first, else the scenario file whose path it records (unchanged since).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import numbers
import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from ..scenario import Scenario
from ..toml_writer import parse_scenario_bytes, same_scenario, scenario_bytes
from .result import FORMAT, SCENARIO_SUFFIX, Result, file_sha256

#: the largest result file read back (a result of a long mission is tens of MB)
MAX_RESULT_BYTES = 1 << 30


class ResultFileError(ValueError):
    """A ``result.json`` that cannot be read back (one-line message naming the file and the
    field)."""


_MISSING = object()


def _show(value: Any) -> str:
    text = " ".join(repr(value).splitlines())
    return text if len(text) <= 60 else text[:57] + "..."


class _Fields:
    """Checks the fields of one result file; a wrong one is a one-line
    :class:`ResultFileError` ``<file>: <field> <problem> (got <value>)``."""

    def __init__(self, path: Path):
        self.path = path

    def fail(self, name: str, problem: str, value: Any = _MISSING) -> NoReturn:
        got = "" if value is _MISSING else f" (got {_show(value)})"
        raise ResultFileError(" ".join(f"{self.path}: {name} {problem}{got}".split("\n")))

    def table(self, data: Mapping[str, Any], key: str, name: str | None = None,
              required: bool = False) -> dict[str, Any]:
        name = name or key
        value = data.get(key, _MISSING)
        if value is _MISSING or value is None:
            if required:
                self.fail(name, "is missing")
            return {}
        if not isinstance(value, dict):
            self.fail(name, "must be an object", value)
        return value

    def text(self, data: Mapping[str, Any], key: str, name: str | None = None,
             default: str | None = "") -> str | None:
        value = data.get(key, default)
        if value is not None and not isinstance(value, str):
            self.fail(name or key, "must be a string", value)
        return value

    def number(self, data: Mapping[str, Any], key: str, name: str | None = None, *,
               finite: bool = False, minimum: float | None = None,
               required: bool = False) -> float:
        """A number; ``null`` (how non-finite numbers are written) reads as NaN."""
        name = name or key
        value = data.get(key, _MISSING)
        if value is _MISSING and required:
            self.fail(name, "is missing")
        if value is _MISSING or value is None:
            if finite or minimum is not None:
                self.fail(name, "must be a finite number", value if value is None else _MISSING)
            return math.nan
        v = _real(value)
        if v is None:
            self.fail(name, "must be a number", value)
        if (finite or minimum is not None) and not math.isfinite(v):
            self.fail(name, "must be a finite number", value)
        if minimum is not None and v < minimum:
            self.fail(name, f"must be >= {minimum:g}", value)
        return v

    def integer(self, value: Any, name: str, lo: int = 0, hi: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(name, "must be an integer", value)
        if value < lo or (hi is not None and value > hi):
            self.fail(name, f"must be an integer in [{lo}, {hi}]" if hi is not None
                      else f"must be an integer >= {lo}", value)
        return value

    def items(self, data: Mapping[str, Any], key: str, name: str | None = None) -> list[Any]:
        value = data.get(key, [])
        if value is None:
            return []
        if not isinstance(value, list):
            self.fail(name or key, "must be a list", value)
        return value

    def vector(self, data: Mapping[str, Any], key: str, sizes: tuple[int, ...]) -> np.ndarray:
        """A list of finite numbers whose length is one of ``sizes``."""
        values = self.items(data, key)
        for i, v in enumerate(values):
            if not _finite(v):
                self.fail(f"{key}[{i}]", "must be a finite number", v)
        if len(values) not in sizes:
            need = " or ".join(str(s) for s in sizes)
            self.fail(key, f"has {len(values)} values, the scenario needs {need}")
        return np.array(values, dtype=float).reshape(-1)


def _real(value: Any) -> float | None:
    """``value`` as a float if it is a JSON number (an integer too large for a float is
    infinite), else None."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        return None
    try:
        return float(value)
    except OverflowError:
        return math.inf if value > 0 else -math.inf


def _finite(value: Any) -> bool:
    v = _real(value)
    return v is not None and math.isfinite(v)


def _parse_int(text: str) -> int | float:
    # an integer too long for int() (Python refuses more than 4300 digits) is a float, inf
    return int(text) if len(text) <= 4000 else float(text)


def _read_json(path: Path) -> Any:
    try:
        with open(path, "rb") as fh:
            raw = fh.read(1 << 16)
            if raw.lstrip()[:1] not in (b"{", b""):  # binary data or a stream like /dev/zero
                raise ResultFileError(f"{path}: not a JSON file (it does not begin with '{{')")
            raw += fh.read(MAX_RESULT_BYTES + 1 - len(raw))
    except OSError as exc:
        raise ResultFileError(f"{path}: cannot read result file ({exc.strerror or exc})"
                              ) from None
    if len(raw) > MAX_RESULT_BYTES:
        raise ResultFileError(f"{path}: not a result file (larger than "
                              f"{MAX_RESULT_BYTES >> 20} MB)")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ResultFileError(f"{path}: not a JSON file (not UTF-8 text: byte "
                              f"{exc.start})") from None
    try:
        return json.loads(text, parse_int=_parse_int)
    except json.JSONDecodeError as exc:
        raise ResultFileError(f"{path}: not a JSON file ({exc.msg} at line {exc.lineno}, "
                              f"column {exc.colno})") from None
    except RecursionError:
        raise ResultFileError(f"{path}: not a result file (nested too deeply)") from None
    except ValueError as exc:  # e.g. an integer of more than 4300 digits
        raise ResultFileError(f"{path}: not a JSON file ({' '.join(str(exc).split())})"
                              ) from None


def _find_scenario(fields: _Fields, path: Path, info: Mapping[str, Any]) -> Scenario:
    """The scenario of a result: the copy beside it, else the recorded path (checked against
    the recorded sha256)."""
    from ..scenario import load_scenario

    name = fields.text(info, "name", "scenario.name", default=None)
    src = fields.text(info, "path", "scenario.path", default=None)
    stored = fields.text(info, "sha256", "scenario.sha256", default=None)
    if stored is not None and not re.fullmatch(r"[0-9a-f]{64}", stored):
        fields.fail("scenario.sha256", "must be 64 hexadecimal digits", stored)
    copy = fields.text(info, "copy", "scenario.copy", default=None)
    if copy is not None and (not copy or Path(copy).name != copy):
        fields.fail("scenario.copy", "must be a file name beside the result", copy)
    beside = path.parent / (copy or path.stem + SCENARIO_SUFFIX)
    candidates = [(beside, "scenario.copy")] if beside.is_file() else []
    if src:
        candidates += [(c, "scenario.path") for c in (Path(src), path.parent / src)
                       if c.is_file()]
    if not candidates:
        where = f"scenario.path {src!r} does not exist" if src else "scenario.path is missing"
        raise ResultFileError(f"{path}: {where} and there is no {beside.name} beside it; "
                              "give the scenario file")
    found, what = candidates[0]
    if stored and file_sha256(str(found)) != stored:
        raise ResultFileError(f"{path}: scenario.sha256: {found} changed since the result "
                              "was written; give the scenario file to use it anyway")
    scenario = load_scenario(found)
    if what == "scenario.copy" and name is not None:  # a copy without `name` is named "scenario"
        scenario = dataclasses.replace(scenario, name=name)
    return scenario


def _check_match(path: Path, info: Mapping[str, Any], scenario: Scenario) -> None:
    """Refuse a result that was made for another scenario than ``scenario``."""
    stored = info.get("sha256")
    text = scenario_bytes(scenario)
    if stored and hashlib.sha256(text).hexdigest() == stored:
        return
    ours = f"{scenario.name!r} ({scenario.source or 'built in code'})"
    theirs = f"{info.get('name')!r}"
    if stored:
        copy = path.parent / (info.get("copy") or path.stem + SCENARIO_SUFFIX)
        try:
            recorded = parse_scenario_bytes(copy.read_bytes(), str(copy))
        except OSError:
            recorded = None
        if recorded is not None and same_scenario(recorded, scenario):
            return  # the same mission written differently
        theirs += f", sha256 {stored[:12]}..."
    elif info.get("name") == scenario.name:
        return  # nothing else to compare with: the parameter names are checked next
    raise ResultFileError(f"{path}: scenario: the result was made for scenario {theirs}, not "
                          f"for {ours}; give --ignore-scenario-mismatch to use it anyway")


def load_result(path: str | Path, scenario: Scenario | None = None, *,
                check_scenario: bool = False) -> Result:
    """Read a ``persistmon-result/1`` file back into a :class:`Result` (for plots, animations
    and ``evaluate --params``).

    Args:
        path: the result file.
        scenario: the scenario to read it with; by default the copy written beside the
            result, else the scenario file whose path the result records (unchanged since).
        check_scenario: with ``scenario`` given, refuse a result that was made for another
            scenario (by the recorded sha256 or, lacking one, name).

    Raises:
        ResultFileError: the file cannot be read or a field is wrong (one line naming the
            file and the field); the scenario's own errors are ``ScenarioError``.
    """
    path = Path(path)
    fields = _Fields(path)
    data = _read_json(path)
    if not isinstance(data, dict):
        fields.fail("format", f"must be {FORMAT!r} (not a persistmon result?)")
    if data.get("format") != FORMAT:
        fields.fail("format", f"must be {FORMAT!r} (not a persistmon result?)",
                    data.get("format"))
    info = fields.table(data, "scenario")
    if scenario is None:
        scenario = _find_scenario(fields, path, info)
    elif check_scenario:
        _check_match(path, info, scenario)
    from ..problem import Problem

    names = Problem(scenario).public_names
    N, K = len(scenario.agents), scenario.mission.steps
    method = fields.text(data, "method")
    seed = data.get("seed")
    seed = 0 if seed is None else fields.integer(seed, "seed")

    stored_names = fields.items(data, "parameter_names")
    if stored_names and stored_names != names:
        for i, v in enumerate(stored_names):
            if not isinstance(v, str):
                fields.fail(f"parameter_names[{i}]", "must be a string", v)
        fields.fail("parameter_names", f"do not match the scenario's ({len(stored_names)} "
                    f"names, the scenario has {len(names)}: {', '.join(names[:3])}, ...)")
    parameters = fields.vector(data, "parameters", (0, len(names)))
    initial = fields.vector(data, "initial_parameters", (0, len(names)))

    traj = fields.table(data, "trajectory", required=True)
    dt = fields.number(traj, "time_step", "trajectory.time_step", finite=True, minimum=0,
                       required=True)
    if dt != scenario.mission.time_step:
        fields.fail("trajectory.time_step", f"must be the scenario's "
                    f"{scenario.mission.time_step:g}", traj["time_step"])
    positions = _positions(fields, traj, scenario, (N, K + 1, 2))

    history = fields.items(data, "history")
    for i, h in enumerate(history):
        if not isinstance(h, dict):
            fields.fail(f"history[{i}]", "must be an object", h)
        if "iteration" in h:
            fields.integer(h["iteration"], f"history[{i}].iteration")
        fields.number(h, "cost", f"history[{i}].cost")
        if "feasible" in h and not isinstance(h["feasible"], bool):
            fields.fail(f"history[{i}].feasible", "must be true or false", h["feasible"])
        fields.text(h, "stage", f"history[{i}].stage")

    feasibility = fields.table(data, "feasibility")
    if "feasible" in feasibility and not isinstance(feasibility["feasible"], bool):
        fields.fail("feasibility.feasible", "must be true or false", feasibility["feasible"])
    violated = fields.items(feasibility, "violated", "feasibility.violated")
    if not all(isinstance(v, str) for v in violated):
        fields.fail("feasibility.violated", "must be a list of strings", violated)

    timing = fields.table(data, "timing")
    seconds = fields.number(timing, "seconds", "timing.seconds")
    evaluations = timing.get("evaluations")
    evaluations = 0 if evaluations is None else fields.integer(evaluations, "timing.evaluations")
    events = fields.table(data, "events")
    _check_events(fields, events, scenario, K)
    return Result(
        scenario=scenario, method=method or "", seed=seed,
        cost=fields.number(data, "cost"), initial_cost=fields.number(data, "initial_cost"),
        parameters=parameters, parameter_names=list(stored_names) or names,
        initial_parameters=initial, history=list(history), positions=positions, time_step=dt,
        feasibility=dict(feasibility), seconds=0.0 if math.isnan(seconds) else seconds,
        evaluations=evaluations, message=fields.text(data, "message") or "",
        extra=dict(fields.table(data, "extra")), events=dict(events),
    )


def _positions(fields: _Fields, traj: Mapping[str, Any], scenario: Scenario,
               shape: tuple[int, int, int]) -> np.ndarray:
    """``trajectory.positions``: finite numbers of ``shape``, near the mission."""
    name = "trajectory.positions"
    if "positions" not in traj:
        fields.fail(name, "is missing")
    value = traj["positions"]
    ok = (isinstance(value, list) and len(value) == shape[0]
          and all(isinstance(a, list) and len(a) == shape[1] for a in value))
    if ok:
        for n, agent in enumerate(value):
            for k, p in enumerate(agent):
                if (not isinstance(p, list) or len(p) != 2
                        or not all(_finite(c) for c in p)):
                    fields.fail(f"{name}[{n}][{k}]", "must be two finite numbers [x, y]", p)
    else:
        fields.fail(name, f"must be a nested list of shape {shape} (the scenario's agents, "
                    "steps, and x and y)")
    pos = np.array(value, dtype=float)
    m = scenario.mission
    lo, hi = np.array([-m.width, -m.height]), np.array([2 * m.width, 2 * m.height])
    far = np.any((pos < lo) | (pos > hi), axis=-1)
    if far.any():
        n, k = map(int, np.argwhere(far)[0])
        fields.fail(f"{name}[{n}][{k}]", "is far outside the mission", value[n][k])
    return pos


def _check_events(fields: _Fields, events: Mapping[str, Any], scenario: Scenario,
                  K: int) -> None:
    """``events.replans[i].step`` and ``events.discoveries[i]`` ``kind``, ``index``, ``step``."""
    for i, r in enumerate(fields.items(events, "replans", "events.replans")):
        if not isinstance(r, dict):
            fields.fail(f"events.replans[{i}]", "must be an object", r)
        if "step" not in r:
            fields.fail(f"events.replans[{i}].step", "is missing")
        fields.integer(r["step"], f"events.replans[{i}].step", 0, K)
    counts = {"target": len(scenario.targets), "growth_rate": len(scenario.targets),
              "obstacle": len(scenario.obstacles)}
    for i, d in enumerate(fields.items(events, "discoveries", "events.discoveries")):
        at = f"events.discoveries[{i}]"
        if not isinstance(d, dict):
            fields.fail(at, "must be an object", d)
        kind = d.get("kind")
        if not isinstance(kind, str):
            fields.fail(f"{at}.kind", "must be a string", kind)
        if kind not in counts:
            continue  # not drawn
        for key in ("index", "step"):
            if key not in d:
                fields.fail(f"{at}.{key}", "is missing")
        if counts[kind] == 0:
            what = "an obstacle" if kind == "obstacle" else "a target"
            fields.fail(f"{at}.index", f"names {what}, the scenario has none", d["index"])
        fields.integer(d["index"], f"{at}.index", 0, counts[kind] - 1)
        fields.integer(d["step"], f"{at}.step", 0, K)


def result_parameters(path: str | Path, scenario: Scenario | None = None, *,
                      ignore_scenario_mismatch: bool = False) -> tuple[np.ndarray, Result]:
    """The public parameter vector a result stores, for evaluating it again (``evaluate
    --params``), and the result (its ``scenario`` the one to evaluate on).

    Raises:
        ResultFileError: as :func:`load_result`; also a result without parameters
            (baselines), a closed-loop (``simulate``) result, or one of another scenario
            than the ``scenario`` given (unless ``ignore_scenario_mismatch``).
    """
    result = load_result(path, scenario, check_scenario=not ignore_scenario_mismatch)
    if result.method == "simulate":
        raise ResultFileError(f"{path}: method: a simulate result's parameters are its last "
                              "re-plan's, from where the agents were then, not a plan for the "
                              "whole mission")
    if result.parameters.size == 0:
        raise ResultFileError(f"{path}: parameters is empty (a {result.method or 'baseline'} "
                              "result has positions only)")
    return result.parameters, result
