"""What ``gcf-mesh robot --ros2`` costs: its odometry-to-command latency beside a bare rclpy
node that answers each odometry with a Twist, and its CPU per tick beside a simulated robot's,
measured side by side in one run.

Usage: ``.venv/bin/python tools/bench_ros2_robot.py [--seconds 20] [--warmup 8]
[--domain 61] [--json FILE]``

What runs, all on 127.0.0.1 and on ROS domain ``--domain`` with
``ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST`` (nothing leaves loopback):

* ``gcf-mesh up`` of a three-robot GCF scenario (realtime, 20 Hz control, time_scale 1);
* **adapter**: ``gcf-mesh robot --connect EP --ros2 /gcf`` joined to it, driving base
  ``/gcf``;
* **bare**: a bare rclpy node that subscribes ``/bare/odom`` and publishes one Twist on
  ``/bare/cmd_vel`` for each odometry it receives (the least a ROS 2 controller can do);
* two bases (``--role base``, rclpy alone): each integrates the unicycle at 50 Hz from its
  newest command, publishes odometry at 30 Hz and logs the wall time of every odometry it
  publishes and of every command it receives.

Latency, per odometry message: from its publication to the arrival, at the base, of the
first command published after it (for the adapter, which computes a command once per control
tick on the run's clock, that is the wait to its next tick plus its work and two DDS hops;
for the bare node, one DDS round trip and a callback). CPU per tick: user + system time
(``/proc/PID/stat``) over the ``--seconds`` window after ``--warmup`` s, of the adapter and
of the mesh's robot 2, divided by the ticks of the window (``window / dt``; both tick on the
run's clock); the bare node's CPU per odometry message for scale. Every process started is in
a session of its own and killed in ``finally``.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import json
import math
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

SCENARIO = """\
name: bench-ros2
seed: 5
time: {dt: 0.05, physics_dt: 0.05, duration: DURATION}
convergence: {tolerance: 0.1}
d: 0.05
robot_defaults: {v_max: 1.0, omega_max: 2.0}
robots:
  - {id: 1, pose: [0.0, 0.0, 0.0], v_max: 0.3, omega_max: 0.2}
  - {id: 2, pose: [-1.0, 1.0, 0.0]}
  - {id: 3, pose: [-1.0, -1.0, 0.0]}
groups:
  - {name: a, leader: 1, members: [1, 2, 3], formation: {shape: wedge, spacing: 1.0}}
leader:
  path: {type: line, v: 0.3}
controller:
  law: gcf
  gains: {k_x: 1.5, k_y: 2.0, k_theta: 0.5, k_a: 0.5, k_b: 0.5}
  max_age: 0.5
