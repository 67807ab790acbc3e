"""Benchmark: the cost J and its exact IPA gradient against two references.

For thesis-multi-agent and for a 100-target, 4-agent, T = 400 case, times

* ``P.cost(z)`` (J) and ``P.cost_and_gradient(z)`` (J and its gradient);
* a compiled plain loop (numba, one function, Fourier only) computing the same J alone: the
  same arc-length motion (panel table of ||c'|| at the 8 Gauss-Legendre nodes, degree-8 panel
  polynomial, Newton inversion of L(rho) = v t_k), positions, detection, Lindley recursion
  (trapezoid in P) and trapezoid rule in time; no recording, no gradient -- the near-limit
  reference;
* a naive compiled loop: plain Euler stepping of d rho/dt = v / ||c'(rho)|| (the scheme
  docs/model.md#arc-length-inversion-on-panels calls naive) and the same sensing loop; its
  J differs slightly;
* ``jax.value_and_grad`` of the same discretized J in jax.numpy on the CPU (float64, jitted):
  what a user would otherwise pick;

then how the time of J and its gradient grows with K, M and N around a base case, and
(issue 14) the J+grad time of thesis-multi-agent with every agent given each detection model,
relative to ``linear`` in the same run (rounds interleaved, so a load that comes and goes
falls on every model alike).

Targets (the issue): J and gradient in at most 2x the plain loop; at least 10x faster than
JAX; growth linear in K*M*N.

    python bench/cost_gradient.py            # full run (a few minutes)
    python bench/cost_gradient.py --quick    # smoke test: T/4, no JAX
    python bench/cost_gradient.py --profile  # also cProfile P.cost_and_gradient
    python bench/cost_gradient.py --models   # only the detection models' table
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import platform
import pstats
import sys
import time
from pathlib import Path

import numba
import numpy as np
from numba import njit

import persistmon
from persistmon import motion, parallel
from persistmon.scenario import Agent, Mission, Scenario, Target

ROOT = Path(__file__).resolve().parent.parent


# --------------------------------------------------------------------------------------
# scenarios
# --------------------------------------------------------------------------------------
def thesis_multi_agent(quick: bool) -> Scenario:
    scn = persistmon.load_scenario(ROOT / "examples" / "thesis-multi-agent.toml")
    if quick:
        m = scn.mission
        scn = Scenario(Mission(m.width, m.height, m.horizon / 4, m.time_step), scn.targets,
                       scn.agents, reduction_rate=scn.reduction_rate, name=scn.name)
    return scn


def random_case(targets: int, agents: int, horizon: float, *, size: float = 20.0,
                order: int = 3, name: str = "random") -> Scenario:
    """Targets uniform in a size x size mission, 1 unit from the edges (rng 0; the first M of
    the same stream, so the M-sweep adds targets); A = 0.1, B = 3, Q0 = 1; Fourier agents,
    r = 1, speed 1; dt = 0.01."""
    rng = np.random.default_rng(0)
    xy = rng.uniform(1.0, size - 1.0, size=(max(targets, 100), 2))[:targets]
    return Scenario(
        Mission(size, size, horizon, 0.01),
        targets=tuple(Target(float(x), float(y), 0.1, 1.0) for x, y in xy),
        agents=tuple(Agent(1.0, 1.0, "fourier", options={"order": order})
                     for _ in range(agents)),
        reduction_rate=3.0, name=name,
    )


# --------------------------------------------------------------------------------------
# reference 1: the compiled plain loop (same J, no gradient)
# --------------------------------------------------------------------------------------
@njit(cache=False)
def plain_cost(Z, order, speed, dt, K, h, nodes, weights, lam, targets, growth, B, q0,
               radius):
    """J for Fourier agents with internal parameters ``Z[n]``: arc-length motion exactly as
    persistmon.motion (panel table, degree-8 panel polynomial, Newton inversion), then the
    sensing / Lindley / trapezoid loop. One plain function: no recording, no gradient."""
    N = Z.shape[0]
    G = order
    n_nodes = nodes.shape[0]
    deg = lam.shape[0]
    two_pi = 2.0 * np.pi
    pos = np.empty((N, K + 1, 2))
    sp = np.empty(n_nodes)
    for n in range(N):
        x0 = Z[n, 0]
        y0 = Z[n, 1]
        fx = Z[n, 2 + 4 * G]
        sdt = speed[n] * dt
        s_end = sdt * K
        # -- panel table: ||c'|| at the Gauss nodes, cumulative length, panel polynomials
        cap = 1024
        cum = np.empty(cap + 1)
        coef = np.empty((cap, deg))
        cum[0] = 0.0
        n_panels = 0
        while n_panels == 0 or cum[n_panels] < s_end:
            if n_panels == cap:
                cum2 = np.empty(2 * cap + 1)
                coef2 = np.empty((2 * cap, deg))
                cum2[: cap + 1] = cum
                coef2[:cap] = coef
                cum = cum2
                coef = coef2
                cap *= 2
            length = 0.0
            for i in range(n_nodes):
                rho = (n_panels + nodes[i]) * h
                ax = two_pi * fx * rho
                ay = two_pi * rho
                s1x, c1x, s1y, c1y = np.sin(ax), np.cos(ax), np.sin(ay), np.cos(ay)
                sx, cx, sy, cy = s1x, c1x, s1y, c1y
                vx = 0.0
                vy = 0.0
                for g in range(G):
                    wx = two_pi * (g + 1) * fx
                    wy = two_pi * (g + 1)
                    vx += wx * (Z[n, 2 + g] * cx - Z[n, 2 + G + g] * sx)
                    vy += wy * (Z[n, 2 + 2 * G + g] * cy - Z[n, 2 + 3 * G + g] * sy)
                    sx, cx = sx * c1x + cx * s1x, cx * c1x - sx * s1x
                    sy, cy = sy * c1y + cy * s1y, cy * c1y - sy * s1y
                sp[i] = np.sqrt(vx * vx + vy * vy)
                length += weights[i] * sp[i]
            for q in range(deg):
                acc = 0.0
                for i in range(n_nodes):
                    acc += lam[q, i] * sp[i]
                coef[n_panels, q] = h * acc
            cum[n_panels + 1] = cum[n_panels] + h * length
            n_panels += 1
        # -- invert L(rho_k) = v t_k (safeguarded Newton), evaluate the position
        j = 0
        v = -1.0
        for k in range(K + 1):
            r = sdt * k
            jn = j
            while jn < n_panels - 1 and cum[jn + 1] <= r:
                jn += 1
            if jn != j:
                j = jn
                v = -1.0
            target = r - cum[j]
            length = cum[j + 1] - cum[j]
            if v == -1.0 and length > 0.0:
                v = min(1.0, max(-1.0, 2.0 * target / length - 1.0))
            lo = -1.0
            hi = 1.0
            for _ in range(100):
                val = coef[j, deg - 1]
                der = 0.0
                for q in range(deg - 2, -1, -1):
                    der = der * v + val
                    val = val * v + coef[j, q]
                val -= target
                if val > 0.0:
                    hi = v
                else:
                    lo = v
                nv = v - val / der if der > 0.0 else 0.5 * (lo + hi)
                if not (lo <= nv <= hi):
                    nv = 0.5 * (lo + hi)
                step = abs(nv - v)
                v = nv
                if step <= 1e-15 or hi - lo <= 4e-16:
                    break
            rho = (j + (v + 1.0) / 2.0) * h
            ax = two_pi * fx * rho
            ay = two_pi * rho
            s1x, c1x, s1y, c1y = np.sin(ax), np.cos(ax), np.sin(ay), np.cos(ay)
            sx, cx, sy, cy = s1x, c1x, s1y, c1y
            px = x0
            py = y0
            for g in range(G):
                px += Z[n, 2 + g] * sx + Z[n, 2 + G + g] * cx
                py += Z[n, 2 + 2 * G + g] * sy + Z[n, 2 + 3 * G + g] * cy
                sx, cx = sx * c1x + cx * s1x, cx * c1x - sx * s1x
                sy, cy = sy * c1y + cy * s1y, cy * c1y - sy * s1y
            pos[n, k, 0] = px
            pos[n, k, 1] = py
    # -- detection, Lindley recursion (trapezoid in P), trapezoid rule in time
    M = targets.shape[0]
    q = q0.copy()
    prev = np.empty(M)
    total = 0.5 * q.sum()
    for k in range(K + 1):
        for m in range(M):
            tx = targets[m, 0]
            ty = targets[m, 1]
            miss = 1.0
            for n in range(N):
                dx = pos[n, k, 0] - tx
                dy = pos[n, k, 1] - ty
                d2 = dx * dx + dy * dy
                if d2 < radius[n] * radius[n]:
                    miss *= np.sqrt(d2) / radius[n]
            p = 1.0 - miss
            if k > 0:
                nq = q[m] + dt * (growth[m] - 0.5 * B * (prev[m] + p))
                q[m] = nq if nq > 0.0 else 0.0
            prev[m] = p
        if k > 0:
            total += (0.5 if k == K else 1.0) * q.sum()
    return dt * total


# --------------------------------------------------------------------------------------
# reference 2: the naive compiled loop (Euler in rho; J differs slightly)
# --------------------------------------------------------------------------------------
@njit(cache=False)
def naive_cost(Z, order, speed, dt, K, targets, growth, B, q0, radius):
    """J with rho_{k+1} = rho_k + dt v / ||c'(rho_k)|| (plain Euler) and the same sensing loop."""
    N = Z.shape[0]
    G = order
    two_pi = 2.0 * np.pi
    pos = np.empty((N, K + 1, 2))
    for n in range(N):
        x0 = Z[n, 0]
        y0 = Z[n, 1]
        fx = Z[n, 2 + 4 * G]
        rho = 0.0
        for k in range(K + 1):
            ax = two_pi * fx * rho
            ay = two_pi * rho
            s1x, c1x, s1y, c1y = np.sin(ax), np.cos(ax), np.sin(ay), np.cos(ay)
            sx, cx, sy, cy = s1x, c1x, s1y, c1y
            px = x0
            py = y0
            vx = 0.0
            vy = 0.0
            for g in range(G):
                a = Z[n, 2 + g]
                b = Z[n, 2 + G + g]
                c = Z[n, 2 + 2 * G + g]
                d = Z[n, 2 + 3 * G + g]
                px += a * sx + b * cx
                py += c * sy + d * cy
                vx += two_pi * (g + 1) * fx * (a * cx - b * sx)
                vy += two_pi * (g + 1) * (c * cy - d * sy)
                sx, cx = sx * c1x + cx * s1x, cx * c1x - sx * s1x
                sy, cy = sy * c1y + cy * s1y, cy * c1y - sy * s1y
            pos[n, k, 0] = px
            pos[n, k, 1] = py
            rho += dt * speed[n] / np.sqrt(vx * vx + vy * vy)
    M = targets.shape[0]
    q = q0.copy()
    prev = np.empty(M)
    total = 0.5 * q.sum()
    for k in range(K + 1):
        for m in range(M):
            tx = targets[m, 0]
            ty = targets[m, 1]
            miss = 1.0
            for n in range(N):
                dx = pos[n, k, 0] - tx
                dy = pos[n, k, 1] - ty
                d2 = dx * dx + dy * dy
                if d2 < radius[n] * radius[n]:
                    miss *= np.sqrt(d2) / radius[n]
            p = 1.0 - miss
            if k > 0:
                nq = q[m] + dt * (growth[m] - 0.5 * B * (prev[m] + p))
                q[m] = nq if nq > 0.0 else 0.0
            prev[m] = p
        if k > 0:
            total += (0.5 if k == K else 1.0) * q.sum()
    return dt * total


