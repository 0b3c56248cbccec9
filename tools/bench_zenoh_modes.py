"""Router with clients, or a full mesh of peers? A measurement for gcf-mesh runs.

Usage: ``.venv/bin/python tools/bench_zenoh_modes.py [--counts 10 100] [--modes router peer]
[--window 10] [--warmup 2]``

Each of N processes publishes a 100-byte payload at 20 Hz on its own key
``bench/<run>/n/<i>`` and subscribes (callback, counting only) to the keys of processes
``i+1 .. i+4 mod N``, as a robot hears its neighbours (for N <= 4 that includes its own
key, delivered locally). Two ways to connect them:

* ``router``: one ``python -m gcf_mesh.nodes.router --listen tcp/127.0.0.1:0``; every
  process is a client of it (:func:`gcf_mesh.transport.zenoh_transport.client_config`).
* ``peer``: every process is a peer listening on its own ``tcp/127.0.0.1`` port and
  connecting to all peers started before it (a full mesh); multicast scouting and gossip off,
  scouting delay 0.

Once every process is connected (a client has its router; a peer sees N - 1 peers), the
parent announces a measurement window that starts after a warm-up. Each process counts what
it received and its own CPU time inside that window, prints one JSON line and exits through
its ``with`` block. Per mode and N the table gives the delivered fraction (received /
expected, expected = 4 * 20 * window per process), the CPU cores used by all processes
(router included), the median peak RSS per process and the wall time from the first spawn to
everything connected.

The parent opens no zenoh session (it does not even import zenoh), spawns every child with
``subprocess`` in a new session, and kills every child process group in ``finally``. Every
case ends by itself within ``window + 60`` s. Only 127.0.0.1 is used.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import queue
import resource
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from dataclasses import astuple, dataclass, field
from pathlib import Path
from typing import IO, Any

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
TICK = os.sysconf("SC_CLK_TCK")
WORKER = "_worker"
SLACK = 60.0  # every case ends within window + SLACK seconds
COLLECT = 12.0  # seconds after the window for the result lines to arrive


# --------------------------------------------------------------------------------------------
# Worker: one benchmark process (imports zenoh; started by the parent with subprocess)
# --------------------------------------------------------------------------------------------


def _emit(line: str) -> None:
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


def _vm_hwm_mb(pid: int | str = "self") -> float:
    """Peak resident set size [MB] (``VmHWM``), 0 if unreadable."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return 0.0


def smaps_mb(pid: int | str = "self") -> tuple[float, float] | None:
    """(PSS, USS) [MB] of a process from ``smaps_rollup``: its resident memory with shared
    pages divided among their users, and the memory only it uses (private pages). RSS counts
    every shared library page in full in every process. None if unreadable."""
    try:
        fields = {}
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines()[1:]:
            key, _, rest = line.partition(":")
            fields[key] = int(rest.split()[0])
        return fields["Pss"] / 1024.0, (fields["Private_Clean"] + fields["Private_Dirty"]) / 1024.0
    except (OSError, KeyError, ValueError, IndexError):
        return None


def _cpu_self() -> float:
    """CPU seconds (user + system, all threads) of this process so far."""
    ru = resource.getrusage(resource.RUSAGE_SELF)
    return ru.ru_utime + ru.ru_stime


def _peer_config(listen: str, connect: Sequence[str]) -> Any:
    import zenoh

    doc = {
        "mode": "peer",
        "listen": {"endpoints": [listen]},
        "connect": {"endpoints": list(connect)},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}, "delay": 0},
    }
    return zenoh.Config.from_json5(json.dumps(doc))


def _die_with_parent() -> None:
    """SIGTERM when the parent dies (Linux ``PR_SET_PDEATHSIG``), so no worker outlives it."""
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)


ROLES = ("ring", "robot", "plant", "monitor")


