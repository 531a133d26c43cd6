"""Dynamic overlay benchmark: coverage culling on vs off over a dense Navcam area (paper III.C).

Generates (or, with ``--project DIR``, reuses the demo's) 300+ Navcam mosaics within a
200 x 200 m area, laid out as Spirit's Home Plate campaign (``--layout spirit``, default: its
step and turn distributions, creeping and re-imaging from the same spot; coverage depth ~14;
``--layout walk``: the earlier uniform 2-12 m walk over the whole area, depth ~2.4): each a
30 m disc of valid data with a 1 m hole under the rover, shadow
wedges, rock shadows and sparse returns near the rim, many of them partial sectors, written as
real RGBA WebP pyramids (docs/api.md) into a real project folder.  It then replays a fixed
sequence of 1024 x 1024 px views (zooms and pans over the area, a revisit, one bring-to-front,
one drag) twice in the same run -- with culling (``overlay_plan``, the server's entry point) and
without (every mosaic tile meeting the view) -- and prints tiles and bytes fetched, time to a
complete view (planning + reading/decoding + compositing with numpy "over"), the plan cache's
hit rate, cached vs uncached planning, and the share of pixels that differ between the culled
and the full rendering, each beside its target.

The client is modelled as a browser: a tile is fetched once per session (HTTP cache, decoded
images kept) and a map tile is composited again only when its plan or the positions of its
mosaics changed (as a map library keeps its tile canvases); both modes use the same client.
Pyramids are 4 cm/pixel at full resolution by default (``--resolution``; the real ones are
1-2 cm) to keep generation fast; map levels are chosen to match (``z = 13`` of the default grid
is 4 cm/pixel).  The synthetic area is generated once into ``--out`` (1-2 minutes on 2 cores)
and reused while its parameters are unchanged.

    .venv/bin/python benchmarks/overlay.py                  # full sequence
    .venv/bin/python benchmarks/overlay.py --quick          # shorter: ~20 s once generated
    .venv/bin/python benchmarks/overlay.py --holes rocks    # harder: rock shadows, sparse rim
    .venv/bin/python benchmarks/overlay.py --layout walk    # the uniform walk, for comparison
    .venv/bin/python benchmarks/overlay.py --project DATA   # the demo's `--dense` mosaics
    .venv/bin/python benchmarks/overlay.py --python-plans   # plans without the numba kernel
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import sqlite3
import statistics
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image
from tqdm import tqdm

from rovermap.demo.campaign import campaign_stops, coverage_depth
from rovermap.models import Traverse
from rovermap.overlay import (
    DEFAULT_GRID,
    MosaicIndex,
    PlacedMosaic,
    PlanStats,
    build_masks,
    composite,
    overlay_plan,
    overlay_service,
    placement_for,
    plan_tile,
)
from rovermap.overlay.plan import warm_kernel
from rovermap.project import Project

AREA = 200.0
TILE = 256


# -- synthetic dense area ----------------------------------------------------------------------
def layout_xy(layout: str, n: int, rng: np.random.Generator) -> np.ndarray:
    """``n`` mosaic positions in the area: ``spirit`` (default) a dense campaign following
    Spirit's Home Plate steps and turns (:func:`rovermap.demo.campaign.campaign_stops`: creeps,
    re-imaging from the same spot, runs of longer drives), ``walk`` the old uniform walk."""
    if layout == "walk":
        return traverse_xy(n, rng)
    if layout == "spirit":
        m = 5.0
        return campaign_stops(n, rng, (m, m, AREA - m, AREA - m),
                              start=(AREA / 2, AREA / 2))[0]
    raise ValueError(f"unknown layout {layout!r} (spirit or walk)")


def traverse_xy(n: int, rng: np.random.Generator) -> np.ndarray:
    """A meandering random walk of ``n`` stops (steps of 2-12 m) kept inside the area: the
    ``walk`` layout, for comparison (it spreads over the area: coverage depth ~2.4 at 320)."""
    xy = np.empty((n, 2))
    p = np.array([AREA / 2, AREA / 2])
    heading = rng.uniform(0, 2 * np.pi)
    for i in range(n):
        xy[i] = p
        heading += rng.normal(0, 0.6)
        step = rng.uniform(2, 12)
        q = p + step * np.array([np.cos(heading), np.sin(heading)])
        if not (5 <= q[0] <= AREA - 5 and 5 <= q[1] <= AREA - 5):
            heading += np.pi
            q = np.clip(p + step * np.array([np.cos(heading), np.sin(heading)]), 5, AREA - 5)
        p = q
    return xy


def mosaic_rgba(seed: int, res: float, holes: str = "brief") -> np.ndarray:
    """One synthetic Navcam mosaic: a 30 m disc at ``res`` m/pixel, RGBA uint8.

    ``brief``: a 1 m hole under the rover, 2-3 shadow wedges, 60 % of them partial sectors.
    ``rocks``: also 10-30 radial rock shadows and sparse returns (up to 25 % missing pixels)
    near the rim, as in real Navcam DEMs.
    """
    rng = np.random.default_rng(seed)
    n = math.ceil(30.0 / res)
    c = ((np.arange(n) + 0.5) * res - n * res / 2).astype(np.float32)
    x, y = c[None, :], -c[:, None]                                  # broadcast, not meshgrid
    r = np.hypot(x, y)
    th = np.degrees(np.arctan2(y, x)) % np.float32(360)
    valid = (r <= 15.0) & (r >= 0.5)                                # 1 m hole under the rover
    if rng.random() < 0.6:                                          # partial: a sector
        a0, span = rng.uniform(0, 360), rng.uniform(90, 300)
        valid &= ((th - a0) % 360) <= span
    for _ in range(rng.integers(2, 4)):                             # mast / panel shadow wedges
        a0, w = rng.uniform(0, 360), rng.uniform(3, 9)
        valid &= ~(((th - a0) % 360) <= w)
    if holes == "rocks":
        for _ in range(rng.integers(10, 30)):                       # rock shadows, radial
            rr, aa = rng.uniform(2, 13), rng.uniform(0, 2 * np.pi)
            px, py = rr * np.cos(aa), rr * np.sin(aa)
            ln, wd = rng.uniform(0.3, 2.0), rng.uniform(0.15, 0.6)
            j0 = max(0, int((px - ln - wd - c[0]) / res))           # a local window
            j1 = min(n, int((px + ln + wd - c[0]) / res) + 2)
            i0 = max(0, int((-py - ln - wd - c[0]) / res))
            i1 = min(n, int((-py + ln + wd - c[0]) / res) + 2)
            dx, dy = x[:, j0:j1] - px, y[i0:i1, :] - py
            along = dx * np.cos(aa) + dy * np.sin(aa)
            across = -dx * np.sin(aa) + dy * np.cos(aa)
            valid[i0:i1, j0:j1] &= ~((along >= 0) & (along <= ln) & (np.abs(across) <= wd))
        sparse = np.clip((r - 11.0) / 4.0, 0, 1) * 0.25             # few returns near the rim
        valid &= rng.random(r.shape, dtype=np.float32) >= sparse
    base = rng.uniform(60, 220, 3).astype(np.float32)
    shade = 0.75 + 0.25 * np.sin(x * rng.uniform(0.5, 3)) * np.cos(y * rng.uniform(0.5, 3))
    shade = shade + rng.standard_normal((n, n), dtype=np.float32) * np.float32(0.05)
    out = np.zeros((n, n, 4), np.uint8)
    for b in range(3):
        out[..., b] = np.clip(base[b] * shade, 0, 255).astype(np.uint8)
    out[..., 3] = np.where(valid, 255, 0)
    out[~valid, :3] = 0
    return out


def write_pyramid(rgba: np.ndarray, out: Path, res: float, fmt: str) -> dict[str, Any]:
    """A docs/api.md pyramid of ``rgba`` (nearest-neighbour decimation between levels, only
    tiles with data written), built in a temporary sibling and renamed into place."""
    h, w = rgba.shape[:2]
    zmax = max(0, math.ceil(math.log2(max(w, h) / TILE)))
    tmp = out.with_name(out.name + ".tmp")
    shutil.rmtree(tmp, ignore_errors=True)
    level = rgba
    for z in range(zmax, -1, -1):
        lh, lw = level.shape[:2]
        for ty in range(math.ceil(lh / TILE)):
            for tx in range(math.ceil(lw / TILE)):
                t = np.zeros((TILE, TILE, 4), np.uint8)
                part = level[ty * TILE:(ty + 1) * TILE, tx * TILE:(tx + 1) * TILE]
                t[:part.shape[0], :part.shape[1]] = part
                if not t[..., 3].any():
                    continue
                p = tmp / str(z) / str(tx) / f"{ty}.{fmt}"
                p.parent.mkdir(parents=True, exist_ok=True)
                im = Image.fromarray(t, "RGBA")
                if fmt == "webp":
                    im.save(p, "WEBP", quality=75, method=0)
                else:
                    im.save(p, "PNG", compress_level=1)
        level = level[::2, ::2]
    info = {"kind": "mosaic", "format": fmt, "ext": fmt, "tile_size": TILE, "width": w,
            "height": h, "max_zoom": zmax, "resolution": res,
            "extent": [-w * res / 2, -h * res / 2, w * res / 2, h * res / 2],
            "path": "{z}/{x}/{y}." + fmt, "bands": 4, "dtype": "uint8",
            "source": f"synthetic-{out.name}"}
    (tmp / "pyramid.json").write_text(json.dumps(info))
    shutil.rmtree(out, ignore_errors=True)
    os.replace(tmp, out)
    return info


def _make_one(job: tuple[int, int, float, str, str, str]) -> tuple[int, dict[str, Any]]:
    point, seed, res, fmt, holes, tiles_dir = job
    info = write_pyramid(mosaic_rgba(seed, res, holes), Path(tiles_dir) / f"mosaic-{point}",
                         res, fmt)
    build_masks(Path(tiles_dir) / f"mosaic-{point}")
    return point, info


def generate(root: Path, n: int, res: float, fmt: str, holes: str, seed: int, workers: int,
             layout: str = "spirit") -> Project:
    params: dict[str, Any] = {"n": n, "res": res, "fmt": fmt, "holes": holes, "seed": seed,
                              "v": 5}
    if layout != "walk":                  # the walk keeps its earlier manifest (and cache)
        params["layout"] = layout
    manifest = root / "bench.json"
    if manifest.exists() and json.loads(manifest.read_text()) == params:
        return Project(root, create=False)
    shutil.rmtree(root, ignore_errors=True)
    proj = Project(root)
    rng = np.random.default_rng(seed)
    xy = layout_xy(layout, n, rng)
    proj.set_traverse(Traverse.from_xy(xy))
    jobs = [(p, seed * 100_003 + p, res, fmt, holes, str(proj.tiles_dir)) for p in range(n)]
    infos: dict[int, dict[str, Any]] = {}
    with ProcessPoolExecutor(workers) as ex:
        for point, info in tqdm(ex.map(_make_one, jobs, chunksize=4), total=n,
                                desc="synthetic mosaics", file=sys.stderr):
            infos[point] = info
    for p in range(n):
        proj.add_mosaic(p, f"mosaic-{p}", "", infos[p])
    manifest.write_text(json.dumps(params))
    return proj


def scratch_copy(proj: Project) -> tuple[Project, Path]:
    """A throw-away project sharing ``proj``'s pyramids (symlink) with a copy of its database,
    so that the sequence's bring-to-front never changes the project it reads."""
    tmp = Path(tempfile.mkdtemp(prefix="rovermap-overlay-"))
    with sqlite3.connect(proj.db_path) as src, sqlite3.connect(tmp / "rovermap.sqlite") as dst:
        src.backup(dst)
    (tmp / "tiles").symlink_to(proj.tiles_dir.resolve())
    return Project(tmp, create=False), tmp


