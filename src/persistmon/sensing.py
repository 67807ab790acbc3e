"""Detection models: the probability that one agent detects a target at distance ``D``
(docs/model.md#detection, docs/model.md#joint-detection).

The thesis' model (eq. 3.46) is :data:`LINEAR`, ``p(D) = max(0, 1 - D / r)``. Agents detect
independently, so the joint probability is ``P = 1 - prod_n (1 - p_n)`` (the errata to
eq. 3.8). Every part of persistmon that reasons about detection asks a
:class:`SensingModel`: the uncertainty kernels and their culling, the reverse pass, the
grid planner, the tour starts' patrol cost, the JAX cross-check, online detection and the
plots' footprints.

How a model is written
----------------------
A model's formula is ONE Python function ``formula(D, *c) -> (1 - p, dp/dD)`` for ``D``
inside its support (``D < support``, the sensing radius ``r`` unless the model is unbounded;
beyond it ``p = 0``), with ``c`` the model's constants for one agent
(:meth:`SensingModel.constants`: ``r`` first, then what the model precomputes, e.g.
``1 / r``). It uses only arithmetic and ``np.`` functions, so the same lines serve three
ways:

* compiled by numba (scalars) inside the kernels, through :func:`miss_slope`, which
  dispatches on the model's integer :attr:`SensingModel.kind` (:func:`sensor` reads an
  agent's kind and constants as scalars, once per agent outside a loop over targets);
* numpy (arrays, broadcast): :meth:`SensingModel.detection`, :meth:`~SensingModel.slope`,
  :meth:`~SensingModel.miss`;
* jax.numpy (the function rebound to ``np = jax.numpy``): :meth:`SensingModel.jax_miss`,
  what the JAX cross-check differentiates.

The kernels take a team's models as per-agent arrays (:func:`pack`): ``kind`` ``(N,)``,
``constants`` ``(N, C)`` and the squared support ``reach2`` ``(N,)`` (``inf``: unbounded;
the grid culling then stands aside). Mixed teams are a matter of different rows; the
kernels are compiled once for all built-in models and cached on disk (a kernel that took
the formula as a function argument is compiled per function and never loads from numba's
cache: its type is the function object), and for a team of one model the dispatch is a
branch the CPU predicts. The returned ``1 - p`` is the factor of the miss product (for
:data:`LINEAR` exactly ``D / r``, as the thesis writes it); the gradient uses ``dp/dD`` and
the product of the other agents' factors, never an identity of one model.

The built-ins (docs/model.md#detection-models): :data:`LINEAR`, :data:`QUADRATIC`,
:class:`Gaussian` (``sigma``, ``peak``) and :class:`Camera` (``half_angle`` in degrees,
``range_model`` one of the others with its parameters), made by name with
:func:`make_model`, which checks the parameters (a ValueError whose message begins with the
parameter's name). A camera depends on the agent's heading ``h`` (the unit tangent of its
curve) through ``cos(beta) = h . (w - s) / D``: its formula takes the range model's
``(1 - p, dp/dD)`` and ``cos(beta)``, and the kernels, given every agent's heading (else the
heading code is compiled away), go through :func:`miss_gradient`, which gives ``dp/ds`` and
``dp/dh`` (docs/model.md#camera-gradient); motion pulls ``dJ/dh`` back through the curve
(docs/model.md#heading-gradient). Consumers without a curve (a tour, a grid plan, a flown
record) use the path's direction of travel, :func:`travel_headings`. The numpy API every
consumer calls is :meth:`SensingModel.probability` ``(offset, heading, radius)`` (and
:meth:`~SensingModel.probability_gradient`), with :attr:`SensingModel.uses_heading`.

A new built-in model is a formula, a constants method, a new :attr:`~SensingModel.kind`, a
branch in :func:`_range_miss_slope` (or :func:`miss_gradient`), :data:`N_CONSTANTS` and
:func:`sensor` widened if it needs more constants, an entry in :data:`MODELS` and its
:attr:`~SensingModel.parameters` (checked in :meth:`~SensingModel.checked`). A model
defined outside the package cannot add a branch to the cached kernels: it would need
kernels compiled for it (uncached). It can reuse a
compiled formula (one of :data:`COMPILED_KINDS`) with constants and a support of its own,
and joins :data:`MODELS` as an entry point of the group ``persistmon.sensing``
(``docs/extending.md``); a scenario agent picks a model by name, ``sensing_model = "NAME"``.

numba caches a kernel under its own file's stamp only, so a kernel in another file that
inlines :func:`miss_slope` would keep an old formula after this file changed:
:func:`cache_with_models` salts those kernels' cache stamps with this file's digest.
"""

from __future__ import annotations

import hashlib
import types
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from .plugins import GROUPS, Registry

#: constants per agent in the kernels' ``constants`` array (the widest model's: a camera's
#: four of its range model, ``cos alpha``, ``1 / (1 - cos alpha)`` and the range model's kind)
N_CONSTANTS = 7
#: the slots of a camera's own constants (its range model's fill the slots before)
_CAMERA_COS, _CAMERA_INV, _CAMERA_RANGE = 4, 5, 6


