"""Test-session settings shared by every test module."""

import os
import sys
from pathlib import Path

import pytest

# The one-line "compiling the numerical kernels" notice goes to stderr on a cold numba cache
# (a fresh clone in CI). Tests that count a command's stderr lines would see it depending on
# which test compiled first; tests/test_compilation.py turns it back on where it is tested.
os.environ["PERSISTMON_COMPILE_NOTICE"] = "0"


# -- the test plug-in package (tests/plugins) ---------------------------------------------------
PLUGINS = Path(__file__).parent / "plugins"


@pytest.fixture(scope="module")
def plugin_path():
    """``tests/plugins`` on ``sys.path`` and on ``PYTHONPATH`` (for subprocesses and worker
    processes): ``importlib.metadata`` then finds the test plug-in's entry points
    (``persistmon_testplugin-0.1.dist-info``) with no installation. Afterwards the registries
    and ``sys.modules`` forget the plug-in, so other tests see only the built-ins."""
    from persistmon import plugins

    registries = plugins.registries()
    before = [set(r.known()) for r in registries]
    with pytest.MonkeyPatch.context() as mp:
        mp.syspath_prepend(str(PLUGINS))
        mp.setenv("PYTHONPATH", os.pathsep.join(
            [str(PLUGINS), *filter(None, [os.environ.get("PYTHONPATH")])]))
        yield PLUGINS
    for registry, names in zip(registries, before, strict=True):
        for name in set(registry.known()) - names:
            del registry[name]
    for module in [m for m in sys.modules if m.split(".")[0] == "persistmon_testplugin"]:
        del sys.modules[module]
