"""A link's whole run of lockstep decisions at once, for the in-process simulator.

In lockstep a link's ``n``-th message is the sender's message of tick ``n`` (every node
sends one per tick, in tick order), and its fate depends only on the run seed, the link's
name and ``n`` (:class:`~gcf_mesh.netem.link.LinkModel`). So the simulator can decide every
message of a run before it starts, in a few numpy calls per link, instead of one Python call
per message and tick. :func:`link_decisions` draws exactly the random stream
:meth:`LinkModel.decide <gcf_mesh.netem.link.LinkModel.decide>` draws, block by block, and
applies the same comparisons in the same floating point (a unit test holds the two equal,
decision for decision); :func:`lockstep_arrivals` applies the runtime's rounding of a delay
to ticks (:meth:`gcf_mesh.nodes.runtime.LinkIn.offer_at_tick`); :func:`newest_usable`
gives, per tick, the newest message a receiver holds (receivers keep the newest by tick, a
late old message never replacing a newer one).

Pure and seeded like the rest of :mod:`gcf_mesh.netem`; imports numpy (the simulator's side,
never a robot process's).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from gcf_mesh.netem.link import _BLOCK, TICK_EPSILON, LinkConfig, link_seed

__all__ = ["NEVER", "link_decisions", "lockstep_arrivals", "newest_usable", "tie_ranks"]

NEVER = np.iinfo(np.int64).max
"""The arrival tick of a lost message."""


def link_decisions(
    config: LinkConfig, seed: int, link: str, count: int
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """The first ``count`` decisions ``LinkModel(config, seed, link).decide()`` makes.

    Parameters
    ----------
    config : LinkConfig
        The link's behaviour.
    seed : int
        Run seed.
    link : str
        Link name (``"robot/2->robot/1"``, ``"plant->robot/1"``, ``"robot/1->plant"``).
    count : int
        Messages, >= 0.

    Returns
    -------
    delivered : ndarray of bool, shape (count,)
        False where the message is lost.
    delay : ndarray of float, shape (count,)
        Its delay [s] (>= 0; meaningful where delivered). An ideal link delivers everything
        at once and draws nothing.
    """
    if count < 0:
        raise ValueError(f"count must be >= 0, got {count}")
    if config.ideal:
        return np.ones(count, dtype=bool), np.zeros(count)
    rng = np.random.Generator(np.random.PCG64(link_seed(seed, link)))
    blocks = -(-count // _BLOCK)
    drawn = np.empty((blocks, _BLOCK, 3))
    jitter = np.empty((blocks, _BLOCK))
    # Block by block, in LinkModel._refill's order: 256 x 3 uniforms, then 256 jitter draws
    # (drawn in place: the same stream as drawing new arrays).
    for b in range(blocks):
        rng.random(out=drawn[b])
        if config.jitter_dist == "normal":
            rng.standard_normal(out=jitter[b])
        else:
            jitter[b] = rng.uniform(-1.0, 1.0, _BLOCK)
    delays = np.maximum(config.latency + config.jitter * jitter.reshape(-1), 0.0)
    uniforms, delays = drawn.reshape(-1, 3)[:count], delays[:count]
    lost = uniforms[:, 1] < config.loss
    burst = config.burst
    if burst is not None:
        # The Gilbert-Elliott chain steps before every message: sequential, in plain floats.
        bad = False
        in_bad = np.empty(count, dtype=bool)
        p_gb, p_bg = burst.p_good_to_bad, burst.p_bad_to_good
        for n, u in enumerate(uniforms[:, 0].tolist()):
            bad = not (u < p_bg) if bad else u < p_gb
            in_bad[n] = bad
        lost |= uniforms[:, 2] < np.where(in_bad, burst.loss_bad, burst.loss_good)
    return ~lost, delays


def lockstep_arrivals(
    delivered: NDArray[np.bool_],
    delay: NDArray[np.float64],
    dt: float,
    min_ticks: int | NDArray[np.int64],
) -> NDArray[np.int64]:
    """The tick at which a lockstep receiver can use each message: message ``n`` (sent at
    tick ``n``) at ``n + max(min_ticks, ceil(delay / dt - TICK_EPSILON))``, as
    :meth:`~gcf_mesh.nodes.runtime.LinkIn.offer_at_tick` queues it; :data:`NEVER` if lost.

    Parameters
    ----------
    delivered, delay : ndarray, shape (..., count)
        From :func:`link_decisions` (one link, or one row per link); ``delay`` [s].
    dt : float
        Control period [s].
    min_ticks : int or ndarray of int broadcasting against ``delay``
        A robot's state is usable a tick after it was sent at the earliest (1); a pose or a
        command within the tick it was sent (0).

    Returns
    -------
    ndarray of int, shape (..., count)
    """
    lag = np.maximum(np.ceil(delay / dt - TICK_EPSILON), min_ticks).astype(np.int64)
    ticks = np.arange(delivered.shape[-1], dtype=np.int64) + lag
    return np.where(delivered, ticks, NEVER)


def newest_usable(arrivals: NDArray[np.int64], ticks: int) -> NDArray[np.int64]:
    """For every tick ``k < ticks``, the newest message (by the tick it was sent) that has
    arrived by ``k``; -1 where none has.

    The newest message usable at ``k`` is the largest ``n`` whose suffix minimum of arrivals
    (the earliest arrival of message ``n`` or any later one) is at most ``k``; the suffix
    minima rise with ``n``, so that ``n`` is the count of suffix minima ``<= k``, less one:
    one histogram and a cumulative sum for every link at once.

    Parameters
    ----------
    arrivals : ndarray of int, shape (..., count)
        :func:`lockstep_arrivals`: one link, or one row per link.
    ticks : int
        Ticks of the run.

    Returns
    -------
    ndarray of int, shape (..., ticks)
    """
    shape = arrivals.shape[:-1]
    count = arrivals.shape[-1]
    if count == 0:
        return np.full((*shape, ticks), -1, dtype=np.int64)
    rows = arrivals.reshape(-1, count)
    links = rows.shape[0]
    # An arrival at or beyond the run's end counts as `ticks` (never, within the run).
    suffix = np.minimum.accumulate(np.minimum(rows, ticks)[:, ::-1], axis=1)[:, ::-1]
    offset = (np.arange(links, dtype=np.int64) * (ticks + 1))[:, None]
    counts = np.bincount((suffix + offset).ravel(), minlength=links * (ticks + 1))
    newest = np.cumsum(counts.reshape(links, ticks + 1), axis=1)[:, :ticks] - 1
    return newest.reshape(*shape, ticks)


def tie_ranks(key: int, n: NDArray[np.int64]) -> NDArray[np.uint64]:
    """:func:`~gcf_mesh.netem.queue.tie_rank` of each message number ``n`` of the link of
    ``key``, on uint64 arrays (their arithmetic wraps modulo 2**64, as the scalar's mask)."""
    z = np.uint64(key) + (n.astype(np.uint64) + np.uint64(1)) * np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return z ^ (z >> np.uint64(31))
