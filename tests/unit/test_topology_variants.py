"""The graphs "without grouping" (README, *The model*): ``star``, ``nearest`` (k nearest at
the start plus the fewest spanning-tree edges) and ``range`` (whoever is within r metres,
per tick), in the core's notation (``A[i, j] = 1``: robot i hears robot j, ``D``,
``L = D - A``, a directed spanning tree rooted at the path leader); their scenario syntax
and its errors, ``gcf-mesh topology``, the membership code, and ``sim`` on each."""

from __future__ import annotations

import json
import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from gcf_mesh.cli import app
from gcf_mesh.core.graph import (
    in_range,
    nearest_graph,
    range_connecting_radius,
    range_graph,
    star_neighbours,
)
from gcf_mesh.core.topology import (
    Topology,
    nearest_adjacency,
    range_adjacency,
    star_adjacency,
)
from gcf_mesh.errors import ScenarioError
from gcf_mesh.fields import parse_yaml
from gcf_mesh.generate import generated_scenario
from gcf_mesh.laws import law_of, parse_formation, parse_scenario, with_options
from gcf_mesh.laws.hearing import Hearing
from gcf_mesh.membership import MembershipError, plan_failover, plan_join, plan_leave
from gcf_mesh.scenario import Scenario
from gcf_mesh.sweep import parse_topologies

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
FIG12 = CONFIGS / "fig12_grouped.yaml"
FIG12_RADIUS = 5.385164807134504  # the smallest radius connecting fig12's start (sqrt 29)


def fig12(topology: dict[str, Any], **changes: Any) -> Scenario:
    data = yaml.safe_load(FIG12.read_text())
    data["topology"] = topology
    data.update(changes)
    return parse_formation(yaml.safe_dump(data), "fig12")


def cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """``gcf-mesh ARGS`` in this process."""
    with pytest.raises(SystemExit) as info:
        app(list(args), prog_name="gcf-mesh")
    out = capsys.readouterr()
    code = info.value.code
    return (code if isinstance(code, int) else 1), out.out, out.err


def _reach(rows: list[list[int]], start: int) -> set[int]:
    """Robots ``start``'s information reaches (``rows[i]``: whom i hears)."""
    seen, frontier = {start}, [start]
    while frontier:
        frontier = [i for i, r in enumerate(rows) for j in frontier if j in r and i not in seen]
        seen.update(frontier)
    return seen


def _source_components(rows: list[list[int]]) -> int:
    """How many strongly connected components no other component feeds (by definition:
    a robot's component is a source when everyone who reaches it, it reaches back)."""
    n = len(rows)
    reach = [_reach(rows, j) for j in range(n)]
    comps = set()
    for u in range(n):
        upstream = {j for j in range(n) if u in reach[j]}
        if upstream <= reach[u]:
            comps.add(frozenset(j for j in upstream if j in reach[u]))
    return len(comps)


# --- star -------------------------------------------------------------------------------


def test_star_a_d_l_and_the_tree_to_the_leader() -> None:
    a = star_adjacency(2, 5)
    t = Topology(a)
    assert a[:, 2].tolist() == [1, 1, 0, 1, 1] and a.sum() == 4
    assert a[2].tolist() == [0, 0, 0, 0, 0]  # the path leader hears nobody
    assert t.in_degrees.tolist() == [1, 1, 0, 1, 1]
    assert t.out_degrees.tolist() == [0, 0, 4, 0, 0] and t.leader() == 2
    assert np.array_equal(t.laplacian, np.diag([1, 1, 0, 1, 1]) - a)
    assert t.roots() == [2] and t.spanning_tree() == [(2, 0), (2, 1), (2, 3), (2, 4)]
    assert np.allclose(t.eigenvalues().real, [0, 1, 1, 1, 1])
    assert [star_neighbours(2, i) for i in range(5)] == [[2], [2], [], [2], [2]]


# --- nearest ------------------------------------------------------------------------------


