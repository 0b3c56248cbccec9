"""Per-link network emulation: latency, jitter, Bernoulli loss and Gilbert-Elliott bursts.

The kernel on the target machines has no ``netem`` qdisc, so every directed link of the
topology is emulated inside the receiving program: each arriving message asks its link's
:class:`LinkModel` for a :class:`Decision` (deliver or drop, and after what delay) and the
caller holds delivered messages in a :class:`~gcf_mesh.netem.delayline.DelayLine`.

Everything here is pure and seeded: no clock, no I/O. A model's random stream depends only on
the run seed and the link's name (through :func:`link_seed`), so a run is reproducible across
processes, hosts and Python invocations, and two links never share a stream.
"""

from __future__ import annotations

import math

# hashlib's own blake2b, without importing hashlib: that loads OpenSSL, about 4 MB of RSS in
# every robot process for one hash at start-up.
from _blake2 import blake2b
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

if TYPE_CHECKING:
    import numpy as np

__all__ = [
    "TICK_EPSILON",
    "Decision",
    "GilbertElliott",
    "JitterDist",
    "LinkConfig",
    "LinkModel",
    "LinkStats",
    "link_name",
    "link_seed",
]

JitterDist = Literal["normal", "uniform"]

# Random numbers are drawn in blocks because one scalar draw from a numpy Generator costs about
# a microsecond of call overhead; a block of draws costs little more than one. The block layout
# is fixed, so the sequence of decisions does not depend on how often decide() is called.
_BLOCK = 256


TICK_EPSILON = 1e-9
"""What a lockstep receiver subtracts from ``delay / dt`` before rounding a delay up to whole
ticks (:meth:`gcf_mesh.nodes.runtime.LinkIn.offer_at_tick`, and the simulator's
:func:`gcf_mesh.netem.schedule.lockstep_arrivals`), so that a delay of an exact multiple of
``dt`` does not round up through float noise."""


def _check_probability(name: str, value: float) -> None:
    # The negated comparison also rejects NaN.
    if not 0.0 <= value <= 1.0:
        raise ValueError(f"{name} must be a probability in [0, 1], got {value!r}")


def _check_duration(name: str, value: float) -> None:
    if not (math.isfinite(value) and value >= 0.0):
        raise ValueError(f"{name} must be a finite duration >= 0 s, got {value!r}")


@dataclass(frozen=True, slots=True)
class GilbertElliott:
    """Two-state (good/bad) Markov burst-loss model.

    Parameters
    ----------
    p_good_to_bad : float
        Probability per message of moving from the good to the bad state, in [0, 1].
    p_bad_to_good : float
        Probability per message of moving from the bad to the good state, in [0, 1]. The mean
        sojourn in the bad state is ``1 / p_bad_to_good`` messages.
    loss_good : float, optional
        Loss probability while in the good state, in [0, 1]. Default 0.
    loss_bad : float, optional
        Loss probability while in the bad state, in [0, 1]. Default 1.
    """

    p_good_to_bad: float
    p_bad_to_good: float
    loss_good: float = 0.0
    loss_bad: float = 1.0

    def __post_init__(self) -> None:
        _check_probability("p_good_to_bad", self.p_good_to_bad)
        _check_probability("p_bad_to_good", self.p_bad_to_good)
        _check_probability("loss_good", self.loss_good)
        _check_probability("loss_bad", self.loss_bad)

    @property
    def stationary_loss(self) -> float:
        """Long-run loss probability, dimensionless in [0, 1].

        With both transition probabilities zero the chain never leaves its initial (good)
        state, so the loss is ``loss_good``.
        """
        total = self.p_good_to_bad + self.p_bad_to_good
        if total == 0.0:
            return self.loss_good
        return (self.p_bad_to_good * self.loss_good + self.p_good_to_bad * self.loss_bad) / total


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """Static description of one emulated link.

    Parameters
    ----------
    latency : float, optional
        Mean one-way delay added to every delivered message [s], finite and >= 0.
    jitter : float, optional
        Spread of the delay [s], finite and >= 0: the standard deviation for
        ``jitter_dist="normal"``, the half-width for ``"uniform"``.
    jitter_dist : {"normal", "uniform"}, optional
        Shape of the delay distribution. Delays are clipped at 0 s either way.
    loss : float, optional
        Independent (Bernoulli) loss probability per message, in [0, 1].
    burst : GilbertElliott or None, optional
        Correlated burst loss applied on top of ``loss``; None for none.
    """

    latency: float = 0.0
    jitter: float = 0.0
    jitter_dist: JitterDist = "normal"
    loss: float = 0.0
    burst: GilbertElliott | None = None

    def __post_init__(self) -> None:
        _check_duration("latency", self.latency)
        _check_duration("jitter", self.jitter)
        if self.jitter_dist not in ("normal", "uniform"):
            raise ValueError(f"jitter_dist must be 'normal' or 'uniform', got {self.jitter_dist!r}")
        _check_probability("loss", self.loss)
        if self.burst is not None and not isinstance(self.burst, GilbertElliott):
            raise ValueError(f"burst must be a GilbertElliott or None, got {self.burst!r}")

    @property
    def ideal(self) -> bool:
        """True when the link adds no delay and never drops a message."""
        return (
            self.latency == 0.0 and self.jitter == 0.0 and self.loss == 0.0 and self.burst is None
        )

    @property
    def expected_loss(self) -> float:
        """Long-run loss probability combining Bernoulli and burst loss, in [0, 1]."""
        burst_loss = 0.0 if self.burst is None else self.burst.stationary_loss
        return 1.0 - (1.0 - self.loss) * (1.0 - burst_loss)


