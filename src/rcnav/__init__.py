"""rcnav: reservoir-computing robot navigation by imitation (RC-HC)."""

__version__ = "0.1.0"
