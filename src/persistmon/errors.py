"""Exceptions raised by persistmon."""

from __future__ import annotations


class ScenarioError(ValueError):
    """A scenario file or scenario field is wrong.

    The message is one line that names the file and the field, e.g.
    ``mission.toml: agents[1].sensing_radius must be > 0 (got -1.0)``.
    """


class DegenerateTrajectoryError(ValueError):
    """A curve is too short (or has zero length) to be flown at the agent's speed."""
