"""Trajectory families, registered by name (the ``trajectory`` value of a scenario agent).

A family defined elsewhere joins with :func:`register_family`; one that implements only the
required methods of :class:`TrajectoryFamily` (``curve``, ``jacobian``, ``bounds``,
``default``) works with every method and command (the fits and shifts fall back to least
squares on its curve)."""

from __future__ import annotations

from .base import TrajectoryFamily
from .ellipse import EllipseFamily
from .fourier import FourierFamily
from .lissajous import LissajousFamily
from .spline import SplineFamily

#: name -> family class (:func:`register_family` adds one)
FAMILIES: dict[str, type[TrajectoryFamily]] = {
    cls.kind: cls for cls in (FourierFamily, EllipseFamily, LissajousFamily, SplineFamily)
}


def register_family(name: str, cls: type[TrajectoryFamily]) -> type[TrajectoryFamily]:
    """Register ``cls`` as the trajectory family ``name`` (a scenario agent's
    ``trajectory = name``); sets ``cls.kind`` to ``name`` if it has none. Returns ``cls``.

    Raises ``ValueError`` if ``name`` is taken by another class, ``TypeError`` if ``cls`` is
    not a :class:`TrajectoryFamily` subclass with the required methods.

    The registry is per process: forked workers (``workers > 1`` on Linux) inherit it, but
    workers started fresh (the forkserver used once JAX is loaded, spawn on macOS and
    Windows) know only the package's families; use ``workers=1`` there."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"a family name must be a non-empty string (got {name!r})")
    if not (isinstance(cls, type) and issubclass(cls, TrajectoryFamily)):
        raise TypeError(f"{cls!r} is not a TrajectoryFamily subclass")
    missing = sorted(getattr(cls, "__abstractmethods__", ()))
    if missing:
        raise TypeError(f"{cls.__name__} does not implement {', '.join(missing)}")
    if FAMILIES.get(name, cls) is not cls:
        raise ValueError(f"trajectory family {name!r} is already registered "
                         f"({FAMILIES[name].__name__})")
    if not cls.kind:
        cls.kind = name
    elif cls.kind != name:
        raise ValueError(f"{cls.__name__}.kind is {cls.kind!r}, not {name!r}")
    FAMILIES[name] = cls
    return cls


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
           "TrajectoryFamily", "make_family", "register_family"]