# -- the formulas: each written once, for numba, numpy and jax.numpy ----------------------------
def linear_formula(D, r, rinv):
    """``1 - p`` and ``dp/dD`` of ``p(D) = 1 - D / r`` (eq. 3.46) inside ``D < r``, with
    the constants ``(r, 1 / r)``."""
    return D * rinv, -rinv


def quadratic_formula(D, r, rinv):
    """``1 - p`` and ``dp/dD`` of ``p(D) = 1 - (D / r)^2`` inside ``D < r``, with the
    constants ``(r, 1 / r)``."""
    u = D * rinv
    return u * u, -2.0 * u * rinv


def gaussian_formula(D, r, r2, a, c):
    """``1 - p`` and ``dp/dD`` of
    ``p(D) = peak (exp(-D^2 / (2 sigma^2)) - e_r) / (1 - e_r)``, ``e_r = exp(-r^2 / (2 sigma^2))``,
    inside ``D < r`` (docs/model.md#gaussian-detection), with the constants
    ``(r, r^2, a = 1 / (2 sigma^2), c = peak / (1 - e_r))``. Written as
    ``p = c exp(-a D^2) (1 - exp(-a (r^2 - D^2)))`` (with ``expm1``): no difference of nearly
    equal numbers where ``sigma >> r``, no overflow where ``sigma << r``."""
    g = np.exp(-a * (D * D))
    return 1.0 - c * g * -np.expm1(-a * (r2 - D * D)), -2.0 * a * c * g * D


def camera_formula(miss_range, slope_range, cos_beta, cos_alpha, inv):
    """``1 - p``, ``dp/dD`` and ``dp/dcos(beta)`` of the forward camera
    ``p = p_range(D) (cos(beta) - cos(alpha)) / (1 - cos(alpha))`` inside its sector
    (``cos(beta) > cos(alpha)``, ``D < r``; docs/model.md#camera-detection), from its range
    model's ``(1 - p_range, dp_range/dD)`` at ``D`` and the constants
    ``(cos(alpha), 1 / (1 - cos(alpha)))``. Smooth in ``cos(beta)`` (no ``arccos``): a target
    straight ahead (``cos(beta) = 1``) is no special case."""
    ang = (cos_beta - cos_alpha) * inv
    p_range = 1.0 - miss_range
    return 1.0 - p_range * ang, slope_range * ang, p_range * inv


_linear = njit(cache=True, nogil=True, inline="always")(linear_formula)
_quadratic = njit(cache=True, nogil=True, inline="always")(quadratic_formula)
_gaussian = njit(cache=True, nogil=True, inline="always")(gaussian_formula)
_camera = njit(cache=True, nogil=True, inline="always")(camera_formula)

#: the kernels' model ids
LINEAR_KIND = 0
QUADRATIC_KIND = 1
GAUSSIAN_KIND = 2
CAMERA_KIND = 3


@njit(cache=True, nogil=True, inline="always")
def sensor(kind, const, n):
    """Agent ``n``'s model as scalars, ``(kind[n], const[n] as a tuple)``: read once per agent
    outside a kernel's loop over targets, it stays in registers (read from the arrays inside
    the loop, it is reloaded after every store, and a row view would cost a reference
    count); compiled, inlined."""
    return kind[n], (const[n, 0], const[n, 1], const[n, 2], const[n, 3], const[n, 4],
                     const[n, 5], const[n, 6])


@njit(cache=True, nogil=True, inline="always")
def _range_miss_slope(kind, c, D):
    """``(1 - p, dp/dD)`` of the distance-only model ``kind`` with constants ``c``."""
    if kind == LINEAR_KIND:
        return _linear(D, c[0], c[1])
    if kind == QUADRATIC_KIND:
        return _quadratic(D, c[0], c[1])
    if kind == GAUSSIAN_KIND:
        return _gaussian(D, c[0], c[1], c[2], c[3])
    return 1.0, 0.0  # no such model (or one that needs a heading): it never detects


#: the kinds of the kernels' fast path (:func:`miss_slope`): closed forms without a call to
#: libm, so that the hot loop stays free of calls (one branch with ``exp`` in it, even
#: never taken, cost the linear model's J 6%); the others (:data:`GAUSSIAN_KIND`,
#: :data:`CAMERA_KIND`) take the kernels' general path, :func:`miss_gradient`
FAST_KINDS = (LINEAR_KIND, QUADRATIC_KIND)


@njit(cache=True, nogil=True, inline="always")
def miss_slope(model, D):
    """``(1 - p, dp/dD)`` of one agent's ``model`` (:func:`sensor`) of the fast path
    (:data:`FAST_KINDS`) at distance ``D`` inside its support; compiled, inlined into the
    kernels. Any other model goes through :func:`miss_gradient` (the kernels' general
    path, :func:`general`); here it never detects."""
    kind, c = model
    if kind == LINEAR_KIND:
        return _linear(D, c[0], c[1])
    if kind == QUADRATIC_KIND:
        return _quadratic(D, c[0], c[1])
    return 1.0, 0.0


