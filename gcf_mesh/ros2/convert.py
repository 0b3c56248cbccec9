"""What a run is in ROS 2 terms: the topics, frames and message fields of the bridge
(``gcf-mesh ros2``) and of the rosbag2 (``analyze --rosbag2``), as plain data.

One source for both: every function here maps recording or wire values to the fields of a
ROS 2 message as nested dicts and lists (``{"header": {"stamp": {"sec": 1, "nanosec": 0},
...}}``). The live bridge turns them into rclpy messages (:mod:`gcf_mesh.ros2.bridge`), the
bag writer into rosbags messages (:mod:`gcf_mesh.ros2.rosbag`). Nothing here imports rclpy
or rosbags.

Conventions (``docs/ros2.md``):

* Time is the run's simulation time ``t`` [s] from its start (tick ``k`` is at ``k * dt``):
  every header stamp, ``/clock`` and the bag's timestamps, so that a ``use_sim_time`` node
  follows a lockstep run at its own pace, and a bag plays back at the run's speed.
* Topics live under a namespace of the run (:func:`namespace`): ``NS/robot_<id>/odom``
  (``nav_msgs/msg/Odometry``), ``NS/robot_<id>/e_f`` (``std_msgs/msg/Float64``, followers
  only), ``NS/formation`` (``visualization_msgs/msg/MarkerArray``); events go to ``/rosout``
  (``rcl_interfaces/msg/Log``), the run's time to ``/clock`` (``rosgraph_msgs/msg/Clock``).
* Frames: poses are in a fixed world frame (``map`` unless told otherwise); each robot's
  odometry names ``robot_<id>`` as its child frame. No tf is published (there is no
  ``tf2_msgs`` wheel); rviz2 draws odometry and markers in the world frame directly.
* Odometry's pose is the plant's pose (the point the formation law steers, ``z = 0``, yaw
  ``theta``); its twist, in the child frame, is the robot's command in force, the newest
  one of an earlier tick (:class:`CommandHistory`: the plant integrated it to reach the
  pose; the live bridge holds a pose until the command of the tick before has come, or a
  few more poses have, and starts a robot's odometry with the first pose whose command in
  force it heard: one that came after it was subscribed, or tick 0's, which has none).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import Any

__all__ = [
    "CLOCK",
    "CLOCK_TYPE",
    "EVENT_LEVELS",
    "FLOAT64",
    "LOG",
    "LOG_TYPE",
    "MARKER_ARRAY",
    "ODOMETRY",
    "ROSOUT",
    "WORLD_FRAME",
    "CommandHistory",
    "clock",
    "event_line",
    "formation_error",
    "formation_markers",
    "log",
    "logger_name",
    "markers_topic",
    "membership_line",
    "namespace",
    "nanoseconds",
    "odometry",
    "robot_frame",
    "robot_topic",
    "time_msg",
]

Fields = dict[str, Any]
"""A ROS 2 message as its fields: nested dicts, lists of dicts, numbers and strings."""

ODOMETRY = "nav_msgs/msg/Odometry"
FLOAT64 = "std_msgs/msg/Float64"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
LOG_TYPE = "rcl_interfaces/msg/Log"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
LOG = ROSOUT = "/rosout"
CLOCK = "/clock"
WORLD_FRAME = "map"
"""The default fixed frame: rviz2's default ``Fixed Frame``."""

# rcl_interfaces/msg/Log levels.
DEBUG, INFO, WARN, ERROR, FATAL = 10, 20, 30, 40, 50
EVENT_LEVELS = {"formation_lost": WARN, "robot_silent": WARN, "robot_lost": WARN}
"""Events logged above ``INFO`` (every other event is ``INFO``)."""

# visualization_msgs/msg/Marker types and actions.
ARROW, SPHERE, LINE_LIST, TEXT_VIEW_FACING = 0, 2, 5, 9
ADD, DELETEALL = 0, 3

LEADER_COLOUR = {"r": 0.9, "g": 0.3, "b": 0.1, "a": 1.0}  # as the Foxglove scene draws them
ROBOT_COLOUR = {"r": 0.1, "g": 0.5, "b": 0.9, "a": 1.0}
SLOT_COLOUR = {"r": 0.2, "g": 0.8, "b": 0.2, "a": 0.5}
LINK_COLOUR = {"r": 0.5, "g": 0.5, "b": 0.5, "a": 0.6}

_NOT_A_NAME = re.compile(r"[^A-Za-z0-9_]")


