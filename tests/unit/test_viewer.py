"""``gcf-mesh view``'s viewer (``gcf_mesh.nodes.viewer``) on an in-memory bus: it follows the
supervisor's roster as a robot does (forged versions and far-off ticks do not take it over),
and it tells a run that ended from one that is gone."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import msgpack

from gcf_mesh import keys
from gcf_mesh.laws import load_scenario, parse_scenario
from gcf_mesh.membership import encode_members, plan_join, plan_leave
from gcf_mesh.messages import Control, LinkReport, PlantPose, Roster, encode
from gcf_mesh.nodes.runtime import ROSTER_FORGET, StopFlag
from gcf_mesh.nodes.viewer import (
    LOCKSTEP_SILENCE,
    RUN_SILENCE,
    TOKEN_SILENCE,
    FirstRoster,
    Viewer,
)
from gcf_mesh.recording.recorder import Recorder
from gcf_mesh.scenario import RunSpec, Scenario
from gcf_mesh.transport import MemoryBus, MemoryTransport

FIG12 = Path(__file__).resolve().parents[2] / "configs" / "fig12_grouped.yaml"
RUN = "r"
START = 1_000.0  # wall time of the run's time zero [s]
ROSTER = keys.roster(RUN)


def _fig12() -> Scenario:
    s = load_scenario(FIG12)
    assert isinstance(s, Scenario) and s.clock.mode == "realtime"
    return s


def _roster(s: Scenario, version: int, tick: int) -> Roster:
    return Roster(
        version=version,
        effective_tick=tick,
        start_wall=START,
        time_scale=1.0,
        scenario=s.text,
        members=encode_members(s),
        replies={},
    )


def _tick(t: float, s: RunSpec) -> int:
    return round(t / s.dt)


def _viewer(s: Scenario) -> Viewer:
    """A viewer that attached with the run's first roster, at its start."""
    return Viewer(
        MemoryTransport(MemoryBus()), RUN, _roster(s, 0, 0), Recorder(None, s, RUN), START
    )


def _at(v: Viewer, msg: Roster, t: float) -> None:
    """``msg`` arrives at run time ``t`` [s], and the viewer's loop goes round once."""
    v.handle(ROSTER, msg, START + t)
    v.follow(_tick(t, v.s), START + t)


def _measure_tick(v: Viewer, s: Scenario, tick: int) -> None:
    """Every member of ``s`` has its pose at ``tick``; the viewer measures it."""
    for rid in s.ids:
        x, y = s.slots[rid]
        pose = PlantPose(
            robot_id=rid, seq=tick, tick=tick, stamp=tick * s.dt, wall=START + tick * s.dt,
            pose=(x, y, 0.0),
        )  # fmt: skip
        v.handle(keys.plant_pose(RUN, rid), pose, START + tick * s.dt)
    v.follow(tick)
    v.measure()


def test_a_forged_roster_version_gives_way_to_the_supervisors_later_change() -> None:
    s = _fig12()
    v = _viewer(s)
    joined = plan_join(s)
    # Anyone on a mesh without --users: the run's own membership under version 2^31 ...
    _at(v, _roster(s, 2**31, 0), 2.0)
    assert v.members is not None and v.members.ids == s.ids
    # ... then the supervisor admits a robot (version 1, effective at 3.5 s) and re-sends
    # its roster every second. Like every robot, the viewer believes 2^31 while it is fresh,
    t_join = _tick(3.5, s)
    for t in (3.0, 4.0, 5.0):
        _at(v, _roster(joined.scenario, 1, t_join), t)
        assert v.members.ids == s.ids, t
    # ... and takes the supervisor's once 2^31 was not re-sent for ROSTER_FORGET.
    _at(v, _roster(joined.scenario, 1, t_join), 2.0 + ROSTER_FORGET + 0.5)
    assert v.members.ids == joined.scenario.ids
    assert v.meter.expects(joined.robot_id)
    _measure_tick(v, joined.scenario, _tick(6.5, s))
    assert joined.robot_id in v.meter.last_errors  # measured with the newcomer
    # Its later changes are followed as ever: the robot leaves again.
    left = plan_leave(joined.scenario, joined.robot_id)
    _at(v, _roster(left, 2, _tick(7.5, s)), 7.0)
    assert v.members.ids == joined.scenario.ids  # not before its tick
    v.follow(_tick(7.5, s))
    assert v.members.ids == left.ids
    assert v.counters.malformed == 0 and v.counters.out_of_window == 0


