"""Scenario loading: the shipped files, and a corpus of malformed ones.

Each malformed scenario must give exit code 2 from the real command line and one line on
stderr that names the file and the field, never a traceback.
"""

from __future__ import annotations

import copy
import math
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from gcf_mesh.cli import app
from gcf_mesh.errors import ScenarioError
from gcf_mesh.laws import load_scenario, parse_scenario

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

BASE: dict[str, Any] = {
    "name": "base",
    "time": {"dt": 0.05, "duration": 5.0},
    "convergence": {"tolerance": 0.1},
    "robots": [
        {"id": 1, "pose": [0.0, 0.0, 0.0]},
        {"id": 2, "pose": [-1.0, 1.0, 0.0]},
        {"id": 3, "pose": [-1.0, -1.0, 0.0]},
    ],
    "groups": [
        {
            "name": "g",
            "leader": 1,
            "members": [1, 2, 3],
            "formation": {"shape": "wedge", "spacing": 1.0},
        }
    ],
    "leader": {"path": {"type": "line", "v": 0.5}},
    "controller": {"law": "gcf", "gains": {"k_x": 1.0, "k_y": 1.0, "k_theta": 0.5}},
}


def mutate(fn: Callable[[dict[str, Any]], None]) -> str:
    data = copy.deepcopy(BASE)
    fn(data)
    return yaml.safe_dump(data, sort_keys=False)