# -- the client model --------------------------------------------------------------------------
@dataclass
class Client:
    """A browser session: fetches each tile once (keeps the decoded image) and composites a
    map tile again only when its plan changed."""

    tiles_dir: Path
    cache: dict[tuple[int, int, int, int], np.ndarray] = field(default_factory=dict)
    rendered: dict[tuple[Any, ...], np.ndarray] = field(default_factory=dict)
    """Composited map tiles by (z, x, y, plan, positions), as a map client keeps its tile
    canvases."""
    fetched: int = 0
    bytes: int = 0
    drawn: int = 0

    def tile(self, layer: str, info: dict[str, Any], key: tuple[int, int, int, int]
             ) -> np.ndarray:
        t = self.cache.get(key)
        if t is None:
            p = self.tiles_dir / layer / str(info["path"]).format(z=key[1], x=key[2], y=key[3])
            data = p.read_bytes()
            self.fetched += 1
            self.bytes += len(data)
            with Image.open(BytesIO(data)) as im:
                t = np.asarray(im.convert("RGBA"))
            self.cache[key] = t
        return t


@dataclass
class View:
    name: str
    z: int
    x0: int
    y0: int
    n: int = 4


@dataclass
class ViewResult:
    plan_s: float = 0.0
    read_s: float = 0.0
    comp_s: float = 0.0
    fetched: int = 0
    drawn: int = 0
    cached_tiles: int = 0
    image: np.ndarray | None = None

    @property
    def total_s(self) -> float:
        return self.plan_s + self.read_s + self.comp_s


