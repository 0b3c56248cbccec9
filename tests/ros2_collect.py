"""A ROS 2 subscriber for the tests, run as its own process (with the test's ``ros_env``):
``python -m tests.ros2_collect OUT TOPIC=TYPE[=latched] ...`` subscribes to each topic
(reliable, all history kept; ``latched``: transient local too, to get what a latched
publisher sent before it came, which a volatile publisher would refuse) and appends
every message to ``OUT`` as one line ``TOPIC<TAB>HEX`` of its serialized (CDR) bytes, until
SIGTERM or SIGINT. It prints ``READY`` once subscribed.

The test deserialises the bytes itself with ``rclpy.serialization.deserialize_message``:
what the bridge sent, exactly, without this process choosing what to keep.
"""

from __future__ import annotations

import importlib
import signal
import sys
import threading


def main(argv: list[str]) -> int:
    import rclpy
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions

    stop = threading.Event()
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.set())
    out_path, specs = argv[0], argv[1:]
    context = Context()
    rclpy.init(args=[], context=context, signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("collector", context=context, enable_rosout=False)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    out = open(out_path, "a", encoding="ascii")  # noqa: SIM115 - closed below
    for spec in specs:
        topic, msgtype, *latched = spec.split("=")
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_ALL,
            reliability=ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
        )
        package, _, name = msgtype.split("/")
        cls = getattr(importlib.import_module(f"{package}.msg"), name)

        def write(data: bytes, topic: str = topic) -> None:
            out.write(f"{topic}\t{data.hex()}\n")

        node.create_subscription(cls, topic, write, qos, raw=True)
    print("READY", flush=True)
    try:
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.05)
    finally:
        out.close()
        executor.shutdown()
        node.destroy_node()
        context.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
