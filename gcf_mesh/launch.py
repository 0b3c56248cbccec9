"""``gcf-mesh up``: spawn a run's processes, watch them, tear them down.

Processes: one Zenoh router on loopback, the supervisor, the plant, one process per robot;
all but the router are clients of it. The launcher itself opens no Zenoh session (so it can
never hang at exit, and forking is safe). Children stay in the launcher's process group
and also get SIGTERM if the launcher dies (``PR_SET_PDEATHSIG``, see
:func:`gcf_mesh.nodes.runtime.die_with_parent`), so no path leaves an orphan. On SIGINT or
SIGTERM the launcher stops the supervisor (which tells the nodes to stop and writes its
summary), then robots and plant, then the router, and kills whatever is left after
:data:`SHUTDOWN_GRACE` seconds. The children ignore the SIGINT a terminal's Ctrl-C sends
the whole group (the launcher's ordered stop is theirs), and start with their stop signals
held until they can act on them (:data:`~gcf_mesh.nodes.runtime.STOP_SIGNALS`): a run
interrupted while it starts still ends with its summary and recording, saying
``stopped_by: interrupt``, and no child dies in its imports.

Every process of the run reads the scenario the launcher validated, written to
``RUN_DIR/scenario.yaml``, not the user's file again (it could have changed, or be a pipe).
The launcher keeps only the latest line of each kind the supervisor prints, so its memory
does not grow with the run's length.
"""

from __future__ import annotations

import contextlib
import json
import os
import secrets
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

from gcf_mesh.analysis.pace import pace_line
from gcf_mesh.analysis.report import converged_line, robot_table
from gcf_mesh.errors import EXIT_INTERRUPTED, EXIT_RUNTIME
from gcf_mesh.nodes.router import ERROR_PREFIX as ROUTER_ERROR
from gcf_mesh.nodes.runtime import PARENT_ENV, STOP_SIGNALS
from gcf_mesh.recording.live import Address
from gcf_mesh.scenario import RunSpec

__all__ = [
    "Mesh",
    "cpu_estimate",
    "load_warning",
    "machine_capacity",
    "run_up",
]

SHUTDOWN_GRACE = 4.0  # s between SIGTERM and SIGKILL; the whole teardown stays under 5 s
ROUTER_TIMEOUT = 15.0  # s to wait for the router to listen
BRIDGE_GRACE = 2.0  # s the ROS 2 bridge (up --ros2) has to end by itself after the supervisor

# What a run costs, per robot and control tick (README, "Distributed runtime": measured with
# tools/bench_runtime.py scale at 20 Hz on 2 cores, 25 and 50 robots): CPU seconds in the
# robot's own process (every thread), and its share of the plant, the supervisor (recording
# on) and the router, which also cost MESH_IDLE_CORES whatever the team.
ROBOT_TICK_CPU = 1.15e-3  # s (0.022-0.023 cores a robot at 20 Hz)
MESH_TICK_CPU = 0.26e-3  # s (plant + supervisor + router: 0.36 cores at 25, 0.49 at 50)
MESH_IDLE_CORES = 0.23
LOCKSTEP_RATE = 20.0  # Hz a lockstep run is counted at (it runs as fast as the CPU allows)
TIGHT_SHARE = 0.75  # of the cores: beyond, wake-ups come late and deadlines are missed
# On one machine the plant (the world) and the supervisor (the instrument) come before the
# robots: when the CPU runs short, robots miss deadlines (counted, reported as overload)
# rather than the physics falling behind its clock or the measurement behind the physics.
# Measured at 100 robots on 2 cores (README): with robots at nice 5 the supervisor measured
# 2.7 s of a 20 s run, at nice 10 13.9 s (robots then met 68 % of their deadlines, not 93 %).
ROBOT_NICE = 10
# In lockstep nothing has a deadline and the robots are the loop: they run at the default
# priority and the supervisor yields to them, trailing the plant by at most MEASURE_LEAD
# ticks (gcf_mesh/nodes/runtime/clock.py). Measured with 2 robots (README, "Distributed
# runtime"): the plant -> robot -> plant loop p50 1.1-1.3 -> 0.7-0.9 ms, the run faster too.
SUPERVISOR_LOCKSTEP_NICE = 19
ROBOT_RSS_MB = 60.0  # per robot process, with a margin
MESH_RSS_MB = 400.0  # router, plant, supervisor and launcher together (about 300 at 100 robots)
MEMORY_SHARE = 0.8  # of the memory available now that a run may take