@dataclass(frozen=True)
class Traffic:
    """Message sizes [bytes] of the robot-like traffic (``--traffic robots``): about what a
    gcf-mesh robot's state and command and the plant's pose encode to."""

    state: int = 230
    cmd: int = 130
    pose: int = 120
    group_size: int = 5


def plan(
    role: str, run: str, index: int, count: int, fanout: int, payload: int, traffic: Traffic
) -> tuple[list[str], list[tuple[str, int, str]], int]:
    """What one worker does each tick: (keys it subscribes to, publishers as (key, bytes,
    ``data`` or ``command``), messages it expects per tick). Pure: the parent uses it too.

    * ``ring``: publishes ``payload`` on ``n/<i>``, hears ``i+1 .. i+fanout mod N``.
    * ``robot``: publishes its state (``data``: drop when congested) and command
      (``command``: block, express, interactive-high, as gcf-mesh's commands), hears the
      states of the others of its group (groups of ``group_size`` consecutive indices, as
      :func:`gcf_mesh.generate.generated_yaml` forms them) and its own pose.
    * ``plant``: publishes one pose per robot (``count`` = robots), hears every command.
    * ``monitor``: hears everything of the run (a supervisor that only counts).
    """
    base = f"bench/{run}"
    if role == "ring":
        subs = [f"{base}/n/{(index + k) % count}" for k in range(1, fanout + 1)]
        return subs, [(f"{base}/n/{index}", payload, "data")], fanout
    if role == "robot":
        first = index // traffic.group_size * traffic.group_size
        group = range(first, min(first + traffic.group_size, count))
        subs = [f"{base}/robot/{j}/state" for j in group if j != index]
        subs.append(f"{base}/plant/{index}/pose")
        pubs = [
            (f"{base}/robot/{index}/state", traffic.state, "data"),
            (f"{base}/robot/{index}/cmd", traffic.cmd, "command"),
        ]
        return subs, pubs, len(subs)
    if role == "plant":
        pubs = [(f"{base}/plant/{j}/pose", traffic.pose, "data") for j in range(count)]
        return [f"{base}/robot/*/cmd"], pubs, count
    if role == "monitor":
        return [f"{base}/**"], [], 3 * count
    raise ValueError(f"unknown role {role!r}")


def _declare_publisher(session: Any, key: str, kind: str) -> Any:
    """A publisher with gcf-mesh's QoS (:class:`gcf_mesh.transport.ZenohTransport`)."""
    import zenoh

    if kind == "command":
        return session.declare_publisher(
            key,
            congestion_control=zenoh.CongestionControl.BLOCK,
            priority=zenoh.Priority.INTERACTIVE_HIGH,
            express=True,
            reliability=zenoh.Reliability.RELIABLE,
        )
    return session.declare_publisher(
        key,
        congestion_control=zenoh.CongestionControl.DROP,
        priority=zenoh.Priority.DATA,
        reliability=zenoh.Reliability.RELIABLE,
    )


