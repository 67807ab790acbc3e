"""The JAX engine of ``lbfgsb-jax``: ``jax.value_and_grad`` of the same discretized objective.

It mirrors the engine (:mod:`persistmon.motion`, :mod:`persistmon.uncertainty`) in three
pieces: the motion (:func:`_jax_fly`: the panel table of ``||c'||`` at the 8 Gauss-Legendre
nodes, the degree-8 panel polynomial of the arc length, Newton inversion of
``L(rho_k) = v t_k`` differentiated through the last step, the implicit-function derivative at
the converged root), the sensing (:func:`_jax_detection`: the joint detection of the agents'
models, out of sight blocked) and the uncertainty recursion (:func:`_jax_coverage`: Lindley
with the trapezoid rule in P, the trapezoid rule in time), plus the penalties
(:func:`_jax_penalty`). :mod:`persistmon.optimize.alternatives` re-exports the public names.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..costs import (
    AccelerationPenalty,
    Coverage,
    MissionBoundary,
    ObstaclePenalty,
    SeparationPenalty,
    acceleration_limits,
)
from ..errors import DegenerateTrajectoryError
from ..problem import Problem
from ..trajectories.fourier import fourier_layout

JAX_HINT = "lbfgsb-jax needs JAX: pip install 'persistmon[jax]'"


def import_jax():
    """JAX in float64 on the CPU, or an ImportError that says how to install it."""
    try:
        import jax
    except ImportError as exc:  # pragma: no cover - depends on the environment
        raise ImportError(JAX_HINT) from exc
    jax.config.update("jax_enable_x64", True)
    return jax


def jax_available() -> bool:
    try:
        import_jax()
    except ImportError:
        return False
    return True


#: jitted value-and-gradient functions by static configuration (agents' orders, panel
#: counts and parameter slices, steps, cost terms, line of sight, the agents' sensing models)
_JAX_CACHE: dict[tuple, Any] = {}
#: Newton steps of the arc-length inversion (the engine converges to machine precision)
JAX_NEWTON = 8


def _build_jax(config: tuple):
    """The jitted ``(z, data) -> (value, gradient, (J, positions, lengths))`` for ``config``
    (see :class:`JaxObjective`); shapes and structure are static, every number is data."""
    jax = import_jax()

    agents, K, kinds, sight, sensors = config

    def objective(z, data):
        pos, lengths, heads = _jax_motion(jax, z, data, agents, K)
        total = 0.0
        J = 0.0
        for i, kind in enumerate(kinds):
            w = data["weights"][i]
            if kind == "coverage":
                P = _jax_detection(pos, heads, data, i, sight, sensors)
                Jc = _jax_coverage(P, data)
                J = Jc
                total = total + w * Jc
            else:
                total = _jax_penalty(kind, total, w, pos, data, i)
        return total, (J, pos, lengths)

    return jax.jit(jax.value_and_grad(objective, has_aux=True))


def _jax_safe_sqrt(x):
    """``sqrt(x)`` for ``x > 0``, else 0, with a finite gradient at 0."""
    import jax.numpy as jnp

    ok = x > 0.0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, x, 1.0)), 0.0)


def _jax_fly(zn, G, h, n_panels, v, dt, K):
    """One Fourier agent at unit speed ``v``: positions ``(K+1, 2)`` at ``t_k = k dt``, its
    arc-length table's total length, and its headings ``(K+1, 2)`` (motion.py's Gauss
    panels, the arc-length polynomial inverted by Newton's method)."""
    import jax.numpy as jnp
    from jax import lax

    from .. import motion

    nodes = jnp.asarray(motion.NODES)
    W8 = jnp.asarray(motion.WEIGHTS)
    LAM = jnp.asarray(motion.ANTIDERIVATIVES)  # (9, 8)
    steps = jnp.arange(K + 1, dtype=jnp.float64)
    two_pi = 2.0 * np.pi
    lay = fourier_layout(G)  # the family's parameter order
    x0, y0 = zn[lay.x0], zn[lay.y0]
    xs, xc, ys, yc = zn[lay.xs], zn[lay.xc], zn[lay.ys], zn[lay.yc]
    fx = zn[lay.fx]
    g = jnp.arange(1, G + 1, dtype=jnp.float64)
    wx, wy = two_pi * g * fx, two_pi * g
    rho_n = (jnp.arange(n_panels, dtype=jnp.float64)[:, None] + nodes[None, :]) * h
    tx, ty = rho_n[..., None] * wx, rho_n[..., None] * wy
    vx = jnp.sum(wx * (xs * jnp.cos(tx) - xc * jnp.sin(tx)), -1)
    vy = jnp.sum(wy * (ys * jnp.cos(ty) - yc * jnp.sin(ty)), -1)
    sp = _jax_safe_sqrt(vx * vx + vy * vy)  # (panels, 8)
    cum = jnp.concatenate([jnp.zeros(1), jnp.cumsum(h * sp @ W8)])
    coef = h * sp @ LAM.T  # (panels, 9), powers of u in [-1, 1]
    s = v * dt * steps
    j = jnp.clip(jnp.searchsorted(cum, s, side="right") - 1, 0, n_panels - 1)
    c = coef[j]
    target = s - cum[j]
    length = cum[j + 1] - cum[j]
    u = jnp.clip(2.0 * target / jnp.where(length > 0, length, 1.0) - 1.0, -1.0, 1.0)
    deg = c.shape[1]

    def newton(u):
        powers = u[:, None] ** jnp.arange(deg, dtype=jnp.float64)  # (K+1, 9)
        val = jnp.sum(c * powers, -1)
        der = jnp.sum(c[:, 1:] * jnp.arange(1, deg, dtype=jnp.float64)
                      * powers[:, :-1], -1)
        return jnp.clip(u - (val - target) / jnp.where(der > 0, der, 1.0), -1.0, 1.0)

    # converge without derivatives, then one differentiable step: the implicit-function
    # derivative at the root
    u = lax.stop_gradient(lax.fori_loop(0, JAX_NEWTON - 1, lambda _, x: newton(x), u))
    u = newton(u)
    rho = (j + (u + 1.0) / 2.0) * h
    px = x0 + jnp.sum(xs * jnp.sin(rho[:, None] * wx) + xc * jnp.cos(rho[:, None] * wx), -1)
    py = y0 + jnp.sum(ys * jnp.sin(rho[:, None] * wy) + yc * jnp.cos(rho[:, None] * wy), -1)
    # the heading: the unit tangent c'(rho) / ||c'(rho)|| (a camera looks along it)
    qx = jnp.sum(wx * (xs * jnp.cos(rho[:, None] * wx) - xc * jnp.sin(rho[:, None] * wx)), -1)
    qy = jnp.sum(wy * (ys * jnp.cos(rho[:, None] * wy) - yc * jnp.sin(rho[:, None] * wy)), -1)
    qn = _jax_safe_sqrt(qx * qx + qy * qy)
    qn = jnp.where(qn > 0.0, qn, 1.0)
    return jnp.stack([px, py], -1), cum[-1], jnp.stack([qx / qn, qy / qn], -1)


