"""Benchmarks of the distributed runtime (``gcf-mesh up``) on this machine.

Usage: ``.venv/bin/python tools/bench_runtime.py {scale,loop,startup,all} [options]``;
``all --counts 25 50 100 --json out.json --markdown out.md`` gives every figure and the
tables of docs/benchmarks.md in one command.

* ``scale``: N robot processes (default 10 25 50 100) at 20 Hz control, realtime, recording
  on: share of control deadlines met, simulated seconds per wall second, the supervisor's
  own figures (realtime factor, lag p99, overloaded, the recorder's drops; from
  ``summary.json``, absent before the supervisor reports them), CPU per process kind, peak
  RSS per process. Then, for the same N in the same run, the bare-Zenoh floor
  (``--no-floor`` skips it): N zenoh-python clients of one router with the robots' traffic
  (a state and a command per tick, the states of the group's other members, one pose each
  from a plant-like client that hears every command; a monitor hears everything, as the
  supervisor does; :func:`bench_zenoh_modes.floor`). Issue 11 targets: 100 robots with >= 99 %
  of deadlines met and >= 0.99 simulated s per wall s, RSS <= 40 MB per robot process.
* ``loop``: plant pose -> robot command -> plant, p50 and p99, in lockstep (each robot
  computes as soon as its pose arrives), 2 robots; and, in the same run, round after round
  (``--rounds``), its floor: the same traffic in bare zenoh-python clients of a router (a
  plant-like client, robot-like clients answering each pose with a state and a command of
  a robot's sizes and QoS, a monitor hearing everything: :func:`bare_loop`), and a 64 B
  ping-pong between two clients (the figure earlier versions compared with). Target: p50
  ratio to the bare loop <= 1.5x.
* ``startup``: ``gcf-mesh up`` invoked -> every robot live, 20 robots. Target: <= 3 s.

Every figure comes from real processes on 127.0.0.1; the machine is shared and noisy, so
compare figures measured side by side in one run (each row carries the 1-minute load
average). Every process the bench starts is in a process group it kills when done, on
Ctrl-C and on SIGTERM too.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench_zenoh_modes import _group_members, floor, smaps_mb  # tools/ is on sys.path

from gcf_mesh.generate import generated_yaml

PY = sys.executable
TICK = os.sysconf("SC_CLK_TCK")
LOOP_ROBOTS = 2  # robots of the ``loop`` part


def _proc_sample(pid: int) -> tuple[float, float] | None:
    """(CPU seconds so far, RSS MB) of a process, None if it is gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        cpu = (int(stat[11]) + int(stat[12])) / TICK
        rss = (
            next(
                int(line.split()[1])
                for line in Path(f"/proc/{pid}/status").read_text().splitlines()
                if line.startswith("VmRSS:")
            )
            / 1024.0
        )
        return cpu, rss
    except (OSError, StopIteration, IndexError):
        return None


def _up(
    scenario: Path,
    runs: Path,
    run: str,
    env: dict[str, str] | None = None,
    extra: tuple[str, ...] = (),
) -> subprocess.Popen[str]:
    # Output to files, not pipes: nobody reads a pipe while the run goes on, and a large
    # summary would fill it and block the launcher.
    runs.mkdir(parents=True, exist_ok=True)
    return subprocess.Popen(
        [
            PY,
            "-m",
            "gcf_mesh",
            "up",
            str(scenario),
            "--headless",
            "--json",
            "--runs-dir",
            str(runs),
            "--run",
            run,
            *extra,
        ],
        stdout=open(runs / f"{run}.out", "w"),
        stderr=open(runs / f"{run}.err", "w"),
        text=True,
        start_new_session=True,
        env={**os.environ, **(env or {})},
    )


