"""Write ``examples/search-and-rescue.toml``: a seeded disaster area (run once; rerunning with
the same seed writes the same file).

    python examples/make_search_and_rescue.py [OUT.toml] [--seed S]

A 24 x 24 area with 7 collapsed buildings (disc obstacles, radius 0.8 to 2, at least 2 apart
edge to edge so the agents can pass between them) and 48 targets: 30 placed around the
buildings (0.3 to 3 from an edge) and 18 anywhere in the open, all at least 1 apart and 0.3
clear of every building. A target's growth rate A is the prior probability of finding
someone there, higher near the rubble: ``A = 0.02 + 0.15 exp(-d / 3)``, d the distance to the
nearest building edge.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

SIZE = 24.0
BUILDINGS = 7
NEAR, OPEN = 30, 18
BASE, PEAK, SCALE = 0.02, 0.15, 3.0


def generate(seed: int = 7) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Buildings ``(B, 3)`` as (x, y, radius), targets ``(M, 2)`` and their growth rates."""
    rng = np.random.default_rng(seed)
    buildings: list[tuple[float, float, float]] = []
    while len(buildings) < BUILDINGS:
        r = rng.uniform(0.8, 2.0)
        c = rng.uniform(3.0, SIZE - 3.0, 2)
        if all(np.hypot(*(c - (x, y))) - r - R >= 2.0 for x, y, R in buildings):
            buildings.append((float(c[0]), float(c[1]), float(r)))
    obs = np.array(buildings)

    def edge_distance(p: np.ndarray) -> float:
        return float(np.min(np.hypot(*(p - obs[:, :2]).T) - obs[:, 2]))

    targets: list[np.ndarray] = []

    def accept(p: np.ndarray) -> bool:
        return (np.all((p >= 1.0) & (p <= SIZE - 1.0)) and edge_distance(p) >= 0.3
                and all(np.hypot(*(p - q)) >= 1.0 for q in targets))

    while len(targets) < NEAR:
        x, y, R = obs[rng.integers(len(obs))]
        angle, gap = rng.uniform(0, 2 * np.pi), rng.uniform(0.3, 3.0)
        p = np.array([x, y]) + (R + gap) * np.array([np.cos(angle), np.sin(angle)])
        if accept(p):
            targets.append(p)
    while len(targets) < NEAR + OPEN:
        p = rng.uniform(1.0, SIZE - 1.0, 2)
        if accept(p):
            targets.append(p)
    pts = np.array(targets)
    rates = BASE + PEAK * np.exp(-np.array([edge_distance(p) for p in pts]) / SCALE)
    return obs, pts, rates


def render(obs: np.ndarray, pts: np.ndarray, rates: np.ndarray, seed: int) -> str:
    lines = [
        "# A search-and-rescue mission: three drones keep searching a 24 x 24 disaster area",
        "# around seven collapsed buildings (disc obstacles they must not enter). Each target is",
        "# a place where someone may be found; its growth rate A is that prior, higher near the",
        "# rubble: A = 0.02 + 0.15 exp(-d / 3), d the distance to the nearest building edge.",
        f"# Written by examples/make_search_and_rescue.py --seed {seed}.",
        'name = "search-and-rescue"',
        'description = "Three drones searching a 24 x 24 disaster area with seven collapsed '
        'buildings and 48 places where survivors may be"',
        "",
        "[mission]",
        f"width = {SIZE}",
        f"height = {SIZE}",
        "horizon = 300.0",
        "time_step = 0.05",
        "",
        "[uncertainty]",
        f"growth_rate = {BASE}     # the default A; every target sets its own",
        "reduction_rate = 3.0   # B, above every A",
        "initial = 1.0",
        "",
    ]
    for _ in range(3):
        lines += ["[[agents]]", "sensing_radius = 2.0", "speed = 1.0", 'trajectory = "spline"',
                  "control_points = 16", ""]
    lines.append("# collapsed buildings")
    for x, y, r in obs:
        lines += ["[[obstacles]]", f"x = {x:.2f}", f"y = {y:.2f}", f"radius = {r:.2f}", ""]
    lines.append("# places to search, by prior (growth rate)")
    for (x, y), a in zip(pts, rates, strict=True):
        lines.append(f"[[targets]]\nx = {x:.2f}\ny = {y:.2f}\ngrowth_rate = {a:.4f}\n")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", nargs="?", type=Path,
                        default=Path(__file__).resolve().parent / "search-and-rescue.toml")
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    obs, pts, rates = generate(args.seed)
    args.out.write_text(render(obs, pts, rates, args.seed))
    print(f"wrote {args.out}: {len(obs)} buildings, {len(pts)} targets, "
          f"A from {rates.min():.3f} to {rates.max():.3f}")


if __name__ == "__main__":
    main()
