"""Trajectory families, registered by name (the ``trajectory`` value of a scenario agent).

:data:`FAMILIES` holds the built-ins and finds any other family by its entry point in the
group ``persistmon.families`` (:mod:`persistmon.plugins`; ``docs/extending.md``): the entry
point names a :class:`TrajectoryFamily` subclass whose ``kind`` is the entry point's name.
In one process a family also joins with :func:`register_family` (a worker process that was
not forked from it does not see it: declare the entry point). A family that implements only
the required methods of :class:`TrajectoryFamily` (``curve``, ``jacobian``, ``bounds``,
``default``) works with every method and command (the fits and shifts fall back to least
squares on its curve).
"""

from __future__ import annotations

from typing import Any

from ..plugins import GROUPS, Registry
from .base import TrajectoryFamily
from .ellipse import EllipseFamily
from .fourier import FourierFamily
from .lissajous import LissajousFamily
from .spline import SplineFamily


def _check_family(cls: Any) -> None:
    """A ``TypeError`` unless ``cls`` is a :class:`TrajectoryFamily` subclass with every
    required method."""
    if not (isinstance(cls, type) and issubclass(cls, TrajectoryFamily)):
        raise TypeError(f"expected a subclass of persistmon.trajectories.TrajectoryFamily, "
                        f"got {cls!r}")
    missing = sorted(getattr(cls, "__abstractmethods__", ()))
    if missing:
        raise TypeError(f"{cls.__name__} does not implement {', '.join(missing)}")


def _adopt(name: str, cls: Any) -> None:
    """Register a family class found by its entry point ``name``."""
    _check_family(cls)
    if cls.kind != name:
        raise ValueError(f"its kind is {cls.kind!r}, not the entry point's name {name!r}")
    FAMILIES[name] = cls


#: name -> family class: the built-ins, the families of the ``persistmon.families`` entry
#: points (looked up when a name is not known yet) and those given to :func:`register_family`
FAMILIES: Registry[type[TrajectoryFamily]] = Registry(GROUPS["families"], "trajectory family",
                                                      adopt=_adopt)
for _cls in (FourierFamily, EllipseFamily, LissajousFamily, SplineFamily):
    FAMILIES[_cls.kind] = _cls


def register_family(name: str, cls: type[TrajectoryFamily]) -> type[TrajectoryFamily]:
    """Register ``cls`` as the trajectory family ``name`` (a scenario agent's
    ``trajectory = name``); sets ``cls.kind`` to ``name`` if it has none. Returns ``cls``.

    Raises ``ValueError`` if ``name`` is taken by another class, ``TypeError`` if ``cls`` is
    not a :class:`TrajectoryFamily` subclass with the required methods.

    This registers in this process only: forked workers (``workers > 1`` on Linux) inherit
    it, but workers started fresh (the forkserver used once JAX is loaded, spawn on macOS and
    Windows, a Dask worker) do not. Declare the class as an entry point of the group
    ``persistmon.families`` instead, and every process finds it (``docs/extending.md``)."""
    if not isinstance(name, str) or not name:
        raise ValueError(f"a family name must be a non-empty string (got {name!r})")
    _check_family(cls)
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
