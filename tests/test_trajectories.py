"""Trajectory families: derivatives in rho and z against finite differences, coordinates,
defaults inside the mission, bounds, periodicity and option checking."""

from __future__ import annotations

import numpy as np
import pytest

from persistmon.trajectories import (
    FAMILIES,
    EllipseFamily,
    FourierFamily,
    LissajousFamily,
    SplineFamily,
    make_family,
)

WIDTH, HEIGHT = 6.0, 6.0

CASES = {
    "fourier-1": lambda: FourierFamily(order=1),
    "fourier-3": lambda: FourierFamily(order=3),
    "lissajous-1-2": lambda: LissajousFamily(frequencies=(1, 2)),
    "lissajous-3-2": lambda: LissajousFamily(frequencies=(3, 2)),
    "ellipse": lambda: EllipseFamily(),
    "spline-5": lambda: SplineFamily(control_points=5),
    "spline-12": lambda: SplineFamily(control_points=12),
}


def test_cases_cover_every_family():
    assert {make().kind for make in CASES.values()} == set(FAMILIES)


@pytest.fixture(scope="module", params=list(CASES), ids=list(CASES))
def family(request):
    return CASES[request.param]()


def params(fam, seed=0):
    """A generic internal z: the seeded default, nudged off any special values (fx = 1, ...)."""
    rng = np.random.default_rng(seed)
    z = fam.default(WIDTH, HEIGHT, rng)
    z = z + 0.05 * rng.normal(size=z.size)
    if isinstance(fam, FourierFamily):
        z[-1] = 1.37  # an irrational-looking fx, so its derivative is exercised
    return z


def extent(fam):
    return 1.0 if fam.period is not None else 4.0


def rhos(fam, n=57, seed=1):
    rng = np.random.default_rng(seed)
    return rng.uniform(0.0, extent(fam), n)


def scale(a):
    return max(1.0, float(np.max(np.abs(a))))


# -- derivatives --------------------------------------------------------------------------------

@pytest.mark.parametrize("d", [0, 1])
def test_jacobian_matches_central_differences(family, d):
    z = params(family)
    rho = rhos(family)
    jac = family.jacobian(z, rho, d)
    assert jac.shape == (rho.size, 2, family.size)
    h = 1e-6
    fd = np.empty_like(jac)
    for p in range(family.size):
        e = np.zeros(family.size)
        e[p] = h
        fd[..., p] = (family.curve(z + e, rho, d) - family.curve(z - e, rho, d)) / (2 * h)
    np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-7 * scale(jac))


@pytest.mark.parametrize("d", [1, 2])
def test_rho_derivatives_match_central_differences(family, d):
    z = params(family)
    rho = rhos(family)
    h = 1e-6
    fd = (family.curve(z, rho + h, d - 1) - family.curve(z, rho - h, d - 1)) / (2 * h)
    exact = family.curve(z, rho, d)
    assert exact.shape == (rho.size, 2)
    np.testing.assert_allclose(exact, fd, rtol=0, atol=1e-6 * scale(exact))


@pytest.mark.parametrize("d", [0, 1])
def test_vjp_is_the_jacobian_contracted(family, d):
    z = params(family)
    rho = rhos(family, 200)
    cot = np.random.default_rng(2).normal(size=(rho.size, 2))
    cot[::7] = 0.0  # zero rows are skipped by some implementations
    expected = np.einsum("na,nap->p", cot, family.jacobian(z, rho, d))
    got = family.vjp(z, rho, cot, d)
    assert got.shape == (family.size,)
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10 * scale(expected))


def test_curve_and_tangent_are_the_curve_and_its_derivative(family):
    z = params(family)
    rho = rhos(family, 200)
    pos, vel, aux = family.curve_and_tangent(z, rho)
    np.testing.assert_array_equal(pos, family.curve(z, rho, 0))
    np.testing.assert_array_equal(vel, family.curve(z, rho, 1))
    assert aux is None or (aux.ndim == 2 and aux.shape[0] == rho.size)


def test_tangent_on_panels_is_the_derivative_at_the_nodes(family):
    z = params(family)
    nodes = np.array([0.1, 0.5, 0.93])
    h = 1.0 / family.panels_per_unit
    first, count = 3, 2 * family.panels_per_unit + 5  # beyond one unit (period) of rho
    vel, aux = family.tangent_on_panels(z, first, count, h, nodes)
    rho = (np.arange(first, first + count)[:, None] + nodes[None, :]) * h
    assert vel.shape == (count, nodes.size, 2)
    exact = family.curve(z, rho.ravel(), 1).reshape(vel.shape)
    np.testing.assert_allclose(vel, exact, rtol=0, atol=1e-12 * scale(exact))
    assert aux is None or (aux.ndim == 2 and aux.shape[0] == rho.size)