def render(proj: Project, view: View, positions: dict[int, tuple[float, float]],
           client: Client, culled: bool, settings: dict[str, Any]) -> ViewResult:
    ov = overlay_service(proj, **settings)
    grid = ov.grid
    res = ViewResult()
    img = np.zeros((view.n * TILE, view.n * TILE, 4), np.uint8)
    f0 = client.fetched
    for j in range(view.n):
        for i in range(view.n):
            x, y = view.x0 + i, view.y0 + j
            t0 = time.perf_counter()
            if culled:
                d = overlay_plan(proj, view.z, x, y, positions, **settings)
                plan = [(t["point"], t["z"], t["x"], t["y"]) for t in d["tiles"]]
                res.cached_tiles += int(d["cached"])
            else:
                ov.sync(proj, positions)
                plan = plan_tile(ov.index, ov.masks, grid.tile_bounds(view.z, x, y),
                                 grid.resolution(view.z), cull=False)
            t1 = time.perf_counter()
            sub = img[j * TILE:(j + 1) * TILE, i * TILE:(i + 1) * TILE]
            # the picture depends on the plan and on where its mosaics are now
            rkey = (view.z, x, y, tuple((k, ov.index.by_point[k[0]].position) for k in plan))
            done = client.rendered.get(rkey)
            if done is not None:          # same plan as last time: the same picture
                t2 = time.perf_counter()
                sub[...] = done
            else:
                tiles = []
                for key in plan:
                    m = ov.index.by_point[key[0]]
                    tiles.append((m, key, client.tile(m.layer_id, dict(m.info), key)))
                t2 = time.perf_counter()
                b = grid.tile_bounds(view.z, x, y)
                for m, key, t in tiles:
                    composite(sub, t, placement_for(m.tile_bounds(*key[1:]), b,
                                                    grid.resolution(view.z)))
                client.rendered[rkey] = sub.copy()
            t3 = time.perf_counter()
            res.plan_s += t1 - t0
            res.read_s += t2 - t1
            res.comp_s += t3 - t2
            res.drawn += len(plan)
    res.fetched = client.fetched - f0
    res.image = img
    return res


