"""Write-to-a-temporary-then-rename: an output file is either complete under its final name or absent.

Every file robotsim writes (summary JSON, run logs, figures, videos, screenshots) goes through `PendingFile`:
the data goes to a hidden temporary beside the target (same directory, so the rename cannot cross file systems),
named `.<stem>.<random>.partial<suffix>` (the suffix is kept so tools that pick a format by extension, ffmpeg,
matplotlib, pygame, still do). It gets the permissions of an ordinary new file (0666 less the umask, not the 0600
of `tempfile.mkstemp`). `commit()` renames it onto the target in one step; any exception, KeyboardInterrupt or
signal turned into an exception (see robotsim.cli) removes it instead. `discard_pending()` removes whatever is
still pending, for a last-moment cleanup. Inside `together()` commits are held back until the block ends, so a
command that writes several outputs (video, summary, log, figure) leaves all of them or none.
"""

from __future__ import annotations

import json
import os
import secrets
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType
from typing import IO, Any

__all__ = ["PendingFile", "write_atomic", "write_json_atomic", "replacing", "together", "discard_pending",
           "committed", "shown_path"]

_PENDING: set[Path] = set()  # temporaries not yet committed or discarded, in this process
_TARGET_OF: dict[Path, Path] = {}  # every temporary this process made -> its target (for errors worded to users)
_COMMITTED: list[Path] = []  # final paths renamed into place, in order (what an interrupted command did write)
_HELD: list[list[PendingFile]] = []  # open together() blocks, innermost last: commits waiting for the block's end
stop_requested: int | None = None  # a signal number once SIGINT/SIGTERM arrived (robotsim.interrupts sets it)


class PendingFile:
    """A hidden temporary file beside `target` that becomes `target` on `commit()` and vanishes on `discard()`.

    Use as a context manager (commit on a clean exit, discard on any exception) or call the two methods directly
    when the writer lives longer than one block (the video writer). `fsync=True` flushes the data and the
    directory entry to the disk before and after the rename, for outputs that must survive a power cut.
    """

    def __init__(self, target: str | os.PathLike[str], *, fsync: bool = False) -> None:
        self.target = Path(target)
        self.fsync = fsync
        missing = [d for d in (self.target.parent, *self.target.parent.parents) if not d.exists()]
        self._created = missing  # directories made for this file, innermost first: removed again on discard
        stem, suffix = self.target.stem, self.target.suffix
        try:
            self.target.parent.mkdir(parents=True, exist_ok=True)
            while True:  # O_EXCL: a fresh name, never someone else's file; mode 0666 lets the umask decide
                temporary = self.target.with_name(f".{stem}.{secrets.token_hex(4)}.partial{suffix}")
                try:
                    descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
                except FileExistsError:
                    continue
                break
        except OSError as exc:  # worded with the user's path: the hidden temporary is not theirs to know
            self._remove_created()
            raise OSError(exc.errno, exc.strerror, str(self.target)) from None
        os.close(descriptor)
        _PENDING.add(temporary)
        _TARGET_OF[temporary] = self.target
        self.path = temporary  # where the data goes until commit()
        self.done = False

    def open(self, mode: str = "wb", **kwargs: Any) -> IO[Any]:
        """Open the temporary file (truncating it) for writing."""
        return open(self.path, mode, **kwargs)

    def commit(self) -> Path:
        """Rename the temporary onto the target (atomic on POSIX) and return the target."""
        if self.done:
            raise ValueError(f"{self.target}: already committed or discarded")
        if stop_requested is not None:  # the interrupt was swallowed on the way (a library's except): still stop
            self.discard()
            raise KeyboardInterrupt(stop_requested)
        if _HELD and self not in _HELD[0]:
            _HELD[0].append(self)  # renamed when the outermost together() block ends cleanly
            return self.target
        try:
            if self.fsync:
                with open(self.path, "rb+") as handle:
                    os.fsync(handle.fileno())
            os.replace(self.path, self.target)
        except BaseException:
            self.discard()
            raise
        self.done = True
        _PENDING.discard(self.path)
        _COMMITTED.append(self.target)
        if self.fsync:
            directory = os.open(self.target.parent, os.O_RDONLY)
            try:
                os.fsync(directory)
            finally:
                os.close(directory)
        return self.target

    def discard(self) -> None:
        """Remove the temporary (and the directories made for it, if empty); the target is left as it was."""
        self.done = True
        self.path.unlink(missing_ok=True)
        _PENDING.discard(self.path)
        self._remove_created()

    def _remove_created(self) -> None:
        """Remove the directories made for this file, innermost first, while they are empty."""
        for directory in self._created:  # only if still empty: another output may live there by now
            try:
                directory.rmdir()
            except OSError:
                break
        self._created = []

    def __enter__(self) -> PendingFile:
        """Return self."""
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        """Commit after a clean block, discard after any exception."""
        if self.done:
            return
        if exc_type is None:
            self.commit()
        else:
            self.discard()


@contextmanager
def together() -> Iterator[None]:
    """Hold back every commit made inside the block; rename them all when it ends cleanly, discard all if it raises.

    A run that is interrupted while writing its third output then leaves none of them, rather than a summary that
    belongs to a run whose figure was never drawn.
    """
    if _HELD:  # nested: the outermost block decides
        yield
        return
    held: list[PendingFile] = []
    _HELD.append(held)
    try:
        yield
    except BaseException:
        _HELD.clear()
        for pending in held:
            pending.discard()
        raise
    _HELD.clear()
    try:
        for pending in held:
            pending.commit()
    except BaseException:
        for pending in held:
            if not pending.done:
                pending.discard()
        raise


@contextmanager
def replacing(target: str | os.PathLike[str], *, fsync: bool = False) -> Iterator[Path]:
    """Yield a temporary path to write `target` to (by any library); rename it into place if the block succeeds."""
    with PendingFile(target, fsync=fsync) as pending:
        yield pending.path


def write_atomic(target: str | os.PathLike[str], write: Callable[[IO[bytes]], object], *,
                 fsync: bool = False) -> Path:
    """Call `write(binary_file)` on a temporary beside `target`, then rename it to `target` (never half a file)."""
    with PendingFile(target, fsync=fsync) as pending:
        with pending.open("wb") as out:
            write(out)
    return pending.target


def write_json_atomic(target: str | os.PathLike[str], data: Any, *, fsync: bool = False) -> Path:
    """Write `data` as indented JSON (with a final newline) to `target` atomically."""
    text = json.dumps(data, indent=2) + "\n"  # serialise first: a TypeError leaves no temporary at all
    return write_atomic(target, lambda out: out.write(text.encode("utf-8")), fsync=fsync)


def discard_pending() -> list[Path]:
    """Remove every temporary this process still has pending (last-moment cleanup); return what was removed."""
    removed = sorted(_PENDING)
    for temporary in removed:
        temporary.unlink(missing_ok=True)
    _PENDING.clear()
    return removed


def shown_path(name: str | os.PathLike[str]) -> str:
    """The path to show a user for a file name in an error: a pending temporary's target, else `name` itself."""
    return str(_TARGET_OF.get(Path(name), name))


def committed() -> list[Path]:
    """The final paths this process has renamed into place so far, oldest first."""
    return list(_COMMITTED)


def kept_since(already: int) -> str:
    """What a command that stopped early kept, for its one line: "no output written", or the complete files
    renamed into place since `already` (len(committed()) when it began)."""
    kept = _COMMITTED[already:]
    return "no output written" if not kept else "kept complete: " + ", ".join(str(p) for p in kept)
