"""Ctrl-C and SIGTERM stop a multi-start run at once: real signals to a real CLI process with
two worker processes.

Each test starts ``python -m persistmon ... --workers 2`` in its own session, waits until
both worker processes exist and ignore SIGINT (so the signal reaches a running pool), sends
the signal, and checks: exit status 130 (SIGINT) or 143 (SIGTERM) within 2 s of the signal
(the one timed assertion, required by issue 12), no process of the run's process group left,
nothing in the output folder, and ``persistmon: interrupted`` on stderr without a traceback.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

#: how long the process may take from the signal to its exit (issue 12)
EXIT_WITHIN = 2.0
#: how long the run may take to start its workers (imports, tour starts) on a busy machine
STARTUP = 180.0


def _children(pid: int) -> list[int]:
    """The child processes of ``pid`` (every thread's, from /proc)."""
    kids: list[int] = []
    try:
        tasks = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return kids
    for task in tasks:
        try:
            with open(f"/proc/{pid}/task/{task}/children") as fh:
                kids += [int(k) for k in fh.read().split()]
        except OSError:
            pass
    return kids


def _ignores_sigint(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/status") as fh:
            for line in fh:
                if line.startswith("SigIgn:"):
                    return bool(int(line.split()[1], 16) >> (signal.SIGINT - 1) & 1)
    except OSError:
        pass
    return False


def _group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


def _run_and_signal(tmp_path: Path, command: list[str], sig: int, to_group: bool):
    out = tmp_path / "run"
    err_path, out_path = tmp_path / "stderr.txt", tmp_path / "stdout.txt"
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(filter(None, [str(SRC), env.get("PYTHONPATH")]))
    with open(err_path, "wb") as err, open(out_path, "wb") as stdout:
        proc = subprocess.Popen(
            [sys.executable, "-m", "persistmon", *command, "--workers", "2", "--quiet",
             "--out", str(out)],
            stdout=stdout, stderr=err, env=env, cwd=tmp_path, start_new_session=True)
    try:
        deadline = time.monotonic() + STARTUP
        while True:
            assert proc.poll() is None, (
                f"the run ended (status {proc.returncode}) before its workers were seen: "
                f"{err_path.read_text()}")
            workers = _children(proc.pid)
            if len(workers) >= 2 and all(_ignores_sigint(w) for w in workers):
                break
            assert time.monotonic() < deadline, "no two workers ignoring SIGINT appeared"
            time.sleep(0.05)
        if to_group:
            os.killpg(proc.pid, sig)
        else:
            os.kill(proc.pid, sig)
        sent = time.monotonic()
        status = proc.wait(timeout=60)
        elapsed = time.monotonic() - sent
    finally:
        if proc.poll() is None:  # a failed test leaves nothing running
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    # the workers end before the parent: the group empties at once (orphaned zombies are
    # reaped by init a moment later)
    for _ in range(100):
        if not _group_alive(proc.pid):
            break
        time.sleep(0.02)
    return status, elapsed, workers, out, err_path.read_text(), proc.pid


def _check(tmp_path, command, sig, to_group, expected):
    status, elapsed, workers, out, stderr, pgid = _run_and_signal(tmp_path, command, sig,
                                                                  to_group)
    assert status == expected, stderr
    assert "Traceback" not in stderr, stderr
    assert stderr.strip().splitlines()[-1] == "persistmon: interrupted", stderr
    assert elapsed < EXIT_WITHIN, f"exited {elapsed:.2f} s after the signal"
    assert not _group_alive(pgid), "a process of the run survived it"
    for w in workers:
        assert not os.path.exists(f"/proc/{w}") or _state(w) == "Z", f"worker {w} survived"
    left = sorted(p.name for p in out.rglob("*")) if out.exists() else []
    assert left == [], f"the interrupted run left {left} in its output folder"


def _state(pid: int) -> str:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0]
    except OSError:
        return "gone"


#: the embedded scenario with more starts than two workers finish in seconds
OPTIMIZE = ["optimize", "--starts", "16"]


@pytest.mark.slow
def test_sigint_to_the_process_stops_a_two_worker_optimize(tmp_path):
    _check(tmp_path, OPTIMIZE, signal.SIGINT, False, 130)


@pytest.mark.slow
def test_sigint_to_the_process_group_stops_a_two_worker_optimize(tmp_path):
    # what Ctrl-C in a terminal does: every worker gets SIGINT too, and prints nothing
    _check(tmp_path, OPTIMIZE, signal.SIGINT, True, 130)


@pytest.mark.slow
def test_sigterm_stops_a_two_worker_optimize(tmp_path):
    _check(tmp_path, OPTIMIZE, signal.SIGTERM, False, 143)


@pytest.mark.slow
def test_sigterm_to_the_process_group_stops_a_two_worker_optimize(tmp_path):
    _check(tmp_path, OPTIMIZE, signal.SIGTERM, True, 143)


@pytest.mark.slow
def test_sigint_stops_a_two_worker_compare(tmp_path):
    _check(tmp_path, ["compare", "--methods", "default"], signal.SIGINT, True, 130)


@pytest.mark.slow
def test_sigterm_stops_a_two_worker_simulate(tmp_path):
    _check(tmp_path, ["simulate", "--no-animation", "--starts", "16"], signal.SIGTERM, False,
           143)
