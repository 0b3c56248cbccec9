"""Real processes on loopback: ``gcf-mesh up`` spawned and ended by each test.

Every launcher runs in a session of its own, so its process group holds everything it
started; each test ends by checking that group is empty (and kills it if not).
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import pytest
import yaml

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def scenario_file(tmp: Path, base: str, name: str, **changes: Any) -> Path:
    """A copy of ``configs/<base>`` with top-level sections updated from ``changes``."""
    data = yaml.safe_load((CONFIGS / base).read_text())
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(data.get(key), dict):
            data[key].update(value)
        else:
            data[key] = value
    path = tmp / f"{name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def group_alive(pgid: int) -> bool:
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    return True


@dataclass
class Up:
    """A running ``gcf-mesh up``."""

    proc: subprocess.Popen[str]
    runs_dir: Path
    run: str
    slot: IO[str] | None = None  # the realtime slot it holds (realtime_slot), until it ends

    def release(self) -> None:
        """Give back its realtime slot (idempotent): its processes have ended."""
        if self.slot is not None:
            self.slot.close()  # the lock goes with it
            self.slot = None

    @property
    def run_dir(self) -> Path:
        return self.runs_dir / self.run

    def mesh(self, timeout: float = 30.0) -> dict[str, Any]:
        """The launcher's ``mesh.json`` (endpoint, pids), once every process is spawned."""
        path = self.run_dir / "mesh.json"
        deadline = time.time() + timeout
        while time.time() < deadline:
            if path.exists():
                with contextlib.suppress(ValueError):
                    return dict(json.loads(path.read_text()))
            time.sleep(0.05)
        raise AssertionError("mesh.json never appeared")

    def finish(self, timeout: float = 120.0) -> tuple[int, dict[str, Any] | None, str]:
        try:
            out, err = self.proc.communicate(timeout=timeout)
        finally:
            if self.proc.poll() is not None:
                self.release()
        summary = None
        with contextlib.suppress(ValueError):
            summary = json.loads(out)
        log_run(summary)
        return self.proc.returncode, summary, err


def log_run(summary: dict[str, Any] | None) -> None:
    """With ``GCF_MESH_TEST_RUNS=FILE``, one JSON line a run a test finishes: its test, clock,
    end, convergence and events (``t``, the run's seconds), and how many deadlines its robots
    met, so how much of a run's ``duration`` a test needs can be read off, not guessed
    (docs/testing.md)."""
    path = os.environ.get("GCF_MESH_TEST_RUNS")
    if not path or summary is None:
        return
    keep = ("mode", "stopped_by", "t_end", "converged", "convergence_time", "deadlines_met")
    line = {
        "test": os.environ.get("PYTEST_CURRENT_TEST", "").rsplit(" ", 1)[0],
        **{k: summary.get(k) for k in keep},
        "events": [(e.get("event"), e.get("t")) for e in summary.get("events", [])],
    }
    with open(path, "a") as f:
        f.write(json.dumps(line) + "\n")


DEADLINE_FREE = ("nice", "-n", "10")
"""The prefix of a command a test runs that has no deadline to meet (a lockstep mesh, a
study of lockstep runs): tests run side by side (pytest-xdist), and where the CPU runs short
such a run only takes longer, while a realtime mesh beside it would miss its deadlines and
fail for the machine's sake, not its own. So the deadline-free work yields (it runs 10
nicer: a realtime mesh's robots, at the launcher's ROBOT_NICE, are then its equals, and its
plant, supervisor and router come first)."""


def is_lockstep(scenario: Path) -> bool:
    """Whether a scenario file runs in lockstep (``clock.mode``; realtime by default)."""
    clock = (yaml.safe_load(scenario.read_text()) or {}).get("clock") or {}
    return bool(clock.get("mode") == "lockstep")


