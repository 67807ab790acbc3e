"""What planning with each agent's own sensor buys on examples/mixed-team.toml (issue 14).

Two plans, each from ``optimize`` (the default method, the same seed):

* the mixed plan: optimized with every agent's true model (quadratic, two forward cameras,
  linear lidar);
* the all-linear plan: optimized as if every sensor were the thesis' linear disc.

Both are then evaluated under the true models: J, J / T and whether the plan can be flown
(the fixed-wings' ``max_acceleration``). Same seed, same numbers (any machine load).

    PYTHONPATH=src python examples/mixed_team_comparison.py [--seed 0] [--pictures docs]

``--pictures DIR`` also writes DIR/mixed-team.png (the mixed plan) and
DIR/mixed-team-linear.png (the all-linear plan, drawn with the true footprints).
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time
from pathlib import Path

import persistmon as pm
from persistmon.optimize import optimize
from persistmon.scenario import model_table
from persistmon.sensing import LINEAR

SCENARIO = Path(__file__).resolve().parent / "mixed-team.toml"


def describe(model) -> str:
    table = model_table(model)
    name = table.pop("model")
    return name + (" (" + ", ".join(f"{k} = {v}" for k, v in table.items()) + ")"
                   if table else "")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--method", default="default")
    ap.add_argument("--iterations", type=int, default=None)
    ap.add_argument("--pictures", type=Path, default=None,
                    help="write mixed-team.png and mixed-team-linear.png into this folder")
    ap.add_argument("--scenario", type=Path, default=SCENARIO)
    args = ap.parse_args()

    true = pm.load_scenario(args.scenario)
    linear = dataclasses.replace(true, agents=tuple(dataclasses.replace(a, sensing=LINEAR)
                                                    for a in true.agents))
    print(f"{true.name}: {len(true.agents)} agents, {len(true.targets)} targets, "
          f"T = {true.mission.horizon:g}, method {args.method}, seed {args.seed} "
          f"(load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores at the start)")
    for n, a in enumerate(true.agents):
        acc = "" if a.max_acceleration is None else f", max_acceleration {a.max_acceleration:g}"
        print(f"  agent{n}: {describe(a.sensing)}, r = {a.sensing_radius:g}, "
              f"speed {a.speed:g}{acc}")

    runs = {}
    for label, scn in (("mixed", true), ("all-linear", linear)):
        t0 = time.perf_counter()
        runs[label] = optimize(scn, args.method, iterations=args.iterations, seed=args.seed)
        runs[label].extra["wall_seconds"] = time.perf_counter() - t0

    T = true.mission.horizon
    print()
    print("| plan | optimized as | J under the true models | J / T | J as planned | feasible "
          "| optimize wall time |")
    print("|---|---|---|---|---|---|---|")
    for label, res in runs.items():
        J_true = pm.cost(true, res.parameters)
        how = "each agent its own model" if label == "mixed" else "every sensor linear"
        print(f"| {label} | {how} | {J_true:.4g} | {J_true / T:.4g} | {res.cost:.4g} | "
              f"{'yes' if res.feasible else 'no'} | {res.extra['wall_seconds']:.1f} s |")
    J_mixed = pm.cost(true, runs["mixed"].parameters)
    J_lin = pm.cost(true, runs["all-linear"].parameters)
    print(f"\nplanning with the true models: J {J_lin:.4g} -> {J_mixed:.4g} "
          f"({100.0 * (J_mixed - J_lin) / J_lin:+.1f}%)")

    if args.pictures is not None:
        from persistmon.plotting import plot_trajectories

        # the plans and their footprints, with the start curves (no iteration snapshots)
        lin = runs["all-linear"]
        seen = dataclasses.replace(lin, scenario=true, cost=J_lin, snapshots=[],
                                   method=f"{lin.method}, planned as all-linear",
                                   initial_cost=pm.cost(true, lin.initial_parameters))
        mixed = dataclasses.replace(runs["mixed"], snapshots=[],
                                    method=f"{runs['mixed'].method}, planned with the true "
                                           "models")
        for res, name in ((mixed, "mixed-team.png"), (seen, "mixed-team-linear.png")):
            print("wrote", plot_trajectories(res, args.pictures / name))


if __name__ == "__main__":
    main()
