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

Fits and transforms
-------------------
The tour-shaped starts and re-planning ask a family for a curve that follows a closed
polyline (:meth:`fit_polyline`), for the parameters of its curve moved and scaled
(:meth:`transformed`, :meth:`keep_inside`), begun further along (:meth:`shifted`), or
translated to begin at a given point (:meth:`pinned`). Each has a generic version built on
:meth:`curve` and :meth:`jacobian` alone (least squares), so a family that gives only the
required methods works with every method and command; the package's families override them
with their exact or closed-form versions.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray

from ..tours import closed_cumulative, closed_polyline_resample
from ..workspace import Workspace

Array = NDArray[np.float64]

#: the curve keeps this fraction of the mission's larger side from its edges
MARGIN = 1e-3
#: samples of the closed polyline for the least-squares fits
FIT_SAMPLES = 256
#: fits with ``hit_targets``: weight of the vertices (targets) against the whole polyline's
VERTEX_WEIGHT = 10.0
#: generic fits (:meth:`TrajectoryFamily.fit_polyline`): seeded default starts tried
FIT_TRIALS = 4
#: generic shifts (:meth:`TrajectoryFamily.shifted`): at most this fraction of a period per
#: least-squares step (each step warm-started from the last, so phases are followed)
SHIFT_STEP = 1.0 / 16.0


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

    # -- fits and transforms (tour starts, keeping inside, re-planning) ----------------------
    #: whether the curves can only be scaled alike in x and y (e.g. a rotated ellipse):
    #: :meth:`keep_inside` then shrinks both axes by the smaller factor
    uniform_scale: bool = False

    def fit_polyline(self, waypoints: Array, width: float, height: float, offset: float = 0.0,
                     *, hit_targets: bool = False, obstacles: Array | None = None,
                     clearance: float = 0.0) -> Array:
        """Internal ``z`` of a curve that follows the closed polyline ``waypoints`` ``(V, 2)``
        (in flight order), begins (``rho = 0``) at fraction ``offset`` of its arc length, and
        is kept inside ``[0, width] x [0, height]`` (:meth:`keep_inside`; not yet clipped to
        :meth:`bounds`). ``hit_targets``: favour passing through the vertices; ``obstacles``
        ``(O, 3)`` discs the polyline goes around with ``clearance``.

        Generic version: least squares of ``c(u T)`` (``T`` the period, else 1) against the
        polyline at arc-length fraction ``u`` (and, with ``hit_targets``, its vertices,
        weighing :data:`VERTEX_WEIGHT` in all), from :data:`FIT_TRIALS` seeded
        :meth:`default` starts; obstacles are left to the optimizer.
        """
        del obstacles, clearance
        verts = np.asarray(waypoints, dtype=float).reshape(-1, 2)
        count = max(FIT_SAMPLES, 2 * self.size)
        u = np.arange(count) / count
        pts = closed_polyline_resample(verts, count, offset)
        weight = np.full(count, 1.0 / count)
        cum = closed_cumulative(verts)
        if hit_targets and len(verts) > 1 and cum[-1] > 0.0:
            u = np.concatenate([u, (cum[:-1] / cum[-1] - offset) % 1.0])
            pts = np.concatenate([pts, verts])
            weight = np.concatenate([weight, np.full(len(verts), VERTEX_WEIGHT / len(verts))])
        rho = u * (self.period or 1.0)
        rng = np.random.default_rng(0)
        best, best_cost = None, np.inf
        for _ in range(FIT_TRIALS):
            z, cost = self._fit_points(self.default(width, height, rng), rho, pts, weight)
            if best is None or cost < best_cost:
                best, best_cost = z, cost
        assert best is not None
        return self.keep_inside(best, width, height)

    def hit_targets_changes_fit(self, waypoints: Array) -> bool:
        """Whether ``hit_targets`` changes :meth:`fit_polyline`'s fit to ``waypoints`` (the
        starts try it only where it does)."""
        return len(np.asarray(waypoints).reshape(-1, 2)) > 1

    def vertex_capacity(self) -> int | None:
        """How many tour vertices :meth:`fit_polyline` can pass through (a spline's control
        points: the tour starts split the targets into groups no larger where they can), or
        ``None`` for no such limit."""
        return None

    def transformed(self, z: Array, scale: Array, centre: Array, shift: Array) -> Array:
        """Parameters of the curve ``centre + scale * (c - centre) + shift`` (``scale`` per
        axis) for the curve ``c`` of ``z``.

        Generic version: least squares of the curve against the transformed one, from ``z``
        (exact where the family can express the transform, the nearest curve otherwise)."""
        scale = np.asarray(scale, dtype=float)
        if self.uniform_scale:
            scale = np.full(2, scale.min())
        rho = self._samples()
        target = centre + scale * (self.curve(z, rho, 0) - centre) + shift
        return self._fit_points(np.array(z, dtype=float), rho, target)[0]

    def keep_inside(self, z: Array, width: float, height: float) -> Array:
        """The curve kept in the mission less a margin (:data:`MARGIN` of its larger side):
        what sticks out is handled by shrinking the curve's deviations from its centroid (per
        axis, or alike if :attr:`uniform_scale`) until it fits, then shifting it in
        (:meth:`transformed`), at most four rounds."""
        margin = MARGIN * max(width, height)
        lo = np.array([margin, margin])
        hi = np.array([width - margin, height - margin])
        rho = np.linspace(0.0, 1.0, 4097)
        for _ in range(4):
            c = self.curve(z, rho, 0)
            cmin, cmax = c.min(axis=0), c.max(axis=0)
            if np.all(cmin >= lo - 1e-12) and np.all(cmax <= hi + 1e-12):
                break
            scale = np.minimum(1.0, (hi - lo) / np.maximum(cmax - cmin, 1e-300))
            scale = np.where(scale < 1.0, scale * (1.0 - 1e-9), 1.0)
            if self.uniform_scale:
                scale = np.full(2, scale.min())
            centroid = c.mean(axis=0)
            new_min = centroid + scale * (cmin - centroid)
            new_max = centroid + scale * (cmax - centroid)
            shift = np.maximum(lo - new_min, 0.0) - np.maximum(new_max - hi, 0.0)
            z = self.transformed(z, scale, centroid, shift)
        return z

    def shifted(self, z: Array, rho0: float) -> Array:
        """Parameters ``z'`` with ``c(rho; z') = c(rho + rho0; z)``: the curve from where an
        agent is now, a warm start for re-planning.

        Generic version: least squares against the curve begun further along, in steps of
        at most :data:`SHIFT_STEP` of a period (``rho0`` taken modulo the period), each from
        the last step's parameters, so that phase-like parameters are followed."""
        z = np.array(z, dtype=float)
        period = self.period
        if period is not None:
            rho0 = float(rho0) % period
        unit = period or 1.0
        steps = min(int(np.ceil(abs(rho0) / (SHIFT_STEP * unit))), 256)
        rho = self._samples()
        out = z
        for k in range(1, steps + 1):
            out = self._fit_points(out, rho, self.curve(z, rho + rho0 * k / steps, 0))[0]
        return out

    def pinned(self, anchor) -> TrajectoryFamily:
        """The family whose curve is this one's translated to begin (``rho = 0``) at
        ``anchor`` (an agent's known start): a
        :class:`~persistmon.trajectories.pinned.PinnedStart`."""
        from .pinned import PinnedStart

        return PinnedStart(self, anchor)

    def _samples(self) -> Array:
        """Curve parameters the generic transforms compare curves at: a period (or a unit)."""
        count = max(128, 2 * self.size)
        return np.arange(count) / count * (self.period or 1.0)

    def _fit_points(self, z0: Array, rho: Array, points: Array,
                    weight: Array | None = None) -> tuple[Array, float]:
        """``(z, cost)``: least squares ``sum_i w_i ||c(rho_i; z) - p_i||^2`` from ``z0`` (scipy's
        trust-region reflective method on :meth:`jacobian`); never worse than ``z0``."""
        from scipy.optimize import least_squares

        rho = np.asarray(rho, dtype=float)
        points = np.asarray(points, dtype=float)
        root = np.ones(len(rho)) if weight is None else np.sqrt(np.asarray(weight, dtype=float))

        def residual(z):
            return ((self.curve(z, rho, 0) - points) * root[:, None]).ravel()

        def jac(z):
            return (self.jacobian(z, rho, 0) * root[:, None, None]).reshape(-1, self.size)

        z0 = np.array(z0, dtype=float)
        cost0 = 0.5 * float(np.sum(residual(z0) ** 2))
        sol = least_squares(residual, z0, jac=jac, method="trf", xtol=1e-12, ftol=1e-12,
                            gtol=1e-12, max_nfev=200)
        if np.all(np.isfinite(sol.x)) and np.isfinite(sol.cost) and sol.cost <= cost0:
            return np.array(sol.x, dtype=float), float(sol.cost)
        return z0, cost0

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


def require_int(options: Mapping[str, Any], key: str, default: int, minimum: int) -> int:
    """The integer option ``key`` (``default`` if absent), at least ``minimum``; ValueError
    naming it otherwise. For a family's :meth:`TrajectoryFamily.from_options`."""
    value = options.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise ValueError(f"{key} must be an integer >= {minimum} (got {value!r})")
    return int(value)


def check_known(options: Mapping[str, Any], allowed: tuple[str, ...], kind: str) -> None:
    """ValueError naming the first option not in ``allowed`` (a family ``kind``'s options)."""
    for key in options:
        if key not in allowed:
            hint = f"; options are: {', '.join(allowed)}" if allowed else ""
            raise ValueError(f"{key} is not an option of the {kind!r} trajectory{hint}")
