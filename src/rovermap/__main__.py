"""``python -m rovermap`` is the ``rovermap`` command."""

from rovermap.cli import main

if __name__ == "__main__":
    main()
