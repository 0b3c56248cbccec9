"""The realtime plant's timing, measured from the recording (issue 11, item 5).

A real ``gcf-mesh up`` (realtime, ideal network) is recorded; the poses are then
re-integrated here, independently of the plant (textbook RK4 of Eq. 19), from the recorded
commands under the plant's model: each command takes effect at its delivery time (with an
ideal link, its arrival), the input piecewise constant between deliveries.

The recording carries the commands exactly (``/robot_<i>/cmd``: tick, stamp, v, omega; the
MCAP publish time is the robot's wall clock when it sent the command) and the plant's poses
exactly (``/robot_<i>/pose``, JSON floats round-trip). When a command took effect is derived
from them: over each control tick, from pose ``k`` to pose ``k + 1``, the verifier finds the
switch times (usually one) at which the recorded commands explain the recorded pose ``k + 1``
to ``TOL``, and fails if none do. A switch time is identified (and its delay counted) where
the command changes the pose measurably (``SENSITIVITY``); elsewhere (the leader's constant
commands) any switch time fits and none is counted.
"""

from __future__ import annotations

import functools
import itertools
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from scipy.optimize import least_squares

from gcf_mesh.laws import load_scenario
from gcf_mesh.scenario import RunSpec
from tests.integration.conftest import scenario_file

pytestmark = pytest.mark.integration

FIG8 = "fig08_triangle_column.yaml"
TOL = 1e-9  # m and rad: what the re-integration must reproduce each recorded pose to
SENSITIVITY = 1e-6  # m or rad: a switch moves the pose at least this much to be identified
END = 1e-9  # s: a switch this close to a tick's end is not (yet) in force during it
SCAN = 40  # points a tick is scanned at for a switch time, before refining


@dataclass(frozen=True)
class Cmd:
    tick: int
    stamp: float  # s, run time (tick * dt)
    sent: float  # s, run time of the robot's wall clock when it sent the command
    u: tuple[float, float]  # saturated to the robot's limits, as the plant does


@dataclass
class Timing:
    """What the re-integration found for one run."""

    dt: float
    steps: int = 0  # control ticks (pose k -> k + 1) checked, over all robots
    unexplained: list[tuple[int, int, float]] = field(default_factory=list)  # rid, k, residual
    delays: list[float] = field(default_factory=list)  # s, effective time - stamp (identified)
    transits: list[float] = field(default_factory=list)  # s, effective time - sent (identified)
    superseded: int = 0  # commands (that changed the input) which never took effect
    two_switch_steps: int = 0

    @property
    def late_share(self) -> float:
        """Share of the identified commands that took effect a whole tick after their stamp
        or never: steps over which the previous tick's command was applied."""
        late = sum(d >= self.dt - 1e-6 for d in self.delays) + self.superseded
        return late / max(1, len(self.delays) + self.superseded)

    def describe(self) -> str:
        d = np.array(self.delays) * 1e3
        tr = np.array(self.transits) * 1e3
        head = (
            f"{self.steps} steps, {len(self.unexplained)} unexplained, "
            f"{len(d)} identified switches, {self.superseded} superseded, "
            f"{self.two_switch_steps} steps with two switches"
        )
        if not len(d):
            return head
        return (
            f"{head}; previous tick's command: "
            f"{100 * self.late_share:.1f} %; delay ms p50 {np.percentile(d, 50):.2f} "
            f"p95 {np.percentile(d, 95):.2f} max {d.max():.2f}; transit ms p50 "
            f"{np.percentile(tr, 50):.2f} p95 {np.percentile(tr, 95):.2f} min {tr.min():.3f}"
        )


# --- an independent RK4 of Eq. 19 ---------------------------------------------------------


def _rates(p: np.ndarray, u: tuple[float, float], d: float) -> np.ndarray:
    v, w = u
    return np.array(
        [
            v * math.cos(p[2]) - d * w * math.sin(p[2]),
            v * math.sin(p[2]) + d * w * math.cos(p[2]),
            w,
        ]
    )


def _rk4(p: np.ndarray, u: tuple[float, float], d: float, h: float) -> np.ndarray:
    k1 = _rates(p, u, d)
    k2 = _rates(p + h / 2 * k1, u, d)
    k3 = _rates(p + h / 2 * k2, u, d)
    k4 = _rates(p + h * k3, u, d)
    return p + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _integrate(
    s: RunSpec,
    p: np.ndarray,
    t_a: float,
    t_b: float,
    held: Cmd | None,
    switches: list[tuple[float, Cmd]],
) -> np.ndarray:
    """The pose at ``t_b`` from ``p`` at ``t_a`` [s]: pieces between the physics steps'
    boundaries and the switch times; on each, the command in force at its start (zero
    without one, or if older than max_age there)."""
    grid = [t_a + j * s.physics_dt for j in range(1, s.substeps)]
    cuts = sorted({*grid, *(t for t, _ in switches if t_a < t < t_b)})
    bounds = [t_a, *cuts, t_b]
    for a, b in itertools.pairwise(bounds):
        for t, c in switches:
            if t <= a:
                held = c
        u = (0.0, 0.0)
        if held is not None and a - held.stamp <= s.max_age:
            u = held.u
        p = _rk4(p, u, s.d, b - a)
    return p


