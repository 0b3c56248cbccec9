"""Link emulation: seeded, pure models of latency, jitter, loss and bursts, per link.

:class:`LinkModel` decides each message's fate from a :class:`LinkConfig`;
:class:`DelayLine` holds delivered messages until they fall due; :class:`ReceiverQueue`
serves what reaches a receiver of limited capacity.
"""

from gcf_mesh.netem.delayline import DelayLine
from gcf_mesh.netem.link import (
    TICK_EPSILON,
    Decision,
    GilbertElliott,
    JitterDist,
    LinkConfig,
    LinkModel,
    LinkStats,
    link_name,
    link_seed,
)
from gcf_mesh.netem.queue import ReceiverConfig, ReceiverQueue, queue_waits

__all__ = [
    "TICK_EPSILON",
    "Decision",
    "DelayLine",
    "GilbertElliott",
    "JitterDist",
    "LinkConfig",
    "LinkModel",
    "LinkStats",
    "ReceiverConfig",
    "ReceiverQueue",
    "link_name",
    "link_seed",
    "queue_waits",
]
