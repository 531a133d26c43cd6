"""The read + tile pipeline (rovermap.pyramid.stream): JPEG 2000 streamed into libvips gives the
same pyramid as the same pixels read by libvips from a GeoTIFF, and its windows stay bounded."""

from __future__ import annotations

import itertools
import warnings
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest
import rasterio
from PIL import Image

from rovermap.body import MARS, equirectangular_crs
from rovermap.pyramid import PyramidOptions, build_pyramid
from rovermap.pyramid.stream import STRIP_BYTES, plan_windows
from rovermap.raster import north_up

W, H = 700, 600


def _pixels(dtype: str) -> npt.NDArray[np.generic]:
    """A textured image; 16-bit: ~3% of pixels at each stretch limit (500, 4001), so the
    0.5/99.5 percentiles are the same whichever pixels a stretch samples."""
    rng = np.random.default_rng(7)
    yy, xx = np.mgrid[0:H, 0:W]
    base = 0.5 + 0.25 * np.sin(xx / 23.0) * np.cos(yy / 17.0) + 0.2 * rng.random((H, W))
    if dtype == "uint8":
        out: npt.NDArray[np.generic] = np.clip(base * 255, 0, 255).astype(np.uint8)
        return out
    a: npt.NDArray[np.generic] = (1000 + 2000 * np.clip(base, 0, 1)).astype(np.uint16)
    u = rng.random((H, W))
    a[u < 0.03] = 500
    a[u > 0.97] = 4001
    return a


def _write(path: Path, a: npt.NDArray[np.generic], driver: str, **co: object) -> Path:
    profile = {"driver": driver, "width": W, "height": H, "count": 1, "dtype": str(a.dtype),
               "crs": equirectangular_crs(MARS, 0.0).to_wkt(),
               "transform": north_up(8_142_406.0, -276_455.0, 0.25)}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with rasterio.open(path, "w", **profile, **co) as ds:
            ds.write(a, 1)
    return path


def _tiles(root: Path, ext: str = "png") -> dict[str, npt.NDArray[np.uint8]]:
    return {str(p.relative_to(root)): np.asarray(Image.open(p))
            for p in sorted(root.rglob(f"*.{ext}"))}


def _assert_same_tiles(want_root: Path, got_root: Path, ext: str = "png") -> None:
    """The two pyramids have the same tiles (more than five) with the same pixels."""
    want, got = _tiles(want_root, ext), _tiles(got_root, ext)
    assert got.keys() == want.keys() and len(want) > 5
    for k in want:
        np.testing.assert_array_equal(got[k], want[k], err_msg=k)


@pytest.mark.parametrize("dtype", ["uint8", "uint16"])
def test_jp2_pyramid_equals_geotiff_pyramid(tmp_path: Path, dtype: str) -> None:
    a = _pixels(dtype)
    tif = _write(tmp_path / "src.tif", a, "GTiff", tiled=True, blockxsize=256, blockysize=256)
    lossless = {"QUALITY": 100, "REVERSIBLE": "YES"}
    jp2s = {"tiled": _write(tmp_path / "tiled.jp2", a, "JP2OpenJPEG", BLOCKXSIZE=256,
                            BLOCKYSIZE=256, **lossless),
            "untiled": _write(tmp_path / "untiled.jp2", a, "JP2OpenJPEG", BLOCKXSIZE=W,
                              BLOCKYSIZE=H, **lossless)}
    opts = PyramidOptions(fmt="png", progress=False)
    ref_info = build_pyramid(tif, tmp_path / "out-tif", opts)
    ref = _tiles(tmp_path / "out-tif")
    assert len(ref) > 5
    for name, jp2 in jp2s.items():
        info = build_pyramid(jp2, tmp_path / f"out-{name}", opts)
        got = _tiles(tmp_path / f"out-{name}")
        assert got.keys() == ref.keys(), name
        for k in ref:
            assert got[k].shape == ref[k].shape, (name, k)
            assert np.array_equal(got[k], ref[k]), (name, k)
        for key in ("width", "height", "max_zoom", "extent", "bands", "stretch"):
            assert info.get(key) == ref_info.get(key), (name, key)
        assert not any(p.name.startswith("_") for p in (tmp_path / f"out-{name}").iterdir())