def test_nearest_hears_the_k_nearest_ties_to_the_lower_id() -> None:
    # Robot 1 at x = 1 is equally near robots 0 and 2: the tie goes to the lower key.
    pts = [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (3.0, 0.0)]
    rows, added = nearest_graph(pts, 1, 0)
    assert rows == [[], [0], [1], [2]] and added == []
    # Keys are ids: with ids 4, 3, 1, 2, robot 1 hears robot 2 (id 1) rather than robot 0
    # (id 4), and robot 2 hears robot 3 (id 2) rather than robot 1 (id 3).
    rows, added = nearest_graph(pts, 1, 0, keys=[4, 3, 1, 2])
    # Then nobody hears robot 0: {2, 3} hear each other and feed 1, so one edge is added,
    # from the robot of {2, 3} nearest robot 0 (robot 2, 2 m) to robot 0.
    assert added == [(2, 0)] and rows == [[], [2], [0, 3], [2]]
    a, added_m = nearest_adjacency(pts, 1, 0, keys=[4, 3, 1, 2])
    assert added_m == added and Topology(a).roots() == [0]
    assert a[2].tolist() == [1, 0, 0, 1]  # its nearest (3) and the added edge (0)


def test_nearest_adds_one_edge_per_source_component_the_shortest() -> None:
    # 0-1-2 near the leader (0); 3 and 4 hear each other 8 m away; 5 hears 4 farther on.
    pts = [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0), (10.0, 0.0), (11.0, 0.0), (20.0, 0.0)]
    rows, added = nearest_graph(pts, 1, 0)
    assert rows == [[], [0], [1], [2, 4], [3], [4]]
    # {3, 4} is the only source; {5} is fed by it: one edge, 3 hears 2 (8 m, the shortest).
    assert added == [(3, 2)]
    a, _ = nearest_adjacency(pts, 1, 0)
    t = Topology(a)
    assert t.roots() == [0] and a[0].sum() == 0
    assert t.in_degrees.tolist() == [0, 1, 1, 2, 1, 1]


@pytest.mark.parametrize("seed", range(40))
def test_nearest_on_random_starts_has_the_tree_with_the_fewest_edges(seed: int) -> None:
    rng = random.Random(seed)
    n = rng.randint(2, 25)
    k = rng.randint(1, min(3, n - 1))
    root = rng.randrange(n)
    # Clusters far apart, so that the k-nearest graph alone often has no tree.
    centres = [(rng.uniform(-100, 100), rng.uniform(-100, 100)) for _ in range(rng.randint(1, 5))]
    pts = []
    for _ in range(n):
        cx, cy = rng.choice(centres)
        pts.append((cx + rng.gauss(0, 2), cy + rng.gauss(0, 2)))
    ids = rng.sample(range(1, 1000), n)
    rows, added = nearest_graph(pts, k, root, ids)
    assert rows[root] == []
    knn: list[list[int]] = []
    for i in range(n):
        if i == root:
            knn.append([])
            continue
        order = sorted(
            (j for j in range(n) if j != i),
            key=lambda j: ((pts[j][0] - pts[i][0]) ** 2 + (pts[j][1] - pts[i][1]) ** 2, ids[j]),
        )
        knn.append(sorted(order[:k]))
        assert set(knn[i]) <= set(rows[i])
    # Nothing but the added edges beyond the k nearest, each new and into a robot the
    # k-nearest graph's root does not reach.
    assert sum(map(len, rows)) == sum(map(len, knn)) + len(added)
    unreached = set(range(n)) - _reach(knn, root)
    for i, j in added:
        assert j in rows[i] and j not in knn[i] and i in unreached
    a, added_m = nearest_adjacency(np.array(pts), k, root, ids)
    assert added_m == added
    assert [np.flatnonzero(r).tolist() for r in a] == rows
    assert root in Topology(a).roots()
    # The fewest: every source component but the root's needs one edge, and gets one.
    assert len(added) == _source_components(knn) - 1


def test_nearest_refuses_a_k_out_of_range() -> None:
    pts = [(0.0, 0.0), (1.0, 0.0), (2.0, 0.0)]
    for k in (0, 3, -1):
        with pytest.raises(ValueError, match="k must be in"):
            nearest_graph(pts, k, 0)
    assert nearest_graph([(0.0, 0.0)], 0, 0) == ([[]], [])


# --- range ----------------------------------------------------------------------------------


