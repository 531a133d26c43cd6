"""Read Navcam stereo point clouds: PDS3 XYZ RDRs, NumPy ``.npz``, PLY and LAS/LAZ.

Every reader returns ``(points, intensity)``: ``points`` is ``(n, 3)`` float64
``x east, y north, z up`` in metres relative to the rover (paper section III.A: the height map is
centred on the rover frame origin); ``intensity`` is ``(n,)``, uint8 or float in [0, 1].

Frames
------
* **PDS3 XYZ RDR** (MER, MSL): a 3-band float image, one X, Y, Z per pixel of the matching
  camera image, ``(0, 0, 0)`` (or the label's ``MISSING_CONSTANT``) meaning no data.  The frame
  is named by ``DERIVED_IMAGE_PARMS.REFERENCE_COORD_SYSTEM_NAME``:

  - ``SITE_FRAME`` (the default when absent): +X north, +Y east, +Z down from the site origin.
    The rover's site-frame position ``(X0, Y0, Z0)`` is the label's
    ``ROVER_COORDINATE_SYSTEM.ORIGIN_OFFSET_VECTOR``, else the caller's ``rover_position``;
    then ``east = Y - Y0``, ``north = X - X0``, ``up = Z0 - Z``.
  - ``LOCAL_LEVEL_FRAME``: site axes centred on the rover: ``east = Y``, ``north = X``,
    ``up = -Z``.
  - ``ROVER_FRAME``: rover axes (+X forward, +Y right, +Z down), rotated into the site axes by
    ``ROVER_COORDINATE_SYSTEM.ORIGIN_ROTATION_QUATERNION`` ``(w, x, y, z)``, then as
    ``LOCAL_LEVEL_FRAME``.

  The intensity comes from the matching camera image: the ``image=`` argument, else the file
  of the same name with ``XYZ`` replaced by one of ``ILF EFF ILT RAD RAL FFL EDR`` (first
  found, any case).  Integer images are stretched linearly from 0 to their 99.9th percentile
  into [0, 1]; without an image the intensity is a uniform 0.5.
* **npz**: arrays ``points`` (n, 3) and ``intensity`` (n,), already rover-relative ENU.
* **PLY** (ascii, binary_little_endian, binary_big_endian): the ``vertex`` element's ``x y z``
  (rover-relative ENU) and ``intensity`` (also ``scalar_intensity``), else ``red green blue``
  (luma ``0.299 R + 0.587 G + 0.114 B``).
* **LAS/LAZ** (laspy; LAZ through the ``lazrs`` backend): scaled ``x y z`` (rover-relative ENU)
  and ``intensity`` (divided by 255 when every value is <= 255, else by 65535), or RGB luma
  when every intensity is 0.

Integer intensities other than uint8 are returned as float in [0, 1] (divided by the type's
maximum unless said otherwise above).  Bad files raise :class:`~rovermap.errors.InputError`
naming the file and the reason; a missing path raises
:class:`~rovermap.errors.InputNotFoundError`.
"""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from ..errors import InputError, InputNotFoundError

__all__ = [
    "CLOUD_SUFFIXES",
    "PointCloud",
    "XyzLabel",
    "matching_image",
    "read_cloud",
    "read_las",
    "read_npz",
    "read_pds_xyz",
    "read_ply",
    "xyz_label",
]

PointCloud = tuple[npt.NDArray[np.float64], npt.NDArray[Any]]
CLOUD_SUFFIXES = (".npz", ".ply", ".las", ".laz", ".img")
_IMAGE_TYPES = ("ILF", "EFF", "ILT", "RAD", "RAL", "FFL", "EDR")


