"""The map from a scenario's coordinates to the planning frame, and back.

persistmon plans in a local metric frame where the mission is ``[0, width] x [0, height]``.
A scenario may give its coordinates otherwise: shifted (a polygon far from the origin) or as
longitude and latitude (``[mission] crs = "EPSG:4326"``). The scenario loader turns every
coordinate it reads into the planning frame with :meth:`Frame.to_local`, and whatever
reports positions back to the user (results, exports) uses :meth:`Frame.to_scenario` and,
for a geographic scenario, :meth:`Frame.to_lonlat`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class Frame:
    """The identity frame: scenario coordinates are planning coordinates, in metres."""

    def to_local(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Scenario coordinates ``(..., 2)`` to planning coordinates ``(..., 2)``."""
        return np.array(xy, dtype=float)

    def to_scenario(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Planning coordinates ``(..., 2)`` back to the scenario's."""
        return np.array(xy, dtype=float)

    @property
    def geographic(self) -> bool:
        """Whether the scenario's coordinates are longitude and latitude."""
        return False

    def to_lonlat(self, xy: ArrayLike) -> NDArray[np.float64] | None:
        """Planning coordinates to ``[longitude, latitude]`` (degrees, WGS 84), or None where
        the scenario is not geographic."""
        return None

    def describe(self) -> dict:
        """What ``result.json`` records of the frame."""
        return {"kind": "identity"}


#: the frame of a scenario that gives planning coordinates directly
IDENTITY = Frame()
