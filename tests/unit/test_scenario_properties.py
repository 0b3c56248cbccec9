"""Property-based tests of scenario loading: whatever the text, loading it either gives a
scenario or raises :class:`ScenarioError` naming a field on one line; never any other
exception, never a hang. And what loads, runs: a few ticks of ``sim`` on it stay finite
without a single floating-point warning (pytest turns warnings into errors).
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from hypothesis.control import currently_in_test_context

from gcf_mesh.errors import ScenarioError
from gcf_mesh.laws import parse_scenario
from gcf_mesh.laws.gcf.simulate import simulate
from gcf_mesh.laws.pfc.scenario import PfcScenario
from gcf_mesh.laws.pfc.simulate import simulate_pfc
from gcf_mesh.scenario import Scenario

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

GCF: dict[str, Any] = {
    "name": "prop",
    "seed": 3,
    "time": {"dt": 0.05, "physics_dt": 0.05, "duration": 1.0},
    "convergence": {"tolerance": 0.1, "hold": None},
    "d": 0.01,
    "robot_defaults": {"v_max": 2.0, "omega_max": 2.0},
    "robots": [
        {"id": 1, "pose": [0.0, 0.0, 0.0], "v_max": 1.0, "omega_max": 0.2},
        {"id": 2, "pose": [-1.0, 1.0, 0.0]},
        {"id": 3, "pose": [-1.0, -1.0, 0.0]},
        {"id": 4, "pose": [-3.0, 0.0, 0.1]},
    ],
    "groups": [
        {
            "name": "a",
            "leader": 1,
            "members": [1, 2, 3],
            "formation": {"shape": "wedge", "spacing": 1.0, "assign": "optimal"},
        },
        {"name": "b", "leader": 4, "members": [4]},
    ],
    "leaders_formation": {"shape": "column", "spacing": 3.0},
    "leader": {"id": 1, "path": {"type": "goal", "point": [10.0, 0.0], "m": 0.2, "k": 0.5}},
    "topology": {"mode": "grouped"},
    "controller": {
        "law": "gcf",
        "consensus": "reference",
        "gains": {"k_x": 1.5, "k_y": 2.0, "k_theta": 0.5, "k_a": 0.5, "k_b": 0.5},
        "max_age": 0.5,
    },
    "network": {
        "default": {"latency": 0.01, "jitter": 0.002, "loss": 0.05},
        "links": [{"from": 1, "to": 2, "latency": 0.05}],
    },
    "clock": {"mode": "realtime", "time_scale": 1.0},
}
PFC: dict[str, Any] = yaml.safe_load((CONFIGS / "fig13_spiral_pfc.yaml").read_text())
PFC["time"]["duration"] = 1.0

NASTY: list[Any] = [
    0,
    -1,
    1,
    0.5,
    1e-9,
    1e6,
    1e7,
    1e308,
    -1e308,
    float("nan"),
    float("inf"),
    2**31,
    2**63,
    10**30,
    "",
    "--help",
    ".x",
    "a" * 100,
    "plant",
    True,
    None,
    [],
    {},
    [1e308, 0, 0],
    [0, 0],
]

scalars = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(),
    st.text(max_size=12),
    st.sampled_from(NASTY),
)
documents = st.recursive(
    scalars,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4),
        st.dictionaries(st.one_of(st.text(max_size=8), st.integers(-3, 3)), inner, max_size=4),
    ),
    max_leaves=24,
)
TOP_KEYS = [*GCF, "pfc", "unknown"]

SETTINGS = settings(
    max_examples=150,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)


def _note(what: str) -> None:
    """Count outcomes in hypothesis's statistics (--hypothesis-show-statistics)."""
    if currently_in_test_context():
        event(what)


def load_or_refuse(text: str) -> Scenario | PfcScenario | None:
    """The scenario, or None after checking the refusal is a proper one."""
    try:
        s = parse_scenario(text, "prop.yaml")
    except ScenarioError as err:
        _note("refused")
        assert err.source == "prop.yaml"
        assert err.field, str(err)
        assert err.message
        assert len(str(err).splitlines()) == 1 and "\n" not in str(err), str(err)
        return None
    _note("loaded")
    return s


