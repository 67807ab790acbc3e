"""The result of a run, and its JSON form (``persistmon-result/1``), written atomically.

A run folder is self-contained: :meth:`Result.write_json` writes the scenario it used beside
``result.json`` (``result.scenario.toml``: the scenario file's exact bytes, so its recorded
sha256 matches, or a TOML rendering of a scenario that was built in code), and
:func:`load_result` finds it there first. Reading a result is here and only here: every field
a reader uses is checked, and a wrong one is a :class:`ResultFileError` whose one-line message
names the file and the field.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import numbers
import os
import re
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from .scenario import Scenario, model_table

# writing a scenario back is toml_writer's; scenario_toml is re-exported, as callers import it here
from .toml_writer import parse_scenario_bytes, same_scenario, scenario_bytes
from .toml_writer import scenario_toml as scenario_toml

FORMAT = "persistmon-result/1"
#: the scenario copy beside ``<stem>.json`` is ``<stem>.scenario.toml``
SCENARIO_SUFFIX = ".scenario.toml"
#: the largest result file read back (a result of a long mission is tens of MB)
MAX_RESULT_BYTES = 1 << 30


def count_iterations(history: list[dict[str, Any]]) -> int:
    """The iterations a history records: its entries less the points runs started from
    (entries marked ``start``; at least the first)."""
    starts = sum(1 for h in history if h.get("start"))
    return max(len(history) - max(starts, 1), 0)


@dataclass
class Result:
    """Optimized (or baseline) trajectories, their cost and how they were found.

    ``parameters`` are public (thesis-form) parameters; ``positions`` ``(N, K+1, 2)`` the
    agents at ``t_k = k * time_step``; ``snapshots`` ``(iteration, public parameters)`` of
    the chosen run, for plots.
    """

    scenario: Scenario
    method: str
    seed: int
    cost: float
    initial_cost: float
    parameters: np.ndarray
    parameter_names: list[str]
    initial_parameters: np.ndarray
    history: list[dict[str, Any]]
    positions: np.ndarray
    time_step: float
    feasibility: dict[str, Any]
    seconds: float
    evaluations: int
    snapshots: list[tuple[int, np.ndarray]] = field(default_factory=list, repr=False)
    starts: list[dict[str, Any]] = field(default_factory=list)
    message: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    #: closed-loop runs (:func:`persistmon.simulate`): ``replans`` and ``discoveries``
    events: dict[str, Any] = field(default_factory=dict)

    @property
    def mean_uncertainty(self) -> float:
        """J / T."""
        return self.cost / self.scenario.mission.horizon

    @property
    def feasible(self) -> bool:
        return bool(self.feasibility.get("feasible", True))

    # -- the names of scipy.optimize.OptimizeResult (read-only views of the fields above;
    # ``message`` is a field of its own: the chosen start's local search's message) --------
    @property
    def x(self) -> np.ndarray:
        """The solution: the public parameters (:attr:`parameters`), as scipy's ``x``."""
        return self.parameters

    @property
    def fun(self) -> float:
        """The objective at :attr:`x`: the cost J (:attr:`cost`), as scipy's ``fun``. With
        another ``cost=`` minimized, still J (that objective is in :attr:`history`)."""
        return self.cost

    @property
    def success(self) -> bool:
        """Whether the plan is feasible (:attr:`feasible`) and the chosen start's local search
        ended normally: it converged or used its iteration budget (scipy's L-BFGS-B calls
        the latter a failure; here the budget is the user's choice), and did not stop on a
        failure such as a line search that found no decrease or a curve that cannot be
        flown (see :attr:`message`). A baseline or a closed-loop run: :attr:`feasible`."""
        return self.feasible and bool(self.extra.get("ended_normally", True))

    @property
    def nit(self) -> int:
        """The iterations of the chosen start (as scipy's ``nit``): the entries of
        :attr:`history` less the points its runs started from (marked ``start``: the start,
        and each continuation stage or penalty round that resumed; at least the first)."""
        return count_iterations(self.history)

    @property
    def nfev(self) -> int:
        """The evaluations of the objective over all starts (:attr:`evaluations`), as
        scipy's ``nfev``."""
        return self.evaluations

    def to_dict(self, scenario_copy: str | None = None,
                scenario_sha256: str | None = None) -> dict[str, Any]:
        """The JSON form, non-finite numbers as ``null`` (strict JSON). ``scenario_copy``: the
        name of the scenario file written beside the result, its sha256 ``scenario_sha256``
        (default: the scenario source file's)."""
        src = self.scenario.source
        sha = scenario_sha256 if scenario_sha256 is not None else _sha256(src)
        info: dict[str, Any] = {"name": self.scenario.name, "path": src, "sha256": sha}
        if scenario_copy is not None:
            info["copy"] = scenario_copy
        return _plain({
            "format": FORMAT,
            "scenario": info,
            # each agent's detection model, as its scenario table writes it
            "sensing": [model_table(a.sensing) for a in self.scenario.agents],
            "method": self.method,
            "seed": self.seed,
            "cost": self.cost,
            "mean_uncertainty": self.mean_uncertainty,
            "initial_cost": self.initial_cost,
            "parameters": [float(v) for v in self.parameters],
            "parameter_names": list(self.parameter_names),
            "initial_parameters": [float(v) for v in self.initial_parameters],
            "history": self.history,
            "frame": self.scenario.frame.describe(),
            "trajectory": {"time_step": self.time_step,
                           "positions": np.round(self.positions, 10),
                           **_in_scenario_frame(self.scenario, self.positions)},
            **_targets_in_frame(self.scenario),
            "feasibility": self.feasibility,
            "timing": {"seconds": self.seconds, "evaluations": self.evaluations},
            "starts": self.starts,
            "message": self.message,
            **({"extra": self.extra} if self.extra else {}),
            **({"events": self.events} if self.events else {}),
        })

    def write_json(self, path: str | Path) -> Path:
        """Write ``result.json`` and, first, the scenario it used beside it
        (``result.scenario.toml``), each atomically (a temporary file renamed into place).
        Returns the result's path."""
        path = Path(path)
        try:
            text = scenario_bytes(self.scenario)
        except TypeError:  # a scenario built in code with options TOML cannot hold
            return write_atomic(path, dumps(self.to_dict(), indent=1).encode())
        copy = path.stem + SCENARIO_SUFFIX
        write_atomic(path.parent / copy, text)
        data = self.to_dict(scenario_copy=copy, scenario_sha256=hashlib.sha256(text).hexdigest())
        return write_atomic(path, dumps(data, indent=1).encode())

    def write(self, folder: str | Path) -> Path:
        """Write ``folder/result.json`` and ``folder/result.scenario.toml``; see
        :meth:`write_json`."""
        return self.write_json(Path(folder) / "result.json")


