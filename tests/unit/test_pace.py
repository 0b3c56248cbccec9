"""Whether a run kept real time: the factor, the supervisor's lag, the deadlines, and the
words a user reads."""

from __future__ import annotations

import pytest

from gcf_mesh.analysis.pace import Pace, deadlines_met, overload_reasons, pace_line


def test_a_plant_on_its_clock_runs_at_factor_one() -> None:
    p = Pace(dt=0.05, time_scale=1.0, realtime=True)
    p.start(100.0)
    for k in range(1, 201):
        p.saw_pose(k, 100.0 + 0.05 * k + 0.001, limit=k + 1)
    assert p.factor() == pytest.approx(1.0, abs=1e-3)


def test_a_plant_at_half_speed_and_a_time_scale() -> None:
    p = Pace(dt=0.05, time_scale=2.0, realtime=True)
    p.start(0.0)
    p.saw_pose(100, 2.5, limit=201)  # 5 s of simulation in 2.5 s: at scale 2, on time
    assert p.factor() == pytest.approx(1.0)
    p.saw_pose(150, 5.0, limit=401)  # 7.5 s in 5 s at scale 2: three quarters
    assert p.factor() == pytest.approx(0.75)
    assert p.window_factor() == pytest.approx(0.75)  # the first window: since the start
    p.saw_pose(160, 6.0, limit=481)
    assert p.window_factor() == pytest.approx(0.25)  # 0.5 s of simulation in 1 s at scale 2


def test_a_forged_far_future_pose_moves_neither_the_factor_nor_the_lag() -> None:
    p = Pace(dt=0.05, time_scale=1.0, realtime=True)
    p.start(0.0)
    p.saw_pose(10, 0.5, limit=11)
    p.saw_pose(10**6, 0.51, limit=11)  # clamped to the clock
    assert p.newest.tick == 11
    p.measured(10)
    assert p.lag_quantile(0.99) == 1


def test_the_lag_limit_is_a_second_of_ticks() -> None:
    assert Pace(dt=0.05, time_scale=1.0, realtime=True).lag_limit == 20
    assert Pace(dt=0.1, time_scale=2.0, realtime=True).lag_limit == 10


def test_lag_quantiles() -> None:
    p = Pace(dt=0.05, time_scale=1.0, realtime=True)
    p.start(0.0)
    assert p.lag_quantile(0.99) is None
    for k in range(1000):
        p.saw_pose(k + (30 if k == 500 else 1), 0.0, limit=10**9)
        p.measured(k)
    # One behind the newest pose, but after the jump at 500: 30 behind, then 29, ..., 2 as
    # the newest stays put (971 ticks at lag 1, one at each of 2..30). The 990th is 20.
    assert p.lag_quantile(0.5) == 1
    assert p.lag_quantile(0.99) == 20
    assert p.report({}, 0, 0)["lag_max_ticks"] == 30


def test_deadlines_count_robots_only() -> None:
    nodes = {
        "plant": {"ticks": 100, "missed": 100, "skipped": 0},
        "robot-1": {"ticks": 95, "missed": 5, "skipped": 5},
        "robot-2": {"ticks": 100, "missed": 0, "skipped": 0},
    }
    assert deadlines_met(nodes) == pytest.approx(1 - 5 / 200)
    assert deadlines_met({"plant": {"ticks": 3}}) is None


def test_overload_reasons_and_words() -> None:
    assert overload_reasons(True, 1.0, 0.995) == []
    reasons = overload_reasons(True, 0.62, 0.919, overflow=12, recorder_dropped=3)
    assert len(reasons) == 4
    assert "0.62 x real time" in reasons[0] and "91.9 %" in reasons[1]
    assert overload_reasons(False, 0.1, 0.0, overflow=5) == []  # lockstep has no deadlines
    # The supervisor's measurement: more than a second behind, or short of the run.
    assert overload_reasons(True, 1.0, 1.0, lag_p99=20, lag_limit=20) == []
    late = overload_reasons(True, 1.0, 1.0, lag_p99=21, lag_limit=20, measured=(2.35, 20.0))
    assert late == [
        "the supervisor measured 21 ticks behind the plant (p99; limit 20)",
        "the supervisor measured 2.35 s of the run's 20.00 s",
    ]
    assert overload_reasons(True, 1.0, 1.0, measured=(20.0, 20.0)) == []
    summary = {"mode": "realtime", "overloaded": True, "overload_reasons": reasons}
    line = pace_line(summary)
    assert line is not None and line.startswith("NOT real time: the plant ran at 0.62")
    kept = {
        "mode": "realtime",
        "overloaded": False,
        "realtime_factor": 0.999,
        "deadlines_met": 1.0,
        "lag_p99_ticks": 1,
    }
    assert pace_line(kept) == (
        "real time kept: 1.00 x real time, 100.0 % of control deadlines met, "
        "supervisor lag p99 1 ticks"
    )
    assert pace_line({"mode": "lockstep", "overloaded": False, "realtime_factor": 12.0}) == (
        "lockstep: 12.00 simulated s per wall s (lockstep has no deadlines to miss)"
    )
    assert pace_line({"mode": "realtime"}) is None  # a summary older than these fields
