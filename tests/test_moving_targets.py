"""Moving targets (issue #6): the ``motion`` field, the target paths, and J and its exact
gradient with targets that move.

The gradient checks follow tests/test_gradient.py: central differences along random unit
directions, every direction whose FD segment crosses no true event (a sample entering or
leaving a sensing disc or the line of sight, a Q reaching 0) must agree to 1e-5, and most
directions (and the median) must, on short horizons where J is smooth along most directions.
"""

from __future__ import annotations

import dataclasses
import pickle
from pathlib import Path

import numpy as np
import pytest

import persistmon as pm
from persistmon import Agent, Mission, Obstacle, Problem, Scenario, Target, TargetMotion
from persistmon import uncertainty as unc
from persistmon.costs import NearestPoint, Objective
from persistmon.sensing import joint_detection
from test_gradient import assert_gradient, relative_errors, unit_directions

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
TOL = 1e-5
STEP = 1e-6


# -- the scenario field ----------------------------------------------------------------------

BASE = """
[mission]
width = 6.0
height = 5.0
horizon = 10.0

[uncertainty]
growth_rate = 0.1
reduction_rate = 3.0

[[targets]]
x = 1.0
y = 1.0

[[targets]]
x = 3.0
y = 4.0
{motion}

[[agents]]
sensing_radius = 1.0
"""


def load(tmp_path, motion):
    path = tmp_path / "mission.toml"
    path.write_text(BASE.replace("{motion}", motion))
    return pm.load_scenario(path)


BAD_MOTIONS = [
    ('motion = { kind = "spiral" }',
     'targets[1].motion.kind must be "linear" or "circle" (got "spiral")'),
    ('motion = { velocity = [1, 2] }', "targets[1].motion.kind is required"),
    ('motion = { kind = 3 }', 'targets[1].motion.kind must be "linear" or "circle" (got 3)'),
    ("motion = 2", "targets[1].motion must be a table (got 2)"),
    ('motion = { kind = "linear" }', "targets[1].motion.velocity is required"),
    ('motion = { kind = "linear", velocity = [1.0] }',
     "targets[1].motion.velocity must be two numbers [x, y] (got [1.0])"),
    ('motion = { kind = "linear", velocity = 1.0 }',
     "targets[1].motion.velocity must be two numbers [x, y] (got 1.0)"),
    ('motion = { kind = "linear", velocity = [1.0, "up"] }',
     "targets[1].motion.velocity must be a number (got 'up')"),
    ('motion = { kind = "linear", velocity = [1.0, nan] }',
     "targets[1].motion.velocity must be finite"),
    ('motion = { kind = "linear", velocity = [1.0, 0.0], speed = 2 }',
     "targets[1].motion.speed is not a known field (known: kind, velocity)"),
    ('motion = { kind = "linear", velocity = [1.0, 0.0], period = 2 }',
     "targets[1].motion.period is not a known field (known: kind, velocity)"),
    ('motion = { kind = "circle", period = 5 }', "targets[1].motion.center is required"),
    ('motion = { kind = "circle", center = [3.0, 3.0] }',
     "targets[1].motion.period is required"),
    ('motion = { kind = "circle", center = [3.0, 3.0], period = 0 }',
     "targets[1].motion.period must not be 0"),
    ('motion = { kind = "circle", center = [3.0, 3.0], period = true }',
     "targets[1].motion.period must be a number (got True)"),
    ('motion = { kind = "circle", center = [3.0], period = 5 }',
     "targets[1].motion.center must be two numbers [x, y]"),
    ('motion = { kind = "circle", center = [3.0, 3.0], period = 5, velocity = [1, 0] }',
     "targets[1].motion.velocity is not a known field (known: kind, center, period)"),
    # radius 1.5 around (3, 2.5) reaches y = 4.0 only: inside; around (3, 2) it reaches 0
    # exactly (inside), around (3, 1.8) below 0, around (1, 4) beyond x = 0
    ('motion = { kind = "circle", center = [3.0, 1.8], period = 5 }',
     "targets[1].motion.center must leave the whole circle"),
    ('motion = { kind = "circle", center = [1.0, 4.0], period = 5 }',
     "targets[1].motion.center must leave the whole circle"),
]


