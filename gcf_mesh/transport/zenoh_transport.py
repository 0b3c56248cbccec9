"""Zenoh behind the :class:`~gcf_mesh.transport.Transport` protocol. The only module that
imports zenoh.

Facts this relies on (measured on zenoh 1.10.2; the README's runtime section): a process with an
open session never exits, so every node closes it in ``finally``; multicast scouting is off
and endpoints are explicit; every process but the router is a *client* of one router (a
router with clients scales to 100 processes on two cores, a full peer mesh does not, and
since 1.9 a router no longer relays between peers); QoS is fixed per publisher.
"""

from __future__ import annotations

import contextlib
import json
import re
from collections.abc import Mapping, Sequence
from typing import Any

import zenoh

from gcf_mesh.transport.base import LivelinessCallback, SampleCallback, TransportError

__all__ = ["ZenohTransport", "client_config", "open_router", "router_config", "zenoh_message"]

_QUIET = {
    "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}, "delay": 0},
    # Zenoh's shared-memory transport maps a segment of /dev/shm into every process (17 MB
    # of each robot's RSS at 20 robots, measured); gcf-mesh's messages are a few hundred
    # bytes, which it never pays for.
    "transport": {"shared_memory": {"enabled": False}},
}


_RUST_PLACE = re.compile(r"\s*\bat \S+\.rs:\d+\.?")


def zenoh_message(exc: BaseException) -> str:
    """Zenoh's error message without the places in its Rust source it names (``at
    /root/.cargo/.../unicast.rs:338.``): they say nothing to a user, and they hide the reason
    (``Address already in use``) in the middle of a long line."""
    return _RUST_PLACE.sub("", str(exc)).strip()


def _config(doc: Mapping[str, Any], overrides: Mapping[str, Any] | None) -> zenoh.Config:
    try:
        conf = zenoh.Config.from_json5(json.dumps({**_QUIET, **doc}))
        for key, value in (overrides or {}).items():
            conf.insert_json5(key, json.dumps(value))
    except zenoh.ZError as exc:
        raise TransportError(f"bad zenoh configuration: {zenoh_message(exc)}") from None
    return conf


def client_config(
    connect: Sequence[str], overrides: Mapping[str, Any] | None = None
) -> zenoh.Config:
    """A client that connects to the router(s) at ``connect`` (``tcp/HOST:PORT``) only.

    ``overrides`` maps zenoh config paths (``"transport/link/tls/root_ca_certificate"``) to
    values: the escape hatch for anything not named here.
    """
    doc = {"mode": "client", "connect": {"endpoints": list(connect)}, "listen": {"endpoints": []}}
    return _config(doc, overrides)


def router_config(
    listen: Sequence[str], overrides: Mapping[str, Any] | None = None
) -> zenoh.Config:
    """A router listening on ``listen`` only (never zenoh's default of every interface)."""
    doc = {
        "mode": "router",
        "listen": {"endpoints": list(listen)},
        "adminspace": {"enabled": True, "permissions": {"read": True, "write": False}},
    }
    return _config(doc, overrides)


def open_router(conf: zenoh.Config) -> tuple[zenoh.Session, list[str]]:
    """Open a router session and return it with the endpoints it actually listens on (the
    kernel picks the port for ``tcp/127.0.0.1:0``), read from its admin space."""
    session = _open(conf)
    try:
        replies = session.get(f"@/{session.zid()}/router", timeout=2.0)
        for reply in replies:
            if reply.ok is not None:
                info = json.loads(reply.ok.payload.to_string())
                return session, [str(x) for x in info["locators"]]
    except Exception:
        session.close()  # type: ignore[no-untyped-call]
        raise
    session.close()  # type: ignore[no-untyped-call]
    raise TransportError("the router did not report its endpoints")


def init_logging(default: str = "error") -> None:
    """Start Zenoh's log output (to file descriptor 1) at ``default``, or ``$RUST_LOG``."""
    zenoh.init_log_from_env_or(default)


def _open(conf: zenoh.Config) -> zenoh.Session:
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        raise TransportError(f"cannot open a zenoh session: {zenoh_message(exc)}") from None


class _Declared:
    """Something declared on the session (a publisher, a subscriber); :meth:`close`
    undeclares it, which for a subscriber also ends its callback thread. Idempotent."""

    def __init__(self, entity: Any, held: list[object]) -> None:
        self._entity: Any = entity
        self._held = held  # the session's references, which keep zenoh from undeclaring it

    def close(self) -> None:
        if self._entity is None:
            return
        entity, self._entity = self._entity, None
        if entity in self._held:
            self._held.remove(entity)
        with contextlib.suppress(zenoh.ZError):  # a closing session releases it anyway
            entity.undeclare()


class _ZenohPublisher(_Declared):
    def matched(self) -> bool:
        """Whether the router has told this session of a subscriber to the key (zenoh's
        matching status). A publisher declared a moment ago may not know yet, and then its
        puts reach nobody: a one-off sender waits for this first."""
        return self._entity is not None and bool(self._entity.matching_status.matching)

    def put(self, payload: bytes) -> None:
        if self._entity is None:
            raise TransportError("put on a closed publisher")
        try:
            self._entity.put(payload)
        except zenoh.ZError as exc:
            raise TransportError(f"put failed: {zenoh_message(exc)}") from None


class ZenohTransport:
    """A client session as a :class:`~gcf_mesh.transport.Transport`."""

    def __init__(self, conf: zenoh.Config) -> None:
        init_logging()
        self._session = _open(conf)
        # Keep every declared entity referenced: zenoh undeclares what is garbage collected.
        self._held: list[object] = []

    @classmethod
    def connect(
        cls, endpoints: Sequence[str], overrides: Mapping[str, Any] | None = None
    ) -> ZenohTransport:
        """Open a client session to the router(s) at ``endpoints``."""
        return cls(client_config(endpoints, overrides))

    def publisher(self, key: str, *, command: bool = False) -> _ZenohPublisher:
        if command:
            pub = self._session.declare_publisher(
                key,
                congestion_control=zenoh.CongestionControl.BLOCK,
                priority=zenoh.Priority.INTERACTIVE_HIGH,
                express=True,
                reliability=zenoh.Reliability.RELIABLE,
            )
        else:
            pub = self._session.declare_publisher(
                key,
                congestion_control=zenoh.CongestionControl.DROP,
                priority=zenoh.Priority.DATA,
                reliability=zenoh.Reliability.RELIABLE,
            )
        self._held.append(pub)
        return _ZenohPublisher(pub, self._held)

    def subscribe(self, key: str, callback: SampleCallback) -> _Declared:
        def on_sample(sample: zenoh.Sample) -> None:
            callback(str(sample.key_expr), sample.payload.to_bytes())

        sub = self._session.declare_subscriber(key, on_sample)
        self._held.append(sub)
        return _Declared(sub, self._held)

    def declare_token(self, key: str) -> None:
        self._held.append(self._session.liveliness().declare_token(key))

    def watch_liveliness(self, key: str, callback: LivelinessCallback) -> _Declared:
        def on_sample(sample: zenoh.Sample) -> None:
            callback(str(sample.key_expr), sample.kind == zenoh.SampleKind.PUT)

        sub = self._session.liveliness().declare_subscriber(key, on_sample, history=True)
        self._held.append(sub)
        return _Declared(sub, self._held)

    def close(self) -> None:
        if not self._session.is_closed():
            self._session.close()  # type: ignore[no-untyped-call]
        self._held.clear()
