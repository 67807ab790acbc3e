"""Write ``examples/search-and-rescue.geojson``: a seeded disaster area on a map (run once;
rerunning with the same seed writes the same file).

    python examples/make_search_and_rescue_geo.py [OUT.geojson] [--seed S]

A village quarter about 640 x 480 m on a river in the Black Forest (around 48.405 N, 8.015 E;
the shapes are made up, not surveyed): an irregular area, the flooded river through it as a
no-go hole (passable at its two ends), 7 collapsed buildings as polygons (rotated rectangles
and L-shapes, 18 to 45 m, at least 30 m apart), and 48 places to search: 30 around the
buildings (8 to 70 m from an edge) and 18 anywhere in the open, at least 20 m apart and clear
of the rubble and the river. A target's growth rate A is the prior of finding someone there,
higher near the rubble: ``A = 0.02 + 0.15 exp(-d / 75 m)``, d the distance to the nearest
building edge (the rule of ``make_search_and_rescue.py``, at 25 m per unit of that 24 x 24
area).

Turn it into a scenario (three drones at 12 m/s that see 40 m, the agents copied from the
abstract example):

    persistmon import examples/search-and-rescue.geojson \\
        --template examples/search-and-rescue.toml --speed 12 --sensing-radius 40 \\
        --out examples/search-and-rescue-geo.toml
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from pyproj import CRS, Transformer
from shapely.geometry import LineString, Point, Polygon
from shapely.ops import unary_union

#: where the map is: the local frame's centre (lon, lat)
CENTRE = (8.015, 48.405)
BUILDINGS = 7
NEAR, OPEN = 30, 18
BASE, PEAK, SCALE = 0.02, 0.15, 75.0
#: metres: the gaps kept between things
BUILDING_GAP, RIVER_GAP, EDGE_GAP, TARGET_GAP, CLEAR = 30.0, 20.0, 20.0, 20.0, 8.0

#: the area's outline in local metres (counter-clockwise), an irregular quarter
OUTLINE = [(0, 40), (90, 0), (260, 15), (400, 0), (560, 30), (640, 120), (625, 260),
           (645, 380), (560, 470), (400, 480), (300, 440), (170, 475), (40, 430), (10, 300),
           (30, 180)]


def river() -> Polygon:
    """The flooded river: a meandering band about 26 m wide from x = 45 to 595 m (the area
    goes on around both of its ends)."""
    x = np.linspace(45.0, 595.0, 40)
    y = 235.0 + 45.0 * np.sin(x / 95.0) + 15.0 * np.sin(x / 31.0)
    band = LineString(np.stack([x, y], axis=-1)).buffer(13.0, cap_style="flat",
                                                         join_style="mitre")
    return band.simplify(1.5)  # within 1.5 m of the band, with few vertices


def building(rng: np.random.Generator, centre: np.ndarray) -> Polygon:
    """A collapsed building: a rectangle or an L, 18 to 45 m, turned at random."""
    w, h = rng.uniform(18.0, 45.0, 2)
    if rng.random() < 0.4:  # an L: the rectangle less a corner
        cut = (0.45 * w, 0.45 * h)
        pts = [(0, 0), (w, 0), (w, h - cut[1]), (w - cut[0], h - cut[1]), (w - cut[0], h),
               (0, h)]
    else:
        pts = [(0, 0), (w, 0), (w, h), (0, h)]
    a = rng.uniform(0.0, np.pi)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    p = np.array(pts) - (w / 2, h / 2)
    return Polygon(p @ rot.T + centre)


def generate(seed: int = 7):
    """The area (with the river as its hole), buildings, targets ``(M, 2)`` and growth rates,
    in local metres."""
    rng = np.random.default_rng(seed)
    area = Polygon(OUTLINE)
    water = river()
    land = area.difference(water)
    inner = area.buffer(-EDGE_GAP)
    houses: list[Polygon] = []
    while len(houses) < BUILDINGS:
        c = rng.uniform((40.0, 40.0), (600.0, 440.0))
        b = building(rng, c)
        if (inner.contains(b) and b.distance(water) >= RIVER_GAP
                and all(b.distance(o) >= BUILDING_GAP for o in houses)):
            houses.append(b)
    rubble = unary_union(houses)

    targets: list[np.ndarray] = []

    def accept(p: np.ndarray) -> bool:
        q = Point(p)
        return (land.buffer(-CLEAR).contains(q) and rubble.distance(q) >= CLEAR
                and all(np.hypot(*(p - t)) >= TARGET_GAP for t in targets))

    while len(targets) < NEAR:
        house = houses[rng.integers(len(houses))]
        edge = house.exterior.interpolate(rng.uniform(0.0, house.exterior.length))
        gap = rng.uniform(CLEAR, 70.0)
        angle = rng.uniform(0.0, 2.0 * np.pi)
        p = np.array([edge.x, edge.y]) + gap * np.array([np.cos(angle), np.sin(angle)])
        if accept(p) and rubble.distance(Point(p)) <= 70.0:
            targets.append(p)
    lo, hi = np.min(OUTLINE, axis=0), np.max(OUTLINE, axis=0)
    while len(targets) < NEAR + OPEN:
        p = rng.uniform(lo, hi)
        if accept(p):
            targets.append(p)
    pts = np.array(targets)
    rates = BASE + PEAK * np.exp(-np.array([rubble.distance(Point(p)) for p in pts]) / SCALE)
    return area, water, houses, pts, rates


def to_lonlat():
    """Local metres (x east, y north of the area's lower-left corner) to lon, lat."""
    lon, lat = CENTRE
    local = CRS.from_proj4(f"+proj=aeqd +lat_0={lat} +lon_0={lon} +datum=WGS84 +units=m")
    t = Transformer.from_crs(local, CRS.from_epsg(4326), always_xy=True)
    lo, hi = np.min(OUTLINE, axis=0), np.max(OUTLINE, axis=0)
    middle = (lo + hi) / 2

    def convert(points) -> list[list[float]]:
        p = np.asarray(points, dtype=float) - middle
        x, y = t.transform(p[:, 0], p[:, 1])
        return [[round(float(a), 7), round(float(b), 7)] for a, b in zip(x, y, strict=True)]

    return convert


def ring(polygon: Polygon, convert) -> list[list[float]]:
    """A closed GeoJSON ring (counter-clockwise) of a polygon's outline."""
    coords = list(polygon.exterior.coords)
    if not polygon.exterior.is_ccw:
        coords = coords[::-1]
    out = convert(coords[:-1])
    return out + [out[0]]


def render(area, water, houses, pts, rates, seed: int) -> dict:
    convert = to_lonlat()
    hole = list(water.exterior.coords)
    if Polygon(hole).exterior.is_ccw:  # RFC 7946: holes clockwise
        hole = hole[::-1]
    hole_ring = convert(hole[:-1])
    features = [{
        "type": "Feature",
        "properties": {"role": "area", "name": "the quarter",
                       "note": "its hole is the flooded river, a no-go zone"},
        "geometry": {"type": "Polygon",
                     "coordinates": [ring(area, convert), hole_ring + [hole_ring[0]]]},
    }]
    for i, house in enumerate(houses):
        features.append({"type": "Feature",
                         "properties": {"role": "obstacle", "name": f"collapsed building {i}"},
                         "geometry": {"type": "Polygon", "coordinates": [ring(house, convert)]}})
    for i, (p, a) in enumerate(zip(convert(pts), rates, strict=True)):
        features.append({"type": "Feature",
                         "properties": {"role": "target", "name": f"place {i}",
                                        "growth_rate": round(float(a), 4)},
                         "geometry": {"type": "Point", "coordinates": p}})
    return {
        "type": "FeatureCollection",
        "name": "search-and-rescue-geo",
        "description": "Three drones searching a village quarter on a flooded river, around "
                       "seven collapsed buildings, for 48 places where survivors may be",
        "generator": f"examples/make_search_and_rescue_geo.py --seed {seed}",
        "features": features,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("out", nargs="?", type=Path,
                        default=Path(__file__).resolve().parent / "search-and-rescue.geojson")
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args()
    area, water, houses, pts, rates = generate(args.seed)
    data = render(area, water, houses, pts, rates, args.seed)
    text = json.dumps(data, indent=1)
    # one position per line is long: keep each [lon, lat] on one line
    args.out.write_text(_compact(text) + "\n")
    print(f"wrote {args.out}: {len(houses)} buildings, {len(pts)} targets, "
          f"A from {rates.min():.3f} to {rates.max():.3f}")


def _compact(text: str) -> str:
    """``json.dumps(indent=1)`` with each innermost array (a position) on one line."""
    import re

    return re.sub(r"\[\s+(-?[0-9.]+),\s+(-?[0-9.]+)\s+\]", r"[\1, \2]", text)


if __name__ == "__main__":
    main()
