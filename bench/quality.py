"""Benchmark: how good are the optimized trajectories, against the thesis' rules and a tour?

For the three thesis examples and four seeded random scenarios (20 to 40 targets, 2-3 agents),
prints markdown tables of

1. **Quality**: J of the thesis' gradient rule (gd-normalized, 100 iterations, from
   ``initial_parameters(seed 0)``; and the best of the five thesis rules), of plain L-BFGS-B
   from a random start (seed 0, and the median over seeds 0-2), of the default method
   (seed 0), and of the TSP-tour patrol at the same speed (agents evenly spaced on one
   shortest tour; and the partitioned variant, each agent looping its own group's tour),
   with wall times. The issue's requirement: *default <= TSP patrol whenever the family can
   express such a tour* (a spline with at least ceil(M/N) control points, or Fourier of
   order 6 or more) -- the "expr." column says which rows bind.
2. **Which start won** in the default method: the J each kind of start reached (tour starts
   after descent, the fitted tour before descent, random starts with the continuation).
3. **Remedy**: plain L-BFGS-B against L-BFGS-B with the sensing-radius continuation from the
   same random starts (median over seeds), with the iterations before L-BFGS-B stops.
4. **`persistmon optimize`** with no arguments (the packaged thesis-multi-agent scenario, every
   core): wall time of the subprocess, against the 60 s requirement.

The single-start runs (thesis rules, L-BFGS-B, continuation) run side by side, one per core
(``--workers``); their times are single-core times. The default method and the command are
then timed alone, on ``--workers`` cores.

    python bench/quality.py            # full run (about 8-9 minutes on 2 cores)
    python bench/quality.py --quick    # smoke test (about a minute): 2 scenarios, short runs
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

import persistmon
from persistmon.baselines import tsp_patrol_cost, tsp_patrol_positions
from persistmon.optimize import method_names, optimize
from persistmon.optimize.continuation import DEFAULT_STAGES
from persistmon.problem import Problem
from persistmon.scenario import Scenario, load_scenario, parse_scenario

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
T0 = time.perf_counter()

THESIS_RULES = ("gd-fixed", "gd-decay", "gd-normalized", "gd-per-target", "point-to-point")
MAIN_RULE = "gd-normalized"


def log(message: str) -> None:
    print(f"[{time.perf_counter() - T0:7.1f} s] {message}", file=sys.stderr, flush=True)


# --------------------------------------------------------------------------------------
# scenarios
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RandomSpec:
    """A seeded random mission: ``targets`` uniform in the square less a 1-unit margin,
    growth rates uniform in [0.05, 0.2], B = 3, Q(0) = 1, every agent at speed 1."""

    name: str
    seed: int
    targets: int
    agents: int
    size: float
    trajectory: str
    options: dict[str, Any] = field(default_factory=dict)
    horizon: float = 200.0
    time_step: float = 0.02
    radius: float = 1.0

    def scenario(self) -> Scenario:
        rng = np.random.default_rng(self.seed)
        xy = rng.uniform(1.0, self.size - 1.0, size=(self.targets, 2))
        growth = rng.uniform(0.05, 0.2, size=self.targets)
        data = {
            "name": self.name,
            "mission": {"width": self.size, "height": self.size, "horizon": self.horizon,
                        "time_step": self.time_step},
            "uncertainty": {"growth_rate": 0.1, "reduction_rate": 3.0, "initial": 1.0},
            "targets": [{"x": float(x), "y": float(y), "growth_rate": float(a)}
                        for (x, y), a in zip(xy, growth, strict=True)],
            "agents": [{"sensing_radius": self.radius, "speed": 1.0,
                        "trajectory": self.trajectory, **self.options}
                       for _ in range(self.agents)],
        }
        return parse_scenario(data, source=f"<{self.name}>")


RANDOM_FULL = (
    # expressible: spline with ceil(M/N) = 10 control points
    RandomSpec("rand-30t3a-spline10", 1, 30, 3, 20.0, "spline", {"control_points": 10}),
    # expressible: Fourier order 6
    RandomSpec("rand-20t2a-fourier6", 2, 20, 2, 15.0, "fourier", {"order": 6}),
    # expressible: spline with ceil(40/2) = 20 control points, larger sensing radius
    RandomSpec("rand-40t2a-spline20", 4, 40, 2, 20.0, "spline", {"control_points": 20},
               radius=1.5),
    # not expressible: the thesis' Fourier order 2
    RandomSpec("rand-24t2a-fourier2", 3, 24, 2, 15.0, "fourier", {"order": 2}),
)
RANDOM_QUICK = (
    RandomSpec("rand-20t2a-spline10", 1, 20, 2, 15.0, "spline", {"control_points": 10},
               horizon=100.0, time_step=0.05),
)
EXAMPLES_FULL = ("thesis-single-agent", "thesis-multi-agent", "thesis-obstacle")
#: where else an example may live (the thesis' section numbers)
EXAMPLE_ALIASES = {"thesis-single-agent": "thesis/5.1-single-agent",
                   "thesis-multi-agent": "thesis/5.3-multi-agent",
                   "thesis-obstacle": "thesis/5.5-obstacle"}


def example_path(name: str) -> Path:
    for rel in (name, f"thesis/{name}", EXAMPLE_ALIASES.get(name, name)):
        path = EXAMPLES / f"{rel}.toml"
        if path.is_file():
            return path
    raise FileNotFoundError(f"no example {name!r} under {EXAMPLES}")
EXAMPLES_QUICK = ("thesis-multi-agent",)


def family_label(scn: Scenario) -> str:
    kinds = []
    for agent in scn.agents:
        opts = dict(agent.options)
        if agent.trajectory == "spline":
            kinds.append(f"spline K={opts.get('control_points', 8)}")
        elif agent.trajectory == "fourier":
            kinds.append(f"Fourier {opts.get('order', 1)}")
        else:
            kinds.append(agent.trajectory)
    return kinds[0] if len(set(kinds)) == 1 else ", ".join(kinds)


def expressible(scn: Scenario) -> bool:
    """The issue's rule: every agent's family can express a tour through its share of the
    targets -- a spline with at least ceil(M/N) control points, or Fourier of order >= 6."""
    need = math.ceil(len(scn.targets) / len(scn.agents))
    for agent in scn.agents:
        opts = dict(agent.options)
        if agent.trajectory == "spline" and int(opts.get("control_points", 8)) >= need:
            continue
        if agent.trajectory == "fourier" and int(opts.get("order", 1)) >= 6:
            continue
        return False
    return True


def fixed_start(scn: Scenario) -> bool:
    """The scenario gives every agent's initial parameters: every seed gives the same start."""
    return all(agent.initial for agent in scn.agents)


