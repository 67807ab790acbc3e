"""Progress on stderr for the command line: a tqdm bar on a terminal, plain lines elsewhere.

Where stderr is not a terminal (a logged run, CI, a notebook) a bar's carriage returns are
noise, so the reporters print whole lines instead: one when a start (or a compared method)
finishes, and at most one every :data:`INTERVAL` seconds in between. Only the command line
uses this module; the numerical core reports through callbacks and never imports it.
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from typing import Any, TextIO

#: the least number of seconds between two plain status lines (finished starts aside)
INTERVAL = 5.0


def is_terminal(stream: TextIO) -> bool:
    """Whether ``stream`` is an interactive terminal (a closed or odd stream is not)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):
        return False


def _j(value: float) -> str:
    return f"{value:.6g}"


class _Output:
    """Where the lines and the bar go: tqdm on a terminal, whole lines elsewhere."""

    def __init__(self, stream: TextIO | None, terminal: bool | None, total: int | None,
                 desc: str, unit: str):
        self.stream = sys.stderr if stream is None else stream
        self.terminal = is_terminal(self.stream) if terminal is None else terminal
        self.bar: Any = None
        if self.terminal:
            from tqdm import tqdm

            self.bar = tqdm(total=total, desc=desc, unit=unit, file=self.stream, leave=False,
                            dynamic_ncols=True, mininterval=0.2)

    def line(self, text: str) -> None:
        """A whole line, above the bar if there is one."""
        if self.bar is not None:
            self.bar.write(text, file=self.stream)
        else:
            self.stream.write(text + "\n")
            self.stream.flush()

    def status(self, text: str) -> None:
        """The bar's trailing text (terminal only; tqdm limits how often it redraws)."""
        if self.bar is not None:
            self.bar.set_postfix_str(text, refresh=False)
            self.bar.update(0)

    def advance(self, text: str) -> None:
        if self.bar is not None:
            self.bar.set_postfix_str(text, refresh=False)
            self.bar.update(1)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


class StartsProgress:
    """The ``callback`` of :func:`persistmon.optimize.optimize`: a bar over the starts on a
    terminal, else lines such as ``start 3/8 done: J 812.4, best so far 754.8``.

    It is called with a ``Progress`` after every iteration of an in-process run (a start is
    done when the next one begins, or when the run ends) or once per finished start of a
    parallel run (stage ``"done"``). Use it as a context manager: the last start is reported
    done only when the run returns normally.

    Args:
        starts: how many starts the run has.
        stream: where to write (default: ``sys.stderr``).
        terminal: force the bar (True) or the lines (False); default: ``stream.isatty()``.
        interval: the least seconds between two plain status lines.
        clock: a monotonic clock in seconds (a test gives its own).
    """

    def __init__(self, starts: int, stream: TextIO | None = None, *,
                 terminal: bool | None = None, interval: float = INTERVAL,
                 clock: Callable[[], float] = time.monotonic):
        self.starts = max(int(starts), 1)
        self.interval = float(interval)
        self.clock = clock
        self.best = math.inf
        self.done: set[int] = set()
        self.current: Any = None  # the last iteration's Progress of the running start
        self.out = _Output(stream, terminal, self.starts, "optimize", "start")
        self.last_line = clock()

    def __enter__(self) -> StartsProgress:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(finished=exc_type is None)

    def _of(self, start: int) -> str:
        return f"start {start + 1}/{max(self.starts, start + 1)}"

    def __call__(self, p: Any) -> None:
        running = self.current
        if running is not None and running.start != p.start:
            self._finish(running)
        if p.stage == "done":  # a parallel run: one call per finished start
            self.current = None
            self._finish(p)
            return
        self.current = p
        best = f", best so far {_j(self.best)}" if self.done else ""
        self.out.status(f"start {p.start + 1} it {p.iteration} J {_j(p.cost)}{best}")
        now = self.clock()
        if not self.out.terminal and now - self.last_line >= self.interval:
            self.last_line = now
            stage = f", {p.stage}" if p.stage else ""
            self.out.line(f"{self._of(p.start)} iteration {p.iteration}: J {_j(p.cost)}, "
                          f"|grad| {p.gradient_norm:.3g}{stage}{best}")

    def _finish(self, p: Any) -> None:
        if p.start in self.done:
            return
        self.done.add(p.start)
        self.best = min(self.best, p.cost)
        label = getattr(p, "label", "")
        text = (f"{self._of(p.start)} done: J {_j(p.cost)}{f' ({label})' if label else ''}, "
                f"best so far {_j(self.best)}")
        self.last_line = self.clock()
        if self.out.terminal:
            self.out.advance(f"best J {_j(self.best)}")
        else:
            self.out.line(text)

    def close(self, finished: bool = True) -> None:
        """End the display; ``finished``: the run returned, so the running start is done."""
        if finished and self.current is not None:
            self._finish(self.current)
        self.current = None
        self.out.close()


class StepsProgress:
    """Progress over named steps (the methods of ``compare``): a bar on a terminal, else a
    line as each step finishes, ``compare 3/12 done: lbfgsb (4.2 s)``.

    Call it with each step's name as the step begins; :meth:`close` ends the last one.
    """

    def __init__(self, total: int, desc: str, stream: TextIO | None = None, *,
                 terminal: bool | None = None, clock: Callable[[], float] = time.monotonic):
        self.total = max(int(total), 1)
        self.desc = desc
        self.clock = clock
        self.count = 0
        self.name: str | None = None
        self.began = clock()
        self.out = _Output(stream, terminal, self.total, desc, "step")

    def __enter__(self) -> StepsProgress:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close(finished=exc_type is None)

    def __call__(self, name: str) -> None:
        self._finish()
        self.name = name
        self.began = self.clock()
        self.out.status(f"running {name}")

    def _finish(self) -> None:
        if self.name is None:
            return
        self.count += 1
        text = (f"{self.desc} {self.count}/{max(self.total, self.count)} done: {self.name} "
                f"({self.clock() - self.began:.1f} s)")
        if self.out.terminal:
            self.out.advance(f"{self.name} done")
        else:
            self.out.line(text)
        self.name = None

    def close(self, finished: bool = True) -> None:
        if finished:
            self._finish()
        self.name = None
        self.out.close()


class Messages:
    """Whole lines (the re-plans of ``simulate``), kept clear of any bar: a callable taking
    one message."""

    def __init__(self, stream: TextIO | None = None):
        self.stream = stream

    def __call__(self, text: str) -> None:
        stream = sys.stderr if self.stream is None else self.stream
        stream.write(text + "\n")
        stream.flush()
