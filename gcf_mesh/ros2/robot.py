"""``gcf-mesh robot --connect EP --ros2 NAMESPACE``: a ROS 2 base as a member of a running mesh.

The process runs the formation law for a body that ROS 2 moves. It joins like any joiner
(:func:`~gcf_mesh.nodes.join.join_session`: admitted, given an id, a group and a slot, in the
roster, measured, recorded, leaving and re-planned around), with three differences:

* **Its pose is the base's odometry**, not the plant's: ``NAMESPACE/odom``
  (``nav_msgs/Odometry``, sensor-data QoS: best effort) gives the axle centre in the odometry
  frame; :mod:`gcf_mesh.ros2.frames` turns it into the point ``d`` ahead (the run's ``d``) in
  the formation's world frame, whose odometry-frame origin is ``--odom-origin X,Y,THETA`` or
  else the one that puts the base where the mesh admitted it (its start pose in the roster).
  Each message is judged once as it arrives (:func:`~gcf_mesh.ros2.odometry.judge_odometry`:
  NaN, absurd or out-of-time odometry is dropped and counted, never driven on). At each tick
  the newest sample, carried to the tick's time with the last command (as a robot carries
  the plant's pose), is the pose the law runs on.
* **Its commands go to the base**: every tick, ``(v, omega)`` saturated to the robot's
  ``v_max`` and ``omega_max`` (the membership's) goes to ``NAMESPACE/cmd_vel``
  (``geometry_msgs/Twist``, or ``TwistStamped`` with ``--cmd-stamped``; reliable QoS), and as
  usual to the mesh (``gcf/<run>/robot/<id>/cmd``, recorded).
* **The plant does not integrate it.** It joins with ``external: true``; the roster marks it
  so, and each tick its fresh measured pose goes out as a
  :class:`~gcf_mesh.messages.BodyPose` (``gcf/<run>/robot/<id>/body``, under its own keys:
  access control lets only its user publish it), which the plant republishes as its pose
  (:mod:`gcf_mesh.nodes.plant`). Robots, supervisor, recording and ``analyze`` read the
  body's real poses where they always read poses.

Safety, as a robot owner expects: a zero Twist (acknowledged by the base's subscriber, or
given up after :data:`ZERO_ACK_WAIT`) when the run stops, when the robot leaves or is removed,
on Ctrl-C and SIGTERM; a zero Twist every tick while the odometry is stale (no sample newer
than ``max_age``; the robot then publishes no state either, so the supervisor reports it
``robot_silent`` and its neighbours age its last state out) and while the mesh is lost (no
roster for :data:`ROSTER_EVERY` + ``max_age``: the supervisor re-sends one every second).
A SIGKILL leaves nothing to send: the base's own command timeout (every base controller
has one) stops it, and the mesh re-plans around the robot whose
liveliness token went. Only a realtime run at ``time_scale`` 1 takes a ROS 2 robot (a body
moves in wall time): any other refuses the join, saying so (exit 3, as every refused join).

rclpy is initialised without its signal handlers (the process's own SIGINT/SIGTERM handling
stops it cleanly), in a context of its own, spun in one thread; without rclpy ``--ros2``
prints :data:`~gcf_mesh.ros2.ROS2_MISSING` and exits 2, having started nothing.
"""

from __future__ import annotations

import re
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Literal

from gcf_mesh import keys
from gcf_mesh.errors import EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_RUNTIME
from gcf_mesh.laws.base import Inputs
from gcf_mesh.limits import MAX_COORDINATE
from gcf_mesh.messages import BodyPose, PlantPose, Roster, VelocityCommand, encode
from gcf_mesh.nodes.join import Joined, join_session
from gcf_mesh.nodes.robot import RobotNode
from gcf_mesh.nodes.runtime import RunClock, StopFlag
from gcf_mesh.ros2 import Ros2Unavailable, require_rclpy
from gcf_mesh.ros2.frames import Pose, origin_for, point_ahead, to_world
from gcf_mesh.ros2.odometry import OdomCounts, OdomSample, judge_odometry
from gcf_mesh.scenario import RunSpec, Scenario
from gcf_mesh.transport import Transport

__all__ = ["ZERO_ACK_WAIT", "Ros2Base", "Ros2Options", "Ros2RobotNode", "ros2_session"]

ZERO_ACK_WAIT = 3.5
"""s wall a stopping robot waits for its zero Twist to be acknowledged (reliable QoS; Fast
DDS acknowledges on its heartbeat, every 3 s by default)."""
ODOM_AHEAD = 0.5
"""s: how far in the future of its arrival an odometry stamp may be (clocks further apart
than this must be synchronised: NTP, chrony)."""
NODE_NAME = "gcf_mesh_robot"
ROSTER_EVERY = 1.0
"""s wall between the supervisor's roster re-sends (``gcf_mesh.nodes.members.ROSTER_PERIOD``,
not imported: that module brings numpy, which a robot process does without)."""

