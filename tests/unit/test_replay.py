"""A recording replayed as the supervisor measured it live (gcf_mesh.measurement.TickMeter,
gcf_mesh.analysis.analyze): the recording holds every message, also those that came too late
for the live meter (a tick's last pose after WAIT_TICKS later ticks were complete, a leader
command after its tick was measured); the summary lists the ticks the meter skipped and those
it measured without their leader command, and a replay that honours the list gives the live
figures exactly, where one of every message would not."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gcf_mesh.core.formations import slots_to_world
from gcf_mesh.laws import LAWS, load_scenario
from gcf_mesh.measurement import WAIT_TICKS, TickMeter

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
TICKS = 60
LATE_CMD = 5  # its leader command comes WAIT_TICKS + 5 ticks late
LATE_POSE = (25, 4)  # robot 4's pose of tick 25 comes WAIT_TICKS + 2 ticks late
LOST_POSE = (TICKS - 2, 5)  # robot 5's pose of the last tick but one never comes
PAST_END = WAIT_TICKS + 2  # the plant's ticks after the run's last, that live hears


def _pose(s: Any, k: int, n: int) -> tuple[float, float, float]:
    """Robot ``s.ids[n]`` at tick ``k``: on its slot of a leader driving along x, off to
    the side by a little less each tick."""
    lead = np.array([0.1 * k, 0.0, 0.0])
    x, y = slots_to_world(lead, s.slot_array())[n]
    return float(x), float(y) + 2.0 * 0.9**k + 0.01 * n, 0.0


def _cmd(k: int) -> tuple[float, float]:
    return (2.0, 0.5) if k == LATE_CMD else (1.0, 0.1)


def _pop_to_the_end(meter: TickMeter) -> None:
    """As the supervisor measures: up to the run's last tick (TICKS - 1), no further."""
    while meter.next_tick < TICKS and meter.pop_next() is not None:
        pass


def _live(s: Any) -> TickMeter:
    """The supervisor's meter, as the messages come: in tick order, but for the two late
    and the one lost; the plant's ticks after the run's last come too (it stops later)."""
    meter = LAWS["gcf"].meter(s, True)
    for k in range(TICKS + PAST_END):
        for n, rid in enumerate(s.ids):
            if (k, rid) not in (LATE_POSE, LOST_POSE):
                meter.add_pose(k, rid, _pose(s, k, n))
        if k != LATE_CMD:
            meter.add_leader_cmd(k, *_cmd(k))
        if k == LATE_CMD + WAIT_TICKS + 5:
            meter.add_leader_cmd(LATE_CMD, *_cmd(LATE_CMD))
        if k == LATE_POSE[0] + WAIT_TICKS + 2:
            tick, rid = LATE_POSE
            meter.add_pose(tick, rid, _pose(s, tick, s.index(rid)))
        _pop_to_the_end(meter)
    return meter


def _replay(s: Any, notes: dict[str, Any] | None) -> TickMeter:
    """analyze's order: every recorded pose up to the run's last tick, then every command,
    then the ticks measured; with ``notes`` (the summary's ``replay``) the ticks live skipped
    or measured without their command are too (near the end, the ticks that made live skip
    one are past the last, not replayed)."""
    cmdless = set(notes["without_leader_command"]) if notes else set()
    meter = LAWS["gcf"].meter(s, True)
    if notes:
        meter.skip(notes["skipped"])
    for k in range(TICKS):  # the recording's poses up to the run's last tick
        for n, rid in enumerate(s.ids):
            if (k, rid) != LOST_POSE:
                meter.add_pose(k, rid, _pose(s, k, n))
    for k in range(TICKS):
        if k not in cmdless:
            meter.add_leader_cmd(k, *_cmd(k))
    meter.pop_ready(leader_alive=False)
    return meter


def test_the_replay_of_what_live_skipped_and_measured_without_its_command_is_exact() -> None:
    s = load_scenario(CONFIGS / "fig12_grouped.yaml")
    live = _live(s)
    notes = live.replay_notes()
    assert notes == {
        "skipped": [LATE_POSE[0], LOST_POSE[0]],
        "without_leader_command": [LATE_CMD],
        "exact": True,
    }
    replayed = _replay(s, notes)
    assert list(replayed.ticks) == list(live.ticks)
    assert replayed.robot_report() == live.robot_report()
    assert replayed.convergence() == live.convergence()
    # Every message, as a replay without the notes takes them: not what live measured.
    naive = _replay(s, None)
    assert list(naive.ticks) != list(live.ticks)
    assert naive.robot_report() != live.robot_report()