def worker_main(argv: Sequence[str]) -> int:
    """One process of the benchmark; see the module docstring. Protocol on stdout:
    ``OPEN``, ``CONNECTED``, ``RESULT <json>`` or ``OPENFAIL <reason>``; on stdin:
    ``GO <t_start> <t_end>`` (wall-clock seconds)."""
    p = argparse.ArgumentParser(prog="bench_zenoh_modes.py _worker")
    p.add_argument("--mode", choices=("client", "peer"), required=True)
    p.add_argument("--index", type=int, required=True)
    p.add_argument("--count", type=int, required=True)
    p.add_argument("--run", required=True)
    p.add_argument("--listen", default=None)
    p.add_argument("--connect", action="append", default=[])
    p.add_argument("--rate", type=float, default=20.0)
    p.add_argument("--fanout", type=int, default=4)
    p.add_argument("--payload", type=int, default=100)
    p.add_argument("--role", choices=ROLES, default="ring")
    p.add_argument(
        "--sizes", type=int, nargs=4, default=None, metavar=("STATE", "CMD", "POSE", "GROUP")
    )
    p.add_argument("--deadline", type=float, required=True, help="wall time to give up at")
    args = p.parse_args(argv)

    # A hard stop, whatever happens: the parent's finally kills us too, this is a second belt.
    watchdog = threading.Timer(max(0.0, args.deadline - time.time()), os._exit, (5,))
    watchdog.daemon = True
    watchdog.start()
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda signum, frame: stop.set())
    _die_with_parent()

    import zenoh

    from gcf_mesh.transport.zenoh_transport import client_config

    zenoh.init_log_from_env_or("error")
    if args.mode == "client":
        conf = client_config(args.connect)
    else:
        conf = _peer_config(args.listen, args.connect)
    try:
        session = zenoh.open(conf)
    except zenoh.ZError as exc:
        _emit(f"OPENFAIL {exc}".replace("\n", " "))
        return 4

    n = args.count
    received = 0
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        nonlocal received
        with lock:
            received += 1

    window: list[float] = []  # [t_start, t_end] once the parent says GO

    def read_stdin() -> None:
        for line in sys.stdin:
            parts = line.split()
            if len(parts) == 3 and parts[0] == "GO":
                window[:] = [float(parts[1]), float(parts[2])]
        stop.set()  # EOF: the parent is gone

    traffic = Traffic(*args.sizes) if args.sizes else Traffic()
    sub_keys, pub_specs, per_tick = plan(
        args.role, args.run, args.index, n, args.fanout, args.payload, traffic
    )
    with session:
        subs = [session.declare_subscriber(key, on_sample) for key in sub_keys]
        pubs = [
            (_declare_publisher(session, key, kind), bytes(size)) for key, size, kind in pub_specs
        ]
        _emit("OPEN")
        threading.Thread(target=read_stdin, daemon=True).start()
        period = 1.0 / args.rate
        connected = False
        sent = skipped = 0
        start: tuple[int, int, float] | None = None  # (received, sent, cpu) at t_start
        peers_at_start = 0  # read at t_start: at t_end the others are already closing
        next_pub = time.time()
        next_poll = next_pub
        while not stop.is_set():
            now = time.time()
            if not connected and now >= next_poll:
                if args.mode == "client":
                    connected = len(list(session.info.routers_zid())) >= 1
                else:
                    connected = len(list(session.info.peers_zid())) >= n - 1
                if connected:
                    _emit("CONNECTED")
                next_poll = now + 0.05
            if window and start is None and now >= window[0]:
                with lock:
                    start = (received, sent, _cpu_self())
                peers_at_start = len(list(session.info.peers_zid()))
            if start is not None and now >= window[1]:
                with lock:
                    got = received - start[0]
                cpu = _cpu_self() - start[2]
                span = window[1] - window[0]
                result = {
                    "index": args.index,
                    "received": got,
                    "expected": round(per_tick * args.rate * span),
                    "role": args.role,
                    "sent": sent - start[1],
                    "skipped_ticks": skipped,
                    "cpu_s": round(cpu, 4),
                    "rss_peak_mb": round(_vm_hwm_mb(), 2),
                    "pss_mb": round((smaps_mb() or (0.0, 0.0))[0], 2),
                    "uss_mb": round((smaps_mb() or (0.0, 0.0))[1], 2),
                    "peers": peers_at_start,
                    "routers": len(list(session.info.routers_zid())),
                }
                _emit("RESULT " + json.dumps(result))
                break
            if now >= next_pub:
                for pub, payload in pubs:
                    pub.put(payload)
                sent += 1
                next_pub += period
                if now > next_pub + period:  # fell behind: skip missed ticks, as a robot would
                    skipped += 1
                    next_pub = now + period
            wake = [next_pub]
            if not connected:
                wake.append(next_poll)
            if window:
                wake.append(window[0] if start is None else window[1])
            stop.wait(max(0.0, min(wake) - time.time()))
        del subs, pubs
    return 0


