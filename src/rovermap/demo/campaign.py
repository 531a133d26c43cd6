"""A dense imaging campaign laid out like Spirit's at Home Plate: creep, re-image, revisit.

Paper section III.C: rovers take "multiple stereo images of the same areas of the surface,
sometimes from the same position and other times from nearby positions" (crater walls, Home
Plate).  A uniform walk with metre-scale steps spreads the stops over the whole area and gives
a coverage depth of only ~2; the real campaigns do not look like that.

The model is fitted to Spirit's drive-end positions (``realdata/traverse/mer2_spirit/
drives.tsv``, columns ``xCorrected``/``yCorrected`` in metres, sorted by ``firstSol``; ties kept
in file order) inside the 200 x 200 m window holding the most of them (centre (1524.47,
-865425.76), the Home Plate / McCool Hill area, sols 742-2169: 271 of 660 positions, one
contiguous run).  There the step between consecutive positions has median 0.63 m, a quarter are
exactly 0 (re-imaging from the same spot), the 90th percentile is 10.2 m; the 271 positions
fall in 137 distinct 1 m cells and their 30 m discs have a coverage depth of 14.2.

Stop ``k`` is ``p_k = p_{k-1} + s_k u(h_k)`` with ``u(h) = (sin h, cos h)`` (headings clockwise
from north) and

* step length ``s_k = Q_s(Phi(z_k))``: ``Q_s`` the empirical quantile function
  (:data:`STEP_QUANTILES_M`, piecewise linear), ``Phi`` the standard normal CDF and ``z`` a
  Gaussian AR(1), ``z_k = rho z_{k-1} + sqrt(1 - rho^2) e_k``, ``e_k ~ N(0, 1)``: every
  ``s_k`` has exactly the empirical distribution (a Gaussian copula) and short steps come in
  runs, as at Home Plate (lag-1 correlation of the steps' normal scores ``rho`` =
  :data:`STEP_RHO` = 0.69);
* heading ``h_k = h_{k-1} + sigma_k Q_t(v_k)`` for a step that moves (``s_k > 0``): ``Q_t`` the
  empirical quantile function of the absolute turn between consecutive moves
  (:data:`TURN_QUANTILES_DEG`; median 41 degrees, a fifth over 98 degrees), ``v_k`` uniform,
  ``sigma_k = +-1`` with equal probability (52 % of the real turns are to the left; the turns'
  lag-1 correlation is -0.03 and their rank correlation with the step length -0.07, so they are
  drawn independently);
* kept inside the box by mirror reflection at its sides (the step length is kept, the heading
  mirrored); a stop that ``blocked`` rejects is drawn again with a new turn (20 tries, then the
  rover stays where it is).

Both tables are at probabilities ``0, 0.025, ..., 1`` and reproduce with::

    .venv/bin/python -c "from rovermap.demo.campaign import fit_tables; print(fit_tables(\\
    '../shared/realdata/traverse/mer2_spirit/drives.tsv'))"

The demo does not read the real data at run time; only :func:`fit_tables` (and the tests)
do.

Examples
--------
>>> rng = np.random.default_rng(0)
>>> xy, h = campaign_stops(320, rng, (0.0, 0.0, 200.0, 200.0))
>>> xy.shape, bool(((xy >= 0) & (xy <= 200)).all())
((320, 2), True)
>>> bool(coverage_depth(xy) > 5)
True
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Callable

import numpy as np

from ..types import FloatArray

QUANTILE_P = tuple(k / 40 for k in range(41))
"""Probabilities of the tables below: 0, 0.025, ..., 1."""

STEP_QUANTILES_M = (
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0056, 0.01, 0.0249, 0.0625, 0.1,
    0.1505, 0.2048, 0.3498, 0.4283, 0.6325, 0.7296, 0.8723, 0.9372, 1.1733, 1.4345, 1.8926,
    2.3635, 2.6649, 3.3392, 3.9179, 4.4735, 5.6053, 6.4516, 7.0943, 8.5736, 10.2069, 11.6934,
    14.1146, 22.3305, 43.1158)
"""Quantiles (m) of the step between consecutive Spirit drive-end positions at Home Plate
(270 steps; see the module docstring and :func:`fit_tables`)."""

TURN_QUANTILES_DEG = (
    0.0, 1.4, 2.4, 4.3, 6.3, 7.8, 9.2, 11.0, 12.9, 15.6, 16.9, 18.1, 19.6, 22.5, 26.3, 28.5,
    32.3, 34.6, 36.2, 38.9, 40.6, 44.3, 45.9, 52.9, 62.7, 66.6, 71.5, 76.8, 79.7, 81.6, 85.7,
    88.8, 98.1, 111.7, 128.1, 138.1, 149.7, 159.7, 164.7, 169.7, 179.8)
"""Quantiles (degrees) of the absolute heading change between consecutive moves (steps over
5 cm) there (176 turns)."""

STEP_RHO = 0.69
"""Lag-1 correlation of the steps' normal scores there (runs of short and of long steps)."""

