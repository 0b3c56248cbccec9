"""The compiled link draws (:mod:`gcf_mesh.netem.streams`) are numpy's, bit for bit: the
generator's seeding, its normal draws (the ziggurat, its wedges and its tail), and every
decision of every kind of link across blocks, as :func:`~gcf_mesh.netem.schedule.
link_decisions` and the runtime's :class:`~gcf_mesh.netem.LinkModel` make them; the newest
message each receiver holds, as the schedule's steps give it; and a whole run's links."""

from __future__ import annotations

import numpy as np
import pytest

from gcf_mesh.laws import load_scenario
from gcf_mesh.laws.gcf import simulate as gcf_sim
from gcf_mesh.netem import LinkConfig, LinkModel, link_seed
from gcf_mesh.netem.schedule import link_decisions, lockstep_arrivals, newest_usable
from gcf_mesh.netem.streams import link_draws, link_newest, pcg64_state, standard_normals
from tests.unit.test_sim_network import BURST, CONFIGS_UNDER_TEST, FIG8, NETWORKS, _with

KEYS = [0, 1, 2**32 - 1, 2**32, 2**63, 2**64 - 1, 0x9E3779B97F4A7C15]


def test_the_generator_is_seeded_as_numpys() -> None:
    rng = np.random.default_rng(7)
    keys = KEYS + [int(k) * 2 + 1 for k in rng.integers(0, 2**63, 200, dtype=np.int64)]
    keys += [link_seed(s, f"robot/{s}->robot/{s + 1}") for s in range(50)]
    for key in keys:
        state = np.random.PCG64(key).state["state"]
        assert pcg64_state(key) == (state["state"], state["inc"]), key


@pytest.mark.parametrize("key", [*KEYS[:3], link_seed(3, "plant->robot/1")])
def test_normal_draws_are_numpys_wedges_and_tail_included(key: int) -> None:
    """200,000 draws: about 2,500 fall in the ziggurat's wedges and some 40 in its tail
    (beyond 3.65), each a different path through the sampler."""
    want = np.random.Generator(np.random.PCG64(key)).standard_normal(200_000)
    got = standard_normals(key, 200_000)
    assert np.abs(want).max() > 3.6542  # the tail was drawn
    assert np.array_equal(got, want)


@pytest.mark.parametrize(
    "config",
    [
        *CONFIGS_UNDER_TEST,
        LinkConfig(latency=0.02, jitter=0.5, loss=0.0),  # delays clipped at 0
        LinkConfig(jitter=0.03, jitter_dist="uniform", burst=BURST),
    ],
)
def test_every_decision_is_the_link_models(config: LinkConfig) -> None:
    count = 700  # across block boundaries (256 draws a block)
    names = [f"robot/{j}->robot/1" for j in range(2, 6)] + ["plant->robot/1", "robot/1->plant"]
    keys = [link_seed(42, name) for name in names]
    delivered, delay = link_draws([config] * len(names), keys, count)
    assert delivered.shape == delay.shape == (len(names), count)
    for n, name in enumerate(names):
        want_delivered, want_delay = link_decisions(config, 42, name, count)
        assert np.array_equal(delivered[n], want_delivered), name
        assert np.array_equal(delay[n], want_delay), name
        model = LinkModel(config, 42, name)
        decisions = [model.decide() for _ in range(count)]
        assert delivered[n].tolist() == [d.delivered for d in decisions]
    # Links of different kinds in one batch are each their own.
    mixed = [config, LinkConfig(), LinkConfig(loss=1.0)]
    got, got_delay = link_draws(mixed, keys[:3], count)
    for n, c in enumerate(mixed):
        want_delivered, want_delay = link_decisions(c, 42, names[n], count)
        assert np.array_equal(got[n], want_delivered) and np.array_equal(got_delay[n], want_delay)


def test_no_message_no_link_and_a_negative_count() -> None:
    delivered, delay = link_draws([LinkConfig(loss=0.5)], [5], 0)
    assert delivered.shape == (1, 0) and delay.shape == (1, 0)
    assert link_draws([], [], 10)[0].shape == (0, 10)
    with pytest.raises(ValueError, match="count"):
        link_draws([LinkConfig(loss=0.5)], [5], -1)


@pytest.mark.parametrize("min_ticks", [0, 1])
@pytest.mark.parametrize(
    "config",
    [*CONFIGS_UNDER_TEST, LinkConfig(latency=0.05), LinkConfig(latency=0.6, jitter=0.3)],
)
def test_the_newest_held_is_the_schedules(config: LinkConfig, min_ticks: int) -> None:
    """One pass a link equals the schedule's three steps: whole-tick delays (0.05 s at
    dt 0.05) not rounded up, delays past the run's end, late old messages."""
    ticks, dt = 600, 0.05
    names = ["robot/2->robot/1", "plant->robot/3", "robot/3->plant"]
    keys = [link_seed(8, name) for name in names]
    got = link_newest([config] * 3, keys, ticks, dt, np.full(3, min_ticks))
    for n, name in enumerate(names):
        delivered, delay = link_decisions(config, 8, name, ticks)
        want = newest_usable(lockstep_arrivals(delivered, delay, dt, min_ticks), ticks)
        assert got[n].tolist() == want.tolist(), name
    assert link_newest([config], keys[:1], 0, dt, np.zeros(1)).shape == (1, 0)


@pytest.mark.parametrize(
    "network",
    ["lossy", "lossy, bursty, per link", "capacity, ideal links", "capacity, lossy"],
)
def test_the_compiled_schedules_are_the_references(
    network: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every link of a run and the receivers' counts, decided compiled and with
    ``GCF_MESH_JIT=0`` (:func:`~gcf_mesh.netem.schedule.link_decisions`): the same."""
    s = _with(load_scenario(FIG8), NETWORKS[network])  # type: ignore[arg-type]
    lead = s.index(s.path_leader)
    fol = np.array([i for i in range(len(s.robots)) if i != lead], dtype=np.intp)
    runs = []
    for jit in ("1", "0"):
        monkeypatch.setenv(gcf_sim.JIT_ENV, jit)
        load: dict[str, int] = {}
        runs.append((gcf_sim._link_schedules(s, fol, s.steps + 1, load), load))
    (fast, fast_load), (ref, ref_load) = runs
    for field in ("pose", "command", "state", "receiver", "sender", "weight", "starts"):
        assert np.array_equal(getattr(fast, field), getattr(ref, field)), field
    assert fast_load == ref_load
