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

Coordinates: ``height`` and ``albedo`` take site metres (x east, y north); the returned points
are ``x east, y north, z up`` relative to the rover origin, which is on the ground at
``position`` (``z = 0`` is ``height(position)``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import numpy.typing as npt

from ..errors import InputError

__all__ = ["hemisphere_rocks", "synthesize_cloud"]

Field = Callable[[npt.NDArray[np.float64], npt.NDArray[np.float64]], Any]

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
) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float32]]:
    """A Navcam-like stereo point cloud around a rover at ``position`` (site metres).

    ``heading_deg`` is clockwise from north.  ``azimuth_range`` ``(a0, a1)`` (degrees from the
    heading, clockwise; default the full circle) limits the panorama.  Returns ``(points,
    intensity)``: ``(n, 3)`` rover-relative ENU metres and ``(n,)`` float32 albedo in [0, 1]
    (with 1 % noise).  Deterministic for a given ``seed``.

    Examples
    --------
    >>> flat = lambda x, y: np.zeros_like(x)
    >>> grey = lambda x, y: np.full_like(x, 0.5)
    >>> pts, inten = synthesize_cloud(flat, grey, (10.0, 5.0), 0.0, seed=1, size_px=64,
    ...                               n_outliers=0)
    >>> r = np.hypot(pts[:, 0], pts[:, 1])
    >>> bool(r.min() > 1.0), bool(r.max() <= 20.0), bool(abs(np.median(pts[:, 2])) < 0.01)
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
    out_pts, out_int = [], []
    for c in centres:
        rel = c + (np.arange(size_px) + 0.5 - size_px / 2) / size_px * FOV_DEG  # from heading
        keep_col = (rel >= a0) & (rel <= a0 + span)
        if not keep_col.any():
            continue
        rel = rel[keep_col]
        az = np.radians(heading_deg + rel)
        sa, ca = np.sin(az), np.cos(az)
        xs = px + s[None, :] * sa[:, None]
        ys = py + s[None, :] * ca[:, None]
        hs = np.asarray(height(xs, ys), dtype=np.float64).reshape(xs.shape)
        t = np.clip((hs - cz) / s[None, :], -1e3, 1e3)
        cm = np.maximum.accumulate(t, axis=1)
        ncol, ns = cm.shape
        off = np.arange(ncol, dtype=np.float64)[:, None] * 4e3
        idx = np.searchsorted((cm + off).ravel(), (tan_el[None, :] + off).ravel())
        k = idx.reshape(ncol, size_px) - np.arange(ncol)[:, None] * ns
        hit = k < ns
        col, row = np.nonzero(hit)
        k = k[col, row]
        te = tan_el[row]
        # Linear refinement between the last sample above the ray and the first below.
        f1 = hs[col, k] - (cz + s[k] * te)  # >= 0 (terrain at or above the ray)
        km = np.maximum(k - 1, 0)
        f0 = hs[col, km] - (cz + s[km] * te)  # < 0 when k > 0
        denom = f1 - f0
        frac = np.where((k > 0) & (denom > 0), -f0 / np.where(denom > 0, denom, 1.0), 1.0)
        sh = s[km] + frac * (s[k] - s[km])
        cos_e = np.cos(el[row])
        r = sh / cos_e
        blocked = _blocked(sh, te, rel[col], camera_height)
        sigma = r**2 * disparity_sigma / (f_px * baseline)
        r = r + rng.standard_normal(r.size) * sigma
        ok = ~blocked & (r > 0) & (r <= max_range)
        col, row, r, te = col[ok], row[ok], r[ok], te[ok]
        d = r * np.cos(el[row])  # horizontal distance
        x = sa[col] * d
        y = ca[col] * d
        z = camera_height + d * te
        out_pts.append(np.column_stack([x, y, z]))
        a = np.asarray(albedo(x + px, y + py), dtype=np.float64).reshape(x.shape)
        out_int.append(a)
    if not out_pts:
        return np.zeros((0, 3)), np.zeros(0, np.float32)
    pts = np.concatenate(out_pts)
    inten = np.concatenate(out_int)
    inten = np.clip(inten + rng.standard_normal(inten.size) * 0.01, 0, 1).astype(np.float32)
    if n_outliers and len(pts):
        pick = rng.choice(len(pts), size=min(n_outliers, len(pts)), replace=False)
        pts[pick, 2] += rng.uniform(0.3, 1.0, pick.size)
    return pts, inten


def _blocked(
    d_hit: npt.NDArray[np.float64], tan_el: npt.NDArray[np.float64],
    rel_az_deg: npt.NDArray[np.float64], camera_height: float,
) -> npt.NDArray[np.bool_]:
    """Rays that pass through the rover deck or the mast before reaching the ground."""
    back, front, left, right, deck_h = DECK
    drop = camera_height - deck_h  # camera above the deck
    down = tan_el < 0
    d_deck = np.where(down, drop / np.where(down, -tan_el, 1.0), np.inf)
    rel = np.radians(rel_az_deg)
    along, across = d_deck * np.cos(rel), d_deck * np.sin(rel)
    deck = down & (d_deck < d_hit) & (along >= back) & (along <= front) & \
        (across >= left) & (across <= right)
    behind = np.abs(((rel_az_deg - 180.0) + 180.0) % 360.0 - 180.0) < MAST_WEDGE_DEG / 2
    return deck | (behind & down)


def hemisphere_rocks(
    rocks: npt.ArrayLike, *, slope: tuple[float, float] = (0.0, 0.0),
) -> tuple[Field, Field]:
    """An analytic terrain: a plane ``z = sx x + sy y`` with hemispherical rocks.

    ``rocks`` is ``(k, 3)`` ``(x, y, radius)`` in site metres.  Returns ``(height, albedo)``:
    the height is the plane plus ``sqrt(R^2 - d^2)`` inside each rock (the highest rock wins);
    the albedo is 0.35 on the ground and 0.8 on rocks.

    Examples
    --------
    >>> h, a = hemisphere_rocks([[1.0, 2.0, 0.5]])
    >>> float(h(np.array([1.0]), np.array([2.0]))[0]), float(a(np.array([0.0]), np.array([0.0]))[0])
    (0.5, 0.35)
    """
    rk = np.asarray(rocks, dtype=np.float64).reshape(-1, 3)
    sx, sy = slope

    def _rock(x: npt.NDArray[np.float64], y: npt.NDArray[np.float64]) -> npt.NDArray[np.float64]:
        bump = np.zeros(np.shape(x))
        for rx, ry, rr in rk:
            d2 = (x - rx) ** 2 + (y - ry) ** 2
            np.maximum(bump, np.sqrt(np.maximum(rr * rr - d2, 0.0)), out=bump)
        return bump

    def height(x: Any, y: Any) -> npt.NDArray[np.float64]:
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        return sx * x + sy * y + _rock(x, y)

    def albedo(x: Any, y: Any) -> npt.NDArray[np.float64]:
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        return np.where(_rock(x, y) > 0, 0.8, 0.35)

    return height, albedo
