"""Benchmark: ``rovermap basemap add`` of JPEG 2000 and PDS3 IMG against the decoder alone.

Generates (not timed) HiRISE-like inputs from a textured GeoTIFF (the texture of
``benchmarks/pyramid.py``, paper-map aspect 60763 x 129774):

* JPEG 2000 made with ``gdal_translate -of JP2OpenJPEG -co QUALITY=20 -co REVERSIBLE=NO``,
  with 1024 px codestream tiles (``-co BLOCKXSIZE=1024 -co BLOCKYSIZE=1024``) and as one
  untiled codestream (block size = image size), 8-bit and 16-bit (10 significant bits, like
  HiRISE RDR);
* a PDS3 ``.IMG`` (raw 8-bit samples behind an attached PDS3 label with an equirectangular
  ``IMAGE_MAP_PROJECTION``, the layout of HiRISE RDR ``.IMG`` files; read by GDAL's PDS
  driver), and the same pixels as a tiled uncompressed GeoTIFF.

For every case it prints, in one run:

* the reference: for a JP2, GDAL alone decoding it (``gdal_translate -of GTiff`` with
  ``GDAL_NUM_THREADS=ALL_CPUS``; Debian's GDAL); for the IMG and the GeoTIFF, plain
  ``dzsave`` of the GeoTIFF (libvips cannot read PDS3) with the same tiles, by libvips 8.18
  (pyvips-binary, the libvips rovermap runs; the target's reference) and by Debian's
  ``vips dzsave`` CLI 8.14 (its ratio is printed too), both ``--suffix .jpg[Q=85]``;
* ``rovermap basemap add --format jpeg`` in a fresh temporary project;
* ``rio decode``: rasterio (rovermap's own GDAL) reading the whole image window by window and
  discarding it, the decode floor of the pipeline;
* ratio rovermap / reference, peak memory (``ru_maxrss`` of each command, measured by
  ``/usr/bin/time``) and CPU utilisation (CPU seconds / wall seconds; 2.0 = both cores busy).

Targets (issue 15): JP2 <= 1.1x GDAL-alone decode; GeoTIFF and IMG <= 1.0x ``vips dzsave``
8.18; peak memory < 512 MiB at 1 Gpx.  With ``--direct`` the IMG/GeoTIFF cases also time
libvips 8.18 ``dzsave`` asked for ``Q=85`` without a suffix (its direct JPEG path, the same tile
bytes; what rovermap asks for), for information.

    .venv/bin/python benchmarks/jp2.py --quick            # 16 Mpx cases, a minute
    .venv/bin/python benchmarks/jp2.py                    # 100 Mpx JP2, 1000 Mpx IMG/GeoTIFF
    .venv/bin/python benchmarks/jp2.py --work /tmp/jp2b   # keep (and reuse) the inputs
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

HERE = Path(__file__).resolve().parent
PAPER_PIXELS = 60763 * 129774


def _pyramid_bench() -> Any:
    spec = importlib.util.spec_from_file_location("_bench_pyramid", HERE / "pyramid.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def paper_shape(megapixels: float) -> tuple[int, int]:
    """(width, height) of about ``megapixels`` Mpx with the paper map's aspect."""
    n = megapixels * 1e6
    w = max(256, round(math.sqrt(n * 60763 / 129774)))
    return w, max(256, round(n / w))


# -- inputs ---------------------------------------------------------------------------------
def make_tiff(path: Path, width: int, height: int, bits: int) -> None:
    """The textured GeoTIFF (8-bit, or 16-bit holding 10 significant bits)."""
    if path.exists():
        return
    bench = _pyramid_bench()
    tmp = path.with_suffix(".part.tif")
    if bits == 8:
        bench.generate(tmp, width, height)
    else:
        import pyvips
        import rasterio

        src8 = path.with_name(path.stem + ".src8.tif")
        bench.generate(src8, width, height)
        im = pyvips.Image.new_from_file(str(src8), access="sequential")
        (im.cast("ushort") * 4 + 3).cast("ushort").tiffsave(
            str(tmp), tile=True, tile_width=256, tile_height=256, compression="none",
            bigtiff=True)
        with rasterio.open(src8) as a, rasterio.open(tmp, "r+") as b:
            b.crs, b.transform = a.crs, a.transform
        src8.unlink()
    os.replace(tmp, path)