@pytest.mark.parametrize("motion, message", BAD_MOTIONS, ids=[m for m, _ in BAD_MOTIONS])
def test_bad_motion_is_one_line_naming_file_and_field(tmp_path, motion, message):
    with pytest.raises(pm.ScenarioError) as info:
        load(tmp_path, motion)
    text = str(info.value)
    assert "\n" not in text
    assert text.startswith(f"{tmp_path / 'mission.toml'}: targets[1].motion"), text
    assert message in text, text


def test_motion_is_not_a_grid_field(tmp_path):
    path = tmp_path / "mission.toml"
    path.write_text(BASE.replace("{motion}", "") + """
[target_grid]
x = [1.0, 5.0]
y = [1.0, 4.0]
shape = [2, 2]
motion = { kind = "linear", velocity = [1.0, 0.0] }
""")
    with pytest.raises(pm.ScenarioError, match=r"mission.toml: target_grid.motion is not a known"):
        pm.load_scenario(path)


def test_good_motions_load(tmp_path):
    scn = load(tmp_path, 'motion = { kind = "linear", velocity = [0.5, -0.25] }')
    assert scn.moving_targets
    assert scn.targets[0].motion is None
    assert scn.targets[1].motion == TargetMotion("linear", velocity=(0.5, -0.25))
    circle = load(tmp_path, 'motion = { kind = "circle", center = [3.0, 2.0], period = -7 }')
    assert circle.targets[1].motion == TargetMotion("circle", center=(3.0, 2.0), period=-7.0)
    assert not load(tmp_path, "").moving_targets


def test_pickle_keeps_the_motion(tmp_path):
    scn = load(tmp_path, 'motion = { kind = "circle", center = [3.0, 2.5], period = 4 }')
    again = pickle.loads(pickle.dumps(scn))
    assert again == scn and again.targets[1].motion.kind == "circle"
    t = np.linspace(0, 10, 7)
    np.testing.assert_array_equal(again.target_positions_at(t), scn.target_positions_at(t))


# -- the paths -------------------------------------------------------------------------------

def brute_bounce(start, velocity, width, height, h, n):
    """Small straight steps, reflected at the edges (at most one reflection per axis and
    step, as ``h |v|`` is far below the mission's size)."""
    p = np.array(start, dtype=float)
    v = np.array(velocity, dtype=float)
    out = [p.copy()]
    for _ in range(n):
        p = p + h * v
        for a, size in ((0, width), (1, height)):
            if p[a] < 0.0:
                p[a], v[a] = -p[a], -v[a]
            elif p[a] > size:
                p[a], v[a] = 2.0 * size - p[a], -v[a]
        out.append(p.copy())
    return np.array(out)


@pytest.mark.parametrize("velocity", [(1.3, -0.7), (-2.9, 0.45), (0.0, 3.1)])
def test_bouncing_path_against_a_simulated_bounce(velocity):
    W, H, h, n = 6.0, 4.0, 1e-3, 40_000
    motion = TargetMotion("linear", velocity=velocity)
    exact = motion.positions(1.2, 3.1, np.arange(n + 1) * h, W, H)
    brute = brute_bounce((1.2, 3.1), velocity, W, H, h, n)
    assert exact.shape == (n + 1, 2)
    np.testing.assert_allclose(exact, brute, rtol=0, atol=1e-9)
    assert np.all((exact >= 0) & (exact <= (W, H)))
    # it really bounced, several times, on every axis that moves
    for a, size in ((0, W), (1, H)):
        if velocity[a]:
            assert abs(velocity[a]) * h * n > 3 * size
            assert np.sum(np.diff(np.sign(np.diff(exact[:, a]))) != 0) >= 3