def reference_args(P: persistmon.Problem, z: np.ndarray):
    orders = {f.order for f in P.families}
    ppu = {f.panels_per_unit for f in P.families}
    if len(orders) != 1 or len(ppu) != 1 or any(f.kind != "fourier" for f in P.families):
        raise SystemExit("the compiled references need Fourier agents of one order")
    Z = np.ascontiguousarray(np.stack(P.split(z)))
    return Z, orders.pop(), 1.0 / ppu.pop()


def make_plain(P, z):
    Z, G, h = reference_args(P, z)
    args = (Z, G, P.speed, P.time_step, P.steps, h, motion.NODES, motion.WEIGHTS,
            motion.ANTIDERIVATIVES, P.targets, P.growth, P.reduction, P.initial_q, P.radius)
    return lambda: plain_cost(*args)


def make_naive(P, z):
    Z, G, _ = reference_args(P, z)
    args = (Z, G, P.speed, P.time_step, P.steps, P.targets, P.growth, P.reduction,
            P.initial_q, P.radius)
    return lambda: naive_cost(*args)


# --------------------------------------------------------------------------------------
# reference 3: jax.value_and_grad of the same discretized J
# --------------------------------------------------------------------------------------
def import_jax():
    try:
        import jax
    except ImportError:
        return None
    jax.config.update("jax_enable_x64", True)
    jax.config.update("jax_platforms", "cpu")
    return jax


