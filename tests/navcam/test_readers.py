"""Point-cloud readers: PDS3 XYZ RDRs (written here), npz, PLY, LAS/LAZ."""

from __future__ import annotations

import warnings
from pathlib import Path

import laspy
import numpy as np
import pytest
import rasterio

from rovermap.errors import InputError, InputNotFoundError
from rovermap.navcam.readers import matching_image, read_cloud, xyz_label

from .conftest import pds3_product


def xyz_grid(lines: int = 4, samples: int = 5) -> np.ndarray:
    """Site-frame X (north), Y (east), Z (down) per pixel; pixel (0, 0) has no data."""
    xyz = np.zeros((3, lines, samples), np.float32)
    xyz[0] = 1.0 + np.arange(lines)[:, None] * 0.5      # X north
    xyz[1] = 2.0 + np.arange(samples)[None, :] * 0.25   # Y east
    xyz[2] = 0.5 - 0.1                                  # Z down: 0.1 m above the rover origin
    xyz[:, 0, 0] = 0.0
    return xyz


# -- PDS3 -------------------------------------------------------------------------------------
def test_pds3_xyz_site_frame_to_enu(write_xyz, tmp_path):
    p = write_xyz("2N129472095XYZ0300P1983L0M1.IMG", xyz_grid())
    img = (np.arange(20, dtype=np.uint16).reshape(4, 5) * 100)
    pds3_product(tmp_path / "2N129472095EFF0300P1983L0M1.IMG", img,
                 sample_type="LSB_UNSIGNED_INTEGER", derived=None)
    assert matching_image(p) == tmp_path / "2N129472095EFF0300P1983L0M1.IMG"
    pts, inten = read_cloud(p)
    assert pts.shape == (19, 3)  # (0, 0, 0) is no data
    # rover at site (X=1, Y=2, Z=0.5): east = Y - 2, north = X - 1, up = 0.5 - Z
    xyz = xyz_grid().reshape(3, -1)[:, 1:].astype(np.float64)
    np.testing.assert_allclose(pts[:, 0], xyz[1] - 2.0, atol=1e-6)
    np.testing.assert_allclose(pts[:, 1], xyz[0] - 1.0, atol=1e-6)
    np.testing.assert_allclose(pts[:, 2], 0.1, atol=1e-6)
    assert inten.dtype == np.float32 and inten.min() >= 0 and inten.max() <= 1
    assert np.all(np.diff(inten) > 0)  # the image's ramp, pixel for pixel
    lab = xyz_label(p)
    assert (lab["site"], lab["drive"]) == (12, 34)
    assert lab["rover_position"] == (1.0, 2.0, 0.5)


def test_pds3_fixture_is_read_by_gdal_too(write_xyz):
    p = write_xyz("a_XYZ.IMG", xyz_grid(), sample_type="IEEE_REAL")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
        with rasterio.open(p) as ds:
            assert ds.driver == "PDS" and ds.count == 3 and ds.dtypes[0] == "float32"
            np.testing.assert_array_equal(ds.read(), xyz_grid())
    pts, _ = read_cloud(p)  # big-endian IEEE_REAL through pdr as well
    assert pts.shape == (19, 3)


def test_pds3_explicit_image_and_rover_position(write_xyz, tmp_path):
    p = write_xyz("cloud_XYZ.IMG", xyz_grid(), offset=None)
    with pytest.raises(InputError, match="ORIGIN_OFFSET_VECTOR"):
        read_cloud(p)
    img = tmp_path / "other.img"
    pds3_product(img, np.full((4, 5), 200, np.uint8), sample_type="MSB_UNSIGNED_INTEGER",
                 derived=None)
    pts, inten = read_cloud(p, image=img, rover_position=(0.0, 0.0, 0.0))
    np.testing.assert_allclose(pts[:, 2], -0.4, atol=1e-6)
    assert inten.dtype == np.uint8 and set(inten.tolist()) == {200}
    with pytest.raises(InputNotFoundError, match="camera image"):
        read_cloud(p, image=tmp_path / "x" / "missing.img", rover_position=(0, 0, 0))


def test_pds3_local_level_and_rover_frame(write_xyz):
    xyz = np.zeros((3, 1, 2), np.float32)
    xyz[:, 0, 0] = (1.0, 0.0, 0.0)   # 1 m ahead of the rover
    xyz[:, 0, 1] = (0.0, 1.0, -1.0)  # 1 m to its right, 1 m up
    pts, _ = read_cloud(write_xyz("ll_XYZ.IMG", xyz, frame="LOCAL_LEVEL_FRAME"))
    np.testing.assert_allclose(pts, [[0, 1, 0], [1, 0, 1]], atol=1e-6)
    # rover heading east: a 90-degree yaw about +Z (down), quaternion (w, x, y, z)
    q = (np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4))
    pts, _ = read_cloud(write_xyz("rf_XYZ.IMG", xyz, frame="ROVER_FRAME", quat=q))
    # forward (rover +X) is east; right (rover +Y) is south
    np.testing.assert_allclose(pts, [[1, 0, 0], [0, -1, 1]], atol=1e-6)


