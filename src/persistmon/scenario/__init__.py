"""Scenarios: frozen dataclasses, and TOML loading with validation (schema version 1).

Every error is a :class:`~persistmon.errors.ScenarioError` whose one-line message names the
file and the field, e.g. ``mission.toml: agents[1].sensing_radius must be > 0 (got -1.0)``.
Besides types and ranges, a scenario is refused when it cannot be simulated as written: a
horizon that is not a whole number of steps, a start inside an obstacle, a target motion or
an ``initial`` curve that overflows, a J beyond the float range, and sizes (steps, targets,
a family's order) whose evaluation would need more memory than the machine has available
(:func:`memory_estimate`, :func:`check_memory`).

The package, by what each part knows:

* ``data``: the dataclasses (:class:`Mission`, :class:`Target`, :class:`TargetMotion`,
  :class:`Agent`, :class:`Obstacle`, :class:`Scenario`);
* ``checker``: how a field's error is worded (``Checker``), and the length limits;
* ``area``: ``[mission]``, its boundary and holes, and the frame of its coordinates;
* ``targets``: ``[uncertainty]``, ``[[targets]]`` and their motion, ``[target_grid]``;
* ``agents``: ``[[agents]]`` and the detection models of ``[sensing]``;
* ``obstacles``: ``[[obstacles]]``, and what must lie inside the area;
* ``memory``: the memory estimate and the refusal of what would not fit;
* ``loading``: the file, and the tables in order (:func:`load_scenario`,
  :func:`parse_scenario`).
"""

from .agents import AGENT_KEYS, SENSING_KEYS
from .area import MAX_STEPS, MISSION_KEYS, STEP_TOLERANCE
from .checker import MAX_LENGTH, MIN_LENGTH
from .data import Agent, Mission, Obstacle, Scenario, Target, TargetMotion, model_table
from .loading import (
    DEFAULT_SCENARIO,
    TOP_KEYS,
    default_scenario_path,
    load_default_scenario,
    load_scenario,
    parse_scenario,
)
from .memory import (
    FALLBACK_MEMORY,
    MAX_PANELS,
    PAIR_BYTES,
    PANEL_BYTES,
    SIZE_CAP,
    STEP_BYTES,
    STEP_SHARED_BYTES,
    TARGET_AGENT_BYTES,
    TARGET_BYTES,
    TOML_BYTES_PER_BYTE,
    TRACK_BYTES,
    MemoryEstimate,
    available_memory,
    check_memory,
    max_file_bytes,
    memory_estimate,
)
from .obstacles import OBSTACLE_KEYS
from .targets import GRID_KEYS, MAX_COST, MOTION_KEYS, TARGET_KEYS, UNCERTAINTY_KEYS

__all__ = [
    "AGENT_KEYS", "DEFAULT_SCENARIO", "FALLBACK_MEMORY", "GRID_KEYS", "MAX_COST", "MAX_LENGTH",
    "MAX_PANELS", "MAX_STEPS", "MIN_LENGTH", "MISSION_KEYS", "MOTION_KEYS", "OBSTACLE_KEYS",
    "PAIR_BYTES", "PANEL_BYTES", "SENSING_KEYS", "SIZE_CAP", "STEP_BYTES", "STEP_SHARED_BYTES",
    "STEP_TOLERANCE", "TARGET_AGENT_BYTES", "TARGET_BYTES", "TARGET_KEYS", "TOML_BYTES_PER_BYTE",
    "TOP_KEYS", "TRACK_BYTES", "UNCERTAINTY_KEYS",
    "Agent", "MemoryEstimate", "Mission", "Obstacle", "Scenario", "Target", "TargetMotion",
    "available_memory", "check_memory", "default_scenario_path", "load_default_scenario",
    "load_scenario", "max_file_bytes", "memory_estimate", "model_table", "parse_scenario",
]
