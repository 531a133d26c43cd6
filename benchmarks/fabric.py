"""Fabric stretch speed: one update (an anchor moved: its two segments recomputed) and a full
recompute, for a 100,000-point traverse with ~800 anchors, against a naive per-point Python
loop reference (the same maths, one point at a time) in the same run.

    .venv/bin/python benchmarks/fabric.py [--points 100000] [--anchors 800]
"""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable

import numpy as np

from rovermap.fabric import CHORD_RATIO, MIN_CHORD_M, anchor_arrays, restretch_around, stretch


def naive_segment(p: np.ndarray, out: np.ndarray, a: int, b: int | None,
                  ca: np.ndarray, cb: np.ndarray | None) -> None:
    """Reference: the module's formula, one point at a time in plain Python."""
    oax, oay = float(p[a, 0]), float(p[a, 1])
    if b is None:
        tx, ty = ca[0] - oax, ca[1] - oay
        for i in range(a, len(p)):
            out[i, 0] = p[i, 0] + tx
            out[i, 1] = p[i, 1] + ty
        return
    assert cb is not None
    dx, dy = p[b, 0] - oax, p[b, 1] - oay
    ex, ey = cb[0] - ca[0], cb[1] - ca[1]
    dl, el = math.hypot(dx, dy), math.hypot(ex, ey)
    length = 0.0
    for i in range(a, b):
        length += math.hypot(p[i + 1, 0] - p[i, 0], p[i + 1, 1] - p[i, 1])
    lo, hi = CHORD_RATIO
    rho = dl / length if length > 0 else 1.0
    x = min(max((rho - lo) / (hi - lo), 0.0), 1.0)
    w = x * x * (3 - 2 * x) if dl >= MIN_CHORD_M else 0.0
    ux, uy = (dx / dl, dy / dl) if dl >= MIN_CHORD_M else (0.0, 0.0)
    k = el / dl if dl >= MIN_CHORD_M else 1.0
    ang = math.atan2(dx * ey - dy * ex, dx * ex + dy * ey) if el > 0 and dl > 0 else 0.0
    c, s = math.cos(ang), math.sin(ang)
    acc = 0.0
    for i in range(a, b):
        if i > a:
            acc += math.hypot(p[i, 0] - p[i - 1, 0], p[i, 1] - p[i - 1, 1])
        vx, vy = p[i, 0] - oax, p[i, 1] - oay
        dot = (vx * ux + vy * uy) * (k - 1)
        sx, sy = vx + dot * ux, vy + dot * uy
        t = acc / length if length > 0 else (i - a) / (b - a)
        qx, qy = vx + t * (ex - dx), vy + t * (ey - dy)
        out[i, 0] = ca[0] + w * (c * sx - s * sy) + (1 - w) * qx
        out[i, 1] = ca[1] + w * (s * sx + c * sy) + (1 - w) * qy


def naive_full(p: np.ndarray, idx: np.ndarray, xy: np.ndarray) -> np.ndarray:
    out = np.empty_like(p)
    for j in range(len(idx)):
        b = int(idx[j + 1]) if j + 1 < len(idx) else None
        naive_segment(p, out, int(idx[j]), b, xy[j], xy[j + 1] if b is not None else None)
    return out


def timeit(fn: Callable[[], object], repeat: int) -> float:
    """Median wall time of ``fn`` in seconds."""
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--points", type=int, default=100_000)
    ap.add_argument("--anchors", type=int, default=800)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    n = args.points
    p = np.cumsum(rng.normal(size=(n, 2)) * 0.3 + [0.4, 0.1], axis=0)
    ai = np.sort(rng.choice(np.arange(1, n), args.anchors, replace=False))
    anchors = {int(i): tuple(p[i] + rng.normal(size=2) * 2) for i in ai}
    _, idx, xy = anchor_arrays(p, anchors)
    out = stretch(p, anchors)
    m = len(idx)
    ks = rng.integers(1, m, size=200)

    def update() -> None:
        k = int(ks[update.i % len(ks)])  # type: ignore[attr-defined]
        update.i += 1  # type: ignore[attr-defined]
        xy[k] += (0.01, -0.01)
        restretch_around(p, out, idx, xy, int(idx[k]))

    update.i = 0  # type: ignore[attr-defined]

    def naive_update() -> None:
        k = int(ks[naive_update.i % len(ks)])  # type: ignore[attr-defined]
        naive_update.i += 1  # type: ignore[attr-defined]
        for j in (k - 1, k):
            b = int(idx[j + 1]) if j + 1 < m else None
            naive_segment(p, out, int(idx[j]), b, xy[j], xy[j + 1] if b is not None else None)

    naive_update.i = 0  # type: ignore[attr-defined]

    # correctness of the reference first
    ref = naive_full(p, idx, xy)
    full = stretch(p, {int(i): tuple(v) for i, v in zip(idx, xy, strict=True)})
    err = float(np.abs(ref - full).max())

    t_up = timeit(update, 2000)
    t_up_naive = timeit(naive_update, 200)
    t_full = timeit(lambda: stretch(p, anchors), 50)
    t_full_naive = timeit(lambda: naive_full(p, idx, xy), 3)
    seg = n / m
    print(f"fabric stretch, {n} points, {m} anchors (incl. the start), "
          f"{seg:.0f} points per segment on average; vectorised vs naive max |diff| {err:.1e} m")
    print(f"  update (one anchor moved, 2 segments): {t_up * 1e3:8.3f} ms   "
          f"naive loop {t_up_naive * 1e3:8.3f} ms   ratio naive/vectorised "
          f"{t_up_naive / t_up:6.1f}x   target < 1 ms: {'yes' if t_up < 1e-3 else 'NO'}")
    print(f"  full recompute:                        {t_full * 1e3:8.3f} ms   "
          f"naive loop {t_full_naive * 1e3:8.1f} ms   ratio naive/vectorised "
          f"{t_full_naive / t_full:6.1f}x")
    # worst case update: a single corrected anchor in the middle (two 50,000-point segments)
    one = {n // 2: tuple(p[n // 2] + 1.0)}
    _, idx1, xy1 = anchor_arrays(p, one)
    out1 = stretch(p, one)
    t_one = timeit(lambda: restretch_around(p, out1, idx1, xy1, n // 2), 50)
    print(f"  update with one anchor (whole path moves): {t_one * 1e3:8.3f} ms")


if __name__ == "__main__":
    main()
