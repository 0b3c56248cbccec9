"""Behaviour of the link emulation models: determinism, statistics, validation, delay line."""

from __future__ import annotations

import math
import os
import subprocess
import sys

import numpy as np
import pytest

from gcf_mesh.netem import (
    Decision,
    DelayLine,
    GilbertElliott,
    LinkConfig,
    LinkModel,
    LinkStats,
    link_seed,
)


def _run(config: LinkConfig, n: int, seed: int = 7, link: str = "2->1") -> list[Decision]:
    model = LinkModel(config, seed, link)
    return [model.decide() for _ in range(n)]


def _delivered_delays(decisions: list[Decision]) -> np.ndarray:
    return np.array([d.delay for d in decisions if d.delivered])


NOISY = LinkConfig(latency=0.05, jitter=0.01, loss=0.1, burst=GilbertElliott(0.02, 0.3))


# --- Determinism ----------------------------------------------------------------------------


def test_same_seed_and_link_give_identical_sequences() -> None:
    assert _run(NOISY, 1000) == _run(NOISY, 1000)


def test_different_seed_or_link_give_different_sequences() -> None:
    reference = _run(NOISY, 1000, seed=7, link="2->1")
    assert _run(NOISY, 1000, seed=8, link="2->1") != reference
    assert _run(NOISY, 1000, seed=7, link="1->2") != reference


