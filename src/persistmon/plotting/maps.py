"""The map a figure is drawn on: the mission's area and holes, the obstacles, the moving
targets' paths, the agents' footprints (sensing discs and camera sectors along the direction
of travel) and the lanes that set side by side agents flying one path."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..problem import Problem

if TYPE_CHECKING:
    from matplotlib.axes import Axes


#: a path lying within this fraction of the mission's size of another's, for at least
#: :data:`SHARED_FRACTION` of its points, is drawn beside it (a lane each)
SHARED_DISTANCE = 0.01
SHARED_FRACTION = 0.5


def lanes(paths: list[np.ndarray], size: float) -> list[int]:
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


def in_lane(ax: Axes, lane: int, width: float) -> Any:
    """The data transform moved ``lane`` half-lanes of ``width`` points along the diagonal,
    so paths that coincide run side by side (horizontal and vertical legs both part)."""
    from matplotlib.transforms import offset_copy

    if lane == 0:
        return ax.transData
    shift = 0.5 * lane * width  # lanes -1 and 1 part by one line width
    return offset_copy(ax.transData, fig=ax.figure, x=shift, y=-shift, units="points")


def footprint(problem: Problem, n: int) -> float:
    """The radius of agent ``n``'s footprint disc: where its detection model's support ends
    (for a model of unbounded support, its sensing radius), at most twice the mission's
    diagonal: a larger disc covers the whole picture all the same, and matplotlib takes
    minutes to clip a circle of radius 1e90."""
    r = float(problem.radius[n])
    reach = problem.sensors[n].support(r)
    m = problem.scenario.mission
    return min(r if reach is None else float(reach), 2.0 * float(np.hypot(m.width, m.height)))


def sector(model: Any) -> float | None:
    """A camera's half-angle alpha in degrees (its footprint is the sector of +-alpha about
    its heading), or None for a model that sees all around (a disc)."""
    alpha = getattr(model, "half_angle", None)
    if not getattr(model, "uses_heading", False) or alpha is None or float(alpha) >= 180.0:
        return None
    return float(alpha)


def headings(path: np.ndarray) -> np.ndarray:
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


def footprint_patch(model: Any, centre: Any, heading: float, radius: float,
                     **style: Any) -> Any:
    """Agent's footprint: a disc of ``radius`` about ``centre``, or for a camera the sector
    of its half-angle about ``heading`` (degrees)."""
    from matplotlib.patches import Circle, Wedge

    alpha = sector(model)
    if alpha is None:
        return Circle(tuple(centre), radius, **style)
    return Wedge(tuple(centre), radius, heading - alpha, heading + alpha, **style)


def aim(patch: Any, centre: Any, heading: float) -> None:
    """Move a footprint of :func:`footprint_patch` to ``centre``, a sector along ``heading``."""
    from matplotlib.patches import Wedge

    if isinstance(patch, Wedge):
        alpha = 0.5 * (patch.theta2 - patch.theta1)
        patch.set_center(tuple(centre))
        patch.set_theta1(heading - alpha)
        patch.set_theta2(heading + alpha)
    else:
        patch.center = tuple(centre)


def plot_target_paths(ax, scn, lw: float) -> bool:
    """The moving targets' paths over the horizon as thin lines; whether there were any."""
    if not scn.moving_targets:
        return False
    m = scn.mission
    track = scn.target_positions_at(np.arange(m.steps + 1) * m.time_step)  # (K+1, M, 2)
    for i, target in enumerate(scn.targets):
        if target.motion is not None:
            ax.plot(track[:, i, 0], track[:, i, 1], lw=lw, color="black", alpha=0.7, zorder=6.5)
    return True


def draw_area(ax, mission, lw: float = 1.0) -> None:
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


def obstacle_patch(ob, **style) -> Any:
    """One obstacle as a patch: its polygon, or its disc."""
    from matplotlib.patches import Circle, Polygon

    if getattr(ob, "polygon", None) is not None:
        return Polygon(np.asarray(ob.polygon, dtype=float), closed=True, **style)
    return Circle((ob.x, ob.y), ob.radius, **style)


def draw_world(ax, w: float, h: float, mission=None) -> None:
    """The mission's area (:func:`draw_area`; the ``w x h`` rectangle without a
    ``mission``), with a margin around it, equal axes."""
    from types import SimpleNamespace

    draw_area(ax, mission if mission is not None else SimpleNamespace(width=w, height=h))
    margin = 0.05 * max(w, h)
    ax.set_xlim(-margin, w + margin)
    ax.set_ylim(-margin, h + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")


def frame_labels(ax, scenario) -> None:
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
