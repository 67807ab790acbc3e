"""The geographic search-and-rescue mission end to end: the map in, flyable plans out.

    python examples/search_and_rescue_geo.py OUTDIR [--docs DIR] [--workers W] [--quick]

1. loads ``examples/search-and-rescue-geo.toml`` (made from ``search-and-rescue.geojson`` by
   ``persistmon import``; see ``make_search_and_rescue_geo.py``);
2. optimizes it with the default method (seed 0) and writes ``OUTDIR/result.json`` and the
   run's pictures;
3. exports the plan for the drones: QGC WPL 110 waypoint files (one per drone, at 30 m above
   home, looping with a DO_JUMP), a GeoJSON of the paths with their footprints, and a CSV,
   each decimated to 1 m;
4. draws the waypoints over the plan on the map (``OUTDIR/waypoints.png``), and prints a
   table of J, the TSP patrol's J, and each drone's lap and waypoints.

``--docs DIR`` also copies the two pictures to ``DIR/search-and-rescue-geo.png`` and
``DIR/search-and-rescue-geo-waypoints.png`` (the README's). ``--quick``: 10 iterations, a
smoke test.
"""

from __future__ import annotations

import argparse
import shutil
import time
from pathlib import Path

import persistmon as pm
from persistmon import export, plotting
from persistmon.baselines import tsp_patrol_cost
from persistmon.optimize import optimize

HERE = Path(__file__).resolve().parent
SCENARIO = HERE / "search-and-rescue-geo.toml"
ALTITUDE = 30.0
TOLERANCE = 1.0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("outdir", type=Path)
    ap.add_argument("--docs", type=Path, metavar="DIR")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    out = args.outdir
    out.mkdir(parents=True, exist_ok=True)

    scn = pm.load_scenario(SCENARIO)
    t0 = time.perf_counter()
    result = optimize(scn, "default", seed=0, workers=args.workers,
                         iterations=10 if args.quick else None)
    wall = time.perf_counter() - t0
    result.write_json(out / "result.json")
    pictures = plotting.write_run_plots(result, out)

    plan = export.plan_from_result(result, tolerance=TOLERANCE)
    files = export.write(plan, "qgc-wpl", out / "drone.waypoints", altitude=ALTITUDE)
    files += export.write(plan, "geojson", out / "plan.geojson", footprint=True)
    files += export.write(plan, "csv", out / "plan.csv")
    files.append(plotting.plot_waypoints(result, plan, out / "waypoints.png"))

    tsp = tsp_patrol_cost(pm.Problem(scn))
    print(f"| {scn.name} | J | J / TSP patrol | feasible | optimize wall time |")
    print("|---|---:|---:|---|---:|")
    print(f"| default (seed 0) | {result.cost:.1f} | {result.cost / tsp:.3f} | "
          f"{'yes' if result.feasible else 'no'} | {wall:.0f} s |")
    print(f"| TSP patrol | {tsp:.1f} | 1.000 | | |")
    print()
    print("| drone | lap [m] | lap [s] | waypoints per lap (1 m) | laps in the horizon |")
    print("|---|---:|---:|---:|---:|")
    for a in plan.agents:
        lap_s = a.period if a.closed else float(scn.mission.horizon)
        print(f"| {a.agent} | {lap_s * a.speed:.0f} | {lap_s:.1f} | {len(a.xy)} | "
              f"{plan.laps(a)} |")
    print()
    print("wrote", ", ".join(str(p) for p in [out / "result.json", *pictures.values(), *files]))
    if args.docs is not None:
        shutil.copyfile(pictures["trajectories"], args.docs / "search-and-rescue-geo.png")
        shutil.copyfile(out / "waypoints.png", args.docs / "search-and-rescue-geo-waypoints.png")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
