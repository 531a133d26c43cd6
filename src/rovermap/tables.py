"""The one tabular reader: delimited text (CSV, TSV, semicolon or pipe separated, the MER
Analyst's Notebook tables), column matching by aliases, and the one JSON scrubber.

Traverses (:mod:`rovermap.traverse`), places and per-location observations
(:mod:`rovermap.places`) all read their tables here, so a file that one reader accepts the
others read the same way:

* the delimiter is the one of ``,`` ``\\t`` ``;`` ``|`` that occurs most in the header line;
  with a delimiter other than the comma a decimal comma (``-0,06``) is accepted in numbers;
* blank lines and lines starting with ``#`` are skipped; the first other line is the header;
* every data row must have as many fields as the header (the error names the line);
* UTF-8 (with or without a byte-order mark), else Latin-1;
* column names are matched case-insensitively ignoring spaces, underscores and punctuation
  (``Easting_m``, ``EASTING (m)`` and ``easting m`` are one column) through :data:`ALIASES`.

:func:`jsonable` turns any cell or attribute value (numpy scalars, bytes, NaN) into a value
JSON can hold (NaN and infinities become ``None``); every reader and writer uses it.

Examples
--------
>>> norm("Easting (m)"), norm("RAW_X")
('eastingm', 'rawx')
>>> jsonable(float("nan")), jsonable(np.int64(3)), jsonable(b"ab")
(None, 3, 'ab')
>>> cell_value("12.5"), cell_value("7"), cell_value("abc")
(12.5, 7, 'abc')
"""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .errors import InputError
from .types import FloatArray

ALIASES: dict[str, tuple[str, ...]] = {
    "name": ("name", "target", "targetname", "label", "title"),
    "kind": ("kind",),
    "sol": ("sol", "startsol", "solstart", "firstsol", "sols", "solnumber"),
    "end_sol": ("endsol", "solend", "lastsol"),
    "site": ("site", "rmcsite", "siteindex", "siteid", "sitenumber"),
    "drive": ("drive", "rmcdrive", "driveindex", "driveid", "drivenumber"),
    "x": ("x", "xm", "localx", "sitex"),
    "y": ("y", "ym", "localy", "sitey"),
    "z": ("z", "zm", "localz", "sitez"),
    "easting": ("easting", "eastingm", "east", "e"),
    "northing": ("northing", "northingm", "north", "n"),
    "lon": ("lon", "longitude", "long", "lng", "londeg", "longitudedeg", "lone", "eastlon",
            "londd"),
    "lat": ("lat", "latitude", "latdeg", "latitudedeg", "latdd"),
    "elev": ("elev", "elevation", "elevm", "elevationm", "height", "alt", "altitude",
             "elevgeoid"),
    "heading": ("heading", "headingdeg", "yaw", "yawdeg", "azimuth"),
    "pairs": ("pairs", "navcampairs", "stereopairs", "npairs", "numpairs", "navcam",
              "navcamstereopairs", "nstereopairs"),
}
"""Logical column -> accepted names (already :func:`norm`-alised), in order of preference."""

DELIMITERS = (",", "\t", ";", "|")


def norm(name: str) -> str:
    """A column name reduced for matching: lower case, letters and digits only."""
    return re.sub(r"[^0-9a-z]", "", str(name).lower())


def find_column(names: Iterable[str], key: str,
                aliases: dict[str, tuple[str, ...]] | None = None) -> str | None:
    """The name among ``names`` for the logical column ``key`` (see :data:`ALIASES`), or None.

    ``key`` not in the aliases matches itself (normalised).

    >>> find_column(["Name", "LON_DD", "lat_dd"], "lon")
    'LON_DD'
    """
    wanted = (aliases or ALIASES).get(key, (norm(key),))
    by_norm: dict[str, str] = {}
    for c in names:
        by_norm.setdefault(norm(c), c)
    for w in wanted:
        if w in by_norm:
            return by_norm[w]
    return None