@njit(cache=True, nogil=True, inline="always")
def miss_gradient(model, dx, dy, d, hx, hy):
    """One agent's ``model`` at the offset ``(dx, dy) = s - w`` (agent minus target, inside
    the support, ``d = |s - w|``) with unit heading ``(hx, hy)``:
    ``(seen, 1 - p, dp/ds, dp/dh)``, ``dp/ds`` and ``dp/dh`` as ``(x, y)`` pairs. ``seen``
    is False (and p = 0) outside a camera's sector; ``h`` is a free vector here (the pullback
    projects ``dp/dh`` onto the unit circle's tangent). For a camera
    (docs/model.md#camera-gradient), with ``u = (w - s) / d`` and ``cos(beta) = h . u``:
    ``dp/ds = dp/dD (s - w) / d - dp/dcos(beta) (h - cos(beta) u) / d`` and
    ``dp/dh = dp/dcos(beta) u``. At ``d = 0`` the gradient is 0 (as the distance-only
    records) and a camera counts the target as straight ahead."""
    kind, c = model
    if kind == CAMERA_KIND:
        f_r, s_r = _range_miss_slope(int(c[_CAMERA_RANGE]), c, d)
        if d > 0.0:
            inv_d = 1.0 / d
            ux = -dx * inv_d
            uy = -dy * inv_d
            cb = hx * ux + hy * uy
        else:
            inv_d = 0.0
            ux = 0.0
            uy = 0.0
            cb = 1.0
        if not cb > c[_CAMERA_COS]:
            return False, 1.0, 0.0, 0.0, 0.0, 0.0
        f, dD, dcb = _camera(f_r, s_r, cb, c[_CAMERA_COS], c[_CAMERA_INV])
        return (True, f, (dD * dx - dcb * (hx - cb * ux)) * inv_d,
                (dD * dy - dcb * (hy - cb * uy)) * inv_d, dcb * ux, dcb * uy)
    f, slope = _range_miss_slope(kind, c, d)
    w = slope / d if d > 0.0 else 0.0
    return True, f, w * dx, w * dy, 0.0, 0.0


def _rebound(fn: Callable, **names: Any) -> Callable:
    """``fn`` with some of its global names bound otherwise (``np=jax.numpy``): the same code."""
    return types.FunctionType(fn.__code__, {**fn.__globals__, **names}, fn.__name__,
                              fn.__defaults__, fn.__closure__)


def _xp(x):
    """numpy, or jax.numpy where ``x`` is a jax value (a model's constants of a traced radius)."""
    if type(x).__module__.split(".")[0] in ("jax", "jaxlib"):
        import jax.numpy as jnp

        return jnp
    return np


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number (got {value!r})")
    value = float(value)
    if not np.isfinite(value):
        raise ValueError(f"{name} must be finite (got {value:g})")
    return value