def test_a_target_still_inside_is_exactly_where_it_is():
    motion = TargetMotion("linear", velocity=(0.0, 0.0))
    t = np.arange(101) * 0.1
    p = motion.positions(0.1, 5.9, t, 6.0, 6.0)  # 6 - (6 - 0.1) != 0.1 in floating point
    assert np.all(p == (0.1, 5.9))


@pytest.mark.parametrize("period", [8.0, -5.0])
def test_circle_path(period):
    cx, cy, x, y = 3.0, 2.5, 4.2, 3.4
    R = np.hypot(x - cx, y - cy)
    motion = TargetMotion("circle", center=(cx, cy), period=period)
    t = np.linspace(0.0, 2 * abs(period), 801)
    p = motion.positions(x, y, t, 6.0, 5.0)
    np.testing.assert_allclose(p[0], (x, y), atol=1e-15)
    np.testing.assert_allclose(np.hypot(p[:, 0] - cx, p[:, 1] - cy), R, rtol=1e-14)
    np.testing.assert_allclose(motion.positions(x, y, [abs(period)], 6.0, 5.0)[0], (x, y),
                               atol=1e-12)
    angle = np.unwrap(np.arctan2(p[:, 1] - cy, p[:, 0] - cx))
    np.testing.assert_allclose(np.diff(angle), 2 * np.pi / period * (t[1] - t[0]), rtol=1e-9)
    # a quarter period: a quarter turn, counter-clockwise for period > 0
    q = motion.positions(x, y, [abs(period) / 4], 6.0, 5.0)[0]
    turn = np.sign(period) * np.pi / 2
    a0 = np.arctan2(y - cy, x - cx)
    np.testing.assert_allclose(q, (cx + R * np.cos(a0 + turn), cy + R * np.sin(a0 + turn)),
                               atol=1e-14)


def test_target_positions_at_mixes_static_and_moving(tmp_path):
    scn = load(tmp_path, 'motion = { kind = "linear", velocity = [1.0, 0.5] }')
    t = np.array([0.0, 1.0, 4.0])
    track = scn.target_positions_at(t)
    assert track.shape == (3, 2, 2)
    assert np.all(track[:, 0] == (1.0, 1.0))
    np.testing.assert_allclose(track[:, 1], [[3.0, 4.0], [4.0, 4.5], [5.0, 4.0]], atol=1e-14)


# -- J, the numpy reference -----------------------------------------------------------------

def visible(pos, tgt, obs):
    """(N, M) whether the segment agent -> target misses every disc ``(x, y, r)``."""
    u = tgt[None, :, :] - pos[:, None, :]
    uu = np.sum(u * u, -1)
    ok = np.ones(uu.shape, dtype=bool)
    for cx, cy, r in obs:
        c = np.array([cx, cy]) - pos[:, None, :]
        t = np.clip(np.where(uu > 0, np.sum(c * u, -1) / np.where(uu > 0, uu, 1), 0), 0, 1)
        d = t[..., None] * u - c
        ok &= np.sum(d * d, -1) >= r * r
    return ok


def reference_cost(pos, track, A, B, q0, radius, dt, obs=()):
    """J by plain numpy: the joint detection at every step against the targets where they
    are then, the Lindley recursion (trapezoid in P), the trapezoid rule in time."""
    K = pos.shape[1] - 1
    P = np.empty((K + 1, track.shape[1]))
    for k in range(K + 1):
        if len(obs):
            dist = np.linalg.norm(pos[:, k, None, :] - track[k], axis=-1)
            p = np.maximum(0.0, 1.0 - dist / radius[:, None]) * visible(pos[:, k], track[k], obs)
            P[k] = 1.0 - np.prod(1.0 - p, axis=0)
        else:
            P[k] = joint_detection(pos[:, k], track[k], radius)
    q = np.array(q0, dtype=float)
    Q = [q]
    for k in range(K):
        q = np.maximum(0.0, q + dt * (A - 0.5 * B * (P[k] + P[k + 1])))
        Q.append(q)
    Q = np.array(Q)
    return dt * (0.5 * Q[0].sum() + Q[1:-1].sum() + 0.5 * Q[-1].sum()), Q