def _jax_motion(jax, z, data, agents, K):
    """Every agent's positions ``(N, K+1, 2)``, arc-length table lengths ``(N,)`` and
    headings ``(N, K+1, 2)``, in agent order; agents of one structure are vmapped."""
    import jax.numpy as jnp

    dt = data["dt"]
    pos_list, lengths, head_list = [], [], []
    order = []
    for G, h, n_panels, members in agents:
        Zg = jnp.stack([z[start:start + fourier_layout(G).size] for _, start in members])
        idx = np.array([n for n, _ in members])
        p, L, hd = jax.vmap(lambda zn, v, G=G, h=h, n_panels=n_panels:
                            _jax_fly(zn, G, h, n_panels, v, dt, K))(Zg, data["speed"][idx])
        pos_list.append(p)
        lengths.append(L)
        head_list.append(hd)
        order.extend(int(n) for n in idx)
    inverse = np.argsort(np.array(order))
    pos = jnp.concatenate(pos_list)[inverse]  # (N, K+1, 2), agent order
    return pos, jnp.concatenate(lengths)[inverse], jnp.concatenate(head_list)[inverse]


def _jax_visible(pos, tgt, obs):
    """(N, K+1, M) line of sight: the segment agent-target misses every disc."""
    import jax.numpy as jnp

    u = tgt[None] - pos[:, :, None, :]  # (N, K+1, M, 2)
    uu = jnp.sum(u * u, -1)
    ok = jnp.ones(uu.shape, dtype=bool)
    for o in range(obs.shape[0]):
        cvec = obs[o, :2] - pos[:, :, None, :]
        t = jnp.where(uu > 0, jnp.sum(cvec * u, -1) / jnp.where(uu > 0, uu, 1.0), 0.0)
        t = jnp.clip(t, 0.0, 1.0)
        d = t[..., None] * u - cvec
        ok = ok & (jnp.sum(d * d, -1) >= obs[o, 2] ** 2)
    return ok