@dataclass(frozen=True)
class SensingModel:
    """One agent's detection model: a name, its parameters, the formula and its support.

    Subclasses set :attr:`name`, :attr:`kind`, :attr:`formula` (and :attr:`bounded` if
    the support is unbounded, :attr:`uses_heading` if p depends on the agent's heading),
    give :meth:`constants` and, if they take parameters, :attr:`parameters` and
    :meth:`checked`. ``params`` is the model's hashable key (the kernels' caches and the JAX
    engine's compilations are keyed on it)."""

    params: tuple[tuple[str, Any], ...] = field(default=())

    name: ClassVar[str]
    kind: ClassVar[int]
    formula: ClassVar[Callable]

    #: whether ``p = 0`` from ``D = r`` on (False: unbounded support)
    bounded: ClassVar[bool] = True
    #: whether p depends on the agent's heading (its unit tangent) as well as on ``D``
    uses_heading: ClassVar[bool] = False
    #: the parameters :func:`make_model` takes, with their defaults (None: required)
    parameters: ClassVar[dict[str, Any]] = {}

    # -- construction -----------------------------------------------------------------------
    @classmethod
    def checked(cls, params: dict[str, Any]) -> tuple[tuple[str, Any], ...]:
        """``params`` (the defaults filled in) as the model's key, in :attr:`parameters`'
        order, each checked: ValueError whose message begins with the parameter's name."""
        out = []
        for key, default in cls.parameters.items():
            if key not in params and default is None:
                raise ValueError(f"{key} must be given for the {cls.name} model")
            out.append((key, _number(key, params.get(key, default))))
        return tuple(out)

    @classmethod
    def known_parameters(cls, params: dict[str, Any]) -> tuple[str, ...]:
        """The parameter names the model takes (given ``params``: a camera's depend on its
        range model)."""
        del params
        return tuple(cls.parameters)

    @classmethod
    def from_params(cls, **params: Any) -> SensingModel:
        """The model with ``params``, checked (:func:`make_model`)."""
        known = cls.known_parameters(params)
        for key in params:
            if key not in known:
                if not known:
                    raise ValueError(f"the {cls.name} sensing model takes no parameters (got "
                                     f"{', '.join(sorted(params))})")
                raise ValueError(f"unknown parameter {key!r} of the {cls.name} model (known: "
                                 f"{', '.join(known)})")
        return cls(cls.checked(dict(params))) if known else cls()

    @property
    def settings(self) -> dict[str, Any]:
        """The parameters by name."""
        return dict(self.params)

    def describe(self) -> str:
        """``name(param=value, ...)``, for messages and legends."""
        inner = ", ".join(f"{k}={v:g}" if isinstance(v, float) else f"{k}={v}"
                          for k, v in self.params)
        return f"{self.name}({inner})" if inner else self.name

    # -- what the kernels need --------------------------------------------------------------
    def support(self, radius):
        """The distance from which on ``p = 0``: the sensing radius ``r`` (an array: each
        agent's), or None where the support is unbounded."""
        return radius if self.bounded else None

    def swath(self, radius):
        """The half width of the strip the model senses flying straight (lanes of a sweep
        ``swath`` apart leave no point farther than half of it from a lane's footprint): the
        support (the radius if unbounded)."""
        reach = self.support(radius)
        return radius if reach is None else reach

    def constants(self, radius) -> tuple:
        """The formula's ``c`` for an agent of sensing radius ``radius``, in arithmetic only,
        so that ``radius`` may also be a numpy array (each agent's) or a jax value."""
        raise NotImplementedError

    # -- numpy forms ------------------------------------------------------------------------
    def _inside(self, distance: ArrayLike, radius: ArrayLike):
        if self.uses_heading:
            raise TypeError(f"the {self.name} model depends on the heading: use "
                            "probability(offset, heading, radius)")
        D, r = np.broadcast_arrays(np.asarray(distance, dtype=float),
                                   np.asarray(radius, dtype=float))
        reach = self.support(r)
        inside = np.ones(D.shape, dtype=bool) if reach is None else D < reach
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            miss, slope = type(self).formula(D, *self.constants(r))
        return inside, np.broadcast_to(miss, D.shape), np.broadcast_to(slope, D.shape)

    def miss(self, distance: ArrayLike, radius: ArrayLike) -> NDArray[np.float64]:
        """``1 - p(D)`` (1 beyond the support) of a model without heading."""
        inside, miss, _ = self._inside(distance, radius)
        return np.where(inside, miss, 1.0)

    def detection(self, distance: ArrayLike, radius: ArrayLike) -> NDArray[np.float64]:
        """``p(D)`` (0 beyond the support) of a model without heading."""
        inside, miss, _ = self._inside(distance, radius)
        return np.where(inside, 1.0 - miss, 0.0)

    def slope(self, distance: ArrayLike, radius: ArrayLike) -> NDArray[np.float64]:
        """``dp/dD`` (0 beyond the support) of a model without heading."""
        inside, _, slope = self._inside(distance, radius)
        return np.where(inside, slope, 0.0)

    def probability(self, offset: ArrayLike, heading: ArrayLike | None,
                    radius: ArrayLike) -> NDArray[np.float64]:
        """``p`` of a target at ``offset = target - agent`` ``(..., 2)`` from an agent with
        unit ``heading`` ``(..., 2)`` (ignored by a model without heading; may be None for
        one) and sensing radius ``radius`` (broadcast): what every consumer asks."""
        off = np.asarray(offset, dtype=float)
        return self.detection(np.hypot(off[..., 0], off[..., 1]), radius)

    def probability_gradient(self, offset: ArrayLike, heading: ArrayLike | None,
                             radius: ArrayLike):
        """``(p, dp/d offset, dp/d heading)`` of :meth:`probability` (the last two
        ``(..., 2)``, 0 beyond the support and at ``offset = 0``; ``dp/d heading`` with the
        heading a free vector, 0 for a model without heading)."""
        off = np.asarray(offset, dtype=float)
        D = np.hypot(off[..., 0], off[..., 1])
        p = self.detection(D, radius)
        u = np.divide(off, D[..., None], out=np.zeros_like(off), where=D[..., None] > 0.0)
        return p, self.slope(D, radius)[..., None] * u, np.zeros_like(off)

    # -- jax.numpy form ---------------------------------------------------------------------
    def jax_miss(self, distance, radius, cos_beta=None):
        """``1 - p(D)`` in jax.numpy (1 beyond the support): the formula rebound to
        ``np = jax.numpy``, differentiable in ``distance`` (keep ``distance`` away from 0
        where its own derivative is taken, as a safe square root does); ``cos_beta``, the
        cosine of the angle between heading and target, only for a model with heading."""
        import jax.numpy as jnp

        del cos_beta
        miss, _ = _rebound(type(self).formula, np=jnp)(distance, *self.constants(radius))
        reach = self.support(radius)
        return miss if reach is None else jnp.where(distance < reach, miss, 1.0)

    @property
    def key(self) -> tuple:
        return (self.name, self.params)


@dataclass(frozen=True)
class Linear(SensingModel):
    """The thesis' model, ``p(D) = max(0, 1 - D / r)`` (eq. 3.46)."""

    name: ClassVar[str] = "linear"
    kind: ClassVar[int] = LINEAR_KIND
    formula: ClassVar[Callable] = staticmethod(linear_formula)

    def constants(self, radius):
        return (radius, 1.0 / radius)


