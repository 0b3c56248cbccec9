"""``gcf-mesh sim`` on an emulated network: the schedule of link decisions equals the
runtime's link models decision for decision; the simulator equals a whole lockstep mesh
(plant and robot nodes on an in-memory bus) at every tick over lossy, delayed, bursty links;
what a lost, old or too old state does; seeds; the ideal network's run unchanged; and the
laws whose simulator models no network refuse one."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from gcf_mesh import keys
from gcf_mesh.core.control import consensus_reference, edge_consensus_reference
from gcf_mesh.errors import ScenarioError
from gcf_mesh.laws import LAWS, law_of, load_scenario, parse_scenario, with_options
from gcf_mesh.laws.gcf import simulate as gcf_sim
from gcf_mesh.messages import Control, encode
from gcf_mesh.netem import GilbertElliott, LinkConfig, LinkModel, ReceiverConfig
from gcf_mesh.netem.schedule import NEVER, link_decisions, lockstep_arrivals, newest_usable
from gcf_mesh.nodes.plant import PlantNode
from gcf_mesh.nodes.robot import RobotNode
from gcf_mesh.nodes.runtime import LinkIn, StopFlag
from gcf_mesh.scenario import PLANT, ClockSpec, NetworkSpec, Scenario
from gcf_mesh.transport import MemoryBus, MemoryTransport

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
FIG8 = CONFIGS / "fig08_triangle_column.yaml"
FIG9 = CONFIGS / "fig09_triangle.yaml"

BURST = GilbertElliott(p_good_to_bad=0.05, p_bad_to_good=0.3, loss_good=0.01, loss_bad=0.9)
LOSSY = LinkConfig(latency=0.05, jitter=0.01, loss=0.1)
CONFIGS_UNDER_TEST = [
    LinkConfig(),
    LOSSY,
    LinkConfig(latency=0.03, jitter=0.02, jitter_dist="uniform", loss=0.2),
    LinkConfig(latency=0.1, burst=BURST),
    LinkConfig(latency=0.01, jitter=0.05, loss=0.05, burst=BURST),
    LinkConfig(loss=1.0),
]


# --- The schedule equals the link models --------------------------------------------------


@pytest.mark.parametrize("config", CONFIGS_UNDER_TEST)
def test_link_decisions_equal_the_link_model_decision_for_decision(config: LinkConfig) -> None:
    count = 700  # across block boundaries (256 draws a block)
    delivered, delay = link_decisions(config, 42, "robot/2->robot/1", count)
    model = LinkModel(config, 42, "robot/2->robot/1")
    decisions = [model.decide() for _ in range(count)]
    assert delivered.tolist() == [dec.delivered for dec in decisions]
    # Exactly the same floats where delivered (the model reports 0 for a lost message).
    assert [float(x) for x, ok in zip(delay, delivered, strict=True) if ok] == [
        dec.delay for dec in decisions if dec.delivered
    ]
    assert link_decisions(config, 42, "robot/2->robot/1", 0)[0].size == 0


@pytest.mark.parametrize("min_ticks", [0, 1])
@pytest.mark.parametrize("config", CONFIGS_UNDER_TEST)
def test_newest_usable_equals_what_a_lockstep_receiver_holds(
    config: LinkConfig, min_ticks: int
) -> None:
    ticks, dt = 300, 0.05
    # The runtime's receiving end: offered every tick's message, taking what is due.
    link: LinkIn[int] = LinkIn.create("plant->robot/3", config, 9, dt)
    held, runtime = -1, []
    for k in range(ticks):
        link.offer_at_tick(k, k, min_ticks)
        for m in link.due(float(k)):
            held = max(held, m)
        runtime.append(held)
    delivered, delay = link_decisions(config, 9, "plant->robot/3", ticks)
    arrivals = lockstep_arrivals(delivered, delay, dt, min_ticks)
    assert newest_usable(arrivals, ticks).tolist() == runtime


def test_a_delay_of_whole_ticks_does_not_round_up_and_nothing_arrives_before_it_is_sent() -> None:
    delivered = np.ones(5, dtype=bool)
    # 1e-12 s is within the rounding epsilon: no tick; 0.06 s rounds up to 2 ticks.
    delay = np.array([0.0, 0.1, 0.05 * 3, 1e-12, 0.06])
    assert lockstep_arrivals(delivered, delay, 0.05, 0).tolist() == [0, 3, 5, 3, 6]
    assert lockstep_arrivals(delivered, delay, 0.05, 1).tolist() == [1, 3, 5, 4, 6]
    lost = lockstep_arrivals(np.zeros(2, dtype=bool), np.zeros(2), 0.05, 0)
    assert newest_usable(lost, 5).tolist() == [-1] * 5
    # A late old message never replaces a newer one.
    assert newest_usable(np.array([4, 1, 2]), 6).tolist() == [-1, 1, 2, 2, 2, 2]
    with pytest.raises(ValueError, match="count"):
        link_decisions(LOSSY, 0, "x", -1)


def test_newest_usable_equals_the_definition_on_random_arrivals() -> None:
    rng = np.random.default_rng(0)
    for _ in range(300):
        count, ticks = int(rng.integers(0, 30)), int(rng.integers(1, 40))
        arrivals = np.arange(count) + rng.integers(0, 8, count)
        arrivals[rng.random(count) < 0.3] = NEVER
        expected = [
            max((n for n in range(count) if arrivals[n] <= k), default=-1) for k in range(ticks)
        ]
        assert newest_usable(arrivals, ticks).tolist() == expected
    rows = np.stack([np.arange(10) + rng.integers(0, 5, 10) for _ in range(3)])
    assert newest_usable(rows, 12).tolist() == [newest_usable(r, 12).tolist() for r in rows]
    assert newest_usable(np.zeros((0, 5), dtype=np.int64), 7).shape == (0, 7)


@pytest.mark.parametrize("seed", range(5))
def test_the_consensus_over_edges_equals_the_reference_consensus(seed: int) -> None:
    """:func:`edge_consensus_reference` (each follower its own copy of each source) equals
    :func:`consensus_reference` (every follower weighing the same sources) when the edges
    carry the same sources."""
    rng = np.random.default_rng(seed)
    m, k = 7, 9
    weights = (rng.random((m, k)) < 0.5) * rng.random((m, k))
    weights[:, 0] += 0.1  # every follower hears someone
    positions, slots = rng.normal(size=(k, 2)) * 10, rng.normal(size=(k, 2)) * 3
    frames, own = rng.normal(size=(3, k)), rng.normal(size=(m, 2)) * 3
    ref = consensus_reference(weights, positions, slots, frames, own, 0.01)
    rows, cols = np.nonzero(weights > 0)  # row-major: grouped by follower
    starts = np.searchsorted(rows, np.arange(m))
    edge = edge_consensus_reference(
        starts, weights[rows, cols], positions[cols], slots[cols], frames[:, cols], own, 0.01
    )
    for a, b in ((ref.points, edge.points), (ref.velocities, edge.velocities)):
        assert np.allclose(a, b, atol=1e-12, rtol=0.0)
    assert np.allclose(ref.frames, edge.frames, atol=1e-12, rtol=0.0)
    with pytest.raises(ValueError, match="positive weight"):
        edge_consensus_reference(
            starts,
            0.0 * weights[rows, cols],
            positions[cols],
            slots[cols],
            frames[:, cols],
            own,
            0.01,
        )


# --- The simulator equals a lockstep mesh -----------------------------------------------


class RecordingPlant(PlantNode):
    """A lockstep plant that keeps every tick's poses and stops after ``until`` ticks."""

    until = 0

    def _lockstep(self) -> None:
        self.history = [self.poses.copy()]
        super()._lockstep()

    def _lockstep_tick(self) -> None:
        super()._lockstep_tick()
        self.history.append(self.poses.copy())
        if self.tick >= self.until:
            self.stop.set()


