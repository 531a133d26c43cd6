"""Traverse tables: interpret a :class:`~rovermap.tables.Table` (from the one tabular reader,
:mod:`rovermap.tables`, or from :mod:`.vector`) as a :class:`~rovermap.models.Traverse` in the
site frame.

Column names are matched by :data:`rovermap.tables.ALIASES`; the CRS of the positions follows
the one CRS policy, :func:`rovermap.body.resolve_crs` (an Earth CRS is an error unless
``--crs`` gives the body's).  Local metres (``x``/``y`` columns: the rover's own ground metres
from the site origin) are placed with the site's local scale
(:meth:`~rovermap.body.SiteFrame.place_ground`), so distances driven stay true at any latitude.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyproj

from ..body import MARS, Body, SiteFrame, resolve_crs
from ..errors import InputError
from ..models import Traverse
from ..tables import ALIASES, Table, jsonable, norm, read_csv
from ..types import FloatArray

__all__ = ["ALIASES", "Table", "build_traverse", "lonlat_to_site", "norm", "read_csv"]


# -- interpretation ------------------------------------------------------------------------------
def _crs(crs: str | None, path: Path, body: Body = MARS) -> pyproj.CRS | None:
    """``--crs`` under the CRS policy (None when not given)."""
    return resolve_crs(str(path), body=body, user=crs)


def lonlat_to_site(
    lon: FloatArray, lat: FloatArray, site: SiteFrame, src: pyproj.CRS | None
) -> tuple[FloatArray, FloatArray]:
    """Geographic degrees (in ``src``, default the body's) -> site metres."""
    if src is None or src.equals(site.body.crs):
        x, y = site.from_lonlat(lon, lat)
        return np.asarray(x, float), np.asarray(y, float)
    t = pyproj.Transformer.from_crs(src, site.crs, always_xy=True)
    e, n = t.transform(lon, lat)
    return site.from_projected(e, n)


def to_lonlat(
    a: FloatArray, b: FloatArray, src: pyproj.CRS | None, body_crs: pyproj.CRS
) -> tuple[float, float]:
    """First point of coordinates ``(a, b)`` in ``src`` as body (lon, lat)."""
    if src is None or src.is_geographic:
        return float(a[0]), float(b[0])
    t = pyproj.Transformer.from_crs(src, body_crs, always_xy=True)
    lon, lat = t.transform(float(a[0]), float(b[0]))
    return float(lon), float(lat)


DISAGREE_M = 5.0
"""Geometry and coordinate columns further apart than this (metres, anywhere) are reported."""

POSITION_SOURCES = ("auto", "geometry", "columns")


def body_lonlat(a: FloatArray, b: FloatArray, src: pyproj.CRS | None,
                body: Body) -> tuple[FloatArray, FloatArray]:
    """Coordinates in ``src`` (None: the body's lon/lat) as the body's lon/lat degrees."""
    if src is None or src.equals(body.crs):
        return np.asarray(a, float), np.asarray(b, float)
    t = pyproj.Transformer.from_crs(src, body.crs, always_xy=True)
    lon, lat = t.transform(a, b)
    return np.asarray(lon, float), np.asarray(lat, float)


def compare_positions(
    path: Path, geom: tuple[FloatArray, FloatArray], cols: tuple[FloatArray, FloatArray],
    body: Body, *, columns: str, used: str, why: str,
) -> str | None:
    """A note when a file's geometry and its coordinate columns (both body lon/lat) disagree
    by more than :data:`DISAGREE_M` anywhere: how much, which was used and why, and the flag
    that picks the other.  None when they agree."""
    ok = np.isfinite(geom[0]) & np.isfinite(geom[1]) & np.isfinite(cols[0]) & np.isfinite(cols[1])
    if not ok.any():
        return None
    d = body.distance(geom[0][ok], geom[1][ok], cols[0][ok], cols[1][ok])
    if float(d.max()) <= DISAGREE_M:
        return None
    other = "--use-columns" if used == "geometry" else "--use-geometry"
    return (f"{path}: the features' geometry and the {columns} columns disagree by "
            f"{float(np.median(d)):.0f} m (median; {float(d.max()):.0f} m at most, "
            f"{float(d[0]):.0f} m at the first row); used the {used} ({why}); pass {other} "
            "for the other")


def _check_finite(path: Path, where: Sequence[str], *arrays: FloatArray) -> None:
    for arr in arrays:
        bad = ~np.isfinite(arr)
        if bad.any():
            i = int(np.nonzero(bad)[0][0])
            raise InputError(f"{path}: {where[i]}: position is missing or not finite")


def new_site(lon: float, lat: float, path: Path, **kw: Any) -> SiteFrame:
    """The site created for an empty project: centred on the traverse's first point."""
    if not (math.isfinite(lon) and math.isfinite(lat) and -90 <= lat <= 90):
        raise InputError(f"{path}: first point ({lon}, {lat}) is not a valid lon/lat")
    return SiteFrame.from_reference(lat=lat, lon=lon, **kw)


def check_table(t: Table, convention: str) -> None:
    """Refuse an empty table or an unknown frame convention, naming the file."""
    if len(t) == 0:
        raise InputError(f"{t.path}: no traverse points")
    if convention not in ("enu", "mer"):
        raise InputError(f"unknown frame convention {convention!r} (use 'enu' or 'mer')")


def build_traverse(
    t: Table, *, site: SiteFrame | None, crs: str | None, convention: str,
    positions: str = "auto", notes: list[str] | None = None,
) -> tuple[Traverse, SiteFrame]:
    """Interpret a generic table or vector layer; see :func:`rovermap.traverse.read_traverse`.

    A vector layer with lon/lat columns beside its geometry is checked
    (:func:`compare_positions`); ``positions`` ``"columns"`` reads the columns instead of the
    geometry (``"auto"``/``"geometry"``: the geometry, the file's own positions).
    """
    path = t.path
    check_table(t, convention)
    body = site.body if site else MARS
    user_crs = _crs(crs, path, body)
    body_crs = body.crs
    used: set[str] = set()

    def col(key: str) -> str | None:
        c = t.find(key)
        if c is not None:
            used.add(c)
        return c

    z_up: FloatArray | None = None
    cx, cy, cz = col("x"), col("y"), col("z")
    ce, cn = col("easting"), col("northing")
    clon, clat = col("lon"), col("lat")
    kind: str
    if t.geom is not None:
        a, b = t.geom[:, 0], t.geom[:, 1]
        src = resolve_crs(str(path), body=body, user=crs, stated=t.geom_crs,
                          implied=bool(t.extra.get("crs_implied")))
        kind = "projected" if (src is not None and src.is_projected) else "geographic"
        if t.geom_z is not None and np.isfinite(t.geom_z).any():
            z_up = t.geom_z
        if clon and clat:
            glon, glat = body_lonlat(a, b, src if kind == "projected" else None, body)
            qlon = t.numbers(clon, required=False)
            qlat = t.numbers(clat, required=False)
            pick = "columns" if positions == "columns" else "geometry"
            note = compare_positions(
                path, (glon, glat), (qlon, qlat), body, columns=f"{clon}/{clat}", used=pick,
                why="asked for" if positions != "auto" else "a feature's geometry is its position")
            if note and notes is not None:
                notes.append(note)
            if pick == "columns":
                a, b, src, kind = qlon, qlat, None, "geographic"
    else:
        if user_crs is not None and user_crs.is_geographic:
            pair = (clon, clat) if clon and clat else (cx, cy) if cx and cy else None
            kind = "geographic"
        elif user_crs is not None:
            pair = (ce, cn) if ce and cn else (cx, cy) if cx and cy else None
            kind = "projected"
        elif clon and clat:
            pair, kind = (clon, clat), "geographic"
        elif ce and cn:
            pair, kind = (ce, cn), "projected"
        elif cx and cy:
            pair, kind = (cx, cy), "local"
        else:
            pair = None
        if pair is None:
            raise InputError(
                f"{path}: no position columns: need x/y (site metres), easting/northing or "
                f"lon/lat (case-insensitive); found {list(t.cols)}")
        a = t.numbers(pair[0], what="position")
        b = t.numbers(pair[1], what="position")
        src = user_crs
        if kind == "local" and convention == "mer":
            a, b = b, a  # MER: +X north, +Y east
    _check_finite(path, t.where, a, b)

    if site is None:
        if kind == "local":
            raise InputError(
                f"{path}: positions are local x/y metres and the project has no site yet: "
                "pass --crs (for easting/northing or lon/lat) or add a basemap first")
        lon0, lat0 = to_lonlat(a, b, src if kind == "projected" else None, body_crs)
        site = new_site(lon0, lat0, path)
    if kind == "geographic":
        x, y = lonlat_to_site(a, b, site, src)
    elif kind == "projected":
        x, y = site.from_projected(a, b, src)
    else:
        placed = site.place_ground((0.0, 0.0), np.column_stack([a, b]))
        x, y = placed[:, 0], placed[:, 1]

    if z_up is None:
        if cz is not None:
            z = t.numbers(cz, required=False)
            z_up = -z if convention == "mer" else z
        elif (ce_ := col("elev")) is not None:
            z_up = t.numbers(ce_, required=False)
    ch = col("heading")
    heading = t.numbers(ch, required=False) % 360.0 if ch else None
    cp = col("pairs")
    pairs = t.ints("pairs", 0) if cp else None
    for k in ("sol", "site", "drive", "end_sol"):
        col(k)
    keep = [c for c in t.cols if c not in used]
    props = [{c: v for c in keep if (v := jsonable(t.cols[c][i])) is not None}
             for i in range(len(t))]
    trav = Traverse.from_xy(
        np.column_stack([x, y]), sol=t.ints("sol", -1), site=t.ints("site", -1),
        drive=t.ints("drive", -1), z=z_up, heading=heading, pairs=pairs,
        props=props if any(props) else None,
    )
    return trav, site
