"""A procedural Mars terrain: the demo site's ground truth.

The surface is a sum of independent components, each a pure function of the site position
(site metres, x east, y north, z up) and the seed::

    z(x, y) = U(x, y) + F(x, y) + C(x, y) + m(x, y) P(x, y) + K(x, y)

* ``U``: large-scale undulation, a fractal (power spectral density ``Phi(k) ~ k^-(2 + 2H)``,
  Hurst exponent ``H = 0.6``) synthesised by FFT on three band-limited lattices: a coarse
  periodic grid evaluated as a cubic B-spline (wavelengths above ~5 m), a 0.25 m periodic
  lattice (0.5-5 m) and a rotated 2 cm periodic lattice (6-50 cm) for the roughness Navcam
  resolves.  The two coarser bands are summed on a canonical 0.25 m lattice and interpolated
  bilinearly, so evaluating a dense patch costs a few array gathers per point.
* ``C``: craters with a power-law size distribution (cumulative ``N(>D) ~ D^-2``), each a bowl
  ``-d + (d + h) rho^p`` inside the rim (``rho = r / R``), a raised rim of height ``h`` and an
  ejecta blanket ``h rho^-3`` fading to zero at ``3 R``; depth and rim height scale with the
  diameter and a per-crater freshness (``d = D (0.05 + 0.15 f)``, ``h = D (0.01 + 0.035 f)``).
* ``P``: aeolian ripples, a warped periodic profile (crest-to-crest ~3.5 m), with an amplitude
  ``m`` that is large in the troughs of the undulation and on crater floors.
* ``K``: rocks, half-ellipsoids of 0.1-1.5 m with a power-law size distribution (cumulative
  ``N(>D) ~ D^-2.5``), generated per grid cell from a counter-based hash of (seed, cell) so
  that no rock list is ever stored; a point only looks at the rocks of its own cell (rocks
  never cross their cell's border).  Rock density rises on crater rims (ejecta blocks).

The albedo is built from the same components: low-frequency dust patches, bright ripple
crests, dusty crater floors, bright outcrop on fresh crater rims and per-rock albedo.

This is the orbital basemap (paper section I: HiRISE at 0.25 m/pixel) and the Navcam point
clouds' ground truth (section III.A: 2 cm height maps), so it must resolve rocks at 1-2 cm.

Examples
--------
>>> t = Terrain(seed=1, extent_m=256.0)
>>> z = t.height(np.array([0.0, 10.0]), np.array([0.0, -5.0]))
>>> z.shape, bool(np.isfinite(z).all())
((2,), True)
>>> bool(np.array_equal(z, Terrain(seed=1, extent_m=256.0).height([0.0, 10.0], [0.0, -5.0])))
True
>>> a = t.albedo([0.0], [0.0])
>>> bool(0.0 <= a[0] <= 1.0)
True
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ..types import FloatArray

HURST = 0.6
"""Hurst exponent of the fractal undulation (PSD ~ k^-(2+2H))."""

RMS_1KM = 1.5
"""RMS height (m) of the undulation at wavelengths up to 1 km (Meridiani is flat)."""

LATTICE_M = 0.25
"""Spacing of the canonical lattice the smooth components are interpolated from."""

FINE_M = 0.02
"""Spacing of the fine roughness lattice (Navcam's 2 cm height-map pixel)."""

CHUNK = 1 << 18
"""Points evaluated at once (memory stays ~ a few hundred MB whatever the input size)."""

_WORKERS = min(8, os.cpu_count() or 1)
"""Threads a large evaluation is spread over (:func:`set_threads`)."""


def set_threads(n: int) -> None:
    """Evaluate large point sets on ``n`` threads (default: the CPU count, at most 8); 1 in
    a worker process of a pool that already runs one process per core.  The values do not
    depend on it."""
    global _WORKERS
    _WORKERS = max(1, int(n))


# -- counter-based hashing ---------------------------------------------------------------------
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLD = np.uint64(0x9E3779B97F4A7C15)


def _mix(h: np.ndarray) -> np.ndarray:
    """The splitmix64 finaliser, elementwise over a uint64 array (wraps modulo 2**64)."""
    h = h ^ (h >> np.uint64(30))
    h = h * _M1
    h = h ^ (h >> np.uint64(27))
    h = h * _M2
    out: np.ndarray = h ^ (h >> np.uint64(31))
    return out


def hash_uniform(*keys: Any) -> FloatArray:
    """Uniform [0, 1) numbers that are a pure function of integer keys (broadcast together).

    ``u = splitmix64(... splitmix64(k0 + gold) ^ k1 ...) / 2**64``: the same keys always give
    the same number, on any platform; different keys give independent-looking numbers.

    Examples
    --------
    >>> u = hash_uniform(7, np.arange(3), 2)
    >>> bool(np.array_equal(u, hash_uniform(7, np.arange(3), 2)))
    True
    >>> bool(((u >= 0) & (u < 1)).all())
    True
    """
    arrs = np.broadcast_arrays(*[np.atleast_1d(np.asarray(k, dtype=np.int64)) for k in keys])
    h = np.full(arrs[0].shape, 0x243F6A8885A308D3, dtype=np.uint64)
    for a in arrs:
        h = _mix(h ^ (a.astype(np.uint64) + _GOLD))
    return (h >> np.uint64(11)).astype(np.float64) * (1.0 / 9007199254740992.0)


# -- fractal lattices --------------------------------------------------------------------------
def fractal_band(
    rng: np.random.Generator, n: int, spacing: float, lam_lo: float, lam_hi: float,
    rms: float, *, hurst: float = HURST,
) -> FloatArray:
    """A periodic ``n x n`` fractal field (spacing in m) with wavelengths in [lam_lo, lam_hi].

    Random phases with amplitudes ``|A(k)| ~ k^-(1 + H)`` (PSD ``k^-(2 + 2H)``), zero outside
    the band, inverse FFT, scaled to the requested ``rms``.

    Examples
    --------
    >>> f = fractal_band(np.random.default_rng(0), 64, 1.0, 4.0, 64.0, 2.0)
    >>> f.shape, round(float(f.std()), 6)
    ((64, 64), 2.0)
    """
    k = np.fft.fftfreq(n, d=spacing)
    kx, ky = np.meshgrid(np.fft.rfftfreq(n, d=spacing), k)
    kk = np.hypot(kx, ky)
    band = (kk >= 1.0 / lam_hi) & (kk <= 1.0 / lam_lo) & (kk > 0)
    amp = np.zeros_like(kk)
    amp[band] = kk[band] ** (-(1.0 + hurst))
    spec = amp * np.exp(2j * np.pi * rng.random(kk.shape)) * rng.standard_normal(kk.shape)
    f = np.fft.irfft2(spec, s=(n, n))
    s = f.std()
    return f * (rms / s) if s > 0 else f


def band_rms(lam_lo: float, lam_hi: float, *, hurst: float = HURST) -> float:
    """RMS of the fractal over wavelengths [lam_lo, lam_hi], with ``RMS_1KM`` over [lam_lo, 1 km].

    For ``PSD = c k^-(2+2H)`` the variance over a band is ``(pi c / H)(k_lo^-2H - k_hi^-2H)``;
    the constant ``c`` cancels in the ratio to the 1 km reference band (lower limit 1 cm).

    Examples
    --------
    >>> round(band_rms(0.01, 1000.0), 6)
    1.5
    """

    def v(lo: float, hi: float) -> float:  # variance ~ lam_hi^2H - lam_lo^2H
        return float(hi ** (2 * hurst) - lo ** (2 * hurst))

    return RMS_1KM * math.sqrt(max(v(lam_lo, lam_hi), 0.0) / v(0.01, 1000.0))


def _bspline_weights(t: FloatArray) -> tuple[FloatArray, ...]:
    """Cubic B-spline weights of the 4 taps ``i-1 .. i+2`` at fraction ``t`` in [0, 1)."""
    t2 = t * t
    t3 = t2 * t
    return ((1 - t) ** 3 / 6, (3 * t3 - 6 * t2 + 4) / 6, (-3 * t3 + 3 * t2 + 3 * t + 1) / 6,
            t3 / 6)


def _spline_prefilter(a: FloatArray) -> FloatArray:
    """Periodic cubic B-spline coefficients of ``a`` (exact, by FFT)."""
    n0, n1 = a.shape
    # B-spline samples at integers: (1/6, 4/6, 1/6) -> transfer 2/3 + cos(w)/3
    w0 = 2 / 3 + np.cos(2 * np.pi * np.fft.fftfreq(n0)) / 3
    w1 = 2 / 3 + np.cos(2 * np.pi * np.fft.rfftfreq(n1)) / 3
    return np.fft.irfft2(np.fft.rfft2(a) / (w0[:, None] * w1[None, :]), s=a.shape)


def _interp_matrix(u: FloatArray, n: int) -> tuple[FloatArray, np.ndarray]:
    """Dense cubic B-spline interpolation matrix from a periodic grid of ``n`` to positions u.

    Returns ``(W, cols)``: ``value = W @ coef[cols]`` along one axis.
    """
    iu = np.floor(u).astype(np.int64)
    lo = int(iu.min()) - 1
    hi = int(iu.max()) + 2
    w = np.zeros((u.size, hi - lo + 1))
    rows = np.arange(u.size)
    for k, wk in enumerate(_bspline_weights(u - iu)):
        w[rows, iu - 1 + k - lo] = wk
    return w, np.arange(lo, hi + 1) % n


@dataclass(frozen=True)
class _Channels:
    """Smooth channels sampled on the canonical lattice: height, albedo, warp, trough."""

    coarse: FloatArray  # (Nb, Nb, 4) B-spline coefficients of the coarse bands
    coarse_x0: float
    coarse_dx: float
    medium: FloatArray  # (Pm, Pm, 2) 0.25 m lattice: height, albedo
    fine: FloatArray  # (2, Pf, Pf) 2 cm lattice: height, albedo

    def lattice(self, i0: int, i1: int, j0: int, j1: int) -> FloatArray:
        """Channel values (j1-j0+1, i1-i0+1, 4) at lattice nodes x = i s, y = j s."""
        xs = np.arange(i0, i1 + 1) * LATTICE_M
        ys = np.arange(j0, j1 + 1) * LATTICE_M
        nb = self.coarse.shape[0]
        wx, cx = _interp_matrix(np.asarray((xs - self.coarse_x0) / self.coarse_dx, float), nb)
        wy, cy = _interp_matrix(np.asarray((ys - self.coarse_x0) / self.coarse_dx, float), nb)
        sub = self.coarse[np.ix_(cy, cx)]
        out = np.empty((ys.size, xs.size, 4))
        for c in range(4):
            out[:, :, c] = wy @ sub[:, :, c] @ wx.T
        pm = self.medium.shape[0]
        mi = np.arange(i0, i1 + 1) % pm
        mj = np.arange(j0, j1 + 1) % pm
        out[:, :, :2] += self.medium[np.ix_(mj, mi)]
        return out

    def grid(self, ii: np.ndarray, jj: np.ndarray) -> FloatArray:
        """Channel values (jj.size, ii.size, 4) at the lattice nodes ``ii x jj`` (1-D arrays).

        The cubic B-spline is separable: 4 taps along x on the coarse rows that the nodes
        need, then 4 taps along y, ``sum_a wv_a(j) sum_b wu_b(i) c[iv_j - 1 + a, iu_i - 1 + b]``
        (the same sum as :meth:`nodes`, for a grid of nodes at ``O(4 (rows + nodes))``).
        """
        nb = self.coarse.shape[0]
        u = (ii * LATTICE_M - self.coarse_x0) / self.coarse_dx
        v = (jj * LATTICE_M - self.coarse_x0) / self.coarse_dx
        iu = np.floor(u).astype(np.int64)
        iv = np.floor(v).astype(np.int64)
        wu = _bspline_weights(u - iu)
        wv = _bspline_weights(v - iv)
        rows = np.unique(np.concatenate([(iv - 1 + a) % nb for a in range(4)]))
        sub = self.coarse[rows]  # (r, nb, 4)
        tmp = np.zeros((rows.size, ii.size, 4))
        for b in range(4):
            tmp += wu[b][None, :, None] * sub[:, (iu - 1 + b) % nb]
        out = np.zeros((jj.size, ii.size, 4))
        for a in range(4):
            out += wv[a][:, None, None] * tmp[np.searchsorted(rows, (iv - 1 + a) % nb)]
        pm = self.medium.shape[0]
        out[:, :, :2] += self.medium[np.ix_(jj % pm, ii % pm)]
        return out

    def nodes(self, i: np.ndarray, j: np.ndarray) -> FloatArray:
        """Channel values (n, 4) at scattered lattice nodes (i, j)."""
        nb = self.coarse.shape[0]
        flat = self.coarse.reshape(nb * nb, 4)
        u = (i * LATTICE_M - self.coarse_x0) / self.coarse_dx
        v = (j * LATTICE_M - self.coarse_x0) / self.coarse_dx
        iu = np.floor(u).astype(np.int64)
        iv = np.floor(v).astype(np.int64)
        wu = _bspline_weights(u - iu)
        wv = _bspline_weights(v - iv)
        out = np.zeros((i.size, 4))
        for a in range(4):
            rows = ((iv - 1 + a) % nb) * nb
            for b in range(4):
                out += (wv[a] * wu[b])[:, None] * flat[rows + (iu - 1 + b) % nb]
        pm = self.medium.shape[0]
        out[:, :2] += self.medium.reshape(pm * pm, 2)[(j % pm) * pm + i % pm]
        return out


def _smoothstep(t: FloatArray) -> FloatArray:
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3 - 2 * t)