def read_cloud(
    path: str | os.PathLike[str],
    *,
    image: str | os.PathLike[str] | None = None,
    rover_position: tuple[float, float, float] | None = None,
) -> PointCloud:
    """Read a point cloud of any supported format (chosen by suffix, PDS3 by content).

    ``image`` and ``rover_position`` (site frame X north, Y east, Z down) apply to PDS3 XYZ
    products only.  See the module docstring for frames and intensities.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "c.npz"
    >>> np.savez(p, points=np.zeros((2, 3)), intensity=np.array([1, 2], np.uint8))
    >>> pts, inten = read_cloud(p)
    >>> pts.shape, inten.tolist()
    ((2, 3), [1, 2])
    """
    p = Path(path)
    if not p.exists():
        raise InputNotFoundError(f"{p}: no such file")
    if not p.is_file():
        raise InputError(f"{p}: not a file")
    suffix = p.suffix.lower()
    try:
        if suffix == ".npz":
            return read_npz(p)
        if suffix == ".ply":
            return read_ply(p)
        if suffix in (".las", ".laz"):
            return read_las(p)
        with open(p, "rb") as f:
            head = f.read(64)
        if b"PDS_VERSION_ID" in head or b"LBLSIZE" in head or suffix in (".img", ".lbl"):
            return read_pds_xyz(p, image=image, rover_position=rover_position)
    except (InputError, InputNotFoundError):
        raise
    except (OSError, ValueError, KeyError, IndexError, TypeError, EOFError) as exc:
        raise InputError(f"{p}: cannot read point cloud: {exc}") from exc
    raise InputError(f"{p}: unknown point-cloud format (expected one of {CLOUD_SUFFIXES})")


def _finish(path: Path, points: npt.ArrayLike, intensity: npt.ArrayLike) -> PointCloud:
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise InputError(f"{path}: points must be (n, 3), got shape {pts.shape}")
    inten = np.asarray(intensity)
    if inten.shape != (pts.shape[0],):
        raise InputError(
            f"{path}: intensity must have one value per point ({pts.shape[0]}), "
            f"got shape {inten.shape}")
    if inten.dtype != np.uint8:
        if np.issubdtype(inten.dtype, np.integer):
            inten = inten.astype(np.float32) / np.float32(np.iinfo(inten.dtype).max)
        elif np.issubdtype(inten.dtype, np.floating) or inten.dtype == np.bool_:
            inten = inten.astype(np.float32)
        else:
            raise InputError(f"{path}: intensity has unsupported dtype {inten.dtype}")
    return pts, inten


# -- npz ----------------------------------------------------------------------------------------
def read_npz(path: str | os.PathLike[str]) -> PointCloud:
    """A ``.npz`` with arrays ``points`` (n, 3) and ``intensity`` (n,)."""
    p = Path(path)
    try:
        with np.load(p, allow_pickle=False) as z:
            if "points" not in z.files:
                raise InputError(f"{p}: npz has no 'points' array (has {z.files})")
            pts = z["points"]
            inten = z["intensity"] if "intensity" in z.files else np.full(len(pts), 0.5)
    except InputError:
        raise
    except Exception as exc:  # zipfile.BadZipFile, pickle refusals, ...
        raise InputError(f"{p}: not a readable npz file: {exc}") from exc
    return _finish(p, pts, inten)


# -- PLY ----------------------------------------------------------------------------------------
_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