def _set(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def fn(data: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        node: Any = data
        for key in parents:
            node = node[int(key)] if key.isdigit() else node[key]
        if value is _DELETE:
            del node[last]
        elif last.isdigit():
            node[int(last)] = value
        else:
            node[last] = value

    return fn


_DELETE = object()

# (case id, YAML text, field the message must name, words it must contain)
CORPUS: list[tuple[str, str, str, str]] = [
    ("missing field", mutate(_set("time.dt", _DELETE)), "time.dt", "required"),
    ("wrong type", mutate(_set("time.duration", "long")), "time.duration", "expected a number"),
    ("unknown key", mutate(_set("time.dtt", 0.1)), "time.dtt", "unknown key"),
    ("NaN", mutate(_set("robots.1.pose", [float("nan"), 0.0, 0.0])), "robots[1].pose[0]", "finite"),
    ("duplicate robot id", mutate(_set("robots.2.id", 2)), "robots[2].id", "duplicate"),
    (
        "leader not in its group",
        mutate(_set("groups.0.leader", 7)),
        "groups[0].leader",
        "not a member",
    ),
    (
        "robot in two groups",
        mutate(lambda d: d["groups"].append({"name": "h", "leader": 3, "members": [3]})),
        "groups[1].members[0]",
        "already in group",
    ),
    (
        "no spanning tree",
        mutate(
            lambda d: d.update(
                topology={"mode": "explicit", "adjacency": [[0, 0, 0], [1, 0, 0], [0, 0, 0]]}
            )
        ),
        "topology.adjacency",
        "spanning tree",
    ),
    (
        "non-square matrix",
        mutate(
            lambda d: d.update(topology={"mode": "explicit", "adjacency": [[0, 0, 0], [1, 0, 0]]})
        ),
        "topology.adjacency",
        "square",
    ),
    ("negative limit", mutate(_set("robots.0.v_max", -1.0)), "robots[0].v_max", "> 0"),
    ("dt <= 0", mutate(_set("time.dt", 0.0)), "time.dt", ">= 0.001"),
    ("tolerance <= 0", mutate(_set("convergence.tolerance", -0.1)), "convergence.tolerance", "> 0"),
    ("empty group", mutate(_set("groups.0.members", [])), "groups[0].members", "empty"),
    ("malformed YAML", "name: x\ntime: {dt: 0.05\n  duration: [\n", "line", "malformed YAML"),
    (
        "unknown shape",
        mutate(_set("groups.0.formation.shape", "blob")),
        "groups[0].formation.shape",
        "expected one of",
    ),
    (
        "loss above 1",
        mutate(lambda d: d.update(network={"default": {"loss": 1.5}})),
        "network.default.loss",
        "<= 1",
    ),
    ("bool as robot id", mutate(_set("robots.0.id", True)), "robots[0].id", "integer"),
    ("robot in no group", mutate(_set("groups.0.members", [1, 2])), "groups", "robot 3"),
    (
        "gains not summing to one",
        mutate(_set("controller.gains.k_a", 0.7)),
        "controller.gains.k_b",
        "k_a + k_b",
    ),
    (
        "physics_dt not dividing dt",
        mutate(_set("time.physics_dt", 0.03)),
        "time.physics_dt",
        "divisor",
    ),
    ("unknown law", mutate(_set("controller.law", "pid")), "controller.law", "gcf"),
    (
        "link override off the graph",
        mutate(lambda d: d.update(network={"links": [{"from": 2, "to": 1, "loss": 0.1}]})),
        "network.links[0].to",
        "does not hear",
    ),
    ("top level not a mapping", "- 1\n- 2\n", "(top level)", "mapping"),
    (
        "pose of two numbers",
        mutate(_set("robots.0.pose", [0.0, 0.0])),
        "robots[0].pose",
        "3 numbers",
    ),
]


def test_base_scenario_is_valid() -> None:
    s = parse_scenario(mutate(lambda d: None), "base.yaml")
    assert s.ids == (1, 2, 3) and s.path_leader == 1


@pytest.mark.parametrize(
    ("text", "field", "words"), [c[1:] for c in CORPUS], ids=[c[0] for c in CORPUS]
)
def test_malformed_scenario_names_field(text: str, field: str, words: str) -> None:
    with pytest.raises(ScenarioError) as info:
        parse_scenario(text, "bad.yaml")
    err = info.value
    assert err.source == "bad.yaml"
    assert field in err.field
    assert words in err.message
    assert "\n" not in str(err)


def test_corpus_is_big_enough() -> None:
    assert len({c[0] for c in CORPUS}) >= 15


@pytest.mark.parametrize(
    ("text", "field"), [(c[1], c[2]) for c in CORPUS], ids=[c[0] for c in CORPUS]
)
def test_cli_exits_2_with_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, field: str
) -> None:
    # In process, through the app object the gcf-mesh script calls (the corpus in
    # test_scenario_corpus.py also runs a few through real processes).
    bad = tmp_path / "bad scenario.yaml"
    bad.write_text(text)
    with pytest.raises(SystemExit) as info:
        app(["validate", str(bad)], prog_name="gcf-mesh")
    out = capsys.readouterr()
    assert info.value.code == 2
    lines = out.err.strip().splitlines()
    assert len(lines) == 1, out.err
    assert str(bad) in lines[0] and field in lines[0]
    assert "Traceback" not in out.err and out.out == ""


def test_file_not_found(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    with pytest.raises(ScenarioError, match="file not found"):
        load_scenario(missing)
    proc = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "sim", str(missing)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"gcf-mesh: error: {missing}: file not found"


def _rename(path: str, new: str) -> Callable[[dict[str, Any]], None]:
    """Rename the key at ``path`` (dots; list indices as numbers) to ``new``, in place."""

    def fn(data: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        node: Any = data
        for key in parents:
            node = node[int(key)] if key.isdigit() else node[key]
        node[new] = node.pop(last)

    return fn


@pytest.mark.parametrize(
    ("path", "typo", "field", "meant"),
    [
        # Required keys: the misspelling used to be reported as the key that is missing.
        ("convergence.tolerance", "tolrance", "convergence.tolrance", "tolerance"),
        ("convergence", "convergance", "convergance", "convergence"),
        ("time.duration", "duraton", "time.duraton", "duration"),
        ("groups.0.formation.spacing", "spaceing", "groups[0].formation.spaceing", "spacing"),
        # Optional ones: unknown, as before, and now with the name meant.
        ("controller.gains.k_theta", "k_thetta", "controller.gains.k_thetta", "k_theta"),
        ("name", "nmae", "nmae", "name"),
    ],
)
def test_a_misspelt_key_is_named_with_the_nearest_valid_one(
    path: str, typo: str, field: str, meant: str
) -> None:
    """Issue 24: ``tolrance:`` was reported as ``convergence.tolerance: is required``, never
    naming the key that was wrong."""
    text = mutate(_rename(path, typo))
    expected = f"bad.yaml: {field}: unknown key (did you mean '{meant}'?)"
    with pytest.raises(ScenarioError, match=f"^{re.escape(expected)}$"):
        parse_scenario(text, "bad.yaml")


def test_the_cli_names_a_misspelt_key(tmp_path: Path) -> None:
    bad = tmp_path / "typo.yaml"
    bad.write_text(mutate(_rename("convergence.tolerance", "tolrance")))
    proc = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "validate", str(bad)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2
    assert proc.stderr == (
        f"gcf-mesh: error: {bad}: convergence.tolrance: unknown key (did you mean 'tolerance'?)\n"
    )


def test_a_missing_key_without_a_likely_misspelling_is_still_missing() -> None:
    # hold is a valid key not read yet, and nothing like tolerance.
    text = mutate(_set("convergence", {"hold": 1.0}))
    with pytest.raises(ScenarioError, match=r"^bad\.yaml: convergence\.tolerance: is required$"):
        parse_scenario(text, "bad.yaml")


GCF_FILES = sorted(p for p in CONFIGS.glob("*.yaml") if load_scenario(p).law != "pfc")


def test_every_shipped_file_is_gcf_or_pfc() -> None:
    pfc = [p.name for p in CONFIGS.glob("*.yaml") if load_scenario(p).law == "pfc"]
    assert pfc == ["fig13_spiral_pfc.yaml"]
    assert len(GCF_FILES) >= 9


@pytest.mark.parametrize("path", GCF_FILES, ids=lambda p: p.name)
def test_shipped_scenarios_load(path: Path) -> None:
    s = load_scenario(path)
    assert s.topology.has_spanning_tree()
    assert s.text == path.read_text()
    assert len(s.slots) == len(s.robots)


def test_fig8_uses_eq16_and_elects_robot_5() -> None:
    s = load_scenario(CONFIGS / "fig08_triangle_column.yaml")
    assert s.path_leader == 5  # no leader id in the file: largest out-degree (Eq. 16)
    assert s.topology.out_degrees.tolist() == [0, 1, 2, 2, 4]
    # The triangle: 3 and 4 one row behind 5, 1.5 m from it and from each other.
    p3, p4 = np.array(s.slots[3]), np.array(s.slots[4])
    assert np.hypot(*p3) == pytest.approx(1.5) and np.hypot(*(p3 - p4)) == pytest.approx(1.5)
    # The column: 2 and 1 straight behind, 1.5 m apart.
    assert s.slots[2][1] == 0.0 and s.slots[1][1] == 0.0
    assert s.slots[2][0] - s.slots[1][0] == pytest.approx(1.5)


def test_grouped_and_flat_differ_only_in_topology() -> None:
    grouped = load_scenario(CONFIGS / "fig12_grouped.yaml")
    flat = load_scenario(CONFIGS / "fig11_flat.yaml")
    assert grouped.slots == flat.slots
    assert [r.pose for r in grouped.robots] == [r.pose for r in flat.robots]
    # Grouped: follower 4 (group a) hears only its group mates 1 and 5.
    assert grouped.neighbours(4) == (1, 5)
    # Group leader 2 hears its group (6, 7) and the other group leaders (1, 3).
    assert grouped.neighbours(2) == (1, 3, 6, 7)
    assert grouped.neighbours(1) == ()
    assert flat.neighbours(4) == (1, 2, 3, 5, 6, 7, 8, 9)
    # The group leaders keep a line abreast of the path leader, 4 m apart.
    assert grouped.slots[2] == pytest.approx((0.0, 4.0))
    assert grouped.slots[3] == pytest.approx((0.0, -4.0))


def test_optimal_assignment_beats_listed_order() -> None:
    # Robot 2 starts right-behind and robot 3 left-behind the leader; the wedge's first slot
    # is on the left, so the listed order crosses them and the optimal one does not.
    def crossed(d: dict[str, Any]) -> None:
        d["robots"][1]["pose"] = [-1.0, -1.0, 0.0]
        d["robots"][2]["pose"] = [-1.0, 1.0, 0.0]

    def crossed_optimal(d: dict[str, Any]) -> None:
        crossed(d)
        d["groups"][0]["formation"]["assign"] = "optimal"

    fixed = parse_scenario(mutate(crossed))
    optimal = parse_scenario(mutate(crossed_optimal))
    start = {r.id: np.array(r.pose[:2]) for r in fixed.robots}

    def cost(s: Any) -> float:
        return sum(float(np.hypot(*(np.array(s.slots[i]) - start[i]))) for i in (2, 3))

    assert cost(optimal) < cost(fixed)
    c = 1 - 1 / math.sqrt(2)  # each robot is (c, c) from its own-side wedge slot
    assert math.isclose(cost(optimal), 2 * math.hypot(c, c))