def test_windows_cover_the_image_on_block_boundaries() -> None:
    for width, height, bh, bpp in [(60763, 129774, 1024, 2), (21600, 46000, 1024, 1),
                                   (5000, 3001, 256, 4), (777, 5, 1, 1), (100, 100, 4096, 1)]:
        wins = plan_windows(width, height, bh, bpp)
        assert wins[0][0] == 0 and sum(n for _, n in wins) == height
        assert all(a + n == b for (a, n), (b, _) in itertools.pairwise(wins))
        assert all(r0 % min(bh, height) == 0 for r0, _ in wins)
        # decoded bytes per window: the budget or one block row, whatever the height
        biggest = max(n for _, n in wins) * width * bpp
        assert biggest <= max(STRIP_BYTES, min(bh, height) * width * bpp)


def test_window_size_does_not_grow_with_height() -> None:
    sizes = {max(n for _, n in plan_windows(21600, h, 1024, 1)) for h in (50_000, 500_000)}
    assert len(sizes) == 1


@pytest.mark.parametrize("style", ["hillshade", "colour"])
def test_dem_strips_equal_the_rendered_tiff(tmp_path: Path, style: str) -> None:
    from rovermap.pyramid.render import DEM_NODATA, _render_dem
    from rovermap.pyramid.stream import dem_strips

    yy, xx = np.mgrid[0:H, 0:W]
    z = (50 * np.sin(xx / 40.0) + 30 * np.cos(yy / 25.0)).astype(np.float32)
    z[100:180, 200:260] = DEM_NODATA
    dem = _write(tmp_path / "dem.tif", z, "GTiff", nodata=DEM_NODATA)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
        _render_dem(dem, tmp_path / "r.tif", style, -80.0, 80.0, 0.25, False)
        with rasterio.open(tmp_path / "r.tif") as ds:
            ref = np.moveaxis(ds.read(), 0, -1)
    got = np.concatenate(list(dem_strips(dem, style, -80.0, 80.0, 0.25)))
    assert np.array_equal(got, ref)



def _pds3(path: Path, a: npt.NDArray[np.generic]) -> Path:
    """An attached-label PDS3 IMG (MSB samples, one line per record), GDAL's PDS driver."""
    rec = W * a.dtype.itemsize
    res, west, north = 0.25, 8_142_406.0, -276_455.0
    lines = ["PDS_VERSION_ID = PDS3", "RECORD_TYPE = FIXED_LENGTH", f"RECORD_BYTES = {rec}",
             f"FILE_RECORDS = {H + 2}", "LABEL_RECORDS = 2", "^IMAGE = 3", "OBJECT = IMAGE",
             f"  LINES = {H}", f"  LINE_SAMPLES = {W}", "  BANDS = 1",
             "  SAMPLE_TYPE = MSB_UNSIGNED_INTEGER", f"  SAMPLE_BITS = {8 * a.dtype.itemsize}",
             "END_OBJECT = IMAGE", "OBJECT = IMAGE_MAP_PROJECTION",
             '  MAP_PROJECTION_TYPE = "EQUIRECTANGULAR"', "  A_AXIS_RADIUS = 3396.19 <KM>",
             "  B_AXIS_RADIUS = 3396.19 <KM>", "  C_AXIS_RADIUS = 3396.19 <KM>",
             "  CENTER_LATITUDE = 0.0 <DEG>", "  CENTER_LONGITUDE = 0.0 <DEG>",
             f"  LINE_PROJECTION_OFFSET = {north / res} <PIXEL>",
             f"  SAMPLE_PROJECTION_OFFSET = {-west / res} <PIXEL>",
             f"  MAP_SCALE = {res} <METERS/PIXEL>", "END_OBJECT = IMAGE_MAP_PROJECTION", "END"]
    label = ("\r\n".join(lines) + "\r\n").encode("ascii")
    assert len(label) <= 2 * rec
    path.write_bytes(label.ljust(2 * rec, b" ") + a.astype(a.dtype.newbyteorder(">")).tobytes())
    return path


@pytest.mark.parametrize(("dtype", "fmt"), [("uint8", "png"), ("uint16", "png"),
                                            ("uint8", "jpeg")])
def test_pds3_img_pyramid_equals_geotiff_pyramid(tmp_path: Path, dtype: str, fmt: str) -> None:
    a = _pixels(dtype)
    a[:40, :90] = 0  # GDAL's PDS driver reads 0 as nodata: a transparent (JPEG: black) corner
    tif = _write(tmp_path / "src.tif", a, "GTiff", tiled=True, blockxsize=256, blockysize=256,
                 nodata=0)
    img = _pds3(tmp_path / "src.IMG", a)
    opts = PyramidOptions(fmt=fmt, progress=False)  # type: ignore[arg-type]
    build_pyramid(tif, tmp_path / "out-tif", opts)
    build_pyramid(img, tmp_path / "out-img", opts)
    _assert_same_tiles(tmp_path / "out-tif", tmp_path / "out-img", "png" if fmt == "png" else "jpg")


