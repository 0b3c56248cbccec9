"""The realtime plant applies each command from its delivery time (issue 11, item 5).

Commands are scripted to arrive at chosen times; the plant's poses must equal a piecewise
RK4 computed here by hand (textbook four-stage RK4, one step per piece between the physics
step boundaries and the deliveries) to 1e-12.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from gcf_mesh import keys
from gcf_mesh.core.kinematics import rk4_step
from gcf_mesh.laws import load_scenario
from gcf_mesh.messages import VelocityCommand, encode
from gcf_mesh.netem import LinkConfig
from gcf_mesh.nodes.plant import PlantNode
from gcf_mesh.nodes.runtime import RunClock, StopFlag
from gcf_mesh.scenario import ClockSpec, NetworkSpec, Scenario
from gcf_mesh.transport import MemoryBus, MemoryTransport

FIG8 = Path(__file__).resolve().parents[2] / "configs" / "fig08_triangle_column.yaml"
START = 1_000.0  # the run's time zero, wall [s]
LATENCY = 0.012  # s, robot 4 -> plant


def _rates(pose: np.ndarray, v: float, w: float, d: float) -> np.ndarray:
    th = pose[2]
    return np.array(
        [v * math.cos(th) - d * w * math.sin(th), v * math.sin(th) + d * w * math.cos(th), w]
    )


def _rk4(pose: np.ndarray, v: float, w: float, d: float, h: float) -> np.ndarray:
    """Textbook four-stage RK4 of Eq. 19 over ``h`` [s], inputs held."""
    k1 = _rates(pose, v, w, d)
    k2 = _rates(pose + h / 2 * k1, v, w, d)
    k3 = _rates(pose + h / 2 * k2, v, w, d)
    k4 = _rates(pose + h * k3, v, w, d)
    return pose + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _scenario(physics_dt: float) -> Scenario:
    s = load_scenario(FIG8)
    net = NetworkSpec(LinkConfig(), {(4, "plant"): LinkConfig(latency=LATENCY)})
    clock = ClockSpec(mode="realtime", time_scale=1.0)
    return dataclasses.replace(s, physics_dt=physics_dt, network=net, clock=clock)


def _cmd(rid: int, tick: int, v: float, w: float, dt: float) -> VelocityCommand:
    return VelocityCommand(
        robot_id=rid, seq=tick + 1, tick=tick, stamp=tick * dt, wall=START, v=v, omega=w
    )


class Rig:
    def __init__(self, physics_dt: float) -> None:
        self.s = _scenario(physics_dt)
        self.bus = MemoryBus()
        self.feed = MemoryTransport(self.bus)
        self.plant = PlantNode(self.s, MemoryTransport(self.bus), "r", StopFlag(install=False))
        self.clock = RunClock(start_wall=START, time_scale=1.0)

    def arrive(self, cmd: VelocityCommand, at: float) -> None:
        """``cmd`` reaches the plant at run time ``at`` [s]."""
        self.feed.put(keys.robot_cmd("r", cmd.robot_id), encode(cmd))
        for key, msg, _ in self.plant.inbox.drain():
            self.plant._receive(key, msg, START + at, self.clock)


def _reference(
    s: Scenario,
    start: np.ndarray,
    deliveries: list[tuple[float, VelocityCommand]],
    until: float,
    limits: tuple[float, float],
) -> np.ndarray:
    """One robot's pose at ``until`` [s]: pieces between the physics steps' boundaries and
    the deliveries; on each, the newest (by tick) command delivered by its start, zero if
    none or older than max_age there, saturated."""
    pdt = s.physics_dt
    steps = round(until / pdt)
    pose = start.astype(float).copy()
    pending = sorted(deliveries, key=lambda e: e[0])
    held: VelocityCommand | None = None
    for j in range(steps):
        t_a, t_b = j * pdt, (j + 1) * pdt
        cuts = sorted({t for t, _ in pending if t_a < t < t_b})
        bounds = [t_a, *cuts, t_b]
        for a, b in itertools.pairwise(bounds):
            for t, cmd in pending:
                if t <= a and (held is None or cmd.tick > held.tick):
                    held = cmd
            pending = [(t, c) for t, c in pending if t > a]
            v = w = 0.0
            if held is not None and a - held.stamp <= s.max_age:
                v = float(np.clip(held.v, -limits[0], limits[0]))
                w = float(np.clip(held.omega, -limits[1], limits[1]))
            pose = _rk4(pose, v, w, s.d, b - a)
    return pose


def _close(plant_pose: np.ndarray, ref: np.ndarray, tol: float) -> bool:
    dth = math.remainder(float(plant_pose[2] - ref[2]), 2 * math.pi)
    return bool(np.abs(plant_pose[:2] - ref[:2]).max() <= tol and abs(dth) <= tol)


@pytest.mark.parametrize("substeps", [1, 2])
def test_commands_take_effect_at_their_delivery_times(substeps: int) -> None:
    dt = 0.05
    rig = Rig(dt / substeps)
    s, plant = rig.s, rig.plant
    # (arrival [s], command): the link adds LATENCY for robot 4 only.
    script: dict[int, list[tuple[float, VelocityCommand]]] = {
        # Robot 1: one command per tick, a few ms after its tick.
        1: [
            (0.0031, _cmd(1, 0, 0.8, 0.5, dt)),
            (0.0537, _cmd(1, 1, 1.2, -0.7, dt)),
            (0.1002, _cmd(1, 2, 0.3, 1.9, dt)),
            (0.1519, _cmd(1, 3, -0.4, 0.2, dt)),
        ],
        # Robot 2: exactly at a step boundary (takes effect there), and an older command
        # arriving after a newer one (never takes effect).
        2: [
            (0.025, _cmd(2, 0, 0.6, 0.1, dt)),
            (0.061, _cmd(2, 2, 1.5, 0.4, dt)),
            (0.07, _cmd(2, 1, -2.0, -2.0, dt)),
            (0.1, _cmd(2, 3, 0.2, -1.0, dt)),
        ],
        # Robot 3: two commands inside one step, and one beyond its limits (saturated).
        3: [(0.056, _cmd(3, 1, 0.5, 0.3, dt)), (0.0741, _cmd(3, 2, 9.0, -9.0, dt))],
        # Robot 4: delivered LATENCY after arrival.
        4: [(0.004, _cmd(4, 0, 1.0, 1.0, dt)), (0.052, _cmd(4, 1, -1.0, 0.5, dt))],
        # Robot 5 (the leader, 1 m/s and 0.2 rad/s): one command, then silence: braked
        # once it is older than max_age (0.5 s).
        5: [(0.0102, _cmd(5, 0, 1.0, 0.2, dt))],
    }
    arrivals = sorted((e for items in script.values() for e in items), key=lambda e: e[0])
    start = s.start_poses()
    lost: frozenset[int] = frozenset()
    ticks = 14
    until = ticks * dt
    k = 0
    for t, cmd in [*arrivals, (math.inf, None)]:
        # The plant integrates lazily, up to each tick, with what has arrived by then.
        while k < ticks and (k + 1) * dt <= t:
            k += 1
            plant._integrate_to(k * s.substeps, lost)
        if cmd is not None:
            rig.arrive(cmd, t)
    assert k == ticks
    assert plant.counters.out_of_window == 0
    for n, rid in enumerate(s.ids):
        robot = s.robots[s.index(rid)]
        deliveries = [(t + (LATENCY if rid == 4 else 0.0), c) for t, c in script[rid]]
        ref = _reference(s, start[:, n], deliveries, until, (robot.v_max, robot.omega_max))
        assert _close(plant.poses[:, n], ref, 1e-12), (rid, plant.poses[:, n], ref)
        # A command applied from the step's start instead (the old plant) is far off.
        late = [(math.ceil(t / s.physics_dt - 1e-9) * s.physics_dt, c) for t, c in deliveries]
        assert not _close(
            plant.poses[:, n], _reference(s, start[:, n], late, until, (9, 9)), 1e-6
        ), rid


def test_a_late_plant_still_applies_every_command_from_its_own_time() -> None:
    """Integrating several ticks at once (a plant that woke late) changes nothing."""
    dt = 0.05
    rigs = [Rig(dt), Rig(dt)]
    cmds = [(0.0031 + 0.05 * k, _cmd(1, k, 0.1 * k, 0.3 - 0.1 * k, dt)) for k in range(6)]
    lost: frozenset[int] = frozenset()
    for t, cmd in cmds:  # on time: integrated at every tick
        rig = rigs[0]
        rig.plant._integrate_to(math.floor(t / dt), lost)
        rig.arrive(cmd, t)
    rigs[0].plant._integrate_to(6, lost)
    for t, cmd in cmds:  # late: everything arrived before the plant integrates at all
        rigs[1].arrive(cmd, t)
    rigs[1].plant._integrate_to(6, lost)
    assert np.array_equal(rigs[0].plant.poses, rigs[1].plant.poses)


def test_rk4_step_gives_each_robot_its_own_step() -> None:
    """The plant passes one step per robot to the core's rk4_step."""
    rng = np.random.default_rng(3)
    poses = rng.uniform(-5, 5, (3, 6))
    u = rng.uniform(-2, 2, (2, 6))
    h = rng.uniform(0, 0.05, 6)
    together = rk4_step(poses, u, 0.01, h)  # type: ignore[arg-type]
    for n in range(6):
        alone = rk4_step(poses[:, n : n + 1], u[:, n : n + 1], 0.01, float(h[n]))
        assert np.allclose(together[:, n], alone[:, 0], rtol=0, atol=1e-15)


def test_a_robot_without_a_piece_is_left_exactly_as_it_is() -> None:
    rig = Rig(0.05)
    before = rig.plant.poses.copy()
    u = np.ones((2, len(rig.s.ids)))
    h = np.zeros(len(rig.s.ids))
    h[0] = 0.01
    rig.plant._step(u, h)
    assert np.array_equal(rig.plant.poses[:, 1:], before[:, 1:])
    assert not np.array_equal(rig.plant.poses[:, 0], before[:, 0])
