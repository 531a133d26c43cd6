"""Synthetic Navcam stereo point clouds over an analytic terrain (demo and test data).

A stereo camera on the mast, ``camera_height`` above the ground under the rover, pans a full
(or partial) panorama.  Each pointing is an idealised ``size_px x size_px`` camera whose pixels
are uniform in azimuth and elevation over a 45-degree field of view (one tier, tilted so that
it sees from ~1.3 m out to the horizon, as a one-tier 360-degree Navcam panorama does).

Every pixel's ray is marched over the terrain ``height(x, y)``; the first hit wins, which
makes the occlusion shadows behind rocks.  The marching is exact per azimuth slice and fully
vectorised: along a slice sampled at horizontal distances ``s_k`` the terrain is seen under
the tangent ``t_k = (h(s_k) - z_cam) / s_k``; a ray of elevation ``e`` first meets the ground at
the first ``k`` with ``max(t_0..t_k) >= tan(e)`` (one ``searchsorted`` over the running maximum
for all the rows of all the columns), refined linearly between ``s_{k-1}`` and ``s_k``.

Stereo range error grows with the square of range: the point moves along its ray by
``N(0, sigma_r)``, ``sigma_r = r^2 sigma_d / (f b)`` (``f`` the focal length in pixels, ``b``
the baseline, ``sigma_d`` the disparity error in pixels).  There is no data under the rover
(outside the field of view and behind the deck), nor in a wedge behind the camera where the
mast blocks the view; ranges beyond ``max_range`` are dropped, and ``n_outliers`` points are
thrown upward as spikes (paper section III.A's outliers).

Terrain grids (``sample=``, vectorised for costly terrains such as the demo's procedural
one).  Marching evaluates the terrain at every sample of every column of every pointing (about
4 M points for a 512 px panorama) and the albedo at every hit (2 M more).  With ``sample``, a
function giving height and albedo together, the terrain is instead evaluated once on three
square grids around the rover, finer near it where the pixels are dense and the range error
small (:data:`RINGS`: 1 cm out to 2.5 m, 2 cm to 6 m, 4 cm to 12 m, 8 cm beyond), each
clipped to the bounding box of the panorama's sector, and every march sample and hit reads
them by bilinear interpolation: about 1.2 M evaluations for a full panorama, fewer for a
partial one.  The interpolation error (a fraction of the grid cell in height) is below the
stereo range error at the same range (``sigma_r`` is 1 cm at 2 m, 6 cm at 5 m, 35 cm at 12 m
for a 512 px frame).

Coordinates: ``height`` and ``albedo`` take site metres (x east, y north); the returned points
are ``x east, y north, z up`` relative to the rover origin, which is on the ground at
``position`` (``z = 0`` is ``height(position)``).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
import numpy.typing as npt

from ..errors import InputError

__all__ = ["hemisphere_rocks", "ring_cells", "synthesize_cloud"]

Field = Callable[[npt.NDArray[np.float64], npt.NDArray[np.float64]], Any]

Sampler = Callable[[npt.NDArray[np.float64], npt.NDArray[np.float64]], tuple[Any, Any]]

RINGS = ((2.5, 0.01), (6.0, 0.02), (12.0, 0.04), (float("inf"), 0.08))
"""(outer horizontal distance m, grid cell m) of the terrain grids used with ``sample=``."""

FOV_DEG = 45.0
DECK = (-0.9, 0.7, -0.7, 0.7, 0.75)  # along (back, front), across (left, right), height (m)
MAST_WEDGE_DEG = 16.0  # full width of the wedge behind the camera blocked by the mast


def _samples(max_range: float) -> npt.NDArray[np.float64]:
    """Horizontal distances along a ray: 1 cm steps near, growing to 0.4 % of the range."""
    s = [0.3]
    while s[-1] < max_range:
        s.append(s[-1] + max(0.01, 0.004 * s[-1]))
    return np.asarray(s)


def synthesize_cloud(
    height: Field,
    albedo: Field,
    position: tuple[float, float],
    heading_deg: float,
    *,
    seed: int,
    size_px: int = 1024,
    camera_height: float = 1.5,
    baseline: float = 0.20,
    max_range: float = 20.0,
    n_outliers: int = 30,
    azimuth_range: tuple[float, float] | None = None,
    tilt_deg: float = -27.5,
    disparity_sigma: float = 0.3,
    workers: int = 1,
    sample: Sampler | None = None,
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float32]]:
    """A Navcam-like stereo point cloud around a rover at ``position`` (site metres).

    ``heading_deg`` is clockwise from north.  ``azimuth_range`` ``(a0, a1)`` (degrees from the
    heading, clockwise; default the full circle) limits the panorama.  Returns ``(points,
    intensity)``: ``(n, 3)`` rover-relative ENU metres and ``(n,)`` float32 albedo in [0, 1]
    (with 1 % noise).  Deterministic for a given ``seed`` (whatever ``workers``, the number
    of threads the pointings are spread over; the default 1 suits a batch that already runs
    one process per core).  ``sample(x, y) -> (height, albedo)``, when given, is evaluated
    on terrain grids (module docstring) instead of ``height``/``albedo`` at every ray sample.

    Examples
    --------
    >>> flat = lambda x, y: np.zeros_like(x)
    >>> grey = lambda x, y: np.full_like(x, 0.5)
    >>> pts, inten = synthesize_cloud(flat, grey, (10.0, 5.0), 0.0, seed=1, size_px=64,
    ...                               n_outliers=0)
    >>> r = np.hypot(pts[:, 0], pts[:, 1])
    >>> # (64 pixels: f = 77 px, so the range error is large far out; none under the rover)
    >>> z = pts[:, 2]
    >>> bool(np.percentile(r, 1) > 1.2), bool(r.max() <= 20.0), bool(abs(np.median(z)) < 0.01)
    (True, True, True)
    """
    if size_px < 2:
        raise InputError(f"size_px must be >= 2, got {size_px}")
    if camera_height <= 0 or baseline <= 0 or max_range <= 0.5:
        raise InputError("camera_height, baseline must be positive and max_range > 0.5 m")
    rng = np.random.default_rng(seed)
    px, py = float(position[0]), float(position[1])
    ground = float(np.asarray(height(np.array([px]), np.array([py])), dtype=np.float64)[0])
    cz = ground + camera_height
    a0, a1 = (0.0, 360.0) if azimuth_range is None else map(float, azimuth_range)
    if not a1 > a0:
        raise InputError(f"azimuth_range must be increasing, got {azimuth_range}")
    span = min(a1 - a0, 360.0)
    step = FOV_DEG * 0.8  # 20 % overlap between neighbouring frames
    n_point = max(1, int(np.ceil(max(span - FOV_DEG, 0.0) / step)) + 1)
    centres = (a0 + FOV_DEG / 2 + np.arange(n_point) * step) if span > FOV_DEG else \
        np.array([a0 + span / 2])
    f_px = (size_px / 2) / np.tan(np.radians(FOV_DEG / 2))
    s = _samples(max_range)
    half = np.radians(FOV_DEG / 2)
    # Rows (elevations) ascending, so queries are sorted within each column.
    el = np.radians(tilt_deg) + (np.arange(size_px) + 0.5 - size_px / 2) / size_px * 2 * half
    tan_el = np.tan(el)
    down_deck = _deck_tangent(camera_height)
    seeds = np.random.SeedSequence(seed).spawn(len(centres) + 1)
    grids: _TerrainGrids | None = None
    if sample is not None:
        grids = _TerrainGrids(sample, (px, py), s, np.radians(heading_deg + _all_azimuths(
            centres, size_px, a0, span)), max_range)
        height, albedo = grids.height, grids.albedo

    def pointing(c: float, ss: np.random.SeedSequence) -> tuple[Any, Any] | None:
        rng = np.random.default_rng(ss)
        rel = c + (np.arange(size_px) + 0.5 - size_px / 2) / size_px * FOV_DEG  # from heading
        rel = rel[(rel >= a0) & (rel <= a0 + span)]
        if rel.size == 0:
            return None
        az = np.radians(heading_deg + rel)
        sa, ca = np.sin(az), np.cos(az)
        xs = px + s[None, :] * sa[:, None]
        ys = py + s[None, :] * ca[:, None]
        if grids is not None:
            hs = grids.march_heights(xs, ys, s).ravel()
        else:
            hs = np.asarray(height(xs, ys), dtype=np.float64).reshape(xs.shape).ravel()
        t = np.clip((hs.reshape(xs.shape) - cz) / s[None, :], -1e3, 1e3)
        cm = np.maximum.accumulate(t, axis=1)
        ncol, ns = cm.shape
        # Rows each column can see: above the deck edge, and none in the mast's wedge.
        first = np.searchsorted(tan_el, down_deck(np.radians(rel)), side="right")
        behind = np.abs((rel + 180.0) % 360.0 - 180.0) > 180.0 - MAST_WEDGE_DEG / 2
        first[behind] = np.searchsorted(tan_el, 0.0, side="left")
        nrow = size_px - first
        qcol = np.repeat(np.arange(ncol), nrow)
        row = np.arange(qcol.size) - np.repeat(np.cumsum(nrow) - nrow, nrow) + first[qcol]
        off = qcol * 4e3
        idx = np.searchsorted((cm + np.arange(ncol)[:, None] * 4e3).ravel(), tan_el[row] + off)
        k = idx - qcol * ns
        hit = k < ns
        idx, k, row = idx[hit], k[hit], row[hit]
        qcol = qcol[hit]
        te = tan_el[row]
        # Linear refinement between the last sample above the ray and the first below.
        sk = s[k]
        km = np.maximum(k - 1, 0)
        skm = s[km]
        f1 = hs[idx] - (cz + sk * te)  # >= 0 (terrain at or above the ray)
        f0 = hs[idx - (k > 0)] - (cz + skm * te)  # < 0 when k > 0
        denom = f1 - f0
        frac = np.where(denom > 0, -f0 / np.where(denom > 0, denom, 1.0), 1.0)
        sh = skm + frac * (sk - skm)
        cos_e = np.cos(el)[row]
        r = sh / cos_e
        sigma = r * r * (disparity_sigma / (f_px * baseline))
        r += rng.standard_normal(r.size, dtype=np.float32) * sigma
        ok = (r > 0) & (r <= max_range)
        qcol, r, te, cos_e = qcol[ok], r[ok], te[ok], cos_e[ok]
        d = r * cos_e  # horizontal distance
        x = sa[qcol] * d
        y = ca[qcol] * d
        z = camera_height + d * te
        pts = np.empty((x.size, 3))
        pts[:, 0], pts[:, 1], pts[:, 2] = x, y, z
        return pts, np.asarray(albedo(x + px, y + py), dtype=np.float64).reshape(x.shape)

    nw = max(1, min(len(centres), os.cpu_count() or 1, workers))
    if nw == 1:
        results = [pointing(c, ss) for c, ss in zip(centres, seeds, strict=False)]
    else:
        with ThreadPoolExecutor(nw) as ex:
            results = list(ex.map(pointing, centres, seeds[:-1]))
    out_pts = [r[0] for r in results if r is not None]
    out_int = [r[1] for r in results if r is not None]
    rng = np.random.default_rng(seeds[-1])

    if not out_pts:
        return np.zeros((0, 3)), np.zeros(0, np.float32)
    pts = np.concatenate(out_pts)
    inten = np.concatenate(out_int)
    noise = rng.standard_normal(inten.size, dtype=np.float32) * np.float32(0.01)
    inten = np.clip(inten.astype(np.float32) + noise, 0, 1)
    if n_outliers and len(pts):
        pick = rng.choice(len(pts), size=min(n_outliers, len(pts)), replace=False)
        pts[pick, 2] += rng.uniform(0.3, 1.0, pick.size)
    return pts, inten


def _all_azimuths(centres: npt.ArrayLike, size_px: int, a0: float,
                  span: float) -> npt.NDArray[np.float64]:
    """Every column's azimuth (degrees from the heading) of every pointing."""
    cols = (np.arange(size_px) + 0.5 - size_px / 2) / size_px * FOV_DEG
    rel = (np.asarray(centres)[:, None] + cols[None, :]).ravel()
    return rel[(rel >= a0) & (rel <= a0 + span)]


