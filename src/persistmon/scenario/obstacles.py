"""The ``[[obstacles]]`` (discs and polygons), and what must lie inside the area and outside
the obstacles (explicit targets, agent starts).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..frame import IDENTITY, Frame
from .area import read_outline, read_xy
from .checker import Checker
from .data import Agent, Mission, Obstacle, Target

OBSTACLE_KEYS = ("x", "y", "radius", "polygon", "known")


def read_obstacle(check: Checker, table: Mapping[str, Any], path: str,
                  mission: Mission, frame: Frame = IDENTITY) -> Obstacle:
    check.known(table, path, OBSTACLE_KEYS)
    known = check.boolean(table, path, "known", True)
    if "polygon" in table:
        for key in ("x", "y", "radius"):
            if key in table:
                check.fail(f"{path}.{key}", "must not be given with polygon (a polygonal "
                           "obstacle is its outline)")
        outline = read_outline(check, table["polygon"], f"{path}.polygon", frame)
        for i, (x, y) in enumerate(outline):
            if not (x <= mission.width and y <= mission.height):
                check.fail(f"{path}.polygon[{i}]", f"must lie in the mission [0, "
                           f"{mission.width:g}] x [0, {mission.height:g}]", [x, y])
        from shapely.geometry import Polygon

        c = Polygon(outline).centroid
        radius = max(math.hypot(x - c.x, y - c.y) for x, y in outline)
        return Obstacle(x=float(c.x), y=float(c.y), radius=float(radius), known=known,
                        polygon=outline)
    x, y = read_xy(check, table, path, mission)
    radius = check.length(check.positive(check.number(table, path, "radius"), f"{path}.radius"),
                          f"{path}.radius")
    return Obstacle(x=x, y=y, radius=radius, known=known)


def in_area(check: Checker, mission: Mission, targets: list[Target], explicit: int,
            agents: tuple[Agent, ...], obstacles: tuple[Obstacle, ...]) -> list[Target]:
    """With a ``mission.boundary``: refuse explicit targets and agent starts outside the area
    (or in a hole) and moving targets (their motion bounces off the rectangle), and leave out
    the ``[target_grid]``'s points outside the area. Agent starts inside a polygonal
    obstacle are refused, with or without a boundary (as inside a disc)."""
    from shapely import intersects_xy
    from shapely.geometry import Polygon

    for i, agent in enumerate(agents):
        if agent.start is None:
            continue
        for j, obstacle in enumerate(obstacles):
            if obstacle.polygon is not None and intersects_xy(Polygon(obstacle.polygon),
                                                              *agent.start):
                check.fail(f"agents[{i}].start", f"is inside obstacles[{j}] (a polygon)",
                           list(agent.start))
    if mission.boundary is None:
        return targets
    area = Polygon(mission.boundary, [list(h) for h in mission.holes])
    xy = np.array([[t.x, t.y] for t in targets], dtype=float).reshape(-1, 2)
    inside = intersects_xy(area, xy[:, 0], xy[:, 1])
    for i in range(explicit):
        if not inside[i]:
            check.fail(f"targets[{i}]", "must lie inside mission.boundary (not in a hole)",
                       [targets[i].x, targets[i].y])
        if targets[i].motion is not None:
            check.fail(f"targets[{i}].motion", "is not supported with mission.boundary yet (a "
                       "moving target bounces off the bounding rectangle)")
    for i, agent in enumerate(agents):
        if agent.start is not None and not intersects_xy(area, *agent.start):
            check.fail(f"agents[{i}].start", "must lie inside mission.boundary (not in a hole)",
                       list(agent.start))
    kept = targets[:explicit] + [t for t, ok in zip(targets[explicit:], inside[explicit:],
                                                    strict=True) if ok]
    if not kept:
        check.fail("target_grid", "has no point inside mission.boundary")
    return kept
