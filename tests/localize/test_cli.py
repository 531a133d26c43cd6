"""`rovermap localize`."""

from __future__ import annotations

import json

from click.testing import CliRunner

from rovermap.cli import main

from .conftest import Site


def test_json_accept_and_list(fresh_site: Site) -> None:
    r = CliRunner().invoke(main, ["--data", str(fresh_site.root), "localize", "1", "4",
                                  "--json"])
    assert r.exit_code == 0, r.output
    out = json.loads(r.output)
    assert [p["point"] for p in out] == [1, 4]
    assert set(out[0]) == {"point", "x", "y", "heading_deg", "confidence", "confident"}
    assert out[0]["confident"] and not out[1]["confident"]
    r = CliRunner().invoke(main, ["--data", str(fresh_site.root), "localize", "1", "--accept",
                                  "--user", "ana"])
    assert r.exit_code == 0, r.output
    assert "accepted as version 1" in r.output
    r = CliRunner().invoke(main, ["--data", str(fresh_site.root), "localize", "--list"])
    assert "[accepted]" in r.output and "no confident match" in r.output


def test_all_with_accept_above(fresh_site: Site) -> None:
    r = CliRunner().invoke(main, ["--data", str(fresh_site.root), "localize", "--all",
                                  "--workers", "0", "--accept-above", "0.9"])
    assert r.exit_code == 0, r.output
    assert "3 proposal(s), 2 confident, 2 accepted, 0 failed" in r.output


def test_bad_usage(fresh_site: Site) -> None:
    r = CliRunner().invoke(main, ["--data", str(fresh_site.root), "localize"])
    assert r.exit_code == 1 and "name the LOCATIONS" in r.output
    r = CliRunner().invoke(main, ["--data", str(fresh_site.root), "localize", "3"])
    assert r.exit_code == 1 and "no Navcam mosaic" in r.output
