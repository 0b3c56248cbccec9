"""A receiver's capacity (``network.receiver``): the first-come first-served queue
(:mod:`gcf_mesh.netem.queue`) under, at and over capacity; the runtime's :class:`Receiver`
in both clocks; the scenario section and its errors through ``gcf-mesh validate``; the
link statistics' new, optional counters; and ``gcf-mesh sim`` of Fig. 12 flat and grouped
under a capacity only the flat graph exceeds."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from gcf_mesh.laws import law_of, load_scenario
from gcf_mesh.laws.gcf import simulate as gcf_sim
from gcf_mesh.messages import LinkReport, decode, encode
from gcf_mesh.netem import (
    LinkConfig,
    LinkStats,
    ReceiverConfig,
    ReceiverQueue,
    link_seed,
    queue_waits,
)
from gcf_mesh.netem.queue import tie_rank
from gcf_mesh.netem.schedule import tie_ranks
from gcf_mesh.nodes.runtime import LinkIn, Receiver
from gcf_mesh.scenario import NetworkSpec, Scenario

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
FIG12 = CONFIGS / "fig12_grouped.yaml"


# --- The queue --------------------------------------------------------------------------


def test_under_capacity_nothing_waits() -> None:
    # 100 messages/s, arrivals 20 ms apart (50/s): every one finds the receiver idle.
    arrivals = [0.02 * k for k in range(100)]
    assert queue_waits(ReceiverConfig(100.0, 0), arrivals) == [0.0] * 100


def test_a_burst_queues_with_growing_waits_and_drops_exactly_what_exceeds_the_queue() -> None:
    # 10 messages at once, 100/s, room for 4: one served at once, four wait 10, 20, 30,
    # 40 ms, five dropped.
    waits = queue_waits(ReceiverConfig(100.0, 4), [1.0] * 10)
    assert waits[:5] == pytest.approx([0.0, 0.01, 0.02, 0.03, 0.04], abs=1e-12)
    assert waits[5:] == [None] * 5
    # Deliveries at 1.00, 1.01, 1.02, 1.03, 1.04: at 1.025 two still wait (1.03, 1.04),
    # so there is room for two more, behind them.
    server = ReceiverQueue(ReceiverConfig(100.0, 4))
    for _ in range(10):
        server.offer(1.0)
    assert server.offer(1.025) == pytest.approx(0.025, abs=1e-12)  # delivered at 1.05
    assert server.offer(1.025) == pytest.approx(0.035, abs=1e-12)
    assert server.offer(1.025) is None  # four waiting: full


def test_a_queue_of_zero_drops_whatever_finds_the_receiver_busy() -> None:
    waits = queue_waits(ReceiverConfig(10.0, 0), [0.0, 0.05, 0.1, 0.1, 0.25])
    assert waits == [0.0, None, 0.0, None, 0.0]


def test_ties_are_served_in_the_order_given_and_at_capacity_each_waits_its_turn() -> None:
    # Exactly at capacity (a message every 1/capacity s) nothing waits.
    assert queue_waits(ReceiverConfig(4.0, 0), [0.0, 0.25, 0.5, 0.75]) == [0.0] * 4
    # Two at once: the first given is served first.
    assert queue_waits(ReceiverConfig(4.0, 1), [0.0, 0.0]) == [0.0, 0.25]


def test_a_huge_capacity_changes_nothing_bit_for_bit() -> None:
    rng = np.random.default_rng(0)
    arrivals = np.sort(rng.uniform(0.0, 10.0, 2000)).tolist()
    assert queue_waits(ReceiverConfig(1e9, 0), arrivals) == [0.0] * 2000


def test_the_config_refuses_absurd_values() -> None:
    for capacity in (0.0, -1.0, float("inf"), float("nan")):
        with pytest.raises(ValueError, match="capacity"):
            ReceiverConfig(capacity, 1)
    for queue in (-1, 1.5, True):
        with pytest.raises(ValueError, match="queue"):
            ReceiverConfig(1.0, queue)  # type: ignore[arg-type]


# --- The runtime's receiver ---------------------------------------------------------------


def test_a_lockstep_receiver_serves_by_tick_and_counts_per_link() -> None:
    # dt 0.05, 15 messages/s (less than one a tick), room for one: three ideal links'
    # states of tick 0 arrive at once; one is usable at tick 1, one waits 67 ms (so from
    # tick 2), one is dropped.
    rx: Receiver[str] = Receiver(ReceiverConfig(15.0, 1), 0.05)
    links = {j: LinkIn[str].create(f"robot/{j}->robot/9", LinkConfig(), 0, 0.05) for j in (3, 1, 2)}
    for j, link in links.items():
        assert rx.offer_at_tick(link, j, f"s{j}", 0, min_ticks=1)
    rx.serve(0, lockstep=True)
    assert len(rx) == 3  # nothing is served before the tick it could be used
    rx.serve(1, lockstep=True)
    # A tie, served in the links' seeded order (tie_rank of tick 0): the first at once,
    # the second a tick later, the third dropped.
    first, second, third = sorted(links, key=lambda j: tie_rank(link_seed(0, links[j].name), 0))
    assert links[first].due(1) == [f"s{first}"]
    assert links[second].due(1) == [] and links[second].due(2) == [f"s{second}"]
    assert links[third].due(9) == []
    assert [links[j].model.stats.queued for j in (first, second, third)] == [0, 1, 0]
    assert [links[j].model.stats.queue_dropped for j in (first, second, third)] == [0, 0, 1]
    assert links[third].model.stats.delivered == 1  # the link delivered it, the queue dropped it


def test_ties_are_ranked_afresh_every_tick_so_no_sender_is_always_dropped() -> None:
    # Eight ideal links into one receiver with room for 3 + 1 a tick: over 200 ticks each
    # sender is served and dropped, about as often as the others.
    rx: Receiver[int] = Receiver(ReceiverConfig(80.0, 3), 0.05)
    links = {j: LinkIn[int].create(f"robot/{j}->robot/9", LinkConfig(), 7, 0.05) for j in range(8)}
    for tick in range(200):
        for j, link in links.items():
            rx.offer_at_tick(link, j, tick, tick, min_ticks=1)
        rx.serve(tick, lockstep=True)
    dropped = [links[j].model.stats.queue_dropped for j in range(8)]
    assert sum(dropped) > 0 and min(dropped) > 0.5 * max(dropped), dropped


def test_the_array_ranks_equal_the_scalar_ones() -> None:
    key = link_seed(3, "robot/2->robot/1")
    n = np.arange(5000, dtype=np.int64)
    assert tie_ranks(key, n).tolist() == [tie_rank(key, int(k)) for k in n]


def test_a_realtime_receiver_serves_what_has_reached_it() -> None:
    rx: Receiver[str] = Receiver(ReceiverConfig(10.0, 2), 0.05)
    link = LinkIn[str].create("robot/1->robot/2", LinkConfig(latency=0.01), 0, 0.05)
    for k in range(4):
        rx.offer_at_time(link, 1, f"m{k}", 1.0)  # all reach it at 1.01
    rx.serve(1.0, lockstep=False)
    assert len(rx) == 4  # not yet arrived
    rx.serve(1.01, lockstep=False)
    assert link.due(1.01) == ["m0"]
    assert link.due(1.2) == ["m1"] and link.due(1.3) == ["m2"]  # at 1.11 and 1.21
    assert link.model.stats.queued == 2 and link.model.stats.queue_dropped == 1


# --- Link statistics ----------------------------------------------------------------------


def test_link_stats_carry_the_queue_counts_and_old_reports_still_read() -> None:
    stats = LinkStats(sent=10, delivered=9, dropped=1, queued=4, queue_dropped=2)
    assert LinkStats.from_dict(stats.as_dict()) == stats
    old = {k: v for k, v in stats.as_dict().items() if not k.startswith("queue")}
    assert LinkStats.from_dict(old) == dataclasses.replace(stats, queued=0, queue_dropped=0)
    links = {"robot/1->robot/2": stats.as_dict()}
    report = LinkReport("robot-2", 1.0, links, malformed=0, ticks=1, missed=0, skipped=0)
    assert decode(encode(report), LinkReport).links["robot/1->robot/2"]["queue_dropped"] == 2
    for bad in ({"queued": 8, "queue_dropped": 2}, {"queued": -1}, {"queue_dropped": 0.5}):
        with pytest.raises(ValueError, match="queue"):
            LinkStats.from_dict(stats.as_dict() | bad)
    total = LinkStats(delivered=1, sent=1, queued=1)
    total.merge(stats)
    assert (total.queued, total.queue_dropped) == (5, 2)


# --- The scenario -------------------------------------------------------------------------


def _validate(tmp_path: Path, receiver: object) -> subprocess.CompletedProcess[str]:
    data = yaml.safe_load(FIG12.read_text())
    data["network"] = {"receiver": receiver}
    path = tmp_path / "capacity.yaml"
    path.write_text(yaml.safe_dump(data))
    return subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "validate", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
    )


def _load(tmp_path: Path, network: dict[str, object], mode: str = "grouped") -> Scenario:
    data = yaml.safe_load(FIG12.read_text())
    data["network"] = network
    data["topology"]["mode"] = mode
    path = tmp_path / "ok.yaml"
    path.write_text(yaml.safe_dump(data))
    s = load_scenario(path)
    assert isinstance(s, Scenario)
    return s


def test_the_receiver_section_is_read_and_validated(tmp_path: Path) -> None:
    s = _load(tmp_path, {"receiver": {"capacity": 400, "queue": 20}})
    assert s.network.receiver == ReceiverConfig(400.0, 20)
    assert not s.network.ideal and s.network.emulated_field() == "network.receiver.capacity"
    assert s.network.receiver_of(4) == ReceiverConfig(400.0, 20)
    # Per robot: an override takes the default's unset fields; without a default, the
    # others are unlimited.
    s = _load(
        tmp_path,
        {
            "receiver": {"capacity": 400, "queue": 20},
            "receivers": [{"robot": 4, "capacity": 50}, {"robot": 5, "capacity": 9, "queue": 0}],
        },
    )
    assert s.network.receiver_of(4) == ReceiverConfig(50.0, 20)
    assert s.network.receiver_of(5) == ReceiverConfig(9.0, 0)
    assert s.network.receiver_of(6) == ReceiverConfig(400.0, 20)
    s = _load(tmp_path, {"receivers": [{"robot": 4, "capacity": 50, "queue": 1}]})
    assert s.network.receiver_of(6) is None and not s.network.ideal
    assert s.network.emulated_field() == "network.receivers[0].capacity"


def test_a_capacity_on_one_robot_queues_on_that_robot_only(tmp_path: Path) -> None:
    # A flat Fig. 12 follower hears 8 robots: robot 4 with 50 messages/s drops, the rest
    # unlimited.
    s = _load(tmp_path, {"receivers": [{"robot": 4, "capacity": 50, "queue": 2}]}, "flat")
    one = law_of(s).simulate(s).extras["receiver_load"]
    assert one["dropped"] > 0 and one["arrived"] == 8 * (s.steps + 1) - 8
    everyone = dataclasses.replace(s.network, receiver=ReceiverConfig(50.0, 2))
    every = law_of(s).simulate(dataclasses.replace(s, network=everyone)).extras["receiver_load"]
    assert every["dropped"] > 7 * one["dropped"]


@pytest.mark.parametrize(
    ("receivers", "field"),
    [
        ([{"robot": 99, "capacity": 1, "queue": 1}], "network.receivers[0].robot"),
        ([{"capacity": 1, "queue": 1}], "network.receivers[0].robot"),
        ([{"robot": 4, "capacity": 1}], "network.receivers[0].queue"),
        ([{"robot": 4, "capacity": -1, "queue": 1}], "network.receivers[0].capacity"),
        (
            [{"robot": 4, "capacity": 1, "queue": 1}, {"robot": 4, "capacity": 2, "queue": 1}],
            "network.receivers[1].robot",
        ),
        ({"robot": 4}, "network.receivers"),
    ],
)
def test_a_bad_receivers_list_exits_2_naming_the_entry(
    tmp_path: Path, receivers: object, field: str
) -> None:
    data = yaml.safe_load(FIG12.read_text())
    data["network"] = {"receivers": receivers}
    path = tmp_path / "capacity.yaml"
    path.write_text(yaml.safe_dump(data))
    proc = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "validate", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and field in proc.stderr, proc.stderr
    assert "capacity.yaml" in proc.stderr and "Traceback" not in proc.stderr


@pytest.mark.parametrize(
    ("receiver", "field", "expected"),
    [
        ({"capacity": 0, "queue": 1}, "network.receiver.capacity", "> 0"),
        ({"capacity": float("inf"), "queue": 1}, "network.receiver.capacity", "finite"),
        ({"capacity": 1e12, "queue": 1}, "network.receiver.capacity", "<= 1e+09"),
        ({"capacity": 100, "queue": -1}, "network.receiver.queue", ">= 0"),
        ({"capacity": 100, "queue": 2.5}, "network.receiver.queue", "an integer"),
        ({"capacity": 100}, "network.receiver.queue", ""),
        ({"capacity": 100, "queue": 1, "robots": 3}, "robots", ""),
        ("fast", "network.receiver", ""),
        ({"capacity": 1, "queue": 1, "x": 1}, "network.receiver", "x"),
    ],
)
def test_a_bad_receiver_section_exits_2_naming_file_and_field(
    tmp_path: Path, receiver: object, field: str, expected: str
) -> None:
    proc = _validate(tmp_path, receiver)
    assert proc.returncode == 2, proc.stdout
    assert "capacity.yaml" in proc.stderr and field in proc.stderr and expected in proc.stderr
    assert "Traceback" not in proc.stderr


# --- Fig. 12 flat and grouped ---------------------------------------------------------------


def test_a_capacity_only_the_flat_graph_exceeds_drops_on_the_flat_run_only(
    tmp_path: Path,
) -> None:
    # Nine robots at 20 Hz: a flat follower hears 8 (160 messages/s), a grouped one at most
    # 3 (60/s); 100/s with room for 5 is exceeded by the flat graph only.
    loads = {}
    for mode in ("flat", "grouped"):
        data = yaml.safe_load(FIG12.read_text())
        data["topology"]["mode"] = mode
        data["network"] = {"receiver": {"capacity": 100, "queue": 5}}
        path = tmp_path / f"{mode}.yaml"
        path.write_text(yaml.safe_dump(data))
        proc = subprocess.run(
            [sys.executable, "-m", "gcf_mesh", "sim", str(path), "--json"],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert proc.returncode == 0, proc.stderr
        loads[mode] = json.loads(proc.stdout)["receiver_load"]
    flat, grouped = loads["flat"], loads["grouped"]
    assert flat["dropped"] > 0 and grouped["dropped"] == 0, loads
    assert flat["arrived"] > grouped["arrived"] > 0


def test_without_a_capacity_sim_reports_no_receiver_load() -> None:
    s = load_scenario(FIG12)
    lossy = dataclasses.replace(s, network=NetworkSpec(LinkConfig(latency=0.05), {}))
    assert "receiver_load" not in law_of(lossy).simulate(lossy).extras


@pytest.mark.parametrize("links", [LinkConfig(), LinkConfig(latency=0.05, jitter=0.01, loss=0.1)])
def test_a_huge_capacity_runs_the_simulator_bit_for_bit_as_none(links: LinkConfig) -> None:
    # The flat Fig. 11, every state of a tick arriving at once on ideal links (ties):
    # waits of nanoseconds never cross a tick, and the run is the network model's without
    # a capacity (on ideal links sim runs its ideal loop; the network model is compared).
    s = load_scenario(CONFIGS / "fig11_flat.yaml")
    assert isinstance(s, Scenario)
    free = dataclasses.replace(s, network=NetworkSpec(links, {}))
    huge = dataclasses.replace(s, network=NetworkSpec(links, {}, ReceiverConfig(1e9, 100)))
    run = law_of(huge).simulate(huge)
    _, poses, inputs = gcf_sim._run_network(free)
    assert np.array_equal(poses, run.poses) and np.array_equal(inputs, run.inputs)
    load = run.extras["receiver_load"]
    assert load["dropped"] == load["late"] == 0 and load["arrived"] > 0
