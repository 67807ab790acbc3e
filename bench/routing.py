"""Time the polygonal routing (persistmon.routing) on the search-and-rescue example with its
buildings as octagons, and on a larger seeded map (200 targets, 20 octagon buildings):
the free-path distance matrix between the targets, the TSP patrols, the lawnmower sweep and
the tour starts. Run by hand: ``PYTHONPATH=src python bench/routing.py``."""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path

import numpy as np

import persistmon as pm
from persistmon import baselines, routing, starts
from persistmon.scenario import Obstacle, Target

ROOT = Path(__file__).resolve().parents[1]


def octagon(o: Obstacle) -> Obstacle:
    """The octagon circumscribing the disc obstacle ``o``."""
    R = o.radius / np.cos(np.pi / 8)
    th = 2 * np.pi * np.arange(8) / 8
    outline = tuple((float(o.x + R * np.cos(t)), float(o.y + R * np.sin(t))) for t in th)
    return Obstacle(o.x, o.y, R, polygon=outline)


def large_map(base: pm.Scenario, seed: int = 1) -> pm.Scenario:
    rng = np.random.default_rng(seed)
    obs: list[Obstacle] = []
    while len(obs) < 20:
        x, y = rng.uniform(2, 22, 2)
        r = rng.uniform(0.5, 1.2)
        if all(np.hypot(x - o.x, y - o.y) > o.radius + r + 0.8 for o in obs):
            obs.append(octagon(Obstacle(x, y, r)))
    targets: list[Target] = []
    while len(targets) < 200:
        x, y = rng.uniform(0.5, 23.5, 2)
        if all(np.hypot(x - o.x, y - o.y) > o.radius + 0.3 for o in obs):
            targets.append(Target(x, y, 0.1, 1.0))
    return dataclasses.replace(base, name="large-map", obstacles=tuple(obs),
                               targets=tuple(targets))


def timed(label: str, fn, repeat: int = 3):
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    print(f"| {label} | {best:.3f} s |")
    return out


def main() -> None:
    sar = pm.load_scenario(ROOT / "examples" / "search-and-rescue.toml")
    sar_poly = dataclasses.replace(sar, obstacles=tuple(octagon(o) for o in sar.obstacles))
    print(f"load average at start: {os.getloadavg()[0]:.2f}")
    print("| step | best of 3 |\n|---|---|")
    for scn in (sar_poly, large_map(sar)):
        P = pm.Problem(scn)
        tag = f"{scn.name} ({len(scn.targets)} targets, {len(scn.obstacles)} octagons)"
        paths = timed(f"{tag}: free_paths", lambda P=P: routing.free_paths(P.targets, P.scenario))
        print(f"| ({len(paths.nodes)} graph nodes) | |")
        timed(f"{tag}: tsp patrol", lambda P=P: baselines.tsp_patrol_positions(P), 1)
        timed(f"{tag}: tsp-partitioned", lambda P=P: baselines.tsp_patrol_positions(P, True), 1)
        timed(f"{tag}: lawnmower sweep", lambda P=P: baselines.lawnmower_loop(P), 1)
        if scn is sar_poly:
            timed(f"{tag}: tour starts", lambda P=P: starts.tour_starts(P), 1)
    print(f"load average at end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