# -- discs (craters) and their spatial index ---------------------------------------------------
class DiskIndex:
    """A uniform grid over discs: which discs can touch a point, without a loop over discs.

    Each disc (centre, radius) is registered in every cell its bounding square overlaps
    (compressed sparse rows: cell -> disc indices).  ``pairs(x, y)`` expands each point into
    (point, disc) pairs for the discs registered in its cell, so the work is proportional to
    the number of pairs, not to points x discs.

    Examples
    --------
    >>> ix = DiskIndex(np.array([0.0, 10.0]), np.array([0.0, 0.0]), np.array([1.0, 2.0]), 4.0)
    >>> p, d = ix.pairs(np.array([0.5, 10.5, 50.0]), np.array([0.0, 0.0, 0.0]))
    >>> p.tolist(), d.tolist()
    ([0, 1], [0, 1])
    """

    def __init__(self, cx: FloatArray, cy: FloatArray, radius: FloatArray, cell: float) -> None:
        self.cell = float(cell)
        n = cx.size
        if n == 0:
            self.x0 = self.y0 = 0.0
            self.nx = self.ny = 1
            self.offsets = np.zeros(2, dtype=np.int64)
            self.items = np.zeros(0, dtype=np.int64)
            return
        self.x0 = float((cx - radius).min()) - cell
        self.y0 = float((cy - radius).min()) - cell
        self.nx = math.ceil((float((cx + radius).max()) - self.x0) / cell) + 2
        self.ny = math.ceil((float((cy + radius).max()) - self.y0) / cell) + 2
        ia = np.floor((cx - radius - self.x0) / cell).astype(np.int64)
        ib = np.floor((cx + radius - self.x0) / cell).astype(np.int64)
        ja = np.floor((cy - radius - self.y0) / cell).astype(np.int64)
        jb = np.floor((cy + radius - self.y0) / cell).astype(np.int64)
        wi = ib - ia + 1
        wj = jb - ja + 1
        cnt = wi * wj
        disc = np.repeat(np.arange(n), cnt)
        k = np.arange(cnt.sum()) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        ci = ia[disc] + k % wi[disc]
        cj = ja[disc] + k // wi[disc]
        cid = cj * self.nx + ci
        order = np.argsort(cid, kind="stable")
        self.items = disc[order]
        self.offsets = np.zeros(self.nx * self.ny + 1, dtype=np.int64)
        np.cumsum(np.bincount(cid, minlength=self.nx * self.ny), out=self.offsets[1:])

    def pairs(self, x: FloatArray, y: FloatArray) -> tuple[np.ndarray, np.ndarray]:
        """(point index, disc index) for every disc registered in each point's cell."""
        ci = np.floor((x - self.x0) / self.cell).astype(np.int64)
        cj = np.floor((y - self.y0) / self.cell).astype(np.int64)
        ok = (ci >= 0) & (ci < self.nx) & (cj >= 0) & (cj < self.ny)
        cid = np.where(ok, cj * self.nx + ci, 0)
        start = self.offsets[cid]
        cnt = np.where(ok, self.offsets[cid + 1] - start, 0)
        total = int(cnt.sum())
        if total == 0:
            return np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
        pt = np.repeat(np.arange(x.size), cnt)
        k = np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt)
        return pt, self.items[start[pt] + k]


