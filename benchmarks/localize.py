"""Automatic localization (issue 13) on demo sites with ground truth.

For each site (seeds 0, 1, 2 of the default traverse and the dense campaign on the wall of
Victoria) every Navcam location's cloud is synthesised exactly as ``rovermap demo`` does (at
the true position and heading, then turned by the mosaic heading error of
:func:`rovermap.demo.traverse.mosaic_heading_error`), reduced to the overhead image and DEM of
:func:`rovermap.dem.dem_and_overhead`, and registered against the demo basemap
(:func:`rovermap.demo.site.render_block`, the same pixels as ``basemap.tif``) by
:func:`rovermap.localize.register.register`.  Locations run in traverse order; a confident
proposal is accepted and becomes an anchor (the fabric stretch then gives the next location its
prior, the drift since the nearest anchor its search radius), as ``rovermap localize --all
--accept-above 0.9`` does.

Printed beside it, in the same run:

* the uncorrected (reported) positions;
* a translation-only NCC baseline (the same search, heading fixed, no relief shading, no
  range/rover mask: what ``tests/demo/test_alignment.py`` measures);
* the whole traverse's RMS after accepting every confident proposal, beside the drop-on-truth
  figure of ``benchmarks/demo_correction.py`` (every Navcam location anchored at its truth,
  the fabric stretch between).

    .venv/bin/python benchmarks/localize.py [--size 2048] [--seeds 0 1 2] [--dense-limit 40]
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from rovermap.corrections import corrected_positions  # noqa: E402
from rovermap.demo.site import PIXEL_M, SUN_AZIMUTH, SUN_ELEVATION, render_block  # noqa: E402
from rovermap.demo.terrain import Terrain  # noqa: E402
from rovermap.demo.traverse import (  # noqa: E402
    DemoTraverse,
    generate_traverse,
    mosaic_heading_error,
    rotate_cloud,
)
from rovermap.localize.register import ACCEPT, Window, register  # noqa: E402
from rovermap.localize.run import HALF_FOOTPRINT_M, search_radii  # noqa: E402


def _cloud_job(job: dict[str, Any]) -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """One location's overhead grey, valid mask and DEM (cached as .npz)."""
    from rovermap.dem import dem_and_overhead, fill_gaps
    from rovermap.navcam.synth import synthesize_cloud

    cache = Path(job["cache"])
    if cache.exists():
        with np.load(cache) as f:
            return job["point"], f["grey"], f["valid"], f["dem"]
    t = Terrain(job["seed"], job["extent"])
    pts, inten = synthesize_cloud(t.height, t.albedo, job["true_xy"], job["heading"],
                                  seed=job["cloud_seed"], size_px=job["size_px"],
                                  azimuth_range=job["azimuth"])
    pts = rotate_cloud(pts, job["heading_error"])
    dem, img = dem_and_overhead(pts, inten, 30.0, 0.02, 0.01)
    img = fill_gaps(img)
    grey, valid = img[..., 0], img[..., 1] > 0
    cache.parent.mkdir(parents=True, exist_ok=True)
    tmp = cache.with_name(cache.stem + ".tmp.npz")
    np.savez_compressed(tmp, grey=grey, valid=valid, dem=dem)
    os.replace(tmp, cache)
    return job["point"], grey, valid, dem


def site_locations(seed: int, size: int, dense: bool, limit: int | None, size_px: int,
                   cache: Path, workers: int
                   ) -> tuple[Terrain, DemoTraverse, list[int], dict[int, Any]]:
    terrain = Terrain(seed, size * PIXEL_M)
    trav = generate_traverse(terrain, seed=seed, dense=dense)
    ks = list(range(trav.navcam_idx.size))
    if dense:
        ks = [k for k in ks if trav.dense[k]]
    if limit is not None and len(ks) > limit:  # evenly spread over the campaign
        ks = [ks[int(i)] for i in np.linspace(0, len(ks) - 1, limit).round()]
    jobs = []
    for k in ks:
        i = int(trav.navcam_idx[k])
        hd = float(trav.true_heading[i])
        a0, a1 = (float(v) for v in trav.azimuth[k])
        jobs.append({
            "point": i, "seed": seed, "extent": terrain.extent_m,
            "true_xy": (float(trav.true_xy[i, 0]), float(trav.true_xy[i, 1])), "heading": hd,
            "heading_error": float(mosaic_heading_error(trav.heading[i], hd)),
            "azimuth": None if a1 - a0 >= 360 else (a0 - hd, a1 - hd),
            "cloud_seed": seed * 1_000_003 + i, "size_px": size_px,
            "cache": str(cache / f"s{seed}{'d' if dense else ''}-{size}-{size_px}-p{i}.npz")})
    out: dict[int, Any] = {}
    if workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            for p, g, v, d in ex.map(_cloud_job, jobs):
                out[p] = (g, v, d)
    else:
        for j in jobs:
            p, g, v, d = _cloud_job(j)
            out[p] = (g, v, d)
    return terrain, trav, [j["point"] for j in jobs], out


