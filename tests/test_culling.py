"""The uncertainty kernels' fast paths against the plain ones.

Static targets go through a grid (spatial culling: an agent only tests the targets of the 3 x 3
cells around its own) and steps Q in closed form between detections; the plain loop tests every
pair and steps every target. Both must give the same J, Q and gradient to rounding, with the
same pairs and clips. The reverse pass runs over the records and the
clips only (mu in closed form between clips); it is checked against the step-by-step recursion.
"""

from __future__ import annotations

import numpy as np
import pytest

from persistmon import parallel
from persistmon import uncertainty as unc

ON, OFF = 0, 10**9  # unc._GRID_MIN_TARGETS: grid for every static case / never


def run_all(mode, monkeypatch, pos, targets, growth, B, q0, radius, dt, obstacles=None):
    monkeypatch.setattr(unc, "_GRID_MIN_TARGETS", mode)
    unc._capacity_hint.clear()  # exercise the buffer retry too
    args = (pos, targets, growth, B, q0, radius, dt)
    J = unc.cost_from_positions(*args, obstacles=obstacles)
    Q = unc.uncertainty_history(*args, obstacles=obstacles)
    J2, G = unc.cost_and_position_gradient(*args, obstacles=obstacles)
    per = unc.per_target_position_gradients(*args, obstacles=obstacles)
    return J, Q, J2, G, per


def assert_same(monkeypatch, *args, **kw):
    on = run_all(ON, monkeypatch, *args, **kw)
    off = run_all(OFF, monkeypatch, *args, **kw)
    J, Q, J2, G, per = on
    # the grid steps Q in closed form between detections and forms the records from the
    # whole miss product: all to rounding, with the same pairs (nonzero gradient entries) and
    # the same clips (zeros of Q)
    assert J2 == J
    assert J == pytest.approx(off[0], rel=1e-13)
    assert off[2] == off[0]
    assert np.allclose(Q, off[1], rtol=1e-13, atol=1e-13 * np.abs(off[1]).max())
    assert np.array_equal(Q == 0.0, off[1] == 0.0)
    for a, b in zip([G, *per], [off[3], *off[4]], strict=True):
        assert np.array_equal(a != 0.0, b != 0.0)
        assert np.allclose(a, b, rtol=1e-12, atol=1e-13 * max(np.abs(b).max(), 1e-300))
    return on


def walk(rng, n_agents, n_points, lo, hi, step=0.05):
    start = rng.uniform(lo, hi, (n_agents, 1, 2))
    return start + np.cumsum(rng.normal(0.0, step, (n_agents, n_points, 2)), axis=1)


def sensing(rng, M, low_q=False):
    growth = rng.uniform(0.05, 0.3, M)
    q0 = np.zeros(M) if low_q else rng.uniform(0.0, 2.0, M)
    return growth, 3.0, q0


@pytest.mark.parametrize("n_agents", [1, 2, 3])
@pytest.mark.parametrize("M", [1, 7, 40, 150])
def test_grid_matches_plain_loop_on_random_walks(monkeypatch, n_agents, M):
    rng = np.random.default_rng(100 * n_agents + M)
    targets = rng.uniform(0.0, 10.0, (M, 2))
    # the first agent starts on a target; the others anywhere, some outside the targets' box
    pos = walk(rng, n_agents, 1500, -3.0, 13.0, step=0.08)
    pos[0] += targets[0] + 0.3 - pos[0, 0]
    radius = rng.uniform(0.6, 1.6, n_agents)
    growth, B, q0 = sensing(rng, M, low_q=M % 2 == 0)
    J, Q, _, G, _ = assert_same(monkeypatch, pos, targets, growth, B, q0, radius, 0.01)
    assert np.isfinite(J)
    assert np.any(G != 0.0)


def test_grid_matches_plain_loop_on_scattered_positions(monkeypatch):
    """Positions jump anywhere every step (the candidate lists are rebuilt all the time)."""
    rng = np.random.default_rng(7)
    targets = rng.uniform(0.0, 6.0, (30, 2))
    pos = rng.uniform(-1.0, 7.0, (3, 800, 2))
    growth, B, q0 = sensing(rng, 30, low_q=True)
    _, Q, _, G, _ = assert_same(monkeypatch, pos, targets, growth, B, q0,
                                np.array([1.0, 0.5, 2.0]), 0.02)
    assert np.any(Q[1:] == 0.0) and np.any(G != 0.0)


