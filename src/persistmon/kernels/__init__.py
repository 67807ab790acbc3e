"""The compiled kernels of :mod:`persistmon.uncertainty`: J, Q, the forward pass' records and
the reverse pass.

* :mod:`~persistmon.kernels.reference` -- the plain loops over every (step, target, agent):
  the readable specification, which the tests hold the fast kernels against;
* :mod:`~persistmon.kernels.grid` -- the fast forward pass for static targets (culling grid,
  Q stepped only where a target is detected);
* :mod:`~persistmon.kernels.reverse` -- the reverse pass over the records.

The kernels inline the detection models (:mod:`persistmon.sensing`), the line of sight
(:mod:`persistmon.polygons`) and each other, while numba's cache checks only a kernel's own
file: :func:`salt` makes it stale when any of those files changes.
"""

from __future__ import annotations

import hashlib
from pathlib import Path

from ..polygons import models_and_shapes_digest
from ..sensing import salt_cache

_HERE = Path(__file__).parent


def digest() -> str:
    """The digest of every file the kernels compile in: sensing.py, polygons.py and this
    package's modules."""
    h = hashlib.sha256(models_and_shapes_digest().encode())
    for f in sorted(_HERE.glob("*.py")):
        h.update(f.read_bytes())
    return h.hexdigest()


def salt(*dispatchers) -> None:
    """Salt the cache of ``dispatchers`` with :func:`digest`."""
    salt_cache(dispatchers, digest())
