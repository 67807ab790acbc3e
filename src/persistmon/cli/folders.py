"""Output folders: made and proved writable before any work, removed again if a failed
command leaves them empty."""

from __future__ import annotations

import argparse
import os
import re
import tempfile
from pathlib import Path

from ..scenario import Scenario
from .common import UsageError


def safe_folder_name(name: str) -> str:
    """A folder name made from a scenario's ``name`` (``runs/<name>`` without ``--out``):
    letters, digits, ``.``, ``_`` and ``-`` are kept, every run of other characters (``/``
    among them) becomes one ``-``, and leading or trailing ``.`` and ``-`` are dropped, so the
    name is never empty, ``.``, ``..``, hidden or a path outside ``runs/``; at most 100
    characters; ``"scenario"`` if nothing is left."""
    text = re.sub(r"[^A-Za-z0-9._-]+", "-", name).strip(".-")[:100].strip(".-")
    return text or "scenario"


#: folders :func:`output_dir` created in this run, parents first (removed again by
#: :func:`main` if the command fails and leaves them empty)
created: list[Path] = []


def output_dir(path: Path, *, given: bool, file: str | None = None) -> Path:
    """Make the output folder ``path`` and prove a file can be written there (a probe file
    written and removed), before any work is done; otherwise a :class:`UsageError` of one line
    naming ``--out`` (``given``: the user's; else the default), the path and the reason.
    ``file``: the file the user named with ``--out`` (``animate``) whose folder ``path`` is."""
    shown = file if file is not None else str(path)
    where = f"--out {shown}" if given else f"{shown} (the default --out)"
    if file is not None and Path(file).is_dir():
        raise UsageError(f"{where}: is a folder, give the name of the file to write")
    the_folder = "the folder" if file is None else f"its folder {path}"
    missing = []
    for folder in (path, *path.parents):
        if folder.is_dir():
            break
        if folder.exists() or folder.is_symlink():  # a file, or a dangling link
            if folder == path and file is None:
                raise UsageError(f"{where}: is a file, not a folder")
            kind = "a broken link" if not folder.exists() else "a file"
            raise UsageError(f"{where}: cannot make {the_folder}: {folder} is {kind}, "
                             "not a folder")
        missing.append(folder)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{where}: cannot make {the_folder}: {exc.strerror or exc}") from None
    created.extend(reversed(missing))
    try:
        fd, probe = tempfile.mkstemp(prefix=".persistmon-probe-", dir=path)
    except OSError as exc:
        raise UsageError(f"{where}: cannot write a file in {path}: {exc.strerror or exc}"
                         ) from None
    try:
        os.close(fd)
    finally:
        os.unlink(probe)
    return path


def run_folder(args: argparse.Namespace, scn: Scenario, suffix: str = "") -> Path:
    """The output folder of a command: ``--out``, else ``runs/<safe name><suffix>``, checked
    by :func:`output_dir`."""
    if args.out:
        return output_dir(Path(args.out), given=True)
    return output_dir(Path("runs") / f"{safe_folder_name(scn.name)}{suffix}", given=False)


def remove_created() -> None:
    """Remove the folders :func:`output_dir` made that are still empty (a failed run)."""
    while created:
        try:
            created.pop().rmdir()
        except OSError:  # not empty (a result was written), or gone
            pass

