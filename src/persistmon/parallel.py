"""Threads for the agents' independent work within one evaluation.

Each agent's flight (:func:`persistmon.motion.fly`) and the pullback of its gradient are
independent of the other agents' and run in compiled kernels that release the GIL, so a
:class:`~persistmon.problem.Problem` runs them side by side on a small shared thread pool.
Every agent's work is the same code on the same data whichever thread runs it, so results
are identical, bit for bit, for any number of threads.

The number of threads is, in order: :func:`limited` in the calling thread, :func:`set_threads`,
the environment variable ``PERSISTMON_THREADS``, or the CPUs this process may run on. The
optimizer's workers run with one thread each (the processes already fill the cores).
"""

from __future__ import annotations

import os
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from typing import Any, TypeVar

T = TypeVar("T")

_lock = threading.Lock()
_pool: ThreadPoolExecutor | None = None
_pool_size = 0
_setting: int | None = None
_local = threading.local()  # .limit: the calling thread's own (limited)


def _available() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count() or 1


def threads() -> int:
    """The number of threads an evaluation in the calling thread may use (at least 1)."""
    own = getattr(_local, "limit", None)
    if own is not None:
        return own
    if _setting is not None:
        return _setting
    env = os.environ.get("PERSISTMON_THREADS", "").strip()
    if env:
        try:
            n = int(env)
        except ValueError:
            n = 0
        if n < 1:
            raise ValueError(f"PERSISTMON_THREADS must be an integer >= 1 (got {env!r})")
        return n
    return max(1, _available())


def _check(n: int | None) -> None:
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
        raise ValueError(f"threads must be an integer >= 1 or None (got {n!r})")


def set_threads(n: int | None) -> int | None:
    """Use ``n`` threads per evaluation, in every thread of the process (``None``: back to
    the default); returns the previous setting. One thread runs everything in the calling
    thread."""
    global _setting
    _check(n)
    previous, _setting = _setting, n
    return previous


@contextmanager
def limited(n: int | None) -> Iterator[None]:
    """``n`` threads per evaluation for the duration of a ``with`` block, in the calling
    thread only (``None``: the process' setting)."""
    _check(n)
    previous = getattr(_local, "limit", None)
    _local.limit = n
    try:
        yield
    finally:
        _local.limit = previous


def _get_pool(size: int) -> ThreadPoolExecutor:
    """A pool of at least ``size`` threads. A smaller one is replaced, not shut down (a caller
    may be about to submit to it); its idle threads end once it is collected."""
    global _pool, _pool_size
    with _lock:
        if _pool is None or _pool_size < size:
            _pool = ThreadPoolExecutor(max_workers=size, thread_name_prefix="persistmon")
            _pool_size = size
        return _pool


def _forget_pool() -> None:  # a forked child has none of the parent's threads
    global _pool, _pool_size, _lock
    _pool = None
    _pool_size = 0
    _lock = threading.Lock()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_forget_pool)


def run_each(fn: Callable[..., T], jobs: Sequence[tuple[Any, ...]]) -> list[T]:
    """``[fn(*job) for job in jobs]``, the jobs shared out over up to :func:`threads` threads
    (the calling thread one of them). Every job runs; if any raised, the first such exception
    in job order is raised."""
    n = min(threads(), len(jobs))
    if n <= 1:
        return [fn(*job) for job in jobs]
    results: list[Any] = [None] * len(jobs)
    errors: list[BaseException | None] = [None] * len(jobs)
    cond = threading.Condition()
    state = {"next": 0, "running": 0, "stop": False}

    def work() -> None:
        while True:
            with cond:
                i = state["next"]
                if state["stop"] or i >= len(jobs):
                    return
                state["next"] = i + 1
                state["running"] += 1
            try:
                results[i] = fn(*jobs[i])
            except Exception as exc:  # noqa: BLE001 - re-raised below, in job order
                errors[i] = exc
            finally:
                with cond:
                    state["running"] -= 1
                    if not state["running"]:
                        cond.notify_all()

    pool = _get_pool(n - 1)
    for _ in range(n - 1):
        pool.submit(work)
    try:
        work()
    finally:
        # wait for the jobs, not the helpers: one that wakes after the caller took every job
        # finds none; and never return (not even on Ctrl-C) while a job still runs: the
        # jobs write the caller's arrays
        with cond:
            state["stop"] = True
            while state["running"]:
                cond.wait()
    for exc in errors:
        if exc is not None:
            raise exc
    return results
