"""The map from a scenario's coordinates to the planning frame, and back.

persistmon plans in a local metric frame where the mission is ``[0, width] x [0, height]``.
A scenario may give its coordinates otherwise: shifted (a polygon far from the origin) or as
longitude and latitude (``[mission] crs = "EPSG:4326"``). The scenario loader turns every
coordinate it reads into the planning frame with :meth:`Frame.to_local`, and whatever
reports positions back to the user (results, exports) uses :meth:`Frame.to_scenario` and,
for a geographic scenario, :meth:`Frame.to_lonlat`.

Three frames:

* :data:`IDENTITY` (:class:`Frame`): the scenario's coordinates are planning metres;
* :class:`Shift`: planning = scenario - ``origin`` (a boundary given away from the origin);
* :class:`Geographic`: the scenario's coordinates are in a CRS (``EPSG:4326``: longitude and
  latitude in degrees), projected to a local azimuthal equidistant projection centred on the
  area (:func:`geographic_frame`) and shifted so that the area's bounding box starts at
  ``(0, 0)``; its long edges are densified (:meth:`Frame.densify`) so that the planning
  polygon follows the scenario's straight longitude-latitude edges within 1 cm.

Why azimuthal equidistant: centred on the area, its scale error depends only on the distance
``d`` from the centre, ``d / R / sin(d / R) - 1 ~ (d / R)^2 / 6`` across the radius and none
along it: 1.0e-7 (0.1 mm per km) at 5 km, 2e-7 at the corners of a 10 x 10 km square (where a
distance across the area is off by 0.6 mm at most, tests/test_frame.py), 4e-6 at 30 km.
A transverse Mercator on the area's central meridian errs by ``(x / R)^2 / 2`` at ``x`` east or
west of it, 3e-7 at 5 km, three times as much; UTM's zones are 6 degrees wide and scaled by
0.9996, an error of up to 4e-4 (4 m per 10 km) in the middle of a zone. PROJ computes the
ellipsoidal azimuthal equidistant projection from geodesics, so a distance from the centre is
the geodesic's.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: the largest scale error a geographic frame accepts over its area, 0.1%: an area more than
#: about 1000 km across is refused (plan it in pieces)
MAX_SCALE_ERROR = 1e-3
#: metres: how far a polygon's edge in the planning frame may be from the scenario's straight
#: edge between two longitude, latitude vertices (:meth:`Frame.densify`)
DENSIFY_TOLERANCE = 0.01
#: decimals of the points :meth:`Geographic.densify` inserts (1e-9 degrees, 0.1 mm): short
#: decimals, so a scenario written back holds them exactly
DENSIFY_DECIMALS = 9


@dataclass(frozen=True)
class Frame:
    """The identity frame: scenario coordinates are planning coordinates, in metres."""

    def to_local(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Scenario coordinates ``(..., 2)`` to planning coordinates ``(..., 2)``."""
        return np.array(xy, dtype=float)

    def to_scenario(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Planning coordinates ``(..., 2)`` back to the scenario's."""
        return np.array(xy, dtype=float)

    @property
    def geographic(self) -> bool:
        """Whether the scenario's coordinates are longitude and latitude."""
        return False

    def to_lonlat(self, xy: ArrayLike) -> NDArray[np.float64] | None:
        """Planning coordinates to ``[longitude, latitude]`` (degrees, WGS 84), or None where
        the scenario is not geographic."""
        return None

    def describe(self) -> dict:
        """What ``result.json`` records of the frame."""
        return {"kind": "identity"}

    def densify(self, outline: ArrayLike) -> list[tuple[float, float]]:
        """A closed outline (scenario coordinates, ``(n, 2)``, the closing vertex optional)
        with points inserted on its edges where the planning frame's straight edge between
        two vertices would be more than :data:`DENSIFY_TOLERANCE` from the scenario's: none
        here (a straight edge stays straight)."""
        return [(float(x), float(y)) for x, y in np.asarray(outline, dtype=float).reshape(-1, 2)]


#: the frame of a scenario that gives planning coordinates directly
IDENTITY = Frame()


@dataclass(frozen=True)
class Shift(Frame):
    """Planning coordinates are the scenario's less ``origin`` (metres)."""

    origin: tuple[float, float] = (0.0, 0.0)

    def to_local(self, xy: ArrayLike) -> NDArray[np.float64]:
        return np.array(xy, dtype=float) - np.asarray(self.origin, dtype=float)

    def to_scenario(self, xy: ArrayLike) -> NDArray[np.float64]:
        return np.array(xy, dtype=float) + np.asarray(self.origin, dtype=float)

    def describe(self) -> dict:
        return {"kind": "shift", "origin": [float(v) for v in self.origin],
                "note": "planning x, y = scenario x, y - origin (metres)"}


@dataclass(frozen=True)
class Geographic(Frame):
    """Scenario coordinates in the CRS ``crs`` (axes in the order longitude, latitude or
    easting, northing); planning coordinates are the local azimuthal equidistant projection
    about ``center`` (longitude, latitude in degrees, WGS 84) less ``offset`` (metres).

    Build it with :func:`geographic_frame`, which picks the centre and offset from the area.
    The pyproj transformers are made on first use and are not part of equality or pickles.
    """

    crs: str = "EPSG:4326"
    center: tuple[float, float] = (0.0, 0.0)
    offset: tuple[float, float] = (0.0, 0.0)

    @property
    def geographic(self) -> bool:
        return True

    @property
    def projection(self) -> str:
        """The local projection as a PROJ string."""
        lon, lat = self.center
        return (f"+proj=aeqd +lat_0={lat!r} +lon_0={lon!r} +x_0=0 +y_0=0 +datum=WGS84 "
                "+units=m +no_defs +type=crs")

    @functools.cached_property
    def _transformers(self):
        from pyproj import CRS, Transformer

        local = CRS.from_proj4(self.projection)
        given = CRS.from_user_input(self.crs)
        wgs84 = CRS.from_epsg(4326)
        return (Transformer.from_crs(given, local, always_xy=True),
                Transformer.from_crs(local, given, always_xy=True),
                Transformer.from_crs(local, wgs84, always_xy=True))

    def __getstate__(self):
        # the transformers are rebuilt on first use (pickles stay small and portable)
        return {k: v for k, v in self.__dict__.items() if k not in ("_transformers",
                                                                      "_degrees")}

    def projected(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Scenario coordinates to the local projection (metres, before the offset)."""
        a = np.array(xy, dtype=float)
        x, y = self._transformers[0].transform(a[..., 0], a[..., 1])
        return np.stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)], axis=-1)

    def to_local(self, xy: ArrayLike) -> NDArray[np.float64]:
        return self.projected(xy) - np.asarray(self.offset, dtype=float)

    def to_scenario(self, xy: ArrayLike) -> NDArray[np.float64]:
        return self._inverse(xy, 1)

    def to_lonlat(self, xy: ArrayLike) -> NDArray[np.float64]:
        return self._inverse(xy, 2)

    def _inverse(self, xy: ArrayLike, which: int) -> NDArray[np.float64]:
        a = np.array(xy, dtype=float) + np.asarray(self.offset, dtype=float)
        x, y = self._transformers[which].transform(a[..., 0], a[..., 1])
        return np.stack([np.asarray(x, dtype=float), np.asarray(y, dtype=float)], axis=-1)

    def densify(self, outline: ArrayLike) -> list[tuple[float, float]]:
        """Points inserted on the edges of an outline in longitude and latitude: an edge is
        straight in longitude and latitude (RFC 7946; a parallel, say), its projection is not
        (a parallel's sagitta is ``L^2 tan(lat) / 8 R``: 0.3 m over 3.4 km at 52 degrees), so
        an edge whose projected midpoint is more than :data:`DENSIFY_TOLERANCE` from the
        chord's is cut into ``n`` equal parts in longitude and latitude, the sagitta falling
        with ``n^2``. The new points are rounded to :data:`DENSIFY_DECIMALS`. A projected CRS's
        edges are kept (straight there, and nearly so in the local frame)."""
        points = super().densify(outline)
        if not self._degrees or len(points) < 2:
            return points
        closed = points[0] == points[-1]
        ring = points[:-1] if closed else points
        a = np.array(ring)
        b = np.roll(a, -1, axis=0)
        mid = self.projected(0.5 * (a + b))
        chord = 0.5 * (self.projected(a) + self.projected(b))
        sagitta = np.linalg.norm(mid - chord, axis=-1)
        out: list[tuple[float, float]] = []
        for i, (p, q) in enumerate(zip(a, b, strict=True)):
            out.append(ring[i])
            if not sagitta[i] > DENSIFY_TOLERANCE:
                continue
            n = math.ceil(math.sqrt(sagitta[i] / DENSIFY_TOLERANCE))
            for k in range(1, n):
                x, y = p + (q - p) * (k / n)
                out.append((round(float(x), DENSIFY_DECIMALS), round(float(y), DENSIFY_DECIMALS)))
        return out + [out[0]] if closed else out

    @functools.cached_property
    def _degrees(self) -> bool:
        return bool(parse_crs(self.crs).is_geographic)

    def scale_error(self, xy: ArrayLike) -> float:
        """The largest relative scale error of the projection at scenario points ``xy``
        (Tissot's semi-axes less 1): how far a short distance in the planning frame is from
        the geodesic one there."""
        from pyproj import Proj

        lonlat = self.to_lonlat(self.to_local(xy)).reshape(-1, 2)
        f = Proj(self.projection).get_factors(lonlat[:, 0], lonlat[:, 1])
        a, b = np.asarray(f.tissot_semimajor), np.asarray(f.tissot_semiminor)
        return float(max(np.max(np.abs(a - 1.0)), np.max(np.abs(b - 1.0))))

    def describe(self) -> dict:
        return {"kind": "geographic", "crs": self.crs, "projection": self.projection,
                "center": [float(v) for v in self.center],
                "offset": [float(v) for v in self.offset],
                "note": "planning x, y (metres) = the local azimuthal equidistant projection "
                        "of the scenario's coordinates about center (lon, lat), less offset"}


class FrameError(ValueError):
    """A CRS or an area that no frame can be made of (the message says what, without the
    file or the field: the caller adds them)."""


def parse_crs(text: str):
    """The pyproj CRS ``text`` names, if it is a 2D geographic (longitude, latitude) or
    projected (easting, northing) CRS, else :class:`FrameError`."""
    from pyproj import CRS
    from pyproj.exceptions import CRSError

    try:
        crs = CRS.from_user_input(text)
    except CRSError:
        raise FrameError(f"unknown CRS {text!r}") from None
    if not (crs.is_geographic or crs.is_projected) or len(crs.axis_info) != 2:
        raise FrameError(f"CRS {text!r} ({crs.name}) is not a 2D geographic or projected CRS "
                         "(coordinates must be [longitude, latitude] or [x, y])")
    return crs


def check_coordinate(crs, xy: tuple[float, float]) -> tuple[int, str] | None:
    """Why the point ``xy`` of a scenario in ``crs`` is not a place, or None: ``(axis,
    reason)`` with axis 0 for the longitude (in ``[-180, 180]``) and 1 for the latitude (in
    ``[-90, 90]``) of a geographic CRS."""
    if crs is not None and crs.is_geographic:
        lon, lat = xy
        if not -180.0 <= lon <= 180.0:
            return 0, f"longitude {lon!r} is not in [-180, 180]"
        if not -90.0 <= lat <= 90.0:
            return 1, f"latitude {lat!r} is not in [-90, 90]"
    return None


def geographic_frame(crs_text: str, outline: ArrayLike) -> Geographic:
    """The frame of a geographic scenario whose area has the ``outline`` (scenario
    coordinates ``(n, 2)``): the projection centred on the outline's bounding box (in
    longitude and latitude), the offset its projected bounding box's lower-left corner.

    Deterministic: the same outline gives the same frame, bit for bit (with the same PROJ
    version; 9.5.1 when this was written). The offset is that of the densified outline
    (:meth:`Geographic.densify`), as the planning frame holds it.

    Raises:
        FrameError: ``crs_text`` is no usable CRS, or the area is too large for one local
            frame (scale error above :data:`MAX_SCALE_ERROR`).
    """
    from pyproj import CRS, Transformer

    crs = parse_crs(crs_text)
    points = np.array(outline, dtype=float).reshape(-1, 2)
    if crs.is_geographic:
        lonlat = points
    else:
        to_wgs = Transformer.from_crs(crs, CRS.from_epsg(4326), always_xy=True)
        lon, lat = to_wgs.transform(points[:, 0], points[:, 1])
        lonlat = np.stack([lon, lat], axis=-1)
        if not np.all(np.isfinite(lonlat)):
            raise FrameError(f"the area is outside where CRS {crs_text!r} is defined")
    # longitudes unwrapped about the first vertex: an area across the antimeridian has its
    # centre there, not on the other side of the globe
    lons, lats = lonlat[:, 0], lonlat[:, 1]
    center_lon = 0.5 * (float(lons.min()) + float(lons.max()))
    if float(lons.max()) - float(lons.min()) > 180.0:
        lon0 = lonlat[0, 0]
        lons = lon0 + (lonlat[:, 0] - lon0 + 180.0) % 360.0 - 180.0
        center_lon = 0.5 * (float(lons.min()) + float(lons.max()))
        center_lon = (center_lon + 180.0) % 360.0 - 180.0
    center_lat = 0.5 * (float(lats.min()) + float(lats.max()))
    frame = Geographic(crs=crs_text, center=(center_lon, center_lat))
    # the offset of the outline as the planning frame holds it (its edges densified)
    projected = frame.projected(frame.densify(points))
    if not np.all(np.isfinite(projected)):
        raise FrameError("the area cannot be projected (a coordinate is not a place)")
    frame = Geographic(crs=crs_text, center=(center_lon, center_lat),
                       offset=(float(projected[:, 0].min()), float(projected[:, 1].min())))
    error = frame.scale_error(points)
    if not error <= MAX_SCALE_ERROR:
        raise FrameError(f"the area is too large for one local frame (the projection's scale "
                         f"error reaches {error:.2g} at its edge, more than {MAX_SCALE_ERROR:g}"
                         ")")
    return frame


def shift_frame(outline: ArrayLike) -> Frame:
    """The frame of a non-geographic scenario whose area has the ``outline``: a
    :class:`Shift` to its bounding box's lower-left corner, or :data:`IDENTITY` if that is
    the origin already."""
    points = np.array(outline, dtype=float).reshape(-1, 2)
    origin = (float(points[:, 0].min()), float(points[:, 1].min()))
    return IDENTITY if origin == (0.0, 0.0) else Shift(origin=origin)


def geodesic_distance(a_lonlat: ArrayLike, b_lonlat: ArrayLike) -> NDArray[np.float64]:
    """WGS 84 geodesic distances (metres) between ``[lon, lat]`` points (pyproj.Geod)."""
    from pyproj import Geod

    a, b = np.array(a_lonlat, dtype=float), np.array(b_lonlat, dtype=float)
    _, _, d = Geod(ellps="WGS84").inv(a[..., 0], a[..., 1], b[..., 0], b[..., 1])
    return np.asarray(d, dtype=float)


def max_scale_error(radius: float, earth_radius: float = 6371008.8) -> float:
    """The azimuthal equidistant projection's scale error ``c / sin(c) - 1`` at ``radius``
    metres from its centre (a sphere's; the ellipsoid's differs in the third digit)."""
    c = radius / earth_radius
    return c / math.sin(c) - 1.0 if c > 0 else 0.0


def to_scenario_short(frame: Frame, xy: ArrayLike) -> NDArray[np.float64]:
    """Planning points ``xy`` ``(n, 2)`` in the scenario's coordinates, each as the shortest
    decimals (fewest digits after the point, both coordinates alike) that map back to ``xy`` at
    least as closely as :meth:`Frame.to_scenario`'s own floats do.

    A scenario writer uses it: a point read as ``[13.4, 52.5]`` is written so again, not as
    ``13.399999999999997`` (the inverse projection's last bits), and reloads to the very same
    planning point; any other point is written as closely as a float allows.
    """
    xy = np.array(xy, dtype=float).reshape(-1, 2)
    raw = frame.to_scenario(xy)
    best = raw.copy()
    if xy.size == 0:
        return best
    need = np.linalg.norm(frame.to_local(raw) - xy, axis=-1)
    done = np.zeros(len(xy), dtype=bool)
    for digits in range(0, 17):
        cand = np.array([[round(float(a), digits), round(float(b), digits)] for a, b in raw])
        err = np.linalg.norm(frame.to_local(cand) - xy, axis=-1)
        take = ~done & (err <= need)
        best[take] = cand[take]
        done |= take
        if done.all():
            break
    return best
