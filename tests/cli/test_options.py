"""CLI conventions: -q/-v, progress only on a terminal, --overwrite, exit codes, COG export."""

from __future__ import annotations

import logging
from pathlib import Path

import click
import numpy as np
import pytest
import rasterio
from click.testing import CliRunner
from tests.conftest import make_project

from rovermap.cli import main
from rovermap.cli.options import EXIT_CODES, check_output, show_progress
from rovermap.errors import InputError
from rovermap.navcam.products import product_dir, write_dem_tif


@pytest.fixture
def project_with_dem(tmp_path: Path):
    p = make_project(tmp_path / "site")
    z = np.fromfunction(lambda r, c: (r - c) * 0.001, (1500, 1500), dtype=np.float32)
    z[:10] = np.nan
    f = product_dir(p.root, 9) / "dem.tif"
    f.parent.mkdir(parents=True)
    write_dem_tif(f, z, p.site, 0.0, 0.0)
    return p


def test_dem_export_writes_a_cog_and_refuses_to_overwrite(project_with_dem, tmp_path):
    out = tmp_path / "nine.tif"
    args = ["--data", str(project_with_dem.root), "dem", "export", "9", "-o", str(out)]
    r = CliRunner().invoke(main, [*args, "--hillshade"])
    assert r.exit_code == 0, r.output
    with rasterio.open(out) as ds:
        assert ds.tags(ns="IMAGE_STRUCTURE")["LAYOUT"] == "COG"
        assert ds.dtypes == ("float32",) and ds.overviews(1)
        assert ds.block_shapes[0] == (256, 256)
        assert ds.profile["compress"] == "deflate"
        assert np.isnan(ds.read(1, masked=True).filled(np.nan)[:10]).all()
    with rasterio.open(tmp_path / "nine-hillshade.tif") as ds:
        assert ds.tags(ns="IMAGE_STRUCTURE")["LAYOUT"] == "COG"
    before = out.stat().st_mtime_ns
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 1 and "exists: give --overwrite" in r.output
    assert out.stat().st_mtime_ns == before
    r = CliRunner().invoke(main, ["-q", *args, "--overwrite"])
    assert r.exit_code == 0 and r.output == ""


def test_quiet_and_verbose_set_the_log_level(project_with_dem):
    base = ["--data", str(project_with_dem.root)]
    for flags, level in ((["-q"], logging.ERROR), ([], logging.WARNING),
                         (["-v"], logging.INFO), (["-vv"], logging.DEBUG)):
        r = CliRunner().invoke(main, [*base, *flags, "dem", "export", "19"])
        assert r.exit_code == 1  # no DEM there: an error is printed even with -q
        assert "has no Navcam DEM" in r.output
        assert logging.getLogger("rovermap").level == level


def test_progress_only_on_a_terminal():
    @click.command()
    @click.pass_context
    def probe(ctx: click.Context) -> None:
        click.echo(str(show_progress(ctx)))

    # CliRunner's stderr is not a terminal (as a log file or a pipe)
    assert CliRunner().invoke(probe).output.strip() == "False"


def test_check_output_and_exit_codes(tmp_path):
    f = tmp_path / "a.tif"
    check_output(f, False)
    f.write_bytes(b"x")
    with pytest.raises(InputError, match=r"a\.tif exists"):
        check_output(f, False)
    check_output(f, True)
    assert set(EXIT_CODES) == {0, 1, 2, 130}
    assert CliRunner().invoke(main, ["--no-such-option"]).exit_code == 2