def _mesh(s: Scenario, ticks: int) -> np.ndarray:
    """Plant and robots of ``s`` in lockstep on a threaded in-memory bus; the plant's poses
    ``(ticks + 1, 3, N)`` of ticks 0 .. ``ticks``."""
    s = dataclasses.replace(s, clock=ClockSpec("lockstep", 1.0))
    bus = MemoryBus(threaded=True)
    stop = StopFlag(install=False)
    plant = RecordingPlant(s, MemoryTransport(bus), "r", stop)
    plant.until = ticks
    robots = [RobotNode(s, rid, MemoryTransport(bus), "r", stop) for rid in s.ids]
    loops = [threading.Thread(target=n.run_loop) for n in (plant, *robots)]
    for t in loops:
        t.start()
    feed = MemoryTransport(bus)
    time.sleep(0.05)
    feed.put(keys.control("r"), encode(Control(command="start", stamp=0.0, wall=time.time())))
    stop.wait(60.0)
    stop.set()
    for t in loops:
        t.join(10.0)
    bus.stop()
    assert not any(t.is_alive() for t in loops)
    assert plant.counters.missed == 0 and sum(r.counters.missed for r in robots) == 0
    assert plant.tick == ticks
    return np.array(plant.history)


def _with(s: Scenario, network: NetworkSpec, seed: int = 3, **options: Any) -> Scenario:
    """``s`` under ``options`` (``--law``, ``--consensus``: they re-read the file's text),
    then with ``network`` and ``seed``."""
    if options:
        s = with_options(s, **options)  # type: ignore[assignment]
    return dataclasses.replace(s, network=network, seed=seed)