def read_ply(path: str | os.PathLike[str]) -> PointCloud:
    """A PLY point cloud (ascii or binary): vertex ``x y z`` and intensity or RGB.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "c.ply"
    >>> _ = p.write_text("ply\\nformat ascii 1.0\\nelement vertex 2\\nproperty float x\\n"
    ...     "property float y\\nproperty float z\\nproperty uchar intensity\\nend_header\\n"
    ...     "1 2 3 10\\n4 5 6 20\\n")
    >>> pts, inten = read_ply(p)
    >>> pts.tolist(), inten.tolist()
    ([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]], [10, 20])
    """
    p = Path(path)
    with open(p, "rb") as f:
        if f.readline().strip() != b"ply":
            raise InputError(f"{p}: not a PLY file (no 'ply' magic line)")
        fmt = None
        elements: list[tuple[str, int, list[tuple[str, str | None, str]]]] = []
        while True:
            line = f.readline()
            if not line:
                raise InputError(f"{p}: PLY header has no end_header")
            words = line.decode("ascii", "replace").split()
            if not words or words[0] in ("comment", "obj_info"):
                continue
            if words[0] == "end_header":
                break
            if words[0] == "format" and len(words) >= 2:
                fmt = words[1]
            elif words[0] == "element" and len(words) == 3:
                elements.append((words[1], int(words[2]), []))
            elif words[0] == "property" and elements:
                if words[1] == "list" and len(words) == 5:
                    elements[-1][2].append((words[4], words[2], words[3]))
                elif len(words) == 3:
                    elements[-1][2].append((words[2], None, words[1]))
                else:
                    raise InputError(f"{p}: bad PLY property line {line!r}")
            else:
                raise InputError(f"{p}: bad PLY header line {line!r}")
        data_start = f.tell()
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise InputError(f"{p}: unsupported PLY format {fmt!r}")
    names = [e[0] for e in elements]
    if "vertex" not in names:
        raise InputError(f"{p}: PLY file has no vertex element")
    vi = names.index("vertex")
    count = elements[vi][1]
    props = elements[vi][2]
    if any(lt is not None for _, lt, _ in props):
        raise InputError(f"{p}: PLY vertex element has list properties")
    for _, _, t in props:
        if t not in _PLY_TYPES:
            raise InputError(f"{p}: unknown PLY property type {t!r}")
    pnames = [n for n, _, _ in props]
    for axis in ("x", "y", "z"):
        if axis not in pnames:
            raise InputError(f"{p}: PLY vertex element has no {axis!r} property")
    if fmt == "ascii":
        skip = sum(e[1] for e in elements[:vi])
        with open(p, "rb") as f:
            f.seek(data_start)
            for _ in range(skip):
                f.readline()
            try:
                table = np.loadtxt(f, dtype=np.float64, max_rows=count, ndmin=2)
            except ValueError as exc:
                raise InputError(f"{p}: bad PLY ascii vertex data: {exc}") from exc
        if table.shape != (count, len(props)) and count > 0:
            raise InputError(
                f"{p}: PLY vertex data has shape {table.shape}, header says "
                f"{count} x {len(props)}")
        cols = {n: table[:, i] if count else np.zeros(0) for i, n in enumerate(pnames)}
        for n, _, t in props:  # keep integer types for the intensity rules
            cols[n] = cols[n].astype(_PLY_TYPES[t])
    else:
        for e in elements[:vi]:
            if any(lt is not None for _, lt, _ in e[2]):
                raise InputError(f"{p}: PLY element {e[0]!r} with lists precedes the vertices")
        bo = "<" if fmt == "binary_little_endian" else ">"
        offset = data_start + sum(
            e[1] * sum(np.dtype(_PLY_TYPES[t]).itemsize for _, _, t in e[2])
            for e in elements[:vi])
        dt = np.dtype([(n, bo + _PLY_TYPES[t]) for n, _, t in props])
        need = offset + count * dt.itemsize
        if os.path.getsize(p) < need:
            raise InputError(f"{p}: PLY file is truncated ({os.path.getsize(p)} of {need} bytes)")
        rec = np.fromfile(p, dtype=dt, count=count, offset=offset)
        cols = {n: rec[n].astype(rec[n].dtype.newbyteorder("=")) for n in pnames}
    pts = np.column_stack([cols["x"], cols["y"], cols["z"]]).astype(np.float64)
    for key in ("intensity", "scalar_intensity", "scalar_Intensity", "Intensity"):
        if key in cols:
            return _finish(p, pts, cols[key])
    if all(c in cols for c in ("red", "green", "blue")):
        return _finish(p, pts, _luma(cols["red"], cols["green"], cols["blue"]))
    raise InputError(f"{p}: PLY vertices have no intensity nor red/green/blue properties")


def _luma(r: npt.NDArray[Any], g: npt.NDArray[Any], b: npt.NDArray[Any]) -> npt.NDArray[Any]:
    """ITU-R 601 luma in the channels' own integer type (or float)."""
    y = 0.299 * r.astype(np.float64) + 0.587 * g + 0.114 * b
    if np.issubdtype(r.dtype, np.integer):
        return np.clip(np.rint(y), 0, np.iinfo(r.dtype).max).astype(r.dtype)
    return y


# -- LAS / LAZ ----------------------------------------------------------------------------------
def read_las(path: str | os.PathLike[str]) -> PointCloud:
    """A LAS or LAZ point cloud (laspy; LAZ needs the ``lazrs`` or ``laszip`` backend)."""
    import laspy
    import laspy.errors

    p = Path(path)
    try:
        las = laspy.read(p)
    except laspy.errors.LaspyException as exc:
        raise InputError(f"{p}: cannot read LAS/LAZ: {exc}") from exc
    pts = np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)])
    inten = np.asarray(las.intensity)
    dims = set(las.point_format.dimension_names)
    if not inten.any() and {"red", "green", "blue"} <= dims:
        inten = _luma(np.asarray(las.red), np.asarray(las.green), np.asarray(las.blue))
    if inten.size and int(inten.max()) <= 255:
        inten = inten.astype(np.uint8)
    return _finish(p, pts, inten)


