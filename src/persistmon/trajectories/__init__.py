"""Trajectory families, registered by name (the ``trajectory`` value of a scenario agent).

:data:`FAMILIES` holds the built-ins and finds any other family by its entry point in the
group ``persistmon.families`` (:mod:`persistmon.plugins`; ``docs/extending.md``): the entry
point names a :class:`TrajectoryFamily` subclass whose ``kind`` is the entry point's name.
"""

from __future__ import annotations

from typing import Any

from ..plugins import GROUPS, Registry
from .base import TrajectoryFamily
from .ellipse import EllipseFamily
from .fourier import FourierFamily
from .lissajous import LissajousFamily
from .spline import SplineFamily


def _adopt(name: str, cls: Any) -> None:
    """Register a family class found by its entry point ``name``."""
    if not (isinstance(cls, type) and issubclass(cls, TrajectoryFamily)):
        raise TypeError(f"expected a subclass of persistmon.trajectories.TrajectoryFamily, "
                        f"got {cls!r}")
    if cls.kind != name:
        raise ValueError(f"its kind is {cls.kind!r}, not the entry point's name {name!r}")
    FAMILIES[name] = cls


#: name -> family class: the built-ins, and the families of the ``persistmon.families``
#: entry points (looked up when a name is not known yet)
FAMILIES: Registry[type[TrajectoryFamily]] = Registry(GROUPS["families"], "trajectory family",
                                                      adopt=_adopt)
for _cls in (FourierFamily, EllipseFamily, LissajousFamily, SplineFamily):
    FAMILIES[_cls.kind] = _cls


def make_family(kind: str, options: dict | None = None) -> TrajectoryFamily:
    """The family registered as ``kind``, built from scenario options."""
    try:
        cls = FAMILIES[kind]
    except KeyError:
        raise ValueError(
            f"unknown trajectory {kind!r}; choose one of: {', '.join(FAMILIES)}"
        ) from None
    return cls.from_options(options or {})


__all__ = ["FAMILIES", "EllipseFamily", "FourierFamily", "LissajousFamily", "SplineFamily",
           "TrajectoryFamily", "make_family"]
