"""Localize a project's Navcam locations: read, register, store proposals, accept or reject.

The I/O around :func:`rovermap.localize.register.register` (issue 13):

* the location's overhead image and DEM (``DATA/navcam/<P>/overhead.tif``, ``dem.tif``: the
  rover at the centre, built in the *reported* heading);
* the basemap window around the location's current position, read from the source GeoTIFF of
  the top-most image layer (or ``layer_id``) and resampled onto a site-metre lattice;
* the search radius from the drift since the nearest anchor: ``max(10 m, 0.15 L)``, ``L`` the
  reported path length to the nearest anchor (or the start) along the traverse, at most 60 m
  (dead reckoning drifts about 10 %, paper section I), doubled while the match is not
  confident up to ``L`` itself (a drive that slipped 100 %: Eagle crater), at most 60 m;
* the sun of the basemap (``info.sun = [azimuth, elevation]`` of the layer, or the demo's),
  for the DEM's shaded relief.

Headings: a proposal's ``heading_deg`` is the rover heading it proposes (degrees clockwise from
north, as ``events.heading_deg``): the traverse's reported heading (0 where it has none) plus
the rotation the match found.  The location's mosaic and DEM are drawn rotated about it by
``heading_deg - reported`` (:func:`mosaic_rotations`).

Proposals are rows of the ``proposals`` table (one per location, ``open`` / ``accepted`` /
``rejected``); accepting one appends an ordinary ``move`` correction (logged, undoable,
attributed to whoever accepted, ``auto``) with the proposed heading.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterable, Sequence
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import rasterio
from rasterio.windows import Window as RWindow
from scipy import ndimage

from ..body import SiteFrame
from ..errors import ConflictError, InputError, NotFoundError
from ..jobs import run_jobs
from ..project import bump_counter
from .register import ACCEPT, Registration, Window, register

__all__ = [
    "ACCEPT",
    "accept",
    "basemap_layer",
    "basemap_sun",
    "localize_location",
    "localize_points",
    "mosaic_rotations",
    "proposal_dict",
    "proposals",
    "read_overhead",
    "read_window",
    "reject",
    "search_radii",
    "store",
]

MIN_RADIUS_M = 10.0
MAX_RADIUS_M = 60.0
DRIFT = 0.15
"""Search radius per metre driven since the nearest anchor (dead reckoning drifts ~10 %)."""
HALF_FOOTPRINT_M = 15.0


# -- inputs ---------------------------------------------------------------------------------
def basemap_layer(project: Any, layer_id: str | None = None) -> dict[str, Any]:
    """The basemap to register against: ``layer_id``, else the top-most image layer with a
    readable source GeoTIFF.  Raises :class:`NotFoundError` when there is none."""
    layers = [ly for ly in project.layers("image") if ly.get("source")]
    if layer_id is not None:
        for ly in project.layers():
            if ly["id"] == layer_id:
                if not ly.get("source") or not Path(ly["source"]).exists():
                    raise NotFoundError(f"layer {layer_id}: its source image "
                                        f"{ly.get('source')!r} is not there to read")
                return dict(ly)
        raise NotFoundError(f"no layer {layer_id!r}")
    layers = [ly for ly in layers if Path(ly["source"]).exists()]
    if not layers:
        raise NotFoundError(f"{project.root}: no basemap image layer with a source GeoTIFF "
                            "(import one with `rovermap basemap add`)")
    return dict(max(layers, key=lambda ly: ly["position"]))


def basemap_sun(project: Any, layer: dict[str, Any]) -> tuple[float, float] | None:
    """The basemap's sun ``(azimuth, elevation)`` degrees: the layer's ``info.sun``, else the
    demo's when the project is a demo, else None (no shaded relief)."""
    info = layer.get("info") or {}
    sun = info.get("sun") if isinstance(info, dict) else None
    if isinstance(sun, list | tuple) and len(sun) == 2:
        return float(sun[0]), float(sun[1])
    if project.get_meta("demo") is not None:
        from ..demo.site import SUN_AZIMUTH, SUN_ELEVATION

        return float(SUN_AZIMUTH), float(SUN_ELEVATION)
    return None