# -- single-tile JPEG 2000 through OpenJPEG directly; the PNG framing ------------------------
def _jp2(path: Path, a: npt.NDArray[np.generic], tiled: bool, **co: object) -> Path:
    size = {"BLOCKXSIZE": 256, "BLOCKYSIZE": 256} if tiled else {"BLOCKXSIZE": W,
                                                                  "BLOCKYSIZE": H}
    return _write(path, a, "JP2OpenJPEG", QUALITY=100, REVERSIBLE="YES", **size, **co)


@pytest.mark.parametrize("dtype", ["uint8", "uint16"])
def test_openjpeg_strips_are_gdals_pixels(tmp_path: Path, dtype: str) -> None:
    from rovermap.pyramid.openjpeg import open_strips

    a = _pixels(dtype)
    untiled, tiled = _jp2(tmp_path / "u.jp2", a, False), _jp2(tmp_path / "t.jp2", a, True)
    with rasterio.open(tiled) as ds:
        assert open_strips(tiled, ds) is None  # GDAL decodes codestream tiles in parallel
    with rasterio.open(untiled) as ds:
        r = open_strips(untiled, ds)
        # rasterio's wheel ships libopenjp2 (and GDAL has it loaded): it must be found
        assert r is not None, "no libopenjp2 reachable through ctypes"
        with r:
            for r0, n, c0, nc in [(0, 256, 0, W), (256, 300, 0, W), (500, 100, 0, W),
                                  (10, 50, 123, 200), (0, H, 0, W)]:
                got = r.read([1], r0, n, ds.dtypes[0], c0, nc)
                ref = ds.read([1], window=rasterio.windows.Window(c0, r0, nc, n))
                assert got.dtype == ref.dtype and np.array_equal(got, ref), (r0, n, c0, nc)