def _fig8_links() -> dict[tuple[int | str, int | str], LinkConfig]:
    """Overrides on Fig. 8: a bursty edge, a slow plant link, an ideal command link."""
    return {
        (5, 3): LinkConfig(latency=0.02, burst=BURST),
        (PLANT, 2): LinkConfig(latency=0.12, jitter=0.03),
        (4, PLANT): LinkConfig(),
    }


def _only_states(config: LinkConfig, ids: tuple[int, ...]) -> NetworkSpec:
    """``config`` on every robot -> robot link, the plant's links ideal."""
    ideal = LinkConfig()
    plant = {(PLANT, r): ideal for r in ids} | {(r, PLANT): ideal for r in ids}
    return NetworkSpec(config, plant)  # type: ignore[arg-type]


NETWORKS = {
    "lossy": NetworkSpec(LOSSY, {}),
    "lossy, bursty, per link": NetworkSpec(
        LinkConfig(latency=0.05, jitter=0.01, loss=0.1, burst=BURST), _fig8_links()
    ),
    # States two ticks late, every other link ideal: the old states are extrapolated.
    "states 2 ticks late": _only_states(LinkConfig(latency=0.1), (1, 2, 3, 4, 5)),
    # Nearly every state lost, every other link ideal: followers brake and act by turns,
    # and republish their last estimates (across a formation switch, with its new slot).
    "states nearly all lost": _only_states(LinkConfig(loss=0.95), (1, 2, 3, 4, 5)),
    # A receive capacity below the load (ideal links: every state of a tick arrives at
    # once and queues), and one on lossy, jittered links with ties and overflow.
    "capacity, ideal links": NetworkSpec(LinkConfig(), {}, ReceiverConfig(30.0, 1)),
    "capacity, lossy": NetworkSpec(LOSSY, _fig8_links(), ReceiverConfig(45.0, 2)),
}


def _fig8_switching() -> Scenario:
    """Fig. 8 with its formation switched to a column at 1 s."""
    data = yaml.safe_load(FIG8.read_text())
    column = {"shape": "column", "spacing": 1.5}
    data["schedule"] = [{"t": 1.0, "group": "all", "formation": column}]
    s = parse_scenario(yaml.safe_dump(data), "fig8-switching.yaml")
    assert isinstance(s, Scenario) and s.schedule
    return s


@pytest.mark.parametrize(
    ("name", "options", "switching"),
    [
        ("lossy", {}, False),
        ("lossy, bursty, per link", {}, False),
        ("states 2 ticks late", {}, False),
        ("lossy, bursty, per link", {"law": "kanayama", "consensus": "position"}, False),
        ("lossy", {}, True),
        ("capacity, ideal links", {}, False),
        ("capacity, lossy", {}, False),
    ],
)
def test_sim_equals_a_lockstep_mesh_at_every_tick(
    name: str, options: dict[str, str], switching: bool
) -> None:
    base = _fig8_switching() if switching else load_scenario(FIG8)
    s = _with(base, NETWORKS[name], **options)  # type: ignore[arg-type]
    ticks = 40
    mesh = _mesh(s, ticks)
    run = law_of(s).simulate(s)
    for k in range(ticks + 1):
        assert np.allclose(mesh[k], run.poses[k], atol=1e-9, rtol=0.0), k
    # And the network changed the run: the ideal one is elsewhere.
    ideal = law_of(s).simulate(dataclasses.replace(s, network=NetworkSpec(LinkConfig(), {})))
    assert not np.allclose(ideal.poses[ticks], run.poses[ticks], atol=1e-3)
    if s.network.receiver is not None:
        # The capacity is exceeded: states were delayed and dropped, and that changed the
        # run (against the same links without a capacity).
        load = run.extras["receiver_load"]
        assert load["queued"] > 0 and load["dropped"] > 0, load
        free = dataclasses.replace(s.network, receiver=None)
        unlimited = law_of(s).simulate(dataclasses.replace(s, network=free))
        assert not np.allclose(unlimited.poses[ticks], run.poses[ticks], atol=1e-6)