def test_range_graph_from_positions_boundary_and_the_cut_off_robot() -> None:
    pts = np.array([[0.0, 0.0], [3.0, 4.0], [6.0, 8.0], [100.0, 0.0]])
    a = range_adjacency(pts, 5.0, 0)
    # 5 m apart is in range (boundary included); robot 3 is cut off from everyone.
    assert a.tolist() == [[0, 0, 0, 0], [1, 0, 1, 0], [0, 1, 0, 0], [0, 0, 0, 0]]
    t = Topology(a)
    assert t.in_degrees[3] == 0 and t.out_degrees[3] == 0 and not t.has_spanning_tree()
    assert range_graph([tuple(p) for p in pts.tolist()], 5.0, 0) == [[], [0, 2], [1], []]
    # What a robot knows of the others (the positions their states carried), per receiver too.
    heard = pts.copy()
    heard[2] = [3.0, 9.5]  # robot 2's last state put it 5.5 m from robot 1
    assert range_adjacency(pts, 5.0, 0, heard)[1].tolist() == [1, 0, 0, 0]
    per = np.broadcast_to(pts, (4, 4, 2)).copy()
    per[1, 0] = [50.0, 0.0]  # only robot 1 holds robot 0 that far
    b = range_adjacency(pts, 5.0, 0, per)
    assert b[1].tolist() == [0, 0, 1, 0] and b[2].tolist() == [0, 1, 0, 0]


def test_range_matrix_and_the_robots_test_agree_to_the_bit() -> None:
    rng = np.random.default_rng(3)
    own = rng.uniform(-10, 10, (30, 2))
    heard = own + rng.normal(0, 0.5, own.shape)
    # Radii exactly at some pairs' distances: the boundary cases a rounding would flip.
    radii = [float(np.hypot(*(heard[j] - own[i]))) for i, j in [(1, 2), (5, 9), (20, 3)]]
    for r in [*radii, 4.0]:
        a = range_adjacency(own, r, 7, heard)
        want = [
            [float(i != 7 and i != j and in_range(*own[i], *heard[j], r)) for j in range(len(own))]
            for i in range(len(own))
        ]
        assert a.tolist() == want