def make_jp2(src: Path, path: Path, tiled: bool) -> None:
    """``gdal_translate -of JP2OpenJPEG -co QUALITY=20 -co REVERSIBLE=NO``, tiled or not."""
    if path.exists():
        return
    import rasterio

    with rasterio.open(src) as ds:
        w, h = ds.width, ds.height
    bx, by = (1024, 1024) if tiled else (w, h)
    tmp = path.with_suffix(".part.jp2")
    subprocess.run(["gdal_translate", "-q", "-of", "JP2OpenJPEG", "-co", "QUALITY=20",
                    "-co", "REVERSIBLE=NO", "-co", f"BLOCKXSIZE={bx}", "-co", f"BLOCKYSIZE={by}",
                    str(src), str(tmp)], check=True,
                   env=os.environ | {"GDAL_NUM_THREADS": "ALL_CPUS", "GDAL_CACHEMAX": "512"})
    os.replace(tmp, path)
    Path(str(tmp) + ".aux.xml").unlink(missing_ok=True)


def pds3_label(width: int, height: int, record_bytes: int, image_record: int, res: float,
               west: float, north: float, radius_km: float = 3396.19) -> str:
    """An attached PDS3 label for one band of 8-bit samples (HiRISE RDR layout).

    Equirectangular, centre latitude 0: ``SAMPLE_PROJECTION_OFFSET = -west / res`` and
    ``LINE_PROJECTION_OFFSET = north / res`` (GDAL's PDS driver convention, in pixels).
    """
    lines = [
        "PDS_VERSION_ID = PDS3",
        "RECORD_TYPE = FIXED_LENGTH",
        f"RECORD_BYTES = {record_bytes}",
        "FILE_RECORDS = {file_records}",
        f"LABEL_RECORDS = {image_record - 1}",
        f"^IMAGE = {image_record}",
        "OBJECT = IMAGE",
        f"  LINES = {height}",
        f"  LINE_SAMPLES = {width}",
        "  BANDS = 1",
        "  SAMPLE_TYPE = MSB_UNSIGNED_INTEGER",
        "  SAMPLE_BITS = 8",
        "  BAND_STORAGE_TYPE = BAND_SEQUENTIAL",
        "END_OBJECT = IMAGE",
        "OBJECT = IMAGE_MAP_PROJECTION",
        '  MAP_PROJECTION_TYPE = "EQUIRECTANGULAR"',
        "  PROJECTION_LATITUDE_TYPE = PLANETOCENTRIC",
        f"  A_AXIS_RADIUS = {radius_km} <KM>",
        f"  B_AXIS_RADIUS = {radius_km} <KM>",
        f"  C_AXIS_RADIUS = {radius_km} <KM>",
        '  COORDINATE_SYSTEM_NAME = "PLANETOCENTRIC"',
        '  POSITIVE_LONGITUDE_DIRECTION = "EAST"',
        "  CENTER_LATITUDE = 0.0 <DEG>",
        "  CENTER_LONGITUDE = 0.0 <DEG>",
        f"  LINE_PROJECTION_OFFSET = {north / res:.6f} <PIXEL>",
        f"  SAMPLE_PROJECTION_OFFSET = {-west / res:.6f} <PIXEL>",
        f"  MAP_SCALE = {res} <METERS/PIXEL>",
        f"  MAP_RESOLUTION = {2 * math.pi * radius_km * 1000 / 360 / res:.6f} <PIX/DEG>",
        "END_OBJECT = IMAGE_MAP_PROJECTION",
        "END",
    ]
    return "\r\n".join(lines) + "\r\n"