def view_centre(positions: dict[int, tuple[float, float]]) -> tuple[float, float]:
    """Where the sequence looks: the median mosaic position (the dense area; a clustered
    campaign need not sit in the middle of its box, and a demo project is in site metres)."""
    p = np.array(list(positions.values()), float).reshape(-1, 2)
    return float(np.median(p[:, 0])), float(np.median(p[:, 1]))


def views_for(quick: bool, centre: tuple[float, float] = (AREA / 2, AREA / 2)
              ) -> list[tuple[str, Any]]:
    """The fixed sequence around ``centre``: ('view', View) steps and ('front'|'drag',
    point-chooser) actions."""
    g = DEFAULT_GRID
    cx0, cy0 = centre

    def at(z: int, dx: float, dy: float, name: str) -> tuple[str, View]:
        tx, ty = g.tile_at(z, cx0 - AREA / 2 + dx, cy0 - AREA / 2 + dy)
        return ("view", View(name, z, tx - 2, ty - 2))

    c = AREA / 2
    s12, s13 = g.tile_span(12), g.tile_span(13)
    seq: list[tuple[str, Any]] = [at(11, c, c, "z11 whole area"), at(12, c, c, "z12 centre"),
                                  at(13, c, c, "z13 centre")]
    if quick:
        seq += [at(13, c + 2 * s13, c, "z13 pan E"), at(13, c, c, "z13 centre (revisit)"),
                ("front", None), at(13, c, c, "z13 centre after front"),
                ("drag", None), at(13, c, c, "z13 centre after drag"),
                at(12, c, c, "z12 centre (revisit)")]
        return seq
    seq = [at(10, c, c, "z10 overview"), *seq]
    pans = [(2, 0), (2, 0), (0, -2), (-2, 0), (-2, 0), (0, 2), (0, 2)]
    cx, cy = c, c
    for k, (dx, dy) in enumerate(pans):
        cx, cy = cx + dx * s13, cy + dy * s13
        seq.append(at(13, cx, cy, f"z13 pan {k + 1} ({dx:+d},{dy:+d} tiles)"))
    for k, (cx, cy) in enumerate([(c - s12, c - s12), (c + s12, c - s12), (c + s12, c + s12)]):
        seq.append(at(12, cx, cy, f"z12 pan {k + 1}"))
    seq += [at(14, c, c, "z14 centre (2 cm, overzoom)"),
            at(13, c, c, "z13 centre (revisit)"), at(12, c, c, "z12 centre (revisit)"),
            ("front", None), at(13, c, c, "z13 centre after front"),
            at(12, c, c, "z12 centre after front"),
            ("drag", None), at(13, c, c, "z13 centre after drag"),
            at(12, c, c, "z12 centre after drag"), at(11, c, c, "z11 whole area (revisit)")]
    return seq