def namespace(run: str) -> str:
    """The ROS 2 namespace of run ``run``: ``/`` and its name with every character a ROS
    name may not hold (``-``, ``.``) made ``_``, and ``run_`` before a leading digit
    (``fig09-20261225T0600-42`` -> ``/fig09_20261225T0600_42``)."""
    name = _NOT_A_NAME.sub("_", run) or "run"
    return "/" + ("run_" + name if name[0].isdigit() else name)


def robot_topic(ns: str, robot_id: int, leaf: str) -> str:
    """``NS/robot_<id>/<leaf>`` (``leaf``: ``odom`` or ``e_f``)."""
    return f"{ns.rstrip('/')}/robot_{robot_id}/{leaf}"


def markers_topic(ns: str) -> str:
    """``NS/formation``: the slots, robots and links as a ``MarkerArray``."""
    return f"{ns.rstrip('/')}/formation"


def robot_frame(robot_id: int) -> str:
    """A robot's child frame: ``robot_<id>`` (the recording's ``/tf`` names the same)."""
    return f"robot_{robot_id}"


def logger_name(ns: str) -> str:
    """The ``name`` of the bridge's log messages: ``gcf_mesh.`` and the namespace."""
    return "gcf_mesh." + ns.strip("/").replace("/", ".")


def time_msg(t: float) -> Fields:
    """``builtin_interfaces/msg/Time`` of ``t`` [s] (rounded to the nanosecond; a negative
    or non-finite ``t`` is 0: the run's time starts at 0)."""
    ns = round(t * 1e9) if math.isfinite(t) and t > 0 else 0
    sec, nanosec = divmod(ns, 1_000_000_000)
    return {"sec": sec, "nanosec": nanosec}


def nanoseconds(t: float) -> int:
    """``t`` [s] as the integer nanoseconds of :func:`time_msg` (a bag's timestamps)."""
    stamp = time_msg(t)
    return int(stamp["sec"]) * 1_000_000_000 + int(stamp["nanosec"])


def _quat_z(theta: float) -> Fields:
    return {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2.0), "w": math.cos(theta / 2.0)}


def _pose(x: float, y: float, theta: float = 0.0) -> Fields:
    return {"position": {"x": x, "y": y, "z": 0.0}, "orientation": _quat_z(theta)}


def odometry(
    t: float,
    robot_id: int,
    pose: Sequence[float],
    twist: Sequence[float],
    frame: str = WORLD_FRAME,
) -> Fields:
    """``nav_msgs/msg/Odometry`` of robot ``robot_id`` at run time ``t`` [s]: ``pose``
    ``(x [m], y [m], theta [rad])`` in ``frame``, ``twist`` ``(v [m/s], omega [rad/s])``
    in the robot's frame. Covariances stay zero (the plant's pose is exact)."""
    x, y, theta = (float(p) for p in pose)
    v, omega = (float(u) for u in twist)
    return {
        "header": {"stamp": time_msg(t), "frame_id": frame},
        "child_frame_id": robot_frame(robot_id),
        "pose": {"pose": _pose(x, y, theta)},
        "twist": {
            "twist": {
                "linear": {"x": v, "y": 0.0, "z": 0.0},
                "angular": {"x": 0.0, "y": 0.0, "z": omega},
            }
        },
    }


def formation_error(e_f: float) -> Fields:
    """``std_msgs/msg/Float64`` of a follower's formation error ``e_f`` [m] (Eq. 32)."""
    return {"data": float(e_f)}


def clock(t: float) -> Fields:
    """``rosgraph_msgs/msg/Clock`` of run time ``t`` [s]."""
    return {"clock": time_msg(t)}


def event_line(
    kind: str, robot_id: int | None = None, detail: dict[str, Any] | None = None
) -> tuple[int, str]:
    """An event's log level and text: the words the recording's ``/rosout`` has
    (``"robot_silent robot 3"``), and the token of a node that is not a robot
    (``"gone plant"``, where the recording says ``"gone"``)."""
    words = kind + (f" robot {robot_id}" if robot_id is not None else "")
    token = (detail or {}).get("token")
    if robot_id is None and isinstance(token, str):
        words += f" {token}"
    return EVENT_LEVELS.get(kind, WARN if "lost" in kind else INFO), words


def membership_line(kind: str, robot_id: int) -> tuple[int, str]:
    """A join's or leave's log level and text (as the recording's ``/rosout`` has them),
    e.g. ``(20, "robot 7 joined")``."""
    return INFO, f"robot {robot_id} {'joined' if kind == 'join' else 'left'}"


