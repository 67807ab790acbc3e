"""Every package the code and the tests import is one the project's own files install.

CI once passed only because JAX had been installed by hand on its machine. This test reads
every import in ``src/`` and ``tests/``, maps each third-party module to the distribution that
provides it, and asserts that the distribution is a runtime dependency or a ``test`` extra of
``pyproject.toml``, or something those pull in.
"""

from __future__ import annotations

import ast
import re
import sys
import tomllib
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _norm(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _requirement(text: str) -> tuple[str, set[str], str]:
    """(name, extras, marker) of a PEP 508 requirement string."""
    m = re.match(r"\s*([A-Za-z0-9_.-]+)\s*(\[([^\]]*)\])?", text)
    assert m, text
    extras = {e.strip() for e in (m.group(3) or "").split(",") if e.strip()}
    marker = text.split(";", 1)[1] if ";" in text else ""
    return m.group(1), extras, marker


def _closure(roots: list[str]) -> set[str]:
    """The distributions ``roots`` install, with what they require (extras followed)."""
    seen: set[str] = set()
    todo = [_requirement(r)[:2] for r in roots]
    while todo:
        name, extras = todo.pop()
        key = _norm(name)
        if key in seen:
            continue
        seen.add(key)
        try:
            dist = metadata.distribution(name)
        except metadata.PackageNotFoundError:
            continue
        for req in dist.requires or []:
            sub, sub_extras, marker = _requirement(req)
            wanted = re.search(r"extra\s*==\s*['\"]([^'\"]+)['\"]", marker)
            if wanted and wanted.group(1) not in extras:
                continue
            todo.append((sub, sub_extras))
    return seen


def _imported_modules(folder: Path) -> set[str]:
    names: set[str] = set()
    for path in folder.rglob("*.py"):
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
    return names


def test_every_import_is_installed_by_the_project():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    declared = _closure(project["dependencies"] + project["optional-dependencies"]["test"])
    providers = metadata.packages_distributions()
    local = {"persistmon", "conftest"} | {p.stem for p in (ROOT / "tests").glob("*.py")}
    missing = {}
    for module in sorted(_imported_modules(ROOT / "src") | _imported_modules(ROOT / "tests")):
        if module in sys.stdlib_module_names or module in local or module == "__future__":
            continue
        dists = providers.get(module)
        if not dists:
            missing[module] = "not installed"
        elif not any(_norm(d) in declared for d in dists):
            missing[module] = f"provided by {', '.join(dists)}, not in pyproject.toml"
    assert not missing, missing


def test_closure_follows_extras():
    """The check itself: dask[distributed] brings distributed, plain dask does not."""
    try:
        metadata.distribution("dask")
    except metadata.PackageNotFoundError:  # pragma: no cover - dask is a test dependency
        pytest.fail("dask is a test dependency and must be installed")
    assert "distributed" in _closure(["dask[distributed]"])
    assert "distributed" not in _closure(["dask"])