clock: {mode: realtime, time_scale: 1.0}
"""
DT = 0.05
TICK = os.sysconf("SC_CLK_TCK")


def _ros() -> tuple[Any, ...]:
    import rclpy
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    return rclpy, Twist, Odometry, SingleThreadedExecutor


def role_base(ns: str, out: str, stop: threading.Event) -> None:
    """A base that logs when it publishes odometry and when commands arrive."""
    rclpy, Twist, Odometry, Executor = _ros()
    node = rclpy.create_node("bench_base", namespace=ns)
    cmds: list[float] = []
    odoms: list[float] = []
    state = {"cmd": (0.0, 0.0), "wall": 0.0}

    def on_cmd(msg: Any) -> None:
        now = time.time()
        cmds.append(now)
        state["cmd"], state["wall"] = (msg.linear.x, msg.angular.z), now

    node.create_subscription(Twist, "cmd_vel", on_cmd, 10)
    pub = node.create_publisher(Odometry, "odom", 10)
    ex = Executor()
    ex.add_node(node)
    threading.Thread(target=ex.spin, daemon=True).start()
    x = y = th = 0.0
    next_step = next_odom = time.monotonic()
    while not stop.is_set():
        now = time.monotonic()
        if now >= next_step:
            v, w = state["cmd"] if time.time() - float(state["wall"]) <= 0.5 else (0.0, 0.0)  # type: ignore[misc]
            x += v * math.cos(th) * 0.02
            y += v * math.sin(th) * 0.02
            th += w * 0.02
            next_step += 0.02
        if now >= next_odom:
            msg = Odometry()
            wall = time.time()
            msg.header.stamp.sec, msg.header.stamp.nanosec = int(wall), int(wall % 1 * 1e9)
            msg.pose.pose.position.x, msg.pose.pose.position.y = x, y
            msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = (
                math.sin(th / 2),
                math.cos(th / 2),
            )
            odoms.append(time.time())
            pub.publish(msg)
            next_odom += 1 / 30
        time.sleep(max(0.0, min(next_step, next_odom) - time.monotonic()))
    Path(out).write_text(json.dumps({"odom": odoms, "cmd": cmds}))
    ex.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.try_shutdown()


def role_bare(ns: str, stop: threading.Event) -> None:
    """Answers each odometry with a Twist."""
    rclpy, Twist, Odometry, Executor = _ros()
    from rclpy.qos import qos_profile_sensor_data

    node = rclpy.create_node("bench_bare", namespace=ns)
    pub = node.create_publisher(Twist, "cmd_vel", 10)

    def on_odom(msg: Any) -> None:
        out = Twist()
        out.linear.x = 0.1 * math.cos(msg.pose.pose.orientation.z)  # a trivial law
        pub.publish(out)

    node.create_subscription(Odometry, "odom", on_odom, qos_profile_sensor_data)
    ex = Executor()
    ex.add_node(node)
    threading.Thread(target=ex.spin, daemon=True).start()
    stop.wait()
    ex.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.try_shutdown()


def _cpu(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICK


def _rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    return math.nan


def _latencies(log: dict[str, list[float]], start: float, end: float) -> list[float]:
    """Per odometry published in [start, end]: the wait [s] to the first command after it."""
    cmds = sorted(log["cmd"])
    out = []
    j = 0
    for p in sorted(log["odom"]):
        if not start <= p <= end:
            continue
        while j < len(cmds) and cmds[j] <= p:
            j += 1
        if j < len(cmds):
            out.append(cmds[j] - p)
    return out


def _stats(values: list[float]) -> dict[str, float]:
    v = sorted(values)
    if not v:
        return {}

    def q(f: float) -> float:
        return v[min(len(v) - 1, int(f * len(v)))] * 1e3

    return {
        "n": len(v),
        "p50_ms": q(0.5),
        "p90_ms": q(0.9),
        "p99_ms": q(0.99),
        "max_ms": v[-1] * 1e3,
    }


def bench(seconds: float, warmup: float, domain: int) -> dict[str, Any]:
    env = {**os.environ, "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "ROS_DOMAIN_ID": str(domain)}
    tmp = Path(tempfile.mkdtemp(prefix="bench-ros2-"))
    scenario = tmp / "bench.yaml"
    scenario.write_text(SCENARIO.replace("DURATION", f"{warmup + seconds + 15:g}"))
    procs: list[subprocess.Popen[bytes]] = []

    def spawn(*cmd: str) -> subprocess.Popen[bytes]:
        p = subprocess.Popen(
            cmd, env=env, start_new_session=True, stdout=subprocess.PIPE, stderr=subprocess.PIPE
        )
        procs.append(p)
        return p

    me = str(Path(__file__).resolve())
    try:
        up = spawn(
            sys.executable, "-m", "gcf_mesh", "up", str(scenario), "--headless", "--json",
            "--runs-dir", str(tmp / "runs"), "--run", "bench",
        )  # fmt: skip
        mesh_file = tmp / "runs" / "bench" / "mesh.json"
        deadline = time.time() + 60
        mesh: dict[str, Any] = {}
        while time.time() < deadline and not mesh:
            with contextlib.suppress(OSError, ValueError):
                mesh = json.loads(mesh_file.read_text())
            time.sleep(0.1)
        if not mesh:
            raise RuntimeError("the mesh did not start")
        spawn(sys.executable, me, "--role", "base", "--ns", "/gcf", "--out", str(tmp / "gcf.json"))
        spawn(
            sys.executable, me, "--role", "base", "--ns", "/bare", "--out", str(tmp / "bare.json")
        )
        bare = spawn(sys.executable, me, "--role", "bare", "--ns", "/bare")
        time.sleep(2.0)
        adapter = spawn(
            sys.executable, "-m", "gcf_mesh", "robot", "--connect", mesh["join_endpoints"][0],
            "--run", "bench", "--ros2", "/gcf", "--v-max", "0.8",
        )  # fmt: skip
        time.sleep(warmup)
        robot_pid = int(mesh["pids"]["robot-2"])
        pids = {"adapter": adapter.pid, "robot": robot_pid, "bare": bare.pid}
        cpu0 = {k: _cpu(p) for k, p in pids.items()}
        start = time.time()
        time.sleep(seconds)
        end = time.time()
        cpu1 = {k: _cpu(p) for k, p in pids.items()}
        rss = {k: _rss_mb(p) for k, p in pids.items()}
        ticks = seconds / DT
        for p in procs[1:]:  # the bases write their logs on SIGTERM
            p.send_signal(signal.SIGTERM)
        for p in procs[1:]:
            p.wait(timeout=15)
        up.send_signal(signal.SIGTERM)
        up.wait(timeout=30)
        logs = {k: json.loads((tmp / f"{k}.json").read_text()) for k in ("gcf", "bare")}
        odoms_bare = len([t for t in logs["bare"]["odom"] if start <= t <= end])
        return {
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "command": " ".join([Path(sys.executable).name, *sys.argv]),
            "window_s": seconds,
            "latency_odometry_to_command": {
                "adapter": _stats(_latencies(logs["gcf"], start, end)),
                "bare_rclpy": _stats(_latencies(logs["bare"], start, end)),
            },
            "cpu_ms_per_tick": {
                "adapter": (cpu1["adapter"] - cpu0["adapter"]) / ticks * 1e3,
                "simulated_robot": (cpu1["robot"] - cpu0["robot"]) / ticks * 1e3,
            },
            "cpu_ms_per_odometry_bare_rclpy": (cpu1["bare"] - cpu0["bare"])
            / max(odoms_bare, 1)
            * 1e3,
            "share_of_a_core": {k: (cpu1[k] - cpu0[k]) / seconds for k in pids},
            "rss_mb": rss,
        }
    finally:
        for p in procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGKILL)
            with contextlib.suppress(subprocess.TimeoutExpired):
                p.wait(timeout=5)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=20.0)
    parser.add_argument("--warmup", type=float, default=8.0)
    parser.add_argument("--domain", type=int, default=61)
    parser.add_argument("--json", type=Path, default=None)
    parser.add_argument("--role", choices=["base", "bare"], default=None, help=argparse.SUPPRESS)
    parser.add_argument("--ns", default="/gcf", help=argparse.SUPPRESS)
    parser.add_argument("--out", default="", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.role is not None:
        stop = threading.Event()
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, lambda *_: stop.set())
        if args.role == "base":
            role_base(args.ns, args.out, stop)
        else:
            role_bare(args.ns, stop)
        return 0
    result = bench(args.seconds, args.warmup, args.domain)
    text = json.dumps(result, indent=2)
    print(text)
    if args.json is not None:
        args.json.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
