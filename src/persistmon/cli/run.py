"""The commands that run the cost on a scenario: ``evaluate``, ``optimize``, ``baseline`` and
``compare``, each declared next to its handler."""

from __future__ import annotations

import argparse
import os

import numpy as np

from ..errors import DegenerateTrajectoryError
from ..scenario import load_scenario
from .common import (
    UsageError,
    feasibility_line,
    fixed,
    infeasible_status,
    plural,
    positive_int,
    read_scenario,
    seed_arg,
)
from .folders import run_folder


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from ..api import cost_and_gradient, initial_parameters, positions
    from ..costs import feasibility
    from ..problem import Problem
    from ..results import ResultFileError, dumps, result_parameters

    if args.params is not None:
        # the result's own scenario (beside it, else its recorded path) unless one is given
        scn = load_scenario(args.scenario) if args.scenario else None
        try:
            x, result = result_parameters(args.params, scn,
                                          ignore_scenario_mismatch=args.ignore_scenario_mismatch)
        except ResultFileError as exc:
            raise UsageError(str(exc)) from None
        scn = result.scenario
        origin = args.params
    else:
        scn = read_scenario(args.scenario)
        x = initial_parameters(scn, seed=args.seed)
        origin = f"initial parameters, seed {args.seed}"
    try:
        J, g = cost_and_gradient(scn, x)
    except DegenerateTrajectoryError as exc:
        if args.params is None:
            raise
        raise UsageError(f"{args.params}: parameters: {exc}") from None
    feas = feasibility(Problem(scn), positions(scn, x))
    T = scn.mission.horizon
    summary = {
        "scenario": scn.name,
        "path": str(scn.source) if scn.source else None,
        "parameters": origin,
        "cost": J,
        "mean_uncertainty": J / T,
        "gradient_norm": float(np.linalg.norm(g)),
        "feasible": feas["feasible"],
        "feasibility": feas,
    }
    if args.json:
        print(dumps(summary, indent=2))
    else:
        m = scn.mission
        print(f"scenario    {scn.name}  ({summary['path']})")
        moving = sum(t.motion is not None for t in scn.targets)
        print(f"mission     {m.width:g} x {m.height:g}, {plural(len(scn.targets), 'target')}"
              f"{f' ({moving} moving)' if moving else ''}, "
              f"{plural(len(scn.agents), 'agent')}, T = {T:g} s, dt = {m.time_step:g} s")
        print(f"parameters  {origin}")
        print(f"J           {fixed(J)}")
        print(f"J/T         {fixed(J / T)}")
        print(f"|grad J|    {summary['gradient_norm']:.6g}")
        print(f"feasible    {feasibility_line(feas)}")
    return 0


def add_evaluate(sub) -> None:
    """Declare the ``evaluate`` command on the subparsers ``sub``."""
    ev = sub.add_parser(
        "evaluate", help="cost J, J/T and the gradient norm of a scenario's trajectories",
        description="Evaluate the cost J (the integral of the total uncertainty over the "
                    "horizon), J/T and the norm of its exact gradient, for the scenario's "
                    "initial parameters or for the parameters stored in a result file.",
    )
    ev.add_argument("scenario", nargs="?", metavar="SCENARIO",
                    help="scenario TOML file (default: with --params the result's own, else "
                         "the embedded thesis-multi-agent example)")
    ev.add_argument("--params", metavar="RESULT.json",
                    help="evaluate the parameters stored in this result.json instead (on "
                         "the scenario beside it unless SCENARIO is given)")
    ev.add_argument("--seed", type=seed_arg, default=0,
                    help="seed of the initial parameters when --params is not given (default 0)")
    ev.add_argument("--ignore-scenario-mismatch", action="store_true",
                    help="evaluate --params even when the result was made for another "
                         "scenario than SCENARIO (same parameter names)")
    ev.add_argument("--json", action="store_true", help="print the numbers as JSON")
    ev.set_defaults(func=_cmd_evaluate)