def make_img(src: Path, path: Path) -> None:
    """A PDS3 ``.IMG``: attached label, then the raw 8-bit lines of ``src``."""
    if path.exists():
        return
    import pyvips
    import rasterio

    with rasterio.open(src) as ds:
        w, h, t = ds.width, ds.height, ds.transform
    rec = w  # one image line per record, as in HiRISE RDR
    label = pds3_label(w, h, rec, 2, t.a, t.c, t.f)
    nlab = -(-len(label.replace("{file_records}", "0000000000")) // rec)
    label = pds3_label(w, h, rec, nlab + 1, t.a, t.c, t.f).replace(
        "{file_records}", str(nlab + h))
    raw = path.with_suffix(".raw")
    pyvips.Image.new_from_file(str(src), access="sequential").rawsave(str(raw))
    tmp = path.with_suffix(".part.IMG")
    with open(tmp, "wb") as f, open(raw, "rb") as r:
        f.write(label.encode("ascii").ljust(nlab * rec, b" "))
        shutil.copyfileobj(r, f, 16 * 2**20)
    raw.unlink()
    os.replace(tmp, path)


# -- measuring ------------------------------------------------------------------------------
@dataclass
class Run:
    wall: float
    cpu: float
    rss: int

    @property
    def util(self) -> float:
        return self.cpu / self.wall if self.wall > 0 else 0.0


def run(cmd: list[str], label: str, env: dict[str, str] | None = None) -> Run:
    """Run ``cmd`` under ``/usr/bin/time``: wall s, CPU s (user + sys), peak RSS bytes."""
    t0 = time.perf_counter()
    p = subprocess.run(["/usr/bin/time", "-f", "MAXRSS_KB=%M CPU=%U+%S", *cmd],
                       capture_output=True, text=True, check=False,
                       env=os.environ | (env or {}))
    dt = time.perf_counter() - t0
    if p.returncode != 0:
        raise SystemExit(f"{label} failed ({p.returncode}): {p.stderr[-3000:]}")
    line = [ln for ln in p.stderr.splitlines() if ln.startswith("MAXRSS_KB=")][-1]
    kb, cpu = line.split()
    user, sys_ = cpu.split("=")[1].split("+")
    return Run(dt, float(user) + float(sys_), int(kb.split("=")[1]) * 1024)


RIO_DECODE = """
import sys, numpy as np, rasterio
from rasterio.windows import Window
with rasterio.Env(GDAL_NUM_THREADS="ALL_CPUS", GDAL_CACHEMAX=256):
    with rasterio.open(sys.argv[1]) as ds:
        bh = min(ds.block_shapes[0][0], ds.height)
        item = np.dtype(ds.dtypes[0]).itemsize
        rows = max(bh, (64 * 2**20 // (ds.width * item)) // bh * bh)
        for r0 in range(0, ds.height, rows):
            ds.read(1, window=Window(0, r0, ds.width, min(rows, ds.height - r0)))
"""


PYVIPS_DZSAVE = """
import sys, pyvips
im = pyvips.Image.new_from_file(sys.argv[1], access="sequential")
args = dict(layout="google", tile_size=256, overlap=0, depth="onetile", background=[0],
            skip_blanks=-1, keep="none")
if sys.argv[3] == "direct":
    im.dzsave(sys.argv[2], Q=85, **args)
else:
    im.dzsave(sys.argv[2], suffix=".jpg[Q=85]", **args)
"""


def best(runs: list[Run]) -> Run:
    r = min(runs, key=lambda x: x.wall)
    return Run(r.wall, min(x.cpu for x in runs), max(x.rss for x in runs))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="small inputs (16 Mpx)")
    ap.add_argument("--megapixels", type=float, default=None,
                    help="JP2 size (default 100, --quick 16)")
    ap.add_argument("--img-megapixels", type=float, default=None,
                    help="PDS3 IMG / GeoTIFF size (default 1000, --quick 16)")
    ap.add_argument("--cases", default="jp2-8-tiled,jp2-8-untiled,jp2-16-tiled,jp2-16-untiled,"
                    "img,tiff", help="comma-separated subset of the cases")
    ap.add_argument("--repeat", type=int, default=1, help="runs of each command (best kept)")
    ap.add_argument("--no-rio", action="store_true", help="skip the rasterio decode-alone runs")
    ap.add_argument("--direct", action="store_true",
                    help="also time libvips 8.18 dzsave's direct JPEG path (IMG/GeoTIFF)")
    ap.add_argument("--work", type=Path, default=None,
                    help="folder for the generated inputs, kept and reused (default: a "
                         "temporary folder, removed)")
    args = ap.parse_args()
    jmp = args.megapixels or (16.0 if args.quick else 100.0)
    imp = args.img_megapixels or (16.0 if args.quick else 1000.0)
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]

    work = args.work or Path(tempfile.mkdtemp(prefix="rovermap-jp2-"))
    work.mkdir(parents=True, exist_ok=True)
    rovermap = str(Path(sys.executable).with_name("rovermap"))
    gdal_v = subprocess.run(["gdalinfo", "--version"], capture_output=True, text=True
                            ).stdout.strip()
    vips_v = subprocess.run(["vips", "--version"], capture_output=True, text=True).stdout.strip()
    import rasterio

    print(f"reference decoder: {gdal_v} (Debian gdal-bin); rovermap's rasterio "
          f"{rasterio.__version__} with GDAL {rasterio.__gdal_version__}; tiler reference "
          f"{vips_v}")
    print(f"cpus {os.cpu_count()}, load average {os.getloadavg()[0]:.1f}")
    rows: list[tuple[str, str, Run, Run, Run | None, int]] = []
    extra_refs: dict[str, dict[str, Run]] = {}
    try:
        jw, jh = paper_shape(jmp)
        iw, ih = paper_shape(imp)
        t0 = time.perf_counter()
        inputs: dict[str, Path] = {}
        for c in cases:
            if c.startswith("jp2-"):
                _, bits, tiling = c.split("-")
                tif = work / f"tex{bits}-{jw}x{jh}.tif"
                make_tiff(tif, jw, jh, int(bits))
                inputs[c] = work / f"hirise{bits}-{tiling}-{jw}x{jh}.jp2"
                make_jp2(tif, inputs[c], tiling == "tiled")
            elif c in ("img", "tiff"):
                tif = work / f"tex8-{iw}x{ih}.tif"
                make_tiff(tif, iw, ih, 8)
                inputs["tiff"] = tif
                if c == "img":
                    inputs[c] = work / f"hirise8-{iw}x{ih}.IMG"
                    make_img(tif, inputs[c])
            else:
                raise SystemExit(f"unknown case {c!r}")
        print(f"inputs ready in {time.perf_counter() - t0:.1f} s (not timed) in {work}")
        threads = {"GDAL_NUM_THREADS": "ALL_CPUS"}
        for c in cases:
            src = inputs[c]
            with rasterio.open(src) as ds:
                w, h, dt, blk = ds.width, ds.height, ds.dtypes[0], ds.block_shapes[0]
            desc = f"{c}: {w} x {h} = {w * h / 1e6:.0f} Mpx {dt}, blocks {blk[1]}x{blk[0]}, " \
                   f"{src.stat().st_size / 2**20:.0f} MiB"
            print(desc, flush=True)
            ref_runs, rm_runs, rio_runs = [], [], []
            for i in range(args.repeat):
                if c.startswith("jp2-"):
                    out = work / "decoded.tif"
                    ref_runs.append(run(["gdal_translate", "-q", "-of", "GTiff", str(src),
                                         str(out)], "gdal_translate", threads))
                    out.unlink(missing_ok=True)
                    ref_label = "gdal_translate"
                else:
                    out = work / "vips-out"
                    more = extra_refs.setdefault(c, {})
                    for label, mode in [("vips 8.14 CLI", None), ("pyvips 8.18 direct", "direct")]:
                        if mode == "direct" and not args.direct:
                            continue
                        if mode is None:
                            cmd = ["vips", "dzsave", str(inputs["tiff"]), str(out), "--layout",
                                   "google", "--tile-size", "256", "--overlap", "0", "--depth",
                                   "onetile", "--suffix", ".jpg[Q=85]", "--strip",
                                   "--background", "0", "--skip-blanks", "-1"]
                        else:
                            cmd = [sys.executable, "-c", PYVIPS_DZSAVE, str(inputs["tiff"]),
                                   str(out), mode]
                        r0 = run(cmd, label)
                        shutil.rmtree(out, ignore_errors=True)
                        prev = more.get(label)
                        more[label] = r0 if prev is None or r0.wall < prev.wall else prev
                    ref_runs.append(run([sys.executable, "-c", PYVIPS_DZSAVE,
                                         str(inputs["tiff"]), str(out), "suffix"],
                                        "pyvips dzsave"))
                    shutil.rmtree(out, ignore_errors=True)
                    ref_label = "dzsave 8.18"
                proj = work / "project"
                shutil.rmtree(proj, ignore_errors=True)
                rm_runs.append(run([rovermap, "--data", str(proj), "basemap", "add",
                                    "--format", "jpeg", "--no-progress", str(src)], "rovermap"))
                shutil.rmtree(proj, ignore_errors=True)
                if not args.no_rio:
                    rio_runs.append(run([sys.executable, "-c", RIO_DECODE, str(src)],
                                        "rio decode"))
                r = rm_runs[-1]
                more_s = "".join(f"{k} {v.wall:.2f} s, " for k, v in extra_refs.get(c, {}).items())
                print(f"  run {i + 1} (load {os.getloadavg()[0]:.1f}): {more_s}"
                      f"{ref_label} {ref_runs[-1].wall:.2f} s "
                      f"(cpu {ref_runs[-1].cpu:.1f} s), rovermap "
                      f"{r.wall:.2f} s (cpu {r.cpu:.1f} s, {r.rss / 2**20:.0f} MiB)"
                      + (f", rio decode {rio_runs[-1].wall:.2f} s" if rio_runs else ""),
                      flush=True)
            rows.append((c, ref_label, best(ref_runs), best(rm_runs),
                         best(rio_runs) if rio_runs else None, w * h))
    finally:
        if args.work is None:
            shutil.rmtree(work, ignore_errors=True)

    print()
    print(f"best of {args.repeat}; load average now {os.getloadavg()[0]:.1f}")
    print("ref/rovermap/rio: wall s, cpu s (user + sys), util = cpu / wall (2.00 = both cores)")
    print(f"{'case':<15}{'Mpx':>5}{'reference':>15}{'ref s':>7}{'cpu':>6}{'util':>5}"
          f"{'rovermap s':>11}{'cpu':>6}{'util':>5}{'peak MiB':>9}{'ratio':>6}{'cpu ratio':>10}"
          f"{'rio s':>6}{'cpu':>6}{'target':>7}")
    for c, label, ref, rm, rio, npx in rows:
        target = 1.1 if c.startswith("jp2") else 1.0
        flag = "ok" if rm.wall / ref.wall <= target else "MISS"
        print(f"{c:<15}{npx / 1e6:>5.0f}{label:>15}{ref.wall:>7.2f}{ref.cpu:>6.1f}"
              f"{ref.util:>5.2f}{rm.wall:>11.2f}{rm.cpu:>6.1f}{rm.util:>5.2f}"
              f"{rm.rss / 2**20:>9.0f}{rm.wall / ref.wall:>6.2f}{rm.cpu / ref.cpu:>10.2f}"
              + (f"{rio.wall:>6.2f}{rio.cpu:>6.1f}" if rio else f"{'-':>12}")
              + f"{'<=' + str(target):>7} {flag}")
    for c, _, ref, rm, _, npx in rows:
        if c in ("img", "tiff"):
            for k, v in extra_refs.get(c, {}).items():
                print(f"{c}: {k} {v.wall:.2f} s (cpu {v.cpu:.1f} s, util {v.util:.2f}): "
                      f"rovermap / it = {rm.wall / v.wall:.2f} wall, {rm.cpu / v.cpu:.2f} cpu")
            print(f"{c}: the paper's 7.89 Gpx map extrapolates to "
                  f"{rm.wall * PAPER_PIXELS / npx:.0f} s (target < 150 s; dzsave 8.18 "
                  f"{ref.wall * PAPER_PIXELS / npx:.0f} s)")


if __name__ == "__main__":
    main()
