"""Fabric stretch accuracy on Spirit's real traverse (paper III.B).

Imports ``../shared/realdata/traverse/mer2_spirit/MERA-MER2-Spirit_traverse_path.csv`` with
rovermap's importer (reported = the chained RAW path, reference = the team's CORRECTED
positions), takes the CORRECTED position at the first drive of every Nth site as the anchors
(what a user would drag), and measures the distance to CORRECTED over every other drive for the
fabric stretch and for the reference, translation-only correction (each point moved with its
previous anchor).  Also sweeps the short-chord blend thresholds (``--sweep``) that
:data:`rovermap.fabric.CHORD_RATIO` was chosen from.

    .venv/bin/python benchmarks/fabric_accuracy.py [--sweep] [--csv PATH]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from rovermap.fabric import CHORD_RATIO, stretch, translate_only
from rovermap.traverse import read_traverse_with_site

SPIRIT = (Path(__file__).resolve().parents[2] / "shared" / "realdata" / "traverse"
          / "mer2_spirit" / "MERA-MER2-Spirit_traverse_path.csv")
NS = (1, 5, 20)


def load(path: Path = SPIRIT) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(reported xy, CORRECTED xy, site number) in the site frame, from rovermap's importer."""
    trav, _site = read_traverse_with_site(path, site=None)
    assert trav.corrected_xy is not None
    return trav.xy, trav.corrected_xy, trav.site


def anchors_every(site: np.ndarray, n: int) -> np.ndarray:
    """Row index of the first drive of every ``n``-th site (in order of appearance)."""
    first = np.concatenate([[0], np.nonzero(site[1:] != site[:-1])[0] + 1])
    return first[::n]


def errors(reported: np.ndarray, corrected: np.ndarray, site: np.ndarray, n: int,
           chord_ratio: tuple[float, float] = CHORD_RATIO) -> dict[str, np.ndarray]:
    """Distances to CORRECTED at the non-anchor rows, per method."""
    idx = anchors_every(site, n)
    anchors = {int(i): tuple(corrected[i]) for i in idx}
    other = np.ones(len(reported), dtype=bool)
    other[idx] = False
    out = {}
    for name, fn in (("fabric", lambda: stretch(reported, anchors, chord_ratio=chord_ratio)),
                     ("translation", lambda: translate_only(reported, anchors)),
                     ("none", lambda: reported)):
        p = fn()
        out[name] = np.hypot(*(p[other] - corrected[other]).T)
    return out


def stats(e: np.ndarray) -> tuple[float, float, float]:
    """(RMS, 95th percentile, maximum)."""
    return float(np.sqrt(np.mean(e * e))), float(np.percentile(e, 95)), float(e.max())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", action="store_true", help="also sweep the chord-ratio blend")
    ap.add_argument("--csv", type=Path, default=SPIRIT)
    args = ap.parse_args()
    rep, cor, site = load(args.csv)
    print(f"Spirit: {len(rep)} drives, {len(np.unique(site))} sites; "
          f"chord_ratio={CHORD_RATIO}")
    print(f"{'N':>3} {'anchors':>7} {'method':>12} {'RMS m':>8} {'p95 m':>8} {'max m':>8}")
    for n in NS:
        e = errors(rep, cor, site, n)
        na = len(anchors_every(site, n))
        for name in ("fabric", "translation", "none"):
            r, p, m = stats(e[name])
            print(f"{n:>3} {na:>7} {name:>12} {r:8.2f} {p:8.2f} {m:8.2f}")
        rf, pf, mf = stats(e["fabric"])
        rt, pt, mt = stats(e["translation"])
        print(f"{'':>3} {'':>7} {'ratio f/t':>12} {rf / rt:8.3f} {pf / pt:8.3f} {mf / mt:8.3f}"
              f"   p95 better: {pf < pt}, max within 2x: {mf <= 2 * mt}")
    if args.sweep:
        sweep(rep, cor, site)


SWEEP = ((0.0, 0.0), (0.1, 0.3), (0.3, 0.7), (0.5, 0.8), (0.5, 0.9), (0.7, 0.95), (1.01, 1.02))


def sweep(rep: np.ndarray, cor: np.ndarray, site: np.ndarray) -> None:
    """p95 / max of the fabric stretch for several blend windows and anchor patterns."""
    pats: dict[str, np.ndarray] = {f"site/{n}": anchors_every(site, n) for n in NS}
    for k in (2, 3, 5, 10, 25):
        pats[f"drive/{k}"] = np.arange(0, len(rep), k)
    rng = np.random.default_rng(1)
    pats["random300"] = np.unique(np.r_[0, rng.choice(len(rep), 300, replace=False)])
    print("\nsweep: p95 / max (m) to CORRECTED; columns (rho_lo, rho_hi), 'literal' = (0, 0), "
          "'interp' = arc-length translation only, 'transl' = translation-only reference")
    heads = ["literal" if w == (0.0, 0.0) else "interp" if w[0] > 1 else f"{w}" for w in SWEEP]
    print(f"{'anchors':>10} " + " ".join(f"{h:>13}" for h in heads) + f" {'transl':>13}")
    for name, idx in pats.items():
        anchors = {int(i): tuple(cor[i]) for i in idx}
        other = np.ones(len(rep), dtype=bool)
        other[idx] = False
        cells = []
        for w in SWEEP:
            e = np.hypot(*(stretch(rep, anchors, chord_ratio=w) - cor)[other].T)
            cells.append(f"{np.percentile(e, 95):5.2f}/{e.max():6.2f}")
        e = np.hypot(*(translate_only(rep, anchors) - cor)[other].T)
        cells.append(f"{np.percentile(e, 95):5.2f}/{e.max():6.2f}")
        print(f"{name:>10} " + " ".join(f"{c:>13}" for c in cells))

if __name__ == "__main__":
    main()
