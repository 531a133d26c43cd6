"""Shared demo fixtures: one terrain and one traverse per session (they are pure)."""

from __future__ import annotations

import pytest

from rovermap.demo.terrain import Terrain
from rovermap.demo.traverse import DemoTraverse, generate_traverse


@pytest.fixture(scope="session")
def terrain() -> Terrain:
    """The default 2048 m demo terrain (seed 0)."""
    return Terrain(0, 2048.0)


@pytest.fixture(scope="session")
def traverse(terrain: Terrain) -> DemoTraverse:
    """The default demo traverse over it."""
    return generate_traverse(terrain, seed=0)
