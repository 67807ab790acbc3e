"""bench/readme_tables.py: the README's measured tables are marked, and the script finds,
splices and reports them correctly (its runs are the benchmarks themselves, not run here)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


@pytest.fixture(scope="module")
def rt():
    path = ROOT / "bench" / "readme_tables.py"
    spec = importlib.util.spec_from_file_location("readme_tables", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["readme_tables"] = mod
    spec.loader.exec_module(mod)
    return mod


def test_every_marked_table_has_a_command_and_every_command_a_table(rt):
    marked = rt.markers((ROOT / "README.md").read_text())
    assert sorted(marked) == sorted(t.name for t in rt.TABLES)
    assert rt.main(["--check"]) == 0


def test_markdown_tables_are_found_in_order_and_prose_is_not(rt):
    out = "load 0.5\n| a | b |\n|---|---|\n| 1 | 2 |\n\nsome text | not a table\n| c |\n|---|\n"
    tables = rt.markdown_tables(out)
    assert tables == ["| a | b |\n|---|---|\n| 1 | 2 |", "| c |\n|---|"]


def test_unpaired_or_crossed_markers_are_errors(rt):
    with pytest.raises(ValueError, match="not closed"):
        rt.markers("<!-- table a -->\n| x |")
    with pytest.raises(ValueError, match="closes"):
        rt.markers("<!-- table a -->\n<!-- /table b -->")
    with pytest.raises(ValueError, match="not closed before"):
        rt.markers("<!-- table a -->\n<!-- table b -->\n<!-- /table b -->")


def test_splice_replaces_only_between_its_markers(rt):
    readme = ("intro\n<!-- table a -->\n| old |\n|---|\n<!-- /table a -->\nmiddle\n"
              "<!-- table b -->\n| keep |\n|---|\n<!-- /table b -->\n")
    out = rt.splice(readme, "a", "| new |\n|---|", "*note*")
    assert "| old |" not in out and "| new |\n|---|\n\n*note*\n<!-- /table a -->" in out
    assert out.endswith("<!-- table b -->\n| keep |\n|---|\n<!-- /table b -->\n")
    assert rt.markers(out) == ["a", "b"]
    with pytest.raises(ValueError, match="no markers"):
        rt.splice(readme, "c", "| x |\n|---|", "")


def test_a_run_splices_the_command_table_and_a_failure_keeps_the_old_one(rt, tmp_path,
                                                                          monkeypatch):
    readme = tmp_path / "README.md"
    readme.write_text("<!-- table good -->\n| old |\n|---|\n<!-- /table good -->\n"
                      "<!-- table bad -->\n| old bad |\n|---|\n<!-- /table bad -->\n")
    good = tmp_path / "good.py"
    good.write_text("print('noise')\nprint('| first |\\n|---|')\nprint()\n"
                    "print('| second |\\n|---|\\n| 2 |')\n")
    bad = tmp_path / "bad.py"
    bad.write_text("import sys\nsys.exit('boom')\n")
    monkeypatch.setattr(rt, "TABLES", (rt.Table("good", (str(good),), 1),
                                       rt.Table("bad", (str(bad),), 0)))
    assert rt.main(["--readme", str(readme)]) == 1  # one table failed
    text = readme.read_text()
    assert "| second |\n|---|\n| 2 |" in text and "| first |" not in text
    assert "| old bad |" in text and "| old |" not in text
    assert "regenerates it" in text