def _kill_group(proc: subprocess.Popen[str], grace: float = 5.0) -> None:
    """End the process group of ``proc`` (``up`` and every node it started): SIGTERM, then
    SIGKILL after ``grace``; then SIGKILL whatever is left in the group."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, signal.SIGTERM)
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.wait(grace)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    for pid in _group_members({proc.pid}):
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(pid, signal.SIGKILL)


def _finish(proc: subprocess.Popen[str], timeout: float) -> dict[str, Any]:
    try:
        proc.wait(timeout=timeout)
    except subprocess.TimeoutExpired:
        pass
    finally:
        _kill_group(proc, grace=0.0)
    argv = [str(a) for a in proc.args]  # type: ignore[union-attr]
    out_file = Path(argv[argv.index("--runs-dir") + 1])
    run = argv[argv.index("--run") + 1]
    try:
        return dict(json.loads((out_file / f"{run}.out").read_text()))
    except ValueError:
        with contextlib.suppress(OSError, ValueError):
            return dict(json.loads((out_file / run / "summary.json").read_text()))
        err = (out_file / f"{run}.err").read_text()
        raise SystemExit(f"up failed ({proc.returncode}): {err[-2000:]}") from None


def _mesh(
    proc: subprocess.Popen[str], runs: Path, run: str, timeout: float = 120.0
) -> dict[str, Any]:
    path = runs / run / "mesh.json"
    deadline = time.time() + timeout
    while time.time() < deadline and proc.poll() is None:
        if path.exists():
            with contextlib.suppress(ValueError):
                return dict(json.loads(path.read_text()))
        time.sleep(0.1)
    err = runs / f"{run}.err"
    raise SystemExit(f"the mesh never started: {err.read_text()[-2000:] if err.exists() else ''}")


WARMUP = 2.0  # s after the run's time zero before CPU is measured
SAMPLE = 1.0  # s between CPU/RSS samples of every process
MEM_SAMPLE = 5.0  # s between PSS/USS samples (smaps_rollup) of every process
WATCH = 0.2  # s between checks for the first robot gone (the run's end)


def _kind(name: str) -> str:
    return "robot" if name.startswith("robot-") else name


def _cores(
    rounds: list[tuple[float, dict[str, float]]], t0: float, t1: float
) -> tuple[dict[str, float], float]:
    """CPU cores per process between the first sample at or after ``t0`` and the last at or
    before ``t1`` (a process counts only if it is in both), and that span [s]."""
    inside = [r for r in rounds if t0 <= r[0] <= t1]
    if len(inside) < 2:
        return {}, 0.0
    (ta, a), (tb, b) = inside[0], inside[-1]
    return {k: (b[k] - a[k]) / (tb - ta) for k in a if k in b}, tb - ta


def _start_wall(summary: dict[str, Any]) -> float | None:
    """The run's time zero (wall): the ``started`` event of the summary, or of the recording
    when the summary's events (the newest 1000) no longer hold it."""
    if summary.get("start_wall") is not None:  # summaries since issue 11 carry it
        return float(summary["start_wall"])
    for e in summary.get("events", []):
        if e.get("event") == "started":
            return float(e["start_wall"])
    recording = summary.get("recording")
    if not recording:
        return None
    with contextlib.suppress(Exception), open(recording, "rb") as f:
        from mcap.reader import make_reader

        for _, _, msg in make_reader(f).iter_messages(topics=["/events"]):
            event = json.loads(msg.data)
            if event.get("event") == "started":
                return float(event["detail"]["start_wall"])
    return None


def _plant_pace(recording: str | None, start_wall: float) -> float | None:
    """Simulated seconds per wall second of the plant, from the recording: the simulated time
    ``t`` of the leader's last recorded pose over the wall time since the run's time zero at
    which the plant published it (the MCAP's publish time). None without a recording."""
    if not recording:
        return None
    last: tuple[float, float] | None = None
    with contextlib.suppress(Exception), open(recording, "rb") as f:
        from mcap.reader import make_reader

        for _, _, msg in make_reader(f).iter_messages(topics=["/robot_1/pose"]):
            t = float(json.loads(msg.data)["t"])
            if last is None or t > last[0]:
                last = (t, msg.publish_time / 1e9 - start_wall)
    if last is None or last[1] <= 0:
        return None
    return last[0] / last[1]


