"""Every Zenoh key expression of a run, in one place.

All keys of a run live under ``gcf/<run>/``, so several runs can share one Zenoh network and
a recorder can take a whole run with :func:`run_all`::

    gcf/<run>/robot/<id>/state     RobotState, robot -> neighbours (through the link emulator)
    gcf/<run>/robot/<id>/cmd       VelocityCommand, robot -> plant
    gcf/<run>/robot/<id>/body      BodyPose, a robot whose body moves outside the plant
                                   (robot --ros2) -> plant
    gcf/<run>/plant/<id>/pose      PlantPose, plant -> robot
    gcf/<run>/alive/robot/<id>     liveliness token of a robot process
    gcf/<run>/alive/plant          liveliness token of the plant
    gcf/<run>/alive/supervisor     liveliness token of the supervisor
    gcf/<run>/control              Control, supervisor -> all (start/stop)
    gcf/<run>/stats/<node>         LinkReport, any node -> recorder

Robot ids are positive ints, as users write them in scenarios.
"""

from __future__ import annotations

import re

__all__ = [
    "PREFIX",
    "alive_all",
    "alive_plant",
    "alive_robot",
    "alive_robots",
    "alive_supervisor",
    "control",
    "formation",
    "formation_all",
    "formation_answer",
    "join",
    "join_all",
    "link_stats",
    "link_stats_all",
    "parse_robot_id",
    "plant_all_poses",
    "plant_pose",
    "progress",
    "robot_all_bodies",
    "robot_all_cmds",
    "robot_all_states",
    "robot_body",
    "robot_cmd",
    "robot_state",
    "roster",
    "roster_any_run",
    "run_all",
    "run_of",
    "validate_run_name",
]

PREFIX = "gcf"

# Zenoh gives '*', '$', '#', '?' and '/' meaning in key expressions; this set keeps a name one
# literal chunk.
_NAME = re.compile(r"[A-Za-z0-9_.\-]+")
# Ids as robot_id() writes them: decimal, no sign, no leading zero.
_ID = r"[1-9][0-9]*"
_ROBOT_KEY = re.compile(
    rf"{PREFIX}/[A-Za-z0-9_.\-]+/(?:robot/({_ID})/(?:state|cmd|body)|plant/({_ID})/pose|alive/robot/({_ID}))"
)


def validate_run_name(run: str) -> str:
    """Check a run name and return it unchanged.

    Parameters
    ----------
    run : str
        Non-empty, only ASCII letters, digits, ``_``, ``.`` and ``-``.

    Raises
    ------
    ValueError
        If the run name is empty or holds any other character.
    """
    if not isinstance(run, str) or _NAME.fullmatch(run) is None:
        raise ValueError(f"run name must be non-empty and use only [A-Za-z0-9_.-], got {run!r}")
    return run


def _node_name(node: str) -> str:
    if not isinstance(node, str) or _NAME.fullmatch(node) is None:
        raise ValueError(f"node name must be non-empty and use only [A-Za-z0-9_.-], got {node!r}")
    return node


def _robot_id(robot_id: int) -> int:
    # bool is an int subclass; True must not become robot 1.
    if type(robot_id) is not int or robot_id < 1:
        raise ValueError(f"robot_id must be a positive int, got {robot_id!r}")
    return robot_id


def _base(run: str) -> str:
    return f"{PREFIX}/{validate_run_name(run)}"


def robot_state(run: str, robot_id: int) -> str:
    """Key of a robot's published state: ``gcf/<run>/robot/<id>/state``."""
    return f"{_base(run)}/robot/{_robot_id(robot_id)}/state"


def robot_cmd(run: str, robot_id: int) -> str:
    """Key of a robot's velocity command to the plant: ``gcf/<run>/robot/<id>/cmd``."""
    return f"{_base(run)}/robot/{_robot_id(robot_id)}/cmd"


def robot_body(run: str, robot_id: int) -> str:
    """Key of the measured pose of a robot's own body, for a robot the plant does not
    integrate (``robot --ros2``): ``gcf/<run>/robot/<id>/body``. Under the robot's own keys,
    so access control lets only that robot's user publish it."""
    return f"{_base(run)}/robot/{_robot_id(robot_id)}/body"


def robot_all_bodies(run: str) -> str:
    """Every robot's body pose: ``gcf/<run>/robot/*/body``."""
    return f"{_base(run)}/robot/*/body"


def plant_pose(run: str, robot_id: int) -> str:
    """Key of the plant's pose of one robot: ``gcf/<run>/plant/<id>/pose``."""
    return f"{_base(run)}/plant/{_robot_id(robot_id)}/pose"