def jsonable(v: Any) -> Any:
    """A value JSON can hold: numpy scalars as Python numbers, NaN/inf as None, bytes decoded,
    lists and dicts scrubbed recursively, anything else unknown as its ``str``."""
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, float):
        return v if math.isfinite(v) else None
    if isinstance(v, (str, int, bool)) or v is None:
        return v
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    if isinstance(v, dict):
        return {str(k): jsonable(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [jsonable(x) for x in v]
    if isinstance(v, np.ndarray):
        return [jsonable(x) for x in v.tolist()]
    return str(v)


def cell_value(s: str) -> Any:
    """A text cell as int, float or the string itself (finite numbers only)."""
    t = s.strip()
    try:
        return int(t)
    except ValueError:
        pass
    try:
        v = float(t)
    except ValueError:
        return s
    return v if math.isfinite(v) else s


@dataclass
class Table:
    """Rows read from a file, before any interpretation.

    ``cols`` maps each column name to its raw values (text for delimited files, Python values
    for vector attributes); ``where[i]`` names row ``i`` for messages (``line 12``, ``feature
    3``); ``geom`` holds point coordinates when the file has geometry, in ``geom_crs`` (the
    CRS the file states; ``extra["crs_implied"]`` is True when the format only implies it, as
    GeoJSON without a ``crs`` member and KML imply WGS 84).
    """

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
        return find_column(self.cols, key)

    def row(self, i: int) -> dict[str, Any]:
        """Row ``i`` as ``{column: raw value}``."""
        return {c: v[i] for c, v in self.cols.items()}

    def numbers(self, col: str, *, required: bool = True, what: str | None = None) -> FloatArray:
        """Column ``col`` as floats; empty cells are NaN (an error when ``required``)."""
        out = np.empty(len(self), dtype=np.float64)
        comma = bool(self.extra.get("decimal_comma", False))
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
            out[i] = parse_number(str(v), comma, f"{self.path}: {self.where[i]}: column "
                                  f"{col!r} value")
        return out

    def ints(self, key: str, fill: int) -> np.ndarray:
        """Logical column ``key`` as integers (``fill`` where absent or empty)."""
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


def parse_number(s: str, decimal_comma: bool, what: str) -> float:
    """``s`` as a float (a decimal comma accepted when ``decimal_comma``); else InputError
    ``"{what} {s!r} is not a number"``."""
    t = s.strip()
    try:
        return float(t)
    except ValueError:
        if decimal_comma:
            try:
                return float(t.replace(",", "."))
            except ValueError:
                pass
    raise InputError(f"{what} {t!r} is not a number") from None


def read_text(path: Path) -> str:
    """The file's text: UTF-8 (a byte-order mark dropped), else Latin-1."""
    try:
        return path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError:
        return path.read_text(encoding="latin-1")


def sniff_delimiter(header: str, candidates: Sequence[str] = DELIMITERS) -> str:
    """The delimiter of a header line: the candidate that occurs most (comma by default).

    >>> sniff_delimiter("a;b;c"), sniff_delimiter("SITE,DRIVE"), sniff_delimiter("one")
    (';', ',', ',')
    """
    best = max(candidates, key=header.count)
    return best if header.count(best) else ","


def read_csv(path: Path) -> Table:
    """A delimited text table (see the module docstring for the rules)."""
    text = read_text(path)
    lines = text.splitlines()
    body = [ln for ln in lines if ln.strip() and not ln.lstrip().startswith("#")]
    if not body:
        raise InputError(f"{path}: the file is empty (no header and no rows)")
    delim = sniff_delimiter(body[0])
    reader = csv.reader(io.StringIO(text), delimiter=delim)
    header: list[str] | None = None
    rows: list[list[str]] = []
    where: list[str] = []
    try:
        for row in reader:
            if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
                continue
            if header is None:
                header = [h.strip() for h in row]
                continue
            if len(row) != len(header):
                raise InputError(f"{path}: line {reader.line_num}: {len(row)} fields, the "
                                 f"header has {len(header)}")
            rows.append(row)
            where.append(f"line {reader.line_num}")
    except csv.Error as exc:
        raise InputError(f"{path}: line {reader.line_num}: malformed CSV: {exc}") from None
    assert header is not None
    dup = {h for h in header if h and header.count(h) > 1}
    if dup:
        raise InputError(f"{path}: duplicate column name(s) {sorted(dup)} in the header")
    if not rows:
        raise InputError(f"{path}: no data rows after the header")
    cols = {h: [r[j] for r in rows] for j, h in enumerate(header) if h}
    return Table(path, cols, where, kind="csv", extra={"decimal_comma": delim != ","})


__all__ = ["ALIASES", "Table", "cell_value", "find_column", "jsonable", "norm", "parse_number",
           "read_csv", "read_text", "sniff_delimiter"]
