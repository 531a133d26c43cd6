"""Storage beyond the project repository: accounts (:mod:`.accounts`)."""