@dataclass
class Child:
    """One spawned process."""

    name: str
    proc: subprocess.Popen[bytes]
    log: IO[bytes] | None = None


def _piped(child: Child) -> IO[bytes]:
    """The stdout pipe of a child started with ``pipe=True``."""
    if child.proc.stdout is None:
        raise RuntimeError(f"{child.name} was started without a stdout pipe")
    return child.proc.stdout


def _usable_cores() -> int:
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def _available_bytes() -> float | None:
    """Memory available to new processes now (Linux's MemAvailable), or None if unknown."""
    with contextlib.suppress(OSError, ValueError), open("/proc/meminfo") as f:
        for line in f:
            if line.startswith("MemAvailable:"):
                return float(line.split()[1]) * 1024.0
    with contextlib.suppress(OSError, ValueError, AttributeError):
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    return None


def _wall_rate(scenario: RunSpec) -> float:
    """Control ticks a second of wall time per robot (``time_scale / dt`` in realtime)."""
    if scenario.clock.mode == "realtime":
        return scenario.clock.time_scale / scenario.dt
    return LOCKSTEP_RATE


def cpu_estimate(scenario: RunSpec, robots: int | None = None) -> float:
    """Cores a run of ``scenario`` needs (``robots`` processes; default the scenario's):
    ``robots x rate x (ROBOT_TICK_CPU + MESH_TICK_CPU) + MESH_IDLE_CORES``."""
    n = len(scenario.robots) if robots is None else robots
    return n * _wall_rate(scenario) * (ROBOT_TICK_CPU + MESH_TICK_CPU) + MESH_IDLE_CORES


def machine_capacity(
    scenario: RunSpec,
    cores: int | None = None,
    available: float | None = None,
    meshes: int = 1,
) -> tuple[int, str]:
    """How many robot processes one run of ``scenario`` may have on this machine while
    ``meshes`` such runs share it (a study's parallel runs), and why (one phrase).

    CPU: as many as :func:`cpu_estimate` fits in the usable cores, each mesh with its own
    :data:`MESH_IDLE_CORES`. Memory: :data:`ROBOT_RSS_MB` per robot out of
    :data:`MEMORY_SHARE` of the ``available`` bytes, less :data:`MESH_RSS_MB` per mesh for
    its other processes. ``cores`` and ``available`` default to this machine's.
    """
    cores = _usable_cores() if cores is None else cores
    available = _available_bytes() if available is None else available
    rate = _wall_rate(scenario)
    per_robot = cpu_estimate(scenario, 1) - MESH_IDLE_CORES
    by_cpu = max(1, int((cores - meshes * MESH_IDLE_CORES) / (meshes * per_robot)))
    why = f"{cores} cores, {100 * per_robot:.2g} % of a core a robot at {rate:g} Hz"
    limit = by_cpu
    if available is not None:
        mb = available / 2**20
        room = MEMORY_SHARE * mb - meshes * MESH_RSS_MB
        by_memory = max(0, int(room / (meshes * ROBOT_RSS_MB)))
        why += f"; {mb / 1024:.1f} GB available, {ROBOT_RSS_MB:g} MB each"
        limit = min(limit, by_memory)
    if meshes > 1:
        why += f"; {meshes} runs at once"
    return limit, f"{why}: at most {limit}"


