"""The sensing seam: each model's numba, numpy and jax.numpy forms agree, its slope is the
derivative of its detection, and J's gradient is exact for every model and mixed teams,
through the grid and the plain kernels (central differences)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numba import njit

import persistmon as pm
from persistmon import sensing
from persistmon import uncertainty as unc
from persistmon.sensing import (
    LINEAR,
    MODELS,
    QUADRATIC,
    detection,
    joint_detection,
    make_model,
    miss_gradient,
    miss_slope,
    pack,
    sensor,
)
from persistmon.uncertainty import cost_and_position_gradient, cost_from_positions

#: every model without heading (the camera's forms: tests/test_sensing_models.py)
ALL = [make_model(name, **({"sigma": 0.6} if name == "gaussian" else {}))
       for name in MODELS if not MODELS[name].uses_heading]
IDS = [m.name for m in ALL]


def test_detection_is_one_at_the_target_and_zero_beyond_the_radius():
    np.testing.assert_allclose(detection([0.0, 0.5, 1.0, 2.0], 1.0), [1.0, 0.5, 0.0, 0.0])
    np.testing.assert_allclose(detection([0.0, 0.5, 1.0, 2.0], 1.0, QUADRATIC),
                               [1.0, 0.75, 0.0, 0.0])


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
    team = (LINEAR, QUADRATIC, LINEAR)
    P2 = joint_detection(pos, tgt, r, team)
    for m in range(5):
        d = np.linalg.norm(pos - tgt[m], axis=1)
        miss = np.prod([1 - max(0.0, 1 - (d[n] / r[n]) ** (2 if n == 1 else 1))
                        for n in range(3)])
        assert P2[m] == pytest.approx(1 - miss)


def test_kernel_matches_a_numpy_lindley_recursion():
    rng = np.random.default_rng(1)
    K, dt = 400, 0.05
    t = np.arange(K + 1) * dt
    pos = np.stack([np.stack([3 + 2 * np.cos(t / 2 + a), 3 + 2 * np.sin(t / 2 + a)], -1)
                    for a in (0.0, 2.0)])
    tgt = rng.uniform(1, 5, (7, 2))
    A, B, q0, r = rng.uniform(0.05, 0.2, 7), 3.0, rng.uniform(0, 1, 7), np.array([1.0, 1.2])
    for team in (None, (QUADRATIC, LINEAR)):
        P = joint_detection(pos.transpose(1, 0, 2), tgt, r, team)  # (K+1, M)
        Q = np.empty((K + 1, 7))
        Q[0] = q0
        for k in range(K):
            Q[k + 1] = np.maximum(0.0, Q[k] + dt * (A - B * 0.5 * (P[k] + P[k + 1])))
        J = dt * (Q[0].sum() / 2 + Q[1:-1].sum() + Q[-1].sum() / 2)
        assert cost_from_positions(pos, tgt, A, B, q0, r, dt, sensing=team) == pytest.approx(
            J, rel=1e-12)


# -- one definition, three forms ------------------------------------------------------------

@njit(cache=False)
def _compiled(kind, const, D):
    """The kernels' forms: the fast path's ``miss_slope`` for its kinds, else the general
    path's ``miss_gradient`` (at the offset ``(D, 0)``: its x-gradient is ``dp/dD``)."""
    out = np.empty((D.shape[0], 2))
    model = sensor(kind, const, 0)
    for i in range(D.shape[0]):
        if kind[0] == sensing.LINEAR_KIND or kind[0] == sensing.QUADRATIC_KIND:
            out[i, 0], out[i, 1] = miss_slope(model, D[i])
        else:
            _, out[i, 0], out[i, 1], _, _, _ = miss_gradient(model, D[i], 0.0, D[i], 1.0, 0.0)
    return out


