"""A run's :class:`Result` and its JSON form (``persistmon-result/1``), written atomically.

:meth:`Result.write_json` writes ``result.json`` and, beside it, the scenario it used
(``result.scenario.toml``); :func:`write_atomic` is how every result file is written (a
temporary file renamed into place). Reading a result back is :mod:`.reader`'s.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import tempfile
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..scenario import Scenario, model_table
from ..toml_writer import scenario_bytes

FORMAT = "persistmon-result/1"
#: the scenario copy beside ``<stem>.json`` is ``<stem>.scenario.toml``
SCENARIO_SUFFIX = ".scenario.toml"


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
        sha = scenario_sha256 if scenario_sha256 is not None else file_sha256(src)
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
    from ..frame import parse_crs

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


def file_sha256(path: str | None) -> str | None:
    """The sha256 of the file at ``path``; None without a path or a file to read."""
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