@dataclass(frozen=True)
class Quadratic(SensingModel):
    """``p(D) = max(0, 1 - (D / r)^2)``: flat near the agent, steep at the edge."""

    name: ClassVar[str] = "quadratic"
    kind: ClassVar[int] = QUADRATIC_KIND
    formula: ClassVar[Callable] = staticmethod(quadratic_formula)

    def constants(self, radius):
        return (radius, 1.0 / radius)


@dataclass(frozen=True)
class Gaussian(SensingModel):
    """``p(D) = peak (exp(-D^2 / (2 sigma^2)) - e_r) / (1 - e_r)`` for ``D < r``,
    ``e_r = exp(-r^2 / (2 sigma^2))``: a bell of width ``sigma`` cut to 0 at the sensing radius
    (docs/model.md#gaussian-detection). Parameters ``sigma > 0`` and ``peak`` in (0, 1]
    (default 1)."""

    name: ClassVar[str] = "gaussian"
    kind: ClassVar[int] = GAUSSIAN_KIND
    formula: ClassVar[Callable] = staticmethod(gaussian_formula)
    parameters: ClassVar[dict[str, Any]] = {"sigma": None, "peak": 1.0}

    @classmethod
    def checked(cls, params):
        out = super().checked(params)
        sigma, peak = dict(out)["sigma"], dict(out)["peak"]
        if not sigma > 0.0:
            raise ValueError(f"sigma must be > 0 (got {sigma:g})")
        if not SIGMA_RANGE[0] <= sigma <= SIGMA_RANGE[1]:  # sigma^2 must stay a normal float
            raise ValueError(f"sigma must be in [{SIGMA_RANGE[0]:g}, {SIGMA_RANGE[1]:g}] "
                             f"(got {sigma:g})")
        if not 0.0 < peak <= 1.0:
            raise ValueError(f"peak must be in (0, 1] (got {peak:g})")
        return out

    @property
    def sigma(self) -> float:
        return float(self.settings["sigma"])

    @property
    def peak(self) -> float:
        return float(self.settings["peak"])

    def constants(self, radius):
        xp = _xp(radius)
        a = 0.5 / (self.sigma * self.sigma)
        r2 = radius * radius
        if xp is np and not np.all(np.asarray(a * r2) >= SPREAD_MIN):
            raise ValueError(f"sigma must be at most 1e100 times the sensing radius (got "
                             f"sigma {self.sigma:g} for a radius of "
                             f"{float(np.min(radius)):g}): the bell is flat over the disc")
        return (radius, r2, a, self.peak / -xp.expm1(-a * r2))


#: the gaussian's sigma lies in this range (its square a normal float)
SIGMA_RANGE = (1e-100, 1e100)
#: the smallest ``r^2 / (2 sigma^2)`` (sigma at most 1e100 r): below, the cut-off's
#: ``1 - e_r`` loses every digit and the bell is flat over the disc
SPREAD_MIN = 0.5e-200

#: the models a camera's range part may be (by name)
RANGE_MODELS = ("linear", "quadratic", "gaussian")


