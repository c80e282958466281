"""What a sweep installs on the Dask workers of a cluster it starts (imports distributed: only for sweeps)."""

from __future__ import annotations

import signal
import threading
from typing import Any

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["IgnoreInterrupts"]


class IgnoreInterrupts(WorkerPlugin):
    """The worker process ignores SIGINT: Ctrl-C on a terminal reaches the whole process group, and the sweep's
    own process cancels the work and closes the workers in order (otherwise each worker prints a traceback)."""

    def setup(self, worker: Any) -> None:  # noqa: ARG002 - dask calls setup(worker=...)
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