def obstacle_clearance(scn: Scenario, positions: np.ndarray) -> float | None:
    """Smallest distance from any position to any obstacle's disc (< 0: inside one)."""
    if not scn.obstacles:
        return None
    pts = np.asarray(positions, dtype=float).reshape(-1, 2)
    return float(min(np.min(np.hypot(*(pts - [o.x, o.y]).T)) - o.radius
                     for o in scn.obstacles))


# --------------------------------------------------------------------------------------
# runs
# --------------------------------------------------------------------------------------
def run_single(scn: Scenario, method: str, iterations: int, seed: int,
               options: dict[str, Any] | None = None) -> dict[str, Any]:
    """One single-start run (in a worker process): J, time, iterations, stop message."""
    t = time.perf_counter()
    res = optimize(scn, method, iterations=iterations, seed=seed, workers=1, options=options)
    st = res.starts[0]
    return {"J": res.cost, "J0": res.initial_cost, "seconds": time.perf_counter() - t,
            "iterations": st["iterations"], "message": st["message"],
            "evaluations": res.evaluations, "feasible": res.feasible}


def run_default(scn: Scenario, workers: int, iterations: int | None,
                starts: int | None) -> dict[str, Any]:
    t = time.perf_counter()
    res = optimize(scn, "default", seed=0, workers=workers, iterations=iterations,
                   starts=starts)
    seconds = time.perf_counter() - t
    return {"J": res.cost, "seconds": seconds, "starts": res.starts,
            "chosen": res.extra.get("chosen_start"), "feasible": res.feasible,
            "evaluations": res.evaluations,
            "clearance": obstacle_clearance(scn, res.positions)}


def tour_start_costs(problem: Problem) -> dict[str, float]:
    """J of the fitted tour starts themselves, before any descent."""
    from persistmon.starts import tour_starts

    out = {}
    for label, z in tour_starts(problem, seed=0):
        try:
            out[label] = problem.cost(z)
        except Exception:  # noqa: BLE001 - a degenerate fit: report it as missing
            out[label] = float("nan")
    return out


@dataclass
class Case:
    key: str
    scn: Scenario
    expr: bool
    fixed: bool
    jobs: dict[tuple[str, int], Any] = field(default_factory=dict)
    tsp: float = float("nan")
    tsp_part: float = float("nan")
    tsp_seconds: float = float("nan")
    tsp_clearance: float | None = None
    fitted: dict[str, float] = field(default_factory=dict)
    default: dict[str, Any] | None = None