def _cmd_optimize(args: argparse.Namespace) -> int:
    from ..optimize import optimize, preset

    scn = read_scenario(args.scenario)
    out = run_folder(args, scn)
    n_starts = preset(args.method).starts
    starts = args.starts if args.starts is not None else n_starts
    workers = min(args.workers, starts)
    from ..progress import StartsProgress

    runs = starts + 1 if args.method == "stochastic-comparison" else starts  # + the incumbent
    status = None if args.quiet else StartsProgress(runs)
    finished = False
    try:
        result = optimize(scn, args.method, iterations=args.iterations, starts=args.starts,
                          seed=args.seed, workers=workers, callback=status, cost=args.cost)
        finished = True
    finally:
        if status is not None:
            status.close(finished)
    result_path = result.write_json(out / "result.json")
    written = [result_path]
    from ..plotting import write_run_plots

    written += list(write_run_plots(result, out).values())
    T = scn.mission.horizon
    print(f"scenario    {scn.name}  ({scn.source})")
    hidden = (sum(not t.known for t in scn.targets) + sum(not o.known for o in scn.obstacles)
              + sum(t.believed_growth_rate is not None for t in scn.targets))
    if hidden:
        print(f"note        planned with full knowledge ({hidden} hidden or mis-believed "
              "target(s)/obstacle(s) taken as they are); `persistmon simulate` plans on the "
              "belief")
    print(f"method      {result.method}  ({len(result.starts)} start(s), seed {result.seed}, "
          f"{workers} worker(s))")
    skipped = [s["label"] for s in result.starts if s.get("skipped")]
    if skipped:
        print(f"skipped     {len(skipped)} degenerate start(s): {', '.join(skipped)} (see "
              "starts in result.json)")
    print(f"J           {result.cost:.6f}   (J/T {result.cost / T:.6f}; initial J "
          f"{result.initial_cost:.6f})")
    try:
        from ..baselines import tsp_patrol_cost
        from ..problem import Problem

        tsp = tsp_patrol_cost(Problem(scn))
        change = 100 * (result.cost / tsp - 1)
        print(f"TSP patrol  {tsp:.6f}   (agents evenly spaced on one shortest tour; optimized "
              f"is {abs(change):.1f}% {'lower' if change < 0 else 'higher'})")
    except ImportError:  # pragma: no cover - baseline needs ortools
        pass
    feas = result.feasibility
    print(f"feasible    {feasibility_line(feas)}")
    print(f"time        {result.seconds:.1f} s, {result.evaluations} evaluations")
    print(f"wrote       {', '.join(str(p) for p in written)}")
    return infeasible_status(result, "no feasible trajectory was found", result_path)