def load_warning(scenario: RunSpec, cores: int | None = None) -> str | None:
    """What ``gcf-mesh up`` says before a realtime run that will not keep real time on
    this machine, or may not (over :data:`TIGHT_SHARE` of its cores); None if it fits."""
    if scenario.clock.mode != "realtime":
        return None  # lockstep waits for every robot: slower, never wrong
    cores = _usable_cores() if cores is None else cores
    need = cpu_estimate(scenario)
    if need <= TIGHT_SHARE * cores:
        return None
    verdict = "will not keep" if need > cores else "may not keep"
    return (
        f"{scenario.source}: {len(scenario.robots)} robots at {_wall_rate(scenario):g} Hz need "
        f"about {need:.1f} of this machine's {cores} cores: the run {verdict} real time "
        "(its summary will say whether it did)"
    )


@dataclass
class Mesh:
    """The processes of one run, started by :meth:`start` and ended by :meth:`shutdown`."""

    scenario: RunSpec
    run: str
    run_dir: Path
    recording: Path = Path("run.mcap")
    listen: str = "tcp/127.0.0.1:0"
    join_listen: Sequence[str] = ()
    users_file: Path | None = None
    sites_file: Path | None = None
    tls_dir: Path | None = None
    python: str = sys.executable
    children: list[Child] = field(default_factory=list)
    endpoint: str = ""
    join_endpoints: list[str] = field(default_factory=list)
    node_config: Path | None = None
    denials_file: Path | None = None
    max_robots: int | None = None
    foxglove: Address | None = None  # where the supervisor serves the live view
    ros2: bool = False  # start the ROS 2 bridge (gcf_mesh.ros2.bridge) as one more process
    ros2_namespace: str | None = None  # its namespace (default: the run's)
    summary: dict[str, Any] | None = None
    started = False  # the supervisor said the run started (its "started" event)
    # The latest line of each type the supervisor printed (status, event, ...): all the
    # launcher shows. Keeping every line grew the launcher by 1.6 MB/min at 30 robots.
    _latest: dict[str, dict[str, Any]] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    @property
    def scenario_path(self) -> Path:
        """The validated scenario every process of the run reads."""
        return self.run_dir / "scenario.yaml"

    def _spawn(
        self,
        name: str,
        module: str,
        args: Sequence[str],
        *,
        pipe: bool = False,
        env: dict[str, str] | None = None,
    ) -> Child:
        # stderr always to the log; stdout too, unless the launcher reads it.
        log = open(self.run_dir / "logs" / f"{name}.log", "wb")  # noqa: SIM115
        env = {**os.environ, PARENT_ENV: str(os.getpid()), **(env or {})}
        # The child starts with the stop signals blocked (STOP_SIGNALS: held, not lost,
        # until its StopFlag takes them), so a Ctrl-C while it imports cannot kill it
        # half-started. This thread only: a signal meanwhile reaches the launcher anyway.
        held = signal.pthread_sigmask(signal.SIG_BLOCK, STOP_SIGNALS)
        try:
            proc = subprocess.Popen(
                [self.python, "-m", module, *args],
                stdout=subprocess.PIPE if pipe else log,
                stderr=log,
                stdin=subprocess.DEVNULL,
                env=env,
            )
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, held)
        child = Child(name, proc, log)
        self.children.append(child)
        return child

    def _node_args(self) -> list[str]:
        # OPTION=VALUE: a value such as a runs folder named "-x" cannot read as an option.
        args = [
            f"--scenario={self.scenario_path}",
            f"--run={self.run}",
            f"--connect={self.endpoint}",
        ]
        if self.node_config is not None:
            args.append(f"--zenoh-config={self.node_config}")
        return args

    def _secure(self) -> tuple[list[str], dict[str, str]]:
        """Credentials and access control (``--users``, ``--tls``): the router's extra
        arguments and environment. The mesh's own processes get a user of their own with a
        fresh password; every secret file is mode 0600 in ``RUN_DIR/auth``."""
        from gcf_mesh.security import (
            SITE_USER,
            pki_folder,
            read_users,
            router_overrides,
            usrpwd_client,
            write_secret,
        )

        auth = self.run_dir / "auth"
        tls = pki_folder(self.tls_dir) if self.tls_dir is not None else None
        dictionary = None
        robots: dict[str, str] = {}
        trusted: dict[str, str] = {}
        if self.users_file is not None:
            robots = read_users(self.users_file)
            sites = read_users(self.sites_file, SITE_USER) if self.sites_file else {}
            mesh_user, password = "gcf-mesh", secrets.token_urlsafe(24)
            trusted = {**sites, mesh_user: password}
            lines = "".join(f"{u}:{p}\n" for u, p in {**robots, **trusted}.items())
            dictionary = write_secret(auth / "users.txt", lines)
            self.node_config = write_secret(
                auth / "mesh-client.json", json.dumps(usrpwd_client(mesh_user, password))
            )
        router = router_overrides(
            self.run,
            dictionary=dictionary,
            robot_users=sorted(robots),
            trusted_users=sorted(trusted),
            tls=tls,
        )
        if not router:
            return [], {}
        args = ["--zenoh-config", str(write_secret(auth / "router.json", json.dumps(router)))]
        if self.users_file is None:
            return args, {}
        self.denials_file = self.run_dir / "denials.json"
        return [*args, "--count-denials", str(self.denials_file)], {}

    def start(self, stopping: threading.Event | None = None) -> None:
        """Start the router, then supervisor, plant and robots; once ``stopping`` is set
        (Ctrl-C during start-up), no plant or robot more: the supervisor alone writes the
        summary and recording of a run that never started, and nodes still importing would
        only compete with it for the CPU."""
        (self.run_dir / "logs").mkdir(parents=True, exist_ok=True)
        self.scenario_path.write_text(self.scenario.text, encoding="utf-8")
        listen = [f"--listen={ep}" for ep in (self.listen, *self.join_listen)]
        extra, env = self._secure()
        router = self._spawn(
            "router", "gcf_mesh.nodes.router", [*listen, *extra], pipe=True, env=env
        )
        self.endpoint, self.join_endpoints = _split_endpoints(
            self._read_endpoints(router), self.join_listen
        )
        lockstep = self.scenario.clock.mode == "lockstep"
        sup = self._spawn(
            "supervisor",
            "gcf_mesh.nodes.supervisor",
            [
                *self._node_args(),
                f"--nice={SUPERVISOR_LOCKSTEP_NICE if lockstep else 0}",
                f"--summary={self.summary_path}",
                f"--record={self.recording}",
                *([] if self.max_robots is None else [f"--max-robots={self.max_robots}"]),
                *([] if self.foxglove is None else [f"--foxglove={self.foxglove}"]),
            ],
            pipe=True,
        )
        threading.Thread(target=self._read_supervisor, args=(sup,), daemon=True).start()
        nodes = [("plant", "gcf_mesh.nodes.plant", self._node_args())] + [
            (
                f"robot-{rid}",
                "gcf_mesh.nodes.robot",
                [*self._node_args(), f"--id={rid}", f"--nice={0 if lockstep else ROBOT_NICE}"],
            )
            for rid in self.scenario.ids
        ]
        if self.ros2:  # a viewer of the run, with the mesh's own credentials
            bridge = [f"--run={self.run}", f"--connect={self.endpoint}"]
            if self.node_config is not None:
                bridge.append(f"--zenoh-config={self.node_config}")
            if self.ros2_namespace is not None:
                bridge.append(f"--namespace={self.ros2_namespace}")
            nodes.append(("ros2", "gcf_mesh.ros2.bridge", bridge))
        for name, module, args in nodes:
            if stopping is not None and stopping.is_set():
                break
            self._spawn(name, module, args)
        # Where to reach the running mesh, for users' own Zenoh clients and for tests.
        info = {
            "run": self.run,
            "endpoint": self.endpoint,
            "join_endpoints": self.join_endpoints,
            "launcher_pid": os.getpid(),
            "pids": {c.name: c.proc.pid for c in self.children},
        }
        (self.run_dir / "mesh.json").write_text(json.dumps(info, indent=2))

    def _read_endpoints(self, router: Child) -> list[str]:
        stdout = _piped(router)
        result: list[list[str]] = []
        listening = threading.Event()

        def read() -> None:
            # Then keep draining into its log: a router whose stdout pipe filled up (Zenoh
            # logs there when RUST_LOG asks it to) would stall the whole mesh.
            for raw in stdout:
                line = raw.decode(errors="replace").strip()
                if line.startswith("LISTEN ") and not result:
                    result.append(line.split()[1:])
                    listening.set()
                elif router.log is not None and not router.log.closed:
                    with contextlib.suppress(ValueError, OSError):
                        router.log.write(raw)

            listening.set()  # its stdout closed: the router ended without listening

        threading.Thread(target=read, daemon=True).start()
        listening.wait(ROUTER_TIMEOUT)
        if not result:
            raise RuntimeError(self._router_failure(router))
        return result[0]

    def _router_failure(self, router: Child) -> str:
        """Why the router did not listen, in one line: the reason it logged (an endpoint's
        address in use, an address this machine does not have), quoted, and where its log
        is; or that it did not answer within :data:`ROUTER_TIMEOUT`."""
        log = self.run_dir / "logs" / f"{router.name}.log"
        with contextlib.suppress(subprocess.TimeoutExpired):
            router.proc.wait(1.0)  # its stdout closed: it is exiting, its log complete
        if router.proc.poll() is None:
            return (
                f"the zenoh router did not start listening within {ROUTER_TIMEOUT:g} s "
                f"(its log: {log})"
            )
        reason = router_error(log)
        if reason is None:
            return f"the zenoh router exited with code {router.proc.returncode} (its log: {log})"
        why = " (address already in use)" if "address already in use" in reason.lower() else ""
        return f"the zenoh router could not listen{why}: {reason!r} (its log: {log})"

    @property
    def summary_path(self) -> Path:
        return self.run_dir / "summary.json"

    def _read_supervisor(self, sup: Child) -> None:
        self.read_lines(_piped(sup))

    def read_lines(self, stream: Iterable[bytes]) -> None:
        """Take the supervisor's JSON lines from ``stream`` until it ends, keeping the
        latest of each type (and the summary)."""
        for raw in stream:
            try:
                line = json.loads(raw)
            except ValueError:
                continue
            if not isinstance(line, dict):
                continue
            kind = line.get("type")
            with self._lock:
                self._latest[str(kind)] = line
                if kind == "summary":
                    self.summary = line
                elif kind == "event" and line.get("event") == "started":
                    self.started = True

    def supervisor(self) -> Child:
        return next(c for c in self.children if c.name == "supervisor")

    def latest(self, kind: str) -> dict[str, Any] | None:
        """The supervisor's latest line of type ``kind`` (e.g. ``status``), or None."""
        with self._lock:
            return self._latest.get(kind)

    def stand_in_summary(self) -> None:
        """The summary and recording of a run interrupted before it started, when the
        supervisor was killed before it wrote them (still importing on a loaded machine
        when :data:`SHUTDOWN_GRACE` ran out): the run is not lost for that. Only before the
        start: a recording of a run that started is the supervisor's alone (torn, it is
        ``gcf-mesh recover``'s to mend, not to be replaced by an empty one)."""
        from gcf_mesh.nodes.supervisor import unstarted_run

        if self.summary is None and not self.started:
            self.summary = unstarted_run(self.scenario, self.run, self.recording)

    def complete_summary(self) -> dict[str, Any] | None:
        """The supervisor's summary with what only the launcher knows (endpoints; the
        router's denial counts), also written to ``summary.json``, or None if the
        supervisor printed none."""
        summary = self.summary
        if summary is None:
            return None
        summary["endpoint"] = self.endpoint
        summary["join_endpoints"] = self.join_endpoints
        if self.denials_file is not None:
            with contextlib.suppress(OSError, ValueError):
                summary["denied"] = json.loads(self.denials_file.read_text())
        # The supervisor wrote its own summary.json before the router stopped counting;
        # replace it whole (write, then rename) so it never reads half-written.
        with contextlib.suppress(OSError):
            tmp = self.summary_path.with_name(self.summary_path.name + ".tmp")
            tmp.write_text(json.dumps(summary, indent=2))
            os.replace(tmp, self.summary_path)
        return summary

    def shutdown(self) -> None:
        """End every process: the supervisor first (it tells the nodes to stop and writes its
        summary), then robots and plant, then the router."""
        order = [
            [c for c in self.children if c.name == "supervisor"],
            [c for c in self.children if c.name not in ("supervisor", "router")],
            [c for c in self.children if c.name == "router"],
        ]
        deadline = time.time() + SHUTDOWN_GRACE
        for group in order:
            for c in group:
                if c.name == "ros2" and c.proc.poll() is None:
                    # A viewer of the run: it ends by itself once it sees the supervisor's
                    # stop and its token go (with "the run ended"); SIGTERM only if not.
                    with contextlib.suppress(subprocess.TimeoutExpired):
                        c.proc.wait(max(0.0, min(BRIDGE_GRACE, deadline - time.time())))
            for c in group:
                if c.proc.poll() is None:
                    c.proc.send_signal(signal.SIGTERM)
            for c in group:
                left = min(deadline - time.time(), 2.0)
                if left <= 0:  # past the grace period: what is left gets killed below
                    break
                with contextlib.suppress(subprocess.TimeoutExpired):
                    c.proc.wait(left)
        for c in self.children:
            if c.proc.poll() is None:
                c.proc.kill()
                c.proc.wait()
            if c.log is not None:
                c.log.close()


