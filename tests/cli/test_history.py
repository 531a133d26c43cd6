"""`rovermap history`: list, undo, redo and restore from the command line."""

from __future__ import annotations

from click.testing import CliRunner
from tests.conftest import make_project

from rovermap import corrections
from rovermap.cli import main


def run(root, *args):
    return CliRunner().invoke(main, ["--data", str(root), "history", *args])


def test_history_lists_undoes_and_restores(tmp_path):
    root = tmp_path / "site"
    p = make_project(root)
    assert "no corrections yet" in run(root).output
    corrections.append(p, "move", user="ann", base_version=0, point=9, to=(1.5, 2.5))
    corrections.append(p, "move", user="bob", base_version=1, point=19, to=(3.0, 4.0))
    out = run(root).output
    assert "ann" in out and "location 9" in out and "(1.500, 2.500)" in out
    assert "location 19" in run(root, "--location", "19").output
    assert "location 9" not in run(root, "--location", "19").output
    r = run(root, "--undo", "--user", "cli")
    assert r.exit_code == 0 and "version 3" in r.output
    assert corrections.state(p).anchors == {9: (1.5, 2.5)}
    r = run(root, "--restore", "0")
    assert r.exit_code == 0
    assert corrections.state(p).anchors == {}
    run(root, "--restore", "2")
    assert corrections.state(p).anchors == {9: (1.5, 2.5), 19: (3.0, 4.0)}
    bad = run(root, "--restore", "999")
    assert bad.exit_code == 1 and "no version 999" in bad.output


def test_history_on_a_missing_project_is_a_clear_error(tmp_path):
    r = run(tmp_path / "nothing-here")
    assert r.exit_code == 1 and "no rovermap project here" in r.output