def read_window(source: str | Path, site: SiteFrame, centre: tuple[float, float],
                half_m: float) -> Window:
    """The basemap around site metres ``centre`` (``+- half_m``), on a north-up site-metre
    lattice of the image's own cell size (bilinear; nodata and outside -> invalid)."""
    path = Path(source)
    try:
        ds = rasterio.open(path)
    except rasterio.errors.RasterioIOError as exc:
        raise InputError(f"{path}: cannot read the basemap: {exc}") from exc
    with ds:
        cell = abs(float(ds.transform.a))
        if not cell > 0:
            raise InputError(f"{path}: the basemap has no pixel size")
        x0 = math.floor((centre[0] - half_m) / cell) * cell
        y0 = math.ceil((centre[1] + half_m) / cell) * cell
        n = math.ceil(2 * half_m / cell) + 1
        off = (np.arange(n) + 0.5) * cell
        xx, yy = np.meshgrid(x0 + off, y0 - off)
        e, nn = site.to_projected(xx, yy)
        e, nn = np.asarray(e, np.float64), np.asarray(nn, np.float64)
        if ds.crs is not None:
            import pyproj

            dcrs = pyproj.CRS.from_user_input(ds.crs.to_wkt())
            if not dcrs.equals(site.crs):
                tr = pyproj.Transformer.from_crs(site.crs, dcrs, always_xy=True)
                e, nn = tr.transform(e, nn)
        inv = ~ds.transform
        col = inv.a * e + inv.b * nn + inv.c - 0.5
        row = inv.d * e + inv.e * nn + inv.f - 0.5
        c0, r0 = math.floor(col.min()) - 1, math.floor(row.min()) - 1
        c1, r1 = math.ceil(col.max()) + 2, math.ceil(row.max()) + 2
        # (boundless reads go through a deprecated affine path: clip and pad by hand)
        band = np.zeros((r1 - r0, c1 - c0))
        ok = np.zeros(band.shape, bool)
        a0, b0 = max(r0, 0), max(c0, 0)
        a1, b1 = min(r1, ds.height), min(c1, ds.width)
        if a1 > a0 and b1 > b0:
            win = RWindow(b0, a0, b1 - b0, a1 - a0)
            band[a0 - r0:a1 - r0, b0 - c0:b1 - c0] = ds.read(1, window=win)
            m = ds.read_masks(1, window=win) > 0
            if ds.count in (2, 4):
                m &= ds.read(ds.count, window=win) > 0
            ok[a0 - r0:a1 - r0, b0 - c0:b1 - c0] = m
    img = ndimage.map_coordinates(band, [row - r0, col - c0], order=1, mode="nearest")
    valid = ndimage.map_coordinates(ok.astype(np.float64), [row - r0, col - c0], order=0,
                                    mode="constant", cval=0.0) > 0.5
    return Window(img, cell, x0, y0, valid)


def read_overhead(root: str | Path, point: int
                  ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.bool_], float,
                             npt.NDArray[np.float64] | None, float]:
    """``(grey, valid, cell_m, dem, dem_cell_m)`` of location ``point`` (the rover at the
    centre; ``dem`` None when there is no DEM; NaN where it has no data)."""
    folder = Path(root) / "navcam" / str(int(point))
    ov = folder / "overhead.tif"
    if not ov.exists():
        raise NotFoundError(f"{ov}: location {point} has no overhead image (build it with "
                            "`rovermap navcam add`)")
    with rasterio.open(ov) as ds:
        a = ds.read()
        cell = abs(float(ds.transform.a))
    grey = a[:-1].astype(np.float64).mean(axis=0) if a.shape[0] > 2 else a[0].astype(np.float64)
    valid = a[-1] > 0
    dem = None
    dcell = 0.02
    dp = folder / "dem.tif"
    if dp.exists():
        with rasterio.open(dp) as ds:
            d = ds.read(1).astype(np.float64)
            nod = ds.nodata
            dcell = abs(float(ds.transform.a))
        dem = np.where(d == nod, np.nan, d) if nod is not None else d
    return grey, valid, cell, dem, dcell


