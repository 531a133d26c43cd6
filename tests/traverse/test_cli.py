"""`rovermap traverse add/update` on real project folders."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from click.testing import CliRunner

from rovermap.cli import main
from rovermap.project import Project

HEAD = "SITE,DRIVE,START_SOL,END_SOL,RAW_X,RAW_Y,RAW_Z,CORRECTED_X,CORRECTED_Y"
E0, N0 = -1432.26, -863385.06


def _mer_rows(n: int) -> list[str]:
    out = []
    for i in range(n):
        x, y = 2.0 * i, 0.5 * i
        out.append(f"{1 + i // 4},{(i % 4) * 2},{1 + i},{1 + i},{x},{y},0,"
                   f"{E0 + 0.95 * x},{N0 + 0.95 * y}")
    return out


def _write(path: Path, rows: list[str]) -> Path:
    path.write_text(HEAD + "\n" + "\n".join(rows) + "\n")
    return path


def _run(data: Path, *args: str) -> tuple[int, str]:
    r = CliRunner().invoke(main, ["--data", str(data), "traverse", *args])
    return r.exit_code, r.output


def test_add_then_update(tmp_path: Path) -> None:
    data = tmp_path / "proj"
    rows = _mer_rows(12)
    code, out = _run(data, "add", str(_write(tmp_path / "d1.csv", rows[:8])))
    assert code == 0, out
    assert "created the site frame" in out and "imported 8 points" in out
    proj = Project(data)
    assert proj.site is not None and proj.site.eqc_parameters()["lon_c"] == 175.5
    first = proj.traverse()
    assert first is not None and len(first) == 8
    assert (proj.imports_dir / "traverse" / "d1.csv").exists()
    # add again: refused
    code, out = _run(data, "add", str(tmp_path / "d1.csv"))
    assert code == 1 and "traverse update" in out
    # full re-export with 4 new rows
    code, out = _run(data, "update", str(_write(tmp_path / "d2.csv", rows)))
    assert code == 0, out
    assert "appended 4 points" in out and "8 already stored" in out
    t = Project(data).traverse()
    assert t is not None and len(t) == 12
    np.testing.assert_allclose(t.xy[:8], first.xy)
    np.testing.assert_allclose(t.xy[8:] - t.xy[0], [[2.0 * i, 0.5 * i] for i in range(8, 12)],
                               rtol=1e-6,
                               atol=1e-6)
    # nothing new
    code, out = _run(data, "update", str(tmp_path / "d2.csv"))
    assert code == 0 and "no new points" in out
    # partial downlink overlapping the last stored row, RAW continues the chain
    more = _mer_rows(14)[11:]
    code, out = _run(data, "update", str(_write(tmp_path / "d3.csv", more)))
    assert code == 0, out
    t = Project(data).traverse()
    assert t is not None and len(t) == 14
    np.testing.assert_allclose(t.xy[13] - t.xy[0], [26.0, 6.5], atol=1e-4)


def test_update_refuses_reorder_or_removal(tmp_path: Path) -> None:
    data = tmp_path / "proj"
    rows = _mer_rows(10)
    assert _run(data, "add", str(_write(tmp_path / "a.csv", rows)))[0] == 0
    # a stored row missing in the middle
    code, out = _run(data, "update", str(_write(tmp_path / "b.csv", rows[:4] + rows[5:]
                                                 + _mer_rows(11)[10:])))
    assert code == 1 and "reorder or remove" in out
    # the last stored rows dropped
    code, out = _run(data, "update", str(_write(tmp_path / "c.csv", rows[:6])))
    assert code == 1 and "remove points" in out and "site 2, drive 4" in out
    # new rows that belong before the stored end
    early = ["1,1,1,1,0.5,0,0,-1431.8,-863385.06"]
    code, out = _run(data, "update", str(_write(tmp_path / "d.csv", early)))
    assert code == 1 and "reorder" in out
    t = Project(data).traverse()
    assert t is not None and len(t) == 10  # nothing half-written


def test_add_csv_needs_site_or_crs(tmp_path: Path) -> None:
    f = tmp_path / "local.csv"
    f.write_text("sol,x,y\n1,0,0\n2,5,5\n")
    code, out = _run(tmp_path / "p", "add", str(f))
    assert code == 1 and "no site yet" in out
    g = tmp_path / "ll.csv"
    g.write_text("sol,lon,lat\n1,175.47,-14.57\n2,175.4701,-14.5701\n")
    code, out = _run(tmp_path / "p", "add", str(g))
    assert code == 0, out
    code, out = _run(tmp_path / "p", "add", "--replace", "--convention", "mer", str(f))
    assert code == 0, out
    t = Project(tmp_path / "p").traverse()
    assert t is not None
    np.testing.assert_allclose(t.xy, [[0.0, 0.0], [5.0, 5.0]], rtol=1e-6)
    code, out = _run(tmp_path / "p", "add", "--replace", str(tmp_path / "nope.csv"))
    assert code == 1 and "no such file" in out