def median(xs):
    xs = [x for x in xs if np.isfinite(x)]
    return statistics.median(xs) if xs else float("nan")


# --------------------------------------------------------------------------------------
# tables
# --------------------------------------------------------------------------------------
def fmt(x: float | None, digits: int = 1) -> str:
    if x is None or not np.isfinite(x):
        return "-"
    return f"{x:,.{digits}f}"


def fmt_run(run: dict[str, Any]) -> str:
    """J of a run, marked when its trajectories are infeasible (outside the mission, in an
    obstacle, agents too close)."""
    return fmt(run["J"]) + ("" if run.get("feasible", True) else " (infeasible)")


def table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |",
             "|" + "|".join("---" if i == 0 else "--:" for i in range(len(header))) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def main_table(cases: list[Case], seeds: list[int]) -> str:
    header = ["scenario", "M", "N", "family", "expr.", f"J {MAIN_RULE}", "J best rule",
              "J L-BFGS-B s0", f"J L-BFGS-B med{len(seeds)}", "J default", "J TSP",
              "J TSP part.", "default/TSP", f"t {MAIN_RULE}", "t L-BFGS-B", "t default",
              "default <= TSP"]
    rows = []
    for c in cases:
        rule = c.jobs[(MAIN_RULE, 0)]
        rules = {m: c.jobs[(m, 0)] for m in (*THESIS_RULES, "gd-obstacle") if (m, 0) in c.jobs}
        # the best *feasible* rule (an infeasible J is no achievement), if any is feasible
        best_m = min(rules, key=lambda m: (not rules[m]["feasible"], rules[m]["J"]))
        lb = [c.jobs[("lbfgsb", s)]["J"] for s in seeds if ("lbfgsb", s) in c.jobs]
        d = c.default
        ratio = d["J"] / c.tsp
        ok = d["J"] <= c.tsp * (1 + 1e-9) and d["feasible"]
        verdict = ("yes" if ok else "**NO**") if c.expr else ("yes" if ok else "no") + " (n/b)"
        note = ""
        if c.scn.obstacles:
            note = " (obstacle ignored)" if (d["clearance"] or 0.0) < 0 else ""
        rows.append([
            c.key + note, str(len(c.scn.targets)), str(len(c.scn.agents)),
            family_label(c.scn), "yes" if c.expr else "no", fmt_run(rule),
            f"{fmt_run(rules[best_m])} ({best_m})", fmt_run(c.jobs[("lbfgsb", 0)]),
            fmt(median(lb)) + (" (fixed start)" if c.fixed else ""), fmt_run(d),
            fmt(c.tsp), fmt(c.tsp_part), f"{ratio:.3f}", f"{rule['seconds']:.1f} s",
            f"{c.jobs[('lbfgsb', 0)]['seconds']:.1f} s", f"{d['seconds']:.1f} s", verdict,
        ])
    return table(header, rows)


def starts_table(cases: list[Case]) -> str:
    header = ["scenario", "won", "J default", "J partitioned (fit -> descent)",
              "J shared (fit -> descent)", "J best random", "J median random",
              "starts at iteration limit", "J TSP"]
    rows = []
    for c in cases:
        d = c.default
        st = d["starts"]
        by = {s["label"]: s for s in st}
        rnd = [s["cost"] for s in st if s["label"].startswith("random")]
        limit = sum("ITERATIONS REACHED LIMIT" in s["message"] for s in st)

        tours = [f"{fmt(c.fitted.get(label))} -> {fmt(by[label]['cost'])}" if label in by
                 else "-" for label in ("partitioned", "shared")]
        rows.append([c.key, st[d["chosen"]]["label"].split(" (")[0], fmt(d["J"]),
                     *tours, fmt(min(rnd)) if rnd else "-",
                     fmt(median(rnd)) if rnd else "-", f"{limit}/{len(st)}", fmt(c.tsp)])
    return table(header, rows)


