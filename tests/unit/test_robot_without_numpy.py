"""A GCF robot process runs without numpy (README, *What a robot's tick costs*): numpy is
about 14 MB of every robot's RSS, and its tick is plain floats.

The first test runs, in a fresh interpreter, what a robot process does from its scenario
file to a membership change (and what a ``robot --connect`` joiner does with the roster it
is admitted by), and fails if numpy (or scipy, networkx, matplotlib) got imported. The
others hold the plain-Python pieces the scenario now uses to the numpy references of
:mod:`gcf_mesh.core` they replace on that path.
"""

from __future__ import annotations

import json
import math
import random
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from gcf_mesh.core.assignment import min_cost_assignment
from gcf_mesh.core.formations import SHAPES, assign_slots, shape_slots, slots_to_world
from gcf_mesh.core.graph import grouped_neighbours
from gcf_mesh.core.shapes import world_points
from gcf_mesh.core.topology import Topology, grouped_adjacency
from gcf_mesh.laws import load_scenario, with_options, with_topology
from gcf_mesh.membership import encode_members, plan_failover, plan_join, plan_leave
from gcf_mesh.messages import Roster, encode
from gcf_mesh.scenario import Scenario
from gcf_mesh.scenario.sections import assign_slots_plain, has_close_pair
from gcf_mesh.scenario.topology import most_heard

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
HEAVY = ("numpy", "scipy", "networkx", "matplotlib")

# What a robot process runs, with an in-memory transport instead of Zenoh: it loads its
# scenario as `python -m gcf_mesh.nodes.robot` does, builds every robot's node, ticks them
# (the leader on its path, followers on their neighbours' states), follows three roster
# changes (a join, a leave, then the path leader's loss: a failover) to their effective
# ticks and ticks again; then builds the joiner from its roster, as gcf_mesh.nodes.join
# does. It prints the heavy modules loaded.
ROBOT_SCRIPT = """
import json, sys, time
import gcf_mesh.cli  # the entry point of `gcf-mesh robot --connect`
import gcf_mesh.nodes.join
import gcf_mesh.nodes.robot
from gcf_mesh.membership import decode_members
from gcf_mesh.messages import PlantPose, Roster, RobotState, decode
from gcf_mesh.nodes.cli_args import scenario_or_exit
from gcf_mesh.nodes.robot import RobotNode
from gcf_mesh.nodes.runtime import StopFlag
from gcf_mesh.laws import parse_scenario
from gcf_mesh.transport import MemoryBus, MemoryTransport

job = json.load(sys.stdin)
rosters = [decode(bytes.fromhex(h), Roster) for h in job["rosters"]]
scenario = scenario_or_exit(job["config"])
bus = MemoryBus()


def node_for(s, rid):
    return RobotNode(s, rid, MemoryTransport(bus), "nonumpy", StopFlag())


def tick(nodes, k):
    now = k * nodes[0].s.dt
    for node in nodes:
        s = node.s
        x, y, th = s.robots[s.index(node.id)].pose
        node.pose = PlantPose(node.id, k + 1, k, now, time.time(), (x, y, th))
        for j in node.neighbours:
            jx, jy, jth = s.robots[s.index(j)].pose
            node.states[j] = RobotState(
                j, k + 1, k, now, time.time(), (jx, jy, jth), (0.0, 0.0), (jx, jy),
                (jth, 0.0, 0.0), s.slots[j], 0,
            )
        node.step(k, now)
        assert node.estimate[0] == now  # its law ran (a robot that cannot act keeps the old)


nodes = [node_for(scenario, rid) for rid in scenario.ids]
tick(nodes, 0)
for roster in rosters:
    for node in nodes:
        node.roster.offer(roster, None, time.time())
        node._follow_roster(roster.effective_tick)
    nodes = [n for n in nodes if not n.removed]
    assert all(n.s.ids == decode_members(scenario, roster.members).ids for n in nodes)
    tick(nodes, roster.effective_tick)
assert any(n.controller.is_leader and n.id != scenario.path_leader for n in nodes)
# The failover rule itself is plain Python too (any node could run it).
from gcf_mesh.membership import elect_successor
assert elect_successor(scenario, scenario.path_leader) is not None
if job["newcomer"] is not None:
    first = rosters[0]
    joined = decode_members(parse_scenario(first.scenario, "<roster>"), first.members)
    newcomer = node_for(joined, job["newcomer"])
    newcomer.roster.start_at(first.version)
    tick([newcomer], first.effective_tick)
print(json.dumps([m for m in job["heavy"] if m in sys.modules]))
"""