@pytest.mark.parametrize("d", [0, 1])
def test_vjp_with_the_aux_of_the_same_points(family, d):
    """What curve_and_tangent / tangent_on_panels hand the vjp changes nothing but speed."""
    z = params(family)
    rng = np.random.default_rng(3)
    rho = rhos(family, 200)
    _, _, aux = family.curve_and_tangent(z, rho)
    h = 1.0 / family.panels_per_unit
    nodes = np.array([0.2, 0.7])
    _, node_aux = family.tangent_on_panels(z, 0, 40, h, nodes)
    node_rho = ((np.arange(40)[:, None] + nodes[None, :]) * h).ravel()
    for r, a in ((rho, aux), (node_rho, node_aux)):
        cot = rng.normal(size=(r.size, 2))
        cot[::5] = 0.0
        keep = np.arange(r.size) % 3 != 1  # a subset of the rows, as the pullback passes
        got = family.vjp(z, r[keep], cot[keep], d, aux=None if a is None else a[keep])
        expected = family.vjp(z, r[keep], cot[keep], d)
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12 * scale(expected))


# -- Fourier: the fundamental turned from point to point --------------------------------------
# Along a flight the Fourier kernels turn the fundamental's sin / cos by the small increments of
# the angle (exact sines at every 32nd point and after any large or non-finite step). Held here
# against the direct evaluation, np.sin of every harmonic's angle.

def _fourier_direct(fam, z, rho, d):
    G = fam.order
    x0, y0, xs, xc, ys, yc, fx = fam._split(z)
    w = 2 * np.pi * np.arange(1, G + 1)
    tx, ty = np.multiply.outer(rho, w * fx), np.multiply.outer(rho, w)
    if d == 0:
        return np.column_stack([x0 + np.sin(tx) @ xs + np.cos(tx) @ xc,
                                y0 + np.sin(ty) @ ys + np.cos(ty) @ yc])
    return np.column_stack([np.cos(tx) @ (w * fx * xs) - np.sin(tx) @ (w * fx * xc),
                            np.cos(ty) @ (w * ys) - np.sin(ty) @ (w * yc)])


def _fundamental_direct(z, rho):
    ax, ay = 2.0 * np.pi * z[-1] * rho, 2.0 * np.pi * rho
    return np.column_stack([np.sin(ax), np.cos(ax), np.sin(ay), np.cos(ay)])


def _flight_like_rhos(rng):
    """Monotone, as from the arc-length inversion (a few steps per panel, a varying speed,
    stops), and the cases the turning must notice: steps above its limit, a step back, a
    non-monotone stretch, repeated values; over rho in [0, 10]."""
    steps = rng.uniform(0.0, 0.0043, 20000) * (1.0 + 0.9 * np.sin(np.arange(20000) / 300.0))
    steps[rng.integers(0, steps.size, 40)] = 0.0
    steps[rng.integers(0, steps.size, 10)] = 0.05  # 2 pi fx 0.05 > 0.1: exact there
    steps[rng.integers(0, steps.size, 10)] *= -1.0
    rho = np.concatenate([[0.0], np.cumsum(steps)])
    rho[7000:7300] = rng.permutation(rho[7000:7300])
    return rho * (10.0 / rho.max())


@pytest.mark.parametrize("order", [1, 2, 3])
@pytest.mark.parametrize("fx", [0.25, 1.0, 1.37, 3.0])
def test_fourier_turned_fundamental_is_the_direct_one(order, fx):
    fam = FourierFamily(order=order)
    rng = np.random.default_rng(order)
    z = fam.default(WIDTH, HEIGHT, rng)
    z[-1] = fx
    for rho in (_flight_like_rhos(rng), np.linspace(0.0, 10.0, 40001),
                rng.uniform(0.0, 10.0, 20001), np.sort(rng.uniform(0.0, 10.0, 20001))):
        pos, vel, aux = fam.curve_and_tangent(z, rho)
        np.testing.assert_allclose(aux, _fundamental_direct(z, rho), rtol=0, atol=2e-15)
        np.testing.assert_allclose(pos, _fourier_direct(fam, z, rho, 0), rtol=0, atol=1e-13)
        exact = _fourier_direct(fam, z, rho, 1)
        np.testing.assert_allclose(vel, exact, rtol=0, atol=1e-13 * scale(exact))
        # curve() evaluates the same way (motion holds it to the positions it flew)
        np.testing.assert_array_equal(fam.curve(z, rho, 0), pos)
        np.testing.assert_array_equal(fam.curve(z, rho, 1), vel)


