"""The command-line arguments every node process takes, and how it opens its transport."""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any

from gcf_mesh.errors import EXIT_BAD_INPUT, EXIT_RUNTIME, ScenarioError
from gcf_mesh.fields import name_problem
from gcf_mesh.keys import validate_run_name
from gcf_mesh.laws import load_scenario
from gcf_mesh.limits import MAX_RUN_NAME_LENGTH
from gcf_mesh.scenario import RunSpec
from gcf_mesh.transport.base import TransportError

__all__ = ["lower_priority", "node_parser", "open_transport", "scenario_or_exit"]


def _run_name(value: str) -> str:
    try:
        validate_run_name(value)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None
    problem = name_problem(value, MAX_RUN_NAME_LENGTH)
    if problem is not None:
        raise argparse.ArgumentTypeError(problem)
    return value


def node_parser(
    description: str, factory: type[argparse.ArgumentParser]
) -> argparse.ArgumentParser:
    """``--scenario FILE --run NAME --connect EP [--connect EP ...] [--zenoh-config FILE]
    [--nice N]``."""
    parser = factory(description=description)
    parser.add_argument("--scenario", required=True, help="scenario YAML file")
    parser.add_argument("--run", required=True, type=_run_name, help="run name (key prefix)")
    parser.add_argument(
        "--connect",
        action="append",
        required=True,
        help="router endpoint, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    parser.add_argument(
        "--zenoh-config",
        type=Path,
        default=None,
        help="JSON file of zenoh config overrides {path: value}",
    )
    parser.add_argument(
        "--nice",
        type=int,
        default=0,
        help="lower this process's CPU priority by N (gcf-mesh up sets it per node and clock)",
    )
    return parser


def lower_priority(args: argparse.Namespace) -> None:
    """Apply ``--nice``: before any thread starts (threads inherit it; Linux applies nice
    per thread), so the whole process, Zenoh's runtime included, runs at it."""
    if args.nice > 0:
        os.nice(args.nice)


def scenario_or_exit(path: str) -> RunSpec:
    """Load the scenario (under ``gcf-mesh up``, the copy the launcher validated and wrote
    to ``RUN_DIR/scenario.yaml``), or print the one-line error and exit with code 2."""
    try:
        return load_scenario(path)
    except ScenarioError as err:
        print(f"gcf-mesh: error: {err}", file=sys.stderr)
        raise SystemExit(EXIT_BAD_INPUT) from None


def open_transport(args: argparse.Namespace) -> Any:
    """A zenoh client transport to ``args.connect``; exits with code 3 if it cannot connect."""
    from gcf_mesh.transport.zenoh_transport import ZenohTransport

    overrides: dict[str, Any] = {}
    if args.zenoh_config is not None:
        overrides = json.loads(Path(args.zenoh_config).read_text())
    try:
        return ZenohTransport.connect(args.connect, overrides)
    except TransportError as exc:
        print(f"gcf-mesh: error: {exc}", file=sys.stderr)
        raise SystemExit(EXIT_RUNTIME) from None
