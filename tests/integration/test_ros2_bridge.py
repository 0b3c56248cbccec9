"""ROS 2 sees every run: a real ``gcf-mesh up --users --ros2`` (lockstep: deterministic, and
it may run nice), the bridge it starts and a ``gcf-mesh ros2`` bridge of an operator's
from outside, each its own process, and a ROS 2 subscriber process (``tests.ros2_collect``)
that keeps every message they publish; checked against the run's own recording read back
by the project's reader. Then the same recording as a rosbag2, written without rclpy, read
back with rosbags and deserialised by rclpy.

Every ROS 2 process gets the test's ``ros_env`` (discovery on this host, a domain of its own).
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import pytest

from gcf_mesh import keys
from gcf_mesh.recording.reader import read_recording
from gcf_mesh.ros2 import convert as cv
from tests.integration.conftest import DEADLINE_FREE, scenario_file, wait_for

pytestmark = [
    pytest.mark.integration,
    # rclpy's message type support imports lark, which imports the deprecated sre_parse.
    pytest.mark.filterwarnings("ignore:module 'sre_.*' is deprecated:DeprecationWarning"),
]

ROBOTS = range(1, 7)
OPERATOR_NS = "/lab/operator"


def _lines(proc: Any) -> list[str]:
    """``proc``'s stderr lines, growing as a thread reads them."""
    lines: list[str] = []

    def read() -> None:
        for line in proc.stderr:
            lines.append(line.rstrip("\n"))

    threading.Thread(target=read, daemon=True).start()
    return lines


def _last_own(lines: list[str]) -> str:
    """The last line a gcf-mesh process wrote itself, not Zenoh's log (which logs errors it
    recovers from, such as "Remote resource 2 not found" as a session closes)."""
    own = [line for line in lines if "zenoh::" not in line]
    return own[-1] if own else ""


def _topics(ns: str) -> list[str]:
    specs = [f"{cv.robot_topic(ns, i, 'odom')}={cv.ODOMETRY}" for i in ROBOTS]
    specs += [f"{cv.robot_topic(ns, i, 'e_f')}={cv.FLOAT64}" for i in ROBOTS]
    return [*specs, f"{cv.markers_topic(ns)}={cv.MARKER_ARRAY}=latched"]


def _collected(path: Path) -> dict[str, list[Any]]:
    """The collector's messages, deserialised with rclpy, by topic."""
    from rclpy.serialization import deserialize_message

    from gcf_mesh.ros2.bridge import message_class

    types = {cv.CLOCK: cv.CLOCK_TYPE, cv.ROSOUT: cv.LOG_TYPE}
    out: dict[str, list[Any]] = defaultdict(list)
    for line in path.read_text().splitlines():
        topic, data = line.split("\t")
        msgtype = types.get(topic) or (
            cv.ODOMETRY if topic.endswith("/odom")
            else cv.FLOAT64 if topic.endswith("/e_f")
            else cv.MARKER_ARRAY
        )  # fmt: skip
        out[topic].append(deserialize_message(bytes.fromhex(data), message_class(msgtype)))
    return out


def _seconds(stamp: Any) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def _yaw(q: Any) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


class Recorded:
    """The recording's poses, commands and errors, as the test compares them."""

    def __init__(self, path: str) -> None:
        rec = read_recording(path)
        self.rec = rec
        self.poses: dict[tuple[int, int], dict[str, Any]] = {}
        self.cmds: dict[tuple[int, int], tuple[float, float]] = {}
        self.e_f: dict[int, list[float]] = {}
        for i in ROBOTS:
            for m in rec.messages.get(f"/robot_{i}/pose", []):
                self.poses[(i, m["tick"])] = m
            for m in rec.messages.get(f"/robot_{i}/cmd", []):
                self.cmds[(i, m["tick"])] = (m["v"], m["omega"])
            self.e_f[i] = [m["e_f"] for m in rec.messages.get(f"/robot_{i}/e_f", [])]
        self.times = sorted({m["t"] for m in self.poses.values()})

    def twist(self, rid: int, tick: int) -> tuple[float, float]:
        """The command in force at ``tick``: the newest of an earlier tick (lockstep: the
        plant integrated exactly the one of ``tick - 1``)."""
        return next(
            (self.cmds[(rid, k)] for k in range(tick - 1, -1, -1) if (rid, k) in self.cmds),
            (0.0, 0.0),
        )