def basemap_window(terrain: Terrain, centre: tuple[float, float], half_m: float) -> Window:
    x0 = math.floor((centre[0] - half_m) / PIXEL_M) * PIXEL_M
    y0 = math.ceil((centre[1] + half_m) / PIXEL_M) * PIXEL_M
    n = math.ceil(2 * half_m / PIXEL_M) + 1
    img = render_block(terrain, x0, y0, PIXEL_M, n, n).astype(np.float64)
    return Window(img, PIXEL_M, x0, y0)


def _chain(terrain: Terrain, trav: DemoTraverse, points: list[int], data: dict[int, Any],
           baseline: bool) -> tuple[list[dict[str, Any]], list[float], dict[int, Any]]:
    """Localize ``points`` in traverse order, accepting the confident ones as anchors."""
    rep = trav.reported_xy
    anchors: dict[int, tuple[float, float]] = {}
    rows = []
    secs = []
    for p in points:
        pos = corrected_positions(rep, anchors)
        prior = (float(pos[p, 0]), float(pos[p, 1]))
        radius = search_radii(rep, anchors, [p])[p]
        widest = search_radii(rep, anchors, [p], drift=1.0)[p]
        grey, valid, dem = data[p]
        win = basemap_window(terrain, prior, widest + HALF_FOOTPRINT_M + 2.0)
        t0 = time.perf_counter()
        if baseline:  # translation only, plain intensities, no range/rover mask
            r = register(grey, valid, 0.01, win, prior, radius_m=radius, max_heading_deg=0.0,
                         min_range_m=0.0, max_range_m=21.0, widen_to_m=widest)
        else:
            r = register(grey, valid, 0.01, win, prior, radius_m=radius, dem=dem,
                         sun=(SUN_AZIMUTH, SUN_ELEVATION), widen_to_m=widest)
        secs.append(time.perf_counter() - t0)
        true = trav.true_xy[p]
        want_rot = -float(mosaic_heading_error(trav.heading[p], trav.true_heading[p]))
        rows.append({
            "point": p, "radius": radius, "prior_err": float(np.hypot(*(np.array(prior) - true))),
            "reported_err": float(np.hypot(*(rep[p] - true))),
            "err": float(np.hypot(r.x - true[0], r.y - true[1])),
            "herr": abs(r.heading_deg - want_rot), "conf": r.confidence,
            "confident": r.confident, "ncc": r.ncc, "margin": r.margin, "want_rot": want_rot})
        if r.confident:
            anchors[p] = (r.x, r.y)
    return rows, secs, anchors


def _decoys(terrain: Terrain, trav: DemoTraverse, points: list[int], data: dict[int, Any]
            ) -> list[dict[str, Any]]:
    """Each location searched where it is not (a 10 m window 40 m off the truth, in a random
    direction): whatever is found there is wrong, so its confidence should be low."""
    rng = np.random.default_rng(7)
    out = []
    half = terrain.extent_m / 2 - 60.0
    for p in points:
        a = rng.uniform(0, 2 * np.pi)
        prior = trav.true_xy[p] + 40.0 * np.array([np.sin(a), np.cos(a)])
        prior = (float(np.clip(prior[0], -half, half)), float(np.clip(prior[1], -half, half)))
        grey, valid, dem = data[p]
        win = basemap_window(terrain, prior, 10.0 + HALF_FOOTPRINT_M + 2.0)
        r = register(grey, valid, 0.01, win, prior, radius_m=10.0, dem=dem,
                     sun=(SUN_AZIMUTH, SUN_ELEVATION))
        err = float(np.hypot(*(np.array([r.x, r.y]) - trav.true_xy[p])))
        out.append({"point": p, "ncc": r.ncc, "margin": r.margin, "conf": r.confidence,
                    "confident": r.confident, "err": err})
    return out