def test_fourier_non_finite_rho_stays_local():
    fam = FourierFamily(order=2)
    z = params(fam)
    rho = np.linspace(0.0, 3.0, 3001)
    rho[[100, 101, 1000, 2000]] = [np.nan, np.inf, -np.inf, np.nan]
    pos, vel, aux = fam.curve_and_tangent(z, rho)
    bad = ~np.isfinite(rho)
    assert np.all(np.isnan(pos[bad])) and np.all(np.isnan(vel[bad])) and np.all(np.isnan(aux[bad]))
    good = ~bad
    np.testing.assert_allclose(aux[good], _fundamental_direct(z, rho[good]), rtol=0, atol=2e-15)
    np.testing.assert_allclose(pos[good], _fourier_direct(fam, z, rho[good], 0), rtol=0,
                               atol=1e-13)


@pytest.mark.parametrize("fx", [0.25, 1.37, 3.0])
def test_fourier_tangent_on_many_panels_is_the_direct_one(fx):
    """Panel starts turned by the fixed step, exact every 32 panels: from a first panel off
    that grid and over 1500 panels (the thesis flights' table)."""
    fam = FourierFamily(order=3)
    z = params(fam)
    z[-1] = fx
    nodes = np.array([0.0199, 0.1017, 0.2372, 0.4083, 0.5917, 0.7628, 0.8983, 0.9801])
    h = 1.0 / fam.panels_per_unit
    first, count = 13, 1500
    vel, aux = fam.tangent_on_panels(z, first, count, h, nodes)
    rho = ((np.arange(first, first + count)[:, None] + nodes[None, :]) * h).ravel()
    # the angle at a node is the panel's start plus the node's offset, not 2 pi fx rho as
    # rounded: the two differ by the rounding of the angle (up to ~200 here), as they did
    # when every start had its own np.sin
    angle = 2.0 * np.pi * max(fx, 1.0) * rho[:, None]
    err = np.abs(aux - _fundamental_direct(z, rho))
    assert np.all(err <= 2e-15 + 2.0 * np.finfo(float).eps * angle), err.max()
    exact = _fourier_direct(fam, z, rho, 1).reshape(vel.shape)
    np.testing.assert_allclose(vel, exact, rtol=0, atol=2e-13 * scale(exact))


@pytest.mark.parametrize("order", [1, 2, 3])
@pytest.mark.parametrize("d", [0, 1])
def test_fourier_vjp_on_a_flight_is_the_jacobian_contracted(order, d):
    """On long monotone rho (with the aux of curve_and_tangent, a subset of its rows as the
    pullback passes, and without it) to rounding of the sum."""
    fam = FourierFamily(order=order)
    rng = np.random.default_rng(10 + order)
    z = params(fam, seed=order)
    rho = _flight_like_rhos(rng)
    _, _, aux = fam.curve_and_tangent(z, rho)
    cot = rng.normal(size=(rho.size, 2))
    cot[rng.random(rho.size) < 0.2] = 0.0
    keep = rng.random(rho.size) < 0.8
    jac = fam.jacobian(z, rho[keep], d)
    terms = np.einsum("na,nap->np", cot[keep], jac)
    expected = terms.sum(axis=0)
    size = np.abs(terms).sum(axis=0)  # what the rounding of the sum scales with
    for a in (aux[keep], None):
        got = fam.vjp(z, rho[keep], cot[keep], d, aux=a)
        err = np.abs(got - expected)
        assert np.all(err <= 1e-14 * size), err.max()


# -- coordinates -------------------------------------------------------------------------------

def test_public_internal_round_trip(family):
    z = params(family)
    x = family.to_public(z)
    assert x.shape == z.shape
    assert len(family.get_public_names()) == x.size == family.size
    np.testing.assert_allclose(family.to_internal(x), z, rtol=1e-12, atol=1e-12)
    # and from the public side, with phases in (-pi, pi) and positive amplitudes
    np.testing.assert_allclose(family.to_public(family.to_internal(x)), x, rtol=1e-12,
                               atol=1e-12)