_NAMESPACE = re.compile(r"/?([A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*)?/?")


@dataclass(frozen=True)
class Ros2Options:
    """How a ROS 2 base is reached: its ``namespace``; the odometry and command topics
    (default ``NAMESPACE/odom``, ``NAMESPACE/cmd_vel``); ``stamped`` for ``TwistStamped``
    commands (their header's ``frame_id``: ``cmd_frame``); the odometry frame's world pose
    ``odom_origin`` (m, m, rad; None: where the mesh admits it); ``odom_time``: the header's
    stamp or the arrival as the measurement's time."""

    namespace: str
    odom_topic: str | None = None
    cmd_topic: str | None = None
    stamped: bool = False
    cmd_frame: str = "base_link"
    odom_origin: Pose | None = None
    odom_time: Literal["header", "arrival"] = "header"

    def topic(self, which: Literal["odom", "cmd_vel"]) -> str:
        """The name of the odometry or command topic: a given one (a relative name is in
        the namespace), else ``/NAMESPACE/odom`` or ``/NAMESPACE/cmd_vel``."""
        given = self.odom_topic if which == "odom" else self.cmd_topic
        if given is not None:
            return given
        ns = self.namespace.strip("/")
        return f"/{ns}/{which}" if ns else f"/{which}"


def namespace_problem(namespace: str) -> str | None:
    """Why ``namespace`` is no ROS 2 namespace (``/tb3_0``, ``robots/a``), or None."""
    if _NAMESPACE.fullmatch(namespace) is None:
        return (
            f"--ros2: {namespace!r} is not a ROS 2 namespace (names of letters, digits and _ "
            "separated by /, none starting with a digit)"
        )
    return None


class Ros2Base:
    """The rclpy end of a ROS 2 robot: a node (``gcf_mesh_robot`` in the base's namespace)
    with the odometry subscription and the command publisher, spun in a thread of its own.

    The odometry callback judges every message (:func:`judge_odometry`, with the run's
    ``max_age`` once known, :meth:`set_max_age`) and keeps the newest accepted sample
    (:meth:`latest`); :meth:`drive` publishes a command. Raises :class:`Ros2Unavailable`
    if rclpy or the message packages cannot be imported."""

    def __init__(self, options: Ros2Options, max_age: float = 1.0) -> None:
        require_rclpy()
        try:
            import rclpy
            from geometry_msgs.msg import Twist, TwistStamped
            from nav_msgs.msg import Odometry
            from rclpy.context import Context
            from rclpy.executors import SingleThreadedExecutor
            from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
            from rclpy.signals import SignalHandlerOptions
        except ImportError as exc:
            raise Ros2Unavailable(f"{exc} (a ROS 2 message package is missing)") from None
        self.options = options
        self.counts = OdomCounts()
        self.max_age = max_age
        self.sent = 0  # commands published
        self.zeros = 0  # of them zero
        self._lock = threading.Lock()
        self._latest: OdomSample | None = None
        self._twist, self._stamped = Twist, TwistStamped
        self.context = Context()
        # No signal handlers: this process's own (StopFlag) stop it cleanly.
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        try:
            ns = "/" + options.namespace.strip("/")
            self.node = rclpy.create_node(NODE_NAME, namespace=ns, context=self.context)
            self.odom_topic = self.node.resolve_topic_name(options.topic("odom"))
            self.cmd_topic = self.node.resolve_topic_name(options.topic("cmd_vel"))
            self.node.create_subscription(
                Odometry, self.odom_topic, self._on_odometry, qos_profile_sensor_data
            )
            self.publisher = self.node.create_publisher(
                TwistStamped if options.stamped else Twist,
                self.cmd_topic,
                QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE),
            )
            self.executor = SingleThreadedExecutor(context=self.context)
            self.executor.add_node(self.node)
        except BaseException:
            self.context.try_shutdown()
            raise
        self.thread = threading.Thread(target=self.executor.spin, name="rclpy", daemon=True)
        self.thread.start()

    def set_max_age(self, max_age: float) -> None:
        """The run's ``controller.max_age`` [s]: how old odometry may be at arrival."""
        self.max_age = max_age

    def _on_odometry(self, msg: Any) -> None:
        arrival = time.time()
        self.counts.received += 1
        p, q, tw = msg.pose.pose.position, msg.pose.pose.orientation, msg.twist.twist
        stamp = (
            None
            if self.options.odom_time == "arrival"
            else msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9
        )
        newest = self._latest.stamp if self._latest is not None else None
        judged = judge_odometry(
            (p.x, p.y),
            (q.x, q.y, q.z, q.w),
            (tw.linear.x, tw.angular.z),
            stamp,
            arrival,
            newest,
            self.max_age,
            ODOM_AHEAD,
        )
        if isinstance(judged, str):
            self.counts.dropped[judged] += 1
            return
        with self._lock:
            self._latest = judged

    def latest(self) -> OdomSample | None:
        """The newest accepted odometry sample, or None."""
        with self._lock:
            return self._latest

    def wait_for_odometry(self, timeout: float, stop: StopFlag) -> OdomSample | None:
        """The first accepted sample, waiting up to ``timeout`` [s] (None: none came, or
        stopped)."""
        deadline = time.time() + timeout
        while not stop.is_set() and time.time() < deadline:
            sample = self.latest()
            if sample is not None:
                return sample
            stop.wait(0.02)
        return None

    def drive(self, v: float, omega: float) -> None:
        """Publish the command ``(v [m/s], omega [rad/s])``."""
        twist = self._twist()
        twist.linear.x, twist.angular.z = float(v), float(omega)
        if self.options.stamped:
            msg = self._stamped()
            msg.header.stamp = self.node.get_clock().now().to_msg()
            msg.header.frame_id = self.options.cmd_frame
            msg.twist = twist
        else:
            msg = twist
        self.publisher.publish(msg)
        self.sent += 1
        self.zeros += v == 0.0 and omega == 0.0

    def halt(self) -> bool:
        """Publish a zero command and wait (at most :data:`ZERO_ACK_WAIT`) until every
        subscriber acknowledged it; True if they did (or there is none)."""
        from rclpy.duration import Duration

        self.drive(0.0, 0.0)
        return bool(
            self.publisher.wait_for_all_acked(Duration(nanoseconds=int(ZERO_ACK_WAIT * 1e9)))
        )

    def close(self) -> None:
        """Stop spinning and release the node and the context."""
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        self.context.try_shutdown()
        self.thread.join(timeout=2.0)