def test_targets_on_cell_edges(monkeypatch):
    """Targets on the lines between cells, agents passing at distances just under and over r."""
    r = 1.0
    width = unc._GRID_MARGIN * r
    g = np.arange(8) * width
    targets = np.array([(x, y) for x in g for y in g])  # every target on a cell corner
    M = targets.shape[0]
    n_points = 3000
    t = np.linspace(0.0, 1.0, n_points)
    paths = []
    for off in (r - 1e-9, r + 1e-9, 0.5 * width, width - 1e-12):
        # horizontal lines at distance `off` from a row of targets, and a diagonal
        paths.append(np.stack([-2.0 + 12.0 * t, np.full(n_points, 3 * width + off)], -1))
    paths.append(np.stack([-1.0 + 10.0 * t, -1.0 + 10.0 * t], -1))
    pos = np.stack(paths)
    radius = np.full(pos.shape[0], r)
    rng = np.random.default_rng(3)
    growth, B, q0 = sensing(rng, M)
    _, _, _, G, _ = assert_same(monkeypatch, pos, targets, growth, B, q0, radius, 0.01)
    assert np.all(np.any(G != 0.0, axis=(1, 2)))  # every path sees targets


def test_many_targets_in_a_cell(monkeypatch):
    """A dense cluster (hundreds of targets in a few cells) and agents that sit on it, so
    clips outnumber the steps (the clip buffer's retry)."""
    rng = np.random.default_rng(11)
    cluster = rng.normal(5.0, 0.3, (300, 2))
    far = rng.uniform(0.0, 40.0, (20, 2))
    targets = np.concatenate([cluster, far])
    M = targets.shape[0]
    n_points = 600
    pos = np.concatenate([walk(rng, 1, n_points, 4.9, 5.1, step=0.01),
                          walk(rng, 1, n_points, 0.0, 40.0, step=0.1)])
    growth = np.full(M, 0.05)
    J, Q, _, G, _ = assert_same(monkeypatch, pos, targets, growth, 3.0, np.zeros(M),
                                np.array([1.5, 1.0]), 0.01)
    assert np.sum(Q == 0.0) > n_points  # more clips than steps


def test_grid_with_line_of_sight(monkeypatch):
    rng = np.random.default_rng(5)
    targets = rng.uniform(0.0, 8.0, (25, 2))
    obstacles = np.array([[4.0, 4.0, 0.8], [2.0, 6.0, 0.5]])
    pos = walk(rng, 2, 1200, 1.0, 7.0, step=0.06)
    growth, B, q0 = sensing(rng, 25, low_q=True)
    assert_same(monkeypatch, pos, targets, growth, B, q0, np.array([1.5, 1.2]), 0.01,
                obstacles=obstacles)


def test_clips_without_positive_growth(monkeypatch):
    """Growth rates <= 0 (outside the model, but the kernels take them): undetected targets
    can clip, and such a clip resets dJ/dQ for the detections before it, so the grid pass
    checks every target for clips."""
    rng = np.random.default_rng(9)
    targets = np.concatenate([rng.uniform(0.0, 6.0, (11, 2)), [[20.0, 20.0]]])
    growth = rng.uniform(0.05, 0.3, 12)
    growth[::3] = 0.0
    growth[-1] = -0.4  # Q decays, and reaches 0 after the agent has left
    q0 = np.where(growth < 0.0, 1.0, 0.0)
    n_points = 700
    pos = np.concatenate([walk(rng, 1, n_points, 1.0, 5.0),
                          np.full((1, n_points, 2), 100.0)])
    pos[1, :50] = targets[-1] + [0.9, 0.0]  # near the edge of the disc: P small
    _, Q, _, G, _ = assert_same(monkeypatch, pos, targets, growth, 3.0, q0,
                                np.array([1.0, 1.0]), 0.01)
    assert np.all(Q[:, ::3] == 0.0)
    first_zero = np.flatnonzero(Q[:, -1] == 0.0)[0]
    assert 100 < first_zero < n_points - 100  # clipped well after the last detection
    assert np.any(G[1, :50] != 0.0)


@pytest.mark.parametrize("n_points", [1, 2, 17, 33])
def test_short_horizons(monkeypatch, n_points):
    """Fewer steps than a block, exactly a block plus one, and K = 0."""
    rng = np.random.default_rng(n_points)
    targets = rng.uniform(0.0, 3.0, (10, 2))
    pos = walk(rng, 2, n_points, 0.5, 2.5, step=0.1)
    growth, B, q0 = sensing(rng, 10, low_q=True)
    assert_same(monkeypatch, pos, targets, growth, B, q0, np.array([1.0, 0.7]), 0.05)


