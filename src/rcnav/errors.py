"""Exceptions raised on bad input; the CLI turns them into exit code 2."""


class RcnavError(Exception):
    """Base class for every error rcnav reports to a user."""


class ConfigError(RcnavError, ValueError):
    """A nonsense parameter value."""


class WorldError(RcnavError, ValueError):
    """A malformed world file; the message names the file and the field."""


class FileFormatError(RcnavError, ValueError):
    """A missing, corrupt or mismatched data/model file."""
