"""Registries by name that find plug-ins through entry points, in any process.

Trajectory families, sensing models, cost terms and optimization methods are looked up by
name in a :class:`Registry`. The built-ins register themselves when their modules are
imported (the package imports them); anything else is declared as an entry point of its
distribution, in the group the registry names::

    [project.entry-points."persistmon.methods"]
    my-method = "my_package.module:my_method"

A name the registry does not know yet is looked up in
``importlib.metadata.entry_points(group=...)`` and loaded then. Registration therefore does
not depend on what a process happened to import: a worker process (``forkserver``, ``spawn``,
a Dask worker) that was handed only the name finds the plug-in the same way the parent did.
Listing a registry (iterating it, ``len``) loads every entry point of its group; a broken
plug-in is then skipped with a ``RuntimeWarning`` (looked up by its own name, its error
raises). The built-ins are declared as entry points too (``pyproject.toml``), but do not need
them: a source checkout on ``PYTHONPATH`` without the package's metadata works the same.

``docs/extending.md`` shows each kind of plug-in.
"""

from __future__ import annotations

import importlib
import warnings
from collections.abc import Callable, Iterator, MutableMapping
from importlib.metadata import EntryPoint, entry_points
from typing import Any, Generic, TypeVar

T = TypeVar("T")

#: the entry-point groups, by what they register
GROUPS = {
    "families": "persistmon.families",
    "costs": "persistmon.costs",
    "methods": "persistmon.methods",
    "sensing": "persistmon.sensing",
}


class PluginError(ValueError):
    """An entry point that cannot be loaded, or that does not give what its group needs."""


def _origin(ep: EntryPoint) -> str:
    dist = getattr(ep, "dist", None)
    name = getattr(dist, "name", None) if dist is not None else None
    return f"entry point {ep.name!r} = {ep.value!r} in group {ep.group!r}" + (
        f" (distribution {name!r})" if name else "")


def target_of(obj: Any) -> str:
    """``module:qualname`` of an object, the way an entry point names it."""
    return f"{getattr(obj, '__module__', '?')}:{getattr(obj, '__qualname__', '?')}"


