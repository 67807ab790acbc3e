"""The ``persistmon`` command line: a thin layer over the Python API.

Every user error (a bad scenario, option or file) prints one line ``persistmon: error: ...``
on stderr and exits with status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import math
import os
import re
import signal
import sys
import tempfile
import threading
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from . import __version__
from .errors import DegenerateTrajectoryError, ScenarioError
from .scenario import Scenario, default_scenario_path, load_scenario

EXIT_USAGE = 2
EXIT_INTERRUPTED = 130  # 128 + SIGINT, as a shell reports Ctrl-C
EXIT_TERMINATED = 143  # 128 + SIGTERM


class UsageError(Exception):
    """A wrong option or input file given on the command line."""


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread by :func:`_on_sigterm`. A ``BaseException`` like
    ``KeyboardInterrupt``, so no ``except Exception`` holds it up on its way to :func:`main`
    (and the optimizer ends its worker processes as it passes)."""


def _on_sigterm(signum, frame) -> None:
    raise _Terminated()


def safe_folder_name(name: str) -> str:
    """A folder name made from a scenario's ``name`` (``runs/<name>`` without ``--out``):
    letters, digits, ``.``, ``_`` and ``-`` are kept, every run of other characters (``/``
    among them) becomes one ``-``, and leading or trailing ``.`` and ``-`` are dropped, so the
    name is never empty, ``.``, ``..``, hidden or a path outside ``runs/``; at most 100
    characters; ``"scenario"`` if nothing is left."""
    text = re.sub(r"[^A-Za-z0-9._-]+", "-", name).strip(".-")[:100].strip(".-")
    return text or "scenario"


#: folders :func:`_output_dir` created in this run, parents first (removed again by
#: :func:`main` if the command fails and leaves them empty)
_created: list[Path] = []


def _output_dir(path: Path, *, given: bool, file: str | None = None) -> Path:
    """Make the output folder ``path`` and prove a file can be written there (a probe file
    written and removed), before any work is done; otherwise a :class:`UsageError` of one line
    naming ``--out`` (``given``: the user's; else the default), the path and the reason.
    ``file``: the file the user named with ``--out`` (``animate``) whose folder ``path`` is."""
    shown = file if file is not None else str(path)
    where = f"--out {shown}" if given else f"{shown} (the default --out)"
    if file is not None and Path(file).is_dir():
        raise UsageError(f"{where}: is a folder, give the name of the file to write")
    the_folder = "the folder" if file is None else f"its folder {path}"
    missing = []
    for folder in (path, *path.parents):
        if folder.is_dir():
            break
        if folder.exists() or folder.is_symlink():  # a file, or a dangling link
            if folder == path and file is None:
                raise UsageError(f"{where}: is a file, not a folder")
            kind = "a broken link" if not folder.exists() else "a file"
            raise UsageError(f"{where}: cannot make {the_folder}: {folder} is {kind}, "
                             "not a folder")
        missing.append(folder)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"{where}: cannot make {the_folder}: {exc.strerror or exc}") from None
    _created.extend(reversed(missing))
    try:
        fd, probe = tempfile.mkstemp(prefix=".persistmon-probe-", dir=path)
    except OSError as exc:
        raise UsageError(f"{where}: cannot write a file in {path}: {exc.strerror or exc}"
                         ) from None
    try:
        os.close(fd)
    finally:
        os.unlink(probe)
    return path


def _run_folder(args: argparse.Namespace, scn: Scenario, suffix: str = "") -> Path:
    """The output folder of a command: ``--out``, else ``runs/<safe name><suffix>``, checked
    by :func:`_output_dir`."""
    if args.out:
        return _output_dir(Path(args.out), given=True)
    return _output_dir(Path("runs") / f"{safe_folder_name(scn.name)}{suffix}", given=False)


def _remove_created() -> None:
    """Remove the folders :func:`_output_dir` made that are still empty (a failed run)."""
    while _created:
        try:
            _created.pop().rmdir()
        except OSError:  # not empty (a result was written), or gone
            pass


