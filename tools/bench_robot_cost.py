"""What a robot process costs per control tick, beside a bare zenoh-python client that does
the same publish/subscribe, measured side by side in one run.

Usage: ``.venv/bin/python tools/bench_robot_cost.py [--robots 10] [--seconds 20]
[--warmup 5] [--mesh-env KEY=VALUE ...] [--bare-env KEY=VALUE ...] [--json FILE]``

Two meshes run at the same time on 127.0.0.1, so that both see the same machine load:

* **mesh**: ``gcf-mesh up`` of :func:`gcf_mesh.generate.generated_yaml` with ``--robots``
  robots, realtime at 20 Hz control, ``--headless --json --force`` (its own router, plant,
  supervisor and one process per robot).
* **bare**: its own router (``python -m gcf_mesh.nodes.router``), one bare zenoh-python
  client per robot and one plant emulator, all clients of that router
  (:func:`gcf_mesh.transport.zenoh_transport.client_config`). Bare client ``i`` does what
  robot ``i`` does on the wire, and nothing else: every tick (20 Hz; every bare process
  ticks at the same instants, multiples of 50 ms of the wall clock, as a mesh's nodes tick
  together on the run's clock; late ticks are skipped as a robot skips them) it puts a
  state payload and a command payload of the sizes a robot's encoded ``RobotState`` and
  ``VelocityCommand`` have (measured from :func:`gcf_mesh.messages.encode`, printed as
  ``payload_bytes``), with a robot's QoS
  (states: DROP, DATA; commands: BLOCK, INTERACTIVE_HIGH, express); it subscribes
  (callback, counting only) to the state keys of robot ``i``'s neighbours in the scenario's
  topology and to its own pose key; it holds a liveliness token. The plant emulator puts
  one pose payload (the size of an encoded ``PlantPose``) per robot per tick and subscribes
  to every command and state (as the real plant and supervisor do), so nothing is put
  without a subscriber.

After both are up (the mesh's run has started, every bare process is connected) and a
warm-up of ``--warmup`` s, the CPU time (user + system, ``/proc/PID/stat``) of every robot
process and every bare client is read at the start and the end of a ``--seconds`` window,
and per thread (``/proc/PID/task/*/stat``): the Python main thread, the other Python
threads (zenoh-python runs each callback subscriber on a Python thread of its own) and
zenoh's own runtime threads. Ticks in the window: a bare client counts its own; a robot's
are ``window x 20 Hz x ticks / (ticks + skipped)`` from ``summary.json``'s
``nodes[robot-N]`` (a realtime robot ticks on the run's clock; skipped ticks are not
computed). Printed as JSON: CPU per tick [ms] of robots and bare clients (all of them
together, and the median process), per thread kind, the share of a core per process, the
RSS per process [MB], and ``ratio`` = robot CPU per tick / bare CPU per tick (target:
<= 1.5).

Every process runs in a temporary directory, so ``PYTHONPATH`` picks the ``gcf_mesh`` they
run (printed as ``gcf_mesh``): ``PYTHONPATH=/tmp/base .venv/bin/python
tools/bench_robot_cost.py`` measures the checkout at ``/tmp/base``.

``--bare-poll``: the bare clients take what arrived from ring channels
(``zenoh.handlers.RingChannel``, drained with ``try_recv`` in their loop) instead of
callback subscribers, so they have no Python callback thread: what those threads cost.

``--mesh-env`` / ``--bare-env`` set environment variables of the mesh's processes / the
bare processes (e.g. ``ZENOH_RUNTIME=...`` to compare runtime settings). The parent opens
no zenoh session; every process it starts is in a process group of its own and killed in
``finally``; every worker also stops at a deadline of its own. Only 127.0.0.1 is used.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import queue
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

PY = sys.executable
HZ = os.sysconf("SC_CLK_TCK")
WORKER = "_worker"
RATE = 20.0  # Hz: the generated scenario's control rate (dt = 0.05 s)
STARTUP = 60.0  # s: the most both meshes may take to come up


# --------------------------------------------------------------------------------------------
# Workers: bare zenoh-python processes (started by the parent)
# --------------------------------------------------------------------------------------------


def _emit(line: str) -> None:
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


def worker_main(argv: Sequence[str]) -> int:
    """A bare client (``--role client``) or the plant emulator (``--role plant``). Protocol
    on stdout: ``CONNECTED``, then ``RESULT <json>`` (ticks and samples in the window); on
    stdin: ``GO <t_start> <t_end>`` (wall-clock seconds)."""
    p = argparse.ArgumentParser(prog="bench_robot_cost.py _worker")
    p.add_argument("--role", choices=("client", "plant"), required=True)
    p.add_argument("--run", required=True)
    p.add_argument("--connect", required=True)
    p.add_argument("--id", type=int, default=0)
    p.add_argument("--ids", default="", help="plant: the robot ids, comma-separated")
    p.add_argument("--neighbours", default="", help="client: neighbour ids, comma-separated")
    p.add_argument("--state-bytes", type=int, default=230)
    p.add_argument("--cmd-bytes", type=int, default=130)
    p.add_argument("--pose-bytes", type=int, default=120)
    p.add_argument("--deadline", type=float, required=True, help="wall time to give up at")
    p.add_argument("--poll", action="store_true", help="ring channels drained each tick")
    args = p.parse_args(argv)

    watchdog = threading.Timer(max(0.0, args.deadline - time.time()), os._exit, (5,))
    watchdog.daemon = True
    watchdog.start()
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda signum, frame: stop.set())
    with contextlib.suppress(OSError, AttributeError):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG

    import zenoh

    from gcf_mesh.transport.zenoh_transport import client_config

    zenoh.init_log_from_env_or("error")
    base = f"bench/{args.run}"
    rings: list[Any] = []
    received = 0
    lock = threading.Lock()

    def on_sample(sample: zenoh.Sample) -> None:
        nonlocal received
        with lock:
            received += 1

    window: list[float] = []

    def read_stdin() -> None:
        for line in sys.stdin:
            parts = line.split()
            if len(parts) == 3 and parts[0] == "GO":
                window[:] = [float(parts[1]), float(parts[2])]
        stop.set()  # EOF: the parent is gone

    session = zenoh.open(client_config([args.connect]))
    with session:
        held: list[Any] = []
        pubs: list[tuple[Any, bytes]] = []

        def cmd_publisher(key: str) -> Any:
            return session.declare_publisher(
                key,
                congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.INTERACTIVE_HIGH,
                express=True,
                reliability=zenoh.Reliability.RELIABLE,
            )

        if args.role == "client":
            rid = args.id
            keys = [f"{base}/plant/{rid}/pose"]
            keys += [f"{base}/robot/{j}/state" for j in args.neighbours.split(",") if j]
            if args.poll:
                rings = [
                    session.declare_subscriber(k, zenoh.handlers.RingChannel(64)) for k in keys
                ]
                held += rings
            else:
                held += [session.declare_subscriber(k, on_sample) for k in keys]
            state_pub = session.declare_publisher(
                f"{base}/robot/{rid}/state",
                congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.DATA,
                reliability=zenoh.Reliability.RELIABLE,
            )
            cmd_pub = cmd_publisher(f"{base}/robot/{rid}/cmd")
            held.append(session.liveliness().declare_token(f"{base}/alive/robot/{rid}"))
            pubs = [
                (state_pub, os.urandom(args.state_bytes)),
                (cmd_pub, os.urandom(args.cmd_bytes)),
            ]
        else:
            held.append(session.declare_subscriber(f"{base}/robot/*/cmd", on_sample))
            held.append(session.declare_subscriber(f"{base}/robot/*/state", on_sample))
            for i in (int(x) for x in args.ids.split(",") if x):
                pub = cmd_publisher(f"{base}/plant/{i}/pose")
                pubs.append((pub, os.urandom(args.pose_bytes)))
        while not stop.is_set() and not list(session.info.routers_zid()):
            stop.wait(0.05)
        _emit("CONNECTED")
        threading.Thread(target=read_stdin, daemon=True).start()
        period = 1.0 / RATE
        ticks = skipped = 0
        start: tuple[int, int] | None = None
        # Tick on one clock, all at the same instants (multiples of the period), as a mesh's
        # nodes do on the run's clock: their messages arrive together, as a robot's do.
        next_tick = (time.time() // period + 1) * period
        while not stop.is_set():
            now = time.time()
            if window and start is None and now >= window[0]:
                with lock:
                    start = (ticks, received)
            if start is not None and now >= window[1]:
                with lock:
                    got = received - start[1]
                _emit("RESULT " + json.dumps({"ticks": ticks - start[0], "received": got}))
                start = None
                window.clear()
            for ring in rings:  # --poll: what arrived, from the main loop (no callback thread)
                while ring.try_recv() is not None:
                    received += 1
            if now >= next_tick:
                for pub, payload in pubs:
                    pub.put(payload)
                ticks += 1
                next_tick += period
                if now > next_tick:  # late: skip to the current tick, as a robot does
                    late = int((now - next_tick) // period) + 1
                    skipped += late
                    next_tick += late * period
            stop.wait(max(0.0, next_tick - time.time()))
        held.clear()
    return 0


# --------------------------------------------------------------------------------------------
# Parent (no zenoh here)
# --------------------------------------------------------------------------------------------


def payload_sizes(robot_id: int) -> dict[str, int]:
    """Encoded sizes [bytes] of what robot ``robot_id`` puts per tick and gets from the
    plant, with values typical of a running mesh (floats are 9 bytes whatever their
    value; ticks, sequence numbers and ids as they are some minutes into a run)."""
    from gcf_mesh.messages import PlantPose, RobotState, VelocityCommand, encode

    wall, tick, stamp = time.time(), 12_345, 617.25
    state = RobotState(
        robot_id=robot_id,
        seq=tick + 2,
        tick=tick,
        stamp=stamp,
        wall=wall,
        pose=(12.345678, -3.21, 0.7),
        inputs=(0.9, -0.11),
        reference=(12.5, -3.0),
        formation=(0.69, 1.0, 0.05),
        slot=(-1.5, 2.5),
        stale_neighbours=0,
    )
    cmd = VelocityCommand(robot_id, tick + 2, tick, stamp, wall, 0.9, -0.11)
    pose = PlantPose(robot_id, tick + 1, tick, stamp, wall, (12.34, -3.2, 0.71))
    return {
        "state": len(encode(state)),
        "cmd": len(encode(cmd)),
        "pose": len(encode(pose)),
    }


def _stat_cpu(path: Path) -> tuple[str, float] | None:
    """(comm, CPU seconds) from a ``/proc/.../stat`` file, None if gone."""
    try:
        text = path.read_text()
    except OSError:
        return None
    head, _, tail = text.rpartition(")")
    fields = tail.split()
    try:
        return head.partition("(")[2], (int(fields[11]) + int(fields[12])) / HZ
    except (IndexError, ValueError):
        return None


def threads_cpu(pid: int) -> dict[str, float] | None:
    """CPU seconds of process ``pid`` by thread kind: ``main`` (the Python main thread),
    ``python`` (its other Python threads: zenoh-python callbacks), ``zenoh`` (zenoh's
    runtime threads), ``other`` (the rest: threads that ended, rounding) and ``total`` (the
    process); None if it is gone."""
    whole = _stat_cpu(Path(f"/proc/{pid}/stat"))
    if whole is None:
        return None
    out = {"main": 0.0, "python": 0.0, "zenoh": 0.0, "total": whole[1]}
    with contextlib.suppress(OSError):
        for task in Path(f"/proc/{pid}/task").iterdir():
            got = _stat_cpu(task / "stat")
            if got is None:
                continue
            comm, cpu = got
            kind = (
                "main"
                if task.name == str(pid)
                else "python"
                if comm.startswith("python")
                else "zenoh"
            )
            out[kind] += cpu
    # Threads that ended (and rounding: each thread's time is counted in clock ticks).
    out["other"] = out["total"] - out["main"] - out["python"] - out["zenoh"]
    return out


class Proc:
    """A child process in its own group, its stdout lines queued."""

    def __init__(self, name: str, cmd: list[str], env: dict[str, str], log: Path) -> None:
        self.name = name
        self.lines: queue.Queue[str] = queue.Queue()
        self._err = log.open("w")
        self.proc = subprocess.Popen(
            cmd,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=self._err,
            text=True,
            bufsize=1,
            start_new_session=True,
            env=env,
            cwd=log.parent,
        )
        threading.Thread(target=self._pump, args=(self.proc.stdout,), daemon=True).start()

    def _pump(self, stream: IO[str] | None) -> None:
        if stream is None:
            return
        for line in stream:
            self.lines.put(line.rstrip("\n"))
        self.lines.put("EOF")

    def wait_line(self, prefix: str, until: float) -> str:
        while time.time() < until:
            try:
                line = self.lines.get(timeout=0.2)
            except queue.Empty:
                continue
            if line.startswith(prefix):
                return line
            if line == "EOF":
                raise RuntimeError(f"{self.name} ended before {prefix!r}")
        raise RuntimeError(f"{self.name}: no {prefix!r} in time")

    def send(self, line: str) -> None:
        with contextlib.suppress(OSError, ValueError):
            if self.proc.stdin is not None:
                self.proc.stdin.write(line + "\n")
                self.proc.stdin.flush()

    def kill(self) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                with contextlib.suppress(ProcessLookupError, PermissionError):
                    os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=5.0)
        for stream in (self.proc.stdin, self.proc.stdout):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()
        self._err.close()


def _env(pairs: Sequence[str]) -> dict[str, str]:
    env = dict(os.environ)
    for pair in pairs:
        key, sep, value = pair.partition("=")
        if not sep:
            raise SystemExit(f"expected KEY=VALUE, got {pair!r}")
        env[key] = value
    return env


def _per_tick(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Figures of one side (robots or bare clients) from per-process rows."""
    ticks = sum(r["ticks"] for r in rows)
    out: dict[str, Any] = {"processes": len(rows), "ticks": round(ticks, 1)}
    if not rows or ticks <= 0:
        return out
    for kind in ("total", "main", "python", "zenoh", "other"):
        out[f"cpu_per_tick_ms_{kind}"] = round(1e3 * sum(r["cpu"][kind] for r in rows) / ticks, 4)
    per_proc = sorted(1e3 * r["cpu"]["total"] / r["ticks"] for r in rows if r["ticks"] > 0)
    out["cpu_per_tick_ms_median_process"] = round(statistics.median(per_proc), 4)
    out["core_share_per_process"] = round(
        statistics.mean(r["cpu"]["total"] / r["span"] for r in rows), 5
    )
    rss = [r["rss_mb"] for r in rows if r["rss_mb"] is not None]
    out["rss_mb_median"] = round(statistics.median(rss), 1) if rss else None
    out["threads_median"] = statistics.median(r["threads"] for r in rows)
    return out