def _residual(p: np.ndarray, target: np.ndarray) -> np.ndarray:
    r = p - target
    r[2] = math.remainder(float(r[2]), 2 * math.pi)
    return r


def _fit1(f: Callable[[float], np.ndarray], t_a: float, t_b: float) -> tuple[float, float, float]:
    """The switch time in ``[t_a, t_b]`` that minimises ``|f|``: its time, residual, and the
    sensitivity ``|f(t_a) - f(t_b)|`` (how much the command changes the pose). Scanned,
    then refined by Gauss-Newton from the best few points of the scan (an unchanged input
    still moves the pose by RK4's error, about 1e-9 here, with where its step is split)."""
    h = t_b - t_a
    grid = [t_a + h * n / SCAN for n in range(SCAN + 1)]
    values = [float(np.abs(f(t)).max()) for t in grid]
    sens = float(np.abs(f(t_a) - f(t_b)).max())
    best = (grid[0], values[0])
    for start in sorted(range(len(grid)), key=values.__getitem__)[:3]:
        tau = grid[start]
        for _ in range(12):
            lo, hi = max(t_a, tau - 1e-7 * h), min(t_b, tau + 1e-7 * h)
            r, j = f(tau), (f(hi) - f(lo)) / (hi - lo)
            if not float(j @ j):
                break
            step = float(r @ j) / float(j @ j)
            tau = min(t_b, max(t_a, tau - step))
            if abs(step) < 1e-15:
                break
        res = float(np.abs(f(tau)).max())
        if res < best[1]:
            best = (tau, res)
    return best[0], best[1], sens


def _fit2(
    f: Callable[[float, float], np.ndarray], t_a: float, t_b: float
) -> tuple[float, float, float]:
    """Two switch times ``t_a <= tau1 <= tau2 <= t_b`` minimising ``|f|``."""
    h = t_b - t_a

    def times(x: np.ndarray) -> tuple[float, float]:
        tau1 = t_a + x[0] * h
        return tau1, tau1 + x[1] * (t_b - tau1)

    best: tuple[float, float, float] | None = None
    for x0 in ((0.1, 0.1), (0.3, 0.5), (0.6, 0.6), (0.05, 0.9)):
        sol = least_squares(
            lambda x: f(*times(x)), x0, bounds=([0, 0], [1, 1]), xtol=1e-15, ftol=1e-15, gtol=1e-15
        )
        tau1, tau2 = times(sol.x)
        res = float(np.abs(f(tau1, tau2)).max())
        if best is None or res < best[2]:
            best = (tau1, tau2, res)
    assert best is not None
    return best


# --- reading a recording ----------------------------------------------------------------