@dataclass(frozen=True)
class Camera(SensingModel):
    """A forward-looking camera: ``p = p_range(D) max(0, (cos(beta) - cos(alpha)) /
    (1 - cos(alpha)))``, ``beta`` the angle between the agent's heading (the unit tangent of
    its curve, where it flies) and the direction to the target, ``alpha`` the
    ``half_angle`` (degrees, in (0, 180]); ``p_range`` one of :data:`RANGE_MODELS` (the
    ``range_model``, default linear) with its parameters (docs/model.md#camera-detection).
    0 beyond the sensing radius, as its range model."""

    name: ClassVar[str] = "camera"
    kind: ClassVar[int] = CAMERA_KIND
    formula: ClassVar[Callable] = staticmethod(camera_formula)
    uses_heading: ClassVar[bool] = True
    parameters: ClassVar[dict[str, Any]] = {"half_angle": None, "range_model": "linear"}

    @classmethod
    def _range_name(cls, params) -> str:
        name = params.get("range_model", "linear")
        if not isinstance(name, str) or name not in RANGE_MODELS:
            raise ValueError(f"range_model must be one of {', '.join(RANGE_MODELS)} "
                             f"(got {name!r})")
        return name

    @classmethod
    def known_parameters(cls, params):
        return (*cls.parameters, *MODELS[cls._range_name(params)].parameters)

    @classmethod
    def checked(cls, params):
        if "half_angle" not in params:
            raise ValueError("half_angle must be given for the camera model")
        alpha = _number("half_angle", params["half_angle"])
        if not 0.0 < alpha <= 180.0:
            raise ValueError(f"half_angle must be in (0, 180] (got {alpha:g})")
        name = cls._range_name(params)
        rng = MODELS[name]
        inner = rng.checked({k: v for k, v in params.items() if k in rng.parameters})
        return (("half_angle", alpha), ("range_model", name), *inner)

    def __post_init__(self):
        settings = self.settings
        name = settings.get("range_model", "linear")
        rng = MODELS[name]
        object.__setattr__(self, "_range", rng(tuple((k, v) for k, v in self.params
                                                      if k in rng.parameters))
                           if rng.parameters else rng())

    @property
    def half_angle(self) -> float:
        """The half opening angle ``alpha`` in degrees."""
        return float(self.settings["half_angle"])

    @property
    def range_model(self) -> SensingModel:
        """The distance part ``p_range`` (a :class:`SensingModel` without heading)."""
        return self._range  # type: ignore[attr-defined]

    def _angle(self) -> tuple[float, float]:
        """``(cos(alpha), 1 / (1 - cos(alpha)))``, the latter as ``1 / (2 sin^2(alpha / 2))``."""
        alpha = np.deg2rad(self.half_angle)
        return float(np.cos(alpha)), float(0.5 / np.sin(0.5 * alpha) ** 2)

    def support(self, radius):
        return self.range_model.support(radius)

    def swath(self, radius):
        """``r sin(alpha)`` (``r`` from 90 degrees on): the sector's reach across the flight."""
        return self.support(radius) * np.sin(np.deg2rad(min(self.half_angle, 90.0)))

    def constants(self, radius):
        rc = tuple(self.range_model.constants(radius))
        pad = (0.0 * radius,) * (_CAMERA_COS - len(rc))
        return (*rc, *pad, *self._angle(), float(self.range_model.kind))

    def _parts(self, D, cos_beta, radius, np_=np):
        """``(1 - p, dp/dD, dp/dcos(beta))`` of the formulas in ``np_`` (numpy or jax.numpy)."""
        c = self.constants(radius)
        rf = type(self.range_model).formula
        cf = camera_formula
        if np_ is not np:
            rf, cf = _rebound(rf, np=np_), _rebound(cf, np=np_)
        miss_r, slope_r = rf(D, *c[:len(self.range_model.constants(1.0))])
        return cf(miss_r, slope_r, cos_beta, c[_CAMERA_COS], c[_CAMERA_INV])

    def probability(self, offset, heading, radius):
        off = np.asarray(offset, dtype=float)
        h = np.asarray(heading, dtype=float)
        D = np.hypot(off[..., 0], off[..., 1])
        pos = D > 0.0
        u = np.divide(off, D[..., None], out=np.zeros_like(off), where=pos[..., None])
        cb = np.where(pos, np.sum(h * u, axis=-1), 1.0)  # as probability_gradient
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            D, cb, r = np.broadcast_arrays(D, cb, np.asarray(radius, dtype=float))
            miss, _, _ = self._parts(D, cb, r)
        inside = (D < self.support(r)) & (cb > self._angle()[0])
        return np.where(inside, 1.0 - np.broadcast_to(miss, D.shape), 0.0)

    def probability_gradient(self, offset, heading, radius):
        off = np.asarray(offset, dtype=float)
        h = np.asarray(heading, dtype=float)
        D = np.hypot(off[..., 0], off[..., 1])
        pos = D > 0.0
        u = np.divide(off, D[..., None], out=np.zeros_like(off), where=pos[..., None])
        cb = np.where(pos, np.sum(h * u, axis=-1), 1.0)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            D, cb, r = np.broadcast_arrays(D, cb, np.asarray(radius, dtype=float))
            miss, dD, dcb = (np.broadcast_to(a, D.shape) for a in self._parts(D, cb, r))
            inv_d = np.where(D > 0.0, 1.0 / np.where(D > 0.0, D, 1.0), 0.0)
        inside = (D < self.support(r)) & (cb > self._angle()[0])
        p = np.where(inside, 1.0 - miss, 0.0)
        dD = np.where(inside, dD, 0.0)[..., None]
        dcb = np.where(inside, dcb, 0.0)[..., None]
        g_off = dD * u + dcb * (h - cb[..., None] * u) * inv_d[..., None]
        return p, g_off, dcb * u

    def jax_miss(self, distance, radius, cos_beta=None):
        import jax.numpy as jnp

        if cos_beta is None:
            raise TypeError("the camera model needs cos_beta")
        miss, _, _ = self._parts(distance, cos_beta, radius, jnp)
        inside = (distance < self.support(radius)) & (cos_beta > self._angle()[0])
        return jnp.where(inside, miss, 1.0)


#: the default model of every agent
LINEAR = Linear()
QUADRATIC = Quadratic()

#: the kinds :func:`miss_slope` and :func:`miss_gradient` compile a branch for: a model
#: outside the package reuses one of these formulas with constants and a support of its own
COMPILED_KINDS = (LINEAR_KIND, QUADRATIC_KIND, GAUSSIAN_KIND, CAMERA_KIND)


def _adopt(name: str, cls: Any) -> None:
    """Register a model class found by its entry point ``name`` (group
    ``persistmon.sensing``)."""
    if not (isinstance(cls, type) and issubclass(cls, SensingModel)):
        raise TypeError(f"expected a subclass of persistmon.sensing.SensingModel, got {cls!r}")
    if getattr(cls, "name", None) != name:
        raise ValueError(f"its name is {getattr(cls, 'name', None)!r}, not the entry point's "
                         f"name {name!r}")
    if getattr(cls, "kind", None) not in COMPILED_KINDS:
        raise ValueError(f"its kind {getattr(cls, 'kind', None)!r} is none the kernels compile "
                         f"({', '.join(map(str, COMPILED_KINDS))}): a model outside the package "
                         "reuses a compiled formula with its own constants and support")
    MODELS[name] = cls


