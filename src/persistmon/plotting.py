"""Figures of a run: the trajectories (thesis fig. 5.1), the cost J by iteration, and Q_m(t).

The only module that imports matplotlib, and only inside its functions, so ``import persistmon``
stays light. Figures are drawn on a bare :class:`matplotlib.figure.Figure` with the Agg canvas
(no pyplot, no global backend switch) and written atomically by :func:`save_figure`.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .problem import Problem
from .results import Result
from .uncertainty import uncertainty_history

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure

#: figure size (inches) and resolution: small PNGs
FIGSIZE = (6.0, 6.0)
DPI = 100
#: at most this many snapshot curves per agent are drawn (evenly thinned beyond it)
MAX_SNAPSHOTS = 40

_FILES = {"trajectories": "trajectories.png", "cost": "cost.png",
          "uncertainty": "uncertainty.png"}


def _new_figure(figsize: tuple[float, float] = FIGSIZE) -> tuple[Figure, Axes]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=figsize, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig, fig.add_subplot()


def save_figure(fig: Figure, path: str | Path) -> Path:
    """Write ``fig`` to ``path`` atomically: render to a temporary file in the same folder
    (``.name.XXXX.tmp.png``, same suffix) and rename it into place; the temporary file is
    removed on error. The format follows the suffix (PNG without one)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fmt = path.suffix[1:].lower() or "png"
    tmp = path.with_name(f".{path.stem}.{secrets.token_hex(4)}.tmp.{fmt}")
    # os.open (not mkstemp) so the file gets the usual umask permissions, not 0600
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
    try:
        with os.fdopen(fd, "wb") as fh:
            fig.savefig(fh, format=fmt, dpi=DPI)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


# -- helpers ---------------------------------------------------------------------------------

def _agent_colour(n: int) -> tuple[float, float, float]:
    from matplotlib.colors import to_rgb

    return to_rgb(f"C{n % 10}")


def agent_label(n: int) -> str:
    """Agent ``n``'s name in the figures: the prefix of its parameters (``agent0.ax_1``)."""
    return f"agent{n}"


#: a path lying within this fraction of the mission's size of another's, for at least
#: :data:`SHARED_FRACTION` of its points, is drawn beside it (a lane each)
SHARED_DISTANCE = 0.01
SHARED_FRACTION = 0.5


