"""Forgeries against a running realtime mesh (issue 10), from a Zenoh client of its router:
each is refused and counted by the node it was aimed at, or bounded, and the run survives.

* commands with ``vel = 1.7e308`` and with tick 2^40 (raw msgpack: the constructor refuses
  them), with tick 2^31 - 1 (valid on the wire, far outside the plant's window), and with
  ``v = omega = 100`` inside the window (the plant saturates them to the robot's limits);
* states and poses with tick 2^40 and 2^31 - 1;
* rosters with an absurd version or effective tick, then a real robot joining (its roster
  must still be followed), then a flood of join requests (what the robots and the plant
  took for the phantoms must be released when they are abandoned); a ``gcf-mesh view``
  attached all along must follow the supervisor's membership as the robots do, and measure
  what the supervisor measured.

One mesh per scenario (module-scoped), several tests reading what it did.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import os
import re
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest

from gcf_mesh import keys
from gcf_mesh.laws import load_scenario
from gcf_mesh.membership import encode_members
from gcf_mesh.messages import (
    JoinRequest,
    LinkReport,
    PlantPose,
    RobotState,
    Roster,
    VelocityCommand,
    decode,
    encode,
)
from gcf_mesh.recording.reader import read_recording
from gcf_mesh.scenario import Scenario
from gcf_mesh.transport.zenoh_transport import ZenohTransport
from tests.foxglove_client import Collector
from tests.integration.conftest import (
    Up,
    group_alive,
    launch_up,
    run_started,
    scenario_file,
    sleep_until,
)

pytestmark = pytest.mark.integration

N = 20  # copies of each forgery
FAR = 2**31 - 1  # the largest tick the wire carries: valid, and far outside any window


def _launch(tmp: Path, scenario: Path, run: str) -> Up:
    return launch_up(tmp / "runs", scenario, f"{run}-{os.getpid()}")


def _end(proc: subprocess.Popen[str]) -> None:
    """Make sure ``proc``'s whole process group is gone."""
    if proc.poll() is None:
        proc.kill()
        with contextlib.suppress(subprocess.TimeoutExpired):
            proc.communicate(timeout=10)
    deadline = time.time() + 5.0
    while group_alive(proc.pid) and time.time() < deadline:
        time.sleep(0.05)
    for pipe in (proc.stdout, proc.stderr):
        if pipe is not None:
            with contextlib.suppress(OSError, ValueError):
                pipe.close()
    if group_alive(proc.pid):
        os.killpg(proc.pid, signal.SIGKILL)
        raise AssertionError(f"processes left behind in group {proc.pid}")


class Reports:
    """Every node's newest :class:`LinkReport`, heard directly (not through the supervisor)."""

    def __init__(self, transport: ZenohTransport, run: str) -> None:
        self.latest: dict[str, LinkReport] = {}
        transport.subscribe(keys.link_stats_all(run), self._on)

    def _on(self, key: str, payload: bytes) -> None:
        with contextlib.suppress(ValueError):
            report = decode(payload, LinkReport)
            old = self.latest.get(report.node)
            if old is None or report.ticks >= old.ticks:
                self.latest[report.node] = report

    def count(self, node: str, what: str) -> int:
        report = self.latest.get(node)
        return 0 if report is None else int(getattr(report, what))


def _raw(msg: object, **changes: object) -> bytes:
    """A valid message's msgpack map with fields replaced (values the constructor refuses)."""
    payload = msgpack.unpackb(encode(msg))  # type: ignore[arg-type]
    payload.update(changes)
    data: bytes = msgpack.packb(payload, use_bin_type=True)
    return data


def _tick_now(start_wall: float, s: Scenario) -> int:
    return math.floor((time.time() - start_wall) * s.clock.time_scale / s.dt)


def _state(j: int, tick: int, s: Scenario) -> RobotState:
    x, y = s.slots[j]
    return RobotState(
        robot_id=j,
        seq=1,
        tick=tick,
        stamp=0.0,
        wall=time.time(),
        pose=(x + 10.0, y + 10.0, 1.0),
        inputs=(2.0, 2.0),
        reference=(x + 10.0, y + 10.0),
        formation=(1.0, 2.0, 2.0),
        slot=(0.0, 0.0),
        stale_neighbours=0,
    )


# --- Commands, states and poses (Fig. 9, six robots) --------------------------------------