def reference_reverse(pos, targets, growth, B, q0, radius, dt, weights):
    """dJ/ds by the step-by-step recursion (lam_k = dt w_k weights + mu_{k+1},
    mu_k = lam_k unless Q clipped at k), in numpy."""
    N, n_points, _ = pos.shape
    K = n_points - 1
    Q = unc.uncertainty_history(pos, targets, growth, B, q0, radius, dt)
    diff = pos[:, :, None, :] - targets[None, None]  # (N, K+1, M, 2)
    D = np.linalg.norm(diff, axis=-1)
    near = D < radius[:, None, None]
    f = np.where(near, D / radius[:, None, None], 1.0)  # the miss factors
    clipped = np.zeros(Q.shape, dtype=bool)
    for k in range(1, n_points):
        P_prev = 1.0 - np.prod(f[:, k - 1], axis=0)
        P_now = 1.0 - np.prod(f[:, k], axis=0)
        clipped[k] = Q[k - 1] + dt * (growth - 0.5 * B * (P_prev + P_now)) <= 0.0
    mu = np.zeros((n_points + 1, targets.shape[0]))
    for k in range(K, 0, -1):
        w = 0.5 if k == K else 1.0
        mu[k] = np.where(clipped[k], 0.0, w * dt * weights + mu[k + 1])
    dJdP = -0.5 * B * dt * (mu[:-1] + mu[1:])  # (K+1, M)
    G = np.zeros_like(pos)
    for n in range(N):
        others = np.prod(np.delete(f, n, axis=0), axis=0)  # (K+1, M)
        with np.errstate(divide="ignore", invalid="ignore"):
            c = np.where(near[n] & (D[n] > 0), -others / (radius[n] * D[n]), 0.0)
        G[n] = np.einsum("km,kma->ka", dJdP * c, diff[n])
    return G


@pytest.mark.parametrize("threads", [1, 2])
@pytest.mark.parametrize("mode", [ON, OFF])
def test_reverse_pass_against_the_recursion(monkeypatch, mode, threads):
    """Also on two threads: the grid's pairs found beside the Q steps, the reverse pass'
    steps shared out."""
    monkeypatch.setattr(unc, "_GRID_MIN_TARGETS", mode)
    monkeypatch.setattr(parallel, "_setting", threads)
    rng = np.random.default_rng(21)
    M = 15
    targets = rng.uniform(0.0, 5.0, (M, 2))
    pos = walk(rng, 3, 1500, 0.5, 4.5, step=0.05)  # >= 1024 steps: the reverse splits
    radius = np.array([1.0, 0.8, 1.3])
    growth, B, q0 = sensing(rng, M, low_q=True)
    args = (pos, targets, growth, B, q0, radius, 0.01)
    _, G = unc.cost_and_position_gradient(*args)
    ref = reference_reverse(*args, np.ones(M))
    assert np.sum(unc.uncertainty_history(*args) == 0.0) > 100  # clips happen
    scale = np.abs(ref).max()
    assert scale > 0
    assert np.abs(G - ref).max() <= 1e-12 * scale
    for m, Gm in enumerate(unc.per_target_position_gradients(*args)):
        onehot = np.zeros(M)
        onehot[m] = 1.0
        assert np.abs(Gm - reference_reverse(*args, onehot)).max() <= 1e-12 * scale


def test_negative_initial_uncertainty_clips_at_the_first_step(monkeypatch):
    """Q_0 < 0 (outside the model, but the kernels take it): undetected targets clip at step 1."""
    rng = np.random.default_rng(13)
    targets = rng.uniform(0.0, 6.0, (12, 2))
    growth = rng.uniform(0.05, 0.3, 12)
    q0 = rng.uniform(0.0, 1.0, 12)
    q0[::2] = -1.0
    pos = walk(rng, 2, 300, 1.0, 5.0)
    _, Q, _, _, _ = assert_same(monkeypatch, pos, targets, growth, 3.0, q0,
                                np.array([1.0, 1.0]), 0.01)
    assert np.all(Q[1, ::2] == 0.0)


def test_grid_uses_the_largest_disc(monkeypatch):
    """The kernels test d2 < r * r, so a negative radius (outside the model) has a disc of
    |r|, and the cells must be wider than that."""
    rng = np.random.default_rng(17)
    targets = rng.uniform(0.0, 10.0, (60, 2))
    pos = walk(rng, 2, 800, 2.0, 8.0, step=0.08)
    growth, B, q0 = sensing(rng, 60)
    assert_same(monkeypatch, pos, targets, growth, B, q0, np.array([-2.5, 1.0]), 0.01)


@pytest.mark.parametrize("M", [9, 60])
def test_dense_and_lazy_updates_agree(monkeypatch, M):
    """The grid steps every target (few targets) or only the detected ones (many): the same
    J, Q and gradient to rounding either way, and the same as the plain loop."""
    rng = np.random.default_rng(M)
    targets = rng.uniform(0.0, 8.0, (M, 2))
    pos = walk(rng, 2, 1200, 0.0, 8.0, step=0.06)
    growth, B, q0 = sensing(rng, M, low_q=True)
    radius = np.array([1.0, 1.4])
    out = {}
    for dense_max in (0, 10**9):
        monkeypatch.setattr(unc, "_DENSE_MAX_TARGETS", dense_max)
        out[dense_max] = assert_same(monkeypatch, pos, targets, growth, B, q0, radius, 0.01)
    (J0, Q0, _, G0, _), (J1, Q1, _, G1, _) = out[0], out[10**9]
    assert J0 == pytest.approx(J1, rel=1e-13)
    assert np.allclose(Q0, Q1, rtol=1e-13, atol=1e-13 * Q1.max())
    assert np.any(Q1[1:] == 0.0)  # clips happen
    assert np.allclose(G0, G1, rtol=1e-12, atol=1e-13 * np.abs(G1).max())
