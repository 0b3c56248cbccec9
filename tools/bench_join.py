"""Joining a running mesh (issue 6), measured with real processes on 127.0.0.1.

Usage: ``.venv/bin/python tools/bench_join.py [--joiners 10] [--spacing 2.0] [--users]``

Starts ``gcf-mesh up`` on a 10-robot grouped scenario (``gcf_mesh.generate``: groups of
five, realtime, 20 Hz), then starts ``gcf-mesh robot --connect`` processes one after
another, each once the previous one was admitted and ``--spacing`` seconds later. Reports
for each: the time from its process start to its admission (id, group and slot known) and to
*in formation* (its ``e_f`` inside the tolerance for good, as the supervisor measured it;
the process start and that instant on the same clock), and the whole mesh's convergence. With
``--users`` every robot authenticates and access control is on (router counting denials).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import yaml

from gcf_mesh.generate import generated_yaml

PY = sys.executable


def _lines(proc: subprocess.Popen[str]) -> list[str]:
    out: list[str] = []

    def read() -> None:
        assert proc.stderr is not None
        for line in proc.stderr:
            out.append(line.rstrip("\n"))

    threading.Thread(target=read, daemon=True).start()
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=10)
    parser.add_argument("--joiners", type=int, default=10)
    parser.add_argument("--spacing", type=float, default=2.0)
    parser.add_argument("--duration", type=float, default=90.0)
    parser.add_argument("--users", action="store_true")
    args = parser.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="bench-join-"))
    data = yaml.safe_load(generated_yaml(args.robots, duration=args.duration))
    data["time"]["duration"] = args.duration
    data["clock"] = {"mode": "realtime", "time_scale": 1.0}
    scenario = tmp / "join.yaml"
    scenario.write_text(yaml.safe_dump(data, sort_keys=False))
    first = 1000
    extra: list[str] = []
    if args.users:
        users = tmp / "users.txt"
        users.write_text("".join(f"robot-{first + k}:pw{k}\n" for k in range(args.joiners)))
        extra = ["--users", str(users)]
    up = subprocess.Popen(
        [
            PY,
            "-m",
            "gcf_mesh",
            "up",
            str(scenario),
            "--headless",
            "--json",
            "--run",
            "jb",
            "--runs-dir",
            str(tmp / "runs"),
            *extra,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    mesh_file = tmp / "runs" / "jb" / "mesh.json"
    while not mesh_file.exists():
        time.sleep(0.1)
    time.sleep(0.5)
    endpoint = json.loads(mesh_file.read_text())["join_endpoints"][0]
    time.sleep(3.0)  # the run starts once every robot is live
    robots: list[subprocess.Popen[str]] = []
    admitted: list[float] = []
    try:
        for k in range(args.joiners):
            cmd = [PY, "-m", "gcf_mesh", "robot", "--connect", endpoint, "--run", "jb"]
            env = None
            if args.users:
                pw = tmp / f"pw{k}"
                pw.write_text(f"pw{k}\n")
                cmd += ["--user", f"robot-{first + k}", "--password-file", str(pw)]
            started = time.time()
            proc = subprocess.Popen(
                cmd,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
                start_new_session=True,
                env=env,
            )
            robots.append(proc)
            lines = _lines(proc)
            while not any("joined run" in ln or "error" in ln for ln in lines):
                time.sleep(0.02)
            if not any("joined run" in ln for ln in lines):
                raise SystemExit(f"robot {k} did not join: {lines}")
            admitted.append(time.time() - started)
            time.sleep(args.spacing)
        out, _ = up.communicate(timeout=args.duration + 120)
    finally:
        for proc in robots:
            if proc.poll() is None:
                proc.terminate()
            proc.wait(10)
        if up.poll() is None:
            up.terminate()
            up.wait(30)
    summary: dict[str, Any] = json.loads(out)
    joins = summary["joins"]
    rows = sorted(joins.items(), key=lambda kv: int(kv[0]))
    to_formation = [j["connect_to_formation_s"] for _, j in rows]
    print(
        f"mesh of {args.robots} robots, {args.joiners} joined one after another "
        f"({'with' if args.users else 'without'} credentials and access control)"
    )
    print(f"{'robot':>6} {'group':>6} {'admitted after [s]':>19} {'in formation after [s]':>23}")
    for (rid, j), adm in zip(rows, admitted, strict=False):
        f = "never" if j["connect_to_formation_s"] is None else f"{j['connect_to_formation_s']:.2f}"
        print(f"{rid:>6} {j['group']:>6} {adm:>19.2f} {f:>23}")
    done = [t for t in to_formation if t is not None]
    print(
        f"admitted: median {statistics.median(admitted):.2f} s, max {max(admitted):.2f} s; "
        f"in formation: median {statistics.median(done):.2f} s, max {max(done):.2f} s, "
        f"{len(done)}/{len(rows)} robots"
    )
    missed = sum(n["missed"] for n in summary["nodes"].values())
    ticks = sum(n["ticks"] + n["skipped"] for n in summary["nodes"].values())
    print(
        f"formation of {len(summary['members'])}: converged at "
        f"{summary['convergence_time']} s; deadlines met {100 * (1 - missed / ticks):.1f} %"
        + (f"; denied {summary['denied']['total']}" if "denied" in summary else "")
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
