"""The default method against the TSP patrol on several seeds of one kind of random mission.

bench/quality.py checks one seed of each kind; this checks that a result is not luck of that
seed. Same missions as bench/quality.py's ``RandomSpec`` (targets uniform in the square less a
1-unit margin, growth rates in [0.05, 0.2], B = 3, radius 1, speed 1, T = 200 s, dt = 0.02).

    python bench/quality_seeds.py                       # 20 targets, 2 agents, Fourier 6
    python bench/quality_seeds.py --targets 30 --agents 3 --size 20 --seeds 1 2 3
    python bench/quality_seeds.py --trajectory spline --option control_points=10
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from persistmon.baselines import tsp_patrol_cost  # noqa: E402
from persistmon.optimize import optimize  # noqa: E402
from persistmon.problem import Problem  # noqa: E402
from persistmon.starts import tour_starts  # noqa: E402
from quality import RandomSpec, expressible  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seeds", type=int, nargs="+", default=[2, 3, 4, 5, 6, 7])
    parser.add_argument("--targets", type=int, default=20)
    parser.add_argument("--agents", type=int, default=2)
    parser.add_argument("--size", type=float, default=15.0)
    parser.add_argument("--trajectory", default="fourier")
    parser.add_argument("--option", action="append", default=[],
                        help="trajectory option NAME=INT (default for Fourier: order=6)")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    args = parser.parse_args()
    opts = dict(o.split("=", 1) for o in args.option)
    options = {k: int(v) for k, v in opts.items()}
    if args.trajectory == "fourier" and not options:
        options = {"order": 6}
    print("| seed | expr. | J TSP | J partitioned fit | J shared fit | J default | default/TSP "
          "| won | t default |")
    print("|---|---|--:|--:|--:|--:|--:|---|--:|")
    worst = 0.0
    for seed in args.seeds:
        spec = RandomSpec(f"seed{seed}", seed, args.targets, args.agents, args.size,
                          args.trajectory, options)
        scn = spec.scenario()
        P = Problem(scn)
        tsp = tsp_patrol_cost(P)
        fits = dict(tour_starts(P))
        t = time.perf_counter()
        res = optimize(scn, workers=args.workers)
        seconds = time.perf_counter() - t
        ratio = res.cost / tsp
        worst = max(worst, ratio)
        won = res.starts[res.extra["chosen_start"]]["label"].split(" (")[0]
        fit = [f"{P.cost(fits[k]):,.1f}" if k in fits else "-" for k in ("partitioned", "shared")]
        print(f"| {seed} | {'yes' if expressible(scn) else 'no'} | {tsp:,.1f} | {fit[0]} | "
              f"{fit[1]} | {res.cost:,.1f} | {ratio:.3f} | {won} | {seconds:.1f} s |",
              flush=True)
    print(f"\nworst default/TSP: {worst:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
