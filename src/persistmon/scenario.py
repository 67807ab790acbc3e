"""Scenarios: frozen dataclasses, and TOML loading with validation (schema version 1).

Every error is a :class:`~persistmon.errors.ScenarioError` whose one-line message names the
file and the field, e.g. ``mission.toml: agents[1].sensing_radius must be > 0 (got -1.0)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from .errors import ScenarioError  # noqa: F401  (re-exported for callers)


@dataclass(frozen=True)
class Mission:
    """The mission: the rectangle ``[0, width] x [0, height]``, horizon ``T`` and step ``dt``."""

    width: float
    height: float
    horizon: float
    time_step: float = 0.01

    @property
    def steps(self) -> int:
        """K = round(T / dt): positions are at ``t_k = k dt`` for ``k = 0..K``."""
        return int(round(self.horizon / self.time_step))


@dataclass(frozen=True)
class Target:
    """A point of interest ``w_m = (x, y)`` with growth rate ``A_m`` and ``Q_m(0)``."""

    x: float
    y: float
    growth_rate: float
    initial: float


@dataclass(frozen=True)
class Agent:
    """An agent: sensing radius ``r_n``, speed ``v_n`` and its trajectory family.

    ``options`` are the family's own settings (``order``, ``control_points``, ...);
    ``initial`` optional starting parameters by public name.
    """

    sensing_radius: float
    speed: float = 1.0
    trajectory: str = "fourier"
    options: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    initial: Mapping[str, float] = field(default_factory=lambda: MappingProxyType({}))


@dataclass(frozen=True)
class Obstacle:
    """A disc the agents must not enter."""

    x: float
    y: float
    radius: float


@dataclass(frozen=True)
class Scenario:
    """A whole mission description; build it with :func:`load_scenario` or directly."""

    mission: Mission
    targets: tuple[Target, ...]
    agents: tuple[Agent, ...]
    reduction_rate: float
    obstacles: tuple[Obstacle, ...] = ()
    name: str = "scenario"
    description: str = ""
    #: the file it was read from, if any (used in messages and results)
    source: str | None = None

    @property
    def target_positions(self) -> np.ndarray:
        """Target coordinates, shape ``(M, 2)``."""
        return np.array([[t.x, t.y] for t in self.targets], dtype=float).reshape(-1, 2)

    @property
    def growth_rates(self) -> np.ndarray:
        return np.array([t.growth_rate for t in self.targets], dtype=float)

    @property
    def initial_uncertainty(self) -> np.ndarray:
        return np.array([t.initial for t in self.targets], dtype=float)


def load_scenario(path: str | Path) -> Scenario:
    """Read and validate a scenario TOML file (schema version 1)."""
    raise NotImplementedError  # filled in below by the loader


def parse_scenario(data: Mapping[str, Any], source: str = "<scenario>") -> Scenario:
    """Validate an already-parsed TOML mapping; ``source`` names it in error messages."""
    raise NotImplementedError
