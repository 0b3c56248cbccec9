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
    Control,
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


def _show_up(sup: Supervisor, rid: int) -> None:
    """Robot ``rid``'s token appears (a joiner shows up), and the supervisor's loop runs."""
    sup._handle(keys.alive_robot(RUN, rid), _Liveliness(True), time.time())
    sup.members.tick(sup.alive)


def test_a_join_flood_is_rate_limited(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(members_mod, "JOIN_RATE", 0.0)  # the burst only, however slow this runs
    sup, _ = _supervisor()
    _started(sup)
    for n in range(100):
        _ask(sup, f"n{n}")
    admitted = len(sup.members.pending)
    assert admitted == int(members_mod.JOIN_BURST)
    assert sup.members.joins_rate_limited == 100 - admitted


def test_a_pending_admission_changes_nobody_until_its_token_comes() -> None:
    """Issue 27: phantoms (admitted, never there) re-planned their group each, and the
    formation never converged. An admission is pending until its token appears: the
    roster answers the id but lists no member, and the meter sees no change."""
    sup, lines = _supervisor()
    _started(sup)
    for n in range(3):
        _ask(sup, f"phantom{n}")
    sup.members.tick(sup.alive)
    assert sorted(sup.members.pending) == [10, 11, 12]
    assert sup.members.current.ids == sup.ids and sup.members.version == 0
    assert sup.meter._changes == [] and sup.members.effective_tick == 0
    assert [sup.members.replies[f"phantom{n}"] for n in range(3)] == [10, 11, 12]
    kinds = [e.get("event") for e in lines if e.get("type") == "event"]
    assert kinds.count("join_pending") == 3 and "robot_joined" not in kinds
    # One of them shows up: it alone is planned in, one change.
    _show_up(sup, 11)
    assert sup.members.current.ids == (*sup.ids, 11) and sup.members.version == 1
    assert sorted(sup.members.pending) == [10, 12] and list(sup.members.joins) == [11]
    assert [e["robot"] for e in lines if e.get("event") == "robot_joined"] == [11]
    assert "robot-11" in sup.nodes


def test_the_membership_is_capped(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(members_mod, "JOIN_BURST", 1000.0)
    sup, lines = _supervisor(max_robots=11)
    _started(sup)
    for n in range(5):
        _ask(sup, f"n{n}")
        _show_up(sup, 10 + n)
    assert len(sup.members.current.ids) == 11
    refused = [e for e in lines if e.get("event") == "join_refused"]
    assert len(refused) == 3 and "the run is full: 11 robots" in refused[0]["reason"]


def test_a_pending_admission_that_finds_the_run_full_is_refused_then() -> None:
    # Planned in when it shows up, against the membership then: two admitted while one
    # place was left; the second to show up is refused, and told why.
    sup, lines = _supervisor(max_robots=10)
    _started(sup)
    _ask(sup, "first")
    _ask(sup, "second")
    assert sorted(sup.members.pending) == [10, 11]
    _show_up(sup, 11)
    _show_up(sup, 10)
    assert sup.members.current.ids == (*sup.ids, 11)
    assert "the run is full: 10 robots" in str(sup.members.replies["first"])
    assert sup.members.pending == {}
    refused = [e for e in lines if e.get("event") == "join_refused"]
    assert [e.get("robot") for e in refused] == [10]


def test_an_abandoned_admission_is_released_and_its_answer_withdrawn(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    # Phantoms (admitted, never there) must not keep what they took; a robot that was only
    # slow and asks again is told its admission expired (its id is not given to another).
    monkeypatch.setattr(members_mod, "JOIN_TOKEN_TIMEOUT", 0.0)
    sup, lines = _supervisor()
    _started(sup)
    for n in range(3):
        _ask(sup, f"ghost{n}")
        time.sleep(0.01)
        sup.members.tick(sup.alive)
        assert sup.members.current.ids == sup.ids and sup.members.version == 0
    pending = [e["robot"] for e in lines if e.get("event") == "join_pending"]
    abandoned = [e["robot"] for e in lines if e.get("event") == "join_abandoned"]
    assert pending == abandoned == [10, 11, 12]
    assert not [e for e in lines if e.get("event") in ("robot_joined", "robot_left")]
    assert sup.members.joins == {} and sup.members.pending == {}
    assert sup.members.joins_abandoned == 3
    assert all("admission expired" in str(sup.members.replies[f"ghost{n}"]) for n in range(3))
    # Its id is not given again; a token that comes late plans nothing in.
    _ask(sup, "late")
    assert sup.members.replies["late"] == 13
    _show_up(sup, 10)
    assert 10 not in sup.members.current.ids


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
    sup.members.losses_since -= members_mod.LOSS_WINDOW  # its window has passed
    sup.members.tick(sup.alive)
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
    # States of the tick the run's clock is at now (a fixed tick falls out of the window
    # when this process is slow to get here: a busy machine made the robots silent).
    tick = int((now - sup.start_wall) * sup.s.clock.time_scale / sup.s.dt)
    for rid in sup.ids:
        sup._handle(*_state(rid, tick), now)
    # A robot that joins now: planned in, its token comes, its states a tick later. (The
    # plan first: at nice 10 beside realtime meshes, planning took more than the 0.5 s of
    # silence a robot_silent needs, between a token handled and the check.)
    sup.members.current = plan_join(sup.members.current, robot_id=42, group="a").scenario  # type: ignore[arg-type]
    for rid in sup.ids:
        sup.heard[rid] = time.time()  # the others heard just now, whatever the pace since
    sup._handle(keys.alive_robot(RUN, 42), _Liveliness(True), time.time())
    sup._check_silent()
    assert not [e for e in lines if e.get("event") == "robot_silent"]


def test_a_stop_it_did_not_send_ends_the_run_as_a_stop_request() -> None:
    """Whoever sent it (on a mesh without --users anyone may), a stop on the run's control
    key ends the run: the summary says a stop was requested, not that the plant was lost
    (its token goes because it obeyed). The supervisor's own start and stop do not count."""
    sup, lines = _supervisor(startup_timeout=30.0)
    sup.t.put(keys.control(RUN), encode(Control(command="start", stamp=0.0, wall=1.0)))
    assert sup.stop_requested is None
    sup.t.put(keys.control(RUN), encode(Control(command="stop", stamp=0.0, wall=1.0)))
    summary = sup.run_loop()  # before every node is live: the wait ends at once
    assert summary["stopped_by"] == "stop_request"
    assert [e["event"] for e in summary["events"]] == ["stop_requested"]
    assert lines[-1] is summary


def test_a_silent_robot_is_planned_around_after_its_ticks_and_back_when_heard() -> None:
    """Issue 27, item 3: a robot silent for SILENT_LOST_TICKS ticks of the run's clock (its
    token alive) is lost (cause: silent), planned around and listed as suspended; a state
    from it plans it in again, as a joiner, where it stands."""
    from gcf_mesh.membership import decode_suspended
    from gcf_mesh.messages import Roster, decode
    from gcf_mesh.nodes import supervisor as supervisor_mod

    sup, lines = _supervisor()
    rosters: list[bytes] = []
    sup.t.subscribe(keys.roster(RUN), lambda key, payload: rosters.append(payload))
    _started(sup, ago=10.0)
    now = time.time()
    for rid in sup.ids:
        sup._handle(*_state(rid, 190), now)
    per_tick = sup.s.dt / sup.s.clock.time_scale
    ticks = supervisor_mod.SILENT_LOST_TICKS
    floor = supervisor_mod.SILENT_LOST_FLOOR
    assert ticks * per_tick < floor  # 40 ticks are 2 s here: the wall-clock floor decides
    sup.heard[5] = now - (ticks + 1) * per_tick  # silent for its ticks, not for the floor
    sup._check_silent()
    kinds = [(e.get("event"), e.get("robot")) for e in lines]
    assert ("robot_silent", 5) in kinds and ("robot_lost", 5) not in kinds
    sup.heard[5] = now - floor - 0.05
    sup._check_silent()
    (lost,) = [e for e in lines if e.get("event") == "robot_lost"]
    assert lost["robot"] == 5 and lost["cause"] == "silent" and lost["silent_ticks"] >= ticks
    sup.members.losses_since -= members_mod.LOSS_WINDOW
    sup.members.tick(sup.alive)
    assert 5 not in sup.members.current.ids and 5 in sup.members.suspended
    assert decode_suspended(decode(rosters[-1], Roster).members) == {5}
    # Its id is not free meanwhile: it comes back itself.
    ask = JoinRequest(nonce="as5", wall=time.time(), started=time.time(), want={"id": 5})
    sup._handle(keys.join(RUN, "as5"), ask, time.time())
    assert sup.members.replies["as5"] == "robot id 5 is in use"
    # It wakes: its state (on the transport's thread) makes it heard; planned in again.
    key, msg = _state(5, 230)
    sup.t.put(key, encode(msg))
    sup._check_silent()
    kinds = [(e.get("event"), e.get("robot")) for e in lines]
    assert kinds[-2:] == [("robot_heard", 5), ("robot_joined", 5)], kinds
    assert lines[-1]["rejoined"] is True and lines[-1]["group"] == "a"
    assert 5 in sup.members.current.ids and sup.members.suspended == {}
    assert "suspended" not in decode(rosters[-1], Roster).members
    assert sup.lost == []


def test_a_suspended_robot_whose_token_goes_is_forgotten() -> None:
    sup, _ = _supervisor()
    _started(sup, ago=10.0)
    sup.heard[5] = time.time() - 10.0
    sup._check_silent()
    sup._check_silent()
    sup.members.losses_since -= members_mod.LOSS_WINDOW
    sup.members.tick(sup.alive)
    assert 5 in sup.members.suspended
    sup._handle(keys.alive_robot(RUN, 5), _Liveliness(False), time.time())
    assert sup.members.suspended == {} and 5 not in sup.members.current.ids
