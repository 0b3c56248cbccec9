"""What every test owes the tests after it: the pytest process left as the test found it.

An autouse check compares, before and after each test, the process-wide state a test can
change by accident: the signal handlers, the environment, the working directory, the root
logger (its handlers, its level, ``logging.disable``) and the Python threads still running.
A test that leaves one of them changed fails, naming what it changed, and the check puts it
back, so that one leak is reported once, by the test that made it, and not as a mystery
failure in some test after it (as an ignored SIGINT once was).
"""

from __future__ import annotations

import logging
import os
import resource
import signal
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

# pytest keeps each test module's assertion-rewritten bytecode in __pycache__, unless
# PYTHONDONTWRITEBYTECODE is set (it is on this machine, and on CI's): then each of the
# three xdist workers of every run parsed and rewrote every test module again, about
# 3 s of CPU each (docs/testing.md). The cache is pytest's own, beside the tests.
sys.dont_write_bytecode = False

WATCHED_SIGNALS = (
    signal.SIGINT,
    signal.SIGTERM,
    signal.SIGHUP,
    signal.SIGQUIT,
    signal.SIGCHLD,
    signal.SIGPIPE,
    signal.SIGUSR1,
    signal.SIGUSR2,
)
"""SIGALRM is not watched: pytest-timeout sets and resets it around each test itself."""

PYTEST_OWN_VARIABLES = frozenset({"PYTEST_CURRENT_TEST"})
"""Set by pytest itself to the phase it is in."""

THREAD_GRACE = 3.0
"""s a thread the test started may take to end after the test (a reader thread sees its
process's pipe close, a server thread its socket): longer, and it is a thread left behind."""


LIBRARY_THREADS = ("Dask-Offload",)
"""Name prefixes of threads a library keeps for the life of the process, started by the first
test that needs them: distributed's offload executor (``distributed.utils``) is one."""


def _own_handler(handler: logging.Handler) -> bool:
    """A handler somebody other than pytest put on the root logger (pytest adds its own
    capturing handlers around each phase of a test, new ones each time)."""
    return not type(handler).__module__.startswith("_pytest")


def _python_threads() -> set[threading.Thread]:
    # Threads not started by Python (zenoh's, numba's) show as _DummyThread once they have
    # run Python code, and never end from Python's point of view: they are not ours to judge.
    return {
        t
        for t in threading.enumerate()
        if t.is_alive()
        and not isinstance(t, threading._DummyThread)
        and not t.name.startswith(LIBRARY_THREADS)
    }


@dataclass(frozen=True)
class ProcessState:
    """The process-wide state a test must leave as it found it."""

    handlers: dict[int, Any]
    environ: dict[str, str]
    cwd: str
    root_handlers: tuple[logging.Handler, ...]
    root_level: int
    logging_disabled: int
    threads: frozenset[threading.Thread]

    @classmethod
    def now(cls) -> ProcessState:
        root = logging.getLogger()
        return cls(
            handlers={int(s): signal.getsignal(s) for s in WATCHED_SIGNALS},
            environ={k: v for k, v in os.environ.items() if k not in PYTEST_OWN_VARIABLES},
            cwd=os.getcwd(),
            root_handlers=tuple(h for h in root.handlers if _own_handler(h)),
            root_level=root.level,
            logging_disabled=logging.root.manager.disable,
            threads=frozenset(_python_threads()),
        )

    def changes_since(self, before: ProcessState) -> list[str]:
        """What differs from ``before``, one line each (empty when nothing does)."""
        found = [
            f"the handler of {signal.Signals(s).name}: {before.handlers[s]!r} -> {h!r}"
            for s, h in self.handlers.items()
            if h != before.handlers[s]
        ]
        for name in sorted(set(before.environ) | set(self.environ)):
            was, now = before.environ.get(name), self.environ.get(name)
            if was != now:
                found.append(f"the environment variable {name}: {was!r} -> {now!r}")
        if self.cwd != before.cwd:
            found.append(f"the working directory: {before.cwd} -> {self.cwd}")
        if self.root_handlers != before.root_handlers:
            found.append(
                f"the root logger's handlers: {before.root_handlers} -> {self.root_handlers}"
            )
        if self.root_level != before.root_level:
            found.append(f"the root logger's level: {before.root_level} -> {self.root_level}")
        if self.logging_disabled != before.logging_disabled:
            found.append(f"logging.disable: {before.logging_disabled} -> {self.logging_disabled}")
        left = sorted(t.name for t in self.threads - before.threads)
        if left:
            found.append(f"threads still running: {', '.join(left)}")
        return found

    def restore(self) -> None:
        """Put back what can be put back (a thread cannot be: it is only reported)."""
        for s, handler in self.handlers.items():
            if handler is not None:
                signal.signal(s, handler)
        for name in set(os.environ) - set(self.environ) - PYTEST_OWN_VARIABLES:
            del os.environ[name]
        os.environ.update(self.environ)
        os.chdir(self.cwd)
        root = logging.getLogger()
        for h in [h for h in root.handlers if _own_handler(h)]:
            root.removeHandler(h)
        for h in self.root_handlers:
            root.addHandler(h)
        root.setLevel(self.root_level)
        logging.disable(self.logging_disabled)


