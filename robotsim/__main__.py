"""`python -m robotsim ...` and the `robotsim` console script.

`main` installs the SIGINT/SIGTERM/SIGHUP handlers before it imports the command line (and with it numpy, scipy,
pymunk), so an interrupt at any moment, even during those imports, ends in one line and exit status 130, 143 or 129.

It also runs numpy's BLAS (OpenBLAS, in numpy's wheels) on one thread unless OPENBLAS_NUM_THREADS says otherwise:
OpenBLAS starts a thread per core when numpy loads, about 40 ms of CPU and 60 ms of wall time of every command
on a 2-core machine, for nothing: no control step calls BLAS (the kernels are numba's), only the start-up graph
analysis does, on matrices a few hundred robots across. Dask's workers do the same by default.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence

from .interrupts import guarded


def _cli(argv: Sequence[str] | None) -> int:
    from .cli import main as cli_main  # the heavy imports happen here, inside the handlers

    return cli_main(argv)


def one_blas_thread() -> None:
    """OPENBLAS_NUM_THREADS=1 for this process and its children, unless it is set already or numpy is loaded."""
    if "numpy" not in sys.modules:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: the command line with signals and closed pipes handled from the first instruction."""
    one_blas_thread()
    return guarded(_cli, argv)


if __name__ == "__main__":
    sys.exit(main())
