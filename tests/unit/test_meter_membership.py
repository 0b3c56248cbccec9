"""The formation meter when robots join and leave (gcf_mesh.measurement.TickMeter.change):
convergence over each robot's own membership, and never before a robot that left was in."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gcf_mesh.core.formations import slots_to_world
from gcf_mesh.laws import LAWS, load_scenario
from gcf_mesh.measurement import STALL_TICKS, WAIT_TICKS, TickMeter
from gcf_mesh.membership import plan_join, plan_leave
from gcf_mesh.scenario import Scenario

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
DT = 0.05


def _fig12() -> Scenario:
    return load_scenario(CONFIGS / "fig12_grouped.yaml")


def _feed(meter: TickMeter, s: Scenario, tick: int, off: dict[int, float]) -> None:
    """Tick ``tick``: the leader still at the origin, every robot on its slot, robots in
    ``off`` that many metres to the side."""
    lead = np.array([0.0, 0.0, 0.0])
    world = slots_to_world(lead, s.slot_array())
    for n, rid in enumerate(s.ids):
        x, y = world[n]
        meter.add_pose(tick, rid, (float(x), float(y) + off.get(rid, 0.0), 0.0))
    meter.add_leader_cmd(tick, 0.0, 0.0)
    assert meter.pop_next() is not None


def test_a_robot_that_leaves_outside_holds_the_formation_back_until_it_left() -> None:
    s = _fig12()
    meter = LAWS["gcf"].meter(s, True)
    after = plan_leave(s, 5)
    meter.change(100, after)
    for k in range(100):
        _feed(meter, s, k, {5: 1.0})  # robot 5 never makes it
    for k in range(100, 150):
        _feed(meter, after, k, {})
    per, overall = meter.convergence()
    assert per[5] is None, "it never converged while a member"
    assert overall == pytest.approx(100 * DT), "not before robot 5 had gone"
    assert all(per[i] == 0.0 for i in after.ids if i != after.path_leader)


def test_a_robot_that_rejoins_with_its_id_starts_a_new_record() -> None:
    s = _fig12()
    meter = LAWS["gcf"].meter(s, True)
    gone = plan_leave(s, 5)
    back = plan_join(gone, robot_id=5, group="a").scenario
    meter.change(100, gone)
    meter.change(200, back)
    for k in range(100):
        _feed(meter, s, k, {})
    for k in range(100, 200):
        _feed(meter, gone, k, {})
    for k in range(200, 300):
        _feed(meter, back, k, {5: 1.0} if k < 250 else {})
    per, overall = meter.convergence()
    assert per[5] == pytest.approx(250 * DT)
    assert overall == pytest.approx(250 * DT)
    # Slots were re-planned at both changes: V's jumps there are not Eq. 31 increases.
    assert meter.robot_report()["4"]["lyapunov_increases"] == 0


def test_a_member_whose_poses_never_come_does_not_stop_the_meter() -> None:
    s = _fig12()
    meter = LAWS["gcf"].meter(s, True)
    phantom = plan_join(s).scenario
    meter.change(10, phantom)
    for k in range(10):
        _feed(meter, s, k, {})
    # The plant never integrates the newcomer: its ticks lack one pose each.
    lead = np.array([0.0, 0.0, 0.0])
    world = slots_to_world(lead, s.slot_array())
    assert s.clock.mode == "realtime"
    for k in range(10, 10 + STALL_TICKS + WAIT_TICKS):
        for n, rid in enumerate(s.ids):
            meter.add_pose(k, rid, (float(world[n, 0]), float(world[n, 1]), 0.0))
        meter.add_leader_cmd(k, 0.0, 0.0)
        meter.pop_ready()
    assert meter.skipped == WAIT_TICKS
    assert meter.next_tick == 10 + WAIT_TICKS


def test_incremental_report_equals_the_core_definitions_and_needs_no_history() -> None:
    # The live supervisor keeps no per-tick rows (its memory must not grow with the run):
    # its final / peak |e_f| and V increases must be those of the full matrices and of
    # gcf_mesh.core.metrics.lyapunov_increases, segment by segment between changes.
    from gcf_mesh.core.metrics import lyapunov_increases

    s = _fig12()
    after = plan_leave(s, 5)
    rng = np.random.default_rng(3)
    full, lean = LAWS["gcf"].meter(s, True), LAWS["gcf"].meter(s, False)
    for meter in (full, lean):
        meter.change(60, after)
    for k in range(120):
        spec = s if k < 60 else after
        off = {int(i): float(rng.normal(0.0, 0.5 / (1 + k))) for i in spec.ids}
        for meter in (full, lean):
            _feed(meter, spec, k, off)
    assert lean.robot_report() == full.robot_report()
    assert lean.convergence() == full.convergence()
    errors, values = full.error_matrix(), full.value_matrix()
    report = full.robot_report()
    for col, rid in enumerate(full.robots):
        mine = errors[:, col][~np.isnan(errors[:, col])]
        assert report[str(rid)]["error"] == mine[-1]
        assert report[str(rid)]["peak_error"] == np.abs(mine).max()
        expected = sum(
            int(lyapunov_increases(values[a:b, col : col + 1])[0]) for a, b in ((0, 60), (60, 120))
        )
        assert report[str(rid)]["lyapunov_increases"] == expected
    assert sum(r["lyapunov_increases"] for r in report.values()) > 0, "the test must see increases"
    assert lean.errors == [] and lean.values == []
    with pytest.raises(ValueError, match="no history"):
        lean.error_matrix()
