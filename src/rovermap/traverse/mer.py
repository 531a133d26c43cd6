"""The MER Analyst's Notebook traverse table (``SITE, DRIVE, START_SOL, END_SOL, RAW_X/Y/Z,
CORRECTED_X/Y``), as CSV or as the attribute table of a shapefile/GeoPackage.

What the published Spirit table holds (``../shared/realdata/traverse/mer2_spirit``, 8,804 rows;
measured with this module, checked in ``tests/traverse/test_real.py``):

* ``CORRECTED_X/Y`` are equirectangular metres on the Mars 2000 sphere with central meridian
  175.5 E and standard parallel 0: ``sites.csv`` lat/lon reproduce them to 3e-9 m with
  ``x = R (lon - 175.5 deg)``, ``y = R lat``.
* ``RAW_X/Y`` are **not** restarted at each site: at all 138 site changes the first row of the
  new site repeats the previous row's RAW position (median jump 0.000 m, the same as the
  CORRECTED jump there to a median 0.001 m), so the table's RAW column is already the chained,
  rover-reported path from the landing site, and chaining is the identity.  (Tables whose RAW
  positions restart near (0, 0) at each site are chained here: each site's frame origin is put
  where the rover reported itself on the last row of the previous site.)
* In this export ``RAW_X`` grows eastward and ``RAW_Y`` northward: fitting RAW steps to
  CORRECTED steps gives ``dE = 0.964 dX + 0.025 dY``, ``dN = -0.012 dX + 0.979 dY``.  So the table
  is read with ``--convention enu`` (the default); ``mer`` (+X north, +Y east) would swap the axes,
  and is refused for a table whose CORRECTED columns contradict it.  ``RAW_Z`` is all zero.
* RAW steps are the rover's odometry, in ground metres: placed as equirectangular metres of the
  table's projection (lat_ts = 0) every drive came out 1 - cos(14.6 deg) = 3.2 % short east
  (median 2.3 %, issue 10).  So a site created from the table keeps its central meridian but
  takes true scale at the site (lat_ts = the site's latitude), and the reported path is
  ``CORRECTED[first] + RAW - RAW[first]`` placed step by step with the site's local scale
  (:meth:`~rovermap.body.SiteFrame.place_ground`): the start is where the team put the landing,
  and every drive is as long on the sphere as the rover measured it (checked to 0.1 % in
  ``tests/traverse/test_real.py``).  CORRECTED stays reference data, converted from its own
  projection.  The reported path then ends 263 m from CORRECTED (169 m when RAW was read as
  lat_ts = 0 metres; the fit above is also more isotropic that way, 0.964 east / 0.979 north
  against 0.933 / 0.979 in ground metres, so the table's RAW may have been made in projected
  metres: ``--raw-units`` is not offered yet, see the issue-10 report).
"""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np
import pyproj

from ..body import MARS, SiteFrame, equirectangular_crs, resolve_crs
from ..errors import InputError
from ..models import Traverse
from ..tables import Table, norm
from ..types import FloatArray
from .tables import _check_finite, _crs, body_lonlat, check_table, compare_positions

REQUIRED = ("site", "drive", "rawx", "rawy", "correctedx", "correctedy")

#: Known Analyst's Notebook projections, by the latitude band their CORRECTED_Y falls in.
KNOWN_FRAMES: tuple[tuple[str, float, float, float, float], ...] = (
    # name, lat_min, lat_max, lon_c, lat_ts
    ("MER-A Spirit (Gusev)", -15.5, -13.5, 175.5, 0.0),
)


def is_mer_table(t: Table) -> bool:
    """True when the table has the Analyst's Notebook columns."""
    names = {norm(c) for c in t.cols}
    return all(r in names for r in REQUIRED)


def _col(t: Table, name: str) -> str | None:
    for c in t.cols:
        if norm(c) == name:
            return c
    return None


def _fit_eqc(
    cx: FloatArray, cy: FloatArray, lon: FloatArray, lat: FloatArray, radius: float
) -> tuple[float, float] | None:
    """(lon_c, lat_ts) of an equirectangular projection reproducing (cx, cy) from lon/lat."""
    ok = np.isfinite(lon) & np.isfinite(lat) & np.isfinite(cx)
    if ok.sum() < 2:
        return None
    lr = np.radians(lon[ok])
    if np.ptp(lr) == 0:
        return None
    a, b = np.polyfit(lr, cx[ok], 1)
    if np.abs(np.polyval([a, b], lr) - cx[ok]).max() > 1.0:
        return None
    if np.abs(radius * np.radians(lat[ok]) - cy[ok]).max() > 1.0:
        return None
    c = a / radius
    lat_ts = 0.0 if abs(c - 1.0) < 1e-5 else math.degrees(math.acos(min(c, 1.0)))
    lon_c = round(math.degrees(-b / a), 4)
    return lon_c, lat_ts