def _settled(before: ProcessState) -> ProcessState:
    """The state now, after giving the test's own threads :data:`THREAD_GRACE` to end."""
    deadline = time.monotonic() + THREAD_GRACE
    for t in _python_threads() - before.threads:
        t.join(max(0.0, deadline - time.monotonic()))
    return ProcessState.now()


_handlers_at_start: dict[int, Any] = {}
"""The signal handlers this process had when its first test began."""

_previous_test = ["(none: the session's start)"]
"""The test this process ran last, whose fixtures' setup or teardown (a module's or a
session's, outside the per-test check) is the suspect when a handler changed between tests."""


def _check_handlers_between_tests(before: ProcessState) -> None:
    """Fail (and put back) a handler that changed since the first test began, between two
    tests: a module- or session-scoped fixture, or collection, changed it where the
    per-test check cannot see (SIGINT was once found ignored that way in an xdist worker:
    every process it spawned inherited that)."""
    if not _handlers_at_start:
        _handlers_at_start.update(before.handlers)
        return
    drift = [
        f"the handler of {signal.Signals(s).name}: {_handlers_at_start[s]!r} -> {h!r}"
        for s, h in before.handlers.items()
        if h != _handlers_at_start[s]
    ]
    if drift:
        for s, handler in _handlers_at_start.items():
            if handler is not None:
                signal.signal(s, handler)
        pytest.fail(
            f"the process was changed between tests, after {_previous_test[0]} (its fixtures' "
            "teardown, or a module or session fixture's setup for this one):\n  "
            + "\n  ".join(drift)
        )


@pytest.fixture(autouse=True)
def _leaves_the_process_as_it_found_it(request: pytest.FixtureRequest) -> Iterator[None]:
    before = ProcessState.now()
    try:
        _check_handlers_between_tests(before)
    finally:
        _previous_test[0] = request.node.nodeid
    yield
    changes = _settled(before).changes_since(before)
    if changes:
        before.restore()
        pytest.fail("the test left the process changed:\n  " + "\n  ".join(changes))


UNIT_NICE = 10
"""The niceness a test without the ``integration`` mark runs at (its thread, and every process
it starts). Tests run side by side (pytest-xdist, more workers than cores), and a unit test
has no deadline: at nice 0 beside a realtime mesh's robots (at the launcher's ROBOT_NICE, 10)
it took about nine tenths of a core from them (CFS's weights for nice 0 and 10 are 1024 and
110), and the robots missed their deadlines for the machine's sake. At 10 they are equals,
and the mesh's plant, supervisor and router come first: the rule ``DEADLINE_FREE`` states
for the integration tests' lockstep meshes (tests/integration/conftest.py)."""