@pytest.mark.parametrize(("kw", "msg"), [
    ({"derived": "RANGE_MAP"}, "not an XYZ_MAP"),
    ({"frame": "MARS_FRAME"}, "unsupported XYZ reference frame"),
])
def test_pds3_wrong_kind(write_xyz, kw, msg):
    p = write_xyz("bad_XYZ.IMG", xyz_grid(), **kw)
    with pytest.raises(InputError, match=msg) as e:
        read_cloud(p)
    assert str(p) in str(e.value)


def test_pds3_one_band_is_not_xyz(tmp_path):
    p = pds3_product(tmp_path / "one_XYZ.IMG", np.ones((4, 5), np.float32))
    with pytest.raises(InputError, match="3 bands"):
        read_cloud(p)


def test_pds3_garbage_and_truncated(tmp_path, write_xyz):
    g = tmp_path / "junk_XYZ.IMG"
    g.write_bytes(b"PDS_VERSION_ID = PDS3\r\nthis is = = not a label\r\n")
    with pytest.raises(InputError, match=str(g.name)):
        read_cloud(g)
    p = write_xyz("trunc_XYZ.IMG", xyz_grid())
    p.write_bytes(p.read_bytes()[:-30])
    with pytest.raises(InputError, match=p.name):
        read_cloud(p)


def test_image_size_must_match(write_xyz, tmp_path):
    p = write_xyz("m_XYZ.IMG", xyz_grid())
    pds3_product(tmp_path / "m_EFF.IMG", np.ones((3, 3), np.uint8),
                 sample_type="MSB_UNSIGNED_INTEGER", derived=None)
    with pytest.raises(InputError, match="camera image is"):
        read_cloud(p)


# -- npz ----------------------------------------------------------------------------------------
def test_npz(tmp_path):
    p = tmp_path / "c.npz"
    np.savez(p, points=np.arange(6.0).reshape(2, 3), intensity=np.array([0.25, 0.5]))
    pts, inten = read_cloud(p)
    assert pts.tolist() == [[0, 1, 2], [3, 4, 5]] and inten.tolist() == [0.25, 0.5]
    np.savez(p, points=np.zeros((2, 3)), intensity=np.array([1, 2, 3]))
    with pytest.raises(InputError, match="one value per point"):
        read_cloud(p)
    np.savez(p, pts=np.zeros((2, 3)))
    with pytest.raises(InputError, match="no 'points'"):
        read_cloud(p)
    p.write_bytes(b"not a zip")
    with pytest.raises(InputError, match=r"c\.npz"):
        read_cloud(p)
    with pytest.raises(InputNotFoundError):
        read_cloud(tmp_path / "nope.npz")


# -- PLY ----------------------------------------------------------------------------------------
PTS = np.array([[1.0, 2.0, 3.0], [-4.5, 5.25, -6.0], [0.0, 0.0, 0.125]])


def _ply_header(fmt: str, props: list[tuple[str, str]], n: int = 3, pre: str = "") -> bytes:
    lines = ["ply", f"format {fmt} 1.0", "comment made by a test", pre + f"element vertex {n}"]
    lines += [f"property {t} {name}" for t, name in props]
    return ("\n".join(lines) + "\nend_header\n").encode()


def test_ply_ascii_intensity(tmp_path):
    p = tmp_path / "a.ply"
    rows = "".join(f"{x} {y} {z} {i}\n" for (x, y, z), i in zip(PTS, [10, 20, 30], strict=True))
    p.write_bytes(_ply_header("ascii", [("float", "x"), ("float", "y"), ("float", "z"),
                                        ("uchar", "intensity")]) + rows.encode())
    pts, inten = read_cloud(p)
    np.testing.assert_array_equal(pts, PTS)
    assert inten.dtype == np.uint8 and inten.tolist() == [10, 20, 30]


