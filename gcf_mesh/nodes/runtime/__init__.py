"""What every node process shares, a module a concern: stopping on signals, an inbox for
transport callbacks, the gate that runs a lockstep tick where its last input arrives, the
run's clock, the window of ticks a node accepts, link emulation on what a node receives,
and its counters.

Nothing here imports zenoh: nodes are written against :class:`~gcf_mesh.transport.Transport`.

- :mod:`~gcf_mesh.nodes.runtime.lifecycle`: stopping on signals, dying with the launcher
- :mod:`~gcf_mesh.nodes.runtime.clock`: the run's clock and the windows of ticks accepted
- :mod:`~gcf_mesh.nodes.runtime.inbox`: the inbox of transport callbacks, the counters
- :mod:`~gcf_mesh.nodes.runtime.lockstep`: the gate of a lockstep tick
- :mod:`~gcf_mesh.nodes.runtime.links`: link emulation on receipt, and its reports
- :mod:`~gcf_mesh.nodes.runtime.roster`: following the roster, robots lost
"""

from __future__ import annotations

from gcf_mesh.nodes.runtime.clock import (
    JITTER_SPAN,
    LOCKSTEP_AHEAD,
    MEASURE_LEAD,
    PROGRESS_EVERY,
    ROSTER_FORGET,
    ROSTER_LEAD,
    ROSTER_LEAD_TICKS,
    ROSTER_PENDING,
    ROSTER_SLACK,
    WINDOW_MARGIN,
    RunClock,
    Window,
    in_window,
    message_window,
    roster_lead,
    worst_delay,
)
from gcf_mesh.nodes.runtime.inbox import INBOX_LIMIT, Counters, Inbox
from gcf_mesh.nodes.runtime.lifecycle import (
    PARENT_ENV,
    STOP_SIGNALS,
    StopFlag,
    die_with_parent,
    emit,
    launched,
)
from gcf_mesh.nodes.runtime.links import RETIRED_LINKS, LinkIn, Receiver, Reporter
from gcf_mesh.nodes.runtime.lockstep import LOCKSTEP_POLL, LockstepGate, LockstepNode
from gcf_mesh.nodes.runtime.roster import LostRobots, RosterFollower

__all__ = [
    "INBOX_LIMIT",
    "JITTER_SPAN",
    "LOCKSTEP_AHEAD",
    "LOCKSTEP_POLL",
    "MEASURE_LEAD",
    "PARENT_ENV",
    "PROGRESS_EVERY",
    "RETIRED_LINKS",
    "ROSTER_FORGET",
    "ROSTER_LEAD",
    "ROSTER_LEAD_TICKS",
    "ROSTER_PENDING",
    "ROSTER_SLACK",
    "STOP_SIGNALS",
    "WINDOW_MARGIN",
    "Counters",
    "Inbox",
    "LinkIn",
    "LockstepGate",
    "LockstepNode",
    "LostRobots",
    "Receiver",
    "Reporter",
    "RosterFollower",
    "RunClock",
    "StopFlag",
    "Window",
    "die_with_parent",
    "emit",
    "in_window",
    "launched",
    "message_window",
    "roster_lead",
    "worst_delay",
]
