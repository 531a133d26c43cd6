"""Real data: Spirit's Analyst's Notebook table and shapefile, Perseverance's waypoints."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rovermap.body import SiteFrame
from rovermap.traverse import read_traverse, read_traverse_with_site

from .conftest import PERSEVERANCE, SPIRIT_DIR

CSV = SPIRIT_DIR / "MERA-MER2-Spirit_traverse_path.csv"
SHP = SPIRIT_DIR / "MERA_TRAVERSE.shp"
need_spirit = pytest.mark.skipif(not CSV.exists(), reason=f"real data absent: {CSV}")


@need_spirit
def test_spirit_table() -> None:
    t, site = read_traverse_with_site(CSV, site=None)
    assert len(t) == 8804
    eqc = site.eqc_parameters()
    # CORRECTED's central meridian; true scale at the site (not CORRECTED's lat_ts = 0)
    assert eqc is not None and eqc["lon_c"] == 175.5 and eqc["lat_ts"] == site.lat0
    assert abs(site.lat0 - -14.5658281876601) < 1e-9
    assert t.corrected_xy is not None and np.isfinite(t.corrected_xy).all()
    # the reported path starts where the team put the landing and is the RAW path
    np.testing.assert_allclose(t.xy[0], t.corrected_xy[0], atol=1e-6)
    raw = np.array([p["raw"][:2] for p in t.props or []])
    # every drive is as long on Mars' sphere as the rover measured it (issue 10 item 3)
    steps = np.hypot(*np.diff(raw, axis=0).T)
    ground = site.ground_distance(t.xy[:-1, 0], t.xy[:-1, 1], t.xy[1:, 0], t.xy[1:, 1])
    k = steps > 1.0
    assert k.sum() > 700
    assert np.abs(ground[k] / steps[k] - 1).max() < 1e-3
    assert t.props is not None and t.props[0]["per_site_frames"] is False
    # drift of the reported path at the end of the mission: ~263 m with RAW as ground metres
    # (169 m when RAW was read as the table's lat_ts = 0 metres, 3.3 % long east)
    drift = float(np.hypot(*(t.xy[-1] - t.corrected_xy[-1])))
    assert 250 < drift < 280
    assert t.site.min() == 0 and t.site.max() == 138 and t.sol.max() == 2169
    assert t.props[-1]["end_sol"] == 2209
    # sites.csv places the site starts at these lat/lon (to the table's 1 cm rounding)
    rows = [ln.split(",") for ln in (SPIRIT_DIR / "sites.csv").read_text().splitlines()[1:]]
    lat, lon = float(rows[3][0]), float(rows[3][1])
    s4 = int(rows[3][4])
    i = int(np.nonzero(t.site == s4)[0][0])
    x, y = site.from_lonlat(lon, lat)
    assert np.hypot(x - t.corrected_xy[i, 0], y - t.corrected_xy[i, 1]) < 0.02


@need_spirit
def test_spirit_shapefile_matches_table() -> None:
    site = SiteFrame.from_reference(lat=-14.5658281876601, lon=175.4758369074859,
                                    lon_c=175.5, lat_ts=0.0)
    shp = read_traverse(SHP, site=site)
    csv = read_traverse(CSV, site=site)
    assert len(shp) == 8751
    assert (np.diff(shp.site) >= 0).all()  # sorted by (SITE, DRIVE) though the file is not
    # rows whose (site, drive) is unique in both exports hold the same CORRECTED positions
    from collections import Counter

    kc = list(zip(csv.site.tolist(), csv.drive.tolist(), strict=True))
    ks = list(zip(shp.site.tolist(), shp.drive.tolist(), strict=True))
    cc, cs = Counter(kc), Counter(ks)
    where = {k: i for i, k in enumerate(kc)}
    pairs = [(i, where[k]) for i, k in enumerate(ks) if cs[k] == 1 and cc.get(k) == 1]
    assert len(pairs) > 8000
    i, j = np.array(pairs).T
    assert shp.corrected_xy is not None and csv.corrected_xy is not None
    np.testing.assert_allclose(shp.corrected_xy[i], csv.corrected_xy[j], atol=0.02)
    np.testing.assert_allclose(shp.xy[i] - shp.xy[0], csv.xy[j] - csv.xy[0], atol=0.02)

@pytest.mark.skipif(not PERSEVERANCE.exists(), reason=f"real data absent: {PERSEVERANCE}")
def test_perseverance_waypoints() -> None:
    t, site = read_traverse_with_site(PERSEVERANCE, site=None)
    feats = json.loads(PERSEVERANCE.read_text())["features"]
    assert len(t) == len(feats) == 380
    assert abs(site.lat0 - 18.44462715) < 1e-9 and abs(site.lon0 - 77.45088572) < 1e-9
    assert t.sol[-1] == 1110 and t.site[-1] == 51 and t.drive[-1] == 2794
    np.testing.assert_allclose(t.heading[0], 130.8816)
    np.testing.assert_allclose(t.z[0], -2569.91)
    # the straight chain between end-of-drive points is 21.76 km (PROVENANCE.md)
    chain = float(np.hypot(*np.diff(t.xy, axis=0).T).sum())
    assert abs(chain - 21760) < 150
    assert t.props is not None and t.props[-1]["dist_total_m"] == pytest.approx(25287.851)
