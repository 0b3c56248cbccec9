"""Subscriptions and publishers can be let go of before the session ends (robots that leave
must not keep a Zenoh thread and a declaration each, issue 10): in memory and over Zenoh."""

from __future__ import annotations

import os
import time
from collections.abc import Iterator

import pytest

from gcf_mesh.transport import MemoryBus, MemoryTransport, TransportError
from gcf_mesh.transport.zenoh_transport import ZenohTransport, open_router, router_config


def _threads() -> int:
    return len(os.listdir("/proc/self/task"))


def test_memory_handles_stop_delivery_and_refuse_puts() -> None:
    bus = MemoryBus()
    got: list[str] = []
    t = MemoryTransport(bus)
    sub = t.subscribe("a/*", lambda k, p: got.append(k))
    watch = t.watch_liveliness("alive/*", lambda k, a: got.append(f"{k}:{a}"))
    pub = t.publisher("a/1")
    pub.put(b"x")
    sub.close()
    watch.close()
    sub.close()  # idempotent
    pub.put(b"y")
    MemoryTransport(bus).declare_token("alive/2")
    assert got == ["a/1"]
    pub.close()
    with pytest.raises(TransportError, match="closed publisher"):
        pub.put(b"z")


@pytest.fixture
def zenoh_pair() -> Iterator[ZenohTransport]:
    router, endpoints = open_router(router_config(["tcp/127.0.0.1:0"]))
    client = ZenohTransport.connect(endpoints)
    try:
        yield client
    finally:
        client.close()
        router.close()  # type: ignore[no-untyped-call]


def test_zenoh_subscriptions_free_their_threads_when_closed(zenoh_pair: ZenohTransport) -> None:
    t = zenoh_pair
    before = _threads()
    subs = [t.subscribe(f"h/{i}", lambda k, p: None) for i in range(20)]
    subs += [t.watch_liveliness(f"alive/{i}", lambda k, a: None) for i in range(20)]
    assert _threads() >= before + 40  # a callback thread each
    for sub in subs:
        sub.close()
    deadline = time.time() + 5.0
    while _threads() > before + 2 and time.time() < deadline:
        time.sleep(0.05)
    assert _threads() <= before + 2


def test_a_closed_zenoh_publisher_refuses_puts(zenoh_pair: ZenohTransport) -> None:
    pub = zenoh_pair.publisher("h/pub")
    pub.put(b"x")
    pub.close()
    pub.close()
    with pytest.raises(TransportError, match="closed publisher"):
        pub.put(b"y")


def _shm_maps() -> int:
    """Shared-memory segments this process maps, but ROS 2's: rclpy, once a ROS unit test of
    the same worker imported it, loads LTTng's tracer, which maps ``/dev/shm/lttng-ust-*``."""
    with open("/proc/self/maps") as f:
        return sum("/dev/shm" in line and "/dev/shm/lttng-ust" not in line for line in f)


def test_zenoh_sessions_map_no_shared_memory_segment(zenoh_pair: ZenohTransport) -> None:
    # Zenoh's shared-memory transport maps a /dev/shm segment into every process that
    # opens a session (about 17 MB of each robot's RSS at 20 robots); gcf-mesh turns it off.
    got: list[bytes] = []
    zenoh_pair.subscribe("shm/test", lambda k, p: got.append(p))
    pub = zenoh_pair.publisher("shm/test")
    deadline = time.time() + 5.0
    while not got and time.time() < deadline:
        pub.put(b"x" * 4096)
        time.sleep(0.05)
    assert got, "the session delivered nothing"
    assert _shm_maps() == 0


def test_a_publisher_knows_when_a_subscriber_matches_its_key(zenoh_pair: ZenohTransport) -> None:
    pub = zenoh_pair.publisher("match/a", command=True)
    other = zenoh_pair.publisher("match/b")
    assert not pub.matched() and not other.matched()  # nobody subscribes yet
    sub = zenoh_pair.subscribe("match/*", lambda k, p: None)
    deadline = time.time() + 10.0
    while not (pub.matched() and other.matched()) and time.time() < deadline:
        time.sleep(0.02)
    assert pub.matched() and other.matched()
    sub.close()
    while pub.matched() and time.time() < deadline:
        time.sleep(0.02)
    assert not pub.matched()  # the subscriber went
    pub.close()
    assert not pub.matched()  # closed: matches nothing