class _Parser(argparse.ArgumentParser):
    """argparse, but a usage error is one line (and exit status 2)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        # main() prints "persistmon: error: " before it: name only the subcommand here
        command = self.prog.partition(" ")[2]
        raise UsageError(f"{command}: {message}" if command else message)


def _scenario(path: str | None) -> Scenario:
    return load_scenario(path if path is not None else default_scenario_path())


def _plural(count: int, word: str) -> str:
    return f"{count} {word}{'' if count == 1 else 's'}"


def _fixed(value: float) -> str:
    """Six decimals, or six significant digits for a number too large for that."""
    return f"{value:.6f}" if abs(value) < 1e12 else f"{value:.6g}"


def _feasibility_line(feas: dict) -> str:
    """What ``costs.feasibility`` found, in one line."""
    details = [f"inside mission: {feas['inside_mission']}"]
    if feas.get("min_obstacle_clearance") is not None:
        details.append(f"min obstacle clearance {feas['min_obstacle_clearance']:.4g}")
    if feas.get("min_agent_separation") is not None and feas.get("min_separation"):
        details.append(f"min separation {feas['min_agent_separation']:.4g} "
                       f"(needs {feas['min_separation']:g})")
    if feas.get("max_acceleration_ratio") is not None:
        details.append(f"max acceleration {feas['max_acceleration_ratio']:.3g} x the limit")
    return f"{'yes' if feas['feasible'] else 'NO'}  ({'; '.join(details)})"


def _cmd_evaluate(args: argparse.Namespace) -> int:
    from .api import cost_and_gradient, initial_parameters, positions
    from .costs import feasibility
    from .problem import Problem
    from .results import ResultFileError, dumps, result_parameters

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
        scn = _scenario(args.scenario)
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
        print(f"mission     {m.width:g} x {m.height:g}, {_plural(len(scn.targets), 'target')}"
              f"{f' ({moving} moving)' if moving else ''}, "
              f"{_plural(len(scn.agents), 'agent')}, T = {T:g} s, dt = {m.time_step:g} s")
        print(f"parameters  {origin}")
        print(f"J           {_fixed(J)}")
        print(f"J/T         {_fixed(J / T)}")
        print(f"|grad J|    {summary['gradient_norm']:.6g}")
        print(f"feasible    {_feasibility_line(feas)}")
    return 0


def _seed(text: str) -> int:
    """argparse type: a seed, an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0 (got {text!r})") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be an integer >= 0 (got {value})")
    return value


def _explore(text: str) -> float | str:
    """argparse type of ``--explore``: ``auto`` or a finite number >= 0."""
    if text == "auto":
        return text
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number >= 0 or auto (got {text!r})")
    return value


def _positive_int(minimum: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer (got {text!r})") from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum} (got {value})")
        return value

    return parse


def _positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number > 0 (got {text!r})") from None
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a number > 0 (got {text!r})")
    return value


def _cmd_optimize(args: argparse.Namespace) -> int:
    from .optimize import optimize, preset

    scn = _scenario(args.scenario)
    out = _run_folder(args, scn)
    n_starts = preset(args.method).starts
    starts = args.starts if args.starts is not None else n_starts
    workers = min(args.workers, starts)
    from .progress import StartsProgress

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
    from .plotting import write_run_plots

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
        from .baselines import tsp_patrol_cost
        from .problem import Problem

        tsp = tsp_patrol_cost(Problem(scn))
        change = 100 * (result.cost / tsp - 1)
        print(f"TSP patrol  {tsp:.6f}   (agents evenly spaced on one shortest tour; optimized "
              f"is {abs(change):.1f}% {'lower' if change < 0 else 'higher'})")
    except ImportError:  # pragma: no cover - baseline needs ortools
        pass
    feas = result.feasibility
    print(f"feasible    {_feasibility_line(feas)}")
    print(f"time        {result.seconds:.1f} s, {result.evaluations} evaluations")
    print(f"wrote       {', '.join(str(p) for p in written)}")
    return _infeasible_status(result, "no feasible trajectory was found", result_path)