class Ros2RobotNode(RobotNode):
    """A :class:`~gcf_mesh.nodes.robot.RobotNode` whose pose is its base's odometry and
    whose commands also drive the base (module docstring)."""

    def __init__(
        self,
        scenario: RunSpec,
        robot_id: int,
        transport: Transport,
        run: str,
        stop: StopFlag,
        base: Ros2Base,
        origin: Pose,
        clock: RunClock,
    ) -> None:
        super().__init__(scenario, robot_id, transport, run, stop)
        self.base, self.origin, self.clock = base, origin, clock
        self.body_pub = transport.publisher(keys.robot_body(run, robot_id))
        self.sample: OdomSample | None = None  # the sample self.pose was made of
        self.last_roster = time.time()  # wall: the join's roster
        self.stale_ticks = 0  # ticks braked for want of fresh odometry
        self.lost_ticks = 0  # ticks braked with the mesh lost
        self.outside = 0  # samples whose world pose left the wire's bounds (dropped)
        self.body_seq = 0

    # The plant's pose of this robot echoes its own body's: it drives on its odometry.
    def _receive_pose(self, msg: PlantPose, wall: float, clock: RunClock | None) -> None:
        return

    def _receive(self, key: str, msg: object, wall: float, clock: RunClock | None) -> None:
        if isinstance(msg, Roster):
            self.last_roster = max(self.last_roster, wall)
        super()._receive(key, msg, wall, clock)

    def _deliver(self, now: float) -> None:
        super()._deliver(now)
        sample = self.base.latest()
        if sample is None or sample is self.sample:
            return
        self.sample = sample
        world = to_world(self.origin, point_ahead(sample.axle, self.s.d))
        if max(abs(world[0]), abs(world[1])) > MAX_COORDINATE:
            self.outside += 1  # an origin far out: a pose no receiver would take
            return
        self.pose = PlantPose(
            robot_id=self.id,
            seq=self.seq,
            tick=self.tick,
            stamp=self.clock.at(sample.stamp),
            wall=sample.arrival,
            pose=world,
        )

    def _limited(self, u: Inputs) -> Inputs:
        robot = self.s.robots[self.s.index(self.id)]
        v = min(max(u[0], -robot.v_max), robot.v_max)
        w = min(max(u[1], -robot.omega_max), robot.omega_max)
        return v, w

    def step(self, tick: int, now: float) -> None:
        """One tick: the law on fresh odometry (state, command, body pose out), else a zero
        command and no state; then the command to the base."""
        fresh = self.pose is not None and now - self.pose.stamp <= self.s.max_age
        lost = time.time() - self.last_roster > ROSTER_EVERY + self.s.max_age
        if fresh and not lost:
            super().step(tick, now)
        else:
            self.stale_ticks += not fresh
            self.lost_ticks += lost
            self.cmd = (0.0, 0.0)
            self.seq += 1
            self.cmd_pub.put(
                encode(
                    VelocityCommand(
                        robot_id=self.id,
                        seq=self.seq,
                        tick=tick,
                        stamp=now,
                        wall=time.time(),
                        v=0.0,
                        omega=0.0,
                    )
                )
            )
        self.base.drive(*self.cmd)
        if fresh and self.pose is not None and self.sample is not None:
            self.body_seq += 1
            self.body_pub.put(
                encode(
                    BodyPose(
                        robot_id=self.id,
                        seq=self.body_seq,
                        tick=max(tick, 0),
                        stamp=self.pose.stamp,
                        wall=time.time(),
                        pose=self.pose.pose,
                        inputs=self._limited((self.sample.v, self.sample.omega)),
                    )
                )
            )

    def run_from(self, clock: RunClock, tick: int) -> None:
        self.clock = clock
        super().run_from(clock, tick)