# -- PDS3 XYZ RDR -------------------------------------------------------------------------------
class XyzLabel(dict[str, Any]):
    """The keywords of a PDS3 XYZ label that rovermap uses (a plain dict)."""


def _pdr_read(p: Path) -> Any:
    import pdr

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            data = pdr.read(str(p))
        except Exception as exc:  # pdr raises many kinds on bad labels
            raise InputError(f"{p}: not a readable PDS3 product: {exc}") from exc
    return data, [str(w.message) for w in caught]


def _load_image(p: Path, data: Any, notes: list[str]) -> npt.NDArray[Any]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            img = data["IMAGE"] if "IMAGE" in data.keys() else None  # noqa: SIM118
        except Exception as exc:
            raise InputError(f"{p}: cannot load the IMAGE object: {exc}") from exc
    if img is None:
        why = "; ".join([*notes, *(str(w.message) for w in caught)]) or "no IMAGE object"
        raise InputError(f"{p}: PDS3 product has no readable IMAGE: {why}")
    return np.asarray(img)


def _group(meta: Any, name: str) -> dict[str, Any]:
    try:
        g = meta.get(name)
    except Exception:
        g = None
    return dict(g) if g is not None and hasattr(g, "keys") else {}


def xyz_label(path: str | os.PathLike[str]) -> XyzLabel:
    """The label keywords of a PDS3 XYZ product: site, drive, frame, rover position.

    Keys: ``derived_image_type``, ``frame`` (``SITE_FRAME``...), ``site``, ``drive`` (from
    ``ROVER_MOTION_COUNTER``; None when absent), ``rover_position`` (site frame X, Y, Z or
    None), ``rover_quaternion`` (w, x, y, z or None), ``missing`` (the missing constant).
    """
    p = Path(path)
    data, _ = _pdr_read(p)
    return _label_of(data.metadata)


def _label_of(meta: Any) -> XyzLabel:
    der = _group(meta, "DERIVED_IMAGE_PARMS")
    rcs = _group(meta, "ROVER_COORDINATE_SYSTEM")
    img = _group(meta, "IMAGE")
    rmc = meta.get("ROVER_MOTION_COUNTER")
    site = drive = None
    if isinstance(rmc, list | tuple) and len(rmc) >= 2:
        site, drive = int(rmc[0]), int(rmc[1])
    kind = der.get("DERIVED_IMAGE_TYPE", img.get("DERIVED_IMAGE_TYPE"))
    frame = der.get("REFERENCE_COORD_SYSTEM_NAME") or "SITE_FRAME"
    off = rcs.get("ORIGIN_OFFSET_VECTOR")
    q = rcs.get("ORIGIN_ROTATION_QUATERNION")
    miss = der.get("MISSING_CONSTANT", img.get("MISSING_CONSTANT", (0.0, 0.0, 0.0)))
    return XyzLabel(
        derived_image_type=None if kind is None else str(kind),
        frame=str(frame).upper(),
        site=site, drive=drive,
        rover_position=None if off is None else tuple(float(v) for v in off),
        rover_quaternion=None if q is None else tuple(float(v) for v in q),
        missing=tuple(float(v) for v in miss) if isinstance(miss, list | tuple)
        else (float(miss),) * 3,
    )


def _quat_matrix(q: tuple[float, ...]) -> npt.NDArray[np.float64]:
    w, x, y, z = q
    s = w * w + x * x + y * y + z * z
    if not np.isfinite(s) or s == 0:
        raise InputError(f"bad rotation quaternion {q}")
    w, x, y, z = (v / np.sqrt(s) for v in (w, x, y, z))
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def matching_image(xyz_path: str | os.PathLike[str]) -> Path | None:
    """The camera image that goes with an XYZ product (``XYZ`` -> ``ILF``, ``EFF``, ...)."""
    p = Path(xyz_path)
    m = list(re.finditer("xyz", p.name, flags=re.IGNORECASE))
    if not m:
        return None
    a, b = m[-1].span()
    try:
        siblings = {q.name.lower(): q for q in p.parent.iterdir()}
    except OSError:
        return None
    for t in _IMAGE_TYPES:
        cand = (p.name[:a] + t + p.name[b:]).lower()
        if cand in siblings and siblings[cand] != p:
            return siblings[cand]
    return None


