"""Alternatives to the IPA gradient, for the comparison study.

* ``lbfgsb-fd``: the L-BFGS-B of ``lbfgsb`` (the one driver,
  :func:`persistmon.optimize.lbfgs.run_lbfgsb`) with the gradient from central finite
  differences of the same objective (:func:`fd_gradient`, ``2P`` value evaluations per
  gradient);
* ``lbfgsb-jax``: the same L-BFGS-B with ``jax.value_and_grad`` of the same discretized J
  and penalties (Fourier agents only; ``pip install 'persistmon[jax]'``);
* ``cmaes``: CMA-ES (the ``cma`` package), gradient-free, on the same internal parameters and
  the same penalized objective, within the same bounds;
* :func:`gradient_comparison`: the IPA, finite-difference and JAX gradients at one point, their
  errors against IPA and their cost in seconds.

The JAX J mirrors the engine (:mod:`persistmon.motion`, :mod:`persistmon.uncertainty`): the
panel table of ``||c'||`` at the 8 Gauss-Legendre nodes, the degree-8 panel polynomial of the
arc length, Newton inversion of ``L(rho_k) = v t_k`` (differentiated through the last step,
which is the implicit-function derivative at the converged root), the joint detection, the
Lindley recursion with the trapezoid rule in P and the trapezoid rule in time.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from ..costs import (
    AccelerationPenalty,
    Coverage,
    MissionBoundary,
    Objective,
    ObjectiveValue,
    ObstaclePenalty,
    SeparationPenalty,
    acceleration_limits,
    feasibility,
)
from ..errors import DegenerateTrajectoryError
from ..problem import Problem
from ..trajectories.fourier import fourier_layout
from .base import Context, LocalResult, finish, register
from .lbfgs import run_lbfgsb

JAX_HINT = "lbfgsb-jax needs JAX: pip install 'persistmon[jax]'"


# --------------------------------------------------------------------------------------
# finite differences
# --------------------------------------------------------------------------------------
def fd_steps(z: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """The finite-difference step of every coordinate: ``h max(1, |z_i|)``."""
    return h * np.maximum(1.0, np.abs(np.asarray(z, dtype=float)))


def fd_gradient(objective: Objective, z: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences ``(f(z + h_i e_i) - f(z - h_i e_i)) / (2 h_i)`` of the objective's
    value in every internal coordinate (``2P`` evaluations, no gradient), ``h_i`` from
    :func:`fd_steps`."""
    z = np.asarray(z, dtype=float)
    steps = fd_steps(z, h)
    grad = np.empty_like(z)
    for i in range(z.size):
        zp = z.copy()
        zm = z.copy()
        zp[i] += steps[i]
        zm[i] -= steps[i]
        # the actual step (z + h - z is not h in floating point)
        grad[i] = ((objective.evaluate(zp, False).value - objective.evaluate(zm, False).value)
                   / (zp[i] - zm[i]))
    return grad


# --------------------------------------------------------------------------------------
# L-BFGS-B on the finite-difference gradient
# --------------------------------------------------------------------------------------
FD = {"fd_step": 1e-6, "radius_scale": 1.0}


@register("lbfgsb-fd", "L-BFGS-B as lbfgsb, gradient by central finite differences "
                       "(2P evaluations per gradient; option fd_step, default 1e-6)", options=FD)
def lbfgsb_fd(ctx: Context, z0: np.ndarray) -> LocalResult:
    opts = ctx.settings(FD)
    h = float(opts["fd_step"])
    radius_scale = float(opts["radius_scale"])
    obj = ctx.objective(radius_scale=radius_scale, z_scale=z0)

    def value_and_gradient(z):
        grad = fd_gradient(obj, z, h)
        # the value last: its evaluation (which the trace reuses) is the objective's latest
        ev = obj.evaluate(z, False)
        return ev.value, grad, ev

    run = run_lbfgsb(ctx, z0, obj, value_and_gradient, radius_scale=radius_scale,
                     stage="lbfgsb-fd")
    res = finish(ctx, run.trace, run.z, obj.evaluations, run.message, label="lbfgsb-fd",
                 ended_normally=run.ended_normally)
    res.extra = {"gradients": run.gradients, "fd_step": h,
                 "evaluations_per_gradient": 2 * ctx.problem.size + 1}
    return res