def test_link_seed_is_pinned_and_independent_of_hash_randomisation() -> None:
    # A regression pin: changing the derivation would silently change every recorded run.
    assert link_seed(0, "a") == 13682308312085749477
    assert link_seed(42, "3->4") == 17763763440625163028
    assert link_seed(1, "2->1") != link_seed(1, "1->2")
    assert 0 <= link_seed(-5, "x") < 2**64
    code = "from gcf_mesh.netem import link_seed; print(link_seed(42, '3->4'))"
    outputs = {
        subprocess.run(
            [sys.executable, "-c", code],
            env={**os.environ, "PYTHONHASHSEED": hash_seed},
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        for hash_seed in ("1", "2")
    }
    assert outputs == {str(link_seed(42, "3->4"))}


def test_decisions_do_not_depend_on_call_batching() -> None:
    # Blocks of random numbers are drawn internally; crossing a block edge must not matter.
    model = LinkModel(NOISY, 3, "x")
    first = [model.decide() for _ in range(300)]
    second = [model.decide() for _ in range(300)]
    assert first + second == _run(NOISY, 600, seed=3, link="x")


# --- Loss and delay statistics --------------------------------------------------------------


def test_bernoulli_loss_rate_within_binomial_band() -> None:
    n, p = 20_000, 0.1
    dropped = sum(not d.delivered for d in _run(LinkConfig(loss=p), n))
    sigma = math.sqrt(n * p * (1 - p))
    assert abs(dropped - n * p) <= 4 * sigma


def test_normal_jitter_mean_and_std() -> None:
    n, latency, jitter = 20_000, 0.05, 0.01
    delays = _delivered_delays(_run(LinkConfig(latency=latency, jitter=jitter), n))
    assert len(delays) == n
    # Clipping at 0 is 5 sigma away, so the delay is normal to a very good approximation.
    # Standard error of the mean: jitter / sqrt(n); of the sample std: about jitter / sqrt(2 n).
    assert abs(delays.mean() - latency) <= 4 * jitter / math.sqrt(n)
    assert abs(delays.std() - jitter) <= 4 * jitter / math.sqrt(2 * n)


def test_uniform_jitter_respects_bounds_and_mean() -> None:
    n, latency, jitter = 20_000, 0.05, 0.02
    delays = _delivered_delays(
        _run(LinkConfig(latency=latency, jitter=jitter, jitter_dist="uniform"), n)
    )
    assert delays.min() >= latency - jitter
    assert delays.max() <= latency + jitter
    # The sample fills the interval: the gap left at each end is about 2 jitter / n.
    assert delays.min() <= latency - jitter + 0.01 * jitter
    assert delays.max() >= latency + jitter - 0.01 * jitter
    # Uniform on [-a, a] has std a / sqrt(3).
    assert abs(delays.mean() - latency) <= 4 * jitter / math.sqrt(3 * n)


@pytest.mark.parametrize("dist", ["normal", "uniform"])
def test_big_jitter_never_gives_negative_delays(dist: str) -> None:
    config = LinkConfig(latency=0.01, jitter=0.1, jitter_dist=dist)  # type: ignore[arg-type]
    delays = _delivered_delays(_run(config, 5000))
    assert delays.min() == 0.0  # clipped, not shifted
    assert (delays >= 0.0).all()


def test_ideal_link_delivers_everything_at_once() -> None:
    config = LinkConfig()
    assert config.ideal
    assert config.expected_loss == 0.0
    model = LinkModel(config, 1, "a")
    assert all(model.decide() == Decision(delivered=True, delay=0.0) for _ in range(1000))
    assert model.stats.sent == model.stats.delivered == 1000
    assert model.stats.delay_max == 0.0


def test_non_ideal_configs() -> None:
    assert not LinkConfig(latency=0.01).ideal
    assert not LinkConfig(jitter=0.01).ideal
    assert not LinkConfig(loss=0.01).ideal
    assert not LinkConfig(burst=GilbertElliott(0.0, 1.0)).ideal


def _markov_mean_std(ge: GilbertElliott, n: int) -> float:
    """Standard deviation of the loss fraction over n messages on a Gilbert-Elliott link.

    Losses are correlated through the hidden state, so the binomial sigma is too small. With
    stationary bad-state probability pi_b, second eigenvalue lam = 1 - p_gb - p_bg, and loss
    indicator X_i with P(X_i) = s (the stationary loss), the lag-k covariance of the X_i is
    (loss_bad - loss_good)^2 pi_g pi_b lam^k for k >= 1, so the long-run variance of the mean is
    [s (1 - s) + 2 (loss_bad - loss_good)^2 pi_g pi_b lam / (1 - lam)] / n.
    """
    total = ge.p_good_to_bad + ge.p_bad_to_good
    pi_b = ge.p_good_to_bad / total
    lam = 1.0 - total
    s = ge.stationary_loss
    spread = (ge.loss_bad - ge.loss_good) ** 2 * (1 - pi_b) * pi_b
    return math.sqrt((s * (1 - s) + 2 * spread * lam / (1 - lam)) / n)


@pytest.mark.parametrize(
    "ge",
    [GilbertElliott(0.01, 0.2), GilbertElliott(0.05, 0.25, loss_good=0.02, loss_bad=0.7)],
)
def test_gilbert_elliott_loss_matches_stationary_loss(ge: GilbertElliott) -> None:
    # 200k messages span thousands of bursts, so the central limit theorem holds for the loss
    # fraction, with the Markov-corrected sigma above (about 3x the binomial one for the first
    # case). The chain starts in the good state rather than in its stationary distribution; that
    # biases the mean by about pi_b / ((p_gb + p_bg) n) < 1e-4 sigma, negligible. A 4-sigma
    # band then fails by chance about once in 16000 runs, and it is seeded anyway.
    n = 200_000
    dropped = sum(not d.delivered for d in _run(LinkConfig(burst=ge), n))
    assert abs(dropped / n - ge.stationary_loss) <= 4 * _markov_mean_std(ge, n)


def test_gilbert_elliott_mean_burst_length() -> None:
    # With loss_good = 0 and loss_bad = 1 a run of drops is exactly a sojourn in the bad state:
    # geometric with mean 1 / p_bg and variance (1 - p_bg) / p_bg^2, independent across bursts.
    ge = GilbertElliott(0.02, 0.25)
    decisions = _run(LinkConfig(burst=ge), 200_000)
    lengths: list[int] = []
    run = 0
    for decision in decisions:
        if decision.delivered:
            if run:
                lengths.append(run)
            run = 0
        else:
            run += 1  # a burst still open at the end is left out: it is truncated
    m = len(lengths)
    assert m > 3000
    sigma = math.sqrt((1 - ge.p_bad_to_good) / ge.p_bad_to_good**2 / m)
    assert abs(float(np.mean(lengths)) - 1 / ge.p_bad_to_good) <= 4 * sigma


def test_combined_loss_matches_expected_loss() -> None:
    config = LinkConfig(loss=0.1, burst=GilbertElliott(0.01, 0.2))
    ge = config.burst
    assert ge is not None
    assert config.expected_loss == pytest.approx(1 - 0.9 * (1 - ge.stationary_loss))
    n = 200_000
    dropped = sum(not d.delivered for d in _run(config, n))
    # A message is dropped if the burst process G drops it or, independently, with p = 0.1.
    # By the law of total variance, conditioning on G: E[drop | G] = 0.1 + 0.9 G contributes
    # 0.81 Var(mean G) <= markov^2, and the conditional Bernoulli part at most 0.09 / n. So
    # sqrt(markov^2 + 0.09 / n) bounds the sigma; the plain sum below is larger still.
    sigma = _markov_mean_std(ge, n) + math.sqrt(0.1 * 0.9 / n)
    assert abs(dropped / n - config.expected_loss) <= 4 * sigma


def test_stationary_loss_formula_and_degenerate_chain() -> None:
    assert GilbertElliott(0.1, 0.3, 0.0, 1.0).stationary_loss == pytest.approx(0.25)
    assert GilbertElliott(0.1, 0.3, 0.2, 0.6).stationary_loss == pytest.approx(0.3)
    assert GilbertElliott(0.0, 0.0, loss_good=0.05).stationary_loss == 0.05


# --- Validation -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"p_good_to_bad": -0.1, "p_bad_to_good": 0.5}, "p_good_to_bad"),
        ({"p_good_to_bad": 0.1, "p_bad_to_good": 1.5}, "p_bad_to_good"),
        ({"p_good_to_bad": 0.1, "p_bad_to_good": 0.5, "loss_good": math.nan}, "loss_good"),
        ({"p_good_to_bad": 0.1, "p_bad_to_good": 0.5, "loss_bad": 2.0}, "loss_bad"),
    ],
)
def test_gilbert_elliott_validation_names_the_field(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        GilbertElliott(**kwargs)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"latency": -0.001}, "latency"),
        ({"latency": math.inf}, "latency"),
        ({"jitter": math.nan}, "jitter"),
        ({"jitter": -1.0}, "jitter"),
        ({"jitter_dist": "pareto"}, "jitter_dist"),
        ({"loss": 1.01}, "loss"),
        ({"loss": -0.5}, "loss"),
        ({"burst": 0.3}, "burst"),
    ],
)
def test_link_config_validation_names_the_field(kwargs: dict[str, object], field: str) -> None:
    with pytest.raises(ValueError, match=field):
        LinkConfig(**kwargs)  # type: ignore[arg-type]