def _run_mesh(n: int, duration: float, tmp: Path) -> dict[str, Any]:
    """One ``up`` of a generated N-robot realtime scenario (recording on): its figures."""
    path = tmp / f"scale{n}.yaml"
    path.write_text(generated_yaml(n, duration=duration))
    runs = tmp / "runs"
    run = f"scale{n}"
    load_before = os.getloadavg()
    # --force: the benchmark measures beyond what up allows on this machine too.
    proc = _up(path, runs, run, extra=("--force",))
    try:
        mesh = _mesh(proc, runs, run)
        pids = {name: int(pid) for name, pid in mesh["pids"].items()}
        pids["launcher"] = proc.pid
        watch = [pid for name, pid in pids.items() if name.startswith("robot-")][:5]
        rounds: list[tuple[float, dict[str, float]]] = []
        peak: dict[str, float] = {}
        first_gone: float | None = None
        began = time.time()
        next_sample = began
        next_mem = began + MEM_SAMPLE
        pss: dict[str, float] = {}
        uss: dict[str, float] = {}
        interrupted = False
        while proc.poll() is None:
            now = time.time()
            # An overloaded mesh runs slower than real time: end it after a bound.
            if not interrupted and now - began > 60.0 + 3.0 * duration:
                proc.send_signal(signal.SIGINT)
                interrupted = True
            if first_gone is None and any(_proc_sample(pid) is None for pid in watch):
                first_gone = now
            if now >= next_sample:
                cpu: dict[str, float] = {}
                for name, pid in pids.items():
                    sample = _proc_sample(pid)
                    if sample is None:
                        continue
                    cpu[name] = sample[0]
                    peak[name] = max(peak.get(name, 0.0), sample[1])
                rounds.append((now, cpu))
                next_sample = now + SAMPLE
            if now >= next_mem:
                for name, pid in pids.items():
                    mem = smaps_mb(pid)
                    if mem is not None:
                        pss[name] = max(pss.get(name, 0.0), mem[0])
                        uss[name] = max(uss.get(name, 0.0), mem[1])
                next_mem = now + MEM_SAMPLE
            time.sleep(WATCH)
        ended = time.time()
        summary = _finish(proc, 60.0)
    finally:
        _kill_group(proc)
    load_after = os.getloadavg()
    full = dict(summary)
    with contextlib.suppress(OSError, ValueError):
        full.update(json.loads((runs / run / "summary.json").read_text()))
    start_wall = _start_wall(full)
    stop_seen = min(first_gone or ended, ended)
    cores: dict[str, float] = {}
    span = 0.0
    if start_wall is not None:
        cores, span = _cores(rounds, start_wall + WARMUP, min(stop_seen, start_wall + duration))
    robot_cores = sorted(v for k, v in cores.items() if k.startswith("robot-"))
    robots = [v for k, v in full.get("nodes", {}).items() if k.startswith("robot-")]
    ticks = sum(r["ticks"] + r["skipped"] for r in robots)  # ticks that came due
    missed = sum(r["missed"] for r in robots)
    robot_rss = sorted(v for k, v in peak.items() if k.startswith("robot-"))
    robot_pss = [v for k, v in pss.items() if k.startswith("robot-")]
    robot_uss = [v for k, v in uss.items() if k.startswith("robot-")]
    recorder = full.get("recorder")
    t_end = float(full.get("t_end", 0.0))
    return {
        "robots": n,
        "deadlines_met": 1.0 - missed / max(ticks, 1),
        "ticks": ticks,
        # Simulated seconds per wall second, from the run's time zero to the first robot
        # process seen gone (within WATCH s; so it includes the stop's latency, some 0.1-0.4
        # s): < 1 means overloaded.
        "sim_per_wall": t_end / max(stop_seen - start_wall, 1e-9) if start_wall else None,
        # The same, of the plant alone (its last pose's publish time, from the recording).
        "sim_per_wall_plant": (
            _plant_pace(full.get("recording"), start_wall) if start_wall else None
        ),
        "t_end": t_end,
        "mesh_cores_total": sum(cores.values()) if cores else None,
        "mesh_cores_per_robot": statistics.fmean(robot_cores) if robot_cores else None,
        "mesh_cores_per_robot_max": robot_cores[-1] if robot_cores else None,
        "mesh_cores": {
            kind: sum(v for k, v in cores.items() if _kind(k) == kind)
            for kind in ("robot", "plant", "supervisor", "router", "launcher")
        },
        "cpu_window_s": span,
        "rss_robot_median_mb": statistics.median(robot_rss) if robot_rss else None,
        "rss_robot_max_mb": robot_rss[-1] if robot_rss else None,
        # Shared library pages (zenoh's, libpython's, numpy's: some 30 MB) count in full in
        # every process's RSS; PSS divides them among their users, USS leaves them out.
        "pss_robot_median_mb": statistics.median(robot_pss) if robot_pss else None,
        "uss_robot_median_mb": statistics.median(robot_uss) if robot_uss else None,
        "rss_plant_mb": peak.get("plant"),
        "rss_supervisor_mb": peak.get("supervisor"),
        "rss_router_mb": peak.get("router"),
        "plant_missed": full.get("nodes", {}).get("plant", {}).get("missed"),
        "converged": full.get("converged"),
        "stopped_by": full.get("stopped_by"),
        "bench_interrupted": interrupted,
        # The supervisor's own figures (summary.json; None before it reports them).
        "sup_realtime_factor": full.get("realtime_factor"),
        "sup_lag_p99_ticks": full.get("lag_p99_ticks"),
        "sup_overloaded": full.get("overloaded"),
        "sup_recorder": recorder,
        "recorder_dropped": recorder.get("dropped") if isinstance(recorder, dict) else None,
        "load_avg_1min": [round(load_before[0], 2), round(load_after[0], 2)],
    }


def _ratio(a: float | None, b: float | None) -> float | None:
    return a / b if a is not None and b else None


def scale(
    counts: list[int],
    duration: float,
    floor_on: bool = True,
    floor_window: float | None = None,
) -> list[dict[str, Any]]:
    """Per N: the mesh, then (unless ``floor_on`` is off) the bare-Zenoh floor of the same N
    right after it (``tools/bench_zenoh_modes.py``, robot-like traffic)."""
    rows = []
    for n in counts:
        with tempfile.TemporaryDirectory() as tmp:
            row = _run_mesh(n, duration, Path(tmp))
        if floor_on:
            time.sleep(1.0)  # let the sockets of the mesh close
            load = os.getloadavg()[0]
            window = floor_window or duration
            fl = floor(n, window=window)
            roles = fl["roles"]
            robot = roles.get("robot", {})
            per_client = robot.get("cpu_cores_per_process")
            row.update(
                {
                    "floor_cores_total": fl["cpu_cores"],
                    "floor_cores_per_client": per_client,
                    "floor_cores": {
                        "robot": robot.get("cpu_cores"),
                        "plant": roles.get("plant", {}).get("cpu_cores"),
                        "monitor": roles.get("monitor", {}).get("cpu_cores"),
                        "router": fl["router_cpu_cores"],
                    },
                    "floor_delivered": fl["delivered"],
                    "floor_delivered_robot": robot.get("delivered"),
                    "floor_sent": fl["sent"],
                    "floor_rss_client_median_mb": robot.get("rss_median_mb"),
                    "floor_pss_client_median_mb": robot.get("pss_median_mb"),
                    "floor_uss_client_median_mb": robot.get("uss_median_mb"),
                    "floor_rss_plant_mb": roles.get("plant", {}).get("rss_median_mb"),
                    "floor_rss_router_mb": fl["router_rss_mb"],
                    "floor_window_s": window,
                    "floor_connected_s": fl["connected_s"],
                    "floor_notes": fl["notes"],
                    "floor_load_avg_1min": [round(load, 2), round(os.getloadavg()[0], 2)],
                    "ratio_cores_robot_over_floor": _ratio(row["mesh_cores_per_robot"], per_client),
                    "ratio_cores_total_over_floor": _ratio(
                        row["mesh_cores_total"], fl["cpu_cores"]
                    ),
                }
            )
        rows.append(row)
        print(json.dumps(row), flush=True)
    return rows