def read_pds_xyz(
    path: str | os.PathLike[str],
    *,
    image: str | os.PathLike[str] | None = None,
    rover_position: tuple[float, float, float] | None = None,
) -> PointCloud:
    """A PDS3 XYZ RDR (3-band float X, Y, Z image) and its camera image, as rover-relative ENU.

    See the module docstring for the frames.  ``rover_position`` overrides the label's
    ``ORIGIN_OFFSET_VECTOR`` (site frame X north, Y east, Z down, metres).
    """
    p = Path(path)
    data, notes = _pdr_read(p)
    lab = _label_of(data.metadata)
    if lab["derived_image_type"] not in (None, "XYZ_MAP", "XYZ"):
        raise InputError(
            f"{p}: DERIVED_IMAGE_TYPE is {lab['derived_image_type']!r}, not an XYZ_MAP")
    xyz = _load_image(p, data, notes)
    if xyz.ndim != 3 or xyz.shape[0] != 3:
        raise InputError(f"{p}: XYZ product must have 3 bands, got image shape {xyz.shape}")
    xyz = xyz.astype(np.float64)
    miss = np.array(lab["missing"], dtype=np.float64)[:, None, None]
    ok = np.isfinite(xyz).all(axis=0) & ~(xyz == miss).all(axis=0)
    x, y, z = (xyz[i][ok] for i in range(3))
    frame = lab["frame"]
    if frame == "SITE_FRAME":
        pos = rover_position if rover_position is not None else lab["rover_position"]
        if pos is None:
            raise InputError(
                f"{p}: XYZ in SITE_FRAME but the label has no ROVER_COORDINATE_SYSTEM "
                "ORIGIN_OFFSET_VECTOR; pass the rover's site-frame position")
        x0, y0, z0 = (float(v) for v in pos)
        enu = np.column_stack([y - y0, x - x0, z0 - z])
    elif frame in ("LOCAL_LEVEL_FRAME", "LOCAL_LEVEL"):
        enu = np.column_stack([y, x, -z])
    elif frame == "ROVER_FRAME":
        q = lab["rover_quaternion"]
        if q is None:
            raise InputError(f"{p}: XYZ in ROVER_FRAME but the label has no "
                             "ORIGIN_ROTATION_QUATERNION")
        site_axes = _quat_matrix(q) @ np.vstack([x, y, z])
        enu = np.column_stack([site_axes[1], site_axes[0], -site_axes[2]])
    else:
        raise InputError(f"{p}: unsupported XYZ reference frame {frame!r}")
    img_path = Path(image) if image is not None else matching_image(p)
    if img_path is None:
        inten: npt.NDArray[Any] = np.full(enu.shape[0], 0.5, dtype=np.float32)
    else:
        inten = _camera_intensity(img_path, xyz.shape[1:])[ok]
    return _finish(p, enu, inten)


def _camera_intensity(path: Path, shape: tuple[int, ...]) -> npt.NDArray[Any]:
    if not path.exists():
        raise InputNotFoundError(f"{path}: camera image not found")
    data, notes = _pdr_read(path)
    img = _load_image(path, data, notes)
    if img.ndim == 3:
        img = img[0] if img.shape[0] in (1, 3) else img[..., 0]
    if img.shape != tuple(shape):
        raise InputError(f"{path}: camera image is {img.shape}, the XYZ product is {shape}")
    if img.dtype == np.uint8:
        return img
    f = img.astype(np.float32)
    good = np.isfinite(f)
    hi = float(np.percentile(f[good], 99.9)) if good.any() else 0.0
    if hi <= 0:
        return np.zeros(f.shape, dtype=np.float32)
    scaled: npt.NDArray[np.float32] = f / np.float32(hi)
    return np.clip(np.nan_to_num(scaled), 0, 1).astype(np.float32)
