"""Reproduce the experiments of the thesis' chapter 5 with persistmon.

    python examples/reproduce_thesis.py OUTDIR [--quick] [--workers W] [--docs DIR]

For each scenario of ``examples/thesis/`` (sections 5.1 to 5.5) it runs the thesis' method and
persistmon's ``default``, and writes into ``OUTDIR/<experiment>/``:

- ``trajectories-thesis.png``, ``trajectories-default.png``: the mission, the initial curves,
  the curves every 10th iteration and the final ones (the thesis' figures 5.1-5.5);
- ``cost.png``: J against the iteration for both methods, with the TSP patrol as a line;
- ``thesis.json``, ``default.json``: the results (``persistmon evaluate --params`` reads them).

On 5.1 and 5.3 it also runs the comparison of the methods (the thesis' "cost against
iteration" comparison) into ``OUTDIR/comparison-5.1/`` and ``OUTDIR/comparison-5.3/``
(``comparison.md``, ``comparison.csv``, ``convergence.png``, ``trajectories.png``, and
``convergence-selected.png`` with a few of the methods, one colour each), and prints a
summary table, also written to ``OUTDIR/summary.md``.

``--docs DIR`` also writes the README's small figures into DIR (``thesis-5.1.png``... : each
experiment's two figures side by side, and ``thesis-5.3-convergence.png``).

Every run is an independent job on a pool of ``--workers`` processes (default 2); every job is
seeded, so the numbers do not depend on the number of workers. ``--quick`` coarsens the time
step to 0.05, cuts the iterations and the starts, and compares only a few methods: a smoke
test that finishes in seconds, not a reproduction.

The scenario schema has no field for the method or the cost: the table :data:`EXPERIMENTS`
below says which the thesis used in each section.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import persistmon as pm
from persistmon.compare import BASELINES, Comparison, baseline
from persistmon.optimize import method_names, optimize
from persistmon.plotting import plot_convergence, plot_trajectories
from persistmon.results import Result, write_atomic
from persistmon.scenario import Scenario

HERE = Path(__file__).resolve().parent
THESIS_DIR = HERE / "thesis"
SEED = 0


@dataclass(frozen=True)
class Experiment:
    """One section of chapter 5: its scenario file and the thesis' method on it."""

    key: str            # "5.1"
    file: str           # under examples/thesis/
    method: str         # the thesis' update rule (a persistmon method name)
    cost: str           # the cost it descends ("uncertainty" is J)
    iterations: int     # the thesis' budget (iterations of its update rule)
    title: str

    @property
    def label(self) -> str:
        return self.method if self.cost == "uncertainty" else f"{self.method}, cost {self.cost}"


EXPERIMENTS = (
    Experiment("5.1", "5.1-single-agent.toml", "gd-normalized", "uncertainty", 100,
               "single agent, Fourier order 1"),
    # one update per target, cycling: 250 updates are 10 passes over the 25 targets
    Experiment("5.2", "5.2-point-to-point.toml", "point-to-point", "uncertainty", 250,
               "single agent, point-to-point update"),
    Experiment("5.3", "5.3-multi-agent.toml", "gd-normalized", "uncertainty", 100,
               "two agents, Fourier order 2"),
    Experiment("5.4", "5.4-nearest-point.toml", "gd-normalized", "nearest-point", 100,
               "single agent, nearest-point cost"),
    Experiment("5.5", "5.5-obstacle.toml", "gd-obstacle", "uncertainty", 100,
               "single agent, disc obstacle"),
)

#: the experiments whose setting gets the comparison of every method
COMPARED = ("5.1", "5.3")

#: the comparison: the baselines, the thesis' rules, the no-step-size methods, the default
COMPARE_METHODS = ("tsp", "tsp-partitioned", "lawnmower", "grid-planner",
                   "gd-fixed", "gd-decay", "gd-normalized", "gd-per-target", "point-to-point",
                   "lbfgsb", "armijo", "lbfgsb-fd", "cmaes", "stochastic-comparison", "default")
#: the methods of ``convergence-selected.png`` (at most 10, so every line has its own colour)
SELECTED = ("tsp", "grid-planner", "gd-fixed", "gd-normalized", "point-to-point", "lbfgsb",
            "cmaes", "stochastic-comparison", "default")
#: iteration caps for the costly methods (None: the method's own default)
COMPARE_ITERATIONS = {"lbfgsb-fd": 40, "stochastic-comparison": 40}

QUICK_METHODS = ("tsp", "lawnmower", "gd-normalized", "lbfgsb", "default")
QUICK_TIME_STEP = 0.05
QUICK_ITERATIONS = 5


def available(methods) -> list[str]:
    """The methods this installation offers (grid-planner, cmaes, lbfgsb-fd are optional)."""
    known = set(BASELINES) | set(method_names())
    out = []
    for name in methods:
        if name not in known:
            continue
        if name == "cmaes":
            try:
                import cma  # noqa: F401
            except ImportError:
                continue
        out.append(name)
    return out


