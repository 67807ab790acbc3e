"""What the commands share: the usage error, the scenario argument, argument types and
the summary lines."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ..scenario import Scenario, default_scenario_path, load_scenario


class UsageError(Exception):
    """A wrong option or input file given on the command line."""


def read_scenario(path: str | None) -> Scenario:
    """The scenario of the command's SCENARIO argument, else the embedded default."""
    return load_scenario(path if path is not None else default_scenario_path())


def plural(count: int, word: str) -> str:
    return f"{count} {word}{'' if count == 1 else 's'}"


def fixed(value: float) -> str:
    """Six decimals, or six significant digits for a number too large for that."""
    return f"{value:.6f}" if abs(value) < 1e12 else f"{value:.6g}"


def feasibility_line(feas: dict) -> str:
    """What ``costs.feasibility`` found, in one line."""
    details = [f"inside mission: {feas['inside_mission']}"]
    if feas.get("min_obstacle_clearance") is not None:
        details.append(f"min obstacle clearance {feas['min_obstacle_clearance']:.4g}")
    if feas.get("min_agent_separation") is not None and feas.get("min_separation"):
        details.append(f"min separation {feas['min_agent_separation']:.4g} "
                       f"(needs {feas['min_separation']:g})")
    if feas.get("max_acceleration_ratio") is not None:
        details.append(f"max acceleration {feas['max_acceleration_ratio']:.3g} x the limit")
    return f"{'yes' if feas['feasible'] else 'NO'}  ({'; '.join(details)})"


def infeasible_status(result, what: str, result_path) -> int:
    """0 for a feasible result; else 1, with one line on stderr naming what it violates."""
    if result.feasible:
        return 0
    print(f"persistmon: error: {what}: violates {', '.join(result.feasibility['violated'])} "
          f"(see feasibility in {result_path})", file=sys.stderr)
    return 1


def seed_arg(text: str) -> int:
    """argparse type: a seed, an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0 (got {text!r})") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0 (got {value})")
    return value


def positive_int(minimum: int):
    """argparse type: an integer >= ``minimum``."""
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer (got {text!r})") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum} (got {value})")
        return value

    return parse


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number > 0 (got {text!r})") from None
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a number > 0 (got {text!r})")
    return value