@pytest.mark.parametrize("model", ALL, ids=IDS)
def test_numba_numpy_and_jax_forms_agree(model):
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    r = 1.7
    D = np.linspace(0.0, 0.999 * r, 57)
    (kind, const, reach2), reach = pack(model, [r])
    assert reach[0] == model.support(r) == r and reach2[0] == r * r
    nb = _compiled(kind, const, D)
    np.testing.assert_allclose(nb[:, 0], model.miss(D, r), rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(nb[:, 1], model.slope(D, r), rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(model.detection(D, r), 1.0 - nb[:, 0], rtol=1e-15, atol=1e-15)
    np.testing.assert_allclose(np.asarray(model.jax_miss(jnp.asarray(D), r)), nb[:, 0],
                               rtol=1e-15, atol=1e-15)
    # jax's derivative of the jax form is the compiled slope (of p = 1 - miss)
    dj = jax.vmap(jax.grad(lambda d: -model.jax_miss(d, r)))(jnp.asarray(D))
    np.testing.assert_allclose(np.asarray(dj), nb[:, 1], rtol=1e-13, atol=1e-15)
    # beyond the support: no detection, no slope, in every form
    far = np.array([r, 1.5 * r])
    assert np.all(model.detection(far, r) == 0.0) and np.all(model.slope(far, r) == 0.0)
    assert np.all(np.asarray(model.jax_miss(jnp.asarray(far), r)) == 1.0)


@pytest.mark.parametrize("model", ALL, ids=IDS)
def test_slope_is_the_derivative_of_the_detection(model):
    r = 1.3
    D = np.linspace(0.05, 1.25, 40)
    h = 1e-6
    fd = (model.detection(D + h, r) - model.detection(D - h, r)) / (2 * h)
    np.testing.assert_allclose(model.slope(D, r), fd, rtol=1e-7, atol=1e-8)
    p = model.detection(D, r)
    assert np.all((p > 0) & (p <= 1)) and model.detection(0.0, r) == pytest.approx(1.0)


def test_make_model_and_teams():
    assert make_model() == LINEAR and make_model("quadratic") == QUADRATIC
    with pytest.raises(ValueError, match="unknown sensing model 'cone'.*linear, quadratic"):
        make_model("cone")
    with pytest.raises(ValueError, match="takes no parameters"):
        make_model("linear", sigma=1.0)
    with pytest.raises(ValueError, match="2 sensing models for 3 agents"):
        sensing.team([LINEAR, LINEAR], 3)
    (kind, const, _), _ = pack([LINEAR, QUADRATIC], [1.0, 2.0])
    assert kind.tolist() == [LINEAR.kind, QUADRATIC.kind]
    np.testing.assert_array_equal(const[:, :2], [[1.0, 1.0], [2.0, 0.5]])


def test_the_cache_stamp_is_salted_with_the_models_file():
    """numba would reload a kernel compiled with an older model formula (it checks only the
    kernel's own file); the kernels that inline the models carry sensing.py's digest (with
    polygons.py's, whose line-of-sight kernel they inline too)."""
    from persistmon import kernels, polygons
    from persistmon.kernels import grid, reference, reverse

    digest = polygons.models_and_shapes_digest()
    assert digest != sensing.DIGEST and digest != polygons.DIGEST
    for kernel in (grid._pass, grid.relist, grid.fix_rare, reference._forward, reference.simulate,
                   reference.detect_row, reverse._reverse):
        assert kernel._cache._cache_file._source_stamp[1] == kernels.digest()


def test_salting_makes_a_stale_cache_miss(tmp_path, monkeypatch):
    """A kernel cached with one digest is recompiled under another."""
    import importlib
    import sys

    (tmp_path / "salted_mod.py").write_text(
        "from numba import njit\n"
        "@njit(cache=True)\n"
        "def twice(x):\n"
        "    return 2.0 * x\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = importlib.import_module("salted_mod")
    sensing.salt_cache([mod.twice], "a" * 64)
    assert mod.twice(1.0) == 2.0
    assert sum(mod.twice.stats.cache_misses.values()) == 1
    del sys.modules["salted_mod"]
    mod = importlib.import_module("salted_mod")
    sensing.salt_cache([mod.twice], "a" * 64)  # the same digest: loaded from the cache
    assert mod.twice(1.0) == 2.0 and sum(mod.twice.stats.cache_hits.values()) == 1
    del sys.modules["salted_mod"]
    mod = importlib.import_module("salted_mod")
    sensing.salt_cache([mod.twice], "b" * 64)  # another digest: compiled anew
    assert mod.twice(1.0) == 2.0 and sum(mod.twice.stats.cache_misses.values()) == 1


# -- exact gradients for every model, grid and plain kernels --------------------------------

def _walks(rng, n_agents, n_points, lo, hi, step=0.04):
    start = rng.uniform(lo, hi, (n_agents, 1, 2))
    return start + np.cumsum(rng.normal(0.0, step, (n_agents, n_points, 2)), axis=1)


def _signature(pos, args, team):
    """What fixes J's smooth piece (as in test_gradient): which samples are inside a
    support, and which Q are 0."""
    tgt, radius = args[0], args[4]
    reach2 = pack(team, radius)[0][2]
    diff = pos[:, :, None, :] - tgt
    inside = np.einsum("nkma,nkma->nkm", diff, diff) < reach2[:, None, None]
    Q = unc.uncertainty_history(pos, *args, sensing=team)
    return np.concatenate([inside.ravel(), (Q == 0.0).ravel()])


def _assert_directions(f, x, dot, sig, rng, count=8, at_least=6, eps=1e-6, tol=1e-5,
                       unit=True):
    """Central differences of ``f`` along ``count`` random (unit) directions agree with
    ``dot(d)`` in most of them, and in every one whose segment crosses no event of J (a
    sample entering a support, a Q reaching 0: a kink that can move dJ by per cent)."""
    errors, kinked = [], []
    scale = None
    for _ in range(count):
        d = rng.normal(size=x.shape)
        if unit:
            d /= np.linalg.norm(d)
        fd = (f(x + eps * d) - f(x - eps * d)) / (2 * eps)
        exact = dot(d)
        scale = abs(exact) if scale is None else max(scale, abs(exact))
        errors.append(abs(fd - exact) / max(abs(exact), 1e-2 * scale, 1e-300))
        kinked.append(not np.array_equal(sig(x + eps * d), sig(x - eps * d)))
    errors, kinked = np.array(errors), np.array(kinked)
    assert np.sum(errors < tol) >= at_least, (errors, kinked)
    assert np.all((errors < tol) | kinked), (errors, kinked)


def _fd_check(pos, args, team, rng):
    J, G = cost_and_position_gradient(pos, *args, sensing=team)
    assert J == pytest.approx(cost_from_positions(pos, *args, sensing=team), rel=1e-13)
    assert np.abs(G).max() > 0
    _assert_directions(lambda p: cost_from_positions(p, *args, sensing=team), pos,
                       lambda d: float(np.sum(G * d)), lambda p: _signature(p, args, team),
                       rng, unit=False)  # every coordinate moved by ~eps, not eps / 70


TEAMS = {"linear": (LINEAR, LINEAR, LINEAR), "quadratic": (QUADRATIC,) * 3,
         "mixed": (QUADRATIC, LINEAR, QUADRATIC)}


@pytest.mark.parametrize("team", sorted(TEAMS))
@pytest.mark.parametrize("grid", [0, 10**9], ids=["grid", "plain"])
def test_position_gradient_against_central_differences(monkeypatch, team, grid):
    monkeypatch.setattr(unc, "_GRID_MIN_TARGETS", grid)
    rng = np.random.default_rng(7)
    M = 30
    tgt = rng.uniform(1.0, 5.0, (M, 2))
    pos = _walks(rng, 3, 801, 1.0, 5.0)
    growth, q0 = rng.uniform(0.05, 0.3, M), rng.uniform(0.5, 2.0, M)
    args = (tgt, growth, 3.0, q0, np.array([1.0, 1.3, 0.8]), 0.01)
    _fd_check(pos, args, TEAMS[team], rng)


@pytest.mark.parametrize("team", sorted(TEAMS))
def test_grid_and_plain_kernels_agree_for_every_team(monkeypatch, team):
    rng = np.random.default_rng(8)
    M = 40
    tgt = rng.uniform(1.0, 6.0, (M, 2))
    pos = _walks(rng, 3, 1501, 1.0, 6.0)
    args = (pos, tgt, rng.uniform(0.05, 0.3, M), 3.0, rng.uniform(0.0, 2.0, M),
            np.array([1.0, 1.3, 0.8]), 0.01)
    obs = np.array([[3.0, 3.0, 0.5]])
    out = {}
    for grid in (0, 10**9):
        monkeypatch.setattr(unc, "_GRID_MIN_TARGETS", grid)
        unc._capacity_hint.clear()
        out[grid] = [cost_and_position_gradient(*args, sensing=TEAMS[team], obstacles=o)
                     for o in (None, obs)]
    for (Ja, Ga), (Jb, Gb) in zip(out[0], out[10**9], strict=True):
        assert Ja == pytest.approx(Jb, rel=1e-13)
        assert np.array_equal(Ga != 0.0, Gb != 0.0)
        np.testing.assert_allclose(Ga, Gb, rtol=1e-12, atol=1e-13 * np.abs(Gb).max())


@pytest.mark.parametrize("model", ALL, ids=IDS)
def test_an_agent_all_but_on_a_target(monkeypatch, model):
    """At D = 1e-150 the agent's miss factor times D underflows: the grid's records then form
    the other agents' product directly (its rare second loop) and still agree with the plain
    loop, which always does."""
    # target 0 at the origin, where 1e-150 is representable as an offset
    tgt = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]] * 3) + np.repeat(
        np.arange(3)[:, None] * [3.0, 0.0], 4, axis=0)
    K = 20
    pos = np.zeros((2, K + 1, 2))
    pos[0] = [1e-150, 0.0]  # hovering on target 0
    pos[1] = np.linspace([-0.4, -0.1], [0.6, 0.2], K + 1)  # passing by
    args = (pos, tgt, np.full(12, 0.1), 3.0, np.ones(12), np.array([1.0, 1.2]), 0.01)
    res = {}
    for grid in (0, 10**9):
        monkeypatch.setattr(unc, "_GRID_MIN_TARGETS", grid)
        res[grid] = cost_and_position_gradient(*args, sensing=(model, model))
    (Ja, Ga), (Jb, Gb) = res[0], res[10**9]
    assert Ja == pytest.approx(Jb, rel=1e-13)
    np.testing.assert_allclose(Ga, Gb, rtol=1e-12, atol=1e-14)
    assert np.all(Ga[0, 1:-1, 0] != 0.0)  # the hovering agent has a gradient
    if model is LINEAR:  # an O(1) one: p's slope does not vanish at D = 0
        assert np.abs(Ga[0, 1:-1, 0]).min() > 1e-3


