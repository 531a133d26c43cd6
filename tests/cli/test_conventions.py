"""The CLI conventions of GDAL and rio in every command (issue 12 item 4): progress only on a
terminal and never with -q, --overwrite for outputs, --replace / --name for sources already
there, --json on every listing, one layer order (top first) in the CLI and the API, and a
README that lists every command and option."""

from __future__ import annotations

import fcntl
import importlib.util
import json
import os
import pty
import re
import select
import struct
import subprocess
import sys
import termios
from pathlib import Path

import click
import httpx
import numpy as np
import pytest
from click.testing import CliRunner
from tests.conftest import make_project, running_server

from rovermap import corrections
from rovermap.cli import main
from rovermap.models import Traverse
from rovermap.project import Project

_spec = importlib.util.spec_from_file_location(
    "pyramid_rasters", Path(__file__).parents[1] / "data" / "pyramid_rasters.py")
assert _spec is not None and _spec.loader is not None
R = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(R)

README = Path(__file__).parents[2] / "README.md"


def cli(data: Path, *args: str) -> tuple[int, str, str]:
    res = CliRunner().invoke(main, ["--data", str(data), *args])
    if res.exception is not None and not isinstance(res.exception, SystemExit):
        raise res.exception
    return res.exit_code, res.stdout, res.stderr


def on_a_terminal(*args: str) -> tuple[int, str]:
    """Run ``rovermap ARGS`` with stderr on a pseudo-terminal; its exit status and stderr."""
    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 100, 0, 0))  # 100 columns
    proc = subprocess.Popen([sys.executable, "-m", "rovermap", *args], stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=slave)
    os.close(slave)
    chunks = []
    while True:
        ready, _, _ = select.select([master], [], [], 60)
        if not ready:
            proc.kill()
            break
        try:
            b = os.read(master, 65536)
        except OSError:  # EIO: the child closed the terminal
            break
        if not b:
            break
        chunks.append(b)
    os.close(master)
    return proc.wait(60), b"".join(chunks).decode(errors="replace")


@pytest.fixture
def tif(tmp_path: Path) -> Path:
    return R.write_geotiff(tmp_path / "ESP_1.tif", R.texture(300, 400, 1), res=0.5)


