"""Trajectory families, registered by name (the ``trajectory`` value of a scenario agent)."""

from __future__ import annotations

from .base import TrajectoryFamily
from .ellipse import EllipseFamily
from .fourier import FourierFamily
from .lissajous import LissajousFamily
from .spline import SplineFamily

#: name -> family class; add a family by adding it here
FAMILIES: dict[str, type[TrajectoryFamily]] = {
    cls.kind: cls for cls in (FourierFamily, EllipseFamily, LissajousFamily, SplineFamily)
}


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