# --------------------------------------------------------------------------------------
# JAX: value_and_grad of the same discretized objective
# --------------------------------------------------------------------------------------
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
    import jax.numpy as jnp
    from jax import lax

    from .. import motion

    agents, K, kinds, sight, sensors = config
    nodes = jnp.asarray(motion.NODES)
    W8 = jnp.asarray(motion.WEIGHTS)
    LAM = jnp.asarray(motion.ANTIDERIVATIVES)  # (9, 8)
    steps = jnp.arange(K + 1, dtype=jnp.float64)
    two_pi = 2.0 * np.pi

    def safe_sqrt(x):
        ok = x > 0.0
        return jnp.where(ok, jnp.sqrt(jnp.where(ok, x, 1.0)), 0.0)

    def fly(zn, G, h, n_panels, v, dt):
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
        sp = safe_sqrt(vx * vx + vy * vy)  # (panels, 8)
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
        qn = safe_sqrt(qx * qx + qy * qy)
        qn = jnp.where(qn > 0.0, qn, 1.0)
        return jnp.stack([px, py], -1), cum[-1], jnp.stack([qx / qn, qy / qn], -1)

    def visible(pos, tgt, obs):
        """(N, K+1, M) line of sight: the segment agent-target misses every disc."""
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

    def objective(z, data):
        dt = data["dt"]
        pos_list, lengths, head_list = [], [], []
        order = []
        for G, h, n_panels, members in agents:  # agents of one structure: vmapped
            Zg = jnp.stack([z[start:start + fourier_layout(G).size] for _, start in members])
            idx = np.array([n for n, _ in members])
            p, L, hd = jax.vmap(lambda zn, v, G=G, h=h, n_panels=n_panels:
                                fly(zn, G, h, n_panels, v, dt))(Zg, data["speed"][idx])
            pos_list.append(p)
            lengths.append(L)
            head_list.append(hd)
            order.extend(int(n) for n in idx)
        inverse = np.argsort(np.array(order))
        pos = jnp.concatenate(pos_list)[inverse]  # (N, K+1, 2), agent order
        lengths = jnp.concatenate(lengths)[inverse]
        heads = jnp.concatenate(head_list)[inverse]  # (N, K+1, 2)
        total = 0.0
        J = 0.0
        for i, kind in enumerate(kinds):
            w = data["weights"][i]
            if kind == "coverage":
                tgt, r = data["targets"], data["radius"] * data["radius_scale"][i]
                rel = tgt[None] - pos[:, :, None, :]  # (N, K+1, M, 2), tgt (1|K+1, M, 2)
                d2 = jnp.sum(rel * rel, -1)
                dist = safe_sqrt(d2)
                seen = lax.stop_gradient(visible(pos, tgt, data["sight"])) if sight else None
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
                P = 1.0 - miss  # (K+1, M)
                A, B, q0 = data["growth"], data["reduction"], data["q0"]

                def step(qk, pp, A=A, B=B):
                    qn = jnp.maximum(0.0, qk + dt * (A - 0.5 * B * (pp[0] + pp[1])))
                    return qn, qn

                _, Q = lax.scan(step, q0, (P[:-1], P[1:]))  # Q_1..Q_K
                Jc = dt * (0.5 * jnp.sum(q0) + jnp.sum(Q[:-1]) + 0.5 * jnp.sum(Q[-1]))
                J = Jc
                total = total + w * Jc
            elif kind == "boundary":
                m = data["margins"][i]
                hi = jnp.stack([data["width"] - m, data["height"] - m])
                viol = jnp.minimum(pos - m, 0.0) + jnp.maximum(pos - hi, 0.0)
                total = total + w * dt * jnp.sum(viol * viol)
            elif kind == "obstacles":
                m = data["margins"][i]
                obs = data["obstacles"]
                for o in range(obs.shape[0]):
                    rel = pos - obs[o, :2]
                    depth = jnp.maximum(0.0, obs[o, 2] + m - safe_sqrt(jnp.sum(rel * rel, -1)))
                    total = total + w * dt * jnp.sum(depth * depth)
            elif kind == "separation":
                m = data["margins"][i]
                for a in range(pos.shape[0]):
                    for b in range(a + 1, pos.shape[0]):
                        rel = pos[a] - pos[b]
                        dist = safe_sqrt(jnp.sum(rel * rel, -1))
                        depth = jnp.maximum(0.0, data["min_separation"] + m - dist)
                        total = total + w * dt * jnp.sum(depth * depth)
            elif kind == "acceleration":
                m = data["margins"][i]
                acc = (pos[:, 2:] - 2.0 * pos[:, 1:-1] + pos[:, :-2]) / (dt * dt)
                inverse = data["inverse_max_acceleration"][:, None]
                ratio = safe_sqrt(jnp.sum(acc * acc, -1)) * inverse
                excess = jnp.maximum(0.0, ratio - (1.0 - m))
                total = total + w * dt * jnp.sum(excess * excess)
        return total, (J, pos, lengths)

    return jax.jit(jax.value_and_grad(objective, has_aux=True))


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