def _infeasible_status(result, what: str, result_path) -> int:
    """0 for a feasible result; else 1, with one line on stderr naming what it violates."""
    if result.feasible:
        return 0
    print(f"persistmon: error: {what}: violates {', '.join(result.feasibility['violated'])} "
          f"(see feasibility in {result_path})", file=sys.stderr)
    return 1


def _cmd_baseline(args: argparse.Namespace) -> int:
    scn = _scenario(args.scenario)
    out = _run_folder(args, scn, f"-{args.kind}")
    from .compare import baseline
    from .plotting import plot_trajectories, plot_uncertainty

    result = baseline(scn, args.kind, seed=args.seed)
    written = [result.write_json(out / "result.json"),
               plot_trajectories(result, out / "trajectories.png"),
               plot_uncertainty(result, out / "uncertainty.png")]
    T = scn.mission.horizon
    print(f"scenario    {scn.name}  ({scn.source})")
    print(f"baseline    {args.kind}")
    print(f"J           {result.cost:.6f}   (J/T {result.cost / T:.6f})")
    print(f"feasible    {_feasibility_line(result.feasibility)}")
    print(f"wrote       {', '.join(str(p) for p in written)}")
    return _infeasible_status(result, f"the {args.kind} patrol is not feasible", written[0])


def _cmd_compare(args: argparse.Namespace) -> int:
    scn = _scenario(args.scenario)
    out = _run_folder(args, scn, "-compare")
    from .compare import compare

    methods = [m.strip() for m in args.methods.split(",") if m.strip()] if args.methods else None

    from .compare import default_methods
    from .progress import StepsProgress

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


def _cmd_simulate(args: argparse.Namespace) -> int:
    scn = _scenario(args.scenario)
    out = _run_folder(args, scn, "-simulate")
    from .online import simulate
    from .plotting import animate, plot_flown, plot_uncertainty

    if not any(t.known for t in scn.targets) and args.explore == 0:
        raise UsageError(f"{scn.source or scn.name}: targets: the planner knows no target "
                         "(set known = true on at least one, or --explore)")
    from .optimize import PRESETS
    from .progress import Messages

    show = None if args.quiet else Messages()
    if show is not None:
        first = args.starts or PRESETS["default"].starts
        show(f"simulate: planning on the initial belief ({first} starts); re-plans are "
             "reported as they happen")
    sim = simulate(scn, replan_every=args.replan_every, seed=args.seed, workers=args.workers,
                   iterations=args.iterations, starts=args.starts,
                   replan_iterations=args.replan_iterations, reference=not args.no_reference,
                   explore=args.explore, callback=show)
    result = sim.to_result()
    written = [result.write_json(out / "result.json"),
               plot_flown(result, out / "trajectories.png"),
               plot_uncertainty(result, out / "uncertainty.png")]
    if not args.no_animation:
        written.append(animate(result, out / "mission.gif"))
    T = scn.mission.horizon
    hidden_t = sum(not t.known for t in scn.targets)
    hidden_o = sum(not o.known for o in scn.obstacles)
    print(f"scenario        {scn.name}  ({scn.source}); hidden: {hidden_t} target(s), "
          f"{hidden_o} obstacle(s)")
    print(f"closed loop J   {sim.cost:.6f}   (J/T {sim.cost / T:.6f}; {len(sim.replans)} "
          f"re-plan(s), {len(sim.discoveries)} thing(s) learned)")
    print(f"first plan J    {sim.first_plan_cost:.6f}   (planned on the initial belief, flown "
          "without re-planning)")
    if sim.full_knowledge is not None:
        rec = sim.recovered
        note = f"; re-planning recovers {100 * rec:.0f}% of the gap" if rec is not None else ""
        print(f"full knowledge  {sim.full_knowledge_cost:.6f}   (planned knowing everything"
              f"{note})")
    if sim.replans:
        secs = [r["seconds"] for r in sim.replans]
        print(f"re-plan time    {np.mean(secs):.2f} s mean, {max(secs):.2f} s max")
    print(f"feasible        {'yes' if result.feasible else 'NO'}")
    print(f"time            {sim.seconds:.1f} s")
    print(f"wrote           {', '.join(str(p) for p in written)}")
    if not result.feasible:
        print("persistmon: error: the flown paths are not feasible: violate "
              f"{', '.join(result.feasibility['violated'])} (a re-plan that could not be made "
              f"feasible; see events in {written[0]})", file=sys.stderr)
        return 1
    return 0


