"""``gcf-mesh up`` end to end: real processes, real Zenoh sessions on 127.0.0.1."""

from __future__ import annotations

import math
import os
import signal
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from gcf_mesh.generate import generated_yaml
from gcf_mesh.launch import SHUTDOWN_GRACE, SUPERVISOR_LOCKSTEP_NICE
from gcf_mesh.laws import load_scenario
from gcf_mesh.laws.gcf.simulate import simulate
from gcf_mesh.nodes.runtime import MEASURE_LEAD
from tests.integration.conftest import (
    CONFIGS,
    group_alive,
    port_is_closed,
    run_started,
    scenario_file,
)

pytestmark = pytest.mark.integration

FIG8 = "fig08_triangle_column.yaml"
LOSSY = {"default": {"latency": 0.05, "jitter": 0.01, "loss": 0.1}}


def test_fig8_converges_like_sim(up: Any, tmp_path: Path) -> None:
    # Twice real time, stopping 2 s after convergence: the same file otherwise.
    path = scenario_file(
        tmp_path,
        FIG8,
        "fig8",
        convergence={"hold": 2.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    rc, summary, err = up(path).finish()
    assert rc == 0, err
    assert summary is not None and summary["converged"] and summary["stopped_by"] == "hold"
    t_sim = simulate(load_scenario(CONFIGS / FIG8)).convergence_time
    assert t_sim is not None
    assert abs(summary["convergence_time"] - t_sim) <= 0.1 * t_sim
    assert summary["malformed"] == 0 and summary["lost"] == []
    assert port_is_closed(summary["endpoint"])


def test_lossy_network_converges_and_measured_loss_matches(up: Any, tmp_path: Path) -> None:
    path = scenario_file(
        tmp_path,
        FIG8,
        "lossy",
        network=LOSSY,
        convergence={"hold": 3.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    rc, summary, err = up(path).finish()
    assert rc == 0, err
    assert summary is not None and summary["converged"]
    links = summary["links"]
    # Every directed topology edge and every plant<->robot link is emulated.
    s = load_scenario(path)
    expected = {f"robot/{j}->robot/{i}" for i in s.ids for j in s.neighbours(i)}
    expected |= {f"plant->robot/{i}" for i in s.ids} | {f"robot/{i}->plant" for i in s.ids}
    assert set(links) == expected
    sent = sum(int(v["sent"]) for v in links.values())
    dropped = sum(int(v["dropped"]) for v in links.values())
    # Pooled Bernoulli(0.1): within 4 binomial standard deviations.
    assert abs(dropped / sent - 0.1) <= 4 * math.sqrt(0.1 * 0.9 / sent)
    for name, v in links.items():
        n = int(v["sent"])
        assert n > 100, name
        assert abs(int(v["dropped"]) / n - 0.1) <= 4.5 * math.sqrt(0.1 * 0.9 / n), name
        delivered = int(v["delivered"])
        mean = float(v["delay_sum"]) / delivered
        # Normal(50 ms, 10 ms) delays: the mean within 4 standard errors.
        assert abs(mean - 0.05) <= 4 * 0.01 / math.sqrt(delivered), name


def _lockstep(tmp_path: Path, name: str, seed: int, network: dict[str, Any]) -> Path:
    return scenario_file(
        tmp_path,
        FIG8,
        name,
        seed=seed,
        network=network,
        convergence={"hold": 2.0},
        clock={"mode": "lockstep"},
    )


def test_lockstep_is_reproducible_bit_for_bit(up: Any, tmp_path: Path) -> None:
    # Side by side: a lockstep run is the same however the CPU is shared.
    runs = [
        up(_lockstep(tmp_path, n, seed, LOSSY), run=n) for n, seed in (("a", 7), ("b", 7), ("c", 8))
    ]
    a, b, c = (u.finish() for u in runs)
    for rc, summary, err in (a, b, c):
        assert rc == 0, err
        assert summary is not None
    sa, sb, sc = a[1], b[1], c[1]
    assert sa is not None and sb is not None and sc is not None
    assert sa["ticks"] == sb["ticks"] and sa["pose_digest"] == sb["pose_digest"]
    assert sa["final_poses"] == sb["final_poses"]
    assert sa["pose_digest"] != sc["pose_digest"]


def test_lockstep_with_ideal_network_matches_the_simulator(up: Any, tmp_path: Path) -> None:
    path = _lockstep(tmp_path, "ideal", 1, {})
    rc, summary, err = up(path).finish()
    assert rc == 0, err
    assert summary is not None
    r = simulate(load_scenario(path))
    tick = summary["ticks"] - 1
    s = load_scenario(path)
    for rid, pose in summary["final_poses"].items():
        assert np.allclose(pose, r.poses[tick, :, s.index(int(rid))], atol=1e-9), rid
    assert summary["convergence_time"] == pytest.approx(r.convergence_time)


def _nice(pid: int, expected: int, timeout: float = 20.0) -> int:
    """The nice value of process ``pid`` (field 19 of ``/proc/PID/stat``), once it is
    ``expected`` or ``timeout`` s have passed (a node sets its own as it starts)."""
    deadline = time.time() + timeout
    while True:
        nice = int(Path(f"/proc/{pid}/stat").read_text().rpartition(")")[2].split()[16])
        if nice == expected or time.time() > deadline:
            return nice
        time.sleep(0.05)


def test_lockstep_supervisor_yields_to_the_loop_and_the_plant_never_outruns_it(
    up: Any, tmp_path: Path
) -> None:
    # Long enough for the supervisor, at nice 19, to fall behind a loop that runs as fast
    # as the CPU allows (without the bound the plant ran on thousands of ticks past the end).
    # Two robots: the loop is short, the supervisor's per-tick work (recording) is not.
    path = tmp_path / "paced.yaml"
    path.write_text(generated_yaml(2, duration=60.0, clock="lockstep"))
    u = up(path)
    pids = u.mesh()["pids"]
    # Relative to the launcher's own (the tests start lockstep runs nicer: DEADLINE_FREE).
    base = _nice(u.proc.pid, 0, timeout=0.0)
    lowest = min(19, base + SUPERVISOR_LOCKSTEP_NICE)
    assert _nice(pids["supervisor"], lowest) == lowest
    assert {_nice(pids[f"robot-{rid}"], base) for rid in load_scenario(path).ids} == {base}
    assert _nice(pids["plant"], base) == base
    rc, summary, err = u.finish()
    assert rc in (0, 1) and summary is not None, err  # converged or not: not the point
    assert summary["stopped_by"] == "duration"
    measured = summary["ticks"]
    assert measured == 1201  # ticks 0 .. 1200: the whole run
    plant = summary["nodes"]["plant"]["ticks"]
    assert measured - 1 <= plant <= measured + MEASURE_LEAD


def _robot_pid(mesh: dict[str, Any], rid: int) -> int:
    return int(mesh["pids"][f"robot-{rid}"])


def _wait_started(u: Any) -> dict[str, Any]:
    """The mesh, once its run has started (its first roster heard): however long a loaded
    machine takes to import, connect and start."""
    mesh = u.mesh()
    run_started(u)
    return mesh


def test_ctrl_c_leaves_no_process_and_no_port(up: Any, tmp_path: Path) -> None:
    path = scenario_file(tmp_path, FIG8, "long", time={"duration": 600.0})
    u = up(path)
    mesh = _wait_started(u)
    began = time.time()
    os.kill(u.proc.pid, signal.SIGINT)
    rc, summary, _ = u.finish(timeout=30.0)
    # The launcher's own rule: SIGKILL for whatever is left SHUTDOWN_GRACE after the
    # SIGTERM. The slack is for a loaded machine's scheduling, not part of the rule.
    assert time.time() - began < SHUTDOWN_GRACE + 5.0
    assert rc == 130
    assert summary is not None and summary["stopped_by"] == "interrupt"
    for pid in mesh["pids"].values():
        with pytest.raises(ProcessLookupError):
            os.kill(pid, 0)
    assert not group_alive(u.proc.pid)
    assert port_is_closed(mesh["endpoint"])


def test_sigkilled_robot_is_reported_lost_by_its_token(up: Any, tmp_path: Path) -> None:
    """A SIGKILLed robot's liveliness token goes with its process: the supervisor reports it
    lost from that (a few ms), never first as silent (its states missing for max_age)."""
    path = scenario_file(tmp_path, FIG8, "kill", time={"duration": 600.0})
    u = up(path)
    mesh = _wait_started(u)
    killed_at = time.time()
    os.kill(_robot_pid(mesh, 3), signal.SIGKILL)
    time.sleep(2.5)
    os.kill(u.proc.pid, signal.SIGINT)
    rc, summary, err = u.finish(timeout=30.0)
    assert rc == 130 and summary is not None, err
    about_3 = [e for e in summary["events"] if e.get("robot") == 3]
    lost = [e for e in about_3 if e["event"] == "robot_lost"]
    assert len(lost) == 1, about_3
    assert lost[0]["detected_wall"] >= killed_at
    assert "robot_silent" not in [e["event"] for e in about_3[: about_3.index(lost[0])]]
    assert summary["lost"] == [3]


def test_malformed_messages_are_dropped_and_counted(up: Any, tmp_path: Path) -> None:
    from gcf_mesh import keys
    from gcf_mesh.transport.zenoh_transport import ZenohTransport

    path = scenario_file(
        tmp_path,
        FIG8,
        "garbage",
        convergence={"hold": 2.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    u = up(path)
    mesh = _wait_started(u)  # every receiver subscribed
    run = mesh["run"]
    garbage = [b"", b"\xff\xfe", b"not msgpack at all", b"\x81\xa1v\x01"]
    bad = ZenohTransport.connect([mesh["endpoint"]])
    try:
        targets = [keys.robot_state(run, 2), keys.plant_pose(run, 3), keys.robot_cmd(run, 4)]
        # Reliable and blocking: a loaded machine must not drop the garbage before it is sent.
        pubs = [bad.publisher(k, command=True) for k in targets]
        time.sleep(1.0)  # the new session learns the routes to the subscribers
        for _ in range(5):
            for pub in pubs:
                for payload in garbage:
                    pub.put(payload)
            time.sleep(0.1)
    finally:
        bad.close()
    rc, summary, err = u.finish()
    assert rc == 0, err
    assert summary is not None and summary["converged"]
    # Robot 1 hears robot 2's state, robot 3 its pose, the plant robot 4's commands, and
    # the supervisor hears all three keys: every receiver dropped and counted them.
    assert summary["nodes"]["robot-1"]["malformed"] >= 5 * len(garbage)
    assert summary["nodes"]["robot-3"]["malformed"] >= 5 * len(garbage)
    assert summary["nodes"]["plant"]["malformed"] >= 5 * len(garbage)
    assert summary["malformed"] >= 6 * 5 * len(garbage)
