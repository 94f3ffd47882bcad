"""Errors that reach the user as one line and exit code 2."""


class HilError(Exception):
    """A problem the user can fix; the CLI prints it as one line and exits 2."""


class ConfigError(HilError, ValueError):
    """Bad configuration or command-line input."""
