"""Batches of Navcam datasets: find them, map each to a traverse location, build in parallel.

Which files are datasets
------------------------
Every ``.npz``, ``.ply``, ``.las`` and ``.laz`` file, and every PDS3 ``.img`` whose name contains
``XYZ`` (the camera images beside them are read as their intensities, not as datasets).
Folders are searched recursively.  All the datasets of one location are merged into one cloud.

Which location a dataset belongs to (first rule that applies)
-------------------------------------------------------------
1. ``--location SITE:DRIVE`` (or ``location=``) on the command line: every dataset.
2. A sidecar JSON next to the file, ``<file>.json`` or ``<stem>.json``, with ``{"site": S,
   "drive": D}`` or ``{"point": P}``; it may also give ``"image"`` (the camera image, relative
   to the sidecar) and ``"rover_position"`` ``[X, Y, Z]`` (site frame, PDS3 products only).
3. With ``point_by_name`` (``--point-by-name``): the name's ``_p<INDEX>`` part, e.g.
   ``cloud_p12.npz`` is traverse row 12.
4. The name's ``_s<SITE>d<DRIVE>`` part, e.g. ``navcam_s31d1502.ply`` (also after ``-`` or
   ``.``, or at the start; case-insensitive).
5. PDS3 products: the label's ``ROVER_MOTION_COUNTER`` (site, drive, ...).
6. MER camera product names (``[12][NFPM]<9 digits><TYPE>...``, e.g.
   ``2N129472095XYZ0300P1983L0M1.IMG``): characters 15-16 code the site and 17-18 the drive
   (two digits 00-99, a letter and a digit A0-Z9 = 100-359, two letters AA-ZZ = 360-1035).

``(site, drive)`` is matched against the project's traverse (``Project.traverse()``); when
several rows share it, the last one (the end of that drive) is the location.  The point index
is the traverse row.

Running
-------
:func:`run_batch` plans in this process, then builds each location
(:func:`~rovermap.navcam.products.build_location`) on a Dask cluster: a
``distributed.LocalCluster`` of ``workers`` processes by default, or the cluster at
``scheduler``; ``workers=0`` builds in this process (no Dask).  Results are registered in the
project here, one at a time, as they complete.  Locations already done are skipped; one bad
file fails its location only, with its name and reason.
"""

from __future__ import annotations

import json
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tqdm import tqdm

from ..errors import InputError, InputNotFoundError, NotFoundError, RovermapError
from ..jobs import run_jobs
from .products import build_location, is_done, location_position, mosaic_id, register

if TYPE_CHECKING:
    from ..models import Traverse
    from ..project import Project

__all__ = [
    "BatchResult",
    "Dataset",
    "find_datasets",
    "locate",
    "mer_site_drive",
    "name_point",
    "name_site_drive",
    "parse_location",
    "plan_batch",
    "point_of",
    "run_batch",
]

_SD = re.compile(r"(?:^|[_.\-])s(\d+)d(\d+)(?=$|[_.\-])", re.IGNORECASE)
_P = re.compile(r"(?:^|[_.\-])p(\d+)(?=$|[_.\-])", re.IGNORECASE)
_MER = re.compile(r"^[12][NFPM]\d{9}[A-Z]{3}([0-9A-Z]{2})([0-9A-Z]{2})", re.IGNORECASE)
_ALWAYS = (".npz", ".ply", ".las", ".laz")


@dataclass(frozen=True)
class Dataset:
    """One point-cloud file, its location, and how to read it."""

    path: Path
    point: int
    site_drive: tuple[int, int] | None = None
    options: dict[str, Any] = field(default_factory=dict)


@dataclass
class BatchResult:
    """What a batch did: locations built and skipped (already done), and failures."""

    built: list[int] = field(default_factory=list)
    skipped: list[int] = field(default_factory=list)
    failed: list[tuple[str, str]] = field(default_factory=list)  # (file or location, reason)

    @property
    def ok(self) -> bool:
        return not self.failed


def parse_location(text: str) -> tuple[int, int] | int:
    """``"SITE:DRIVE"`` -> ``(site, drive)``; a bare integer -> a point index.

    Examples
    --------
    >>> parse_location("31:1502"), parse_location("7")
    ((31, 1502), 7)
    """
    t = text.strip()
    m = re.fullmatch(r"(-?\d+)\s*:\s*(-?\d+)", t)
    if m:
        return int(m.group(1)), int(m.group(2))
    if re.fullmatch(r"\d+", t):
        return int(t)
    raise InputError(f"location must be a point index or SITE:DRIVE, not {text!r}")


def name_site_drive(name: str) -> tuple[int, int] | None:
    """``(site, drive)`` from a ``_s<SITE>d<DRIVE>`` file name, else None.

    Examples
    --------
    >>> name_site_drive("navcam_s31d1502.ply"), name_site_drive("cloud.npz")
    ((31, 1502), None)
    """
    m = _SD.search(Path(name).stem) or _SD.search(Path(name).name)
    return (int(m.group(1)), int(m.group(2))) if m else None