def _may_renice() -> bool:
    """Whether this process may lower its niceness again after raising it (root, or
    ``RLIMIT_NICE`` allowing 0): otherwise unit tests keep the niceness they were given."""
    soft, _ = resource.getrlimit(resource.RLIMIT_NICE)
    return os.geteuid() == 0 or soft == resource.RLIM_INFINITY or 20 - soft <= 0


@pytest.fixture(autouse=True)
def _a_test_without_a_deadline_yields(request: pytest.FixtureRequest) -> Iterator[None]:
    if request.node.get_closest_marker("integration") is not None or not _may_renice():
        yield
        return
    before = os.getpriority(os.PRIO_PROCESS, 0)
    os.setpriority(os.PRIO_PROCESS, 0, max(before, UNIT_NICE))
    try:
        yield
    finally:
        os.setpriority(os.PRIO_PROCESS, 0, before)


def pytest_configure(config: pytest.Config) -> None:
    """Ready every law's compiled kernels once, before the tests (and, under pytest-xdist,
    before its workers start): on a clean clone numba's cache is empty, and every worker and
    every ``sim`` a test spawns would otherwise compile the same kernels at once (about 14 s
    of CPU each). They share the one cache this fills (numba's, beside the sources). The
    package's bytecode likewise."""
    if hasattr(config, "workerinput"):
        return  # an xdist worker: the controller has done it
    import compileall

    import gcf_mesh
    from gcf_mesh.laws import LAWS

    # The package's bytecode, once: every node, CLI and sim a test starts imports the
    # package, and where PYTHONDONTWRITEBYTECODE is set (as on CI's machine) none of them
    # would cache it, each compiling the same modules again (about 0.1 s of CPU a process).
    compileall.compile_dir(Path(gcf_mesh.__file__).parent, quiet=1)

    for law in LAWS.values():
        if law.prepare is not None:
            law.prepare()


ROS_DOMAINS = range(1, 102)
"""ROS_DOMAIN_IDs a test may take: 0 is every ROS 2 user's default, 102-232 collide with
ephemeral ports on Linux (the ROS 2 docs' rule)."""


@pytest.fixture
def ros_env() -> Iterator[dict[str, str]]:
    """The environment for a ROS 2 process of this test: ``os.environ`` with discovery kept
    on this host (``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST``: nothing leaves loopback) and a
    ``ROS_DOMAIN_ID`` no other test on the machine holds while this one runs (an exclusive
    lock on one file per domain, so parallel workers and parallel suites never hear each
    other). Pass it as ``env=`` to the processes the test starts; ``os.environ`` is left alone."""
    import fcntl

    locks = Path(os.environ.get("TMPDIR", "/tmp"))
    for domain in ROS_DOMAINS:
        handle = open(locks / f"gcf-mesh-ros-domain-{domain}.lock", "a")  # noqa: SIM115
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            continue
        try:
            yield {
                **os.environ,
                "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
                "ROS_DOMAIN_ID": str(domain),
            }
        finally:
            handle.close()  # the lock goes with it
        return
    pytest.fail(f"every ROS_DOMAIN_ID of {ROS_DOMAINS} is taken by another test")


CPU_LOG = "GCF_MESH_TEST_CPU"
"""Set to a file's path, each test appends to it a line ``CPU_S WALL_S NODEID START WORKER``:
the CPU it cost (the test process's own, and that of every process it started and waited
for, setup and teardown included), its wall time, its id, when it began (Unix time) and the
xdist worker that ran it (``-`` without xdist). The suite is CPU-bound on this machine, so
this, not ``--durations``, says where its time goes (docs/testing.md)."""


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
    path = os.environ.get(CPU_LOG)
    if not path:
        yield
        return

    def cpu() -> float:
        me, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF, resource.RUSAGE_CHILDREN))
        return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime

    cpu0, wall0, start = cpu(), time.monotonic(), time.time()
    yield
    worker = os.environ.get("PYTEST_XDIST_WORKER", "-")
    line = f"{cpu() - cpu0:.2f} {time.monotonic() - wall0:.2f} {item.nodeid} {start:.1f} {worker}\n"
    with open(path, "a") as f:  # one short write per line: workers' lines never interleave
        f.write(line)