def test_public_and_internal_give_the_same_curve(family):
    """The public parameters describe the same curve (checked on the thesis form for Fourier)."""
    z = params(family)
    x = family.to_public(z)
    rho = rhos(family)
    if isinstance(family, FourierFamily):
        G = family.order
        g = np.arange(1, G + 1)
        ax, ay = x[2:2 + G], x[2 + G:2 + 2 * G]
        phx, phy = x[2 + 2 * G:2 + 3 * G], x[2 + 3 * G:2 + 4 * G]
        fx = x[-1]
        cx = x[0] + np.sin(2 * np.pi * np.outer(rho, g) * fx + phx) @ ax
        cy = x[1] + np.sin(2 * np.pi * np.outer(rho, g) + phy) @ ay
        np.testing.assert_allclose(family.curve(z, rho), np.column_stack([cx, cy]), atol=1e-12)
    else:
        np.testing.assert_array_equal(x, z)


def test_internal_jacobian_matches_central_differences(family):
    x = family.to_public(params(family))
    jac = family.internal_jacobian(x)
    assert jac.shape == (family.size, family.size)
    h = 1e-6
    fd = np.empty_like(jac)
    for p in range(family.size):
        e = np.zeros(family.size)
        e[p] = h
        fd[:, p] = (family.to_internal(x + e) - family.to_internal(x - e)) / (2 * h)
    np.testing.assert_allclose(jac, fd, rtol=0, atol=1e-8 * scale(jac))


# -- defaults, bounds, periodicity --------------------------------------------------------------

SEEDS = range(20)


def test_default_is_inside_the_mission(family):
    rho = np.linspace(0.0, extent(family), 4001)
    for seed in SEEDS:
        z = family.default(WIDTH, HEIGHT, np.random.default_rng(seed))
        assert z.shape == (family.size,)
        c = family.curve(z, rho)
        assert np.all(c >= 0.0), (seed, c.min(axis=0))
        assert np.all(c <= [WIDTH, HEIGHT]), (seed, c.max(axis=0))


def test_default_in_another_mission_shape(family):
    width, height = 10.0, 3.0
    rho = np.linspace(0.0, extent(family), 4001)
    for seed in range(5):
        c = family.curve(family.default(width, height, np.random.default_rng(seed)), rho)
        assert np.all(c >= 0.0) and np.all(c <= [width, height]), seed


def test_default_is_seeded(family):
    a = family.default(WIDTH, HEIGHT, np.random.default_rng(7))
    b = family.default(WIDTH, HEIGHT, np.random.default_rng(7))
    c = family.default(WIDTH, HEIGHT, np.random.default_rng(8))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)


def test_bounds_contain_the_default(family):
    lo, hi = family.bounds(WIDTH, HEIGHT)
    assert lo.shape == hi.shape == (family.size,)
    assert np.all(lo < hi)
    for seed in SEEDS:
        z = family.default(WIDTH, HEIGHT, np.random.default_rng(seed))
        assert np.all((lo <= z) & (z <= hi)), seed


def test_periodic_families_repeat(family):
    z = params(family)
    period = family.period
    if period is None:  # Fourier: periodic with period 1 when fx = 1 (the thesis' start)
        assert isinstance(family, FourierFamily)
        z[-1] = 1.0
        period = 1.0
    rho = rhos(family)
    for d in (0, 1, 2):
        a = family.curve(z, rho, d)
        b = family.curve(z, rho + period, d)
        np.testing.assert_allclose(b, a, rtol=0, atol=1e-9 * scale(a))


def test_names_are_unique_and_sized(family):
    assert len(family.names) == family.size == len(set(family.names))
    assert len(set(family.get_public_names())) == family.size


# -- options ------------------------------------------------------------------------------------

@pytest.mark.parametrize("kind", list(FAMILIES))
def test_unknown_option_is_a_value_error(kind):
    with pytest.raises(ValueError, match="^colour is not an option"):
        FAMILIES[kind].from_options({"colour": "red"})
    with pytest.raises(ValueError):
        make_family(kind, {"colour": "red"})


def test_known_options():
    assert make_family("fourier", {"order": 3}).size == 2 + 4 * 3 + 1
    assert make_family("spline", {"control_points": 5}).size == 10
    assert make_family("lissajous", {"frequencies": [3, 2]}).frequencies == (3, 2)
    assert make_family("ellipse").size == 6
    with pytest.raises(ValueError, match="^order must be an integer >= 1"):
        FourierFamily.from_options({"order": 0})
    with pytest.raises(ValueError, match="^control_points must be an integer >= 3"):
        SplineFamily.from_options({"control_points": 2})
    with pytest.raises(ValueError, match="^frequencies must be two integers"):
        LissajousFamily.from_options({"frequencies": [1, 0]})
    with pytest.raises(ValueError, match="unknown trajectory"):
        make_family("circle")