def runs_a_few_ticks(s: Scenario | PfcScenario) -> None:
    """What validation accepted, ``sim`` runs: five ticks, every number finite."""
    short = dataclasses.replace(s, duration=min(s.duration, 5 * s.dt))
    if isinstance(short, PfcScenario):
        r = simulate_pfc(short)
        assert np.all(np.isfinite(r.poses)) and np.all(np.isfinite(r.error))
    else:
        result = simulate(short)
        assert np.all(np.isfinite(result.poses)) and np.all(np.isfinite(result.error))
        assert np.all(np.isfinite(result.value))


def dump(doc: Any) -> str:
    return yaml.safe_dump(doc, sort_keys=False, allow_unicode=True)


def test_bases_load_and_run() -> None:
    for base in (GCF, PFC):
        s = load_or_refuse(dump(base))
        assert s is not None
        runs_a_few_ticks(s)


@SETTINGS
@given(documents)
def test_any_document_loads_or_is_refused(doc: Any) -> None:
    load_or_refuse(dump(doc))


@SETTINGS
@given(st.dictionaries(st.sampled_from(TOP_KEYS), documents, max_size=8))
def test_any_sections_load_or_are_refused(doc: dict[str, Any]) -> None:
    load_or_refuse(dump(doc))


def _mutate(doc: Any, data: st.DataObject) -> None:
    """Walk down a random path of ``doc`` and replace, delete or add something there."""
    parent: Any = None
    key: Any = None
    node = doc
    while isinstance(node, (dict, list)) and node and data.draw(st.booleans()):
        keys = list(node) if isinstance(node, dict) else list(range(len(node)))
        parent, key = node, data.draw(st.sampled_from(keys))
        node = node[key]
    action = data.draw(st.sampled_from(["replace", "delete", "add"]))
    if action == "replace" and parent is not None:
        parent[key] = data.draw(documents)
    elif action == "delete" and parent is not None:
        del parent[key]
    elif isinstance(node, dict):
        node[data.draw(st.sampled_from(["extra", "id", "v", "latency", "name"]))] = data.draw(
            scalars
        )
    elif isinstance(node, list):
        node.append(data.draw(documents))


@SETTINGS
@given(st.data(), st.sampled_from(["gcf", "pfc"]), st.integers(1, 3))
def test_mutated_valid_scenarios_load_and_run_or_are_refused(
    data: st.DataObject, kind: str, count: int
) -> None:
    doc = copy.deepcopy(GCF if kind == "gcf" else PFC)
    for _ in range(count):
        _mutate(doc, data)
    s = load_or_refuse(dump(doc))
    if s is not None:
        runs_a_few_ticks(s)


@SETTINGS
@given(
    st.sampled_from(sorted(CONFIGS.glob("*.yaml"))),
    st.lists(
        st.tuples(st.floats(0, 1), st.integers(0, 40), st.text(max_size=6)), min_size=1, max_size=4
    ),
)
def test_edited_text_loads_or_is_refused(path: Path, edits: list[tuple[float, int, str]]) -> None:
    """Characters cut and inserted anywhere in a shipped file's text."""
    text = path.read_text()
    for where, cut, insert in edits:
        i = int(where * len(text))
        text = text[:i] + insert + text[i + cut :]
    load_or_refuse(text)


@SETTINGS
@given(st.integers(0, 10**6), st.sampled_from(["seed", "robots[0].id", "time.dt"]))
def test_numbers_at_their_bounds(value: int, where: str) -> None:
    """Integers and scaled floats anywhere near the bounds: accepted or refused, never more."""
    doc = copy.deepcopy(GCF)
    if where == "seed":
        doc["seed"] = value * 10**13
    elif where == "robots[0].id":
        doc["robots"][0]["id"] = value * 10**4
        doc["groups"][0]["members"][0] = value * 10**4
        doc["groups"][0]["leader"] = value * 10**4
        doc["leader"]["id"] = value * 10**4
        doc["network"]["links"][0]["from"] = value * 10**4
    else:
        doc["time"]["dt"] = value * 1e-5
        doc["time"].pop("physics_dt")
    s = load_or_refuse(dump(doc))
    if s is not None and where == "time.dt":
        runs_a_few_ticks(s)


