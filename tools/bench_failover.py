"""Path-leader failover (issue 13), measured as a user would: real processes on 127.0.0.1.

Usage: ``.venv/bin/python tools/bench_failover.py [--runs 5] [--kill 1@14] [--kill 2@30]
[--time-scale 1] [--signal KILL] [FILE]``

Runs ``gcf-mesh up FILE --clock realtime --headless --json`` (default
``configs/fig12_grouped.yaml``) ``--runs`` times; in each, sends ``--signal`` to robot
``ID``'s process ``T`` seconds of run time after the start (``--kill ID@T``, repeatable; the
start is the run's time zero, from its first roster) and reads the summary's
``failovers``: the time from the loss being seen to the successor leading and to the
formation converged again, in wall and run seconds, and from the signal to the loss being
seen (``signal_to_seen_s``). Prints every run's figures and their
medians (JSON with ``--json``).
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

from gcf_mesh import keys
from gcf_mesh.messages import Roster, decode

ROOT = Path(__file__).resolve().parents[1]
FIELDS = (
    "signal_to_seen_s",
    "loss_to_leader_wall_s",
    "loss_to_leader_run_s",
    "loss_to_converged_wall_s",
    "loss_to_converged_run_s",
)


def _start_wall(endpoint: str, run: str, timeout: float = 60.0) -> float:
    """The run's time zero, from its first roster."""
    from gcf_mesh.transport.zenoh_transport import ZenohTransport

    got: list[float] = []

    def on_roster(key: str, payload: bytes) -> None:
        with contextlib.suppress(ValueError):
            got.append(decode(payload, Roster).start_wall)

    watcher = ZenohTransport.connect([endpoint])
    try:
        watcher.subscribe(keys.roster(run), on_roster)
        deadline = time.time() + timeout
        while not got and time.time() < deadline:
            time.sleep(0.05)
    finally:
        watcher.close()
    if not got:
        raise SystemExit("the run never started")
    return got[0]


def one_run(
    scenario: Path, runs_dir: Path, name: str, kills: list[tuple[int, float]], args: Any
) -> dict[str, Any]:
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gcf_mesh",
            "up",
            str(scenario),
            "--clock",
            "realtime",
            "--time-scale",
            str(args.time_scale),
            "--headless",
            "--json",
            "--runs-dir",
            str(runs_dir),
            "--run",
            name,
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    try:
        mesh_json = runs_dir / name / "mesh.json"
        while not mesh_json.exists():
            time.sleep(0.05)
        time.sleep(0.2)
        mesh = json.loads(mesh_json.read_text())
        start = _start_wall(mesh["endpoint"], mesh["run"])
        sig = getattr(signal, f"SIG{args.signal}")
        sent = []
        for rid, at in kills:
            time.sleep(max(0.0, start + at / args.time_scale - time.time()))
            sent.append(time.time())
            os.kill(mesh["pids"][f"robot-{rid}"], sig)
        out, _ = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
    summary = json.loads(out)
    failovers = summary["failovers"]
    for f, wall in zip(failovers, sent, strict=False):
        # From the signal to the loss being seen (the token's going reaching the supervisor).
        f["signal_to_seen_s"] = f["loss_wall"] - wall
    return {"exit": proc.returncode, "converged": summary["converged"], "failovers": failovers}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("file", nargs="?", default=str(ROOT / "configs/fig12_grouped.yaml"))
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--kill", action="append", default=[], help="ID@T: robot, run time [s]")
    parser.add_argument("--time-scale", type=float, default=1.0)
    parser.add_argument("--signal", default="KILL", choices=("KILL", "TERM"))
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()
    kills = [(int(k.split("@")[0]), float(k.split("@")[1])) for k in args.kill or ["1@14"]]
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in range(args.runs):
            r = one_run(Path(args.file), Path(tmp), f"failover-{n}", kills, args)
            results.append(r)
            if not args.json:
                for f in r["failovers"]:
                    figures = ", ".join(f"{k} {f[k]}" for k in FIELDS)
                    print(f"run {n}: {f['lost']} -> {f['elected']}: {figures}", flush=True)
    medians = []
    for i in range(len(kills)):
        row: dict[str, Any] = {"kill": args.kill[i] if args.kill else "1@14"}
        for k in FIELDS:
            values = [
                r["failovers"][i][k]
                for r in results
                if len(r["failovers"]) > i and r["failovers"][i][k] is not None
            ]
            row[k] = statistics.median(values) if values else None
            row[f"{k}_n"] = len(values)
        medians.append(row)
    if args.json:
        print(json.dumps({"runs": results, "medians": medians}, indent=2))
    else:
        for row in medians:
            print(f"median over {args.runs} runs: {json.dumps(row)}")


if __name__ == "__main__":
    main()
