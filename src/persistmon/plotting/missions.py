"""The pictures of a mission as flown: the closed-loop paths with their re-plans and
discoveries, the animated GIF, and the exported waypoints on the map."""

from __future__ import annotations

import os
import secrets
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..problem import Problem
from ..results import Result
from . import figures, maps

if TYPE_CHECKING:
    from matplotlib.figure import Figure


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
    fig, ax = figures.new_figure()
    maps.draw_world(ax, w, h, scn.mission)
    maps.frame_labels(ax, scn)
    handles: list[Any] = [Line2D([], [], ls="", marker="o", ms=5, color="black",
                                 label="target (known)")]
    for j, ob in enumerate(scn.obstacles):
        hidden = not ob.known
        ax.add_patch(maps.obstacle_patch(ob, facecolor="0.55" if not hidden else "0.8",
                                     edgecolor="0.3", ls="--" if hidden else "-", alpha=0.8,
                                     zorder=2))
        if hidden and j in found_o:
            ax.annotate(f"found t={found_o[j] * dt:.3g}", (ob.x, ob.y + ob.radius), fontsize=7,
                        ha="center", va="bottom", color="0.25", zorder=9)
    lanes = maps.lanes(list(pos), max(w, h))
    problem = Problem(scn)
    for n in range(pos.shape[0]):
        c = figures.agent_colour(n)
        ax.plot(pos[n, :, 0], pos[n, :, 1], lw=0.9, color=c, alpha=0.8, zorder=5,
                transform=maps.in_lane(ax, lanes[n], 0.9))
        if n < len(problem.sensors):  # the footprint at the start (a camera's along its way)
            ax.add_patch(maps.footprint_patch(problem.sensors[n], pos[n, 0],
                                          maps.headings(pos[n])[0], maps.footprint(problem, n),
                                          facecolor=(*c, 0.12), edgecolor=c, lw=0.8,
                                          zorder=4))
        ax.plot(*pos[n, 0], marker="o", ms=8, mfc=c, mec="black", mew=1.0, zorder=8)
        handles.append(Line2D([], [], lw=1.5, color=c, marker="o", ms=6, mec="black",
                              label=f"{figures.agent_label(n)} flown (start)"))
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
        title = figures.title(result)
    ax.set_title(title, fontsize=10)
    fig.legend(handles=handles, loc="outside lower center", ncol=min(3, len(handles)),
               fontsize="small", frameon=False)
    return figures.save_figure(fig, path)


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
    Q = problem.sensing().replace(time_step=dt).history(pos)
    K = pos.shape[1] - 1
    steps = np.unique(np.linspace(0, K, frames).round().astype(int))
    trail = max(1, int(TRAIL * K))
    found_t, found_o = _discovery_steps(result)
    replan_steps = [int(r["step"]) for r in result.events.get("replans", [])]
    tg = scn.target_positions
    track = scn.target_positions_at(np.arange(K + 1) * dt) if scn.moving_targets else None
    qmax = float(np.max(Q)) if Q.size and np.max(Q) > 0 else 1.0

    fig, ax = figures.new_figure((5.0, 5.0))
    maps.draw_world(ax, w, h, scn.mission)
    maps.frame_labels(ax, scn)
    obstacle_patches = []
    for ob in scn.obstacles:
        patch = maps.obstacle_patch(ob, facecolor="0.55", edgecolor="0.3", alpha=0.85, zorder=2,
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
    headings = [maps.headings(pos[n]) for n in range(pos.shape[0])]
    for n in range(len(scn.agents)):
        c = figures.agent_colour(n)
        disc = maps.footprint_patch(problem.sensors[n], pos[n, 0], headings[n][0],
                                maps.footprint(problem, n), facecolor=(*c, 0.12), edgecolor=c,
                                lw=1.0, zorder=5)
        ax.add_patch(disc)
        discs.append(disc)
        trails.append(ax.plot([], [], lw=1.2, color=c, zorder=6)[0])
        dots.append(ax.plot([], [], marker="o", ms=7, mfc=c, mec="black", zorder=8)[0])
    label = ax.set_title("", fontsize=10)

    def draw(k: int) -> None:
        for n in range(pos.shape[0]):
            maps.aim(discs[n], pos[n, k], headings[n][k])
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

    fig, ax = figures.new_figure((7.0, 6.0))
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
        c = figures.agent_colour(agent.agent)
        fine = xy(agent.samples)
        ax.plot(fine[:, 0], fine[:, 1], color=figures.lighten(c, 0.45), lw=3.0, zorder=2,
                solid_capstyle="round")
        way = xy(agent.xy)
        loop = "loop" if agent.closed else "open"
        ax.plot(way[:, 0], way[:, 1], "-o", color=c, lw=0.9, ms=3.0, zorder=4,
                label=f"{figures.agent_label(agent.agent)}: {len(way)} waypoints ({loop})")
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
    return figures.save_figure(fig, path)