# --------------------------------------------------------------------------------------------
# Parent: spawn, synchronise, measure, tear down (no zenoh here)
# --------------------------------------------------------------------------------------------


@dataclass
class Child:
    name: str
    proc: subprocess.Popen[str]
    err_path: Path
    state: str = "spawned"  # spawned, open, connected, done, failed
    result: dict[str, Any] | None = None
    note: str = ""


@dataclass
class Case:
    mode: str
    n: int
    window: float
    children: list[Child] = field(default_factory=list)
    router: Child | None = None
    events: queue.Queue[tuple[Child, str]] = field(default_factory=queue.Queue)
    notes: list[str] = field(default_factory=list)


def _proc_cpu(pid: int) -> float | None:
    """CPU seconds (user + system) of process ``pid`` so far, None if it is gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return (int(stat[11]) + int(stat[12])) / TICK
    except (OSError, IndexError, ValueError):
        return None


def _reserve_ports(count: int) -> list[int]:
    """``count`` distinct free ports on 127.0.0.1 (all bound at once, then released). Racy by
    nature: a worker whose bind fails reports OPENFAIL and is restarted on another port."""
    socks: list[socket.socket] = []
    try:
        for _ in range(count):
            s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
            s.bind(("127.0.0.1", 0))
            socks.append(s)
        return [s.getsockname()[1] for s in socks]
    finally:
        for s in socks:
            s.close()


def _pump(child: Child, stream: IO[str], events: queue.Queue[tuple[Child, str]]) -> None:
    for line in stream:
        events.put((child, line.rstrip("\n")))
    events.put((child, "EOF"))


def _spawn(case: Case, name: str, cmd: list[str], tmp: Path) -> Child:
    err_path = tmp / f"{name}.err"
    with err_path.open("w") as err:
        proc = subprocess.Popen(
            cmd,
            cwd=ROOT,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=err,
            text=True,
            bufsize=1,
            start_new_session=True,
        )
    child = Child(name, proc, err_path)
    if proc.stdout is None:
        raise RuntimeError("Popen gave no stdout pipe")
    threading.Thread(target=_pump, args=(child, proc.stdout, case.events), daemon=True).start()
    return child


def _worker_cmd(
    case: Case,
    args: argparse.Namespace,
    run: str,
    i: int,
    mode: str,
    listen: str | None,
    connect: Sequence[str],
    deadline: float,
    role: str = "ring",
) -> list[str]:
    cmd = [
        PY,
        str(Path(__file__).resolve()),
        WORKER,
        "--mode",
        mode,
        "--index",
        str(i),
        "--count",
        str(case.n),
        "--run",
        run,
        "--rate",
        str(args.rate),
        "--fanout",
        str(args.fanout),
        "--payload",
        str(args.payload),
        "--deadline",
        f"{deadline:.3f}",
        "--role",
        role,
        "--sizes",
        *(str(x) for x in astuple(_traffic(args))),
    ]
    if listen is not None:
        cmd += ["--listen", listen]
    for ep in connect:
        cmd += ["--connect", ep]
    return cmd


def _traffic(args: argparse.Namespace) -> Traffic:
    return Traffic(
        getattr(args, "state_bytes", Traffic.state),
        getattr(args, "cmd_bytes", Traffic.cmd),
        getattr(args, "pose_bytes", Traffic.pose),
        getattr(args, "group_size", Traffic.group_size),
    )


def _roles(n: int, args: argparse.Namespace) -> list[tuple[str, str, int]]:
    """The clients of a case as (name, role, index)."""
    if getattr(args, "traffic", "ring") != "robots":
        return [(f"c{i}", "ring", i) for i in range(n)]
    roles = [(f"r{i}", "robot", i) for i in range(n)] + [("plant", "plant", 0)]
    if getattr(args, "monitor", True):
        roles.append(("monitor", "monitor", 0))
    return roles


def _tail(path: Path, chars: int = 600) -> str:
    try:
        return path.read_text()[-chars:].strip()
    except OSError:
        return ""


def _teardown(children: Sequence[Child]) -> int:
    """Kill every child's process group; return how many processes of those groups remain."""
    groups = {c.proc.pid for c in children}
    for c in children:
        if c.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(c.proc.pid, signal.SIGTERM)
    deadline = time.monotonic() + 3.0
    for c in children:
        with contextlib.suppress(subprocess.TimeoutExpired):
            c.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
    for c in children:
        if c.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(c.proc.pid, signal.SIGKILL)
            with contextlib.suppress(subprocess.TimeoutExpired):
                c.proc.wait(timeout=5.0)
    for c in children:
        for stream in (c.proc.stdin, c.proc.stdout):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()
    # Verify: no process left in any of our groups (leaders reaped, nothing else in them).
    left = _group_members(groups)
    for pid in left:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(pid, signal.SIGKILL)
    return len(left)


