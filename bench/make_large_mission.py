"""Write the large mission of issue 16: 1,000 targets over a 60 x 60 area, growth rates from
a smooth random field, 10 agents flying 24-point periodic splines, sensing radius 2,
T = 1,000 s, dt = 0.05 (seeded: the same seed writes the same file).

    python bench/make_large_mission.py [OUT.toml] [--seed S] [--targets M] [--agents N]

The field is a sum of 12 Gaussian bumps (widths 6 to 15) over a floor,
``A = 0.02 + 0.13 f / max f``, so the growth rates lie in [0.02, 0.15] and vary smoothly
across the area; B = 3, Q(0) = 1. Targets are uniform in the area less a 1-unit margin.
bench/time_to_plan.py --large runs it.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

SIZE = 60.0
BUMPS = 12
BASE, PEAK = 0.02, 0.13


def generate(seed: int = 16, targets: int = 1000) -> tuple[np.ndarray, np.ndarray]:
    """Target positions ``(M, 2)`` and their growth rates ``(M,)``."""
    rng = np.random.default_rng(seed)
    pts = rng.uniform(1.0, SIZE - 1.0, size=(targets, 2))
    centres = rng.uniform(0.0, SIZE, size=(BUMPS, 2))
    widths = rng.uniform(6.0, 15.0, size=BUMPS)
    heights = rng.uniform(0.3, 1.0, size=BUMPS)
    d2 = ((pts[:, None, :] - centres[None]) ** 2).sum(axis=-1)
    field = (heights * np.exp(-d2 / (2.0 * widths ** 2))).sum(axis=1)
    return pts, BASE + PEAK * field / field.max()


def toml_text(pts: np.ndarray, growth: np.ndarray, agents: int, seed: int) -> str:
    lines = [
        f"# The large mission of issue 16, written by bench/make_large_mission.py --seed {seed}.",
        f'name = "large-mission-{len(pts)}"',
        f'description = "{len(pts)} targets over a 60 x 60 area, growth from a smooth random '
        f'field, {agents} spline agents"',
        "",
        "[mission]",
        f"width = {SIZE}",
        f"height = {SIZE}",
        "horizon = 1000.0",
        "time_step = 0.05",
        "",
        "[uncertainty]",
        "growth_rate = 0.1    # the default; every target gives its own",
        "reduction_rate = 3.0",
        "initial = 1.0",
        "",
    ]
    for (x, y), a in zip(pts, growth, strict=True):
        lines += ["[[targets]]", f"x = {x:.4f}", f"y = {y:.4f}", f"growth_rate = {a:.5f}", ""]
    for _ in range(agents):
        lines += ["[[agents]]", "sensing_radius = 2.0", "speed = 1.0", 'trajectory = "spline"',
                  "control_points = 24", ""]
    return "\n".join(lines)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", nargs="?", type=Path,
                        default=Path(__file__).resolve().parent / "out" / "large-mission.toml")
    parser.add_argument("--seed", type=int, default=16)
    parser.add_argument("--targets", type=int, default=1000)
    parser.add_argument("--agents", type=int, default=10)
    args = parser.parse_args()
    pts, growth = generate(args.seed, args.targets)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.out.with_name(args.out.name + ".tmp")
    tmp.write_text(toml_text(pts, growth, args.agents, args.seed))
    tmp.replace(args.out)
    print(f"wrote {args.out} ({len(pts)} targets, A in [{growth.min():.3f}, {growth.max():.3f}])")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