def make_jax(jax, P: persistmon.Problem, z: np.ndarray, newton: int = 8):
    """A jitted ``value_and_grad`` of J(Z), Z the (N, size) internal Fourier parameters.

    Motion as in persistmon.motion (panel table, degree-8 panel polynomial) with the panel
    found by ``jnp.searchsorted`` and ``newton`` plain Newton steps from the linear guess,
    differentiated through the last step only (``stop_gradient`` before it: the exact
    implicit-function derivative at the converged root, and ~20% faster than
    differentiating through all steps);
    detection vectorized over (agents, steps, targets); the Lindley recursion a ``lax.scan``
    with ``jnp.maximum`` for the clip. The panel count is static: the largest the engine
    needs for ``z``."""
    import jax.numpy as jnp
    from jax import lax

    Z0, G, h = reference_args(P, z)
    n_panels = max(m.node_speed.shape[0] for m in P.fly(z))
    K, dt = P.steps, P.time_step
    nodes_rho = jnp.asarray((np.arange(n_panels)[:, None] + motion.NODES[None, :]) * h)
    W = jnp.asarray(motion.WEIGHTS)
    LAM = jnp.asarray(motion.ANTIDERIVATIVES)  # (9, 8)
    g = jnp.arange(1, G + 1, dtype=jnp.float64)
    steps = jnp.arange(K + 1, dtype=jnp.float64)
    tgt = jnp.asarray(P.targets)
    A = jnp.asarray(P.growth)
    B = P.reduction
    q0 = jnp.asarray(P.initial_q)
    r = jnp.asarray(P.radius)
    speed = jnp.asarray(P.speed)
    two_pi = 2.0 * np.pi

    def split(zn):
        return (zn[0], zn[1], zn[2:2 + G], zn[2 + G:2 + 2 * G], zn[2 + 2 * G:2 + 3 * G],
                zn[2 + 3 * G:2 + 4 * G], zn[2 + 4 * G])

    def velocity(zn, rho):
        _, _, xs, xc, ys, yc, fx = split(zn)
        wx, wy = two_pi * g * fx, two_pi * g
        tx, ty = rho[..., None] * wx, rho[..., None] * wy
        return (jnp.sum(wx * (xs * jnp.cos(tx) - xc * jnp.sin(tx)), -1),
                jnp.sum(wy * (ys * jnp.cos(ty) - yc * jnp.sin(ty)), -1))

    def position(zn, rho):
        x0, y0, xs, xc, ys, yc, fx = split(zn)
        tx, ty = rho[..., None] * (two_pi * g * fx), rho[..., None] * (two_pi * g)
        return jnp.stack([x0 + jnp.sum(xs * jnp.sin(tx) + xc * jnp.cos(tx), -1),
                          y0 + jnp.sum(ys * jnp.sin(ty) + yc * jnp.cos(ty), -1)], -1)

    def fly(zn, v):
        vx, vy = velocity(zn, nodes_rho)
        sp = jnp.sqrt(vx * vx + vy * vy)  # (panels, 8)
        cum = jnp.concatenate([jnp.zeros(1), jnp.cumsum(h * sp @ W)])
        coef = h * sp @ LAM.T  # (panels, 9)
        s = v * dt * steps
        j = jnp.clip(jnp.searchsorted(cum, s, side="right") - 1, 0, n_panels - 1)
        c = coef[j]
        target = s - cum[j]
        u = jnp.clip(2.0 * target / (cum[j + 1] - cum[j]) - 1.0, -1.0, 1.0)
        for it in range(newton):
            if it < newton - 1:  # the last step alone carries the (implicit) derivative
                u = lax.stop_gradient(u)
            val = c[:, -1]
            der = jnp.zeros_like(val)
            for q in range(c.shape[1] - 2, -1, -1):
                der = der * u + val
                val = val * u + c[:, q]
            u = jnp.clip(u - (val - target) / der, -1.0, 1.0)
        rho = (j + (u + 1.0) / 2.0) * h
        return position(zn, rho)  # (K+1, 2)

    def cost(Z):
        pos = jax.vmap(fly)(Z, speed)  # (N, K+1, 2)
        d2 = jnp.sum((pos[:, :, None, :] - tgt[None, None, :, :]) ** 2, -1)  # (N, K+1, M)
        near = d2 < (r * r)[:, None, None]
        miss = jnp.prod(jnp.where(near, jnp.sqrt(jnp.where(near, d2, 1.0)) / r[:, None, None],
                                  1.0), axis=0)
        p = 1.0 - miss  # (K+1, M)

        def step(qk, pp):
            qn = jnp.maximum(0.0, qk + dt * (A - 0.5 * B * (pp[0] + pp[1])))
            return qn, qn

        _, Q = lax.scan(step, q0, (p[:-1], p[1:]))  # Q_1..Q_K
        return dt * (0.5 * jnp.sum(q0) + jnp.sum(Q[:-1]) + 0.5 * jnp.sum(Q[-1]))

    vg = jax.jit(jax.value_and_grad(cost))
    Zj = jnp.asarray(Z0)

    def run():
        J, grad = vg(Zj)
        grad.block_until_ready()
        return float(J), np.asarray(grad).ravel()

    return run


