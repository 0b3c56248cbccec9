"""The live view's parts (``gcf_mesh.recording.live``): addresses, the port check, and a
real foxglove-sdk server on 127.0.0.1 fed by a recorder without a file, read by a real
client of Foxglove's WebSocket protocol."""

from __future__ import annotations

import json
import socket
import time
from pathlib import Path

import pytest

from gcf_mesh.laws import load_scenario
from gcf_mesh.messages import PlantPose
from gcf_mesh.recording.live import STOP_WAIT, Address, LiveView, parse_address, port_problem
from gcf_mesh.recording.recorder import Recorder
from gcf_mesh.recording.schemas import schema_bytes
from tests.foxglove_client import FoxgloveClient

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


@pytest.mark.parametrize(
    ("text", "host", "port", "url"),
    [
        ("8765", "127.0.0.1", 8765, "ws://127.0.0.1:8765"),
        ("0.0.0.0:9000", "0.0.0.0", 9000, "ws://0.0.0.0:9000"),
        ("[::1]:8765", "::1", 8765, "ws://[::1]:8765"),
        (":0", "127.0.0.1", 0, "ws://127.0.0.1:0"),
    ],
)
def test_an_address_is_host_and_port_with_the_apps_defaults(
    text: str, host: str, port: int, url: str
) -> None:
    address = parse_address(text)
    assert (address.host, address.port, address.url) == (host, port, url)


@pytest.mark.parametrize(
    ("text", "says"),
    [
        ("http", "[HOST:]PORT"),
        ("localhost:", "[HOST:]PORT"),
        ("1.2.3.4:70000", "from 0 to 65535"),
        ("-5", "from 0 to 65535"),
        ("my host:80", "host name"),
    ],
)
def test_a_bad_address_says_what_was_expected(text: str, says: str) -> None:
    with pytest.raises(ValueError, match=says.replace("[", r"\[")):
        parse_address(text)


def test_a_port_in_use_or_an_address_not_here_is_found_before_the_run() -> None:
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        taken = Address("127.0.0.1", busy.getsockname()[1])
        assert "in use" in (port_problem(taken) or "")
    assert port_problem(taken) is None  # free again
    assert port_problem(Address("127.0.0.1", 0)) is None
    assert "cannot listen" in (port_problem(Address("192.0.2.1", 8765)) or "")  # TEST-NET-1


def _pose(tick: int) -> PlantPose:
    return PlantPose(
        robot_id=2, seq=tick, tick=tick, stamp=tick * 0.05, wall=1.8e9 + tick,
        pose=(0.1 * tick, -0.2, 0.3),
    )  # fmt: skip


def test_a_recorder_without_a_file_serves_every_message_to_a_client(tmp_path: Path) -> None:
    spec = load_scenario(CONFIGS / "fig09_triangle.yaml")
    live = LiveView(Address("127.0.0.1", 0), "unit")
    assert live.address.port != 0  # the port it took
    rec = Recorder(None, spec, "unit", live=live)
    try:
        client = FoxgloveClient.open(live.address.url)
        assert client.pump(0.3)
        assert client.server_info["name"] == "unit"
        assert client.channels == {}  # a channel is advertised with its first message
        rec.pose(_pose(0), 1.8e9)
        rec.log("info", "hello", 1.8e9)
        client.wait_for_channels({"/robot_2/pose", "/rosout"}, timeout=5)
        ch = client.channels["/robot_2/pose"]
        assert (ch["schemaName"], ch["encoding"]) == ("gcf_mesh.Pose2D", "json")
        assert ch["schema"].encode() == schema_bytes("gcf_mesh.Pose2D")
        client.subscribe("/robot_2/pose")
        assert client.pump(0.3)
        for tick in range(1, 51):
            rec.pose(_pose(tick), 1.8e9 + tick)
        deadline = time.time() + 5
        while len(client.of("/robot_2/pose")) < 50 and time.time() < deadline:
            client.pump(0.1)
        got = client.of("/robot_2/pose")
        assert [m.json()["tick"] for m in got] == list(range(1, 51))  # in order, none lost
        assert got[0].json()["x"] == 0.1 and got[0].log_time == int(1.8e9 + 1) * 10**9
        assert live.stats()["clients"] == 1
        assert live.stats()["logged"] == 52
        client.close()
    finally:
        rec.close()
    assert list(tmp_path.iterdir()) == []  # no file anywhere near
    # Closing the recorder closed the server: close() waits STOP_WAIT for the SDK's stop,
    # which finishes on its own thread after that on a loaded machine.
    deadline = time.time() + 10 * STOP_WAIT
    while port_problem(live.address) is not None and time.time() < deadline:
        time.sleep(0.05)
    assert port_problem(live.address) is None
    rec.pose(_pose(99), 1.8e9)  # after close: nothing, no error
    assert live.stats()["logged"] == 52


def test_the_live_view_and_the_file_get_the_same_bytes(tmp_path: Path) -> None:
    from mcap.reader import make_reader

    spec = load_scenario(CONFIGS / "fig09_triangle.yaml")
    live = LiveView(Address("127.0.0.1", 0), "both")
    rec = Recorder(tmp_path / "run.mcap", spec, "both", live=live)
    try:
        client = FoxgloveClient.open(live.address.url)
        rec.pose(_pose(0), 1.8e9)
        client.wait_for_channels({"/robot_2/pose"}, timeout=5)
        client.subscribe("/robot_2/pose")
        assert client.pump(0.3)
        rec.pose(_pose(1), 1.8e9 + 1)
        rec.event("robot_lost", 1.8e9 + 1, 0.05, 2, {"why": "test"})
        while len(client.of("/robot_2/pose")) < 1:
            assert client.pump(0.1)
        client.close()
    finally:
        rec.close()
    with open(tmp_path / "run.mcap", "rb") as f:
        filed = [
            m.data for _, ch, m in make_reader(f).iter_messages() if ch.topic == "/robot_2/pose"
        ]
    assert [m.data for m in client.of("/robot_2/pose")] == filed[1:]
    assert json.loads(filed[1])["tick"] == 1


STUCK_CLIENT = """
import json, sys, time
from websockets.sync.client import connect
with connect(sys.argv[1], subprotocols=["foxglove.sdk.v1"]) as ws:
    while True:
        frame = ws.recv()
        if isinstance(frame, str) and json.loads(frame)["op"] == "advertise":
            subs = [{"id": c["id"], "channelId": c["id"]} for c in json.loads(frame)["channels"]]
            ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            print("subscribed", flush=True)
            time.sleep(600)  # and never reads again
"""


def test_closing_does_not_wait_for_a_client_that_stopped_reading() -> None:
    """The SDK's stop waits for every client to take what it was sent (measured: 44 s for
    one that stopped reading); the run's end must not."""
    import subprocess
    import sys

    live = LiveView(Address("127.0.0.1", 0), "stuck")
    data = json.dumps({"message": "x" * 300}).encode()
    live.log("/rosout", "foxglove.Log", data, 0)
    client = subprocess.Popen(
        [sys.executable, "-c", STUCK_CLIENT, live.address.url],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert client.stdout is not None and client.stdout.readline() == "subscribed\n"
        for n in range(100_000):  # far more than its backlog and the socket's buffers hold
            live.log("/rosout", "foxglove.Log", data, n)
        began = time.time()
        live.close()
        assert time.time() - began < 10.0  # STOP_WAIT, not the SDK's graceful tens of seconds
        assert client.poll() is None  # the client is still there, stuck
    finally:
        client.kill()
        client.communicate()