def alive_robot(run: str, robot_id: int) -> str:
    """Liveliness token of a robot process: ``gcf/<run>/alive/robot/<id>``."""
    return f"{_base(run)}/alive/robot/{_robot_id(robot_id)}"


def alive_plant(run: str) -> str:
    """Liveliness token of the plant: ``gcf/<run>/alive/plant``."""
    return f"{_base(run)}/alive/plant"


def alive_supervisor(run: str) -> str:
    """Liveliness token of the supervisor: ``gcf/<run>/alive/supervisor``."""
    return f"{_base(run)}/alive/supervisor"


def alive_all(run: str) -> str:
    """Every liveliness token of the run: ``gcf/<run>/alive/**``."""
    return f"{_base(run)}/alive/**"


def alive_robots(run: str) -> str:
    """Every robot's liveliness token: ``gcf/<run>/alive/robot/*``."""
    return f"{_base(run)}/alive/robot/*"


def robot_all_states(run: str) -> str:
    """Every robot's state: ``gcf/<run>/robot/*/state``."""
    return f"{_base(run)}/robot/*/state"


def robot_all_cmds(run: str) -> str:
    """Every robot's command: ``gcf/<run>/robot/*/cmd``."""
    return f"{_base(run)}/robot/*/cmd"


def plant_all_poses(run: str) -> str:
    """Every pose the plant publishes: ``gcf/<run>/plant/*/pose``."""
    return f"{_base(run)}/plant/*/pose"


def control(run: str) -> str:
    """Supervisor-to-all start/stop commands: ``gcf/<run>/control``."""
    return f"{_base(run)}/control"


def progress(run: str) -> str:
    """Lockstep: how far the supervisor has measured, for the plant: ``gcf/<run>/progress``."""
    return f"{_base(run)}/progress"


def join(run: str, nonce: str) -> str:
    """A robot's request to join a running mesh: ``gcf/<run>/join/<nonce>``."""
    return f"{_base(run)}/join/{_node_name(nonce)}"


def join_all(run: str) -> str:
    """Every join request: ``gcf/<run>/join/*``."""
    return f"{_base(run)}/join/*"


def formation(run: str, nonce: str) -> str:
    """A request to switch a formation (``gcf-mesh formation``):
    ``gcf/<run>/formation/<nonce>``."""
    return f"{_base(run)}/formation/{_node_name(nonce)}"


def formation_all(run: str) -> str:
    """Every formation request: ``gcf/<run>/formation/*``."""
    return f"{_base(run)}/formation/*"


def formation_answer(run: str, nonce: str) -> str:
    """The supervisor's answer to formation request ``nonce``:
    ``gcf/<run>/formation-answer/<nonce>``."""
    return f"{_base(run)}/formation-answer/{_node_name(nonce)}"


def roster(run: str) -> str:
    """The supervisor's membership of the run: ``gcf/<run>/roster``."""
    return f"{_base(run)}/roster"


def roster_any_run() -> str:
    """The membership of every run on the router: ``gcf/*/roster``."""
    return f"{PREFIX}/*/roster"


def run_of(key: str) -> str | None:
    """The run name in any ``gcf/<run>/...`` key, or None."""
    parts = key.split("/")
    if len(parts) < 3 or parts[0] != PREFIX or not _NAME.fullmatch(parts[1]):
        return None
    return parts[1]


def link_stats(run: str, node: str) -> str:
    """A node's link statistics report: ``gcf/<run>/stats/<node>``.

    Raises
    ------
    ValueError
        If ``node`` is empty or has characters outside ``[A-Za-z0-9_.-]``.
    """
    return f"{_base(run)}/stats/{_node_name(node)}"


def link_stats_all(run: str) -> str:
    """Every node's link statistics: ``gcf/<run>/stats/*``."""
    return f"{_base(run)}/stats/*"


def run_all(run: str) -> str:
    """Everything in the run: ``gcf/<run>/**``."""
    return f"{_base(run)}/**"


def parse_robot_id(key: str) -> int | None:
    """Robot id in a robot state/cmd/body, plant pose or robot liveliness key.

    Parameters
    ----------
    key : str
        A concrete key expression, e.g. ``"gcf/demo/robot/3/state"``.

    Returns
    -------
    int or None
        The id, or None if ``key`` is not one of those forms (including wildcards and ids
        that :func:`robot_state` and friends would never write, such as ``0`` or ``03``).
    """
    match = _ROBOT_KEY.fullmatch(key)
    if match is None:
        return None
    return int(next(group for group in match.groups() if group is not None))
