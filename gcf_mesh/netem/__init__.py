"""Link emulation: seeded, pure models of latency, jitter, loss and bursts, per link.

:class:`LinkModel` decides each message's fate from a :class:`LinkConfig`;
:class:`DelayLine` holds delivered messages until they fall due.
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

__all__ = [
    "TICK_EPSILON",
    "Decision",
    "DelayLine",
    "GilbertElliott",
    "JitterDist",
    "LinkConfig",
    "LinkModel",
    "LinkStats",
    "link_name",
    "link_seed",
]