def router_error(log: Path) -> str | None:
    """The reason the router logged in ``log`` for not starting (its last error line,
    without the prefix), or None if it logged none."""
    try:
        lines = log.read_text(encoding="utf-8", errors="replace").splitlines()
    except OSError:
        return None
    errors = [line[len(ROUTER_ERROR) :] for line in lines if line.startswith(ROUTER_ERROR)]
    return errors[-1].strip() if errors else None


def _split_endpoints(endpoints: Sequence[str], join_listen: Sequence[str]) -> tuple[str, list[str]]:
    """The loopback endpoint the mesh's own processes use, and where robots join: the
    endpoints of ``--listen`` (the loopback one when there are none)."""
    ports = {ep.rsplit(":", 1)[-1] for ep in join_listen}
    own = next(
        (
            e
            for e in endpoints
            if e.startswith("tcp/127.0.0.1:") and e.rsplit(":", 1)[-1] not in ports
        ),
        endpoints[0],
    )
    others = [e for e in endpoints if e != own]
    return own, (others if join_listen else [own])


def _pace(status: dict[str, Any], scenario: RunSpec) -> str | None:
    """The live pace of a realtime run (None before it is known, and in lockstep)."""
    factor, lag = status.get("realtime_factor"), status.get("lag_ticks")
    if scenario.clock.mode != "realtime" or factor is None:
        return None
    met = status.get("deadlines_met")
    return (
        f"real time x{factor:.2f}  deadlines met "
        + ("-" if met is None else f"{100 * met:.1f} %")
        + f"  supervisor lag {'-' if lag is None else lag} ticks"
        + ("  OVERLOADED: not real time" if status.get("overloaded") else "")
    )