def _altitude(text: str) -> float:
    """argparse type of ``--altitude``: a finite number >= 0 (metres)."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a number >= 0, metres (got {text!r})")
    return value


def _repeat(text: str) -> int:
    """argparse type of ``--repeat``: an integer >= -1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an integer >= -1 (got {text!r})") from None
    if value < -1:
        raise argparse.ArgumentTypeError(f"must be an integer >= -1 (got {value})")
    return value


def _cmd_export(args: argparse.Namespace) -> int:
    from . import export
    from .results import ResultFileError, load_result

    origin = None
    if args.origin is not None:
        try:
            origin = export.parse_origin(args.origin)
        except ValueError as exc:
            raise UsageError(f"--origin: {exc}") from None
    out = Path(args.out) if args.out else export.default_out(args.format, args.result)
    _output_dir(out.parent, given=bool(args.out), file=str(out))
    try:
        result = load_result(args.result)
    except ResultFileError as exc:
        raise UsageError(str(exc)) from None
    try:
        export.check_options(result.scenario, args.format, origin=origin,
                             altitude=args.altitude)
    except export.ExportError as exc:
        raise UsageError(str(exc)) from None
    if not result.feasible:
        raise UsageError(f"{args.result}: feasibility: the plan is not feasible (violates "
                         f"{', '.join(result.feasibility.get('violated', [])) or 'a limit'}); "
                         "not exported for a robot to fly")
    try:
        plan = export.plan_from_result(result, args.tolerance, origin)
        written = export.write(plan, args.format, out, altitude=args.altitude,
                               footprint=args.footprint, repeat=args.repeat)
    except export.ExportError as exc:
        raise UsageError(str(exc)) from None
    for p in plan.agents:
        if p.note:
            print(f"note: {p.note}", file=sys.stderr)
    for p in plan.agents:
        loop = (f"a lap of {p.period:.6g} s, {plan.laps(p)} lap(s) fill the horizon"
                if p.closed else "flown once")
        print(f"agent {p.agent}   {len(p.xy)} waypoints within {plan.tolerance:g} of the plan "
              f"({loop})")
    print(f"wrote     {', '.join(str(p) for p in written)}")
    return 0


def _cmd_animate(args: argparse.Namespace) -> int:
    out = Path(args.out) if args.out else Path(args.result).with_name("mission.gif")
    _output_dir(out.parent, given=bool(args.out), file=str(out))
    from .plotting import animate
    from .results import ResultFileError, load_result

    scn = load_scenario(args.scenario) if args.scenario else None
    try:
        result = load_result(args.result, scn)
    except ResultFileError as exc:
        raise UsageError(str(exc)) from None
    path = animate(result, out, frames=args.frames, fps=args.fps)
    print(f"wrote {path}")
    return 0