# --------------------------------------------------------------------------------------
# timing and reporting
# --------------------------------------------------------------------------------------
def best_time(f, min_total: float = 1.0, min_runs: int = 3, max_runs: int = 200) -> float:
    """Best of R runs [s]: at least ``min_runs``, more until ``min_total`` seconds passed."""
    times = []
    start = time.perf_counter()
    while len(times) < min_runs or (time.perf_counter() - start < min_total
                                    and len(times) < max_runs):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)


def rel(a: float, b: float) -> float:
    return abs(a - b) / max(abs(b), 1e-300)


def machine_line(jax) -> str:
    jv = jax.__version__ if jax is not None else "not installed"
    return (f"machine: {platform.machine()} {platform.processor() or ''} "
            f"{os.cpu_count()} cores, Python {platform.python_version()}, "
            f"numpy {np.__version__}, numba {numba.__version__}, jax {jv}, "
            f"persistmon {persistmon.__version__} on {parallel.threads()} thread(s); "
            f"load average {os.getloadavg()[0]:.2f}")


def describe(P: persistmon.Problem) -> str:
    orders = sorted({f.order for f in P.families})
    return (f"K={P.steps}, M={P.targets.shape[0]}, N={len(P.families)}, "
            f"{P.width:g}x{P.height:g}, Fourier order {'/'.join(map(str, orders))}, "
            f"dt={P.time_step:g}")