#: decimals kept of coordinates in result.json: metres (1e-10 m) and degrees (1e-12 deg, about
#: 0.1 micrometre)
METRE_DECIMALS, DEGREE_DECIMALS = 10, 12


def _frame_arrays(scenario: Scenario, xy: np.ndarray) -> dict[str, np.ndarray]:
    """Planning points ``xy`` in the scenario's own coordinates (``scenario``) and, for a
    geographic scenario, as WGS 84 longitude and latitude (``lonlat``); nothing for a scenario
    whose coordinates are the planning frame's."""
    frame = scenario.frame
    if frame.describe().get("kind") == "identity":
        return {}
    out = {}
    given = frame.to_scenario(xy)
    degrees = frame.geographic and _crs_in_degrees(frame)
    out["scenario"] = np.round(given, DEGREE_DECIMALS if degrees else METRE_DECIMALS)
    lonlat = frame.to_lonlat(xy)
    if lonlat is not None:
        out["lonlat"] = np.round(lonlat, DEGREE_DECIMALS)
    return out


def _crs_in_degrees(frame: Any) -> bool:
    from .frame import parse_crs

    return bool(parse_crs(frame.crs).is_geographic)


def _in_scenario_frame(scenario: Scenario, positions: np.ndarray) -> dict[str, Any]:
    """``trajectory.positions_scenario`` (the agents' positions in the scenario's
    coordinates, e.g. longitude and latitude) and ``positions_lonlat`` (geographic only)."""
    pos = np.asarray(positions, dtype=float)
    return {f"positions_{k}": v for k, v in _frame_arrays(scenario, pos).items()}


def _targets_in_frame(scenario: Scenario) -> dict[str, Any]:
    """``targets``: the targets' positions at t = 0 in the planning frame, the scenario's
    coordinates and (geographic) longitude and latitude; nothing for the identity frame."""
    xy = scenario.target_positions
    extra = _frame_arrays(scenario, xy)
    if not extra:
        return {}
    return {"targets": {"positions": np.round(xy, METRE_DECIMALS),
                        **{f"positions_{k}": v for k, v in extra.items()}}}


def dumps(obj: Any, **kwargs: Any) -> str:
    """Strict JSON (``allow_nan=False``): numpy values made plain, non-finite numbers ``null``."""
    return json.dumps(_plain(obj), allow_nan=False, **kwargs)


def _sha256(path: str | None) -> str | None:
    if not path:
        return None
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def _plain(obj: Any) -> Any:
    """JSON-ready copy: numpy scalars and arrays to Python, non-finite floats to None."""
    if isinstance(obj, Mapping):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, np.bool_ | bool):
        return bool(obj)
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, float | np.floating):
        v = float(obj)
        return v if math.isfinite(v) else None
    return obj


def write_atomic(path: str | Path, data: bytes) -> Path:
    """Write ``data`` to ``path`` via a temporary file in the same folder and a rename, so a
    reader never sees a half-written file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; results are ordinary files
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


# -- reading a result back ---------------------------------------------------------------------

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
    from .scenario import load_scenario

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
    if stored and _sha256(str(found)) != stored:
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
    from .problem import Problem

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
