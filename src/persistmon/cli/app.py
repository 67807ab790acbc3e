"""The ``persistmon`` parser and :func:`main`: every user error (a bad scenario, option or
file) prints one line ``persistmon: error: ...`` on stderr and exits with status 2, without a
traceback; Ctrl-C and SIGTERM end the command with 130 and 143."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence

from .. import __version__
from ..errors import DegenerateTrajectoryError, ScenarioError
from ..scenario import default_scenario_path
from . import convert, run, simulate
from .common import UsageError
from .folders import created, remove_created

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports Ctrl-C
EXIT_TERMINATED = 143  # 128 + SIGTERM


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread by :func:`_on_sigterm`. A ``BaseException`` like
    ``KeyboardInterrupt``, so no ``except Exception`` holds it up on its way to :func:`main`
    (and the optimizer ends its worker processes as it passes)."""


def _on_sigterm(signum, frame) -> None:
    raise _Terminated()


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (and exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        # main() prints "persistmon: error: " before it: name only the subcommand here
        command = self.prog.partition(" ")[2]
        raise UsageError(f"{command}: {message}" if command else message)


def build_parser() -> argparse.ArgumentParser:
    """The parser of every command, in the order ``persistmon --help`` lists them."""
    parser = _Parser(
        prog="persistmon",
        description="Plan periodic patrol trajectories for teams of robots that keep watching "
                    "a set of targets (persistent monitoring).",
    )
    parser.add_argument("--version", action="version", version=f"persistmon {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

    run.add_evaluate(sub)
    run.add_optimize(sub)
    run.add_baseline(sub)
    run.add_compare(sub)
    simulate.add_simulate(sub)
    convert.add_export(sub)
    simulate.add_animate(sub)
    convert.add_import(sub)
    return parser


def _where(args: argparse.Namespace | None) -> str:
    """The file whose content a one-line error is about: ``evaluate --params``' result file,
    else the scenario file a command read (``animate``: the result naming it)."""
    if getattr(args, "params", None):
        return str(args.params)
    path = getattr(args, "scenario", None)
    if path is None and getattr(args, "result", None):
        return str(args.result)
    return str(path if path is not None else default_scenario_path())


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (2: bad input, 130: Ctrl-C, 143:
    SIGTERM). SIGTERM is handled like Ctrl-C while it runs (in the main thread)."""
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    created.clear()
    status = 1
    try:
        status = _main(argv)
        return status
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if status != 0:
            remove_created()
        created.clear()


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = None
    try:
        args = parser.parse_args(argv)
        if getattr(args, "quiet", False):  # --quiet: not even the compile notice
            from ..compilation import set_notice

            set_notice(False)
        if getattr(args, "func", None) is None:
            parser.print_help()
            return EXIT_USAGE
        return int(args.func(args))
    except (ScenarioError, UsageError) as exc:
        print(f"persistmon: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except DegenerateTrajectoryError as exc:
        print(f"persistmon: error: {_where(args)}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("persistmon: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except _Terminated:
        print("persistmon: interrupted", file=sys.stderr)
        return EXIT_TERMINATED
    except BrokenPipeError:  # e.g. `persistmon optimize | head`
        sys.stderr.close()
        return 0