@pytest.mark.parametrize("team", [(QUADRATIC, QUADRATIC), (LINEAR, QUADRATIC)],
                         ids=["quadratic", "mixed"])
def test_problem_gradient_with_other_models(team):
    """Problem.sensors reaches the kernels: J and dJ/dz with the models, against central
    differences in z."""
    scn = pm.load_scenario("examples/thesis-multi-agent.toml")
    scn = dataclasses.replace(scn, mission=dataclasses.replace(scn.mission, horizon=15.0))
    P = pm.Problem(scn)
    z = P.initial(0)
    J_lin = P.cost(z)
    P.sensors = team
    J, g = P.cost_and_gradient(z)
    assert J != pytest.approx(J_lin, rel=1e-3)  # the model matters
    args = P.sensing().arguments()[0]
    _assert_directions(P.cost, z, lambda d: float(g @ d),
                       lambda y: _signature(P.positions(y), args, team),
                       np.random.default_rng(3))


def test_jax_cross_check_with_a_mixed_team():
    """The JAX engine differentiates the models' jax.numpy forms: its J and gradient agree
    with the IPA engine's for a mixed team."""
    from persistmon.costs import Coverage
    from persistmon.optimize.alternatives import JaxObjective

    scn = pm.load_scenario("examples/thesis-multi-agent.toml")
    m = scn.mission
    scn = dataclasses.replace(scn, mission=dataclasses.replace(m, horizon=20.0))
    P = pm.Problem(scn)
    P.sensors = (QUADRATIC, LINEAR)
    z = P.initial(0)
    J, g = P.cost_and_gradient(z)
    value, grad, Jj, _ = JaxObjective(P, [(1.0, Coverage())], z).evaluate(z)
    assert value == Jj == pytest.approx(J, rel=1e-12)
    np.testing.assert_allclose(grad, g, rtol=1e-8, atol=1e-10 * np.abs(g).max())
    P.sensors = (LINEAR, LINEAR)
    assert JaxObjective(P, [(1.0, Coverage())], z).evaluate(z)[2] != pytest.approx(J, rel=1e-3)


def test_online_detection_uses_the_models_support():
    from persistmon.online import detections, edge_detections

    pos = np.array([[[0.0, 0.0], [0.95, 0.0]]])  # (N, S, 2)
    pts = np.array([[0.9, 0.0], [2.5, 0.0]])
    for model in ALL:
        hit = detections(pos, pts, np.array([1.0]), sensing=[model])
        assert hit.tolist() == [[True, False], [True, False]]
    assert edge_detections(pos, np.array([[2.5, 0.0, 0.6]]), np.array([1.0]),
                           [QUADRATIC]).tolist() == [[False], [True]]


def test_an_unbounded_support_turns_the_grid_off():
    """The grid culls by the supports; with an unbounded one (reach inf) every target is in
    range of that agent, and the plain loop runs instead."""
    tgt = np.random.default_rng(0).uniform(0.0, 5.0, (1, 20, 2))
    assert unc._make_grid(tgt, 0, np.array([1.0, 1.5])) is not None
    assert unc._make_grid(tgt, 0, np.array([1.0, np.inf])) is None