#: the models by name: the built-ins, and the models of the ``persistmon.sensing`` entry
#: points (looked up when a name is not known yet, in any process; :mod:`persistmon.plugins`,
#: ``docs/extending.md``); a scenario agent chooses one with ``sensing_model = "NAME"``
MODELS: Registry[type[SensingModel]] = Registry(GROUPS["sensing"], "sensing model",
                                                adopt=_adopt)
MODELS["linear"] = Linear
MODELS["quadratic"] = Quadratic
MODELS["gaussian"] = Gaussian
MODELS["camera"] = Camera


def make_model(name: str = "linear", **params: Any) -> SensingModel:
    """The model ``name`` with ``params`` (e.g. ``make_model("camera", half_angle=35,
    range_model="gaussian", sigma=0.8)``); ValueError whose message names the parameter
    that is wrong (``"sigma must be > 0 (got -1)"``)."""
    if name not in MODELS:
        raise ValueError(f"unknown sensing model {name!r} (known: {', '.join(MODELS)})")
    return MODELS[name].from_params(**params)


Team = SensingModel | Sequence[SensingModel] | None


def team(models: Team, n_agents: int) -> tuple[SensingModel, ...]:
    """Every agent's model: ``None`` (:data:`LINEAR` for all), one model for all, or one per
    agent."""
    if models is None:
        return (LINEAR,) * n_agents
    if isinstance(models, SensingModel):
        return (models,) * n_agents
    out = tuple(models)
    if len(out) != n_agents:
        raise ValueError(f"{len(out)} sensing models for {n_agents} agents")
    return out


_pack_cache: dict[tuple, tuple] = {}


def pack(models: Team, radius: ArrayLike) -> tuple[tuple, NDArray[np.float64]]:
    """The kernels' form of a team: ``((kind, constants, reach2), reach)`` with ``kind``
    ``(N,)`` int64, ``constants`` ``(N, C)``, ``reach2`` the squared supports ``(N,)`` and
    ``reach`` the supports (``inf`` where unbounded). Remembered for the last few teams."""
    rad = np.ascontiguousarray(radius, dtype=np.float64).reshape(-1)
    ms = team(models, rad.size)
    key = (tuple(m.key for m in ms), rad.tobytes())
    hit = _pack_cache.get(key)
    if hit is not None:
        return hit
    kind = np.array([m.kind for m in ms], dtype=np.int64)
    const = np.zeros((rad.size, N_CONSTANTS))
    reach = np.empty(rad.size)
    for n, (m, r) in enumerate(zip(ms, rad, strict=True)):
        c = m.constants(float(r))
        const[n, :len(c)] = c
        s = m.support(float(r))
        reach[n] = np.inf if s is None else abs(s)
    reach2 = reach * reach
    for a in (kind, const, reach, reach2):
        a.flags.writeable = False
    if len(_pack_cache) >= 16:
        _pack_cache.clear()
    out = _pack_cache[key] = ((kind, const, reach2), reach)
    return out


# -- numpy references of the joint detection ----------------------------------------------------
def detection(distance: ArrayLike, radius: ArrayLike,
              model: SensingModel = LINEAR) -> NDArray[np.float64]:
    """``p(D)`` of ``model`` (default: eq. 3.46, ``max(0, 1 - D / r)``)."""
    return model.detection(distance, radius)


def joint_detection(positions: ArrayLike, targets: ArrayLike, radii: ArrayLike,
                    models: Team = None, headings: ArrayLike | None = None
                    ) -> NDArray[np.float64]:
    """``P_m = 1 - prod_n (1 - p_n(w_m, s_n))`` for agent ``positions`` of shape ``(..., N, 2)``
    and ``targets`` ``(M, 2)`` (``headings`` as the positions, unit vectors, for models with
    heading); returns shape ``(..., M)``."""
    pos = np.asarray(positions, float)
    tgt = np.asarray(targets, float)
    rad = np.asarray(radii, float).reshape(-1)
    ms = team(models, rad.size)
    if headings is None and any(m.uses_heading for m in ms):
        raise ValueError("models with heading need the agents' headings")
    off = tgt - pos[..., :, None, :]  # (..., N, M, 2)
    head = None if headings is None else np.asarray(headings, float)[..., :, None, :]
    miss = np.stack([1.0 - m.probability(off[..., n, :, :],
                                         None if head is None else head[..., n, :, :], rad[n])
                     for n, m in enumerate(ms)], axis=-2)
    return 1.0 - np.prod(miss, axis=-2)


def uses_heading(models: Team, n_agents: int) -> bool:
    """Whether any agent's model depends on its heading."""
    return any(m.uses_heading for m in team(models, n_agents))


def general(models: Team, n_agents: int) -> bool:
    """Whether the kernels take their general path (:func:`miss_gradient`, given headings)
    for this team: some model is not of :data:`FAST_KINDS`."""
    return any(m.kind not in FAST_KINDS for m in team(models, n_agents))


