"""Fixtures for the Navcam tests: PDS3 XYZ products written here, a small rocky terrain."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from rovermap.navcam.synth import hemisphere_rocks

ROCKS = np.array([[3.0, 0.0, 0.4], [-2.0, 4.0, 0.3], [0.0, -6.0, 0.5], [7.0, 7.0, 0.25]])


def pds3_product(path: Path, image: np.ndarray, *, sample_type: str = "PC_REAL",
                 extra: str = "", derived: str | None = "XYZ_MAP",
                 frame: str = "SITE_FRAME") -> Path:
    """Write an attached-label PDS3 image (BANDS x LINES x LINE_SAMPLES, band sequential).

    Float images are 32-bit PC_REAL (little endian) or IEEE_REAL (big endian); integer images
    are MSB/LSB_UNSIGNED_INTEGER of their dtype.  ``extra`` is inserted before the IMAGE
    object (groups such as ROVER_COORDINATE_SYSTEM).
    """
    a = image if image.ndim == 3 else image[None]
    bands, lines, samples = a.shape
    if a.dtype.kind == "f":
        order = "<" if sample_type == "PC_REAL" else ">"
        data = a.astype(order + "f4")
        st, bits = sample_type, 32
    else:
        order = "<" if sample_type.startswith("LSB") else ">"
        data = a.astype(order + a.dtype.str[1:])
        st, bits = sample_type, a.dtype.itemsize * 8
    rb = samples * data.dtype.itemsize
    der = "" if derived is None else (
        f"GROUP = DERIVED_IMAGE_PARMS\n  DERIVED_IMAGE_TYPE = {derived}\n"
        f"  MISSING_CONSTANT = (0.0, 0.0, 0.0)\n  REFERENCE_COORD_SYSTEM_NAME = {frame}\n"
        "END_GROUP = DERIVED_IMAGE_PARMS\n")
    body = (
        "PDS_VERSION_ID = PDS3\nRECORD_TYPE = FIXED_LENGTH\nRECORD_BYTES = {rb}\n"
        "FILE_RECORDS = {fr}\nLABEL_RECORDS = {lr}\n^IMAGE = {ptr}\n"
        + extra + der +
        "OBJECT = IMAGE\n  LINES = {lines}\n  LINE_SAMPLES = {samples}\n  BANDS = {bands}\n"
        "  SAMPLE_TYPE = {st}\n  SAMPLE_BITS = {bits}\n  BAND_STORAGE_TYPE = BAND_SEQUENTIAL\n"
        "END_OBJECT = IMAGE\nEND\n")
    lr = 1
    while True:
        text = body.format(rb=rb, fr=lr + bands * lines, lr=lr, ptr=lr + 1, lines=lines,
                           samples=samples, bands=bands, st=st,
                           bits=bits).replace("\n", "\r\n").encode()
        if len(text) <= lr * rb:
            break
        lr += 1
    path.write_bytes(text.ljust(lr * rb, b" ") + data.tobytes())
    return path


def rover_group(offset: tuple[float, float, float] | None,
                quat: tuple[float, float, float, float] | None = None,
                counter: tuple[int, int] | None = (12, 34)) -> str:
    s = ""
    if counter is not None:
        s += f"ROVER_MOTION_COUNTER = ({counter[0]}, {counter[1]}, 0, 0, 0)\n"
    s += "GROUP = ROVER_COORDINATE_SYSTEM\n  COORDINATE_SYSTEM_NAME = ROVER_FRAME\n"
    if offset is not None:
        s += "  ORIGIN_OFFSET_VECTOR = ({:.6f}, {:.6f}, {:.6f})\n".format(*offset)
    if quat is not None:
        s += "  ORIGIN_ROTATION_QUATERNION = ({:.9f}, {:.9f}, {:.9f}, {:.9f})\n".format(*quat)
    s += "  REFERENCE_COORD_SYSTEM_NAME = SITE_FRAME\nEND_GROUP = ROVER_COORDINATE_SYSTEM\n"
    return s


@pytest.fixture
def write_xyz(tmp_path: Path) -> Callable[..., Path]:
    """``write_xyz(name, xyz (3, L, S), frame=..., offset=..., ...)`` -> the .IMG path."""

    def make(name: str, xyz: np.ndarray, *, frame: str = "SITE_FRAME",
             offset: tuple[float, float, float] | None = (1.0, 2.0, 0.5),
             quat: tuple[float, float, float, float] | None = None,
             counter: tuple[int, int] | None = (12, 34), sample_type: str = "PC_REAL",
             derived: str | None = "XYZ_MAP", folder: Path | None = None) -> Path:
        p = (folder or tmp_path) / name
        p.parent.mkdir(parents=True, exist_ok=True)
        pds3_product(p, xyz.astype(np.float32), sample_type=sample_type,
                     extra=rover_group(offset, quat, counter), derived=derived, frame=frame)
        return p

    return make


@pytest.fixture
def terrain() -> tuple[Any, Any]:
    """A gently tilted plane with four hemispherical rocks (site metres)."""
    return hemisphere_rocks(ROCKS, slope=(0.01, -0.02))
