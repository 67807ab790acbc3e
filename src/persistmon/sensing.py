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

A new model (issue 14's ``gaussian`` with ``sigma`` and ``peak``) is a formula, a
constants method, a new :attr:`~SensingModel.kind`, one branch in :func:`miss_slope`
(:data:`N_CONSTANTS` and :func:`sensor` widened if it needs more constants), an entry in
:data:`MODELS` and its parameters in :func:`make_model`; :data:`QUADRATIC` is one. A model
that also depends on the agent's heading (a forward camera,
``p = p_range(D) a(cos beta)``) needs the kernels to see each agent's unit tangent and to
record ``dP/dh`` beside ``dP/ds`` (for motion's pullback through the tangent); its range
part is a model as above. A model defined outside the package cannot add a branch to the
cached :func:`miss_slope`: it would need kernels compiled for it (uncached). It can reuse a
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

#: constants per agent in the kernels' ``constants`` array (the widest model's)
N_CONSTANTS = 2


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


_linear = njit(cache=True, nogil=True, inline="always")(linear_formula)
_quadratic = njit(cache=True, nogil=True, inline="always")(quadratic_formula)

#: the kernels' model ids
LINEAR_KIND = 0
QUADRATIC_KIND = 1


@njit(cache=True, nogil=True, inline="always")
def sensor(kind, const, n):
    """Agent ``n``'s model as scalars, ``(kind[n], const[n] as a tuple)``: read once per agent
    outside a kernel's loop over targets, it stays in registers (read from the arrays inside
    the loop, it is reloaded after every store, and a row view would cost a reference
    count); compiled, inlined."""
    return kind[n], (const[n, 0], const[n, 1])


@njit(cache=True, nogil=True, inline="always")
def miss_slope(model, D):
    """``(1 - p, dp/dD)`` of one agent's ``model`` (:func:`sensor`) at distance ``D`` inside
    its support; compiled, inlined into the kernels."""
    kind, c = model
    if kind == LINEAR_KIND:
        return _linear(D, c[0], c[1])
    if kind == QUADRATIC_KIND:
        return _quadratic(D, c[0], c[1])
    return 1.0, 0.0  # no such model: it never detects (pack() makes none)


def _rebound(fn: Callable, **names: Any) -> Callable:
    """``fn`` with some of its global names bound otherwise (``np=jax.numpy``): the same code."""
    return types.FunctionType(fn.__code__, {**fn.__globals__, **names}, fn.__name__,
                              fn.__defaults__, fn.__closure__)


@dataclass(frozen=True)
class SensingModel:
    """One agent's detection model: a name, its parameters, the formula and its support.

    Subclasses set :attr:`name`, :attr:`kind`, :attr:`formula` (and :attr:`bounded` if
    the support is unbounded), and give :meth:`constants`."""

    params: tuple[tuple[str, float], ...] = field(default=())

    name: ClassVar[str]
    kind: ClassVar[int]
    formula: ClassVar[Callable]

    #: whether ``p = 0`` from ``D = r`` on (False: unbounded support)
    bounded: ClassVar[bool] = True

    # -- what the kernels need --------------------------------------------------------------
    def support(self, radius):
        """The distance from which on ``p = 0``: the sensing radius ``r`` (an array: each
        agent's), or None where the support is unbounded."""
        return radius if self.bounded else None

    def constants(self, radius) -> tuple:
        """The formula's ``c`` for an agent of sensing radius ``radius``, in arithmetic only,
        so that ``radius`` may also be a numpy array (each agent's) or a jax value."""
        raise NotImplementedError

    # -- numpy forms ------------------------------------------------------------------------
    def _inside(self, distance: ArrayLike, radius: ArrayLike):
        D, r = np.broadcast_arrays(np.asarray(distance, dtype=float),
                                   np.asarray(radius, dtype=float))
        reach = self.support(r)
        inside = np.ones(D.shape, dtype=bool) if reach is None else D < reach
        with np.errstate(divide="ignore", invalid="ignore"):
            miss, slope = type(self).formula(D, *self.constants(r))
        return inside, np.broadcast_to(miss, D.shape), np.broadcast_to(slope, D.shape)

    def miss(self, distance: ArrayLike, radius: ArrayLike) -> NDArray[np.float64]:
        """``1 - p(D)`` (1 beyond the support)."""
        inside, miss, _ = self._inside(distance, radius)
        return np.where(inside, miss, 1.0)

    def detection(self, distance: ArrayLike, radius: ArrayLike) -> NDArray[np.float64]:
        """``p(D)`` (0 beyond the support)."""
        inside, miss, _ = self._inside(distance, radius)
        return np.where(inside, 1.0 - miss, 0.0)

    def slope(self, distance: ArrayLike, radius: ArrayLike) -> NDArray[np.float64]:
        """``dp/dD`` (0 beyond the support)."""
        inside, _, slope = self._inside(distance, radius)
        return np.where(inside, slope, 0.0)

    # -- jax.numpy form ---------------------------------------------------------------------
    def jax_miss(self, distance, radius):
        """``1 - p(D)`` in jax.numpy (1 beyond the support): the formula rebound to
        ``np = jax.numpy``, differentiable in ``distance`` (keep ``distance`` away from 0
        where its own derivative is taken, as a safe square root does)."""
        import jax.numpy as jnp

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


#: the default model of every agent
LINEAR = Linear()
QUADRATIC = Quadratic()

#: the kinds :func:`miss_slope` compiles a branch for: a model outside the package reuses
#: one of these formulas with constants and a support of its own
COMPILED_KINDS = (LINEAR_KIND, QUADRATIC_KIND)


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


def make_model(name: str = "linear", **params: float) -> SensingModel:
    """The model ``name`` with ``params``; ValueError naming what is wrong."""
    if name not in MODELS:
        raise ValueError(f"unknown sensing model {name!r} (known: {', '.join(MODELS)})")
    if params:
        raise ValueError(f"the {name} sensing model takes no parameters (got "
                         f"{', '.join(sorted(params))})")
    return MODELS[name]()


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
                    models: Team = None) -> NDArray[np.float64]:
    """``P_m = 1 - prod_n (1 - p_n(w_m, s_n))`` for agent ``positions`` of shape ``(..., N, 2)``
    and ``targets`` ``(M, 2)``; returns shape ``(..., M)``."""
    pos = np.asarray(positions, float)
    tgt = np.asarray(targets, float)
    rad = np.asarray(radii, float).reshape(-1)
    dist = np.linalg.norm(pos[..., :, None, :] - tgt, axis=-1)  # (..., N, M)
    miss = np.stack([m.miss(dist[..., n, :], rad[n])
                     for n, m in enumerate(team(models, rad.size))], axis=-2)
    return 1.0 - np.prod(miss, axis=-2)


# -- numba's on-disk cache ----------------------------------------------------------------------
_DIGEST = hashlib.sha256(Path(__file__).read_bytes()).hexdigest()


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
    salt_cache(dispatchers, _DIGEST)


__all__ = ["COMPILED_KINDS", "LINEAR", "MODELS", "QUADRATIC", "Linear", "Quadratic", "SensingModel",
           "detection", "joint_detection", "make_model", "miss_slope", "pack", "sensor", "team"]
