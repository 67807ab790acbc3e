"""The compile notice (once, and only when a kernel is really compiled), the kernels' disk
cache (a second process compiles nothing), and the cache folder of a user who can write
neither the package nor a home folder."""

from __future__ import annotations

import os
import re
import stat
import subprocess
import sys

import pytest
from numba import njit
from numba.core import config

import persistmon as pm
from persistmon import compilation
from persistmon.scenario import default_scenario_path

LINE = re.compile(r"persistmon: compiling the numerical kernels \(first run only, "
                  r"(about \d+ s|a few seconds)\)\.\.\.\n")


def _fresh_function(module: str):
    def bump(x):
        return x + 1

    bump.__module__ = module
    return njit(bump)


def test_notice_once_when_a_persistmon_kernel_compiles(capsys, monkeypatch):
    monkeypatch.setenv("PERSISTMON_COMPILE_NOTICE", "1")
    _fresh_function("someone_else")(1)
    assert capsys.readouterr().err == ""  # not ours: no notice
    _fresh_function("persistmon._test")(1)
    _fresh_function("persistmon._test")(2.0)
    assert LINE.fullmatch(capsys.readouterr().err)
    assert os.environ["PERSISTMON_COMPILE_NOTICE"] == "0"  # and not in the workers either


def test_notice_off(capsys, monkeypatch):
    monkeypatch.setenv("PERSISTMON_COMPILE_NOTICE", "1")
    compilation.set_notice(False)
    _fresh_function("persistmon._test")(1)
    assert capsys.readouterr().err == ""


@pytest.mark.slow
def test_second_process_compiles_nothing(tmp_path):
    """Every kernel an evaluation uses is loaded from numba's disk cache by a later process
    (the first may compile: the test suite shares the cache folder)."""
    code = ("import persistmon as pm\n"
            "from persistmon.scenario import default_scenario_path\n"
            "scn = pm.load_scenario(default_scenario_path())\n"
            "pm.cost_and_gradient(scn, pm.initial_parameters(scn, seed=0))\n")
    # an empty cache folder of its own: the first process must compile (and say so)
    env = {**os.environ, "PERSISTMON_COMPILE_NOTICE": "1", "NUMBA_CACHE_DIR": str(tmp_path)}
    first = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                           text=True, env=env)
    assert "compiling" in first.stderr
    again = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True,
                           text=True, env=env)
    assert "compiling" not in again.stderr


def test_every_listed_kernel_is_cached_after_an_evaluation():
    """The kernels the notice's estimate counts exist, and once used are on disk."""
    scn = pm.load_scenario(default_scenario_path())
    pm.cost_and_gradient(scn, pm.initial_parameters(scn, seed=0))
    for module, table in compilation.KERNELS.items():
        for name in table:
            kernel = getattr(sys.modules[module], name)
            assert kernel._cache._cache_file._load_index(), f"{module}.{name} is not cached"
    assert compilation.seconds_left() == 0.0
    assert compilation.notice(0.0).endswith("(first run only, a few seconds)...")
    assert f"about {compilation.FIRST_RUN_SECONDS} s" in compilation.notice()


@pytest.fixture
def nowhere(monkeypatch, tmp_path):
    """Neither the package's __pycache__ nor the user's cache folder is writable."""
    monkeypatch.setattr(config, "CACHE_DIR", "")
    monkeypatch.setattr(compilation, "_writable", lambda folder: folder.parent == tmp_path)
    monkeypatch.setattr(compilation.tempfile, "gettempdir", lambda: str(tmp_path))
    return tmp_path


def test_cache_dir_when_nothing_is_writable(nowhere):
    folder = compilation.ensure_cache_dir()
    assert folder is not None and config.CACHE_DIR == folder
    assert os.path.dirname(folder) == str(nowhere)
    assert stat.S_IMODE(os.stat(folder).st_mode) & 0o077 == 0  # private to the user


def test_cache_dir_refuses_a_folder_others_can_write(nowhere):
    uid = os.getuid()
    shared = nowhere / f"persistmon-numba-{uid}"
    shared.mkdir()
    shared.chmod(0o777)
    assert compilation.ensure_cache_dir() is None
    assert config.CACHE_DIR == ""


def test_cache_dir_left_alone_when_numba_has_one(monkeypatch, tmp_path):
    monkeypatch.setattr(config, "CACHE_DIR", str(tmp_path))
    monkeypatch.setattr(compilation, "_writable", lambda folder: False)
    assert compilation.ensure_cache_dir() is None
    assert config.CACHE_DIR == str(tmp_path)
