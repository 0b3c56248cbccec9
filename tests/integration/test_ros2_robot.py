"""ROS 2 bases that gcf-mesh did not write (``tests/ros2_base.py``: rclpy alone, its own
Euler step, its own command timeout) join a realtime mesh of simulated robots through
``gcf-mesh robot --ros2`` (real processes, real Zenoh on 127.0.0.1, real DDS kept on this
host and on a domain of the test's own: the ``ros_env`` fixture).

One mesh is checked by every assertion of the run it makes (each realtime mesh costs half a
minute): base A joins and converges into its slot; base B, placed by ``--odom-origin`` and
commanded with ``TwistStamped``, has forged odometry dropped and counted, then is SIGKILLed
(``robot_silent``; the formation goes on); adapter C is SIGKILLed (base C stops on its own
timeout; the mesh re-plans around the departure); adapter D gets a Ctrl-C (base D gets a zero
Twist, D leaves); the run ends (adapter A sends a zero Twist and exits 0). Rules and orders
of events are asserted, never latencies.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from gcf_mesh.analysis.analyze import analyze_file
from gcf_mesh.recording.reader import read_recording
from gcf_mesh.ros2.frames import point_ahead, to_world
from tests.integration.conftest import (
    assert_replays_live,
    await_join,
    group_alive,
    run_started,
    sleep_until,
    wait_for,
)

pytestmark = pytest.mark.integration
pytest.importorskip("rclpy")

BASE = Path(__file__).resolve().parents[1] / "ros2_base.py"
TOLERANCE = 0.1  # m
D = 0.05  # m
# The last change of membership comes at about t = 21 s (B planned out, then gone); the
# others re-form in up to 25 s after it (in a CI run of 45 s robot 3 was in at 44.6 s and
# robot 4 at 0.12 m): 60 s leaves the law its time.
SCENARIO = f"""\
name: ros2-join
seed: 5
time: {{dt: 0.05, physics_dt: 0.05, duration: 60.0}}
convergence: {{tolerance: {TOLERANCE}}}
d: {D}
robot_defaults: {{v_max: 1.0, omega_max: 2.0}}
robots:
  - {{id: 1, pose: [0.0, 0.0, 0.0], v_max: 0.3, omega_max: 0.2}}
  - {{id: 2, pose: [-1.0, 1.0, 0.0]}}
  - {{id: 3, pose: [-1.0, -1.0, 0.0]}}
groups:
  - {{name: a, leader: 1, members: [1, 2, 3], formation: {{shape: wedge, spacing: 1.0}}}}
leader:
  path: {{type: line, v: 0.3}}
controller:
  law: gcf
  gains: {{k_x: 1.5, k_y: 2.0, k_theta: 0.5, k_a: 0.5, k_b: 0.5}}
  max_age: 0.5