def remedy_table(cases: list[Case], seeds: list[int]) -> str:
    header = ["scenario", "family", f"J L-BFGS-B (med{len(seeds)})", "iterations (each seed)",
              "stop", f"J continuation (med{len(seeds)})", "continuation / L-BFGS-B",
              "J TSP (tour)", "L-BFGS-B / TSP", "continuation / TSP"]
    rows = []
    for c in cases:
        if ("continuation", seeds[0]) not in c.jobs:
            continue
        lb = [c.jobs[("lbfgsb", s)] for s in seeds]
        co = [c.jobs[("continuation", s)] for s in seeds]
        jl, jc = median([r["J"] for r in lb]), median([r["J"] for r in co])
        stops = sorted({("limit" if "LIMIT" in r["message"] else
                         "converged" if "CONVERGENCE" in r["message"] else
                         r["message"][:30]) for r in lb})
        rows.append([c.key, family_label(c.scn), fmt(jl),
                     ", ".join(str(r["iterations"]) for r in lb), "/".join(stops), fmt(jc),
                     f"{jc / jl:.3f}", fmt(c.tsp), f"{jl / c.tsp:.2f}", f"{jc / c.tsp:.2f}"])
    return table(header, rows)


# --------------------------------------------------------------------------------------
# the command
# --------------------------------------------------------------------------------------
def time_cli(extra: list[str]) -> tuple[float, float, int, str]:
    """Wall time, CPU time (user + sys of the command and its worker processes), exit status
    and output of ``persistmon optimize --quiet --out <tmpdir> [extra]``."""
    # the same interpreter and package as this benchmark (the console script is the same
    # entry point: persistmon.cli:main)
    cmd = [sys.executable, "-m", "persistmon"]
    with tempfile.TemporaryDirectory() as tmp:
        cmd = cmd + ["optimize", "--quiet", "--out", tmp, *extra]
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        seconds = time.perf_counter() - t
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    out = (proc.stdout + proc.stderr).strip()
    return seconds, cpu, proc.returncode, out


