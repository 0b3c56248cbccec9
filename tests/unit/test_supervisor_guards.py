"""The supervisor trusts nothing it receives (issue 10): far-future ticks, ids that are not
members, stats from made-up nodes, join floods, the membership cap, a silent robot."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any

import pytest

from gcf_mesh import keys
from gcf_mesh.laws import load_scenario
from gcf_mesh.limits import MAX_TICK
from gcf_mesh.membership import plan_join
from gcf_mesh.messages import (
    JoinRequest,
    LinkReport,
    PlantPose,
    RobotState,
    VelocityCommand,
    encode,
)
from gcf_mesh.nodes import members as members_mod
from gcf_mesh.nodes.runtime import StopFlag
from gcf_mesh.nodes.supervisor import Supervisor, _Liveliness
from gcf_mesh.scenario import ClockSpec, Scenario
from gcf_mesh.transport import MemoryBus, MemoryTransport

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
RUN = "guards"


def _supervisor(mode: str = "realtime", **kw: Any) -> tuple[Supervisor, list[dict[str, Any]]]:
    s = load_scenario(CONFIGS / "fig12_grouped.yaml")
    s = dataclasses.replace(s, clock=ClockSpec(mode=mode, time_scale=1.0))
    lines: list[dict[str, Any]] = []
    sup = Supervisor(
        s, MemoryTransport(MemoryBus()), RUN, StopFlag(install=False), lines.append, **kw
    )
    return sup, lines


def _started(sup: Supervisor, ago: float = 0.0) -> None:
    sup.start_wall = time.time() - ago
    sup.members.start(sup.start_wall)
    for name in sup.expected:
        sup._handle(f"gcf/{RUN}/alive/{name}", _Liveliness(True), time.time())


def _pose(rid: int, tick: int) -> tuple[str, PlantPose]:
    msg = PlantPose(robot_id=rid, seq=tick, tick=tick, stamp=tick * 0.05, wall=0.0, pose=(0, 0, 0))
    return keys.plant_pose(RUN, rid), msg


def _state(rid: int, tick: int) -> tuple[str, RobotState]:
    msg = RobotState(
        robot_id=rid,
        seq=0,
        tick=tick,
        stamp=tick * 0.05,
        wall=0.0,
        pose=(0.0, 0.0, 0.0),
        inputs=(0.0, 0.0),
        reference=(0.0, 0.0),
        formation=(0.0, 0.0, 0.0),
        slot=(0.0, 0.0),
        stale_neighbours=0,
    )
    return keys.robot_state(RUN, rid), msg


def _measure(sup: Supervisor, ticks: range) -> None:
    lead = sup.meter.leader
    assert lead is not None
    for k in ticks:
        for rid in sup.ids:
            sup._handle(*_pose(rid, k), time.time())
        cmd = VelocityCommand(robot_id=lead, seq=k, tick=k, stamp=k * 0.05, wall=0, v=0, omega=0)
        sup._handle(keys.robot_cmd(RUN, lead), cmd, time.time())
    sup._measure_ready_ticks()


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_a_far_future_pose_is_dropped_and_the_meter_carries_on(mode: str) -> None:
    # Before: a pose of tick 2^40 made the meter skip every tick up to it (99 % CPU, no end);
    # the wire now refuses ticks beyond MAX_TICK, the supervisor any beyond its window.
    sup, _ = _supervisor(mode)
    _started(sup)
    for rid in sup.ids:
        sup._handle(*_pose(rid, MAX_TICK), time.time())
    _measure(sup, range(5))
    assert sup.meter.next_tick == 5 and sup.meter.skipped == 0
    assert sup.rejected["out_of_window"] == len(sup.ids)


def test_ticks_within_the_window_are_accepted() -> None:
    sup, _ = _supervisor()
    _started(sup, ago=2.0)  # the clock is at tick 40
    ahead = sup.window.ahead
    assert ahead >= 10, "max_age (0.5 s) ahead, at least"
    sup._handle(*_pose(2, 40 + ahead), time.time())
    sup._handle(*_pose(2, 40 + ahead + 5), time.time())
    assert sup.rejected["out_of_window"] == 1


def test_poses_and_states_of_robots_that_are_not_members_are_dropped() -> None:
    sup, _ = _supervisor()
    _started(sup)
    sup._handle(*_pose(77, 0), time.time())
    sup._handle(*_state(78, 0), time.time())
    assert sup.rejected["not_member"] == 2
    assert 77 not in sup.meter._poses.get(0, {})
    assert 78 not in sup.stale


def test_stats_from_made_up_nodes_never_reach_the_summary() -> None:
    sup, _ = _supervisor()
    report = LinkReport(
        node="robot-999", wall=0.0, links={}, malformed=0, ticks=1, missed=0, skipped=0
    )
    sup._handle(keys.link_stats(RUN, "robot-999"), report, time.time())
    mislabelled = dataclasses.replace(report, node="plant")
    sup._handle(keys.link_stats(RUN, "robot-3"), mislabelled, time.time())
    real = dataclasses.replace(report, node="robot-3")
    sup._handle(keys.link_stats(RUN, "robot-3"), real, time.time())
    assert set(sup.reports) == {"robot-3"}
    assert sup.rejected["unknown_node"] == 2
    summary = sup._finish("test")
    assert set(summary["nodes"]) == {"robot-3"}
    assert summary["rejected"]["unknown_node"] == 2


def _ask(sup: Supervisor, nonce: str) -> None:
    msg = JoinRequest(nonce=nonce, wall=time.time(), started=time.time(), want={})
    sup._handle(keys.join(RUN, nonce), msg, time.time())


def test_a_join_flood_is_rate_limited(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(members_mod, "JOIN_RATE", 0.0)  # the burst only, however slow this runs
    sup, _ = _supervisor()
    _started(sup)
    for n in range(100):
        _ask(sup, f"n{n}")
    admitted = len(sup.members.current.ids) - len(sup.ids)
    assert admitted == int(members_mod.JOIN_BURST)
    assert sup.members.joins_rate_limited == 100 - admitted


def test_the_membership_is_capped(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(members_mod, "JOIN_BURST", 1000.0)
    sup, lines = _supervisor(max_robots=11)
    _started(sup)
    for n in range(5):
        _ask(sup, f"n{n}")
    assert len(sup.members.current.ids) == 11
    refused = [e for e in lines if e.get("event") == "join_refused"]
    assert len(refused) == 3 and "the run is full: 11 robots" in refused[0]["reason"]


def test_an_abandoned_admission_is_released_and_its_answer_withdrawn(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Phantoms (admitted, never there) must not keep what they took; a robot that was only
    # slow and asks again is told its admission expired (its id is not given to another).
    monkeypatch.setattr(members_mod, "JOIN_TOKEN_TIMEOUT", 0.0)
    monkeypatch.setattr(members_mod, "JOIN_LEAD", 0.0)
    sup, lines = _supervisor()
    _started(sup)
    for n in range(3):
        _ask(sup, f"ghost{n}")
        time.sleep(0.01)
        sup.members.tick(sup.alive)
        assert sup.members.current.ids == sup.ids
    joined = [e["robot"] for e in lines if e.get("event") == "robot_joined"]
    assert joined == [10, 11, 12]
    assert sup.members.joins == {}
    assert all("admission expired" in str(sup.members.replies[f"ghost{n}"]) for n in range(3))


def test_a_robot_whose_states_stop_is_reported_silent_then_heard() -> None:
    sup, lines = _supervisor()
    _started(sup, ago=5.0)
    now = time.time()
    for rid in sup.ids:
        sup._handle(*_state(rid, 90), now)
    sup.heard[4] = now - 1.0  # more than max_age (0.5 s, SILENT_FLOOR) ago, its token alive
    sup._check_silent()
    silent = [e["robot"] for e in lines if e.get("event") == "robot_silent"]
    assert silent == [4]
    sup._check_silent()
    assert [e["robot"] for e in lines if e.get("event") == "robot_silent"] == [4], "once"
    sup._handle(*_state(4, 91), time.time())
    assert [e["robot"] for e in lines if e.get("event") == "robot_heard"] == [4]


def test_a_robot_is_heard_when_its_state_arrives_not_when_the_loop_gets_to_it() -> None:
    # An overloaded supervisor's loop trails its inbox: the states waiting in it were heard.
    sup, lines = _supervisor()
    _started(sup, ago=5.0)
    sup.heard = {rid: time.time() - 1.0 for rid in sup.ids}  # silent for a second...
    for rid in sup.ids:
        key, msg = _state(rid, 90)
        sup.t.put(key, encode(msg))  # ... until now: arrived, not handled yet
    sup._check_silent()
    assert [e for e in lines if e.get("event") == "robot_silent"] == []
    # A forged state of an id never seen alive takes no place.
    key, msg = _state(999, 90)
    sup.t.put(keys.robot_state(RUN, 999), encode(msg))
    assert 999 not in sup.heard


def test_a_lost_robot_is_not_reported_silent() -> None:
    sup, lines = _supervisor()
    _started(sup, ago=5.0)
    sup._handle(keys.alive_robot(RUN, 4), _Liveliness(False), time.time())
    sup.heard = {rid: time.time() - 10.0 for rid in sup.ids}
    sup._check_silent()
    assert 4 not in [e["robot"] for e in lines if e.get("event") == "robot_silent"]
    assert isinstance(sup.members.current, Scenario) and 4 not in sup.members.current.ids


def test_tokens_that_go_with_a_ctrl_c_are_not_re_planned() -> None:
    # Ctrl-C reaches every process at once: re-planning each vanishing robot (importing
    # scipy on the way) once made the supervisor miss the launcher's grace and its summary.
    sup, lines = _supervisor()
    _started(sup)
    sup.stop.set()
    for rid in (4, 5, 6):
        sup._handle(keys.alive_robot(RUN, rid), _Liveliness(False), time.time())
    assert sup.members.current.ids == sup.ids and sup.members.version == 0
    assert not [e for e in lines if e.get("event") in ("robot_lost", "robot_left")]


def test_a_refusal_too_long_for_the_roster_is_cut_not_a_crash() -> None:
    sup, _ = _supervisor()
    _started(sup)
    sup.members.reply("n", "no group 'x'; groups are " + ", ".join(f"g{i}" for i in range(2000)))
    sup.members.publish()  # built a Roster: it refuses reasons longer than it carries
    assert isinstance(sup.members.replies["n"], str) and len(sup.members.replies["n"]) < 2000


@pytest.mark.parametrize("mode", ["realtime", "lockstep"])
def test_a_forged_pose_inside_the_window_skips_no_real_tick(mode: str) -> None:
    # One pose of a later tick, accepted, once made the meter skip every incomplete tick
    # up to it; and with the window following the meter, forgeries walked it onward.
    sup, _ = _supervisor(mode)
    _started(sup, ago=1.0)  # realtime: the clock is at tick 20, as far as the real ticks go
    forged = 20 + sup.window.ahead if mode == "realtime" else sup.s.steps
    for n in range(20):
        sup._handle(*_pose(2, forged + n), time.time())
        # The real tick n, its poses arriving one by one after the forgeries.
        _measure(sup, range(n, n + 1))
    assert sup.meter.next_tick == 20 and sup.meter.skipped == 0


def test_a_stop_is_not_kept_waiting_by_a_backlog_of_ticks() -> None:
    # An overloaded supervisor (50 robots here) had hundreds of ticks ready at Ctrl-C and
    # measured them all past the launcher's grace: the summary and the file's index were lost.
    sup, _ = _supervisor()
    _started(sup, ago=5.0)
    lead = sup.meter.leader
    assert lead is not None
    for k in range(50):
        for rid in sup.ids:
            sup._handle(*_pose(rid, k), time.time())
        cmd = VelocityCommand(robot_id=lead, seq=k, tick=k, stamp=k * 0.05, wall=0, v=0, omega=0)
        sup._handle(keys.robot_cmd(RUN, lead), cmd, time.time())
    sup.stop.set()
    sup._measure_ready_ticks()
    assert sup.meter.next_tick == 0
    summary = sup._finish("interrupt")
    assert summary["stopped_by"] == "interrupt" and summary["overflow"] == 0


def test_a_newcomer_is_not_silent_before_its_first_state() -> None:
    sup, lines = _supervisor()
    _started(sup, ago=5.0)
    now = time.time()
    for rid in sup.ids:
        sup._handle(*_state(rid, 90), now)
    # A robot that joins now: its token first, its states a tick later.
    sup._handle(keys.alive_robot(RUN, 42), _Liveliness(True), time.time())
    sup.members.current = plan_join(sup.members.current, robot_id=42, group="a").scenario  # type: ignore[arg-type]
    sup._check_silent()
    assert not [e for e in lines if e.get("event") == "robot_silent"]