_PONG = r"""
import sys, zenoh, threading, signal
from gcf_mesh.transport.zenoh_transport import client_config
stop = threading.Event()
signal.signal(signal.SIGTERM, lambda *a: stop.set())
with zenoh.open(client_config([sys.argv[1]])) as s:
    pub = s.declare_publisher("bench/pong", congestion_control=zenoh.CongestionControl.BLOCK,
                              express=True)
    sub = s.declare_subscriber("bench/ping", lambda smp: pub.put(smp.payload))
    print("READY", flush=True)
    stop.wait()
"""

_PING = r"""
import sys, time, json, threading, zenoh
from gcf_mesh.transport.zenoh_transport import client_config
n = int(sys.argv[2]); got = threading.Event(); out = []
with zenoh.open(client_config([sys.argv[1]])) as s:
    pub = s.declare_publisher("bench/ping", congestion_control=zenoh.CongestionControl.BLOCK,
                              express=True)
    sub = s.declare_subscriber("bench/pong", lambda smp: got.set())
    time.sleep(0.5)
    for i in range(n + 200):
        got.clear(); t = time.perf_counter(); pub.put(b"x" * 64)
        if not got.wait(2.0):
            continue
        if i >= 200:
            out.append(time.perf_counter() - t)
print(json.dumps(out))
"""


# The loop's floor, the same traffic in bare zenoh-python (no law, no decoding, no recording):
# a plant-like client puts one pose per robot (a ``PlantPose``'s size, the lockstep QoS:
# BLOCK, INTERACTIVE_HIGH, express); each robot-like client, in the callback of its pose (as
# a lockstep robot ticks in it), puts a command and a state of a robot's sizes; the plant
# puts the next tick's poses in the callback of the tick's last command; a monitor hears
# every key (the supervisor's subscriptions). Each robot also hears the others' states.
# Loop sample: the pose's put (before it) to its command's arrival, as the mesh's plant
# measures it (``GCF_MESH_LOOP_STATS``).
_BARE_NODE = r"""
import json, struct, sys, threading, time, zenoh
from gcf_mesh.transport.zenoh_transport import client_config
ep, role, n, ticks, sizes, rid = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4]), \
    json.loads(sys.argv[5]), int(sys.argv[6])
QOS = dict(congestion_control=zenoh.CongestionControl.BLOCK,
           priority=zenoh.Priority.INTERACTIVE_HIGH, express=True)
def payload(tick, size):
    return struct.pack("<i", tick) + b"x" * (size - 4)
with zenoh.open(client_config([ep])) as s:
    held = []
    if role == "robot":
        state = s.declare_publisher(f"bare/state/{rid}", **QOS)
        cmd = s.declare_publisher(f"bare/cmd/{rid}", **QOS)
        def on_pose(smp):
            tick = struct.unpack_from("<i", smp.payload.to_bytes())[0]
            cmd.put(payload(tick, sizes["cmd"]))  # first, as a lockstep robot does
            state.put(payload(tick, sizes["state"]))
        held.append(s.declare_subscriber(f"bare/pose/{rid}", on_pose))
        held += [s.declare_subscriber(f"bare/state/{j}", lambda smp: None)
                 for j in range(1, n + 1) if j != rid]
        held.append(s.liveliness().declare_token(f"bare/alive/{rid}"))
    elif role == "monitor":
        held.append(s.declare_subscriber("bare/**", lambda smp: None))
    if role != "plant":
        print("READY", flush=True)
        sys.stdin.read()  # until the parent closes it
        sys.exit(0)
    pubs = [s.declare_publisher(f"bare/pose/{i}", **QOS) for i in range(1, n + 1)]
    lock, done = threading.Lock(), threading.Event()
    sent, out, at = {}, [], {"tick": 0, "count": 0}
    def publish(tick):
        for i, pub in enumerate(pubs, 1):
            sent[(tick, i)] = time.time()
            pub.put(payload(tick, sizes["pose"]))
    def on_cmd(smp):
        now = time.time()
        i = int(str(smp.key_expr).rsplit("/", 1)[1])
        tick = struct.unpack_from("<i", smp.payload.to_bytes())[0]
        with lock:
            out.append(now - sent.pop((tick, i)))
            at["count"] += 1
            if at["count"] == n:
                at["count"], at["tick"] = 0, at["tick"] + 1
                if at["tick"] < ticks:
                    publish(at["tick"])
                else:
                    done.set()
    held.append(s.declare_subscriber("bare/cmd/*", on_cmd))
    deadline = time.time() + 30.0
    while sum(1 for r in s.liveliness().get("bare/alive/*") if r.ok) < n:
        if time.time() > deadline:
            sys.exit("the robot-like clients never came")
        time.sleep(0.1)
    time.sleep(0.5)  # their subscriptions propagate
    began = time.time()
    with lock:
        publish(0)
    done.wait(600.0)
    print(json.dumps({"loop": out, "wall": time.time() - began}), flush=True)
"""