# --------------------------------------------------------------------------------------
def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true",
                        help="smoke test: 2 scenarios, short runs, the command with 5 iterations")
    parser.add_argument("--workers", type=int, default=os.cpu_count() or 1,
                        help="processes (default: every core)")
    parser.add_argument("--no-cli", action="store_true", help="skip timing the command")
    args = parser.parse_args()
    quick = args.quick
    workers = max(1, args.workers)
    seeds = [0] if quick else [0, 1, 2]
    rule_its, lb_its = (20, 40) if quick else (100, 150)
    default_its, default_starts = (40, 4) if quick else (None, None)

    print(f"# persistmon {persistmon.__version__} quality benchmark"
          f"{' (--quick)' if quick else ''}\n")
    print(f"python {platform.python_version()}, numpy {np.__version__}, {os.cpu_count()} "
          f"cores, --workers {workers}, load average at start "
          f"{', '.join(f'{x:.2f}' for x in os.getloadavg())}\n")

    cases: list[Case] = []
    for name in (EXAMPLES_QUICK if quick else EXAMPLES_FULL):
        scn = load_scenario(example_path(name))
        cases.append(Case(name, scn, expressible(scn), fixed_start(scn)))
    for spec in (RANDOM_QUICK if quick else RANDOM_FULL):
        scn = spec.scenario()
        cases.append(Case(spec.name, scn, expressible(scn), False))

    # baselines and fitted tour starts, in this process
    for c in cases:
        P = Problem(c.scn)
        t = time.perf_counter()
        c.tsp = tsp_patrol_cost(P)
        c.tsp_seconds = time.perf_counter() - t
        c.tsp_part = tsp_patrol_cost(P, partitioned=True)
        c.tsp_clearance = obstacle_clearance(c.scn, tsp_patrol_positions(P))
        c.fitted = tour_start_costs(P)
        P.cost_and_gradient(P.initial(0))  # compile the kernels here, before the workers fork
        log(f"{c.key}: TSP patrol J {c.tsp:.1f} (partitioned {c.tsp_part:.1f}), "
            f"fitted tour starts {', '.join(f'{k} {v:.1f}' for k, v in c.fitted.items())}")

    # single-start runs, one per core
    plan = []
    for c in cases:
        rules = (MAIN_RULE,) if quick else THESIS_RULES
        if c.scn.obstacles and "gd-obstacle" in method_names() and not quick:
            rules = (*rules, "gd-obstacle")  # the thesis' own rule with an obstacle (5.5)
        for m in rules:
            plan.append((c, (m, 0), (c.scn, m, rule_its, 0, None)))
        run_seeds = [0] if c.fixed else seeds
        for s in run_seeds:
            plan.append((c, ("lbfgsb", s), (c.scn, "lbfgsb", lb_its, s, None)))
        if not c.fixed:  # the remedy: same random starts, with the radius continuation
            for s in seeds:  # explicit stages: they apply whatever the start's label
                plan.append((c, ("continuation", s),
                             (c.scn, "continuation", lb_its, s, {"stages": DEFAULT_STAGES})))
    log(f"{len(plan)} single-start runs on {workers} processes")
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = [(c, key, pool.submit(run_single, *job)) for c, key, job in plan]
        for c, key, fut in futures:
            c.jobs[key] = res = fut.result()
            log(f"{c.key}: {key[0]} seed {key[1]}: J {res['J']:.1f} in {res['seconds']:.1f} s, "
                f"{res['iterations']} iterations ({res['message'][:40]})")
    for c in cases:
        if c.fixed:  # every seed starts from the scenario's own initial values
            for s in seeds:
                c.jobs[("lbfgsb", s)] = c.jobs[("lbfgsb", 0)]

    # the default method, timed alone
    for c in cases:
        c.default = run_default(c.scn, workers, default_its, default_starts)
        log(f"{c.key}: default J {c.default['J']:.1f} in {c.default['seconds']:.1f} s "
            f"(TSP {c.tsp:.1f}; won: {c.default['starts'][c.default['chosen']]['label']})")

    print("## 1. Quality\n")
    print(f"J = integral of the total uncertainty over the horizon (lower is better). Thesis "
          f"rules: {rule_its} iterations from `initial_parameters(seed 0)`; L-BFGS-B: "
          f"{lb_its} iterations from one random start (seed 0, and the median of seeds "
          f"{', '.join(map(str, seeds))}); default: seed 0, {workers} workers"
          f"{f', {default_its} iterations, {default_starts} starts' if quick else ''}. "
          f"TSP: agents evenly spaced on one shortest tour through all targets, at their "
          f"speed; TSP part.: each agent loops its own group's tour. expr.: the family can "
          f"express the tour (spline K >= ceil(M/N) or Fourier order >= 6), where "
          f"default <= TSP is required; n/b = not binding. Best rule: the lowest J of the "
          f"thesis' rules whose result is feasible. Times of single-start runs are "
          f"single-core.\n")
    print(main_table(cases, seeds))
    print()
    for c in cases:
        if c.scn.obstacles:
            d = c.default
            print(f"* {c.key}: obstacle clearance of the default's trajectory "
                  f"{fmt(d['clearance'], 3)} (< 0: it enters the obstacle), of the TSP patrol "
                  f"{fmt(c.tsp_clearance, 3)}; default reports feasible={d['feasible']}.")
    print()
    print("## 2. Which start won (default method)\n")
    print("Tour starts: the family fitted to the partitioned tours (one group per agent) or "
          "to the shared tour, J of the fit -> J after L-BFGS-B. Random starts: L-BFGS-B with "
          "the radius continuation.\n")
    print(starts_table(cases))
    print()
    print("## 3. Remedy for L-BFGS-B from random starts\n")
    print(f"Same random starts (`initial_parameters(seed)`, seeds {', '.join(map(str, seeds))}),"
          f" {lb_its} iterations: plain L-BFGS-B, and L-BFGS-B with the sensing-radius "
          f"continuation (radius x3, x1.7, x1 for 25%/25%/50% of the iterations).\n")
    print(remedy_table(cases, seeds))
    print()

    if not args.no_cli:
        print("## 4. `persistmon optimize` with no arguments\n")
        extra = ["--iterations", "5", "--starts", "2"] if quick else []
        seconds, cpu, rc, out = time_cli(extra)
        cmd = "persistmon optimize --quiet --out <tmpdir> " + " ".join(extra)
        verdict = "yes" if seconds < 60 and rc == 0 else "**NO**"
        load = os.getloadavg()[0]
        print(table(["command", "exit", "wall", "CPU (user+sys)", "< 60 s"],
                    [[f"`{cmd.strip()}`", str(rc), f"{seconds:.1f} s", f"{cpu:.1f} s",
                      verdict]]))
        print()
        if load > (os.cpu_count() or 1) + 0.5:
            print(f"The machine was busy (load average {load:.2f} on {os.cpu_count()} cores): "
                  f"the wall time is inflated; on idle cores it is at least CPU / cores = "
                  f"{cpu / (os.cpu_count() or 1):.1f} s (the command uses every core).\n")
        print("```\n" + "\n".join(line for line in out.splitlines()
                                  if not line.startswith("wrote")) + "\n```")
        log(f"command: {seconds:.1f} s, exit {rc}")
        print()
    print(f"load average at end {', '.join(f'{x:.2f}' for x in os.getloadavg())}; total "
          f"{time.perf_counter() - T0:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