def load(exp: Experiment, quick: bool) -> Scenario:
    scn = pm.load_scenario(THESIS_DIR / exp.file)
    if quick:
        scn = dataclasses.replace(
            scn, mission=dataclasses.replace(scn.mission, time_step=QUICK_TIME_STEP))
    return scn


def _setting(scn: Scenario) -> Scenario:
    """The scenario without its name: 5.1, 5.2 and 5.4 share one setting (one default run)."""
    return dataclasses.replace(scn, name="", description="", source=None)


# -- the jobs ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class Job:
    scenario: Scenario
    method: str
    cost: str = "uncertainty"
    iterations: int | None = None
    starts: int | None = None


def run_job(job: Job) -> Result:
    """One run, in a worker process (each on one core: the pool gives the parallelism)."""
    if job.method in BASELINES:
        return baseline(job.scenario, job.method, seed=SEED)
    return optimize(job.scenario, job.method, cost=job.cost, iterations=job.iterations,
                    starts=job.starts, seed=SEED, workers=1)


def run_all(jobs: dict[str, Job], workers: int) -> dict[str, Result]:
    """Run every job; the slowest first, so the pool stays busy to the end."""
    def weight(job: Job) -> float:
        if job.method in BASELINES:
            return 0.0
        w = len(job.scenario.agents) * (job.iterations or 100)
        return w * {"default": 16, "stochastic-comparison": 9, "lbfgsb-fd": 20,
                    "cmaes": 8}.get(job.method, 1)

    order = sorted(jobs, key=lambda k: -weight(jobs[k]))
    if workers <= 1:
        return {k: run_job(jobs[k]) for k in order}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {k: pool.submit(run_job, jobs[k]) for k in order}
        return {k: f.result() for k, f in futures.items()}


def plan(quick: bool) -> tuple[dict[str, Job], dict[str, Scenario], dict[str, str]]:
    """The jobs by key, the scenario of each experiment, and which default job each uses."""
    jobs: dict[str, Job] = {}
    scenarios: dict[str, Scenario] = {}
    default_of: dict[str, str] = {}
    settings: list[tuple[Scenario, str]] = []
    cap = QUICK_ITERATIONS if quick else None
    for exp in EXPERIMENTS:
        scn = load(exp, quick)
        scenarios[exp.key] = scn
        jobs[f"{exp.key}/thesis"] = Job(scn, exp.method, exp.cost,
                                        QUICK_ITERATIONS if quick else exp.iterations)
        jobs[f"{exp.key}/tsp"] = Job(scn, "tsp")
        same = next((key for s, key in settings if s == _setting(scn)), None)
        if same is None:
            same = f"{exp.key}/default"
            settings.append((_setting(scn), same))
            jobs[same] = Job(scn, "default", iterations=cap, starts=2 if quick else None)
        default_of[exp.key] = same
    methods = available(QUICK_METHODS if quick else COMPARE_METHODS)
    for key in COMPARED:
        scn = scenarios[key]
        for name in methods:
            if name == "default" or (name == "gd-normalized" and jobs[f"{key}/thesis"].method
                                     == "gd-normalized" and jobs[f"{key}/thesis"].cost
                                     == "uncertainty"):
                continue  # the experiment's own runs
            if name == "tsp":
                continue
            jobs[f"compare-{key}/{name}"] = Job(
                scn, name, iterations=cap if quick else COMPARE_ITERATIONS.get(name))
    return jobs, scenarios, default_of


# -- the outputs --------------------------------------------------------------------------------

def _labelled(result: Result, scenario: Scenario, label: str) -> Result:
    """The result shown under ``scenario``'s name and a readable method label (figures only)."""
    return dataclasses.replace(result, scenario=scenario, method=label)


def write_experiment(exp: Experiment, scn: Scenario, thesis: Result, default: Result,
                     tsp: Result, out: Path) -> None:
    out.mkdir(parents=True, exist_ok=True)
    default = dataclasses.replace(default, scenario=scn)
    thesis.write_json(out / "thesis.json")
    default.write_json(out / "default.json")
    shown_thesis = _labelled(thesis, scn, f"thesis: {exp.label}")
    shown_default = _labelled(default, scn, "persistmon default")
    plot_trajectories(shown_thesis, out / "trajectories-thesis.png", every=10)
    plot_trajectories(shown_default, out / "trajectories-default.png", every=10)
    plot_convergence({f"thesis: {exp.label}": shown_thesis, "default": shown_default,
                      "TSP patrol": tsp}, out / "cost.png")


def write_comparison(key: str, scn: Scenario, results: dict[str, Result],
                     names: list[str], out: Path) -> Comparison:
    comp = Comparison(scn, {name: results[name] for name in names})
    comp.write(out)
    selected = {name: results[name] for name in SELECTED if name in names}
    if selected:
        plot_convergence(selected, out / "convergence-selected.png")
    return comp


