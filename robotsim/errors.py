"""The user-facing errors every front end turns into one line and exit status 2.

They live apart from config and the command line so that the modules those load (the law registry, the
sweep engine, its plots) can raise them without importing config or the command line back.
"""

from __future__ import annotations

__all__ = ["ConfigError", "UsageError"]


class ConfigError(ValueError):
    """A problem in a world file, worded for the user: ``FILE: key.path: what is wrong``."""


class UsageError(Exception):
    """A problem with the command line or an output path, worded for the user."""
