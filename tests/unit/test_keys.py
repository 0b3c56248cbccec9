"""Key expressions: exact spellings, validation, and parsing robot ids back out."""

from __future__ import annotations

from collections.abc import Callable

import pytest

from gcf_mesh import keys


def test_per_robot_keys() -> None:
    assert keys.robot_state("demo", 3) == "gcf/demo/robot/3/state"
    assert keys.robot_cmd("demo", 3) == "gcf/demo/robot/3/cmd"
    assert keys.plant_pose("demo", 12) == "gcf/demo/plant/12/pose"
    assert keys.alive_robot("demo", 7) == "gcf/demo/alive/robot/7"


def test_run_wide_keys() -> None:
    run = "run-1.a_b"
    assert keys.alive_plant(run) == "gcf/run-1.a_b/alive/plant"
    assert keys.alive_supervisor(run) == "gcf/run-1.a_b/alive/supervisor"
    assert keys.alive_all(run) == "gcf/run-1.a_b/alive/**"
    assert keys.robot_all_states(run) == "gcf/run-1.a_b/robot/*/state"
    assert keys.robot_all_cmds(run) == "gcf/run-1.a_b/robot/*/cmd"
    assert keys.plant_all_poses(run) == "gcf/run-1.a_b/plant/*/pose"
    assert keys.control(run) == "gcf/run-1.a_b/control"
    assert keys.link_stats(run, "robot_4") == "gcf/run-1.a_b/stats/robot_4"
    assert keys.link_stats_all(run) == "gcf/run-1.a_b/stats/*"
    assert keys.run_all(run) == "gcf/run-1.a_b/**"


@pytest.mark.parametrize("run", ["", "a/b", "a*", "a b", "**", "x$y", "été", "a#b", "a?b"])
def test_bad_run_names_are_refused(run: str) -> None:
    with pytest.raises(ValueError, match="run name"):
        keys.validate_run_name(run)
    with pytest.raises(ValueError, match="run name"):
        keys.control(run)


def test_validate_run_name_returns_the_name() -> None:
    assert keys.validate_run_name("A-z_0.9") == "A-z_0.9"


def test_non_string_run_name_is_refused() -> None:
    with pytest.raises(ValueError, match="run name"):
        keys.validate_run_name(5)  # type: ignore[arg-type]


_PER_ROBOT: list[Callable[[str, int], str]] = [
    keys.robot_state,
    keys.robot_cmd,
    keys.plant_pose,
    keys.alive_robot,
]


@pytest.mark.parametrize("make", _PER_ROBOT)
@pytest.mark.parametrize("robot_id", [0, -1, True, 1.0, "1"])
def test_robot_ids_must_be_positive_ints(
    make: Callable[[str, object], str], robot_id: object
) -> None:
    with pytest.raises(ValueError, match="robot_id"):
        make("demo", robot_id)


@pytest.mark.parametrize("node", ["", "a/b", "*"])
def test_bad_node_names_are_refused(node: str) -> None:
    with pytest.raises(ValueError, match="node name"):
        keys.link_stats("demo", node)


@pytest.mark.parametrize("make", _PER_ROBOT)
@pytest.mark.parametrize("robot_id", [1, 9, 10, 123456])
def test_parse_robot_id_inverts_the_builders(
    make: Callable[[str, int], str], robot_id: int
) -> None:
    assert keys.parse_robot_id(make("my-run.2", robot_id)) == robot_id


@pytest.mark.parametrize(
    "key",
    [
        "",
        "gcf/demo/robot/*/state",
        "gcf/demo/robot/0/state",
        "gcf/demo/robot/03/state",
        "gcf/demo/robot/-3/state",
        "gcf/demo/robot/x/state",
        "gcf/demo/robot/3/pose",
        "gcf/demo/robot/3",
        "gcf/demo/robot/3/state/extra",
        "gcf/demo/plant/3/cmd",
        "gcf/demo/alive/plant",
        "gcf/demo/alive/robot/3/x",
        "gcf/demo/control",
        "gcf/demo/stats/robot_3",
        "other/demo/robot/3/state",
        "gcf/robot/3/state",
        "gcf/de/mo/robot/3/state",
        "/gcf/demo/robot/3/state",
    ],
)
def test_parse_robot_id_refuses_other_keys(key: str) -> None:
    assert keys.parse_robot_id(key) is None


def test_all_exports_exist() -> None:
    for name in keys.__all__:
        assert hasattr(keys, name)
