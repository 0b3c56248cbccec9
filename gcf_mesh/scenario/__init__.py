"""Scenario files: YAML in, a frozen, validated :class:`RunSpec` out.

The package: :mod:`~gcf_mesh.scenario.model` (the frozen types),
:mod:`~gcf_mesh.scenario.sections` (a reader a section),
:mod:`~gcf_mesh.scenario.topology` (the graph's parameters and start checks),
:mod:`~gcf_mesh.scenario.feasibility` (can every robot hold its slot),
:mod:`~gcf_mesh.scenario.schedule` (formation switches) and
:mod:`~gcf_mesh.scenario.build` (the whole file). What other modules use is here.

What every law's file has (robots, time, convergence, network, clock) is read here, and so
is the leader-follower formation task (groups, leader, slots, topology) that GCF, Kanayama
and l-psi share; each law reads its own section (:mod:`gcf_mesh.laws`), with the field reader
of :mod:`gcf_mesh.fields`.

Every problem raises :class:`~gcf_mesh.errors.ScenarioError` naming the file, the field (a
path such as ``robots[2].pose``) and what was expected. Unknown keys are errors, so a typo
never silently falls back to a default. The README's "Scenario files" section documents the
schema; ``configs/`` holds the paper's cases.
"""

from __future__ import annotations

from gcf_mesh.scenario.build import formation_from_data
from gcf_mesh.scenario.feasibility import (
    RELATIVE_SLACK,
    Shortfall,
    check_feasible,
    path_motions,
    read_feasibility,
    shortfall_message,
    slot_field,
    slot_shortfalls,
)
from gcf_mesh.scenario.model import (
    FEASIBILITY,
    LEADERS,
    MAX_SWITCHES,
    PLANT,
    TOPOLOGY_MODES,
    CirclePath,
    ClockSpec,
    ControllerReader,
    ControllerSpec,
    Feasibility,
    GoalPath,
    Group,
    LinePath,
    NetworkSpec,
    PathSpec,
    Robot,
    RunSpec,
    Scenario,
    StartRegion,
    Switch,
    TopologyMode,
    WaypointPath,
)
from gcf_mesh.scenario.schedule import formations_in_force, moved_by, switch_formation, switch_moves
from gcf_mesh.scenario.sections import (
    RunHead,
    check_run_size,
    read_clock,
    read_convergence,
    read_max_age,
    read_name,
    read_network,
    read_robots,
    read_run_head,
    read_starts,
    read_time,
)

__all__ = [
    "FEASIBILITY",
    "LEADERS",
    "MAX_SWITCHES",
    "PLANT",
    "RELATIVE_SLACK",
    "TOPOLOGY_MODES",
    "CirclePath",
    "ClockSpec",
    "ControllerReader",
    "ControllerSpec",
    "Feasibility",
    "GoalPath",
    "Group",
    "LinePath",
    "NetworkSpec",
    "PathSpec",
    "Robot",
    "RunHead",
    "RunSpec",
    "Scenario",
    "Shortfall",
    "StartRegion",
    "Switch",
    "TopologyMode",
    "WaypointPath",
    "check_feasible",
    "check_run_size",
    "formation_from_data",
    "formations_in_force",
    "moved_by",
    "path_motions",
    "read_clock",
    "read_convergence",
    "read_feasibility",
    "read_max_age",
    "read_name",
    "read_network",
    "read_robots",
    "read_run_head",
    "read_starts",
    "read_time",
    "shortfall_message",
    "slot_field",
    "slot_shortfalls",
    "switch_formation",
    "switch_moves",
]