def _jax_detection(pos, heads, data, i, sight, sensors):
    """The team's detection probability ``P`` ``(K+1, M)`` of every target, with cost term
    ``i``'s radius scale: each agent's sensing model in jax.numpy, blocked out of sight."""
    import jax.numpy as jnp
    from jax import lax

    tgt, r = data["targets"], data["radius"] * data["radius_scale"][i]
    rel = tgt[None] - pos[:, :, None, :]  # (N, K+1, M, 2), tgt (1|K+1, M, 2)
    d2 = jnp.sum(rel * rel, -1)
    dist = _jax_safe_sqrt(d2)
    seen = lax.stop_gradient(_jax_visible(pos, tgt, data["sight"])) if sight else None
    miss = 1.0
    for n, model in enumerate(sensors):  # each agent's model, in jax.numpy
        if model.uses_heading:  # cos(beta) = h . (w - s) / D (1 at D = 0)
            on = dist[n] > 0.0
            cb = jnp.where(on, jnp.sum(heads[n][:, None, :] * rel[n], -1)
                           / jnp.where(on, dist[n], 1.0), 1.0)
            f = model.jax_miss(dist[n], r[n], cb)
        else:
            f = model.jax_miss(dist[n], r[n])  # 1 beyond its support
        miss = miss * (f if seen is None else jnp.where(seen[n], f, 1.0))
    return 1.0 - miss


def _jax_coverage(P, data):
    """J from the detection probabilities ``P`` ``(K+1, M)``: the Lindley recursion of Q
    (trapezoid in P), integrated by the trapezoid rule."""
    import jax.numpy as jnp
    from jax import lax

    dt = data["dt"]
    A, B, q0 = data["growth"], data["reduction"], data["q0"]

    def step(qk, pp):
        qn = jnp.maximum(0.0, qk + dt * (A - 0.5 * B * (pp[0] + pp[1])))
        return qn, qn

    _, Q = lax.scan(step, q0, (P[:-1], P[1:]))  # Q_1..Q_K
    return dt * (0.5 * jnp.sum(q0) + jnp.sum(Q[:-1]) + 0.5 * jnp.sum(Q[-1]))


def _jax_penalty(kind, total, w, pos, data, i):
    """``total`` plus penalty term ``i`` (``kind``, weight ``w``) of the positions, summed in
    the order the engine always has (bit-identical values)."""
    import jax.numpy as jnp

    dt = data["dt"]
    m = data["margins"][i]
    if kind == "boundary":
        hi = jnp.stack([data["width"] - m, data["height"] - m])
        viol = jnp.minimum(pos - m, 0.0) + jnp.maximum(pos - hi, 0.0)
        total = total + w * dt * jnp.sum(viol * viol)
    elif kind == "obstacles":
        obs = data["obstacles"]
        for o in range(obs.shape[0]):
            rel = pos - obs[o, :2]
            depth = jnp.maximum(0.0, obs[o, 2] + m - _jax_safe_sqrt(jnp.sum(rel * rel, -1)))
            total = total + w * dt * jnp.sum(depth * depth)
    elif kind == "separation":
        for a in range(pos.shape[0]):
            for b in range(a + 1, pos.shape[0]):
                rel = pos[a] - pos[b]
                dist = _jax_safe_sqrt(jnp.sum(rel * rel, -1))
                depth = jnp.maximum(0.0, data["min_separation"] + m - dist)
                total = total + w * dt * jnp.sum(depth * depth)
    elif kind == "acceleration":
        acc = (pos[:, 2:] - 2.0 * pos[:, 1:-1] + pos[:, :-2]) / (dt * dt)
        inverse = data["inverse_max_acceleration"][:, None]
        ratio = _jax_safe_sqrt(jnp.sum(acc * acc, -1)) * inverse
        excess = jnp.maximum(0.0, ratio - (1.0 - m))
        total = total + w * dt * jnp.sum(excess * excess)
    return total