def run_site(name: str, terrain: Terrain, trav: DemoTraverse, points: list[int],
             data: dict[int, Any]) -> dict[str, Any]:
    rep = trav.reported_xy
    decoys = _decoys(terrain, trav, points, data)
    rows, secs, anchors = _chain(terrain, trav, points, data, baseline=False)
    brows, _, banchors = _chain(terrain, trav, points, data, baseline=True)
    for r, b in zip(rows, brows, strict=True):
        r["base_err"], r["base_confident"] = b["err"], b["confident"]
    truth_anchors = {p: (float(trav.true_xy[p, 0]), float(trav.true_xy[p, 1]))
                     for p in trav.navcam_idx.tolist()}

    def rms(a: dict[int, tuple[float, float]]) -> float:
        e = np.hypot(*(corrected_positions(rep, a) - trav.true_xy).T)
        return float(np.sqrt(np.mean(e ** 2)))

    same = {p: truth_anchors[p] for p in points}
    return {"name": name, "rows": rows, "secs": secs, "decoys": decoys, "rms_reported": rms({}),
            "rms_accepted": rms(anchors), "rms_baseline": rms(banchors),
            "rms_drop_on_truth": rms(truth_anchors), "rms_drop_same": rms(same)}


def _summary(rows: list[dict[str, Any]]) -> str:
    n = len(rows)
    conf = [r for r in rows if r["confident"]]
    e = np.array([r["err"] for r in conf]) if conf else np.array([np.nan])
    h = np.array([r["herr"] for r in conf]) if conf else np.array([np.nan])
    wrong = sum(r["err"] > 1.0 for r in conf)
    return (f"{n:4d} loc  confident {len(conf) / max(n, 1):6.1%}  median {np.median(e):.3f} m  "
            f"p90 {np.percentile(e, 90):.3f} m  heading median {np.median(h):.2f} deg  "
            f"confident>1m-wrong {wrong / max(n, 1):.1%}")