def name_point(name: str) -> int | None:
    """The traverse row from a ``_p<INDEX>`` file name, else None.

    Examples
    --------
    >>> name_point("cloud_p12.npz"), name_point("cloud.npz")
    (12, None)
    """
    m = _P.search(Path(name).stem)
    return int(m.group(1)) if m else None


def _mer_code(c: str) -> int:
    c = c.upper()
    if c.isdigit():
        return int(c)
    if c[0].isalpha() and c[1].isdigit():
        return 100 + (ord(c[0]) - 65) * 10 + int(c[1])
    if c.isalpha():
        return 360 + (ord(c[0]) - 65) * 26 + (ord(c[1]) - 65)
    raise ValueError(c)


def mer_site_drive(name: str) -> tuple[int, int] | None:
    """``(site, drive)`` coded in a MER camera product name, else None.

    Examples
    --------
    >>> mer_site_drive("2N129472095XYZ0300P1983L0M1.IMG"), mer_site_drive("1N1234567890XYZA512")
    ((3, 0), None)
    >>> mer_site_drive("1N123456789XYZB3AB")
    (113, 361)
    """
    m = _MER.match(Path(name).name)
    if not m:
        return None
    try:
        return _mer_code(m.group(1)), _mer_code(m.group(2))
    except ValueError:
        return None


def _is_dataset(p: Path) -> bool:
    s = p.suffix.lower()
    return s in _ALWAYS or (s == ".img" and "xyz" in p.name.lower())


def find_datasets(paths: Iterable[str | Path]) -> list[Path]:
    """The dataset files among ``paths`` (files, or folders searched recursively), sorted."""
    out: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if not p.exists():
            raise InputNotFoundError(f"{p}: no such file or folder")
        if p.is_dir():
            out.extend(q for q in sorted(p.rglob("*")) if q.is_file() and _is_dataset(q)
                       and not q.name.startswith("."))
        else:
            out.append(p)
    seen: set[Path] = set()
    uniq = []
    for p in out:
        r = p.resolve()
        if r not in seen:
            seen.add(r)
            uniq.append(p)
    return uniq


def _sidecar(p: Path) -> tuple[dict[str, Any], Path] | None:
    for cand in (p.with_name(p.name + ".json"), p.with_suffix(".json")):
        if cand.is_file() and cand != p:
            try:
                d = json.loads(cand.read_text())
            except (OSError, ValueError) as exc:
                raise InputError(f"{cand}: bad sidecar JSON: {exc}") from exc
            if not isinstance(d, dict):
                raise InputError(f"{cand}: sidecar JSON must be an object")
            return d, cand
    return None


class _Lookup:
    """(site, drive) -> traverse row (the last row of that drive)."""

    def __init__(self, trav: Traverse) -> None:
        self.n = len(trav)
        self.rows: dict[tuple[int, int], int] = {}
        for i, (s, d) in enumerate(zip(trav.site.tolist(), trav.drive.tolist(), strict=True)):
            self.rows[(int(s), int(d))] = i

    def point(self, sd: tuple[int, int], what: str) -> int:
        if sd not in self.rows:
            raise NotFoundError(f"{what}: site {sd[0]} drive {sd[1]} is not in the traverse")
        return self.rows[sd]

    def check(self, point: int, what: str) -> int:
        if not 0 <= point < self.n:
            raise NotFoundError(f"{what}: no traverse location {point} "
                                f"(the traverse has {self.n})")
        return point


def point_of(traverse: Traverse, location: tuple[int, int] | int) -> int:
    """The traverse row of a location given as ``(site, drive)`` or as a row index."""
    lk = _Lookup(traverse)
    what = f"location {location}"
    return lk.point(location, what) if isinstance(location, tuple) else lk.check(location, what)


def locate(
    path: Path, lookup: _Lookup, *, location: tuple[int, int] | int | None = None,
    point_by_name: bool = False,
) -> Dataset:
    """Which traverse location ``path`` belongs to (the rules of the module docstring)."""
    what = str(path)
    options: dict[str, Any] = {}
    side = _sidecar(path)
    if side is not None:
        d, sc = side
        if "image" in d:
            options["image"] = str((sc.parent / str(d["image"])).resolve())
        if "rover_position" in d:
            rp = d["rover_position"]
            if not (isinstance(rp, list) and len(rp) == 3):
                raise InputError(f"{sc}: rover_position must be [X, Y, Z]")
            options["rover_position"] = tuple(float(v) for v in rp)
    if location is not None:
        if isinstance(location, tuple):
            return Dataset(path, lookup.point(location, what), location, options)
        return Dataset(path, lookup.check(location, what), None, options)
    if side is not None:
        d, sc = side
        if "point" in d:
            return Dataset(path, lookup.check(int(d["point"]), what), None, options)
        if "site" in d and "drive" in d:
            side_sd = (int(d["site"]), int(d["drive"]))
            return Dataset(path, lookup.point(side_sd, what), side_sd, options)
    if point_by_name:
        pt = name_point(path.name)
        if pt is None:
            raise InputError(f"{what}: --point-by-name but the name has no _p<INDEX> part")
        return Dataset(path, lookup.check(pt, what), None, options)
    sd: tuple[int, int] | None = name_site_drive(path.name)
    if sd is None and path.suffix.lower() in (".img", ".lbl"):
        from .readers import xyz_label

        lab = xyz_label(path)
        if lab["site"] is not None and lab["drive"] is not None:
            sd = (int(lab["site"]), int(lab["drive"]))
    if sd is None:
        sd = mer_site_drive(path.name)
    if sd is None:
        raise InputError(
            f"{what}: cannot tell its location: no sidecar JSON, no _s<SITE>d<DRIVE> in the "
            "name, no ROVER_MOTION_COUNTER (use --location SITE:DRIVE)")
    return Dataset(path, lookup.point(sd, what), sd, options)


