"""Locations on every real traverse (issue 10 item 1): every drive end without stereo-pairs
information, refined by a pairs column or Navcam products; `GET /api/traverse` `locations`
and `reference`, `GET /api/locations/{idx}` offset from the reference."""

from __future__ import annotations

from pathlib import Path

import httpx
import numpy as np

from rovermap.body import SiteFrame
from rovermap.models import Traverse
from rovermap.project import Project
from rovermap.traverse import read_traverse_with_site
from rovermap.traverse.locations import drive_ends, locations
from rovermap.traverse.pds import apply_pairs, pairs_from_index
from tests.conftest import realdata, running_server


def test_rule_without_and_with_pairs() -> None:
    t = Traverse.from_xy(np.zeros((6, 2)), site=[1, 1, 1, 2, 2, 2], drive=[0, 2, 2, 0, 4, 4])
    assert drive_ends(t).tolist() == [0, 2, 3, 5]
    assert locations(t).tolist() == [0, 2, 3, 5]
    # a bare line (no site/drive): every vertex
    assert locations(Traverse.from_xy(np.zeros((3, 2)))).tolist() == [0, 1, 2]
    # a pairs column refines: pairs >= 3 only
    p = Traverse.from_xy(np.zeros((6, 2)), pairs=[0, 3, 2, 0, 5, 1])
    assert locations(p).tolist() == [1, 4]
    # Navcam products refine too, and their points are locations whatever the pairs say
    assert locations(t, products=[4]).tolist() == [4]
    assert locations(p, products=[0, 99]).tolist() == [0, 1, 4]
    assert locations(Traverse.from_xy(np.zeros((0, 2)))).tolist() == []


def test_real_traverses_have_locations() -> None:
    csv = realdata("traverse/mer2_spirit/MERA-MER2-Spirit_traverse_path.csv")
    t, _ = read_traverse_with_site(csv, site=None)
    loc = locations(t)
    # one per drive: the last row of each run of equal (site, drive)
    runs = 1 + int(((np.diff(t.site) != 0) | (np.diff(t.drive) != 0)).sum())
    assert len(loc) == runs == 8528
    m20 = realdata("traverse/m2020_perseverance/M20_waypoints_sol1110_all.json")
    w, _ = read_traverse_with_site(m20, site=None)
    assert len(locations(w)) == len(w) == 380
    line = realdata("orbital/msl_gale_mmgis_test_mission/Layers/Line/line.json")
    g, _ = read_traverse_with_site(line, site=None)
    assert len(locations(g)) == len(g) > 2


def test_api_locations_reference_and_offset(tmp_path: Path) -> None:
    p = Project(tmp_path / "site")
    site = SiteFrame.from_reference(-14.57, 175.47)
    p.set_site(site)
    xy = np.array([[0.0, 0.0], [10.0, 0.0], [20.0, 5.0], [30.0, 5.0]])
    ref = xy + np.array([[0.0, 0.0], [1.0, 2.0], [np.nan, np.nan], [3.0, 4.0]])
    p.set_traverse(Traverse.from_xy(xy, site=[1, 1, 1, 2], drive=[0, 2, 2, 0],
                                    corrected_xy=ref))
    with running_server(p.root) as url:
        t = httpx.get(f"{url}/api/traverse").json()
        assert t["locations"] == [0, 2, 3]
        assert t["reference"][:4] == [0.0, 0.0, 11.0, 2.0]
        assert t["reference"][4:6] == [None, None]
        loc = httpx.get(f"{url}/api/locations/3").json()
        assert loc["reference"] == [33.0, 9.0]
        off = loc["reference_offset"]
        assert (off["dx"], off["dy"]) == (-3.0, -4.0)
        # a ground distance on the sphere: 5 site metres, within 0.1 % at the site latitude
        assert abs(off["distance_m"] / 5.0 - 1) < 1e-3
        assert httpx.get(f"{url}/api/locations/2").json()["reference_offset"] is None


def _pds_index(folder: Path, rows: list[tuple[str, int, int]]) -> Path:
    """A PDS3 index table (fixed-width ASCII, INSTRUMENT_ID, SITE, DRIVE) and its label."""
    lines = [f'"{inst:<12}",{s:5d},{d:5d}' for inst, s, d in rows]
    rec = len(lines[0]) + 2
    (folder / "INDEX.TAB").write_bytes("".join(ln + "\r\n" for ln in lines).encode())
    cols = [("INSTRUMENT_ID", "CHARACTER", 2, 12), ("SITE", "ASCII_INTEGER", 16, 5),
            ("DRIVE", "ASCII_INTEGER", 22, 5)]
    body = "".join(f"  OBJECT = COLUMN\n    NAME = {n}\n    DATA_TYPE = {t}\n"
                   f"    START_BYTE = {b}\n    BYTES = {w}\n  END_OBJECT = COLUMN\n"
                   for n, t, b, w in cols)
    label = (f"PDS_VERSION_ID = PDS3\nRECORD_TYPE = FIXED_LENGTH\nRECORD_BYTES = {rec}\n"
             f"FILE_RECORDS = {len(rows)}\n^INDEX_TABLE = \"INDEX.TAB\"\n"
             f"OBJECT = INDEX_TABLE\n  INTERCHANGE_FORMAT = ASCII\n  ROWS = {len(rows)}\n"
             f"  COLUMNS = 3\n  ROW_BYTES = {rec}\n{body}END_OBJECT = INDEX_TABLE\nEND\n")
    lbl = folder / "INDEX.LBL"
    lbl.write_bytes(label.replace("\n", "\r\n").encode())
    return lbl


def test_pds_index_refines_with_three_pairs(tmp_path: Path) -> None:
    rows = [("NAVCAM_LEFT", 12, 34), ("NAVCAM_RIGHT", 12, 34)] * 3 + [
        ("NAVCAM_LEFT", 12, 40), ("PANCAM_LEFT", 12, 40), ("PANCAM_RIGHT", 12, 40),
        ("NAV_LEFT_B", 13, 0), ("NAV_RIGHT_B", 13, 0)]
    lbl = _pds_index(tmp_path, rows)
    counts = pairs_from_index(lbl)
    assert counts == {(12, 34): 3, (13, 0): 1}  # a mono left frame and Pancam count nothing
    t = Traverse.from_xy(np.zeros((5, 2)), site=[12, 12, 12, 12, 13], drive=[30, 34, 34, 40, 0])
    assert locations(t).tolist() == [0, 2, 3, 4]  # before: every drive end
    t2, n = apply_pairs(t, counts)
    assert n == 2 and t2.pairs.tolist() == [0, 0, 3, 0, 1]
    assert locations(t2).tolist() == [2]  # after: the >= 3 pairs rule