def moving_scenario(kinds=("fourier", "spline"), horizon=15.0, obstacles=(),
                    line_of_sight=False, initial=1.0):
    """6 x 6, a 3 x 3 grid of static targets, one bouncing and one circling target."""
    static = tuple(Target(float(x), float(y), 0.1, initial)
                   for y in (1.5, 3.0, 4.5) for x in (1.5, 3.0, 4.5))
    moving = (Target(1.0, 1.0, 0.15, initial, TargetMotion("linear", velocity=(0.55, 0.35))),
              Target(3.0, 5.0, 0.15, initial,
                     TargetMotion("circle", center=(3.0, 3.0), period=-9.0)))
    options = {"fourier": {"order": 2}, "spline": {"control_points": 6}}
    agents = tuple(Agent(1.0, 1.0, k, options=dict(options[k])) for k in kinds)
    return Scenario(Mission(6.0, 6.0, horizon, 0.01), targets=moving + static, agents=agents,
                    reduction_rate=3.0, obstacles=tuple(obstacles), line_of_sight=line_of_sight)


OBSTACLES = (Obstacle(2.25, 2.25, 0.4), Obstacle(3.75, 3.75, 0.4), Obstacle(3.75, 2.25, 0.4))


@pytest.mark.parametrize("sight", [False, True], ids=["plain", "line-of-sight"])
def test_cost_against_numpy(sight):
    scn = moving_scenario(obstacles=OBSTACLES if sight else (), line_of_sight=sight,
                          initial=0.2)
    prob = Problem(scn)
    assert prob.target_track.shape == (prob.steps + 1, 11, 2)
    pos = prob.positions(prob.initial(1))
    obs = prob.obstacles if sight else ()
    J_ref, Q_ref = reference_cost(pos, prob.target_track, prob.growth, prob.reduction,
                                  prob.initial_q, prob.radius, prob.time_step, obs)
    args, kw = prob.sensing().arguments()
    assert unc.cost_from_positions(pos, *args, **kw) == pytest.approx(J_ref, rel=1e-12)
    np.testing.assert_allclose(unc.uncertainty_history(pos, *args, **kw), Q_ref, rtol=1e-11,
                               atol=1e-12)
    J, _ = unc.cost_and_position_gradient(pos, *args, **kw)
    assert J == pytest.approx(J_ref, rel=1e-12)
    # the motion matters: the targets held at their starts give another J
    still, _ = reference_cost(pos, np.broadcast_to(prob.targets, prob.target_track.shape),
                              prob.growth, prob.reduction, prob.initial_q, prob.radius,
                              prob.time_step, obs)
    assert abs(still - J_ref) > 1e-3 * J_ref
    if sight:  # and so does the line of sight
        plain, _ = reference_cost(pos, prob.target_track, prob.growth, prob.reduction,
                                  prob.initial_q, prob.radius, prob.time_step)
        assert plain != pytest.approx(J_ref, rel=1e-6)


def test_kernel_rejects_a_track_of_the_wrong_length():
    pos = np.zeros((1, 11, 2))
    with pytest.raises(ValueError, match=r"\(K\+1, M, 2\) = \(11, M, 2\)"):
        unc.cost_from_positions(pos, np.zeros((10, 3, 2)), np.full(3, 0.1), 3.0, np.ones(3),
                                np.ones(1), 0.1)


# -- static targets are unchanged -----------------------------------------------------------

