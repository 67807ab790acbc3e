"""The result of a run, and its JSON form (``persistmon-result/1``), written atomically."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .scenario import Scenario

FORMAT = "persistmon-result/1"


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
        starts = sum(1 for h in self.history if h.get("start"))
        return max(len(self.history) - max(starts, 1), 0)

    @property
    def nfev(self) -> int:
        """The evaluations of the objective over all starts (:attr:`evaluations`), as
        scipy's ``nfev``."""
        return self.evaluations

    def to_dict(self) -> dict[str, Any]:
        src = self.scenario.source
        return {
            "format": FORMAT,
            "scenario": {"name": self.scenario.name, "path": src, "sha256": _sha256(src)},
            "method": self.method,
            "seed": self.seed,
            "cost": self.cost,
            "mean_uncertainty": self.mean_uncertainty,
            "initial_cost": self.initial_cost,
            "parameters": [float(v) for v in self.parameters],
            "parameter_names": list(self.parameter_names),
            "initial_parameters": [float(v) for v in self.initial_parameters],
            "history": [_plain(h) for h in self.history],
            "trajectory": {"time_step": self.time_step,
                           "positions": np.round(self.positions, 10).tolist()},
            "feasibility": _plain(self.feasibility),
            "timing": {"seconds": self.seconds, "evaluations": self.evaluations},
            "starts": [_plain(s) for s in self.starts],
            "message": self.message,
            **({"extra": _plain(self.extra)} if self.extra else {}),
            **({"events": _plain(self.events)} if self.events else {}),
        }

    def write_json(self, path: str | Path) -> Path:
        """Write ``result.json`` atomically (a temporary file renamed into place)."""
        return write_atomic(path, json.dumps(self.to_dict(), indent=1).encode())


def _sha256(path: str | None) -> str | None:
    if not path:
        return None
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def _plain(obj: Any) -> Any:
    """JSON-ready copy: numpy scalars and arrays to Python, non-finite floats to None."""
    if isinstance(obj, dict):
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
        return v if np.isfinite(v) else None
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


class ResultFileError(ValueError):
    """A ``result.json`` that cannot be read back (one-line message naming the file)."""


def load_result(path: str | Path, scenario: Scenario | None = None) -> Result:
    """Read a ``persistmon-result/1`` file back into a :class:`Result` (for plots and
    animations). The scenario is loaded from the path the result names unless given."""
    from .scenario import load_scenario

    path = Path(path)
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise ResultFileError(f"{path}: cannot read result file ({exc.strerror})") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ResultFileError(f"{path}: not a JSON file ({exc})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise ResultFileError(f"{path}: format must be {FORMAT!r} (not a persistmon result?)")
    if scenario is None:
        info = data.get("scenario")
        src = info.get("path") if isinstance(info, dict) else None
        if not src:
            raise ResultFileError(f"{path}: scenario.path is missing; give the scenario file")
        found = next((c for c in (Path(src), path.parent / src) if c.is_file()), None)
        if found is None:
            raise ResultFileError(f"{path}: scenario.path {src!r} does not exist; give the "
                                  "scenario file")
        stored = info.get("sha256")
        if stored and _sha256(str(found)) != stored:
            raise ResultFileError(f"{path}: scenario.sha256: {found} changed since the result "
                                  "was written; give the scenario file to use it anyway")
        scenario = load_scenario(found)
    try:
        traj = data["trajectory"]
        positions = np.asarray(traj["positions"], dtype=float)
        dt = float(traj["time_step"])
    except (KeyError, TypeError, ValueError):
        raise ResultFileError(f"{path}: trajectory.positions and trajectory.time_step must be "
                              "given") from None
    if not dt == scenario.mission.time_step:
        raise ResultFileError(f"{path}: trajectory.time_step is {dt:g}, the scenario's "
                              f"{scenario.mission.time_step:g}")
    N = len(scenario.agents)
    K = scenario.mission.steps
    if positions.shape != (N, K + 1, 2):
        raise ResultFileError(f"{path}: trajectory.positions has shape {positions.shape}, the "
                              f"scenario needs ({N}, {K + 1}, 2)")
    timing = data.get("timing") if isinstance(data.get("timing"), dict) else {}
    return Result(
        scenario=scenario, method=str(data.get("method", "")), seed=int(data.get("seed") or 0),
        cost=float(data.get("cost", np.nan)), initial_cost=float(data.get("initial_cost", np.nan)),
        parameters=np.asarray(data.get("parameters", []), dtype=float),
        parameter_names=list(data.get("parameter_names", [])),
        initial_parameters=np.asarray(data.get("initial_parameters", []), dtype=float),
        history=list(data.get("history", [])), positions=positions, time_step=dt,
        feasibility=dict(data.get("feasibility") or {}),
        seconds=float(timing.get("seconds") or 0.0),
        evaluations=int(timing.get("evaluations") or 0),
        message=str(data.get("message", "")), extra=dict(data.get("extra") or {}),
        events=dict(data.get("events") or {}),
    )