def _cmd_import(args: argparse.Namespace) -> int:
    from .geojson import Options, import_geojson

    out = Path(args.out)
    _output_dir(out.parent if str(out.parent) else Path("."), given=True, file=args.out)
    options = Options(agents=args.agents, speed=args.speed, sensing_radius=args.sensing_radius,
                      trajectory=args.trajectory, order=args.order, horizon=args.horizon,
                      time_step=args.time_step, growth_rate=args.growth_rate,
                      reduction_rate=args.reduction_rate, name=args.name)
    path = import_geojson(args.geojson, out, options, template=args.template)
    print(f"wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="persistmon",
        description="Plan periodic patrol trajectories for teams of robots that keep watching "
                    "a set of targets (persistent monitoring).",
    )
    parser.add_argument("--version", action="version", version=f"persistmon {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)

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
    ev.add_argument("--seed", type=_seed, default=0,
                    help="seed of the initial parameters when --params is not given (default 0)")
    ev.add_argument("--ignore-scenario-mismatch", action="store_true",
                    help="evaluate --params even when the result was made for another "
                         "scenario than SCENARIO (same parameter names)")
    ev.add_argument("--json", action="store_true", help="print the numbers as JSON")
    ev.set_defaults(func=_cmd_evaluate)

    from .optimize import COSTS, describe, method_names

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
    op.add_argument("--iterations", type=_positive_int(0), metavar="N",
                    help="iterations per local search (default depends on the method)")
    op.add_argument("--starts", type=_positive_int(1), metavar="K",
                    help="number of starting points (default: 8 for default, else 1)")
    op.add_argument("--seed", type=_seed, default=0, help="random seed (default 0)")
    op.add_argument("--workers", type=_positive_int(1), default=os.cpu_count() or 1,
                    metavar="W",
                    help="worker processes for the starts (default: the number of cores); "
                         "the result does not depend on it")
    op.add_argument("--quiet", action="store_true", help="print only the summary")
    op.set_defaults(func=_cmd_optimize)

    from .compare import BASELINE_KINDS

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
    bl.add_argument("--seed", type=_seed, default=0, help="seed of the target partition")
    bl.set_defaults(func=_cmd_baseline)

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
    cp.add_argument("--iterations", type=_positive_int(0), metavar="N",
                    help="iterations per local search (default depends on the method)")
    cp.add_argument("--seed", type=_seed, default=0, help="random seed (default 0)")
    cp.add_argument("--workers", type=_positive_int(1), default=os.cpu_count() or 1,
                    metavar="W", help="worker processes for multi-start methods")
    cp.add_argument("--quiet", action="store_true", help="print only the table")
    cp.set_defaults(func=_cmd_compare)

    sm = sub.add_parser(
        "simulate", help="fly a mission in closed loop, re-planning as the world is learned",
        description="Plan on what the planner believes (targets and obstacles with known = "
                    "false are hidden, believed_growth_rate is assumed), fly the plan, learn "
                    "on every detection and re-optimize, warm-started from the current plan, "
                    "when something is learned and every --replan-every seconds. Reports the "
                    "realized J next to the first plan flown without re-planning and the "
                    "plan made with full knowledge, and writes result.json (with the "
                    "re-planning events), trajectories.png (flown paths, re-planning points), "
                    "uncertainty.png and mission.gif.",
    )
    sm.add_argument("scenario", nargs="?", metavar="SCENARIO",
                    help="scenario TOML file (default: the embedded thesis-multi-agent example)")
    sm.add_argument("--replan-every", type=_positive_float, metavar="SECONDS",
                    help="also re-plan every SECONDS of mission time (default: only when "
                         "something is learned)")
    sm.add_argument("--explore", type=_explore, default="auto", metavar="RATE",
                    help="growth rate the planner gives every cell of the mission no agent "
                         "has sensed yet, so the plans go where hidden targets may be, at "
                         "the price of time away from the known targets; 0: no exploration "
                         "(default auto: the known targets' mean believed rate when the "
                         "scenario hides targets, else 0); best with --replan-every")
    sm.add_argument("--out", metavar="DIR", help="output folder (default runs/<name>-simulate)")
    sm.add_argument("--iterations", type=_positive_int(0), metavar="N",
                    help="iterations per local search of the first and full-knowledge plans")
    sm.add_argument("--starts", type=_positive_int(1), metavar="K",
                    help="starting points of the first and full-knowledge plans (default 8)")
    sm.add_argument("--replan-iterations", type=_positive_int(0), default=60, metavar="N",
                    help="L-BFGS-B iterations of each re-plan from its warm start (default 60)")
    sm.add_argument("--seed", type=_seed, default=0, help="random seed (default 0)")
    sm.add_argument("--workers", type=_positive_int(1), default=os.cpu_count() or 1,
                    metavar="W", help="worker processes for the multi-start plans")
    sm.add_argument("--no-reference", action="store_true",
                    help="skip the full-knowledge plan (one optimization less)")
    sm.add_argument("--no-animation", action="store_true", help="do not write mission.gif")
    sm.add_argument("--quiet", action="store_true", help="print only the summary")
    sm.set_defaults(func=_cmd_simulate)

    from .export import FORMATS

    ex = sub.add_parser(
        "export", help="a result's plan as files robots fly (GeoJSON, CSV, KML, QGC WPL, .plan)",
        description="Write each agent's plan as waypoints: its flown path over one lap of its "
                    "closed curve (the loop repeats every lap), decimated by Douglas-Peucker "
                    "so that the polyline through the waypoints stays within --tolerance of "
                    "the plan. geojson: a LineString per agent (times as a property); csv: a "
                    "row per waypoint (agent, t, x, y, lon, lat, heading in degrees clockwise "
                    "from north, speed); kml: Google Earth; qgc-wpl, plan: a mission per agent "
                    "(QGC WPL 110 text, QGroundControl .plan) that loops with a DO_JUMP. A "
                    "curve that does not close, or a result of positions only, is exported "
                    "as flown over the horizon, without a loop. See docs/export.md.",
    )
    ex.add_argument("result", metavar="RESULT.json", help="a result.json of optimize, "
                    "baseline or simulate (its scenario read beside it)")
    ex.add_argument("--format", required=True, choices=FORMATS, metavar="F",
                    help="one of " + ", ".join(FORMATS))
    ex.add_argument("--out", metavar="FILE",
                    help="output file (default: <result stem>.<format suffix> beside the "
                         "result); qgc-wpl and plan with several agents write "
                         "<stem>.agent<n><suffix>")
    ex.add_argument("--tolerance", type=_positive_float, default=1.0, metavar="M",
                    help="how far the waypoints' polyline may stray from the plan, in the "
                         "scenario's length unit (metres; default 1)")
    ex.add_argument("--altitude", type=_altitude, metavar="M",
                    help="altitude above home, metres (needed by qgc-wpl and plan; kml: "
                         "above the ground, default on it)")
    ex.add_argument("--footprint", action="store_true",
                    help="geojson, kml: add each agent's sensing footprint (its path buffered "
                         "by the sensing radius) as a polygon")
    ex.add_argument("--origin", metavar="LON,LAT",
                    help="place a non-geographic scenario's (0, 0) at this longitude and "
                         "latitude (x east, y north, metres); kml, qgc-wpl and plan need it "
                         "for such a scenario; a negative longitude after an equals sign: "
                         "--origin=-122.1,47.6")
    ex.add_argument("--repeat", type=_repeat, metavar="N",
                    help="qgc-wpl, plan: the DO_JUMP's repeat count, the vehicle flies 1 + N "
                         "laps (default: the laps that fill the scenario's horizon, less one; "
                         "-1: for ever, on ArduPilot)")
    ex.set_defaults(func=_cmd_export)

    an = sub.add_parser(
        "animate", help="an animated GIF of a result's mission",
        description="Write an animated GIF of a result: agents with their sensing discs, "
                    "targets coloured by their current uncertainty, hidden targets and "
                    "obstacles appearing when found (simulate results).",
    )
    an.add_argument("result", metavar="RESULT.json", help="a result.json of optimize, "
                    "baseline or simulate")
    an.add_argument("--scenario", metavar="SCENARIO",
                    help="the scenario file (default: the copy written beside the result, "
                         "else the path stored in it)")
    an.add_argument("--out", metavar="FILE.gif",
                    help="output file (default: mission.gif next to the result)")
    an.add_argument("--frames", type=_positive_int(2), default=120, metavar="N",
                    help="number of frames (default 120)")
    an.add_argument("--fps", type=_positive_int(1), default=12, metavar="N",
                    help="frames per second (default 12)")
    an.set_defaults(func=_cmd_animate)

    from .trajectories import FAMILIES

    im = sub.add_parser(
        "import", help="a GeoJSON map (area, obstacles, targets) as a geographic scenario",
        description="Turn a GeoJSON FeatureCollection into a scenario with crs = EPSG:4326: the "
                    "Polygon with the property role = \"area\" is the area (its interior "
                    "rings holes), the other Polygons obstacles, the Points targets (optional "
                    "properties growth_rate, initial). Agents, horizon and uncertainty come "
                    "from the options, else a --template scenario (its [[agents]], [sensing], "
                    "[uncertainty], horizon and time step). Lengths are metres, speeds m/s.",
    )
    im.add_argument("geojson", metavar="GEOJSON", help="the GeoJSON file")
    im.add_argument("--out", required=True, metavar="SCENARIO.toml",
                    help="the scenario file to write")
    im.add_argument("--template", metavar="TEMPLATE.toml",
                    help="a scenario whose agents, sensing, uncertainty, horizon and time step "
                         "are copied (the options below override them)")
    im.add_argument("--agents", type=_positive_int(1), metavar="N",
                    help="number of agents (default: the template's, else 1)")
    im.add_argument("--speed", type=_positive_float, metavar="V",
                    help="every agent's speed, m/s (default: the template's, else 1)")
    im.add_argument("--sensing-radius", type=_positive_float, metavar="R",
                    help="every agent's sensing radius, metres (required without --template)")
    im.add_argument("--trajectory", choices=list(FAMILIES), metavar="NAME",
                    help=f"every agent's trajectory family ({', '.join(FAMILIES)}; default: "
                         "the template's, else fourier)")
    im.add_argument("--order", type=_positive_int(1), metavar="G",
                    help="the Fourier trajectories' order")
    im.add_argument("--horizon", type=_positive_float, metavar="T",
                    help="the mission's horizon, seconds (required without --template)")
    im.add_argument("--time-step", type=_positive_float, metavar="DT",
                    help="the simulation's time step, seconds (default: the template's, else "
                         "the schema's 0.01)")
    im.add_argument("--growth-rate", type=_positive_float, metavar="A",
                    help="the targets' growth rate where a Point has none (default: the "
                         "template's, else 0.1)")
    im.add_argument("--reduction-rate", type=_positive_float, metavar="B",
                    help="the agents' reduction rate (default: the template's, else 3)")
    im.add_argument("--name", help="the scenario's name (default: the FeatureCollection's "
                                   "name, else the GeoJSON file's stem)")
    im.set_defaults(func=_cmd_import)
    return parser


def _where(args: argparse.Namespace | None) -> str:
    """The file whose content a one-line error is about: ``evaluate --params``' result file,
    else the scenario file a command read (``animate``: the result naming it)."""
    if getattr(args, "params", None):
        return str(args.params)
    path = getattr(args, "scenario", None)
    if path is None and getattr(args, "result", None):
        return str(args.result)
    return str(path if path is not None else default_scenario_path())


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status (2: bad input, 130: Ctrl-C, 143:
    SIGTERM). SIGTERM is handled like Ctrl-C while it runs (in the main thread)."""
    previous = None
    if threading.current_thread() is threading.main_thread():
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    _created.clear()
    status = 1
    try:
        status = _main(argv)
        return status
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
        if status != 0:
            _remove_created()
        _created.clear()


def _main(argv: Sequence[str] | None) -> int:
    parser = build_parser()
    args = None
    try:
        args = parser.parse_args(argv)
        if getattr(args, "quiet", False):  # --quiet: not even the compile notice
            from .compilation import set_notice

            set_notice(False)
        if getattr(args, "func", None) is None:
            parser.print_help()
            return EXIT_USAGE
        return int(args.func(args))
    except (ScenarioError, UsageError) as exc:
        print(f"persistmon: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except DegenerateTrajectoryError as exc:
        print(f"persistmon: error: {_where(args)}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("persistmon: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except _Terminated:
        print("persistmon: interrupted", file=sys.stderr)
        return EXIT_TERMINATED
    except BrokenPipeError:  # e.g. `persistmon optimize | head`
        sys.stderr.close()
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