clock: {{mode: realtime, time_scale: 1.0}}
"""


class Base:
    """A running ``tests/ros2_base.py``, its JSON lines read by a thread."""

    def __init__(self, proc: subprocess.Popen[str]) -> None:
        self.proc = proc
        self.events: list[dict[str, Any]] = []

        def read() -> None:
            assert proc.stdout is not None
            for line in proc.stdout:
                with contextlib.suppress(ValueError):
                    self.events.append(json.loads(line))

        threading.Thread(target=read, daemon=True).start()

    def of(self, kind: str) -> list[dict[str, Any]]:
        return [e for e in self.events if e.get("event") == kind]


@pytest.fixture
def bases(ros_env: dict[str, str]) -> Iterator[Any]:
    """Start ``tests/ros2_base.py`` processes (in sessions of their own, on the test's ROS
    domain); each is ended, and its group checked empty, when the test ends."""
    started: list[Base] = []

    def start(*args: str) -> Base:
        proc = subprocess.Popen(
            [sys.executable, str(BASE), *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
            env=ros_env,
        )
        base = Base(proc)
        started.append(base)
        wait_for(lambda: base.of("ready") or proc.poll() is not None, 30, "the base to start")
        assert proc.poll() is None, proc.stderr.read() if proc.stderr else ""
        return base

    yield start
    leftovers = []
    for base in started:
        if base.proc.poll() is None:
            base.proc.terminate()
            try:
                base.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                base.proc.kill()
                base.proc.wait()
        deadline = time.time() + 5.0
        while group_alive(base.proc.pid) and time.time() < deadline:
            time.sleep(0.05)
        if group_alive(base.proc.pid):
            leftovers.append(base.proc.pid)
            os.killpg(base.proc.pid, signal.SIGKILL)
        for pipe in (base.proc.stdout, base.proc.stderr):
            if pipe is not None:
                with contextlib.suppress(OSError, ValueError):
                    pipe.close()
    assert not leftovers, f"base processes left behind in groups {leftovers}"


ODOM_LINE = re.compile(
    r"ros2: odometry: (\d+) received, (\d+) dropped \((\d+) non-finite, (\d+) absurd, "
    r"(\d+) out of time\); (\d+) ticks braked without fresh odometry"
)
ORIGIN_LINE = re.compile(r"odometry frame origin \(([-\d.e+]+), ([-\d.e+]+), ([-\d.e+]+)\)")


def _events(summary: dict[str, Any], robot: int) -> list[str]:
    return [e["event"] for e in summary["events"] if e.get("robot") == robot]


def test_ros2_bases_join_a_running_mesh(
    up: Any, robots: Any, bases: Any, ros_env: dict[str, str], tmp_path: Path
) -> None:
    path = tmp_path / "ros2.yaml"
    path.write_text(SCENARIO)
    u = up(path, run="ros2")
    mesh = u.mesh()
    endpoint, run = mesh["join_endpoints"][0], mesh["run"]
    base_a = bases("--ns", "/a")
    base_b = bases("--ns", "/b", "--stamped", "--forge-at", "2", "--forge", "5")
    base_c = bases("--ns", "/c")
    base_d = bases("--ns", "/d")
    t0 = run_started(u)
    common = ("--connect", endpoint, "--run", run, "--v-max", "0.8", "--omega-max", "2")
    a = robots(*common, "--id", "4", "--ros2", "/a", env=ros_env)
    origin_b = (-3.0, 2.0, 0.1)
    b = robots(
        *common,
        "--id",
        "5",
        "--ros2",
        "b",  # relative: the node's namespace makes it /b
        "--cmd-stamped",
        "--odom-origin",
        ",".join(map(str, origin_b)),
        env=ros_env,
    )
    c = robots(*common, "--id", "6", "--ros2", "/c", env=ros_env)
    d = robots(*common, "--id", "7", "--ros2", "/d", env=ros_env)
    line_a, a_err = await_join(a, "ROS 2 robot A to join")
    line_b, b_err = await_join(b, "ROS 2 robot B to join")
    line_c, _ = await_join(c, "ROS 2 robot C to join")
    line_d, d_err = await_join(d, "ROS 2 robot D to join")
    assert "as robot 4, group a" in line_a, line_a
    assert "as robot 5," in line_b and "as robot 6," in line_c, (line_b, line_c)
    assert "as robot 7," in line_d, line_d
    # D is stopped with Ctrl-C: its base gets a zero Twist (not its own timeout), D leaves.
    sleep_until(t0 + 10.0)
    assert base_d.of("timeout") == [], base_d.events
    d.send_signal(signal.SIGINT)
    assert d.wait(20) == 130, "\n".join(d_err)
    base_d.proc.terminate()
    assert base_d.proc.wait(10) == 0
    end_d = wait_for(lambda: base_d.of("end"), 10, "base D's end")[0]
    assert end_d["last_cmd"] == [0.0, 0.0] and end_d["timeouts"] == 0, end_d
    assert end_d["cmds"] > end_d["zeros"] >= 1, end_d  # it had been driven
    # C's adapter dies: its base stops itself on its command timeout, the mesh re-plans.
    sleep_until(t0 + 14.0)
    os.killpg(c.pid, signal.SIGKILL)
    wait_for(lambda: base_c.of("timeout"), 15, "base C to stop on its own timeout")
    # B's base dies: B is silent (its adapter brakes, sends no state), the formation goes on;
    # then B's adapter is told to stop and leaves cleanly.
    sleep_until(t0 + 17.0)
    assert base_b.of("forged"), base_b.events
    os.killpg(base_b.proc.pid, signal.SIGKILL)
    sleep_until(t0 + 21.0)
    b.terminate()
    assert b.wait(20) == 130, "\n".join(b_err)
    rc, summary, err = u.finish()
    assert a.wait(20) == 0, "\n".join(a_err)
    assert summary is not None, err
    events = json.dumps(summary["events"])

    # A: admitted, in formation, under tolerance in the summary and in analyze's replay.
    assert rc == 0 and summary["converged"], events
    kinds_a = _events(summary, 4)
    assert kinds_a.index("robot_joined") < kinds_a.index("robot_in_formation"), events
    assert summary["robots"]["4"]["error"] < TOLERANCE
    assert summary["robots"]["4"]["convergence_time"] is not None
    report = analyze_file(summary["recording"]).report()
    assert report["robots"]["4"]["error"] < TOLERANCE
    assert_replays_live(summary, report)
    # The poses the supervisor measured are the base's: its last odometry pose, placed in
    # the world by the origin the adapter printed, is A's final pose.
    printed = ORIGIN_LINE.search("\n".join(a_err))
    assert printed is not None, a_err
    ox, oy, oth = (float(v) for v in printed.groups())
    base_a.proc.terminate()
    assert base_a.proc.wait(10) == 0
    end = wait_for(lambda: base_a.of("end"), 10, "base A's end")[0]
    x, y, theta = end["pose"]
    world = to_world((ox, oy, oth), point_ahead((x, y, theta), D))
    final = summary["final_poses"]["4"]
    assert math.hypot(world[0] - final[0], world[1] - final[1]) < 0.05, (world, final)
    # The run stopped: A's adapter sent a zero Twist, the base's last command; the base never
    # had to stop itself.
    assert end["last_cmd"] == [0.0, 0.0] and end["zeros"] >= 1 and end["timeouts"] == 0, end
    assert "the last zero acknowledged" in a_err[-1], a_err[-1]

    # B: placed by --odom-origin (its body at the base's odometry origin, the point d ahead),
    # forged odometry dropped and counted by kind, silent once its base died, then gone.
    rec = read_recording(summary["recording"], topics={"/membership"})
    joins = [m for m in rec.messages["/membership"] if m["event"] == "join"]
    assert sorted(m["robot_id"] for m in joins) == [4, 5, 6, 7], joins
    join_b = next(m for m in joins if m["robot_id"] == 5)
    row_b = next(r for r in join_b["members"]["robots"] if r[0] == 5)
    expected_b = to_world(origin_b, point_ahead((0.0, 0.0, 0.0), D))
    assert row_b[3] == pytest.approx(list(expected_b), abs=1e-6), row_b
    assert 5 in join_b["members"]["external"], join_b["members"]
    assert joins[-1]["members"]["external"] == [4, 5, 6, 7], joins[-1]["members"]
    counts = ODOM_LINE.search("\n".join(b_err))
    assert counts is not None, b_err
    _received, dropped, nan, absurd, late, stale_ticks = map(int, counts.groups())
    assert nan == 5 and absurd == 5 and late >= 5 and dropped == nan + absurd + late
    assert stale_ticks > 0  # braked once its base was gone
    kinds_b = _events(summary, 5)
    assert kinds_b.index("robot_joined") < kinds_b.index("robot_silent"), kinds_b
    assert kinds_b.index("robot_silent") < kinds_b.index("robot_left"), kinds_b
    assert summary["robots"]["5"]["error"] is not None

    # C: lost (its token went with its process), re-planned around; its base stopped itself.
    kinds_c = _events(summary, 6)
    assert "robot_lost" in kinds_c and "robot_left" in kinds_c, kinds_c
    assert summary["members"] == [1, 2, 3, 4], summary["members"]
    kinds_d = _events(summary, 7)
    assert kinds_d.index("robot_joined") < kinds_d.index("robot_left"), kinds_d
    assert base_c.of("timeout")[0]["cmd_wall"] is not None
