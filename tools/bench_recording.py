"""Recorder throughput and ``analyze`` read speed.

Usage: ``.venv/bin/python tools/bench_recording.py [--messages 1000000]``

* recorder: messages per second through :class:`gcf_mesh.recording.recorder.Recorder` (the
  supervisor's code path: JSON encoding, MCAP chunking with zstd, 1 s flushes), a realistic
  mix of poses, states and commands of 10 robots; every message read back (no drops).
  Target: >= 20,000 messages/s.
* analyze: wall time of ``analyze_file`` (read, decode and recompute the formation) on a file
  of ``--messages`` messages. Target: 1,000,000 messages in <= 20 s.
* ``--live``: the recorder's throughput with a Foxglove live view
  (:class:`gcf_mesh.recording.live.LiveView`, ``up --foxglove``) beside it, side by side in
  one run: no live view; a live view nobody watches; one client of Foxglove's WebSocket
  protocol subscribed to every channel and reading (the app); one subscribed that never
  reads (a stuck app: the SDK drops its oldest messages, the recorder must not wait).
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import tempfile
import time
from pathlib import Path
from typing import Any

from gcf_mesh.analysis.analyze import analyze_file
from gcf_mesh.generate import generated_scenario
from gcf_mesh.laws import LAWS
from gcf_mesh.messages import PlantPose, RobotState, VelocityCommand
from gcf_mesh.recording.live import Address, LiveView
from gcf_mesh.recording.reader import read_recording
from gcf_mesh.recording.recorder import Recorder

CHANNELS = 10 * 3 + 9 + 2  # pose, state, cmd of 10 robots, e_f of 9 (not the leader), /tf, /scene


def _client(url: str, reads: bool, frames: Any, stop: Any) -> None:
    """A client of Foxglove's WebSocket protocol (its own process, as the app is):
    subscribes to every channel advertised; counts message frames in ``frames``, or
    (``reads`` False) stops reading once subscribed to all."""
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    with connect(url, subprotocols=["foxglove.sdk.v1"]) as ws:  # type: ignore[list-item]
        subscribed = 0
        while not stop.is_set():
            try:
                frame = ws.recv(timeout=0.1)
            except TimeoutError:
                continue
            except ConnectionClosed:  # the recorder closed, and the server with it
                return
            if isinstance(frame, bytes):
                frames.value += 1
                continue
            doc = json.loads(frame)
            if doc.get("op") == "advertise":
                subs = [{"id": ch["id"], "channelId": ch["id"]} for ch in doc["channels"]]
                ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
                subscribed += len(subs)
                if not reads and subscribed >= CHANNELS:
                    stop.wait()  # stuck: never reads again


def live_costs(messages: int) -> None:
    """Recorder throughput without and with a live view, side by side."""
    spawn = multiprocessing.get_context("spawn")
    cases = [("no live view", None), ("live, no client", "none"), ("live, 1 client reading",
             "reads"), ("live, 1 client stuck", "stuck")]  # fmt: skip
    with tempfile.TemporaryDirectory() as tmp:
        base = None
        for label, client in cases:
            live = LiveView(Address("127.0.0.1", 0), "bench") if client else None
            frames, stop = spawn.Value("l", 0, lock=False), spawn.Event()
            proc = None
            if live is not None and client != "none":
                proc = spawn.Process(
                    target=_client, args=(live.address.url, client == "reads", frames, stop)
                )
                proc.start()
                time.sleep(2.0)  # connected before the first message
            written, spent = write_run(Path(tmp) / "live.mcap", messages, live)
            stop.set()  # (closing the recorder closed the live view)
            if proc is not None:
                proc.join()
            rate = written / spent
            base = base or rate
            got = f", the client got {frames.value:,}" if proc is not None else ""
            print(f"{label:>24}: {rate:>9,.0f} msg/s ({rate / base:.2f} x){got}")


def write_run(path: Path, messages: int, live: LiveView | None = None) -> tuple[int, float]:
    """Record about ``messages`` messages of a 10-robot run (to ``live`` too, if given);
    returns (written, seconds spent inside the recorder)."""
    s = generated_scenario(10, duration=1.0)
    rec = Recorder(path, s, "bench", live=live)
    meter = LAWS["gcf"].meter(s, True)
    poses = s.start_poses()
    written, spent, tick = 0, 0.0, 0
    while written < messages:
        wall = 1.0e9 + tick * s.dt
        t = tick * s.dt
        t0 = time.perf_counter()
        for n, rid in enumerate(s.ids):
            x, y, th = (float(v) for v in poses[:, n])
            pose = PlantPose(
                robot_id=rid, seq=tick, tick=tick, stamp=t, wall=wall, pose=(x + 0.01 * tick, y, th)
            )
            rec.pose(pose, wall)
            rec.cmd(
                VelocityCommand(
                    robot_id=rid, seq=tick, tick=tick, stamp=t, wall=wall, v=1.0, omega=0.1
                ),
                wall,
            )
            rec.state(
                RobotState(
                    robot_id=rid,
                    seq=tick,
                    tick=tick,
                    stamp=t,
                    wall=wall,
                    pose=pose.pose,
                    inputs=(1.0, 0.1),
                    reference=(x, y),
                    formation=(th, 1.0, 0.1),
                    slot=(0.0, 0.0),
                    stale_neighbours=0,
                ),
                wall,
            )
            meter.add_pose(tick, rid, pose.pose)
            if rid == s.path_leader:
                meter.add_leader_cmd(tick, 1.0, 0.1)
        for row in meter.pop_ready():
            rec.tick(row, wall)
        spent += time.perf_counter() - t0
        written = sum(rec.counts.values())
        tick += 1
    t0 = time.perf_counter()
    rec.summary(
        {
            "ticks": len(meter.times),
            "last_tick": meter.next_tick - 1,
            "convergence_time": meter.convergence()[1],
        },
        2e9,
    )
    rec.close()
    spent += time.perf_counter() - t0
    return sum(rec.counts.values()), spent


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--messages", type=int, default=1_000_000)
    parser.add_argument("--live", action="store_true", help="the live view's cost (only)")
    args = parser.parse_args()
    if args.live:
        live_costs(args.messages)
        return 0
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        written, spent = write_run(path, args.messages)
        read = sum(read_recording(path, topics=set()).counts.values())
        print(
            f"recorder: {written} messages in {spent:.2f} s = {written / spent:,.0f} msg/s; "
            f"read back {read} (dropped {written - read}); file "
            f"{path.stat().st_size / 1e6:.1f} MB"
        )
        t0 = time.perf_counter()
        report = analyze_file(path).report()
        took = time.perf_counter() - t0
        print(f"analyze: {written} messages in {took:.2f} s ({report['ticks']} ticks measured)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