def _fit(rows: list[dict[str, Any]], decoys: list[dict[str, Any]]) -> None:
    """Logistic regression of "within 0.5 m" on (ncc, margin), proposals and decoys: the
    weights :data:`rovermap.localize.register.CONF_W` come from here (a light ridge keeps
    them finite when the classes separate)."""
    feats = [(r["ncc"], r["margin"], float(r["err"] <= 0.5)) for r in rows]
    feats += [(d["ncc"], d["margin"], float(d["err"] <= 0.5)) for d in decoys]
    a = np.array(feats)
    x = np.column_stack([np.ones(len(a)), a[:, 0], a[:, 1]])
    y = a[:, 2]
    w = np.zeros(3)
    for _ in range(100):  # Newton steps on the L2-penalised log-likelihood
        p = 1 / (1 + np.exp(-(x @ w)))
        g = x.T @ (p - y) + 0.05 * w
        h = (x * (p * (1 - p))[:, None]).T @ x + 0.05 * np.eye(3)
        w -= np.linalg.solve(h, g)
    print(f"fitted confidence weights (w0, w_ncc, w_margin): "
          f"({w[0]:.2f}, {w[1]:.2f}, {w[2]:.2f}) on {int(y.sum())} right / "
          f"{int(len(y) - y.sum())} wrong")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=2048, help="demo basemap side (px, 0.25 m)")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--dense-seed", type=int, default=0)
    ap.add_argument("--dense-limit", type=int, default=40,
                    help="dense-campaign locations used (evenly spread); 0: none")
    ap.add_argument("--size-px", type=int, default=512, help="Navcam frame side (as the demo)")
    ap.add_argument("--cache", type=Path, default=Path("/tmp/rovermap-localize-bench"))
    ap.add_argument("--workers", type=int, default=2, help="processes synthesising clouds")
    args = ap.parse_args()
    sites = [(f"seed {s}", s, False, None) for s in args.seeds]
    if args.dense_limit:
        sites.append((f"dense {args.dense_seed}", args.dense_seed, True, args.dense_limit))
    results = []
    for name, seed, dense, limit in sites:
        t = time.perf_counter()
        terrain, trav, points, data = site_locations(seed, args.size, dense, limit,
                                                     args.size_px, args.cache, args.workers)
        t_syn = time.perf_counter() - t
        res = run_site(name, terrain, trav, points, data)
        results.append(res)
        print(f"{name:>8}: {_summary(res['rows'])}  ({t_syn:.0f} s synthesis)", flush=True)
    rows = [r for res in results for r in res["rows"]]
    secs = np.array([s for res in results for s in res["secs"]])
    print()
    print(f"     all: {_summary(rows)}")
    n = len(rows)
    rep = np.array([r["reported_err"] for r in rows])
    pri = np.array([r["prior_err"] for r in rows])
    err = np.array([r["err"] for r in rows])
    base = np.array([r["base_err"] for r in rows])
    print(f"\nper-location position error (all {n} locations, m):   median      p90")
    for label, a in (("uncorrected (reported)", rep), ("prior (after earlier anchors)", pri),
                     ("translation-only NCC baseline", base),
                     ("baseline, its confident ones", np.array(
                         [r["base_err"] for r in rows if r["base_confident"]] or [np.nan])),
                     ("localize (every proposal)", err)):
        print(f"  {label:<32} {np.median(a):8.3f} {np.percentile(a, 90):8.3f}   "
              f"within 0.5 m: {np.mean(a <= 0.5):6.1%}")
    print("\ncalibration (of the proposals at confidence >= c, the fraction within 0.5 m):")
    for c in (0.5, 0.7, 0.8, 0.9, 0.95, 0.99):
        sel = [r for r in rows if r["conf"] >= c]
        frac = np.mean([r["err"] <= 0.5 for r in sel]) if sel else float("nan")
        ok = "ok" if not sel or frac >= c else "BELOW"
        print(f"  c = {c:4.2f}: {len(sel):4d} proposals, {frac:6.1%} within 0.5 m  {ok}")
    dec = [d for res in results for d in res["decoys"]]
    print(f"\ndecoys (each location searched 40 m from its truth: nothing right to find): "
          f"{sum(d['confident'] for d in dec)} of {len(dec)} confident, confidence median "
          f"{np.median([d['conf'] for d in dec]):.3f}, max {max(d['conf'] for d in dec):.3f}")
    _fit(rows, dec)
    print(f"\ntime per location (registration, 1 process): median {np.median(secs):.2f} s, "
          f"max {secs.max():.2f} s (target <= 2 s)")
    print("\nwhole traverse RMS (every point vs truth, m):")
    for res in results:
        print(f"  {res['name']:>8}: reported {res['rms_reported']:7.3f}   baseline accepted "
              f"{res['rms_baseline']:7.3f}   localize accepted {res['rms_accepted']:7.3f}   "
              f"drop-on-truth (demo_correction.py) {res['rms_drop_on_truth']:7.3f}, "
              f"of the same locations {res['rms_drop_same']:7.3f}   ratio "
              f"{res['rms_accepted'] / max(res['rms_drop_same'], 1e-9):5.2f}")
    conf = [r for r in rows if r["confident"]]
    e = np.array([r["err"] for r in conf]) if conf else np.array([np.inf])
    h = np.array([r["herr"] for r in conf]) if conf else np.array([np.inf])
    print("\ntargets:")
    print(f"  median <= 0.25 m: {np.median(e):.3f}   p90 <= 0.5 m: {np.percentile(e, 90):.3f}   "
          f"heading median <= 0.5 deg: {np.median(h):.2f}   confident >= 90 %: "
          f"{len(conf) / max(n, 1):.1%}   confident>1m-wrong <= 1 %: "
          f"{sum(r['err'] > 1.0 for r in conf) / max(n, 1):.1%}   <= 2 s: "
          f"{np.median(secs):.2f}")
    bad = [r for r in rows if not r["confident"] or r["err"] > 0.5]
    if bad:
        print("\nunconfident or > 0.5 m (point, err m, conf, ncc, margin, radius, prior err):")
        for r in bad[:30]:
            print(f"  {r['point']:6d} {r['err']:7.2f} {r['conf']:5.2f} {r['ncc']:5.2f} "
                  f"{r['margin']:5.2f} {r['radius']:5.1f} {r['prior_err']:6.2f}")
    print(f"\n(accept rule: confidence >= {ACCEPT})")


if __name__ == "__main__":
    main()