def _roster(s: Scenario, version: int, tick: int) -> str:
    return encode(
        Roster(
            version=version,
            effective_tick=tick,
            start_wall=time.time(),
            time_scale=1.0,
            scenario=s.text,
            members=encode_members(s),
            replies={},
        )
    ).hex()


@pytest.mark.parametrize(
    ("config", "law", "topology"),
    [
        ("fig09_triangle.yaml", "gcf", None),  # optimal slot assignment
        ("fig11_flat.yaml", "gcf", None),  # flat topology
        ("grouped20.yaml", "gcf", None),  # groups of five
        ("fig12_grouped.yaml", "kanayama", None),
        ("fig12_grouped.yaml", "lpsi", None),
        ("fig12_grouped.yaml", "gcf", {"mode": "star"}),
        ("fig12_grouped.yaml", "gcf", {"mode": "nearest", "k": 1}),  # joins refused
        ("fig12_grouped.yaml", "gcf", {"mode": "range", "radius": 20.0}),
    ],
)
def test_a_formation_robot_process_never_imports_numpy(
    config: str, law: str, topology: dict[str, object] | None, tmp_path: Path
) -> None:
    path = tmp_path / config
    spec = with_options(load_scenario(CONFIGS / config), law=law)
    if topology is not None:
        spec = with_topology(spec, **topology)
    path.write_text(spec.text)
    base = load_scenario(path)
    assert base.law == law and base.clock.mode == "realtime"
    assert isinstance(base, Scenario)
    joins = base.topology_mode != "nearest"
    join = plan_join(base, group=base.groups[-1].name) if joins else None
    grown = join.scenario if join is not None else base
    leaver = next(
        r for r in grown.ids if r != grown.path_leader and (join is None or r != join.robot_id)
    )
    shrunk = plan_leave(grown, leaver)
    # The path leader lost: a successor leads from the last change on.
    failed_over, _ = plan_failover(shrunk, shrunk.path_leader, path_index=0)
    changes = [grown, shrunk, failed_over] if join is not None else [shrunk, failed_over]
    job = {
        "config": str(path),
        "rosters": [_roster(s, v + 1, 10 * (v + 1)) for v, s in enumerate(changes)],
        "newcomer": join.robot_id if join is not None else None,
        "heavy": HEAVY,
    }
    out = subprocess.run(
        [sys.executable, "-c", ROBOT_SCRIPT],
        input=json.dumps(job),
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout.splitlines()[-1]) == []


