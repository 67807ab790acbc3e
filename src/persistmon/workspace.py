"""Scratch arrays reused from one evaluation to the next.

One evaluation of J and its gradient fills a few megabytes of per-step arrays (the motion,
its panel table, the records of the uncertainty pass) that die when it returns. Fresh memory
of that size costs page faults on every call wherever the C allocator hands it back to the
system in between (glibc does once its heap top passes its trim threshold, which depends on
what else the process did: in ``bench/cost_gradient.py``, about 20% of the time of J and its
gradient). :meth:`Problem.cost <persistmon.problem.Problem.cost>` and
:meth:`~persistmon.problem.Problem.cost_and_gradient` therefore take their intermediates from
the calling thread's :class:`Workspace` (nothing of it escapes them), while
:meth:`~persistmon.problem.Problem.evaluate`, whose motions the caller keeps, allocates
afresh.
"""

from __future__ import annotations

import inspect
import itertools
import math
import threading

import numpy as np


class Workspace:
    """Named arrays, each grown when a call needs more and otherwise reused; an array taken
    is valid until the same name is taken again. Not for two threads at once: every thread
    has its own (:func:`local`), and :meth:`part` gives a job of its own names."""

    def __init__(self) -> None:
        self._arrays: dict[tuple[str, np.dtype], np.ndarray] = {}
        self._parts: dict[str, Workspace] = {}

    def take(self, name: str, shape: tuple[int, ...] | int, dtype=np.float64) -> np.ndarray:
        """An uninitialized C-contiguous array of ``shape`` under ``name``."""
        key = (name, dtype)
        buf = self._arrays.get(key)
        size = (shape if type(shape) is int else
                math.prod(shape) if type(shape) is tuple else int(np.prod(shape)))
        if buf is None or buf.size < size:
            buf = _allocate(max(1, size + size // 4), np.dtype(dtype))
            self._arrays[key] = buf
        return buf[:size].reshape(shape)

    def part(self, name: str) -> Workspace:
        """The sub-workspace ``name`` (e.g. one agent's), with names of its own."""
        sub = self._parts.get(name)
        if sub is None:
            sub = self._parts[name] = Workspace()
        return sub

    @property
    def nbytes(self) -> int:
        """The memory it holds, its parts' included."""
        return (sum(a.nbytes for a in self._arrays.values())
                + sum(p.nbytes for p in self._parts.values()))


_count = itertools.count()
_PAGE = 4096
_LINE = 64


def _allocate(size: int, dtype: np.dtype) -> np.ndarray:
    """``size`` items of fresh memory (a quarter more than asked: sizes that creep up, a
    longer panel table, regrow rarely), each new array starting at another cache line within
    its page. Large arrays come page-aligned from the C allocator, and arrays walked side by
    side at the same offsets of the same alignment contend for the same few cache sets (in
    the motion's kernels: ~20% slower)."""
    shift = (next(_count) * 7 * _LINE) % _PAGE  # 7 lines on: all 64 offsets in turn
    raw = np.empty(size * dtype.itemsize + _PAGE, dtype=np.uint8)
    start = (-raw.ctypes.data + shift) % _PAGE
    return raw[start:start + size * dtype.itemsize].view(dtype)


_threads = threading.local()


def local() -> Workspace:
    """The calling thread's workspace."""
    work = getattr(_threads, "work", None)
    if work is None:
        work = _threads.work = Workspace()
    return work


def take(work: Workspace | None, name: str, shape, dtype=np.float64) -> np.ndarray:
    """``work.take(name, shape, dtype)``, or a fresh array without a workspace."""
    if work is None:
        return np.empty(shape, dtype=dtype)
    return work.take(name, shape, dtype)


_takes_work: dict[tuple[type, str], bool] = {}


def work_kw(obj, method: str, work: Workspace | None) -> dict:
    """``{"work": work}`` if there is one and ``obj.method`` takes a ``work`` keyword (a
    trajectory family of another package may not), else nothing: ``obj.method(...,
    **work_kw(obj, "method", work))``."""
    if work is None:
        return {}
    key = (type(obj), method)
    takes = _takes_work.get(key)
    if takes is None:
        try:
            params = inspect.signature(getattr(obj, method)).parameters.values()
            takes = any(p.name == "work" or p.kind is p.VAR_KEYWORD for p in params)
        except (TypeError, ValueError):
            takes = False
        _takes_work[key] = takes
    return {"work": work} if takes else {}
