"""The trajectory-family protocol.

A family is a closed-form curve ``c(rho; z)`` in the plane with a parameter vector ``z``.
It gives one thing, the curve's derivatives in ``rho`` and in ``z`` (:meth:`curve`,
:meth:`jacobian`); motion, costs, plots and optimizers are built on that alone, in the
spirit of python-control's ``BasisFamily.eval_deriv``.

Two coordinate systems
----------------------
``z`` are the *internal* coordinates the optimizers work in (smooth, no singularity, e.g.
the sine/cosine form of a Fourier series). ``x`` are the *public* coordinates the scenario
files, the Python API and the results speak (e.g. the thesis' amplitude and phase). A family
maps between them with :meth:`to_internal`, :meth:`to_public` and
:meth:`internal_jacobian` (``dz/dx``). For most families both are the same.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..workspace import Workspace

Array = NDArray[np.float64]


class TrajectoryFamily(ABC):
    """A parameterized closed curve ``c(rho; z)``, ``rho`` the curve parameter.

    Subclasses set :attr:`kind`, :attr:`names`, :attr:`panels_per_unit`, :attr:`period`
    and implement :meth:`curve`, :meth:`jacobian`, :meth:`bounds` and :meth:`default`.
    """

    #: registry name, the ``trajectory`` value in a scenario file
    kind: ClassVar[str] = ""
    #: internal parameter names, the order of ``z``
    names: tuple[str, ...] = ()
    #: public parameter names, the order of ``x`` (default: the internal ones)
    public_names: tuple[str, ...] = ()
    #: quadrature panels per unit of ``rho`` for the arc length (static: it must not depend
    #: on ``z``, or J would jump where the panel count changes)
    panels_per_unit: int = 32
    #: period of the curve in ``rho`` if it is periodic for every ``z`` (else ``None``)
    period: float | None = 1.0

    @property
    def size(self) -> int:
        """Number of parameters."""
        return len(self.names)

    # -- construction -------------------------------------------------------------------
    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> TrajectoryFamily:
        """Build the family from a scenario agent's options (``order``, ...).

        Raises ``ValueError`` whose message starts with the option's name, e.g.
        ``"order must be an integer >= 1 (got 0)"``; unknown options are errors.
        """
        if options:
            key = next(iter(options))
            raise ValueError(f"{key} is not an option of the {cls.kind!r} trajectory")
        return cls()

    @classmethod
    def option_names(cls) -> tuple[str, ...]:
        """Names of the scenario options this family accepts."""
        return ()

    # -- the curve ----------------------------------------------------------------------
    @abstractmethod
    def curve(self, z: Array, rho: Array, d: int = 0) -> Array:
        """The ``d``-th derivative in ``rho`` (``d`` in 0, 1, 2), shape ``(len(rho), 2)``."""

    def curve_and_tangent(self, z: Array, rho: Array,
                          work: Workspace | None = None) -> tuple[Array, Array, Array | None]:
        """``(c(rho), c'(rho), aux)``, ``c`` and ``c'`` of shape ``(len(rho), 2)``: what motion
        needs at every step. ``aux`` is ``None`` or a 2-D float array with a row per point,
        which :meth:`vjp` at (a subset of) the same points may reuse. The default
        calls :meth:`curve` twice; families override it where one pass is cheaper.

        ``work``, if given, is a :class:`~persistmon.workspace.Workspace` the family may take
        the arrays it returns from (they need live only until it is used again); overrides
        must accept it, and may ignore it."""
        return self.curve(z, rho, 0), self.curve(z, rho, 1), None

    def tangent_on_panels(self, z: Array, first: int, count: int, h: float,
                          nodes: Array,
                          work: Workspace | None = None) -> tuple[Array, Array | None]:
        """``(c'(rho), aux)`` at ``rho = (j + nodes[i]) h`` for panels ``j = first ..
        first + count - 1``: ``c'`` of shape ``(count, len(nodes), 2)``, ``aux`` as in
        :meth:`curve_and_tangent`, a row per node (panel by panel); ``work`` as there."""
        rho = (np.arange(first, first + count)[:, None] + np.asarray(nodes)[None, :]) * h
        return self.curve(z, rho.ravel(), 1).reshape(count, len(nodes), 2), None

    @abstractmethod
    def jacobian(self, z: Array, rho: Array, d: int = 0) -> Array:
        """``d/dz`` of the ``d``-th ``rho``-derivative (``d`` in 0, 1), shape
        ``(len(rho), 2, P)``."""

    def vjp(self, z: Array, rho: Array, cotangent: Array, d: int = 0,
            aux: Array | None = None) -> Array:
        """``sum_k cotangent[k] . d c^(d)(rho_k) / dz``, shape ``(P,)``.

        The default contracts :meth:`jacobian` in chunks; families override it where a
        direct formula is cheaper (it is the inner product of the gradient). ``aux``, if
        given, is what :meth:`curve_and_tangent` or :meth:`tangent_on_panels` returned for
        these points (their rows).
        """
        rho = np.asarray(rho, dtype=float).ravel()
        cot = np.asarray(cotangent, dtype=float).reshape(-1, 2)
        out = np.zeros(self.size)
        for s in range(0, rho.size, 16384):
            sl = slice(s, s + 16384)
            out += np.einsum("na,nap->p", cot[sl], self.jacobian(z, rho[sl], d))
        return out

    # -- bounds and starts --------------------------------------------------------------
    @abstractmethod
    def bounds(self, width: float, height: float) -> tuple[Array, Array]:
        """Box bounds on the internal parameters ``z`` for a ``width x height`` mission."""

    @abstractmethod
    def default(self, width: float, height: float, rng: np.random.Generator) -> Array:
        """A seeded random start (internal ``z``) whose curve stays inside the mission."""

    # -- public <-> internal ------------------------------------------------------------
    def to_internal(self, x: Array) -> Array:
        """Public parameters ``x`` to internal ``z``."""
        return np.array(x, dtype=float)

    def to_public(self, z: Array) -> Array:
        """Internal parameters ``z`` to public ``x``."""
        return np.array(z, dtype=float)

    def internal_jacobian(self, x: Array) -> Array:
        """``dz/dx`` at public ``x``, shape ``(P, P)``."""
        return np.eye(self.size)

    def get_public_names(self) -> tuple[str, ...]:
        return self.public_names or self.names

    def __repr__(self) -> str:  # pragma: no cover - cosmetic
        return f"{type(self).__name__}({self.size} parameters)"


def _require_int(options: Mapping[str, Any], key: str, default: int, minimum: int) -> int:
    value = options.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{key} must be an integer >= {minimum} (got {value!r})")
    return int(value)


def _check_known(options: Mapping[str, Any], allowed: tuple[str, ...], kind: str) -> None:
    for key in options:
        if key not in allowed:
            hint = f"; options are: {', '.join(allowed)}" if allowed else ""
            raise ValueError(f"{key} is not an option of the {kind!r} trajectory{hint}")
