"""Navcam stereo pairs from a PDS image index table (issue 10 item 1), read with ``pdr``.

A mission's EDR/RDR index (``INDEX.LBL`` + ``INDEX.TAB``, PDS3) lists every image with its
instrument and rover motion counter.  Columns are matched by aliases
(:func:`rovermap.tables.find_column`): the instrument (``INSTRUMENT_ID``, ``INSTRUMENT_NAME``),
the site and drive (``SITE``/``DRIVE``, ``ROVER_MOTION_COUNTER_SITE``/``..._DRIVE``, or the
first two numbers of ``ROVER_MOTION_COUNTER``, e.g. ``(12,34,...)``).  A Navcam image is one
whose instrument names Navcam (``NAVCAM_LEFT``, ``NAV_RIGHT_B``, ...); its eye is the
instrument's ``LEFT``/``RIGHT``.  The stereo pairs at a (site, drive) are counted as
``min(left images, right images)`` there: every Navcam stereo acquisition takes one image per
eye, so this counts pairs without relying on sequence ids, and a left image without its right
(a mono frame) adds none.  The counts go to ``Traverse.pairs`` and the paper's >= 3 pairs rule
(:mod:`.locations`) then picks the locations.

Examples
--------
>>> navcam_eye("NAVCAM_LEFT"), navcam_eye("NAV_RIGHT_B"), navcam_eye("PANCAM_LEFT")
('left', 'right', None)
>>> motion_counter("(12,34,0,5,0,0,0,0,0,0)")
(12, 34)
"""

from __future__ import annotations

import os
import re
import warnings
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import InputError, InputNotFoundError
from ..models import Traverse
from ..tables import find_column

INDEX_ALIASES: dict[str, tuple[str, ...]] = {
    "instrument": ("instrumentid", "instrumentname", "instrument"),
    "site": ("site", "roverMotionCounterSite".lower(), "rmcsite", "siteid"),
    "drive": ("drive", "roverMotionCounterDrive".lower(), "rmcdrive", "driveid"),
    "rmc": ("rovermotioncounter", "rmc"),
}


def navcam_eye(instrument: str) -> str | None:
    """``left``/``right`` for a Navcam instrument id, None for any other instrument."""
    s = str(instrument).strip().upper()
    if not re.match(r"^NAV(CAM)?[_ ]", s) and "NAVCAM" not in s:
        return None
    if "LEFT" in s:
        return "left"
    if "RIGHT" in s:
        return "right"
    return None


def motion_counter(v: Any) -> tuple[int, int] | None:
    """(site, drive): the first two integers of a rover motion counter."""
    nums = re.findall(r"-?\d+", str(v))
    return (int(nums[0]), int(nums[1])) if len(nums) >= 2 else None


def read_index(path: str | os.PathLike[str]) -> Any:
    """The first table of a PDS label (a :class:`pandas.DataFrame`) through ``pdr``."""
    p = Path(path)
    if not p.exists():
        raise InputNotFoundError(f"{p}: no such file")
    try:
        import pdr

        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            data = pdr.read(str(p))
            names = list(data.keys())
            for key in names:
                if key == "LABEL" or "TABLE" not in key.upper():
                    continue
                table = data[key]
                if hasattr(table, "columns"):
                    return table
    except InputError:
        raise
    except Exception as exc:  # pdr raises many kinds for unreadable labels
        raise InputError(f"{p}: cannot read as a PDS index table: {exc}") from None
    raise InputError(f"{p}: the label describes no TABLE object")


def pairs_from_index(path: str | os.PathLike[str]) -> dict[tuple[int, int], int]:
    """Navcam stereo pairs per (site, drive) in a PDS image index (see the module docstring)."""
    table = read_index(path)
    cols = [str(c) for c in table.columns]
    inst = find_column(cols, "instrument", INDEX_ALIASES)
    if inst is None:
        raise InputError(f"{path}: no instrument column (INSTRUMENT_ID); found {cols}")
    cs, cd = find_column(cols, "site", INDEX_ALIASES), find_column(cols, "drive", INDEX_ALIASES)
    rmc = find_column(cols, "rmc", INDEX_ALIASES)
    if (cs is None or cd is None) and rmc is None:
        raise InputError(f"{path}: no site/drive columns (SITE and DRIVE, or "
                         f"ROVER_MOTION_COUNTER); found {cols}")
    left: Counter[tuple[int, int]] = Counter()
    right: Counter[tuple[int, int]] = Counter()
    for i, row in enumerate(table.itertuples(index=False)):
        rec = dict(zip(cols, row, strict=True))
        eye = navcam_eye(rec[inst])
        if eye is None:
            continue
        if cs is not None and cd is not None:
            try:
                key: tuple[int, int] | None = (int(rec[cs]), int(rec[cd]))
            except (TypeError, ValueError):
                raise InputError(f"{path}: row {i + 1}: site/drive {rec[cs]!r}/{rec[cd]!r} "
                                 "are not integers") from None
        else:
            assert rmc is not None
            key = motion_counter(rec[rmc])
        if key is None:
            raise InputError(f"{path}: row {i + 1}: cannot read the rover motion counter "
                             f"{rec.get(rmc or '')!r}")
        (left if eye == "left" else right)[key] += 1
    return {k: min(left[k], right[k]) for k in set(left) | set(right) if min(left[k], right[k])}


def apply_pairs(trav: Traverse, pairs: dict[tuple[int, int], int]) -> tuple[Traverse, int]:
    """``trav`` with each row's pairs set from ``pairs`` (the last row of each (site, drive)
    run, the drive end, gets the count; other rows 0); and how many rows got pairs."""
    out = np.zeros(len(trav), dtype=np.int64)
    n = len(trav)
    for i in range(n):
        last = i == n - 1 or (trav.site[i + 1], trav.drive[i + 1]) != (trav.site[i],
                                                                        trav.drive[i])
        if last:
            out[i] = pairs.get((int(trav.site[i]), int(trav.drive[i])), 0)
    t = Traverse(**{**trav.__dict__, "pairs": out})
    return t, int((out > 0).sum())


__all__ = ["apply_pairs", "motion_counter", "navcam_eye", "pairs_from_index", "read_index"]