def search_radii(reported: npt.ArrayLike, anchors: Iterable[int], points: Sequence[int],
                 *, drift: float = DRIFT) -> dict[int, float]:
    """Search radius (m) per point: ``clip(drift L, 10, 60)``, ``L`` the reported path
    length to the nearest anchor along the traverse (the start counts as one).  With
    ``drift=1`` it is the widest search (a drive that slipped 100 %: :func:`search_limits`).

    Examples
    --------
    >>> xy = np.column_stack([np.arange(0.0, 501.0, 1.0), np.zeros(501)])
    >>> search_radii(xy, [400], [20, 200, 390, 500])
    {20: 10.0, 200: 30.0, 390: 10.0, 500: 15.0}
    """
    xy = np.asarray(reported, dtype=np.float64)
    seg = np.r_[0.0, np.hypot(*np.diff(xy, axis=0).T)] if len(xy) else np.zeros(0)
    cum = np.cumsum(seg)
    anc = sorted({0, *[int(a) for a in anchors]})
    out: dict[int, float] = {}
    for p in points:
        i = int(np.searchsorted(anc, p, side="right"))
        before = anc[i - 1]
        d = cum[p] - cum[before]
        if i < len(anc):
            d = min(d, cum[anc[i]] - cum[p])
        out[int(p)] = float(min(max(drift * d, MIN_RADIUS_M), MAX_RADIUS_M))
    return out


# -- one location (runs on a Dask worker: plain arguments) ----------------------------------
def localize_location(root: str, point: int, prior: tuple[float, float], radius_m: float, *,
                      source: str, site: dict[str, Any], sun: tuple[float, float] | None,
                      reported_heading: float | None = None, widen_to_m: float | None = None,
                      max_heading_deg: float = 6.0) -> dict[str, Any]:
    """Register location ``point`` around ``prior`` (within ``radius_m``, widened up to
    ``widen_to_m`` while not confident) and return its proposal dict: ``{"point", "x", "y",
    "heading_deg", "confidence", "confident", "rotation_deg", "ncc", "margin", "radius_m",
    "seconds"}``."""
    t0 = time.perf_counter()
    grey, valid, cell, dem, dcell = read_overhead(root, point)
    sf = SiteFrame.from_dict(site)
    reach = max(radius_m, widen_to_m or 0.0)
    win = read_window(source, sf, prior, reach + HALF_FOOTPRINT_M + 2.0)
    reg = register(grey, valid, cell, win, prior, radius_m=radius_m,
                   max_heading_deg=max_heading_deg, dem=dem, dem_cell_m=dcell, sun=sun,
                   widen_to_m=widen_to_m)
    return proposal_dict(point, reg, reported_heading, radius_m, time.perf_counter() - t0)


def proposal_dict(point: int, reg: Registration, reported_heading: float | None,
                  radius_m: float, seconds: float) -> dict[str, Any]:
    """The JSON form of a registration (``heading_deg``: the proposed absolute heading).

    Examples
    --------
    >>> r = Registration(1.0, 2.0, -1.5, 0.8, 0.3, 0.99, True, 0.9)
    >>> d = proposal_dict(4, r, 359.0, 10.0, 0.5)
    >>> d["heading_deg"], d["rotation_deg"], d["confident"]
    (357.5, -1.5, True)
    """
    h0 = reported_heading if reported_heading is not None and math.isfinite(reported_heading) \
        else 0.0
    return {"point": int(point), "x": round(reg.x, 4), "y": round(reg.y, 4),
            "heading_deg": round((h0 + reg.heading_deg) % 360.0, 3),
            "confidence": round(reg.confidence, 4), "confident": bool(reg.confident),
            "rotation_deg": round(reg.heading_deg, 3), "ncc": round(reg.ncc, 4),
            "margin": round(reg.margin, 4), "radius_m": round(radius_m, 2),
            "seconds": round(seconds, 3)}


# -- proposals table ------------------------------------------------------------------------
PROPOSALS_VERSION = "proposals_version"
"""The change counter of the proposals table (``meta``): bumped in the same transaction as
every store, accept and reject, so servers tell their pages (``/api/site``, the SSE stream)."""


def proposals_version(project: Any) -> int:
    """The current :data:`PROPOSALS_VERSION` (0 before the first proposal)."""
    return int(project.versions()[PROPOSALS_VERSION])


def store(project: Any, prop: dict[str, Any]) -> None:
    """Insert or replace the open proposal of ``prop["point"]``."""
    now = datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%fZ")
    with project.transaction() as db:
        db.execute(
            "INSERT OR REPLACE INTO proposals (point, x, y, heading_deg, confidence, confident, "
            "status, created) VALUES (?, ?, ?, ?, ?, ?, 'open', ?)",
            (int(prop["point"]), float(prop["x"]), float(prop["y"]),
             None if prop.get("heading_deg") is None else float(prop["heading_deg"]),
             float(prop["confidence"]), int(bool(prop["confident"])), now))
        bump_counter(db, PROPOSALS_VERSION)