REALTIME_SLOTS = 2
"""Realtime meshes that tests may run at once on this machine (all its suites together). A
realtime mesh of nine robots at twice real time takes 0.4-0.7 of a core; three side by side
(pytest-xdist's three workers, at the end of a run, when only integration tests are left)
took the whole machine, the robots missed their deadlines and formations converged late or
not at all (docs/testing.md). A test that would start a third waits for a slot."""


def realtime_slot(timeout: float = 600.0) -> IO[str]:
    """Wait for one of the machine's :data:`REALTIME_SLOTS` and hold it: an exclusive lock on
    one file of ``$TMPDIR``, given back when the returned file is closed (or its process
    ends: a killed test holds nothing)."""
    import fcntl

    locks = Path(os.environ.get("TMPDIR", "/tmp"))
    deadline = time.monotonic() + timeout
    while True:
        for n in range(REALTIME_SLOTS):
            handle = open(locks / f"gcf-mesh-realtime-slot-{n}.lock", "a")  # noqa: SIM115
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                handle.close()
                continue
            return handle
        if time.monotonic() > deadline:
            raise AssertionError(f"no realtime slot free in {timeout:g} s")
        time.sleep(0.2)


def launch_up(runs: Path, scenario: Path, run_name: str, *args: str, slot_held: bool = False) -> Up:
    """``gcf-mesh up FILE --headless --json --runs-dir RUNS --run NAME ARGS`` in a session
    of its own (its process group holds everything it starts); a lockstep run yields the CPU
    to realtime ones (:data:`DEADLINE_FREE`), and a realtime run waits for a slot
    (:data:`REALTIME_SLOTS`), which it holds until it ends, unless its test holds one
    already (``slot_held``: two tests that each waited for a second would wait for good)."""
    lockstep = is_lockstep(scenario)
    slot = None if lockstep or slot_held else realtime_slot()
    proc = subprocess.Popen(
        [
            *(DEADLINE_FREE if lockstep else ()),
            sys.executable,
            "-m",
            "gcf_mesh",
            "up",
            str(scenario),
            "--headless",
            "--json",
            "--runs-dir",
            str(runs),
            "--run",
            run_name,
            *args,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    return Up(proc, runs, run_name, slot)


@pytest.fixture
def up(tmp_path: Path) -> Iterator[Any]:
    """Start ``gcf-mesh up FILE --headless --json ...``; the launcher's whole process group
    is gone (checked, killed if not) when the test ends."""
    started: list[Up] = []

    def start(scenario: Path, *args: str, run: str = "t") -> Up:
        held = any(u.slot is not None for u in started)
        name = f"{run}-{os.getpid()}-{len(started)}"
        u = launch_up(tmp_path / "runs", scenario, name, *args, slot_held=held)
        started.append(u)
        return u

    yield start
    leftovers = []
    for u in started:
        if u.proc.poll() is None:
            u.proc.kill()
            u.proc.communicate()
        deadline = time.time() + 5.0
        while group_alive(u.proc.pid) and time.time() < deadline:
            time.sleep(0.05)
        if group_alive(u.proc.pid):
            leftovers.append(u.proc.pid)
            os.killpg(u.proc.pid, signal.SIGKILL)
        u.release()
    assert not leftovers, f"processes left behind in groups {leftovers}"


def port_is_closed(endpoint: str) -> bool:
    import socket

    host, port = endpoint.split("/", 1)[1].rsplit(":", 1)
    with socket.socket() as s:
        s.settimeout(1.0)
        return s.connect_ex((host, int(port))) != 0


@pytest.fixture
def robots() -> Iterator[Any]:
    """Start ``gcf-mesh robot --connect ...`` processes (or another ``command``, such as a
    site's ``router``), each in a session of its own; every one is ended, and its group
    checked empty, when the test ends."""
    started: list[subprocess.Popen[str]] = []

    def start(
        *args: str,
        prefix: Sequence[str] = (),
        env: dict[str, str] | None = None,
        command: str = "robot",
    ) -> Any:
        proc = subprocess.Popen(
            [*prefix, sys.executable, "-m", "gcf_mesh", command, *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
            env={**os.environ, **(env or {})},
        )
        started.append(proc)
        return proc

    yield start
    leftovers = []
    for proc in started:
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()
        deadline = time.time() + 5.0
        while group_alive(proc.pid) and time.time() < deadline:
            time.sleep(0.05)
        if group_alive(proc.pid):
            leftovers.append(proc.pid)
            os.killpg(proc.pid, signal.SIGKILL)
        for pipe in (proc.stdout, proc.stderr):
            if pipe is not None:
                with contextlib.suppress(OSError, ValueError):
                    pipe.close()
    assert not leftovers, f"robot processes left behind in groups {leftovers}"


def wait_for(predicate: Any, timeout: float, what: str) -> Any:
    """Poll ``predicate()`` until it returns something truthy; fail naming ``what``."""
    deadline = time.time() + timeout
    while time.time() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")


def await_join(proc: Any, what: str, timeout: float = 40.0) -> tuple[str, list[str]]:
    """The line a ``gcf-mesh robot`` prints once admitted (or its error), and the list of
    its stderr lines, which keeps growing (a thread reads them)."""
    lines: list[str] = []

    def read() -> None:
        for line in proc.stderr:
            lines.append(line.rstrip("\n"))

    threading.Thread(target=read, daemon=True).start()
    line = wait_for(
        lambda: next((ln for ln in lines if "joined run" in ln or "error" in ln), None),
        timeout,
        what,
    )
    return str(line), lines


def run_started(u: Up, timeout: float = 60.0) -> float:
    """The wall time of a running GCF mesh's time zero, from its first roster (published
    from the start on): tests that act "t seconds into the run" sleep from there, so that a
    slow start on a loaded machine does not move their action before the start."""
    from gcf_mesh import keys
    from gcf_mesh.messages import Roster, decode
    from gcf_mesh.transport.zenoh_transport import ZenohTransport

    mesh = u.mesh()
    got: list[float] = []

    def on_roster(key: str, payload: bytes) -> None:
        with contextlib.suppress(ValueError):
            got.append(decode(payload, Roster).start_wall)

    watcher = ZenohTransport.connect([mesh["endpoint"]])
    try:
        watcher.subscribe(keys.roster(mesh["run"]), on_roster)
        return float(wait_for(lambda: got[:1], timeout, "the run to start")[0])
    finally:
        watcher.close()


def sleep_until(wall: float) -> None:
    """Sleep until the wall clock reads ``wall`` (at once if it has passed)."""
    time.sleep(max(0.0, wall - time.time()))


def assert_ran_to_its_end(
    rc: int, summary: dict[str, Any] | None, err: str, lost: list[int] | None = None
) -> dict[str, Any]:
    """That a realtime run whose test is not about convergence ran to its end: stopped by
    its ``duration``, the robots ``lost`` (default none) and no other, exit 0 (converged)
    or 1 (did not: ``up``'s exit code). On a busy machine realtime robots miss deadlines and
    a formation may not converge within the run; that the law converges is asserted by the
    lockstep tests, where no deadline is missed. Returns the summary."""
    assert summary is not None, err
    story = json.dumps({"events": summary["events"], "robots": summary["robots"]}, default=str)
    assert rc in (0, 1), err + story
    assert summary["stopped_by"] == "duration", story
    assert summary["lost"] == (lost or []), story
    assert (rc == 0) == bool(summary["converged"]), story
    return summary


def assert_replays_live(summary: dict[str, Any], report: dict[str, Any]) -> None:
    """``analyze``'s replay of the recording gives the supervisor's live figures exactly:
    the summary lists the ticks the supervisor skipped or measured without their leader
    command (messages that came too late for it, on a loaded machine, but are in the
    recording), and the replay measures them as it did."""
    assert summary["replay"]["exact"], "more late ticks than a summary lists"
    assert report["convergence_time"] == summary["convergence_time"]
    assert report["robots"] == summary["robots"]
    if "failovers" in summary:
        assert report["failovers"] == summary["failovers"]