def run(args: argparse.Namespace) -> dict[str, Any]:
    # Here, not at the top: a bare worker (this file too) must import only what a bare
    # zenoh-python client does (soak imports gcf_mesh.generate, and so numpy).
    from soak import rss_mb  # tools/ is on sys.path

    import gcf_mesh
    from gcf_mesh.generate import generated_yaml
    from gcf_mesh.laws import parse_scenario

    n = args.robots
    tag = f"rc{os.getpid()}_{int(time.time() * 1000) % 10**8}"
    tmp = Path(tempfile.mkdtemp(prefix="bench_robot_cost_"))
    text = generated_yaml(n, duration=STARTUP + args.warmup + args.seconds + 30.0)
    (tmp / "scenario.yaml").write_text(text)
    scenario = parse_scenario(text)
    sizes = payload_sizes(max(scenario.ids))
    deadline = time.time() + STARTUP + args.warmup + args.seconds + 60.0
    procs: list[Proc] = []
    up: subprocess.Popen[str] | None = None
    runs = tmp / "runs"
    runs.mkdir()
    notes: list[str] = []
    try:
        # The mesh.
        up_out = (tmp / "up.out").open("w")
        up_err = (tmp / "up.err").open("w")
        up = subprocess.Popen(
            [
                *(PY, "-m", "gcf_mesh", "up", str(tmp / "scenario.yaml"), "--headless"),
                *("--json", "--runs-dir", str(runs), "--run", tag, "--force"),
            ],
            stdout=up_out,
            stderr=up_err,
            text=True,
            start_new_session=True,
            env=_env(args.mesh_env),
            cwd=tmp,  # not the checkout: PYTHONPATH decides which gcf_mesh runs
        )
        # The bare side.
        bare_env = _env(args.bare_env)
        router = Proc(
            "router",
            [PY, "-m", "gcf_mesh.nodes.router", "--listen", "tcp/127.0.0.1:0"],
            bare_env,
            tmp / "router.err",
        )
        procs.append(router)
        line = router.wait_line("LISTEN ", time.time() + STARTUP)
        endpoint = next(e for e in line.split()[1:] if e.startswith("tcp/127.0.0.1:"))
        common = [
            "--run",
            tag,
            "--connect",
            endpoint,
            "--deadline",
            f"{deadline:.3f}",
            "--state-bytes",
            str(sizes["state"]),
            "--cmd-bytes",
            str(sizes["cmd"]),
            "--pose-bytes",
            str(sizes["pose"]),
        ]
        me = str(Path(__file__).resolve())
        ids = ",".join(str(i) for i in scenario.ids)
        plant = Proc(
            "plant",
            [PY, me, WORKER, "--role", "plant", "--ids", ids, *common],
            bare_env,
            tmp / "plant.err",
        )
        procs.append(plant)
        clients: dict[int, Proc] = {}
        for rid in scenario.ids:
            nb = ",".join(str(j) for j in scenario.neighbours(rid))
            cmd = [PY, me, WORKER, "--role", "client", "--id", str(rid), "--neighbours", nb]
            cmd += ["--poll"] if args.bare_poll else []
            clients[rid] = Proc(f"bare-{rid}", cmd + common, bare_env, tmp / f"bare{rid}.err")
            procs.append(clients[rid])
        until = time.time() + STARTUP
        for p in [plant, *clients.values()]:
            p.wait_line("CONNECTED", until)
        # The launcher writes mesh.json once every process is up (the warm-up covers
        # the start of the run).
        mesh_file = runs / tag / "mesh.json"
        mesh: dict[str, Any] = {}
        while not mesh and time.time() < until:
            if up.poll() is not None:
                raise RuntimeError(f"up ended: {(tmp / 'up.err').read_text()[-1500:]}")
            with contextlib.suppress(OSError, ValueError):
                mesh = json.loads(mesh_file.read_text())
            time.sleep(0.2)
        if not mesh:
            raise RuntimeError("the mesh did not start in time")
        robot_pids = {
            int(name.split("-", 1)[1]): int(pid)
            for name, pid in mesh["pids"].items()
            if name.startswith("robot-")
        }
        # The window.
        t_start = time.time() + args.warmup
        t_end = t_start + args.seconds
        for p in [plant, *clients.values()]:
            p.send(f"GO {t_start:.6f} {t_end:.6f}")
        watched = {("robot", r): pid for r, pid in robot_pids.items()}
        watched.update({("bare", r): p.proc.pid for r, p in clients.items()})
        time.sleep(max(0.0, t_start - time.time()))
        first = {k: (time.time(), threads_cpu(pid)) for k, pid in watched.items()}
        time.sleep(max(0.0, t_end - time.time()))
        last = {k: (time.time(), threads_cpu(pid)) for k, pid in watched.items()}
        rss = {k: rss_mb(pid) for k, pid in watched.items()}
        nthreads = {}
        for k, pid in watched.items():
            with contextlib.suppress(OSError):
                nthreads[k] = len(list(Path(f"/proc/{pid}/task").iterdir()))
        bare_ticks: dict[int, int] = {}
        for rid, p in clients.items():
            try:
                bare_ticks[rid] = json.loads(p.wait_line("RESULT ", time.time() + 10.0)[7:])[
                    "ticks"
                ]
            except RuntimeError as exc:
                notes.append(str(exc))
        # Stop the mesh: its summary has each robot's ticks.
        os.killpg(up.pid, signal.SIGINT)
        up.wait(timeout=60.0)
        up_out.close()
        up_err.close()
        summary = json.loads((tmp / "up.out").read_text())
    finally:
        for p in procs:
            p.kill()
        if up is not None and up.poll() is None:
            with contextlib.suppress(ProcessLookupError, PermissionError):
                os.killpg(up.pid, signal.SIGKILL)
            up.wait(timeout=10.0)

    rows: dict[str, list[dict[str, Any]]] = {"robot": [], "bare": []}
    for key in watched:
        (t0, c0), (t1, c1) = first[key], last[key]
        if c0 is None or c1 is None:
            notes.append(f"{key[0]} {key[1]} gone during the window")
            continue
        side, rid = key
        if side == "robot":
            node = summary["nodes"].get(f"robot-{rid}", {})
            due = node.get("ticks", 0) + node.get("skipped", 0)
            ticks = (t1 - t0) * RATE * (node.get("ticks", 0) / due if due else 0.0)
        else:
            ticks = bare_ticks.get(rid, 0)
        rows[side].append(
            {
                "ticks": ticks,
                "span": t1 - t0,
                "cpu": {k: c1[k] - c0[k] for k in c0},
                "rss_mb": rss.get(key),
                "threads": nthreads.get(key, 0),
            }
        )
    robot, bare = _per_tick(rows["robot"]), _per_tick(rows["bare"])
    ratio = None
    if "cpu_per_tick_ms_total" in robot and "cpu_per_tick_ms_total" in bare:
        ratio = round(robot["cpu_per_tick_ms_total"] / bare["cpu_per_tick_ms_total"], 3)
    robots_nodes = [v for k, v in summary["nodes"].items() if k.startswith("robot-")]
    due = sum(r["ticks"] + r["skipped"] for r in robots_nodes)
    return {
        "robots": n,
        "gcf_mesh": str(Path(gcf_mesh.__file__).parent),
        "seconds": args.seconds,
        "warmup": args.warmup,
        "rate_hz": RATE,
        "payload_bytes": sizes,
        "robot": robot,
        "bare": bare,
        "ratio": ratio,
        "mesh_deadlines_met": round(1.0 - sum(r["missed"] for r in robots_nodes) / max(due, 1), 4),
        "mesh_stopped_by": summary.get("stopped_by"),
        "mesh_env": list(args.mesh_env),
        "bare_env": list(args.bare_env),
        "bare_poll": args.bare_poll,
        "notes": "; ".join(notes),
    }


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == [WORKER]:
        return worker_main(argv[1:])
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("--robots", type=int, default=10, help="robots in the mesh (and bare clients)")
    p.add_argument("--seconds", type=float, default=20.0, help="measurement window [s]")
    p.add_argument("--warmup", type=float, default=5.0, help="after both are up [s]")
    p.add_argument("--mesh-env", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument("--bare-env", action="append", default=[], metavar="KEY=VALUE")
    p.add_argument(
        "--bare-poll",
        action="store_true",
        help="bare clients drain ring channels each tick instead of callback subscribers",
    )
    p.add_argument("--json", type=Path, default=None, help="also write the result here")
    args = p.parse_args(argv)
    if args.robots < 2:
        raise SystemExit("--robots: at least 2")
    result = run(args)
    text = json.dumps(result, indent=2)
    print(text, flush=True)
    if args.json is not None:
        args.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