def _random_network(s: Scenario, rng: np.random.Generator) -> NetworkSpec:
    """A different, often absurd, link on every link of ``s``: none, a whole-tick latency,
    one beyond ``max_age``, uniform or normal jitter, total loss, bursts."""

    def config() -> LinkConfig:
        kind = int(rng.integers(0, 7))
        if kind == 0:
            return LinkConfig()
        if kind == 1:
            return LinkConfig(latency=0.05 * int(rng.integers(1, 4)))
        if kind == 2:
            return LinkConfig(latency=float(rng.uniform(0.5, 0.8)))  # beyond max_age
        if kind == 3:
            return LinkConfig(latency=0.02, jitter=0.05, jitter_dist="uniform", loss=0.2)
        if kind == 4:
            return LinkConfig(loss=1.0)
        if kind == 5:
            return LinkConfig(latency=0.03, jitter=0.04, burst=BURST)
        return LinkConfig(jitter=0.08, loss=float(rng.uniform(0.0, 0.6)))

    ends: list[tuple[int | str, int | str]] = [(PLANT, r) for r in s.ids]
    ends += [(r, PLANT) for r in s.ids]
    ends += [(j, i) for i in s.ids for j in s.neighbours(i)]
    return NetworkSpec(config(), {end: config() for end in ends})


@pytest.mark.parametrize(("seed", "receiver"), [(0, None), (1, None), (2, None), (3, (60.0, 3))])
def test_sim_equals_a_lockstep_mesh_on_random_absurd_links(
    seed: int, receiver: tuple[float, int] | None
) -> None:
    base = load_scenario(FIG9)
    assert isinstance(base, Scenario)
    network = _random_network(base, np.random.default_rng(seed))
    if receiver is not None:
        network = dataclasses.replace(network, receiver=ReceiverConfig(*receiver))
    s = _with(base, network, seed=seed)
    ticks = 30
    mesh = _mesh(s, ticks)
    run = law_of(s).simulate(s)
    for k in range(ticks + 1):
        assert np.allclose(mesh[k], run.poses[k], atol=1e-9, rtol=0.0), k
    # The numpy reference agrees too.
    _, poses, _ = gcf_sim._run_network_numpy(s)
    assert np.allclose(poses, run.poses, atol=1e-12, rtol=0.0)


# --- What the model does with lost, old and too old states --------------------------------


@pytest.mark.parametrize(
    "config",
    [LinkConfig(loss=1.0), LinkConfig(latency=0.55)],
    ids=["every state lost", "every state older than max_age"],
)
def test_followers_without_a_fresh_state_brake_once_the_announcements_are_stale(
    config: LinkConfig,
) -> None:
    base = load_scenario(FIG9)
    assert isinstance(base, Scenario)
    s = _with(base, _only_states(config, base.ids))
    run = law_of(s).simulate(s)
    lead = s.index(s.path_leader)
    fol = [i for i in range(len(s.ids)) if i != lead]
    # The start announcement (stamp -dt) is fresh while t + dt <= max_age.
    last_fresh = max(k for k, t in enumerate(run.times) if t - (-s.dt) <= s.max_age)
    assert last_fresh == 9
    assert np.abs(run.inputs[: last_fresh + 1, :, fol]).max() > 0.1
    assert np.all(run.inputs[last_fresh + 1 :, :, fol] == 0.0)
    # The followers stand still from then on; the path leader drives its path.
    stopped = run.poses[last_fresh + 2 :, :, fol]
    assert np.allclose(stopped, stopped[0], atol=1e-12, rtol=0.0)
    assert np.abs(run.inputs[5:, 0, lead]).min() > 0.5
    assert run.convergence_time is None


