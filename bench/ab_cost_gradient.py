"""Side-by-side timing of two source trees: J and J+grad of a scenario, alternating.

Each round runs one fresh subprocess per tree (PYTHONPATH=<tree>/src), in turn A, B, B, A,
... so that a load that comes and goes (other processes on the machine) falls on both; each
subprocess warms up, then reports the best and the median of ``--calls`` calls of
``P.cost(z)`` and ``P.cost_and_gradient(z)`` at ``z = P.initial(0)``, and the two J to check
they agree. Reports the median over rounds of each tree's per-process figures and B / A.

    python bench/ab_cost_gradient.py /path/to/before /path/to/after --rounds 8
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

CHILD = r"""
import json, sys, time
import numpy as np
import persistmon
scn = persistmon.load_scenario(sys.argv[1])
P = persistmon.Problem(scn)
z = P.initial(0)
calls = int(sys.argv[2])
for _ in range(3):
    P.cost_and_gradient(z)
    P.cost(z)
out = {}
for name, f in (("J", lambda: P.cost(z)), ("grad", lambda: P.cost_and_gradient(z))):
    t = []
    for _ in range(calls):
        t0 = time.perf_counter()
        f()
        t.append(time.perf_counter() - t0)
    out[name] = (min(t), float(np.median(t)))
J, g = P.cost_and_gradient(z)
out["value"] = (float(J), float(np.linalg.norm(g)))
print(json.dumps(out))
"""


def run(tree: Path, scenario: Path, calls: int) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree / "src"))
    res = subprocess.run([sys.executable, "-c", CHILD, str(scenario), str(calls)], env=env,
                         capture_output=True, text=True, check=True)
    return json.loads(res.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    root = Path(__file__).resolve().parent.parent
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("before", type=Path)
    ap.add_argument("after", type=Path)
    ap.add_argument("--scenario", type=Path,
                    default=root / "examples" / "thesis-multi-agent.toml")
    ap.add_argument("--rounds", type=int, default=8)
    ap.add_argument("--calls", type=int, default=40)
    args = ap.parse_args(argv)
    trees = {"A": args.before.resolve(), "B": args.after.resolve()}
    for t in trees.values():  # compile (or load) the kernels first
        run(t, args.scenario, 1)
    rows: dict[str, list[dict]] = {"A": [], "B": []}
    for i in range(args.rounds):
        for key in (("A", "B") if i % 2 == 0 else ("B", "A")):
            rows[key].append(run(trees[key], args.scenario, args.calls))
            r = rows[key][-1]
            print(f"round {i} {key}: J {1e3 * r['J'][0]:.3f} / {1e3 * r['J'][1]:.3f} ms, "
                  f"J+grad {1e3 * r['grad'][0]:.3f} / {1e3 * r['grad'][1]:.3f} ms "
                  f"(best / median); load {os.getloadavg()[0]:.2f}", flush=True)
    va, vb = rows["A"][0]["value"], rows["B"][0]["value"]
    print(f"\nJ: A {va[0]:.15g}, B {vb[0]:.15g} (rel diff {abs(va[0] - vb[0]) / abs(va[0]):.1e});"
          f" |grad|: A {va[1]:.15g}, B {vb[1]:.15g}")
    print(f"\nA = {trees['A']}\nB = {trees['B']}\nscenario {args.scenario.name}, "
          f"{args.rounds} rounds x {args.calls} calls per process\n")
    print("| | A [ms] | B [ms] | B / A |")
    print("|---|---:|---:|---:|")
    for name, label in (("J", "J"), ("grad", "J+grad")):
        for j, stat in enumerate(("best", "median")):
            a = statistics.median(r[name][j] for r in rows["A"])
            b = statistics.median(r[name][j] for r in rows["B"])
            print(f"| {label}, {stat} of a process (median over rounds) | {1e3 * a:.3f} "
                  f"| {1e3 * b:.3f} | {b / a:.3f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