def _lanes(paths: list[np.ndarray], size: float) -> list[int]:
    """A lane number per agent: 0 for a path of its own, else the agent's place among those
    that share its path (a lawnmower or one tour flown by several), centred on 0 (-1, 1 for
    two agents; -1, 0, 1 for three), so that each can be drawn beside the others."""
    tol = SHARED_DISTANCE * size
    pts = [np.asarray(p, dtype=float)[:: max(1, len(p) // 400)] for p in paths]

    def shares(a: int, b: int) -> bool:
        if not (len(pts[a]) and len(pts[b])):
            return False
        d = np.linalg.norm(pts[a][:, None, :] - pts[b][None, :, :], axis=2).min(axis=1)
        return bool(np.mean(d <= tol) >= SHARED_FRACTION)

    group = list(range(len(paths)))  # each agent's group: the first agent it shares with
    for a in range(len(paths)):
        for b in range(a):
            if group[b] == b and (shares(a, b) or shares(b, a)):
                group[a] = b
                break
    lanes = [0] * len(paths)
    for g in set(group):
        members = [a for a in range(len(paths)) if group[a] == g]
        if len(members) > 1:
            for j, a in enumerate(members):
                lanes[a] = 2 * j - (len(members) - 1)  # even spacing, in half-lanes
    return lanes


def _in_lane(ax: Axes, lane: int, width: float) -> Any:
    """The data transform moved ``lane`` half-lanes of ``width`` points along the diagonal,
    so paths that coincide run side by side (horizontal and vertical legs both part)."""
    from matplotlib.transforms import offset_copy

    if lane == 0:
        return ax.transData
    shift = 0.5 * lane * width  # lanes -1 and 1 part by one line width
    return offset_copy(ax.transData, fig=ax.figure, x=shift, y=-shift, units="points")


def _disc_handles(colour: Any = "0.35") -> list[Any]:
    """Legend entries for the sensing discs: solid at the start, dotted along the path."""
    from matplotlib.patches import Circle

    start = Circle((0, 0), 1.0, facecolor=(0.5, 0.5, 0.5, 0.15), edgecolor=colour, lw=1.0,
                   label="sensing disc (start)")
    along = Circle((0, 0), 1.0, facecolor=(0.5, 0.5, 0.5, 0.05), edgecolor=colour, lw=0.9,
                   ls=":", label="sensing disc (on the path)")
    return [start, along]


def _sector_handles(alpha: float, colour: Any = "0.35") -> list[Any]:
    """Legend entries for the cameras' footprints (a sector of half-angle ``alpha`` along the
    direction of travel): solid at the start, dotted along the path."""
    from matplotlib.patches import Wedge

    start = Wedge((0, 0), 1.0, -alpha, alpha, facecolor=(0.5, 0.5, 0.5, 0.15),
                  edgecolor=colour, lw=1.0, label="camera sector (start)")
    along = Wedge((0, 0), 1.0, -alpha, alpha, facecolor=(0.5, 0.5, 0.5, 0.05),
                  edgecolor=colour, lw=0.9, ls=":", label="camera sector (on the path)")
    return [start, along]


def _legend_map() -> dict[type, Any]:
    """Draw a Circle legend entry as a circle and a Wedge as a sector (pointing right), not
    as the default rectangle."""
    from matplotlib.legend_handler import HandlerPatch
    from matplotlib.patches import Circle, Wedge

    def circle(legend, orig_handle, xdescent, ydescent, width, height, fontsize):
        r = 0.5 * min(width, 1.6 * height)
        return Circle((0.5 * width - xdescent, 0.5 * height - ydescent), r)

    def sector(legend, orig_handle, xdescent, ydescent, width, height, fontsize):
        r = min(width, 1.6 * height)
        return Wedge((0.5 * (width - r) - xdescent, 0.5 * height - ydescent), r,
                     orig_handle.theta1, orig_handle.theta2)

    return {Circle: HandlerPatch(patch_func=circle), Wedge: HandlerPatch(patch_func=sector)}


def _lighten(rgb: tuple[float, float, float], amount: float) -> tuple[float, float, float]:
    """Mix ``rgb`` with white: ``amount`` 0 keeps the colour, 1 gives white."""
    c = np.asarray(rgb)
    return tuple(float(v) for v in c + (1.0 - c) * amount)



def _footprint(problem: Problem, n: int) -> float:
    """The radius of agent ``n``'s footprint disc: where its detection model's support ends
    (for a model of unbounded support, its sensing radius), at most twice the mission's
    diagonal: a larger disc covers the whole picture all the same, and matplotlib takes
    minutes to clip a circle of radius 1e90."""
    r = float(problem.radius[n])
    reach = problem.sensors[n].support(r)
    m = problem.scenario.mission
    return min(r if reach is None else float(reach), 2.0 * float(np.hypot(m.width, m.height)))


def _sector(model: Any) -> float | None:
    """A camera's half-angle alpha in degrees (its footprint is the sector of +-alpha about
    its heading), or None for a model that sees all around (a disc)."""
    alpha = getattr(model, "half_angle", None)
    if not getattr(model, "uses_heading", False) or alpha is None or float(alpha) >= 180.0:
        return None
    return float(alpha)


def _headings(path: np.ndarray) -> np.ndarray:
    """The direction of travel at each point of ``path`` ``(k, 2)`` as an angle in degrees
    (from +x, counter-clockwise): central differences, one-sided at the ends; where the
    agent stands still, the last direction it had (0 before it ever moved)."""
    path = np.asarray(path, dtype=float)
    if len(path) < 2:
        return np.zeros(len(path))
    d = np.gradient(path, axis=0)
    moving = np.hypot(d[:, 0], d[:, 1]) > 0
    angle = np.degrees(np.arctan2(d[:, 1], d[:, 0]))
    last = np.maximum.accumulate(np.where(moving, np.arange(len(path)), -1))
    return np.where(last >= 0, angle[np.maximum(last, 0)], 0.0)


def _footprint_patch(model: Any, centre: Any, heading: float, radius: float,
                     **style: Any) -> Any:
    """Agent's footprint: a disc of ``radius`` about ``centre``, or for a camera the sector
    of its half-angle about ``heading`` (degrees)."""
    from matplotlib.patches import Circle, Wedge

    alpha = _sector(model)
    if alpha is None:
        return Circle(tuple(centre), radius, **style)
    return Wedge(tuple(centre), radius, heading - alpha, heading + alpha, **style)


def _aim(patch: Any, centre: Any, heading: float) -> None:
    """Move a footprint of :func:`_footprint_patch` to ``centre``, a sector along ``heading``."""
    from matplotlib.patches import Wedge

    if isinstance(patch, Wedge):
        alpha = 0.5 * (patch.theta2 - patch.theta1)
        patch.set_center(tuple(centre))
        patch.set_theta1(heading - alpha)
        patch.set_theta2(heading + alpha)
    else:
        patch.center = tuple(centre)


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


def _title(result: Result) -> str:
    return (f"{result.scenario.name}: {result.method}\n"
            f"initial J = {result.initial_cost:.4g}, final J = {result.cost:.4g}")


# -- figures ---------------------------------------------------------------------------------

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
    radius = [_footprint(problem, n) for n in range(len(scn.agents))]

    fig, ax = _new_figure()
    handles: list[Any] = []
    _draw_world(ax, w, h, scn.mission)
    _frame_labels(ax, scn)
    for ob in scn.obstacles:
        ax.add_patch(_obstacle_patch(ob, facecolor="0.55", edgecolor="0.3", alpha=0.8,
                                     zorder=2))
    if scn.obstacles:
        handles.append(Line2D([], [], ls="", marker="o", ms=10, mfc="0.55", mec="0.3",
                              label="obstacle"))

    initial = _curves(problem, result.initial_parameters)
    if initial is not None:
        for n, path_n in enumerate(initial):
            ax.plot(path_n[:, 0], path_n[:, 1], ls=(0, (4, 2)), lw=1.1,
                    color=_lighten(_agent_colour(n), 0.35), zorder=5.5)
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
                    color=_lighten(_agent_colour(n), fade), zorder=4)
    if shots:
        handles.append(Line2D([], [], lw=0.6, color="0.5",
                              label=f"iterations {shots[0][0]}..{shots[-1][0]}"))

    lanes = _lanes(final, max(w, h))
    lw = 1.6 if any(lanes) else 2.2  # paths that share a way are drawn side by side, thinner
    for n, path_n in enumerate(final):
        c = _agent_colour(n)
        ax.plot(path_n[:, 0], path_n[:, 1], lw=lw, color=c, zorder=6 + 0.01 * n,
                transform=_in_lane(ax, lanes[n], lw), solid_capstyle="butt")
        r = radius[n] if n < len(radius) else None
        if r:
            # a faint footprint at a few points along the path, a clearer one at the start;
            # a camera's sector points the way the agent flies there
            model = problem.sensors[n]
            heading = _headings(path_n)
            along = 6 if _sector(model) is not None else 4
            for k in np.linspace(0, len(path_n) - 1, along, endpoint=False).astype(int)[1:]:
                ax.add_patch(_footprint_patch(model, path_n[k], heading[k], r,
                                              facecolor=(*c, 0.05), edgecolor=(*c, 0.45),
                                              lw=0.7, ls=":", zorder=5))
            ax.add_patch(_footprint_patch(model, path_n[0], heading[0], r,
                                          facecolor=(*c, 0.15), edgecolor=c, lw=1.0,
                                          zorder=5))
        ax.plot(*path_n[0], marker="o", ms=8, mfc=c, mec="black", mew=1.0, zorder=8)
        handles.append(Line2D([], [], lw=lw, color=c, marker="o", ms=6, mec="black",
                              label=f"{agent_label(n)} (start)"))
    if any(r for r in radius):
        cameras = [_sector(m) for m in problem.sensors]
        if any(a is None for a in cameras):
            handles += _disc_handles()
        alphas = [a for a in cameras if a is not None]
        if alphas:
            handles += _sector_handles(alphas[0])
    if any(lanes):
        ax.text(0.01, 0.995, "agents on a shared path are drawn side by side",
                transform=ax.transAxes, ha="left", va="top", fontsize=7, color="0.35")

    tg = scn.target_positions
    if _plot_target_paths(ax, scn, lw=0.6):
        handles.insert(0, Line2D([], [], lw=0.6, color="black", label="target path"))
    ax.plot(tg[:, 0], tg[:, 1], ls="", marker="o", ms=4.5, color="black", zorder=7)
    handles.insert(0, Line2D([], [], ls="", marker="o", ms=4.5, color="black",
                             label="target (start)" if scn.moving_targets else "target"))
    ax.set_title(_title(result), fontsize=10)
    fig.legend(handles=handles, loc="outside lower center", ncol=min(3, len(handles)),
               fontsize="small", frameon=False, handler_map=_legend_map())
    return save_figure(fig, path)


def _plot_target_paths(ax, scn, lw: float) -> bool:
    """The moving targets' paths over the horizon as thin lines; whether there were any."""
    if not scn.moving_targets:
        return False
    m = scn.mission
    track = scn.target_positions_at(np.arange(m.steps + 1) * m.time_step)  # (K+1, M, 2)
    for i, target in enumerate(scn.targets):
        if target.motion is not None:
            ax.plot(track[:, i, 0], track[:, i, 1], lw=lw, color="black", alpha=0.7, zorder=6.5)
    return True


def plot_cost(result: Result, path: str | Path) -> Path:
    """The cost J against the iteration (log scale when it spans more than a decade), with
    the initial and final J marked."""
    fig, ax = _new_figure()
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
    ax.set_title(_title(result), fontsize=10)
    return save_figure(fig, path)


def plot_uncertainty(result: Result, path: str | Path) -> Path:
    """Each target's Q_m(t) over the horizon for the final trajectories (thin lines) and the
    mean over the targets (thick), computed from ``result.positions`` alone."""
    problem = Problem(result.scenario)
    args, kw = problem.sensing()
    Q = uncertainty_history(result.positions, *args[:-1], result.time_step, **kw)
    t = np.arange(Q.shape[0]) * float(result.time_step)
    stride = max(1, -(-Q.shape[0] // 3000))  # a 600-pixel plot needs no more points
    keep = np.r_[np.arange(0, Q.shape[0], stride), Q.shape[0] - 1] if Q.shape[0] else []
    t, Q = t[keep], Q[keep]
    fig, ax = _new_figure()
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
    return save_figure(fig, path)


def write_run_plots(result: Result, out_dir: str | Path) -> dict[str, Path]:
    """Write ``trajectories.png``, ``cost.png`` and ``uncertainty.png`` into ``out_dir``."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    return {
        "trajectories": plot_trajectories(result, out / _FILES["trajectories"]),
        "cost": plot_cost(result, out / _FILES["cost"]),
        "uncertainty": plot_uncertainty(result, out / _FILES["uncertainty"]),
    }


__all__ = ["agent_label", "plot_cost", "plot_trajectories", "plot_uncertainty", "plot_waypoints",
           "save_figure",
           "write_run_plots"]


# -- comparisons ---------------------------------------------------------------------------

def plot_convergence(results: dict[str, Result], path: str | Path) -> Path:
    """Cost J against iteration for every method on one plot (the thesis' comparison);
    methods without iterations (baselines) are horizontal lines."""
    fig, ax = _new_figure((7.0, 4.5))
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
    return save_figure(fig, path)


def plot_comparison_trajectories(results: dict[str, Result], path: str | Path) -> Path:
    """Each method's final trajectories, side by side, with targets and obstacles."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    n = len(results)
    cols = min(4, n)
    rows = -(-n // cols)
    fig = Figure(figsize=(3.0 * cols, 3.1 * rows), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(rows, cols, squeeze=False)
    for ax in axes.ravel()[n:]:
        ax.set_axis_off()
    for ax, (name, res) in zip(axes.ravel(), results.items(), strict=False):
        scn = res.scenario
        w, h = float(scn.mission.width), float(scn.mission.height)
        _draw_area(ax, scn.mission, lw=0.8)
        for ob in scn.obstacles:
            ax.add_patch(_obstacle_patch(ob, facecolor="0.55", edgecolor="0.3"))
        paths = [_first_lap(pos, tol=0.6) for pos in np.asarray(res.positions)]
        problem = Problem(scn)
        for k, (path_k, lane) in enumerate(zip(paths, _lanes(paths, max(w, h)), strict=True)):
            c = _agent_colour(k)
            ax.plot(path_k[:, 0], path_k[:, 1], lw=1.2, color=c,
                    transform=_in_lane(ax, lane, 1.2), solid_capstyle="butt")
            if len(path_k) and k < len(problem.sensors):  # the footprint at the start
                ax.add_patch(_footprint_patch(problem.sensors[k], path_k[0],
                                              _headings(path_k)[0], _footprint(problem, k),
                                              facecolor=(*c, 0.12), edgecolor=c, lw=0.6))
        tg = scn.target_positions
        _plot_target_paths(ax, scn, lw=0.4)
        ax.plot(tg[:, 0], tg[:, 1], ls="", marker="o", ms=2.5, color="black")
        ax.set_xlim(-0.03 * w, 1.03 * w)
        ax.set_ylim(-0.03 * h, 1.03 * h)
        ax.set_aspect("equal")
        ax.set_axis_off()
        flag = "" if res.feasible else " (infeasible)"
        ax.set_title(f"{name}\nJ = {res.cost:.4g}{flag}", fontsize=8)
    return save_figure(fig, path)


# -- closed-loop missions and animations ---------------------------------------------------

def _discovery_steps(result: Result) -> tuple[dict[int, int], dict[int, int]]:
    """Step at which each hidden target / obstacle was discovered (from ``result.events``)."""
    targets: dict[int, int] = {}
    obstacles: dict[int, int] = {}
    for d in result.events.get("discoveries", []):
        if d.get("kind") == "target":
            targets.setdefault(int(d["index"]), int(d["step"]))
        elif d.get("kind") == "obstacle":
            obstacles.setdefault(int(d["index"]), int(d["step"]))
    return targets, obstacles


def _draw_area(ax, mission, lw: float = 1.0) -> None:
    """The mission's area: its rectangle, or its boundary polygon with its holes (shaded)."""
    from matplotlib.patches import Polygon, Rectangle

    if getattr(mission, "boundary", None) is None:
        ax.add_patch(Rectangle((0.0, 0.0), float(mission.width), float(mission.height),
                               fill=False, edgecolor="black", lw=lw, zorder=1))
        return
    ax.add_patch(Polygon(np.asarray(mission.boundary, dtype=float), closed=True, fill=False,
                         edgecolor="black", lw=lw, zorder=1))
    for hole in mission.holes:
        ax.add_patch(Polygon(np.asarray(hole, dtype=float), closed=True,
                             facecolor=(0.72, 0.82, 0.92), edgecolor="black", lw=0.8 * lw,
                             hatch="//", zorder=1.5))


def _obstacle_patch(ob, **style) -> Any:
    """One obstacle as a patch: its polygon, or its disc."""
    from matplotlib.patches import Circle, Polygon

    if getattr(ob, "polygon", None) is not None:
        return Polygon(np.asarray(ob.polygon, dtype=float), closed=True, **style)
    return Circle((ob.x, ob.y), ob.radius, **style)


def _draw_world(ax, w: float, h: float, mission=None) -> None:
    """The mission's area (:func:`_draw_area`; the ``w x h`` rectangle without a
    ``mission``), with a margin around it, equal axes."""
    from types import SimpleNamespace

    _draw_area(ax, mission if mission is not None else SimpleNamespace(width=w, height=h))
    margin = 0.05 * max(w, h)
    ax.set_xlim(-margin, w + margin)
    ax.set_ylim(-margin, h + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")


def _frame_labels(ax, scenario) -> None:
    """Axis labels that say what the planning frame's metres are when they are not the
    scenario's own coordinates (a geographic or shifted scenario)."""
    desc = scenario.frame.describe()
    if desc.get("kind") == "geographic":
        ax.set_xlabel("x (m, local frame)")
        ax.set_ylabel("y (m, local frame)")
    elif desc.get("kind") == "shift":
        ox, oy = desc["origin"]
        ax.set_xlabel(f"x - {ox:g}")
        ax.set_ylabel(f"y - {oy:g}")


def plot_flown(result: Result, path: str | Path) -> Path:
    """A closed-loop mission (:func:`persistmon.simulate`): the flown paths, the points where
    the agents re-planned (numbered), known targets (filled) and hidden ones (open: their
    discovery time next to them), obstacles (hidden ones dashed)."""
    from matplotlib.lines import Line2D

    scn = result.scenario
    w, h = float(scn.mission.width), float(scn.mission.height)
    pos = np.asarray(result.positions, dtype=float)
    dt = float(result.time_step)
    found_t, found_o = _discovery_steps(result)
    fig, ax = _new_figure()
    _draw_world(ax, w, h, scn.mission)
    _frame_labels(ax, scn)
    handles: list[Any] = [Line2D([], [], ls="", marker="o", ms=5, color="black",
                                 label="target (known)")]
    for j, ob in enumerate(scn.obstacles):
        hidden = not ob.known
        ax.add_patch(_obstacle_patch(ob, facecolor="0.55" if not hidden else "0.8",
                                     edgecolor="0.3", ls="--" if hidden else "-", alpha=0.8,
                                     zorder=2))
        if hidden and j in found_o:
            ax.annotate(f"found t={found_o[j] * dt:.3g}", (ob.x, ob.y + ob.radius), fontsize=7,
                        ha="center", va="bottom", color="0.25", zorder=9)
    lanes = _lanes(list(pos), max(w, h))
    problem = Problem(scn)
    for n in range(pos.shape[0]):
        c = _agent_colour(n)
        ax.plot(pos[n, :, 0], pos[n, :, 1], lw=0.9, color=c, alpha=0.8, zorder=5,
                transform=_in_lane(ax, lanes[n], 0.9))
        if n < len(problem.sensors):  # the footprint at the start (a camera's along its way)
            ax.add_patch(_footprint_patch(problem.sensors[n], pos[n, 0],
                                          _headings(pos[n])[0], _footprint(problem, n),
                                          facecolor=(*c, 0.12), edgecolor=c, lw=0.8,
                                          zorder=4))
        ax.plot(*pos[n, 0], marker="o", ms=8, mfc=c, mec="black", mew=1.0, zorder=8)
        handles.append(Line2D([], [], lw=1.5, color=c, marker="o", ms=6, mec="black",
                              label=f"{agent_label(n)} flown (start)"))
    replans = result.events.get("replans", [])
    for i, r in enumerate(replans):
        k = int(r["step"])
        for n in range(pos.shape[0]):
            ax.plot(*pos[n, k], marker="X", ms=8, mfc="white", mec="C3", mew=1.3, zorder=9)
            if n == 0:
                ax.annotate(str(i + 1), pos[n, k], textcoords="offset points", xytext=(4, 4),
                            fontsize=7, color="C3", zorder=10)
    if replans:
        handles.append(Line2D([], [], ls="", marker="X", ms=8, mfc="white", mec="C3",
                              label=f"re-plan ({len(replans)})"))
    if scn.moving_targets:
        track = scn.target_positions_at(np.arange(pos.shape[1]) * dt)
        for m, t in enumerate(scn.targets):
            if t.motion is not None:
                ax.plot(track[:, m, 0], track[:, m, 1], lw=0.6, color="0.45", zorder=3)
    for m, t in enumerate(scn.targets):
        if t.known:
            ax.plot(t.x, t.y, ls="", marker="o", ms=5, color="black", zorder=7)
        else:
            ax.plot(t.x, t.y, ls="", marker="o", ms=6, mfc="white", mec="black", zorder=7)
            label = f"t={found_t[m] * dt:.3g}" if m in found_t else "never found"
            ax.annotate(label, (t.x, t.y), textcoords="offset points", xytext=(5, -9),
                        fontsize=7, color="0.25", zorder=9)
    if any(not t.known for t in scn.targets):
        handles.append(Line2D([], [], ls="", marker="o", ms=6, mfc="white", mec="black",
                              label="target (hidden)"))
    if result.method == "simulate":
        title = (f"{scn.name}: closed loop, {len(replans)} re-plan(s)\n"
                 f"first plan J = {result.initial_cost:.4g} (not re-planned), "
                 f"flown J = {result.cost:.4g}")
    else:
        title = _title(result)
    ax.set_title(title, fontsize=10)
    fig.legend(handles=handles, loc="outside lower center", ncol=min(3, len(handles)),
               fontsize="small", frameon=False)
    return save_figure(fig, path)


#: animation defaults: frames, frames per second, trail length (fraction of the horizon)
GIF_FRAMES = 120
GIF_FPS = 12
TRAIL = 0.05


def animate(result: Result, path: str | Path, frames: int = GIF_FRAMES,
            fps: int = GIF_FPS) -> Path:
    """An animated GIF of the mission: agents with their footprints (a sensing disc, or a
    camera's sector turning with the agent's direction of travel) and a short trail,
    targets coloured by their current uncertainty Q_m(t), hidden targets drawn open until
    found, hidden obstacles appearing when found. Written atomically."""
    from matplotlib.animation import PillowWriter

    if frames < 2:
        raise ValueError(f"frames must be >= 2 (got {frames})")
    fig, steps, draw, _ = _mission_frames(result, frames)

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.stem}.{secrets.token_hex(4)}.tmp.gif")
    try:
        writer = PillowWriter(fps=fps)
        with writer.saving(fig, str(tmp), dpi=80):
            for k in steps:
                draw(int(k))
                writer.grab_frame()
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def _mission_frames(result: Result, frames: int) -> tuple[Figure, np.ndarray, Any, list]:
    """:func:`animate`'s figure, the steps it shows, ``draw(k)`` that sets the figure to step
    ``k``, and each agent's footprint patch."""

    scn = result.scenario
    w, h = float(scn.mission.width), float(scn.mission.height)
    pos = np.asarray(result.positions, dtype=float)
    dt = float(result.time_step)
    problem = Problem(scn)
    args, kw = problem.sensing()
    Q = uncertainty_history(pos, *args[:-1], dt, **kw)
    K = pos.shape[1] - 1
    steps = np.unique(np.linspace(0, K, frames).round().astype(int))
    trail = max(1, int(TRAIL * K))
    found_t, found_o = _discovery_steps(result)
    replan_steps = [int(r["step"]) for r in result.events.get("replans", [])]
    tg = scn.target_positions
    track = scn.target_positions_at(np.arange(K + 1) * dt) if scn.moving_targets else None
    qmax = float(np.max(Q)) if Q.size and np.max(Q) > 0 else 1.0

    fig, ax = _new_figure((5.0, 5.0))
    _draw_world(ax, w, h, scn.mission)
    _frame_labels(ax, scn)
    obstacle_patches = []
    for ob in scn.obstacles:
        patch = _obstacle_patch(ob, facecolor="0.55", edgecolor="0.3", alpha=0.85, zorder=2,
                                visible=ob.known)
        ax.add_patch(patch)
        obstacle_patches.append(patch)
    scat = ax.scatter(tg[:, 0], tg[:, 1], c=Q[0], cmap="plasma", vmin=0.0, vmax=qmax, s=36,
                      edgecolors="black", linewidths=0.6, zorder=7)
    fig.colorbar(scat, ax=ax, shrink=0.8, label="Q (uncertainty)")
    hollow = ax.scatter(np.zeros(0), np.zeros(0), s=36, facecolors="white", edgecolors="black",
                        linewidths=0.6, zorder=7.5)
    hidden = np.array([not t.known for t in scn.targets], dtype=bool)
    discs, trails, dots = [], [], []
    headings = [_headings(pos[n]) for n in range(pos.shape[0])]
    for n in range(len(scn.agents)):
        c = _agent_colour(n)
        disc = _footprint_patch(problem.sensors[n], pos[n, 0], headings[n][0],
                                _footprint(problem, n), facecolor=(*c, 0.12), edgecolor=c,
                                lw=1.0, zorder=5)
        ax.add_patch(disc)
        discs.append(disc)
        trails.append(ax.plot([], [], lw=1.2, color=c, zorder=6)[0])
        dots.append(ax.plot([], [], marker="o", ms=7, mfc=c, mec="black", zorder=8)[0])
    label = ax.set_title("", fontsize=10)

    def draw(k: int) -> None:
        for n in range(pos.shape[0]):
            _aim(discs[n], pos[n, k], headings[n][k])
            seg = pos[n, max(0, k - trail):k + 1]
            trails[n].set_data(seg[:, 0], seg[:, 1])
            dots[n].set_data([pos[n, k, 0]], [pos[n, k, 1]])
        if track is not None:
            scat.set_offsets(track[k])
        scat.set_array(Q[k])
        # a hidden target is drawn open (white, on top) until found
        unseen = hidden & np.array([found_t.get(m, K + 1) > k for m in range(len(tg))])
        here = track[k] if track is not None else tg
        hollow.set_offsets(here[unseen] if unseen.any() else np.zeros((0, 2)))
        for j, patch in enumerate(obstacle_patches):
            patch.set_visible(scn.obstacles[j].known or found_o.get(j, K + 1) <= k)
        n_replans = sum(1 for s in replan_steps if s <= k)
        label.set_text(f"{scn.name}: t = {k * dt:.1f} / {K * dt:g}"
                       + (f", {n_replans} re-plan(s)" if replan_steps else "")
                       + f"\nmean Q = {Q[k].mean():.3g}")

    return fig, steps, draw, discs


def plot_waypoints(result: Result, plan: Any, path: str | Path) -> Path:
    """The exported waypoints (:func:`persistmon.export.plan_from_result`'s ``plan``) over the
    plan they were decimated from, on the map: in longitude and latitude for a geographic
    scenario (or one placed with an origin), else in the planning frame's metres. The area,
    its holes, the obstacles and the targets are drawn in the same coordinates, so what a
    drone will fly can be checked against the map."""
    from matplotlib.patches import Circle, Polygon

    scn = result.scenario
    frame = plan.frame
    lonlat = frame.to_lonlat(np.zeros((1, 2))) is not None

    def xy(points):
        pts = np.asarray(points, dtype=float).reshape(-1, 2)
        return frame.to_lonlat(pts) if lonlat else pts

    fig, ax = _new_figure((7.0, 6.0))
    m = scn.mission
    outline = (m.boundary if m.boundary is not None
               else [(0, 0), (m.width, 0), (m.width, m.height), (0, m.height)])
    ax.add_patch(Polygon(xy(outline), closed=True, fill=False, edgecolor="black", lw=1.0))
    for hole in m.holes:
        ax.add_patch(Polygon(xy(hole), closed=True, facecolor=(0.72, 0.82, 0.92),
                             edgecolor="black", lw=0.8, hatch="//"))
    for ob in scn.obstacles:
        style = {"facecolor": "0.55", "edgecolor": "0.3", "alpha": 1.0 if ob.known else 0.4}
        if ob.polygon is not None:
            ax.add_patch(Polygon(xy(ob.polygon), closed=True, **style))
        else:  # a disc drawn through its outline, so that it maps like the rest
            th = np.linspace(0.0, 2.0 * np.pi, 65)
            ring = np.column_stack([ob.x + ob.radius * np.cos(th), ob.y + ob.radius * np.sin(th)])
            if lonlat:
                ax.add_patch(Polygon(xy(ring), closed=True, **style))
            else:
                ax.add_patch(Circle((ob.x, ob.y), ob.radius, **style))
    targets = xy(scn.target_positions)
    ax.plot(targets[:, 0], targets[:, 1], "k.", ms=5, label="target", zorder=3)
    for agent in plan.agents:
        c = _agent_colour(agent.agent)
        fine = xy(agent.samples)
        ax.plot(fine[:, 0], fine[:, 1], color=_lighten(c, 0.45), lw=3.0, zorder=2,
                solid_capstyle="round")
        way = xy(agent.xy)
        loop = "loop" if agent.closed else "open"
        ax.plot(way[:, 0], way[:, 1], "-o", color=c, lw=0.9, ms=3.0, zorder=4,
                label=f"{agent_label(agent.agent)}: {len(way)} waypoints ({loop})")
    if lonlat:
        lat = float(np.mean(targets[:, 1])) if len(targets) else 0.0
        ax.set_aspect(1.0 / np.cos(np.radians(lat)))  # metres east and north alike
        ax.set_xlabel("longitude [deg]")
        ax.set_ylabel("latitude [deg]")
        ax.ticklabel_format(useOffset=False, style="plain")
    else:
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    ax.autoscale_view()
    ax.set_title(f"{plan.name}: waypoints within {plan.tolerance:g} m of the plan "
                 "(pale: the plan)", fontsize=10)
    ax.legend(fontsize="x-small", loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2,
              frameon=False)
    return save_figure(fig, path)
