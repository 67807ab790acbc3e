"""A persistmon plug-in, outside the package, for tests/test_plugins.py.

Each plug-in is a module of its own, named by an entry point in
``../persistmon_testplugin-0.1.dist-info/entry_points.txt`` (what ``pip install`` would write
from a ``[project.entry-points."persistmon.families"]`` table): with ``tests/plugins`` on
``sys.path`` (or ``PYTHONPATH``) ``importlib.metadata`` finds them, and persistmon loads each
one the first time its name is asked for. This file imports none of them.
"""
