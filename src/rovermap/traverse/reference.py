"""The imported reference path (issue 10 item 2): positions a source already carries as
corrected -- the MER Analyst's Notebook ``CORRECTED_X/Y``, the science team's own solution --
kept beside the reported path (``Traverse.corrected_xy``), shown as a layer of its own, and
turned into ordinary corrections on request (``rovermap traverse adopt-reference``).

Adopted reference positions are *moves* in the corrections log
(:func:`rovermap.corrections.move`): attributed to a user, undoable, shown in the history like
any drag.  Which points are adopted:

* ``sites``: the first location of every site (site frames restart there: the anchors the
  science team itself re-localised at), plus the last location of the traverse;
* ``every=N``: every N-th location, plus the last;
* neither: every location with a reference position.

Examples
--------
>>> import numpy as np
>>> from rovermap.models import Traverse
>>> t = Traverse.from_xy(np.zeros((6, 2)), site=[1, 1, 2, 2, 3, 3], drive=[0, 1, 0, 1, 0, 1],
...                      corrected_xy=np.ones((6, 2)))
>>> choose_points(t, sites=True).tolist(), choose_points(t, every=4).tolist()
([0, 2, 4, 5], [0, 4, 5])
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator

import numpy as np

from .. import corrections
from ..errors import InputError
from ..models import Correction, Traverse
from ..project import Project
from .locations import locations


def choose_points(trav: Traverse, *, sites: bool = False, every: int | None = None,
                  products: Iterable[int] = ()) -> np.ndarray:
    """The locations whose reference positions ``adopt`` would turn into corrections."""
    ref = trav.corrected_xy
    if ref is None:
        return np.zeros(0, dtype=np.int64)
    found = locations(trav, products)
    loc: np.ndarray = found[np.isfinite(ref[found]).all(axis=1)]
    if loc.size == 0:
        return np.zeros(0, dtype=np.int64)
    if sites and every is not None:
        raise InputError("choose --sites or --every, not both")
    if sites:
        s = trav.site[loc]
        first = np.concatenate([[True], s[1:] != s[:-1]])
        pick = loc[first]
    elif every is not None:
        if every < 1:
            raise InputError(f"--every must be 1 or more, not {every}")
        pick = loc[::every]
    else:
        pick = loc
    return np.union1d(pick, loc[-1:]).astype(np.int64)


def adopt(project: Project, points: np.ndarray, *, user: str) -> Iterator[Correction]:
    """Move each of ``points`` to its reference position (one logged move each, in order);
    points already anchored exactly there are skipped.  Yields the events as committed."""
    trav = project.traverse()
    if trav is None:
        raise InputError(f"{project.root}: no traverse to adopt a reference for")
    ref = trav.corrected_xy
    if ref is None:
        raise InputError(f"{project.root}: the traverse has no reference positions (the file "
                         "had no CORRECTED or other reference columns)")
    anchors = corrections.state(project).anchors
    for i in points.tolist():
        to = (float(ref[i, 0]), float(ref[i, 1]))
        have = anchors.get(int(i))
        if have is not None and abs(have[0] - to[0]) < 1e-9 and abs(have[1] - to[1]) < 1e-9:
            continue
        yield corrections.move(project, int(i), to, user=user, base_version=None)


__all__ = ["adopt", "choose_points"]
