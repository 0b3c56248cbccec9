"""Write ``recording_v0.mcap``: a short fig 8 run as the recorder of commit 2232b4b wrote it.

The file is kept so that ``gcf-mesh analyze`` is tested on a recording written before the
schemas were refreshed from ``@foxglove/schemas`` 2.1.0 (``tests/unit/test_old_recordings.py``).
Running this script at a later commit writes that commit's format, not the old one: the
committed file is the record, this script only says how it was made.

Usage (at commit 2232b4b): ``python tests/data/make_recording_v0.py tests/data/recording_v0.mcap``
"""

# The imports below are commit 2232b4b's modules (gone since): isort cannot place them.
# ruff: noqa: I001
from __future__ import annotations

import sys
from pathlib import Path

from gcf_mesh.analysis.meter import FormationMeter
from gcf_mesh.messages import LinkReport, PlantPose, RobotState, VelocityCommand
from gcf_mesh.netem import LinkStats
from gcf_mesh.recording.recorder import Recorder
from gcf_mesh.scenario import load_scenario
from gcf_mesh.simulate import simulate

FIG8 = Path(__file__).resolve().parents[2] / "configs" / "fig08_triangle_column.yaml"
TICKS = 20
T0 = 1_780_000_000.0  # wall clock of tick 0 [s]


def main(path: Path) -> None:
    s = load_scenario(FIG8)
    r = simulate(s)
    rec = Recorder(path, s, "v0")
    meter = FormationMeter(s)
    rec.event("started", T0, t=0.0, detail={"robots": len(s.ids)})
    for k in range(TICKS):
        wall = T0 + k * s.dt
        for n, rid in enumerate(s.ids):
            x, y, th = (float(v) for v in r.poses[k, :, n])
            v, w = (float(u) for u in r.inputs[k, :, n])
            head = {"robot_id": rid, "seq": k, "tick": k, "stamp": k * s.dt, "wall": wall}
            pose = PlantPose(**head, pose=(x, y, th))  # type: ignore[arg-type]
            rec.pose(pose, wall)
            rec.state(
                RobotState(
                    **head,  # type: ignore[arg-type]
                    pose=(x, y, th),
                    inputs=(v, w),
                    reference=(x, y),
                    formation=(th, v, w),
                    slot=(0.0, 0.0),
                    stale_neighbours=0,
                ),
                wall,
            )
            rec.cmd(VelocityCommand(**head, v=v, omega=w), wall)  # type: ignore[arg-type]
            meter.add_pose(k, rid, pose.pose)
            if rid == s.path_leader:
                meter.add_leader_cmd(k, v, w)
        for row in meter.pop_ready():
            rec.tick(row, wall)
    end = T0 + TICKS * s.dt
    stats = LinkStats(
        sent=40, delivered=38, dropped=2, delay_sum=0.38, delay_sq_sum=0.0038, delay_max=0.01
    )
    rec.link_report(
        LinkReport(
            node="robot-2",
            wall=end,
            links={"robot/1->robot/2": stats.as_dict()},
            malformed=0,
            ticks=TICKS,
            missed=1,
            skipped=0,
        ),
        end,
    )
    rec.event("robot_lost", end, t=TICKS * s.dt, robot_id=5, detail={})
    _, overall = meter.convergence()
    rec.summary(
        {"ticks": len(meter.times), "last_tick": meter.next_tick - 1, "convergence_time": overall},
        end,
    )
    rec.close()


if __name__ == "__main__":
    main(Path(sys.argv[1]))
