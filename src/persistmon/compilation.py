"""The numba kernels' on-disk cache, and the one line a first run prints while it compiles.

numba compiles each kernel (``@njit(cache=True)``) on its first call and keeps the machine
code on disk, keyed by the source file's hash: in ``__pycache__`` beside the source when that
folder is writable, else in the user's cache folder (``~/.cache/numba``), or in
``NUMBA_CACHE_DIR`` when it is set. Only the first run compiles (about
:data:`FIRST_RUN_SECONDS` s for the quick start); later processes load the kernels in well
under a second.

numba announces a compilation (event ``numba:compile``) only on a cache miss, after it has
looked on disk, so the notice below appears exactly when a kernel really is compiled.
``PERSISTMON_COMPILE_NOTICE=0`` (or :func:`set_notice`) turns it off.
"""

from __future__ import annotations

import os
import stat
import sys
import tempfile
from pathlib import Path

#: the kernels an evaluation of J and its gradient compiles (the callers; their callees
#: compile with them) and the CPU seconds each took on a first run (numba 0.68, 2 cores at
#: load 4, fresh NUMBA_CACHE_DIR, thesis-multi-agent: 20.9 s of CPU to the first J+grad)
KERNELS = {
    "persistmon.trajectories.fourier_kernels": {"eval_curve": 6.5, "eval_pair": 0.5,
                                                "tangent_panels": 0.9, "vjp_sums": 2.6},
    "persistmon.panels": {"_table": 0.8},
    "persistmon.inversion": {"invert": 2.5},
    "persistmon.pullback": {"pullback_steps": 1.9},
    "persistmon.kernels.grid": {"_pass": 5.2},
    "persistmon.kernels.reverse": {"_reverse": 0.5},
}
#: about what a first run spends compiling (the quick start's kernels)
FIRST_RUN_SECONDS = round(sum(s for table in KERNELS.values() for s in table.values()))


def notice(seconds: float = FIRST_RUN_SECONDS) -> str:
    """The line printed when kernels compile, for about ``seconds`` of compiling left."""
    left = f"about {seconds:.0f} s" if seconds >= 3 else "a few seconds"
    return f"persistmon: compiling the numerical kernels (first run only, {left})..."


_ENV = "PERSISTMON_COMPILE_NOTICE"
_PACKAGE = Path(__file__).resolve().parent
#: the folders whose modules hold cached kernels
_KERNEL_DIRS = (_PACKAGE, _PACKAGE / "trajectories", _PACKAGE / "kernels")


def set_notice(enabled: bool) -> None:
    """Show (or not) the compile notice in this process and the processes it starts."""
    os.environ[_ENV] = "1" if enabled else "0"


def _writable(folder: Path) -> bool:
    """Whether numba can keep its cache in ``folder`` (the test numba itself makes)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
    except OSError:
        return False
    return True


def _private_temp_folder() -> Path | None:
    """A folder of this user's in the temporary folder, or None if that cannot be had safely
    (numba's cache files are pickles: a folder someone else can write is not used)."""
    uid = os.getuid() if hasattr(os, "getuid") else None
    folder = Path(tempfile.gettempdir()) / f"persistmon-numba-{uid if uid is not None else 'user'}"
    try:
        folder.mkdir(mode=0o700, exist_ok=True)
        info = folder.lstat()
    except OSError:
        return None
    if not stat.S_ISDIR(info.st_mode) or info.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        return None
    if uid is not None and info.st_uid != uid:
        return None
    return folder if _writable(folder) else None


def ensure_cache_dir() -> str | None:
    """Point numba at a writable cache folder when it would find none.

    numba falls back from the package's ``__pycache__`` (read-only in a system or shared
    site-packages) to the user's cache folder, and without either it refuses to run the
    kernels ("cannot cache function ... no locator available"). That happens for a user whose
    home is read-only or missing (``nobody``, some containers and CI runners); such a user
    gets a private folder in the temporary folder instead. Returns the folder it set, if any.
    """
    from numba.core import config

    if config.CACHE_DIR or all(_writable(d / "__pycache__") for d in _KERNEL_DIRS):
        return None
    try:
        from numba.misc.appdirs import AppDirs

        if _writable(Path(AppDirs(appname="numba", appauthor=False).user_cache_dir)):
            return None
    except Exception:  # pragma: no cover - numba's private helper moved; fall through
        pass
    folder = _private_temp_folder()
    if folder is None:  # pragma: no cover - nothing writable at all: numba says so itself
        return None
    config.CACHE_DIR = str(folder)
    return config.CACHE_DIR


def seconds_left() -> float:
    """The first-run compile seconds of the :data:`KERNELS` that numba's disk cache does not
    hold yet (an index file whose source hash matches, with at least one compiled version)."""
    left = 0.0
    for module_name, table in KERNELS.items():
        module = sys.modules.get(module_name)
        for name, seconds in table.items():
            kernel = getattr(module, name, None)
            try:
                cached = bool(kernel._cache._cache_file._load_index())
            except Exception:  # not a cached dispatcher (or numba changed): assume it compiles
                cached = kernel is None
            left += 0.0 if cached else seconds
    return left


def _install_notice() -> None:
    from numba.core import event

    class _Notice(event.Listener):
        def on_start(self, ev: event.Event) -> None:
            func = getattr(ev.data.get("dispatcher"), "py_func", None)
            module = getattr(func, "__module__", None) or ""
            if module.partition(".")[0] != __name__.partition(".")[0]:
                return
            if os.environ.get(_ENV, "1") == "0":
                return
            set_notice(False)  # once: here and in the worker processes started later
            stream = sys.stderr
            if stream is not None:
                try:
                    print(notice(seconds_left()), file=stream, flush=True)
                except (OSError, ValueError):  # pragma: no cover - a closed stderr
                    pass

        def on_end(self, ev: event.Event) -> None:
            pass

    event.register("numba:compile", _Notice())


ensure_cache_dir()
_install_notice()