def write_docs_figures(out: Path, docs: Path) -> list[Path]:
    """The README's figures: each experiment's thesis and default trajectories (5.2 and 5.4:
    the thesis' trajectories and J against the iteration) side by side, 880 pixels wide, and
    the 5.3 convergence plot; palette PNGs, each well under 150 KB."""
    from PIL import Image

    def save(img: Image.Image, name: str, width: int) -> Path:
        img = img.convert("RGB").resize((width, round(img.height * width / img.width)),
                                        Image.LANCZOS)
        img = img.quantize(colors=128, method=Image.Quantize.MEDIANCUT,
                           dither=Image.Dither.NONE)
        docs.mkdir(parents=True, exist_ok=True)
        img.save(docs / name, optimize=True)
        return docs / name

    written = []
    for exp in EXPERIMENTS:
        folder = out / Path(exp.file).stem
        right = ("cost.png" if exp.cost != "uncertainty" or exp.method == "point-to-point"
                 else "trajectories-default.png")
        a = Image.open(folder / "trajectories-thesis.png").convert("RGB")
        b = Image.open(folder / right).convert("RGB")
        both = Image.new("RGB", (a.width + b.width, max(a.height, b.height)), "white")
        both.paste(a, (0, 0))
        both.paste(b, (a.width, 0))
        written.append(save(both, f"thesis-{exp.key}.png", 880))
    conv = out / "comparison-5.3" / "convergence-selected.png"
    if conv.exists():
        written.append(save(Image.open(conv), "thesis-5.3-convergence.png", 600))
    return written


def summary_table(rows: list[dict]) -> str:
    lines = ["| experiment | thesis method | thesis J | default J | TSP patrol J | "
             "wall time thesis / default [s] |",
             "|---|---|---:|---:|---:|---:|"]
    for r in rows:
        flag = "" if r["thesis_feasible"] else " (infeasible)"
        dflag = "" if r["default_feasible"] else " (infeasible)"
        lines.append(f"| {r['key']} {r['title']} | {r['method']} | {r['thesis']:.1f}{flag} | "
                     f"{r['default']:.1f}{dflag} | {r['tsp']:.1f} | "
                     f"{r['thesis_s']:.1f} / {r['default_s']:.1f} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("outdir", type=Path, help="output folder")
    parser.add_argument("--quick", action="store_true",
                        help="a smoke test: dt = 0.05, 5 iterations, a few methods")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--docs", type=Path, metavar="DIR",
                        help="also write the README's downsized figures into DIR")
    args = parser.parse_args(argv)

    t0 = time.perf_counter()
    jobs, scenarios, default_of = plan(args.quick)
    print(f"{len(jobs)} runs on {args.workers} worker(s)"
          f"{' (quick: dt = 0.05, 5 iterations)' if args.quick else ''} ...", flush=True)
    results = run_all(jobs, args.workers)

    rows = []
    for exp in EXPERIMENTS:
        scn = scenarios[exp.key]
        thesis, default = results[f"{exp.key}/thesis"], results[default_of[exp.key]]
        tsp = results[f"{exp.key}/tsp"]
        write_experiment(exp, scn, thesis, default, tsp,
                         args.outdir / Path(exp.file).stem)
        rows.append({"key": exp.key, "title": exp.title, "method": exp.label,
                     "thesis": thesis.cost, "default": default.cost, "tsp": tsp.cost,
                     "thesis_feasible": thesis.feasible, "default_feasible": default.feasible,
                     "thesis_s": thesis.seconds, "default_s": default.seconds})

    methods = available(QUICK_METHODS if args.quick else COMPARE_METHODS)
    tables = []
    for key in COMPARED:
        exp = next(e for e in EXPERIMENTS if e.key == key)
        own = {"default": results[default_of[key]], "tsp": results[f"{key}/tsp"]}
        if exp.method == "gd-normalized" and exp.cost == "uncertainty":
            own["gd-normalized"] = results[f"{key}/thesis"]
        merged = {name: own.get(name) or results[f"compare-{key}/{name}"] for name in methods}
        merged = {name: dataclasses.replace(r, scenario=scenarios[key])
                  for name, r in merged.items()}
        comp = write_comparison(key, scenarios[key], merged, methods,
                                args.outdir / f"comparison-{key}")
        tables.append(f"### {key}: {exp.title}\n\n{comp.markdown()}")

    table = summary_table(rows)
    wall = time.perf_counter() - t0
    text = (f"# persistmon on the thesis' chapter 5{' (quick)' if args.quick else ''}\n\n"
            f"{table}\nTotal wall time {wall:.0f} s on {args.workers} worker(s).\n\n"
            + "\n".join(tables))
    write_atomic(args.outdir / "summary.md", text.encode())
    print(table)
    for t in tables:
        print(t)
    if args.docs is not None:
        for path in write_docs_figures(args.outdir, args.docs):
            print(f"wrote {path} ({path.stat().st_size // 1024} KB)")
    print(f"total wall time {wall:.0f} s; figures and tables in {args.outdir}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
