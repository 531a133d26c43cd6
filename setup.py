"""Build hook: the wheel carries the bundled front end (``src/rovermap/server/static``).

Everything else is in pyproject.toml.  ``build_py`` (and ``sdist``) run ``npm run build`` in
``web/`` (``npm ci`` first when ``web/node_modules`` is missing) so that ``python -m build``
from a clean checkout yields a wheel with the map page.  Build isolation only isolates Python
packages: node and npm come from PATH.  An sdist carries the built ``static`` folder and no
``web/``, so a wheel built from it needs no node.  Editable installs skip the hook (``make web``
builds the same folder in the source tree).
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py
from setuptools.command.sdist import sdist

ROOT = Path(__file__).resolve().parent
WEB = ROOT / "web"
STATIC = ROOT / "src" / "rovermap" / "server" / "static"


def build_frontend() -> None:
    """Bundle web/ into src/rovermap/server/static (esbuild), or check it is already there."""
    if not (WEB / "package.json").is_file():
        if (STATIC / "index.html").is_file():
            return  # building from an sdist: the front end is already built
        raise SystemExit(f"rovermap: no front end: neither {WEB} nor {STATIC} is here")
    npm = shutil.which("npm")
    if npm is None:
        raise SystemExit("rovermap: npm is needed to bundle the front end (web/): install "
                         "Node.js and npm (Debian: apt-get install nodejs npm)")
    if not (WEB / "node_modules" / ".package-lock.json").is_file():
        subprocess.run([npm, "ci", "--no-audit", "--no-fund"], cwd=WEB, check=True)
    subprocess.run([npm, "run", "--silent", "build"], cwd=WEB, check=True)
    if not (STATIC / "index.html").is_file():
        raise SystemExit(f"rovermap: `npm run build` wrote no {STATIC / 'index.html'}")


class BuildPy(build_py):  # type: ignore[misc]
    def run(self) -> None:
        if not getattr(self, "editable_mode", False):
            build_frontend()
        super().run()


class Sdist(sdist):  # type: ignore[misc]
    def run(self) -> None:
        build_frontend()
        super().run()


setup(cmdclass={"build_py": BuildPy, "sdist": Sdist})