def _numeric_leaves(doc: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    if isinstance(doc, bool):
        return []
    if isinstance(doc, (int, float)):
        return [path]
    items = (
        doc.items() if isinstance(doc, dict) else enumerate(doc) if isinstance(doc, list) else []
    )
    return [p for k, v in items for p in _numeric_leaves(v, (*path, k))]


def _set(doc: Any, path: tuple[Any, ...], value: Any) -> None:
    for key in path[:-1]:
        doc = doc[key]
    doc[path[-1]] = value


EDGES = [1000.0, 100.0, 60.0, 10.0, 1e6, 9.9e5, 1e-3, 1.0, 0.999, 0.0, -100.0, -1e6]
FACTORS = [0, -1, 0.5, 2, 10, 100, 1000, 10**4, 10**5, 10**6]


def _get(doc: Any, path: tuple[Any, ...]) -> Any:
    for key in path:
        doc = doc[key]
    return doc


@settings(SETTINGS, max_examples=300)
@given(
    st.sampled_from(["gcf", "pfc"]),
    st.data(),
    st.lists(
        st.one_of(st.floats(-2e6, 2e6), st.sampled_from(EDGES), st.sampled_from(FACTORS).map(str)),
        min_size=1,
        max_size=6,
    ),
)
def test_numbers_anywhere_near_their_bounds(
    kind: str, data: st.DataObject, values: list[float | str]
) -> None:
    """Any numbers, at or around every bound, in any numeric field (set, or the value
    there scaled by a factor, written as a string): what loads, runs."""
    doc = copy.deepcopy(GCF if kind == "gcf" else PFC)
    leaves = _numeric_leaves(doc)
    for value in values:
        path = data.draw(st.sampled_from(leaves))
        if isinstance(value, str):
            old = _get(doc, path)
            factor = float(value)
            value = int(old * factor) if isinstance(old, int) else old * factor
        _set(doc, path, value)
    s = load_or_refuse(dump(doc))
    if s is not None:
        runs_a_few_ticks(s)


def test_every_bound_at_once_runs() -> None:
    """Each number at the edge validation allows, together: the run stays finite."""
    doc = copy.deepcopy(GCF)
    doc["time"] = {"dt": 0.001, "duration": 0.5}
    doc["d"] = 10.0
    doc["robot_defaults"] = {"v_max": 100.0, "omega_max": 100.0}
    for k, r in enumerate(doc["robots"]):
        r.update(pose=[9.9e5 - 10 * k, -9.9e5, 1e5], v_max=100.0, omega_max=100.0)
    doc["groups"][0]["formation"]["spacing"] = 1e3
    doc["leader"]["path"] = {"type": "circle", "v": -100.0, "omega": 100.0}
    doc["controller"]["gains"] = {
        "k_x": 1000.0,
        "k_y": 1000.0,
        "k_theta": 1000.0,
        "k_a": 0.001,
        "k_b": 0.999,
    }
    doc["controller"]["max_age"] = 60.0
    doc["network"]["default"] = {"latency": 10.0, "jitter": 10.0, "loss": 1.0}
    doc["feasibility"] = "warn"  # a 1 km formation at 100 rad/s: saturated, on purpose
    for law in ("gcf", "kanayama"):
        for consensus in ("reference", "position"):
            doc["controller"].update(law=law, consensus=consensus)
            s = load_or_refuse(dump(doc))
            assert s is not None
            runs_a_few_ticks(s)
    pfc = copy.deepcopy(PFC)
    pfc["d"] = 0.001
    pfc["time"]["duration"] = 0.5
    pfc["robot_defaults"] = {"v_max": 100.0, "omega_max": 100.0}
    pfc["pfc"].update(target=[9e5, 9e5], target_velocity=[100.0, -100.0], k_r=1000.0)
    pfc["pfc"].update(k_theta=1000.0, spiral={"r0": 1e4, "growth": 1e4}, max_age=60.0)
    pfc["feasibility"] = "warn"  # the target outruns the robots' 100 m/s, on purpose
    s = load_or_refuse(dump(pfc))
    assert s is not None
    runs_a_few_ticks(s)