def test_decision_rejects_negative_delay() -> None:
    with pytest.raises(ValueError, match="delay"):
        Decision(delivered=True, delay=-1.0)


def test_link_model_rejects_non_config() -> None:
    with pytest.raises(ValueError, match="config"):
        LinkModel({"latency": 0.1}, 1, "a")  # type: ignore[arg-type]


# --- LinkStats ------------------------------------------------------------------------------


def test_link_model_keeps_stats() -> None:
    model = LinkModel(NOISY, 11, "s")
    decisions = [model.decide() for _ in range(5000)]
    stats = model.stats
    delays = _delivered_delays(decisions)
    assert stats.sent == 5000
    assert stats.delivered == len(delays)
    assert stats.dropped == 5000 - len(delays)
    assert stats.loss_rate == pytest.approx(stats.dropped / 5000)
    assert stats.mean_delay == pytest.approx(delays.mean())
    assert stats.std_delay == pytest.approx(delays.std(), rel=1e-6)
    assert stats.delay_max == delays.max()


def test_empty_stats_are_zero() -> None:
    stats = LinkStats()
    assert stats.loss_rate == 0.0
    assert stats.mean_delay == 0.0
    assert stats.std_delay == 0.0


def test_stats_round_trip_through_dict() -> None:
    model = LinkModel(NOISY, 5, "r")
    for _ in range(100):
        model.decide()
    data = model.stats.as_dict()
    assert all(type(v) in (int, float) for v in data.values())
    assert LinkStats.from_dict(data) == model.stats