class JaxObjective:
    """``jax.value_and_grad`` of an :class:`~persistmon.costs.Objective` (coverage J,
    mission boundary, obstacle, separation and acceleration penalties) for all-Fourier
    problems.

    The panel count of each agent's arc-length table is static in JAX: it starts at the
    power of two (in units of rho) above 1.25 times what ``z0`` needs and doubles, with a
    new compilation, whenever an evaluation finds the table too short. Extra panels do not
    change J."""

    def __init__(self, problem: Problem, terms, z0: np.ndarray):
        import_jax()
        import jax.numpy as jnp

        self._jnp = jnp
        self.problem = problem
        bad = [f.kind for f in problem.families if f.kind != "fourier"]
        bad += [f"agent {n} with a start" for n, a in enumerate(problem.scenario.agents)
                if a.start is not None]
        if bad:
            raise ValueError(f"lbfgsb-jax supports Fourier agents only (got {', '.join(bad)})")
        scn = problem.scenario
        if scn.mission.boundary is not None or any(o.polygon is not None for o in scn.obstacles):
            raise ValueError("lbfgsb-jax supports the rectangle and disc obstacles only (the "
                             "scenario has a polygonal boundary or obstacle)")
        kinds, weights, margins, scales = [], [], [], []
        for w, term in terms:
            if isinstance(term, Coverage):
                kinds.append("coverage")
            elif isinstance(term, MissionBoundary):
                kinds.append("boundary")
            elif isinstance(term, ObstaclePenalty):
                kinds.append("obstacles")
            elif isinstance(term, SeparationPenalty):
                kinds.append("separation")
            elif isinstance(term, AccelerationPenalty):
                kinds.append("acceleration")
            else:
                raise ValueError(f"lbfgsb-jax does not implement the cost term {term.name!r}")
            weights.append(float(w))
            margins.append(float(getattr(term, "margin", 0.0)))
            scales.append(float(getattr(term, "radius_scale", 1.0)))
        self.kinds = tuple(kinds)
        p = problem
        f64 = lambda a: jnp.asarray(np.asarray(a, dtype=float))  # noqa: E731
        limits = acceleration_limits(p)
        self.data = {
            "dt": f64(p.time_step), "speed": f64(p.speed),
            "targets": f64(p.targets[None] if p.target_track is None else p.target_track),
            "radius": f64(p.radius), "growth": f64(p.growth), "reduction": f64(p.reduction),
            "q0": f64(p.initial_q), "width": f64(p.width), "height": f64(p.height),
            "obstacles": f64(np.reshape(p.obstacles, (-1, 3))),
            "sight": f64(np.reshape(p.sight if p.sight is not None else np.zeros((0, 3)),
                                    (-1, 3))),
            "min_separation": f64(p.min_separation), "weights": f64(weights),
            "margins": f64(margins), "radius_scale": f64(scales),
            # 0 for an agent without a limit (its ratio is then 0)
            "inverse_max_acceleration": f64(np.zeros(len(p.families)) if limits is None
                                            else 1.0 / limits),
        }
        self.s_end = p.speed * p.time_step * p.steps
        self.units = [self._units_for(len(m.node_speed) / f.panels_per_unit)
                      for f, m in zip(p.families, p.fly(z0), strict=True)]
        self.calls = 0
        self.compilations = 0

    @staticmethod
    def _units_for(needed: float) -> int:
        return int(2 ** np.ceil(np.log2(max(1.25 * needed, 1.0))))

    def _function(self):
        p = self.problem
        groups: dict[tuple[int, int], list[int]] = {}
        for n, f in enumerate(p.families):
            groups.setdefault((f.order, f.panels_per_unit), []).append(n)
        agents = tuple(
            (G, 1.0 / ppu, max(self.units[n] for n in members) * ppu,
             tuple((n, p.slices[n].start) for n in members))
            for (G, ppu), members in groups.items())
        config = (agents, p.steps, self.kinds, p.sight is not None, tuple(p.sensors))
        fn = _JAX_CACHE.get(config)
        if fn is None:
            fn = _JAX_CACHE[config] = _build_jax(config)
            self.compilations += 1
        return fn

    def evaluate(self, z: np.ndarray):
        """``(value, gradient, J, positions)`` at ``z`` (NumPy, float64)."""
        zj = self._jnp.asarray(np.asarray(z, dtype=float))
        for _ in range(30):
            (value, (J, pos, lengths)), grad = self._function()(zj, self.data)
            self.calls += 1
            lengths = np.asarray(lengths)
            short = lengths < self.s_end
            if not np.any(short):
                return float(value), np.asarray(grad, dtype=float), float(J), np.asarray(pos)
            if np.any(lengths[short] <= 0.0):
                raise DegenerateTrajectoryError("a Fourier curve has zero length")
            for n in np.flatnonzero(short):
                # the arc length grows about linearly in rho: scale the table to cover it
                need = self.units[n] * self.s_end[n] / lengths[n]
                self.units[n] = max(2 * self.units[n], self._units_for(need))
                if self.units[n] > 4096:
                    raise DegenerateTrajectoryError("a Fourier curve is too short to fly")
        raise DegenerateTrajectoryError("could not size the arc-length table")  # pragma: no cover