def pick_mosaic(proj: Project, positions: dict[int, tuple[float, float]], near: tuple[float, float]
                ) -> int:
    """A mosaic near the view centre that is not already on top."""
    rows = proj.mosaics()
    top = max(r["draw_order"] for r in rows)
    cands = [r["point"] for r in rows if r["draw_order"] < top]
    return min(cands, key=lambda p: math.dist(positions[p], near))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--project", type=Path, help="reuse a project (the demo's `--dense`)")
    ap.add_argument("--out", type=Path, default=Path("/tmp/rovermap-overlay-bench"))
    ap.add_argument("--n", type=int, default=320, help="synthetic mosaics (default 320)")
    ap.add_argument("--resolution", type=float, default=0.04, help="m/pixel (default 0.04)")
    ap.add_argument("--format", choices=["webp", "png"], default="webp")
    ap.add_argument("--holes", choices=["brief", "rocks"], default="brief",
                    help="brief: centre hole, wedges, sectors; rocks: also rock shadows and "
                    "sparse rim returns")
    ap.add_argument("--layout", choices=["spirit", "walk"], default="spirit",
                    help="mosaic positions: spirit (default) creeps and re-images like Spirit "
                    "at Home Plate; walk: the old uniform 2-12 m walk over the whole area")
    ap.add_argument("--seed", type=int, default=7)
    ap.add_argument("--erosion", type=int, default=3)
    ap.add_argument("--mask-factor", type=int, default=1)
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--quick", action="store_true", help="shorter sequence (< 1 minute)")
    ap.add_argument("--seeds", type=int, default=0,
                    help="also re-place the same pyramids at this many campaign seeds of the "
                    "layout and print full / exact-bound / culled distinct tiles over the "
                    "sequence's views (plans only)")
    ap.add_argument("--python-plans", action="store_true",
                    help="plan with the Python loop, not the compiled kernel (overlay/kernel.py)")
    a = ap.parse_args(argv)
    if a.python_plans:
        os.environ["ROVERMAP_OVERLAY_KERNEL"] = "0"

    t0 = time.perf_counter()
    if a.project:
        proj = Project(a.project, create=False)
        src = f"project {a.project}"
    else:
        out = a.out / f"{a.holes}-{a.n}-{a.resolution * 100:g}cm-{a.format}"
        if a.layout != "walk":
            out = out.with_name(f"{out.name}-{a.layout}")
        proj = generate(out, a.n, a.resolution, a.format, a.holes, a.seed, a.workers, a.layout)
        src = (f"synthetic: {a.n} mosaics, layout {a.layout}, {a.resolution * 100:g} cm, "
               f"{a.format}, holes {a.holes}, in {out}")
    t_gen = time.perf_counter() - t0
    proj, scratch = scratch_copy(proj)
    try:
        return run(a, proj, src, t_gen)
    finally:
        proj.close()
        shutil.rmtree(scratch, ignore_errors=True)


def seed_sweep(ov: Any, base: list[PlacedMosaic], a: argparse.Namespace) -> None:
    """How much the saving depends on the campaign: the same pyramids at ``a.seeds`` seeds of
    the layout, distinct tiles over the sequence's views without culling, with the exact
    bound (erosion 1: every tile showing a pixel) and with culling."""
    print(f"\n== seed sweep ({a.layout} layout, {len(base)} pyramids, plans only) ==")
    print(f"{'seed':>5} {'depth':>6} {'full':>6} {'exact':>6} {'culled':>6} {'ratio':>6} "
          f"{'bound':>6}")
    ratios = []
    for seed in range(a.seeds):
        xy = layout_xy(a.layout, len(base), np.random.default_rng(seed))
        pos = {m.point: (float(xy[i, 0]), float(xy[i, 1])) for i, m in enumerate(base)}
        views = [v for k, v in views_for(a.quick, view_centre(pos)) if k == "view"]
        idx = MosaicIndex([PlacedMosaic(m.point, m.layer_id, m.info, m.draw_order,
                                        pos[m.point], m.pyramid_dir) for m in base])
        counts = []
        for kw in ({"cull": False}, {"erosion": 1}, {"erosion": a.erosion}):
            got: set[tuple[int, int, int, int]] = set()
            for v in views:
                for i in range(v.n):
                    for j in range(v.n):
                        b = ov.grid.tile_bounds(v.z, v.x0 + i, v.y0 + j)
                        got.update(plan_tile(idx, ov.store, b, ov.grid.resolution(v.z), **kw))
            counts.append(len(got))
        ratios.append(counts[0] / counts[2])
        print(f"{seed:>5} {coverage_depth(xy):>6.1f} {counts[0]:>6} {counts[1]:>6} "
              f"{counts[2]:>6} {ratios[-1]:>5.1f}x {counts[0] / counts[1]:>5.1f}x")
    print(f"culled ratio over {a.seeds} seeds: min {min(ratios):.1f}x, median "
          f"{statistics.median(ratios):.1f}x, max {max(ratios):.1f}x  (target >= 5x)")


def run(a: argparse.Namespace, proj: Project, src: str, t_gen: float) -> int:
    trav = proj.traverse()
    rows = proj.mosaics()
    if trav is None or not rows:
        print(f"{src}: no traverse or no mosaics", file=sys.stderr)
        return 1
    positions = {int(r["point"]): (float(trav.xy[r["point"], 0]), float(trav.xy[r["point"], 1]))
                 for r in rows}
    print(f"{src}; {len(rows)} mosaics; ready in {t_gen:.1f} s")
    pts = np.array(list(positions.values()))
    print(f"layout          coverage depth {coverage_depth(pts):.1f} (30 m discs: sum of areas / "
          f"union; Spirit at Home Plate 14.2), {len(np.unique(np.floor(pts), axis=0))} distinct "
          f"1 m cells (Spirit 137 for 271 stops)")

    # Mask files: build the missing ones now (timed), so that view times are steady state.
    t0 = time.perf_counter()
    ov_tmp = overlay_service(proj, erosion=a.erosion, mask_factor=a.mask_factor)
    for r in tqdm(rows, desc="masks", file=sys.stderr):
        ov_tmp.store.masks(proj.tiles_dir / r["layer_id"])
    t_masks = time.perf_counter() - t0
    mask_bytes = sum((proj.tiles_dir / r["layer_id"] / "masks.npz").stat().st_size for r in rows)
    print(f"masks.npz: {mask_bytes / 1e6:.2f} MB for {len(rows)} mosaics "
          f"(loaded/built in {t_masks:.2f} s)")
    t0 = time.perf_counter()
    kernel = warm_kernel()  # what a server's preload does (numba: compiled once, then cached)
    print(f"plan kernel     {'ready in %.2f s' % (time.perf_counter() - t0) if kernel else 'off'}"
          f" ({'overlay/kernel.py' if kernel else 'the Python loop, --python-plans'})")

    settings = {"erosion": a.erosion, "mask_factor": a.mask_factor}
    centre = view_centre(positions)
    print(f"views           centred on the median mosaic position ({centre[0]:.1f}, "
          f"{centre[1]:.1f}) m")
    seq = views_for(a.quick, centre)
    clients = {True: Client(proj.tiles_dir), False: Client(proj.tiles_dir)}
    results: list[tuple[str, dict[bool, ViewResult], bool]] = []
    seen: set[tuple[int, int, int]] = set()
    diff_px = data_px = total_px = 0
    events: list[str] = []
    ov = overlay_service(proj, **settings)
    for kind, arg in tqdm(seq, desc="views", file=sys.stderr):
        if kind == "front":
            p = pick_mosaic(proj, positions, centre)
            proj.set_mosaic_order(p, "front")
            events.append(f"bring-to-front of mosaic {p}")
            continue
        if kind == "drag":
            p = pick_mosaic(proj, positions, (centre[0] + 3, centre[1]))
            x, y = positions[p]
            positions = {**positions, p: (x + 3.0, y - 1.5)}
            before = len(ov.cache)
            ov.sync(proj, positions)
            events.append(f"drag of mosaic {p} by (3, -1.5) m: dropped {before - len(ov.cache)} "
                          f"of {before} cached plans")
            continue
        v: View = arg
        key = (v.z, v.x0, v.y0)
        revisit = key in seen
        seen.add(key)
        r: dict[bool, ViewResult] = {}
        for culled in (True, False):
            r[culled] = render(proj, v, positions, clients[culled], culled, settings)
        a_img, b_img = r[True].image, r[False].image
        assert a_img is not None and b_img is not None
        d = np.any(a_img != b_img, axis=2)
        diff_px += int(d.sum())
        data_px += int((b_img[..., 3] > 0).sum())
        total_px += d.size
        results.append((v.name, r, revisit))

    # -- report ----------------------------------------------------------------------------
    w = 31
    print(f"\n{'view':<{w}} {'culled: drawn fetched  plan  read  comp total':>46} | "
          f"{'full: drawn fetched  read  comp total':>38} | diff")
    for name, r, _ in results:
        c, f = r[True], r[False]
        assert c.image is not None and f.image is not None
        dd = np.any(c.image != f.image, axis=2).mean() * 100
        print(f"{name:<{w}} {c.drawn:>13} {c.fetched:>7} {c.plan_s * 1e3:>5.0f} "
              f"{c.read_s * 1e3:>5.0f} {c.comp_s * 1e3:>5.0f} {c.total_s * 1e3:>5.0f} | "
              f"{f.drawn:>11} {f.fetched:>7} {f.read_s * 1e3:>5.0f} {f.comp_s * 1e3:>5.0f} "
              f"{f.total_s * 1e3:>5.0f} | {dd:.3f}%")
    print("(times in ms per 1024 x 1024 px view = 16 map tiles; 'plan' of the full rendering "
          "is the index query, counted in its total)")
    for e in events:
        print("event:", e)

    cc, fc = clients[True], clients[False]
    sum_c = sum(r[True].drawn for _, r, _ in results)
    sum_f = sum(r[False].drawn for _, r, _ in results)
    print("\n== totals over the sequence ==")
    print(f"tiles fetched   culled {cc.fetched:6d}  full {fc.fetched:6d}  "
          f"ratio {fc.fetched / max(cc.fetched, 1):5.1f}x  (target >= 5x)")
    print(f"bytes fetched   culled {cc.bytes / 1e6:6.1f} MB  full {fc.bytes / 1e6:6.1f} MB  "
          f"ratio {fc.bytes / max(cc.bytes, 1):5.1f}x")
    print(f"tiles drawn     culled {sum_c:6d}  full {sum_f:6d}  "
          f"ratio {sum_f / max(sum_c, 1):5.1f}x  (per map tile, summed over views)")
    first = [r for _, r, rv in results if not rv]
    again = [r for _, r, rv in results if rv]
    tc = sum(r[True].total_s for _, r, _ in results)
    tf = sum(r[False].total_s for _, r, _ in results)
    print(f"time to view    culled {tc:6.2f} s  full {tf:6.2f} s  ratio {tf / tc:5.1f}x  "
          f"(sum over {len(results)} views)")
    print(f"diff pixels     {diff_px / total_px * 100:.3f} % of view pixels, "
          f"{diff_px / max(data_px, 1) * 100:.3f} % of data pixels  (target <= 0.5 %)")
    print(f"plan cache      hits {ov.cache.hits}, misses {ov.cache.misses} (stale {ov.cache.stale})"
          f", hit rate {ov.cache.hit_rate * 100:.1f} %, invalidated {ov.cache.invalidated}")

    # Cached vs uncached planning, same map tiles: re-plan the last views' tiles cold and warm.
    tiles = sorted({(v.z, v.x0 + i, v.y0 + j) for k, v in seq if k == "view"
                    for i in range(v.n) for j in range(v.n)})
    ov.cache.clear()
    t_cold = []
    st = PlanStats()
    for t in tiles:
        t0 = time.perf_counter()
        ov.plan(*t, stats=st)
        t_cold.append(time.perf_counter() - t0)
    t_hit, t_warm = [], []
    for t in tiles:
        t0 = time.perf_counter()
        ov.plan(*t)
        t_hit.append(time.perf_counter() - t0)
    for t in tiles:
        t0 = time.perf_counter()
        overlay_plan(proj, *t, positions, **settings)
        t_warm.append(time.perf_counter() - t0)
    mc, mh, mw = (statistics.median(t_cold), statistics.median(t_hit),
                  statistics.median(t_warm))
    # issue 5's 10x target is the cached *view* (below); this line has none
    print(f"planning/tile   uncached median {mc * 1e3:.2f} ms (mean "
          f"{statistics.mean(t_cold) * 1e3:.2f}), cached median {mh * 1e3:.3f} ms: "
          f"{mc / mh:.0f}x; overlay_plan cached, with a sync comparing every position and "
          f"the JSON, {mw * 1e3:.3f} ms")
    print(f"                over {len(tiles)} map tiles: {st.candidates} candidates, "
          f"{st.fed} compared, {st.drawn} drawn")
    if kernel:  # the same plans through the Python loop: identical, and its CPU time
        cpu: dict[bool, float] = {}
        plans: dict[bool, list[list[tuple[int, int, int, int]]]] = {}
        for use in (False, True):
            c0 = time.process_time()
            plans[use] = [plan_tile(ov.index, ov.store, ov.grid.tile_bounds(*t),
                                  ov.grid.resolution(t[0]), erosion=a.erosion, kernel=use)
                        for t in tiles]
            cpu[use] = (time.process_time() - c0) / len(tiles)
        assert plans[True] == plans[False], "the kernel's plans differ from the Python loop's"
        print(f"                CPU per uncached plan (masks loaded): kernel "
              f"{cpu[True] * 1e3:.2f} ms, Python loop {cpu[False] * 1e3:.2f} ms: "
              f"{cpu[False] / cpu[True]:.1f}x, the same plans")
    if first and again:
        by_key: dict[str, ViewResult] = {}
        pairs = []
        for name, r, rv in results:
            base_name = name.replace(" (revisit)", "")
            if not rv:
                by_key.setdefault(base_name, r[True])
            elif base_name in by_key:
                pairs.append((base_name, by_key[base_name], r[True]))
        for name, f1, f2 in pairs:
            print(f"view, culled    {name}: first visit {f1.total_s * 1e3:.0f} ms (plan "
                  f"{f1.plan_s * 1e3:.0f}), revisit {f2.total_s * 1e3:.0f} ms (plan "
                  f"{f2.plan_s * 1e3:.1f}, {f2.cached_tiles}/16 plans cached): "
                  f"{f1.total_s / f2.total_s:.1f}x")

    # A cached view against an uncached one, same view rendered back to back (best of 3):
    # uncached = empty plan cache and a new browser session; cached = both kept.
    for kind, v in seq[:3]:
        if kind != "view":
            continue
        cold, warm = [], []
        for _ in range(3):
            ov.cache.clear()
            cl = Client(proj.tiles_dir)                 # a new session: nothing fetched yet
            cold.append(render(proj, v, positions, cl, True, settings))
            warm.append(render(proj, v, positions, cl, True, settings))
        c1 = min(cold, key=lambda r: r.total_s)
        w1 = min(warm, key=lambda r: r.total_s)
        print(f"cached view     {v.name}: uncached {c1.total_s * 1e3:.0f} ms (plan "
              f"{c1.plan_s * 1e3:.0f}, read {c1.read_s * 1e3:.0f}, comp {c1.comp_s * 1e3:.0f}), "
              f"cached {w1.total_s * 1e3:.0f} ms (plan {w1.plan_s * 1e3:.1f}, comp "
              f"{w1.comp_s * 1e3:.0f}): {c1.total_s / w1.total_s:.1f}x  (target >= 10x)")

    # Where to run it: the browser would need every touched mosaic's masks; the server sends
    # a plan of a few hundred bytes per map tile.
    touched = {p for t in tiles for p in (m.point for m in ov.index.query(
        ov.grid.tile_bounds(*t)))}
    mbytes = sum((proj.tiles_dir / ov.index.by_point[p].layer_id / "masks.npz").stat().st_size
                 for p in touched)
    pbytes = [len(json.dumps(overlay_plan(proj, *t, positions, **settings))) for t in tiles]
    print(f"where to run    server: plan JSON median {statistics.median(pbytes):.0f} B per map "
          f"tile; browser: would first download masks of {len(touched)} mosaics = "
          f"{mbytes / 1e6:.2f} MB")

    # How the saving grows with density: the same pyramids placed along extra campaigns of the
    # same layout around the same centre (x2, x4), against the exact-visibility bound
    # (erosion 1: every tile that shows at least one pixel; no renderer of the same picture
    # can fetch fewer).
    print("\n== density sweep (plans only; centre views, fetched = distinct tiles) ==")
    print(f"{'mosaics':>8} {'view':>5} {'full':>6} {'exact':>6} {'culled':>6} {'ratio':>6} "
          f"{'bound':>6}")
    rng = np.random.default_rng(a.seed + 1)
    base = list(ov.index.mosaics)
    for mult in ((1, 4) if a.quick else (1, 2, 4)):
        placed = list(base)
        for k in range(1, mult):
            xy = layout_xy(a.layout, len(base), rng) - AREA / 2 + np.array(centre)
            placed += [PlacedMosaic(10_000 * k + m.point, m.layer_id, m.info, 10_000 * k + i,
                                    (float(xy[i, 0]), float(xy[i, 1])), m.pyramid_dir)
                       for i, m in enumerate(base)]
        idx = MosaicIndex(placed)
        for z in ((13,) if a.quick else (13, 12)):
            tx, ty = ov.grid.tile_at(z, *centre)
            counts = []
            for kw in ({"cull": False}, {"erosion": 1}, {"erosion": a.erosion}):
                got: set[tuple[int, int, int, int]] = set()
                for i in range(-2, 2):
                    for j in range(-2, 2):
                        got.update(plan_tile(idx, ov.store, ov.grid.tile_bounds(z, tx + i, ty + j),
                                             ov.grid.resolution(z), **kw))
                counts.append(len(got))
            print(f"{len(placed):>8} {'z' + str(z):>5} {counts[0]:>6} {counts[1]:>6} "
                  f"{counts[2]:>6} {counts[0] / counts[2]:>5.1f}x {counts[0] / counts[1]:>5.1f}x")

    if a.seeds:
        seed_sweep(ov, base, a)

    # Index: STRtree vs brute force (the paper used a quadtree), dense and spread out.
    for n, side in ((len(ov.index), None), (20_000, 5000.0)):
        if side is None:
            idx, boxes = ov.index, [ov.grid.tile_bounds(*t) for t in tiles]
        else:
            rng = np.random.default_rng(0)
            m0 = ov.index.mosaics[0]
            idx = MosaicIndex([PlacedMosaic(i, m0.layer_id, m0.info, i,
                                            tuple(rng.uniform(0, side, 2))) for i in range(n)])
            tx, ty = ov.grid.tile_at(13, side / 2, side / 2)
            boxes = [ov.grid.tile_bounds(13, tx + i, ty + j) for i in range(4) for j in range(4)]
        for name, fn in (("STRtree", idx.query_tree), ("numpy boxes", idx.query_brute)):
            t0 = time.perf_counter()
            for _ in range(20):
                for b in boxes:
                    fn(b)
            dt = (time.perf_counter() - t0) / (20 * len(boxes))
            where = "dense area" if side is None else f"{side / 1000:g} x {side / 1000:g} km"
            print(f"index query     {name:<12} {dt * 1e6:7.1f} us per map tile ({n} mosaics, "
                  f"{where}; the index uses numpy below {MosaicIndex.TREE_FROM})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
