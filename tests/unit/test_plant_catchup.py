"""A realtime plant that is late sheds stale poses but not physics (soak, issue 10)."""

from __future__ import annotations

import dataclasses
import threading
import time
from pathlib import Path

from gcf_mesh import keys
from gcf_mesh.laws import load_scenario
from gcf_mesh.messages import PlantPose, decode
from gcf_mesh.nodes.plant import PlantNode
from gcf_mesh.nodes.runtime import RunClock, StopFlag
from gcf_mesh.scenario import ClockSpec
from gcf_mesh.transport import MemoryBus, MemoryTransport

FIG9 = Path(__file__).resolve().parents[2] / "configs" / "fig09_triangle.yaml"


def test_a_late_plant_integrates_every_step_and_publishes_only_current_poses() -> None:
    s = load_scenario(FIG9)
    s = dataclasses.replace(s, clock=ClockSpec(mode="realtime", time_scale=1.0))
    bus = MemoryBus()
    ticks: list[int] = []
    MemoryTransport(bus).subscribe(
        keys.plant_all_poses("r"), lambda k, p: ticks.append(decode(p, PlantPose).tick)
    )
    stop = StopFlag(install=False)
    plant = PlantNode(s, MemoryTransport(bus), "r", stop)
    # Started a second ago: 20 control ticks are already due when the loop begins.
    clock = RunClock(start_wall=time.time() - 1.0, time_scale=1.0)
    loop = threading.Thread(target=plant._realtime, args=(clock,))
    loop.start()
    time.sleep(0.5)
    stop.set()
    loop.join(5.0)
    assert not loop.is_alive()
    late = 1.0 / s.dt
    # Every physics step due was integrated (the loop ran 0.5 s after the second it was late).
    assert plant.counters.ticks * s.physics_dt >= 1.0
    assert plant.counters.skipped >= late - 2
    assert ticks and min(ticks) >= late - 2, "no pose a whole tick stale went out"
    assert ticks == sorted(ticks)