def _steps_fit(raw: FloatArray, cor: FloatArray) -> float:
    """Mean cosine between RAW and CORRECTED steps longer than 1 m."""
    dr, dc = np.diff(raw, axis=0), np.diff(cor, axis=0)
    lr, lc = np.hypot(*dr.T), np.hypot(*dc.T)
    k = (lr > 1.0) & (lc > 1.0)
    if k.sum() < 3:
        return float("nan")
    return float(((dr[k] * dc[k]).sum(axis=1) / (lr[k] * lc[k])).mean())


def chain_sites(raw: FloatArray, site: np.ndarray) -> tuple[FloatArray, bool]:
    """The rover-reported path in one frame, and whether the RAW positions were per-site.

    Per-site frames are recognised when, at the site changes, RAW positions sit closer to (0, 0)
    than to the previous row (median over the changes).  Chaining puts each site's frame so
    that its first row coincides with the previous row: ``G[s:e] = G[s-1] + RAW[s:e] - RAW[s]``.
    """
    starts = np.nonzero(site[1:] != site[:-1])[0] + 1
    if starts.size == 0:
        return raw.copy(), False
    jump = np.hypot(*(raw[starts] - raw[starts - 1]).T)
    at0 = np.hypot(*raw[starts].T)
    if not np.median(at0) < np.median(jump):
        return raw.copy(), False
    g = raw.copy()
    bounds = np.concatenate([starts, [len(raw)]])
    for s, e in itertools.pairwise(bounds):
        g[s:e] = g[s - 1] + (raw[s:e] - raw[s])
    return g, True