def test_a_roster_effective_far_ahead_is_dropped_counted_and_changes_nothing() -> None:
    s = _fig12()
    v = _viewer(s)
    joined = plan_join(s)
    far = _roster(joined.scenario, 1, 2**31 - 1)  # the largest tick the wire carries
    _at(v, far, 2.0)
    v.follow(2**31 - 1)  # even were the run's clock there: it was never taken
    assert v.counters.out_of_window == 1
    assert v.members is not None and v.members.ids == s.ids
    assert not v.meter.expects(joined.robot_id)
    # One beyond what the wire carries (2^40) does not decode: malformed.
    raw = msgpack.unpackb(encode(far))
    raw["effective_tick"] = 2**40
    v.inbox.callback(Roster)(ROSTER, msgpack.packb(raw, use_bin_type=True))
    assert v.counters.malformed == 1 and not list(v.inbox.drain())
    # The supervisor's own change, of the same version, is not locked out by either.
    _at(v, _roster(joined.scenario, 1, _tick(2.5, s)), 2.1)
    v.follow(_tick(2.5, s))
    assert v.members.ids == joined.scenario.ids
    assert "1 malformed, 1 out of window" in v.status()


def test_changes_due_at_once_are_each_measured_from_their_own_tick() -> None:
    s = _fig12()
    v = _viewer(s)
    one = plan_join(s)
    two = plan_join(one.scenario)
    _at(v, _roster(one.scenario, 1, _tick(2.5, s)), 2.0)
    _at(v, _roster(two.scenario, 2, _tick(2.7, s)), 2.1)
    v.follow(_tick(3.0, s))  # a loop that came round late: both are due
    assert [at for at, _ in v.meter._changes] == [_tick(2.5, s), _tick(2.7, s)]
    _measure_tick(v, one.scenario, _tick(2.6, s))
    assert one.robot_id in v.meter.last_errors and two.robot_id not in v.meter.last_errors


def test_the_run_ends_with_its_stop_and_is_gone_without_one() -> None:
    s = _fig12()
    sup = keys.alive_supervisor(RUN)
    v = _viewer(s)
    v.handle(sup, _token(True), START)
    assert v.over(START + 1.0) == (False, None)
    # The supervisor's token goes while rosters keep coming: the view goes on.
    v.handle(sup, _token(False), START + 2.0)
    _at(v, _roster(s, 0, 0), 3.0)
    assert v.over(START + 3.0 + TOKEN_SILENCE - 0.5) == (False, None)
    # Then no roster for TOKEN_SILENCE and no stop: gone (the router or the supervisor died).
    over, gone = v.over(START + 3.0 + TOKEN_SILENCE + 0.5)
    assert over and gone is not None and f"run {RUN} is gone" in gone, gone
    assert "token went" in gone
    # Without a token gone (a viewer that never saw it, a router that never said), it
    # takes RUN_SILENCE.
    v = _viewer(s)
    assert v.over(START + RUN_SILENCE - 0.5) == (False, None)
    over, gone = v.over(START + RUN_SILENCE + 0.5)
    assert over and gone is not None and "token" not in gone, gone
    # A lockstep run whose supervisor is alive may pause far longer (a busy machine): it
    # is gone after LOCKSTEP_SILENCE, or TOKEN_SILENCE once its supervisor's token goes.
    lockstep = parse_scenario(FIG12.read_text() + "\nclock: {mode: lockstep}\n", "lockstep")
    assert isinstance(lockstep, Scenario) and lockstep.clock.mode == "lockstep"
    v = _viewer(lockstep)
    v.handle(sup, _token(True), START)
    assert v.over(START + LOCKSTEP_SILENCE - 0.5) == (False, None)
    over, gone = v.over(START + LOCKSTEP_SILENCE + 0.5)
    assert over and gone is not None and "token" not in gone, gone
    v = _viewer(lockstep)
    v.handle(sup, _token(True), START)
    assert v.over(START + 1.0) == (False, None)
    v.handle(sup, _token(False), START + 10.0)
    over, gone = v.over(START + 10.0)
    assert over and gone is not None and "token went" in gone, gone  # long silent already
    # With the run's stop heard, the token going is the run's end ...
    v = _viewer(s)
    v.handle(sup, _token(True), START)
    _at(v, _roster(s, 0, 0), 8.5)
    v.handle(keys.control(RUN), Control(command="stop", stamp=9.0, wall=START + 9.0), START + 9.0)
    assert v.over(START + 9.1) == (False, None)
    v.handle(sup, _token(False), START + 9.6)
    assert v.over(START + 9.6) == (True, None)
    # ... and so is silence after it (a supervisor slow to go).
    v = _viewer(s)
    v.handle(keys.control(RUN), Control(command="stop", stamp=9.0, wall=START + 9.0), START + 9.0)
    assert v.over(START + RUN_SILENCE + 1.0) == (True, None)


