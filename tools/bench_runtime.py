"""Benchmarks of the distributed runtime (``gcf-mesh up``) on this machine.

Usage: ``.venv/bin/python tools/bench_runtime.py {scale,loop,startup,all} [options]``

* ``scale``: N robot processes (default 10 25 50 100) at 20 Hz control, realtime: share of
  control deadlines met, CPU of the whole mesh, RSS per robot process. Targets: 100 robots
  with >= 99 % of deadlines met, RSS <= 50 MB per robot process.
* ``loop``: plant pose -> robot command -> plant, p50 and p99, in lockstep (each robot
  computes as soon as its pose arrives), and, in the same run, a bare zenoh-python ping-pong
  of 64 B between two client processes through the same kind of router. Target: p50 ratio
  <= 1.5x.
* ``startup``: ``gcf-mesh up`` invoked -> every robot live, 20 robots. Target: <= 3 s.

Every figure comes from real processes on 127.0.0.1; the machine is shared and noisy, so
compare figures measured side by side in one run.
"""

from __future__ import annotations

import argparse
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

from gcf_mesh.generate import generated_yaml

PY = sys.executable
TICK = os.sysconf("SC_CLK_TCK")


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


def _finish(proc: subprocess.Popen[str], timeout: float) -> dict[str, Any]:
    try:
        proc.wait(timeout=timeout)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    out_file = Path(proc.args[proc.args.index("--runs-dir") + 1])  # type: ignore[index,union-attr]
    run = proc.args[proc.args.index("--run") + 1]  # type: ignore[index,union-attr]
    try:
        return dict(json.loads((out_file / f"{run}.out").read_text()))
    except ValueError:
        err = (out_file / f"{run}.err").read_text()
        raise SystemExit(f"up failed ({proc.returncode}): {err[-2000:]}") from None


def _mesh(runs: Path, run: str, timeout: float = 120.0) -> dict[str, Any]:
    path = runs / run / "mesh.json"
    deadline = time.time() + timeout
    while time.time() < deadline:
        if path.exists():
            try:
                return dict(json.loads(path.read_text()))
            except ValueError:
                pass
        time.sleep(0.1)
    raise SystemExit("the mesh never started")


def scale(counts: list[int], duration: float) -> list[dict[str, Any]]:
    rows = []
    for n in counts:
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / f"scale{n}.yaml"
            path.write_text(generated_yaml(n, duration=duration))
            runs = Path(tmp) / "runs"
            # --force: the benchmark measures beyond what up allows on this machine too.
            proc = _up(path, runs, f"scale{n}", extra=("--force",))
            mesh = _mesh(runs, f"scale{n}")
            pids = {name: int(pid) for name, pid in mesh["pids"].items()}
            first: dict[str, tuple[float, float]] = {}
            last: dict[str, tuple[float, float]] = {}
            peak: dict[str, float] = {}
            started = None
            began = time.time()
            interrupted = False
            while proc.poll() is None:
                now = time.time()
                # An overloaded mesh runs slower than real time: end it after a bound.
                if not interrupted and now - began > 60.0 + 3.0 * duration:
                    proc.send_signal(signal.SIGINT)
                    interrupted = True
                for name, pid in pids.items():
                    sample = _proc_sample(pid)
                    if sample is None:
                        continue
                    peak[name] = max(peak.get(name, 0.0), sample[1])
                    if started is not None and now - started > 3.0:
                        first.setdefault(name, (now, sample[0]))
                        last[name] = (now, sample[0])
                if started is None and (runs / f"scale{n}" / "logs").exists():
                    started = now
                time.sleep(0.5)
            summary = _finish(proc, 60.0)
            ended = time.time()
            start_wall = next(e["start_wall"] for e in summary["events"] if e["event"] == "started")
        robots = [v for k, v in summary["nodes"].items() if k.startswith("robot-")]
        ticks = sum(r["ticks"] + r["skipped"] for r in robots)  # ticks that came due
        missed = sum(r["missed"] for r in robots)
        cpu = sum((last[k][1] - first[k][1]) for k in last if k in first)
        span = max((last[k][0] - first[k][0]) for k in last if k in first)
        robot_rss = sorted(v for k, v in peak.items() if k.startswith("robot-"))
        rows.append(
            {
                "robots": n,
                "deadlines_met": 1.0 - missed / max(ticks, 1),
                "ticks": ticks,
                "cpu_cores": cpu / span if span > 0 else float("nan"),
                "rss_robot_median_mb": statistics.median(robot_rss),
                "rss_robot_max_mb": robot_rss[-1],
                "rss_plant_mb": peak.get("plant"),
                "rss_supervisor_mb": peak.get("supervisor"),
                "rss_router_mb": peak.get("router"),
                "plant_missed": summary["nodes"].get("plant", {}).get("missed"),
                "converged": summary["converged"],
                "stopped_by": summary["stopped_by"],
                # Simulated seconds per wall second from the start: < 1 means overloaded.
                "sim_per_wall": summary["t_end"] / max(ended - start_wall, 1e-9),
            }
        )
        print(json.dumps(rows[-1]), flush=True)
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


def _pct(xs: list[float], q: float) -> float:
    xs = sorted(xs)
    return xs[min(len(xs) - 1, int(q * len(xs)))]


def loop(ticks: int, samples: int) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "loop.yaml"
        path.write_text(generated_yaml(2, duration=ticks * 0.05, clock="lockstep"))
        stats = Path(tmp) / "loop.json"
        proc = _up(path, Path(tmp) / "runs", "loop", env={"GCF_MESH_LOOP_STATS": str(stats)})
        _finish(proc, 300.0)
        mesh_loop = [float(x) for x in json.loads(stats.read_text())]
    bare = _pingpong(samples)
    row = {
        "loop_p50_ms": 1e3 * _pct(mesh_loop, 0.5),
        "loop_p99_ms": 1e3 * _pct(mesh_loop, 0.99),
        "pingpong_p50_ms": 1e3 * _pct(bare, 0.5),
        "pingpong_p99_ms": 1e3 * _pct(bare, 0.99),
        "loop_samples": len(mesh_loop),
        "pingpong_samples": len(bare),
    }
    row["ratio_p50"] = row["loop_p50_ms"] / row["pingpong_p50_ms"]
    row["ratio_p99"] = row["loop_p99_ms"] / row["pingpong_p99_ms"]
    print(json.dumps(row), flush=True)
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


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("what", choices=("scale", "loop", "startup", "all"))
    parser.add_argument("--counts", type=int, nargs="+", default=[10, 25, 50, 100])
    parser.add_argument("--duration", type=float, default=20.0, help="scale: seconds per run")
    parser.add_argument("--ticks", type=int, default=2000, help="loop: lockstep ticks")
    parser.add_argument("--samples", type=int, default=2000, help="loop: ping-pong samples")
    parser.add_argument("--repeat", type=int, default=3, help="startup: runs")
    args = parser.parse_args()
    if args.what in ("loop", "all"):
        loop(args.ticks, args.samples)
    if args.what in ("startup", "all"):
        startup(20, args.repeat)
    if args.what in ("scale", "all"):
        scale(args.counts, args.duration)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
