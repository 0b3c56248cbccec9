"""A small ROS 2 base for the tests, written with rclpy alone (not gcf-mesh's plant), as a
base controller with wheel odometry behaves:

* it integrates the axle-centre unicycle (``x' = v cos theta``, ``y' = v sin theta``,
  ``theta' = omega``) at 50 Hz with its own Euler step, from the newest command on
  ``NS/cmd_vel`` (``geometry_msgs/Twist``, or ``TwistStamped`` with ``--stamped``);
* it stops itself (zero input) when that command is older than 0.5 s;
* it publishes ``nav_msgs/Odometry`` on ``NS/odom`` at 30 Hz (frame ``odom``, child
  ``base_link``, stamped with its clock, the twist it is doing);
* ``--forge-at T --forge N``: T s after its first command it also publishes N forged
  messages of each kind (a NaN position, a position of 1e308, a stamp a day ahead), one
  after each true one.

It prints JSON lines on stdout: ``{"event": "ready"}``, ``{"event": "timeout", ...}`` each
time it stops itself (after moving), ``{"event": "forged", ...}``, and on SIGTERM or SIGINT
``{"event": "end", ...}`` with its counts, its last command and its pose. Run as
``python tests/ros2_base.py --ns /a [--pose X,Y,THETA]``; it needs ROS_DOMAIN_ID and
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST from its caller.
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import threading
import time
from typing import Any

import rclpy
from geometry_msgs.msg import Twist, TwistStamped
from nav_msgs.msg import Odometry
from rclpy.executors import SingleThreadedExecutor
from rclpy.signals import SignalHandlerOptions

STEP = 1.0 / 50.0  # s, the integration step
ODOM_PERIOD = 1.0 / 30.0  # s
CMD_TIMEOUT = 0.5  # s


def say(**fields: Any) -> None:
    print(json.dumps(fields), flush=True)


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--ns", required=True)
    parser.add_argument("--pose", default="0,0,0")
    parser.add_argument("--stamped", action="store_true")
    parser.add_argument("--forge-at", type=float, default=None)
    parser.add_argument("--forge", type=int, default=0)
    args = parser.parse_args()
    x, y, theta = (float(v) for v in args.pose.split(","))
    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("test_base", namespace=args.ns)
    lock = threading.Lock()
    state: dict[str, Any] = {
        "cmd": (0.0, 0.0),
        "cmd_wall": None,
        "first_cmd_wall": None,
        "cmds": 0,
        "zeros": 0,
    }

    def on_cmd(msg: Any) -> None:
        twist = msg.twist if args.stamped else msg
        with lock:
            state["cmd"] = (twist.linear.x, twist.angular.z)
            state["cmd_wall"] = time.time()
            state["cmds"] += 1
            state["zeros"] += twist.linear.x == 0.0 and twist.angular.z == 0.0
            if state["first_cmd_wall"] is None:
                state["first_cmd_wall"] = state["cmd_wall"]

    node.create_subscription(TwistStamped if args.stamped else Twist, "cmd_vel", on_cmd, 10)
    odom_pub = node.create_publisher(Odometry, "odom", 10)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    spinner = threading.Thread(target=executor.spin, daemon=True)
    spinner.start()

    def odometry(px: float, py: float, th: float, v: float, w: float, ahead: float = 0.0) -> Any:
        msg = Odometry()
        stamp = time.time() + ahead
        msg.header.stamp.sec = int(stamp)
        msg.header.stamp.nanosec = int((stamp - int(stamp)) * 1e9)
        msg.header.frame_id = "odom"
        msg.child_frame_id = "base_link"
        msg.pose.pose.position.x, msg.pose.pose.position.y = px, py
        msg.pose.pose.orientation.z = math.sin(th / 2)
        msg.pose.pose.orientation.w = math.cos(th / 2)
        msg.twist.twist.linear.x, msg.twist.twist.angular.z = v, w
        return msg

    say(event="ready", ns=args.ns)
    timeouts = 0
    moving = False
    forged = False
    forgeries: list[dict[str, float]] = []
    next_step = next_odom = time.monotonic()
    v = w = 0.0
    while not stop.is_set():
        now = time.monotonic()
        if now >= next_step:
            with lock:
                cmd, cmd_wall, first = state["cmd"], state["cmd_wall"], state["first_cmd_wall"]
            fresh = cmd_wall is not None and time.time() - cmd_wall <= CMD_TIMEOUT
            v, w = cmd if fresh else (0.0, 0.0)
            if moving and not fresh:
                timeouts += 1
                say(event="timeout", wall=time.time(), cmd_wall=cmd_wall, pose=[x, y, theta])
            moving = fresh and (v != 0.0 or w != 0.0)
            x += v * math.cos(theta) * STEP
            y += v * math.sin(theta) * STEP
            theta = math.atan2(math.sin(theta + w * STEP), math.cos(theta + w * STEP))
            next_step += STEP
            if (
                args.forge
                and not forged
                and args.forge_at is not None
                and first is not None
                and time.time() - first >= args.forge_at
            ):
                forged = True
                # One forgery after each true message (a burst would overrun a sensor-data
                # subscriber's history of 5, which keeps the newest only).
                forgeries = [
                    *([{"px": math.nan}] * args.forge),
                    *([{"px": 1e308}] * args.forge),
                    *([{"ahead": 86400.0}] * args.forge),
                ]
        if now >= next_odom:
            odom_pub.publish(odometry(x, y, theta, v, w))
            next_odom += ODOM_PERIOD
            if forgeries:
                fake = forgeries.pop(0)
                odom_pub.publish(
                    odometry(fake.get("px", x), y, theta, v, w, ahead=fake.get("ahead", 0.0))
                )
                if not forgeries:
                    say(event="forged", each=args.forge, wall=time.time())
        time.sleep(max(0.0, min(next_step, next_odom) - time.monotonic()))
    with lock:
        end = dict(state)
    say(
        event="end",
        wall=time.time(),
        pose=[x, y, theta],
        cmds=end["cmds"],
        zeros=end["zeros"],
        last_cmd=list(end["cmd"]),
        last_cmd_wall=end["cmd_wall"],
        timeouts=timeouts,
    )
    executor.shutdown(timeout_sec=1.0)
    spinner.join(timeout=2.0)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
