"""``gcf-mesh ros2 RUN --connect EP`` (and ``up --ros2``): a running mesh seen from ROS 2.

A :class:`~gcf_mesh.nodes.viewer.Viewer` follows and measures the run exactly as
``gcf-mesh view`` does (a Zenoh client of the mesh's router, with a robot's or an
operator's credentials on a ``--users`` mesh; it publishes nothing on the mesh), and writes
what it sees to a :class:`RosSink` instead of a Foxglove view: one rclpy node,
``NS/bridge``, that publishes under the run's namespace ``NS``
(:func:`~gcf_mesh.ros2.convert.namespace`; the topics, frames and times are
:mod:`gcf_mesh.ros2.convert`'s, the rosbag2 of ``analyze --rosbag2`` has the same):

* ``NS/robot_<id>/odom`` (``nav_msgs/msg/Odometry``) for every plant pose of a member;
* ``NS/robot_<id>/e_f`` (``std_msgs/msg/Float64``) of every follower, per measured tick;
* ``NS/formation`` (``visualization_msgs/msg/MarkerArray``): robots, slots and links;
* ``/rosout`` (``rcl_interfaces/msg/Log``): what the viewer sees happen (tokens, start and
  stop, joins and leaves, convergence);
* ``/clock`` (``rosgraph_msgs/msg/Clock``): the run's time, at each new pose tick.

Members come and go: a robot's publishers are made with its first pose and destroyed when
it leaves; at most ``max_robots`` robots have them (the viewer's bound), more is refused and
counted. A malformed message on the wire is dropped and counted by the viewer's inbox.

rclpy never installs its signal handlers here: the viewer's stop flag takes SIGINT and
SIGTERM, and the node and its context are shut down on every path out. Exit codes are
``view``'s.
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from gcf_mesh.errors import EXIT_BAD_INPUT
from gcf_mesh.limits import VIEW_MAX_ROBOTS
from gcf_mesh.measurement import TickRow
from gcf_mesh.messages import LinkReport, PlantPose, RobotState, Roster, VelocityCommand
from gcf_mesh.nodes.viewer import Outlet, watch_session
from gcf_mesh.recording.recorder import topology_edges
from gcf_mesh.ros2 import Ros2Unavailable, require_rclpy
from gcf_mesh.ros2 import convert as cv
from gcf_mesh.scenario import RunSpec

__all__ = ["RosSink", "fill", "main", "message_class", "ros2_session"]

NODE_NAME = "bridge"

HOLD = 8
"""Poses of one robot that wait for their command in force, at most (ticks: a burst in
which the router delivered poses ahead of commands; a command that never comes delays the
robot's odometry by this much once)."""


def message_class(msgtype: str) -> Any:
    """The rclpy message class of ``pkg/msg/Name`` (raises :class:`Ros2Unavailable` if
    its package is not installed)."""
    package, _, name = msgtype.split("/")
    try:
        return getattr(importlib.import_module(f"{package}.msg"), name)
    except ImportError:
        raise Ros2Unavailable(f"the ROS 2 message package {package} is not installed") from None


def _element_class(type_name: str) -> Any:
    """The class of a sequence's or array's elements, from rclpy's field type string
    (``sequence<geometry_msgs/Point>``, ``geometry_msgs/Point[3]``), or None for numbers."""
    inner = type_name.removeprefix("sequence<").split(",")[0].rstrip(">").split("[")[0]
    if "/" not in inner:
        return None
    package, name = inner.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def fill(msg: Any, fields: dict[str, Any]) -> Any:
    """``msg`` (an rclpy message) with ``fields`` (:mod:`gcf_mesh.ros2.convert`) set in it;
    returns it."""
    types = msg.get_fields_and_field_types()
    for name, value in fields.items():
        if isinstance(value, dict):
            fill(getattr(msg, name), value)
        elif isinstance(value, list) and value and isinstance(value[0], dict):
            element = _element_class(types[name])
            setattr(msg, name, [fill(element(), v) for v in value])
        else:
            setattr(msg, name, value)
    return msg


def _qos(depth: int, latched: bool = False) -> Any:
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class RosSink:
    """The viewer's :class:`~gcf_mesh.nodes.viewer.Sink` that publishes to ROS 2 through
    ``node`` (an rclpy node), under namespace ``ns``, poses in ``frame``."""

    def __init__(
        self, node: Any, ns: str, frame: str, dt: float, max_robots: int = VIEW_MAX_ROBOTS
    ) -> None:
        self.node, self.ns, self.frame, self.dt = node, ns, frame, dt
        self.max_robots = max_robots
        self.classes = {
            t: message_class(t)
            for t in (cv.ODOMETRY, cv.FLOAT64, cv.MARKER_ARRAY, cv.LOG_TYPE, cv.CLOCK_TYPE)
        }
        self.robots: dict[int, tuple[Any, Any]] = {}  # id -> (odometry, e_f) publishers
        self.histories: dict[int, cv.CommandHistory] = {}
        self.left: dict[int, int] = {}  # robot -> the tick it left at (its latest leave)
        # A robot's poses whose twist, the command of the tick before, has not come yet.
        self.pending: dict[int, list[PlantPose]] = {}
        self.markers = self._publisher(cv.MARKER_ARRAY, cv.markers_topic(ns), _qos(10, True))
        self.clock = self._publisher(cv.CLOCK_TYPE, cv.CLOCK, _qos(10))
        self.rosout = self._publisher(cv.LOG_TYPE, cv.ROSOUT, _qos(1000, True))
        self.logger = cv.logger_name(ns)
        self.newest = -1.0  # run time of the newest /clock [s]
        self.published = 0
        self.refused = 0  # robots beyond max_robots
        self.untwisted = 0  # poses not published: their command in force was never heard
        self._edges: tuple[RunSpec | None, list[tuple[int, int]]] = (None, [])

    def _publisher(self, msgtype: str, topic: str, qos: Any) -> Any:
        return self.node.create_publisher(self.classes[msgtype], topic, qos)

    def _publish(self, publisher: Any, msgtype: str, fields: dict[str, Any]) -> None:
        publisher.publish(fill(self.classes[msgtype](), fields))
        self.published += 1

    def _robot(self, rid: int) -> tuple[Any, Any] | None:
        pubs = self.robots.get(rid)
        if pubs is None:
            if len(self.robots) >= self.max_robots:
                self.refused += 1
                return None
            pubs = self.robots[rid] = (
                self._publisher(cv.ODOMETRY, cv.robot_topic(self.ns, rid, "odom"), _qos(100)),
                self._publisher(cv.FLOAT64, cv.robot_topic(self.ns, rid, "e_f"), _qos(100)),
            )
        return pubs

    def _drop(self, rid: int, tick: int) -> None:
        self.left[rid] = tick
        while len(self.left) > 4 * self.max_robots:  # bounded: the oldest leaves go
            del self.left[next(iter(self.left))]
        pubs = self.robots.pop(rid, None)
        self.histories.pop(rid, None)
        self.pending.pop(rid, None)  # a robot that left: its last pose, as heard, is gone
        for pub in pubs or ():
            self.node.destroy_publisher(pub)

    def pose(self, msg: PlantPose, wall: float) -> None:
        """Odometry of ``msg`` once the command in force is known: the one of the tick
        before, which usually arrives first, but not always (another sender, another
        priority through the router). A robot's poses wait for it, in tick order, at most
        :data:`HOLD` of them: then the oldest goes with the newest command known before it
        (:class:`~gcf_mesh.ros2.convert.CommandHistory`)."""
        rid = msg.robot_id
        if msg.tick < self.left.get(rid, -1):
            return  # a late pose of a robot that left since: its publishers are gone
        if self._robot(rid) is None:
            return
        if msg.stamp > self.newest:
            self.newest = msg.stamp
            self._publish(self.clock, cv.CLOCK_TYPE, cv.clock(msg.stamp))
        self.histories.setdefault(rid, cv.CommandHistory())
        waiting = self.pending.setdefault(rid, [])
        waiting.append(msg)
        waiting.sort(key=lambda p: p.tick)
        self._release(rid)

    def _release(self, rid: int) -> None:
        """Publish robot ``rid``'s waiting poses whose command in force has come, oldest
        first, and the oldest beyond :data:`HOLD` whatever came."""
        waiting, history = self.pending.get(rid), self.histories.get(rid)
        while waiting and history is not None:
            first = waiting[0]
            if not (history.has(first.tick - 1) or first.tick == 0 or len(waiting) > HOLD):
                return
            waiting.pop(0)
            self._odometry(first, history)

    def _odometry(self, msg: PlantPose, history: cv.CommandHistory) -> None:
        pubs = self.robots.get(msg.robot_id)
        if pubs is None:
            return
        twist = history.newest_before(msg.tick)
        if twist is None and msg.tick > 0:
            self.untwisted += 1  # its command in force came before the bridge listened
            return
        odom = cv.odometry(msg.stamp, msg.robot_id, msg.pose, twist or (0.0, 0.0), self.frame)
        self._publish(pubs[0], cv.ODOMETRY, odom)

    def cmd(self, msg: VelocityCommand, wall: float) -> None:
        rid = msg.robot_id
        if rid not in self.histories and len(self.histories) >= self.max_robots:
            return  # as many robots as there may be publishers for (a robot's first pose)
        self.histories.setdefault(rid, cv.CommandHistory()).add(msg.tick, msg.v, msg.omega)
        self._release(rid)

    def state(self, msg: RobotState, wall: float) -> None:
        """Not published: the odometry and the measurement say what ROS 2 tools use."""

    def link_report(self, report: LinkReport, wall: float) -> None:
        """Not published (the recording and ``view`` have the links' statistics)."""

    def tick(self, row: TickRow, wall: float) -> None:
        for rid, e in zip(row.followers, row.e_f, strict=True):
            pubs = self.robots.get(rid)
            if pubs is not None:
                self._publish(pubs[1], cv.FLOAT64, cv.formation_error(float(e)))
        if self._edges[0] is not row.spec:
            self._edges = (row.spec, topology_edges(row.spec))
        markers = cv.formation_markers(
            row.t, row.ids, row.poses, row.targets, row.leader, self._edges[1], self.frame
        )
        self._publish(self.markers, cv.MARKER_ARRAY, markers)

    def _log(self, t: float, level: int, text: str) -> None:
        self._publish(self.rosout, cv.LOG_TYPE, cv.log(t, level, text, self.logger))

    def event(
        self,
        kind: str,
        wall: float,
        t: float | None = None,
        robot_id: int | None = None,
        detail: dict[str, Any] | None = None,
    ) -> None:
        level, text = cv.event_line(kind, robot_id, detail)
        self._log(t or 0.0, level, text)

    def membership(
        self,
        kind: str,
        robot_id: int,
        tick: int,
        version: int,
        members: dict[str, Any],
        wall: float,
        group: str | None = None,
        slot: tuple[float, float] | None = None,
    ) -> None:
        level, text = cv.membership_line(kind, robot_id)
        self._log(tick * self.dt, level, text)
        if kind == "leave":
            self._drop(robot_id, tick)

    def flush_if_due(self) -> None:
        """Nothing to flush: rclpy publishes at once."""

    def served(self) -> str:
        refused = f", {self.refused} poses of robots beyond --max-robots" if self.refused else ""
        if self.untwisted:
            refused += f", {self.untwisted} poses before a robot's first command heard"
        return (
            f"{self.published} ROS 2 messages published under {self.ns} "
            f"({len(self.robots)} robots){refused}"
        )


def open_node(ns: str) -> tuple[Any, Callable[[], None]]:
    """An rclpy node ``NS/bridge`` in a context of its own, without rclpy's signal handlers
    and without its own ``/rosout`` publisher (the sink publishes there), and how to end
    both."""
    import rclpy
    from rclpy.context import Context
    from rclpy.signals import SignalHandlerOptions

    context = Context()
    rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
    try:
        node = rclpy.create_node(
            NODE_NAME,
            namespace=ns,
            context=context,
            enable_rosout=False,
            start_parameter_services=False,
        )
    except BaseException:
        context.try_shutdown()
        raise

    def close() -> None:
        try:
            node.destroy_node()
        finally:
            context.try_shutdown()

    return node, close


def ros2_session(
    connect: list[str],
    overrides: dict[str, Any],
    run: str,
    timeout: float,
    echo: Callable[[str], None],
    ns: str | None = None,
    frame: str = cv.WORLD_FRAME,
    max_robots: int = VIEW_MAX_ROBOTS,
) -> int:
    """The whole of ``gcf-mesh ros2``: connect, wait for the run, publish it to ROS 2 under
    ``ns`` (default: the run's namespace) until it ends; report on ``echo``; return the exit
    code (``view``'s). Raises :class:`Ros2Unavailable` before connecting if rclpy or a
    message package is missing."""
    require_rclpy()
    for msgtype in (cv.ODOMETRY, cv.FLOAT64, cv.MARKER_ARRAY, cv.LOG_TYPE, cv.CLOCK_TYPE):
        message_class(msgtype)
    space = cv.namespace(run) if ns is None else ns

    def open_bridge(roster: Roster, spec: RunSpec) -> Outlet | str:
        try:
            node, close = open_node(space)
        except Exception as exc:  # rclpy's own errors (an RMW that fails to start)
            return f"ROS 2 node {space}/{NODE_NAME} could not start: {exc}"
        try:
            sink = RosSink(node, space, frame, spec.dt, max_robots)
        except BaseException:
            close()
            raise
        return Outlet(
            sink,
            f"bridging run {run} ({{robots}} robots, {{mode}}) to ROS 2 under {space} "
            f"(frame {frame}; /clock is the run's time)",
            sink.served,
            close,
        )

    return watch_session(connect, overrides, run, timeout, echo, "ros2", open_bridge, max_robots)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m gcf_mesh.ros2.bridge --run RUN --connect EP [--zenoh-config FILE]
    [--namespace NS] [--frame F] [--timeout S] [--max-robots N]``: the bridge as ``up
    --ros2`` starts it (with the mesh's own credentials); returns the exit code."""
    from gcf_mesh.nodes.runtime import die_with_parent

    parser = argparse.ArgumentParser(description="gcf-mesh ROS 2 bridge")
    parser.add_argument("--run", required=True)
    parser.add_argument("--connect", action="append", required=True)
    parser.add_argument("--zenoh-config", type=Path, default=None)
    parser.add_argument("--namespace", default=None)
    parser.add_argument("--frame", default=cv.WORLD_FRAME)
    parser.add_argument("--timeout", type=float, default=60.0)
    parser.add_argument("--max-robots", type=int, default=VIEW_MAX_ROBOTS)
    args = parser.parse_args(argv)
    die_with_parent()
    overrides: dict[str, Any] = {}
    if args.zenoh_config is not None:
        overrides = json.loads(args.zenoh_config.read_text())

    def echo(line: str) -> None:
        print(line, file=sys.stderr, flush=True)

    try:
        return ros2_session(
            args.connect,
            overrides,
            args.run,
            args.timeout,
            echo,
            args.namespace,
            args.frame,
            args.max_robots,
        )
    except Ros2Unavailable as exc:
        echo(f"gcf-mesh: error: {exc}")
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
