"""The pictures of an optimized run: its trajectories (thesis fig. 5.1), the cost J by
iteration, Q_m(t) over the horizon, and the comparison of several methods' runs."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..problem import Problem
from ..results import Result
from . import figures, maps

#: at most this many snapshot curves per agent are drawn (evenly thinned beyond it)
MAX_SNAPSHOTS = 40

_FILES = {"trajectories": "trajectories.png", "cost": "cost.png",
          "uncertainty": "uncertainty.png"}


def _curves(problem: Problem, x: Any, tol: float = 3.0) -> list[np.ndarray] | None:
    """Each agent's path ``(k, 2)`` for public parameters ``x``, cut to its first lap (see
    :func:`_first_lap`); None when ``x`` is absent or does not fit the scenario's families
    (e.g. a baseline that only gives positions)."""
    if x is None:
        return None
    x = np.asarray(x, dtype=float)
    if x.shape != (problem.size,) or not np.all(np.isfinite(x)):
        return None
    try:
        motions = problem.fly(problem.to_internal(x))
    except Exception:  # a degenerate curve must not stop the figure
        return None
    return [_first_lap(m.position, m.lap if m.family.period is not None else None, tol)
            for m in motions]


def _first_lap(position: np.ndarray, lap: np.ndarray | None = None,
               tol: float = 3.0) -> np.ndarray:
    """The path up to its first return to the start (one lap of a repeating path), else all
    of it. ``lap`` (completed periods, periodic families) gives the return exactly; without
    it, the first point back within ``tol`` step lengths of the start, heading the same way
    (``tol`` 0.6 cuts only a path that truly repeats; 3 also a nearly closed one)."""
    position = np.asarray(position, dtype=float)
    if lap is not None:
        done = np.flatnonzero(np.asarray(lap) >= 1)
        return position[: done[0] + 1] if done.size else position
    if len(position) < 3:
        return position
    steps = np.diff(position, axis=0)
    length = np.linalg.norm(steps, axis=1)
    if not np.any(length > 0):
        return position
    tol = tol * float(np.max(length))
    dist = np.linalg.norm(position - position[0], axis=1)
    away = np.flatnonzero(dist > max(4.0 * tol, 10.0 * float(np.max(length))))
    if not away.size:
        return position
    first = steps[0] / (length[0] or 1.0)
    for k in np.flatnonzero(dist[: len(steps)] < tol):
        if k > away[0] and steps[k] @ first > 0.9 * length[k]:
            return position[: k + 1]
    return position


def _pick_snapshots(snapshots: list[tuple[int, np.ndarray]], every: int) -> list:
    chosen = [(int(i), x) for i, x in snapshots if int(i) != 0 and int(i) % every == 0]
    if len(chosen) > MAX_SNAPSHOTS:
        idx = np.unique(np.linspace(0, len(chosen) - 1, MAX_SNAPSHOTS).round().astype(int))
        chosen = [chosen[i] for i in idx]
    return chosen


def plot_trajectories(result: Result, path: str | Path, every: int = 10) -> Path:
    """The thesis' figure 5.1: mission, targets, obstacles, initial curves (dashed), the
    snapshot curves every ``every``-th iteration (thin, light to dark), the final curves
    (thick, one colour per agent) with each start and its sensing disc.

    Without usable parameters (baselines) only ``result.positions`` is drawn."""
    from matplotlib.lines import Line2D

    if every < 1:
        raise ValueError(f"every must be >= 1 (got {every})")
    scn = result.scenario
    w, h = float(scn.mission.width), float(scn.mission.height)
    problem = Problem(scn)
    positions = np.asarray(result.positions, dtype=float)
    # the final paths are cut only where they truly repeat (J is over the whole horizon);
    # the initial and snapshot curves, context only, also where they nearly close
    final = _curves(problem, result.parameters, tol=0.6)
    if final is None or len(final) != positions.shape[0]:
        final = [_first_lap(p, tol=0.6) for p in positions]  # positions only
    radius = [maps.footprint(problem, n) for n in range(len(scn.agents))]

    fig, ax = figures.new_figure()
    handles: list[Any] = []
    maps.draw_world(ax, w, h, scn.mission)
    maps.frame_labels(ax, scn)
    for ob in scn.obstacles:
        ax.add_patch(maps.obstacle_patch(ob, facecolor="0.55", edgecolor="0.3", alpha=0.8,
                                     zorder=2))
    if scn.obstacles:
        handles.append(Line2D([], [], ls="", marker="o", ms=10, mfc="0.55", mec="0.3",
                              label="obstacle"))

    initial = _curves(problem, result.initial_parameters)
    if initial is not None:
        for n, path_n in enumerate(initial):
            ax.plot(path_n[:, 0], path_n[:, 1], ls=(0, (4, 2)), lw=1.1,
                    color=figures.lighten(figures.agent_colour(n), 0.35), zorder=5.5)
        handles.append(Line2D([], [], ls=(0, (4, 2)), lw=1.1, color="0.55", label="initial"))

    shots = []
    if initial is not None:  # the snapshots are in the same families
        for i, x in _pick_snapshots(result.snapshots, every):
            pos = _curves(problem, x)
            if pos is not None:
                shots.append((i, pos))
    for j, (_, pos) in enumerate(shots):
        fade = 0.85 - 0.6 * (j + 1) / len(shots)  # light (early) to dark (late)
        for n, path_n in enumerate(pos):
            ax.plot(path_n[:, 0], path_n[:, 1], lw=0.5,
                    color=figures.lighten(figures.agent_colour(n), fade), zorder=4)
    if shots:
        handles.append(Line2D([], [], lw=0.6, color="0.5",
                              label=f"iterations {shots[0][0]}..{shots[-1][0]}"))

    lanes = maps.lanes(final, max(w, h))
    lw = 1.6 if any(lanes) else 2.2  # paths that share a way are drawn side by side, thinner
    for n, path_n in enumerate(final):
        c = figures.agent_colour(n)
        ax.plot(path_n[:, 0], path_n[:, 1], lw=lw, color=c, zorder=6 + 0.01 * n,
                transform=maps.in_lane(ax, lanes[n], lw), solid_capstyle="butt")
        r = radius[n] if n < len(radius) else None
        if r:
            # a faint footprint at a few points along the path, a clearer one at the start;
            # a camera's sector points the way the agent flies there
            model = problem.sensors[n]
            heading = maps.headings(path_n)
            along = 6 if maps.sector(model) is not None else 4
            for k in np.linspace(0, len(path_n) - 1, along, endpoint=False).astype(int)[1:]:
                ax.add_patch(maps.footprint_patch(model, path_n[k], heading[k], r,
                                              facecolor=(*c, 0.05), edgecolor=(*c, 0.45),
                                              lw=0.7, ls=":", zorder=5))
            ax.add_patch(maps.footprint_patch(model, path_n[0], heading[0], r,
                                          facecolor=(*c, 0.15), edgecolor=c, lw=1.0,
                                          zorder=5))
        ax.plot(*path_n[0], marker="o", ms=8, mfc=c, mec="black", mew=1.0, zorder=8)
        handles.append(Line2D([], [], lw=lw, color=c, marker="o", ms=6, mec="black",
                              label=f"{figures.agent_label(n)} (start)"))
    if any(r for r in radius):
        cameras = [maps.sector(m) for m in problem.sensors]
        if any(a is None for a in cameras):
            handles += figures.disc_handles()
        alphas = [a for a in cameras if a is not None]
        if alphas:
            handles += figures.sector_handles(alphas[0])
    if any(lanes):
        ax.text(0.01, 0.995, "agents on a shared path are drawn side by side",
                transform=ax.transAxes, ha="left", va="top", fontsize=7, color="0.35")

    tg = scn.target_positions
    if maps.plot_target_paths(ax, scn, lw=0.6):
        handles.insert(0, Line2D([], [], lw=0.6, color="black", label="target path"))
    ax.plot(tg[:, 0], tg[:, 1], ls="", marker="o", ms=4.5, color="black", zorder=7)
    handles.insert(0, Line2D([], [], ls="", marker="o", ms=4.5, color="black",
                             label="target (start)" if scn.moving_targets else "target"))
    ax.set_title(figures.title(result), fontsize=10)
    fig.legend(handles=handles, loc="outside lower center", ncol=min(3, len(handles)),
               fontsize="small", frameon=False, handler_map=figures.legend_map())
    return figures.save_figure(fig, path)


def plot_cost(result: Result, path: str | Path) -> Path:
    """The cost J against the iteration (log scale when it spans more than a decade), with
    the initial and final J marked."""
    fig, ax = figures.new_figure()
    it = np.array([h.get("iteration", i) for i, h in enumerate(result.history)], dtype=float)
    cost = np.array([h.get("cost", np.nan) for h in result.history], dtype=float)
    cost = np.where(np.isfinite(cost), cost, np.nan)
    if it.size:
        ax.plot(it, cost, lw=1.5, color="C0", marker="." if it.size <= 60 else None,
                label="J")
        bad = np.array([h.get("feasible", True) is False for h in result.history])
        if bad.any():
            ax.plot(it[bad], cost[bad], ls="", marker="x", color="C3", label="outside mission")
        stages = [h.get("stage", "") for h in result.history]
        for i in range(1, len(stages)):
            if stages[i] != stages[i - 1]:
                ax.axvline(it[i], color="0.7", lw=0.8, ls=":")
    else:
        ax.text(0.5, 0.5, "no iteration history", transform=ax.transAxes, ha="center",
                color="0.4")
    ax.axhline(result.initial_cost, color="0.5", ls="--", lw=0.9,
               label=f"initial J = {result.initial_cost:.4g}")
    ax.axhline(result.cost, color="C1", ls="--", lw=0.9, label=f"final J = {result.cost:.4g}")
    values = np.concatenate([cost[np.isfinite(cost)], [result.initial_cost, result.cost]])
    values = values[np.isfinite(values)]
    if values.size and values.min() > 0 and values.max() / values.min() > 10.0:
        ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("J")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize="small")
    ax.set_title(figures.title(result), fontsize=10)
    return figures.save_figure(fig, path)


def plot_uncertainty(result: Result, path: str | Path) -> Path:
    """Each target's Q_m(t) over the horizon for the final trajectories (thin lines) and the
    mean over the targets (thick), computed from ``result.positions`` alone."""
    problem = Problem(result.scenario)
    Q = problem.sensing().replace(time_step=float(result.time_step)).history(result.positions)
    t = np.arange(Q.shape[0]) * float(result.time_step)
    stride = max(1, -(-Q.shape[0] // 3000))  # a 600-pixel plot needs no more points
    keep = np.r_[np.arange(0, Q.shape[0], stride), Q.shape[0] - 1] if Q.shape[0] else []
    t, Q = t[keep], Q[keep]
    fig, ax = figures.new_figure()
    if Q.shape[1]:
        ax.plot(t, Q, lw=0.6, color="C0", alpha=0.45)
        ax.plot(t, Q.mean(axis=1), lw=2.2, color="black", label="mean over targets")
        ax.plot([], [], lw=0.6, color="C0", alpha=0.6, label=f"Q_m(t), {Q.shape[1]} targets")
        ax.legend(fontsize="small", loc="upper right")
    ax.set_xlim(t[0], t[-1] if t.size > 1 else 1.0)
    ax.set_ylim(bottom=0.0)
    ax.set_xlabel("t")
    ax.set_ylabel("Q")
    ax.grid(True, alpha=0.3)
    T = float(result.scenario.mission.horizon)
    ax.set_title(f"{result.scenario.name}: {result.method}\n"
                 f"J = {result.cost:.4g}, J/T = {result.cost / T:.4g}", fontsize=10)
    return figures.save_figure(fig, path)


def write_run_plots(result: Result, out_dir: str | Path) -> dict[str, Path]:
    """Write ``trajectories.png``, ``cost.png`` and ``uncertainty.png`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return {
        "trajectories": plot_trajectories(result, out / _FILES["trajectories"]),
        "cost": plot_cost(result, out / _FILES["cost"]),
        "uncertainty": plot_uncertainty(result, out / _FILES["uncertainty"]),
    }


def plot_convergence(results: dict[str, Result], path: str | Path) -> Path:
    """Cost J against iteration for every method on one plot (the thesis' comparison);
    methods without iterations (baselines) are horizontal lines."""
    fig, ax = figures.new_figure((7.0, 4.5))
    longest = max((len(r.history) for r in results.values()), default=1)
    styles = ("-", "-.", ":")
    for i, (name, res) in enumerate(results.items()):
        colour = f"C{i % 10}"
        if len(res.history) > 1:
            it = [h["iteration"] for h in res.history]
            ax.plot(it, [h["cost"] for h in res.history], color=colour, lw=1.4,
                    ls=styles[(i // 10) % len(styles)], label=name)
        else:
            ax.axhline(res.cost, color=colour, lw=1.2, ls="--", label=f"{name} (baseline)")
    ax.set_xlim(0, max(1, longest - 1))
    costs = [h["cost"] for r in results.values() for h in r.history] + \
        [r.cost for r in results.values()]
    positive = [c for c in costs if c > 0]
    if positive and max(positive) / min(positive) > 10:
        ax.set_yscale("log")
    ax.set_xlabel("iteration")
    ax.set_ylabel("J")
    ax.set_title(f"{next(iter(results.values())).scenario.name}: cost against iteration",
                 fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize="x-small", ncol=2, frameon=False)
    return figures.save_figure(fig, path)


def plot_comparison_trajectories(results: dict[str, Result], path: str | Path) -> Path:
    """Each method's final trajectories, side by side, with targets and obstacles."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n = len(results)
    cols = min(4, n)
    rows = -(-n // cols)
    fig = Figure(figsize=(3.0 * cols, 3.1 * rows), dpi=figures.DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_axis_off()
    for ax, (name, res) in zip(axes.ravel(), results.items(), strict=False):
        scn = res.scenario
        w, h = float(scn.mission.width), float(scn.mission.height)
        maps.draw_area(ax, scn.mission, lw=0.8)
        for ob in scn.obstacles:
            ax.add_patch(maps.obstacle_patch(ob, facecolor="0.55", edgecolor="0.3"))
        paths = [_first_lap(pos, tol=0.6) for pos in np.asarray(res.positions)]
        problem = Problem(scn)
        for k, (path_k, lane) in enumerate(zip(paths, maps.lanes(paths, max(w, h)), strict=True)):
            c = figures.agent_colour(k)
            ax.plot(path_k[:, 0], path_k[:, 1], lw=1.2, color=c,
                    transform=maps.in_lane(ax, lane, 1.2), solid_capstyle="butt")
            if len(path_k) and k < len(problem.sensors):  # the footprint at the start
                ax.add_patch(maps.footprint_patch(problem.sensors[k], path_k[0],
                                              maps.headings(path_k)[0], maps.footprint(problem, k),
                                              facecolor=(*c, 0.12), edgecolor=c, lw=0.6))
        tg = scn.target_positions
        maps.plot_target_paths(ax, scn, lw=0.4)
        ax.plot(tg[:, 0], tg[:, 1], ls="", marker="o", ms=2.5, color="black")
        ax.set_xlim(-0.03 * w, 1.03 * w)
        ax.set_ylim(-0.03 * h, 1.03 * h)
        ax.set_aspect("equal")
        ax.set_axis_off()
        flag = "" if res.feasible else " (infeasible)"
        ax.set_title(f"{name}\nJ = {res.cost:.4g}{flag}", fontsize=8)
    return figures.save_figure(fig, path)
