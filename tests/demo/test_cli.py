"""`rovermap demo` on the command line."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest
from click.testing import CliRunner

from rovermap.cli import main

HAVE_PYRAMID = importlib.util.find_spec("rovermap.pyramid") is not None


def test_help() -> None:
    r = CliRunner().invoke(main, ["demo", "--help"])
    assert r.exit_code == 0
    for opt in ("--size", "--seed", "--long", "--dense", "--rebuild", "--no-serve", "--host",
                "--port"):
        assert opt in r.output


def test_bad_size_exits_nonzero(tmp_path: Path) -> None:
    r = CliRunner().invoke(main, ["--data", str(tmp_path / "d"), "demo", "--size", "12",
                                  "--no-serve"])
    assert r.exit_code != 0 and "size" in r.output.lower()


def test_foreign_site_exits_nonzero(tmp_path: Path) -> None:
    from rovermap.body import SiteFrame
    from rovermap.project import Project

    Project(tmp_path / "d").set_site(SiteFrame.from_reference(0.0, 0.0))
    r = CliRunner().invoke(main, ["--data", str(tmp_path / "d"), "demo", "--size", "256",
                                  "--no-serve", "--no-navcam"])
    assert r.exit_code == 1 and "not a demo" in r.output


@pytest.mark.skipif(not HAVE_PYRAMID, reason="rovermap.pyramid (tile pyramids) is not written yet")
@pytest.mark.filterwarnings("ignore:Use `@` matmul:PendingDeprecationWarning")
def test_build_no_serve(tmp_path: Path) -> None:
    d = tmp_path / "d"
    r = CliRunner().invoke(main, ["--data", str(d), "demo", "--size", "256", "--seed", "3",
                                  "--no-serve", "--no-navcam"])
    assert r.exit_code == 0, r.output
    assert "demo site ready" in r.output
    assert (d / "demo" / "truth.npz").exists() and (d / "demo" / "basemap.tif").exists()
