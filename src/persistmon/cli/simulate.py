"""The commands that fly a mission: ``simulate`` (closed loop, re-planning) and ``animate``
(a result as a GIF), each declared next to its handler."""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

import numpy as np

from ..scenario import load_scenario
from .common import UsageError, positive_float, positive_int, read_scenario, seed_arg
from .folders import output_dir, run_folder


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


def _cmd_simulate(args: argparse.Namespace) -> int:
    scn = read_scenario(args.scenario)
    out = run_folder(args, scn, "-simulate")
    from ..online import simulate
    from ..plotting import animate, plot_flown, plot_uncertainty

    if not any(t.known for t in scn.targets) and args.explore == 0:
        raise UsageError(f"{scn.source or scn.name}: targets: the planner knows no target "
                         "(set known = true on at least one, or --explore)")
    from ..optimize import PRESETS
    from ..progress import Messages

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


def add_simulate(sub) -> None:
    """Declare the ``simulate`` command on the subparsers ``sub``."""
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
    sm.add_argument("--replan-every", type=positive_float, metavar="SECONDS",
                    help="also re-plan every SECONDS of mission time (default: only when "
                         "something is learned)")
    sm.add_argument("--explore", type=_explore, default="auto", metavar="RATE",
                    help="growth rate the planner gives every cell of the mission no agent "
                         "has sensed yet, so the plans go where hidden targets may be, at "
                         "the price of time away from the known targets; 0: no exploration "
                         "(default auto: the known targets' mean believed rate when the "
                         "scenario hides targets, else 0); best with --replan-every")
    sm.add_argument("--out", metavar="DIR", help="output folder (default runs/<name>-simulate)")
    sm.add_argument("--iterations", type=positive_int(0), metavar="N",
                    help="iterations per local search of the first and full-knowledge plans")
    sm.add_argument("--starts", type=positive_int(1), metavar="K",
                    help="starting points of the first and full-knowledge plans (default 8)")
    sm.add_argument("--replan-iterations", type=positive_int(0), default=60, metavar="N",
                    help="L-BFGS-B iterations of each re-plan from its warm start (default 60)")
    sm.add_argument("--seed", type=seed_arg, default=0, help="random seed (default 0)")
    sm.add_argument("--workers", type=positive_int(1), default=os.cpu_count() or 1,
                    metavar="W", help="worker processes for the multi-start plans")
    sm.add_argument("--no-reference", action="store_true",
                    help="skip the full-knowledge plan (one optimization less)")
    sm.add_argument("--no-animation", action="store_true", help="do not write mission.gif")
    sm.add_argument("--quiet", action="store_true", help="print only the summary")
    sm.set_defaults(func=_cmd_simulate)


def _cmd_animate(args: argparse.Namespace) -> int:
    out = Path(args.out) if args.out else Path(args.result).with_name("mission.gif")
    output_dir(out.parent, given=bool(args.out), file=str(out))
    from ..plotting import animate
    from ..results import ResultFileError, load_result

    scn = load_scenario(args.scenario) if args.scenario else None
    try:
        result = load_result(args.result, scn)
    except ResultFileError as exc:
        raise UsageError(str(exc)) from None
    path = animate(result, out, frames=args.frames, fps=args.fps)
    print(f"wrote {path}")
    return 0


def add_animate(sub) -> None:
    """Declare the ``animate`` command on the subparsers ``sub``."""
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
    an.add_argument("--frames", type=positive_int(2), default=120, metavar="N",
                    help="number of frames (default 120)")
    an.add_argument("--fps", type=positive_int(1), default=12, metavar="N",
                    help="frames per second (default 12)")
    an.set_defaults(func=_cmd_animate)

