"""Build the demo site into a project folder: basemap, DEM, places, traverse, Navcam mosaics.

Everything derives from ``(size, seed, long, dense)``, stored in the project meta ``demo``;
:func:`build_demo` does nothing when the folder already holds that build.  Files::

    DATA/demo/basemap.tif       the synthetic HiRISE image: uint8, 0.25 m, tiled + deflate
    DATA/demo/preview.tif       a quick first basemap on the same grid (1 m rendering,
                                upsampled), while the full one is built; then removed
    DATA/demo/dem.tif           the ground-truth orbital DEM: float32, 1 m
    DATA/demo/truth.npz         true_xy, reported_xy, navcam_idx (+ headings, slips, ...)
    DATA/demo/navcam_plan.json  each Navcam location's mosaic azimuth range
    DATA/demo/clouds/cloud_p<P>.npz  synthetic Navcam point clouds (when rovermap.navcam exists)

The basemap is the hillshaded terrain times its albedo (sun from the west-north-west at 40
degrees elevation, as in a HiRISE afternoon image; paper section I) plus mild noise, written
in 1024-pixel windows so a gigapixel basemap never sits in memory.

A first map in a minute: with ``preview=True`` :func:`build_demo` makes the basemap layer
from a preview (the same image rendered at 1 m, ~16x fewer samples, upsampled to the 0.25 m
grid) and leaves the DEM for later, so that the site can be served at once; the next build
without ``preview`` makes the DEM layer (below the basemap), renders the full basemap and
rebuilds the basemap layer in place (same id, a new build: the page swaps it live on
``layers_version``).  While building, the meta ``demo_progress`` says what is being built
(``{stage, text, done, total}``; ``stage`` is ``"done"`` at the end) for the page's status
line.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import shutil
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np
import rasterio
from rasterio.crs import CRS
from rasterio.transform import Affine
from rasterio.windows import Window
from scipy import ndimage
from tqdm import tqdm

from ..body import SiteFrame
from ..build import atomic_file, remove_aside
from ..errors import DiskSpaceError, InputError, NotFoundError
from ..models import Place, Traverse
from ..project import Project
from ..types import FloatArray, LayerKind
from .terrain import Terrain
from .traverse import DemoTraverse, generate_traverse, mosaic_heading_error, rotate_cloud

DEMO_LAT, DEMO_LON = -1.9462, 354.4734
"""Meridiani Planum, near Opportunity's landing site."""
SITE_NAME = "Demo site"
PIXEL_M = 0.25
DEM_M = 1.0
SUN_AZIMUTH = 292.5  # degrees clockwise from north: the sun in the west-north-west
SUN_ELEVATION = 40.0
BLOCK = 1024
MIN_SIZE, MAX_SIZE = 256, 1 << 18
BUILD_VERSION = 2  # 2: the dense campaign laid out like Spirit at Home Plate
PREVIEW_FACTOR = 4
"""The preview basemap is rendered at PREVIEW_FACTOR * PIXEL_M (1 m) and upsampled."""
PROGRESS_KEY = "demo_progress"
BASEMAP_NAME = "HiRISE (synthetic)"
DEM_NAME = "DEM (synthetic, 1 m)"

ROCK_NAMES = ("Bounce Rock", "Lion Stone", "Last Chance", "Berry Bowl", "Escher", "Wopmay",
              "Heat Shield Rock", "Block Island", "Shelter Island", "Marquette Island",
              "Barberton", "Pilbara", "Tisdale", "Esperance")


# -- rendering -------------------------------------------------------------------------------
def hillshade(z: FloatArray, res: float, azimuth_deg: float = SUN_AZIMUTH,
              elevation_deg: float = SUN_ELEVATION) -> FloatArray:
    """Lambertian shading ``max(n . s, 0) / sin(e)`` of a height grid (row 0 north).

    ``n`` is the surface normal from central differences, ``s`` the unit vector toward the sun
    (azimuth clockwise from north, elevation ``e``); flat ground gives 1.  The output is two
    pixels smaller than ``z`` in each axis (no border guess).

    Examples
    --------
    >>> flat = np.zeros((5, 5))
    >>> hillshade(flat, 1.0).round(6).tolist()[0]
    [1.0, 1.0, 1.0]
    >>> ramp = np.tile(np.arange(5.0), (5, 1))   # rising to the east: it faces the W sun
    >>> bool(hillshade(ramp, 1.0)[1, 1] > 1.0), bool(hillshade(-ramp, 1.0)[1, 1] < 1.0)
    (True, True)
    """
    dzdx = (z[1:-1, 2:] - z[1:-1, :-2]) / (2 * res)
    dzdy = (z[:-2, 1:-1] - z[2:, 1:-1]) / (2 * res)  # row 0 north: y decreases with row
    a, e = math.radians(azimuth_deg), math.radians(elevation_deg)
    sx, sy, sz = math.sin(a) * math.cos(e), math.cos(a) * math.cos(e), math.sin(e)
    shade = (-dzdx * sx - dzdy * sy + sz) / np.sqrt(dzdx * dzdx + dzdy * dzdy + 1.0)
    return np.maximum(shade, 0.0) / sz


