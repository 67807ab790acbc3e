"""Time to a good plan: today's default and the pinned one before it, side by side (issue 16).

    python bench/time_to_plan.py                      # thesis-multi-agent, 5.1 seeds 0-4, S&R
    python bench/time_to_plan.py --cases multi 5.1    # some of them
    python bench/time_to_plan.py --large              # and the large mission (long: minutes)
    python bench/time_to_plan.py --repeats 3          # median of 3 runs of each

Every run is a fresh process (``python -m persistmon``-like: import, numba's on-disk cache,
then :func:`persistmon.optimize.optimize` with ``workers`` = the CPUs), alternating the two
methods (``default-v1`` first in odd repeats, ``default`` first in even ones) so that a change
in the machine's load hits both alike. ``wall`` is the whole process, ``opt`` the optimizing
(``Result.seconds``), ``CPU`` the CPU time of the process and its workers (steadier than the
wall time on a loaded machine); evaluations count coarse and fine ones alike (``coarse``
says how many of them were on the coarse grid). J/TSP is J over the TSP-tour patrol's J on
the scenario's own grid (agents evenly spaced on one tour; J/TSP-partitioned: one tour per
agent's group of targets, ``persistmon baseline --kind tsp-partitioned``). The load
average is printed at the start and the end.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

#: name -> (scenario file, seeds)
CASES = {
    "multi": (EXAMPLES / "thesis-multi-agent.toml", [0]),
    "5.1": (EXAMPLES / "thesis" / "5.1-single-agent.toml", [0, 1, 2, 3, 4]),
    "sar": (EXAMPLES / "search-and-rescue.toml", [0]),
}
METHODS = ("default-v1", "default")

CHILD = r"""
import json, sys, time
t0 = time.perf_counter()
import persistmon as pm
from persistmon.optimize import optimize
path, method, seed, workers = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
scn = pm.load_scenario(path)
r = optimize(scn, method, seed=seed, workers=workers)
out = {"J": r.cost, "opt": r.seconds, "evaluations": r.evaluations,
       "coarse": sum(int(s.get("coarse_evaluations", 0)) for s in r.starts),
       "chosen": r.starts[r.extra["chosen_start"]]["label"], "feasible": r.feasible,
       "in_process": time.perf_counter() - t0}
print("RESULT " + json.dumps(out))
"""

TSP = r"""
import json, sys
import persistmon as pm
from persistmon.baselines import tsp_patrol_cost
from persistmon.problem import Problem
P = Problem(pm.load_scenario(sys.argv[1]))
print("RESULT " + json.dumps([tsp_patrol_cost(P), tsp_patrol_cost(P, partitioned=True)]))
"""


def _cpu() -> float:
    """CPU seconds of the finished children (and their worker processes)."""
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def _child(code: str, *args: str) -> tuple[dict | float, float, float]:
    env = {**os.environ, "PYTHONPATH": str(ROOT / "src")}
    t, c = time.perf_counter(), _cpu()
    proc = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True,
                          env=env, check=False)
    wall, cpu = time.perf_counter() - t, _cpu() - c
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    if proc.returncode or not lines:
        raise SystemExit(f"child failed ({' '.join(args)}):\n{proc.stderr[-2000:]}")
    return json.loads(lines[-1].removeprefix("RESULT ")), wall, cpu


def _load() -> str:
    return " / ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", nargs="+", default=list(CASES), choices=list(CASES))
    parser.add_argument("--large", action="store_true",
                        help="also the large mission of bench/make_large_mission.py")
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--methods", nargs="+", default=list(METHODS))
    parser.add_argument("--json", type=Path, help="also write every run here")
    args = parser.parse_args()
    cases = {name: CASES[name] for name in args.cases}
    if args.large:
        large = ROOT / "bench" / "out" / "large-mission.toml"
        if not large.exists():
            subprocess.run([sys.executable, str(ROOT / "bench" / "make_large_mission.py"),
                            str(large)], check=True)
        cases["large"] = (large, [0])
    print(f"load average at start: {_load()} ({os.cpu_count()} CPUs, {args.workers} workers)")
    rows: list[dict] = []
    for name, (path, seeds) in cases.items():
        (tsp, tsp_part), _, _ = _child(TSP, str(path))
        for seed in seeds:
            runs: dict[str, list[dict]] = {m: [] for m in args.methods}
            for rep in range(args.repeats):
                order = args.methods if rep % 2 == 0 else args.methods[::-1]
                for method in order:
                    out, wall, cpu = _child(CHILD, str(path), method, str(seed),
                                            str(args.workers))
                    out["wall"], out["cpu"] = wall, cpu
                    runs[method].append(out)
                    print(f"  {name} seed {seed} {method}: wall {wall:.1f} s, J {out['J']:.1f}",
                          file=sys.stderr, flush=True)
            for method in args.methods:
                rs = runs[method]
                rows.append({"case": name, "seed": seed, "method": method, "tsp": tsp,
                             "tsp_part": tsp_part,
                             "wall": statistics.median(r["wall"] for r in rs),
                             "opt": statistics.median(r["opt"] for r in rs),
                             "cpu": statistics.median(r["cpu"] for r in rs),
                             "evaluations": rs[0]["evaluations"], "coarse": rs[0]["coarse"],
                             "J": rs[0]["J"], "chosen": rs[0]["chosen"],
                             "feasible": rs[0]["feasible"],
                             "same": len({r["J"] for r in rs}) == 1})
    print(f"load average at end: {_load()}")
    print()
    print("| case | seed | method | wall s | optimizing s | CPU s | evaluations (coarse) | J "
          "| J/TSP | J/TSP-partitioned | won |")
    print("|---|--:|---|--:|--:|--:|--:|--:|--:|--:|---|")
    for r in rows:
        print(f"| {r['case']} | {r['seed']} | {r['method']} | {r['wall']:.1f} | {r['opt']:.1f} "
              f"| {r['cpu']:.1f} "
              f"| {r['evaluations']} ({r['coarse']}) | {r['J']:.1f}"
              f"{'' if r['feasible'] else ' (infeasible)'} | {r['J'] / r['tsp']:.3f} "
              f"| {r['J'] / r['tsp_part']:.3f} "
              f"| {r['chosen']} |")
    multi = [r for r in rows if r["case"] == "5.1"]
    if multi:
        print()
        for method in args.methods:
            js = [r["J"] for r in multi if r["method"] == method]
            tsp = multi[0]["tsp"]
            print(f"5.1 {method}: median J {statistics.median(js):.1f}, worst {max(js):.1f}, "
                  f"TSP patrol {tsp:.1f}, seeds above TSP: {sum(j > tsp for j in js)}")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
