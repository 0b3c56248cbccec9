"""The ROS 2 conversion (``gcf_mesh.ros2.convert``), its two builders (rclpy for the live
bridge, rosbags for the bag) and the bridge's sink, without any DDS traffic; and the
commands without rclpy, in subprocesses where it cannot be imported."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcf_mesh.ros2 import ROS2_MISSING
from gcf_mesh.ros2 import convert as cv

# rclpy's message type support imports lark, which imports the deprecated sre_parse.
pytestmark = pytest.mark.filterwarnings("ignore:module 'sre_.*' is deprecated:DeprecationWarning")

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_a_run_name_becomes_a_ros_namespace() -> None:
    assert cv.namespace("fig09-triangle-20261225T060000-42") == "/fig09_triangle_20261225T060000_42"
    assert cv.namespace("9lives.a") == "/run_9lives_a"
    assert cv.robot_topic("/r", 3, "odom") == "/r/robot_3/odom"
    assert cv.markers_topic("/r/") == "/r/formation"
    assert cv.logger_name("/lab/r1") == "gcf_mesh.lab.r1"


def test_time_is_the_runs_time_to_the_nanosecond_and_never_negative() -> None:
    assert cv.time_msg(1.25) == {"sec": 1, "nanosec": 250_000_000}
    assert cv.time_msg(0.05 * 3) == {"sec": 0, "nanosec": 150_000_000}
    assert cv.time_msg(-1.0) == cv.time_msg(math.nan) == {"sec": 0, "nanosec": 0}
    assert cv.nanoseconds(2.5) == 2_500_000_000


def test_odometry_carries_the_pose_in_the_world_frame_and_the_twist_in_the_robots() -> None:
    odom = cv.odometry(1.5, 4, (1.0, -2.0, math.pi / 2), (0.5, -0.25), "world")
    assert odom["header"] == {"stamp": {"sec": 1, "nanosec": 500_000_000}, "frame_id": "world"}
    assert odom["child_frame_id"] == "robot_4"
    pose = odom["pose"]["pose"]
    assert pose["position"] == {"x": 1.0, "y": -2.0, "z": 0.0}
    q = pose["orientation"]
    assert math.atan2(2 * q["w"] * q["z"], 1 - 2 * q["z"] ** 2) == pytest.approx(math.pi / 2)
    assert odom["twist"]["twist"]["linear"]["x"] == 0.5
    assert odom["twist"]["twist"]["angular"]["z"] == -0.25


def test_the_twist_is_the_newest_command_of_an_earlier_tick() -> None:
    h = cv.CommandHistory(kept=3)
    assert h.before(5) == (0.0, 0.0)
    h.add(4, 1.0, 0.1)
    h.add(5, 2.0, 0.2)  # came before the pose of tick 5: not yet in force
    assert h.before(5) == (1.0, 0.1)
    assert h.before(6) == (2.0, 0.2)
    for k in (6, 7, 8):
        h.add(k, float(k), 0.0)
    assert h.before(5) == (0.0, 0.0)  # only the newest 3 ticks are kept
    assert h.before(9) == (8.0, 0.0)


def _row_markers() -> dict[str, Any]:
    poses = np.array([[0.0, 1.0, 2.0], [0.0, 1.0, -1.0], [0.0, 0.5, 1.0]])
    targets = np.array([[0.0, 1.1, 2.1], [0.0, 0.9, -1.1]])
    return cv.formation_markers(2.0, (1, 2, 5), poses, targets, 1, [(1, 2), (2, 5), (9, 1)])


def test_the_markers_clear_then_draw_every_member_its_slot_and_the_links() -> None:
    markers = _row_markers()["markers"]
    assert markers[0]["action"] == 3  # DELETEALL: a robot that left leaves nothing
    by_ns: dict[str, list[dict[str, Any]]] = {}
    for m in markers[1:]:
        by_ns.setdefault(m["ns"], []).append(m)
    assert {ns: sorted(m["id"] for m in ms) for ns, ms in by_ns.items()} == {
        "robots": [1, 2, 5], "slots": [1, 2, 5], "labels": [1, 2, 5], "links": [0],
    }  # fmt: skip
    slot5 = next(m for m in by_ns["slots"] if m["id"] == 5)
    assert slot5["pose"]["position"] == {"x": 2.1, "y": -1.1, "z": 0.0}
    (links,) = by_ns["links"]
    assert links["type"] == 5 and len(links["points"]) == 4  # an edge to a non-member is left out
    assert links["points"][:2] == [{"x": 0.0, "y": 0.0, "z": 0.0}, {"x": 1.0, "y": 1.0, "z": 0.0}]
    leader = next(m for m in by_ns["robots"] if m["id"] == 1)
    assert leader["color"] == cv.LEADER_COLOUR


def test_events_are_logs_with_the_recordings_words() -> None:
    assert cv.event_line("converged") == (cv.INFO, "converged")
    assert cv.event_line("robot_silent", 3) == (cv.WARN, "robot_silent robot 3")
    assert cv.event_line("formation_lost") == (cv.WARN, "formation_lost")
    assert cv.event_line("gone", None, {"token": "plant"}) == (cv.INFO, "gone plant")
    assert cv.event_line("alive", 2, {"token": "robot/2"}) == (cv.INFO, "alive robot 2")
    assert cv.membership_line("join", 7) == (cv.INFO, "robot 7 joined")
    log = cv.log(3.0, cv.INFO, "converged", "gcf_mesh.r")
    assert log["stamp"] == {"sec": 3, "nanosec": 0} and log["msg"] == "converged"


def _every_message() -> list[tuple[str, dict[str, Any]]]:
    return [
        (cv.ODOMETRY, cv.odometry(1.05, 2, (1.0, 2.0, 0.3), (0.5, 0.1))),
        (cv.FLOAT64, cv.formation_error(0.125)),
        (cv.MARKER_ARRAY, _row_markers()),
        (cv.LOG_TYPE, cv.log(0.5, cv.WARN, "formation_lost", "gcf_mesh.r")),
        (cv.CLOCK_TYPE, cv.clock(12.35)),
    ]


def test_the_live_bridge_and_the_bag_serialise_the_same_fields_to_the_same_message() -> None:
    """One source: rclpy's message of the fields (the bridge) and rosbags' (the bag) read
    back to the same message on either side (the bytes differ only in CDR's padding, which
    Fast CDR leaves as it finds it)."""
    pytest.importorskip("rclpy")
    from rclpy.serialization import deserialize_message, serialize_message

    from gcf_mesh.ros2.bridge import fill, message_class
    from gcf_mesh.ros2.rosbag import _typestore, build

    store = _typestore()
    for msgtype, fields in _every_message():
        cls = message_class(msgtype)
        live = serialize_message(fill(cls(), fields))
        bag = bytes(store.serialize_cdr(build(store, msgtype, fields), msgtype))
        assert len(bag) == len(live), msgtype
        ours = deserialize_message(live, cls)  # float32 fields as the wire holds them
        assert deserialize_message(bag, cls) == ours, msgtype
        again = bytes(store.serialize_cdr(store.deserialize_cdr(live, msgtype), msgtype))
        assert deserialize_message(again, cls) == ours, msgtype
    odom = deserialize_message(
        bytes(store.serialize_cdr(build(store, cv.ODOMETRY, _every_message()[0][1]), cv.ODOMETRY)),
        message_class(cv.ODOMETRY),
    )
    assert (odom.pose.pose.position.x, odom.twist.twist.angular.z) == (1.0, 0.1)
    assert (odom.header.stamp.sec, odom.header.stamp.nanosec) == (1, 50_000_000)


class _FakeNode:
    """What the sink asks of an rclpy node: publishers made and destroyed."""

    def __init__(self) -> None:
        self.live: dict[str, list[Any]] = {}
        self.destroyed: list[str] = []

    def create_publisher(self, cls: Any, topic: str, qos: Any) -> Any:
        node = self

        class Pub:
            def publish(self, msg: Any) -> None:
                node.live[topic].append(msg)

        pub = Pub()
        pub.topic = topic  # type: ignore[attr-defined]
        self.live[topic] = []
        return pub

    def destroy_publisher(self, pub: Any) -> None:
        self.destroyed.append(pub.topic)
        del self.live[pub.topic]


def test_a_members_publishers_come_with_its_first_pose_and_go_when_it_leaves() -> None:
    pytest.importorskip("rclpy")
    from gcf_mesh.messages import PlantPose, VelocityCommand
    from gcf_mesh.ros2.bridge import HOLD, RosSink

    node = _FakeNode()
    sink = RosSink(node, "/r", "map", 0.05, max_robots=2)
    assert set(node.live) == {"/r/formation", "/clock", "/rosout"}

    def pose(rid: int, tick: int) -> PlantPose:
        return PlantPose(rid, tick, tick, tick * 0.05, 1.0, (float(rid), 0.0, 0.0))

    sink.cmd(VelocityCommand(1, 0, 3, 0.15, 1.0, 0.5, 0.1), 1.0)  # before its first pose
    sink.pose(pose(1, 4), 1.0)
    sink.pose(pose(1, 5), 1.0)  # the command of tick 4 has not come: held ...
    assert len(node.live["/r/robot_1/odom"]) == 1
    sink.cmd(VelocityCommand(1, 1, 4, 0.2, 1.0, 0.7, 0.2), 1.0)  # ... until it comes
    sink.pose(pose(2, 5), 1.0)  # no command of robot 2 heard: held ...
    sink.pose(pose(3, 5), 1.0)  # a third robot: beyond max_robots
    assert {t for t in node.live if "robot" in t} == {
        "/r/robot_1/odom", "/r/robot_1/e_f", "/r/robot_2/odom", "/r/robot_2/e_f",
    }  # fmt: skip
    assert sink.refused == 1
    first, second = node.live["/r/robot_1/odom"]
    assert first.twist.twist.linear.x == 0.5 and second.twist.twist.linear.x == 0.7
    for tick in range(6, 5 + HOLD):
        sink.pose(pose(2, tick), 1.0)  # ... HOLD poses of it ...
    assert node.live["/r/robot_2/odom"] == [] and sink.untwisted == 0
    sink.pose(pose(2, 5 + HOLD), 1.0)  # ... and then the oldest goes: its twist is unknown
    assert node.live["/r/robot_2/odom"] == [] and sink.untwisted == 1
    sink.cmd(VelocityCommand(2, 0, 5, 0.25, 1.0, 0.3, 0.0), 1.0)  # tick 6's has come
    assert [m.twist.twist.linear.x for m in node.live["/r/robot_2/odom"]] == [0.3]
    clock = [round(_seconds(c.clock) / 0.05) for c in node.live["/clock"]]
    assert clock == list(range(4, 5 + HOLD + 1))  # each new tick once
    sink.membership("leave", 2, 20, 3, {}, 1.0)
    assert "/r/robot_2/odom" not in node.live and "/r/robot_2/e_f" in node.destroyed
    assert node.live["/rosout"][-1].msg == "robot 2 left"
    assert _seconds(node.live["/rosout"][-1].stamp) == pytest.approx(1.0)
    sink.pose(pose(2, 19), 1.0)  # a late pose of before its leave: no publishers again
    assert "/r/robot_2/odom" not in node.live
    sink.pose(pose(3, 21), 1.0)  # room again
    assert "/r/robot_3/odom" in node.live
    assert _seconds(node.live["/clock"][-1].clock) == pytest.approx(1.05)


def _seconds(stamp: Any) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


_NO_RCLPY = "import sys; sys.modules['rclpy'] = None; from gcf_mesh.cli import main; "


def _without_rclpy(*argv: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    code = _NO_RCLPY + f"sys.argv = ['gcf-mesh', *{list(argv)!r}]; main()"
    return subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=cwd
    )


def test_without_rclpy_ros2_and_up_ros2_say_how_to_get_it_and_start_nothing(
    tmp_path: Path,
) -> None:
    done = _without_rclpy("ros2", "somerun", "--connect", "tcp/127.0.0.1:9", cwd=tmp_path)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [f"gcf-mesh: error: {ROS2_MISSING}"]
    scenario = CONFIGS / "fig09_triangle.yaml"
    runs = tmp_path / "runs"
    done = _without_rclpy(
        "up", str(scenario), "--ros2", "--headless", "--runs-dir", str(runs), cwd=tmp_path
    )
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip().splitlines() == [f"gcf-mesh: error: {ROS2_MISSING}"]
    assert not runs.exists()  # no process started, no run folder made


def test_nothing_but_the_ros2_package_imports_rclpy(tmp_path: Path) -> None:
    code = (
        "import sys; from gcf_mesh.cli import main; sys.argv = ['gcf-mesh', 'sim', "
        f"{str(CONFIGS / 'fig09_triangle.yaml')!r}]\n"
        "try:\n    main()\nexcept SystemExit:\n    pass\n"
        "assert 'rclpy' not in sys.modules, 'rclpy imported'\n"
        "assert 'rosbags' not in sys.modules, 'rosbags imported'\n"
        "print('CLEAN', file=sys.stderr)"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=tmp_path
    )
    assert done.returncode == 0 and "CLEAN" in done.stderr, done.stderr
    assert "converged" in done.stdout, done.stdout  # the run was simulated
    for path in sorted((Path(__file__).resolve().parents[2] / "gcf_mesh").rglob("*.py")):
        if "ros2" in path.relative_to(path.parents[1]).parts[:2]:
            continue
        text = path.read_text()
        assert "import rclpy" not in text and "from rclpy" not in text, path


def test_the_rviz2_config_shows_the_bridges_topics_in_its_frame() -> None:
    import yaml

    path = Path(__file__).resolve().parents[2] / "deploy" / "ros2" / "gcf-mesh.rviz"
    config = yaml.safe_load(path.read_text())
    manager = config["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == cv.WORLD_FRAME
    topics = {d["Topic"]["Value"]: d["Class"] for d in manager["Displays"] if "Topic" in d}
    assert topics.pop(cv.markers_topic("/gcf")) == "rviz_default_plugins/MarkerArray"
    assert topics == {
        cv.robot_topic("/gcf", i, "odom"): "rviz_default_plugins/Odometry" for i in range(1, 9)
    }
    markers = next(d for d in manager["Displays"] if d["Name"] == "formation")
    assert markers["Topic"]["Durability Policy"] == "Transient Local"  # as it is published
    assert set(markers["Namespaces"]) == {"robots", "slots", "labels", "links"}
