"""Baselines as results, and the comparison study: every method on one scenario, one table.

A baseline (a TSP-tour patrol, its partitioned variant, a lawnmower sweep, the grid planner)
gives positions, not curve parameters; :func:`baseline` wraps them in the same
:class:`~persistmon.results.Result` as an optimization, so every tool that reads results
reads these.
"""

from __future__ import annotations

import csv
import io
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .costs import feasibility
from .problem import Problem
from .results import Result, write_atomic
from .scenario import Scenario


def _tsp(problem: Problem, seed: int) -> tuple[np.ndarray, dict]:
    from .baselines import tsp_patrol_positions

    return tsp_patrol_positions(problem, partitioned=False, seed=seed), {}


def _tsp_partitioned(problem: Problem, seed: int) -> tuple[np.ndarray, dict]:
    from .baselines import tsp_patrol_positions

    return tsp_patrol_positions(problem, partitioned=True, seed=seed), {}


def _lawnmower(problem: Problem, seed: int) -> tuple[np.ndarray, dict]:
    from .baselines import lawnmower_positions

    return lawnmower_positions(problem), {}


def _grid(problem: Problem, seed: int) -> tuple[np.ndarray, dict]:
    from .planners import grid_plan

    return grid_plan(problem, seed=seed)


#: baseline name -> f(problem, seed) -> (positions, info)
BASELINES: dict[str, Callable[[Problem, int], tuple[np.ndarray, dict]]] = {
    "tsp": _tsp,
    "tsp-partitioned": _tsp_partitioned,
    "lawnmower": _lawnmower,
    "grid-planner": _grid,
}

#: the kinds ``persistmon baseline --kind`` offers
BASELINE_KINDS = ("tsp", "tsp-partitioned", "lawnmower")


def baseline(scenario: Scenario, kind: str, seed: int = 0) -> Result:
    """A baseline patrol as a :class:`Result` (no parameters; ``positions`` and J)."""
    if kind not in BASELINES:
        raise ValueError(f"unknown baseline {kind!r}; choose one of: {', '.join(BASELINES)}")
    t0 = time.perf_counter()
    problem = Problem(scenario)
    positions, info = BASELINES[kind](problem, seed)
    J = problem.sensing().cost(positions)
    seconds = time.perf_counter() - t0
    return Result(scenario=scenario, method=kind, seed=seed, cost=J, initial_cost=J,
                  parameters=np.zeros(0), parameter_names=[], initial_parameters=np.zeros(0),
                  history=[{"iteration": 0, "cost": J, "gradient_norm": 0.0, "step": 0.0,
                            "seconds": seconds}],
                  positions=positions, time_step=problem.time_step,
                  feasibility=feasibility(problem, positions), seconds=seconds, evaluations=1,
                  extra={"baseline": kind, **info})


@dataclass
class Comparison:
    """The results of every method on one scenario, and the table built from them."""

    scenario: Scenario
    results: dict[str, Result]

    def rows(self) -> list[dict[str, Any]]:
        feasible = [r.cost for r in self.results.values() if r.feasible]
        best = min(feasible) if feasible else min(r.cost for r in self.results.values())
        T = self.scenario.mission.horizon
        return [{"method": name, "J": r.cost, "J/T": r.cost / T, "relative": r.cost / best,
                 "seconds": r.seconds, "evaluations": r.evaluations, "feasible": r.feasible}
                for name, r in self.results.items()]

    def csv(self) -> str:
        buf = io.StringIO()
        rows = self.rows()
        writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
        return buf.getvalue()

    def markdown(self) -> str:
        lines = [f"Comparison on `{self.scenario.name}` (J: integral of the total uncertainty; "
                 "relative: J over the best feasible J)", "",
                 "| method | J | J/T | relative to best | wall time [s] | cost evaluations | "
                 "feasible |", "|---|---:|---:|---:|---:|---:|---|"]
        for r in sorted(self.rows(), key=lambda r: (not r["feasible"], r["J"])):
            lines.append(f"| {r['method']} | {r['J']:.2f} | {r['J/T']:.3f} | "
                         f"{r['relative']:.3f} | {r['seconds']:.1f} | {r['evaluations']} | "
                         f"{'yes' if r['feasible'] else 'no'} |")
        return "\n".join(lines) + "\n"

    def write(self, out: str | Path) -> dict[str, Path]:
        from .plotting import plot_comparison_trajectories, plot_convergence

        out = Path(out)
        return {
            "csv": write_atomic(out / "comparison.csv", self.csv().encode()),
            "md": write_atomic(out / "comparison.md", self.markdown().encode()),
            "convergence": plot_convergence(self.results, out / "convergence.png"),
            "trajectories": plot_comparison_trajectories(self.results, out / "trajectories.png"),
        }


def default_methods(scenario: Scenario | None = None) -> list[str]:
    """The baselines, then every registered optimizer (``lbfgsb-jax`` only with JAX, and not
    for a ``scenario`` with a polygonal boundary or obstacle, which it does not model)."""
    from .geometry import polygonal as has_polygon
    from .optimize import method_names

    polygonal = scenario is not None and has_polygon(scenario)
    names = list(BASELINES)
    for name in method_names():
        if name == "lbfgsb-jax":
            if polygonal:
                continue
            try:
                import jax  # noqa: F401
            except ImportError:
                continue
        names.append(name)
    return names


def compare(scenario: Scenario, methods: Sequence[str] | None = None, *, seed: int = 0,
            iterations: int | None = None, workers: int = 1,
            progress: Callable[[str], None] | None = None) -> Comparison:
    """Run the baselines and the methods on ``scenario`` (default: all of them)."""
    from .optimize import method_names, optimize

    methods = list(methods) if methods else default_methods(scenario)
    known = set(BASELINES) | set(method_names())
    for name in methods:
        if name not in known:
            raise ValueError(f"unknown method {name!r}; choose from: {', '.join(sorted(known))}")
    results: dict[str, Result] = {}
    for name in methods:
        if progress is not None:
            progress(name)
        if name in BASELINES:
            results[name] = baseline(scenario, name, seed=seed)
        else:
            results[name] = optimize(scenario, name, iterations=iterations, seed=seed,
                                     workers=workers)
    return Comparison(scenario, results)