def bench_case(name: str, scn: Scenario, jax) -> dict:
    P = persistmon.Problem(scn)
    z = P.initial(0)
    print(f"\n### {name}: {describe(P)}, z = P.initial(0)", flush=True)
    J = P.cost(z)
    J2, grad = P.cost_and_gradient(z)
    plain, naive = make_plain(P, z), make_naive(P, z)
    t0 = time.perf_counter()
    Jp = plain()
    Jn = naive()
    print(f"numba compile + first run of both references: {time.perf_counter() - t0:.2f} s")
    print(f"engine J          = {J:.15g}   (J of cost_and_gradient: rel diff {rel(J2, J):.1e})")
    print(f"plain loop J      = {Jp:.15g}   rel diff to engine {rel(Jp, J):.1e} "
          f"[{'OK' if rel(Jp, J) < 1e-9 else 'MISMATCH'}, tol 1e-9]")
    print(f"naive Euler J     = {Jn:.15g}   rel diff to engine {rel(Jn, J):.1e} "
          "(a different discretization of the motion)")
    with parallel.limited(1):
        grad1 = best_time(lambda: P.cost_and_gradient(z))
    row = {"name": name, "J": best_time(lambda: P.cost(z)),
           "grad": best_time(lambda: P.cost_and_gradient(z)), "grad1": grad1,
           "plain": best_time(plain), "naive": best_time(naive), "jax": None,
           "jax_compile": None}
    if jax is not None:
        try:
            run = make_jax(jax, P, z)
            t0 = time.perf_counter()
            Jj, gj = run()
            first = time.perf_counter() - t0
            row["jax"] = best_time(run)
            row["jax_compile"] = first - row["jax"]
            gerr = np.linalg.norm(gj - grad) / np.linalg.norm(grad)
            print(f"JAX J             = {Jj:.15g}   rel diff to engine {rel(Jj, J):.1e} "
                  f"[{'OK' if rel(Jj, J) < 1e-6 else 'MISMATCH'}, tol 1e-6]")
            print(f"JAX gradient vs engine IPA gradient (internal z, {grad.size} params): "
                  f"rel err ||g_jax - g||/||g|| = {gerr:.1e}, "
                  f"max |diff| / max |g| = {np.abs(gj - grad).max() / np.abs(grad).max():.1e}")
            print(f"JAX jit compile (first call minus a steady call): {row['jax_compile']:.2f} s")
        except Exception as exc:  # report, do not hide, a JAX failure (e.g. out of memory)
            print(f"JAX failed: {type(exc).__name__}: {str(exc).splitlines()[0][:200]}")
    return row


