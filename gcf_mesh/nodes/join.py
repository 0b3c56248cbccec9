"""``gcf-mesh robot --connect EP``: one robot, on any machine, joining a running mesh.

It finds the run from the supervisor's roster (``gcf/*/roster``; ``--run`` when several are
running), asks to join (:class:`~gcf_mesh.messages.JoinRequest`, re-sent until the roster
answers). The answer is an id, pending: the robot then shows up, declaring its liveliness
token, and the supervisor plans it in only then (a joiner that never shows up costs the
formation nothing, :mod:`gcf_mesh.nodes.members`). Once a roster lists it with a group and
a slot it runs the same
:class:`~gcf_mesh.nodes.robot.RobotNode` as the robots ``up`` started, on the run's clock,
until the run stops or it is interrupted (its leaving is then noticed by its liveliness
token, and the formation re-plans).

Exit codes: 0 after the run ended, 2 bad arguments, 3 no mesh / refused / cannot connect,
130 interrupted.
"""

from __future__ import annotations

import contextlib
import os
import re
import secrets
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from gcf_mesh import keys
from gcf_mesh.errors import EXIT_CONVERGED, EXIT_INTERRUPTED, EXIT_RUNTIME, GcfMeshError
from gcf_mesh.laws import parse_formation
from gcf_mesh.membership import decode_members
from gcf_mesh.messages import JoinRequest, Roster, encode
from gcf_mesh.nodes.robot import RobotNode
from gcf_mesh.nodes.runtime import Counters, Inbox, RunClock, StopFlag
from gcf_mesh.scenario import Scenario
from gcf_mesh.transport import Transport

__all__ = ["JoinError", "Joined", "join_mesh", "join_session", "run_joined"]

ASK_PERIOD = 0.5  # s wall between join requests
DISCOVERY_WAIT = 1.5  # s wall to listen for rosters of other runs before choosing


class JoinError(GcfMeshError, RuntimeError):
    """No mesh to join, or the supervisor refused; the message says which."""


@dataclass(frozen=True)
class Joined:
    """What the supervisor gave: the run, the robot's id, the scenario it is part of and the
    run's clock."""

    run: str
    robot_id: int
    scenario: Scenario
    clock: RunClock
    roster_version: int


def _nonce() -> str:
    host = re.sub(r"[^A-Za-z0-9_.-]", "-", socket.gethostname())[:32] or "host"
    return f"{host}-{os.getpid()}-{secrets.token_hex(4)}"


Want = dict[str, Any] | Callable[[Scenario], dict[str, Any]]
"""What a join request asks for: a table, or a function of the run's scenario (from its
roster) that makes it when the request is sent (``robot --ros2`` asks for where its body is,
the point the run's ``d`` ahead of its axle)."""


def join_mesh(
    transport: Transport,
    want: Want,
    stop: StopFlag,
    run: str | None = None,
    timeout: float = 30.0,
    started: float | None = None,
) -> Joined:
    """Ask the mesh's supervisor for a place; returns once it answered (raises
    :class:`JoinError` if no mesh answered within ``timeout`` [s] or it refused)."""
    started = time.time() if started is None else started
    inbox = Inbox(Counters())
    pattern = keys.roster(run) if run is not None else keys.roster_any_run()
    subscription = transport.subscribe(pattern, inbox.callback(Roster))
    try:
        return _ask(transport, inbox, want, stop, run, timeout, started)
    finally:
        subscription.close()  # the robot's node follows the roster from here


def _ask(
    transport: Transport,
    inbox: Inbox,
    want: Want,
    stop: StopFlag,
    run: str | None,
    timeout: float,
    started: float,
) -> Joined:
    deadline = time.time() + timeout
    nonce = _nonce()
    runs: dict[str, float] = {}
    chosen = run
    pub = None
    last_ask = 0.0
    known: Scenario | None = None  # the chosen run's scenario, from its roster
    shown: int | None = None  # the id whose token this robot holds (admitted, pending)
    while not stop.is_set():
        now = time.time()
        if now > deadline:
            where = f"run {chosen!r}" if chosen else "any run"
            raise JoinError(f"no answer from the supervisor of {where} within {timeout:g} s")
        for key, msg, _ in inbox.drain():
            name = keys.run_of(key)
            if name is None or not isinstance(msg, Roster):
                continue
            runs.setdefault(name, now)
            if name != chosen:
                continue
            if known is None and callable(want):
                with contextlib.suppress(ValueError):
                    known = parse_formation(msg.scenario, f"<roster of {name}>")
            reply = msg.replies.get(nonce)
            if isinstance(reply, str):
                raise JoinError(f"run {name!r} refused the join: {reply}")
            if isinstance(reply, int) and not isinstance(reply, bool):
                try:
                    base = parse_formation(msg.scenario, f"<roster of {name}>")
                    scenario = decode_members(base, msg.members)
                except ValueError:
                    continue  # not a roster this robot can run (a forgery): the real one comes
                if reply in scenario.ids:
                    clock = RunClock(msg.start_wall, msg.time_scale)
                    return Joined(name, reply, scenario, clock, msg.version)
                if shown is None:
                    # Admitted, pending: show up, and the supervisor plans this robot in
                    # (the token stays until the transport closes; the node declares its
                    # own too, which changes nothing).
                    transport.declare_token(keys.alive_robot(name, reply))
                    shown = reply
        if chosen is None and runs and now - min(runs.values()) >= DISCOVERY_WAIT:
            if len(runs) > 1:
                raise JoinError(f"several runs are live ({', '.join(sorted(runs))}): give --run")
            chosen = next(iter(runs))
        # A request made from the scenario waits for the run's roster to know it.
        if chosen is not None and now - last_ask >= ASK_PERIOD and (known or not callable(want)):
            try:
                asked = want if isinstance(want, dict) else want(known)  # type: ignore[arg-type]
                request = JoinRequest(nonce=nonce, wall=now, started=started, want=asked)
            except ValueError as exc:  # what it asks for is more than the wire carries
                raise JoinError(f"cannot ask to join: {exc}") from None
            if pub is None:
                pub = transport.publisher(keys.join(chosen, nonce), command=True)
            pub.put(encode(request))
            last_ask = now
        inbox.wait(0.05)
    raise JoinError("interrupted")


