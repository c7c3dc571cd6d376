"""The failure taxonomy: every error a user can cause maps to one exit code.

The library raises these; only :mod:`sunshade.cli` turns them into messages
and exit codes, so library callers get exceptions, never ``sys.exit``.
"""

from __future__ import annotations

__all__ = [
    "EXIT_OK",
    "EXIT_ROWS_FAILED",
    "EXIT_USAGE",
    "EXIT_UNREADABLE",
    "EXIT_METADATA",
    "EXIT_REGION",
    "EXIT_PHYSICS",
    "EXIT_INTERNAL",
    "EXIT_INTERRUPTED",
    "SunshadeError",
    "UsageError",
    "ConfigError",
    "UnreadableFileError",
    "MetadataError",
    "RegionError",
    "PhysicsError",
]


EXIT_OK = 0


EXIT_ROWS_FAILED = 1


EXIT_USAGE = 2


EXIT_UNREADABLE = 3


EXIT_METADATA = 4


EXIT_REGION = 5


EXIT_PHYSICS = 6


EXIT_INTERNAL = 70


EXIT_INTERRUPTED = 130


class SunshadeError(Exception):
    """Base class: a problem with the user's input, reported in one line.

    Parameters
    ----------
    message
        What is wrong and what to do about it.
    path
        The file the problem is in, if any; it is prefixed to the message.
    """

    exit_code = EXIT_INTERNAL
    kind = "error"

    def __init__(self, message: str, *, path=None):
        self.path = None if path is None else str(path)
        self.message = message
        super().__init__(self.__str__())

    def __str__(self) -> str:
        return f"{self.path}: {self.message}" if self.path else self.message


class UsageError(SunshadeError):
    """A flag or argument is missing, malformed or out of range."""

    exit_code = EXIT_USAGE
    kind = "usage"


class ConfigError(UsageError):
    """A TOML configuration file has an unknown key, a wrong type or a bad value."""

    kind = "config"


class UnreadableFileError(SunshadeError):
    """A file is missing, truncated, corrupt or of an unsupported format."""

    exit_code = EXIT_UNREADABLE
    kind = "unreadable"


class MetadataError(SunshadeError):
    """Metadata that the computation needs is missing and no flag supplies it."""

    exit_code = EXIT_METADATA
    kind = "metadata"


class RegionError(SunshadeError):
    """A region is empty, outside the frame, clipped, or not found."""

    exit_code = EXIT_REGION
    kind = "region"


class PhysicsError(SunshadeError):
    """The inputs leave the model's valid range (no direct sun, sun below the horizon ...)."""

    exit_code = EXIT_PHYSICS
    kind = "physics"