def proposals(project: Any, *, status: str | None = None) -> list[dict[str, Any]]:
    """The stored proposals (optionally of one ``status``), by point; each with the location's
    current position (``from``) so a client can draw the arrow, and ``rotation_deg``: the
    rotation of the mosaic it proposes (``heading_deg`` minus the reported heading)."""
    q = "SELECT * FROM proposals"
    args: tuple[Any, ...] = ()
    if status is not None:
        if status not in ("open", "accepted", "rejected"):
            raise InputError(f"unknown proposal status {status!r}")
        q += " WHERE status = ?"
        args = (status,)
    rows = project.db.execute(q + " ORDER BY point", args).fetchall()
    pos = _positions(project)
    trav = project.traverse() if rows else None
    out = []
    for r in rows:
        p = int(r["point"])
        cur = [float(pos[p, 0]), float(pos[p, 1])] if pos is not None and p < len(pos) else None
        rot = None
        if r["heading_deg"] is not None:
            h0 = float(trav.heading[p]) if trav is not None and p < len(trav) else math.nan
            h0 = h0 if math.isfinite(h0) else 0.0
            rot = round((float(r["heading_deg"]) - h0 + 180.0) % 360.0 - 180.0, 3)
        out.append({"point": p, "x": r["x"], "y": r["y"], "heading_deg": r["heading_deg"],
                    "rotation_deg": rot, "confidence": r["confidence"],
                    "confident": bool(r["confident"]), "status": r["status"],
                    "created": r["created"], "from": cur})
    return out


def _positions(project: Any) -> npt.NDArray[np.float64] | None:
    from .. import corrections

    pos, _ = corrections.current_positions(project)
    return np.asarray(pos, dtype=np.float64) if len(pos) else None


def _proposal_row(project: Any, point: int) -> Any:
    row = project.db.execute("SELECT * FROM proposals WHERE point = ?", (int(point),)).fetchone()
    if row is None:
        raise NotFoundError(f"location {point} has no proposal (run `rovermap localize {point}`)")
    return row


def accept(project: Any, point: int, *, user: str, base_version: int | None = None) -> Any:
    """Accept location ``point``'s open proposal: an ordinary ``move`` correction by ``user``
    marked automatic, with the proposed heading.  Returns the correction event."""
    from .. import corrections

    row = _proposal_row(project, point)

    def close(db: Any) -> None:  # in the move's transaction: both commit, or neither
        now = db.execute("SELECT status, x, y, heading_deg FROM proposals WHERE point = ?",
                         (int(point),)).fetchone()
        if now is None or now["status"] != "open" or (now["x"], now["y"], now["heading_deg"]) \
                != (row["x"], row["y"], row["heading_deg"]):
            status = "gone" if now is None else now["status"]
            raise ConflictError(f"location {point}: its proposal changed meanwhile (now "
                                f"{status}); refresh and look again",
                                current_version=int(db.execute(
                                    "SELECT COALESCE(MAX(id), 0) FROM events").fetchone()[0]))
        db.execute("UPDATE proposals SET status = 'accepted' WHERE point = ?", (int(point),))
        bump_counter(db, PROPOSALS_VERSION)

    if row["status"] != "open":
        raise InputError(f"location {point}: its proposal is already {row['status']}")
    return corrections.move(project, int(point), (float(row["x"]), float(row["y"])), user=user,
                            base_version=base_version, heading_deg=row["heading_deg"],
                            auto=True, also=close)


def reject(project: Any, point: int) -> None:
    """Reject (hide) location ``point``'s open proposal."""
    row = _proposal_row(project, point)
    if row["status"] != "open":
        raise InputError(f"location {point}: its proposal is already {row['status']}")
    with project.transaction() as db:
        db.execute("UPDATE proposals SET status = 'rejected' WHERE point = ?", (int(point),))
        bump_counter(db, PROPOSALS_VERSION)


def mosaic_rotations(project: Any) -> dict[int, float]:
    """Per anchored location, the rotation (degrees clockwise) its mosaic and DEM are drawn
    with: the effective move's ``heading_deg`` minus the traverse's reported heading (0 where
    it has none), wrapped to [-180, 180); locations without a heading are left out."""
    from .. import corrections

    moves = corrections.effective_moves(project)
    if not any(h is not None for _, h in moves.values()):
        return {}
    trav = project.traverse()
    out: dict[int, float] = {}
    for p, (_, heading) in moves.items():
        if heading is None:
            continue
        h0 = 0.0
        if trav is not None and 0 <= p < len(trav) and math.isfinite(float(trav.heading[p])):
            h0 = float(trav.heading[p])
        out[int(p)] = (float(heading) - h0 + 180.0) % 360.0 - 180.0
    return out