def still(scn):
    """The same scenario with every target 'moving' at velocity 0."""
    targets = tuple(dataclasses.replace(t, motion=TargetMotion("linear", velocity=(0.0, 0.0)))
                    for t in scn.targets)
    return dataclasses.replace(scn, targets=targets)


@pytest.mark.parametrize("stem", ["thesis-multi-agent", "thesis-obstacle"])
def test_static_targets_give_the_same_cost(stem):
    """Still 'moving' targets go through the plain loop, static ones through the grid (which
    groups the sums otherwise): the same J, gradient and Q to rounding."""
    scn = pm.load_scenario(EXAMPLES / f"{stem}.toml")
    if stem == "thesis-obstacle":
        scn = dataclasses.replace(scn, line_of_sight=True)
    static, moving = Problem(scn), Problem(still(scn))
    assert static.target_track is None  # no (K+1, M, 2) array for static targets
    assert moving.target_track.shape == (static.steps + 1, len(scn.targets), 2)
    z = static.initial(0)
    J0, g0 = static.cost_and_gradient(z)
    J1, g1 = moving.cost_and_gradient(z)
    assert J0 == pytest.approx(J1, rel=1e-13)
    assert np.allclose(g0, g1, rtol=1e-11, atol=1e-11 * np.abs(g1).max())
    assert static.cost(z) == J0
    assert moving.cost(z) == J1
    Q0, Q1 = static.uncertainty(z), moving.uncertainty(z)
    assert np.allclose(Q0, Q1, rtol=1e-13, atol=1e-13 * Q1.max())
    pos = static.positions(z)
    a0, k0 = static.sensing().arguments()
    a1, k1 = moving.sensing().arguments()
    for G0, G1 in zip(unc.per_target_position_gradients(pos, *a0, **k0),
                      unc.per_target_position_gradients(pos, *a1, **k1), strict=True):
        assert np.allclose(G0, G1, rtol=1e-12, atol=1e-13 * max(np.abs(G1).max(), 1e-300))


# -- the exact gradient ---------------------------------------------------------------------

class Signature:
    """The event signature of J at public ``x``: which samples are in a sensing disc (and in
    the line of sight), which Q are 0, with the targets where they are at every step."""

    def __init__(self, scn):
        self.prob = Problem(scn)

    def __call__(self, x):
        prob = self.prob
        pos = prob.positions(prob.to_internal(x))
        track = prob.target_track
        diff = pos[:, :, None, :] - track[None]
        seen = np.einsum("nkma,nkma->nkm", diff, diff) < (prob.radius**2)[:, None, None]
        if prob.sight is not None:
            for k in range(pos.shape[1]):
                seen[:, k] &= visible(pos[:, k], track[k], prob.sight)
        args, kw = prob.sensing().arguments()
        Q = unc.uncertainty_history(pos, *args, **kw)
        return np.concatenate([seen.ravel(), (Q == 0.0).ravel()])


def crosses_event(sig, x, d, step=STEP):
    return not np.array_equal(sig(x + step * d), sig(x - step * d))


def moving_target_gradient_share(scn, x):
    """|dJ_m/ds| summed over the two moving targets (0 and 1) over that of all targets."""
    prob = Problem(scn)
    pos = prob.positions(prob.to_internal(x))
    args, kw = prob.sensing().arguments()
    norms = [np.abs(G).sum() for G in unc.per_target_position_gradients(pos, *args, **kw)]
    return (norms[0] + norms[1]) / sum(norms), norms


def hidden(scn, x):
    """How many (agent, step, target) in range are hidden by an obstacle."""
    prob = Problem(scn)
    pos = prob.positions(prob.to_internal(x))
    track = prob.target_track
    count = 0
    for k in range(pos.shape[1]):
        near = np.linalg.norm(pos[:, k, None] - track[k], axis=-1) < prob.radius[:, None]
        count += int(np.sum(near & ~visible(pos[:, k], track[k], prob.sight)))
    return count