class Registry(MutableMapping[str, T], Generic[T]):
    """``name -> object``, filled by the built-ins' registration and, for names not yet
    known, from the entry points of ``group``.

    Args:
        group: the entry-point group, e.g. ``"persistmon.methods"``.
        what: what an entry is, for messages (``"method"``).
        adopt: called as ``adopt(name, obj)`` with an entry point's loaded object when
            loading it did not already register ``name``; it registers the object (or raises
            ``TypeError``/``ValueError`` saying what is wrong with it). Default: store it.
        builtins: modules to import before entry points are asked (the built-ins that
            register on import), for a registry whose built-ins live in other modules.
        owner: another registry whose entries this one's follow (a method's description
            follows the method): a name missing here is looked up there.
        target: ``module:qualname`` of a registered object, to tell an entry point that
            names it from one that would shadow it (default: the object's own).
    """

    def __init__(self, group: str, what: str, *,
                 adopt: Callable[[str, Any], None] | None = None,
                 builtins: tuple[str, ...] = (), owner: Registry | None = None,
                 target: Callable[[Any], str] = target_of):
        self.group = group
        self.what = what
        self._adopt = adopt
        self._builtins = builtins
        self._owner = owner
        self._target = target
        self._store: dict[str, T] = {}
        self._builtins_done = not builtins
        _ALL.append(self)

    # -- the mapping ------------------------------------------------------------------------
    def __getitem__(self, name: str) -> T:
        try:
            return self._store[name]
        except KeyError:
            pass
        if isinstance(name, str):
            self.find(name)
        return self._store[name]

    def __contains__(self, name: object) -> bool:
        """Whether ``name`` is registered or its entry point registers it; a broken entry
        point is not (a ``RuntimeWarning`` says why: looked up with ``[]`` it raises)."""
        if name in self._store:
            return True
        if not isinstance(name, str):
            return False
        try:
            return self.find(name)
        except PluginError as exc:
            warnings.warn(str(exc), RuntimeWarning, stacklevel=2)
            return False

    def __setitem__(self, name: str, value: T) -> None:
        self._store[name] = value

    def __delitem__(self, name: str) -> None:
        del self._store[name]

    def __iter__(self) -> Iterator[str]:
        self.load_all()
        return iter(list(self._store))

    def __len__(self) -> int:
        self.load_all()
        return len(self._store)

    def __repr__(self) -> str:
        return f"Registry({self.group!r}, {sorted(self._store)!r})"

    def known(self) -> list[str]:
        """The names registered so far, without asking the entry points."""
        return list(self._store)

    # -- finding plug-ins -------------------------------------------------------------------
    def _load_builtins(self) -> None:
        if not self._builtins_done:
            self._builtins_done = True
            for module in self._builtins:
                importlib.import_module(module)

    def entry_points(self) -> list[EntryPoint]:
        """The entry points of this registry's group (every installed distribution's, and
        every ``*.dist-info`` on ``sys.path``)."""
        return list(entry_points(group=self.group))

    def find(self, name: str) -> bool:
        """Register ``name`` from the built-ins or its entry point if it is not registered
        yet; whether it is registered now. An entry point that fails to load, or gives no
        such thing, raises :class:`PluginError` naming it."""
        if name in self._store:
            return True
        self._load_builtins()
        if name in self._store:
            return True
        if self._owner is not None:
            self._owner.find(name)
            return name in self._store
        for ep in self.entry_points():
            if ep.name == name:
                self._load(ep)
                if name in self._store:
                    return True
        return False

    def _load(self, ep: EntryPoint) -> None:
        try:
            obj = ep.load()
        except Exception as exc:
            raise PluginError(f"{_origin(ep)} cannot be loaded: {type(exc).__name__}: "
                              f"{exc}") from exc
        if ep.name in self._store:  # loading it registered it (a decorator)
            return
        try:
            if self._adopt is None:
                self._store[ep.name] = obj
            else:
                self._adopt(ep.name, obj)
        except (TypeError, ValueError) as exc:
            raise PluginError(f"{_origin(ep)} is not a {self.what}: {exc}") from exc
        if ep.name not in self._store:
            raise PluginError(f"{_origin(ep)} did not register a {self.what} named "
                              f"{ep.name!r}")

    def load_all(self) -> None:
        """Register every entry point of the group (for a listing). A name taken already by
        another object is left as it is (with a warning: the entry point is shadowed), and a
        broken entry point is skipped with a ``RuntimeWarning``."""
        self._load_builtins()
        if self._owner is not None:
            self._owner.load_all()
            return
        for ep in self.entry_points():
            if ep.name in self._store:
                if ep.value.replace(" ", "") != self._target(self._store[ep.name]):
                    dist = getattr(getattr(ep, "dist", None), "name", "") or ""
                    if dist.replace("_", "-").lower() != "persistmon":
                        warnings.warn(f"{_origin(ep)} is ignored: the {self.what} "
                                      f"{ep.name!r} is registered already", RuntimeWarning,
                                      stacklevel=3)
                continue
            try:
                self._load(ep)
            except PluginError as exc:
                warnings.warn(f"{exc}; skipped", RuntimeWarning, stacklevel=3)


#: every registry made, in the order made
_ALL: list[Registry] = []

#: the modules that make the registries
_REGISTRY_MODULES = ("persistmon.trajectories", "persistmon.sensing", "persistmon.costs",
                     "persistmon.optimize")


def registries() -> tuple[Registry, ...]:
    """Every registry of the package (families, costs, methods with their descriptions and
    options, ...)."""
    for module in _REGISTRY_MODULES:
        importlib.import_module(module)
    return tuple(_ALL)


__all__ = ["GROUPS", "PluginError", "Registry", "registries", "target_of"]