@pytest.mark.parametrize(
    ("change", "field"),
    [
        ({"sent": -1}, "sent"),
        ({"delivered": 1.5}, "delivered"),
        ({"dropped": True}, "dropped"),
        ({"delay_sum": math.nan}, "delay_sum"),
        ({"delay_max": -0.1}, "delay_max"),
        ({"extra": 1}, "extra"),
        ({"sent": 3}, "sent"),
        # From the network, so bounded and consistent (means and deviations stay finite).
        ({"sent": 2**60, "delivered": 2**60 - 1}, "sent"),
        ({"delay_max": 1e10, "delay_sum": 1e10, "delay_sq_sum": 1e20}, "delay_max"),
        ({"delay_max": math.inf}, "delay_max"),
        ({"delay_max": 0.1, "delay_sum": 0.5}, "delay_sum"),
        ({"delay_max": 0.1, "delay_sum": 0.1, "delay_sq_sum": 1.0}, "delay_sq_sum"),
        ({"delay_sq_sum": 1.7e308}, "delay_sq_sum"),
    ],
)
def test_stats_from_dict_validates(change: dict[str, float | int], field: str) -> None:
    data = {**LinkStats(sent=2, delivered=1, dropped=1).as_dict(), **change}
    with pytest.raises(ValueError, match=field):
        LinkStats.from_dict(data)


def test_stats_of_a_real_link_pass_their_own_checks() -> None:
    # Sums of many rounded delays stay within the consistency checks' rounding allowance,
    # even where they are tight (every delay the largest: a constant latency).
    for config in (LinkConfig(latency=0.07), LinkConfig(latency=0.05, jitter=0.03)):
        model = LinkModel(config, 1, "a->b")
        for _ in range(50_000):
            model.decide()
        assert LinkStats.from_dict(model.stats.as_dict()) == model.stats


def test_stats_from_dict_missing_field() -> None:
    data = LinkStats().as_dict()
    del data["delay_sq_sum"]
    with pytest.raises(ValueError, match="delay_sq_sum"):
        LinkStats.from_dict(data)


def test_stats_merge_adds() -> None:
    a = LinkStats(sent=3, delivered=2, dropped=1, delay_sum=0.3, delay_sq_sum=0.05, delay_max=0.2)
    b = LinkStats(sent=5, delivered=5, dropped=0, delay_sum=0.5, delay_sq_sum=0.06, delay_max=0.1)
    a.merge(b)
    assert (a.sent, a.delivered, a.dropped, a.delay_max) == (8, 7, 1, 0.2)
    assert a.delay_sum == pytest.approx(0.8)
    assert a.delay_sq_sum == pytest.approx(0.11)
    assert b.sent == 5  # the argument is left alone


# --- DelayLine ------------------------------------------------------------------------------


def test_delay_line_orders_by_due_time() -> None:
    line: DelayLine[str] = DelayLine()
    line.push("c", 3.0)
    line.push("a", 1.0)
    line.push("b", 2.0)
    assert len(line) == 3
    assert line.next_due() == 1.0
    assert line.pop_due(2.5) == ["a", "b"]
    assert len(line) == 1
    assert line.next_due() == 3.0
    assert line.pop_due(10.0) == ["c"]
    assert line.next_due() is None
    assert len(line) == 0


def test_delay_line_ties_keep_push_order() -> None:
    line: DelayLine[dict[str, int]] = DelayLine()  # unorderable items
    items = [{"i": i} for i in range(5)]
    for item in items:
        line.push(item, 1.0)
    line.push({"i": -1}, 0.5)
    assert line.pop_due(1.0) == [{"i": -1}, *items]


def test_delay_line_pop_with_nothing_due() -> None:
    line: DelayLine[int] = DelayLine()
    assert line.pop_due(100.0) == []
    line.push(1, 5.0)
    assert line.pop_due(4.999) == []
    assert len(line) == 1
    assert line.pop_due(5.0) == [1]  # due <= now is due


def test_delay_line_rejects_non_finite_due() -> None:
    line: DelayLine[int] = DelayLine()
    with pytest.raises(ValueError, match="due"):
        line.push(1, math.nan)


def test_delay_line_with_link_model() -> None:
    model = LinkModel(LinkConfig(latency=0.05, jitter=0.02), 1, "d")
    line: DelayLine[int] = DelayLine()
    for i in range(100):
        decision = model.decide()
        line.push(i, 0.01 * i + decision.delay)
    out = line.pop_due(math.inf)
    assert sorted(out) == list(range(100))
    assert out != list(range(100))  # jitter reorders messages, as a real network can
