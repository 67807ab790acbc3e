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
from typing import NamedTuple

import numpy as np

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


class Records(NamedTuple):
    """The forward pass' records, which the reverse pass reads: the in-range (target, agent)
    pairs of every step, ``dP_m/ds_n`` (and ``dP_m/dh_n``) of each, and the clip runs.

    ``pm``/``pn`` ``(cap,)`` int32: the pairs' target and agent, step by step
    (``start[k]:start[k + 1]`` are step k's; ``start`` has K + 2 entries); ``pg`` ``(cap, 2)``
    ``dP_m/ds_n``; ``ph`` ``(cap, 2)`` ``dP_m/dh_n`` or None (no model with heading);
    ``runs`` ``(run_cap, 3)`` and ``head`` ``(M,)`` the clip runs
    (:func:`~persistmon.kernels.reference.close_runs`)."""

    pm: np.ndarray
    pn: np.ndarray
    pg: np.ndarray
    ph: np.ndarray | None
    start: np.ndarray
    runs: np.ndarray
    head: np.ndarray


class Pass(NamedTuple):
    """The forward passes' result (:func:`~persistmon.kernels.grid.grid_pass`,
    :func:`~persistmon.kernels.reference.forward`): J (nan with pairs alone), the records' pair
    and run counts (past the buffers' capacity the caller retries), Q ``(K+1, M)`` if asked
    for (else no rows)."""

    J: float
    count: int
    n_run: int
    Q: np.ndarray