class _TerrainGrids:
    """Height and albedo of a terrain on :data:`RINGS` grids around a rover, bilinear.

    Each ring's grid covers the bounding box of the march samples in that ring (all columns'
    azimuths ``az``, radians from north, at the ring's distances) plus two cells; a point is
    read from the grid of the ring its distance from the rover falls in.  Only the cells a
    read can touch are evaluated (:func:`ring_cells`: the ring's annulus and, for a partial
    panorama, its sector, both widened by two cells; about 40 % of a bounding box is outside
    them); the others are never read and hold 0.
    """

    def __init__(self, sample: Sampler, position: tuple[float, float],
                 s: npt.NDArray[np.float64], az: npt.NDArray[np.float64],
                 max_range: float) -> None:
        self.px, self.py = position
        self.outer = np.array([min(r, max_range + 1.0) for r, _ in RINGS])
        self.grids: list[tuple[float, float, float, Any, Any]] = []
        sa, ca = np.sin(az), np.cos(az)
        width = float(az.max() - az.min()) if az.size else 0.0
        sector = None if width >= 2 * np.pi - 1e-9 or not az.size else (float(az.min()), width)
        inner = 0.0
        for (_, cell), outer in zip(RINGS, self.outer, strict=True):
            d = np.array([inner, *s[(s > inner) & (s <= outer)], outer])
            xs, ys = np.outer(sa, d), np.outer(ca, d)
            pad = 2 * cell
            x0, x1 = xs.min() - pad, xs.max() + pad
            y0, y1 = ys.min() - pad, ys.max() + pad
            nx, ny = int(np.ceil((x1 - x0) / cell)) + 1, int(np.ceil((y1 - y0) / cell)) + 1
            gx = self.px + x0 + np.arange(nx) * cell
            gy = self.py + y1 - np.arange(ny) * cell
            mx, my = np.meshgrid(gx, gy)
            need = ring_cells(x0 + np.arange(nx) * cell, y1 - np.arange(ny) * cell, inner,
                              float(outer), cell, sector)
            hg, ag = np.zeros((ny, nx)), np.zeros((ny, nx))
            h, a = sample(mx[need], my[need])
            hg[need] = np.asarray(h, dtype=np.float64)
            ag[need] = np.asarray(a, dtype=np.float64)
            self.grids.append((self.px + x0, self.py + y1, cell, hg, ag))
            inner = outer

    def _read(self, x: npt.ArrayLike, y: npt.ArrayLike, which: int) -> npt.NDArray[np.float64]:
        xa, ya = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        xf, yf = xa.ravel(), ya.ravel()
        ring = np.searchsorted(self.outer, np.hypot(xf - self.px, yf - self.py), side="left")
        ring = np.minimum(ring, len(self.grids) - 1)
        out = np.empty(xf.size)
        for j in range(len(self.grids)):
            m = ring == j
            if m.any():
                out[m] = self.read_ring(j, xf[m], yf[m], which)
        return out.reshape(xa.shape)

    def read_ring(self, j: int, x: npt.NDArray[np.float64], y: npt.NDArray[np.float64],
                  which: int) -> npt.NDArray[np.float64]:
        """Bilinear values (0: height, 1: albedo) of ring ``j``'s grid at site points."""
        gx0, gy1, cell, hg, ag = self.grids[j]
        g = hg if which == 0 else ag
        ny, nx = g.shape
        c = np.clip((x - gx0) * (1.0 / cell), 0, nx - 1.000001)
        r = np.clip((gy1 - y) * (1.0 / cell), 0, ny - 1.000001)
        c0, r0 = c.astype(np.int64), r.astype(np.int64)
        fc, fr = c - c0, r - r0
        flat = g.ravel()
        i = r0 * nx + c0
        a00, a01 = flat.take(i), flat.take(i + 1)
        a10, a11 = flat.take(i + nx), flat.take(i + nx + 1)
        top = a00 + (a01 - a00) * fc
        return np.asarray(top + (a10 + (a11 - a10) * fc - top) * fr, dtype=np.float64)

    def march_heights(self, xs: npt.NDArray[np.float64], ys: npt.NDArray[np.float64],
                      s: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        """Heights at the march samples ``(ncol, ns)`` at distances ``s`` (sorted): each run
        of distances from its ring's grid, no per-point ring lookup."""
        out = np.empty(xs.shape)
        lo = 0
        for j, outer in enumerate(self.outer):
            hi = int(np.searchsorted(s, outer, side="right"))
            if hi > lo:
                out[:, lo:hi] = self.read_ring(j, xs[:, lo:hi].ravel(), ys[:, lo:hi].ravel(),
                                               0).reshape(xs.shape[0], hi - lo)
            lo = hi
        return out

    def height(self, x: npt.ArrayLike, y: npt.ArrayLike) -> npt.NDArray[np.float64]:
        return self._read(x, y, 0)

    def albedo(self, x: npt.ArrayLike, y: npt.ArrayLike) -> npt.NDArray[np.float64]:
        return self._read(x, y, 1)


def ring_cells(cx: npt.NDArray[np.float64], cy: npt.NDArray[np.float64], inner: float,
               outer: float, cell: float,
               sector: tuple[float, float] | None = None) -> npt.NDArray[np.bool_]:
    """Which cells of a ring's grid a bilinear read in the ring can touch: ``(ny, nx)`` bool.

    ``cx`` (nx) and ``cy`` (ny) are the grid's columns and rows in metres from the rover (x
    east, y north).  A point read from the ring is at a distance in ``[inner, outer]`` and,
    with ``sector = (lo, width)`` (radians clockwise from north), at an azimuth in
    ``[lo, lo + width]``; its bilinear corners are within ``sqrt(2) cell`` of it.  So a cell
    at distance ``D`` and azimuth ``theta = atan2(x, y)`` is needed when ``inner - 2 cell <= D
    <= outer + 2 cell`` and its azimuth is within ``asin(2 cell / D)`` of the sector (every
    azimuth when ``D <= 2 cell``).

    Examples
    --------
    >>> x, y = np.arange(-3.0, 4.0), np.arange(3.0, -4.0, -1.0)   # rows north to south
    >>> ring_cells(x, y, 2.0, 2.5, 0.1).astype(int)[3].tolist()   # the row through the rover
    [0, 1, 0, 0, 0, 1, 0]
    >>> ring_cells(x, y, 0.0, 5.0, 0.1, (0.0, np.pi / 2)).astype(int)[0].tolist()  # NE only
    [0, 0, 0, 1, 1, 1, 1]
    """
    dist = np.hypot(cx[None, :], cy[:, None])
    need: npt.NDArray[np.bool_] = (dist >= inner - 2 * cell) & (dist <= outer + 2 * cell)
    if sector is not None:
        lo, width = sector
        rel = (np.arctan2(cx[None, :], cy[:, None]) - lo) % (2 * np.pi)
        with np.errstate(divide="ignore"):
            pad = np.where(dist > 2 * cell, np.arcsin(np.minimum(2 * cell / dist, 1.0)), np.pi)
        need &= (rel <= width + pad) | (rel >= 2 * np.pi - pad)
    return need


def _deck_tangent(camera_height: float) -> Callable[[npt.NDArray[np.float64]], Any]:
    """``tan(elevation)`` below which a ray at a given azimuth (from the heading) hits the deck.

    The deck is a rectangle around the camera (:data:`DECK`); along azimuth ``a`` its edge is
    at horizontal distance ``d(a)``, and a ray of elevation ``e`` reaches the deck's plane at
    ``drop / -tan(e)``, inside the deck when ``tan(e) <= -drop / d(a)``.
    """
    back, front, left, right, deck_h = DECK
    drop = camera_height - deck_h

    def tangent(rel: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        c, sn = np.cos(rel), np.sin(rel)
        with np.errstate(divide="ignore"):
            da = np.where(c > 0, front / np.where(c > 0, c, 1), back / np.where(c < 0, c, -1))
            dc = np.where(sn > 0, right / np.where(sn > 0, sn, 1),
                          left / np.where(sn < 0, sn, -1))
        d = np.minimum(np.where(c == 0, np.inf, np.abs(da)), np.where(sn == 0, np.inf, np.abs(dc)))
        return -drop / d if drop > 0 else np.full(rel.shape, -np.inf)

    return tangent


def hemisphere_rocks(
    rocks: npt.ArrayLike, *, slope: tuple[float, float] = (0.0, 0.0),
) -> tuple[Field, Field]:
    """An analytic terrain: a plane ``z = sx x + sy y`` with hemispherical rocks.

    ``rocks`` is ``(k, 3)`` ``(x, y, radius)`` in site metres.  Returns ``(height, albedo)``:
    the height is the plane plus ``sqrt(R^2 - d^2)`` inside each rock (the highest rock wins);
    the albedo is 0.35 on the ground and 0.8 on rocks.  Each rock only looks at the points
    within its x range (one sort of the x coordinates per call).

    Examples
    --------
    >>> h, a = hemisphere_rocks([[1.0, 2.0, 0.5]])
    >>> float(h(np.array([1.0]), np.array([2.0]))[0]), float(a(np.array([0.0]), np.array([0.0]))[0])
    (0.5, 0.35)
    """
    rk = np.asarray(rocks, dtype=np.float64).reshape(-1, 3)
    sx, sy = slope

    def _rock(x: npt.NDArray[np.float64], y: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        xf, yf = np.ravel(x), np.ravel(y)
        bump = np.zeros(xf.shape)
        if len(rk) == 0 or xf.size == 0:
            return bump.reshape(np.shape(x))
        order = np.argsort(xf, kind="stable")  # each rock touches a contiguous run of x
        xs = xf[order]
        for rx, ry, rr in rk:
            a, b = np.searchsorted(xs, [rx - rr, rx + rr])
            if a == b:
                continue
            idx = order[a:b]
            d2 = (xf[idx] - rx) ** 2 + (yf[idx] - ry) ** 2
            bump[idx] = np.maximum(bump[idx], np.sqrt(np.maximum(rr * rr - d2, 0.0)))
        return bump.reshape(np.shape(x))

    def height(x: npt.ArrayLike, y: npt.ArrayLike) -> npt.NDArray[np.float64]:
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        return np.asarray(sx * x + sy * y + _rock(x, y), dtype=np.float64)

    def albedo(x: npt.ArrayLike, y: npt.ArrayLike) -> npt.NDArray[np.float64]:
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        return np.where(_rock(x, y) > 0, 0.8, 0.35)

    return height, albedo