def ms(t):
    return "n/a" if t is None else f"{1e3 * t:.1f}"


def print_table(rows, jax_on: bool) -> None:
    print("\n## J and gradient against the references (best of R, ms)\n")
    print(f"J and J+grad on {parallel.threads()} thread(s) (the agents side by side), "
          "J+grad also on one\n")
    print("| case | J [ms] | J+grad [ms] | J+grad, 1 thread [ms] | plain loop [ms] "
          "| naive Euler loop [ms] | JAX value_and_grad [ms] | (J+grad)/plain | JAX/(J+grad) |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|")
    for r in rows:
        ratio = r["grad"] / r["plain"]
        jr = f"{r['jax'] / r['grad']:.1f}" if r["jax"] is not None else "n/a"
        print(f"| {r['name']} | {ms(r['J'])} | {ms(r['grad'])} | {ms(r['grad1'])} "
              f"| {ms(r['plain'])} "
              f"| {ms(r['naive'])} | {ms(r['jax'])} | {ratio:.2f} | {jr} |")
    print("\ntargets: (J+grad)/plain <= 2; JAX/(J+grad) >= 10")
    for r in rows:
        ok1 = r["grad"] / r["plain"] <= 2.0
        msg = f"  {r['name']}: (J+grad)/plain {'met' if ok1 else 'NOT met'}"
        if r["jax"] is not None:
            ok2 = r["jax"] / r["grad"] >= 10.0
            msg += f"; JAX/(J+grad) {'met' if ok2 else 'NOT met'}"
        elif jax_on:
            msg += "; JAX failed"
        print(msg)


