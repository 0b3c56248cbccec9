"""The Zenoh router every other process of a run connects to as a client.

Why a router with clients and not a peer mesh: measured on this 2-core machine (see
``shared/design.md`` and the README's runtime section), N processes publishing at 10 Hz, all
subscribed to all: a full peer mesh saturated both cores at N = 80 and dropped half the
messages, while clients around one router used 0.93 cores with everything delivered. Access
control (issue 6) also acts only on a router's clients.

Prints ``LISTEN <endpoint> ...`` once listening (the launcher reads it; with port 0 the
kernel's choice is reported), then runs until SIGTERM or SIGINT.

Run as ``python -m gcf_mesh.nodes.router --listen tcp/127.0.0.1:0``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gcf_mesh.nodes.runtime import StopFlag, die_with_parent, emit
from gcf_mesh.transport.base import TransportError

__all__ = ["main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Process entry point; returns the exit code."""
    from gcf_mesh.transport.zenoh_transport import open_router, router_config

    parser = argparse.ArgumentParser(description="gcf-mesh zenoh router")
    parser.add_argument(
        "--listen",
        action="append",
        required=True,
        help="endpoint to listen on, e.g. tcp/127.0.0.1:0 (repeatable)",
    )
    parser.add_argument(
        "--zenoh-config",
        type=Path,
        default=None,
        help="JSON file of zenoh config overrides {path: value}",
    )
    args = parser.parse_args(argv)
    die_with_parent()
    stop = StopFlag()
    overrides: dict[str, Any] = {}
    if args.zenoh_config is not None:
        overrides = json.loads(args.zenoh_config.read_text())
    try:
        session, endpoints = open_router(router_config(args.listen, overrides))
    except TransportError as exc:
        print(f"gcf-mesh router: error: {exc}", file=sys.stderr)
        return 3
    try:
        emit("LISTEN " + " ".join(endpoints))
        while not stop.wait(0.5):
            pass
    finally:
        session.close()  # type: ignore[no-untyped-call]
    return 0


if __name__ == "__main__":
    sys.exit(main())