def add_optimize(sub) -> None:
    """Declare the ``optimize`` command on the subparsers ``sub``."""
    from ..optimize import COSTS, describe, method_names

    names = method_names()
    op = sub.add_parser(
        "optimize", help="optimize the trajectories; write result.json and plots",
        description="Optimize the agents' periodic trajectories for the scenario and write "
                    "result.json, trajectories.png, cost.png and uncertainty.png into the "
                    "output folder. Methods:\n" + "\n".join(f"  {n:22s} {describe(n)}"
                                                          for n in names),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    op.add_argument("scenario", nargs="?", metavar="SCENARIO",
                    help="scenario TOML file (default: the embedded thesis-multi-agent example)")
    op.add_argument("--out", metavar="DIR", help="output folder (default runs/<scenario name>)")
    op.add_argument("--method", default="default", choices=names, metavar="NAME",
                    help="optimizer (default: default; see the list above)")
    op.add_argument("--cost", default="uncertainty", choices=COSTS, metavar="COST",
                    help="what to minimize (default uncertainty): " + "; ".join(
                        f"{n}: {c.description}" for n, c in COSTS.items()))
    op.add_argument("--iterations", type=positive_int(0), metavar="N",
                    help="iterations per local search (default depends on the method)")
    op.add_argument("--starts", type=positive_int(1), metavar="K",
                    help="number of starting points (default: 8 for default, else 1)")
    op.add_argument("--seed", type=seed_arg, default=0, help="random seed (default 0)")
    op.add_argument("--workers", type=positive_int(1), default=os.cpu_count() or 1,
                    metavar="W",
                    help="worker processes for the starts (default: the number of cores); "
                         "the result does not depend on it")
    op.add_argument("--quiet", action="store_true", help="print only the summary")
    op.set_defaults(func=_cmd_optimize)


def _cmd_baseline(args: argparse.Namespace) -> int:
    scn = read_scenario(args.scenario)
    out = run_folder(args, scn, f"-{args.kind}")
    from ..compare import baseline
    from ..plotting import plot_trajectories, plot_uncertainty

    result = baseline(scn, args.kind, seed=args.seed)
    written = [result.write_json(out / "result.json"),
               plot_trajectories(result, out / "trajectories.png"),
               plot_uncertainty(result, out / "uncertainty.png")]
    T = scn.mission.horizon
    print(f"scenario    {scn.name}  ({scn.source})")
    print(f"baseline    {args.kind}")
    print(f"J           {result.cost:.6f}   (J/T {result.cost / T:.6f})")
    print(f"feasible    {feasibility_line(result.feasibility)}")
    print(f"wrote       {', '.join(str(p) for p in written)}")
    return infeasible_status(result, f"the {args.kind} patrol is not feasible", written[0])


def add_baseline(sub) -> None:
    """Declare the ``baseline`` command on the subparsers ``sub``."""
    from ..compare import BASELINE_KINDS

    bl = sub.add_parser(
        "baseline", help="a simple patrol (TSP tour, partitioned tours, lawnmower) as a result",
        description="Evaluate a baseline patrol under the same cost J and write result.json "
                    "(same schema as optimize), trajectories.png and uncertainty.png.",
    )
    bl.add_argument("scenario", nargs="?", metavar="SCENARIO",
                    help="scenario TOML file (default: the embedded thesis-multi-agent example)")
    bl.add_argument("--kind", default="tsp", choices=BASELINE_KINDS,
                    help="tsp: agents evenly spaced on one shortest tour; tsp-partitioned: one "
                         "tour per agent over its share of the targets; lawnmower: a "
                         "boustrophedon sweep (default tsp)")
    bl.add_argument("--out", metavar="DIR", help="output folder (default runs/<name>-<kind>)")
    bl.add_argument("--seed", type=seed_arg, default=0, help="seed of the target partition")
    bl.set_defaults(func=_cmd_baseline)


def _cmd_compare(args: argparse.Namespace) -> int:
    scn = read_scenario(args.scenario)
    out = run_folder(args, scn, "-compare")
    from ..compare import compare

    methods = [m.strip() for m in args.methods.split(",") if m.strip()] if args.methods else None

    from ..compare import default_methods
    from ..progress import StepsProgress

    progress = None if args.quiet else StepsProgress(len(methods or default_methods(scn)),
                                                     "compare")
    finished = False
    try:
        comp = compare(scn, methods, seed=args.seed, iterations=args.iterations,
                       workers=args.workers, progress=progress)
        finished = True
    except ValueError as exc:
        raise UsageError(f"--methods: {exc}") from None
    finally:
        if progress is not None:
            progress.close(finished)
    files = comp.write(out)
    print(comp.markdown())
    print(f"wrote       {', '.join(str(p) for p in files.values())}")
    return 0


def add_compare(sub) -> None:
    """Declare the ``compare`` command on the subparsers ``sub``."""
    cp = sub.add_parser(
        "compare", help="run the baselines and every method; write a comparison table",
        description="Run the baselines and the optimizers on one scenario and write "
                    "comparison.csv, comparison.md, convergence.png (cost against iteration) "
                    "and trajectories.png (each method's final trajectories).",
    )
    cp.add_argument("scenario", nargs="?", metavar="SCENARIO",
                    help="scenario TOML file (default: the embedded thesis-multi-agent example)")
    cp.add_argument("--out", metavar="DIR", help="output folder (default runs/<name>-compare)")
    cp.add_argument("--methods", metavar="A,B,...",
                    help="comma-separated methods and baselines (default: all)")
    cp.add_argument("--iterations", type=positive_int(0), metavar="N",
                    help="iterations per local search (default depends on the method)")
    cp.add_argument("--seed", type=seed_arg, default=0, help="random seed (default 0)")
    cp.add_argument("--workers", type=positive_int(1), default=os.cpu_count() or 1,
                    metavar="W", help="worker processes for multi-start methods")
    cp.add_argument("--quiet", action="store_true", help="print only the table")
    cp.set_defaults(func=_cmd_compare)