def test_the_subprocess_check_sees_numpy_when_it_is_imported() -> None:
    """The check above can fail: a PFC robot (which runs the numpy core) imports numpy."""
    code = (
        "import sys; from gcf_mesh.nodes.cli_args import scenario_or_exit; "
        "from gcf_mesh.laws import law_of; "
        f"s = scenario_or_exit({str(CONFIGS / 'fig13_spiral_pfc.yaml')!r}); "
        "law_of(s).controller(s, s.ids[0], None); print('numpy' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "True"


# --- The plain-Python pieces, held to the numpy core --------------------------------------


GCF_CONFIGS = sorted(p.name for p in CONFIGS.glob("*.yaml") if load_scenario(p).law != "pfc")


@pytest.mark.parametrize("config", GCF_CONFIGS)
def test_neighbours_and_weights_are_the_adjacency_matrix(config: str) -> None:
    s = load_scenario(CONFIGS / config)
    a = s.adjacency
    assert not a.flags.writeable
    for i, rid in enumerate(s.ids):
        row = np.flatnonzero(a[i])
        assert s.neighbours(rid) == tuple(s.ids[j] for j in row)
        assert s.weights(rid) == {s.ids[j]: a[i, j] for j in row}


def test_grouped_neighbours_are_the_rows_of_grouped_adjacency() -> None:
    rng = random.Random(7)
    for _ in range(300):
        n = rng.randint(1, 30)
        order = list(range(n))
        rng.shuffle(order)
        cuts = sorted(rng.sample(range(1, n), rng.randint(0, n - 1))) if n > 1 else []
        groups = [order[a:b] for a, b in zip([0, *cuts], [*cuts, n], strict=True)]
        leaders = [rng.choice(g) for g in groups]
        lead = rng.choice(leaders)
        a = grouped_adjacency(groups, leaders, lead, n)
        for i in range(n):
            assert grouped_neighbours(groups, leaders, lead, i) == np.flatnonzero(a[i]).tolist()


def test_eq15_graphs_always_reach_every_robot_from_the_path_leader() -> None:
    """Why parsing checks the spanning tree of explicit matrices only: a grouped or flat
    graph (the path leader leads a group) always has one rooted at the path leader."""
    rng = random.Random(13)
    for _ in range(300):
        n = rng.randint(1, 25)
        order = list(range(n))
        rng.shuffle(order)
        cuts = sorted(rng.sample(range(1, n), rng.randint(0, n - 1))) if n > 1 else []
        groups = [order[a:b] for a, b in zip([0, *cuts], [*cuts, n], strict=True)]
        leaders = [rng.choice(g) for g in groups]
        lead = rng.choice(leaders)
        for blocks, heads in ((groups, leaders), ([list(range(n))], [lead])):
            assert lead in Topology(grouped_adjacency(blocks, heads, lead, n)).roots()


def test_the_default_leader_of_an_explicit_matrix_is_topologys() -> None:
    rng = random.Random(3)
    for _ in range(500):
        n = rng.randint(1, 9)
        rows = [
            [0.0 if i == j else rng.choice([0.0, 0.1, 0.2, 0.3, 1.0, 2.5]) for j in range(n)]
            for i in range(n)
        ]
        assert most_heard(rows) == Topology(np.array(rows)).leader()


def test_the_plain_assignment_is_scipys_ties_included() -> None:
    rng = random.Random(11)
    for trial in range(3000):
        n = rng.randint(0, 9)
        if trial % 3 == 0:
            cost = [[rng.random() for _ in range(n)] for _ in range(n)]
        elif trial % 3 == 1:  # many equal costs
            cost = [[float(rng.randint(0, 2)) for _ in range(n)] for _ in range(n)]
        else:  # squared distances between points of a small grid: ties by symmetry
            pts = [(rng.randint(-1, 1), rng.randint(-1, 1)) for _ in range(2 * n)]
            cost = [
                [float((p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2) for q in pts[n:]] for p in pts[:n]
            ]
        _, cols = linear_sum_assignment(np.array(cost, dtype=float).reshape(n, n))
        assert min_cost_assignment(cost) == cols.tolist(), cost


def test_slot_assignment_is_assign_slots() -> None:
    """What the scenario assigns equals the core's assign_slots, on formations of every
    shape from starts around them (some on the very slots, for ties)."""
    rng = random.Random(5)
    for trial in range(300):
        shape = SHAPES[trial % len(SHAPES)]
        n = rng.randint(1, 12)
        slots = shape_slots(shape, n, rng.choice([0.5, 1.0, 2.0]))
        anchor = (rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi))
        world = slots_to_world(anchor, slots)
        assert world_points(anchor, [tuple(p) for p in slots]) == [tuple(p) for p in world]
        starts = [
            tuple(world[rng.randrange(n)]) if rng.random() < 0.3 else (rng.uniform(-9, 9), 0.0)
            for _ in range(n)
        ]
        targets = [tuple(p) for p in world]
        assert assign_slots_plain(starts, targets) == assign_slots(np.array(starts), world).tolist()


def test_the_close_pair_check_is_the_all_pairs_minimum() -> None:
    rng = random.Random(9)
    for _ in range(500):
        n = rng.randint(1, 12)
        pts = [
            (rng.choice([0.0, 1.0, 1.0 + 5e-7, 2.0]), rng.choice([0.0, 4e-7, 1.0]))
            for _ in range(n)
        ]
        arr = np.array(pts)
        gaps = np.hypot(*(arr[:, None, :] - arr[None, :, :]).transpose(2, 0, 1))
        np.fill_diagonal(gaps, np.inf)
        assert has_close_pair(pts, 1e-6) == bool(n > 1 and gaps.min() < 1e-6)