# -- the terrain -------------------------------------------------------------------------------
NAMED_CRATERS: tuple[tuple[str, float, float, float, float], ...] = (
    # name, x, y (site m for a 2048 m site), diameter (m), freshness
    ("Eagle", -15.0, 12.0, 22.0, 0.9),
    ("Fram", 110.0, -140.0, 8.0, 1.0),
    ("Endurance", 420.0, -380.0, 130.0, 0.8),
    ("Argo", 600.0, -640.0, 30.0, 0.7),
    ("Beagle", 720.0, -150.0, 35.0, 0.8),
    ("Vostok", -260.0, -520.0, 45.0, 0.3),
    ("Erebus", -650.0, -330.0, 280.0, 0.15),
    ("Emma", 300.0, 560.0, 40.0, 0.6),
    ("Naturaliste", 160.0, 210.0, 18.0, 0.9),
    ("Victoria", -520.0, 500.0, 480.0, 0.5),
)
"""The named craters (positions and sizes scale with the site extent below 2048 m)."""

REFERENCE_EXTENT = 2048.0


class Terrain:
    """The demo site's ground truth: ``height(x, y)`` and ``albedo(x, y)``, pure in the seed.

    ``extent_m`` is the side of the square site (centred on (0, 0)) that the craters, rocks and
    named features populate; outside it the undulation and ripples continue but there are no
    craters.  Every method accepts arrays of any shape (or scalars) and returns the same shape.
    """

    def __init__(self, seed: int, extent_m: float) -> None:
        if not (extent_m > 0 and math.isfinite(extent_m)):
            raise InputError(f"terrain extent must be positive, got {extent_m}")
        self.seed = int(seed)
        self.extent_m = float(extent_m)
        self.scale = min(1.0, self.extent_m / REFERENCE_EXTENT)
        rng = np.random.default_rng([self.seed, 1])
        # coarse periodic grid: wavelengths from ~4 grid steps up to 1 km
        nb = 1024 if self.extent_m <= 2048 else 2048
        dx = max(2.0, 1.25 * self.extent_m / nb)
        lam_c = 4 * dx
        period = nb * dx
        hi = min(1000.0, period)
        height = fractal_band(rng, nb, dx, lam_c, hi, band_rms(lam_c, hi))
        mid = fractal_band(rng, nb, dx, max(lam_c, 15.0), max(lam_c * 2, 150.0), 1.0)
        albedo = fractal_band(rng, nb, dx, lam_c, min(period, 400.0), 1.0, hurst=0.3)
        warp = fractal_band(rng, nb, dx, max(lam_c, 12.0), min(period, 200.0), 1.0, hurst=0.5)
        coarse = np.stack([_spline_prefilter(c) for c in (height, albedo, warp, mid)], axis=-1)
        pm = 1024
        medium = np.stack([
            fractal_band(rng, pm, LATTICE_M, 0.5, lam_c, band_rms(0.5, lam_c)),
            fractal_band(rng, pm, LATTICE_M, 0.5, lam_c, 1.0, hurst=0.3),
        ], axis=-1)
        pf = 512
        fine = np.stack([
            fractal_band(rng, pf, FINE_M, 0.06, 0.5, 0.6 * band_rms(0.06, 0.5)),
            fractal_band(rng, pf, FINE_M, 0.06, 0.5, 1.0, hurst=0.2),
        ])
        self._ch = _Channels(coarse, -period / 2, dx, medium, fine)
        self._fine_rows = np.ascontiguousarray(fine.reshape(2, -1))  # (2, Pf * Pf)
        self._fine_rot = 0.37 + 0.2 * rng.random()
        self._ripple_lambda = 3.2 + 0.8 * rng.random()
        self._ripple_dir = math.radians(80.0 + 20.0 * rng.random())  # wave vector azimuth
        self._make_craters(rng)

    # -- craters ---------------------------------------------------------------------------
    def _make_craters(self, rng: np.random.Generator) -> None:
        half = self.extent_m / 2
        area = self.extent_m**2
        dmin, dmax = 1.0, 250.0 * self.scale + 1.0
        # cumulative N(>D) = rho A D^-2 with N(>100 m) ~ 1.5 per 4.2 km^2
        rho = 1.5 * 100.0**2 / REFERENCE_EXTENT**2
        n = int(rng.poisson(rho * area * (dmin**-2 - dmax**-2)))
        u = rng.random(n)
        d = (dmin**-2 - u * (dmin**-2 - dmax**-2)) ** -0.5
        cx = rng.uniform(-half, half, n)
        cy = rng.uniform(-half, half, n)
        fresh = rng.random(n) ** 1.5 * 0.9 + 0.1
        named = [(nm, x * self.scale, y * self.scale, dd * self.scale, f)
                 for nm, x, y, dd, f in NAMED_CRATERS]
        keep = np.ones(n, dtype=bool)
        for _, x, y, dd, _f in named:
            r = np.hypot(cx - x, cy - y)
            keep &= ~((d > 2.0) & (r < 1.2 * (d / 2 + dd / 2)))
            keep &= ~((r < 0.9 * dd / 2 + d / 2) & (dd > 100 * self.scale) & (d > 0.15 * dd))
        # keep the landing site (the traverse start) free of large random craters
        keep &= ~((d > 3.0) & (np.hypot(cx, cy) < d + 20 * self.scale))
        cx, cy, d, fresh = cx[keep], cy[keep], d[keep], fresh[keep]
        self.named_craters: list[dict[str, Any]] = [
            {"name": nm, "x": x, "y": y, "diameter": dd, "freshness": f}
            for nm, x, y, dd, f in named
        ]
        self.crater_x = np.concatenate([cx, [c["x"] for c in self.named_craters]])
        self.crater_y = np.concatenate([cy, [c["y"] for c in self.named_craters]])
        self.crater_d = np.concatenate([d, [c["diameter"] for c in self.named_craters]])
        self.crater_fresh = np.concatenate([fresh, [c["freshness"] for c in self.named_craters]])
        r = self.crater_d / 2
        self._crater_index = DiskIndex(self.crater_x, self.crater_y, 3 * r, 8.0)
        big = self.crater_d > 8.0
        self._big = np.flatnonzero(big)
        self._big_index = DiskIndex(self.crater_x[big], self.crater_y[big], 2.5 * r[big], 16.0)

    @property
    def craters(self) -> dict[str, FloatArray]:
        """All craters: arrays ``x``, ``y``, ``diameter``, ``freshness`` (named ones last)."""
        return {"x": self.crater_x, "y": self.crater_y, "diameter": self.crater_d,
                "freshness": self.crater_fresh}

    def _crater_terms(self, x: FloatArray, y: FloatArray) -> tuple[Any, ...]:
        """Crater height, floor-ness, rim-outcrop-ness and ejecta-ness at points."""
        n = x.size
        p, c = self._crater_index.pairs(x, y)
        if p.size == 0:
            z = np.zeros(n)
            return z, z, z
        rad = self.crater_d[c] / 2
        rho = np.hypot(x[p] - self.crater_x[c], y[p] - self.crater_y[c]) / rad
        sel = rho < 3.0
        p, c, rho, rad = p[sel], c[sel], rho[sel], rad[sel]
        f = self.crater_fresh[c]
        dia = 2 * rad
        depth = dia * (0.05 + 0.15 * f)
        rim = dia * (0.01 + 0.035 * f)
        z = np.empty(rho.size)
        ins = rho < 1.0
        ri = np.maximum(rho[ins], 1e-9)
        z[ins] = -depth[ins] + (depth[ins] + rim[ins]) * np.exp(
            (2.0 + 2.0 * (1.0 - f[ins])) * np.log(ri))
        out = ~ins
        ro = rho[out]
        z[out] = rim[out] / (ro * ro * ro) * _smoothstep(3.0 - ro)
        zsum = np.bincount(p, z, n)
        fl = (dia > 6.0) & (rho < 0.8)
        floor = np.minimum(np.bincount(p[fl], _smoothstep((0.8 - rho[fl]) / 0.3), n), 1.0)
        oc = (dia > 10.0) & (np.abs(rho - 1.0) < 0.4)
        outcrop = np.minimum(np.bincount(
            p[oc], f[oc] * np.exp(-(((rho[oc] - 1.0) / 0.12) ** 2)), n), 1.0)
        return zsum, floor, outcrop

    def _rock_density(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Rock density multiplier: 1 on the plains, up to ~7 on fresh crater rims."""
        n = x.size
        p, k = self._big_index.pairs(x, y)
        if p.size == 0:
            return np.ones(n)
        c = self._big[k]
        rho = np.hypot(x[p] - self.crater_x[c], y[p] - self.crater_y[c]) / (self.crater_d[c] / 2)
        w = self.crater_fresh[c] * np.exp(-(((rho - 1.1) / 0.4) ** 2))
        return 1.0 + 6.0 * np.minimum(np.bincount(p, w, n), 1.0)

    # -- rocks -----------------------------------------------------------------------------
    _ROCK_LEVELS = (
        # level key, cell (m), slots, mean per cell, dmin, dmax
        (1, 2.0, 6, 0.35, 0.10, 0.50),
        (2, 8.0, 6, 0.30, 0.50, 1.50),
    )

    def _rocks_of_cells(self, level: tuple[Any, ...], ci: np.ndarray, cj: np.ndarray
                        ) -> dict[str, np.ndarray]:
        """The rocks of grid cells (ci, cj) of one level: arrays over rocks, ``cell`` = index."""
        key, cell, slots, lam, dmin, dmax = level
        nc = ci.size
        s = np.arange(slots)
        ci2 = np.repeat(ci, slots)
        cj2 = np.repeat(cj, slots)
        s2 = np.tile(s, nc)

        def u(param: int) -> FloatArray:
            return hash_uniform(self.seed, key, ci2, cj2, s2, param)

        mult = self._rock_density((ci + 0.5) * cell, (cj + 0.5) * cell)
        half = self.extent_m / 2
        inside = (np.abs((ci + 0.5) * cell) < half) & (np.abs((cj + 0.5) * cell) < half)
        p = np.minimum(lam * mult * inside / slots, 1.0)
        exists = u(0) < np.repeat(p, slots)
        idx = np.flatnonzero(exists)
        uu = {k: u(k)[idx] for k in range(1, 8)}
        alpha = 2.5
        dia = dmin * (1 - uu[1] * (1 - (dmin / dmax) ** alpha)) ** (-1 / alpha)
        a = dia / 2
        b = a * (0.6 + 0.4 * uu[2])
        h = a * (0.5 + 0.4 * uu[3])
        ang = np.pi * uu[4]
        margin = a + 0.01
        span = np.maximum(cell - 2 * margin, 0.0)
        x = ci2[idx] * cell + margin + uu[5] * span
        y = cj2[idx] * cell + margin + uu[6] * span
        alb = 0.25 + 0.5 * uu[7]
        return {"x": x, "y": y, "a": a, "b": b, "h": h, "angle": ang, "albedo": alb,
                "cell": idx // slots}

    def _rock_terms(self, x: FloatArray, y: FloatArray) -> tuple[FloatArray, FloatArray,
                                                                 FloatArray]:
        """Summed rock height, rock coverage weight and weighted rock albedo at points."""
        n = x.size
        zr = np.zeros(n)
        wr = np.zeros(n)
        ar = np.zeros(n)
        for level in self._ROCK_LEVELS:
            cell = level[1]
            ci = np.floor(x / cell).astype(np.int64)
            cj = np.floor(y / cell).astype(np.int64)
            i0, i1, j0, j1 = int(ci.min()), int(ci.max()), int(cj.min()), int(cj.max())
            nbox = (i1 - i0 + 1) * (j1 - j0 + 1)
            if nbox <= max(4 * n, 1024):
                gi, gj = np.meshgrid(np.arange(i0, i1 + 1), np.arange(j0, j1 + 1))
                ui, uj = gi.ravel(), gj.ravel()
                inv = (cj - j0) * (i1 - i0 + 1) + (ci - i0)
            else:
                cid = (cj << 32) + (ci & 0xFFFFFFFF)
                uniq, inv = np.unique(cid, return_inverse=True)
                uj = uniq >> 32
                ui = ((uniq & 0xFFFFFFFF) ^ 0x80000000) - 0x80000000
            rk = self._rocks_of_cells(level, ui, uj)
            if rk["x"].size == 0:
                continue
            counts = np.bincount(rk["cell"], minlength=ui.size)
            offs = np.concatenate([[0], np.cumsum(counts)])
            cnt = counts[inv]
            total = int(cnt.sum())
            if total == 0:
                continue
            pt = np.repeat(np.arange(n), cnt)
            k = np.arange(total) - np.repeat(np.cumsum(cnt) - cnt, cnt)
            r = offs[inv[pt]] + k
            dx = x[pt] - rk["x"][r]
            dy = y[pt] - rk["y"][r]
            near = (np.abs(dx) < rk["a"][r]) & (np.abs(dy) < rk["a"][r])
            pt, r, dx, dy = pt[near], r[near], dx[near], dy[near]
            ca, sa = np.cos(rk["angle"][r]), np.sin(rk["angle"][r])
            q = ((dx * ca + dy * sa) / rk["a"][r]) ** 2 + ((dy * ca - dx * sa) / rk["b"][r]) ** 2
            hit = q < 1.0
            pt, r, q = pt[hit], r[hit], q[hit]
            zr += np.bincount(pt, rk["h"][r] * np.sqrt(1.0 - q), n)
            w = _smoothstep((1.0 - q) / 0.15)
            wr += np.bincount(pt, w, n)
            ar += np.bincount(pt, w * rk["albedo"][r], n)
        return zr, wr, ar

    def rocks_in(self, xmin: float, ymin: float, xmax: float, ymax: float
                 ) -> dict[str, FloatArray]:
        """Rocks whose centres lie in the box: arrays ``x, y, a, b, h, angle, albedo``.

        ``a``/``b`` are the horizontal semi-axes (m), ``h`` the height above the ground, ``angle``
        the rotation of ``a`` from the x axis (radians).
        """
        out: dict[str, list[np.ndarray]] = {}
        for level in self._ROCK_LEVELS:
            cell = level[1]
            i = np.arange(math.floor(xmin / cell), math.floor(xmax / cell) + 1)
            j = np.arange(math.floor(ymin / cell), math.floor(ymax / cell) + 1)
            gi, gj = np.meshgrid(i, j)
            rk = self._rocks_of_cells(level, gi.ravel(), gj.ravel())
            sel = (rk["x"] >= xmin) & (rk["x"] <= xmax) & (rk["y"] >= ymin) & (rk["y"] <= ymax)
            for k, v in rk.items():
                if k != "cell":
                    out.setdefault(k, []).append(v[sel])
        return {k: np.concatenate(v) for k, v in out.items()}

    # -- evaluation ------------------------------------------------------------------------
    def _smooth_channels(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """The 4 smooth channels, bilinear on the canonical lattice, at points."""
        u = x / LATTICE_M
        v = y / LATTICE_M
        iu = np.floor(u).astype(np.int64)
        iv = np.floor(v).astype(np.int64)
        fu = u - iu
        fv = v - iv
        i0, i1, j0, j1 = int(iu.min()), int(iu.max()) + 1, int(iv.min()), int(iv.max()) + 1
        nbox = (i1 - i0 + 1) * (j1 - j0 + 1)
        cap = min(max(32 * x.size, 4096), 1 << 22)
        ui = uj = np.zeros(0, dtype=np.int64)
        if nbox > min(4 * x.size, cap):
            # points sparser than the lattice (a DEM or preview grid): only the node columns
            # and rows they use, when those form a small grid
            ui, ia, ib = _used(iu, i0, i1)
            uj, ja, jb = _used(iv, j0, j1)
        if ui.size and ui.size * uj.size <= min(nbox, cap) // 2:
            lat = self._ch.grid(ui, uj).reshape(-1, 4)
            w = ui.size
            ja, jb = ja * w, jb * w
            k00, k10, k01, k11 = ja + ia, ja + ib, jb + ia, jb + ib
        elif nbox <= cap:
            lat = self._ch.lattice(i0, i1, j0, j1).reshape(-1, 4)
            w = i1 - i0 + 1
            k00 = (iv - j0) * w + (iu - i0)
            k10, k01, k11 = k00 + 1, k00 + w, k00 + w + 1
        else:
            n = x.size
            lat = self._ch.nodes(np.concatenate([iu, iu + 1, iu, iu + 1]),
                                 np.concatenate([iv, iv, iv + 1, iv + 1]))
            k00 = np.arange(n)
            k10, k01, k11 = k00 + n, k00 + 2 * n, k00 + 3 * n
        return _bilinear(np.ascontiguousarray(lat.T), k00, k10, k01, k11, fu, fv)

    def _fine(self, x: FloatArray, y: FloatArray) -> FloatArray:
        """Fine roughness channels (height, albedo): bilinear on the rotated 2 cm lattice."""
        c, s = math.cos(self._fine_rot), math.sin(self._fine_rot)
        u = (x * c + y * s) / FINE_M
        v = (y * c - x * s) / FINE_M
        iu = np.floor(u).astype(np.int64)
        iv = np.floor(v).astype(np.int64)
        fu = u - iu
        fv = v - iv
        pf = self._ch.fine.shape[1]  # a power of two
        m = pf - 1
        i0, i1 = iu & m, (iu + 1) & m
        j0, j1 = (iv & m) * pf, ((iv + 1) & m) * pf
        return _bilinear(self._fine_rows, j0 + i0, j0 + i1, j1 + i0, j1 + i1, fu, fv)

    def _sample_flat(self, x: FloatArray, y: FloatArray, rocks: bool, ripples: bool,
                     want_albedo: bool, fine: bool = True
                     ) -> tuple[FloatArray, FloatArray | None]:
        sm = self._smooth_channels(x, y)
        fn = self._fine(x, y) if fine else np.zeros((2, x.size))
        zc, floor, outcrop = self._crater_terms(x, y)
        z = sm[0] + fn[0] + zc
        crest = None
        mask = None
        if ripples:
            trough = _smoothstep(0.5 - 0.8 * sm[3])
            mask = np.clip(0.25 + 0.75 * trough + 1.0 * floor, 0.0, 1.3) * (1.0 - outcrop)
            c, s = math.sin(self._ripple_dir), math.cos(self._ripple_dir)
            ph = 2 * np.pi * (x * c + y * s) / self._ripple_lambda + 2.0 * np.pi * 1.2 * sm[2]
            ph = ph + 0.5 * np.sin(ph)
            prof = 0.5 * (1.0 + np.cos(ph))
            z += 0.12 * mask * (prof * prof - 0.375)
            crest = prof**4
        alb = None
        if rocks:
            zr, wr, ar = self._rock_terms(x, y)
            z += zr
        if want_albedo:
            a = 0.36 + 0.05 * sm[1] + 0.02 * fn[1] + 0.12 * floor * (1 - outcrop) + 0.22 * outcrop
            if crest is not None and mask is not None:
                a += 0.07 * crest * np.minimum(mask, 1.0)
            if rocks:
                wsum = np.minimum(wr, 1.0)
                ra = np.where(wr > 0, ar / np.maximum(wr, 1e-12), 0.0)
                a = a * (1.0 - wsum) + ra * wsum
            alb = np.clip(a, 0.0, 1.0)
        return z, alb

    def sample(self, x: Any, y: Any, *, rocks: bool = True, ripples: bool = True,
               fine: bool = True) -> tuple[FloatArray, FloatArray]:
        """Height (m) and albedo in [0, 1] at site points (any shape), in blocks of CHUNK.

        ``rocks``, ``ripples`` and ``fine`` (the sub-decimetre roughness, which only aliases
        into noise when sampled coarser than ~5 cm) can be left out.
        """
        z, alb = self._evaluate(x, y, rocks, ripples, True, fine)
        assert alb is not None  # want_albedo=True always computes it
        return z, alb

    def height(self, x: Any, y: Any, *, rocks: bool = True, ripples: bool = True,
               fine: bool = True) -> FloatArray:
        """Height (m, z up) at site points (any shape); components can be left out."""
        return self._evaluate(x, y, rocks, ripples, False, fine)[0]

    def _evaluate(self, x: Any, y: Any, rocks: bool, ripples: bool, want_albedo: bool,
                  fine: bool = True) -> tuple[FloatArray, FloatArray | None]:
        xa, ya = np.broadcast_arrays(np.asarray(x, dtype=np.float64),
                                     np.asarray(y, dtype=np.float64))
        shape = xa.shape
        xf, yf = xa.ravel(), ya.ravel()
        z = np.empty(xf.size)
        a = np.empty(xf.size) if want_albedo else None

        def run(s: slice) -> None:
            zz, aa = self._sample_flat(xf[s], yf[s], rocks, ripples, want_albedo, fine)
            z[s] = zz
            if a is not None:
                a[s] = aa

        blocks = list(_blocks(xf.size))
        if len(blocks) > 1 and _WORKERS > 1:
            with ThreadPoolExecutor(_WORKERS) as ex:
                list(ex.map(run, blocks))
        else:
            for s in blocks:
                run(s)
        return z.reshape(shape), None if a is None else a.reshape(shape)

    def albedo(self, x: Any, y: Any) -> FloatArray:
        """Albedo in [0, 1] at site points (any shape)."""
        return self.sample(x, y)[1]

    def crater_at(self, x: float, y: float, *, min_diameter: float = 0.0) -> int | None:
        """Index of a crater whose rim encloses (x, y) (the largest), or None."""
        _, c = self._crater_index.pairs(np.array([x], float), np.array([y], float))
        c = c[self.crater_d[c] >= min_diameter]
        r = np.hypot(self.crater_x[c] - x, self.crater_y[c] - y)
        c = c[r < self.crater_d[c] / 2]
        return None if c.size == 0 else int(c[np.argmax(self.crater_d[c])])


def _bilinear(table: FloatArray, k00: np.ndarray, k10: np.ndarray, k01: np.ndarray,
              k11: np.ndarray, fu: FloatArray, fv: FloatArray) -> FloatArray:
    """Bilinear interpolation of every channel (row) of ``table`` (channels, nodes).

    ``k00, k10, k01, k11`` are each point's corner nodes (``1`` = the next node along u, v)
    and ``fu, fv`` its fractions: ``(a00 + (a10 - a00) fu) (1 - fv) + (a01 + (a11 - a01) fu)
    fv`` per channel, gathered channel by channel (1-D takes).  Returns (channels, points).

    Examples
    --------
    >>> t = np.array([[0.0, 1.0, 2.0, 3.0]])   # one channel on a 2 x 2 lattice
    >>> i = np.array([0])
    >>> _bilinear(t, i, i + 1, i + 2, i + 3, np.array([0.5]), np.array([0.5])).tolist()
    [[1.5]]
    """
    out = np.empty((table.shape[0], fu.size))
    gv = 1 - fv
    for c in range(table.shape[0]):
        g = table[c]
        a00, a10, a01, a11 = g.take(k00), g.take(k10), g.take(k01), g.take(k11)
        out[c] = (a00 + (a10 - a00) * fu) * gv + (a01 + (a11 - a01) * fu) * fv
    return out


def _used(i: np.ndarray, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The sorted distinct values of ``i`` and ``i + 1`` (all in [lo, hi]), and where ``i``
    and ``i + 1`` are in them: ``np.unique`` + ``searchsorted`` in O(n + hi - lo).

    Examples
    --------
    >>> [a.tolist() for a in _used(np.array([5, 2, 5]), 2, 6)]
    [[2, 3, 5, 6], [2, 0, 2], [3, 1, 3]]
    """
    used = np.zeros(hi - lo + 1, dtype=bool)
    used[i - lo] = True
    used[i + 1 - lo] = True
    at = np.cumsum(used) - 1
    return np.flatnonzero(used) + lo, at[i - lo], at[i + 1 - lo]


def _blocks(n: int) -> Iterable[slice]:
    """Slices of at most CHUNK items covering range(n) (sorted points keep blocks compact)."""
    for s in range(0, n, CHUNK):
        yield slice(s, min(s + CHUNK, n))
