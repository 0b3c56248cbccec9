"""``gcf-mesh formation RUN --group NAME --shape SHAPE``: switch a group's formation in a
running realtime mesh, from any machine that reaches its router.

It connects as a Zenoh client (with the credentials and certificates a robot would use: on a
``--users`` mesh only an ``operator-NAME`` user may put formation requests), puts a
:class:`~gcf_mesh.messages.FormationRequest` on ``gcf/<run>/formation/<nonce>`` (re-sent
until answered) and waits for the supervisor's
:class:`~gcf_mesh.messages.FormationAnswer` on ``gcf/<run>/formation-answer/<nonce>``. The
supervisor validates the request, applies it as it applies a scheduled switch (the roster
carries it, effective a roster lead later) and records it.

Exit codes: 0 accepted, 3 refused, no answer (no such run, a run that is not realtime
answers with a refusal; a user access control does not allow gets no answer) or cannot
connect, 130 interrupted.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

from gcf_mesh import keys
from gcf_mesh.errors import EXIT_CONVERGED, EXIT_INTERRUPTED, EXIT_RUNTIME
from gcf_mesh.messages import FormationAnswer, FormationRequest, WireError, decode, encode
from gcf_mesh.nodes.join import ASK_PERIOD, _nonce
from gcf_mesh.nodes.runtime import StopFlag
from gcf_mesh.transport import Transport

__all__ = ["client_session", "request_formation"]


def client_session(
    connect: list[str], overrides: dict[str, Any], command: str, echo: Callable[[str], None]
) -> Transport | None:
    """A Zenoh client session of a command run from outside the mesh (``formation``,
    ``view``) with the credentials of ``overrides``; None, said on ``echo``, if the router
    refused it or is unreachable."""
    from gcf_mesh.transport import TransportError
    from gcf_mesh.transport.zenoh_transport import ZenohTransport

    try:
        return ZenohTransport.connect(connect, overrides)
    except TransportError as exc:
        echo(
            f"gcf-mesh {command}: error: {' '.join(connect)}: the router refused the session "
            f"or is unreachable ({exc})"
        )
        return None


def request_formation(
    connect: list[str],
    overrides: dict[str, Any],
    run: str,
    group: str,
    formation: dict[str, object],
    timeout: float,
    echo: Callable[[str], None],
    say: Callable[[str], None],
) -> int:
    """The whole of ``gcf-mesh formation``: ask run ``run`` to switch ``group`` to
    ``formation``; report errors and refusals on ``echo``, the switch made on ``say``;
    return the exit code (module docstring)."""
    stop = StopFlag()
    transport = client_session(connect, overrides, "formation", echo)
    if transport is None:
        return EXIT_RUNTIME
    nonce = _nonce()
    answers: list[FormationAnswer] = []
    got = threading.Event()

    def on_answer(key: str, payload: bytes) -> None:
        try:
            msg = decode(payload, FormationAnswer)
        except WireError:
            return
        if msg.nonce == nonce:
            answers.append(msg)
            got.set()

    try:
        transport.subscribe(keys.formation_answer(run, nonce), on_answer)
        pub = transport.publisher(keys.formation(run, nonce), command=True)
        deadline = time.time() + timeout
        while not got.is_set() and not stop.is_set() and time.time() < deadline:
            request = FormationRequest(
                nonce=nonce, wall=time.time(), group=group, formation=formation
            )
            pub.put(encode(request))
            got.wait(ASK_PERIOD)
        if stop.is_set() and not got.is_set():
            return EXIT_INTERRUPTED
        if not answers:
            echo(
                f"gcf-mesh formation: error: no answer from run {run!r} in {timeout:g} s (no "
                "such run, or this user may not change formations)"
            )
            return EXIT_RUNTIME
        answer = answers[0]
        if not answer.accepted:
            echo(f"gcf-mesh formation: refused: {answer.reason}")
            return EXIT_RUNTIME
        say(f"switched: {answer.reason}")
        return EXIT_CONVERGED
    finally:
        transport.close()
