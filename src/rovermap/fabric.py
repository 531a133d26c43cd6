"""The fabric stretch: move a reported traverse so it passes through corrected anchors.

Paper section III.B ("Fabric Stretch correction algorithm").  The user drags a Navcam location
``B`` to its true place; the path points back to the previous corrected location ``A`` (or the
start) and forward to the next one (or the end) follow "as if laid out on a piece of fabric that
is stretched in the direction of AB and rotated".

The maths
---------
*Anchors* are the start of the traverse (an implicit anchor at its reported position, unless it
is corrected) and every corrected location.  Between consecutive anchors ``a < b`` with reported
positions ``Oa, Ob`` and corrected positions ``Ca, Cb``, write ``d = Ob - Oa``, ``e = Cb - Ca``,
``u = d / |d|``, ``k = |e| / |d|`` and ``R`` the rotation taking the direction of ``d`` to that of
``e``.  Every point ``i`` in ``[a, b]`` with ``v = Oi - Oa`` moves to::

    S_i = Ca + R (v + (k - 1) (v . u) u)                              (rotation + stretch)

the unique rotation-plus-stretch-along-``d`` taking ``Oa`` to ``Ca`` and ``Ob`` to ``Cb``.  It is
exactly what the paper's per-drag-event sequence accumulates (rotate about ``A`` by ``-theta1``,
stretch along ``AB_orig`` so that ``|AB_prev|`` becomes ``|AB_curr|``, rotate by ``theta2``):
each event undoes the previous rotation, multiplies the stretch factor along ``AB_orig`` and
applies the new rotation, so the result depends only on the reported path and the final anchor
positions, not on the order of the corrections or on the intermediate drag positions.  Points
after the last anchor ``m`` move rigidly with it: ``P_i = Oi + (Cm - Om)``.

Short chords (the robustness rule)
----------------------------------
On a real traverse the chord ``|d|`` can be tiny compared with the path driven between the
anchors: an out-and-back drive, a turn in place, a drive lost to 100 % slip.  Then ``k`` and the
direction of ``d`` are dominated by noise: a correction ``delta = e - d`` of a few metres rotates
and stretches points ``r`` metres from ``A`` by about ``|delta| r / |d|``, flinging them hundreds
of metres away.  The fallback that cannot amplify is the *arc-length translation*, which moves
point ``i`` by the anchors' corrections interpolated along the driven path::

    Q_i = Oi + (1 - t_i) (Ca - Oa) + t_i (Cb - Ob) = Ca + v + t_i (e - d),
    t_i = (s_i - s_a) / (s_b - s_a)          (s = cumulative reported path length)

(``t_i`` counts rows instead when the path between the anchors has zero length).  With
``rho = |d| / (s_b - s_a)`` (1 for a straight drive, near 0 for out-and-back) each segment uses::

    P_i = w S_i + (1 - w) Q_i,    w = smoothstep((rho - rho_lo) / (rho_hi - rho_lo))

and ``w = 0`` whenever ``|d| < 1e-6 m`` (then ``u`` and ``R`` do not exist).  Both ``S`` and ``Q``
take ``Oa -> Ca`` and ``Ob -> Cb``, so anchors land exactly for every ``w``; ``w`` depends only on
the reported path, so path independence still holds; no step divides by a length that can be
zero, so finite input never gives NaN.

The thresholds ``(rho_lo, rho_hi) = (0.5, 0.9)`` (:data:`CHORD_RATIO`) were chosen on Spirit's
traverse (``benchmarks/fabric_accuracy.py --sweep``): with anchors every 2nd or 3rd drive (many
turns in place and out-and-back moves) the literal formula's worst error is 10-12 m against
2-3 m with the blend, and with anchors every 5th/10th drive the window (0.5, 0.9) cuts the worst
error from 6.6/6.3 m (literal) to 3.8/4.0 m, where (0.3, 0.7) gives 5.4/5.6 m; with anchors at
site starts the thresholds change the 95th percentile by under 1 m.

What the stretch assumes of the frame
-------------------------------------
Rotations and stretches are done in site-frame metres, i.e. in the site's projected CRS
(:mod:`rovermap.body`).  They mean what they mean on the ground only where that frame is
*locally isotropic with unit scale*: a rotation by ``R`` keeps ground lengths, and ``k`` is the
ground stretch, when a site metre is a ground metre in every direction.  The site's
equirectangular frame has true scale on its standard parallel ``lat_ts`` and east scale
``cos(lat_ts) / cos(lat)`` elsewhere (north scale 1), so:

* sites are made with ``lat_ts`` at the site's latitude (also for the MER tables, whose own
  projection has ``lat_ts = 0``: placed there, every east-west drive was 1 / cos(lat) long in
  the stretch's eyes, 3.3 % at Gusev);
* the remaining anisotropy across a segment spanning ``dy`` metres north-south is
  ``tan(lat) dy / R`` (first order): 1.5e-4 for 2 km at Gusev (-14.6 deg), 8.1e-4 for 1 km at
  70 deg (checked in ``tests/test_fabric_frame.py``), so the stretch keeps ground lengths to
  0.1 % for segments up to about 1 km north-south at 70 deg and 5 km at 20 deg.  Beyond that
  (polar sites) a conformal site CRS (polar stereographic, ``SiteFrame.from_crs``) keeps the
  stretch's rotations true at any latitude; distances shown to the user never depend on it (they
  are ground distances, :meth:`rovermap.body.SiteFrame.ground_distance`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from .errors import InputError
from .types import FloatArray

CHORD_RATIO: tuple[float, float] = (0.5, 0.9)
"""``(rho_lo, rho_hi)``: chord/path-length ratios between which the stretch blends in."""

MIN_CHORD_M = 1e-6
"""Chords shorter than this (metres) use the arc-length translation only."""

__all__ = [
    "CHORD_RATIO",
    "MIN_CHORD_M",
    "anchor_arrays",
    "restretch_around",
    "segment_bounds",
    "stretch",
    "stretch_segment",
    "translate_only",
]


def _as_path(reported: Any) -> FloatArray:
    try:
        p = np.asarray(reported, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InputError(f"reported path is not numeric: {exc}") from None
    if p.ndim != 2 or p.shape[1] != 2:
        raise InputError(f"reported path must have shape (n, 2), got {p.shape}")
    if not np.isfinite(p).all():
        bad = int(np.nonzero(~np.isfinite(p).all(axis=1))[0][0])
        raise InputError(f"reported path has a non-finite position at index {bad}")
    return p


def anchor_arrays(
    reported: Any, anchors: Mapping[int, Any]
) -> tuple[FloatArray, npt.NDArray[np.int64], FloatArray]:
    """Validate ``(reported, anchors)``; return the path, sorted anchor indices and positions.

    The start of the traverse is added as an implicit anchor at its reported position unless
    ``anchors`` corrects index 0.  Raises :class:`~rovermap.errors.InputError` for a path that is
    not ``(n, 2)`` and finite, an anchor index outside ``[0, n)`` or a non-finite anchor.

    Examples
    --------
    >>> p, idx, xy = anchor_arrays([[0, 0], [1, 0], [2, 0]], {2: (2, 1)})
    >>> idx.tolist(), xy.tolist()
    ([0, 2], [[0.0, 0.0], [2.0, 1.0]])
    """
    p = _as_path(reported)
    n = p.shape[0]
    idx: list[int] = []
    xy: list[tuple[float, float]] = []
    for key, val in anchors.items():
        if isinstance(key, bool) or not isinstance(key, (int, np.integer)):
            raise InputError(f"anchor index {key!r} is not an integer")
        i = int(key)
        if not 0 <= i < n:
            raise InputError(f"anchor index {i} out of range for a path of {n} points")
        try:
            ax, ay = (float(c) for c in val)
        except (TypeError, ValueError):
            raise InputError(f"anchor {i}: position {val!r} is not an (x, y) pair") from None
        if not (np.isfinite(ax) and np.isfinite(ay)):
            raise InputError(f"anchor {i}: position {val!r} is not finite")
        idx.append(i)
        xy.append((ax, ay))
    order = np.argsort(np.asarray(idx, dtype=np.int64), kind="stable")
    ia = np.asarray(idx, dtype=np.int64)[order]
    ca = np.asarray(xy, dtype=np.float64).reshape(-1, 2)[order]
    if n and (ia.size == 0 or ia[0] != 0):
        ia = np.concatenate([[0], ia])
        ca = np.concatenate([p[:1], ca])
    return p, ia, ca


def segment_bounds(n: int, anchor_indices: Any) -> npt.NDArray[np.int64]:
    """Segment id of every point: ``j`` for ``anchor[j] <= i < anchor[j + 1]``.

    ``anchor_indices`` must be sorted and start at 0; the last id covers the points after the
    last anchor (they move rigidly with it).

    Examples
    --------
    >>> segment_bounds(6, [0, 2, 4]).tolist()
    [0, 0, 1, 1, 2, 2]
    """
    a = np.asarray(anchor_indices, dtype=np.int64)
    return np.searchsorted(a, np.arange(n, dtype=np.int64), side="right") - 1


def _smoothstep(x: FloatArray) -> FloatArray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def _weights(chord: FloatArray, length: FloatArray, ratio: tuple[float, float]) -> FloatArray:
    lo, hi = ratio
    rho = np.where(length > 0, chord / np.where(length > 0, length, 1.0), 1.0)
    w = (rho >= lo).astype(np.float64) if hi <= lo else _smoothstep((rho - lo) / (hi - lo))
    return np.where(chord < MIN_CHORD_M, 0.0, w)


def stretch(
    reported: Any,
    anchors: Mapping[int, Any],
    *,
    chord_ratio: tuple[float, float] = CHORD_RATIO,
) -> FloatArray:
    """The corrected path: the fabric stretch of ``reported`` through ``anchors``.

    ``reported`` is ``(n, 2)`` site metres; ``anchors`` maps a point index to its corrected
    ``(x, y)``.  Every segment between consecutive anchors gets the rotation + stretch along its
    reported chord (paper III.B), blended with the arc-length translation where the chord is
    short compared with the driven path (``chord_ratio``; ``(0, 0)`` gives the literal formula
    wherever the chord is longer than :data:`MIN_CHORD_M`).  See the module docstring for the
    maths.  Fully vectorised: cost O(n + anchors).

    Examples
    --------
    A straight 10 m drive east whose end is found 2 m further and 2 m north; the midpoint
    follows, and the point after the last anchor moves with it:

    >>> p = [[0, 0], [5, 0], [10, 0], [11, 0]]
    >>> stretch(p, {2: (12, 2)}).round(6).tolist()
    [[0.0, 0.0], [6.0, 1.0], [12.0, 2.0], [13.0, 2.0]]

    An out-and-back drive (chord 0) falls back to the arc-length translation:

    >>> stretch([[0, 0], [5, 0], [0, 0]], {2: (0, 2)}).round(6).tolist()
    [[0.0, 0.0], [5.0, 1.0], [0.0, 2.0]]
    """
    p, ia, ca = anchor_arrays(reported, anchors)
    n = p.shape[0]
    out = np.empty_like(p)
    if n == 0:
        return out
    m = ia.size
    oa = p[ia]
    corr = ca - oa  # correction at each anchor
    seg = segment_bounds(n, ia)
    # cumulative reported path length
    steps = np.hypot(*np.diff(p, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(steps)])
    # per segment (m - 1 real segments); the tail after the last anchor is a translation
    if m > 1:
        d = oa[1:] - oa[:-1]
        e = ca[1:] - ca[:-1]
        dl = np.hypot(d[:, 0], d[:, 1])
        el = np.hypot(e[:, 0], e[:, 1])
        length = s[ia[1:]] - s[ia[:-1]]
        w = _weights(dl, length, chord_ratio)
        safe = dl >= MIN_CHORD_M
        dls = np.where(safe, dl, 1.0)
        u = d / dls[:, None]
        k = np.where(safe, el / dls, 1.0)
        # rotation from d to e: angle of e minus angle of d (identity when e = 0)
        cos = np.where(el > 0, (d[:, 0] * e[:, 0] + d[:, 1] * e[:, 1]), 1.0)
        sin = np.where(el > 0, (d[:, 0] * e[:, 1] - d[:, 1] * e[:, 0]), 0.0)
        nrm = np.hypot(cos, sin)
        nrm = np.where(nrm > 0, nrm, 1.0)
        cos = np.where(safe, cos / nrm, 1.0)
        sin = np.where(safe, sin / nrm, 0.0)
    end = int(ia[-1])  # points [0, end) lie between anchors, [end, n) after the last one
    out[end:] = p[end:] + corr[-1]
    if m > 1 and end > 0:
        j = seg[:end]
        px, py = p[:end, 0], p[:end, 1]
        vx = px - oa[j, 0]
        vy = py - oa[j, 1]
        ux, uy = u[j, 0], u[j, 1]
        dot = (vx * ux + vy * uy) * (k - 1.0)[j]
        sx = vx + dot * ux
        sy = vy + dot * uy
        c, sn = cos[j], sin[j]
        lj = length[j]
        ii = np.arange(end)
        t = np.where(lj > 0, (s[:end] - s[ia[j]]) / np.where(lj > 0, lj, 1.0),
                     (ii - ia[j]) / (ia[j + 1] - ia[j]))
        de = e - d
        wj = w[j]
        w1 = 1.0 - wj
        out[:end, 0] = ca[j, 0] + wj * (c * sx - sn * sy) + w1 * (vx + t * de[j, 0])
        out[:end, 1] = ca[j, 1] + wj * (sn * sx + c * sy) + w1 * (vy + t * de[j, 1])
    out[ia] = ca  # anchors land exactly
    return out


def stretch_segment(
    reported: FloatArray,
    oa_idx: int,
    ob_idx: int | None,
    ca: Any,
    cb: Any,
    *,
    chord_ratio: tuple[float, float] = CHORD_RATIO,
) -> FloatArray:
    """Corrected positions of points ``oa_idx .. ob_idx - 1`` (or to the end when ``ob_idx`` is
    None: a rigid translation) for anchors at ``oa_idx -> ca`` and ``ob_idx -> cb``.

    ``reported`` must already be validated (finite ``(n, 2)``).  This is one segment of
    :func:`stretch`, for incremental updates (:func:`restretch_around`).

    Examples
    --------
    >>> p = np.array([[0.0, 0.0], [5.0, 0.0], [10.0, 0.0]])
    >>> stretch_segment(p, 0, 2, (0, 0), (12, 2)).round(6).tolist()
    [[0.0, 0.0], [6.0, 1.0]]
    """
    if ob_idx is None:
        seg = reported[oa_idx:]
        return seg + (np.asarray(ca, dtype=np.float64) - reported[oa_idx, :])
    return _segment(reported[oa_idx:ob_idx + 1], ca, cb, chord_ratio)


def _segment(q: FloatArray, ca: Any, cb: Any, ratio: tuple[float, float]) -> FloatArray:
    """Points ``q[0 .. len-2]`` of one segment (``q[-1]`` is the next anchor): scalar setup,
    vectorised over the points; the same arithmetic as :func:`stretch`."""
    cax, cay = float(ca[0]), float(ca[1])
    ex, ey = float(cb[0]) - cax, float(cb[1]) - cay
    oax, oay = float(q[0, 0]), float(q[0, 1])
    dx, dy = float(q[-1, 0]) - oax, float(q[-1, 1]) - oay
    dl, el = math.hypot(dx, dy), math.hypot(ex, ey)
    steps = np.hypot(np.diff(q[:, 0]), np.diff(q[:, 1]))
    s = np.concatenate([[0.0], np.cumsum(steps[:-1])])
    length = float(steps.sum())
    w = float(_weights(np.array([dl]), np.array([length]), ratio)[0])
    safe = dl >= MIN_CHORD_M
    ux, uy = (dx / dl, dy / dl) if safe else (0.0, 0.0)
    k = el / dl if safe else 1.0
    cos, sin = 1.0, 0.0
    if safe and el > 0:
        c, sn = dx * ex + dy * ey, dx * ey - dy * ex
        nrm = math.hypot(c, sn)
        if nrm > 0:
            cos, sin = c / nrm, sn / nrm
    vx = q[:-1, 0] - oax
    vy = q[:-1, 1] - oay
    t = s / length if length > 0 else np.arange(len(q) - 1) / (len(q) - 1)
    out = np.empty((len(q) - 1, 2))
    if w > 0:
        dot = (vx * ux + vy * uy) * (k - 1.0)
        sx = vx + dot * ux
        sy = vy + dot * uy
        out[:, 0] = cax + w * (cos * sx - sin * sy) + (1.0 - w) * (vx + t * (ex - dx))
        out[:, 1] = cay + w * (sin * sx + cos * sy) + (1.0 - w) * (vy + t * (ey - dy))
    else:
        out[:, 0] = cax + vx + t * (ex - dx)
        out[:, 1] = cay + vy + t * (ey - dy)
    out[0] = (cax, cay)
    return out


def restretch_around(
    reported: FloatArray,
    corrected: FloatArray,
    anchor_idx: np.ndarray,
    anchor_xy: FloatArray,
    moved: int,
    *,
    chord_ratio: tuple[float, float] = CHORD_RATIO,
) -> tuple[int, int]:
    """Recompute, in place in ``corrected``, the two segments touching the anchor at ``moved``.

    ``anchor_idx`` (sorted, starting at 0) and ``anchor_xy`` are the full anchor arrays as
    returned by :func:`anchor_arrays`, already holding the anchor's new position; ``moved`` is
    the point index of the moved anchor (it must be in ``anchor_idx``).  Only the points
    between the previous and the next anchor change (all points after ``moved`` when it is
    the last anchor).  Returns the changed index range
    ``[lo, hi)``.  Same result as :func:`stretch` on the whole path, at the cost of two segments.

    Examples
    --------
    >>> p = np.array([[0.0, 0], [5, 0], [10, 0], [15, 0], [20, 0]])
    >>> idx, xy = np.array([0, 2, 4]), np.array([[0.0, 0], [10, 0], [20, 0]])
    >>> out = p.copy()
    >>> xy[1] = (10, 2)
    >>> restretch_around(p, out, idx, xy, 2)
    (0, 4)
    >>> out[:, 1].round(6).tolist()
    [0.0, 1.0, 2.0, 1.0, 0.0]
    """
    n = reported.shape[0]
    m = anchor_idx.size
    k = int(np.searchsorted(anchor_idx, moved))
    if k >= m or int(anchor_idx[k]) != moved:
        raise InputError(f"point {moved} is not an anchor")
    moved = k
    for j in (moved - 1, moved):
        if j < 0:
            continue
        a = int(anchor_idx[j])
        if j + 1 < m:
            b = int(anchor_idx[j + 1])
            corrected[a:b] = stretch_segment(reported, a, b, anchor_xy[j], anchor_xy[j + 1],
                                             chord_ratio=chord_ratio)
        else:
            corrected[a:] = stretch_segment(reported, a, None, anchor_xy[j], None)
    lo = int(anchor_idx[max(moved - 1, 0)])
    hi = int(anchor_idx[moved + 1]) if moved + 1 < m else n
    return lo, hi


def translate_only(reported: Any, anchors: Mapping[int, Any]) -> FloatArray:
    """The reference correction: every point moves with its previous anchor.

    ``P_i = Oi + (Ca - Oa)`` for the last anchor ``a <= i`` (the start is an implicit anchor).

    Examples
    --------
    >>> translate_only([[0, 0], [5, 0], [10, 0]], {1: (5, 1)}).tolist()
    [[0.0, 0.0], [5.0, 1.0], [10.0, 1.0]]
    """
    p, ia, ca = anchor_arrays(reported, anchors)
    if p.shape[0] == 0:
        return p.copy()
    seg = segment_bounds(p.shape[0], ia)
    return p + (ca - p[ia])[seg]
