"""``gcf-mesh sim`` equals ``gcf-mesh up --clock lockstep`` on a delayed, lossy, bursty
network, per link: real processes, real Zenoh on 127.0.0.1, every recorded pose of every
tick against the simulator's to 1e-9, and the convergence time."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import gcf_mesh.api as gm
from gcf_mesh.laws import law_of, load_scenario
from gcf_mesh.netem import LinkConfig
from gcf_mesh.scenario import NetworkSpec
from tests.integration.conftest import scenario_file

pytestmark = pytest.mark.integration

NETWORK = {
    "default": {
        "latency": 0.05,
        "jitter": 0.01,
        "loss": 0.1,
        "burst": {"p_good_to_bad": 0.02, "p_bad_to_good": 0.4, "loss_bad": 0.8},
    },
    "links": [
        {"from": "plant", "to": 2, "latency": 0.12, "jitter": 0.03},
        {"from": 3, "to": "plant", "latency": 0.0, "loss": 0.3},
        {"from": 1, "to": 4, "latency": 0.2, "jitter_dist": "uniform", "jitter": 0.05},
    ],
}


# Every follower of Fig. 9 hears 5 robots at 20 Hz (100 messages/s): a receiver of 60/s
# with room for 3 queues and drops.
RECEIVER = {"capacity": 60, "queue": 3}


@pytest.mark.parametrize(
    ("controller", "receiver"),
    [
        ({"law": "gcf"}, None),
        ({"law": "kanayama", "consensus": "position"}, None),
        ({"law": "gcf"}, RECEIVER),
    ],
    ids=["gcf", "kanayama-position", "gcf-capacity"],
)
def test_sim_equals_lockstep_up_on_a_lossy_delayed_network(
    up: Any, tmp_path: Path, controller: dict[str, str], receiver: dict[str, int] | None
) -> None:
    name = f"net-{controller['law']}" + ("-cap" if receiver else "")
    network = NETWORK if receiver is None else {**NETWORK, "receiver": receiver}
    path = scenario_file(
        tmp_path,
        "fig09_triangle.yaml",
        name,
        seed=5,
        time={"duration": 4.0},
        convergence={"hold": None},
        network=network,
        controller=controller,
        clock={"mode": "lockstep"},
    )
    u = up(path, run=name)
    rc, summary, err = u.finish()
    assert rc in (0, 1), err  # converged or not: the comparison is what matters
    assert summary is not None
    spec = load_scenario(path)
    run = law_of(spec).simulate(spec)
    poses = gm.read_recording(u.runs_dir / f"{u.run}.mcap").arrays("pose")
    steps = spec.steps
    mine = poses.ticks <= steps
    assert poses.ticks[mine].tolist() == list(range(steps + 1))  # every tick recorded
    assert poses.present[mine].all()
    order = [spec.index(int(rid)) for rid in poses.robot_ids]
    recorded = poses.values[mine].transpose(0, 2, 1)  # (T, 3, N), robots by id
    assert np.allclose(recorded, run.poses[:, :, order], atol=1e-9, rtol=0.0)
    # Every node's last link report, sent as it stopped, is recorded: the supervisor waits
    # for them (a fixed half second lost them on a loaded machine).
    rec = gm.read_recording(u.runs_dir / f"{u.run}.mcap")
    finals = [row["node"] for row in rec.messages("/nodes") if row.get("final")]
    assert sorted(finals) == sorted(["plant", *(f"robot-{rid}" for rid in poses.robot_ids)])
    if run.convergence_time is None:
        assert summary["convergence_time"] is None
    else:
        assert summary["convergence_time"] == pytest.approx(run.convergence_time)
    if receiver is not None:
        # The robots' link reports, recorded on /links, count what their queues delayed
        # and dropped; so does the simulator, over its ticks (the runtime's robots run on
        # a few ticks past the run's end, while the supervisor catches up: not fewer).
        last: dict[tuple[str, str], dict[str, Any]] = {}
        for row in rec.messages("/links"):
            last[(row["node"], row["link"])] = row
        dropped = sum(r.get("queue_dropped", 0) for r in last.values())
        queued = sum(r.get("queued", 0) for r in last.values())
        load = run.extras["receiver_load"]
        assert dropped >= load["dropped"] > 0 and queued >= load["queued"] > 0, (last, load)
    # The network mattered: on an ideal one the run ends elsewhere.
    ideal = law_of(spec).simulate(dataclasses.replace(spec, network=NetworkSpec(LinkConfig())))
    assert not np.allclose(ideal.poses[steps], run.poses[steps], atol=1e-3)