def test_truncated_untiled_jp2_is_an_input_error(tmp_path: Path) -> None:
    from rovermap.errors import InputError

    src = _jp2(tmp_path / "cut.jp2", _pixels("uint8"), False)
    data = src.read_bytes()
    src.write_bytes(data[:len(data) * 6 // 10])
    with pytest.raises(InputError, match=r"cut\.jp2"):
        build_pyramid(src, tmp_path / "out", PyramidOptions(fmt="png", progress=False))
    assert not (tmp_path / "out").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["cut.jp2"]


@pytest.mark.parametrize("fmt", ["png", "jpeg"])
def test_untiled_jp2_with_nodata_equals_geotiff(tmp_path: Path, fmt: str) -> None:
    a = _pixels("uint8")
    a[:40, :90] = 0
    tif = _write(tmp_path / "src.tif", a, "GTiff", tiled=True, blockxsize=256, blockysize=256,
                 nodata=0)
    jp2 = _jp2(tmp_path / "src.jp2", a, False, nodata=0)
    with rasterio.open(jp2) as ds:
        assert ds.nodata == 0
    opts = PyramidOptions(fmt=fmt, progress=False)  # type: ignore[arg-type]
    build_pyramid(tif, tmp_path / "out-tif", opts)
    build_pyramid(jp2, tmp_path / "out-jp2", opts)
    _assert_same_tiles(tmp_path / "out-tif", tmp_path / "out-jp2", "png" if fmt == "png" else "jpg")


@pytest.mark.parametrize("shape", [(3, 70000, 1), (4, 30000, 3), (2, 65534, 1), (2, 65535, 1),
                                   (3, 1, 2)])
def test_stored_deflate_is_the_png_scanlines(shape: tuple[int, int, int]) -> None:
    import zlib

    from rovermap.pyramid.stream import _adler32, stored_deflate

    px = np.random.default_rng(3).integers(0, 256, shape, dtype=np.uint8)
    z = (b"\x78\x01" + stored_deflate(px[:1], False).tobytes()
         + stored_deflate(px[1:], True).tobytes()
         + _adler32(px[1:], _adler32(px[:1], 1)).to_bytes(4, "big"))
    assert zlib.decompress(z) == b"".join(b"\0" + row.tobytes() for row in px)


@pytest.mark.parametrize("dtype", ["uint8", "uint16"])
def test_pds3_raw_layout_is_read_by_libvips(tmp_path: Path, dtype: str) -> None:
    from rovermap.pyramid.stream import _pds_raw_layout

    a = _pixels(dtype)
    img = _pds3(tmp_path / "src.IMG", a)
    with rasterio.open(img) as ds:
        layout = _pds_raw_layout(img, ds)
    item = np.dtype(dtype).itemsize
    assert layout == (2 * W * item, "uchar" if item == 1 else "ushort", item == 2)
    # layouts it does not read itself (here a line prefix) are left to GDAL
    bad = tmp_path / "bad.IMG"
    data = img.read_bytes()
    bad.write_bytes(data.replace(b"  BANDS = 1\r\n", b"  BANDS = 1\r\nLINE_PREFIX_BYTES=4\r\n", 1)[
        :len(data)])
    with rasterio.open(bad) as ds:
        assert _pds_raw_layout(bad, ds) is None


def _resident_kb(path: Path) -> int:
    """Rss (kB) of this process's mappings of ``path`` (/proc/self/smaps)."""
    total, inside = 0, False
    for line in Path("/proc/self/smaps").read_text().splitlines():
        if "-" in line.split(" ", 1)[0] and len(line.split()) >= 5:
            inside = line.rstrip().endswith(str(path))
        elif inside and line.startswith("Rss:"):
            total += int(line.split()[1])
    return total


def test_mapped_trim_drops_pages_behind_and_keeps_the_data(tmp_path: Path) -> None:
    import mmap

    from rovermap.pyramid.stream import _MappedTrim

    f = tmp_path / "raw.bin"
    payload = np.random.default_rng(5).integers(0, 256, 8 * 2**20, dtype=np.uint8)
    f.write_bytes(payload.tobytes())
    with open(f, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as m:
        view = np.frombuffer(m, np.uint8)
        assert int(view.sum()) == int(payload.sum())  # every page resident
        before = _resident_kb(f.resolve())
        trim = _MappedTrim(f, 0, payload.size, margin=0, step=2**20)
        trim.update(0.75)
        after = _resident_kb(f.resolve())
        assert after < before - 4096  # ~6 of the 8 MiB dropped
        assert np.array_equal(view, payload)  # read back from the page cache
        del view


def _google_tiles(root: Path, ext: str) -> dict[str, bytes]:
    """dzsave's google ``z/y/x.ext`` as ``z/x/y.ext`` -> bytes."""
    out = {}
    for p in root.rglob(f"*.{ext}"):
        parts = p.relative_to(root).parts
        if len(parts) == 3:
            out[f"{parts[0]}/{Path(parts[2]).stem}/{parts[1]}.{ext}"] = p.read_bytes()
    return out


@pytest.mark.parametrize(("width", "height", "bands"),
                         [(1001, 700, 1), (777, 1537, 2), (999, 301, 3), (513, 1029, 4)])
def test_half_level_is_dzsaves_own_shrink(tmp_path: Path, width: int, height: int,
                                          bands: int) -> None:
    """The pyramid of :func:`half_level` of an image is dzsave's pyramid of the image below
    its full-resolution level, pixel for pixel (odd sizes; random alpha: premultiplied)."""
    import pyvips

    from rovermap.pyramid.stream import half_level

    a = np.random.default_rng(width).integers(0, 256, (height, width, bands), dtype=np.uint8)
    a[:40, :90] = 0
    im = pyvips.Image.new_from_array(a).copy(interpretation="srgb" if bands >= 3 else "b-w")
    args = {"layout": "google", "tile_size": 256, "overlap": 0, "suffix": ".png",
            "skip_blanks": -1, "background": [0] * bands, "depth": "onetile"}
    im.dzsave(str(tmp_path / "ref"), **args)
    half_level(im).dzsave(str(tmp_path / "half"), **args)
    ref = {k: v for k, v in _tiles(tmp_path / "ref").items() if "/" in k}
    half = {k: v for k, v in _tiles(tmp_path / "half").items() if "/" in k}
    top = max(int(k.split("/")[0]) for k in ref)
    below = {k: v for k, v in ref.items() if int(k.split("/")[0]) < top}
    assert half.keys() == below.keys() and below
    assert all(np.array_equal(half[k], below[k]) for k in below)


@pytest.mark.parametrize(("fmt", "nodata"), [("jpeg", None), ("png", 0), ("webp", None)])
def test_two_pipeline_build_is_plain_dzsave(tmp_path: Path, fmt: str,
                                            nodata: int | None) -> None:
    """A GeoTIFF's pyramid, cut as its full-resolution level beside the pyramid of the next
    level in two pipelines, holds the very tile bytes of one plain ``dzsave``."""
    import pyvips

    a = _pixels("uint8")
    if nodata is not None:
        a[:40, :90] = 0
    tif = _write(tmp_path / "src.tif", a, "GTiff", tiled=True, blockxsize=256, blockysize=256,
                 **({"nodata": nodata} if nodata is not None else {}))
    info = build_pyramid(tif, tmp_path / "out", PyramidOptions(fmt=fmt, progress=False))  # type: ignore[arg-type]
    assert info["max_zoom"] == 2
    im = pyvips.Image.new_from_file(str(tif))
    if nodata is not None:
        im = im.bandjoin((im == nodata).ifthenelse(0, 255).cast("uchar"))
    suffix = {"jpeg": ".jpg[Q=85]", "png": ".png", "webp": ".webp[Q=80,effort=2]"}[fmt]
    im.dzsave(str(tmp_path / "ref"), layout="google", tile_size=256, overlap=0,
              depth="onetile", suffix=suffix, background=[0] * im.bands, skip_blanks=-1,
              keep="none")
    ext = info["ext"]
    ref = _google_tiles(tmp_path / "ref", ext)
    got = {str(p.relative_to(tmp_path / "out")): p.read_bytes()
           for p in (tmp_path / "out").rglob(f"*.{ext}")}
    assert got.keys() == ref.keys()
    if fmt == "jpeg" or nodata is not None:  # opaque PNG/WebP edge tiles get an alpha band
        assert got == ref
    else:
        edge = {k for k in ref if int(k.split("/")[1]) == max(
            int(j.split("/")[1]) for j in ref if j.split("/")[0] == k.split("/")[0])
            or int(Path(k).stem) == max(int(Path(j).stem) for j in ref
                                        if j.split("/")[0] == k.split("/")[0])}
        assert {k: v for k, v in got.items() if k not in edge} == \
            {k: v for k, v in ref.items() if k not in edge}
    assert not [p for p in (tmp_path / "out").iterdir() if p.name.startswith("_")]


def test_mapped_trim_waits_for_the_slowest_pipeline(tmp_path: Path) -> None:
    from rovermap.pyramid.stream import _MappedTrim

    f = tmp_path / "raw.bin"
    f.write_bytes(bytes(4 * 2**20))
    trim = _MappedTrim(f, 0, 4 * 2**20, margin=0, step=2**20, parts=2)
    trim.reached(0, 0.9)
    assert trim.done == 0  # the second pipeline has not reported
    trim.reached(1, 0.5)
    assert trim.done == 2 * 2**20  # behind the slower one
    trim.reached(0, 0.2)  # progress never goes back
    trim.reached(1, 1.0)
    assert trim.done == int(0.9 * 4 * 2**20)


@pytest.mark.parametrize(("bands", "interleave", "compress", "direct"), [
    (1, "band", None, False), (3, "band", None, False), (1, "pixel", "zstd", False),
    (3, "pixel", "webp", False), (1, "pixel", "deflate", True), (3, "pixel", "lzw", True)])
def test_geotiffs_libvips_cannot_read_go_through_gdal(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch, bands: int, interleave: str,
        compress: str | None, direct: bool) -> None:
    """libvips' libtiff reads neither tiled separate planes (``INTERLEAVE=BAND``, as many
    products are written) nor ZSTD or WebP compression: those go through GDAL, to the same
    tiles as an uncompressed pixel-interleaved copy; what it reads stays on the direct path."""
    from rovermap.pyramid import stream

    taken: list[bool] = []
    real = stream._vips_direct

    def spy(*args: object, **kw: object) -> object:
        got = real(*args, **kw)  # type: ignore[arg-type]
        taken.append(got is not None)
        return got

    monkeypatch.setattr(stream, "_vips_direct", spy)
    grey = _pixels("uint8")
    a = np.stack([grey, grey[::-1], grey[:, ::-1]][:bands])
    profile = {"driver": "GTiff", "width": W, "height": H, "count": bands, "dtype": "uint8",
               "crs": equirectangular_crs(MARS, 0.0).to_wkt(),
               "transform": north_up(8_142_406.0, -276_455.0, 0.25),
               "tiled": True, "blockxsize": 256, "blockysize": 256}
    ref, sep = tmp_path / "plain.tif", tmp_path / "variant.tif"
    for path, co in ((ref, {"interleave": "pixel"}),
                     (sep, {"interleave": interleave, **({"compress": compress} if compress
                                                         else {}),
                            **({"WEBP_LOSSLESS": "TRUE"} if compress == "webp" else {})})):
        with rasterio.open(path, "w", **profile, **co) as ds:
            ds.write(a)
    opts = PyramidOptions(fmt="png", progress=False)
    build_pyramid(ref, tmp_path / "out-plain", opts)
    taken.clear()
    build_pyramid(sep, tmp_path / "out-variant", opts)
    assert taken == [direct]
    _assert_same_tiles(tmp_path / "out-plain", tmp_path / "out-variant")