def render_block(terrain: Terrain, x0: float, y0: float, res: float, rows: int, cols: int,
                 *, noise_key: tuple[int, ...] = (0,)) -> np.ndarray:
    """The synthetic orbital image (uint8) of a block whose top-left corner is (x0, y0).

    ``DN = 255 (albedo * shade - 0.08) / 0.62`` with a point-spread blur (Gaussian, 0.5 px)
    and 1.5 DN of white noise seeded by ``(terrain seed, noise_key)``.  The sub-pixel
    roughness is left out (it would only alias); rocks stay (larger ones span pixels).
    """
    b = 3
    xs = x0 + (np.arange(-b, cols + b) + 0.5) * res
    ys = y0 - (np.arange(-b, rows + b) + 0.5) * res
    gx, gy = np.meshgrid(xs, ys)
    z, alb = terrain.sample(gx, gy, fine=False)
    shade = hillshade(z, res)
    v = alb[1:-1, 1:-1] * shade
    v = ndimage.gaussian_filter(v, 0.5, mode="nearest")[b - 1:-(b - 1), b - 1:-(b - 1)]
    rng = np.random.default_rng([terrain.seed, 77, *noise_key])
    dn = 255.0 * (v - 0.08) / 0.62 + rng.normal(0.0, 1.5, v.shape)
    out: np.ndarray = np.clip(np.round(dn), 0, 255).astype(np.uint8)
    return out


def _profile(site: SiteFrame, width: int, height: int, res: float, dtype: str) -> dict[str, Any]:
    e0, n0 = site.origin
    return {
        "driver": "GTiff", "width": width, "height": height, "count": 1, "dtype": dtype,
        "crs": CRS.from_wkt(site.crs_wkt),
        "transform": Affine(res, 0.0, e0 - width * res / 2, 0.0, -res, n0 + height * res / 2),
        "tiled": True, "blockxsize": 512, "blockysize": 512, "compress": "deflate",
        "predictor": 2 if dtype == "uint8" else 3, "BIGTIFF": "IF_SAFER",
    }


def _check_disk(path: Path, need: int) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    free = shutil.disk_usage(path.parent).free
    if need > free:
        raise DiskSpaceError(f"{path}: needs about {need / 1e9:.1f} GB, only "
                             f"{free / 1e9:.1f} GB free")


def _windows(width: int, height: int) -> list[tuple[int, int, int, int]]:
    return [(r, c, min(BLOCK, height - r), min(BLOCK, width - c))
            for r in range(0, height, BLOCK) for c in range(0, width, BLOCK)]


Progress = Callable[[int, int], None]
"""``on_progress(done, total)``: called as a long step advances."""


def _render_job(job: tuple[int, float, float, float, int, int, tuple[int, ...]]) -> np.ndarray:
    """One basemap block in a worker process: :func:`render_block` of ``(seed, extent, x0, y0,
    rows, cols, noise_key)`` at 0.25 m."""
    seed, extent, x0, y0, h, w, key = job
    return render_block(_terrain_for(seed, extent), x0, y0, PIXEL_M, h, w, noise_key=key)


def write_basemap(terrain: Terrain, site: SiteFrame, path: Path, size: int, *,
                  progress: bool = True, on_progress: Progress | None = None,
                  workers: int = 1) -> Path:
    """Render the ``size x size`` 0.25 m basemap centred on site (0, 0) into a GeoTIFF.

    The blocks are rendered in ``workers`` processes (1: in this one) and written here in
    order; each block is a pure function of the terrain and its window, so the file is the
    same whatever ``workers``."""
    _check_disk(path, int(size * size * 0.7) + (1 << 20))
    half = size * PIXEL_M / 2
    wins = _windows(size, size)
    jobs = [(terrain.seed, terrain.extent_m, -half + c * PIXEL_M, half - r * PIXEL_M, h, w,
             (r, c)) for r, c, h, w in wins]
    nw = max(1, min(workers, len(wins)))
    with atomic_file(path) as tmp, \
            rasterio.open(tmp, "w", **_profile(site, size, size, PIXEL_M, "uint8")) as ds, \
            _pool(nw) as ex:
        blocks: Iterable[np.ndarray] = (
            ex.map(_render_job, jobs) if ex is not None else
            (render_block(terrain, x0, y0, PIXEL_M, h, w, noise_key=key)
             for _, _, x0, y0, h, w, key in jobs))
        for k, ((r, c, h, w), img) in enumerate(zip(
                tqdm(wins, desc="basemap", unit="block", disable=not progress), blocks,
                strict=True)):
            ds.write(img, 1, window=Window(c, r, w, h))
            if on_progress is not None:
                on_progress(k + 1, len(wins))
    return path