def assert_odometry_is_the_recordings(
    odom: dict[str, list[Any]], ns: str, r: Recorded, dt: float
) -> int:
    """Every odometry message on ``ns`` is the recorded pose of its tick (found by its
    stamp, the run's time) with the command in force as its twist; returns how many."""
    checked = 0
    for rid in ROBOTS:
        msgs = odom[cv.robot_topic(ns, rid, "odom")]
        assert len(msgs) >= 20, (ns, rid, len(msgs))
        for msg in msgs:
            t = _seconds(msg.header.stamp)
            tick = round(t / dt)
            pose = r.poses[(rid, tick)]
            assert cv.time_msg(pose["t"]) == {
                "sec": msg.header.stamp.sec, "nanosec": msg.header.stamp.nanosec,
            }  # fmt: skip
            assert (msg.header.frame_id, msg.child_frame_id) == ("map", f"robot_{rid}")
            p = msg.pose.pose
            assert (p.position.x, p.position.y, p.position.z) == (pose["x"], pose["y"], 0.0)
            assert _yaw(p.orientation) == pytest.approx(pose["theta"], abs=1e-9)
            assert (msg.twist.twist.linear.x, msg.twist.twist.angular.z) == r.twist(rid, tick)
            checked += 1
    return checked


def test_ros2_sees_a_users_run_live_and_as_a_rosbag2_with_the_recordings_values(
    robots: Any, ros_env: dict[str, str], tmp_path: Path
) -> None:
    users = tmp_path / "users.txt"
    users.write_text("operator-ros:s3cret-ros\n")
    password, wrong = tmp_path / "pw", tmp_path / "wrong"
    password.write_text("s3cret-ros\n")
    wrong.write_text("not-it\n")
    scenario = scenario_file(
        tmp_path, "fig09_triangle.yaml", "ros", time={"duration": 25.0},
        clock={"mode": "lockstep"},
    )  # fmt: skip
    run = f"ros2-{os.getpid()}"
    ns = cv.namespace(run)
    assert ns == f"/ros2_{os.getpid()}"
    out = tmp_path / "collected.txt"
    collector = subprocess.Popen(
        [sys.executable, "-m", "tests.ros2_collect", str(out), *_topics(ns),
         *_topics(OPERATOR_NS), f"{cv.CLOCK}={cv.CLOCK_TYPE}",
         f"{cv.ROSOUT}={cv.LOG_TYPE}=latched"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ros_env,
        start_new_session=True, cwd=Path(__file__).resolve().parents[2],
    )  # fmt: skip
    forger: Forger | None = None
    try:
        assert collector.stdout is not None and collector.stdout.readline().strip() == "READY"
        u = robots(
            str(scenario), "--users", str(users), "--ros2", "--headless", "--json",
            "--runs-dir", str(tmp_path / "runs"), "--run", run,
            command="up", prefix=DEADLINE_FREE, env=ros_env,
        )  # fmt: skip
        mesh_file = tmp_path / "runs" / run / "mesh.json"
        wait_for(mesh_file.exists, 60, "mesh.json")
        mesh = wait_for(lambda: _json(mesh_file), 10, "mesh.json to be whole")
        endpoint = mesh["join_endpoints"][0]
        forger = Forger(mesh_file.parent / "auth" / "mesh-client.json", endpoint, run)
        assert "ros2" in mesh["pids"]  # the bridge is one more process of the run
        login = ("--user", "operator-ros", "--password-file")
        bridge = robots(
            run, "--connect", endpoint, *login, str(password), "--namespace", OPERATOR_NS,
            command="ros2", env=ros_env,
        )  # fmt: skip
        refused = robots(
            run, "--connect", endpoint, *login, str(wrong), "--timeout", "5",
            command="ros2", env=ros_env,
        )  # fmt: skip
        quitter = robots(
            run, "--connect", endpoint, *login, str(password), "--namespace", "/lab/quitter",
            command="ros2", env=ros_env,
        )  # fmt: skip
        bridge_err, quitter_err = _lines(bridge), _lines(quitter)
        wait_for(lambda: any("bridging run" in ln for ln in bridge_err), 60, "the bridge")
        wait_for(lambda: any("bridging run" in ln for ln in quitter_err), 60, "the quitter")
        # Garbage on the run's keys, with the mesh's own credentials: dropped and counted.
        forger.forge(25)
        forger.close()
        assert u.poll() is None, "the run ended before the forgery: it proves nothing"
        quitter.send_signal(signal.SIGINT)  # Ctrl-C: it ends at once and cleanly, run unmoved
        wait_for(lambda: quitter.poll() is not None, 20, "the quitter to end on Ctrl-C")
        assert quitter.returncode == 130, quitter_err
        time.sleep(0.2)  # its last lines
        assert _last_own(quitter_err).endswith("(interrupted)"), quitter_err
        up_out, up_err = u.communicate(timeout=240)
        assert u.returncode == 0, up_err
        summary = json.loads(up_out)
        wait_for(lambda: bridge.poll() is not None, 30, "the bridge to end with the run")
        assert bridge.returncode == 0, bridge_err
        _, refused_err = refused.communicate(timeout=30)
        assert refused.returncode == 3 and "refused the session" in refused_err, refused_err
    finally:
        if forger is not None:
            forger.close()  # (idempotent)
        time.sleep(0.5)  # what is still on its way to the collector
        collector.send_signal(signal.SIGTERM)
        _, collector_err = collector.communicate(timeout=30)
    assert collector.returncode == 0, collector_err
    up_log = (tmp_path / "runs" / run / "logs" / "ros2.log").read_text().splitlines()
    # Each ended with the run, counting the forgeries.
    for last in (_last_own(bridge_err), _last_own(up_log)):
        assert last.endswith("the run ended"), (bridge_err, up_log)
        malformed = int(last.split(" dropped ", 1)[1].split(" malformed")[0])
        # Of 25 forged poses and 25 forged commands, what reached it, each counted once and
        # none published (its odometry is the recording's, below). How many reach a bridge
        # is the network's: 0 to 50 (see Forger); the count itself is the viewer's inbox's,
        # unit-tested (tests/unit/test_viewer.py, tests/unit/test_runtime.py).
        assert 0 <= malformed <= 50, last

    dt = 0.05
    recorded = Recorded(summary["recording"])
    got = _collected(out)
    checked = {
        space: assert_odometry_is_the_recordings(got, space, recorded, dt)
        for space in (ns, OPERATOR_NS)
    }
    assert min(checked.values()) >= 6 * 100, checked  # most of the run's 501 ticks
    for space in (ns, OPERATOR_NS):
        # e_f: the supervisor's own figures (the same meter, the same poses).
        for rid in ROBOTS[1:]:
            live = [m.data for m in got[cv.robot_topic(space, rid, "e_f")]]
            assert len(live) >= 100 and set(live) <= set(recorded.e_f[rid]), (space, rid)
        assert not got[cv.robot_topic(space, 1, "e_f")]  # the path leader has no error
        markers = got[cv.markers_topic(space)]
        assert len(markers) >= 100
        for array in markers:
            first, *rest = array.markers
            assert first.action == 3  # DELETEALL
            ids = defaultdict(set)
            for m in rest:
                ids[m.ns].add(m.id)
                assert m.header.frame_id == "map"
            assert ids["robots"] == ids["slots"] == ids["labels"] == set(ROBOTS), ids
            (links,) = (m for m in rest if m.ns == "links")
            assert len(links.points) >= 2 * 5  # the topology spans the six robots
    # /clock: the run's time, tick by tick, from both bridges (one /clock topic).
    clock = [_seconds(c.clock) for c in got[cv.CLOCK]]
    assert len(clock) >= 2 * 100
    assert set(clock) <= {_seconds_of(t) for t in recorded.times}
    assert max(clock) == pytest.approx(summary["t_end"], abs=dt)
    # Events as logs, from each bridge's logger.
    logs = defaultdict(list)
    for log in got[cv.ROSOUT]:
        logs[log.name].append(log.msg)
    for space in (ns, OPERATOR_NS):
        texts = logs[cv.logger_name(space)]
        assert "stopped" in texts and "converged" in texts, texts
        assert any(t.startswith("alive robot") for t in texts), texts

    _check_rosbag2(summary["recording"], tmp_path / "bag", recorded, got, ns, dt)


def _seconds_of(t: float) -> float:
    stamp = cv.time_msg(t)
    return float(stamp["sec"]) + 1e-9 * float(stamp["nanosec"])


def _json(path: Path) -> dict[str, Any] | None:
    try:
        return dict(json.loads(path.read_text()))
    except ValueError:
        return None


class Forger:
    """A session with the mesh's own credentials that sends garbage on the run's keys.

    Opened as soon as the router is up, long before it forges, and it forges over 2.5 s:
    its puts reached the mesh's nodes every time, the bridges not always (sent at once by a
    session a second old, neither bridge counted any, 3 runs of 3; spread, by a session
    just opened, 12 of 50 at one bridge in a CI run; spread, by this session, the
    operator's bridge 50 and up's bridge 42, twice on a quiet machine, and one bridge 0 in
    a CI run). Not understood: docs/testing.md."""

    def __init__(self, credentials: Path, endpoint: str, run: str) -> None:
        from gcf_mesh.transport.zenoh_transport import ZenohTransport

        self.session = ZenohTransport.connect([endpoint], json.loads(credentials.read_text()))
        self.poses = self.session.publisher(keys.plant_pose(run, 2), command=True)
        self.cmds = self.session.publisher(keys.robot_cmd(run, 3), command=True)

    def forge(self, count: int) -> None:
        """``count`` malformed poses and as many malformed commands, over ``count / 10`` s."""
        # Until the router has told this session who subscribes: puts before reach nobody.
        wait_for(lambda: self.poses.matched() and self.cmds.matched(), 60, "subscribers")
        for n in range(count):
            self.poses.put(b"\xc1 not msgpack" + bytes([n]))
            self.cmds.put(b"\x93\x01")  # msgpack, not a command
            time.sleep(0.1)

    def close(self) -> None:
        self.session.close()


def _check_rosbag2(
    recording: str, bag: Path, r: Recorded, live: dict[str, list[Any]], ns: str, dt: float
) -> None:
    """``analyze --rosbag2`` (in a process that cannot import rclpy) writes the bridge's
    topics; rosbags reads them back and rclpy deserialises each to the recording's values,
    and to the live bridge's messages of the same ticks."""
    from rclpy.serialization import deserialize_message
    from rosbags.highlevel import AnyReader

    from gcf_mesh.ros2.bridge import message_class

    code = (
        "import sys; sys.modules['rclpy'] = None; from gcf_mesh.cli import main; "
        f"sys.argv = ['gcf-mesh', 'analyze', {recording!r}, '--rosbag2', {str(bag)!r}]; main()"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert f"rosbag2: {bag}:" in done.stdout, done.stdout
    again = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120
    )
    assert again.returncode == 2 and "--rosbag2" in again.stderr and "exists" in again.stderr
    assert len(again.stderr.strip().splitlines()) == 1, again.stderr
    assert (bag / "metadata.yaml").is_file() and list(bag.glob("*.mcap"))
    by_topic: dict[str, list[tuple[int, Any]]] = defaultdict(list)
    with AnyReader([bag]) as reader:
        assert reader.duration > 0
        for conn, timestamp, raw in reader.messages():
            msg = deserialize_message(bytes(raw), message_class(conn.msgtype))
            by_topic[conn.topic].append((timestamp, msg))
    for rid in ROBOTS:
        odom = by_topic[cv.robot_topic(ns, rid, "odom")]
        assert len(odom) == sum(1 for (i, _) in r.poses if i == rid)  # every recorded pose
        for timestamp, msg in odom:
            tick = round(_seconds(msg.header.stamp) / dt)
            pose = r.poses[(rid, tick)]
            assert timestamp == cv.nanoseconds(pose["t"])  # the bag's time is the run's
            p = msg.pose.pose
            assert (p.position.x, p.position.y) == (pose["x"], pose["y"])
            assert _yaw(p.orientation) == pytest.approx(pose["theta"], abs=1e-9)
            assert (msg.twist.twist.linear.x, msg.twist.twist.angular.z) == r.twist(rid, tick)
        # The live bridge's odometry of a tick is the bag's of that tick.
        bagged = {(m.header.stamp.sec, m.header.stamp.nanosec): m for _, m in odom}
        for msg in live[cv.robot_topic(ns, rid, "odom")]:
            assert bagged[(msg.header.stamp.sec, msg.header.stamp.nanosec)] == msg
        if rid != 1:
            e_f = [m.data for _, m in by_topic[cv.robot_topic(ns, rid, "e_f")]]
            assert e_f == r.e_f[rid]  # the supervisor's figures, tick by tick
    clock = [_seconds(m.clock) for _, m in by_topic[cv.CLOCK]]
    assert clock == [_seconds_of(t) for t in r.times]
    markers = by_topic[cv.markers_topic(ns)]
    assert len(markers) == len(r.e_f[2])
    assert {m.id for _, arr in markers for m in arr.markers if m.ns == "robots"} == set(ROBOTS)
    texts = [m.msg for _, m in by_topic[cv.ROSOUT]]
    events = r.rec.messages.get("/events", [])
    assert len(texts) == len(events)  # every recorded event, in time order
    assert {"alive supervisor", "started", "converged", "gone plant"} <= set(texts), texts
    converged = next(m for _, m in by_topic[cv.ROSOUT] if m.msg == "converged")
    ev = next(e for e in events if e["event"] == "converged")
    assert _seconds(converged.stamp) == _seconds_of(ev["t"])  # at the run's time it came