def start(scn, seed, directions):
    """A seeded start from which both moving targets are sensed (and, with line of sight,
    some target in range is hidden) and which lies away from the events (at most one FD
    segment, widened ten times, crosses one)."""
    sig = Signature(scn)
    for attempt in range(20):
        x = pm.initial_parameters(scn, seed=seed + 1000 * attempt)
        _, norms = moving_target_gradient_share(scn, x)
        if min(norms[0], norms[1]) == 0.0 or (scn.line_of_sight and not hidden(scn, x)):
            continue
        if sum(crosses_event(sig, x, d, 10 * STEP) for d in directions) <= 1:
            return x
    raise AssertionError("no start that senses both moving targets away from the events")


GRADIENT_CASES = {
    "fourier": dict(kinds=("fourier", "fourier")),
    "spline": dict(kinds=("spline", "spline")),
    "fourier+spline": dict(kinds=("fourier", "spline")),
    "line-of-sight": dict(kinds=("fourier", "spline"), obstacles=OBSTACLES,
                          line_of_sight=True),
    "zero-uncertainty": dict(kinds=("fourier", "spline"), initial=0.05),
}


@pytest.mark.parametrize("case", list(GRADIENT_CASES))
@pytest.mark.slow
def test_gradient_with_moving_targets(case):
    scn = moving_scenario(**GRADIENT_CASES[case])
    prob = Problem(scn)
    dirs = unit_directions(prob.size, 8, 11)
    x = start(scn, 3, dirs)
    J, g = pm.cost_and_gradient(scn, x)
    assert J == pytest.approx(pm.cost(scn, x), rel=1e-14)
    share, norms = moving_target_gradient_share(scn, x)
    assert norms[0] > 0 and norms[1] > 0, norms  # both moving targets pull on the agents
    if case == "zero-uncertainty":
        assert np.any(pm.simulate_uncertainty(scn, x)[1:] == 0.0)
    if scn.line_of_sight:  # the obstacles do hide targets along this start's paths
        assert pm.cost(dataclasses.replace(scn, line_of_sight=False), x) < J - 1e-6
    errors = relative_errors(lambda y: pm.cost(scn, y), x, g, dirs)
    sig = Signature(scn)
    assert_gradient(errors, np.array([crosses_event(sig, x, d) for d in dirs]), at_least=7)


def test_position_gradient_kernel_with_a_track():
    """dJ/ds of the kernel itself against central differences in the positions, targets
    moving (an arbitrary smooth track), one coordinate at a time for a sample of them."""
    rng = np.random.default_rng(2)
    n_points, dt = 301, 0.05
    t = np.arange(n_points) * dt
    pos = np.stack([np.stack([3 + 2 * np.cos(0.3 * t + a), 3 + 2 * np.sin(0.5 * t + a)], -1)
                    for a in (0.0, 2.0)])
    base = rng.uniform(1.0, 5.0, (8, 2))
    track = base[None] + 0.8 * np.stack([np.sin(0.2 * t), np.cos(0.15 * t)], -1)[:, None]
    args = (track, np.full(8, 0.1), 3.0, np.full(8, 0.5), np.array([1.0, 1.3]), dt)
    J, G = unc.cost_and_position_gradient(pos, *args)
    assert J == pytest.approx(unc.cost_from_positions(pos, *args), rel=1e-14)
    Gm = unc.per_target_position_gradients(pos, *args)
    np.testing.assert_allclose(sum(Gm), G, rtol=1e-12, atol=1e-14)
    idx = np.flatnonzero(G.ravel() != 0.0)
    assert idx.size > 40
    idx = rng.choice(idx, size=40, replace=False)
    eye = np.zeros((idx.size, pos.size))
    eye[np.arange(idx.size), idx] = 1.0

    def f(p):
        return unc.cost_from_positions(p.reshape(pos.shape), *args)

    def sig(p):
        p = p.reshape(pos.shape)
        dist = np.linalg.norm(p[:, :, None, :] - track[None], axis=-1)
        Q = unc.uncertainty_history(p, *args)
        return np.concatenate([(dist < args[4][:, None, None]).ravel(), (Q == 0).ravel()])

    errors = relative_errors(f, pos.ravel(), G.ravel(), eye)
    kinked = np.array([not np.array_equal(sig(pos.ravel() + STEP * e),
                                          sig(pos.ravel() - STEP * e)) for e in eye])
    assert_gradient(errors, kinked, at_least=36)