def upsample_matrix(n_out: int, factor: int) -> FloatArray:
    """Linear interpolation (n_out, n_out // factor + 2) from coarse pixel centres to fine ones.

    Fine pixel ``k`` (centre ``(k + 0.5) / factor`` in coarse pixels) lies between coarse
    centres; the coarse grid has one margin pixel each side (index 0 is coarse pixel -1).

    Examples
    --------
    >>> m = upsample_matrix(8, 4)
    >>> m.shape, bool(np.allclose(m.sum(axis=1), 1.0))
    ((8, 4), True)
    >>> (m @ np.array([0.0, 1.0, 2.0, 3.0])).round(3).tolist()  # a ramp stays a ramp
    [0.625, 0.875, 1.125, 1.375, 1.625, 1.875, 2.125, 2.375]
    """
    pos = (np.arange(n_out) + 0.5) / factor - 0.5 + 1.0  # in margin-shifted coarse indices
    i = np.floor(pos).astype(np.int64)
    t = pos - i
    m = np.zeros((n_out, -(-n_out // factor) + 2))
    rows = np.arange(n_out)
    m[rows, i] = 1.0 - t
    m[rows, i + 1] = t
    return m


def write_preview(terrain: Terrain, site: SiteFrame, path: Path, size: int, *,
                  progress: bool = True, factor: int = PREVIEW_FACTOR) -> Path:
    """A quick basemap on the full basemap's grid (``size`` px at 0.25 m, same GeoTIFF
    layout): each window is rendered by :func:`render_block` at ``factor * 0.25`` m (with
    one coarse pixel of margin) and interpolated linearly to the fine pixel centres, so it
    costs ``1 / factor**2`` of the full rendering and windows join seamlessly."""
    _check_disk(path, size * size + (1 << 20))
    half = size * PIXEL_M / 2
    res = PIXEL_M * factor
    prof = {**_profile(site, size, size, PIXEL_M, "uint8"), "compress": "lzw"}
    with atomic_file(path) as tmp, rasterio.open(tmp, "w", **prof) as ds:
        for r, c, h, w in tqdm(_windows(size, size), desc="preview", unit="block",
                               disable=not progress):
            ch, cw = -(-h // factor) + 2, -(-w // factor) + 2
            img = render_block(terrain, -half + c * PIXEL_M - res, half - r * PIXEL_M + res,
                               res, ch, cw, noise_key=(r, c, factor))
            fine = (upsample_matrix(h, factor).astype(np.float32) @ img.astype(np.float32)
                    @ upsample_matrix(w, factor).T.astype(np.float32))
            ds.write(np.clip(np.round(fine), 0, 255).astype(np.uint8), 1,
                     window=Window(c, r, w, h))
    return path


def write_dem(terrain: Terrain, site: SiteFrame, path: Path, size: int, *,
              progress: bool = True) -> Path:
    """The ground-truth orbital DEM (float32, 1 m, rocks left out) over the basemap."""
    n = max(1, round(size * PIXEL_M / DEM_M))
    _check_disk(path, n * n * 4 + (1 << 20))
    half = n * DEM_M / 2
    wins = _windows(n, n)
    with atomic_file(path) as tmp, \
            rasterio.open(tmp, "w", **_profile(site, n, n, DEM_M, "float32")) as ds:
        for r, c, h, w in tqdm(wins, desc="dem", unit="block", disable=not progress):
            xs = -half + (c + np.arange(w) + 0.5) * DEM_M
            ys = half - (r + np.arange(h) + 0.5) * DEM_M
            gx, gy = np.meshgrid(xs, ys)
            z = terrain.height(gx, gy, rocks=False)
            ds.write(z.astype(np.float32), 1, window=Window(c, r, w, h))
    return path


# -- places, metadata, truth --------------------------------------------------------------------
def demo_places(terrain: Terrain, trav: DemoTraverse) -> list[Place]:
    """Named craters, and named rocks: the largest rock near some Navcam locations."""
    half = terrain.extent_m / 2
    out = [Place(c["name"], float(c["x"]), float(c["y"]), "crater",
                 {"diameter_m": round(float(c["diameter"]), 2)})
           for c in terrain.named_craters
           if abs(c["x"]) < half and abs(c["y"]) < half]
    nav = trav.navcam_idx
    if nav.size == 0:
        return out
    picks = np.unique(np.linspace(0, nav.size - 1, min(len(ROCK_NAMES), nav.size)).astype(int))
    for name, k in zip(ROCK_NAMES, picks, strict=False):
        x, y = trav.true_xy[nav[k]]
        rk = terrain.rocks_in(x - 10, y - 10, x + 10, y + 10)
        d = np.hypot(rk["x"] - x, rk["y"] - y)
        ok = (d > 2.0) & (np.abs(rk["x"]) < half) & (np.abs(rk["y"]) < half)
        if not ok.any():
            continue
        j = np.flatnonzero(ok)[np.argmax(rk["a"][ok])]
        out.append(Place(name, float(rk["x"][j]), float(rk["y"][j]), "rock",
                         {"diameter_m": round(float(2 * rk["a"][j]), 2),
                          "height_m": round(float(rk["h"][j]), 2),
                          "sol": int(trav.sol[nav[k]])}))
    return out


_INSTRUMENTS = (
    ("Pancam", "13-filter multispectral image", "P2"),
    ("Mini-TES", "thermal infrared spectrum", "T1"),
    ("Microscopic Imager", "close-up mosaic", "M3"),
    ("APXS", "alpha particle X-ray spectrum", "A4"),
    ("Mossbauer", "iron mineralogy spectrum", "B5"),
)


def location_meta(trav: DemoTraverse, places: list[Place], seed: int
                  ) -> list[tuple[int, int, str, dict[str, Any]]]:
    """Two instrument observations, an activity plan and the Navcam plan per location."""
    rng = np.random.default_rng([seed, 3])
    px = np.array([p.x for p in places]) if places else np.zeros(0)
    py = np.array([p.y for p in places]) if places else np.zeros(0)
    items: list[tuple[int, int, str, dict[str, Any]]] = []
    for k, i in enumerate(trav.navcam_idx.tolist()):
        s, d, sol = int(trav.site[i]), int(trav.drive[i]), int(trav.sol[i])
        x, y = trav.true_xy[i]
        target = "soil"
        if px.size:
            j = int(np.argmin(np.hypot(px - x, py - y)))
            if math.hypot(px[j] - x, py[j] - y) < 60:
                target = places[j].name
        for ins in rng.choice(len(_INSTRUMENTS), 2, replace=False).tolist():
            name, what, pre = _INSTRUMENTS[ins]
            items.append((s, d, "observation", {
                "instrument": name, "product": what, "sol": sol, "target": target,
                "sequence": f"{pre}{int(rng.integers(100, 999))}",
                "images": int(rng.integers(1, 14)) if name in ("Pancam", "Microscopic Imager")
                else 1}))
        az = trav.azimuth[k]
        items.append((s, d, "activity_plan", {
            "sol": sol, "title": f"Sol {sol} {'wall imaging' if trav.dense[k] else 'drive'}",
            "activities": [
                f"Navcam {'360 panorama' if az[1] - az[0] >= 360 else 'mosaic'} "
                f"({int(trav.pairs[i])} pairs)",
                f"Pancam {target}", "Mini-TES sky/ground stare",
                "drive" if k + 1 < trav.navcam_idx.size else "end of plan"],
        }))
        items.append((s, d, "navcam_plan", _plan_entry(trav, k)))
    return items


def _plan_entry(trav: DemoTraverse, k: int) -> dict[str, Any]:
    i = int(trav.navcam_idx[k])
    a0, a1 = (float(v) for v in trav.azimuth[k])
    return {"point": i, "site": int(trav.site[i]), "drive": int(trav.drive[i]),
            "azimuth": [round(a0, 2), round(a1, 2)], "full": a1 - a0 >= 360.0,
            "pairs": int(trav.pairs[i]), "dense": bool(trav.dense[k])}


def navcam_plan(trav: DemoTraverse) -> dict[str, Any]:
    """The ``navcam_plan.json`` document: every Navcam location's mosaic azimuth range."""
    return {"version": 1, "azimuth": "degrees clockwise from north, [start, end]",
            "dense_box": None if trav.dense_box is None else [float(v) for v in trav.dense_box],
            "locations": [_plan_entry(trav, k) for k in range(trav.navcam_idx.size)]}


def demo_dir(root: str | os.PathLike[str]) -> Path:
    return Path(root) / "demo"


def save_truth(root: str | os.PathLike[str], trav: DemoTraverse) -> Path:
    """Write ``DATA/demo/truth.npz`` (atomically)."""
    path = demo_dir(root) / "truth.npz"
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path) as tmp:
        np.savez_compressed(
            tmp, true_xy=trav.true_xy, reported_xy=trav.reported_xy,
            navcam_idx=trav.navcam_idx, true_heading=trav.true_heading, heading=trav.heading,
            true_z=trav.true_z, drive_index=trav.drive_index, slip=trav.slip,
            odometry=trav.odometry, azimuth=trav.azimuth, dense=trav.dense,
            dense_box=np.array(trav.dense_box if trav.dense_box else [np.nan] * 4))
    return path


def truth(project_root: str | os.PathLike[str]) -> dict[str, np.ndarray]:
    """The demo's ground truth: ``true_xy``, ``reported_xy``, ``navcam_idx`` and more.

    Raises :class:`NotFoundError` when the folder holds no demo build.
    """
    path = demo_dir(project_root) / "truth.npz"
    if not path.exists():
        raise NotFoundError(f"{path}: no demo ground truth here (run `rovermap demo`)")
    with np.load(path) as f:
        return {k: f[k] for k in f.files}


# -- worker processes -----------------------------------------------------------------------
def _pool_init(threads: int) -> None:
    """In a worker process: ``threads`` threads for the terrain (the pool already runs about
    one process per core)."""
    from .terrain import set_threads

    set_threads(threads)


_THREAD_ENV = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "VIPS_CONCURRENCY")
"""Thread counts a worker's libraries read when they load: OpenBLAS (the terrain's lattice
products; its idle threads spin, which cost the basemap ~30 % more CPU with 2 processes x 2
threads on 2 cores), OpenMP, libvips (tiling)."""


@contextlib.contextmanager
def _pool(workers: int, threads: int = 1) -> Iterator[Executor | None]:
    """A process pool of ``workers`` (spawned: no inherited locks or threads), None for 1.

    Each worker runs ``threads`` threads: the variables of :data:`_THREAD_ENV` are set while
    the workers are started (all at once, here) and restored after, so this process keeps
    its own.  On an error or Ctrl-C the queued jobs are cancelled, so the build stops at
    once."""
    if workers <= 1:
        yield None
        return
    import multiprocessing as mp

    saved = {k: os.environ.get(k) for k in _THREAD_ENV}
    os.environ.update({k: str(threads) for k in _THREAD_ENV})
    try:
        ex = ProcessPoolExecutor(workers, mp_context=mp.get_context("spawn"),
                                 initializer=_pool_init, initargs=(threads,))
        for _ in range(workers):  # a spawn pool starts one worker per submit, if none idles
            ex.submit(os.getpid)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v
    try:
        yield ex
    except BaseException:
        ex.shutdown(wait=True, cancel_futures=True)
        raise
    ex.shutdown(wait=True)


def default_workers() -> int:
    """Worker processes for the demo's parallel steps: one per CPU."""
    return max(1, os.cpu_count() or 1)


# -- Navcam point clouds ------------------------------------------------------------------------
_WORKER_TERRAIN: dict[tuple[int, float], Terrain] = {}


def _terrain_for(seed: int, extent: float) -> Terrain:
    key = (int(seed), float(extent))
    if key not in _WORKER_TERRAIN:
        _WORKER_TERRAIN.clear()
        _WORKER_TERRAIN[key] = Terrain(seed, extent)
    return _WORKER_TERRAIN[key]


def _navcam_job(job: dict[str, Any]) -> dict[str, Any]:
    """Synthesise one location's cloud (truth) and build its products (reported position)."""
    from ..navcam.products import build_location
    from ..navcam.synth import synthesize_cloud

    terrain = job.get("terrain") or _terrain_for(job["seed"], job["extent"])
    f = Path(job["file"])
    pts, inten = synthesize_cloud(terrain.height, terrain.albedo, job["true_xy"],
                                  job["heading"], seed=job["cloud_seed"],
                                  size_px=job["size_px"], azimuth_range=job["azimuth"],
                                  sample=terrain.sample)
    pts = rotate_cloud(pts, job.get("heading_error", 0.0))  # projected with the rover's heading
    with atomic_file(f) as tmp:
        np.savez(tmp, points=pts, intensity=inten)
    # the products from the cloud in memory: what reading the file back would give
    return build_location(job["root"], job["point"], [f], site=job["site"],
                          position=job["position"], site_drive=job["site_drive"],
                          clouds=[(pts, inten)])


def build_navcam(project: Project, terrain: Terrain, truth: dict[str, np.ndarray], *,
                 seed: int = 0, progress: bool = True, size_px: int = 512,
                 limit: int | None = None, workers: int | None = None,
                 on_progress: Progress | None = None,
                 points: Sequence[int] | None = None) -> int:
    """Synthesise each Navcam location's point cloud at its TRUE position and import it.

    The cloud is made by :func:`rovermap.navcam.synth.synthesize_cloud` from the ground truth
    at the true position and heading (with the location's mosaic azimuth range), saved as
    ``DATA/demo/clouds/cloud_p<P>.npz``, then built into the location's DEM/overhead/pyramid by
    :func:`rovermap.navcam.products.build_location` at the *reported* position, so the mosaic
    visibly misses the basemap's features until the location is corrected.  Locations run in
    ``workers`` processes (default: one per CPU; 1 = in this process).  Returns the number of
    locations built (the first ``limit`` only, if given; only the traverse points ``points``,
    if given: benchmarks); 0 (with a message) when rovermap.navcam is not available.
    ``on_progress(built, total)`` follows the locations.  Each worker process runs its
    location single-threaded (terrain, libvips): the pool already keeps every core busy.
    Resumable: a location whose products are done from its cloud file is skipped.
    """
    try:
        from ..navcam.products import is_done, register
    except ImportError as exc:
        tqdm.write(f"rovermap demo: Navcam mosaics skipped ({exc}); the site has no mosaics")
        return 0
    site = project.require_site()
    clouds = demo_dir(project.root) / "clouds"
    clouds.mkdir(parents=True, exist_ok=True)
    nav = truth["navcam_idx"][:limit]
    trav = project.traverse()
    if trav is None:
        raise NotFoundError(f"{project.root}: the demo has no traverse yet")
    jobs = []
    built = 0
    want = None if points is None else {int(p) for p in points}
    ks = [k for k in range(nav.size) if want is None or int(nav[k]) in want]
    for k in ks:
        i = int(nav[k])
        f = clouds / f"cloud_p{i}.npz"  # `rovermap navcam add <dir> --point-by-name` reads these
        if f.exists() and is_done(project.root, i, [f]):
            built += 1
            continue
        hd = float(truth["true_heading"][i])
        a0, a1 = (float(v) for v in truth["azimuth"][k])
        jobs.append({
            "root": str(project.root), "point": i, "file": str(f), "site": site.to_dict(),
            "true_xy": (float(truth["true_xy"][i, 0]), float(truth["true_xy"][i, 1])),
            "position": (float(trav.xy[i, 0]), float(trav.xy[i, 1])),
            "site_drive": (int(trav.site[i]), int(trav.drive[i])), "heading": hd,
            "heading_error": float(mosaic_heading_error(truth["heading"][i], hd)),
            "azimuth": None if a1 - a0 >= 360 else (a0 - hd, a1 - hd),
            "cloud_seed": seed * 1_000_003 + i, "size_px": size_px, "seed": terrain.seed,
            "extent": terrain.extent_m})
    nw = max(1, min(workers or default_workers(), len(jobs)))
    bar = tqdm(total=len(jobs), desc="navcam", unit="loc", disable=not progress)

    def step() -> None:
        bar.update()
        if on_progress is not None:
            on_progress(built, len(ks))

    if on_progress is not None:
        on_progress(built, len(ks))
    try:
        with _pool(nw) as ex:
            if ex is None:
                for job in jobs:
                    register(project, _navcam_job({**job, "terrain": terrain}))
                    built += 1
                    step()
            else:
                from concurrent.futures import as_completed

                futs = [ex.submit(_navcam_job, job) for job in jobs]
                for fut in as_completed(futs):
                    register(project, fut.result())
                    built += 1
                    step()
    finally:
        bar.close()
    return built


# -- the build ----------------------------------------------------------------------------------
def demo_params(size: int, seed: int, long: bool, dense: bool) -> dict[str, Any]:
    return {"size": int(size), "seed": int(seed), "long": bool(long), "dense": bool(dense),
            "version": BUILD_VERSION}


def _clear(project: Project, meta: dict[str, Any] | None) -> None:
    """Remove a previous demo build (its layers, places, metadata, corrections, mosaics)."""
    layer_ids = list((meta or {}).get("layers", {}).values())
    drop: Callable[[Project, str], Any] | None
    try:
        from ..pyramid import remove_layer as drop
    except ImportError:
        drop = None
    for lid in layer_ids:
        with contextlib.suppress(NotFoundError):
            if drop is not None:
                drop(project, lid)
            else:
                project.remove_layer(lid)
    for m in project.mosaics():
        with contextlib.suppress(NotFoundError):
            project.remove_layer(m["layer_id"])
        remove_aside(project.tiles_dir / m["layer_id"])
        shutil.rmtree(project.navcam_dir / str(m["point"]), ignore_errors=True)
    with project.transaction() as db:
        for table in ("places", "location_meta", "events", "mosaics", "traverse_points"):
            db.execute(f"DELETE FROM {table}")
        db.execute("DELETE FROM meta WHERE key = 'demo'")
    project.set_meta("mosaics_version", int(project.get_meta("mosaics_version", 0)) + 1)
    shutil.rmtree(demo_dir(project.root), ignore_errors=True)


def cpu_seconds() -> float:
    """CPU seconds of this process (all threads) and of its finished worker processes."""
    import resource

    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + ch.ru_utime + ch.ru_stime


class _Reporter:
    """Writes the meta ``demo_progress`` (``{stage, text, done, total, updated}``), at most
    twice a second while a step advances."""

    def __init__(self, project: Project) -> None:
        self.project = project
        self.last = 0.0

    def __call__(self, stage: str, text: str, done: int = 0, total: int = 0) -> None:
        now = time.time()
        if 0 < done < total and now - self.last < 0.5:
            return
        self.last = now
        self.project.set_meta(PROGRESS_KEY, {"stage": stage, "text": text, "done": int(done),
                                             "total": int(total), "updated": round(now, 1)})


def build_demo(root: str | os.PathLike[str], *, size: int = 8192, seed: int = 0,
               long: bool = False, dense: bool = False, progress: bool = True,
               rebuild: bool = False, navcam: bool | int = True,
               preview: bool = False) -> Project:
    """Build (or bring up to date) the demo site in the project folder ``root``.

    Steps, each skipped when the meta ``demo`` records it done with the same parameters:
    basemap GeoTIFF, DEM GeoTIFF, their tile pyramids (when :mod:`rovermap.pyramid` is
    available), places + traverse + truth + location metadata, Navcam mosaics (when
    :mod:`rovermap.navcam` is available; ``navcam=False`` leaves them out, an integer builds
    only that many, for tests).  ``rebuild`` starts from scratch.

    With ``preview`` (and no full basemap yet) the basemap layer is built from
    :func:`write_preview` instead, ~16x quicker; a later build without ``preview`` renders the
    full basemap and rebuilds the layer in place (``meta.demo.basemap_build``: ``"preview"``
    or ``"full"``).  The ground truth (full basemap, DEM, traverse, clouds) is the same
    either way.

    The full basemap (a site of 4096 px or more) and the Navcam locations are built in one
    worker process per CPU (:func:`default_workers`); the meta ``demo.timing`` records each
    step's wall seconds and, as ``<step>_cpu``, its CPU seconds including the workers'.
    """
    if not (MIN_SIZE <= int(size) <= MAX_SIZE):
        raise InputError(f"--size must be between {MIN_SIZE} and {MAX_SIZE} pixels, got {size}")
    project = Project(root)
    params = demo_params(size, seed, long, dense)
    meta = project.get_meta("demo")
    if meta is None and project.site is not None and not rebuild:
        raise InputError(f"{project.root}: already holds a site that is not a demo; use another "
                         "--data folder (or --rebuild to replace it)")
    if rebuild or (meta is not None and meta.get("params") != params):
        _clear(project, meta)
        meta = None
    state: dict[str, Any] = meta or {"params": params, "steps": {}, "layers": {}, "timing": {}}
    steps, timing = state["steps"], state["timing"]

    cpu = [cpu_seconds()]

    def done(step: str, seconds: float) -> None:
        steps[step] = True
        timing[step] = round(seconds, 2)
        now = cpu_seconds()
        timing[f"{step}_cpu"] = round(now - cpu[0], 2)  # CPU s, all threads and workers
        cpu[0] = now
        project.set_meta("demo", state)

    report = _Reporter(project)
    site = SiteFrame.from_reference(DEMO_LAT, DEMO_LON)
    if project.site is None:
        project.set_site(site, name=SITE_NAME)
    site = project.require_site()
    terrain = Terrain(seed, size * PIXEL_M)
    out = demo_dir(project.root)
    out.mkdir(parents=True, exist_ok=True)
    basemap, dem, quick = out / "basemap.tif", out / "dem.tif", out / "preview.tif"
    layers: dict[str, str] = state["layers"]
    full = bool(steps.get("basemap") and basemap.exists())
    # a layer built before previews existed is a full one
    shown = state.get("basemap_build", "full") if "basemap" in layers else None
    if not full and not preview:
        t = time.perf_counter()
        cpu[0] = cpu_seconds()
        report("basemap", "rendering the full-resolution basemap")
        write_basemap(terrain, site, basemap, size, progress=progress, on_progress=lambda d, n:
                      report("basemap", "rendering the full-resolution basemap", d, n),
                      workers=default_workers() if size >= 4 * BLOCK else 1)
        done("basemap", time.perf_counter() - t)
        full = True
    elif not full and shown is None and not (steps.get("preview") and quick.exists()):
        t = time.perf_counter()
        cpu[0] = cpu_seconds()
        report("preview", "rendering a preview basemap")
        write_preview(terrain, site, quick, size, progress=progress)
        done("preview", time.perf_counter() - t)
    first = preview and not full  # serve soon: the DEM waits for the background build
    if not first and not (steps.get("dem") and dem.exists()):
        t = time.perf_counter()
        cpu[0] = cpu_seconds()
        write_dem(terrain, site, dem, size, progress=progress)
        done("dem", time.perf_counter() - t)
    if not steps.get("pyramid"):
        t = time.perf_counter()
        cpu[0] = cpu_seconds()
        try:
            from ..pyramid import add_image_layer
        except ImportError as exc:
            tqdm.write(f"rovermap demo: tile pyramids skipped ({exc}); the GeoTIFFs are in {out}")
        else:
            # The DEM's shaded relief goes below the HiRISE image (the layer list can swap
            # them); its heights answer the query tool either way.
            stack: tuple[tuple[str, Path, str, LayerKind], ...] = (
                ("dem", dem, DEM_NAME, "dem"),
                ("basemap", basemap if full else quick, BASEMAP_NAME, "image"))
            for key, path, name, kind in stack:
                again = key == "basemap" and full and shown == "preview"
                if key == "dem" and first:
                    continue
                if key not in layers or again:
                    report("tiles", f"building the {name} tiles"
                           + (" (full resolution)" if again else ""))
                    lay = add_image_layer(project, path, name=name, kind=kind,
                                          progress=progress, replace=again)
                    layers[key] = lay["id"]
                    if key == "basemap":
                        state["basemap_build"] = shown = "full" if full else "preview"
                    elif "basemap" in layers:  # the DEM after the preview: below it
                        low = min(x["position"] for x in project.layers())
                        project.update_layer(lay["id"], position=low - 1)
                    project.set_meta("demo", state)
            if shown == "full":
                quick.unlink(missing_ok=True)
                steps.pop("preview", None)
                done("pyramid", time.perf_counter() - t)
    if not steps.get("traverse") or not (out / "truth.npz").exists():
        t = time.perf_counter()
        cpu[0] = cpu_seconds()
        with project.transaction() as db:
            for table in ("places", "location_meta", "events"):
                db.execute(f"DELETE FROM {table}")
        trav = generate_traverse(terrain, seed=seed, long=long, dense=dense, progress=progress)
        places = demo_places(terrain, trav)
        project.add_places(places)
        project.set_traverse(Traverse.from_xy(
            trav.reported_xy, sol=trav.sol, site=trav.site, drive=trav.drive, z=trav.z,
            heading=trav.heading, pairs=trav.pairs))
        save_truth(project.root, trav)
        plan = out / "navcam_plan.json"
        with atomic_file(plan) as tmp:
            tmp.write_text(json.dumps(navcam_plan(trav), indent=1))
        project.add_location_meta(location_meta(trav, places, seed))
        state["traverse"] = traverse_stats(trav.true_xy, trav.reported_xy, trav.navcam_idx,
                                           trav.drive_index)
        done("traverse", time.perf_counter() - t)
    if navcam is not False and not steps.get("navcam"):
        t = time.perf_counter()
        cpu[0] = cpu_seconds()
        limit = None if navcam is True else int(navcam)
        n = build_navcam(project, terrain, truth(project.root), seed=seed, progress=progress,
                         limit=limit, on_progress=lambda d, n:
                         report("navcam", "building the Navcam mosaics", d, n))
        if n and limit is None:
            done("navcam", time.perf_counter() - t)
    state["complete"] = all(steps.get(k) for k in
                            ("basemap", "dem", "pyramid", "traverse", "navcam"))
    project.set_meta("demo", state)
    todo = [what for what, ok in (("the DEM and full-resolution basemap", steps.get("pyramid")),
                                  ("the Navcam mosaics", steps.get("navcam") or not navcam))
            if not ok]
    report("pending" if todo else "done", "still to build: " + " and ".join(todo) if todo
           else "the demo site is built")
    return project


def traverse_stats(true_xy: FloatArray, reported_xy: FloatArray, navcam_idx: np.ndarray,
                   drive_index: np.ndarray) -> dict[str, float]:
    """Reported-vs-true error figures (m) of a traverse and its mean per-drive drift.

    Examples
    --------
    >>> t = np.array([[0.0, 0.0], [0.0, 10.0]])
    >>> r = np.array([[0.0, 0.0], [0.0, 11.0]])
    >>> s = traverse_stats(t, r, np.array([1]), np.array([0, 0]))
    >>> s["max_m"], s["navcam_mean_m"], s["drive_drift_mean"]
    (1.0, 1.0, 0.090909)
    """
    from .traverse import drive_errors

    err = np.hypot(*(reported_xy - true_xy).T)
    _, drift = drive_errors(true_xy, reported_xy, drive_index)
    nav = err[navcam_idx] if navcam_idx.size else np.zeros(1)
    seg = np.hypot(*np.diff(true_xy, axis=0).T)
    return {
        "points": int(true_xy.shape[0]), "navcam": int(navcam_idx.size),
        "length_m": round(float(seg.sum()), 1),
        "rms_m": round(float(np.sqrt((err**2).mean())), 3), "max_m": round(float(err.max()), 3),
        "navcam_rms_m": round(float(np.sqrt((nav**2).mean())), 3),
        "navcam_mean_m": round(float(nav.mean()), 3), "navcam_max_m": round(float(nav.max()), 3),
        "drive_drift_mean": round(float(drift.mean()), 6),
    }
