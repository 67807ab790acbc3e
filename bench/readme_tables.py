"""Regenerate the README's measured tables, all at one commit, by one command.

Every measured table in README.md sits between two markers::

    <!-- table NAME -->
    | ... |
    <!-- /table NAME -->

and :data:`TABLES` says which command prints it (the ``index``-th markdown table of the
command's standard output). This script runs the commands (all of them, or those named with
``--only``), puts each table between its markers with a line saying the commit and the
command, and writes README.md atomically. A table whose command fails is left as it was, and
the script says so and exits 1.

    python bench/readme_tables.py                 # every table (about an hour on 2 idle cores)
    python bench/readme_tables.py --only kernels  # one table
    python bench/readme_tables.py --list          # the tables, their commands and markers
    python bench/readme_tables.py --check         # markers and TABLES agree (no runs)

The times in the tables depend on the machine and its load; the commands print the load
average they ran at.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


@dataclass(frozen=True)
class Table:
    """A README table: the command (run from the repository's root) that prints it, as the
    ``index``-th markdown table of its standard output."""

    name: str
    command: tuple[str, ...]
    index: int = 0
    about: str = ""


#: the thesis reproduction (its figures into docs/ too); three tables of one run
THESIS = ("examples/reproduce_thesis.py", "{tmp}/thesis", "--docs", "docs")

#: the geographic search-and-rescue mission end to end (its pictures into docs/ too)
GEO = ("examples/search_and_rescue_geo.py", "{tmp}/geo", "--docs", "docs")

#: the README's measured tables, in the order they appear there
TABLES = (
    Table("thesis", THESIS, 0,
          "chapter 5's experiments: the thesis' method, the default and the TSP patrol"),
    Table("thesis-5.1-methods", THESIS, 1, "every method on 5.1 (the same run as 'thesis')"),
    Table("thesis-5.3-methods", THESIS, 2, "every method on 5.3 (the same run as 'thesis')"),
    Table("search-and-rescue", ("-m", "persistmon", "compare", "examples/search-and-rescue.toml",
                                "--quiet", "--out", "{tmp}/sar", "--methods",
                                "tsp,tsp-partitioned,lawnmower,grid-planner,gd-normalized,"
                                "lbfgsb,cmaes,default"), 0,
          "every method on the search-and-rescue example"),
    Table("search-and-rescue-geo", GEO, 0, "the mission on a map: the default's J"),
    Table("search-and-rescue-geo-drones", GEO, 1, "the mission on a map: what each drone flies"),
    Table("online", ("bench/online.py",), 0, "re-planning in a world the planner does not know"),
    Table("mixed-team", ("examples/mixed_team_comparison.py", "--pictures", "docs"), 0,
          "the mixed team planned with its own sensors against planned as all-linear"),
    Table("kernels", ("bench/cost_gradient.py",), 0, "time of J and its gradient"),
    Table("quality", ("bench/quality.py", "--no-cli"), 0,
          "the default against the thesis' rules and the TSP patrol on seven missions"),
    Table("time-to-plan", ("bench/time_to_plan.py",), 0, "wall time to a plan"),
)

BEGIN = "<!-- table {name} -->"
END = "<!-- /table {name} -->"
_MARKER = re.compile(r"<!-- (/?)table ([\w.-]+) -->")


def markdown_tables(text: str) -> list[str]:
    """The markdown tables of ``text`` (runs of lines that begin with ``|``), in order."""
    tables: list[list[str]] = []
    current: list[str] = []
    for line in text.splitlines():
        if line.lstrip().startswith("|"):
            current.append(line.rstrip())
        elif current:
            tables.append(current)
            current = []
    if current:
        tables.append(current)
    return ["\n".join(t) for t in tables if len(t) >= 2]


def markers(readme: str) -> list[str]:
    """The table names the README marks, in order; ValueError where a marker is unpaired."""
    names: list[str] = []
    open_name: str | None = None
    for m in _MARKER.finditer(readme):
        closing, name = m.group(1) == "/", m.group(2)
        if not closing:
            if open_name is not None:
                raise ValueError(f"table {open_name!r} is not closed before table {name!r}")
            open_name = name
        else:
            if open_name != name:
                raise ValueError(f"'/table {name}' closes {open_name!r}")
            names.append(name)
            open_name = None
    if open_name is not None:
        raise ValueError(f"table {open_name!r} is not closed")
    return names


def splice(readme: str, name: str, table: str, note: str) -> str:
    """``readme`` with the text between ``name``'s markers replaced by ``table`` and
    ``note``."""
    begin, end = BEGIN.format(name=name), END.format(name=name)
    a, b = readme.find(begin), readme.find(end)
    if a < 0 or b < a:
        raise ValueError(f"README has no markers for table {name!r}")
    return readme[:a + len(begin)] + "\n" + table + "\n\n" + note + "\n" + readme[b:]


def commit() -> str:
    """The commit the tables are measured at (``+`` if the work tree differs from it)."""
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                          capture_output=True, text=True).stdout.strip() or "unknown"
    dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=ROOT,
                           capture_output=True, text=True).stdout.strip()
    return head + ("+" if dirty else "")


def run(table: Table, tmp: str, cache: dict[tuple[str, ...], str]) -> str:
    """The command's standard output (one run per distinct command)."""
    argv = tuple(a.format(tmp=tmp) for a in table.command)
    if argv not in cache:
        print(f"[{table.name}] python {' '.join(argv)}", file=sys.stderr, flush=True)
        out = subprocess.run([sys.executable, *argv], cwd=ROOT, capture_output=True, text=True,
                             env={**os.environ, "PERSISTMON_COMPILE_NOTICE": "0"})
        if out.returncode != 0:
            raise RuntimeError(f"exit {out.returncode}: {out.stderr.strip().splitlines()[-1:]}")
        cache[argv] = out.stdout
    return cache[argv]


def _write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
    os.replace(tmp, path)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", nargs="+", choices=[t.name for t in TABLES], metavar="NAME")
    ap.add_argument("--list", action="store_true", help="list the tables and stop")
    ap.add_argument("--check", action="store_true",
                    help="check that README's markers and TABLES agree, and stop")
    ap.add_argument("--readme", type=Path, default=ROOT / "README.md")
    args = ap.parse_args(argv)
    readme = args.readme.read_text()
    if args.list:
        for t in TABLES:
            print(f"{t.name:18} python {' '.join(t.command)}  (table {t.index}): {t.about}")
        return 0
    marked = markers(readme)
    known = [t.name for t in TABLES]
    if sorted(marked) != sorted(known):
        print(f"README marks {marked}, TABLES has {known}", file=sys.stderr)
        return 1
    if args.check:
        return 0
    at = commit()
    failed = []
    cache: dict[tuple[str, ...], str] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for t in TABLES:
            if args.only and t.name not in args.only:
                continue
            try:
                tables = markdown_tables(run(t, tmp, cache))
                if len(tables) <= t.index:
                    raise RuntimeError(f"printed {len(tables)} table(s), not table {t.index}")
            except RuntimeError as exc:
                print(f"[{t.name}] failed, left as it was: {exc}", file=sys.stderr)
                failed.append(t.name)
                continue
            command = " ".join(a.replace("{tmp}/", "") for a in t.command)
            note = (f"*Measured at commit `{at}` by `python {command}`; "
                    f"`python bench/readme_tables.py --only {t.name}` regenerates it.*")
            readme = splice(readme, t.name, tables[t.index], note)
            _write(args.readme, readme)  # after every table: a later failure keeps it
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