def plan_batch(
    project: Project, paths: Sequence[str | Path], *, location: tuple[int, int] | int | None = None,
    point_by_name: bool = False,
) -> tuple[dict[int, list[Dataset]], list[tuple[str, str]]]:
    """Group the datasets under ``paths`` by location; unlocatable files go to the failures."""
    trav = project.traverse()
    if trav is None:
        raise NotFoundError(f"{project.root}: the project has no traverse yet "
                            "(run `rovermap traverse add` or `rovermap demo` first)")
    lookup = _Lookup(trav)
    groups: dict[int, list[Dataset]] = {}
    failed: list[tuple[str, str]] = []
    for p in find_datasets(paths):
        try:
            ds = locate(p, lookup, location=location, point_by_name=point_by_name)
        except RovermapError as exc:
            failed.append((str(p), str(exc)))
            continue
        groups.setdefault(ds.point, []).append(ds)
    return groups, failed


def _built_from_others(root: Path, point: int, files: Sequence[Path]) -> bool:
    """True when location ``point`` was built from other files than ``files`` (other paths;
    the same files changed since are rebuilt without ``--force``)."""
    from .products import product_dir

    try:
        prod = json.loads((product_dir(root, point) / "product.json").read_text())
        built = sorted(str(i["path"]) for i in prod["inputs"])
    except (OSError, ValueError, KeyError, TypeError):
        return False
    return built != sorted(str(Path(f).resolve()) for f in files)


def run_batch(
    project: Project,
    paths: Sequence[str | Path],
    *,
    scheduler: str | None = None,
    workers: int = 2,
    location: tuple[int, int] | int | None = None,
    point_by_name: bool = False,
    force: bool = False,
    progress: bool = True,
) -> BatchResult:
    """Build DEM + overhead image + pyramid for every location under ``paths``.

    See the module docstring.  Never raises for a bad dataset: it is in ``result.failed``.
    """
    site = project.require_site()
    groups, failed = plan_batch(project, paths, location=location, point_by_name=point_by_name)
    res = BatchResult(failed=list(failed))
    registered = {m["point"] for m in project.mosaics()}
    todo: list[tuple[int, list[Dataset]]] = []
    for point in sorted(groups):
        paths_here = [d.path for d in groups[point]]
        done = None if force else is_done(project.root, point, paths_here)
        if done is not None:
            if point not in registered:
                register(project, done)
            res.skipped.append(point)
        elif not force and point in registered and _built_from_others(project.root, point,
                                                                      paths_here):
            res.failed.append((f"location {point}", f"location {point} already has a Navcam "
                               "mosaic built from other files: give --force to rebuild it"))
        else:
            todo.append((point, groups[point]))
    if not todo:
        return res
    site_d = site.to_dict()
    jobs: list[tuple[int, list[str], dict[str, Any]]] = []
    for point, dss in todo:
        sds = {d.site_drive for d in dss if d.site_drive is not None}
        kw = {
            "site": site_d,
            "position": location_position(project, point),
            "site_drive": next(iter(sds)) if len(sds) == 1 else None,
            "options": [d.options for d in dss],
        }
        jobs.append((point, [str(d.path) for d in dss], kw))
    bar = tqdm(total=len(jobs), desc="navcam locations", unit="loc", disable=not progress)
    try:
        root = str(Path(project.root).resolve())
        run_jobs(build_location, [((point, tuple(files)), (root, point, files), kw)
                                  for point, files, kw in jobs],
                 lambda tag, get: _collect(project, res, tag[0], list(tag[1]), get),
                 name=lambda tag: f"navcam-{mosaic_id(tag[0])}", scheduler=scheduler,
                 workers=workers, bar=bar)
    finally:
        bar.close()
    res.built.sort()
    return res


def _collect(project: Project, res: BatchResult, point: int, files: list[str],
             get: Callable[[], Any]) -> None:
    try:
        prod = get()
        register(project, prod)
        res.built.append(point)
    except RovermapError as exc:
        res.failed.append((files[0] if len(files) == 1 else f"location {point}", str(exc)))
    except Exception as exc:  # a bug or an unforeseen library error: report, go on
        res.failed.append((f"location {point} ({files[0]}...)",
                           f"{type(exc).__name__}: {exc}"))