def test_a_lost_state_is_not_used() -> None:
    """On Fig. 8's graph (Eq. 16) robot 2 hears robot 5 only: every state 5 -> 2 lost, it
    has its announcement while fresh and then brakes, while the others go on."""
    base = load_scenario(FIG8)
    assert isinstance(base, Scenario) and base.neighbours(2) == (5,)
    s = _with(base, NetworkSpec(LinkConfig(), {(5, 2): LinkConfig(loss=1.0)}))
    run = law_of(s).simulate(s)
    ideal = law_of(base).simulate(base)
    two = s.index(2)
    assert np.array_equal(run.inputs[0], ideal.inputs[0])  # the announcements: all it had
    assert np.all(run.inputs[10:, :, two] == 0.0)
    assert np.abs(run.inputs[10:, 0, s.index(3)]).max() > 0.1  # robot 3 hears 4 and 5


def test_a_pose_older_than_max_age_brakes_the_robot_and_the_plant_brakes_old_commands() -> None:
    base = load_scenario(FIG9)
    assert isinstance(base, Scenario)
    lead = base.path_leader
    # The path leader's pose comes 0.6 s late (> max_age 0.5 s): it never has a fresh one.
    s = _with(base, NetworkSpec(LinkConfig(), {(PLANT, lead): LinkConfig(latency=0.6)}))
    run = law_of(s).simulate(s)
    i = s.index(lead)
    assert np.all(run.inputs[:, :, i] == 0.0)
    assert np.allclose(run.poses[:, :, i], run.poses[0, :, i], atol=1e-12, rtol=0.0)
    # Its commands 0.6 s late: the plant holds none fresh, the leader never moves.
    s = _with(base, NetworkSpec(LinkConfig(), {(lead, PLANT): LinkConfig(latency=0.6)}))
    run = law_of(s).simulate(s)
    assert np.abs(run.inputs[2:, 0, i]).min() > 0.5  # it commands ...
    # ... and the plant brakes it
    assert np.allclose(run.poses[:, :, i], run.poses[0, :, i], atol=1e-12, rtol=0.0)


def test_seeds_reproduce_and_differ() -> None:
    base = load_scenario(FIG8)
    net = NetworkSpec(LinkConfig(latency=0.05, jitter=0.01, loss=0.1, burst=BURST), {})
    a = law_of(base).simulate(_with(base, net, seed=11))  # type: ignore[arg-type]
    b = law_of(base).simulate(_with(base, net, seed=11))  # type: ignore[arg-type]
    c = law_of(base).simulate(_with(base, net, seed=12))  # type: ignore[arg-type]
    assert np.array_equal(a.poses, b.poses) and np.array_equal(a.inputs, b.inputs)
    assert not np.allclose(a.poses, c.poses, atol=1e-6)


@pytest.mark.parametrize("options", [{}, {"law": "kanayama", "consensus": "position"}])
def test_the_ideal_network_runs_todays_simulator_and_the_network_model_agrees_with_it(
    options: dict[str, str], monkeypatch: pytest.MonkeyPatch
) -> None:
    s = load_scenario(FIG8)
    s = with_options(s, **options) if options else s
    assert isinstance(s, Scenario) and s.network.ideal
    _, poses, inputs, _ = gcf_sim._run_ideal(s)
    # The network model on the ideal network: the same run (its ages are t_k - t_(k-1)
    # rather than dt exactly, and its sums run over edges: rounding only).
    for model in (gcf_sim._run_network_numpy, gcf_sim._run_network_kernel):
        _, net_poses, net_inputs = model(s)
        assert np.allclose(net_poses, poses, atol=1e-12, rtol=0.0), model
        assert np.allclose(net_inputs, inputs, atol=1e-12, rtol=0.0), model

    def refuse(_: Scenario) -> None:
        raise AssertionError("the network model ran on an ideal network")

    # sim runs the kernel, deciding no link; with GCF_MESH_JIT=0, the ideal reference.
    monkeypatch.setattr(gcf_sim, "_run_network", refuse)
    run = gcf_sim.simulate(s)
    assert np.allclose(run.poses, poses, atol=1e-12, rtol=0.0)
    monkeypatch.setenv(gcf_sim.JIT_ENV, "0")
    run = gcf_sim.simulate(s)
    assert np.array_equal(run.poses, poses) and np.array_equal(run.inputs, inputs)


