"""Test-session settings shared by every test module."""

import os

# The one-line "compiling the numerical kernels" notice goes to stderr on a cold numba cache
# (a fresh clone in CI). Tests that count a command's stderr lines would see it depending on
# which test compiled first; tests/test_compilation.py turns it back on where it is tested.
os.environ["PERSISTMON_COMPILE_NOTICE"] = "0"
