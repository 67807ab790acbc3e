"""Progress on stderr: plain lines where stderr is not a terminal (one per finished start, at
most one every INTERVAL seconds otherwise), a tqdm bar on a terminal, nothing with --quiet."""

from __future__ import annotations

import io
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from persistmon.optimize import Progress
from persistmon.progress import INTERVAL, StartsProgress, StepsProgress

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
DONE = re.compile(r"^start (\d+)/(\d+) done: J (\S+)(?: \(.*\))?, best so far (\S+)$")
STATUS = re.compile(r"^start (\d+)/(\d+) iteration (\d+): J \S+, \|grad\| \S+")


class Clock:
    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _feed(progress, clock, costs_per_start, step=0.7):
    """An in-process run: every iteration of every start, ``step`` seconds apart."""
    for start, costs in enumerate(costs_per_start):
        for it, cost in enumerate(costs):
            clock.now += step
            progress(Progress(start, it, cost, 1.0, 0.1, "r x1"))


def test_plain_lines_one_per_start_and_rate_limited():
    clock, out = Clock(), io.StringIO()
    costs = [[900.0 - i for i in range(30)], [800.0 - 2 * i for i in range(25)],
             [950.0 - i for i in range(40)]]
    times = []

    class Stamped(io.StringIO):
        def write(self, text):
            times.append(clock.now)
            return out.write(text)

    with StartsProgress(3, Stamped(), terminal=False, interval=INTERVAL, clock=clock) as pr:
        _feed(pr, clock, costs)
    lines = out.getvalue().splitlines()
    done = [DONE.match(line) for line in lines if "done" in line]
    assert [(m.group(1), m.group(2)) for m in done] == [("1", "3"), ("2", "3"), ("3", "3")]
    assert [float(m.group(3)) for m in done] == [c[-1] for c in costs]
    assert [float(m.group(4)) for m in done] == [871.0, 752.0, 752.0]
    status = [line for line in lines if "done" not in line]
    assert status and all(STATUS.match(line) for line in status), status
    # at most one status line per INTERVAL seconds: the run lasted 95 * 0.7 s
    assert len(status) <= (95 * 0.7) / INTERVAL + 1
    stamps = [t for t, line in zip(times, lines, strict=True) if "done" not in line]
    assert all(b - a >= INTERVAL for a, b in zip(stamps, stamps[1:], strict=False))


def test_parallel_done_events_and_unfinished_run():
    out = io.StringIO()
    pr = StartsProgress(4, out, terminal=False, clock=Clock())
    for i, cost in enumerate([5.0, 3.0]):
        pr(Progress(i, 10, cost, 0.0, 0.0, "done"))
    pr(Progress(2, 0, 9.0, 0.0, 0.0, ""))  # a start running when the run is interrupted
    pr.close(finished=False)
    lines = out.getvalue().splitlines()
    assert lines == ["start 1/4 done: J 5, best so far 5", "start 2/4 done: J 3, best so far 3"]


def test_terminal_uses_a_bar_not_lines():
    out = io.StringIO()
    with StartsProgress(2, out, terminal=True) as pr:
        _feed(pr, Clock(), [[3.0, 2.0], [4.0, 1.0]])
    text = out.getvalue()
    assert "optimize" in text and "\r" in text  # tqdm's bar
    assert "done:" not in text


def test_steps_lines():
    clock, out = Clock(), io.StringIO()
    with StepsProgress(3, "compare", out, terminal=False, clock=clock) as pr:
        for name in ("tsp", "lbfgsb", "armijo"):
            pr(name)
            clock.now += 2.5
    assert out.getvalue().splitlines() == ["compare 1/3 done: tsp (2.5 s)",
                                           "compare 2/3 done: lbfgsb (2.5 s)",
                                           "compare 3/3 done: armijo (2.5 s)"]


def _optimize(tmp_path, *extra):
    scenario = tmp_path / "short.toml"
    text = (EXAMPLES / "thesis-multi-agent.toml").read_text()
    scenario.write_text(re.sub(r"(?m)^horizon = .*$", "horizon = 20.0", text))
    argv = [sys.executable, "-m", "persistmon", "optimize", str(scenario), "--out",
            str(tmp_path / "run"), "--starts", "2", "--iterations", "15", "--workers", "1",
            *extra]
    t0 = time.monotonic()
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    return proc, time.monotonic() - t0


@pytest.mark.slow
def test_cli_progress_lines_when_stderr_is_not_a_terminal(tmp_path):
    proc, seconds = _optimize(tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = [line for line in proc.stderr.splitlines()
             if not line.startswith("persistmon: compiling the numerical kernels")]
    done = [DONE.match(line) for line in lines if " done: " in line]
    assert [(m.group(1), m.group(2)) for m in done] == [("1", "2"), ("2", "2")], proc.stderr
    status = [line for line in lines if " done: " not in line]
    assert all(STATUS.match(line) for line in status), proc.stderr
    assert "\r" not in proc.stderr
    assert len(status) <= seconds / INTERVAL + 1
    assert proc.stdout.startswith("scenario")


@pytest.mark.slow
def test_cli_quiet_prints_nothing_on_stderr(tmp_path):
    proc, _ = _optimize(tmp_path, "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert proc.stderr == ""
    assert "J " in proc.stdout


def test_cli_compare_lines_and_quiet(tmp_path, capsys):
    from persistmon.cli import main

    argv = ["compare", "--methods", "tsp,lawnmower", "--out", str(tmp_path / "c")]
    assert main(argv) == 0
    err = capsys.readouterr().err.splitlines()
    assert [re.sub(r"\(\d+\.\d s\)$", "(s)", line) for line in err] == [
        "compare 1/2 done: tsp (s)", "compare 2/2 done: lawnmower (s)"]
    assert main([*argv, "--quiet"]) == 0
    assert capsys.readouterr().err == ""


@pytest.mark.slow
def test_the_core_does_not_import_the_progress_module():
    code = ("import sys, persistmon, persistmon.optimize, persistmon.online, persistmon.compare\n"
            "assert 'persistmon.progress' not in sys.modules and 'tqdm' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)
