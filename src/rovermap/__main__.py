"""``python -m rovermap`` is the ``rovermap`` command."""

from rovermap.cli import main

main()