def _table(status: dict[str, Any], scenario: RunSpec) -> str:
    rates = status.get("rates", {})
    head = (
        f"{scenario.name}  t = {status['t']:6.2f} s  "
        f"msgs/s pose {rates.get('pose', 0):.0f} state {rates.get('state', 0):.0f} "
        f"cmd {rates.get('cmd', 0):.0f}  dropped {status.get('dropped', 0)}  "
        f"malformed {status.get('malformed', 0)}"
    )
    pace = _pace(status, scenario)
    if pace is not None:
        head += "\n" + pace
    rows = [
        head,
        f"{'robot':>6} {'group':>6} {'e_f [m]':>9} {'converged':>10} {'stale':>6} {'alive':>6}",
    ]
    for rid, r in status["robots"].items():
        e = "-" if r["e_f"] is None else f"{r['e_f']:.3f}"
        name = (r.get("group") or "-") + ("*" if r.get("joined") else "")
        rows.append(
            f"{rid:>6} {name:>6} {e:>9} {'yes' if r['converged'] else 'no':>10} "
            f"{r['stale']:>6} {'yes' if r['alive'] else 'NO':>6}"
        )
    ct = status.get("convergence_time")
    rows.append("formation: " + (f"converged at {ct:.2f} s" if ct is not None else "forming"))
    rows += [f"  {line}" for line in status.get("membership", [])]  # * = joined while running
    return "\n".join(rows)