MOVE_MIN_M = 0.05
"""A step at least this long is a move (it has a heading); shorter ones re-image in place."""

Box = tuple[float, float, float, float]


def _phi(z: float) -> float:
    return 0.5 * (1.0 + math.erf(z / math.sqrt(2.0)))


def _reflect(v: float, lo: float, hi: float) -> tuple[float, bool]:
    """``v`` folded into [lo, hi] by mirror reflection; whether it was reflected."""
    span = hi - lo
    if span <= 0:
        return lo, v != lo
    t = (v - lo) % (2 * span)
    out = lo + (t if t <= span else 2 * span - t)
    return out, not lo <= v <= hi


def campaign_stops(n: int, rng: np.random.Generator, box: Box, *,
                   start: tuple[float, float] | None = None, heading: float | None = None,
                   blocked: Callable[[float, float], bool] | None = None
                   ) -> tuple[FloatArray, FloatArray]:
    """``n`` stops of a dense campaign in ``box`` = (x0, y0, x1, y1), site metres.

    Steps follow Spirit's Home Plate step distribution with its runs of short steps, headings
    turn like Spirit's, stops are mirrored back into the box (module docstring for the maths).
    ``start`` (default: the box centre; clipped into the box) is the first stop, ``heading``
    (radians clockwise from north; default random) the rover's heading on arrival;
    ``blocked(x, y)`` rejects stops (e.g. inside a crater's keep-out disc).

    Returns the stops ``(n, 2)`` and the heading at each (radians clockwise from north: the
    direction of the last move, so unchanged by a step that re-images in place).

    Examples
    --------
    >>> xy, h = campaign_stops(5, np.random.default_rng(1), (0, 0, 10, 10), start=(5, 5))
    >>> xy[0].tolist(), bool(((xy >= 0) & (xy <= 10)).all()), h.shape
    ([5.0, 5.0], True, (5,))
    """
    if n < 0:
        raise ValueError(f"n must be >= 0, got {n}")
    x0, y0, x1, y1 = (float(v) for v in box)
    if not (x1 >= x0 and y1 >= y0):
        raise ValueError(f"box must be (x0, y0, x1, y1) with x1 >= x0, y1 >= y0, got {box}")
    qp = np.asarray(QUANTILE_P)
    qs = np.asarray(STEP_QUANTILES_M)
    qt = np.radians(np.asarray(TURN_QUANTILES_DEG))
    px, py = start if start is not None else ((x0 + x1) / 2, (y0 + y1) / 2)
    px, py = min(max(float(px), x0), x1), min(max(float(py), y0), y1)
    h = float(rng.uniform(0, 2 * math.pi)) if heading is None else float(heading)
    xy = np.empty((n, 2))
    hs = np.empty(n)
    z = float(rng.standard_normal())
    a = math.sqrt(1.0 - STEP_RHO**2)
    for k in range(n):
        if k:
            z = STEP_RHO * z + a * float(rng.standard_normal())
            s = float(np.interp(_phi(z), qp, qs))
            if s >= MOVE_MIN_M:
                for _ in range(20):
                    turn = float(np.interp(rng.random(), qp, qt)) * (1 if rng.random() < 0.5
                                                                      else -1)
                    hk = h + turn
                    nx, rx = _reflect(px + s * math.sin(hk), x0, x1)
                    ny, ry = _reflect(py + s * math.cos(hk), y0, y1)
                    if rx:
                        hk = -hk                  # u(-h) mirrors the east component
                    if ry:
                        hk = math.pi - hk         # u(pi - h) mirrors the north component
                    if blocked is None or not blocked(nx, ny):
                        px, py, h = nx, ny, hk % (2 * math.pi)
                        break
            elif s > 0 and (blocked is None or not blocked(px + s * math.sin(h),
                                                            py + s * math.cos(h))):
                px = min(max(px + s * math.sin(h), x0), x1)   # a nudge along the heading
                py = min(max(py + s * math.cos(h), y0), y1)
        xy[k] = px, py
        hs[k] = h
    return xy, hs


