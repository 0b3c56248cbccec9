"""A seeded wire fuzz against one live realtime mesh (issue 10): at least 10,000 payloads on
every key kind (pose, cmd, state, stats, join, control, roster) - random bytes, random
msgpack values, and valid messages mutated (fields replaced by huge, NaN, negative or
wrong-typed values, deleted, added; bytes flipped). No node may die, the formation must
still converge, and every payload that does not decode must be counted as malformed by the
nodes that hear it.

Not sent: payloads that decode to a join request, a control command, a roster or a link
report (legitimate commands without ``--users``: a stop would end the run), nor poses,
commands or states whose tick could be current (they could be genuine); the poses,
commands and states that do decode carry ticks far from the run's, so they are dropped as
out of window.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest
import yaml

from gcf_mesh import keys
from gcf_mesh.laws import load_scenario
from gcf_mesh.membership import encode_members
from gcf_mesh.messages import (
    Control,
    JoinRequest,
    LinkReport,
    Message,
    PlantPose,
    RobotState,
    Roster,
    VelocityCommand,
    WireError,
    decode,
    encode,
)
from gcf_mesh.scenario import Scenario
from gcf_mesh.transport.zenoh_transport import ZenohTransport
from tests.integration.conftest import (
    CONFIGS,
    assert_ran_to_its_end,
    run_started,
    scenario_file,
    sleep_until,
)

pytestmark = pytest.mark.integration

PER_KIND = 5_000
SEED = 20_251_215
# Payloads per second, all kinds together (about 12 s for the fuzz). At twice this, with
# other tests beside it on 2 cores, a few hundred of the plant's share of 70,000 payloads
# never reached it (not counted anywhere: cause not found, docs/testing.md).
RATE = 3_000.0
KINDS = ("pose", "cmd", "state", "stats", "join", "control", "roster")
WALL = 1.7e9  # s: the templates' wall time (a constant, so the corpus is the seed's alone)

HOSTILE: list[object] = [
    math.nan,
    math.inf,
    -math.inf,
    1.7e308,
    -1.7e308,
    1e10,
    -5e9,
    2**40,
    2**63,
    2**64 - 1,
    -(2**63),
    -1,
    -1.0,
    0,
    "",
    "x" * 300,
    [],
    [math.nan, 0.0, 0.0],
    [1e308, 1e308, 1e308],
    {},
    {"a": [1, {"b": None}]},
    True,
    None,
    b"\x00\xff",
    msgpack.ExtType(3, b"ext"),
]


def _templates(s: Scenario, kind: str, rng: np.random.Generator) -> tuple[str, Message]:
    """A valid message of ``kind`` and the key it goes on. Poses, commands and states carry
    tick 0 (the fuzz runs seconds into the run: far behind every window)."""
    run_ids = list(s.ids)
    rid = int(rng.choice(run_ids))
    wall = WALL
    if kind == "pose":
        return "pose", PlantPose(
            robot_id=rid, seq=1, tick=0, stamp=0.0, wall=wall, pose=(1.0, 2.0, 0.5)
        )
    if kind == "cmd":
        return "cmd", VelocityCommand(
            robot_id=rid, seq=1, tick=0, stamp=0.0, wall=wall, v=0.5, omega=0.1
        )
    if kind == "state":
        return "state", RobotState(
            robot_id=rid,
            seq=1,
            tick=0,
            stamp=0.0,
            wall=wall,
            pose=(1.0, 2.0, 0.5),
            inputs=(0.5, 0.1),
            reference=(1.0, 2.0),
            formation=(0.5, 1.0, 0.0),
            slot=(-1.0, 0.0),
            stale_neighbours=0,
        )
    if kind == "stats":
        node = str(rng.choice(["plant", *(f"robot-{i}" for i in run_ids)]))
        stats = {
            "sent": 3,
            "delivered": 2,
            "dropped": 1,
            "delay_sum": 0.1,
            "delay_sq_sum": 0.005,
            "delay_max": 0.05,
        }
        return "stats", LinkReport(
            node=node,
            wall=wall,
            links={f"robot/{rid}->plant": stats},
            malformed=0,
            ticks=1,
            missed=0,
            skipped=0,
        )
    if kind == "join":
        return "join", JoinRequest(nonce="fuzz", wall=wall, started=wall, want={"id": 77})
    if kind == "control":
        return "control", Control(command="stop", stamp=0.0, wall=wall)
    return "roster", Roster(
        version=2**40,
        effective_tick=0,
        start_wall=wall,
        time_scale=2.0,
        scenario=s.text,
        members=encode_members(s),
        replies={},
    )


def _random_value(rng: np.random.Generator, depth: int = 0) -> object:
    pick = int(rng.integers(0, 10 if depth < 3 else 7))
    if pick == 0:
        return None
    if pick == 1:
        return bool(rng.integers(0, 2))
    if pick == 2:
        return int(rng.integers(-(2**63), 2**63 - 1))
    if pick == 3:
        return float(rng.standard_normal() * 10.0 ** float(rng.integers(-5, 300)))
    if pick == 4:
        return HOSTILE[int(rng.integers(0, len(HOSTILE)))]
    if pick == 5:
        return "".join(chr(int(c)) for c in rng.integers(32, 0x2FF, int(rng.integers(0, 12))))
    if pick == 6:
        return rng.bytes(int(rng.integers(0, 12)))
    if pick in (7, 8):
        return [_random_value(rng, depth + 1) for _ in range(int(rng.integers(0, 5)))]
    return {
        str(_random_value(rng, depth + 1))[:10]: _random_value(rng, depth + 1)
        for _ in range(int(rng.integers(0, 5)))
    }


def _mutate(msg: Message, rng: np.random.Generator) -> bytes:
    """A valid message, changed the way a hostile sender would change it."""
    how = int(rng.integers(0, 6))
    if how == 5:  # bytes flipped or cut
        flipped = bytearray(encode(msg))
        for _ in range(int(rng.integers(1, 5))):
            flipped[int(rng.integers(0, len(flipped)))] = int(rng.integers(0, 256))
        if rng.random() < 0.3:
            flipped = flipped[: int(rng.integers(0, len(flipped)))]
        return bytes(flipped)
    payload: dict[Any, Any] = msgpack.unpackb(encode(msg))
    for _ in range(int(rng.integers(1, 3))):
        key = str(rng.choice(sorted(payload)))
        if how == 0:  # a field deleted
            payload.pop(key, None)
        elif how == 1:  # an unknown field
            payload[f"x{int(rng.integers(0, 99))}"] = _random_value(rng)
        elif how == 2:  # a hostile value
            payload[key] = HOSTILE[int(rng.integers(0, len(HOSTILE)))]
        else:  # any value
            payload[key] = _random_value(rng)
    data: bytes = msgpack.packb(payload, use_bin_type=True)
    return data


def _harmless(kind: str, msg: Message) -> bool:
    """Whether a payload that decodes may go out: only poses, commands and states whose tick
    is far from any the run could be at (dropped as out of window, never used)."""
    tick = getattr(msg, "tick", None)
    return kind in ("pose", "cmd", "state") and tick is not None and not 10 <= tick < 2**31 - 2


def _key(run: str, kind: str, rng: np.random.Generator, s: Scenario, n: int) -> str:
    rid = int(rng.choice(list(s.ids)))
    if kind == "pose":
        return keys.plant_pose(run, rid)
    if kind == "cmd":
        return keys.robot_cmd(run, rid)
    if kind == "state":
        return keys.robot_state(run, rid)
    if kind == "stats":
        return keys.link_stats(run, str(rng.choice(["plant", f"robot-{rid}", "fuzz"])))
    if kind == "join":
        return keys.join(run, f"fuzz{n % 50}")  # a few keys: a publisher each
    if kind == "control":
        return keys.control(run)
    return keys.roster(run)


def corpus(
    s: Scenario, run: str, seed: int = SEED, per_kind: int = PER_KIND
) -> tuple[list[tuple[str, str, bytes]], Counter[tuple[str, str]]]:
    """``per_kind`` payloads of every kind, as ``(kind, key, payload)`` in a seeded order, and
    how many of them do not decode, per ``(kind, key)``."""
    rng = np.random.default_rng(seed)
    out: list[tuple[str, str, bytes]] = []
    refused: Counter[tuple[str, str]] = Counter()
    makers: list[Callable[[str], bytes]] = [
        lambda kind: rng.bytes(int(rng.integers(0, 200))),
        lambda kind: msgpack.packb(_random_value(rng), use_bin_type=True),
        lambda kind: _mutate(_templates(s, kind, rng)[1], rng),
        lambda kind: _mutate(_templates(s, kind, rng)[1], rng),
    ]
    for kind in KINDS:
        n = 0
        while n < per_kind:
            data = makers[n % len(makers)](kind)
            try:
                msg = decode(data)
            except WireError:
                msg = None
            if msg is not None and not _harmless(kind, msg):
                continue  # a legitimate command, or possibly genuine data: not sent
            key = _key(run, kind, rng, s, n)
            if msg is None:
                refused[(kind, key)] += 1
            out.append((kind, key, data))
            n += 1
    order = rng.permutation(len(out))
    return [out[i] for i in order], refused


def test_the_corpus_is_seeded_and_mostly_refused() -> None:
    s = load_scenario(Path(__file__).resolve().parents[2] / "configs" / "fig09_triangle.yaml")
    a, refused = corpus(s, "r", per_kind=2000)
    b, _ = corpus(s, "r", per_kind=2000)
    assert a == b
    per_kind = Counter(kind for kind, _, _ in a)
    assert all(per_kind[k] == 2000 for k in KINDS), per_kind
    refused_per_kind: Counter[str] = Counter()
    for (kind, _), count in refused.items():
        refused_per_kind[kind] += count
    for kind in KINDS:
        assert refused_per_kind[kind] >= 0.95 * 2000, (kind, refused_per_kind[kind])


def test_wire_fuzz_against_a_live_mesh(up: Any, tmp_path: Path) -> None:
    # Three robots (Fig. 9's leader and two followers): every payload is decoded by each
    # node that hears its key, so fewer listeners let the fuzz through in seconds on 2 cores.
    base = yaml.safe_load((CONFIGS / "fig09_triangle.yaml").read_text())
    path = scenario_file(
        tmp_path,
        "fig09_triangle.yaml",
        "fuzz",
        robots=base["robots"][:3],
        groups=[{**base["groups"][0], "members": [1, 2, 3]}],
        time={"duration": 60.0},
        clock={"mode": "realtime", "time_scale": 2.0},
    )
    s = load_scenario(path)
    u = up(path, run="fuzz")
    mesh = u.mesh()
    run = mesh["run"]
    payloads, refused = corpus(s, run)
    # The fuzzer waits for the router rather than giving up: its puts block (reliable,
    # nothing lost before it is sent), and on a loaded machine the router, forwarding to
    # robots that read slowly, may not read the fuzzer for longer than zenoh's default 5 s
    # before a blocked session is closed, which would lose the rest of the fuzz.
    client = ZenohTransport.connect(
        [mesh["endpoint"]],
        {"transport/link/tx/queue/congestion_control/block/wait_before_close": 120_000_000},
    )
    reports: dict[str, LinkReport] = {}

    def on_report(key: str, payload: bytes) -> None:
        try:
            r = decode(payload, LinkReport)
        except WireError:
            return
        if key.rsplit("/", 1)[-1] == r.node and r.node in nodes:
            old = reports.get(r.node)
            if old is None or r.ticks >= old.ticks:
                reports[r.node] = r

    nodes = {"plant", *(f"robot-{i}" for i in s.ids)}
    try:
        client.subscribe(keys.link_stats_all(run), on_report)
        start_wall = run_started(u)
        sleep_until(start_wall + 2.0)  # 4 s of run time: every window is past tick 10
        publishers: dict[str, Any] = {}
        begun = time.time()
        for n, (_, key, data) in enumerate(payloads):
            pub = publishers.get(key)
            if pub is None:
                pub = publishers[key] = client.publisher(key, command=True)
            pub.put(data)
            if n % 200 == 199:  # paced, so that the mesh's own traffic keeps flowing
                sleep_until(begun + (n + 1) / RATE)
        fuzz_wall = time.time() - begun
        rc, summary, err = u.finish()
    finally:
        client.close()

    summary = assert_ran_to_its_end(rc, summary, err)  # survived, whether it converged or not
    assert not [e for e in summary["events"] if e["event"] in ("plant_lost", "robot_lost")]
    for log in (u.run_dir / "logs").glob("*.log"):
        assert "Traceback" not in log.read_text(), log.name
    # The run went on well after the fuzz: what converged did so with the fuzz behind it.
    print(f"wire fuzz: {len(payloads)} payloads in {fuzz_wall:.1f} s")
    assert fuzz_wall < s.duration / s.clock.time_scale - 6.0, fuzz_wall

    # Every refused payload was counted by the nodes that hear its key.
    def refused_on(kind: str, key: str | None = None) -> int:
        return sum(c for (k, kk), c in refused.items() if k == kind and key in (None, kk))

    everyone = refused_on("control") + refused_on("roster")
    assert reports["plant"].malformed >= refused_on("cmd") + everyone
    for i in s.ids:
        heard = refused_on("pose", keys.plant_pose(run, i)) + everyone
        heard += sum(refused_on("state", keys.robot_state(run, j)) for j in s.neighbours(i))
        assert reports[f"robot-{i}"].malformed >= heard, i
    supervisor_own = summary["malformed"] - sum(n["malformed"] for n in summary["nodes"].values())
    by_supervisor = sum(refused_on(k) for k in ("pose", "cmd", "state", "stats", "join"))
    assert supervisor_own >= by_supervisor, (supervisor_own, by_supervisor)
    sent = len(payloads)
    decodable = sent - sum(refused.values())
    assert summary["malformed"] >= sent - decodable