def print_summary(summary: dict[str, Any], echo: Callable[[str], None]) -> None:
    """The human-readable end-of-run report."""
    echo(
        f"run {summary['run']} ({summary['mode']}, seed {summary['seed']}): "
        f"stopped by {summary['stopped_by']} at t = {summary['t_end']:.2f} s"
    )
    for row in robot_table(summary["robots"]):
        echo(row)
    sent = sum(int(s["sent"]) for s in summary["links"].values())
    dropped = sum(int(s["dropped"]) for s in summary["links"].values())
    missed = sum(n["missed"] for n in summary["nodes"].values())
    ticks = sum(n["ticks"] + n["skipped"] for n in summary["nodes"].values())
    queue_dropped = sum(int(s.get("queue_dropped", 0)) for s in summary["links"].values())
    queued = sum(int(s.get("queued", 0)) for s in summary["links"].values())
    drops = f"{dropped} dropped"
    if queued or queue_dropped:
        drops += f" by the links, {queue_dropped} by full receive queues ({queued} waited)"
    echo(
        f"links: {sent} messages emulated, {drops}; deadlines missed {missed} of "
        f"{ticks}; malformed messages dropped {summary['malformed']}; lost robots "
        f"{summary['lost'] or 'none'}"
    )
    echo(converged_line(summary["convergence_time"]))
    recorder = summary.get("recorder")
    if recorder is not None:
        echo(
            f"recording: {recorder['queued']} records, {recorder['dropped']} dropped"
            + (f"; the recorder failed: {recorder['error']}" if recorder.get("error") else "")
        )
        if (live := recorder.get("live")) is not None:
            echo(
                f"live view: {live['url']}, {live['logged']} messages served, "
                f"{live['clients']} clients"
            )
    line = pace_line(summary)
    if line is not None:
        echo(line)  # last: whether the figures above are those of a real-time run


