"""Progress bars for long commands: rich's, on stderr, and only on a terminal.

``gcf-mesh analyze`` and ``recover`` count the bytes of the recording read (for files of
:data:`MIN_BYTES` or more: a smaller one is read in about a second), ``sweep`` the grid's
points, ``tools/reproduce_paper.py`` its runs. Nothing is drawn with ``--json`` (``quiet``),
or when stderr is not a terminal (a pipe, a file, CI); then rich is not even imported. The bar
never writes to stdout: what a command prints there is the same with or without it.

The caller's side is :func:`bar` (a context manager giving a :class:`Bar` to update),
:func:`iterate` (a bar over an iterable), :func:`reading` (a bar over reading a file, for
the recording reader) and :class:`TrackedFile` (a binary file that reports its read
position, per chunk read rather than per message).
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterable, Iterator, Sized
from contextlib import contextmanager
from pathlib import Path
from typing import IO, TYPE_CHECKING, Any, Literal, TypeVar

from gcf_mesh.fields import printable

if TYPE_CHECKING:
    from rich.console import Console
    from rich.progress import Progress, TaskID

__all__ = ["MIN_BYTES", "Bar", "TrackedFile", "bar", "enabled", "iterate", "reading"]

# analyze and recover draw a bar for a recording of this size or more (reading runs at a few
# MB/s: smaller files take about a second, and a bar would only flash).
MIN_BYTES = 4 * 2**20

T = TypeVar("T")


class Bar:
    """A progress bar to update; this one draws nothing (``quiet``, or not a terminal)."""

    shown = False

    def update(self, completed: float) -> None:
        """Set the work done so far (e.g. the bytes read)."""

    def advance(self, n: float = 1) -> None:
        """Add ``n`` to the work done (e.g. one point, one run)."""


_QUIET = Bar()


class _Drawn(Bar):
    shown = True

    def __init__(self, progress: Progress, task: TaskID) -> None:
        self._progress, self._task = progress, task

    def update(self, completed: float) -> None:
        self._progress.update(self._task, completed=completed)

    def advance(self, n: float = 1) -> None:
        self._progress.advance(self._task, n)


def _is_terminal(stream: Any) -> bool:
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError, OSError):  # no isatty, or closed
        return False


def enabled(stream: Any = None, *, quiet: bool = False) -> bool:
    """Whether a bar is drawn: not ``quiet`` (``--json``), and ``stream`` (default: stderr)
    is a terminal."""
    return not quiet and _is_terminal(sys.stderr if stream is None else stream)


def _console() -> Console | None:
    """rich's console on stderr, if stderr is a terminal (tests replace this function with
    one returning a ``Console(force_terminal=True)`` on a ``StringIO``)."""
    if not enabled():
        return None
    from rich.console import Console

    console = Console(stderr=True)
    return console if console.is_terminal else None


@contextmanager
def bar(
    label: str, total: float, *, unit: Literal["bytes", "items"] = "items", quiet: bool = False
) -> Iterator[Bar]:
    """A bar of ``total`` (bytes, or items: points, runs) on stderr; a no-op :class:`Bar` when
    ``quiet`` or stderr is not a terminal. It reaches ``total`` when the block ends normally
    (not when it raises). rich is imported only here, only when drawing."""
    console = None if quiet else _console()
    if console is None:
        yield _QUIET
        return
    from rich.progress import (
        BarColumn,
        DownloadColumn,
        MofNCompleteColumn,
        Progress,
        TaskProgressColumn,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    with Progress(
        TextColumn("{task.description}", markup=False),  # a file name is not markup
        BarColumn(),
        TaskProgressColumn(),
        DownloadColumn() if unit == "bytes" else MofNCompleteColumn(),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=console,
        # What the caller prints meanwhile goes above the bar when stdout is that terminal
        # too; stdout redirected to a file is left alone.
        redirect_stdout=_is_terminal(sys.stdout),
        redirect_stderr=False,
    ) as progress:
        task = progress.add_task(label, total=total)
        yield _Drawn(progress, task)
        progress.update(task, completed=total)


def iterate(
    items: Iterable[T], label: str, total: int | None = None, *, quiet: bool = False
) -> Iterator[T]:
    """``items``, one by one, with a bar that advances as each is done (when the next is
    asked for)."""
    if total is None:
        total = len(items) if isinstance(items, Sized) else 0
    with bar(label, total, quiet=quiet) as b:
        for item in items:
            yield item
            b.advance()


@contextmanager
def reading(
    path: str | os.PathLike[str], verb: str = "reading", *, quiet: bool = False
) -> Iterator[Callable[[int], None] | None]:
    """A bar of the bytes of ``path`` read, if it holds :data:`MIN_BYTES` or more: gives
    the ``progress`` callback for the reader (:func:`~gcf_mesh.recording.reader.read_recording`,
    ``recover``), or None when there is no bar (then the reader wraps nothing)."""
    size = os.path.getsize(path)
    if size < MIN_BYTES:
        yield None
        return
    with bar(f"{verb} {printable(Path(path).name, 60)}", size, unit="bytes", quiet=quiet) as b:
        yield b.update if b.shown else None


class TrackedFile:
    """A binary file for reading that calls ``report(position)`` after a read, at most every
    ``step`` bytes: per chunk read, not per message (an MCAP reader reads a chunk at a time).
    ``report`` may be set later (None: nothing reported), e.g. once the summary at the file's
    end has been read."""

    def __init__(
        self, f: IO[bytes], report: Callable[[int], None] | None = None, step: int = 1 << 16
    ) -> None:
        self._f, self.report, self._step = f, report, step
        self._pos = f.tell()
        self._next = 0

    def read(self, n: int = -1) -> bytes:
        data = self._f.read(n)
        self._pos += len(data)
        if self.report is not None and self._pos >= self._next:
            self._next = self._pos + self._step
            self.report(self._pos)
        return data

    def seek(self, offset: int, whence: int = 0) -> int:
        self._pos = self._f.seek(offset, whence)
        return self._pos

    def tell(self) -> int:
        return self._pos

    def seekable(self) -> bool:
        return self._f.seekable()

    def __getattr__(self, name: str) -> Any:
        return getattr(self._f, name)