def test_nearest_point_gradient_with_moving_targets():
    scn = moving_scenario(kinds=("fourier",), horizon=10.0)
    prob = Problem(scn)
    obj = Objective(prob, [(1.0, NearestPoint())])
    z = prob.initial(4)
    ev = obj.evaluate(z)
    assert ev.value > 0
    # the closest approach is to the target where it is at that step
    pos = ev.positions
    d = np.linalg.norm(pos[:, :, None, :] - prob.target_track[None], axis=-1).min(axis=(0, 1))
    u = np.maximum(0.0, d * d - 0.5)
    assert ev.value == pytest.approx(np.sum(u * u), rel=1e-12)
    errors = relative_errors(lambda y: obj.evaluate(y, False).value, z, ev.gradient,
                             unit_directions(prob.size, 6, 1))
    assert np.sum(errors < TOL) >= 5, errors


# -- everything else that reads target positions --------------------------------------------

@pytest.fixture(scope="module")
def example():
    scn = pm.load_scenario(EXAMPLES / "moving-targets.toml")
    return dataclasses.replace(scn, mission=dataclasses.replace(scn.mission, horizon=20.0))


def test_example(example):
    assert example.moving_targets
    kinds = [t.motion.kind for t in example.targets if t.motion is not None]
    assert sorted(kinds) == ["circle", "linear"]
    track = Problem(example).target_track
    assert np.all((track >= 0) & (track <= 6.0))


def test_baselines_and_planner_use_the_moving_targets(example):
    from persistmon.baselines import tsp_patrol_cost, tsp_patrol_positions
    from persistmon.compare import baseline
    from persistmon.planners import grid_plan

    prob = Problem(example)
    pos = tsp_patrol_positions(prob)
    J_ref, _ = reference_cost(pos, prob.target_track, prob.growth, prob.reduction,
                              prob.initial_q, prob.radius, prob.time_step)
    assert tsp_patrol_cost(prob) == pytest.approx(J_ref, rel=1e-12)
    assert baseline(example, "tsp").cost == pytest.approx(J_ref, rel=1e-12)
    positions, info = grid_plan(prob, horizon_steps=2)
    J_ref, _ = reference_cost(positions, prob.target_track, prob.growth, prob.reduction,
                              prob.initial_q, prob.radius, prob.time_step)
    assert info["cost"] == pytest.approx(J_ref, rel=1e-12)


@pytest.mark.slow
def test_jax_cost_with_moving_targets(example):
    from persistmon.costs import Coverage
    from persistmon.optimize import alternatives as alt

    scn = dataclasses.replace(example, obstacles=OBSTACLES, line_of_sight=True)
    prob = Problem(scn)
    z = prob.initial(0)
    jo = alt.JaxObjective(prob, [(1.0, Coverage())], z)
    value, grad, J_jax, _ = jo.evaluate(z)
    J, g = prob.cost_and_gradient(z)
    assert value == J_jax == pytest.approx(J, rel=1e-12)
    np.testing.assert_allclose(grad, g, rtol=1e-8, atol=1e-10 * np.abs(g).max())


def test_plot_draws_the_target_paths(example, tmp_path):
    from persistmon.compare import baseline
    from persistmon.plotting import plot_trajectories

    res = baseline(example, "tsp")
    out = plot_trajectories(res, tmp_path / "t.png")
    assert out.read_bytes().startswith(b"\x89PNG\r\n\x1a\n")