def log(t: float, level: int, text: str, name: str) -> Fields:
    """``rcl_interfaces/msg/Log`` of ``text`` at run time ``t`` [s]."""
    return {
        "stamp": time_msg(t),
        "level": level,
        "name": name,
        "msg": text,
        "file": "",
        "function": "",
        "line": 0,
    }


def _marker(
    t: float, frame: str, ns: str, mid: int, kind: int, pose: Fields, **fields: Any
) -> Fields:
    return {
        "header": {"stamp": time_msg(t), "frame_id": frame},
        "ns": ns,
        "id": mid,
        "type": kind,
        "action": ADD,
        "pose": pose,
        **fields,
    }


def formation_markers(
    t: float,
    ids: Sequence[int],
    poses: Any,
    targets: Any,
    leader: int | None,
    edges: Sequence[tuple[int, int]],
    frame: str = WORLD_FRAME,
) -> Fields:
    """``visualization_msgs/msg/MarkerArray`` of one measured tick at run time ``t`` [s]:
    a ``DELETEALL`` (a robot that left leaves no marker behind), then per member (``ids``,
    ``N``) an arrow at its pose (``poses`` ``(3, N)`` [m, m, rad]; the path ``leader`` in
    orange), a sphere at its slot (``targets`` ``(2, N)`` [m]) and its id as text, and the
    topology's links (``edges``, ``(heard, hearer)`` ids) as one line list. Marker ids are
    robot ids, in the namespaces ``robots``, ``slots``, ``labels`` and ``links``."""
    header = {"stamp": time_msg(t), "frame_id": frame}
    # Every field a default would not give alike: rclpy's quaternion is (0, 0, 0, 1),
    # rosbags' all zero.
    clear = {"header": header, "ns": "", "id": 0, "action": DELETEALL, "pose": _pose(0.0, 0.0)}
    markers: list[Fields] = [clear]
    where: dict[int, tuple[float, float]] = {}
    for n, rid in enumerate(ids):
        x, y, theta = float(poses[0][n]), float(poses[1][n]), float(poses[2][n])
        where[rid] = (x, y)
        colour = LEADER_COLOUR if rid == leader else ROBOT_COLOUR
        markers += [
            _marker(t, frame, "robots", rid, ARROW, _pose(x, y, theta),
                    scale={"x": 0.5, "y": 0.08, "z": 0.08}, color=colour),
            _marker(t, frame, "slots", rid, SPHERE,
                    _pose(float(targets[0][n]), float(targets[1][n])),
                    scale={"x": 0.2, "y": 0.2, "z": 0.05}, color=SLOT_COLOUR),
            _marker(t, frame, "labels", rid, TEXT_VIEW_FACING,
                    {"position": {"x": x, "y": y, "z": 0.4}, "orientation": _quat_z(0.0)},
                    scale={"x": 0.0, "y": 0.0, "z": 0.3}, color=colour, text=str(rid)),
        ]  # fmt: skip
    points = [
        {"x": px, "y": py, "z": 0.0}
        for j, i in edges
        if j in where and i in where
        for px, py in (where[j], where[i])
    ]
    markers.append(
        _marker(t, frame, "links", 0, LINE_LIST, _pose(0.0, 0.0),
                scale={"x": 0.02, "y": 0.0, "z": 0.0}, color=LINK_COLOUR, points=points)
    )  # fmt: skip
    return {"markers": markers}


class CommandHistory:
    """A robot's newest commands by tick, to give the odometry of tick ``k`` the twist the
    plant integrated to reach it: the newest command of a tick before ``k`` (zero before
    any). Holds at most ``kept`` ticks (the newest)."""

    def __init__(self, kept: int = 64) -> None:
        self.kept = kept
        self._by_tick: dict[int, tuple[float, float]] = {}

    def add(self, tick: int, v: float, omega: float) -> None:
        """The command ``(v [m/s], omega [rad/s])`` of ``tick``."""
        self._by_tick[tick] = (float(v), float(omega))
        if len(self._by_tick) > self.kept:
            del self._by_tick[min(self._by_tick)]

    def has(self, tick: int) -> bool:
        """Whether the command of ``tick`` is held."""
        return tick in self._by_tick

    def newest_before(self, tick: int) -> tuple[float, float] | None:
        """``(v, omega)`` of the newest command of a tick before ``tick``, or None."""
        earlier = [k for k in self._by_tick if k < tick]
        return self._by_tick[max(earlier)] if earlier else None

    def before(self, tick: int) -> tuple[float, float]:
        """``(v, omega)`` of the newest command of a tick before ``tick``, else zeros (a
        robot not yet commanded stands still)."""
        return self.newest_before(tick) or (0.0, 0.0)