def coverage_depth(xy: FloatArray, radius: float = 15.0, res: float = 0.5) -> float:
    """Mean number of discs of ``radius`` over the ground they cover: ``sum of areas / union``.

    Counted on a grid of ``res`` metres (disc areas rasterised the same way as the union), so
    a single disc gives 1 and ``k`` discs at one spot give ``k``.

    Examples
    --------
    >>> coverage_depth(np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 0.0]]))
    3.0
    >>> round(coverage_depth(np.array([[0.0, 0.0], [100.0, 0.0]])), 6)
    1.0
    """
    p = np.asarray(xy, float).reshape(-1, 2)
    if p.shape[0] == 0:
        return 0.0
    lo = p.min(axis=0) - radius - res
    hi = p.max(axis=0) + radius + res
    nx, ny = (int(v) for v in np.ceil((hi - lo) / res))
    cnt = np.zeros((ny, nx), np.int32)
    r = math.ceil(radius / res)
    off = (np.arange(-r, r + 1) * res)
    disc = (off[None, :] ** 2 + off[:, None] ** 2) <= radius**2
    for x, y in p:
        i, j = round((y - lo[1]) / res), round((x - lo[0]) / res)
        cnt[i - r:i + r + 1, j - r:j + r + 1] += disc
    covered = int((cnt > 0).sum())
    return float(cnt.sum() / covered)


def read_positions(path: str | os.PathLike[str]) -> FloatArray:
    """Drive-end positions ``(n, 2)`` (xCorrected, yCorrected; metres) of a MER ``drives.tsv``,
    in order of ``firstSol`` (ties in file order)."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f, delimiter="\t"))
    for col in ("xCorrected", "yCorrected", "firstSol"):
        if rows and col not in rows[0]:
            raise ValueError(f"{path}: no column {col!r} (columns: {', '.join(rows[0])})")
    sol = np.array([int(r["firstSol"]) for r in rows])
    xy = np.array([[float(r["xCorrected"]), float(r["yCorrected"])] for r in rows])
    return xy[np.argsort(sol, kind="stable")].reshape(-1, 2)


def densest_window(xy: FloatArray, side: float = 200.0, grid: float = 5.0
                   ) -> tuple[tuple[float, float], np.ndarray]:
    """Centre of the ``side`` x ``side`` window (centres on a ``grid`` m lattice from the
    first corner of the bounding box) holding most positions, and the mask of those."""
    best = (-1, 0.0, 0.0)
    cys = np.arange(xy[:, 1].min(), xy[:, 1].max() + grid, grid)
    for cx in np.arange(xy[:, 0].min(), xy[:, 0].max() + grid, grid):
        ys = np.sort(xy[np.abs(xy[:, 0] - cx) <= side / 2, 1])
        c = np.searchsorted(ys, cys + side / 2, "right") - np.searchsorted(ys, cys - side / 2)
        k = int(np.argmax(c))
        if c[k] > best[0]:
            best = (int(c[k]), float(cx), float(cys[k]))
    _, cx, cy = best
    inside = (np.abs(xy[:, 0] - cx) <= side / 2) & (np.abs(xy[:, 1] - cy) <= side / 2)
    return (cx, cy), inside


def steps_and_turns(xy: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Step lengths between consecutive positions and absolute turns (radians) between
    consecutive moves (steps of at least :data:`MOVE_MIN_M`)."""
    d = np.diff(np.asarray(xy, float), axis=0)
    s = np.hypot(d[:, 0], d[:, 1])
    h = np.arctan2(d[s >= MOVE_MIN_M, 0], d[s >= MOVE_MIN_M, 1])
    turn = np.abs((np.diff(h) + math.pi) % (2 * math.pi) - math.pi)
    return s, turn


def fit_tables(path: str | os.PathLike[str], side: float = 200.0) -> dict[str, object]:
    """The tables of this module from a ``drives.tsv`` (Spirit's gives the embedded ones)."""
    from scipy import stats

    xy = read_positions(path)
    centre, inside = densest_window(xy, side)
    sel = xy[inside]
    s, turn = steps_and_turns(sel)
    zs = stats.norm.ppf(stats.rankdata(s) / (s.size + 1))
    p = np.asarray(QUANTILE_P)
    return {"centre": centre, "positions": int(inside.sum()),
            "steps": np.round(np.quantile(s, p), 4).tolist(),
            "turns_deg": np.round(np.degrees(np.quantile(turn, p)), 1).tolist(),
            "rho": round(float(np.corrcoef(zs[:-1], zs[1:])[0, 1]), 2),
            "depth": round(coverage_depth(sel), 2)}
