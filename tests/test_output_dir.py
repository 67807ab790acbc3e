"""Output folders are checked before any work, and a scenario's name never writes outside
``runs/`` (issue 12)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

import persistmon.compare
import persistmon.online
import persistmon.optimize
import persistmon.plotting
from persistmon.cli import _output_dir, main, safe_folder_name

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SINGLE = str(EXAMPLES / "thesis-single-agent.toml")

# -- the folder name made from a scenario's name -----------------------------------------------


@pytest.mark.parametrize("name, expected", [
    ("thesis-multi-agent", "thesis-multi-agent"),
    ("../x", "x"),
    ("../../etc", "etc"),
    ("/etc/passwd", "etc-passwd"),
    ("a b/c\\d", "a-b-c-d"),
    ("..", "scenario"),
    (".", "scenario"),
    ("", "scenario"),
    ("///", "scenario"),
    (".hidden", "hidden"),
    ("-rf", "rf"),
    ("v1.2_final", "v1.2_final"),
    ("été 2026", "t-2026"),
])
def test_safe_folder_name(name, expected):
    assert safe_folder_name(name) == expected


@given(st.text(max_size=300))
def test_safe_folder_name_is_always_one_plain_folder_inside_runs(name):
    safe = safe_folder_name(name)
    assert re.fullmatch(r"[A-Za-z0-9._-]{1,100}", safe)
    assert safe not in (".", "..")
    assert not safe.startswith((".", "-"))
    runs = Path("/base/runs")
    assert (runs / safe).resolve().parent == runs


def _scenario_named(tmp_path: Path, name: str) -> Path:
    text = Path(SINGLE).read_text()
    text = re.sub(r'^name = ".*"$', f'name = "{name}"', text, flags=re.M)
    assert f'name = "{name}"' in text
    path = tmp_path / "scenario.toml"
    path.write_text(text)
    return path


def test_a_name_with_dots_and_slashes_writes_inside_runs(tmp_path, monkeypatch):
    path = _scenario_named(tmp_path, "../../escape")
    work = tmp_path / "a" / "b"
    work.mkdir(parents=True)
    monkeypatch.chdir(work)
    assert main(["baseline", str(path), "--kind", "tsp"]) == 0
    assert (work / "runs" / "escape-tsp" / "result.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a", "scenario.toml"]
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["b"]
    assert sorted(p.name for p in work.iterdir()) == ["runs"]


def test_an_absolute_name_writes_inside_runs(tmp_path, monkeypatch):
    elsewhere = tmp_path / "elsewhere"
    path = _scenario_named(tmp_path, str(elsewhere))
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    assert main(["baseline", str(path), "--kind", "tsp"]) == 0
    assert not elsewhere.exists()
    (folder,) = (work / "runs").iterdir()
    assert (folder / "result.json").exists()
    assert "/" not in folder.name


# -- the folder is checked, before any work ------------------------------------------------------


def test_output_dir_makes_the_folder_and_leaves_no_probe(tmp_path):
    out = tmp_path / "new" / "deeper"
    assert _output_dir(out, given=True) == out
    assert out.is_dir()
    assert list(out.iterdir()) == []


@pytest.fixture
def no_work(monkeypatch):
    """Every command's work fails the test if it starts: the checks must come first."""

    def refuse(*args, **kwargs):
        raise AssertionError("the command computed before checking --out")

    for module, name in [(persistmon.optimize, "optimize"), (persistmon.compare, "baseline"),
                         (persistmon.compare, "compare"), (persistmon.online, "simulate"),
                         (persistmon.plotting, "animate")]:
        monkeypatch.setattr(module, name, refuse)


def _bad_outs(tmp_path: Path) -> list[tuple[str, str]]:
    """(--out, a word the reason must contain) for folders that cannot be made."""
    a_file = tmp_path / "a-file.txt"
    a_file.write_text("not a folder")
    return [("/proc/pm", "No such file"),
            (str(a_file / "under"), "is a file"),
            (str(a_file), "is a file"),
            ("/proc", "cannot write")]


def _one_error_line(capsys, *words: str) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert "Traceback" not in captured.err
    assert lines[0].startswith("persistmon: error: ")
    for word in words:
        assert word in lines[0], lines[0]
    assert captured.out == ""
    return lines[0]


@pytest.mark.parametrize("command", [
    ["optimize", SINGLE, "--workers", "1", "--quiet"],
    ["baseline", SINGLE],
    ["compare", SINGLE, "--quiet"],
    ["simulate", SINGLE, "--quiet"],
])
def test_an_unwritable_out_fails_at_once(tmp_path, capsys, no_work, command):
    for out, reason in _bad_outs(tmp_path):
        assert main([*command, "--out", out]) == 2
        _one_error_line(capsys, f"--out {out}:", reason)


def test_animate_out_must_be_a_writable_file(tmp_path, capsys, no_work):
    result = tmp_path / "result.json"  # never read: the --out check comes first
    a_file = tmp_path / "a-file.txt"
    a_file.write_text("not a folder")
    folder = tmp_path / "folder.gif"
    folder.mkdir()
    for out, reason in [(str(folder), "is a folder"),
                        (str(a_file / "x.gif"), "is a file"),
                        ("/proc/pm/x.gif", "No such file"),
                        ("/proc/x.gif", "cannot write")]:
        assert main(["animate", str(result), "--out", out]) == 2
        _one_error_line(capsys, f"--out {out}:", reason)


def test_animate_default_out_next_to_the_result_is_checked(tmp_path, capsys, no_work):
    a_file = tmp_path / "a-file.txt"
    a_file.write_text("not a folder")
    assert main(["animate", str(a_file / "result.json")]) == 2
    _one_error_line(capsys, "--out", str(a_file / "mission.gif"), "is a file")


def test_a_failed_run_removes_the_folders_it_made(tmp_path, monkeypatch, capsys):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(persistmon.compare, "baseline", interrupted)
    out = tmp_path / "new" / "deeper"
    assert main(["baseline", SINGLE, "--out", str(out)]) == 130
    assert capsys.readouterr().err.strip() == "persistmon: interrupted"
    assert list(tmp_path.iterdir()) == []
    # a folder that was there before is kept
    existing = tmp_path / "existing"
    existing.mkdir()
    assert main(["baseline", SINGLE, "--out", str(existing / "sub")]) == 130
    assert list(tmp_path.iterdir()) == [existing]
    assert list(existing.iterdir()) == []