JAX = {"radius_scale": 1.0}


@register("lbfgsb-jax", "L-BFGS-B as lbfgsb, gradient by jax.value_and_grad of the same "
                        "discretized J and penalties (Fourier agents; pip install "
                        "'persistmon[jax]')", options=JAX)
def lbfgsb_jax(ctx: Context, z0: np.ndarray) -> LocalResult:
    if ctx.cost_name != "uncertainty":
        raise ValueError(f"lbfgsb-jax minimizes J only (got cost {ctx.cost_name!r})")
    radius_scale = float(ctx.settings(JAX)["radius_scale"])
    obj = ctx.objective(radius_scale=radius_scale, z_scale=z0)
    jobj = JaxObjective(ctx.problem, obj.terms, z0)

    def value_and_gradient(z):
        value, grad, _, _ = jobj.evaluate(z)
        return value, grad, None  # the trace's J and positions: the engine's evaluation

    run = run_lbfgsb(ctx, z0, obj, value_and_gradient, radius_scale=radius_scale,
                     stage="lbfgsb-jax")
    res = finish(ctx, run.trace, run.z, jobj.calls + obj.evaluations, run.message,
                 label="lbfgsb-jax", ended_normally=run.ended_normally)
    res.extra = {"gradients": run.gradients, "jax_calls": jobj.calls,
                 "engine_evaluations": obj.evaluations, "compilations": jobj.compilations}
    return res


# --------------------------------------------------------------------------------------
# CMA-ES
# --------------------------------------------------------------------------------------
def cma_seed(seed: int) -> int:
    """A seed for ``cma`` (which wants 0 < seed < 2**32) derived from any integer seed."""
    return int(np.random.SeedSequence(int(seed)).generate_state(1)[0] % (2**31 - 2)) + 1


CMAES = {"sigma0": 0.05, "popsize": None, "radius_scale": 1.0}


@register("cmaes", "CMA-ES (package cma), gradient-free, on the same parameters and penalized "
                   "objective; iterations = generations (options sigma0 in units of each "
                   "parameter's box width, default 0.05; popsize, default cma's)",
          options=CMAES)
def cmaes(ctx: Context, z0: np.ndarray) -> LocalResult:
    import cma

    p = ctx.problem
    opts_in = ctx.settings(CMAES)
    lo, hi = ctx.lower, ctx.upper
    span = np.where(hi > lo, hi - lo, 1.0)
    radius_scale = float(opts_in["radius_scale"])
    obj = ctx.objective(radius_scale=radius_scale, z_scale=z0)
    trace = ctx.trace()
    z0 = ctx.project(np.asarray(z0, dtype=float))
    ev0 = obj.evaluate(z0, False)
    fallback = 10.0 * abs(ev0.value) + 1.0
    trace.record(z0, ctx.true_cost(ev0, radius_scale), 0.0, 0.0, ev0.positions, "cmaes",
                 ev0.value, start=True)

    def kept(ev):
        """What the trace needs of the best point, copied: the objective's next evaluation
        reuses its arrays."""
        return ObjectiveValue(ev.value, None, dict(ev.parts), ev.positions.copy())

    def to_z(u):
        return ctx.project(lo + np.asarray(u, dtype=float) * span)

    def rank_value(z):
        """The penalized objective; a plan that is infeasible anyway ranks behind every
        feasible one, a degenerate curve behind all."""
        try:
            ev = obj.evaluate(z, False)
        except DegenerateTrajectoryError:
            return 3.0 * fallback, None
        if not np.isfinite(ev.value):
            return 3.0 * fallback, None
        if not feasibility(p, ev.positions)["feasible"]:
            return fallback + ev.value, ev
        return ev.value, ev

    opts = {
        "bounds": [0.0, 1.0], "seed": cma_seed(ctx.seed), "maxiter": max(ctx.iterations, 1),
        "verbose": -9, "verb_log": 0, "verb_disp": 0, "tolfun": 1e-12, "tolx": 1e-12,
    }
    if opts_in["popsize"] is not None:
        opts["popsize"] = int(opts_in["popsize"])
    sigma0 = float(opts_in["sigma0"])
    u0 = np.clip((z0 - lo) / span, 0.0, 1.0)
    best = {"value": ev0.value if feasibility(p, ev0.positions)["feasible"] else fallback,
            "z": z0, "ev": kept(ev0)}
    message = "no iterations"
    if ctx.iterations > 0:
        state = np.random.get_state()  # cma seeds numpy's global generator: put it back
        try:
            es = cma.CMAEvolutionStrategy(u0, sigma0, opts)
            mean = to_z(es.mean)
            while not es.stop() and es.countiter < ctx.iterations:
                cands = es.ask()
                values = []
                for u in cands:
                    z = to_z(u)
                    v, ev = rank_value(z)
                    values.append(v)
                    if ev is not None and v < best["value"]:
                        best = {"value": v, "z": z, "ev": kept(ev)}
                es.tell(cands, values)
                new_mean = to_z(es.mean)
                step = float(np.linalg.norm(new_mean - mean))
                mean = new_mean
                ev = best["ev"]
                trace.record(best["z"], ctx.true_cost(ev, radius_scale), 0.0, step,
                             ev.positions, "cmaes", ev.value)
            message = ("; ".join(f"{k}: {v}" for k, v in es.stop().items())
                       or f"reached {ctx.iterations} generations")
        finally:
            np.random.set_state(state)
    res = finish(ctx, trace, best["z"], obj.evaluations, message, label="cmaes")
    res.extra = {"generations": len(trace.history) - 1, "sigma0": sigma0}
    return res