def _want(
    base: Ros2Base, options: Ros2Options, asked: dict[str, Any]
) -> Callable[[Scenario], dict[str, Any]]:
    """The join request of a ROS 2 robot for a run of scenario ``s``: ``asked`` (id, group,
    slot, limits), ``external``, and, with an odometry origin, where the body is now."""

    def want(s: Scenario) -> dict[str, Any]:
        out = {**asked, "external": True}
        sample = base.latest()
        if options.odom_origin is not None and sample is not None:
            out["pose"] = list(to_world(options.odom_origin, point_ahead(sample.axle, s.d)))
        return out

    return want


def ros2_session(
    connect: list[str],
    options: Ros2Options,
    want: dict[str, Any],
    overrides: dict[str, Any],
    run: str | None,
    timeout: float,
    started: float,
    echo: Callable[[str], None],
) -> int:
    """The whole of ``gcf-mesh robot --ros2``: start the ROS 2 end, wait for odometry (up to
    ``timeout`` [s]), join (:func:`~gcf_mesh.nodes.join.join_session`), drive the base until
    the run ends, send it a zero Twist; return the exit code (2: no ROS 2, or a bad
    namespace; 3: no odometry, no mesh, refused; as :func:`join_session` otherwise)."""
    if (problem := namespace_problem(options.namespace)) is not None:
        echo(f"gcf-mesh robot: error: {problem}")
        return EXIT_BAD_INPUT
    stop = StopFlag()
    try:
        base = Ros2Base(options)
    except Ros2Unavailable as exc:
        echo(f"gcf-mesh robot: error: {exc}")
        return EXIT_BAD_INPUT
    except Exception as exc:  # rclpy's own (an invalid topic name, an RMW that will not load)
        echo(f"gcf-mesh robot: error: ROS 2: {type(exc).__name__}: {exc}")
        return EXIT_BAD_INPUT
    nodes: list[Ros2RobotNode] = []
    try:
        first = base.wait_for_odometry(timeout, stop)
        if first is None:
            if stop.is_set():
                return EXIT_INTERRUPTED
            echo(
                f"gcf-mesh robot: error: no odometry on {base.odom_topic} within {timeout:g} s "
                f"({base.counts.line()}); is the base running, on this ROS_DOMAIN_ID?"
            )
            return EXIT_RUNTIME

        def make(transport: Transport, joined: Joined, stop: StopFlag) -> RobotNode:
            s, rid = joined.scenario, joined.robot_id
            base.set_max_age(s.max_age)
            sample = base.latest() or first
            odom = point_ahead(sample.axle, s.d)
            if options.odom_origin is not None:
                origin = options.odom_origin
            else:  # the odometry frame placed so that the body is where it was admitted
                origin = origin_for(s.robots[s.index(rid)].pose, odom)
            echo(
                f"robot {rid}: odometry {base.odom_topic} -> commands {base.cmd_topic}; "
                f"odometry frame origin ({origin[0]:g}, {origin[1]:g}, {origin[2]:g}) in the "
                "world frame"
            )
            node = Ros2RobotNode(s, rid, transport, joined.run, stop, base, origin, joined.clock)
            nodes.append(node)
            return node

        code = join_session(
            connect,
            _want(base, options, want),
            overrides,
            run,
            timeout,
            started,
            echo,
            stop=stop,
            make=make,
        )
    finally:
        acked = base.halt()
        counts = base.counts
        base.close()
    node = nodes[0] if nodes else None
    braked = (
        f"; {node.stale_ticks} ticks braked without fresh odometry, {node.lost_ticks} with "
        f"the mesh lost"
        if node is not None
        else ""
    )
    echo(
        f"ros2: odometry: {counts.line()}{braked}; {base.sent} commands to {base.cmd_topic} "
        f"({base.zeros} zero), the last zero {'acknowledged' if acked else 'not acknowledged'}"
    )
    sys.stderr.flush()
    return code