def scaling(quick: bool) -> None:
    f = 0.25 if quick else 1.0
    base = dict(targets=50, agents=2, horizon=200.0 * f)
    sweeps = ([("K", dict(base, horizon=T * f)) for T in (100.0, 200.0, 400.0)]
              + [("M", dict(base, targets=M)) for M in (25, 50, 100)]
              + [("N", dict(base, agents=N)) for N in (1, 2, 4)])
    print("\n## Growth of the J+grad time with K, M, N "
          f"(base: M=50, N=2, T={base['horizon']:g}, 20x20, order 3; one thread, so that N "
          "counts the work)\n")
    print("normalized = (time / (K M N)) / (base time / (K M N)_base): ~1 means linear\n")
    print("| vary | K | M | N | K*M*N | J [ms] | J+grad [ms] | J+grad normalized |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    cache: dict[tuple, tuple[float, float, int, int]] = {}
    out = []
    for vary, kw in sweeps:
        key = (kw["targets"], kw["agents"], kw["horizon"])
        if key not in cache:
            P = persistmon.Problem(random_case(**kw))
            z = P.initial(0)
            with parallel.limited(1):
                P.cost_and_gradient(z)
                kmn = P.steps * P.targets.shape[0] * len(P.families)
                cache[key] = (best_time(lambda P=P, z=z: P.cost(z), 0.5),
                              best_time(lambda P=P, z=z: P.cost_and_gradient(z), 0.5), kmn,
                              P.steps)
        out.append((vary, kw, *cache[key]))
    bkey = (base["targets"], base["agents"], base["horizon"])
    unit = cache[bkey][1] / cache[bkey][2]
    for vary, kw, tJ, tg, kmn, K in out:
        print(f"| {vary} | {K} | {kw['targets']} | {kw['agents']} | {kmn} | {ms(tJ)} "
              f"| {ms(tg)} | {tg / kmn / unit:.2f} |")


#: the detection models of the models' table (sigma and the camera's range in units of the
#: thesis' sensing radius 1)
BENCH_MODELS = (
    ("linear", {}),
    ("quadratic", {}),
    ("gaussian", {"sigma": 0.5}),
    ("camera", {"half_angle": 35.0}),
    ("camera", {"half_angle": 35.0, "range_model": "quadratic"}),
    ("camera", {"half_angle": 35.0, "range_model": "gaussian", "sigma": 0.5}),
)


def models_table(quick: bool, rounds: int = 5) -> None:
    """J+grad (and J) of thesis-multi-agent with every agent given each model, best over
    ``rounds`` interleaved rounds, relative to ``linear``."""
    from persistmon.sensing import make_model

    scn = thesis_multi_agent(quick)
    models = [make_model(name, **params) for name, params in BENCH_MODELS]
    problems = []
    for m in models:
        P = persistmon.Problem(scn)
        P.sensors = (m,) * len(P.families)
        z = P.initial(0)
        P.cost_and_gradient(z)  # compile (or load) this model's kernels
        problems.append((P, z))
    best = {i: [np.inf, np.inf] for i in range(len(models))}
    for _ in range(rounds):
        for i, (P, z) in enumerate(problems):
            best[i][0] = min(best[i][0], best_time(lambda P=P, z=z: P.cost(z), 0.3))
            best[i][1] = min(best[i][1],
                             best_time(lambda P=P, z=z: P.cost_and_gradient(z), 0.3))
    print(f"\n## Detection models on thesis-multi-agent ({describe(problems[0][0])}; every "
          f"agent the model; best of {rounds} interleaved rounds; load average "
          f"{os.getloadavg()[0]:.2f})\n")
    print("| model | J [ms] | J+grad [ms] | J+grad / linear's | J |")
    print("|---|---:|---:|---:|---:|")
    base = best[0][1]
    for i, m in enumerate(models):
        P, z = problems[i]
        print(f"| {m.describe()} | {ms(best[i][0])} | {ms(best[i][1])} | "
              f"{best[i][1] / base:.2f} | {P.cost(z):.6g} |")


def profile(cases) -> None:
    print("\n## cProfile of P.cost_and_gradient (5 calls, top by tottime)")
    for name, scn in cases:
        P = persistmon.Problem(scn)
        z = P.initial(0)
        P.cost_and_gradient(z)
        pr = cProfile.Profile()
        pr.enable()
        for _ in range(5):
            P.cost_and_gradient(z)
        pr.disable()
        s = io.StringIO()
        pstats.Stats(pr, stream=s).sort_stats("tottime").print_stats(12)
        lines = [ln for ln in s.getvalue().splitlines() if ln.strip()]
        print(f"\n### {name}\n```")
        start = next(i for i, ln in enumerate(lines) if "ncalls" in ln)
        print("\n".join([lines[1]] + lines[start:]))
        print("```")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smoke test: T/4, skip JAX")
    ap.add_argument("--no-jax", action="store_true", help="skip the JAX column")
    ap.add_argument("--profile", action="store_true", help="cProfile P.cost_and_gradient")
    ap.add_argument("--models", action="store_true",
                    help="only the detection models' table (J+grad relative to linear)")
    args = ap.parse_args(argv)
    if args.models:
        print(machine_line(None))
        models_table(args.quick)
        return 0
    jax = None
    if not (args.quick or args.no_jax):
        jax = import_jax()
        if jax is None:
            print("jax not installed (pip install -e .[bench])")
    elif args.quick:
        jax = import_jax()  # version only
    print(machine_line(jax))
    if args.quick:
        print("--quick: horizons T/4, JAX skipped")
        jax_run = None
    else:
        jax_run = jax
    t_start = time.perf_counter()
    f = 0.25 if args.quick else 1.0
    cases = [("thesis-multi-agent", thesis_multi_agent(args.quick)),
             ("100 targets, 4 agents", random_case(100, 4, 400.0 * f, name="random-100"))]
    rows = [bench_case(name, scn, jax_run) for name, scn in cases]
    print_table(rows, jax_run is not None)
    scaling(args.quick)
    models_table(args.quick)
    if args.profile:
        profile(cases)
    print(f"\ntotal bench time {time.perf_counter() - t_start:.0f} s; "
          f"load average now {os.getloadavg()[0]:.2f} (on {os.cpu_count()} cores: other "
          "processes running skew the timings, JAX's multi-threaded ones most)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