# --------------------------------------------------------------------------------------
# the gradient comparison
# --------------------------------------------------------------------------------------
def _best_time(f, repeats: int) -> float:
    best = np.inf
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        f()
        best = min(best, time.perf_counter() - t0)
    return best


def gradient_comparison(problem: Problem, z: np.ndarray, h: float = 1e-6, repeats: int = 3,
                        jax: bool | None = None) -> dict[str, Any]:
    """The gradient of J at ``z`` by IPA, by central finite differences (step ``h``, see
    :func:`fd_steps`) and (if JAX is installed, or ``jax=True``) by ``jax.value_and_grad``;
    each with its seconds per gradient (best of ``repeats``, after a warm-up; JAX's
    compilation separately) and, for FD and JAX, its error against IPA:
    ``rel_error = ||g - g_ipa|| / ||g_ipa||`` and ``max_rel_component`` the largest
    ``|g_i - g_ipa,i| / max(|g_ipa,i|, 1e-8 ||g_ipa||)``."""
    z = np.asarray(z, dtype=float)
    # J alone: the optimizers' terms with the penalties weighted 0, so JAX compiles the
    # function lbfgsb-jax uses (and reuses it)
    terms = Context(problem).objective(z_scale=z).terms
    obj = Objective(problem, [(1.0, Coverage())] + [(0.0, t) for _, t in terms[1:]], reuse=True)

    def errors(g, ref):
        scale = np.linalg.norm(ref)
        floor = max(1e-8 * scale, 1e-300)
        return {"rel_error": float(np.linalg.norm(g - ref) / max(scale, 1e-300)),
                "max_rel_component": float(np.max(np.abs(g - ref)
                                                  / np.maximum(np.abs(ref), floor)))}

    ev = obj.evaluate(z, True)
    g_ipa = ev.gradient
    out: dict[str, Any] = {"J": float(ev.value), "parameters": int(z.size), "fd_step": h}
    out["ipa"] = {"gradient": g_ipa, "seconds": _best_time(lambda: obj.evaluate(z, True), repeats),
                  "value_seconds": _best_time(lambda: obj.evaluate(z, False), repeats)}
    g_fd = fd_gradient(obj, z, h)
    out["fd"] = {"gradient": g_fd, "evaluations": 2 * z.size,
                 "seconds": _best_time(lambda: fd_gradient(obj, z, h), max(1, repeats // 2)),
                 **errors(g_fd, g_ipa)}
    want = jax_available() if jax is None else jax
    out["jax"] = None
    if want:
        jobj = JaxObjective(problem, obj.terms, z)
        t0 = time.perf_counter()
        value, g_jax, _, _ = jobj.evaluate(z)
        first = time.perf_counter() - t0
        out["jax"] = {"gradient": g_jax, "J": value,
                      "seconds": _best_time(lambda: jobj.evaluate(z), repeats),
                      "first_call_seconds": first, **errors(g_jax, g_ipa)}
    return out


__all__ = ["JaxObjective", "cma_seed", "fd_gradient", "fd_steps", "gradient_comparison",
           "jax_available"]
