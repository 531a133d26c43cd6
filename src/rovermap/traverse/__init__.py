"""Traverse import: read a rover path from CSV, GeoJSON, KML, shapefile, GeoPackage or the MER
Analyst's Notebook table into a :class:`~rovermap.models.Traverse` in the site frame.

Formats (``fmt``, detected from the extension and, for tables, the columns):

* ``csv`` -- delimited text (comma, tab or semicolon), one row per position, flexible
  case-insensitive columns: ``sol``, ``site``, ``drive``; positions as ``x``/``y`` (site-frame
  metres, or in ``crs``), ``easting``/``northing`` (in ``crs``, default the site's projection) or
  ``lon``/``lat`` (degrees, planetocentric east); optional ``z`` (or ``elev``), ``heading``
  (degrees clockwise from north) and ``pairs`` (Navcam stereo pairs).  Other columns are kept
  in ``Traverse.props``.
* ``geojson``, ``kml``, ``shp``, ``gpkg`` -- points (one row each) or lines (one row per vertex),
  with the same property names; read in the CRS the file carries (see :mod:`.vector`).
* ``mer`` -- the Analyst's Notebook table (``SITE, DRIVE, START_SOL, END_SOL, RAW_X/Y/Z,
  CORRECTED_X/Y``) as CSV or shapefile/GeoPackage attributes, detected by its columns: the
  chained RAW path goes to ``Traverse.xy``, CORRECTED to ``Traverse.corrected_xy`` (see
  :mod:`.mer`).

``convention="mer"`` reads local ``x``/``y``/``z`` as MER site frames (+X north, +Y east,
+Z down) and converts them to x east / y north / z up, once, here.

Tables are read by the one tabular reader (:mod:`rovermap.tables`) and CRSs follow the one CRS
policy (:func:`rovermap.body.resolve_crs`: an Earth CRS is an error naming the file unless
``--crs`` gives the body's).  Local metres (RAW odometry, ``x``/``y``) are ground metres placed
with the site's local scale (:meth:`rovermap.body.SiteFrame.place_ground`).  Which points are
correctable locations: :mod:`.locations` (pairs from a PDS index: :mod:`.pds`); the imported
reference path and ``adopt-reference``: :mod:`.reference`.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Literal

import numpy as np

from ..body import SiteFrame
from ..errors import InputError, InputNotFoundError
from ..models import Traverse
from .mer import build_mer, is_mer_table
from .tables import POSITION_SOURCES, Table, build_traverse, read_csv
from .vector import read_vector

FORMATS = ("csv", "geojson", "kml", "shp", "gpkg", "mer")
EXTENSIONS = {
    ".csv": "csv", ".tsv": "csv", ".txt": "csv", ".tab": "csv",
    ".geojson": "geojson", ".json": "geojson", ".kml": "kml",
    ".shp": "shp", ".gpkg": "gpkg",
}

__all__ = ["FORMATS", "UpdatePlan", "detect_format", "plan_update", "read_traverse",
           "read_traverse_with_site", "take_rows"]


def detect_format(path: str | os.PathLike[str]) -> str:
    """The reader for ``path`` from its extension (``mer`` is decided from the columns)."""
    ext = Path(path).suffix.lower()
    if ext not in EXTENSIONS:
        raise InputError(f"{path}: unknown traverse format {ext or '(no extension)'!r}; "
                         f"use --format with one of {', '.join(FORMATS)}")
    return EXTENSIONS[ext]


def _table(p: Path, fmt: str) -> Table:
    if fmt == "mer":
        fmt = "csv" if p.suffix.lower() not in (".shp", ".gpkg") else p.suffix.lower()[1:]
    if fmt == "csv":
        return read_csv(p)
    return read_vector(p, fmt)


def read_traverse_with_site(
    path: str | os.PathLike[str],
    *,
    site: SiteFrame | None,
    crs: str | None = None,
    convention: Literal["enu", "mer"] = "enu",
    fmt: str | None = None,
    origin: tuple[float, float] | None = None,
    positions: str = "auto",
    notes: list[str] | None = None,
) -> tuple[Traverse, SiteFrame]:
    """Read a traverse; return it with the site frame it is in.

    ``positions`` (``auto``, ``geometry``, ``columns``) picks between a vector file's feature
    geometry and its coordinate columns where it has both; when they disagree by more than a
    few metres a message saying so, which was used and why is appended to ``notes``.

    When ``site`` is None a site is created at the first point (for the MER table, in the
    table's own equirectangular projection), so that an empty project can import a traverse.
    ``crs`` (PROJ string, WKT or authority code such as ``IAU_2015:49900``) is the CRS of the
    positions when the file carries none -- for the MER table, of ``CORRECTED_X/Y``.
    ``origin`` (MER tables only) puts the first row's reported position there instead of at its
    CORRECTED position.  Bad input raises :class:`~rovermap.errors.InputError` naming the file,
    the line or feature and the problem.
    """
    p = Path(path)
    if not p.exists():
        raise InputNotFoundError(f"{p}: no such file")
    if p.is_dir():
        raise InputError(f"{p}: is a folder, not a traverse file")
    if p.stat().st_size == 0:
        raise InputError(f"{p}: the file is empty")
    fmt = fmt.lower() if fmt else detect_format(p)
    if fmt not in FORMATS:
        raise InputError(f"unknown traverse format {fmt!r}; use one of {', '.join(FORMATS)}")
    if convention not in ("enu", "mer"):
        raise InputError(f"unknown frame convention {convention!r} (use 'enu' or 'mer')")
    if positions not in POSITION_SOURCES:
        raise InputError(f"unknown position source {positions!r} (use one of "
                         f"{', '.join(POSITION_SOURCES)})")
    t = _table(p, fmt)
    if fmt == "mer" or is_mer_table(t):
        if not is_mer_table(t):
            raise InputError(f"{p}: not an Analyst's Notebook table: need columns SITE, DRIVE, "
                             f"RAW_X, RAW_Y, CORRECTED_X, CORRECTED_Y; found {list(t.cols)}")
        return build_mer(t, site=site, crs=crs, convention=convention, origin=origin,
                         positions=positions, notes=notes)
    return build_traverse(t, site=site, crs=crs, convention=convention, positions=positions,
                          notes=notes)


def read_traverse(
    path: str | os.PathLike[str],
    *,
    site: SiteFrame | None,
    crs: str | None = None,
    convention: Literal["enu", "mer"] = "enu",
    fmt: str | None = None,
) -> Traverse:
    """Read a traverse file into the site frame ``site`` (see :func:`read_traverse_with_site`).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> from rovermap.body import SiteFrame
    >>> f = pathlib.Path(tempfile.mkdtemp()) / "t.csv"
    >>> _ = f.write_text("Sol,Site,Drive,X,Y\\n1,1,0,0,0\\n2,1,10,3.5,-2\\n")
    >>> t = read_traverse(f, site=SiteFrame.from_reference(lat=-14.57, lon=175.47))
    >>> t.xy.round(6).tolist(), t.drive.tolist()     # local metres: ground metres, to 1e-7
    ([[0.0, 0.0], [3.5, -2.0]], [0, 10])
    """
    return read_traverse_with_site(path, site=site, crs=crs, convention=convention, fmt=fmt)[0]


# -- update (a new downlink) ---------------------------------------------------------------------
class UpdatePlan:
    """What ``rovermap traverse update`` will do: which rows of the new file to append."""

    def __init__(self, new_rows: np.ndarray, matched_new: np.ndarray,
                 matched_old: np.ndarray, changed: int) -> None:
        self.new_rows = new_rows        #: rows of the new file to append, in order
        self.matched_new = matched_new  #: rows of the new file that are already stored ...
        self.matched_old = matched_old  #: ... and the stored rows they match
        self.matched = int(matched_new.size)
        self.changed = changed          #: matched rows whose position moved by over 1 cm

    def __repr__(self) -> str:
        return (f"UpdatePlan(append={self.new_rows.size}, matched={self.matched}, "
                f"changed={self.changed})")


def _keys(t: Traverse) -> list[tuple[object, ...]]:
    """Row identities: (site, drive, occurrence), or (sol, x, y, occurrence) without them."""
    known = bool(len(t)) and bool((t.site >= 0).all() and (t.drive >= 0).all())
    seen: dict[tuple[object, ...], int] = {}
    out = []
    for i in range(len(t)):
        if known:
            k: tuple[object, ...] = (int(t.site[i]), int(t.drive[i]))
        else:
            k = (int(t.sol[i]), round(float(t.xy[i, 0]), 3), round(float(t.xy[i, 1]), 3))
        n = seen.get(k, 0)
        seen[k] = n + 1
        out.append((*k, n))
    return out


def plan_update(existing: Traverse, new: Traverse, *, path: str | os.PathLike[str]) -> UpdatePlan:
    """Match the rows of a new downlink against the stored traverse; only appending is allowed.

    Rows are matched by ``(site, drive)`` (with an occurrence count, since a rover can report
    the same site/drive on several sols).  The rows of ``new`` that match stored rows must be
    the stored rows ``j..end`` in their stored order (a full re-export has ``j = 0``; a partial
    downlink may overlap the end), and must come before every new row; new rows must not sort
    before the last stored row.  Otherwise the update would reorder or remove points (and so
    invalidate the anchors, which are row indices) and :class:`InputError` is raised.
    """
    ek = _keys(existing)
    nk = _keys(new)
    pos = {k: i for i, k in enumerate(ek)}
    idx = np.array([pos.get(k, -1) for k in nk], dtype=np.int64)
    matched = np.nonzero(idx >= 0)[0]
    fresh = np.nonzero(idx < 0)[0]
    if matched.size:
        m = idx[matched]
        if (np.diff(m) != 1).any():
            bad = int(matched[np.nonzero(np.diff(m) != 1)[0][0] + 1])
            raise InputError(
                f"{path}: update would reorder or remove points: row {bad + 1} "
                f"({_label(new, bad)}) does not follow the stored row it matches in order; "
                "an update may only append rows")
        if m[-1] != len(existing) - 1:
            miss = int(m[-1]) + 1
            raise InputError(
                f"{path}: update would remove points: stored point {miss} "
                f"({_label(existing, miss)}) is missing from the new file")
        if fresh.size and fresh[0] < matched[-1]:
            raise InputError(
                f"{path}: update would reorder points: new row {int(fresh[0]) + 1} "
                f"({_label(new, int(fresh[0]))}) comes before stored rows")
    if fresh.size and len(existing) and (existing.site >= 0).all() and (new.site >= 0).all():
        last = (int(existing.site[-1]), int(existing.drive[-1]))
        first = (int(new.site[fresh[0]]), int(new.drive[fresh[0]]))
        if first < last:
            raise InputError(
                f"{path}: update would reorder points: new row {int(fresh[0]) + 1} "
                f"({_label(new, int(fresh[0]))}) comes before the last stored point "
                f"(site {last[0]}, drive {last[1]})")
    changed = 0
    if matched.size:
        dd = np.hypot(*(new.xy[matched] - existing.xy[idx[matched]]).T)
        changed = int((dd > 0.01).sum())
    return UpdatePlan(fresh, matched, idx[matched], changed)


def _label(t: Traverse, i: int) -> str:
    return f"site {int(t.site[i])}, drive {int(t.drive[i])}, sol {int(t.sol[i])}"


def take_rows(t: Traverse, rows: np.ndarray) -> Traverse:
    """The traverse restricted to ``rows``."""
    return Traverse(
        xy=t.xy[rows], sol=t.sol[rows], site=t.site[rows], drive=t.drive[rows], z=t.z[rows],
        heading=t.heading[rows], pairs=t.pairs[rows],
        corrected_xy=None if t.corrected_xy is None else t.corrected_xy[rows],
        props=None if t.props is None else [t.props[int(i)] for i in rows],
    )