# -- many locations -------------------------------------------------------------------------
def _jobs(project: Any, points: Sequence[int], layer_id: str | None
          ) -> list[tuple[int, dict[str, Any]]]:
    from .. import corrections

    trav = project.traverse()
    if trav is None:
        raise NotFoundError(f"{project.root}: the project has no traverse")
    pos, anchors = corrections.current_positions(project)
    radii = search_radii(trav.xy, anchors, points)
    widest = search_radii(trav.xy, anchors, points, drift=1.0)
    layer = basemap_layer(project, layer_id)
    sun = basemap_sun(project, layer)
    site = project.require_site().to_dict()
    jobs = []
    for p in points:
        h = float(trav.heading[p]) if math.isfinite(float(trav.heading[p])) else None
        jobs.append((int(p), {"prior": (float(pos[p, 0]), float(pos[p, 1])),
                              "radius_m": radii[int(p)], "widen_to_m": widest[int(p)],
                              "source": str(layer["source"]),
                              "site": site, "sun": sun, "reported_heading": h}))
    return jobs


def localize_points(project: Any, points: Sequence[int] | None = None, *,
                    layer_id: str | None = None, accept_above: float | None = None,
                    user: str = "localizer", force: bool = True, scheduler: str | None = None,
                    workers: int = 0, progress: bool = False,
                    on_result: Callable[[dict[str, Any]], None] | None = None
                    ) -> tuple[list[dict[str, Any]], list[tuple[int, str]]]:
    """Localize ``points`` (default: every location with a mosaic), store each proposal as
    soon as it is made, and accept those at ``confidence >= accept_above``.

    ``force=False`` skips locations that already have a proposal (an interrupted batch
    resumes).  ``workers=0`` without ``scheduler`` runs here; otherwise on Dask (a local
    cluster of ``workers`` processes, or ``scheduler``).  Accepted proposals become anchors;
    when some were accepted, the locations left unconfident are tried once more with the
    priors and radii the new anchors give.  Returns ``(proposals, failures)``.
    """
    from tqdm import tqdm

    mos = sorted(int(m["point"]) for m in project.mosaics())
    todo = mos if points is None else [int(p) for p in points]
    missing = sorted(set(todo) - set(mos))
    if missing:
        raise NotFoundError(f"location(s) {missing[:10]} have no Navcam mosaic")
    if not force:
        have = {int(r[0]) for r in project.db.execute("SELECT point FROM proposals")}
        todo = [p for p in todo if p not in have]
    results: dict[int, dict[str, Any]] = {}
    failed: list[tuple[int, str]] = []
    bar = tqdm(total=len(todo), desc="localize", unit="loc", disable=not progress)
    accepted = [0]

    def handle(prop: dict[str, Any]) -> None:
        store(project, prop)
        results[prop["point"]] = prop
        if accept_above is not None and prop["confidence"] >= accept_above:
            accept(project, prop["point"], user=user)
            prop["accepted"] = True
            accepted[0] += 1
        if on_result is not None:
            on_result(prop)

    try:
        for _round in range(2):
            if not todo:
                break
            accepted[0] = 0
            _run(project, _jobs(project, todo, layer_id), scheduler, workers, bar, failed,
                 handle)
            left = [p for p, r in results.items() if not r["confident"] and p in todo]
            if not accepted[0] or not left or accept_above is None:
                break
            todo = left
            bar.total = (bar.total or 0) + len(todo)
    finally:
        bar.close()
    return [results[p] for p in sorted(results)], failed


def _run(project: Any, jobs: list[tuple[int, dict[str, Any]]], scheduler: str | None,
         workers: int, bar: Any, failed: list[tuple[int, str]],
         handle: Callable[[dict[str, Any]], None]) -> None:
    """Run ``jobs`` here or on Dask; ``handle`` each proposal as it arrives (stored at once:
    an interrupted batch keeps what it made)."""
    from ..errors import RovermapError

    root = str(Path(project.root).resolve())

    def collect(p: int, get: Callable[[], Any]) -> None:
        try:
            handle(get())
        except RovermapError as exc:
            failed.append((p, str(exc)))

    run_jobs(localize_location, [(p, (root, p), kw) for p, kw in jobs], collect,
             name=lambda p: f"localize-{p}", scheduler=scheduler, workers=workers, bar=bar)


