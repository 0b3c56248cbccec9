"""A run served live to the Foxglove app, over Foxglove's WebSocket protocol.

:class:`LiveView` is a sink of the recorder (:class:`~gcf_mesh.recording.recorder.Recorder`):
every message the recorder writes to the MCAP file goes, as the same JSON bytes on the same
topic with the same schema, to a WebSocket server of Foxglove's official SDK
(``foxglove-sdk``, subprotocol ``foxglove.sdk.v1``). The Foxglove app connects with *Open
connection > Foxglove WebSocket > ws://HOST:PORT* and sees what it would see in the
recording, while the run goes on.

Why JSON channels and not the SDK's typed (protobuf) ones: the recording stays one format
(the one every older file has, read by ``gcf-mesh analyze`` and validated against Foxglove's
official JSON schemas), and a viewer gets byte for byte what the file gets.

It never slows the run:

* It runs on the recorder's writer thread (:mod:`gcf_mesh.recording.background`), never
  the supervisor's loop; what that thread cannot keep up with is dropped and counted there.
* :meth:`LiveView.log` only hands the bytes to the SDK, which queues them per client
  (:data:`BACKLOG` messages) and drops a slow client's oldest data message when its queue is
  full (the SDK does not count those). With no client, a channel has no sink and the call
  returns at once; a client that connects late gets the messages from then on.
"""

from __future__ import annotations

import errno
import socket
import threading
from dataclasses import dataclass
from typing import Any

from gcf_mesh.recording.schemas import schema_bytes

__all__ = ["BACKLOG", "DEFAULT_HOST", "DEFAULT_PORT", "Address", "LiveView", "parse_address"]

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765  # the Foxglove app's default for a Foxglove WebSocket connection
BACKLOG = 4096  # messages queued per client before its oldest are dropped (SDK default 1024)
STOP_WAIT = 1.0  # s close() waits for the server to stop (a client that does not read
# makes the SDK's graceful stop take tens of seconds: measured 44 s)


@dataclass(frozen=True)
class Address:
    """Where a live view listens."""

    host: str
    port: int

    @property
    def url(self) -> str:
        """``ws://HOST:PORT``, what a user types into the Foxglove app."""
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def __str__(self) -> str:
        return f"{self.host}:{self.port}"


def parse_address(text: str) -> Address:
    """``[HOST:]PORT`` as an :class:`Address` (host :data:`DEFAULT_HOST` when left out).

    Raises ``ValueError`` with what was expected: a port from 0 (any free one) to 65535, a
    host without spaces.
    """
    host, sep, port_text = text.strip().rpartition(":")
    if not sep:
        host = DEFAULT_HOST
    host = host.strip("[]") or DEFAULT_HOST
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"expected [HOST:]PORT, e.g. 127.0.0.1:8765, got {text!r}") from None
    if not 0 <= port <= 65535:
        raise ValueError(f"expected a port from 0 to 65535, got {port}")
    if any(c.isspace() for c in host):
        raise ValueError(f"expected a host name or address, got {host!r}")
    return Address(host, port)


def port_problem(address: Address) -> str | None:
    """Why ``address`` cannot be listened on now (in use, no such address), or None. A
    check before anything starts; the server binds for real later."""
    if address.port == 0:
        return None
    try:
        family = socket.AF_INET6 if ":" in address.host else socket.AF_INET
        with socket.socket(family, socket.SOCK_STREAM) as sock:
            # As the server binds (tokio sets it): a port whose last connections linger in
            # TIME_WAIT, after the previous run, is free.
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            sock.bind((address.host, address.port))
    except OSError as exc:
        if exc.errno == errno.EADDRINUSE:
            return f"{address} is in use (another live view, or a Foxglove bridge?)"
        return f"cannot listen on {address}: {exc.strerror or exc}"
    return None


def _listener(clients: set[int], lock: threading.Lock) -> Any:
    """A :class:`foxglove.websocket.ServerListener` that adds the id of every client that
    subscribes to ``clients`` (the SDK calls it on its own threads)."""
    from foxglove.websocket import ServerListener

    class Listener(ServerListener):
        def on_subscribe(self, client: Any, channel: Any) -> None:
            with lock:
                clients.add(client.id)

    return Listener()


class LiveView:
    """A Foxglove WebSocket server that the recorder writes every message to as well.

    Parameters
    ----------
    address : Address
        Where to listen; port 0 takes a free port (:attr:`address` then has the real one).
    name : str
        The server's name, shown by the app (the run's name).

    Raises
    ------
    OSError
        If the server cannot listen there (the SDK's error, as ``OSError``).
    """

    def __init__(self, address: Address, name: str) -> None:
        import foxglove  # imported here: only a run with a live view pays for the SDK

        self._foxglove = foxglove
        self._context = foxglove.Context()
        self._lock = threading.Lock()
        self._clients: set[int] = set()
        try:
            self._server = foxglove.start_server(
                name=name,
                host=address.host,
                port=address.port,
                context=self._context,
                server_listener=_listener(self._clients, self._lock),
                message_backlog_size=BACKLOG,
            )
        except Exception as exc:  # the SDK raises its own error types
            raise OSError(f"cannot serve Foxglove on {address}: {exc}") from None
        self.address = Address(address.host, self._server.port)
        self._channels: dict[str, Any] = {}
        self._schemas: dict[str, Any] = {}
        self.logged = 0
        self._closed = False

    def log(self, topic: str, schema: str, data: bytes, log_ns: int) -> None:
        """One JSON message (``data``) of schema ``schema`` on ``topic``, logged at
        ``log_ns`` [ns since the epoch]. Only the recorder's thread calls it."""
        if self._closed:
            return
        channel = self._channels.get(topic)
        if channel is None:
            channel = self._channels[topic] = self._foxglove.Channel(
                topic,
                schema=self._schema(schema),
                message_encoding="json",
                context=self._context,
            )
        channel.log(data, log_time=log_ns)
        self.logged += 1

    def _schema(self, name: str) -> Any:
        schema = self._schemas.get(name)
        if schema is None:
            schema = self._schemas[name] = self._foxglove.Schema(
                name=name, encoding="jsonschema", data=schema_bytes(name)
            )
        return schema

    def stats(self) -> dict[str, Any]:
        """Where it listened, the channels it advertised, the messages it logged and the
        clients that subscribed (for the run's summary)."""
        with self._lock:
            clients = len(self._clients)
        return {
            "url": self.address.url,
            "channels": len(self._channels),
            "logged": self.logged,
            "clients": clients,
        }

    def close(self) -> None:
        """Stop the server (its clients are disconnected); idempotent. Waits at most
        :data:`STOP_WAIT`: the SDK's stop waits for every client to take its last messages
        and close, which a client that stopped reading never does; the stop then finishes
        on its own thread (or with the process)."""
        if self._closed:
            return
        self._closed = True
        stopping = threading.Thread(target=self._server.stop, name="foxglove-stop", daemon=True)
        stopping.start()
        stopping.join(STOP_WAIT)