# -- progress ---------------------------------------------------------------------------------
@pytest.mark.slow
def test_progress_on_a_terminal_only_and_never_with_quiet(tmp_path: Path, tif: Path) -> None:
    code, err = on_a_terminal("--data", str(tmp_path / "a"), "basemap", "add", str(tif))
    assert code == 0, err
    assert "%|" in err  # a tqdm bar on the terminal
    code, err = on_a_terminal("--data", str(tmp_path / "b"), "-q", "basemap", "add", str(tif))
    assert code == 0, err
    assert err == ""  # -q: no bar, no summary
    proc = subprocess.run([sys.executable, "-m", "rovermap", "--data", str(tmp_path / "c"),
                           "basemap", "add", str(tif)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "%|" not in proc.stderr and "added image layer 'esp_1'" in proc.stdout  # a pipe


def test_adopt_reference_has_no_bar_with_quiet(tmp_path: Path) -> None:
    p = make_project(tmp_path / "site", n=60)
    t = p.traverse()
    assert t is not None
    p.set_traverse(Traverse(**{**t.__dict__, "corrected_xy": t.xy + 0.5}))
    p.close()
    code, err = on_a_terminal("--data", str(tmp_path / "site"), "-q", "traverse",
                              "adopt-reference", "--user", "ann")
    assert code == 0, err
    assert "adopting" not in err and err == ""
    q = Project(tmp_path / "site", create=False)
    assert len(corrections.history(q)) == 6  # the 6 locations moved
    q.close()


# -- --overwrite ------------------------------------------------------------------------------
def test_export_needs_overwrite(tmp_path: Path) -> None:
    make_project(tmp_path / "site").close()
    data = tmp_path / "site"
    out = tmp_path / "path.geojson"
    code, _, err = cli(data, "export", "-o", str(out))
    assert code == 0, err
    first = out.read_bytes()
    out.write_bytes(b"mine")
    code, _, err = cli(data, "export", "-o", str(out))
    assert code == 1
    assert f"{out} exists: give --overwrite to replace it" in err
    assert out.read_bytes() == b"mine"  # untouched
    code, _, err = cli(data, "export", "-o", str(out), "--overwrite")
    assert code == 0, err
    assert out.read_bytes() == first
    assert not [f for f in tmp_path.iterdir() if f.name.startswith(".")]  # no temporaries
    code, _, err = cli(data, "-q", "export", "-o", str(out), "--overwrite")
    assert code == 0 and err == ""


def test_export_default_name_needs_overwrite(tmp_path: Path, monkeypatch) -> None:
    make_project(tmp_path / "site").close()
    monkeypatch.chdir(tmp_path)
    code, _, err = cli(tmp_path / "site", "export", "-f", "csv")
    assert code == 0, err
    (name,) = [f.name for f in tmp_path.glob("*.csv")]
    code, _, err = cli(tmp_path / "site", "export", "-f", "csv")
    assert code == 1 and f"{name} exists: give --overwrite" in err


def test_deploy_nginx_needs_overwrite(tmp_path: Path) -> None:
    make_project(tmp_path / "site").close()
    out = tmp_path / "nginx.conf"
    assert cli(tmp_path / "site", "deploy", "nginx", "-o", str(out))[0] == 0
    code, _, err = cli(tmp_path / "site", "deploy", "nginx", "-o", str(out))
    assert code == 1 and "nginx.conf exists: give --overwrite" in err
    assert cli(tmp_path / "site", "deploy", "nginx", "-o", str(out), "--overwrite")[0] == 0


# -- sources already there --------------------------------------------------------------------
def test_basemap_same_source_needs_replace_or_a_new_name(tmp_path: Path, tif: Path) -> None:
    data = tmp_path / "data"
    assert cli(data, "basemap", "add", str(tif), "--no-progress")[0] == 0
    code, out, err = cli(data, "basemap", "add", str(tif), "--no-progress")
    assert code == 1, out
    assert "the project already has a layer 'esp_1'" in err
    assert "--replace" in err and "--name" in err
    assert sorted(p.name for p in (data / "tiles").iterdir()) == ["esp_1"]  # no esp_1-2
    # a new --name adds it again as another layer
    code, out, _ = cli(data, "basemap", "add", str(tif), "--name", "HiRISE red", "--no-progress")
    assert code == 0 and "added image layer 'hirise-red'" in out
    # the same file under another file name is the same source (resolved path)
    link = tmp_path / "copy_of_esp.tif"
    link.symlink_to(tif)
    code, _, err = cli(data, "basemap", "add", str(link), "--no-progress")
    assert code == 1 and "already added as layer 'esp_1'" in err
    # --replace without --name finds the layer by its source and rebuilds it
    code, out, _ = cli(data, "basemap", "add", str(link), "--replace", "--no-progress")
    assert code == 0 and "rebuilt image layer 'esp_1'" in out
    rows = json.loads(cli(data, "basemap", "list", "--json")[1])
    assert sorted(r["id"] for r in rows) == ["esp_1", "hirise-red"]


@pytest.mark.slow
def test_navcam_location_from_other_files_needs_force(tmp_path: Path) -> None:
    p = make_project(tmp_path / "site", n=20)
    p.close()
    rng = np.random.default_rng(0)
    clouds = []
    for k in range(2):
        pts = np.c_[rng.uniform(-3, 3, (4000, 2)), rng.normal(0, 0.05, 4000)]
        f = tmp_path / f"cloud{k}.npz"
        np.savez(f, points=pts, intensity=rng.uniform(0, 1, 4000))
        clouds.append(f)
    args = ["navcam", "add", "--workers", "0", "--location", "9", "--no-progress"]
    code, out, err = cli(tmp_path / "site", *args, str(clouds[0]))
    assert code == 0, err
    code, out, _ = cli(tmp_path / "site", *args, str(clouds[0]))
    assert code == 0 and "0 location(s) built, 1 already done" in out  # same files: skipped
    code, out, err = cli(tmp_path / "site", *args, str(clouds[1]))
    assert code == 1
    assert "location 9 already has a Navcam mosaic built from other files" in err
    assert "--force" in err and "0 location(s) built" in out
    code, out, err = cli(tmp_path / "site", *args, str(clouds[1]), "--force")
    assert code == 0 and "1 location(s) built" in out, err


def test_traverse_add_twice_needs_replace(tmp_path: Path) -> None:
    f = tmp_path / "path.csv"
    f.write_text("lon,lat\n354.4734,-1.9462\n354.4735,-1.9461\n354.4736,-1.9462\n")
    data = tmp_path / "site"
    assert cli(data, "traverse", "add", str(f), "--crs", "IAU_2015:49900")[0] == 0
    code, _, err = cli(data, "traverse", "add", str(f), "--crs", "IAU_2015:49900")
    assert code == 1
    assert "already has a traverse" in err and "traverse update" in err and "--replace" in err
    code, out, err = cli(data, "traverse", "add", str(f), "--crs", "IAU_2015:49900", "--replace")
    assert code == 0 and "imported 3 points" in out, err


def test_places_again_need_replace(tmp_path: Path) -> None:
    make_project(tmp_path / "site").close()
    data = tmp_path / "site"
    f = tmp_path / "targets.csv"
    f.write_text("name,x,y\nBuckskin,1,2\nMojave,3,4\n")
    code, out, err = cli(data, "places", "add", str(f))
    assert code == 0 and "added 2 places" in out, err
    f.write_text("name,x,y\nBuckskin,10,20\nJohn Klein,5,6\n")
    code, _, err = cli(data, "places", "add", str(f))
    assert code == 1
    assert "1 of its places are already in the project ('Buckskin')" in err
    assert "--replace" in err
    assert len(json.loads(cli(data, "places", "list", "--json")[1])) == 2  # nothing added
    code, out, err = cli(data, "places", "add", str(f), "--replace")
    assert code == 0 and "replaced 1 and added 1 places" in out, err
    rows = json.loads(cli(data, "places", "list", "--json")[1])
    assert sorted((r["name"], r["x"]) for r in rows) == [
        ("Buckskin", 10.0), ("John Klein", 5.0), ("Mojave", 3.0)]


def test_observations_again_need_replace(tmp_path: Path) -> None:
    make_project(tmp_path / "site").close()
    data = tmp_path / "site"
    f = tmp_path / "plans.json"
    f.write_text(json.dumps([{"site": 1, "drive": 9, "kind": "plan", "sol": 3},
                             {"site": 1, "drive": 19, "kind": "plan", "sol": 4}]))
    assert cli(data, "observations", "add", str(f))[0] == 0
    code, _, err = cli(data, "observations", "add", str(f))
    assert code == 1
    assert "2 of its records are already in the project (e.g. site 1 drive 9, plan)" in err
    assert "--replace" in err
    f.write_text(json.dumps([{"site": 1, "drive": 9, "kind": "plan", "sol": 5}]))
    code, out, err = cli(data, "observations", "add", str(f), "--replace")
    assert code == 0 and "added 1 records" in out, err
    got = json.loads(cli(data, "observations", "list", "1", "9", "--json")[1])
    assert got == [{"kind": "plan", "data": {"sol": 5}}]
    assert len(json.loads(cli(data, "observations", "list", "1", "19", "--json")[1])) == 1


# -- --json and one layer order ---------------------------------------------------------------
def test_every_listing_has_json(tmp_path: Path) -> None:
    p = make_project(tmp_path / "site")
    corrections.append(p, "move", user="ann", base_version=None, point=9, to=(1.0, 2.0))
    p.add_location_meta([(1, 9, "chemcam", {"target": "A"}), (1, 9, "plan", {"sol": 3})])
    p.close()
    data = tmp_path / "site"
    listings = {("basemap", "list"): [], ("places", "list"): [],
                ("observations", "list", "1", "9"): ["chemcam", "plan"],
                ("history",): ["move"], ("users", "list"): [], ("check",): []}
    for args, want in listings.items():
        code, out, err = cli(data, *args, "--json")
        assert code == 0, (args, err)
        rows = json.loads(out)
        assert isinstance(rows, list), args
        assert [r.get("kind") for r in rows] == want, args
    rows = json.loads(cli(data, "history", "--json")[1])
    assert rows[0]["point"] == 9 and rows[0]["to"] == [1.0, 2.0] and rows[0]["user"] == "ann"


@pytest.mark.slow
def test_layers_top_first_in_cli_and_api_and_positions_agree(tmp_path: Path) -> None:
    data = tmp_path / "data"
    for name in ("low", "mid", "top"):
        src = R.write_geotiff(tmp_path / f"{name}.tif", R.texture(64, 64, 1), res=0.5)
        assert cli(data, "basemap", "add", str(src), "--format", "png", "--no-progress")[0] == 0
    rows = json.loads(cli(data, "basemap", "list", "--json")[1])
    assert [r["id"] for r in rows] == ["top", "mid", "low"]
    assert rows[0]["position"] > rows[1]["position"] > rows[2]["position"]
    table = cli(data, "basemap", "list")[1].splitlines()
    assert [line.split()[0] for line in table[1:]] == ["top", "mid", "low"]
    # the CLI's position is the API's: move "low" above "top" with the CLI ...
    code, out, err = cli(data, "basemap", "set", "low", "--position",
                         str(rows[0]["position"] + 1))
    assert code == 0 and f"position {rows[0]['position'] + 1}" in out, err
    with running_server(data) as url:
        api = httpx.get(f"{url}/api/layers").json()
        assert [e["id"] for e in api] == ["low", "top", "mid"]
        assert {e["id"]: e["position"] for e in api} == {
            r["id"]: r["position"] for r in json.loads(cli(data, "basemap", "list",
                                                           "--json")[1])}
        # ... and "mid" to the bottom with the API: the CLI lists the same order
        r = httpx.patch(f"{url}/api/layers/mid", json={"position": rows[2]["position"] - 1},
                        headers={"Origin": url})
        assert r.status_code == 200, r.text
        assert [e["id"] for e in httpx.get(f"{url}/api/layers").json()] == ["low", "top", "mid"]
    rows2 = json.loads(cli(data, "basemap", "list", "--json")[1])
    assert [r["id"] for r in rows2] == ["low", "top", "mid"]
    code, _, err = cli(data, "basemap", "set", "low")
    assert code == 1 and "nothing to change" in err


# -- the README lists every command and option ------------------------------------------------
def _commands(cmd: click.Command, path: list[str]) -> list[tuple[str, click.Command]]:
    if isinstance(cmd, click.Group):
        return [c for n, sub in sorted(cmd.commands.items()) for c in _commands(sub, [*path, n])]
    return [(" ".join(path), cmd)]


def test_readme_lists_every_command_and_option() -> None:
    text = README.read_text()
    section = text[text.index("## The CLI"):]
    section = section[:section.index("\n## ", 3)]
    rows = [line for line in section.splitlines() if line.startswith("| `rovermap")]
    missing = []
    for path, cmd in _commands(main, ["rovermap"]):
        leaf = path.split()[-1]
        mine = [r for r in rows if r.startswith(f"| `{path}") or (
            len(path.split()) == 3 and r.startswith(f"| `{path.rsplit(' ', 1)[0]} ")
            and re.search(rf"(/ |`){re.escape(leaf)}\b", r))]
        if not mine:
            missing.append(path)
            continue
        for param in cmd.params:
            if isinstance(param, click.Option):
                names = param.opts + param.secondary_opts
                if param.name != "progress" and not param.hidden and not any(
                        re.search(rf"(?<![\w-]){re.escape(o)}(?![\w-])", r)
                        for r in mine for o in names):
                    missing.append(f"{path} {names[0]}")
    for opt in ("--data", "-q", "--quiet", "-v", "--verbose"):
        if opt not in section:
            missing.append(opt)
    assert missing == []
    for code in ("`0`", "`1`", "`2`", "`130`"):
        assert code in section