@pytest.fixture(scope="module")
def forged(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    tmp = tmp_path_factory.mktemp("forgeries")
    path = scenario_file(
        tmp,
        "fig09_triangle.yaml",
        "forged",
        time={"duration": 40.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    s = load_scenario(path)
    u = _launch(tmp, path, "forged")
    try:
        mesh = u.mesh()
        run = mesh["run"]
        client = ZenohTransport.connect([mesh["endpoint"]])
        try:
            reports = Reports(client, run)
            start_wall = run_started(u)
            sleep_until(start_wall + 2.0)  # 4 s of run time: converging
            cmd4 = client.publisher(keys.robot_cmd(run, 4), command=True)
            cmd5 = client.publisher(keys.robot_cmd(run, 5), command=True)
            state2 = client.publisher(keys.robot_state(run, 2), command=True)
            pose3 = client.publisher(keys.plant_pose(run, 3), command=True)
            for n in range(N):
                tick = _tick_now(start_wall, s)
                wall = time.time()
                cmd = VelocityCommand(
                    robot_id=4, seq=n, tick=tick, stamp=tick * s.dt, wall=wall, v=0.0, omega=0.0
                )
                cmd4.put(_raw(cmd, vel=1.7e308))  # the plant died of it
                cmd4.put(_raw(cmd, tick=2**40))  # robot 4 drove it for the rest of the run
                cmd5.put(encode(dataclasses.replace(cmd, robot_id=5, tick=FAR)))
                # Inside the window, at the robot's limits and beyond: saturated.
                ahead = tick + 2
                cmd5.put(
                    encode(
                        VelocityCommand(
                            robot_id=5,
                            seq=n,
                            tick=ahead,
                            stamp=ahead * s.dt,
                            wall=wall,
                            v=100.0,
                            omega=100.0,
                        )
                    )
                )
                state2.put(_raw(_state(2, tick, s), tick=2**40))  # followers chased it
                state2.put(encode(_state(2, FAR, s)))
                pose = PlantPose(
                    robot_id=3,
                    seq=n,
                    tick=tick,
                    stamp=tick * s.dt,
                    wall=wall,
                    pose=(50.0, 50.0, 0.0),
                )
                pose3.put(_raw(pose, tick=2**40))
                pose3.put(encode(dataclasses.replace(pose, tick=FAR)))
                time.sleep(0.05)
            rc, summary, err = u.finish()
        finally:
            client.close()
        yield {"rc": rc, "summary": summary, "err": err, "reports": reports, "s": s, "u": u}
    finally:
        _end(u.proc)


def test_the_run_survives_and_converges(forged: dict[str, Any]) -> None:
    rc, summary, err = forged["rc"], forged["summary"], forged["err"]
    assert rc == 0, err
    assert summary is not None and summary["converged"], summary and summary["events"]
    assert summary["lost"] == []
    assert not [e for e in summary["events"] if e["event"] in ("plant_lost", "robot_lost")]
    logs = forged["u"].run_dir / "logs"
    for log in logs.glob("*.log"):
        assert "Traceback" not in log.read_text(), log.name


def test_the_forged_robots_did_not_fly_off(forged: dict[str, Any]) -> None:
    summary, s = forged["summary"], forged["s"]
    assert summary is not None
    topics = {f"/robot_{i}/pose" for i in (1, 3, 4, 5)}
    rec = read_recording(summary["recording"], topics=topics).messages
    lead = {m["tick"]: (m["x"], m["y"]) for m in rec["/robot_1/pose"]}
    for rid in (3, 4, 5):
        robot = s.robots[s.index(rid)]
        poses = sorted(rec[f"/robot_{rid}/pose"], key=lambda m: m["tick"])
        assert len(poses) > 100, rid
        t = np.array([m["t"] for m in poses])
        xy = np.array([(m["x"], m["y"]) for m in poses])
        # The plant saturated every command: never faster than the robot's own limits
        # (its centre moves at sqrt(v^2 + (d omega)^2), Eq. 19).
        speed = np.hypot(*np.diff(xy, axis=0).T) / np.diff(t)
        top = math.hypot(robot.v_max, s.d * robot.omega_max)
        assert speed.max() <= top * (1 + 1e-6), (rid, speed.max(), top)
        # And it stayed with the formation.
        gap = [
            math.dist(p, lead[m["tick"]])
            for m, p in zip(poses, xy, strict=True)
            if m["tick"] in lead
        ]
        assert max(gap) < 20.0, (rid, max(gap))
        final = summary["robots"][str(rid)]["error"]
        assert final is not None and abs(final) <= s.tolerance, (rid, final)


def test_every_forgery_is_counted_by_the_node_it_was_aimed_at(forged: dict[str, Any]) -> None:
    r: Reports = forged["reports"]
    # Commands: 2N malformed (vel 1.7e308, tick 2^40), N out of window (tick 2^31 - 1).
    assert r.count("plant", "malformed") >= 2 * N
    assert r.count("plant", "out_of_window") >= N
    # Robot 3's pose: N malformed (tick 2^40), N out of window.
    assert r.count("robot-3", "malformed") >= N
    assert r.count("robot-3", "out_of_window") >= N
    # Robot 2's state, at every robot that hears it (all but the leader), likewise.
    for rid in (3, 4, 5, 6):
        node = f"robot-{rid}"
        extra = N if rid == 3 else 0  # robot 3 also dropped its forged poses
        assert r.count(node, "malformed") >= N + extra, node
        assert r.count(node, "out_of_window") >= N + extra, node
    # The leader hears nobody's state and had no pose forged: nothing to count.
    assert r.count("robot-1", "malformed") == 0 and r.count("robot-1", "out_of_window") == 0
    summary = forged["summary"]
    assert summary["malformed"] >= 2 * N + N + 4 * N
    for name in ("plant", "robot-3"):
        assert summary["nodes"][name]["malformed"] >= 2 * N, name


def test_the_summary_counts_what_each_node_dropped_out_of_window(forged: dict[str, Any]) -> None:
    nodes = forged["summary"]["nodes"]
    assert nodes["plant"]["out_of_window"] >= N
    assert nodes["robot-3"]["out_of_window"] >= 2 * N


# --- Rosters and joins (Fig. 12, nine robots in three groups) ---------------------------


def _threads(pid: int) -> int:
    return len(os.listdir(f"/proc/{pid}/task"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _spawn(*args: str) -> subprocess.Popen[str]:
    """``gcf-mesh ARGS`` in a session of its own."""
    return subprocess.Popen(
        [sys.executable, "-m", "gcf_mesh", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


@pytest.fixture(scope="module")
def membership(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    tmp = tmp_path_factory.mktemp("membership")
    path = scenario_file(
        tmp,
        "fig12_grouped.yaml",
        "rosters",
        time={"duration": 42.0},
        clock={"mode": "realtime", "time_scale": 1.0},
    )
    s = load_scenario(path)
    u = _launch(tmp, path, "rosters")
    joiner: subprocess.Popen[str] | None = None
    viewer: subprocess.Popen[str] | None = None
    collector: Collector | None = None
    try:
        mesh = u.mesh()
        run, endpoint = mesh["run"], mesh["endpoint"]
        # A viewer attached from the start (it waits for the first roster), read by a
        # Foxglove client that takes every e_f, a newcomer's too.
        port = _free_port()
        viewer = _spawn("view", run, "--connect", endpoint, "--foxglove", f"127.0.0.1:{port}")
        collector = Collector(f"ws://127.0.0.1:{port}", lambda topic: topic.endswith("/e_f"))
        collector.start()
        client = ZenohTransport.connect([endpoint])
        try:
            reports = Reports(client, run)
            start_wall = run_started(u)
            collector.wait_for_messages(timeout=40)  # the viewer measures before the forgeries
            sleep_until(start_wall + 2.0)
            # Rosters no supervisor sends: the current membership under an absurd version
            # (it would lock out every later roster), one effective at 2^31 - 1, and one
            # effective at 2^40 (raw msgpack: more than the wire carries).
            roster = client.publisher(keys.roster(run), command=True)
            for n in range(10):
                for version, tick in ((2**40 + n, 0), (2**41 + n, FAR), (2**42 + n, 0)):
                    msg = Roster(
                        version=version,
                        effective_tick=tick,
                        start_wall=start_wall,
                        time_scale=1.0,
                        scenario=s.text,
                        members=encode_members(s),
                        replies={},
                    )
                    roster.put(_raw(msg, effective_tick=2**40) if version >= 2**42 else encode(msg))
                time.sleep(0.05)
            # A real robot joins: every node must follow the supervisor's roster for it.
            joiner = _spawn("robot", "--connect", mesh["join_endpoints"][0], "--run", run)
            sleep_until(start_wall + 12.0)  # joined and settled; phantoms next
            pids = {
                name: pid
                for name, pid in mesh["pids"].items()
                if name.startswith(("robot", "plant"))
            }
            pids["joined"] = joiner.pid
            before = {name: _threads(pid) for name, pid in pids.items()}
            for n in range(100):  # 100 phantoms at 20 a second, none of which ever comes
                nonce = f"phantom{n}"
                flood = client.publisher(keys.join(run, nonce), command=True)
                flood.put(encode(JoinRequest(nonce=nonce, wall=time.time(), started=0.0, want={})))
                time.sleep(0.05)
            time.sleep(1.0)  # the last admissions apply
            during = {name: _threads(pid) for name, pid in pids.items()}
            # Each admission is abandoned 5.5 s after it was made (the supervisor's side).
            time.sleep(12.0)
            after = {name: _threads(pid) for name, pid in pids.items()}
            rc, summary, err = u.finish()
        finally:
            client.close()
        _, view_err = viewer.communicate(timeout=30)  # it ends with the run
        collector.join(10.0)
        yield {
            "rc": rc,
            "summary": summary,
            "err": err,
            "reports": reports,
            "before": before,
            "during": during,
            "after": after,
            "s": s,
            "view": {"rc": viewer.returncode, "err": view_err, "got": collector.messages()},
        }
    finally:
        if collector is not None:
            collector.stop()
        for proc in (joiner, viewer):
            if proc is not None:
                _end(proc)
        _end(u.proc)


def test_absurd_rosters_do_not_lock_out_the_supervisor(membership: dict[str, Any]) -> None:
    rc, summary, err = membership["rc"], membership["summary"], membership["err"]
    assert rc == 0, err
    assert summary is not None and summary["converged"], summary and summary["events"]
    # The robot that joined after the forged rosters was followed by the plant and its
    # neighbours: it reached its slot.
    (rid,) = [int(r) for r in summary["joins"]]
    assert summary["joins"][str(rid)]["in_formation_t"] is not None, summary["joins"]
    assert rid in summary["members"]
    # The roster effective at 2^31 - 1 was dropped and counted by every node.
    r: Reports = membership["reports"]
    for node in ["plant", *(f"robot-{i}" for i in membership["s"].ids)]:
        assert r.count(node, "out_of_window") >= 10, node


def test_phantoms_leave_nothing_behind_in_the_robots_and_the_plant(
    membership: dict[str, Any],
) -> None:
    summary = membership["summary"]
    assert summary is not None
    abandoned = [e for e in summary["events"] if e["event"] == "join_abandoned"]
    assert abandoned, "the supervisor admitted no phantom: nothing was tested"
    before, during, after = membership["before"], membership["during"], membership["after"]
    # An admission that never shows up is never planned in (docs/joining.md): no robot and
    # not the plant subscribes to a phantom (a thread per subscription and watch), not while
    # it is pending, not after it was abandoned. (Before that rule they did, then let go.)
    for phase, threads in (("during", during), ("after", after)):
        grew = {n: (before[n], threads[n]) for n in before if threads[n] > before[n] + 2}
        assert not grew, (phase, grew)


def test_a_viewer_follows_the_supervisors_membership_through_the_forgeries(
    membership: dict[str, Any],
) -> None:
    view, summary = membership["view"], membership["summary"]
    assert summary is not None
    assert view["rc"] == 0 and "the run ended" in view["err"], view["err"]
    # It followed the supervisor's later changes (the join after the forged 2^40 version,
    # the phantoms' admissions and abandonments): from the settled run on (12 s), its e_f
    # is the supervisor's, tick for tick, for every robot, the newcomer's too.
    (rid,) = [int(r) for r in summary["joins"]]
    rec = read_recording(summary["recording"], topics={"/robot_*/e_f"}).messages
    recorded = {
        (topic, m["tick"]): m["e_f"]
        for topic, messages in rec.items()
        if topic.endswith("/e_f")
        for m in messages
        if m["t"] >= 12.0
    }
    got: dict[tuple[str, int], float] = {}
    for m in view["got"]:
        doc = m.json()
        if (m.topic, doc["tick"]) in recorded:
            got[m.topic, doc["tick"]] = doc["e_f"]
    assert len([k for k in got if k[0] == f"/robot_{rid}/e_f"]) > 100, sorted({k[0] for k in got})
    assert {k[0] for k in got} == {k[0] for k in recorded}
    assert len(got) > 0.9 * len(recorded), (len(got), len(recorded))
    wrong = {k: (v, recorded[k]) for k, v in got.items() if abs(v - recorded[k]) > 1e-9}
    assert not wrong, sorted(wrong.items())[:5]
    # It dropped and counted what the robots did: the rosters effective at 2^31 - 1 (out
    # of window) and at 2^40 (malformed).
    found = re.findall(r"dropped (\d+) malformed, (\d+) out of window", view["err"])
    assert found, view["err"]
    malformed, out_of_window = (int(n) for n in found[-1])
    assert malformed >= 10 and out_of_window >= 10, found[-1]