def _group_members(groups: set[int]) -> list[int]:
    members: list[int] = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if fields[0] != "Z" and int(fields[2]) in groups:
            members.append(int(entry.name))
    return members


def _send(child: Child, line: str) -> None:
    stdin = child.proc.stdin
    if stdin is None:
        return
    with contextlib.suppress(OSError, ValueError):
        stdin.write(line + "\n")
        stdin.flush()


def run_case(mode: str, n: int, args: argparse.Namespace) -> dict[str, Any]:
    """One mode at one N: returns the figures for the table (and the raw results).

    ``args.traffic`` ``robots`` (router mode only): N robot-like clients, a plant-like
    client and (``args.monitor``, default on) a monitor; see :func:`plan`."""
    traffic = getattr(args, "traffic", "ring")
    if traffic == "robots" and mode != "router":
        raise ValueError("robot-like traffic is measured with a router only")
    case = Case(mode, n, args.window)
    run = f"{mode}{n}_{os.getpid()}_{int(time.time() * 1000) % 10**8}"
    tmp = Path(tempfile.mkdtemp(prefix=f"bench_zm_{mode}{n}_"))
    t0 = time.monotonic()
    hard_end = t0 + args.window + SLACK
    deadline_wall = time.time() + args.window + SLACK - 2.0
    # Budget: connect phase gets what is left after warm-up, window, collection and teardown.
    connect_until = hard_end - (args.warmup + args.window + COLLECT + 6.0)
    everyone: list[Child] = []
    connected_at: float | None = None
    left = -1
    router_cpu = 0.0
    router_rss = 0.0
    try:
        if mode == "router":
            router = _spawn(
                case,
                "router",
                [PY, "-m", "gcf_mesh.nodes.router", "--listen", "tcp/127.0.0.1:0"],
                tmp,
            )
            case.router = router
            everyone.append(router)
            endpoint = ""
            while not endpoint and time.monotonic() < connect_until:
                with contextlib.suppress(queue.Empty):
                    _, line = case.events.get(timeout=0.5)
                    if line.startswith("LISTEN "):
                        eps = [e for e in line.split()[1:] if e.startswith("tcp/127.0.0.1:")]
                        endpoint = eps[0] if eps else ""
                    elif line == "EOF":
                        raise RuntimeError(f"router died: {_tail(router.err_path)}")
            if not endpoint:
                raise RuntimeError("router printed no LISTEN line")
            for name, role, i in _roles(n, args):
                cmd = _worker_cmd(
                    case, args, run, i, "client", None, [endpoint], deadline_wall, role
                )
                case.children.append(_spawn(case, name, cmd, tmp))
        else:
            ports = _reserve_ports(n)
            for i in range(n):
                cmd = _worker_cmd(
                    case,
                    args,
                    run,
                    i,
                    "peer",
                    f"tcp/127.0.0.1:{ports[i]}",
                    [f"tcp/127.0.0.1:{p}" for p in ports[:i]],
                    deadline_wall,
                )
                case.children.append(_spawn(case, f"p{i}", cmd, tmp))
        everyone.extend(case.children)

        # Connect phase: wait for every worker's CONNECTED (restart peers whose bind failed).
        index = {id(c): i for i, c in enumerate(case.children)}
        retries = 0
        last_report = time.monotonic()
        while time.monotonic() < connect_until:
            if all(c.state in ("connected", "failed") for c in case.children):
                break
            who: Child | None = None
            line = ""
            with contextlib.suppress(queue.Empty):
                who, line = case.events.get(timeout=0.5)
            if who is not None and id(who) in index:
                if line == "OPEN":
                    who.state = "open"
                elif line == "CONNECTED":
                    who.state = "connected"
                elif line.startswith("OPENFAIL") or line == "EOF":
                    i = index[id(who)]
                    if mode == "peer" and retries < 2 * n and line.startswith("OPENFAIL"):
                        # Another process took the port: a new port, and connect to everyone
                        # (the later peers know only the old port).
                        retries += 1
                        port = _reserve_ports(1)[0]
                        ports[i] = port
                        others = [f"tcp/127.0.0.1:{p}" for j, p in enumerate(ports) if j != i]
                        cmd = _worker_cmd(
                            case,
                            args,
                            run,
                            i,
                            "peer",
                            f"tcp/127.0.0.1:{port}",
                            others,
                            deadline_wall,
                        )
                        new = _spawn(case, f"p{i}r{retries}", cmd, tmp)
                        case.children[i] = new
                        index[id(new)] = i
                        everyone.append(new)
                    elif who.state != "failed":
                        who.state = "failed"
                        who.note = line[:200] or _tail(who.err_path)
            if time.monotonic() - last_report > 5.0:
                last_report = time.monotonic()
                done = sum(c.state == "connected" for c in case.children)
                print(
                    f"  [{mode} N={n}] {done}/{len(case.children)} connected "
                    f"after {last_report - t0:.0f} s",
                    file=sys.stderr,
                    flush=True,
                )
        n_connected = sum(c.state == "connected" for c in case.children)
        if n_connected == len(case.children):
            connected_at = time.monotonic() - t0
        else:
            states: dict[str, int] = {}
            for c in case.children:
                states[c.state] = states.get(c.state, 0) + 1
            case.notes.append(
                f"only {n_connected}/{len(case.children)} connected "
                f"by {connect_until - t0:.0f} s ({states})"
            )
            failed = [c for c in case.children if c.state == "failed"]
            if failed:
                case.notes.append(f"e.g. {failed[0].name}: {failed[0].note[:160]}")

        # Measurement: the same wall-clock window for every process.
        t_start = time.time() + args.warmup
        t_end = t_start + args.window
        for c in case.children:
            _send(c, f"GO {t_start:.6f} {t_end:.6f}")
        cpu_before: float | None = None
        if case.router is not None:
            time.sleep(max(0.0, t_start - time.time()))
            cpu_before = _proc_cpu(case.router.proc.pid)
            time.sleep(max(0.0, t_end - time.time()))
            cpu_after = _proc_cpu(case.router.proc.pid)
            if cpu_before is not None and cpu_after is not None:
                router_cpu = cpu_after - cpu_before
            router_rss = _vm_hwm_mb(case.router.proc.pid)
        collect_until = min(
            hard_end - 6.0, time.monotonic() + max(0.0, t_end - time.time()) + COLLECT
        )
        pending = {id(c) for c in case.children if c.state != "failed"}
        while pending and time.monotonic() < collect_until:
            try:
                who, line = case.events.get(timeout=0.5)
            except queue.Empty:
                continue
            if id(who) not in pending:
                continue
            if line.startswith("RESULT "):
                who.result = json.loads(line[len("RESULT ") :])
                who.state = "done"
                pending.discard(id(who))
            elif line == "EOF":
                pending.discard(id(who))
                who.note = who.note or _tail(who.err_path)
        if pending:
            case.notes.append(f"{len(pending)} processes sent no result")
    finally:
        left = _teardown(everyone)
    if left:
        case.notes.append(f"{left} processes remained after teardown (killed)")

    traffic_sizes = _traffic(args)

    def expected_of(role: str, i: int) -> int:  # missing processes count as 0
        per_tick: int = plan(role, run, i, n, args.fanout, args.payload, traffic_sizes)[2]
        span: float = args.rate * args.window
        return round(per_tick * span)

    roles = _roles(n, args)
    by_role: dict[str, dict[str, Any]] = {}
    for child, (_, role, i) in zip(case.children, roles, strict=False):
        agg = by_role.setdefault(
            role,
            {
                "processes": 0,
                "received": 0,
                "expected": 0,
                "sent": 0,
                "cpu": 0.0,
                "rss": [],
                "pss": [],
                "uss": [],
            },
        )
        agg["processes"] += 1
        agg["expected"] += expected_of(role, i)
        if child.result is not None:
            agg["received"] += child.result["received"]
            agg["sent"] += child.result["sent"]
            agg["cpu"] += child.result["cpu_s"]
            agg["rss"].append(child.result["rss_peak_mb"])
            agg["pss"].append(child.result.get("pss_mb", 0.0))
            agg["uss"].append(child.result.get("uss_mb", 0.0))
    ticks = round(args.rate * args.window)
    roles_out = {
        role: {
            "processes": a["processes"],
            "delivered": a["received"] / a["expected"] if a["expected"] else None,
            "sent": a["sent"] / (ticks * a["processes"]),
            "cpu_cores": a["cpu"] / args.window,
            "cpu_cores_per_process": a["cpu"] / args.window / a["processes"],
            "rss_median_mb": statistics.median(a["rss"]) if a["rss"] else None,
            "rss_max_mb": max(a["rss"]) if a["rss"] else None,
            "pss_median_mb": statistics.median(a["pss"]) if a["pss"] else None,
            "uss_median_mb": statistics.median(a["uss"]) if a["uss"] else None,
        }
        for role, a in by_role.items()
    }
    main = "robot" if traffic == "robots" else "ring"
    results = [c.result for c in case.children if c.result is not None]
    received = sum(r["received"] for r in results)
    expected = sum(a["expected"] for a in by_role.values())
    sent = by_role[main]["sent"]
    cpu = sum(r["cpu_s"] for r in results) + router_cpu
    rss = by_role[main]["rss"]
    return {
        "mode": mode,
        "traffic": traffic,
        "roles": roles_out,
        "n": n,
        "results": len(results),
        "connected_s": connected_at,
        "delivered": received / expected if expected else 0.0,
        "sent": sent / (ticks * n),
        "cpu_cores": cpu / args.window,
        "router_cpu_cores": router_cpu / args.window if mode == "router" else None,
        "rss_median_mb": statistics.median(rss) if rss else None,
        "router_rss_mb": router_rss if mode == "router" else None,
        "load_avg": os.getloadavg()[0],
        "min_peers": min((r["peers"] for r in results), default=None),
        "short_of_full_mesh_at_start": sum(r["peers"] < n - 1 for r in results)
        if mode == "peer"
        else None,
        "wall_s": time.monotonic() - t0,
        "left_processes": left,
        "notes": "; ".join(case.notes),
    }


