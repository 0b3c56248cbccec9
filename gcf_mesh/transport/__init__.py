"""The transport behind a small protocol: Zenoh for real runs, in memory for unit tests.

:mod:`gcf_mesh.transport.zenoh_transport` is the only module in the package that imports
zenoh. Callbacks run on the transport's own threads and must never block: nodes append
what they receive to a queue that their main loop drains.
"""

from gcf_mesh.transport.base import (
    LivelinessCallback,
    Publisher,
    SampleCallback,
    Subscription,
    Transport,
    TransportError,
)
from gcf_mesh.transport.memory import MemoryBus, MemoryTransport

__all__ = [
    "LivelinessCallback",
    "MemoryBus",
    "MemoryTransport",
    "Publisher",
    "SampleCallback",
    "Subscription",
    "Transport",
    "TransportError",
]