def read_run(
    mcap: Path, s: RunSpec
) -> tuple[dict[int, dict[int, tuple[float, np.ndarray]]], dict[int, list[Cmd]]]:
    """Every robot's recorded poses (tick -> (t, pose)) and commands (by tick)."""
    poses: dict[int, dict[int, tuple[float, np.ndarray]]] = {i: {} for i in s.ids}
    raw: dict[int, list[tuple[dict[str, Any], int]]] = {i: [] for i in s.ids}
    start_wall = None
    with open(mcap, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            topic = channel.topic
            if topic == "/events":
                ev = json.loads(message.data)
                if ev["event"] == "started":
                    start_wall = float(ev["detail"]["start_wall"])
                continue
            if not topic.startswith("/robot_"):
                continue
            rid, kind = int(topic.split("/")[1][6:]), topic.split("/")[2]
            if rid not in poses:
                continue
            if kind == "pose":
                m = json.loads(message.data)
                poses[rid][m["tick"]] = (m["t"], np.array([m["x"], m["y"], m["theta"]]))
            elif kind == "cmd":
                raw[rid].append((json.loads(message.data), message.publish_time))
    assert start_wall is not None, "no 'started' event in the recording"
    scale = s.clock.time_scale
    cmds: dict[int, list[Cmd]] = {}
    for rid, items in raw.items():
        r = s.robots[s.index(rid)]
        lim = (abs(r.v_max), abs(r.omega_max))
        cmds[rid] = sorted(
            (
                Cmd(
                    tick=m["tick"],
                    stamp=m["t"],
                    sent=(wall_ns * 1e-9 - start_wall) * scale,
                    u=(
                        float(np.clip(m["v"], -lim[0], lim[0])),
                        float(np.clip(m["omega"], -lim[1], lim[1])),
                    ),
                )
                for m, wall_ns in items
            ),
            key=lambda c: c.tick,
        )
    return poses, cmds


# --- the re-integration -----------------------------------------------------------------


@dataclass
class Step:
    """How one control tick of one robot is explained: the commands that took effect
    during it (time, command, whether its time is identified), the newer-than-held
    commands sent by then that never took effect, and the residual (over TOL: not
    explained)."""

    switches: list[tuple[float, Cmd, bool]]
    superseded: list[Cmd]
    residual: float


def explain(
    s: RunSpec,
    p_a: np.ndarray,
    t_a: float,
    p_b: np.ndarray,
    t_b: float,
    held: Cmd | None,
    cands: list[Cmd],
) -> Step:
    """Explain pose ``p_b`` at ``t_b`` from ``p_a`` at ``t_a`` [s], the command ``held`` in
    force at ``t_a`` and the candidates (newer, sent before ``t_b``; by tick): the newest
    taking effect at one time (the plant keeps the newest it has), else none, else two."""

    def pose(switches: list[tuple[float, Cmd]]) -> np.ndarray:
        return _residual(_integrate(s, p_a, t_a, t_b, held, switches), p_b)

    def one(c: Cmd, tau: float) -> np.ndarray:
        return pose([(tau, c)])

    def two(c1: Cmd, c2: Cmd, tau1: float, tau2: float) -> np.ndarray:
        return pose([(tau1, c1), (tau2, c2)])

    for n in range(len(cands) - 1, -1, -1):
        c = cands[n]
        tau, res, sens = _fit1(functools.partial(one, c), t_a, t_b)
        if res < TOL and tau < t_b - END:
            return Step([(tau, c, sens > SENSITIVITY)], cands[:n], res)
    r0 = float(np.abs(pose([])).max())
    if r0 < TOL:
        return Step([], [], r0)  # nothing new took effect during this tick
    best = Step([], [], r0)
    for i, c1 in enumerate(cands):
        for c2 in cands[i + 1 :]:
            tau1, tau2, res = _fit2(functools.partial(two, c1, c2), t_a, t_b)
            if res < best.residual:
                skipped = [c for c in cands if c.tick < c2.tick and c is not c1]
                best = Step([(tau1, c1, True), (tau2, c2, True)], skipped, res)
    return best


def _changes(c: Cmd, cmds: list[Cmd]) -> bool:
    """Whether ``c`` changes the input measurably from the command before it."""
    before = [x for x in cmds if x.tick < c.tick]
    if not before:
        return True
    prev = before[-1]
    return max(abs(c.u[0] - prev.u[0]), abs(c.u[1] - prev.u[1])) > SENSITIVITY


def reintegrate(mcap: Path, s: RunSpec) -> Timing:
    """Re-integrate every robot's recorded poses from its recorded commands (see the module
    docstring) and measure when each command took effect."""
    poses, cmds = read_run(mcap, s)
    out = Timing(s.dt)
    for rid in s.ids:
        by_tick, mine = poses[rid], cmds[rid]
        held: Cmd | None = None  # the command in force at the start of the current tick
        for k in sorted(by_tick):
            if k + 1 not in by_tick:
                continue
            (t_a, p_a), (t_b, p_b) = by_tick[k], by_tick[k + 1]
            floor = held.tick if held is not None else -1
            cands = [c for c in mine if c.tick > floor and c.sent < t_b]
            step = explain(s, p_a, t_a, p_b, t_b, held, cands)
            out.steps += 1
            if step.residual >= TOL:
                out.unexplained.append((rid, k, step.residual))
                continue
            out.two_switch_steps += len(step.switches) == 2
            out.superseded += sum(_changes(c, mine) for c in step.superseded)
            for tau, c, identified in step.switches:
                if identified:
                    out.delays.append(tau - c.stamp)
                    out.transits.append(tau - c.sent)
                held = c
    return out


# --- the test ----------------------------------------------------------------------------


def test_a_command_takes_effect_at_its_arrival(up: Any, tmp_path: Path) -> None:
    path = scenario_file(
        tmp_path,
        FIG8,
        "timing",
        time={"duration": 5.0},
        clock={"mode": "realtime", "time_scale": 1.0},
    )
    s = load_scenario(path)
    assert s.network.default.ideal and not s.network.overrides
    rc, summary, err = up(path).finish()
    assert rc in (0, 1), err  # 1: not converged in 5 s, as expected
    assert summary is not None and summary["stopped_by"] == "duration", summary
    timing = reintegrate(Path(summary["recording"]), s)
    print(timing.describe())
    # Every recorded pose is what the model gives from the recorded commands.
    assert timing.steps >= 4 * 95, timing.describe()
    assert not timing.unexplained, timing.unexplained[:10]
    # A command takes effect when it arrives: never before it was sent, and within the tick
    # it was computed for; the old plant's previous-tick application is a whole tick late.
    # How soon within the tick is the machine's latency, not the plant's rule (under CI load
    # the p95 was 21 ms, unloaded 9 ms, median 7 and 5): not a rule to assert here.
    assert len(timing.delays) >= 3 * 90, timing.describe()
    delays, transits = np.array(timing.delays), np.array(timing.transits)
    assert transits.min() >= -1e-6, timing.describe()
    assert np.median(delays) < s.dt / 2, timing.describe()
    assert timing.late_share < 0.02, timing.describe()
