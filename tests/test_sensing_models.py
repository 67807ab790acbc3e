"""Issue 14's detection models (docs/model.md#detection-models): the gaussian bell and the
forward camera, whose detection depends on the agent's heading (the unit tangent of its
curve). Their forms agree (numba, numpy, jax.numpy), ``make_model`` refuses bad parameters
naming them, and J's gradient is exact for every model and every family against central
differences, the camera's heading term included (docs/model.md#heading-gradient), on
high-curvature curves, with start-pinned curves, acceleration limits and mixed teams; the JAX
engine agrees with IPA for both new models."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numba import njit

from persistmon import Agent, Problem
from persistmon import uncertainty as unc
from persistmon.costs import AccelerationPenalty, Coverage, Objective
from persistmon.sensing import (
    CAMERA_KIND,
    LINEAR,
    QUADRATIC,
    Camera,
    miss_gradient,
    pack,
    sensor,
    travel_headings,
)
from persistmon.sensing import make_model as mk
from test_gradient import FAMILY_CASES, grid_scenario

#: a model of every kind, the camera with each range model
MODELS = {
    "linear": LINEAR,
    "quadratic": QUADRATIC,
    "gaussian": mk("gaussian", sigma=0.5, peak=0.9),
    "camera-linear": mk("camera", half_angle=60.0),
    "camera-quadratic": mk("camera", half_angle=45.0, range_model="quadratic"),
    "camera-gaussian": mk("camera", half_angle=35.0, range_model="gaussian", sigma=0.6),
}
CAMERAS = [name for name in MODELS if name.startswith("camera")]
FAMILIES = ["fourier-3", "ellipse", "lissajous-3-2", "spline-5"]


# -- parameters -------------------------------------------------------------------------------

@pytest.mark.parametrize("params, message", [
    ({"name": "gaussian", "sigma": -1}, r"^sigma must be > 0 \(got -1\)$"),
    ({"name": "gaussian", "sigma": 0.0}, r"^sigma must be > 0 \(got 0\)$"),
    ({"name": "gaussian", "sigma": float("inf")}, r"^sigma must be finite"),
    ({"name": "gaussian", "sigma": "wide"}, r"^sigma must be a number \(got 'wide'\)$"),
    ({"name": "gaussian"}, r"^sigma must be given for the gaussian model$"),
    ({"name": "gaussian", "sigma": 1.0, "peak": 0.0}, r"^peak must be in \(0, 1\] \(got 0\)$"),
    ({"name": "gaussian", "sigma": 1.0, "peak": 1.5}, r"^peak must be in \(0, 1\]"),
    ({"name": "gaussian", "sgima": 1.0},
     r"^unknown parameter 'sgima' of the gaussian model \(known: sigma, peak\)$"),
    ({"name": "camera"}, r"^half_angle must be given for the camera model$"),
    ({"name": "camera", "half_angle": 0.0}, r"^half_angle must be in \(0, 180\] \(got 0\)$"),
    ({"name": "camera", "half_angle": 181.0}, r"^half_angle must be in \(0, 180\]"),
    ({"name": "camera", "half_angle": True}, r"^half_angle must be a number"),
    ({"name": "camera", "half_angle": 30.0, "range_model": "cone"},
     r"^range_model must be one of linear, quadratic, gaussian \(got 'cone'\)$"),
    ({"name": "camera", "half_angle": 30.0, "range_model": "gaussian"},
     r"^sigma must be given for the gaussian model$"),
    ({"name": "camera", "half_angle": 30.0, "sigma": 1.0},
     r"^unknown parameter 'sigma' of the camera model \(known: half_angle, range_model\)$"),
    ({"name": "linear", "sigma": 1.0}, r"takes no parameters"),
])
def test_make_model_names_the_wrong_parameter(params, message):
    params = dict(params)
    with pytest.raises(ValueError, match=message):
        mk(params.pop("name"), **params)


def test_model_attributes_and_keys():
    cam = MODELS["camera-gaussian"]
    assert isinstance(cam, Camera) and cam.uses_heading and not LINEAR.uses_heading
    assert cam.half_angle == 35.0 and cam.range_model == mk("gaussian", sigma=0.6)
    assert cam.range_model.sigma == 0.6 and cam.range_model.peak == 1.0
    assert cam.params == (("half_angle", 35.0), ("range_model", "gaussian"), ("sigma", 0.6),
                          ("peak", 1.0))
    # the key is the parameters with the defaults filled in: equal models are one key
    assert mk("camera", half_angle=35, range_model="gaussian", sigma=0.6, peak=1) == cam
    assert hash(cam) == hash(mk("camera", half_angle=35.0, range_model="gaussian", sigma=0.6))
    assert mk("camera", half_angle=35.0).key != mk("camera", half_angle=36.0).key
    assert cam.swath(2.0) == pytest.approx(2.0 * np.sin(np.deg2rad(35.0)))
    assert mk("camera", half_angle=120.0).swath(2.0) == 2.0 == LINEAR.swath(2.0)


# -- the forms of each formula agree ------------------------------------------------------------

@njit(cache=True)
def _compiled(kind, const, off, head):
    out = np.empty((off.shape[0], 6))
    model = sensor(kind, const, 0)
    for i in range(off.shape[0]):
        dx = -off[i, 0]  # the kernels' offset: agent minus target
        dy = -off[i, 1]
        on, f, gx, gy, qx, qy = miss_gradient(model, dx, dy, np.sqrt(dx * dx + dy * dy),
                                              head[i, 0], head[i, 1])
        out[i] = (1.0 if on else 0.0), f, gx, gy, qx, qy
    return out


def _samples(rng, n, r):
    """Offsets target - agent inside the support, and unit headings."""
    D = rng.uniform(0.02, 0.98, n) * r
    a = rng.uniform(-np.pi, np.pi, n)
    b = rng.uniform(-np.pi, np.pi, n)
    off = D[:, None] * np.stack([np.cos(a), np.sin(a)], -1)
    return off, np.stack([np.cos(b), np.sin(b)], -1)


@pytest.mark.parametrize("name", list(MODELS))
def test_compiled_numpy_and_jax_forms_agree(name):
    import jax
    import jax.numpy as jnp

    jax.config.update("jax_enable_x64", True)
    model = MODELS[name]
    r = 1.4
    off, head = _samples(np.random.default_rng(0), 400, r)
    (kind, const, _), reach = pack(model, [r])
    assert reach[0] == r
    nb = _compiled(kind, const, off, head)
    p = model.probability(off, head, r)
    np.testing.assert_allclose(np.where(nb[:, 0] > 0, 1.0 - nb[:, 1], 0.0), p, rtol=1e-14,
                               atol=1e-15)
    assert np.all((p >= 0.0) & (p <= 1.0))
    p2, g_off, g_head = model.probability_gradient(off, head, r)
    np.testing.assert_array_equal(p2, p)
    # the kernels' dp/ds is -dp/d(offset); their dp/dh the same
    np.testing.assert_allclose(nb[:, 2:4], -g_off, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(nb[:, 4:6], g_head, rtol=1e-12, atol=1e-14)
    D = np.hypot(off[:, 0], off[:, 1])
    cb = np.sum(head * off, -1) / D
    jm = np.asarray(model.jax_miss(jnp.asarray(D), r, jnp.asarray(cb))
                    if model.uses_heading else model.jax_miss(jnp.asarray(D), r))
    np.testing.assert_allclose(1.0 - jm, p, rtol=1e-14, atol=1e-15)
    if model.uses_heading:
        seen = nb[:, 0] > 0
        assert 0 < seen.sum() < len(seen)  # some targets outside the sector
        np.testing.assert_array_equal(seen, cb > np.cos(np.deg2rad(model.half_angle)))
        assert np.all(p[~seen] == 0.0) and np.all(g_off[~seen] == 0.0)


@pytest.mark.parametrize("name", list(MODELS))
def test_probability_gradient_is_the_derivative(name):
    """dp/d(offset) and dp/d(heading) against central differences (away from the support's
    and the sector's edges, where p has kinks)."""
    model = MODELS[name]
    r = 1.2
    rng = np.random.default_rng(1)
    off, head = _samples(rng, 300, r)
    D = np.hypot(off[:, 0], off[:, 1])
    keep = np.abs(D - r) > 1e-3
    if model.uses_heading:
        cb = np.sum(head * off, -1) / D
        keep &= np.abs(cb - np.cos(np.deg2rad(model.half_angle))) > 1e-3
    off, head = off[keep], head[keep]
    _, g_off, g_head = model.probability_gradient(off, head, r)
    eps = 1e-6
    for i in range(2):
        e = np.zeros(2)
        e[i] = eps
        fd = (model.probability(off + e, head, r) - model.probability(off - e, head, r)) / (
            2 * eps)
        np.testing.assert_allclose(g_off[:, i], fd, rtol=1e-6, atol=1e-7)
        fd = (model.probability(off, head + e, r) - model.probability(off, head - e, r)) / (
            2 * eps)
        np.testing.assert_allclose(g_head[:, i], fd, rtol=1e-6, atol=1e-7)


def test_gaussian_formula_values():
    """The formula of the issue, as written, and its limits."""
    sigma, peak, r = 0.7, 0.8, 1.5
    g = mk("gaussian", sigma=sigma, peak=peak)
    D = np.array([0.0, 0.3, 1.0, 1.49, 1.5, 2.0])
    er = np.exp(-r * r / (2 * sigma**2))
    ref = np.where(D < r, peak * (np.exp(-D**2 / (2 * sigma**2)) - er) / (1 - er), 0.0)
    np.testing.assert_allclose(g.detection(D, r), ref, rtol=1e-13, atol=1e-16)
    # a very wide bell is the quadratic model (times peak); a very narrow one has no overflow
    wide = mk("gaussian", sigma=1e4).detection(D, r)
    np.testing.assert_allclose(wide, QUADRATIC.detection(D, r), rtol=1e-7, atol=1e-9)
    narrow = mk("gaussian", sigma=1e-3).detection(D, r)
    assert np.all(np.isfinite(narrow)) and narrow[0] == 1.0 and narrow[1] == 0.0


def test_camera_formula_values():
    """p = p_range(D) max(0, (cos beta - cos alpha) / (1 - cos alpha)): 1 x p_range straight
    ahead, 0 at and beyond the half angle, p_range (1 + cos beta) / 2 at alpha = 180."""
    r = 2.0
    ahead = np.array([1.0, 0.0])
    for alpha in (20.0, 90.0, 180.0):
        cam = mk("camera", half_angle=alpha, range_model="quadratic")
        beta = np.deg2rad(np.array([0.0, 0.5 * alpha, 0.999 * alpha, alpha, 179.0]))
        off = 0.8 * np.stack([np.cos(beta), np.sin(beta)], -1)
        ca = np.cos(np.deg2rad(alpha))
        ref = QUADRATIC.detection(0.8, r) * np.maximum(0.0, (np.cos(beta) - ca) / (1 - ca))
        np.testing.assert_allclose(cam.probability(off, ahead, r), ref, rtol=1e-12, atol=1e-15)
    # on the target (D = 0) a camera sees it as straight ahead
    assert mk("camera", half_angle=10.0).probability([0.0, 0.0], ahead, r) == pytest.approx(1.0)


# -- the kernels: J's derivatives in the positions and the headings ------------------------------

def _walks(rng, n_agents, n_points, lo, hi, step=0.04):
    start = rng.uniform(lo, hi, (n_agents, 1, 2))
    return start + np.cumsum(rng.normal(0.0, step, (n_agents, n_points, 2)), axis=1)


def _kernel_case(rng, M=30, K=500, N=3):
    tgt = rng.uniform(1.0, 5.0, (M, 2))
    pos = _walks(rng, N, K + 1, 1.0, 5.0)
    args = (tgt, rng.uniform(0.05, 0.3, M), 3.0, rng.uniform(0.5, 2.0, M),
            np.array([1.0, 1.3, 0.8])[:N], 0.01)
    return pos, args


def _in_sector(pos, head, args, team):
    """Which (agent, step, target) samples are inside the supports and sectors, and which
    Q are 0: what fixes J's smooth piece."""
    tgt, radius = args[0], args[4]
    off = tgt[None, None] - pos[:, :, None, :]
    inside = []
    for n, m in enumerate(team):
        D = np.hypot(off[n, ..., 0], off[n, ..., 1])
        ok = D < radius[n]
        if m.uses_heading:
            cb = np.sum(head[n][:, None, :] * off[n], -1) / np.where(D > 0, D, 1.0)
            ok &= cb > np.cos(np.deg2rad(m.half_angle))
        inside.append(ok)
    Q = unc.uncertainty_history(pos, *args, sensing=team, headings=head)
    return np.concatenate([np.ravel(inside), np.ravel(Q == 0.0)])


def _directions(f, x, dot, sig, rng, count=8, at_least=6, eps=1e-6, tol=1e-5, unit=False):
    """Central differences along random directions agree with ``dot`` in most of them and in
    every one that crosses no event (``sig`` the same at both ends)."""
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
    return errors


TEAMS = {
    "cameras": (MODELS["camera-linear"], MODELS["camera-quadratic"], MODELS["camera-gaussian"]),
    "mixed": (MODELS["camera-gaussian"], MODELS["gaussian"], LINEAR),
}


@pytest.mark.parametrize("team", sorted(TEAMS))
@pytest.mark.parametrize("grid", [0, 10**9], ids=["grid", "plain"])
def test_kernel_gradients_in_positions_and_headings(monkeypatch, team, grid):
    """dJ/ds at fixed headings and dJ/dh at fixed positions, against central differences."""
    monkeypatch.setattr(unc, "_GRID_MIN_TARGETS", grid)
    rng = np.random.default_rng(11)
    pos, args = _kernel_case(rng)
    ms = TEAMS[team]
    head = travel_headings(pos)
    J, G, GH = unc.cost_and_gradients(pos, *args, sensing=ms, headings=head)
    assert J == pytest.approx(unc.cost_from_positions(pos, *args, sensing=ms, headings=head),
                              rel=1e-13)
    assert np.abs(G).max() > 0 and np.abs(GH).max() > 0
    _directions(lambda p: unc.cost_from_positions(p, *args, sensing=ms, headings=head), pos,
                lambda d: float(np.sum(G * d)), lambda p: _in_sector(p, head, args, ms), rng)
    _directions(lambda h: unc.cost_from_positions(pos, *args, sensing=ms, headings=h), head,
                lambda d: float(np.sum(GH * d)), lambda h: _in_sector(pos, h, args, ms), rng)


def test_positions_alone_include_the_direction_of_travel(monkeypatch):
    """Without headings a camera sees the paths' direction of travel, and dJ/ds includes
    its share: the derivative of J as a function of the positions alone."""
    rng = np.random.default_rng(12)
    pos, args = _kernel_case(rng)
    ms = TEAMS["mixed"]
    J, G = unc.cost_and_position_gradient(pos, *args, sensing=ms)
    _, G_fixed, _ = unc.cost_and_gradients(pos, *args, sensing=ms, headings=travel_headings(pos))
    assert np.abs(G - G_fixed).max() > 1e-2 * np.abs(G).max()  # the heading's share matters
    _directions(lambda p: unc.cost_from_positions(p, *args, sensing=ms), pos,
                lambda d: float(np.sum(G * d)),
                lambda p: _in_sector(p, travel_headings(p), args, ms), rng, unit=True)
    per = unc.per_target_position_gradients(pos, *args, sensing=ms)
    np.testing.assert_allclose(sum(per), G, rtol=1e-10, atol=1e-12 * np.abs(G).max())


@pytest.mark.parametrize("team", sorted(TEAMS))
def test_grid_and_plain_kernels_agree_with_cameras(monkeypatch, team):
    rng = np.random.default_rng(13)
    pos, args = _kernel_case(rng, M=40, K=800)
    head = travel_headings(pos)
    obs = np.array([[3.0, 3.0, 0.5]])
    out = {}
    for grid in (0, 10**9):
        monkeypatch.setattr(unc, "_GRID_MIN_TARGETS", grid)
        unc._capacity_hint.clear()
        out[grid] = [unc.cost_and_gradients(pos, *args, sensing=TEAMS[team], headings=head,
                                            obstacles=o) for o in (None, obs)]
        out[grid].append(unc.uncertainty_history(pos, *args, sensing=TEAMS[team],
                                                 headings=head))
    for (Ja, Ga, Ha), (Jb, Gb, Hb) in zip(out[0][:2], out[10**9][:2], strict=True):
        assert Ja == pytest.approx(Jb, rel=1e-13)
        np.testing.assert_allclose(Ga, Gb, rtol=1e-12, atol=1e-13 * np.abs(Gb).max())
        np.testing.assert_allclose(Ha, Hb, rtol=1e-12, atol=1e-13 * np.abs(Hb).max())
    np.testing.assert_allclose(out[0][2], out[10**9][2], rtol=1e-12, atol=1e-12)


def test_a_camera_hovering_on_a_target(monkeypatch):
    """(1 - p) D underflows at D = 1e-150 with peak 1: the grid's rare loop forms the other
    agents' product directly, and agrees with the plain loop."""
    tgt = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]] * 3) + np.repeat(
        np.arange(3)[:, None] * [3.0, 0.0], 4, axis=0)
    K = 20
    pos = np.zeros((2, K + 1, 2))
    pos[0] = [1e-150, 0.0]
    pos[1] = np.linspace([-0.4, -0.1], [0.6, 0.2], K + 1)
    head = np.zeros_like(pos)
    head[..., 0] = -1.0  # looking at target 0 (behind agent 0) and along x
    args = (pos, tgt, np.full(12, 0.1), 3.0, np.ones(12), np.array([1.0, 1.2]), 0.01)
    ms = (mk("camera", half_angle=30.0), MODELS["camera-gaussian"])
    res = {}
    for grid in (0, 10**9):
        monkeypatch.setattr(unc, "_GRID_MIN_TARGETS", grid)
        res[grid] = unc.cost_and_gradients(*args, sensing=ms, headings=head)
    (Ja, Ga, Ha), (Jb, Gb, Hb) = res[0], res[10**9]
    assert Ja == pytest.approx(Jb, rel=1e-13)
    np.testing.assert_allclose(Ga, Gb, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(Ha, Hb, rtol=1e-12, atol=1e-14)


# -- the problem: dJ/dz with the heading pulled back through the curve ---------------------------

def _scenario(agents, horizon=6.0):
    return grid_scenario(agents, horizon=horizon)


class _Events:
    """The event signature of a problem at internal ``z``."""

    def __init__(self, P):
        self.P = P

    def __call__(self, z):
        P = self.P
        motions = P.fly(z)
        pos = np.stack([m.position for m in motions])
        head = np.stack([m.heading for m in motions])
        args = P.sensing().arguments()[0]
        return _in_sector(pos, head, args, P.sensors)


def _problem_check(P, z, rng, count=6, at_least=5):
    J, g = P.cost_and_gradient(z)
    assert J == pytest.approx(P.cost(z), rel=1e-13) and np.all(np.isfinite(g))
    dirs = [d / np.linalg.norm(d) for d in rng.normal(size=(count, z.size))]
    sig = _Events(P)
    errors, kinked = [], []
    floor = 1e-2 * np.linalg.norm(g)
    eps = 1e-6
    for d in dirs:
        fd = (P.cost(z + eps * d) - P.cost(z - eps * d)) / (2 * eps)
        errors.append(abs(fd - g @ d) / max(abs(g @ d), floor))
        kinked.append(not np.array_equal(sig(z + eps * d), sig(z - eps * d)))
    errors, kinked = np.array(errors), np.array(kinked)
    assert np.sum(errors < 1e-5) >= at_least, (errors, kinked)
    assert np.all((errors < 1e-5) | kinked), (errors, kinked)
    return g


def _without_heading(P, z):
    """The gradient with the heading cotangent dropped (what an engine that ignored the
    heading's dependence on z would give)."""
    motions = P.fly(z)
    pos = np.stack([m.position for m in motions])
    args, kw = P.sensing().arguments()
    _, G, _ = unc.cost_and_gradients(pos, *args, **kw, headings=P.headings(motions))
    return P.pullback(motions, G)


@pytest.mark.parametrize("family", FAMILIES)
@pytest.mark.parametrize("model", list(MODELS))
def test_problem_gradient_for_every_model_and_family(model, family):
    kind, options = FAMILY_CASES[family]
    P = Problem(_scenario([Agent(1.0, 1.0, kind, options=dict(options)) for _ in range(2)]))
    P.sensors = (MODELS[model],) * 2
    z = P.initial(1)
    g = _problem_check(P, z, np.random.default_rng(2))
    if MODELS[model].uses_heading:  # the heading's term is there, and it matters
        assert np.linalg.norm(g - _without_heading(P, z)) > 1e-3 * np.linalg.norm(g)


def _curvy(order=4, scale=1.0):
    """A Fourier curve with strong higher harmonics (tight loops: high curvature)."""
    given = {"ax_0": 3.0, "ay_0": 3.0, "ax_1": 1.5 * scale, "ay_1": 1.5 * scale,
             "ax_3": 0.6 * scale, "ay_3": 0.5 * scale, "ax_4": 0.45 * scale,
             "ay_4": 0.4 * scale, "phx_3": 0.3, "phy_4": 1.1, "fx": 1.0}
    return Agent(0.8, 1.0, "fourier", options={"order": order},
                 initial={k: v for k, v in given.items()
                          if "_" not in k or int(k.split("_")[1]) <= order})


@pytest.mark.parametrize("model", CAMERAS)
def test_camera_heading_term_on_high_curvature_curves(model):
    """Tight loops (a Fourier curve with strong 3rd and 4th harmonics) and a small ellipse:
    the heading turns fast, and c''(rho) and drho/dz carry much of the gradient."""
    agents = [_curvy(), Agent(0.8, 1.0, "ellipse",
                              initial={"cx": 2.5, "cy": 3.5, "a": 0.45, "b": 0.3})]
    P = Problem(_scenario(agents))
    P.sensors = (MODELS[model],) * 2
    z = P.initial(0)
    c2 = np.hypot(*P.families[0].curve(z[P.slices[0]], np.linspace(0, 1, 200), 2).T)
    assert c2.max() > 100.0  # high curvature indeed
    g = _problem_check(P, z, np.random.default_rng(4), count=8, at_least=6)
    assert np.linalg.norm(g - _without_heading(P, z)) > 1e-2 * np.linalg.norm(g)


def test_mixed_team_of_every_model():
    """One problem, a different model per agent (and family)."""
    names = ["camera-gaussian", "gaussian", "quadratic", "camera-linear"]
    agents = [Agent(1.0, 1.0, FAMILY_CASES[f][0], options=dict(FAMILY_CASES[f][1]))
              for f in FAMILIES]
    P = Problem(_scenario(agents))
    P.sensors = tuple(MODELS[n] for n in names)
    z = P.initial(3)
    J = P.cost(z)
    P2 = Problem(_scenario(agents))
    assert J != pytest.approx(P2.cost(z), rel=1e-3)  # the models matter
    _problem_check(P, z, np.random.default_rng(5), count=8, at_least=6)


def test_pinned_start_and_acceleration_limit_with_a_camera():
    """A start-pinned curve (what re-planning and ``simulate`` fly) with a max_acceleration:
    the objective of coverage and the acceleration penalty, heading term included."""
    agents = [dataclasses.replace(_curvy(order=3, scale=0.7), start=(2.0, 2.5),
                                  max_acceleration=4.0, start_heading=30.0),
              Agent(1.0, 1.2, "spline", options={"control_points": 6}, start=(4.0, 4.0))]
    P = Problem(_scenario(agents))
    P.sensors = (MODELS["camera-gaussian"], MODELS["camera-linear"])
    assert type(P.families[0]).__name__ == "PinnedStart"
    z = P.initial(0)
    obj = Objective(P, [(1.0, Coverage()), (50.0, AccelerationPenalty())])
    ev = obj.evaluate(z)
    assert ev.parts["acceleration"] > 0.0  # the limit is active
    rng = np.random.default_rng(6)
    sig = _Events(P)
    errors, kinked = [], []
    for _ in range(6):
        d = rng.normal(size=z.size)
        d /= np.linalg.norm(d)
        fd = (obj.evaluate(z + 1e-6 * d, False).value
              - obj.evaluate(z - 1e-6 * d, False).value) / 2e-6
        errors.append(abs(fd - ev.gradient @ d) / max(abs(ev.gradient @ d),
                                                      1e-2 * np.linalg.norm(ev.gradient)))
        kinked.append(not np.array_equal(sig(z + 1e-6 * d), sig(z - 1e-6 * d)))
    errors = np.array(errors)
    assert np.sum(errors < 1e-5) >= 5 and np.all((errors < 1e-5) | np.array(kinked)), errors
    # the objective's coverage part is the problem's J and gradient
    J, g = P.cost_and_gradient(z)
    assert ev.parts["uncertainty"] == pytest.approx(J, rel=1e-13)


def test_point_to_point_gradients_sum_to_the_gradient():
    """Problem.per_target_gradients (the point-to-point method) with cameras: the targets'
    gradients sum to J's, the heading term included."""
    agents = [Agent(1.0, 1.0, "fourier", options={"order": 3}) for _ in range(2)]
    P = Problem(_scenario(agents, horizon=4.0))
    P.sensors = (MODELS["camera-gaussian"], LINEAR)
    z = P.initial(2)
    _, g = P.cost_and_gradient(z)
    per = P.per_target_gradients(P.fly(z))
    assert per.shape == (25, z.size)
    np.testing.assert_allclose(per.sum(axis=0), g, rtol=1e-10, atol=1e-12 * np.abs(g).max())


# -- the JAX cross-check -----------------------------------------------------------------------

@pytest.mark.slow
@pytest.mark.parametrize("model", ["gaussian", "camera-linear", "camera-gaussian"])
def test_jax_engine_agrees_with_ipa(model):
    """J and the gradient of the JAX engine (its heading from the curve's derivative, all of
    it differentiated by JAX) agree with IPA's."""
    from persistmon.optimize.alternatives import JaxObjective

    agents = [_curvy(order=4, scale=0.8), Agent(1.0, 1.0, "fourier", options={"order": 2})]
    P = Problem(_scenario(agents, horizon=5.0))
    P.sensors = (MODELS[model], QUADRATIC)
    z = P.initial(0)
    J, g = P.cost_and_gradient(z)
    value, grad, Jj, _ = JaxObjective(P, [(1.0, Coverage())], z).evaluate(z)
    assert value == Jj == pytest.approx(J, rel=1e-12)
    np.testing.assert_allclose(grad, g, rtol=1e-8, atol=1e-10 * np.abs(g).max())


# -- consumers: the grid planner, the baselines, online detection ---------------------------------

def test_grid_planner_and_baselines_with_cameras():
    from persistmon.baselines import lawnmower_positions, tsp_patrol_cost
    from persistmon.planners import grid_plan

    agents = [Agent(1.0, 1.0, "fourier", options={"order": 2}) for _ in range(2)]
    P = Problem(_scenario(agents, horizon=8.0))
    lin = tsp_patrol_cost(P)
    P.sensors = (mk("camera", half_angle=40.0), MODELS["camera-gaussian"])
    cam = tsp_patrol_cost(P)
    assert cam > lin  # a narrow camera sees less of the same tour
    positions, info = grid_plan(P, horizon_steps=2)
    args, kw = P.sensing().arguments()
    assert info["cost"] == pytest.approx(unc.cost_from_positions(positions, *args, **kw),
                                         rel=1e-12)
    assert np.isfinite(info["cost"]) and info["feasibility"]["feasible"]
    lanes = np.unique(np.round(lawnmower_positions(P)[0, :, 1], 9))
    assert np.diff(lanes).max() <= np.sin(np.deg2rad(35.0)) + 1e-9  # the narrower swath


def test_online_detection_uses_the_heading():
    from persistmon.online import detections, edge_detections

    cam = mk("camera", half_angle=45.0)
    pos = np.array([[[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]]])  # flying east
    ahead, behind, side = [0.8, 0.1], [-0.7, 0.0], [0.2, 0.7]
    pts = np.array([ahead, behind, side])
    hit = detections(pos, pts, np.array([1.0]), sensing=[cam])
    assert hit.tolist() == [[True, False, False]] * 3
    assert detections(pos, pts, np.array([1.0]), sensing=[LINEAR]).all()
    west = -travel_headings(pos)
    assert detections(pos, pts, np.array([1.0]), sensing=[cam],
                      headings=west).tolist() == [[False, True, False]] * 3
    # an obstacle whose edge is in range but outside the sector is not sensed, ahead it is
    obs = np.array([[-1.2, 0.0, 0.4], [1.2, 0.0, 0.4]])
    assert edge_detections(pos, obs, np.array([1.0]), [cam]).tolist() == [[False, True]] * 3
    assert edge_detections(pos, obs, np.array([1.0]), [LINEAR]).all()
    assert CAMERA_KIND == cam.kind


# -- every optimizer ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def camera_team():
    import persistmon as pm

    scn = pm.load_scenario("examples/thesis-multi-agent.toml")
    agents = tuple(dataclasses.replace(a, sensing=m)  # Agent.sensing: the agent's own model
                   for a, m in zip(scn.agents, (MODELS["camera-gaussian"], MODELS["gaussian"]),
                                   strict=True))
    return dataclasses.replace(scn, agents=agents, mission=dataclasses.replace(
        scn.mission, horizon=12.0, time_step=0.02))


def test_problem_reads_the_agents_models(camera_team):
    P = Problem(camera_team)
    assert P.sensors == (MODELS["camera-gaussian"], MODELS["gaussian"]) and P.uses_heading


@pytest.mark.slow
@pytest.mark.parametrize("method", ["default", "lbfgsb", "continuation", "armijo",
                                    "gd-normalized", "gd-per-target", "lbfgsb-fd",
                                    "lbfgsb-jax", "cmaes", "stochastic-comparison"])
def test_every_method_descends_a_camera_team(camera_team, method):
    """The optimizers descend J of a team with a camera, and the J they report is the
    problem's (the camera looking along the curves' tangents)."""
    from persistmon.optimize import method_names, optimize

    assert method in method_names()
    res = optimize(camera_team, method, iterations=20 if method == "cmaes" else 4, starts=1,
                   seed=1)
    assert res.cost < res.initial_cost
    P = Problem(camera_team)
    assert res.cost == pytest.approx(P.cost(P.to_internal(res.parameters)), rel=1e-12)


def test_a_model_named_without_its_parameters_is_one_line_naming_the_field(tmp_path):
    """``sensing_model = "gaussian"`` (a model that needs parameters, named alone): the
    problem refuses it in one line naming the file and the field."""
    import persistmon as pm
    from persistmon.errors import ScenarioError

    text = open("examples/thesis-multi-agent.toml").read()
    path = tmp_path / "bell.toml"
    path.write_text(text.replace('trajectory = "fourier"', 'trajectory = "fourier"\n'
                                 'sensing_model = "gaussian"', 1))
    with pytest.raises(ScenarioError) as info:
        Problem(pm.load_scenario(path))
    assert str(info.value) == (f"{path}: agents[0].sensing_model: sigma must be given for "
                               "the gaussian model")


@pytest.mark.slow
def test_simulate_with_a_camera_team():
    """Closed loop with cameras: re-plans pin each curve to where its agent is (a
    PinnedStart) and keep the agents' models; hidden targets are found by the camera's own
    detection (ahead of it), and the realized J is the flown paths' (direction of travel)."""
    import persistmon as pm
    from persistmon.online import simulate

    scn = pm.load_scenario("examples/hidden-world.toml")
    cam = mk("camera", half_angle=60.0, range_model="quadratic")
    agents = tuple(dataclasses.replace(a, sensing=cam) for a in scn.agents)
    scn = dataclasses.replace(scn, agents=agents,
                              mission=dataclasses.replace(scn.mission, horizon=40.0))
    sim = simulate(scn, seed=0, iterations=10, starts=1, replan_iterations=5, reference=False)
    world = Problem(scn)
    assert world.sensors == (cam,) * len(agents)
    args, kw = world.sensing().arguments()
    assert sim.cost == pytest.approx(unc.cost_from_positions(sim.positions, *args, **kw),
                                     rel=1e-12)
    assert sim.replans  # something was learned, and the re-plans ran with the cameras


@pytest.mark.parametrize("sigma, message", [
    (1e-300, r"sigma must be in \[1e-100, 1e\+100\] \(got 1e-300\)"),
    (1e300, r"sigma must be in \[1e-100, 1e\+100\] \(got 1e\+300\)")])
def test_an_extreme_sigma_is_refused_by_name(sigma, message):
    """sigma whose square is no normal float (it divided by zero, or made the cut-off
    infinite and J silently the quadratic's) is refused, naming it."""
    with pytest.raises(ValueError, match=message):
        mk("gaussian", sigma=sigma)


def test_a_sigma_flat_over_the_disc_is_refused():
    """sigma over 1e100 radii: the cut-off's 1 - e_r loses every digit (an infinite
    constant); the constants say so instead of dividing by zero."""
    model = mk("gaussian", sigma=1e90)
    with pytest.raises(ValueError, match="at most 1e100 times the sensing radius"):
        model.constants(np.array([1e-20]))
    assert np.isfinite(model.constants(np.array([1e-5]))[3])