def test_a_signal_after_the_runs_stop_finds_the_run_ended() -> None:
    """``up --ros2`` SIGTERMs its bridge if the bridge has not seen the supervisor's token go
    within BRIDGE_GRACE: a stop already in its inbox then is the run's end, not an
    interruption (the bridge said "(interrupted)" for a run that had ended, under load)."""
    s = _fig12()
    bus = MemoryBus()
    v = Viewer(MemoryTransport(bus), RUN, _roster(s, 0, 0), Recorder(None, s, RUN), START)
    MemoryTransport(bus).put(
        keys.control(RUN), encode(Control(command="stop", stamp=9.0, wall=START + 9.0))
    )
    stop = StopFlag(install=False)
    stop.set()
    assert v.run_until_done(stop, lambda line: None) is None
    assert v.stopped, "the stop waiting in the inbox was not read"
    # Without a stop, a signal is an interruption.
    quiet = Viewer(MemoryTransport(bus), RUN, _roster(s, 0, 0), Recorder(None, s, RUN), START)
    assert quiet.run_until_done(stop, lambda line: None) is None and not quiet.stopped


def test_a_viewer_starts_from_a_run_description_that_is_re_sent_not_from_a_burst() -> None:

    s = _fig12()
    real = _roster(s, 0, 0)
    fake = dataclasses.replace(real, start_wall=START + 500.0)  # another run's clock
    picker = FirstRoster(RUN)
    for n in range(10):  # a burst of forgeries, 0.5 s long, that stops
        assert picker.offer(fake, START + 0.05 * n) is None
    assert picker.offer(dataclasses.replace(real, scenario="not: [a, scenario"), START) is None
    assert picker.offer(real, START + 0.2) is None  # the supervisor's first ...
    assert picker.offer(real, START + 1.2) is real  # ... and its re-send, a second later
    # Bounded: a flood of descriptions forgets the oldest.
    for n in range(3 * FirstRoster.KEPT):
        picker.offer(dataclasses.replace(fake, start_wall=START + n), START + 2.0)
    assert len(picker._first) <= FirstRoster.KEPT


def test_a_viewer_does_not_start_from_a_run_of_more_than_max_robots() -> None:
    """What a roster names the viewer holds, and anyone may publish one on a mesh without
    --users: a run of more robots than --max-robots is not attached to, however re-sent,
    and the viewer says how many it named (give that to view it)."""
    s = _fig12()
    real = _roster(s, 0, 0)
    picker = FirstRoster(RUN, max_robots=len(s.ids) - 1)
    assert picker.offer(real, START) is None
    assert picker.offer(real, START + 5.0) is None
    assert picker.too_many == len(s.ids)
    exact = FirstRoster(RUN, max_robots=len(s.ids))
    assert exact.offer(real, START) is None and exact.offer(real, START + 1.0) is real
    assert exact.too_many == 0


def test_a_later_roster_of_more_than_max_robots_is_not_followed() -> None:
    """Once attached, a roster whose membership outgrows --max-robots is dropped and
    counted (inadmissible), not followed: it would make the viewer hold every robot."""
    s = _fig12()
    v = Viewer(
        MemoryTransport(MemoryBus()),
        RUN,
        _roster(s, 0, 0),
        Recorder(None, s, RUN),
        START,
        max_robots=len(s.ids),
    )
    joined = plan_join(s)
    _at(v, _roster(joined.scenario, 1, _tick(1.5, s)), 1.0)
    v.follow(_tick(2.0, s))
    assert v.members is not None and v.members.ids == s.ids and v.rejected == 1


def test_poses_of_robots_that_are_not_members_get_no_channel() -> None:
    s = _fig12()
    v = _viewer(s)
    tick = _tick(2.0, s)

    def pose(rid: int) -> PlantPose:
        return PlantPose(
            robot_id=rid, seq=tick, tick=tick, stamp=tick * s.dt, wall=START + 2.0,
            pose=(0.0, 0.0, 0.0),
        )  # fmt: skip

    for rid in (99, 2**31 - 1):  # a forger's ids: the live view would advertise each
        v.handle(keys.plant_pose(RUN, rid), pose(rid), START + 2.0)
    assert v.rejected == 2 and not [t for t in v.rec.counts if t.endswith("/pose")]
    # A robot admitted, its change still to come, is one.
    joined = plan_join(s)
    _at(v, _roster(joined.scenario, 1, _tick(2.5, s)), 2.0)
    v.handle(keys.plant_pose(RUN, joined.robot_id), pose(joined.robot_id), START + 2.0)
    assert v.rejected == 2 and f"/robot_{joined.robot_id}/pose" in v.rec.counts
    # Link statistics likewise: of the plant and members, on their own keys.
    for node, on in (("plant", "plant"), ("robot-99", "robot-99"), ("plant", "robot-2")):
        report = LinkReport(node=node, wall=START + 2.0, links={}, malformed=0, ticks=1,
                            skipped=0, missed=0, out_of_window=0, overflow=0)  # fmt: skip
        v.handle(keys.link_stats(RUN, on), report, START + 2.0)
    assert v.rejected == 4 and v.rec.counts.get("/nodes") == 1


def _token(alive: bool) -> object:
    from gcf_mesh.nodes.viewer import _Liveliness

    return _Liveliness(alive)
