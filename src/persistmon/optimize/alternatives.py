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
    Coverage,
    Objective,
    ObjectiveValue,
    feasibility,
)
from ..errors import DegenerateTrajectoryError
from ..problem import Problem
from .base import Context, LocalResult, finish, register
from .jax_engine import (  # the JAX engine, re-exported: callers import it from here
    JAX_HINT,
    JAX_NEWTON,
    JaxObjective,
    import_jax,
    jax_available,
)
from .lbfgs import run_lbfgsb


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
# JAX: value_and_grad of the same discretized objective (module jax_engine)
# --------------------------------------------------------------------------------------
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


__all__ = ["JAX_HINT", "JAX_NEWTON", "JaxObjective", "cma_seed", "fd_gradient", "fd_steps",
           "gradient_comparison", "import_jax", "jax_available"]
