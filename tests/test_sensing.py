"""The numpy detection model, and the compiled kernel held against it."""

from __future__ import annotations

import numpy as np
import pytest

from persistmon.sensing import detection, joint_detection
from persistmon.uncertainty import cost_from_positions


def test_detection_is_one_at_the_target_and_zero_beyond_the_radius():
    np.testing.assert_allclose(detection([0.0, 0.5, 1.0, 2.0], 1.0), [1.0, 0.5, 0.0, 0.0])


def test_joint_detection_is_the_product_rule():
    rng = np.random.default_rng(0)
    pos = rng.uniform(0, 3, (3, 2))
    tgt = rng.uniform(0, 3, (5, 2))
    r = np.array([1.0, 1.5, 0.8])
    P = joint_detection(pos, tgt, r)
    for m in range(5):
        miss = np.prod([1 - max(0.0, 1 - np.linalg.norm(pos[n] - tgt[m]) / r[n]) for n in range(3)])
        assert P[m] == pytest.approx(1 - miss)
    assert np.all((P >= 0) & (P <= 1))


def test_kernel_matches_a_numpy_lindley_recursion():
    rng = np.random.default_rng(1)
    K, dt = 400, 0.05
    t = np.arange(K + 1) * dt
    pos = np.stack([np.stack([3 + 2 * np.cos(t / 2 + a), 3 + 2 * np.sin(t / 2 + a)], -1)
                    for a in (0.0, 2.0)])
    tgt = rng.uniform(1, 5, (7, 2))
    A, B, q0, r = rng.uniform(0.05, 0.2, 7), 3.0, rng.uniform(0, 1, 7), np.array([1.0, 1.2])
    P = joint_detection(pos.transpose(1, 0, 2), tgt, r)  # (K+1, M)
    Q = np.empty((K + 1, 7))
    Q[0] = q0
    for k in range(K):
        Q[k + 1] = np.maximum(0.0, Q[k] + dt * (A - B * 0.5 * (P[k] + P[k + 1])))
    J = dt * (Q[0].sum() / 2 + Q[1:-1].sum() + Q[-1].sum() / 2)
    assert cost_from_positions(pos, tgt, A, B, q0, r, dt) == pytest.approx(J, rel=1e-12)