def _fmt(value: float | None, spec: str) -> str:
    return "n/a" if value is None else format(value, spec)


def table(rows: Sequence[dict[str, Any]], window: float) -> str:
    head = (
        "| mode | N | delivered | sent | CPU cores (all) | of which router | "
        "median RSS MB | router RSS MB | spawn -> all connected s | notes |"
    )
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        lines.append(
            f"| {r['mode']} | {r['n']} | {_fmt(r['delivered'], '.4f')} | "
            f"{_fmt(r['sent'], '.4f')} | {_fmt(r['cpu_cores'], '.2f')} | "
            f"{_fmt(r['router_cpu_cores'], '.2f')} | {_fmt(r['rss_median_mb'], '.1f')} | "
            f"{_fmt(r['router_rss_mb'], '.1f')} | {_fmt(r['connected_s'], '.2f')} | "
            f"{r['notes'] or ''} |"
        )
    lines.append(
        f"\nwindow {window:g} s; delivered = received / (4 x 20 Hz x window) per "
        "process; sent = published / (20 Hz x window); CPU = CPU seconds of all "
        "processes in the window / window."
    )
    return "\n".join(lines)


def floor(
    n: int,
    window: float = 10.0,
    warmup: float = 2.0,
    rate: float = 20.0,
    traffic: Traffic | None = None,
    monitor: bool = True,
) -> dict[str, Any]:
    """The bare-Zenoh floor of a gcf-mesh run of ``n`` robots: :func:`run_case` with the
    robot-like traffic (N robot clients, a plant, a monitor unless ``monitor`` is off) of one
    router. For ``tools/bench_runtime.py scale``."""
    t = traffic or Traffic()
    args = argparse.Namespace(
        window=window,
        warmup=warmup,
        rate=rate,
        fanout=4,
        payload=100,
        traffic="robots",
        monitor=monitor,
        state_bytes=t.state,
        cmd_bytes=t.cmd,
        pose_bytes=t.pose,
        group_size=t.group_size,
    )
    return run_case("router", n, args)


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == [WORKER]:
        return worker_main(argv[1:])
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("--counts", type=int, nargs="+", default=[10, 100])
    p.add_argument("--modes", nargs="+", choices=("router", "peer"), default=["router", "peer"])
    p.add_argument("--window", type=float, default=10.0, help="measurement window [s]")
    p.add_argument("--warmup", type=float, default=2.0, help="after all connected [s]")
    p.add_argument("--rate", type=float, default=20.0, help="publish rate [Hz]")
    p.add_argument("--fanout", type=int, default=4, help="neighbours each process hears")
    p.add_argument("--payload", type=int, default=100, help="payload size [bytes]")
    p.add_argument(
        "--traffic",
        choices=("ring", "robots"),
        default="ring",
        help="ring: the above; robots: gcf-mesh's pattern (robot, plant, monitor clients; "
        "router mode only), the floor of tools/bench_runtime.py scale",
    )
    p.add_argument("--no-monitor", dest="monitor", action="store_false", help="robots: no monitor")
    p.add_argument("--state-bytes", type=int, default=Traffic.state)
    p.add_argument("--cmd-bytes", type=int, default=Traffic.cmd)
    p.add_argument("--pose-bytes", type=int, default=Traffic.pose)
    p.add_argument("--group-size", type=int, default=Traffic.group_size)
    p.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = p.parse_args(argv)
    # Ctrl-C, SIGINT in the background and SIGTERM: run_case's finally kills every child.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    if args.traffic == "robots":
        args.modes = ["router"]
    rows: list[dict[str, Any]] = []
    for n in args.counts:
        if n < 2:
            raise SystemExit(f"--counts: N must be at least 2, got {n}")
        for mode in args.modes:
            print(f"== {mode} N={n}", file=sys.stderr, flush=True)
            row = run_case(mode, n, args)
            rows.append(row)
            print(json.dumps(row), flush=True)
            time.sleep(1.0)  # let the sockets of the previous case close
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=2))
    print()
    print(table(rows, args.window))
    return 0


if __name__ == "__main__":
    sys.exit(main())