@pytest.mark.parametrize("order", ["<", ">"])
def test_ply_binary_rgb(tmp_path, order):
    fmt = "binary_little_endian" if order == "<" else "binary_big_endian"
    dt = np.dtype([("x", order + "f8"), ("y", order + "f8"), ("z", order + "f8"),
                   ("red", "u1"), ("green", "u1"), ("blue", "u1"), ("extra", order + "i4")])
    rec = np.zeros(3, dt)
    rec["x"], rec["y"], rec["z"] = PTS.T
    rec["red"], rec["green"], rec["blue"] = [255, 0, 100], [255, 0, 100], [255, 0, 100]
    p = tmp_path / "b.ply"
    p.write_bytes(_ply_header(fmt, [("double", "x"), ("double", "y"), ("double", "z"),
                                    ("uchar", "red"), ("uchar", "green"), ("uchar", "blue"),
                                    ("int", "extra")]) + rec.tobytes())
    pts, inten = read_cloud(p)
    np.testing.assert_array_equal(pts, PTS)
    assert inten.tolist() == [255, 0, 100]
    p.write_bytes(p.read_bytes()[:-5])
    with pytest.raises(InputError, match="truncated"):
        read_cloud(p)


def test_ply_float_intensity_and_a_leading_element(tmp_path):
    dt = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("intensity", "<f4")])
    rec = np.zeros(3, dt)
    rec["x"], rec["y"], rec["z"] = PTS.T
    rec["intensity"] = [0.1, 0.2, 0.3]
    cam = np.zeros(1, [("k", "<f8")]).tobytes()
    head = _ply_header("binary_little_endian", [("float", "x"), ("float", "y"),
                                                 ("float", "z"), ("float", "intensity")],
                       pre="element camera 1\nproperty double k\n")
    p = tmp_path / "c.ply"
    p.write_bytes(head + cam + rec.tobytes())
    pts, inten = read_cloud(p)
    np.testing.assert_allclose(pts, PTS)
    np.testing.assert_allclose(inten, [0.1, 0.2, 0.3], rtol=1e-6)


@pytest.mark.parametrize(("content", "msg"), [
    (b"hello\n", "not a PLY"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n",
     "no 'y' property"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
     b"property float z\nend_header\n1 2 3\n", "no intensity"),
    (b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\n"
     b"property float z\nproperty float intensity\nend_header\n1 2 3 4\n", "vertex data"),
    (b"ply\nformat binary_mixed 1.0\nend_header\n", "unsupported PLY format"),
    (b"ply\nformat ascii 1.0\nelement vertex 1\n", "no end_header"),
])
def test_bad_ply(tmp_path, content, msg):
    p = tmp_path / "bad.ply"
    p.write_bytes(content)
    with pytest.raises(InputError, match=msg) as e:
        read_cloud(p)
    assert "bad.ply" in str(e.value)


# -- LAS / LAZ ------------------------------------------------------------------------------------
def _las(path: Path, intensity: np.ndarray, rgb: np.ndarray | None = None) -> None:
    header = laspy.LasHeader(point_format=3 if rgb is not None else 1, version="1.2")
    header.scales = np.array([0.001, 0.001, 0.001])
    header.offsets = np.zeros(3)
    las = laspy.LasData(header)
    las.x, las.y, las.z = PTS.T
    las.intensity = intensity
    if rgb is not None:
        las.red, las.green, las.blue = rgb, rgb, rgb
    las.write(path)


def test_las(tmp_path):
    p = tmp_path / "c.las"
    _las(p, np.array([1000, 2000, 65535], np.uint16))
    pts, inten = read_cloud(p)
    np.testing.assert_allclose(pts, PTS, atol=1e-9)
    np.testing.assert_allclose(inten, np.array([1000, 2000, 65535]) / 65535, rtol=1e-6)
    _las(p, np.array([1, 2, 3], np.uint16))  # 8-bit values in a 16-bit field
    assert read_cloud(p)[1].tolist() == [1, 2, 3]
    _las(p, np.zeros(3, np.uint16), rgb=np.array([0, 32768, 65535], np.uint16))
    np.testing.assert_allclose(read_cloud(p)[1], [0, 0.5, 1.0], atol=1e-4)
    p.write_bytes(b"LASF" + b"\0" * 50)
    with pytest.raises(InputError, match=r"c\.las"):
        read_cloud(p)


def test_laz(tmp_path):
    pytest.importorskip("lazrs", reason="LAZ needs the lazrs backend (pip install lazrs)")
    p = tmp_path / "c.laz"
    _las(p, np.array([10, 20, 30], np.uint16))
    assert p.read_bytes()[:4] == b"LASF"
    pts, inten = read_cloud(p)
    np.testing.assert_allclose(pts, PTS, atol=1e-9)
    assert inten.tolist() == [10, 20, 30]


def test_unknown_format(tmp_path):
    p = tmp_path / "c.xyz"
    p.write_text("1 2 3\n")
    with pytest.raises(InputError, match="unknown point-cloud format"):
        read_cloud(p)
    with pytest.raises(InputError, match="not a file"):
        read_cloud(tmp_path)
