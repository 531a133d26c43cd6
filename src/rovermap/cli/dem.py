"""`rovermap dem` (owner fills in the commands)."""

from __future__ import annotations

from .options import main  # noqa: F401
