"""The supervisor's CPU per robot and tick, in process, without the network.

Usage: ``.venv/bin/python tools/bench_supervisor.py [--robots 100] [--ticks 200] [--profile]``

It builds a realtime supervisor (recording on, its writer thread included) for a generated
scenario of N robots and hands it, through the very callbacks Zenoh would call, every
tick's traffic: a pose, a command and a state per robot (msgpack, as on the wire). It then
measures the ticks as the run would. The figure is process CPU time (all threads) per
robot-tick: at 20 Hz, ``N x 20 x figure`` is the supervisor's share of the cores, minus
Zenoh's own receive cost (the floor measured by ``tools/bench_runtime.py scale``).
``--profile`` prints the main thread's cProfile (the recorder's thread is not in it).
"""

from __future__ import annotations

import argparse
import cProfile
import json
import pstats
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from gcf_mesh import keys
from gcf_mesh.generate import generated_scenario
from gcf_mesh.messages import PlantPose, RobotState, VelocityCommand, encode
from gcf_mesh.nodes.runtime import StopFlag
from gcf_mesh.nodes.supervisor import Supervisor
from gcf_mesh.recording.background import BackgroundRecorder
from gcf_mesh.recording.recorder import Recorder

RUN = "bench"


class _Captured:
    """A transport that keeps the supervisor's callbacks, to be called as Zenoh would."""

    def __init__(self) -> None:
        self.callbacks: dict[str, Callable[[str, bytes], None]] = {}

    def publisher(self, key: str, *, command: bool = False) -> _Captured:
        return self

    def put(self, payload: bytes) -> None:
        pass

    def subscribe(self, key: str, callback: Callable[[str, bytes], None]) -> _Captured:
        self.callbacks[key] = callback
        return self

    def declare_token(self, key: str) -> None:
        pass

    def watch_liveliness(self, key: str, callback: object) -> _Captured:
        return self

    def close(self) -> None:
        pass


def bench(robots: int, ticks: int, profile: bool) -> dict[str, float | int]:
    s = generated_scenario(robots)
    transport = _Captured()
    with tempfile.TemporaryDirectory() as tmp:
        # Unbounded here: the traffic comes faster than real time, and every record must count.
        rec = BackgroundRecorder(Recorder(Path(tmp) / "bench.mcap", s, RUN), limit=10**9)
        sup = Supervisor(
            s, transport, RUN, StopFlag(install=False), lambda line: None, recorder=rec
        )  # type: ignore[arg-type]
        on_pose = transport.callbacks[keys.plant_all_poses(RUN)]
        on_cmd = transport.callbacks[keys.robot_all_cmds(RUN)]
        on_state = transport.callbacks[keys.robot_all_states(RUN)]
        now = time.time()
        sup.start_wall = now - ticks * s.dt  # every tick below is in the run's past
        sup.pace.start(sup.start_wall)
        sup.members.start(sup.start_wall)
        traffic = []
        for k in range(ticks):
            batch = []
            for r in s.robots:
                x, y, th = r.pose
                t = k * s.dt
                batch += [
                    (on_pose, keys.plant_pose(RUN, r.id), encode(PlantPose(
                        robot_id=r.id, seq=k, tick=k, stamp=t, wall=now, pose=(x + t, y, th)))),
                    (on_cmd, keys.robot_cmd(RUN, r.id), encode(VelocityCommand(
                        robot_id=r.id, seq=k, tick=k, stamp=t, wall=now, v=1.0, omega=0.05))),
                    (on_state, keys.robot_state(RUN, r.id), encode(RobotState(
                        robot_id=r.id, seq=k, tick=k, stamp=t, wall=now, pose=r.pose,
                        inputs=(1.0, 0.05), reference=(x, y), formation=(th, 1.0, 0.05),
                        slot=(0.0, 0.0), stale_neighbours=0))),
                ]  # fmt: skip
            traffic.append(batch)

        def run() -> None:
            for batch in traffic:
                for callback, key, payload in batch:
                    callback(key, payload)
                for key, msg, wall in sup.inbox.drain():
                    sup._handle(key, msg, wall)
                sup._measure_ready_ticks()

        cpu = time.process_time()
        if profile:
            prof = cProfile.Profile()
            prof.runcall(run)
        else:
            run()
        rec.close()  # the writer's backlog is part of the cost
        cpu = time.process_time() - cpu
        if profile:
            pstats.Stats(prof).sort_stats("tottime").print_stats(20)
        stats = rec.stats()
    return {
        "robots": robots,
        "ticks_measured": len(sup.meter.times),
        "us_per_robot_tick": 1e6 * cpu / (robots * ticks),
        "cores_at_20hz": cpu / (robots * ticks) * robots * 20.0,
        "records_written": stats["written"],
        "records_dropped": stats["dropped"],
    }


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, nargs="+", default=[20, 100])
    parser.add_argument("--ticks", type=int, default=200)
    parser.add_argument("--profile", action="store_true")
    args = parser.parse_args()
    for n in args.robots:
        print(json.dumps(bench(n, args.ticks, args.profile)), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
