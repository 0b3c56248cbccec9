"""The live view in Foxglove: ``up --foxglove`` and ``gcf-mesh view``, checked with a real
client of Foxglove's WebSocket protocol against real processes on 127.0.0.1, and against
the run's own recording read back by the real MCAP reader."""

from __future__ import annotations

import json
import os
import signal
import socket
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

import gcf_mesh.api as gm
from gcf_mesh.laws import law_of, load_scenario
from gcf_mesh.recording.live import Address, port_problem
from gcf_mesh.recording.schemas import schema_bytes
from tests.foxglove_client import SUBPROTOCOL, FoxgloveClient
from tests.integration.conftest import (
    CONFIGS,
    group_alive,
    run_started,
    scenario_file,
    sleep_until,
    wait_for,
)

pytestmark = pytest.mark.integration


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def recorded(path: str | Path) -> dict[str, list[bytes]]:
    """Every recorded message's bytes, by topic."""
    out: dict[str, list[bytes]] = {}
    with open(path, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages():
            out.setdefault(channel.topic, []).append(message.data)
    return out


def fields(data: bytes) -> dict[str, Any]:
    """A message without its log timestamp (which each writer takes for itself)."""
    doc = json.loads(data)
    doc.pop("timestamp", None)
    return dict(doc)


def test_up_serves_the_recordings_topics_live_to_late_and_leaving_clients(
    up: Any, tmp_path: Path
) -> None:
    port = free_port()
    path = scenario_file(
        tmp_path, "fig09_triangle.yaml", "live", time={"duration": 10.0},
        clock={"mode": "realtime", "time_scale": 1.0},
    )  # fmt: skip
    u = up(path, "--foxglove", f"127.0.0.1:{port}", run="live")
    first = FoxgloveClient.open(f"ws://127.0.0.1:{port}")
    assert first.ws.subprotocol == SUBPROTOCOL
    robots = range(1, 7)
    every = {"/tf", "/scene", "/events", "/rosout", "/links", "/nodes"}
    every |= {f"/robot_{i}/{k}" for i in robots for k in ("pose", "state", "cmd")}
    every |= {f"/robot_{i}/e_f" for i in robots if i != 1}  # the leader has no error
    first.wait_for_channels(every, timeout=40)
    for topic, ch in first.channels.items():
        assert (ch["encoding"], ch["schemaEncoding"]) == ("json", "jsonschema"), topic
        assert ch["schema"].encode() == schema_bytes(ch["schemaName"]), topic
    assert first.channels["/tf"]["schemaName"] == "foxglove.FrameTransforms"
    assert first.channels["/scene"]["schemaName"] == "foxglove.SceneUpdate"
    first.subscribe("/tf", "/robot_2/pose")
    assert first.pump(2.0)
    first.ws.close()  # leaves mid-run ...
    start = run_started(u)
    sleep_until(start + 5.0)
    late = FoxgloveClient.open(f"ws://127.0.0.1:{port}")  # ... and one comes late
    late.wait_for_channels({"/robot_3/pose", "/robot_3/e_f"}, timeout=10)
    late.subscribe("/robot_3/pose", "/robot_3/e_f")
    assert late.pump(2.0)
    late.close()
    rc, summary, err = u.finish()
    assert rc == 0 and summary is not None, err
    assert summary["recorder"]["live"]["clients"] == 2
    assert summary["recorder"]["live"]["url"] == f"ws://127.0.0.1:{port}"
    # What the viewers got is what the recording has, byte for byte (same topics, same
    # messages: the poses are the run's).
    file = recorded(summary["recording"])
    got = first.messages + late.messages
    for topic in ("/tf", "/robot_2/pose", "/robot_3/pose", "/robot_3/e_f"):
        live = [m.data for m in got if m.topic == topic]
        assert len(live) >= 10, topic
        assert set(live) <= set(file[topic]), topic
    tf = first.of("/tf")[-1].json()["transforms"]
    pose = json.loads(file["/robot_2/pose"][-1])
    assert {t["child_frame_id"] for t in tf} == {f"robot_{i}" for i in robots}
    assert min(m.json()["tick"] for m in late.of("/robot_3/pose")) > 50  # from then on
    assert pose["robot_id"] == 2


def test_a_viewer_that_never_reads_neither_stalls_nor_changes_a_lockstep_run(
    up: Any, tmp_path: Path
) -> None:
    path = scenario_file(
        tmp_path, "fig09_triangle.yaml", "stall", time={"duration": 12.0},
        clock={"mode": "lockstep"},
    )  # fmt: skip
    rc, alone, err = up(path, run="alone").finish()
    assert rc == 0 and alone is not None, err
    port = free_port()
    u = up(path, "--foxglove", f"127.0.0.1:{port}", run="watched")
    stuck = FoxgloveClient.open(f"ws://127.0.0.1:{port}")
    stuck.wait_for_channels({"/tf", "/robot_2/pose"}, timeout=40)
    stuck.subscribe(*stuck.channels)  # everything so far, and then never reads again
    began = time.time()
    rc, watched, err = u.finish()
    took = time.time() - began
    stuck.close()
    assert rc == 0 and watched is not None, err
    assert took < 60, took
    assert watched["ticks"] == alone["ticks"]
    assert watched["pose_digest"] == alone["pose_digest"]  # bit for bit the same run
    assert watched["convergence_time"] == alone["convergence_time"]
    assert watched["recorder"]["live"]["clients"] == 1
    assert watched["recorder"]["dropped"] == 0


def test_a_taken_port_or_a_bad_address_is_refused_before_anything_starts(
    up: Any, tmp_path: Path
) -> None:
    path = scenario_file(tmp_path, "fig09_triangle.yaml", "taken")
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        u = up(path, "--foxglove", f"127.0.0.1:{port}", run="taken")
        rc, _, err = u.finish(timeout=60)
    assert rc == 2 and "--foxglove" in err and "in use" in err, err
    assert not u.run_dir.exists()
    u = up(path, "--foxglove", "127.0.0.1:http", run="bad")
    rc, _, err = u.finish(timeout=60)
    assert rc == 2 and "--foxglove" in err and "[HOST:]PORT" in err, err
    assert not u.run_dir.exists()


def test_view_attaches_to_a_running_users_mesh_and_measures_what_the_supervisor_did(
    up: Any, robots: Any, tmp_path: Path
) -> None:
    users = tmp_path / "users.txt"
    users.write_text("operator-viv:s3cret-viv\n")
    password, wrong = tmp_path / "pw", tmp_path / "wrong"
    password.write_text("s3cret-viv\n")
    wrong.write_text("not-it\n")
    path = scenario_file(
        tmp_path, "fig09_triangle.yaml", "viewed", time={"duration": 12.0},
        clock={"mode": "realtime", "time_scale": 1.0},
    )  # fmt: skip
    u = up(path, "--users", str(users), run="viewed")
    mesh = u.mesh()
    run, endpoint = mesh["run"], mesh["join_endpoints"][0]
    time.sleep(3.0)  # the viewer comes later (it waits for the roster the run's start sends)
    port = free_port()
    login = ("--user", "operator-viv", "--password-file")
    view = robots(
        run, "--connect", endpoint, "--foxglove", f"127.0.0.1:{port}", *login, str(password),
        command="view",
    )  # fmt: skip
    refused = robots(
        run, "--connect", endpoint, "--foxglove", f"127.0.0.1:{free_port()}", *login,
        str(wrong), command="view",
    )  # fmt: skip
    quitter_port = free_port()
    quitter = robots(
        run, "--connect", endpoint, "--foxglove", f"127.0.0.1:{quitter_port}", *login,
        str(password), command="view",
    )  # fmt: skip
    client = FoxgloveClient.open(f"ws://127.0.0.1:{port}", timeout=30)
    FoxgloveClient.open(f"ws://127.0.0.1:{quitter_port}", timeout=30).close()  # it serves ...
    quitter.send_signal(signal.SIGINT)  # ... and Ctrl-C ends it, port closed, mesh unmoved
    _, quit_err = quitter.communicate(timeout=20)
    assert quitter.returncode == 130, quit_err
    assert port_problem(Address("127.0.0.1", quitter_port)) is None
    client.wait_for_channels({"/tf", "/robot_4/pose", "/robot_4/e_f"}, timeout=30)
    client.subscribe("/tf", "/robot_4/pose", "/robot_4/e_f")
    while client.pump(0.5):  # until the viewer ends with the run
        pass
    _, err = view.communicate(timeout=30)
    assert view.returncode == 0, err
    assert "the run ended" in err, err
    _, refused_err = refused.communicate(timeout=30)
    assert refused.returncode == 3 and "refused the session" in refused_err, refused_err
    rc, summary, up_err = u.finish()
    assert rc == 0 and summary is not None, up_err
    file = recorded(summary["recording"])
    # The poses are the plant's (the same messages; only the viewer's log time differs) ...
    by_tick = {json.loads(d)["tick"]: fields(d) for d in file["/robot_4/pose"]}
    poses = client.of("/robot_4/pose")
    assert len(poses) > 100
    assert all(fields(m.data) == by_tick[m.json()["tick"]] for m in poses)
    # ... and the viewer's own measurement of e_f equals the supervisor's, tick for tick.
    recorded_e = {json.loads(d)["tick"]: json.loads(d) for d in file["/robot_4/e_f"]}
    # (the supervisor stops measuring at the run's end, the plant may publish a tick more)
    errors = [e for m in client.of("/robot_4/e_f") if (e := m.json())["tick"] in recorded_e]
    assert len(errors) > 100
    for e in errors:
        assert e["e_f"] == pytest.approx(recorded_e[e["tick"]]["e_f"], abs=1e-9), e["tick"]
    assert errors[-1]["converged"]


def test_view_of_a_run_that_is_not_there_says_so(robots: Any) -> None:
    proc = robots(
        "nobody", "--connect", "tcp/127.0.0.1:1", "--foxglove", f"127.0.0.1:{free_port()}",
        "--timeout", "2", command="view",
    )  # fmt: skip
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 3 and "gcf-mesh view: error" in err, err
    # Port 0 on every interface: the check binds nothing, the viewer never gets to listen.
    proc = robots(
        "nobody", "--connect", "tcp/127.0.0.1:1", "--foxglove", "0.0.0.0:0", "--timeout", "1",
        command="view",
    )  # fmt: skip
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 3 and "no authentication" in err, err
    proc = robots("nobody", "--connect", "tcp/127.0.0.1:1", "--foxglove", "x:y", command="view")
    _, err = proc.communicate(timeout=30)
    assert proc.returncode == 2 and "--foxglove" in err, err


def test_a_viewer_whose_mesh_dies_under_it_says_the_run_is_gone(
    up: Any, robots: Any, tmp_path: Path
) -> None:
    path = scenario_file(
        tmp_path, "fig09_triangle.yaml", "gone", time={"duration": 300.0},
        clock={"mode": "realtime", "time_scale": 1.0},
    )  # fmt: skip
    u = up(path, run="gone")
    mesh = u.mesh()
    run, endpoint = mesh["run"], mesh["endpoint"]
    port = free_port()
    view = robots(run, "--connect", endpoint, "--foxglove", f"127.0.0.1:{port}", command="view")
    client = FoxgloveClient.open(f"ws://127.0.0.1:{port}", timeout=40)
    client.wait_for_channels({"/robot_2/pose"}, timeout=40)
    client.subscribe("/robot_2/pose")
    assert client.pump(0.5) and client.of("/robot_2/pose")
    # The whole mesh dies at once (router, supervisor, everything): no stop, no roster.
    os.killpg(u.proc.pid, signal.SIGKILL)
    u.proc.communicate(timeout=10)
    _, err = view.communicate(timeout=30)  # it ends by itself ...
    assert view.returncode == 3, err  # ... as an error, naming the run
    assert f"gcf-mesh view: error: run {run} is gone" in err, err
    client.close()
    wait_for(lambda: not group_alive(view.pid), 10, "the viewer's processes to go")
    assert port_problem(Address("127.0.0.1", port)) is None  # its port is free again


def test_a_viewer_killed_mid_run_changes_nothing_of_the_run(
    up: Any, robots: Any, tmp_path: Path
) -> None:
    # Lockstep, which equals the simulator bit for bit: "as without the viewer" is exact.
    # 60 s (1,200 ticks) for the viewer to attach to while the run goes on.
    path = scenario_file(
        tmp_path, "fig09_triangle.yaml", "killed", time={"duration": 60.0},
        convergence={"hold": None}, clock={"mode": "lockstep"},
    )  # fmt: skip
    u = up(path, run="killed")
    mesh = u.mesh()
    port = free_port()
    killed = robots(
        mesh["run"], "--connect", mesh["endpoint"], "--foxglove", f"127.0.0.1:{port}",
        command="view",
    )  # fmt: skip
    client = FoxgloveClient.open(f"ws://127.0.0.1:{port}", timeout=40)
    client.wait_for_channels({"/robot_2/pose"}, timeout=40)
    client.subscribe("/robot_2/pose")
    wait_for(lambda: client.pump(0.1) and client.of("/robot_2/pose"), 20, "a pose served")
    assert u.proc.poll() is None  # it serves the run, which is not over, ...
    os.kill(killed.pid, signal.SIGKILL)  # ... when it dies
    killed.communicate(timeout=10)
    client.close()
    rc, summary, err = u.finish()
    assert rc == 0 and summary is not None, err
    # The run is the simulator's, every pose of every tick, and converged as it does.
    spec = load_scenario(path)
    run = law_of(spec).simulate(spec)
    poses = gm.read_recording(summary["recording"]).arrays("pose")
    mine = poses.ticks <= spec.steps
    assert poses.ticks[mine].tolist() == list(range(spec.steps + 1))
    order = [spec.index(int(rid)) for rid in poses.robot_ids]
    recorded = poses.values[mine].transpose(0, 2, 1)  # (T, 3, N), robots by id
    assert np.allclose(recorded, run.poses[:, :, order], atol=1e-9, rtol=0.0)
    assert summary["convergence_time"] == pytest.approx(run.convergence_time)
    # Nothing of the viewer counts anywhere: no error, no node, no event but the run's own.
    assert summary["malformed"] == 0 and summary["lost"] == [] and summary["overflow"] == 0
    assert summary["rejected"]["not_member"] == summary["rejected"]["unknown_node"] == 0
    assert set(summary["nodes"]) == {"plant", *(f"robot-{i}" for i in spec.ids)}
    assert {e["event"] for e in summary["events"]} == {"all_live", "started", "converged"}
    # Its port is free again and nothing of it is left.
    assert port_problem(Address("127.0.0.1", port)) is None
    wait_for(lambda: not group_alive(killed.pid), 10, "the killed viewer's processes to go")


def _view_forged_run(robots: Any, *view_args: str, token: bool) -> tuple[int, str]:
    """``gcf-mesh view ghost --timeout 3 VIEW_ARGS`` on a router of its own, where a forger
    publishes rosters of run ``ghost`` (Fig. 9's five robots) every 0.2 s, and with
    ``token`` the liveliness token of its supervisor's name, until the viewer ends (30 s at
    most: a viewer that attached would stay while they come). Its exit code and stderr."""
    from gcf_mesh import keys
    from gcf_mesh.membership import encode_members, plan_leave
    from gcf_mesh.messages import Roster, encode
    from gcf_mesh.transport.zenoh_transport import ZenohTransport

    router = robots("--listen", "tcp/127.0.0.1:0", command="router")
    line = router.stdout.readline()
    assert line.startswith("LISTEN "), router.stderr.read()
    endpoint = line.split()[1]
    s = load_scenario(CONFIGS / "fig09_triangle.yaml")
    roster = Roster(
        version=1,
        effective_tick=0,
        start_wall=1.0e9,
        time_scale=1.0,
        scenario=s.text,
        members=encode_members(plan_leave(s, 3)),
        replies={},
    )
    forger = ZenohTransport.connect([endpoint])
    try:
        if token:
            forger.declare_token(keys.alive_supervisor("ghost"))
        rosters = forger.publisher(keys.roster("ghost"), command=True)
        view = robots(
            "ghost", "--connect", endpoint, "--foxglove", f"127.0.0.1:{free_port()}",
            "--timeout", "3", *view_args, command="view",
        )  # fmt: skip
        deadline = time.time() + 30.0
        while view.poll() is None and time.time() < deadline:
            rosters.put(encode(roster))
            time.sleep(0.2)
        still_viewing = view.poll() is None
    finally:
        forger.close()
    _, err = view.communicate(timeout=30)
    assert not still_viewing, err
    return view.returncode, err


def test_view_of_forged_rosters_without_a_supervisor_gives_up_at_its_timeout(
    robots: Any,
) -> None:
    """Rosters alone do not make a run: anyone may publish them on a mesh without
    ``--users``. Without the run's supervisor alive (its liveliness token) the viewer does
    not attach, however long the forgeries come, and gives up at its ``--timeout`` (exit 3,
    saying why), as a joining robot does."""
    rc, err = _view_forged_run(robots, token=False)
    assert rc == 3, err
    assert "viewing run" not in err, err
    assert "its supervisor is not alive" in err, err


def test_view_of_a_run_of_more_robots_than_max_robots_gives_up(robots: Any) -> None:
    """What a roster names the viewer holds: a run of more robots than ``--max-robots`` is
    not attached to (exit 3), and the viewer says what to give to view it."""
    rc, err = _view_forged_run(robots, "--max-robots", "4", token=True)
    assert rc == 3, err
    assert "viewing run" not in err, err
    assert "names 5 robots, more than --max-robots 4 (give --max-robots 5" in err, err
