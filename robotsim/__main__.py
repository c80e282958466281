"""`python -m robotsim ...` and the `robotsim` console script.

`main` installs the SIGINT/SIGTERM handlers before it imports the command line (and with it numpy, scipy, pymunk),
so an interrupt at any moment, even during those imports, ends in one line and exit status 130 or 143.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from .interrupts import guarded


def _cli(argv: Sequence[str] | None) -> int:
    from .cli import main as cli_main  # the heavy imports happen here, inside the handlers

    return cli_main(argv)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: the command line with signals and closed pipes handled from the first instruction."""
    return guarded(_cli, argv)


if __name__ == "__main__":
    sys.exit(main())