def build_mer(
    t: Table, *, site: SiteFrame | None, crs: str | None, convention: str,
    origin: tuple[float, float] | None = None, positions: str = "auto",
    notes: list[str] | None = None,
) -> tuple[Traverse, SiteFrame]:
    """Interpret an Analyst's Notebook traverse table (see the module docstring).

    As a shapefile/GeoPackage the table has feature geometry too; where it disagrees with the
    columns (Spirit's ``MERA_TRAVERSE.shp``: 440 m at the start) a note says so
    (:func:`~.tables.compare_positions`).  The reference positions come from the columns
    (the table's own values; the geometry is a later conversion) unless ``positions`` is
    ``"geometry"``.
    """
    path = t.path
    check_table(t, convention)
    c = {name: _col(t, name) for name in
         (*REQUIRED, "rawz", "startsol", "endsol", "lon", "lat", "sol")}
    missing = [name.upper() for name in REQUIRED if c[name] is None]
    if missing:
        raise InputError(f"{path}: an Analyst's Notebook traverse table needs the column(s) "
                         f"{', '.join(missing)}")
    req = {name: col for name in REQUIRED if (col := c[name]) is not None}
    site_no = t.numbers(req["site"]).astype(np.int64)
    drive = t.numbers(req["drive"]).astype(np.int64)
    solc = c["startsol"] or c["sol"]
    sol = (t.numbers(solc, required=False) if solc else np.full(len(t), np.nan))
    end_sol = t.numbers(c["endsol"], required=False) if c["endsol"] else sol
    rx = t.numbers(req["rawx"], what="RAW_X")
    ry = t.numbers(req["rawy"], what="RAW_Y")
    rz = t.numbers(c["rawz"], required=False) if c["rawz"] else np.full(len(t), np.nan)
    cx = t.numbers(req["correctedx"], required=False)
    cy = t.numbers(req["correctedy"], required=False)
    _check_finite(path, t.where, rx, ry)
    lon = t.numbers(c["lon"], required=False) if c["lon"] else None
    lat = t.numbers(c["lat"], required=False) if c["lat"] else None

    # rows in (SITE, DRIVE, START_SOL) order (the shapefile export is not); stable for ties
    solkey = np.where(np.isfinite(sol), sol, -1)
    order = np.lexsort((np.arange(len(t)), solkey, drive, site_no))
    site_no, drive, sol, end_sol = site_no[order], drive[order], sol[order], end_sol[order]
    rx, ry, rz, cx, cy = rx[order], ry[order], rz[order], cx[order], cy[order]
    if lon is not None and lat is not None:
        lon, lat = lon[order], lat[order]
    feat = t.extra.get("feature_xy")
    if feat is not None:
        feat = np.asarray(feat, dtype=np.float64)[order]

    if convention == "mer":
        east, north, up = ry, rx, -rz
    else:
        east, north, up = rx, ry, rz
    raw = np.column_stack([east, north])
    cor = np.column_stack([cx, cy])
    has_cor = np.isfinite(cor).all(axis=1)

    if has_cor.sum() >= 3:
        here = _steps_fit(raw[has_cor], cor[has_cor])
        other = _steps_fit(raw[has_cor][:, ::-1], cor[has_cor])
        if np.isfinite(here) and np.isfinite(other) and other > here + 0.3:
            alt = "enu" if convention == "mer" else "mer"
            raise InputError(
                f"{path}: RAW_X/RAW_Y steps disagree with CORRECTED_X/Y (east, north) under "
                f"--convention {convention} (mean cosine {here:.2f}) but agree under "
                f"--convention {alt} ({other:.2f}); pass --convention {alt}")

    # the CRS of CORRECTED_X/Y
    body = site.body if site else MARS
    radius = body.radius_m
    cor_crs: pyproj.CRS | None = _crs(crs, path, body)
    eqc: tuple[float, float] | None = None
    if cor_crs is None and has_cor.any():
        if lon is not None and lat is not None:
            eqc = _fit_eqc(cx, cy, lon, lat, radius)
        if eqc is None:
            lat_deg = math.degrees(float(np.nanmedian(cy)) / radius)
            for _name, lo, hi, lon_c, lat_ts in KNOWN_FRAMES:
                if lo <= lat_deg <= hi:
                    eqc = (lon_c, lat_ts)
                    break
        if eqc is None:
            raise InputError(
                f"{path}: cannot tell the projection of CORRECTED_X/CORRECTED_Y (no LON/LAT "
                "columns and not a known mission frame): pass --crs")
        cor_crs = equirectangular_crs(body, eqc[0], eqc[1])

    if feat is not None and cor_crs is not None and np.isfinite(feat).any():
        gsrc = resolve_crs(str(path), body=body, stated=t.geom_crs)
        glon, glat = body_lonlat(feat[:, 0], feat[:, 1], gsrc, body)
        if lon is not None and lat is not None:
            qlon, qlat, what = lon, lat, f"{c['lon']}/{c['lat']}"
        else:
            qlon, qlat = body_lonlat(cx, cy, cor_crs, body)
            what = f"{c['correctedx']}/{c['correctedy']}"
        used = "geometry" if positions == "geometry" else "columns"
        note = compare_positions(
            path, (glon, glat), (qlon, qlat), body, columns=what, used=used,
            why="asked for" if positions != "auto" else
            "the Analyst's Notebook values; the geometry is a later conversion")
        if note and notes is not None:
            notes.append(note)
        if used == "geometry":
            to_cor = pyproj.Transformer.from_crs(body.crs, cor_crs, always_xy=True)
            gx, gy = to_cor.transform(glon, glat)
            good = np.isfinite(gx) & np.isfinite(gy)
            cx = np.where(good, gx, cx)
            cy = np.where(good, gy, cy)
            cor = np.column_stack([cx, cy])
            has_cor = np.isfinite(cor).all(axis=1)

    chained, per_site = chain_sites(raw, site_no)
    first_cor = int(np.argmax(has_cor)) if has_cor.any() else -1
    if cor_crs is not None and first_cor >= 0:
        if site is None:
            tr = pyproj.Transformer.from_crs(cor_crs, body.crs, always_xy=True)
            lon0, lat0 = tr.transform(cx[first_cor], cy[first_cor])
            # the table's central meridian, true scale at the site (site metres are ground
            # metres there; the table's lat_ts = 0 would make them 1/cos(lat) long east)
            kw: dict[str, Any] = {"lat_ts": float(lat0)}
            if eqc is not None:
                kw["lon_c"] = eqc[0]
            site = SiteFrame.from_reference(lat=float(lat0), lon=float(lon0), body=body, **kw)
        cxs, cys = site.from_projected(cx, cy, cor_crs)
        corrected = np.column_stack([cxs, cys])
        corrected[~has_cor] = np.nan
        # the reported path starts where the team put the first row; RAW steps are ground
        # metres (the rover's odometry), placed with the site's local scale
        xy = site.place_ground(corrected[first_cor], chained - chained[first_cor])
    else:
        if site is None:
            raise InputError(f"{path}: no CORRECTED positions to place the traverse and the "
                             "project has no site yet: add a basemap first")
        corrected = None
        xy = site.place_ground((0.0, 0.0), chained)
    if origin is not None:
        xy = site.place_ground(np.asarray(origin, dtype=np.float64), chained - chained[0])

    props = [{"end_sol": None if not np.isfinite(es) else int(es),
              "raw": [float(a), float(b), None if not np.isfinite(z) else float(z)],
              "per_site_frames": per_site} if i == 0 else
             {"end_sol": None if not np.isfinite(es) else int(es),
              "raw": [float(a), float(b), None if not np.isfinite(z) else float(z)]}
             for i, (es, a, b, z) in enumerate(zip(end_sol, east, north, up, strict=True))]
    trav = Traverse.from_xy(
        xy, sol=np.where(np.isfinite(sol), sol, -1).astype(np.int64), site=site_no,
        drive=drive, z=up, corrected_xy=corrected, props=props,
    )
    return trav, site