def bare_loop(n: int, ticks: int) -> dict[str, Any]:
    """The lockstep loop's floor (:data:`_BARE_NODE`) with ``n`` robot-like clients for
    ``ticks`` ticks: ``{"loop": [s per sample], "wall": s}``."""
    from bench_robot_cost import payload_sizes  # tools/ is on sys.path

    sizes = json.dumps(payload_sizes(n))
    router = subprocess.Popen(
        [PY, "-m", "gcf_mesh.nodes.router", "--listen", "tcp/127.0.0.1:0"],
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    clients: list[subprocess.Popen[str]] = []
    try:
        assert router.stdout is not None
        endpoint = router.stdout.readline().split()[1]
        for role, rid in [("monitor", 0), *(("robot", i) for i in range(1, n + 1))]:
            clients.append(
                subprocess.Popen(
                    [PY, "-c", _BARE_NODE, endpoint, role, str(n), str(ticks), sizes, str(rid)],
                    stdin=subprocess.PIPE,
                    stdout=subprocess.PIPE,
                    text=True,
                    start_new_session=True,
                )
            )
        for c in clients:
            assert c.stdout is not None
            c.stdout.readline()
        plant = subprocess.run(
            [PY, "-c", _BARE_NODE, endpoint, "plant", str(n), str(ticks), sizes, "0"],
            capture_output=True,
            text=True,
            timeout=900,
            start_new_session=True,
        )
        if plant.returncode != 0:
            raise SystemExit(f"the bare loop failed: {plant.stderr[-2000:]}")
        return dict(json.loads(plant.stdout.splitlines()[-1]))
    finally:
        for c in clients:
            with contextlib.suppress(OSError, ValueError):
                assert c.stdin is not None
                c.stdin.close()
            _kill_group(c, grace=5.0)  # type: ignore[arg-type]
        _kill_group(router, grace=3.0)  # type: ignore[arg-type]


def _pingpong(samples: int) -> list[float]:
    router = subprocess.Popen(
        [PY, "-m", "gcf_mesh.nodes.router", "--listen", "tcp/127.0.0.1:0"],
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    pong = None
    try:
        assert router.stdout is not None
        endpoint = router.stdout.readline().split()[1]
        pong = subprocess.Popen([PY, "-c", _PONG, endpoint], stdout=subprocess.PIPE, text=True)
        assert pong.stdout is not None
        pong.stdout.readline()
        ping = subprocess.run(
            [PY, "-c", _PING, endpoint, str(samples)], capture_output=True, text=True, timeout=300
        )
        return [float(x) for x in json.loads(ping.stdout)]
    finally:
        for p in (pong, router):
            if p is not None:
                p.terminate()
                p.wait(10)


_PROBE = r"""
import sys, time
for module in sys.argv[2:]:
    __import__(module)
import zenoh
from gcf_mesh.transport.zenoh_transport import client_config
with zenoh.open(client_config([sys.argv[1]])) as s:
    sub = s.declare_subscriber("bench/probe/*", lambda smp: None)
    pub = s.declare_publisher("bench/probe/x")
    for _ in range(20):
        pub.put(b"x" * 230)
        time.sleep(0.05)
    hwm = next(l for l in open("/proc/self/status") if l.startswith("VmHWM:")).split()[1]
    print(int(hwm) / 1024.0)
"""

# What a robot process's memory is made of: a client session that publishes and subscribes,
# after importing nothing else, numpy, or what ``gcf_mesh.nodes.robot`` imports.
PROBES = {
    "zenoh_client": [],
    "zenoh_client_numpy": ["numpy"],
    "zenoh_client_robot_imports": ["gcf_mesh.nodes.robot"],
}


def rss_probe() -> dict[str, Any]:
    """Peak RSS [MB] of one zenoh-python client process per entry of :data:`PROBES`."""
    router = subprocess.Popen(
        [PY, "-m", "gcf_mesh.nodes.router", "--listen", "tcp/127.0.0.1:0"],
        stdout=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        assert router.stdout is not None
        endpoint = router.stdout.readline().split()[1]
        row: dict[str, Any] = {}
        for name, modules in PROBES.items():
            out = subprocess.run(
                [PY, "-c", _PROBE, endpoint, *modules],
                capture_output=True,
                text=True,
                timeout=60,
                start_new_session=True,
            )
            row[f"rss_{name}_mb"] = float(out.stdout.split()[-1]) if out.stdout else None
    finally:
        _kill_group(router, grace=3.0)
    print(json.dumps(row), flush=True)
    return row


def _pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def _mesh_loop(ticks: int) -> tuple[list[float], float | None]:
    """One lockstep ``gcf-mesh up`` of 2 robots for ``ticks`` ticks: the plant's loop samples
    [s] and the run's pace (simulated s per wall s)."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "loop.yaml"
        path.write_text(generated_yaml(LOOP_ROBOTS, duration=ticks * 0.05, clock="lockstep"))
        stats = Path(tmp) / "loop.json"
        proc = _up(path, Path(tmp) / "runs", "loop", env={"GCF_MESH_LOOP_STATS": str(stats)})
        summary = _finish(proc, 300.0)
        return [float(x) for x in json.loads(stats.read_text())], summary.get("realtime_factor")


def loop(ticks: int, samples: int, rounds: int) -> dict[str, Any]:
    """``rounds`` times, one after the other: the mesh's lockstep loop, the bare loop of the
    same traffic (:func:`bare_loop`), the 64 B ping-pong; p50 and p99 of each round, and
    the medians over the rounds of the p50s and of the per-round ratios."""
    per_round = []
    for _ in range(rounds):
        load = os.getloadavg()[0]
        mesh, pace = _mesh_loop(ticks)
        bare = bare_loop(LOOP_ROBOTS, ticks)
        pong = _pingpong(samples)
        one = {
            "loop_p50_ms": 1e3 * _pct(mesh, 0.5),
            "loop_p99_ms": 1e3 * _pct(mesh, 0.99),
            "bare_loop_p50_ms": 1e3 * _pct(bare["loop"], 0.5),
            "bare_loop_p99_ms": 1e3 * _pct(bare["loop"], 0.99),
            "pingpong_p50_ms": 1e3 * _pct(pong, 0.5),
            "pingpong_p99_ms": 1e3 * _pct(pong, 0.99),
            "loop_samples": len(mesh),
            "bare_loop_samples": len(bare["loop"]),
            "pingpong_samples": len(pong),
            # Lockstep's pace: simulated seconds per wall second (20 Hz ticks), the loop's
            # throughput as the latency above is its delay; the bare loop's alike.
            "lockstep_sim_s_per_wall_s": pace,
            "bare_sim_s_per_wall_s": ticks * 0.05 / bare["wall"],
            "load_avg_1min": [round(load, 2), round(os.getloadavg()[0], 2)],
        }
        one["ratio_p50"] = one["loop_p50_ms"] / one["bare_loop_p50_ms"]
        one["ratio_p50_pingpong"] = one["loop_p50_ms"] / one["pingpong_p50_ms"]
        per_round.append(one)
        print(json.dumps(one), flush=True)
    row: dict[str, Any] = {"rounds": per_round, "robots": LOOP_ROBOTS, "ticks": ticks}
    for key in per_round[0]:
        if key != "load_avg_1min" and per_round[0][key] is not None:
            row[key] = statistics.median(r[key] for r in per_round)
    row["load_avg_1min"] = [per_round[0]["load_avg_1min"][0], per_round[-1]["load_avg_1min"][1]]
    return row


def startup(n: int, repeat: int) -> dict[str, Any]:
    times = []
    for k in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / "startup.yaml"
            path.write_text(generated_yaml(n, duration=1.0))
            t0 = time.time()
            summary = _finish(_up(path, Path(tmp) / "runs", f"startup{k}"), 120.0)
            live = next(e for e in summary["events"] if e["event"] == "all_live")
            times.append(live["wall"] - t0)
    row = {
        "robots": n,
        "startup_best_s": min(times),
        "startup_median_s": statistics.median(times),
        "runs": len(times),
    }
    print(json.dumps(row), flush=True)
    return row


def _f(value: Any, spec: str, unit: str = "") -> str:
    if value is None or (isinstance(value, float) and value != value):
        return "-"
    return format(value, spec) + unit


def _pc(value: Any) -> str:
    return "-" if value is None else f"{100 * value:.1f} %"


def _gap(
    measured: float | None, target: float, higher_is_better: bool, fmt: str, unit: str = ""
) -> str:
    if measured is None:
        return "not measured"
    ok = measured >= target if higher_is_better else measured <= target
    if ok:
        return "**met**"
    return f"**missed** by {format(abs(measured - target), fmt)}{unit}"


def markdown(report: dict[str, Any]) -> str:
    """docs/benchmarks.md's tables of a report (the JSON that ``--json`` writes)."""
    out: list[str] = []
    cmd = report["command"]
    rows = report.get("scale") or []
    if rows:
        out += [
            f"`{cmd}` (realtime, 20 Hz, generated scenarios in groups of 5, recording on; "
            "the floor, run right after each mesh: the same N as bare zenoh-python clients of "
            "one router with the robots' traffic, `tools/bench_zenoh_modes.py --traffic "
            "robots`). 1-minute load average before / after each run in the last column.",
            "",
            "Real time:",
            "",
            "| robots | control deadlines met | floor: ticks kept "
            "| simulated s per wall s: run / plant "
            "| supervisor: realtime "
            "factor | lag p99 [ticks] | overloaded | recorder dropped | stopped by | load |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            out.append(
                f"| {r['robots']} | {_pc(r['deadlines_met'])} | {_pc(r.get('floor_sent'))} "
                f"| {_f(r['sim_per_wall'], '.3f')} "
                f"/ {_f(r.get('sim_per_wall_plant'), '.3f')} "
                f"| {_f(r['sup_realtime_factor'], '.3f')} | {_f(r['sup_lag_p99_ticks'], 'g')} "
                f"| {_f(r['sup_overloaded'], '')} | {_f(r['recorder_dropped'], 'd')} "
                f"| {r['stopped_by']} | {r['load_avg_1min'][0]:.1f} / "
                f"{r['load_avg_1min'][1]:.1f} |"
            )
        out += [
            "",
            "CPU (cores = CPU seconds per wall second over the run, from 2 s after its time "
            "zero; mesh: robots + plant + supervisor + router + launcher; floor: robot "
            "clients + plant + monitor + router):",
            "",
            "| robots | mesh, total | floor, total | per robot process | per floor client "
            "| robot / floor | mesh plant / supervisor / router | floor plant / monitor / "
            "router | floor delivered | floor load |",
            "|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            mc, fc = r["mesh_cores"], r.get("floor_cores") or {}
            out.append(
                f"| {r['robots']} | {_f(r['mesh_cores_total'], '.2f')} "
                f"| {_f(r.get('floor_cores_total'), '.2f')} "
                f"| {_f(r['mesh_cores_per_robot'], '.3f')} "
                f"| {_f(r.get('floor_cores_per_client'), '.3f')} "
                f"| {_f(r.get('ratio_cores_robot_over_floor'), '.1f', 'x')} "
                f"| {_f(mc.get('plant'), '.2f')} / {_f(mc.get('supervisor'), '.2f')} / "
                f"{_f(mc.get('router'), '.2f')} "
                f"| {_f(fc.get('plant'), '.2f')} / {_f(fc.get('monitor'), '.2f')} / "
                f"{_f(fc.get('router'), '.2f')} | {_pc(r.get('floor_delivered'))} "
                f"| {_f((r.get('floor_load_avg_1min') or [None])[0], '.1f')} |"
            )
        out += [
            "",
            "Memory (RSS: peak; PSS = shared pages divided among their users, USS = private "
            "pages only: the largest of samples every 5 s):",
            "",
            "| robots | RSS per robot, median / max | RSS per floor client, median "
            "| PSS / USS per robot, median | PSS / USS per floor client, median "
            "| plant / supervisor / router | floor router |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            out.append(
                f"| {r['robots']} | {_f(r['rss_robot_median_mb'], '.1f')} / "
                f"{_f(r['rss_robot_max_mb'], '.1f')} MB "
                f"| {_f(r.get('floor_rss_client_median_mb'), '.1f', ' MB')} "
                f"| {_f(r.get('pss_robot_median_mb'), '.1f')} / "
                f"{_f(r.get('uss_robot_median_mb'), '.1f')} MB "
                f"| {_f(r.get('floor_pss_client_median_mb'), '.1f')} / "
                f"{_f(r.get('floor_uss_client_median_mb'), '.1f')} MB "
                f"| {_f(r['rss_plant_mb'], '.0f')} / {_f(r['rss_supervisor_mb'], '.0f')} / "
                f"{_f(r['rss_router_mb'], '.0f')} MB "
                f"| {_f(r.get('floor_rss_router_mb'), '.0f', ' MB')} |"
            )
    probe = report.get("rss_probe")
    if probe:
        out += [
            "",
            "What a robot process's memory is made of (`rss`: peak RSS of one zenoh-python "
            "client that publishes and subscribes, after importing nothing else / numpy / what "
            "`gcf_mesh.nodes.robot` imports): "
            + " / ".join(_f(probe.get(f"rss_{k}_mb"), ".1f", " MB") for k in PROBES)
            + ".",
        ]
    lp = report.get("loop")
    if lp:
        out += [
            "",
            f"`{report['loop_command']}` (lockstep, {lp['robots']} robots, {lp['ticks']} ticks "
            "a round; each round: the mesh, then the bare loop of the same traffic, then a "
            "64 B ping-pong between two clients of a router; load "
            f"{lp['load_avg_1min'][0]:.1f} / {lp['load_avg_1min'][1]:.1f}):",
            "",
            "| round | loop p50 | loop p99 | bare loop p50 | bare loop p99 | ratio p50 "
            "| ping-pong p50 | lockstep / bare: simulated s per wall s |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for k, r in enumerate([*lp["rounds"], lp], 1):
            label = str(k) if k <= len(lp["rounds"]) else "**median**"
            out.append(
                f"| {label} | {r['loop_p50_ms']:.2f} ms | {r['loop_p99_ms']:.2f} ms "
                f"| {r['bare_loop_p50_ms']:.2f} ms | {r['bare_loop_p99_ms']:.2f} ms "
                f"| {r['ratio_p50']:.2f}x | {r['pingpong_p50_ms']:.2f} ms "
                f"| {_f(r.get('lockstep_sim_s_per_wall_s'), '.1f')} / "
                f"{r['bare_sim_s_per_wall_s']:.1f} |"
            )
    big = max(rows, key=lambda r: r["robots"]) if rows else None
    if big or lp:
        out += [
            "",
            "Issue 11 targets" + (f" ({big['robots']} robots)" if big else "") + ":",
            "",
            "| target | measured | bare-Zenoh floor | gap |",
            "|---|---|---|---|",
        ]
    if big:
        numpy_mb = (
            probe["rss_zenoh_client_numpy_mb"] - probe["rss_zenoh_client_mb"]
            if probe
            and probe.get("rss_zenoh_client_numpy_mb") is not None
            and probe.get("rss_zenoh_client_mb") is not None
            else None
        )
        out += [
            f"| control deadlines met >= 99 % | {_pc(big['deadlines_met'])} "
            f"| {_pc(big.get('floor_sent'))} of ticks kept | "
            f"{_gap(big['deadlines_met'] * 100, 99.0, True, '.1f', ' points')} |",
            f"| simulated s per wall s >= 0.99 | plant {_f(big.get('sim_per_wall_plant'), '.3f')}"
            f"; run {_f(big['sim_per_wall'], '.3f')} (the supervisor measured "
            f"{_f(big['t_end'], '.2f')} s); supervisor's realtime factor "
            f"{_f(big['sup_realtime_factor'], '.3f')} | - | "
            + "; ".join(
                f"{label}: {_gap(big.get(key), 0.99, True, '.3f')}"
                for label, key in (
                    ("plant", "sim_per_wall_plant"),
                    ("run", "sim_per_wall"),
                    ("supervisor", "sup_realtime_factor"),
                )
                if big.get(key) is not None
            )
            + " |",
            f"| RSS per robot process <= 40 MB | {_f(big['rss_robot_median_mb'], '.1f')} MB "
            f"median, {_f(big['rss_robot_max_mb'], '.1f')} max "
            f"| {_f(big.get('floor_rss_client_median_mb'), '.1f', ' MB')}"
            + (f" (numpy adds {_f(numpy_mb, '.1f', ' MB')})" if numpy_mb is not None else "")
            + f" | {_gap(big['rss_robot_max_mb'], 40.0, False, '.1f', ' MB')} |",
            f"| CPU (no target; what the floor needs) | "
            f"{_f(big['mesh_cores_total'], '.2f')} cores, "
            f"{_f(big['mesh_cores_per_robot'], '.3f')} per robot "
            f"| {_f(big.get('floor_cores_total'), '.2f')} cores, "
            f"{_f(big.get('floor_cores_per_client'), '.3f')} per client "
            f"| {_f(big.get('ratio_cores_robot_over_floor'), '.1f', 'x')} per process |",
        ]
    if lp:
        out.append(
            f"| loop p50 <= 1.5x the bare loop | {lp['loop_p50_ms']:.2f} ms "
            f"| {lp['bare_loop_p50_ms']:.2f} ms "
            f"| {_gap(lp['ratio_p50'], 1.5, False, '.2f', 'x')} ({lp['ratio_p50']:.2f}x) |"
        )
    st = report.get("startup")
    if st:
        out += [
            "",
            f"`startup`: {st['robots']} robots, {st['runs']} runs: best "
            f"{st['startup_best_s']:.2f} s, median {st['startup_median_s']:.2f} s "
            "(target <= 3 s).",
        ]
    return "\n".join(out) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("scale", "loop", "startup", "rss", "all"))
    parser.add_argument("--counts", type=int, nargs="+", default=[10, 25, 50, 100])
    parser.add_argument("--duration", type=float, default=20.0, help="scale: seconds per run")
    parser.add_argument(
        "--no-floor",
        dest="floor",
        action="store_false",
        help="scale: skip the bare-Zenoh floor of each N",
    )
    parser.add_argument(
        "--floor-window", type=float, default=None, help="scale: floor's window [s] (duration)"
    )
    parser.add_argument("--ticks", type=int, default=2000, help="loop: lockstep ticks")
    parser.add_argument("--samples", type=int, default=2000, help="loop: ping-pong samples")
    parser.add_argument("--rounds", type=int, default=3, help="loop: mesh/floor rounds")
    parser.add_argument("--repeat", type=int, default=3, help="startup: runs")
    parser.add_argument("--json", type=Path, default=None, help="write every figure here")
    parser.add_argument("--markdown", type=Path, default=None, help="write the docs' tables here")
    args = parser.parse_args()
    # SIGINT (even when started in the background, where it is ignored) and SIGTERM end the
    # bench like a Ctrl-C: every finally kills what it started.
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    here = "python tools/bench_runtime.py"
    report: dict[str, Any] = {
        "command": f"{here} scale --counts {' '.join(map(str, args.counts))} "
        f"--duration {args.duration:g}" + ("" if args.floor else " --no-floor"),
        "loop_command": f"{here} loop --ticks {args.ticks} --samples {args.samples} "
        f"--rounds {args.rounds}",
        "argv": sys.argv[1:],
        "cpus": os.cpu_count(),
        "load_avg_start": os.getloadavg(),
        "started": time.strftime("%Y-%m-%d %H:%M:%S"),
    }

    def save() -> None:
        report["load_avg_end"] = os.getloadavg()
        if args.json is not None:
            args.json.write_text(json.dumps(report, indent=2))
        if args.markdown is not None:
            args.markdown.write_text(markdown(report))

    if args.what in ("loop", "all"):
        report["loop"] = loop(args.ticks, args.samples, args.rounds)
        save()
    if args.what in ("startup", "all"):
        report["startup"] = startup(20, args.repeat)
        save()
    if args.what in ("rss", "all"):
        report["rss_probe"] = rss_probe()
        save()
    if args.what in ("scale", "all"):
        report["scale"] = []
        for n in args.counts:  # one N at a time: a Ctrl-C keeps the rows measured so far
            report["scale"] += scale([n], args.duration, args.floor, args.floor_window)
            save()
    save()
    if args.markdown is None:
        print(markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
