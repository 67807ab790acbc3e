"""The mission's geometry as one seam: the area (a rectangle, or a polygon with holes) and
the obstacles (discs and polygons), for the parts that reason about it in shapely terms
(tours and baselines that route around obstacles, sweeps, planners, plots).

The per-step distances and their gradients (penalties, feasibility, line of sight) are the
compiled kernels' business; this module gives the exact same shapes as shapely geometry.
"""

from __future__ import annotations

import shapely
from shapely.geometry import Point, Polygon, box

#: segments per quarter circle when a disc obstacle is drawn as a polygon (shapely's buffer)
DISC_QUAD_SEGS = 16


def polygonal(scenario) -> bool:
    """Whether the scenario's geometry has a polygon: an area given as one, or a polygon
    obstacle (else it is the rectangle with discs that every part knew before polygons)."""
    return (scenario.mission.boundary is not None
            or any(o.polygon is not None for o in scenario.obstacles))


def area(scenario):
    """The mission area as a shapely Polygon (the boundary less its holes, or the rectangle)."""
    m = scenario.mission
    if m.boundary is None:
        return box(0.0, 0.0, m.width, m.height)
    return Polygon(m.boundary, [list(h) for h in m.holes])


def obstacle_shape(obstacle):
    """One obstacle as a shapely Polygon (a disc is approximated by a fine polygon)."""
    if obstacle.polygon is not None:
        return Polygon(obstacle.polygon)
    return Point(obstacle.x, obstacle.y).buffer(obstacle.radius, quad_segs=DISC_QUAD_SEGS)


def obstacles(scenario, known_only: bool = True):
    """The obstacles as one shapely geometry (possibly empty)."""
    shapes = [obstacle_shape(o) for o in scenario.obstacles if o.known or not known_only]
    return shapely.union_all(shapes) if shapes else Polygon()


def free_space(scenario, known_only: bool = True):
    """Where an agent may be: the area less the (known) obstacles."""
    return area(scenario).difference(obstacles(scenario, known_only))
