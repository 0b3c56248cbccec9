"""How long ``gcf-mesh view`` takes to notice that its mesh died under it.

Usage: ``.venv/bin/python tools/bench_view_gone.py [--runs 3]``

Each run: ``gcf-mesh up`` of Fig. 9 (realtime, 300 s, on 127.0.0.1), a ``gcf-mesh view``
attached and serving one client of Foxglove's WebSocket protocol, then the whole mesh
SIGKILLed at once (``up``'s process group: router, supervisor, plant, robots). Printed: the
viewer's exit code (3: the run is gone) and the wall time from the kill to its exit, which
the viewer bounds by ``TOKEN_SILENCE`` after the last roster it heard (the supervisor's
liveliness token goes with its session) or ``RUN_SILENCE`` when nothing says so.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml
from websockets.sync.client import connect

ROOT = Path(__file__).resolve().parents[1]


def _watch(url: str, topic: str, timeout: float) -> Any:
    """A Foxglove app's connection to ``url`` (subprotocol ``foxglove.sdk.v1``), once the
    server has advertised ``topic``: retried until the viewer listens."""
    deadline = time.time() + timeout
    while True:
        try:
            ws = connect(url, subprotocols=["foxglove.sdk.v1"], open_timeout=2.0)  # type: ignore[list-item]
            break
        except OSError:
            if time.time() > deadline:
                raise
            time.sleep(0.1)
    while time.time() < deadline:
        frame = ws.recv(timeout=deadline - time.time())
        if isinstance(frame, str):
            doc = json.loads(frame)
            if doc.get("op") == "advertise" and any(c["topic"] == topic for c in doc["channels"]):
                return ws
    raise TimeoutError(f"{topic} never advertised at {url}")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def one_run(tmp: Path, n: int) -> tuple[int, float]:
    """One mesh killed under one viewer: (the viewer's exit code, seconds to its exit)."""
    data = yaml.safe_load((ROOT / "configs" / "fig09_triangle.yaml").read_text())
    data["time"]["duration"] = 300.0
    data["clock"] = {"mode": "realtime", "time_scale": 1.0}
    scenario = tmp / "gone.yaml"
    scenario.write_text(yaml.safe_dump(data, sort_keys=False))
    run = f"gone-{os.getpid()}-{n}"
    up = subprocess.Popen(
        [
            *(sys.executable, "-m", "gcf_mesh", "up", str(scenario), "--headless", "--json"),
            *("--runs-dir", str(tmp / "runs"), "--run", run),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    view: subprocess.Popen[str] | None = None
    try:
        mesh_file = tmp / "runs" / run / "mesh.json"
        while True:
            try:
                mesh = json.loads(mesh_file.read_text())
                break
            except (OSError, ValueError):
                time.sleep(0.05)
        port = _free_port()
        view = subprocess.Popen(
            [
                *(sys.executable, "-m", "gcf_mesh", "view", run, "--connect", mesh["endpoint"]),
                *("--foxglove", f"127.0.0.1:{port}"),
            ],
            stderr=subprocess.DEVNULL,
            text=True,
            start_new_session=True,
        )
        client = _watch(f"ws://127.0.0.1:{port}", "/robot_2/pose", timeout=60)
        time.sleep(1.0)
        killed = time.time()
        os.killpg(up.pid, signal.SIGKILL)
        up.wait()
        view.wait(timeout=60)
        took = time.time() - killed
        client.close()
        return view.returncode, took
    finally:
        for proc in (view, up):
            if proc is not None and proc.poll() is None:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        for n in range(args.runs):
            rc, took = one_run(Path(tmp), n)
            print(f"run {n + 1}: the viewer exited {rc} {took:.2f} s after the mesh was killed")


if __name__ == "__main__":
    main()
