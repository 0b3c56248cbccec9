"""A client of Foxglove's WebSocket protocol (subprotocol ``foxglove.sdk.v1``), as the
Foxglove app speaks it, for the live-view tests: it lists the advertised channels,
subscribes by topic, and decodes message data frames.

The protocol (github.com/foxglove/ws-protocol, spec/spec.md): the server sends JSON text
frames ``serverInfo`` and ``advertise`` (``channels``: ``id``, ``topic``, ``encoding``,
``schemaName``, ``schema``, ``schemaEncoding``), the client sends ``subscribe``
(``subscriptions``: ``id``, ``channelId``), and the server sends binary frames: opcode 1
(message data), uint32 subscription id, uint64 log time [ns], then the payload.
"""

from __future__ import annotations

import json
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect

SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 1


@dataclass
class Message:
    topic: str
    log_time: int  # ns
    data: bytes

    def json(self) -> Any:
        return json.loads(self.data)


@dataclass
class FoxgloveClient:
    ws: ClientConnection
    server_info: dict[str, Any] = field(default_factory=dict)
    channels: dict[str, dict[str, Any]] = field(default_factory=dict)  # topic -> channel
    subscriptions: dict[int, str] = field(default_factory=dict)  # subscription id -> topic
    messages: list[Message] = field(default_factory=list)

    @classmethod
    def open(cls, url: str, timeout: float = 20.0) -> FoxgloveClient:
        """Connect, retrying until the server listens (it starts with the supervisor)."""
        deadline = time.time() + timeout
        while True:
            try:
                ws = connect(url, subprotocols=[SUBPROTOCOL], open_timeout=2.0)  # type: ignore[list-item]
                ws.__enter__()  # as `with connect(...)` (websockets 17 warns otherwise)
                break
            except OSError:
                if time.time() > deadline:
                    raise
                time.sleep(0.1)
        return cls(ws)

    def _take(self, frame: str | bytes) -> None:
        if isinstance(frame, str):
            doc = json.loads(frame)
            if doc.get("op") == "serverInfo":
                self.server_info = doc
            elif doc.get("op") == "advertise":
                for ch in doc["channels"]:
                    self.channels[ch["topic"]] = ch
            return
        if frame[0] == MESSAGE_DATA:
            sub, log_time = struct.unpack_from("<IQ", frame, 1)
            topic = self.subscriptions.get(sub)
            if topic is not None:
                self.messages.append(Message(topic, log_time, bytes(frame[13:])))

    def pump(self, seconds: float) -> bool:
        """Read frames for ``seconds``; False once the server closed the connection."""
        deadline = time.time() + seconds
        while (left := deadline - time.time()) > 0:
            try:
                self._take(self.ws.recv(timeout=left))
            except TimeoutError:
                return True
            except ConnectionClosed:
                return False
        return True

    def wait_for_channels(self, topics: set[str], timeout: float) -> None:
        deadline = time.time() + timeout
        while not topics <= set(self.channels):
            if time.time() > deadline:
                missing = sorted(topics - set(self.channels))
                raise AssertionError(f"never advertised: {missing}; got {sorted(self.channels)}")
            if not self.pump(0.2):
                raise AssertionError("the server closed the connection")

    def subscribe(self, *topics: str) -> None:
        subs = []
        for topic in topics:
            sub = len(self.subscriptions) + 1
            self.subscriptions[sub] = topic
            subs.append({"id": sub, "channelId": self.channels[topic]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def of(self, topic: str) -> list[Message]:
        return [m for m in self.messages if m.topic == topic]

    def close(self) -> None:
        self.ws.close()


class Collector(threading.Thread):
    """A client read in a thread of its own until the server closes the connection (or
    :meth:`stop`): it subscribes to every channel whose topic ``wanted`` accepts as soon as
    it is advertised (a robot that joins mid-run advertises its topics then), and keeps
    every message. Read :attr:`client`'s messages once the thread has ended."""

    def __init__(self, url: str, wanted: Callable[[str], bool], timeout: float = 60.0) -> None:
        super().__init__(daemon=True)
        self.url, self.wanted, self.timeout = url, wanted, timeout
        self.client: FoxgloveClient | None = None
        self.error: BaseException | None = None
        self._halt = threading.Event()
        self._first = threading.Event()

    def run(self) -> None:
        try:
            self.client = client = FoxgloveClient.open(self.url, self.timeout)
            subscribed: set[str] = set()
            while not self._halt.is_set():
                if not client.pump(0.2):
                    return
                new = [t for t in client.channels if t not in subscribed and self.wanted(t)]
                if new:
                    client.subscribe(*new)
                    subscribed.update(new)
                if client.messages:
                    self._first.set()
            client.close()
        except BaseException as exc:  # handed to the test, which asserts on it
            self.error = exc
        finally:
            self._first.set()

    def wait_for_messages(self, timeout: float) -> None:
        """Until the first wanted message arrived (the viewer serves); fail if it never did."""
        self._first.wait(timeout)
        if self.error is not None:
            raise AssertionError(f"the Foxglove client failed: {self.error!r}")
        if self.client is None or not self.client.messages:
            raise AssertionError(f"nothing served at {self.url} within {timeout:g} s")

    def stop(self) -> None:
        self._halt.set()
        self.join(10.0)

    def messages(self) -> list[Message]:
        return [] if self.client is None else list(self.client.messages)
