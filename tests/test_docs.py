"""The documentation the code cites is in the repository, and every cited section exists.

Source comments cite the model by section, ``docs/model.md#<anchor>``; an anchor is the
GitHub anchor of a heading of ``docs/model.md``. The notes the code once cited from outside
the repository (the model and reference-value pages of the project's first sessions) are not
shipped, so no file may cite them.
"""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODEL = ROOT / "docs" / "model.md"
#: where the code and its documentation live
CODE_DIRS = ("src", "tests", "bench", "examples")
#: text files whose citations of docs/model.md are checked besides the code
DOC_FILES = ("README.md", "CHANGELOG.md", "bench/README.md", "docs/model.md")
#: pages outside the repository (spelled in two parts so that this file does not cite them)
OUTSIDE = tuple(name + ".md" for name in ("MODEL", "REFERENCE"))

CITATION = re.compile(r"docs/model\.md#([\w-]+)")
LOCAL_LINK = re.compile(r"\]\(#([\w-]+)\)")


def github_anchor(heading: str) -> str:
    """The anchor GitHub gives a Markdown heading: lower case, punctuation dropped (word
    characters, hyphens and spaces kept), spaces turned into hyphens."""
    text = re.sub(r"`([^`]*)`", r"\1", heading.strip()).lower()
    return re.sub(r"[^\w\- ]", "", text).replace(" ", "-")


def anchors(markdown: str) -> set[str]:
    """The anchors of every heading outside code fences, numbered ``-1``, ``-2``, ... where a
    heading repeats, as GitHub does; and explicit ``<a id="...">`` / ``name`` anchors."""
    seen: dict[str, int] = {}
    out: set[str] = set()
    fenced = False
    for line in markdown.splitlines():
        if line.lstrip().startswith(("```", "~~~")):
            fenced = not fenced
            continue
        match = None if fenced else re.match(r"^#{1,6}\s+(.*?)\s*#*\s*$", line)
        if match:
            base = github_anchor(match.group(1))
            count = seen.get(base, 0)
            seen[base] = count + 1
            out.add(base if count == 0 else f"{base}-{count}")
    out.update(re.findall(r"<a\s+(?:id|name)=\"([^\"]+)\"", markdown))
    return out


def code_files() -> list[Path]:
    files = []
    for name in CODE_DIRS:
        files += [p for p in sorted((ROOT / name).rglob("*")) if p.is_file()
                  and p.suffix in (".py", ".md", ".toml", ".txt") and p != Path(__file__)]
    return files


def test_anchor_rule():
    text = ("# A\n## Mission, targets and agents\n```\n# not a heading\n```\n"
            "## `fly` (eq. 3.18)\n## A\n")
    assert anchors(text) == {"a", "mission-targets-and-agents", "fly-eq-318", "a-1"}


def test_model_has_the_sections_the_code_needs():
    found = anchors(MODEL.read_text(encoding="utf-8"))
    for anchor in ("joint-detection", "discrete-time", "ipa-gradient", "reverse-pass",
                   "position-sensitivity", "errata-to-the-thesis", "reference-values"):
        assert anchor in found


def test_no_citation_of_pages_outside_the_repository():
    hits = []
    for path in code_files():
        for i, line in enumerate(path.read_text(encoding="utf-8", errors="replace").splitlines()):
            hits += [f"{path.relative_to(ROOT)}:{i + 1} cites {name}" for name in OUTSIDE
                     if re.search(rf"(?<![\w/]){re.escape(name)}", line)]
    assert not hits, "; ".join(hits) + " (cite docs/model.md instead)"


def test_every_cited_anchor_exists():
    found = anchors(MODEL.read_text(encoding="utf-8"))
    missing = []
    for path in code_files() + [ROOT / f for f in DOC_FILES if (ROOT / f).exists()]:
        text = path.read_text(encoding="utf-8", errors="replace")
        cited = CITATION.findall(text)
        if path == MODEL:
            cited += LOCAL_LINK.findall(text)
        missing += [f"{path.relative_to(ROOT)}: #{a}" for a in cited if a not in found]
    assert not missing, "anchors not in docs/model.md: " + ", ".join(missing)


def test_the_code_cites_the_model():
    """The source cites docs/model.md (so the check above checks something)."""
    cited = [p for p in (ROOT / "src").rglob("*.py") if CITATION.search(p.read_text())]
    assert len(cited) >= 4
