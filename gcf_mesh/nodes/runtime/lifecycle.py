"""Starting and stopping a node process: the stop signals, the flag its loops wait
on, dying with the launcher, and its lines to the launcher.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

STOP_SIGNALS = frozenset({signal.SIGTERM, signal.SIGINT})
"""What stops a node. ``gcf-mesh up`` starts its children with these blocked (held pending,
inherited through exec) and :class:`StopFlag` unblocks them once its handlers are in place:
a Ctrl-C or a SIGTERM that comes while a child still imports Python is then neither a
``KeyboardInterrupt`` in its site import (a Python fatal error) nor a death before it wrote
anything, but a stop it acts on once ready."""


class StopFlag:
    """Set by SIGTERM or SIGINT (or by the node itself); loops wait on it instead of sleeping,
    so a signal ends them at once and the node closes its session on the way out.

    A node that ``gcf-mesh up`` started (:func:`launched`) ignores SIGINT: a terminal's
    Ctrl-C reaches the whole process group, and it is the launcher that turns it into a stop
    in order (SIGTERM to the supervisor first, which stops the run and writes its summary and
    recording, then to the nodes, the router last). A Ctrl-C that ended every process at
    once would leave the supervisor without the router or the nodes it reports on."""

    def __init__(self, install: bool = True) -> None:
        self._event = threading.Event()
        self.signalled = False  # stopped by SIGTERM or SIGINT (not by the run's end)
        if install and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGTERM, self._on_signal)
            signal.signal(signal.SIGINT, signal.SIG_IGN if launched() else self._on_signal)
            # Now what the launcher held while this process started is delivered (above).
            signal.pthread_sigmask(signal.SIG_UNBLOCK, STOP_SIGNALS)

    def _on_signal(self, signum: int, frame: object) -> None:
        self.signalled = True
        self._event.set()

    def set(self) -> None:
        self._event.set()

    def is_set(self) -> bool:
        return self._event.is_set()

    def wait(self, seconds: float) -> bool:
        """Sleep up to ``seconds``; True if stopping."""
        return self._event.wait(max(0.0, seconds))


PARENT_ENV = "GCF_MESH_PARENT_PID"
"""Set by the launcher to its pid; a node started with it dies with the launcher."""


def launched() -> bool:
    """Whether ``gcf-mesh up`` started this process (it sets :data:`PARENT_ENV`)."""
    return bool(os.environ.get(PARENT_ENV))


def die_with_parent() -> None:
    """If started by ``gcf-mesh up``, get SIGTERM when the launcher dies (Linux
    ``PR_SET_PDEATHSIG``), and exit now if it already has. A no-op elsewhere."""
    parent = os.environ.get(PARENT_ENV)
    if not parent:
        return
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):
        return
    if os.getppid() != int(parent):
        raise SystemExit(0)


def emit(line: str) -> None:
    """One line to stdout, flushed (the launcher reads the supervisor's stdout)."""
    sys.stdout.write(line + "\n")
    sys.stdout.flush()
