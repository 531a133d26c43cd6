"""Which traverse points are *locations*: the correctable points (a diamond on the map,
selectable, draggable; paper section II: "a diamond at each location with 3+ stereo pairs").

The rule (issue 10 item 1):

* When nothing says where Navcam stereo pairs were taken, every **drive end** is a location:
  the last row of each run of equal ``(site, drive)`` (one row per drive in the MER Analyst's
  Notebook; each M2020 waypoint; each vertex of a bare line, whose site/drive are unknown).
* Stereo-pairs information refines it with the paper's rule, ``pairs >= 3``
  (:data:`MIN_PAIRS`): a pairs column with any non-zero count, Navcam products added with
  ``navcam add`` (their points are locations whatever the pairs column says), or pair counts
  from a PDS image index table (:func:`rovermap.traverse.pds.pairs_from_index`, stored in the
  pairs column).

Examples
--------
>>> import numpy as np
>>> from rovermap.models import Traverse
>>> t = Traverse.from_xy(np.zeros((5, 2)), site=[1, 1, 1, 2, 2], drive=[0, 4, 4, 0, 2])
>>> drive_ends(t).tolist()
[0, 2, 3, 4]
>>> locations(t).tolist()                      # no pairs information: every drive end
[0, 2, 3, 4]
>>> t2 = Traverse.from_xy(np.zeros((5, 2)), pairs=[0, 4, 1, 0, 3])
>>> locations(t2).tolist(), locations(t2, products=[0]).tolist()
([1, 4], [0, 1, 4])
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np

from ..models import Traverse

MIN_PAIRS = 3
"""A point with at least this many Navcam stereo pairs is a location (paper section II)."""


def drive_ends(trav: Traverse) -> np.ndarray:
    """Indices of the last row of each run of equal ``(site, drive)``; every row where the
    site or drive is unknown (-1)."""
    n = len(trav)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    unknown = (trav.site < 0) | (trav.drive < 0)
    same_next = np.zeros(n, dtype=bool)
    same_next[:-1] = (trav.site[1:] == trav.site[:-1]) & (trav.drive[1:] == trav.drive[:-1])
    return np.flatnonzero(unknown | ~same_next).astype(np.int64)


def has_pairs_info(trav: Traverse, products: Iterable[int] = ()) -> bool:
    """True when stereo-pairs information exists: a non-zero pairs count or a product."""
    return bool(len(trav)) and (bool((trav.pairs > 0).any()) or any(True for _ in products))


def locations(trav: Traverse, products: Iterable[int] = ()) -> np.ndarray:
    """Sorted indices of the correctable locations of ``trav`` (see the module docstring).

    ``products`` are the points with Navcam products (``navcam add``).
    """
    prods = np.array(sorted({int(p) for p in products if 0 <= int(p) < len(trav)}),
                     dtype=np.int64)
    if not has_pairs_info(trav, prods):
        return drive_ends(trav)
    by_pairs = np.flatnonzero(trav.pairs >= MIN_PAIRS)
    return np.union1d(by_pairs, prods).astype(np.int64)


__all__ = ["MIN_PAIRS", "drive_ends", "has_pairs_info", "locations"]
