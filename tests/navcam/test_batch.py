"""`rovermap navcam add` and `rovermap dem export` on a small project (real Dask, real files)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import rasterio
from click.testing import CliRunner

from rovermap import corrections
from rovermap.cli import main
from rovermap.errors import InputError, NotFoundError
from rovermap.navcam.batch import (
    _Lookup,
    find_datasets,
    locate,
    parse_location,
    run_batch,
)
from rovermap.navcam.products import DEM_NODATA, location_position
from rovermap.navcam.synth import synthesize_cloud

from .conftest import pds3_product


@pytest.fixture
def clouds(tmp_path, terrain, project):
    """Small synthetic clouds at traverse rows 9, 19 (by name) and 29 (two files, sidecar)."""
    h, a = terrain
    d = tmp_path / "clouds"
    d.mkdir()
    trav = project.traverse()

    def cloud(point, seed, **kw):
        x, y = trav.xy[point]
        return synthesize_cloud(h, a, (x, y), 0.0, seed=seed, size_px=96, **kw)

    for point in (9, 19):
        pts, inten = cloud(point, point)
        np.savez(d / f"nav_s1d{point}.npz", points=pts, intensity=inten)
    pts, inten = cloud(29, 1, azimuth_range=(0, 180))
    np.savez(d / "left.npz", points=pts, intensity=inten)
    (d / "left.json").write_text(json.dumps({"site": 1, "drive": 29}))
    pts, inten = cloud(29, 2, azimuth_range=(180, 360))
    u8 = np.round(inten * 255).astype(np.uint8)
    rec = np.zeros(len(pts), [("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "u1")])
    rec["x"], rec["y"], rec["z"] = pts.T
    rec["intensity"] = u8
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(pts)}\n"
            "property float x\nproperty float y\nproperty float z\nproperty uchar intensity\n"
            "end_header\n").encode()
    (d / "sub" / "deeper").mkdir(parents=True)
    (d / "sub" / "deeper" / "right_s1d29.ply").write_bytes(head + rec.tobytes())
    return d


def add(root: Path, *args: str):
    return CliRunner().invoke(main, ["--data", str(root), "navcam", "add", "--no-progress",
                                     *args], catch_exceptions=False)


@pytest.mark.slow
def test_add_builds_registers_and_resumes(project, clouds):
    (clouds / "broken_s1d39.ply").write_text("ply\nformat ascii 1.0\nend_header\n")
    np.savez(clouds / "lost.npz", points=np.zeros((1, 3)), intensity=np.zeros(1))
    np.savez(clouds / "far_s9d1.npz", points=np.zeros((1, 3)), intensity=np.zeros(1))
    root = project.root
    r = add(root, str(clouds), "--workers", "0")
    assert r.exit_code == 1, r.output
    assert "3 location(s) built, 0 already done, 3 failed" in r.output
    err = r.stderr if hasattr(r, "stderr") else r.output
    assert "broken_s1d39.ply" in err and "no vertex element" in err
    assert "lost.npz" in err and "cannot tell its location" in err
    assert "far_s9d1.npz" in err and "site 9 drive 1 is not in the traverse" in err
    ms = {m["point"]: m for m in project.mosaics()}
    assert sorted(ms) == [9, 19, 29]
    for point, m in ms.items():
        assert m["layer_id"] == f"mosaic-{point}"
        folder = root / "tiles" / m["layer_id"] / m["info"]["build"]
        assert sorted(p.name for p in folder.parent.iterdir()) == [m["info"]["build"]]
        info = json.loads((folder / "pyramid.json").read_text())
        assert info == m["info"] and not (folder / "pending.json").exists()
        assert info["kind"] == "mosaic" and info["extent"] == [-15, -15, 15, 15]
        assert info["width"] == info["height"] == 3000 and info["resolution"] == 0.01
        assert (folder / "0" / "0" / "0.webp").is_file()
        with rasterio.open(root / m["dem_path"]) as ds:
            assert ds.dtypes == ("float32",) and ds.nodata == DEM_NODATA
            assert ds.shape == (1500, 1500) and ds.res == (0.02, 0.02)
            x0, y0 = project.traverse().xy[point]
            e, n = project.site.to_projected(x0 - 15, y0 + 15)
            assert ds.transform.c == pytest.approx(e) and ds.transform.f == pytest.approx(n)
            z = ds.read(1)
            assert (z != DEM_NODATA).sum() > 10_000
        with rasterio.open(root / "navcam" / str(point) / "overhead.tif") as ds:
            assert ds.count == 2 and ds.shape == (3000, 3000)
    prod = json.loads((root / "navcam" / "29" / "product.json").read_text())
    assert len(prod["inputs"]) == 2 and prod["site_drive"] == [1, 29]
    assert not list(root.rglob("*.tmp")) and not list((root / "tiles").glob(".*"))

    r = add(root, str(clouds), "--workers", "0")
    assert "0 location(s) built, 3 already done, 3 failed" in r.output
    os.utime(clouds / "nav_s1d19.npz", ns=(1, 1))  # changed input: rebuilt
    (clouds / "broken_s1d39.ply").unlink()
    (clouds / "lost.npz").unlink()
    (clouds / "far_s9d1.npz").unlink()
    r = add(root, str(clouds), "--workers", "0")
    assert r.exit_code == 0 and "1 location(s) built, 2 already done, 0 failed" in r.output


@pytest.mark.slow
def test_add_on_a_local_dask_cluster_and_an_existing_one(project, clouds):
    from distributed import LocalCluster

    (clouds / "cut_s1d39.ply").write_bytes((clouds / "sub" / "deeper" /
                                            "right_s1d29.ply").read_bytes()[:500])
    res = run_batch(project, [clouds / "cut_s1d39.ply", clouds / "nav_s1d9.npz"], workers=2,
                    progress=False)
    assert res.built == [9]  # the bad file failed on its worker, the batch went on
    assert len(res.failed) == 1 and "cut_s1d39.ply" in res.failed[0][1]
    assert "truncated" in res.failed[0][1]
    with LocalCluster(n_workers=1, processes=False, dashboard_address=None) as cluster:
        r = add(project.root, str(clouds / "nav_s1d19.npz"), str(clouds / "nav_s1d9.npz"),
                "--scheduler", cluster.scheduler_address)
    assert r.exit_code == 0, r.output
    assert "1 location(s) built, 1 already done, 0 failed" in r.output
    assert sorted(m["point"] for m in project.mosaics()) == [9, 19]


def test_location_rules(project, tmp_path, write_xyz):
    lk = _Lookup(project.traverse())
    f = tmp_path / "x_p12_s2d3.npz"
    f.write_bytes(b"")
    assert locate(f, lk).point == 50 + 3                      # _s2d3: site 2 drive 3
    assert locate(f, lk, point_by_name=True).point == 12       # _p12
    assert locate(f, lk, location=(1, 5)).point == 5
    assert locate(f, lk, location=7).point == 7
    (tmp_path / "x_p12_s2d3.npz.json").write_text('{"point": 42, "image": "cam.img"}')
    ds = locate(f, lk)
    assert ds.point == 42 and ds.options["image"] == str(tmp_path / "cam.img")
    with pytest.raises(NotFoundError, match="no traverse location 999"):
        locate(f, lk, location=999)
    # the PDS label's ROVER_MOTION_COUNTER, then a MER product name
    xyz = np.zeros((3, 2, 2), np.float32)
    p = write_xyz("plain_XYZ.IMG", xyz, counter=(3, 7))
    assert locate(p, lk).point == 100 + 7
    m = write_xyz("1N123456789XYZ0210P1234L0M1.IMG", xyz, counter=None)
    assert locate(m, lk).point == 50 + 10                     # site 02, drive 10
    with pytest.raises(InputError, match="SITE:DRIVE"):
        parse_location("a:b")


def test_find_datasets_skips_camera_images(tmp_path):
    for n in ("a_XYZ.IMG", "a_EFF.IMG", "b.npz", "c.PLY", "d.las", "e.laz", "f.txt", ".g.npz"):
        (tmp_path / n).write_bytes(b"")
    names = [p.name for p in find_datasets([tmp_path])]
    assert names == ["a_XYZ.IMG", "b.npz", "c.PLY", "d.las", "e.laz"]
    with pytest.raises(Exception, match="no such file"):
        find_datasets([tmp_path / "none"])


@pytest.mark.slow
def test_pds3_dataset_end_to_end(project, tmp_path, write_xyz):
    """An XYZ product + its EFF image, located by its label, through the CLI."""
    point = 107  # site 3 drive 7
    yy, xx = np.mgrid[0:64, 0:64]
    east, north = (xx - 32) * 0.1, (yy - 32) * 0.1 + 3.0
    xyz = np.stack([north + 100.0, east + 200.0, np.full(east.shape, 10.0 - 0.2)])
    d = tmp_path / "pds"
    write_xyz("N_XYZ_000.IMG", xyz, offset=(100.0, 200.0, 10.0), counter=(3, 7), folder=d)
    pds3_product(d / "N_ILF_000.IMG", (xx * 4).astype(np.uint8),
                 sample_type="MSB_UNSIGNED_INTEGER", derived=None)
    r = add(project.root, str(d), "--workers", "0")
    assert r.exit_code == 0, r.output
    assert [m["point"] for m in project.mosaics()] == [point]
    with rasterio.open(project.root / "navcam" / str(point) / "dem.tif") as ds:
        z = ds.read(1)
    valid = z[z != DEM_NODATA]
    assert valid.size > 1000 and np.allclose(valid, 0.2, atol=1e-6)


@pytest.mark.slow
def test_dem_export(project, clouds, tmp_path):
    assert add(project.root, str(clouds / "nav_s1d9.npz"), "--workers", "0").exit_code == 0
    out = tmp_path / "out" / "nine.tif"
    out.parent.mkdir()
    r = CliRunner().invoke(main, ["--data", str(project.root), "dem", "export", "1:9",
                                  "--format", "tif", "--hillshade", "-o", str(out)])
    assert r.exit_code == 0, r.output
    site = project.site
    x0, y0 = project.traverse().xy[9]
    with rasterio.open(out) as ds:
        assert ds.dtypes == ("float32",) and ds.nodata == DEM_NODATA
        assert ds.crs.to_wkt() and rasterio.crs.CRS.from_wkt(site.crs_wkt) == ds.crs
        e, n = site.to_projected(x0 - 15, y0 + 15)
        assert (ds.transform.a, ds.transform.e) == (0.02, -0.02)
        assert ds.transform.c == pytest.approx(e) and ds.transform.f == pytest.approx(n)
        z = ds.read(1, masked=True)
        assert z.count() > 10_000 and abs(float(z.mean())) < 1.0
    with rasterio.open(tmp_path / "out" / "nine-hillshade.tif") as ds:
        assert ds.dtypes == ("uint8",) and ds.nodata == 0 and ds.read(1).max() > 100
    # a correction moves the exported DEM: it follows the location's corrected position
    corrections.append(project, "move", user="test", base_version=None, point=9,
                       to=(float(x0) + 5.0, float(y0) - 2.0))
    assert location_position(project, 9) == pytest.approx((x0 + 5.0, y0 - 2.0))
    r = CliRunner().invoke(main, ["--data", str(project.root), "dem", "export", "9",
                                  "-o", str(out), "--overwrite"])
    assert r.exit_code == 0, r.output
    with rasterio.open(out) as ds:
        assert ds.transform.c == pytest.approx(e + 5.0) and ds.transform.f == pytest.approx(n - 2)
    r = CliRunner().invoke(main, ["--data", str(project.root), "dem", "export", "19"])
    assert r.exit_code == 1 and "has no Navcam DEM" in r.output
