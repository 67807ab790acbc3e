"""persistmon: optimal periodic patrol trajectories for persistent monitoring.

Quick start::

    import persistmon as pm
    scn = pm.load_scenario("examples/thesis-multi-agent.toml")
    x = pm.initial_parameters(scn, seed=0)
    J, g = pm.cost_and_gradient(scn, x)
"""

from __future__ import annotations

# first: the kernels' cache folder and the compile notice, before any kernel is compiled
from . import compilation  # noqa: F401
from .api import (
    cost,
    cost_and_gradient,
    initial_parameters,
    parameter_names,
    positions,
    simulate_uncertainty,
)
from .errors import DegenerateTrajectoryError, ScenarioError
from .online import Simulation, simulate
from .parallel import set_threads, threads
from .problem import Problem
from .scenario import Agent, Mission, Obstacle, Scenario, Target, TargetMotion, load_scenario
from .trajectories import FAMILIES, TrajectoryFamily, register_family

__version__ = "0.1.0"

__all__ = [
    "FAMILIES",
    "Agent",
    "DegenerateTrajectoryError",
    "Mission",
    "Obstacle",
    "Problem",
    "Scenario",
    "ScenarioError",
    "Simulation",
    "Target",
    "TargetMotion",
    "TrajectoryFamily",
    "__version__",
    "cost",
    "cost_and_gradient",
    "initial_parameters",
    "load_scenario",
    "parameter_names",
    "positions",
    "register_family",
    "set_threads",
    "simulate",
    "simulate_uncertainty",
    "threads",
]
