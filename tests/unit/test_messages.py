"""The wire format: round trips, and refusal of every kind of malformed payload."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import msgpack
import numpy as np
import pytest

from gcf_mesh.messages import (
    MESSAGE_TYPES,
    SCHEMA_VERSION,
    BodyPose,
    Control,
    FormationAnswer,
    FormationRequest,
    JoinRequest,
    LinkReport,
    Message,
    PlantPose,
    Progress,
    RobotState,
    Roster,
    VelocityCommand,
    WireError,
    decode,
    encode,
)

STATE = RobotState(
    robot_id=3,
    seq=41,
    tick=40,
    stamp=2.0,
    wall=1_700_000_000.123456,
    pose=(1.5, -0.25, 0.785),
    formation=(0.1, 0.3, -0.02),
    slot=(-1.0, 0.5),
    inputs=(0.5, -0.1),
    reference=(1.0, 2.0),
    stale_neighbours=1,
)
CMD = VelocityCommand(robot_id=3, seq=7, tick=40, stamp=2.0, wall=1.7e9, v=0.2, omega=-0.1)
POSE = PlantPose(robot_id=12, seq=0, tick=0, stamp=0.0, wall=1.7e9, pose=(0.0, 0.0, -3.14))
CONTROL = Control(command="start", stamp=0.0, wall=1.7e9)
PROGRESS = Progress(tick=1234, wall=1.7e9)
REPORT = LinkReport(
    node="robot_3",
    wall=1.7e9,
    links={
        "robot/1->robot/3": {
            "sent": 10,
            "delivered": 9,
            "dropped": 1,
            "delay_sum": 0.45,
            "delay_sq_sum": 0.03,
            "delay_max": 0.07,
        },
        "robot/2->robot/3": {
            "sent": 0,
            "delivered": 0,
            "dropped": 0,
            "delay_sum": 0.0,
            "delay_sq_sum": 0.0,
            "delay_max": 0.0,
        },
    },
    malformed=2,
    ticks=10,
    missed=1,
    skipped=0,
)
JOIN = JoinRequest(
    nonce="host-12-0a1b2c3d",
    wall=1.7e9,
    started=1.7e9 - 2.0,
    want={"id": 7, "group": "left", "slot": [-1.0, 2.0], "v_max": 1.5},
)
ROSTER = Roster(
    version=3,
    effective_tick=120,
    start_wall=1.7e9,
    time_scale=2.0,
    scenario="name: demo\n",
    members={
        "robots": [[1, "all", [0.0, 0.0], [0.0, 0.0, 0.0], 1.0, 0.2]],
        "groups": [["all", 1, "", 1.5]],
    },
    replies={"host-12-0a1b2c3d": 7, "host-13-ffff": "the run is full"},
)
ALL: list[Message] = [STATE, CMD, POSE, CONTROL, PROGRESS, REPORT, JOIN, ROSTER]


def _raw(msg: Message, **changes: Any) -> dict[str, Any]:
    """The msgpack map of a valid message, with some entries changed (or removed: DROP)."""
    payload: dict[str, Any] = msgpack.unpackb(encode(msg))
    for key, value in changes.items():
        if value is DROP:
            del payload[key]
        else:
            payload[key] = value
    return payload


DROP = object()


def _pack(obj: object) -> bytes:
    data: bytes = msgpack.packb(obj, use_bin_type=True)
    return data


# --- Round trips ----------------------------------------------------------------------------


@pytest.mark.parametrize("msg", ALL, ids=lambda m: type(m).__name__)
def test_round_trip(msg: Message) -> None:
    decoded = decode(encode(msg))
    assert decoded == msg
    assert type(decoded) is type(msg)
    assert decode(encode(msg), type(msg)) == msg


def test_wire_layout() -> None:
    # VelocityCommand.v would collide with the version key "v", so it travels as "vel".
    assert msgpack.unpackb(encode(CMD)) == {
        "v": SCHEMA_VERSION,
        "t": "cmd",
        "robot_id": 3,
        "seq": 7,
        "tick": 40,
        "stamp": 2.0,
        "wall": 1.7e9,
        "vel": 0.2,
        "omega": -0.1,
    }


def test_tuples_travel_as_arrays_and_come_back_as_tuples() -> None:
    payload = msgpack.unpackb(encode(STATE))
    assert payload["pose"] == [1.5, -0.25, 0.785]
    decoded = decode(encode(STATE))
    assert isinstance(decoded, RobotState)
    assert decoded.pose == STATE.pose
    assert isinstance(decoded.pose, tuple)


def test_ints_are_accepted_where_floats_are_expected() -> None:
    decoded = decode(_pack(_raw(STATE, stamp=2, pose=[1, 2, 3])), RobotState)
    assert decoded.stamp == 2.0
    assert type(decoded.stamp) is float
    assert decoded.pose == (1.0, 2.0, 3.0)
    assert all(type(x) is float for x in decoded.pose)


def test_message_types_table() -> None:
    assert dict(MESSAGE_TYPES) == {
        "state": RobotState,
        "cmd": VelocityCommand,
        "pose": PlantPose,
        "body": BodyPose,
        "control": Control,
        "progress": Progress,
        "links": LinkReport,
        "join": JoinRequest,
        "roster": Roster,
        "formation": FormationRequest,
        "formation_answer": FormationAnswer,
    }


def test_constructor_normalises_numpy_and_int_values() -> None:
    xy = np.array([1.0, 2.0, 0.5])
    msg = PlantPose(
        robot_id=np.int64(2),  # type: ignore[arg-type]
        seq=0,
        tick=np.int32(5),  # type: ignore[arg-type]
        stamp=np.float64(0.25),
        wall=1,
        pose=tuple(xy),
    )
    assert type(msg.robot_id) is int
    assert type(msg.tick) is int
    assert type(msg.wall) is float
    assert all(type(x) is float for x in msg.pose)
    assert decode(encode(msg)) == msg


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"robot_id": 0}, "robot_id"),
        ({"seq": -1}, "seq"),
        ({"tick": True}, "tick"),
        ({"stamp": math.nan}, "stamp"),
        ({"wall": math.inf}, "wall"),
        ({"pose": (1.0, 2.0)}, "pose"),
        ({"pose": (1.0, 2.0, "x")}, r"pose\[2\]"),
    ],
)
def test_constructor_validates(kwargs: dict[str, Any], field: str) -> None:
    base: dict[str, Any] = {
        "robot_id": 1,
        "seq": 0,
        "tick": 0,
        "stamp": 0.0,
        "wall": 0.0,
        "pose": (0.0, 0.0, 0.0),
    }
    with pytest.raises(ValueError, match=field):
        PlantPose(**{**base, **kwargs})


def test_control_command_is_checked() -> None:
    with pytest.raises(ValueError, match="command"):
        Control(command="pause", stamp=0.0, wall=0.0)  # type: ignore[arg-type]


def test_encode_refuses_non_messages() -> None:
    with pytest.raises(ValueError, match="msg"):
        encode({"t": "state"})  # type: ignore[arg-type]


def test_wire_error_is_a_value_error() -> None:
    assert issubclass(WireError, ValueError)


# --- Malformed payloads ---------------------------------------------------------------------


def _deeply_nested(depth: int) -> bytes:
    # fixarray of one element, nested: msgpack's own stack limit must turn into a WireError.
    return b"\x91" * depth + b"\xc0"


MALFORMED: dict[str, tuple[bytes, str]] = {
    "empty": (b"", "msgpack"),
    "random bytes": (bytes(range(256)), "msgpack"),
    "reserved byte 0xc1": (b"\xc1", "msgpack"),
    "truncated": (encode(STATE)[:-5], "msgpack"),
    "trailing garbage": (encode(STATE) + b"\x00", "msgpack"),
    "array length lie": (b"\xdd\xff\xff\xff\xff", "msgpack"),
    "invalid utf-8 string": (b"\x81\xa1v\xa2\xff\xfe", "msgpack"),
    "int map key": (_pack({1: 2}), "msgpack"),
    "list instead of map": (_pack(list(_raw(STATE).values())), "map"),
    "scalar": (_pack(42), "map"),
    "nil": (_pack(None), "map"),
    "missing version": (_pack(_raw(CONTROL, v=DROP)), "version"),
    "wrong version": (_pack(_raw(CONTROL, v=2)), "version"),
    "version as string": (_pack(_raw(CONTROL, v="1")), "version"),
    "version as bool": (_pack(_raw(CONTROL, v=True)), "version"),
    "missing type tag": (_pack(_raw(CONTROL, t=DROP)), "type"),
    "unknown type tag": (_pack(_raw(CONTROL, t="teleport")), "type"),
    "type tag not a string": (_pack(_raw(CONTROL, t=["state"])), "type"),
    "missing field": (_pack(_raw(STATE, slot=DROP)), "slot"),
    "extra field": (_pack(_raw(STATE, colour="red")), "colour"),
    "bytes field name": (_pack(_raw(CONTROL) | {b"x": 1}), "unknown"),
    "nan": (_pack(_raw(STATE, stamp=math.nan)), "stamp"),
    "inf": (_pack(_raw(CMD, vel=math.inf)), "vel"),
    # A sender that wrote VelocityCommand.v under its Python name overwrote the version.
    "field under its python name": (_pack({**_raw(CMD, vel=DROP), "v": 0.2}), "version"),
    "-inf omega": (_pack(_raw(CMD, omega=-math.inf)), "omega"),
    "nan inside pose": (_pack(_raw(POSE, pose=[0.0, math.nan, 0.0])), r"pose\[1\]"),
    "string where float": (_pack(_raw(CMD, omega="fast")), "omega"),
    "nil where float": (_pack(_raw(CMD, wall=None)), "wall"),
    "bool where int": (_pack(_raw(STATE, seq=True)), "seq"),
    "float where int": (_pack(_raw(STATE, tick=3.0)), "tick"),
    "bool where float": (_pack(_raw(STATE, wall=False)), "wall"),
    "pose of length 2": (_pack(_raw(STATE, pose=[1.0, 2.0])), "pose"),
    "slot of length 3": (_pack(_raw(STATE, slot=[1.0, 2.0, 3.0])), "slot"),
    "pose as map": (_pack(_raw(POSE, pose={"x": 1.0})), "pose"),
    "negative robot id": (_pack(_raw(STATE, robot_id=-3)), "robot_id"),
    "zero robot id": (_pack(_raw(CMD, robot_id=0)), "robot_id"),
    "negative seq": (_pack(_raw(CMD, seq=-1)), "seq"),
    "negative tick": (_pack(_raw(POSE, tick=-100)), "tick"),
    "negative stale count": (_pack(_raw(STATE, stale_neighbours=-1)), "stale_neighbours"),
    "unknown control command": (_pack(_raw(CONTROL, command="pause")), "command"),
    "empty node name": (_pack(_raw(REPORT, node="")), "node"),
    "links not a map": (_pack(_raw(REPORT, links=[1, 2])), "links"),
    "links row not a map": (_pack(_raw(REPORT, links={"robot/1->plant": 3})), "links"),
    "links value a string": (_pack(_raw(REPORT, links={"robot/1->plant": {"sent": "x"}})), "links"),
    "links row missing stats": (
        _pack(_raw(REPORT, links={"robot/1->plant": {"sent": 1}})),
        "links",
    ),
    "links value nan": (
        _pack(_raw(REPORT, links={"robot/1->plant": {"delay_sum": math.nan}})),
        "links",
    ),
    "links value bool": (_pack(_raw(REPORT, links={"robot/1->plant": {"sent": True}})), "links"),
    "binary where string": (_pack(_raw(REPORT, node=b"robot_3")), "node"),
    "ext type where float": (_pack(_raw(CMD, omega=msgpack.ExtType(5, b"abc"))), "omega"),
    "timestamp ext where float": (
        _pack(_raw(CMD, stamp=msgpack.Timestamp(1, 0))),
        "stamp",
    ),
    "huge nested structure": (_deeply_nested(100_000), "msgpack"),
    "huge nested field": (
        _pack(_raw(REPORT, links={"robot/1->plant": {"b": [[[[[[[[[[[1]]]]]]]]]]]}})),
        "links",
    ),
    "huge map": (_pack({**_raw(CONTROL), **{f"k{i}": i for i in range(50_000)}}), "unknown"),
    "big negative int id": (_pack(_raw(CMD, robot_id=-(2**63))), "robot_id"),
    # Bounds (gcf_mesh.limits and the wire's own): finite is not enough.
    "huge speed": (_pack(_raw(CMD, vel=1.7e308)), "vel"),
    "speed just over MAX_SPEED": (_pack(_raw(CMD, vel=-100.0001)), "vel"),
    "turn rate over MAX_TURN_RATE": (_pack(_raw(CMD, omega=101)), "omega"),
    "far-future command tick": (_pack(_raw(CMD, tick=2**40)), "tick"),
    "command tick -1": (_pack(_raw(CMD, tick=-1)), "tick"),
    "far-future state tick": (_pack(_raw(STATE, tick=2**40)), "tick"),
    "far-future pose tick": (_pack(_raw(POSE, tick=2**31)), "tick"),
    "far-future progress tick": (_pack(_raw(PROGRESS, tick=2**31)), "tick"),
    "negative progress tick": (_pack(_raw(PROGRESS, tick=-1)), "tick"),
    "progress tick as float": (_pack(_raw(PROGRESS, tick=12.0)), "tick"),
    "stamp beyond MAX_STAMP": (_pack(_raw(POSE, stamp=-1.1e9)), "stamp"),
    "coordinate beyond MAX_COORDINATE": (_pack(_raw(POSE, pose=[1e6 + 1, 0.0, 0.0])), r"pose\[0\]"),
    "angle beyond MAX_ANGLE": (_pack(_raw(STATE, pose=[0.0, 0.0, 2e6])), r"pose\[2\]"),
    "reference beyond the bounds": (_pack(_raw(STATE, reference=[0.0, -1e7])), "reference"),
    "formation speed too high": (_pack(_raw(STATE, formation=[0.0, 1e3, 0.0])), "formation"),
    "inputs turn rate too high": (_pack(_raw(STATE, inputs=[0.0, -1e3])), "inputs"),
    "slot beyond the bounds": (_pack(_raw(STATE, slot=[1e300, 0.0])), "slot"),
    "state tick below -1": (_pack(_raw(STATE, tick=-2)), "tick"),
    "negative wall": (_pack(_raw(CMD, wall=-1.0)), "wall"),
    "wall after 2106": (_pack(_raw(CONTROL, wall=2.0**33)), "wall"),
    "seq beyond MAX_COUNT": (_pack(_raw(CMD, seq=2**60)), "seq"),
    "stale count beyond any robot count": (_pack(_raw(STATE, stale_neighbours=2**40)), "stale"),
    "node name with a slash": (_pack(_raw(REPORT, node="robot/3")), "node"),
    "node name too long": (_pack(_raw(REPORT, node="r" * 65)), "node"),
    "link name made up": (
        _pack(_raw(REPORT, links={"a->b": REPORT.links["robot/1->robot/3"]})),
        "links",
    ),
    "link id out of range": (
        _pack(_raw(REPORT, links={"robot/9999999999->plant": REPORT.links["robot/1->robot/3"]})),
        "links",
    ),
    "too many links": (
        _pack(
            _raw(
                REPORT,
                links={
                    f"robot/{i}->plant": REPORT.links["robot/2->robot/3"] for i in range(1, 4098)
                },
            )
        ),
        "links",
    ),
    "delays inconsistent": (
        _pack(
            _raw(
                REPORT,
                links={"robot/1->plant": {**REPORT.links["robot/1->robot/3"], "delay_max": 0.01}},
            )
        ),
        "delay_sum",
    ),
    "counter beyond MAX_COUNT": (_pack(_raw(REPORT, malformed=2**64 - 1)), "malformed"),
    "out_of_window negative": (_pack(_raw(REPORT, out_of_window=-1)), "out_of_window"),
    "nonce with a wildcard": (_pack(_raw(JOIN, nonce="a/*")), "nonce"),
    "want with too many keys": (_pack(_raw(JOIN, want={f"k{i}": 1 for i in range(9)})), "want"),
    "want nested": (_pack(_raw(JOIN, want={"slot": [[1.0, 2.0]]})), "want"),
    "want with nan": (_pack(_raw(JOIN, want={"v_max": math.nan})), "want"),
    "want with a long name": (_pack(_raw(JOIN, want={"group": "g" * 65})), "want"),
    "want with bytes": (_pack(_raw(JOIN, want={"group": b"g"})), "want"),
    "join started before 1970": (_pack(_raw(JOIN, started=-5.0)), "started"),
    "roster version beyond MAX_COUNT": (_pack(_raw(ROSTER, version=2**62)), "version"),
    "roster effective tick far ahead": (
        _pack(_raw(ROSTER, effective_tick=2**40)),
        "effective_tick",
    ),
    "roster time scale 0": (_pack(_raw(ROSTER, time_scale=0.0)), "time_scale"),
    "roster time scale 1e9": (_pack(_raw(ROSTER, time_scale=1e9)), "time_scale"),
    "roster scenario too long": (_pack(_raw(ROSTER, scenario="#" * 1_000_001)), "scenario"),
    "roster scenario empty": (_pack(_raw(ROSTER, scenario="")), "scenario"),
    "roster members too many": (
        _pack(_raw(ROSTER, members={"robots": [[i, "a"] for i in range(12_000)]})),
        "members",
    ),
    "roster members nested deep": (_pack(_raw(ROSTER, members={"robots": [[[[[1]]]]]})), "members"),
    "roster members long name": (_pack(_raw(ROSTER, members={"groups": [["g" * 65]]})), "members"),
    "roster members inf": (_pack(_raw(ROSTER, members={"robots": [[math.inf]]})), "members"),
    "roster replies too many": (
        _pack(_raw(ROSTER, replies={f"n{i}": 1 for i in range(257)})),
        "replies",
    ),
    "roster reply id 0": (_pack(_raw(ROSTER, replies={"n": 0})), "replies"),
    "roster reply a list": (_pack(_raw(ROSTER, replies={"n": [1]})), "replies"),
    "roster reason too long": (_pack(_raw(ROSTER, replies={"n": "x" * 1025})), "replies"),
    "roster reply key not a key chunk": (_pack(_raw(ROSTER, replies={"a b": 3})), "replies"),
    "payload over MAX_PAYLOAD": (b"\xc4" + b"\x00" * (4 * 2**20), "limit"),
}


@pytest.mark.parametrize("name", list(MALFORMED))
def test_malformed_payloads_raise_wire_error(name: str) -> None:
    data, match = MALFORMED[name]
    with pytest.raises(WireError, match=match):
        decode(data)


def test_biggest_msgpack_int_is_refused_by_its_bound_not_by_an_overflow() -> None:
    with pytest.raises(WireError, match="omega"):
        decode(_pack(_raw(CMD, omega=2**64 - 1)), VelocityCommand)
    assert decode(_pack(_raw(CMD, omega=-2)), VelocityCommand).omega == -2.0


def test_corpus_is_big_enough() -> None:
    assert len(MALFORMED) >= 15


@pytest.mark.parametrize(
    ("msg", "expected"),
    [(STATE, VelocityCommand), (CMD, RobotState), (POSE, RobotState), (CONTROL, LinkReport)],
)
def test_expected_type_mismatch(msg: Message, expected: type[Message]) -> None:
    with pytest.raises(WireError, match=f"expected a '{expected.TYPE}' message"):
        decode(encode(msg), expected)


@pytest.mark.parametrize("data", [bytearray(encode(STATE)), memoryview(encode(STATE))])
def test_decode_accepts_buffer_types(data: bytearray | memoryview) -> None:
    assert decode(data) == STATE


def test_decode_of_non_bytes_raises_wire_error() -> None:
    with pytest.raises(WireError):
        decode("not bytes")  # type: ignore[call-overload]


# --- Fuzzing --------------------------------------------------------------------------------


def _outcome(data: bytes) -> str:
    try:
        decode(data)
    except WireError:
        return "refused"
    return "decoded"


def test_fuzz_random_bytes() -> None:
    rng = np.random.default_rng(20240601)
    seen = set()
    for _ in range(2000):
        size = int(rng.integers(0, 200))
        seen.add(_outcome(rng.bytes(size)))  # anything but WireError fails the test
    assert "refused" in seen


def test_fuzz_mutated_valid_messages() -> None:
    # Random bytes almost never parse as a map, so also flip bytes of real messages: that
    # exercises the field checks rather than only the msgpack parser.
    rng = np.random.default_rng(7)
    seen = set()
    originals = [encode(m) for m in ALL]
    for i in range(2000):
        data = bytearray(originals[i % len(originals)])
        for _ in range(int(rng.integers(1, 4))):
            data[int(rng.integers(0, len(data)))] = int(rng.integers(0, 256))
        if rng.random() < 0.2:
            data = data[: int(rng.integers(0, len(data)))]
        seen.add(_outcome(bytes(data)))
    assert seen == {"refused", "decoded"}


# --- Bounds at construction, and compatible extension -----------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"v": 1.7e308}, "v"),
        ({"v": 100.5}, "v"),
        ({"omega": -1e3}, "omega"),
        ({"tick": 2**40}, "tick"),
        ({"tick": -1}, "tick"),
        ({"stamp": 2e9}, "stamp"),
        ({"wall": -0.5}, "wall"),
        ({"seq": 2**60}, "seq"),
    ],
)
def test_a_sender_cannot_build_what_receivers_refuse(kwargs: dict[str, Any], field: str) -> None:
    fields = {"robot_id": 3, "seq": 7, "tick": 40, "stamp": 2.0, "wall": 1.7e9, "v": 0.2}
    with pytest.raises(ValueError, match=field):
        VelocityCommand(**{**fields, "omega": 0.0, **kwargs})


def test_free_form_tables_are_normalised_as_decode_gives_them() -> None:
    # Lists in a roster's members or a join's wants become tuples at construction, so a
    # message built by its sender equals what its receivers decode.
    assert decode(encode(ROSTER)) == ROSTER
    assert ROSTER.members["robots"] == ((1, "all", (0.0, 0.0), (0.0, 0.0, 0.0), 1.0, 0.2),)
    assert decode(encode(JOIN)) == JOIN


def test_out_of_window_travels_only_when_not_zero() -> None:
    # Receivers that predate the field keep reading the reports of nodes that drop nothing.
    payload = msgpack.unpackb(encode(REPORT))
    assert "out_of_window" not in payload
    assert decode(_pack(payload), LinkReport).out_of_window == 0
    counted = dataclasses.replace(REPORT, out_of_window=5)
    assert msgpack.unpackb(encode(counted))["out_of_window"] == 5
    assert decode(encode(counted)) == counted


def test_the_largest_legitimate_roster_fits_the_wire() -> None:
    # MAX_ROBOTS members in as many groups, with a scenario of MAX_SCENARIO_BYTES, decodes.
    from gcf_mesh.limits import MAX_ROBOTS, MAX_SCENARIO_BYTES
    from gcf_mesh.messages import MAX_PAYLOAD

    big = Roster(
        version=2**40,
        effective_tick=2**31 - 1,
        start_wall=1.7e9,
        time_scale=100.0,
        scenario="#" * MAX_SCENARIO_BYTES,
        members={
            "robots": [
                [2**31 - 1 - i, "g" * 64, [1e6, -1e6], [1e6, -1e6, 3.14], 100.0, 100.0]
                for i in range(MAX_ROBOTS)
            ],
            "groups": [["g" * 64, 2**31 - 1 - i, "triangle", 1e6] for i in range(MAX_ROBOTS)],
        },
        replies={f"{'h' * 40}-{i}": "r" * 1024 for i in range(256)},
    )
    data = encode(big)
    assert len(data) <= MAX_PAYLOAD
    assert decode(data) == big


def test_link_reports_have_room_for_every_member_and_the_retired() -> None:
    from gcf_mesh.limits import MAX_ROBOTS
    from gcf_mesh.messages import MAX_LINKS
    from gcf_mesh.nodes.runtime import RETIRED_LINKS

    assert MAX_LINKS >= MAX_ROBOTS + RETIRED_LINKS + 1


def test_short_reason_fits_a_roster_reply() -> None:
    from gcf_mesh.messages import MAX_REASON, short_reason

    long = "no group 'x'; groups are " + ", ".join("g" * 64 for _ in range(1000))
    assert len(short_reason(long)) == MAX_REASON and short_reason(long).endswith("...")
    assert short_reason("the run is full") == "the run is full" and short_reason("")
    roster = dataclasses.replace(ROSTER, replies={"n": short_reason(long)})
    assert decode(encode(roster)) == roster
