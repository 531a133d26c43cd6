"""Tabular traverse readers and the shared column/CRS logic.

Every reader produces a :class:`Table` (columns of raw values, one label per row naming the
line or feature for error messages, optional geometry with the CRS the file carries) and
:func:`build_traverse` turns it into a :class:`~rovermap.models.Traverse` in the site frame.

Column names are matched case-insensitively, ignoring spaces, underscores and punctuation
(``Easting_m``, ``EASTING (m)`` and ``easting`` are the same column); see :data:`ALIASES`.
"""

from __future__ import annotations

import csv
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyproj

from ..body import MARS, SiteFrame
from ..errors import InputError
from ..models import Traverse
from ..types import FloatArray

ALIASES: dict[str, tuple[str, ...]] = {
    "sol": ("sol", "startsol", "solstart", "firstsol", "sols", "solnumber"),
    "end_sol": ("endsol", "solend", "lastsol"),
    "site": ("site", "rmcsite", "siteindex", "siteid", "sitenumber"),
    "drive": ("drive", "rmcdrive", "driveindex", "driveid", "drivenumber"),
    "x": ("x", "xm", "localx", "sitex"),
    "y": ("y", "ym", "localy", "sitey"),
    "z": ("z", "zm", "localz", "sitez"),
    "easting": ("easting", "eastingm", "east", "e"),
    "northing": ("northing", "northingm", "north", "n"),
    "lon": ("lon", "longitude", "long", "lng", "londeg", "longitudedeg", "lone", "eastlon"),
    "lat": ("lat", "latitude", "latdeg", "latitudedeg"),
    "elev": ("elev", "elevation", "elevm", "elevationm", "height", "alt", "altitude",
             "elevgeoid"),
    "heading": ("heading", "headingdeg", "yaw", "yawdeg", "azimuth"),
    "pairs": ("pairs", "navcampairs", "stereopairs", "npairs", "numpairs", "navcam",
              "navcamstereopairs", "nstereopairs"),
}


def norm(name: str) -> str:
    """A column name reduced for matching: lower case, letters and digits only."""
    return re.sub(r"[^0-9a-z]", "", str(name).lower())


@dataclass
class Table:
    """Rows read from a file, before any interpretation."""

    path: Path
    cols: dict[str, list[Any]]
    where: list[str]
    geom: FloatArray | None = None
    geom_z: FloatArray | None = None
    geom_crs: str | None = None
    kind: str = "table"
    extra: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return len(self.where)

    def find(self, key: str) -> str | None:
        """The file's column for the logical column ``key`` (see :data:`ALIASES`), or None."""
        wanted = ALIASES.get(key, (key,))
        by_norm = {norm(c): c for c in self.cols}
        for w in wanted:
            if w in by_norm:
                return by_norm[w]
        return None

    def numbers(self, col: str, *, required: bool = True, what: str | None = None) -> FloatArray:
        """Column ``col`` as floats; empty cells are NaN (an error when ``required``)."""
        out = np.empty(len(self), dtype=np.float64)
        comma = self.extra.get("decimal_comma", False)
        for i, v in enumerate(self.cols[col]):
            if v is None or (isinstance(v, str) and not v.strip()):
                if required:
                    raise InputError(f"{self.path}: {self.where[i]}: column {col!r} is empty"
                                     + (f" ({what})" if what else ""))
                out[i] = np.nan
                continue
            if isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool):
                out[i] = float(v)
                continue
            s = str(v).strip()
            try:
                out[i] = float(s)
            except ValueError:
                try:
                    if not comma:
                        raise ValueError(s) from None
                    out[i] = float(s.replace(",", "."))
                except ValueError:
                    raise InputError(f"{self.path}: {self.where[i]}: column {col!r} value "
                                     f"{s!r} is not a number") from None
        return out

    def ints(self, key: str, fill: int) -> np.ndarray:
        col = self.find(key)
        if col is None:
            return np.full(len(self), fill, dtype=np.int64)
        v = self.numbers(col, required=False)
        bad = np.isfinite(v) & (v != np.round(v))
        if bad.any():
            i = int(np.nonzero(bad)[0][0])
            raise InputError(f"{self.path}: {self.where[i]}: column {col!r} value "
                             f"{self.cols[col][i]!r} is not an integer")
        return np.where(np.isfinite(v), v, fill).astype(np.int64)