@pytest.mark.parametrize("seed", range(10))
def test_range_connecting_radius_is_the_smallest_that_connects(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts = [tuple(p) for p in rng.uniform(-20, 20, (int(rng.integers(2, 20)), 2)).tolist()]
    r = range_connecting_radius(pts, 0)
    assert Topology(range_adjacency(pts, r * (1 + 1e-12), 0)).roots() == [0]
    assert 0 not in Topology(range_adjacency(pts, r * (1 - 1e-9), 0)).roots()


# --- scenarios --------------------------------------------------------------------------------


def test_each_mode_in_a_scenario_its_rows_and_its_weights() -> None:
    star = fig12({"mode": "star"})
    lead = star.index(1)
    assert np.array_equal(star.adjacency, star_adjacency(lead, 9))
    nearest = fig12({"mode": "nearest", "k": 2})
    a, added = nearest_adjacency(
        [r.pose[:2] for r in nearest.robots], 2, nearest.index(1), nearest.ids
    )
    assert np.array_equal(nearest.adjacency, a)
    assert nearest.added_edges == tuple((nearest.ids[i], nearest.ids[j]) for i, j in added)
    rng = fig12({"mode": "range", "radius": 6.0})
    assert np.array_equal(
        rng.adjacency, range_adjacency([r.pose[:2] for r in rng.robots], 6.0, rng.index(1))
    )
    assert rng.topology_changes and not nearest.topology_changes
    for s in (star, nearest):
        for i, rid in enumerate(s.ids):
            row = {s.ids[j]: 1.0 for j in np.flatnonzero(s.adjacency[i])}
            assert s.weights(rid) == row and s.neighbours(rid) == tuple(row)
        assert s.index(s.path_leader) in s.topology.roots()
    # Range: a robot may hear anyone, so it listens to everyone (the path leader to nobody).
    assert rng.neighbours(1) == () and rng.neighbours(4) == tuple(r for r in rng.ids if r != 4)
    assert (star.topology_label, nearest.topology_label, rng.topology_label) == (
        "star",
        "nearest (k = 2)",
        "range (r = 6 m)",
    )


def test_nearest_k1_on_fig12_adds_edges_and_topology_prints_them(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    s = fig12({"mode": "nearest", "k": 1})
    assert s.added_edges  # fig12's start pairs robots off: the 1-nearest graph has no tree
    assert s.index(1) in s.topology.roots()
    path = tmp_path / "n.yaml"
    path.write_text(s.text)
    code, out, _ = cli(capsys, "topology", str(path), "--json")
    info = json.loads(out)
    assert code == 0 and info["mode"] == "nearest" and info["k"] == 1
    assert info["added_edges"] == [list(e) for e in s.added_edges]
    assert info["has_spanning_tree"] and info["changes"] is False
    code, out, _ = cli(capsys, "topology", str(path))
    assert "topology: nearest (k = 1)" in out
    i, j = s.added_edges[0]
    assert f"added to the 1-nearest graph for the spanning tree: {i} hears {j}" in out


def test_topology_prints_star_and_range_saying_it_changes(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    for topo, words in (
        ({"mode": "star"}, "topology: star"),
        ({"mode": "range", "radius": 6.0}, "the graph changes as robots move"),
    ):
        path = tmp_path / "t.yaml"
        path.write_text(fig12(topo).text)
        code, out, _ = cli(capsys, "topology", str(path))
        assert code == 0 and words in out and "directed spanning tree: yes" in out
        code, out, _ = cli(capsys, "validate", str(path))
        assert code == 0
    info = json.loads(cli(capsys, "topology", str(path), "--json")[1])
    assert info["changes"] is True and info["radius"] == 6.0
    assert info["A"] == fig12({"mode": "range", "radius": 6.0}).adjacency.tolist()


BAD: list[tuple[str, dict[str, Any], dict[str, Any], str, str]] = [
    ("k missing", {"mode": "nearest"}, {}, "topology.k", "required"),
    ("k zero", {"mode": "nearest", "k": 0}, {}, "topology.k", ">= 1"),
    ("k = robots", {"mode": "nearest", "k": 9}, {}, "topology.k", "< the number of robots (9)"),
    ("k fraction", {"mode": "nearest", "k": 2.5}, {}, "topology.k", "expected an integer"),
    ("k bool", {"mode": "nearest", "k": True}, {}, "topology.k", "expected an integer"),
    ("k elsewhere", {"mode": "star", "k": 2}, {}, "topology.k", "only allowed with mode: nearest"),
    ("radius missing", {"mode": "range"}, {}, "topology.radius", "required"),
    ("radius zero", {"mode": "range", "radius": 0.0}, {}, "topology.radius", "> 0"),
    ("radius negative", {"mode": "range", "radius": -3}, {}, "topology.radius", "> 0"),
    ("radius nan", {"mode": "range", "radius": float("nan")}, {}, "topology.radius", "finite"),
    ("radius inf", {"mode": "range", "radius": float("inf")}, {}, "topology.radius", "finite"),
    ("radius text", {"mode": "range", "radius": "far"}, {}, "topology.radius", "a number"),
    (
        "radius elsewhere",
        {"mode": "nearest", "k": 2, "radius": 3.0},
        {},
        "topology.radius",
        "only allowed with mode: range",
    ),
    (
        "range start not connected",
        {"mode": "range", "radius": 5.0},
        {},
        "topology.radius",
        "at least 5.38516 m",
    ),
    ("unknown mode", {"mode": "ring"}, {}, "topology.mode", "expected one of"),
    (
        "matrix elsewhere",
        {"mode": "star", "adjacency": [[0]]},
        {},
        "topology.adjacency",
        "only allowed with mode: explicit",
    ),
    (
        "l-psi follows its own leader",
        {"mode": "star"},
        {"controller": {"law": "lpsi"}},
        "topology.mode",
        "under law lpsi",
    ),
    (
        "a link the star does not have",
        {"mode": "star"},
        {"network": {"links": [{"from": 4, "to": 5, "latency": 0.1}]}},
        "network.links[0].to",
        "does not hear",
    ),
]


@pytest.mark.parametrize(
    ("case", "topo", "changes", "where", "words"), BAD, ids=[b[0] for b in BAD]
)
def test_validate_refuses_a_bad_topology_naming_the_field(
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    case: str,
    topo: dict[str, Any],
    changes: dict[str, Any],
    where: str,
    words: str,
) -> None:
    data = yaml.safe_load(FIG12.read_text())
    data["topology"] = topo
    data.update(changes)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    code, out, err = cli(capsys, "validate", str(path))
    assert code == 2 and out == ""
    assert str(path) in err and where in err and words in err, err
    assert "Traceback" not in err


def test_links_of_the_range_and_nearest_graphs_are_accepted() -> None:
    # Range: any pair may come within range, so any follower's link may be emulated.
    net = {"links": [{"from": 9, "to": 2, "latency": 0.1}]}
    assert fig12({"mode": "range", "radius": 6.0}, network=net).network.link(9, 2).latency == 0.1
    s = fig12({"mode": "nearest", "k": 2})
    rid = s.ids[3]
    j = s.neighbours(rid)[0]
    net = {"links": [{"from": j, "to": rid, "latency": 0.1}]}
    assert fig12({"mode": "nearest", "k": 2}, network=net).network.link(j, rid).latency == 0.1


def test_the_sweeps_topology_words_reach_the_scenario_validator() -> None:
    base = parse_formation(FIG12.read_text(), str(FIG12))

    def with_item(item: str) -> Scenario:
        [topology] = parse_topologies(item)
        data = parse_yaml(base.text, "<test>")
        data["topology"] = dict(topology.section or {})
        return parse_formation(yaml.safe_dump(data, sort_keys=False), f"<{item}>")

    for word in ("grouped", "flat", "star", "nearest:2", "range:6"):
        s = with_item(word)
        assert s.topology_mode == word.partition(":")[0]
        assert parse_scenario(s.text).topology_label == s.topology_label  # text is the truth
    assert with_item("range:6.0").topology_radius == 6.0
    with pytest.raises(ScenarioError, match=r"topology\.k.*required"):
        with_item("nearest")
    with pytest.raises(ScenarioError, match=r"topology\.radius.*at least 5\.38516"):
        with_item("range:5.0")
    with pytest.raises(ScenarioError, match=r"topology\.mode.*under law lpsi"):
        with_options(with_item("star"), law="lpsi")
    g = generated_scenario(20, mode="nearest", k=3)
    assert g.topology_k == 3 and g.index(1) in g.topology.roots()
    assert generated_scenario(12, mode="star").neighbours(5) == (1,)


# --- membership ---------------------------------------------------------------------------------


def test_a_star_takes_a_newcomer_and_recentres_on_a_successor() -> None:
    s = fig12({"mode": "star"})
    t = plan_join(s).scenario
    assert all(t.neighbours(r) == (1,) for r in t.ids if r != 1) and t.neighbours(1) == ()
    after, election = plan_failover(t, 1)
    heir = election.robot
    assert after.path_leader == heir and after.neighbours(heir) == ()
    assert all(after.neighbours(r) == (heir,) for r in after.ids if r != heir)
    assert after.index(heir) in after.topology.roots()


def test_a_nearest_graph_refuses_joins_and_is_rebuilt_after_a_leave() -> None:
    s = fig12({"mode": "nearest", "k": 2})
    with pytest.raises(MembershipError, match="nearest graph is fixed at the start"):
        plan_join(s)
    t = plan_leave(s, 4)
    pts = [r.pose[:2] for r in t.robots]
    a, _ = nearest_adjacency(pts, 2, t.index(1), t.ids)
    assert np.array_equal(t.adjacency, a) and t.index(1) in t.topology.roots()
    # Robots left until two remain: each hears all the others (k is at most N - 1).
    for rid in (2, 3, 5, 6, 7, 8):
        t = plan_leave(t, rid) if rid != t.path_leader else t
    assert len(t.robots) == 2 and t.neighbours(9) == (1,) and t.neighbours(1) == ()
    after, election = plan_failover(s, 1)
    assert after.index(election.robot) in after.topology.roots()


def test_range_takes_a_newcomer_everyone_listens_to_it() -> None:
    s = fig12({"mode": "range", "radius": 6.0})
    plan = plan_join(s)
    t, rid = plan.scenario, plan.robot_id
    assert t.neighbours(rid) == tuple(r for r in t.ids if r != rid)
    assert all(rid in t.neighbours(r) for r in t.ids if r not in (rid, 1))


# --- sim ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "topo",
    [{"mode": "star"}, {"mode": "nearest", "k": 2}, {"mode": "range", "radius": 6.0}],
    ids=["star", "nearest", "range"],
)
def test_sim_runs_each_mode_and_its_exit_says_whether_it_converged(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, topo: dict[str, Any]
) -> None:
    path = tmp_path / "s.yaml"
    path.write_text(fig12(topo).text)
    code, out, err = cli(capsys, "sim", str(path), "--json")
    summary = json.loads(out)
    assert summary["topology"] == topo["mode"]
    assert code == (0 if summary["converged"] else 1), err
    run = law_of(fig12(topo)).simulate(fig12(topo))
    assert summary["converged"] == (run.convergence_time is not None)


def test_star_and_nearest_only_change_the_adjacency() -> None:
    """``sim`` of a star or nearest scenario is ``sim`` of the explicit matrix it makes."""
    for topo in ({"mode": "star"}, {"mode": "nearest", "k": 1}):
        s = fig12(topo)
        explicit = fig12({"mode": "explicit", "adjacency": s.adjacency.tolist()})
        a, b = law_of(s).simulate(s), law_of(explicit).simulate(explicit)
        assert np.array_equal(a.poses, b.poses)


def _pair(radius: float, v_max: float) -> Scenario:
    """The path leader drives off at 1 m/s; its one follower, 1 m behind, can do
    ``v_max``."""
    doc = {
        "name": "pair",
        "time": {"dt": 0.05, "duration": 6.0},
        "convergence": {"tolerance": 0.1},
        "robots": [
            {"id": 1, "pose": [0.0, 0.0, 0.0]},
            {"id": 2, "pose": [-1.0, 0.0, 0.0], "v_max": v_max},
        ],
        "groups": [
            {"name": "a", "leader": 1, "members": [1, 2], "formation": {"slots": {2: [-1, 0]}}}
        ],
        "leader": {"id": 1, "path": {"type": "line", "v": 1.0}},
        "topology": {"mode": "range", "radius": radius},
        "controller": {"law": "gcf"},
        "feasibility": "warn",  # a follower slower than the leader: on purpose
    }
    return parse_formation(yaml.safe_dump(doc), "pair")


def test_a_follower_out_of_range_of_everyone_brakes_and_stays() -> None:
    s = _pair(2.0, 0.2)
    run = law_of(s).simulate(s)
    follower = s.index(2)
    # At tick k it knows its own pose and the leader's of tick k - 1 (its last state).
    own, heard = run.poses[1:, :2, follower], run.poses[:-1, :2, s.index(1)]
    gap = np.hypot(*(heard - own).T)
    out = int(np.argmax(gap > 2.0)) + 1  # the first tick it hears nobody
    assert 1 < out < len(run.times) - 10
    assert np.all(run.inputs[out:, :, follower] == 0.0)
    assert np.all(run.poses[out:, :, follower] == run.poses[out, :, follower])
    assert np.all(run.inputs[1:out, 0, follower] != 0.0)
    assert run.extras["cut_off_ticks"] == len(run.times) - out
    assert run.convergence_time is None  # honestly: it never catches up
    # With the radius to keep up, nobody is cut off.
    wide = _pair(100.0, 0.2)
    assert law_of(wide).simulate(wide).extras["cut_off_ticks"] == 0


def test_the_sim_hook_drops_stale_states_and_keeps_fixed_rows() -> None:
    """A follower that braked repeats its last estimate with that estimate's stamp: once it
    is older than max_age, robots in range do not use it (as a robot process does not)."""
    s = fig12({"mode": "range", "radius": 6.0})
    fol = np.array([i for i in range(9) if i != s.index(1)], dtype=np.intp)
    hearing = Hearing(s, fol)
    own = s.start_poses()[:2].T
    fresh = np.full(9, s.dt)
    assert np.array_equal(hearing.rows(own, own, fresh), s.adjacency[fol])
    stale = fresh.copy()
    stale[s.index(4)] = s.max_age + s.dt
    rows = hearing.rows(own, own, stale)
    assert not rows[:, s.index(4)].any()
    assert np.array_equal(
        np.delete(rows, s.index(4), axis=1), np.delete(s.adjacency[fol], s.index(4), axis=1)
    )
    star = fig12({"mode": "star"})
    fixed = Hearing(star, fol)
    assert not fixed.changes
    assert np.array_equal(fixed.rows(own, own + 100.0, stale), star.adjacency[fol])