# -- the heading of a path without a curve: its direction of travel ------------------------------
def _travel_steps(positions: NDArray[np.float64]):
    """``d_k = s_{k+1} - s_{k-1}`` (one-sided at the ends) along axis -2 of ``positions``,
    and for every step the step whose ``d`` gives its heading: itself where ``d_k != 0``,
    else the last moving step before it (the first after it, at the start)."""
    d = np.zeros_like(positions)
    K1 = positions.shape[-2]
    if K1 >= 2:
        d[..., 1:-1, :] = positions[..., 2:, :] - positions[..., :-2, :]
        d[..., 0, :] = positions[..., 1, :] - positions[..., 0, :]
        d[..., -1, :] = positions[..., -1, :] - positions[..., -2, :]
    moving = np.any(d != 0.0, axis=-1)  # (..., K+1)
    idx = np.where(moving, np.arange(K1), -1)
    src = np.maximum.accumulate(idx, axis=-1)  # the last moving step at or before k
    first = np.where(moving.any(axis=-1), np.argmax(moving, axis=-1), 0)[..., None]
    src = np.where(src < 0, first, src)
    return d, src


def travel_headings(positions: ArrayLike) -> NDArray[np.float64]:
    """The unit direction of travel of sampled paths ``(..., K+1, 2)``: central differences
    (one-sided at the ends), normalized; where the path stands still, the heading it last
    moved in (0 for a path that never moves). The heading of a path that has no curve (a
    tour, a grid plan, a baseline, a flown record); at constant speed along a curve it is
    the curve's unit tangent to ``O(dt^2)`` (exactly so on a circle)."""
    d, src = _travel_steps(np.asarray(positions, dtype=float))
    d = np.take_along_axis(d, src[..., None], axis=-2)
    norm = np.hypot(d[..., 0], d[..., 1])[..., None]
    return np.divide(d, norm, out=np.zeros_like(d), where=norm > 0.0)


def travel_headings_vjp(positions: ArrayLike, cotangent: ArrayLike) -> NDArray[np.float64]:
    """``sum_k cotangent_k . d h_k / d positions`` of :func:`travel_headings`: the positions'
    share of a heading cotangent (``h = d / |d|``, ``dh = (I - h h^T) dd / |d|``)."""
    pos = np.asarray(positions, dtype=float)
    d, src = _travel_steps(pos)
    g = np.zeros_like(pos)  # the cotangents gathered onto the steps that give the headings
    flat = np.asarray(cotangent, dtype=float).reshape(-1, *pos.shape[-2:])
    gf = g.reshape(flat.shape)
    for i, s_row in enumerate(src.reshape(-1, pos.shape[-2])):
        np.add.at(gf[i], s_row, flat[i])
    norm = np.hypot(d[..., 0], d[..., 1])[..., None]
    h = np.divide(d, norm, out=np.zeros_like(d), where=norm > 0.0)
    v = np.divide(g - np.sum(g * h, axis=-1, keepdims=True) * h, norm,
                  out=np.zeros_like(d), where=norm > 0.0)  # the cotangent of d
    out = np.zeros_like(pos)
    if pos.shape[-2] < 2:
        return out
    out[..., 2:, :] += v[..., 1:-1, :]
    out[..., :-2, :] -= v[..., 1:-1, :]
    out[..., 1, :] += v[..., 0, :]
    out[..., 0, :] -= v[..., 0, :]
    out[..., -1, :] += v[..., -1, :]
    out[..., -2, :] -= v[..., -1, :]
    return out


# -- numba's on-disk cache ----------------------------------------------------------------------
#: this file's digest: kernels elsewhere that inline its formulas are salted with it
DIGEST = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()


def salt_cache(dispatchers: Sequence[Any], digest: str) -> None:
    """Make numba's cache of each of ``dispatchers`` stale whenever ``digest`` changes (numba
    checks only the stamp of the kernel's own source file, not of the files it inlines)."""
    for d in dispatchers:
        cache_file = getattr(getattr(d, "_cache", None), "_cache_file", None)
        stamp = getattr(cache_file, "_source_stamp", None)
        if stamp is None:
            continue  # not cached, or a numba whose cache looks otherwise
        base = stamp[0] if isinstance(stamp, tuple) and len(stamp) == 2 and \
            isinstance(stamp[1], str) and len(stamp[1]) == 64 else stamp
        cache_file._source_stamp = (base, digest)


def cache_with_models(*dispatchers: Any) -> None:
    """Salt the cache of kernels that inline :func:`miss_slope` with this file's digest."""
    salt_cache(dispatchers, DIGEST)


__all__ = ["COMPILED_KINDS", "LINEAR", "MODELS", "QUADRATIC", "RANGE_MODELS", "Camera", "Gaussian",
           "Linear", "Quadratic", "SensingModel", "detection", "joint_detection", "make_model",
           "general", "miss_gradient", "miss_slope", "pack", "sensor", "team", "travel_headings",
           "travel_headings_vjp", "uses_heading"]
