"""Small frozen models for what crosses module borders."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .types import FloatArray


@dataclass(frozen=True)
class Traverse:
    """A rover path: one row per reported position, in site-frame metres (x east, y north, z up).

    ``sol``, ``site`` and ``drive`` are -1 where unknown; ``z`` and ``heading`` (degrees
    clockwise from north) NaN where unknown; ``pairs`` is the number of Navcam stereo pairs
    taken at that position (0 where unknown).  ``corrected_xy`` holds positions a source
    already carries as corrected (e.g. the MER Analyst's Notebook CORRECTED_X/Y), NaN elsewhere;
    it is reference data, not anchors.  ``props`` is one dict of extra attributes per row.
    """

    xy: FloatArray
    sol: np.ndarray
    site: np.ndarray
    drive: np.ndarray
    z: FloatArray
    heading: FloatArray
    pairs: np.ndarray
    corrected_xy: FloatArray | None = None
    props: list[dict[str, Any]] | None = field(default=None, compare=False)

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    @classmethod
    def from_xy(cls, xy: Any, **columns: Any) -> Traverse:
        """A traverse from an (n, 2) array; missing columns get their 'unknown' value."""
        a = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        n = a.shape[0]

        def col(name: str, fill: Any, dtype: Any) -> np.ndarray:
            v = columns.get(name)
            return np.full(n, fill, dtype=dtype) if v is None else np.asarray(v, dtype=dtype)

        return cls(
            xy=a,
            sol=col("sol", -1, np.int64),
            site=col("site", -1, np.int64),
            drive=col("drive", -1, np.int64),
            z=col("z", np.nan, np.float64),
            heading=col("heading", np.nan, np.float64),
            pairs=col("pairs", 0, np.int64),
            corrected_xy=None if columns.get("corrected_xy") is None
            else np.asarray(columns["corrected_xy"], dtype=np.float64).reshape(-1, 2),
            props=columns.get("props"),
        )


@dataclass(frozen=True)
class Place:
    """A named target or feature, drawn on the map as a labelled icon."""

    name: str
    x: float
    y: float
    kind: str = "feature"
    props: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Correction:
    """One correction event of the append-only log (see :mod:`rovermap.corrections`)."""

    id: int
    ts: str
    user: str
    kind: str  # "move" | "reset" | "undo" | "redo" | "restore"
    point: int | None
    from_xy: tuple[float, float] | None
    to_xy: tuple[float, float] | None
    target: int | None
    heading_deg: float | None = None  # the rover heading set with a move (degrees), if any
    auto: bool = False  # made by the localizer, not by a person