def run_joined(
    transport: Transport,
    joined: Joined,
    stop: StopFlag,
    make: Callable[[Joined], RobotNode] | None = None,
) -> RobotNode:
    """Run the robot it was made (a :class:`RobotNode`, or what ``make`` makes of the
    join) until the run stops; returns the node (its counters)."""
    node = (
        make(joined)
        if make is not None
        else RobotNode(joined.scenario, joined.robot_id, transport, joined.run, stop)
    )
    if node.roster is not None:
        node.roster.start_at(joined.roster_version)

    def on_supervisor(key: str, alive: bool) -> None:
        if not alive:  # the run is over (or its supervisor died): so is this robot's part
            stop.set()

    transport.watch_liveliness(keys.alive_supervisor(joined.run), on_supervisor)
    first = max(0, int(joined.clock.now() / joined.scenario.dt))
    node.run_from(joined.clock, first)
    return node


def join_session(
    connect: list[str],
    want: Want,
    overrides: dict[str, Any],
    run: str | None,
    timeout: float,
    started: float,
    echo: Callable[[str], None],
    stop: StopFlag | None = None,
    make: Callable[[Transport, Joined, StopFlag], RobotNode] | None = None,
) -> int:
    """The whole of ``gcf-mesh robot``: connect to ``connect`` (with the credentials and
    certificates of ``overrides``), join, run until the run ends; report on ``echo`` (one
    line each); return the exit code (module docstring). ``make`` makes the node of a
    robot that is not the plain :class:`RobotNode` (``robot --ros2``); ``stop`` is the
    flag signals set, if the caller made it already."""
    from gcf_mesh.nodes.robot import ZENOH_RUNTIME as ROBOT_ZENOH_RUNTIME
    from gcf_mesh.transport import TransportError
    from gcf_mesh.transport.zenoh_transport import ZenohTransport

    stop = StopFlag() if stop is None else stop
    # A robot's runtime pools, as up's robots have them (a user's own setting wins).
    os.environ.setdefault("ZENOH_RUNTIME", ROBOT_ZENOH_RUNTIME)
    try:
        transport = ZenohTransport.connect(connect, overrides)
    except TransportError as exc:
        # Zenoh says the same "Unable to connect" for a wrong password as for no router.
        why = (
            "the router refused the session or is unreachable: check the endpoint, the user "
            "and password, and the certificates"
            if overrides
            else "no router answered (or it requires credentials)"
        )
        echo(f"gcf-mesh robot: error: {' '.join(connect)}: {why} ({exc})")
        return EXIT_RUNTIME
    try:
        try:
            joined = join_mesh(transport, want, stop, run, timeout, started)
        except JoinError as exc:
            if stop.is_set():
                return EXIT_INTERRUPTED
            echo(f"gcf-mesh robot: error: {exc}")
            return EXIT_RUNTIME
        s, rid = joined.scenario, joined.robot_id
        x, y = s.slots[rid]
        echo(
            f"joined run {joined.run} as robot {rid}, group {s.group_of(rid).name}, "
            f"slot ({x:g}, {y:g}) m, after {time.time() - started:.2f} s"
        )
        node = run_joined(
            transport, joined, stop, None if make is None else lambda j: make(transport, j, stop)
        )
    finally:
        transport.close()
    echo(
        f"robot {rid}: {node.counters.ticks} ticks, {node.counters.missed} missed, "
        f"{node.counters.malformed} malformed and {node.counters.out_of_window} out-of-window "
        "messages dropped"
    )
    if stop.signalled:
        return EXIT_INTERRUPTED
    return EXIT_RUNTIME if node.removed else EXIT_CONVERGED
