"""Online adaptation: what re-planning recovers when the planner does not know the world.

For ``examples/hidden-world.toml`` and seeded random worlds (targets uniform in a 12 x 12
mission, a third of them hidden, a third of the known ones believed to grow four times
slower than they do, one or two hidden obstacles; two spline agents), run
:func:`persistmon.online.simulate` and print, per world and re-planning setting:

* J of the first plan flown without re-planning (planned on the initial belief),
* J of the closed loop (re-planning on every discovery, and every 25 seconds; and with
  exploration: unexplored cells in the belief at the known targets' mean rate),
* J of the plan made with full knowledge from the start,
* the share of the gap (first plan - full knowledge) that re-planning recovers,
* the re-plans and the mean wall time per re-plan.

    python bench/online.py            # hidden-world + 3 random worlds, ~20-30 min on 2 cores
    python bench/online.py --quick    # one random world, short runs (~2 min)

J values are deterministic (seeded); times depend on the machine's load (printed).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

import persistmon as pm
from persistmon.online import simulate
from persistmon.scenario import Agent, Mission, Obstacle, Scenario, Target

ROOT = Path(__file__).resolve().parents[1]


def random_world(seed: int, *, targets: int = 15, size: float = 12.0, horizon: float = 200.0,
                 time_step: float = 0.05) -> Scenario:
    """A seeded world the planner only partly knows (see the module docstring)."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(1.0, size - 1.0, (targets, 2))
    rates = rng.uniform(0.05, 0.3, targets)
    order = rng.permutation(targets)
    hidden = set(order[: targets // 3].tolist())
    slow = set(order[targets // 3: 2 * targets // 3].tolist())
    tg = tuple(Target(x=float(p[0]), y=float(p[1]), growth_rate=float(a), initial=1.0,
                      known=i not in hidden,
                      believed_growth_rate=float(a / 4) if i in slow else None)
               for i, (p, a) in enumerate(zip(pts, rates, strict=True)))
    obstacles = []
    while len(obstacles) < 1 + seed % 2:
        c = rng.uniform(2.0, size - 2.0, 2)
        r = float(rng.uniform(0.4, 0.7))
        if np.min(np.linalg.norm(pts - c, axis=1)) > r + 0.5:
            obstacles.append(Obstacle(x=float(c[0]), y=float(c[1]), radius=r, known=False))
    n_agents = 2
    k = int(np.ceil(targets / n_agents))
    agents = tuple(Agent(sensing_radius=1.5, trajectory="spline",
                         options={"control_points": k}) for _ in range(n_agents))
    return Scenario(mission=Mission(width=size, height=size, horizon=horizon,
                                    time_step=time_step),
                    targets=tg, agents=agents, reduction_rate=3.0, obstacles=tuple(obstacles),
                    name=f"random-world-{seed}", source=None)


def run(scn: Scenario, settings: list[tuple[float | None, float | str]], workers: int,
        quick: bool) -> list[dict]:
    kw = dict(workers=workers, iterations=40 if quick else None,
              starts=2 if quick else None, replan_iterations=20 if quick else 60)
    rows = []
    full = first = None
    for every, explore in settings:
        t0 = time.perf_counter()
        sim = simulate(scn, replan_every=every, explore=explore, reference=full is None, **kw)
        if full is None:
            full = sim.full_knowledge_cost
        if first is None:  # the first plan on the initial belief, without exploration
            first = sim.first_plan_cost
        secs = [r["seconds"] for r in sim.replans]
        gap = first - full
        rows.append({
            "world": scn.name, "every": every, "explore": sim.explore, "first": first,
            "closed": sim.cost, "full": full,
            "recovered": (first - sim.cost) / gap if gap > 0 else float("nan"),
            "replans": len(sim.replans), "learned": len(sim.discoveries),
            "replan_s": float(np.mean(secs)) if secs else float("nan"),
            "total_s": time.perf_counter() - t0, "feasible": sim.feasibility["feasible"],
        })
        print(f"  {scn.name} every={every} explore={explore}: closed {sim.cost:.1f} first "
              f"{first:.1f} full {full:.1f}", file=sys.stderr, flush=True)
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="one random world, short runs")
    ap.add_argument("--seeds", type=int, default=3, help="random worlds (default 3)")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = ap.parse_args(argv)
    print(f"load average at start: {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)")
    worlds = [random_world(s) for s in range(1 if args.quick else args.seeds)]
    if not args.quick:
        worlds.insert(0, pm.load_scenario(ROOT / "examples" / "hidden-world.toml"))
    settings: list[tuple[float | None, float | str]] = (
        [(None, 0.0), (25.0, "auto")] if args.quick
        else [(None, 0.0), (25.0, 0.0), (25.0, "auto")])
    rows = []
    for scn in worlds:
        rows += run(scn, settings, args.workers, args.quick)
    print()
    print("| world | re-plan | explore | J first plan | J closed loop | J full knowledge "
          "| recovered | re-plans | learned | s / re-plan | total s | feasible |")
    print("|---|---|--:|--:|--:|--:|--:|--:|--:|--:|--:|---|")
    for r in rows:
        when = "on news" if r["every"] is None else f"on news + every {r['every']:g} s"
        print(f"| {r['world']} | {when} | {r['explore']:.3g} | {r['first']:.1f} | "
              f"{r['closed']:.1f} | "
              f"{r['full']:.1f} | {100 * r['recovered']:.0f}% | {r['replans']} | "
              f"{r['learned']} | {r['replan_s']:.2f} | {r['total_s']:.0f} | "
              f"{'yes' if r['feasible'] else 'NO'} |")
    rec = [r["recovered"] for r in rows if np.isfinite(r["recovered"])]
    if rec:
        print(f"\nrecovered: median {100 * np.median(rec):.0f}%, min {100 * min(rec):.0f}% "
              f"over {len(rec)} runs")
    print(f"load average at end: {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
