"""Properties of :func:`gcf_mesh.messages.decode` (hypothesis): whatever it is given it
returns a valid message or raises WireError, never anything else; every valid message
round-trips; what decodes is what the constructor accepts."""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import msgpack
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from gcf_mesh.limits import (
    MAX_ANGLE,
    MAX_COORDINATE,
    MAX_ROBOT_ID,
    MAX_SPEED,
    MAX_STAMP,
    MAX_TICK,
    MAX_TIME_SCALE,
    MAX_TURN_RATE,
    MIN_TIME_SCALE,
)
from gcf_mesh.messages import (
    MAX_COUNT,
    MAX_WALL,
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

# Every example is cheap; the machine running them may be busy (no deadline), and some
# strategies filter a lot on purpose.
PROPERTY = settings(
    max_examples=300,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)

# --- Valid messages ----------------------------------------------------------------------


def _real(bound: float) -> st.SearchStrategy[float]:
    return st.floats(min_value=-bound, max_value=bound, allow_nan=False, allow_infinity=False)


walls = st.floats(min_value=0.0, max_value=MAX_WALL, allow_nan=False)
stamps = _real(MAX_STAMP)
counts = st.integers(0, MAX_COUNT)
ids = st.integers(1, MAX_ROBOT_ID)
ticks = st.integers(0, MAX_TICK)
coords = _real(MAX_COORDINATE)
poses = st.tuples(coords, coords, _real(MAX_ANGLE))
points = st.tuples(coords, coords)
names = st.from_regex(r"[A-Za-z0-9_.\-]{1,64}", fullmatch=True)
ends = st.one_of(st.just("plant"), ids.map(lambda i: f"robot/{i}"))


@st.composite
def link_stats(draw: st.DrawFn) -> dict[str, float | int]:
    delivered, dropped = draw(st.integers(0, 10**6)), draw(st.integers(0, 10**6))
    top = draw(st.floats(0.0, 100.0)) if delivered else 0.0
    total = draw(st.floats(0.0, 1.0)) * delivered * top
    return {
        "sent": delivered + dropped,
        "delivered": delivered,
        "dropped": dropped,
        "delay_sum": total,
        "delay_sq_sum": total * top,
        "delay_max": top,
    }


# Free-form tables (a roster's members, a join request's wants): small and finite.
leaves = st.one_of(
    st.integers(-(2**63), 2**63), _real(1e300), st.text(max_size=20), st.booleans(), st.none()
)
small_tables = st.dictionaries(
    st.text(max_size=10), st.one_of(leaves, st.lists(leaves, max_size=3)), max_size=6
)

MESSAGES: dict[type[Message], st.SearchStrategy[Any]] = {
    RobotState: st.builds(
        RobotState,
        robot_id=ids,
        seq=counts,
        tick=st.integers(-1, MAX_TICK),
        stamp=stamps,
        wall=walls,
        pose=poses,
        inputs=st.tuples(_real(MAX_SPEED), _real(MAX_TURN_RATE)),
        reference=points,
        formation=st.tuples(_real(MAX_ANGLE), _real(MAX_SPEED), _real(MAX_TURN_RATE)),
        slot=points,
        stale_neighbours=st.integers(0, MAX_ROBOT_ID),
    ),
    VelocityCommand: st.builds(
        VelocityCommand,
        robot_id=ids,
        seq=counts,
        tick=ticks,
        stamp=stamps,
        wall=walls,
        v=_real(MAX_SPEED),
        omega=_real(MAX_TURN_RATE),
    ),
    PlantPose: st.builds(
        PlantPose, robot_id=ids, seq=counts, tick=ticks, stamp=stamps, wall=walls, pose=poses
    ),
    BodyPose: st.builds(
        BodyPose,
        robot_id=ids,
        seq=counts,
        tick=ticks,
        stamp=stamps,
        wall=walls,
        pose=poses,
        inputs=st.tuples(_real(MAX_SPEED), _real(MAX_TURN_RATE)),
    ),
    Control: st.builds(
        Control, command=st.sampled_from(["start", "stop"]), stamp=stamps, wall=walls
    ),
    Progress: st.builds(Progress, tick=ticks, wall=walls),
    LinkReport: st.builds(
        LinkReport,
        node=names,
        wall=walls,
        links=st.dictionaries(
            st.tuples(ends, ends).map(lambda e: f"{e[0]}->{e[1]}"), link_stats(), max_size=5
        ),
        malformed=counts,
        ticks=counts,
        missed=counts,
        skipped=counts,
        out_of_window=counts,
    ),
    JoinRequest: st.builds(
        JoinRequest,
        nonce=names,
        wall=walls,
        started=walls,
        want=st.dictionaries(
            st.sampled_from(["id", "group", "slot", "pose", "v_max", "omega_max"]),
            st.one_of(ids, st.text(max_size=20), st.lists(_real(1e6), max_size=3)),
        ),
    ),
    Roster: st.builds(
        Roster,
        version=counts,
        effective_tick=ticks,
        start_wall=walls,
        time_scale=st.floats(MIN_TIME_SCALE, MAX_TIME_SCALE),
        scenario=st.text(min_size=1, max_size=200),
        members=small_tables,
        replies=st.dictionaries(names, st.one_of(ids, st.text(min_size=1, max_size=80))),
    ),
    FormationRequest: st.builds(
        FormationRequest,
        nonce=names,
        wall=walls,
        group=st.text(min_size=1, max_size=20),
        formation=st.dictionaries(
            st.sampled_from(["shape", "spacing", "assign", "members", "offset"]),
            st.one_of(st.text(max_size=20), _real(1e6), st.lists(_real(1e6), max_size=3)),
        ),
    ),
    FormationAnswer: st.builds(
        FormationAnswer,
        nonce=names,
        wall=walls,
        accepted=st.booleans(),
        tick=ticks,
        reason=st.text(min_size=1, max_size=80),
    ),
}

valid_messages = st.one_of(*MESSAGES.values())


def test_every_message_type_has_a_strategy() -> None:
    assert set(MESSAGES) == set(MESSAGE_TYPES.values())


def _check_outcome(data: bytes) -> Message | None:
    """Decode ``data``: a valid message (what the constructor accepts, round-tripping), or
    None for a WireError; anything else fails the test."""
    try:
        msg = decode(data)
    except WireError:
        return None
    values = {f.name: getattr(msg, f.name) for f in dataclasses.fields(msg)}
    assert type(msg)(**values) == msg  # the constructor accepts what decode returned
    assert decode(encode(msg)) == msg
    for value in values.values():
        if isinstance(value, float):
            assert math.isfinite(value)
    return msg


# --- Properties ------------------------------------------------------------------------------


@PROPERTY
@given(valid_messages)
def test_every_valid_message_round_trips(msg: Message) -> None:
    decoded = decode(encode(msg), type(msg))
    assert decoded == msg and type(decoded) is type(msg)
    assert decode(encode(decoded)) == msg


@PROPERTY
@given(st.binary(max_size=600))
def test_any_bytes_decode_or_raise_wire_error(data: bytes) -> None:
    _check_outcome(data)


msgpack_values = st.recursive(
    st.one_of(
        st.none(),
        st.booleans(),
        st.integers(-(2**63), 2**64 - 1),
        st.floats(allow_nan=True, allow_infinity=True),
        st.text(max_size=30),
        st.binary(max_size=30),
    ),
    lambda inner: st.one_of(
        st.lists(inner, max_size=6),
        st.dictionaries(st.one_of(st.text(max_size=12), st.integers(-5, 5)), inner, max_size=6),
    ),
    max_leaves=30,
)


@PROPERTY
@given(msgpack_values)
def test_any_msgpack_value_decodes_or_raises_wire_error(value: object) -> None:
    _check_outcome(msgpack.packb(value, use_bin_type=True))


WIRE_KEYS = sorted(
    {
        "vel" if f.name == "v" else f.name
        for c in MESSAGE_TYPES.values()
        for f in dataclasses.fields(c)
    }
)


@PROPERTY
@given(
    st.sampled_from(sorted(MESSAGE_TYPES)),
    st.dictionaries(st.sampled_from(WIRE_KEYS), msgpack_values, max_size=12),
)
def test_any_map_with_an_envelope_decodes_or_raises_wire_error(
    tag: str, body: dict[str, object]
) -> None:
    # Maps that pass the envelope and reach the field checks with any values.
    _check_outcome(msgpack.packb({"v": SCHEMA_VERSION, "t": tag, **body}, use_bin_type=True))


# Values a hostile sender would put in a field.
hostile = st.one_of(
    msgpack_values,
    st.sampled_from(
        [
            math.nan,
            math.inf,
            -math.inf,
            1.7e308,
            -1.7e308,
            2**40,
            2**63,
            2**64 - 1,
            -(2**63),
            -1,
            -1.0,
            0,
            "",
            "x" * 5000,
            [],
            [math.nan, 0.0, 0.0],
            {},
            True,
        ]
    ),
)


@PROPERTY
@given(valid_messages, st.data())
def test_any_mutation_of_a_valid_message_decodes_or_raises_wire_error(
    msg: Message, data: st.DataObject
) -> None:
    payload: dict[str, Any] = msgpack.unpackb(encode(msg))
    key = data.draw(st.sampled_from([*sorted(payload), "extra"]))
    how = data.draw(st.sampled_from(["replace", "delete"]))
    if how == "delete":
        payload.pop(key, None)
    else:
        payload[key] = data.draw(hostile)
    _check_outcome(msgpack.packb(payload, use_bin_type=True))


@PROPERTY
@given(valid_messages, st.lists(st.tuples(st.integers(0, 10**6), st.integers(0, 255)), max_size=4))
def test_any_byte_flips_of_a_valid_message_decode_or_raise_wire_error(
    msg: Message, flips: list[tuple[int, int]]
) -> None:
    data = bytearray(encode(msg))
    for at, byte in flips:
        data[at % len(data)] = byte
    _check_outcome(bytes(data))


EXAMPLES: dict[type[Message], Message] = {
    RobotState: RobotState(
        robot_id=3,
        seq=1,
        tick=4,
        stamp=0.2,
        wall=1.7e9,
        pose=(1.0, 2.0, 0.5),
        inputs=(0.5, 0.1),
        reference=(1.0, 2.0),
        formation=(0.5, 1.0, 0.0),
        slot=(-1.0, 0.0),
        stale_neighbours=0,
    ),
    VelocityCommand: VelocityCommand(
        robot_id=3, seq=1, tick=4, stamp=0.2, wall=1.7e9, v=0.5, omega=0.1
    ),
    PlantPose: PlantPose(robot_id=3, seq=1, tick=4, stamp=0.2, wall=1.7e9, pose=(1.0, 2.0, 0.5)),
    LinkReport: LinkReport(
        node="plant", wall=1.7e9, links={}, malformed=0, ticks=1, missed=0, skipped=0
    ),
    JoinRequest: JoinRequest(nonce="host-1-ab", wall=1.7e9, started=1.7e9, want={"id": 4}),
    FormationRequest: FormationRequest(
        nonce="host-1-ab", wall=1.7e9, group="b", formation={"shape": "column", "spacing": 1.5}
    ),
    FormationAnswer: FormationAnswer(
        nonce="host-1-ab", wall=1.7e9, accepted=True, tick=310, reason="b switches at tick 310"
    ),
    Roster: Roster(
        version=1,
        effective_tick=10,
        start_wall=1.7e9,
        time_scale=1.0,
        scenario="name: x",
        members={},
        replies={},
    ),
}


@pytest.mark.parametrize(
    ("cls", "field", "value"),
    [
        (VelocityCommand, "vel", 1.7e308),
        (VelocityCommand, "tick", 2**40),
        (RobotState, "tick", 2**40),
        (PlantPose, "tick", 2**40),
        (PlantPose, "stamp", 1e10),
        (RobotState, "pose", [1e7, 0.0, 0.0]),
        (Roster, "effective_tick", 2**40),
        (Roster, "version", 2**60),
        (LinkReport, "malformed", 2**60),
        (JoinRequest, "wall", -1.0),
    ],
)
def test_the_forgeries_a_hostile_tester_sent_are_refused(
    cls: type[Message], field: str, value: object
) -> None:
    payload: dict[str, Any] = msgpack.unpackb(encode(EXAMPLES[cls]))
    payload[field] = value
    with pytest.raises(WireError, match=field):
        decode(msgpack.packb(payload, use_bin_type=True))


@given(st.data())
@PROPERTY
def test_decoded_numbers_are_inside_the_bounds(data: st.DataObject) -> None:
    # Bounds are checked, not clipped: a value just outside is refused, just inside kept.
    bound = data.draw(st.sampled_from([MAX_SPEED, MAX_TURN_RATE]))
    field = "vel" if bound == MAX_SPEED else "omega"
    cmd = VelocityCommand(robot_id=1, seq=0, tick=0, stamp=0.0, wall=0.0, v=0.0, omega=0.0)
    payload: dict[str, Any] = msgpack.unpackb(encode(cmd))
    inside = data.draw(_real(bound))
    payload[field] = inside
    assert decode(msgpack.packb(payload)) is not None
    outside = data.draw(st.floats(min_value=bound, exclude_min=True, allow_infinity=True))
    payload[field] = data.draw(st.sampled_from([outside, -outside]))
    assume(not math.isnan(payload[field]))
    with pytest.raises(WireError, match=field):
        decode(msgpack.packb(payload))
