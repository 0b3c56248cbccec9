"""The transport protocol every node is written against."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

from gcf_mesh.errors import GcfMeshError

__all__ = [
    "LivelinessCallback",
    "Publisher",
    "SampleCallback",
    "Subscription",
    "Transport",
    "TransportError",
]

SampleCallback = Callable[[str, bytes], None]
"""``callback(key, payload)``; runs on a transport thread, must not block."""

LivelinessCallback = Callable[[str, bool], None]
"""``callback(key, alive)``: a token appeared (True) or vanished (False)."""


class TransportError(GcfMeshError, ConnectionError):
    """The transport could not be opened or used (foreign errors are translated to this)."""


class Publisher(Protocol):
    """Puts payloads on one key."""

    def put(self, payload: bytes) -> None: ...

    def close(self) -> None:
        """Undeclare the publisher (later puts raise :class:`TransportError`); idempotent."""
        ...


class Subscription(Protocol):
    """What :meth:`Transport.subscribe` and :meth:`Transport.watch_liveliness` return:
    :meth:`close` stops the callbacks and releases what the subscription holds (with Zenoh,
    a thread); idempotent. Dropping the handle does not unsubscribe."""

    def close(self) -> None: ...


class Transport(Protocol):
    """What a node needs from the network."""

    def publisher(self, key: str, *, command: bool = False) -> Publisher:
        """A publisher on ``key``. ``command=True`` for messages that must not be dropped
        under load (congestion control BLOCK, express); telemetry otherwise (DROP)."""
        ...

    def subscribe(self, key: str, callback: SampleCallback) -> Subscription:
        """Call ``callback`` for every sample on the key expression ``key``."""
        ...

    def declare_token(self, key: str) -> None:
        """Hold a liveliness token on ``key`` until the transport closes."""
        ...

    def watch_liveliness(self, key: str, callback: LivelinessCallback) -> Subscription:
        """Report tokens on ``key`` appearing and vanishing, the current ones first."""
        ...

    def close(self) -> None:
        """Release everything; idempotent."""
        ...
