"""Benchmark: a plan among 20 polygon obstacles of 8 vertices against the same among 20 discs.

The two scenarios differ only in their obstacles: 20 discs of radius 0.8 on a 5 x 4 grid, or
at the same centres 20 non-convex 8-vertex stars (vertices alternately 0.8 and 0.55 from the
centre). Same mission (20 x 20, T = 100, dt = 0.01: 10,000 steps), 40 targets, 2 Fourier
agents of order 3, line of sight on (the obstacles block sensing). For one start ``z0``, times

* the obstacle penalty (``ObstaclePenalty``, value and gradient in the positions), the
  thesis' obstacle term (``ObstacleAvoidance``) and the feasibility check, alone;
* J and its gradient with line of sight (``Problem.cost_and_gradient``);
* one evaluation of the objective ``optimize`` uses (J + the penalties + the gradient in the
  parameters, ``Context.objective``): the figure of the issue's target, polygons <= 3x discs;
* a short L-BFGS-B run (20 iterations, one start, after a warm-up run), and its time per
  evaluation (the two runs take different paths, so the total is indicative only).

    python bench/polygons.py           # about a minute on 2 cores (the first run compiles)
    python bench/polygons.py --quick   # T = 25

Timings are the best of R runs (at least 3, more until 1 s has passed).
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time

import numpy as np

from persistmon.costs import ObstacleAvoidance, ObstaclePenalty, feasibility
from persistmon.optimize import optimize
from persistmon.optimize.base import Context
from persistmon.problem import Problem
from persistmon.scenario import Agent, Mission, Obstacle, Scenario, Target

CENTRES = [(2.5 + 3.75 * i, 3.0 + 4.5 * j) for j in range(4) for i in range(5)]
RADIUS = 0.8


def star(cx: float, cy: float, k: int) -> tuple[tuple[float, float], ...]:
    """A non-convex 8-vertex star about ``(cx, cy)``, turned by ``k``."""
    out = []
    for i in range(8):
        a = 2 * np.pi * i / 8 + 0.3 * k
        r = RADIUS if i % 2 == 0 else 0.55
        out.append((cx + r * np.cos(a), cy + r * np.sin(a)))
    return tuple(out)


def scenario(kind: str, horizon: float) -> Scenario:
    rng = np.random.default_rng(0)
    targets = []
    while len(targets) < 40:
        x, y = rng.uniform(1.0, 19.0, size=2)
        if min(np.hypot(x - cx, y - cy) for cx, cy in CENTRES) > RADIUS + 0.3:
            targets.append(Target(float(x), float(y), 0.1, 1.0))
    agents = tuple(Agent(sensing_radius=2.0, trajectory="fourier", options={"order": 3})
                   for _ in range(2))
    if kind == "discs":
        obstacles = tuple(Obstacle(cx, cy, RADIUS) for cx, cy in CENTRES)
    else:
        obstacles = []
        for k, (cx, cy) in enumerate(CENTRES):
            poly = star(cx, cy, k)
            obstacles.append(Obstacle(cx, cy, RADIUS, polygon=poly))
        obstacles = tuple(obstacles)
    return Scenario(Mission(20.0, 20.0, horizon, 0.01), tuple(targets), agents,
                    reduction_rate=3.0, obstacles=obstacles, line_of_sight=True, name=kind)


def best_time(fn, budget: float = 1.0) -> float:
    fn()  # compile / warm
    times = []
    t_end = time.perf_counter() + budget
    while len(times) < 3 or time.perf_counter() < t_end:
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="T = 25 instead of 100")
    args = ap.parse_args()
    horizon = 25.0 if args.quick else 100.0
    print(f"# bench/polygons.py  (python {platform.python_version()}, {os.cpu_count()} cores, "
          f"load {os.getloadavg()[0]:.2f})")
    rows: dict[str, dict[str, float]] = {}
    evaluations: dict[str, int] = {}
    pen, avoid = ObstaclePenalty(1e-3 * 20), ObstacleAvoidance()  # the margin optimize uses
    for kind in ("discs", "polygons"):
        scn = scenario(kind, horizon)
        p = Problem(scn)
        z0 = p.initial(1)
        pos = p.positions(z0)
        ctx = Context(p, iterations=20)
        obj = ctx.objective(z_scale=z0)
        r = rows.setdefault(kind, {})
        r["obstacle penalty (value + gradient in the positions)"] = best_time(
            lambda p=p, pos=pos: pen.evaluate(p, pos, True))
        r["thesis obstacle term (value + gradient)"] = best_time(
            lambda p=p, pos=pos: avoid.evaluate(p, pos, True))
        r["feasibility check"] = best_time(lambda p=p, pos=pos: feasibility(p, pos))
        r["J + gradient, line of sight"] = best_time(lambda p=p, z0=z0: p.cost_and_gradient(z0))
        r["objective: J + penalties + gradient (one evaluation)"] = best_time(
            lambda obj=obj, z0=z0: obj.evaluate(z0))
        optimize(scn, "lbfgsb", iterations=1, starts=1, workers=1)  # warm: compile, set up
        t0 = time.perf_counter()
        res = optimize(scn, "lbfgsb", iterations=20, starts=1, workers=1)
        seconds = time.perf_counter() - t0
        r["lbfgsb, 20 iterations, 1 start (indicative: the paths differ)"] = seconds
        r["lbfgsb: per evaluation"] = seconds / max(1, res.nfev)
        evaluations[kind] = res.nfev
        print(f"{kind}: J(z0) = {p.cost(z0):.4f}, objective parts "
              + ", ".join(f"{k} {v:.4g}" for k, v in obj.evaluate(z0).parts.items())
              + f"; lbfgsb J = {res.cost:.4f}, feasible {res.feasible}", file=sys.stderr)
    print()
    print(f"20 obstacles, 40 targets, 2 agents, {int(round(horizon / 0.01))} steps, line of "
          "sight on")
    print()
    print("| what | 20 discs (ms) | 20 polygons of 8 vertices (ms) | ratio |")
    print("|---|---:|---:|---:|")
    for what in rows["discs"]:
        d, q = rows["discs"][what] * 1e3, rows["polygons"][what] * 1e3
        print(f"| {what} | {d:.2f} | {q:.2f} | {q / d:.2f}x |")
    print()
    print(f"lbfgsb evaluations: {evaluations['discs']} (discs), {evaluations['polygons']} "
          "(polygons)")
    key = "objective: J + penalties + gradient (one evaluation)"
    ratio = rows["polygons"][key] / rows["discs"][key]
    print()
    print(f"target: one objective evaluation with polygons <= 3x discs: {ratio:.2f}x "
          f"({'met' if ratio <= 3.0 else 'NOT met'}); load {os.getloadavg()[0]:.2f} at the end")


if __name__ == "__main__":
    main()
