"""The user-facing errors every front end turns into one line: exit status 2 for bad input, 1 for an output
that could not be finished.

They live apart from config and the command line so that the modules those load (the law registry, the
sweep engine, its plots) can raise them without importing config or the command line back.
"""

from __future__ import annotations

__all__ = ["ConfigError", "OutputError", "UsageError"]


class ConfigError(ValueError):
    """A problem in a world file, worded for the user: ``FILE: key.path: what is wrong``.

    Errors about one key also carry its parts (`source`, `key`, `reason`; None otherwise), so that a caller
    can say where the value came from (`--set key.path: what is wrong` for a command-line override).
    """

    def __init__(self, message: str, *, source: str | None = None, key: str | None = None,
                 reason: str | None = None) -> None:
        super().__init__(message)
        self.source = source
        self.key = key
        self.reason = reason

    @classmethod
    def at(cls, source: str, key: str, reason: str) -> ConfigError:
        """The error ``SOURCE: KEY: REASON`` with its parts kept."""
        return cls(f"{source}: {key}: {reason}", source=source, key=key, reason=reason)


class UsageError(Exception):
    """A problem with the command line or an output path, worded for the user."""


class OutputError(RuntimeError):
    """An output that could not be finished while a command ran (its folder removed, the disk full, the encoder
    gone), worded for the user: the command ends in one line, exit status 1, and keeps nothing half-written."""
