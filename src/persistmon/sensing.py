"""Detection models (thesis eq. 3.46 and the joint detection of docs/model.md#joint-detection).

One agent at distance ``D`` from a target detects it with probability
``p(D) = max(0, 1 - D / r)``; agents detect independently, so the joint probability is
``P = 1 - prod_n (1 - p_n) = 1 - prod_n min(1, D_n / r_n)`` (the errata to eq. 3.8).
The compiled loop in :mod:`persistmon.uncertainty` inlines these same formulas; the numpy
versions here are the reference the tests hold it against.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def detection(distance: ArrayLike, radius: ArrayLike) -> NDArray[np.float64]:
    """``p(D) = max(0, 1 - D / r)`` (eq. 3.46)."""
    return np.maximum(0.0, 1.0 - np.asarray(distance, float) / np.asarray(radius, float))


def joint_detection(positions: ArrayLike, targets: ArrayLike,
                    radii: ArrayLike) -> NDArray[np.float64]:
    """``P_m = 1 - prod_n (1 - p_n(w_m, s_n))`` for agent ``positions`` of shape ``(..., N, 2)``
    and ``targets`` ``(M, 2)``; returns shape ``(..., M)``."""
    pos = np.asarray(positions, float)
    tgt = np.asarray(targets, float)
    dist = np.linalg.norm(pos[..., :, None, :] - tgt, axis=-1)  # (..., N, M)
    p = detection(dist, np.asarray(radii, float)[:, None])
    return 1.0 - np.prod(1.0 - p, axis=-2)
