"""Readers for place names (science targets, named features) and per-location metadata.

The paper's Map view "can also overlay icons with place names that correspond to science
targets and other named features", and each Navcam location's marker can "query mission data
from other instruments that were acquired at that location or ... view activity plans"
(section III.A).  This module turns user files into :class:`~rovermap.models.Place` objects in
site metres and into ``(site, drive, kind, data)`` location-metadata records; the CLI stores
them with :meth:`Project.add_places` / :meth:`Project.add_location_meta` in one transaction.

Places
------
* **GeoJSON** (``.geojson``/``.json``): Point features with a name property (``name``,
  ``target``, ``target_name``, ``label`` or ``title``, any case; or ``name_field``).
  Coordinates are body lon/lat unless ``crs`` (or the file's top-level ``crs`` member) names
  another CRS; a member naming WGS 84/CRS84 is read as plain lon/lat, since RFC 7946 readers
  label every GeoJSON so.
* **CSV** (``.csv``/``.tsv``/``.txt``; ``,`` ``;`` tab or ``|`` separated) with a name column,
  an optional ``kind`` column and one coordinate pair.  Without ``crs``: ``x``/``y`` are site
  metres, ``lon``/``lat`` (``longitude``/``latitude``, ``lon_dd``/``lat_dd``) body degrees,
  ``easting``/``northing`` (``easting_m``/``northing_m``) metres in the site's projection.
  With a geographic ``crs``, ``lon``/``lat`` are in it; with a projected one,
  ``easting``/``northing`` (or ``x``/``y``) are.
* **GeoPackage, Shapefile, KML** through GDAL (first layer, Point geometries; KML is read as
  body lon/lat, as Google Earth's Mars mode writes it).

Every other attribute goes into ``Place.props``.  Tables are read by the one tabular reader
(:mod:`rovermap.tables`: delimiters, comments, column aliases, JSON-safe values) and CRSs follow
the one CRS policy (:func:`rovermap.body.resolve_crs`): a CRS on another body (WGS 84 given
with ``--crs``, stated by a GeoPackage or shapefile, or named by a GeoJSON ``crs`` member other
than the format's CRS84 default) is refused, naming the file.

Location metadata
-----------------
JSON: a list of objects (or a GeoJSON FeatureCollection, using each feature's properties) with
``site``, ``drive`` and ``kind`` fields (any case); CSV with ``site`` and ``drive`` columns and
a ``kind`` column.  ``kind`` (e.g. ``chemcam``, ``plan``) defaults to the ``kind`` argument
for records without one.  Every other field becomes the record's ``data``.

Bad input raises :class:`~rovermap.errors.InputError` naming the file, the feature or line and
the problem; nothing is returned, so nothing is stored.

Examples
--------
>>> _find({"Name": 1, "x": 2}, "name")
'Name'
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyproj

from .body import SiteFrame, check_body_crs, is_geojson_default, parse_crs, resolve_crs
from .errors import InputError, InputNotFoundError
from .models import Place
from .tables import ALIASES, cell_value, find_column, jsonable, read_csv, read_text

NAME_KEYS = ALIASES["name"]
XY_KEYS = (("x", "y"),)
LONLAT_KEYS = (("lon", "lat"),)
EN_KEYS = (("easting", "northing"),)

JSON_SUFFIXES = (".json", ".geojson")
CSV_SUFFIXES = (".csv", ".tsv", ".txt")
OGR_SUFFIXES = (".gpkg", ".shp", ".kml", ".fgb")


class _NonFinite(float):
    """A NaN/Infinity literal met while parsing JSON (kept so the error can name its field)."""


def _parse_constant(s: str) -> _NonFinite:
    return _NonFinite(s.replace("Infinity", "inf"))


# -- small helpers ---------------------------------------------------------------------------
def _find(d: dict[str, Any], key: str) -> str | None:
    """The key of ``d`` for the logical column ``key`` (:data:`rovermap.tables.ALIASES`)."""
    return find_column(d, key)


def _find_pair(d: dict[str, Any], pairs: Sequence[tuple[str, str]]) -> tuple[str, str] | None:
    for a, b in pairs:
        ka, kb = _find(d, a), _find(d, b)
        if ka is not None and kb is not None:
            return ka, kb
    return None


def _check_finite(value: Any, where: str, field: str = "") -> None:
    """Refuse NaN/Infinity anywhere in a parsed JSON value."""
    if isinstance(value, float) and not math.isfinite(value):
        raise InputError(f"{where}: {'field ' + repr(field) + ' ' if field else ''}"
                         f"is {value!r} (NaN and infinities are not allowed)")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite(v, where, f"{field}.{k}" if field else str(k))
    elif isinstance(value, list):
        for j, v in enumerate(value):
            _check_finite(v, where, f"{field}[{j}]")


def _coord(value: Any, where: str, what: str) -> float:
    if isinstance(value, bool):
        raise InputError(f"{where}: {what} is {value!r}, not a number")
    try:
        v = float(value.strip() if isinstance(value, str) else value)
    except (TypeError, ValueError):
        raise InputError(f"{where}: {what} is {value!r}, not a number") from None
    if not math.isfinite(v):
        raise InputError(f"{where}: {what} is {value!r} (NaN and infinities are not allowed)")
    return v


def _check_path(path: str | os.PathLike[str]) -> Path:
    p = Path(path)
    if not p.exists():
        raise InputNotFoundError(f"{p}: no such file")
    if p.is_dir():
        raise InputError(f"{p}: is a folder, not a file")
    return p


def _kind_of(p: Path, text: str | None = None) -> str:
    """``json``, ``csv`` or ``ogr`` from the suffix (or, for unknown ones, the content)."""
    s = p.suffix.lower()
    if s in JSON_SUFFIXES:
        return "json"
    if s in CSV_SUFFIXES:
        return "csv"
    if s in OGR_SUFFIXES:
        return "ogr"
    head = (text if text is not None else read_text(p)).lstrip()[:1]
    if head in ("{", "["):
        return "json"
    raise InputError(f"{p}: unknown format {s or '(no extension)'!r}; use GeoJSON (.geojson, "
                     ".json), CSV (.csv) or a GDAL vector file (.gpkg, .shp, .kml)")


def _load_json(p: Path) -> Any:
    text = read_text(p)
    try:
        return json.loads(text, parse_constant=_parse_constant)
    except json.JSONDecodeError as exc:
        raise InputError(f"{p}: malformed JSON at line {exc.lineno} column {exc.colno}: "
                         f"{exc.msg}") from None


def _csv_rows(p: Path) -> Iterator[tuple[str, dict[str, str]]]:
    """``(where, row)`` for each data row of a table (:func:`rovermap.tables.read_csv`)."""
    if not read_text(p).strip():
        raise InputError(f"{p}: the file is empty")
    t = read_csv(p)
    for i in range(len(t)):
        yield t.where[i], {k: str(v) for k, v in t.row(i).items()}


class _Transform:
    """File coordinates -> site metres for one CRS (None: body lon/lat)."""

    def __init__(self, site: SiteFrame, crs: pyproj.CRS | None, where: str) -> None:
        self.site = site
        self.crs = crs
        self.geographic = crs is None or crs.is_geographic
        if crs is not None:
            check_body_crs(crs, site.body, where=where)
            if crs.is_geographic:
                self._to_body = pyproj.Transformer.from_crs(crs, site.body.crs, always_xy=True)

    def __call__(self, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if self.crs is None:
            x, y = self.site.from_lonlat(a, b)
        elif self.crs.is_geographic:
            lon, lat = self._to_body.transform(a, b)
            x, y = self.site.from_lonlat(lon, lat)
        else:
            x, y = self.site.from_projected(a, b, self.crs)
        return np.asarray(x, dtype=float).reshape(-1), np.asarray(y, dtype=float).reshape(-1)


def _check_lat(lat: np.ndarray, names: list[str], where: str) -> None:
    bad = np.flatnonzero(np.abs(lat) > 90.0)
    if bad.size:
        j = int(bad[0])
        raise InputError(f"{where} {names[j]}: latitude {float(lat[j])} is outside -90..90 "
                         "(are lon and lat swapped, or is the CRS projected?)")


# -- places ----------------------------------------------------------------------------------
def read_places(
    path: str | os.PathLike[str],
    site: SiteFrame,
    crs: Any = None,
    *,
    kind: str | None = None,
    name_field: str | None = None,
) -> list[Place]:
    """Named targets and features from a GeoJSON, CSV or GDAL vector file, in site metres.

    ``crs`` is the CRS of the file's coordinates (anything :func:`pyproj.CRS.from_user_input`
    takes); by default lon/lat on the site's body (or the CRS the file names).  ``kind`` is the
    kind of places without a ``kind`` attribute (default ``"feature"``); ``name_field`` the
    attribute holding the name (default: the first of :data:`NAME_KEYS` present).
    """
    p = _check_path(path)
    ucrs = resolve_crs(str(p), body=site.body, user=crs)
    fmt = _kind_of(p)
    if fmt == "json":
        places = _places_geojson(p, site, ucrs, kind, name_field)
    elif fmt == "csv":
        places = _places_csv(p, site, ucrs, kind, name_field)
    else:
        places = _places_ogr(p, site, ucrs, kind, name_field)
    if not places:
        raise InputError(f"{p}: no places in the file")
    return places


def _name_kind(props: dict[str, Any], where: str, kind: str | None,
               name_field: str | None) -> tuple[str, str, dict[str, Any]]:
    if name_field is not None:
        nk = _find(props, name_field)
        if nk is None:
            raise InputError(f"{where}: no {name_field!r} attribute")
    else:
        nk = _find(props, "name")
        if nk is None:
            raise InputError(f"{where}: no name (expected one of the attributes "
                             f"{', '.join(NAME_KEYS)}; or pass --name-field)")
    name = props[nk]
    if name is None or (isinstance(name, float) and not math.isfinite(name)) \
            or not str(name).strip():
        raise InputError(f"{where}: the name ({nk!r}) is empty")
    kk = _find(props, "kind")
    k = str(props[kk]).strip() if kk is not None and props[kk] not in (None, "") else ""
    rest = {key: v for key, v in props.items() if key not in (nk, kk)}
    return str(name).strip(), k or kind or "feature", rest


def _places_geojson(p: Path, site: SiteFrame, crs: pyproj.CRS | None, kind: str | None,
                    name_field: str | None) -> list[Place]:
    doc = _load_json(p)
    if isinstance(doc, dict) and doc.get("type") == "FeatureCollection":
        feats = doc.get("features")
        if not isinstance(feats, list):
            raise InputError(f"{p}: 'features' of the FeatureCollection is not a list")
    elif isinstance(doc, dict) and doc.get("type") == "Feature":
        feats = [doc]
    else:
        raise InputError(f"{p}: not a GeoJSON FeatureCollection or Feature")
    if crs is None and isinstance(doc.get("crs"), dict):
        name = (doc["crs"].get("properties") or {}).get("name")
        if isinstance(name, str) and not is_geojson_default(name):
            crs = resolve_crs(str(p), body=site.body, stated=parse_crs(
                name, f"{p}: the file's 'crs' member"))
    tr = _Transform(site, crs, str(p))
    names: list[str] = []
    kinds: list[str] = []
    props_l: list[dict[str, Any]] = []
    coords: list[tuple[float, float]] = []
    for i, f in enumerate(feats, start=1):
        where = f"{p}: feature {i}"
        if not isinstance(f, dict) or f.get("type") != "Feature":
            raise InputError(f"{where}: not a GeoJSON Feature")
        props = f.get("properties") or {}
        if not isinstance(props, dict):
            raise InputError(f"{where}: 'properties' is not an object")
        name, k, rest = _name_kind(props, where, kind, name_field)
        where = f"{where} ({name!r})"
        _check_finite(rest, where)
        g = f.get("geometry")
        if not isinstance(g, dict) or g.get("type") != "Point":
            gt = g.get("type") if isinstance(g, dict) else None
            raise InputError(f"{where}: geometry is {gt or 'missing'}, not a Point")
        c = g.get("coordinates")
        if not isinstance(c, list) or len(c) < 2:
            raise InputError(f"{where}: Point coordinates must be [lon, lat] (got {c!r})")
        a, b = _coord(c[0], where, "the first coordinate"), _coord(c[1], where,
                                                                    "the second coordinate")
        if len(c) > 2 and c[2] is not None and "z" not in rest:
            rest["z"] = _coord(c[2], where, "the third coordinate (z)")
        names.append(name)
        kinds.append(k)
        props_l.append(rest)
        coords.append((a, b))
    return _finish(p, "feature", tr, names, kinds, props_l, coords)


def _finish(p: Path, unit: str, tr: _Transform, names: list[str], kinds: list[str],
            props_l: list[dict[str, Any]], coords: list[tuple[float, float]],
            wheres: list[str] | None = None) -> list[Place]:
    if not coords:
        return []
    a = np.array([c[0] for c in coords], dtype=float)
    b = np.array([c[1] for c in coords], dtype=float)
    labels = wheres or [f"{unit} {i} ({n!r})" for i, n in enumerate(names, start=1)]
    if tr.geographic:
        _check_lat(b, labels, f"{p}:")
    x, y = tr(a, b)
    bad = np.flatnonzero(~(np.isfinite(x) & np.isfinite(y)))
    if bad.size:
        j = int(bad[0])
        raise InputError(f"{p}: {labels[j]}: coordinates ({a[j]}, {b[j]}) cannot be "
                         "converted to site metres")
    return [Place(n, float(xx), float(yy), k, pr)
            for n, xx, yy, k, pr in zip(names, x, y, kinds, props_l, strict=True)]


def _places_csv(p: Path, site: SiteFrame, crs: pyproj.CRS | None, kind: str | None,
                name_field: str | None) -> list[Place]:
    rows = list(_csv_rows(p))
    if not rows:
        raise InputError(f"{p}: no data rows under the header")
    header = dict.fromkeys(rows[0][1])
    if crs is None:
        pair = _find_pair(header, XY_KEYS)
        mode = "site"
        if pair is None:
            pair, mode = _find_pair(header, LONLAT_KEYS), "lonlat"
        if pair is None:
            pair, mode = _find_pair(header, EN_KEYS), "projected"
        tr = _Transform(site, site.crs if mode == "projected" else None, str(p))
    elif crs.is_geographic:
        pair, mode = _find_pair(header, LONLAT_KEYS), "lonlat"
        tr = _Transform(site, crs, str(p))
    else:
        pair, mode = _find_pair(header, (*EN_KEYS, *XY_KEYS)), "projected"
        tr = _Transform(site, crs, str(p))
    if pair is None:
        want = {"site": "x/y (site metres), lon/lat or easting/northing",
                "lonlat": "lon/lat", "projected": "easting/northing or x/y"}[mode]
        raise InputError(f"{p}: no coordinate columns (expected {want}; the header has "
                         f"{', '.join(header)})")
    names: list[str] = []
    kinds: list[str] = []
    props_l: list[dict[str, Any]] = []
    coords: list[tuple[float, float]] = []
    wheres: list[str] = []
    for line, row in rows:
        where = f"{p}: {line}"
        name, k, rest = _name_kind(dict(row), where, kind, name_field)
        a = _coord(row[pair[0]], f"{where} ({name!r})", f"column {pair[0]!r}")
        b = _coord(row[pair[1]], f"{where} ({name!r})", f"column {pair[1]!r}")
        props = {key: cell_value(v) for key, v in rest.items()
                 if key not in pair and v.strip() != ""}
        names.append(name)
        kinds.append(k)
        props_l.append(props)
        coords.append((a, b))
        wheres.append(f"{line} ({name!r})")
    if mode == "site":
        return [Place(n, a, b, k, pr)
                for n, (a, b), k, pr in zip(names, coords, kinds, props_l, strict=True)]
    return _finish(p, "line", tr, names, kinds, props_l, coords, wheres)


def _places_ogr(p: Path, site: SiteFrame, crs: pyproj.CRS | None, kind: str | None,
                name_field: str | None) -> list[Place]:
    import pyogrio.errors
    import pyogrio.raw
    import shapely

    try:
        meta, _, geoms, fields = pyogrio.raw.read(p)
    except pyogrio.errors.DataSourceError as exc:
        raise InputError(f"{p}: GDAL cannot read it: {exc}") from None
    if geoms is None:
        raise InputError(f"{p}: the layer has no geometry column")
    if crs is None and meta.get("crs"):
        crs = resolve_crs(str(p), body=site.body, stated=meta["crs"],
                          implied=p.suffix.lower() == ".kml")
    tr = _Transform(site, crs, str(p))
    cols = [str(c) for c in meta["fields"]]
    names: list[str] = []
    kinds: list[str] = []
    props_l: list[dict[str, Any]] = []
    coords: list[tuple[float, float]] = []
    for i in range(len(geoms)):
        where = f"{p}: feature {i + 1}"
        props = {c: jsonable(fields[j][i]) for j, c in enumerate(cols)}
        name, k, rest = _name_kind(props, where, kind, name_field)
        where = f"{where} ({name!r})"
        g = shapely.from_wkb(geoms[i]) if geoms[i] is not None else None
        if g is None or g.geom_type != "Point" or g.is_empty:
            raise InputError(f"{where}: geometry is {g.geom_type if g else 'missing'}, "
                             "not a Point")
        a, b = _coord(g.x, where, "x"), _coord(g.y, where, "y")
        rest = {key: v for key, v in rest.items() if v is not None}
        names.append(name)
        kinds.append(k)
        props_l.append(rest)
        coords.append((a, b))
    return _finish(p, "feature", tr, names, kinds, props_l, coords)


# -- location metadata -----------------------------------------------------------------------
def _int_field(value: Any, where: str, field: str) -> int:
    if isinstance(value, bool) or value is None or (isinstance(value, str) and not value.strip()):
        raise InputError(f"{where}: {field} is {value!r}, not an integer")
    try:
        v = float(value.strip() if isinstance(value, str) else value)
    except (TypeError, ValueError):
        raise InputError(f"{where}: {field} is {value!r}, not an integer") from None
    if not math.isfinite(v) or v != int(v):
        raise InputError(f"{where}: {field} is {value!r}, not an integer")
    if v < 0:
        raise InputError(f"{where}: {field} is {value!r}; it must be 0 or more")
    return int(v)


def _meta_record(rec: dict[str, Any], where: str,
                 kind: str | None) -> tuple[int, int, str, dict[str, Any]]:
    sk, dk = _find(rec, "site"), _find(rec, "drive")
    if sk is None or dk is None:
        raise InputError(f"{where}: no {'site' if sk is None else 'drive'} field")
    site = _int_field(rec[sk], where, "site")
    drive = _int_field(rec[dk], where, "drive")
    kk = _find(rec, "kind")
    k = rec.get(kk) if kk is not None else None
    if k is None or (isinstance(k, str) and not k.strip()):
        k = kind
    if k is None:
        raise InputError(f"{where}: no kind (add a 'kind' field or pass --kind)")
    if not isinstance(k, str):
        raise InputError(f"{where}: kind is {k!r}, not text")
    data = {key: v for key, v in rec.items() if key not in (sk, dk, kk)}
    _check_finite(data, where)
    return site, drive, k.strip(), data


def read_location_meta(
    path: str | os.PathLike[str], kind: str | None = None
) -> list[tuple[int, int, str, dict[str, Any]]]:
    """``(site, drive, kind, data)`` records from a JSON or CSV file.

    ``kind`` is used for records without a ``kind`` field (e.g. ``"chemcam"``).
    """
    p = _check_path(path)
    fmt = _kind_of(p)
    out: list[tuple[int, int, str, dict[str, Any]]] = []
    if fmt == "json":
        doc = _load_json(p)
        unit = "item"
        if isinstance(doc, dict) and doc.get("type") == "FeatureCollection":
            items = doc.get("features")
            if not isinstance(items, list):
                raise InputError(f"{p}: 'features' of the FeatureCollection is not a list")
            unit = "feature"
        elif isinstance(doc, list):
            items = doc
        elif isinstance(doc, dict) and _find(doc, "site"):
            items = [doc]
        else:
            raise InputError(f"{p}: expected a JSON list of objects with site, drive and kind")
        for i, rec in enumerate(items, start=1):
            where = f"{p}: {unit} {i}"
            if unit == "feature":
                if not isinstance(rec, dict) or not isinstance(rec.get("properties"), dict):
                    raise InputError(f"{where}: a Feature with 'properties' expected")
                props = dict(rec["properties"])
                if rec.get("geometry") is not None:
                    props.setdefault("geometry", rec["geometry"])
                rec = props
            if not isinstance(rec, dict):
                raise InputError(f"{where}: expected an object, got {type(rec).__name__}")
            out.append(_meta_record(rec, where, kind))
    elif fmt == "csv":
        for line, row in _csv_rows(p):
            rec = {k: cell_value(v) for k, v in row.items() if v.strip() != ""}
            out.append(_meta_record(rec, f"{p}: {line}", kind))
    else:
        raise InputError(f"{p}: location metadata must be JSON or CSV, not "
                         f"{p.suffix or '(no extension)'!r}")
    if not out:
        raise InputError(f"{p}: no records in the file")
    return out


__all__ = ["read_location_meta", "read_places"]
