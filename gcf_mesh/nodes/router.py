"""The Zenoh router every other process of a run connects to as a client.

Why a router with clients and not a peer mesh: measured on this 2-core machine (see the
README's runtime and benchmark sections, ``tools/bench_zenoh_modes.py``), N processes
publishing at 10 Hz, all subscribed to all: a full peer mesh saturated both cores at N = 80
and dropped half the messages, while clients around one router used 0.93 cores with
everything delivered. Access control (issue 6) also acts only on a router's clients.

Prints ``LISTEN <endpoint> ...`` once listening (the launcher reads it; with port 0 the
kernel's choice is reported), then runs until SIGTERM or SIGINT.

With ``--count-denials FILE`` it counts the messages its access control denied
(:mod:`gcf_mesh.nodes.denials`: from Zenoh's own log, the only place Zenoh reports them) and
keeps ``FILE`` up to date (JSON, rewritten at most once a second and on exit).

Run as ``python -m gcf_mesh.nodes.router --listen tcp/127.0.0.1:0``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gcf_mesh.errors import EXIT_RUNTIME
from gcf_mesh.nodes.denials import LOG_FILTER, DenialCounter
from gcf_mesh.nodes.runtime import StopFlag, die_with_parent, emit
from gcf_mesh.transport.base import TransportError

__all__ = ["ERROR_PREFIX", "main"]

ERROR_PREFIX = "gcf-mesh router: error: "
"""How the line that says why the router could not open its session starts, on stderr:
``gcf-mesh up`` quotes it (:func:`gcf_mesh.launch.router_error`) when its router exits."""


class _Denials:
    """Zenoh's log (file descriptor 1) read from a pipe, denials counted and written out."""

    def __init__(self, out: Path) -> None:
        self.out, self.counter, self.lock = out, DenialCounter(), threading.Lock()
        # Python's own output (the LISTEN line) keeps the real stdout; Zenoh gets the pipe.
        sys.stdout = os.fdopen(os.dup(1), "w", buffering=1)
        read, write = os.pipe()
        os.dup2(write, 1)
        os.close(write)
        self._pipe = os.fdopen(read, "r", errors="replace")
        self._written = 0.0
        threading.Thread(target=self._read, daemon=True).start()
        self.write()

    def _read(self) -> None:
        # This thread must drain the pipe whatever happens: were it to stop, the pipe would
        # fill and Zenoh, blocked on logging, would stall the whole mesh.
        for line in self._pipe:
            try:
                with self.lock:
                    news = self.counter.feed(line)
                if news is not None:  # the router's side of a refusal, in its own log
                    print(f"gcf-mesh router: {news}", file=sys.stderr, flush=True)
                if time.time() - self._written >= 1.0:
                    self.write()
            except Exception as exc:  # reported, and the draining goes on
                print(f"gcf-mesh router: denial counting: {exc}", file=sys.stderr, flush=True)

    def write(self) -> None:
        with self.lock:  # one writer at a time (the reader thread, and the exit path)
            tmp = self.out.with_suffix(".tmp")
            tmp.write_text(json.dumps(self.counter.as_dict()))
            tmp.replace(self.out)
            self._written = time.time()


def serve(
    listen: Sequence[str],
    connect: Sequence[str] = (),
    overrides: dict[str, Any] | None = None,
    count_denials: Path | None = None,
    stop: StopFlag | None = None,
) -> int:
    """Run a router on ``listen`` (and linked to the routers at ``connect``: one router
    per site, routers connected) until stopped; returns the exit code."""
    from gcf_mesh.transport.zenoh_transport import init_logging, open_router, router_config

    stop = stop or StopFlag()
    denials = _Denials(count_denials) if count_denials is not None else None
    if denials is not None and "RUST_LOG" not in os.environ:
        os.environ["RUST_LOG"] = LOG_FILTER
    init_logging()
    extra = dict(overrides or {})
    if connect:
        extra["connect/endpoints"] = list(connect)
    try:
        session, endpoints = open_router(router_config(listen, extra))
    except TransportError as exc:
        print(f"{ERROR_PREFIX}{exc}", file=sys.stderr, flush=True)
        return EXIT_RUNTIME
    try:
        emit("LISTEN " + " ".join(endpoints))
        while not stop.wait(0.5):
            pass
    finally:
        session.close()  # type: ignore[no-untyped-call]
        if denials is not None:
            time.sleep(0.2)  # the last log lines are still in the pipe
            denials.write()
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Process entry point; returns the exit code."""
    parser = argparse.ArgumentParser(description="gcf-mesh zenoh router")
    parser.add_argument(
        "--listen",
        action="append",
        required=True,
        help="endpoint to listen on, e.g. tcp/127.0.0.1:0 (repeatable)",
    )
    parser.add_argument(
        "--connect",
        action="append",
        default=[],
        help="another site's router to link to, e.g. tcp/HOST:7447 (repeatable)",
    )
    parser.add_argument(
        "--zenoh-config",
        type=Path,
        default=None,
        help="JSON file of zenoh config overrides {path: value}",
    )
    parser.add_argument(
        "--count-denials",
        type=Path,
        default=None,
        help="count access-control denials into this JSON file (needs the RUST_LOG filter "
        "gcf_mesh.nodes.denials.LOG_FILTER)",
    )
    args = parser.parse_args(argv)
    die_with_parent()
    overrides: dict[str, Any] = {}
    if args.zenoh_config is not None:
        overrides = json.loads(args.zenoh_config.read_text())
    return serve(args.listen, args.connect, overrides, args.count_denials)


if __name__ == "__main__":
    sys.exit(main())