# -- CSV -----------------------------------------------------------------------------------------
def read_csv(path: Path) -> Table:
    """A delimited text table (comma, tab or semicolon; ``#`` comment lines are skipped).

    With a tab or semicolon delimiter a decimal comma (``-0,06``) is accepted.
    """
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        text = path.read_text(encoding="latin-1")
    lines = text.splitlines()
    body = [ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if not body:
        raise InputError(f"{path}: empty file (no header and no rows)")
    head = body[0]
    delim = max((",", "\t", ";"), key=head.count)
    if head.count(delim) == 0:
        delim = ","
    reader = csv.reader(lines, delimiter=delim)
    header: list[str] | None = None
    rows: list[list[str]] = []
    where: list[str] = []
    for row in reader:
        if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
            continue
        if header is None:
            header = [h.strip() for h in row]
            continue
        if len(row) != len(header):
            raise InputError(f"{path}: line {reader.line_num}: {len(row)} fields, the header "
                             f"has {len(header)}")
        rows.append(row)
        where.append(f"line {reader.line_num}")
    assert header is not None
    if not rows:
        raise InputError(f"{path}: no data rows after the header")
    dup = {h for h in header if header.count(h) > 1}
    if dup:
        raise InputError(f"{path}: duplicate column name(s) {sorted(dup)}")
    cols = {h: [r[j] for r in rows] for j, h in enumerate(header)}
    return Table(path, cols, where, extra={"decimal_comma": delim != ","})


# -- interpretation ------------------------------------------------------------------------------
def _crs(crs: str | None, path: Path) -> pyproj.CRS | None:
    if crs is None:
        return None
    try:
        return pyproj.CRS.from_user_input(crs)
    except pyproj.exceptions.CRSError as exc:
        raise InputError(f"{path}: cannot understand the CRS {crs!r}: {exc}") from None


def _is_earth_default(c: pyproj.CRS) -> bool:
    """True for WGS 84-like geographic CRSs: what GeoJSON/KML imply when they say nothing."""
    e = c.ellipsoid
    return c.is_geographic and e is not None and abs(e.semi_major_metre - 6378137.0) < 1000.0


def lonlat_to_site(
    lon: FloatArray, lat: FloatArray, site: SiteFrame, src: pyproj.CRS | None
) -> tuple[FloatArray, FloatArray]:
    """Geographic degrees (in ``src``, default the body's) -> site metres."""
    if src is None or _is_earth_default(src) or src.equals(site.body.crs):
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
    t: Table, *, site: SiteFrame | None, crs: str | None, convention: str
) -> tuple[Traverse, SiteFrame]:
    """Interpret a generic table or vector layer; see :func:`rovermap.traverse.read_traverse`."""
    path = t.path
    check_table(t, convention)
    user_crs = _crs(crs, path)
    body_crs = (site.body if site else MARS).crs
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
        src = user_crs or (pyproj.CRS(t.geom_crs) if t.geom_crs else None)
        kind = "projected" if (src is not None and src.is_projected) else "geographic"
        if t.geom_z is not None and np.isfinite(t.geom_z).any():
            z_up = t.geom_z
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
        x, y = np.asarray(a, float), np.asarray(b, float)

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
    props = [{c: v for c in keep if (v := _jsonable(t.cols[c][i])) is not None}
             for i in range(len(t))]
    trav = Traverse.from_xy(
        np.column_stack([x, y]), sol=t.ints("sol", -1), site=t.ints("site", -1),
        drive=t.ints("drive", -1), z=z_up, heading=heading, pairs=pairs,
        props=props if any(props) else None,
    )
    return trav, site


def _jsonable(v: Any) -> Any:
    if isinstance(v, (np.integer,)):
        return int(v)
    if isinstance(v, (np.floating,)):
        return None if not np.isfinite(v) else float(v)
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (str, int, float, bool)) or v is None:
        return v
    return str(v)
