"""The user-facing error every front end turns into one line and exit status 2.

It lives apart from config so that modules config itself loads (the law registry) can raise it without
importing config back.
"""

from __future__ import annotations

__all__ = ["ConfigError"]


class ConfigError(ValueError):
    """A problem in a world file, worded for the user: ``FILE: key.path: what is wrong``."""