def test_a_network_model_beyond_its_memory_bound_is_refused_naming_the_field(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    s = _with(load_scenario(FIG8), NETWORKS["lossy"])  # type: ignore[arg-type]
    links = 2 * 5 + 9  # plant <-> 5 robots, and the 9 edges into Eq. 16's followers
    monkeypatch.setattr(gcf_sim, "MAX_LINK_TICKS", links * (s.steps + 1) - 1)
    with pytest.raises(ScenarioError, match=rf"network: .*{links} links x {s.steps + 1} ticks"):
        gcf_sim.simulate(s)
    monkeypatch.setattr(gcf_sim, "MAX_LINK_TICKS", links * (s.steps + 1))
    assert gcf_sim.simulate(s).times.size == s.steps + 1


def test_gcf_mesh_sim_runs_a_networked_file_as_the_simulator_does(tmp_path: Path) -> None:
    data = yaml.safe_load(FIG8.read_text())
    data["network"] = {"default": {"latency": 0.05, "jitter": 0.01, "loss": 0.1}}
    path = tmp_path / "net.yaml"
    path.write_text(yaml.safe_dump(data))
    proc = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "sim", str(path), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode in (0, 1), proc.stderr
    summary = json.loads(proc.stdout)
    spec = load_scenario(path)
    assert not spec.network.ideal
    run = law_of(spec).simulate(spec)
    assert summary == json.loads(json.dumps(run.summary()))
    ideal = law_of(spec).simulate(dataclasses.replace(spec, network=NetworkSpec(LinkConfig())))
    assert summary["convergence_time"] != ideal.summary()["convergence_time"]


# --- Laws whose simulator models no network ----------------------------------------------


@pytest.mark.parametrize(
    ("name", "network", "field"),
    [
        ("lpsi", {"default": {"loss": 0.1}}, "network.default.loss"),
        ("pfc", {"default": {"latency": 0.05}}, "network.default.latency"),
    ],
)
def test_a_law_without_a_network_model_refuses_an_emulated_network(
    name: str, network: dict[str, Any], field: str, tmp_path: Path
) -> None:
    data = yaml.safe_load((CONFIGS / LAWS[name].example).read_text())
    data["network"] = network
    spec = parse_scenario(yaml.safe_dump(data), "net.yaml")
    if spec.law != name:
        spec = with_options(spec, law=name)
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        law_of(spec).simulate(spec)
    path = tmp_path / "net.yaml"
    path.write_text(spec.text)
    proc = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "sim", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 2, proc.stderr
    assert f"{path}: {field}" in proc.stderr and name in proc.stderr
    assert proc.stdout == ""
    # Without the network it runs.
    ideal = dataclasses.replace(spec, network=NetworkSpec(LinkConfig(), {}))
    assert law_of(ideal).simulate(ideal).times.size > 0


def test_the_first_emulated_field_is_named() -> None:
    assert NetworkSpec(LinkConfig(), {}).emulated_field() is None
    assert NetworkSpec(LinkConfig(jitter=0.01), {}).emulated_field() == "network.default.jitter"
    net = NetworkSpec(LinkConfig(), {(1, 2): LinkConfig(burst=BURST)})
    assert net.emulated_field() == "network.links[from 1 to 2].burst" and not net.ideal


def test_a_range_graph_on_a_network_is_refused_not_simulated_as_a_fixed_one(
    tmp_path: Path,
) -> None:
    """The network paths emulate a fixed graph's edges; a range robot hears everyone and
    filters by distance: sim says so (exit 2 naming the field) instead of ignoring it."""
    data = yaml.safe_load((CONFIGS / "fig12_grouped.yaml").read_text())
    data["topology"] = {"mode": "range", "radius": 8.0}
    data["network"] = {"default": {"latency": 0.05, "loss": 0.1}}
    path = tmp_path / "range-lossy.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    with pytest.raises(ScenarioError, match="fixed graphs only, not topology range"):
        law_of(load_scenario(path)).simulate(load_scenario(path))
    done = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "sim", str(path)], capture_output=True, text=True
    )
    assert done.returncode == 2 and "network.default" in done.stderr, done.stderr
    data["network"] = {"default": {"latency": 0.0}}  # ideal: simulated, range and all
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    assert "cut_off_ticks" in law_of(load_scenario(path)).simulate(load_scenario(path)).extras