def join_line(scenario: RunSpec, run: str, endpoints: Sequence[str]) -> str:
    """What ``up`` says of joining once its mesh is up: where robots can join, or, when no
    robot can join the run (:func:`~gcf_mesh.nodes.members.join_problem`: a lockstep clock,
    an explicit topology...), why not, and where its router is (``gcf-mesh view`` connects
    there): never an endpoint to join that every join would be refused at."""
    from gcf_mesh.nodes.members import join_problem

    where = " ".join(endpoints)
    problem = join_problem(scenario)
    if problem is None:
        return f"run {run}: robots can join at {where}"
    return f"run {run}: no robot can join: {problem} (the mesh's router: {where})"


def run_up(
    scenario: RunSpec,
    run: str,
    runs_dir: Path,
    *,
    max_robots: int | None = None,
    headless: bool,
    as_json: bool,
    listen: str = "tcp/127.0.0.1:0",
    join_listen: Sequence[str] = (),
    users_file: Path | None = None,
    sites_file: Path | None = None,
    tls_dir: Path | None = None,
    record: Path | None = None,
    foxglove: Address | None = None,
    ros2: bool = False,
    ros2_namespace: str | None = None,
    echo: Callable[[str], None] = print,
) -> int:
    """Run a scenario as processes; returns the exit code (0 converged, 1 not, 3 runtime
    failure, 130 interrupted). The run is recorded to ``record`` (default
    ``runs_dir/<run>.mcap``); ``max_robots`` caps its membership (the supervisor's default
    when None); ``ros2`` starts the ROS 2 bridge (:mod:`gcf_mesh.ros2.bridge`) with it, under
    ``ros2_namespace`` (default: the run's)."""
    mesh = Mesh(
        scenario,
        run,
        runs_dir / run,
        recording=record or runs_dir / f"{run}.mcap",
        listen=listen,
        join_listen=join_listen,
        users_file=users_file,
        sites_file=sites_file,
        tls_dir=tls_dir,
        max_robots=max_robots,
        foxglove=foxglove,
        ros2=ros2,
        ros2_namespace=ros2_namespace,
    )
    interrupted = threading.Event()

    def on_signal(signum: int, frame: object) -> None:
        interrupted.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    tty = sys.stdout.isatty() and not headless and not as_json
    try:
        try:
            mesh.start(interrupted)
        except (RuntimeError, OSError, ValueError) as exc:
            print(f"gcf-mesh: error: {exc}", file=sys.stderr)
            return EXIT_RUNTIME
        if not as_json and not interrupted.is_set():
            echo(join_line(scenario, run, mesh.join_endpoints))
            if foxglove is not None:
                echo(
                    f"run {run}: live in Foxglove at {foxglove.url} (Open connection > "
                    "Foxglove WebSocket)"
                    + ("" if foxglove.port else "; the summary names the port taken")
                )
        sup = mesh.supervisor()
        last_draw = 0.0
        while sup.proc.poll() is None and not interrupted.is_set():
            time.sleep(0.1)
            status = mesh.latest("status")
            if status is not None and not headless and not as_json:
                if tty:
                    sys.stdout.write("\x1b[H\x1b[2J" + _table(status, scenario) + "\n")
                    sys.stdout.flush()
                elif time.time() - last_draw > 2.0:  # a log, not a screen: one line
                    pace = _pace(status, scenario)
                    line = _table(status, scenario).splitlines()[0]
                    echo(line if pace is None else f"{line}  |  {pace}")
                    last_draw = time.time()
    finally:
        mesh.shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    # The reader thread may still be parsing the supervisor's last line.
    deadline = time.time() + 1.0
    while mesh.summary is None and time.time() < deadline:
        time.sleep(0.02)
    if interrupted.is_set():
        mesh.stand_in_summary()
    summary = mesh.complete_summary()
    if summary is None:
        print(
            "gcf-mesh: error: the supervisor ended without a summary; logs in "
            f"{mesh.run_dir / 'logs'}",
            file=sys.stderr,
        )
        return EXIT_INTERRUPTED if interrupted.is_set() else EXIT_RUNTIME
    if as_json:
        echo(json.dumps(summary, indent=2))
    else:
        print_summary(summary, echo)
    # A stop someone requested on the run's control key ends it early as Ctrl-C does.
    if interrupted.is_set() or summary["stopped_by"] == "stop_request":
        return EXIT_INTERRUPTED
    if summary["stopped_by"] in ("startup_timeout", "plant_lost"):
        return EXIT_RUNTIME
    return 0 if summary["converged"] else 1


def default_run_name(scenario: RunSpec) -> str:
    """``<scenario>-<UTC time>-<pid>``: unique enough for parallel runs on one machine."""
    return f"{scenario.name}-{time.strftime('%Y%m%dT%H%M%S', time.gmtime())}-{os.getpid()}"
