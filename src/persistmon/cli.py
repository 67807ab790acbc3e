"""The ``persistmon`` command line: a thin layer over the Python API.

Every user error (a bad scenario, option or file) prints one line ``persistmon: error: ...``
on stderr and exits with status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from . import __version__
from .errors import ScenarioError
from .scenario import Scenario, default_scenario_path, load_scenario

EXIT_USAGE = 2


class UsageError(Exception):
    """A wrong option or input file given on the command line."""


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (and exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{self.prog}: {message}")


def _scenario(path: str | None) -> Scenario:
    return load_scenario(path if path is not None else default_scenario_path())


def _params_from_result(path: str, scenario: Scenario) -> np.ndarray:
    """The public parameter vector stored in a ``result.json``, checked against the scenario."""
    from .api import parameter_names

    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
    except OSError as exc:
        raise UsageError(f"{path}: cannot read result file ({exc.strerror})") from None
    except json.JSONDecodeError as exc:
        raise UsageError(f"{path}: not a JSON file ({exc.msg} at line {exc.lineno})") from None
    if not isinstance(data, dict) or "parameters" not in data:
        raise UsageError(f"{path}: parameters is missing (not a persistmon result?)")
    names = parameter_names(scenario)
    stored = data.get("parameter_names")
    try:
        values = np.array(data["parameters"], dtype=float)
    except (TypeError, ValueError):
        raise UsageError(f"{path}: parameters must be a list of numbers") from None
    if values.shape != (len(names),):
        raise UsageError(f"{path}: parameters has {values.size} values, the scenario needs "
                         f"{len(names)}")
    if stored is not None and list(stored) != names:
        raise UsageError(f"{path}: parameter_names do not match the scenario's")
    if not np.all(np.isfinite(values)):
        raise UsageError(f"{path}: parameters must be finite numbers")
    return values


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from .api import cost_and_gradient, initial_parameters

    scn = _scenario(args.scenario)
    if args.params is not None:
        x = _params_from_result(args.params, scn)
        origin = args.params
    else:
        x = initial_parameters(scn, seed=args.seed)
        origin = f"initial parameters, seed {args.seed}"
    J, g = cost_and_gradient(scn, x)
    T = scn.mission.horizon
    summary = {
        "scenario": scn.name,
        "path": str(scn.source) if scn.source else None,
        "parameters": origin,
        "cost": J,
        "mean_uncertainty": J / T,
        "gradient_norm": float(np.linalg.norm(g)),
    }
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        m = scn.mission
        print(f"scenario    {scn.name}  ({summary['path']})")
        print(f"mission     {m.width:g} x {m.height:g}, {len(scn.targets)} targets, "
              f"{len(scn.agents)} agents, T = {T:g} s, dt = {m.time_step:g} s")
        print(f"parameters  {origin}")
        print(f"J           {J:.6f}")
        print(f"J/T         {J / T:.6f}")
        print(f"|grad J|    {summary['gradient_norm']:.6g}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="persistmon",
        description="Plan periodic patrol trajectories for teams of robots that keep watching "
                    "a set of targets (persistent monitoring).",
    )
    parser.add_argument("--version", action="version", version=f"persistmon {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    ev = sub.add_parser(
        "evaluate", help="cost J, J/T and the gradient norm of a scenario's trajectories",
        description="Evaluate the cost J (the integral of the total uncertainty over the "
                    "horizon), J/T and the norm of its exact gradient, for the scenario's "
                    "initial parameters or for the parameters stored in a result file.",
    )
    ev.add_argument("scenario", nargs="?", metavar="SCENARIO",
                    help="scenario TOML file (default: the embedded thesis-multi-agent example)")
    ev.add_argument("--params", metavar="RESULT.json",
                    help="evaluate the parameters stored in this result.json instead")
    ev.add_argument("--seed", type=int, default=0,
                    help="seed of the initial parameters when --params is not given (default 0)")
    ev.add_argument("--json", action="store_true", help="print the numbers as JSON")
    ev.set_defaults(func=_cmd_evaluate)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        if getattr(args, "func", None) is None:
            parser.print_help()
            return EXIT_USAGE
        return int(args.func(args))
    except (ScenarioError, UsageError) as exc:
        print(f"persistmon: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("persistmon: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