def link_seed(seed: int, link: str) -> int:
    """Derive a link's 64-bit generator seed from the run seed and the link's name.

    Uses BLAKE2b rather than :func:`hash`, which is salted per interpreter, so every process
    and every Python run derives the same seed.

    Parameters
    ----------
    seed : int
        Run seed.
    link : str
        Link name, e.g. ``"2->1"``.

    Returns
    -------
    int
        Seed in ``[0, 2**64)``.
    """
    digest = blake2b(f"{seed}:{link}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "big")


def link_name(source: int | str, target: int | str) -> str:
    """The name of the directed link ``source -> target`` (each end a robot id or
    ``"plant"``), which with the run seed selects the link's random stream: ``robot/2->robot/1``,
    ``plant->robot/1``, ``robot/1->plant``. The runtime's receivers and the in-process
    simulator name links here, so both draw the same streams."""

    def end(node: int | str) -> str:
        return node if isinstance(node, str) else f"robot/{node}"

    return f"{end(source)}->{end(target)}"


@dataclass(frozen=True, slots=True)
class Decision:
    """What the link does with one message.

    Parameters
    ----------
    delivered : bool
        False if the message is lost.
    delay : float
        Delay before delivery [s], finite and >= 0; meaningful only when delivered.
    """

    delivered: bool
    delay: float

    def __post_init__(self) -> None:
        _check_duration("delay", self.delay)


_DELIVER_NOW = Decision(delivered=True, delay=0.0)
_DROPPED = Decision(delivered=False, delay=0.0)


@dataclass(slots=True)
class LinkStats:
    """Running counters of one link's decisions.

    Attributes
    ----------
    sent : int
        Messages offered to the link.
    delivered : int
        Messages the link delivered.
    dropped : int
        Messages the link lost.
    delay_sum : float
        Sum of the delivered messages' delays [s].
    delay_sq_sum : float
        Sum of their squares [s^2].
    delay_max : float
        Largest delivered delay [s]; 0 before any delivery.
    queued : int
        Of the delivered messages, those the receiver's queue delayed (a receive capacity,
        :mod:`gcf_mesh.netem.queue`; 0 without one). The delay statistics are the link's
        own, before that wait.
    queue_dropped : int
        Of the delivered messages, those the receiver's full queue dropped (0 without one).
    """

    sent: int = 0
    delivered: int = 0
    dropped: int = 0
    delay_sum: float = 0.0
    delay_sq_sum: float = 0.0
    delay_max: float = 0.0
    queued: int = 0
    queue_dropped: int = 0

    def record(self, decision: Decision) -> None:
        """Account for one decision."""
        self.sent += 1
        if decision.delivered:
            self.delivered += 1
            delay = decision.delay
            self.delay_sum += delay
            self.delay_sq_sum += delay * delay
            if delay > self.delay_max:
                self.delay_max = delay
        else:
            self.dropped += 1

    @property
    def loss_rate(self) -> float:
        """Fraction of sent messages that were dropped; 0 when nothing was sent."""
        return self.dropped / self.sent if self.sent else 0.0

    @property
    def mean_delay(self) -> float:
        """Mean delay of delivered messages [s]; 0 when nothing was delivered."""
        return self.delay_sum / self.delivered if self.delivered else 0.0

    @property
    def std_delay(self) -> float:
        """Population standard deviation of delivered delays [s]; 0 with no deliveries."""
        if not self.delivered:
            return 0.0
        mean = self.delay_sum / self.delivered
        # Rounding can make the difference slightly negative for near-constant delays.
        return math.sqrt(max(0.0, self.delay_sq_sum / self.delivered - mean * mean))

    def as_dict(self) -> dict[str, float | int]:
        """Plain dict of the counters, for shipping in a ``LinkReport``."""
        return {
            "sent": self.sent,
            "delivered": self.delivered,
            "dropped": self.dropped,
            "delay_sum": self.delay_sum,
            "delay_sq_sum": self.delay_sq_sum,
            "delay_max": self.delay_max,
            "queued": self.queued,
            "queue_dropped": self.queue_dropped,
        }

    @classmethod
    def from_dict(cls, data: dict[str, float | int]) -> LinkStats:
        """Rebuild from :meth:`as_dict` output, validating every field.

        The statistics come from the network (a node's link report), so every one is bounded
        and they must agree with each other: counts are ints in ``[0, MAX_COUNT]`` with
        ``sent = delivered + dropped``; delays are finite, ``0 <= delay_max <= MAX_DELAY``
        [s], ``delay_sum <= delivered * delay_max`` and ``delay_sq_sum <= delivered *
        delay_max**2`` (up to rounding), so means and deviations computed from them are
        finite. The receiver queue's counts (``queued``, ``queue_dropped``) are optional
        (0 when absent: reports and recordings from before them still read), and together
        at most ``delivered``.

        Raises
        ------
        ValueError
            On a missing or unknown key, a count that is not an int in range, a delay
            statistic that is not a finite number >= 0, or statistics that contradict each
            other. The message names the field.
        """
        expected = set(_COUNT_FIELDS) | set(_DELAY_FIELDS)
        missing = expected - data.keys()
        if missing:
            raise ValueError(f"link stats: missing field(s) {sorted(missing)}")
        unknown = data.keys() - expected - set(_QUEUE_FIELDS)
        if unknown:
            raise ValueError(f"link stats: unknown field(s) {sorted(map(str, unknown))}")
        counts: dict[str, int] = {}
        for name in _COUNT_FIELDS:
            value = data[name]
            if type(value) is not int or not 0 <= value <= MAX_COUNT:
                raise ValueError(f"{name} must be an int in [0, {MAX_COUNT}], got {value!r}")
            counts[name] = value
        for name in _QUEUE_FIELDS:
            value = data.get(name, 0)
            if type(value) is not int or not 0 <= value <= MAX_COUNT:
                raise ValueError(f"{name} must be an int in [0, {MAX_COUNT}], got {value!r}")
            counts[name] = value
        delays: dict[str, float] = {}
        for name in _DELAY_FIELDS:
            value = data[name]
            if type(value) not in (int, float) or not 0 <= value <= _DELAY_BOUND:
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
            delays[name] = float(value)
        n, top = counts["delivered"], delays["delay_max"]
        slack = 1.0 + _ROUNDING
        if top > MAX_DELAY:
            raise ValueError(f"delay_max must be at most {MAX_DELAY:g} s, got {top!r}")
        if delays["delay_sum"] > n * top * slack:
            raise ValueError(
                f"delay_sum must be at most delivered * delay_max, got {delays['delay_sum']!r}"
            )
        if delays["delay_sq_sum"] > n * top * top * slack:
            raise ValueError(
                "delay_sq_sum must be at most delivered * delay_max**2, got "
                f"{delays['delay_sq_sum']!r}"
            )
        if counts["delivered"] + counts["dropped"] != counts["sent"]:
            raise ValueError(
                f"sent must equal delivered + dropped, got sent={counts['sent']}, "
                f"delivered={counts['delivered']}, dropped={counts['dropped']}"
            )
        if counts["queued"] + counts["queue_dropped"] > counts["delivered"]:
            raise ValueError(
                "queued + queue_dropped must be at most delivered, got "
                f"queued={counts['queued']}, queue_dropped={counts['queue_dropped']}, "
                f"delivered={counts['delivered']}"
            )
        return cls(
            sent=counts["sent"],
            delivered=counts["delivered"],
            dropped=counts["dropped"],
            delay_sum=delays["delay_sum"],
            delay_sq_sum=delays["delay_sq_sum"],
            delay_max=delays["delay_max"],
            queued=counts["queued"],
            queue_dropped=counts["queue_dropped"],
        )

    def merge(self, other: LinkStats) -> None:
        """Add another link's (or another period's) counters into this one, in place."""
        self.sent += other.sent
        self.delivered += other.delivered
        self.dropped += other.dropped
        self.delay_sum += other.delay_sum
        self.delay_sq_sum += other.delay_sq_sum
        self.delay_max = max(self.delay_max, other.delay_max)
        self.queued += other.queued
        self.queue_dropped += other.queue_dropped


_COUNT_FIELDS = ("sent", "delivered", "dropped")
_DELAY_FIELDS = ("delay_sum", "delay_sq_sum", "delay_max")
_QUEUE_FIELDS = ("queued", "queue_dropped")  # optional: 0 when absent

MAX_COUNT = 2**53
"""Largest message count a link's statistics may hold (exact in a float64)."""

MAX_DELAY = 1e9
"""s: largest delay a link's statistics may report (``gcf_mesh.limits.MAX_STAMP``; scenarios
keep latencies far below it)."""

# Any finite float (the sums are bounded through delay_max); the comparison also refuses NaN.
_DELAY_BOUND = 1.7976931348623157e308
# Relative rounding of sums of up to MAX_COUNT non-negative terms, far above what float
# summation loses in practice (about sqrt(n) ulps).
_ROUNDING = 1e-6


class LinkModel:
    """Seeded random process deciding the fate of each message on one link.

    Each :meth:`decide` uses, in this order, one uniform for the Gilbert-Elliott state
    transition (the chain starts in the good state and steps before every message), one
    uniform for the Bernoulli loss, one uniform for the burst loss, and one jitter variate for
    the delay. All four are used whether or not they matter, and they come from blocks drawn
    in a fixed layout, so the n-th decision of a link depends only on its seed, name and
    configuration. An ideal link draws nothing at all, and its model never imports numpy
    (a robot of a scenario without link emulation runs without it); an emulated link's
    model imports numpy and makes its generator when it is built, not at its first message
    (the import takes about 0.1 s: it would miss a control deadline in the run).

    Parameters
    ----------
    config : LinkConfig
        The link's behaviour.
    seed : int
        Run seed.
    link : str
        Link name; together with ``seed`` it selects the random stream (see :func:`link_seed`).

    Attributes
    ----------
    stats : LinkStats
        Counters updated by every :meth:`decide`.
    """

    __slots__ = (
        "_bad",
        "_block",
        "_config",
        "_delays",
        "_ideal",
        "_link",
        "_next",
        "_rng",
        "_seed",
        "stats",
    )

    def __init__(self, config: LinkConfig, seed: int, link: str) -> None:
        if not isinstance(config, LinkConfig):
            raise ValueError(f"config must be a LinkConfig, got {config!r}")
        self._config = config
        self._ideal = config.ideal
        self._seed = seed
        self._link = link
        self._rng: np.random.Generator | None = None
        if not self._ideal:
            import numpy as np

            self._rng = np.random.Generator(np.random.PCG64(link_seed(seed, link)))
        self._bad = False
        self._block: list[list[float]] = []
        self._delays: list[float] = []
        self._next = _BLOCK
        self.stats = LinkStats()

    @property
    def config(self) -> LinkConfig:
        """The link's configuration."""
        return self._config

    @property
    def seed(self) -> int:
        """The run seed this model was built with."""
        return self._seed

    @property
    def link(self) -> str:
        """The link's name."""
        return self._link

    @property
    def in_burst(self) -> bool:
        """True while the Gilbert-Elliott chain is in its bad state."""
        return self._bad

    def _refill(self) -> None:
        import numpy as np

        assert self._rng is not None  # an emulated link's, made with the model
        cfg = self._config
        self._block = self._rng.random((_BLOCK, 3)).tolist()
        if cfg.jitter_dist == "normal":
            jitter = self._rng.standard_normal(_BLOCK)
        else:
            jitter = self._rng.uniform(-1.0, 1.0, _BLOCK)
        self._delays = np.maximum(cfg.latency + cfg.jitter * jitter, 0.0).tolist()
        self._next = 0

    def decide(self) -> Decision:
        """Decide whether the next message is delivered, and with what delay.

        Returns
        -------
        Decision
            ``delivered`` and ``delay`` [s]; the decision is also recorded in :attr:`stats`.
        """
        if self._ideal:
            # An ideal link draws nothing: a scenario without emulation pays nothing for it.
            self.stats.record(_DELIVER_NOW)
            return _DELIVER_NOW
        cfg = self._config
        if self._next >= _BLOCK:
            self._refill()
        u_state, u_loss, u_burst = self._block[self._next]
        delay = self._delays[self._next]
        self._next += 1

        lost = u_loss < cfg.loss
        burst = cfg.burst
        if burst is not None:
            if self._bad:
                if u_state < burst.p_bad_to_good:
                    self._bad = False
            elif u_state < burst.p_good_to_bad:
                self._bad = True
            lost |= u_burst < (burst.loss_bad if self._bad else burst.loss_good)

        decision = _DROPPED if lost else Decision(delivered=True, delay=delay)
        self.stats.record(decision)
        return decision
