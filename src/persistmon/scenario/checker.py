"""How a scenario field's error is worded: :class:`Checker` builds the one-line message
``<file>: <field path> <problem> (got <value>)`` and reads numbers, tables and flags.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping
from typing import Any, NoReturn

from ..errors import ScenarioError
from ..frame import IDENTITY, Frame

#: the largest mission side: squared distances and curve speeds (a Fourier harmonic's
#: 2 pi G fx a, squared) stay far inside the floating-point range
MAX_LENGTH = 1e100
#: the smallest mission side, sensing or obstacle radius (its square stays a normal float)
MIN_LENGTH = 1e-100


_REQUIRED = object()
_NO_VALUE = object()


def raise_error(message: str) -> NoReturn:
    """Raise a :class:`ScenarioError` whose message is one line."""
    raise ScenarioError(" ".join(message.splitlines())) from None


def show(value: Any) -> str:
    try:
        text = _digits(value) if isinstance(value, int) else repr(value)
    except ValueError:  # holds an integer too long to convert to text
        text = "a value too long to show"
    return text if len(text) <= 80 else text[:77] + "..."


def _digits(value: int) -> str:
    """An integer as text, or about how many digits it has if that would be long."""
    if abs(value) < 10**40:
        return repr(value)
    return f"an integer of about {int(abs(value).bit_length() * math.log10(2)) + 1} digits"


class Checker:
    """Builds one-line messages ``<where>: <field path> <problem> (got <value>)``."""

    def __init__(self, where: str):
        self.where = where
        #: the scenario's frame and its pyproj CRS (None: not geographic), set by
        #: :func:`read_mission` before any coordinate is read (:func:`local_point`)
        self.frame: Frame = IDENTITY
        self.crs: Any = None

    def fail(self, path: str, problem: str, value: Any = _NO_VALUE) -> NoReturn:
        got = "" if value is _NO_VALUE else f" (got {show(value)})"
        raise_error(f"{self.where}: {path} {problem}{got}")

    def table(self, value: Any, path: str) -> Mapping[str, Any]:
        if not isinstance(value, Mapping):
            self.fail(path, "must be a table", value)
        return value

    def tables(self, value: Any, path: str) -> list[Mapping[str, Any]]:
        if not isinstance(value, list | tuple):
            self.fail(path, f"must be an array of tables ([[{path}]])", value)
        return [self.table(item, f"{path}[{i}]") for i, item in enumerate(value)]

    def known(self, table: Mapping[str, Any], path: str, known: tuple[str, ...]) -> None:
        for key in table:
            if key not in known:
                self.fail(join(path, str(key)),
                          f"is not a known field (known: {', '.join(known)})")

    def number(self, table: Mapping[str, Any], path: str, key: str,
               default: Any = _REQUIRED) -> float:
        full = join(path, key)
        if key not in table:
            if default is _REQUIRED:
                self.fail(full, "is required")
            return float(default)
        return self.as_number(table[key], full)

    def as_number(self, value: Any, path: str) -> float:
        if isinstance(value, bool) or not isinstance(value, numbers.Real):
            self.fail(path, "must be a number", value)
        try:
            number = float(value)
        except OverflowError:  # an integer beyond the float range
            self.fail(path, "is too large (beyond the range of floating-point numbers)",
                      Raw(_digits(value)))
        if not math.isfinite(number):
            self.fail(path, "must be finite", value)
        return number

    def positive(self, value: float, path: str) -> float:
        if not value > 0:
            self.fail(path, "must be > 0", value)
        return value

    def length(self, value: float, path: str) -> float:
        """A length the simulation squares: within ``[MIN_LENGTH, MAX_LENGTH]``."""
        if not MIN_LENGTH <= value <= MAX_LENGTH:
            self.fail(path, f"must be in [{MIN_LENGTH:g}, {MAX_LENGTH:g}] (lengths are squared "
                      "in the simulation: beyond, they overflow or vanish)", value)
        return value

    def non_negative(self, value: float, path: str) -> float:
        if not value >= 0:
            self.fail(path, "must be >= 0", value)
        return value

    def inside(self, value: float, path: str, upper: float) -> float:
        if not 0.0 <= value <= upper:
            self.fail(path, f"must be in [0, {upper!r}] (inside the mission)", value)
        return value

    def boolean(self, table: Mapping[str, Any], path: str, key: str, default: bool) -> bool:
        value = table.get(key, default)
        if not isinstance(value, bool):
            self.fail(join(path, key), "must be true or false", value)
        return value

    def string(self, table: Mapping[str, Any], key: str, default: str) -> str:
        value = table.get(key, default)
        if not isinstance(value, str):
            self.fail(key, "must be a string", value)
        return value


def join(path: str, key: str) -> str:
    return f"{path}.{key}" if path else key


class Raw(str):
    """A value shown in a message as is, not as its ``repr``."""

    def __repr__(self) -> str:
        return str(self)


def pair(check: Checker, table: Mapping[str, Any], path: str,
         key: str) -> tuple[float, float]:
    full = f"{path}.{key}"
    if key not in table:
        check.fail(full, "is required")
    value = table[key]
    if not isinstance(value, list | tuple) or len(value) != 2:
        check.fail(full, "must be two numbers [x, y]", value)
    a, b = (check.as_number(v, full) for v in value)
    return a, b
