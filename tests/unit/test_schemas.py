"""The recording's JSON Schemas: valid, Foxglove-readable, and strict where they are ours."""

from __future__ import annotations

import copy
import hashlib
import json
from typing import Any

import pytest

from gcf_mesh.recording.schemas import (
    FOXGLOVE_DIR,
    FOXGLOVE_MANIFEST,
    SCHEMAS,
    TIME,
    schema_bytes,
    to_time,
)

try:
    import jsonschema
except ImportError:  # pragma: no cover - depends on the environment
    jsonschema = None

needs_jsonschema = pytest.mark.skipif(
    jsonschema is None,
    reason="jsonschema is not installed; only these tests use it (pip install jsonschema)",
)

FOXGLOVE = ("foxglove.Log", "foxglove.FrameTransforms", "foxglove.SceneUpdate")
OURS = (
    "gcf_mesh.Pose2D",
    "gcf_mesh.RobotState",
    "gcf_mesh.VelocityCommand",
    "gcf_mesh.FormationError",
    "gcf_mesh.LinkStats",
    "gcf_mesh.NodeStats",
    "gcf_mesh.Event",
    "gcf_mesh.Summary",
    "gcf_mesh.Membership",
    "gcf_mesh.FormationSwitch",
)
OPTIONAL = {
    "gcf_mesh.Event": {"t", "robot_id"},
    "gcf_mesh.LinkStats": {"queued", "queue_dropped"},  # absent before receive capacities
    "gcf_mesh.Membership": {"group", "slot"},
    "gcf_mesh.NodeStats": {"out_of_window", "overflow", "final"},  # absent in older recordings
    "gcf_mesh.RobotState": {"path_index"},  # absent in recordings made before failover
}

TS = {"sec": 12, "nsec": 500_000_000}
POSE = {"position": {"x": 1.0, "y": 2.0, "z": 0.0}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}}
RED = {"r": 1.0, "g": 0.0, "b": 0.0, "a": 1.0}

VALID: dict[str, list[dict[str, Any]]] = {
    "foxglove.SceneUpdate": [
        {
            "deletions": [{"timestamp": TS, "type": 1, "id": ""}],
            "entities": [
                {
                    "timestamp": TS,
                    "frame_id": "world",
                    "id": "robot_1",
                    "lifetime": {"sec": 0, "nsec": 0},
                    "frame_locked": False,
                    "metadata": [{"key": "group", "value": "A"}],
                    "arrows": [
                        {
                            "pose": POSE,
                            "shaft_length": 0.3,
                            "shaft_diameter": 0.05,
                            "head_length": 0.1,
                            "head_diameter": 0.1,
                            "color": RED,
                        }
                    ],
                    "cubes": [],
                    "spheres": [
                        {"pose": POSE, "size": {"x": 0.2, "y": 0.2, "z": 0.2}, "color": RED}
                    ],
                    "cylinders": [],
                    "lines": [
                        {
                            "type": 0,
                            "pose": POSE,
                            "thickness": 0.02,
                            "scale_invariant": False,
                            "points": [{"x": 0, "y": 0, "z": 0}, {"x": 1.0, "y": 2.0, "z": 0}],
                            "color": RED,
                            "colors": [],
                            "indices": [],
                        }
                    ],
                    "triangles": [],
                    "texts": [
                        {
                            "pose": POSE,
                            "billboard": True,
                            "font_size": 14.0,
                            "scale_invariant": True,
                            "color": RED,
                            "text": "robot 1",
                        }
                    ],
                    "models": [],
                }
            ],
        },
    ],
    "foxglove.FrameTransforms": [
        {
            "transforms": [
                {
                    "timestamp": TS,
                    "parent_frame_id": "world",
                    "child_frame_id": f"robot_{i}",
                    "translation": {"x": float(i), "y": 0.5, "z": 0.0},
                    "rotation": {"x": 0.0, "y": 0.0, "z": 0.38268343, "w": 0.92387953},
                }
                for i in (1, 2)
            ]
        }
    ],
    "foxglove.Log": [
        {
            "timestamp": TS,
            "level": 3,
            "message": "robot 2 lost",
            "name": "supervisor",
            "file": "supervisor.py",
            "line": 114,
        }
    ],
    "gcf_mesh.Pose2D": [
        {"timestamp": TS, "t": 1.5, "tick": 15, "robot_id": 1, "x": 0.5, "y": -1.0, "theta": 0.1}
    ],
    "gcf_mesh.RobotState": [
        {
            "timestamp": TS,
            "t": 1.5,
            "tick": -1,
            "robot_id": 2,
            "pose": {"x": 0.5, "y": -1.0, "theta": 0.1},
            "inputs": {"v": 0.4, "omega": -0.2},
            "reference": {"x": 0.6, "y": -1.1},
            "formation": {"theta": 0.0, "v": 0.5, "omega": 0.0},
            "slot": {"x": -1.0, "y": 0.5},
            "stale_neighbours": 0,
        },
        {
            "timestamp": TS,
            "t": 20.0,
            "tick": 400,
            "robot_id": 1,
            "pose": {"x": 6.0, "y": 5.0, "theta": 1.5},
            "inputs": {"v": 1.0, "omega": 0.0},
            "reference": {"x": 6.0, "y": 5.0},
            "formation": {"theta": 1.5, "v": 1.0, "omega": 0.0},
            "slot": {"x": 0.0, "y": 0.0},
            "stale_neighbours": 0,
            "path_index": 1,
        },
    ],
    "gcf_mesh.VelocityCommand": [
        {"timestamp": TS, "t": 1.5, "tick": 15, "robot_id": 1, "v": 0.4, "omega": -0.2}
    ],
    "gcf_mesh.FormationError": [
        {
            "timestamp": TS,
            "t": 1.5,
            "tick": 15,
            "robot_id": 3,
            "e_f": -0.25,
            "abs_e_f": 0.25,
            "lyapunov": 0.031,
            "converged": False,
        }
    ],
    "gcf_mesh.LinkStats": [
        {
            "timestamp": TS,
            "node": "robot_1",
            "link": "1->2",
            "sent": 100,
            "delivered": 95,
            "dropped": 5,
            "loss_rate": 0.05,
            "mean_delay": 0.012,
            "max_delay": 0.05,
        }
    ],
    "gcf_mesh.NodeStats": [
        {"timestamp": TS, "node": "plant", "ticks": 1000, "missed": 2, "skipped": 1, "malformed": 0}
    ],
    "gcf_mesh.Event": [
        {"timestamp": TS, "event": "robot_lost", "t": 3.2, "robot_id": 2, "detail": {"x": [1]}},
        {"timestamp": TS, "event": "started", "detail": {}},  # t and robot_id unknown: absent
    ],
    "gcf_mesh.Summary": [
        {"timestamp": TS, "summary": {"converged": True, "convergence_time": 7.3, "events": []}}
    ],
    "gcf_mesh.Membership": [
        {
            "timestamp": TS,
            "robot_id": 4,
            "event": "join",
            "group": "B",
            "slot": {"x": -2.0, "y": 1.0},
            "tick": 120,
            "version": 1,
            "members": {"robots": [[1, "A", [0.0, 0.0], [0.0, 0.0, 0.0], 1.0, 0.2]], "groups": []},
        },
        {
            "timestamp": TS,
            "robot_id": 4,
            "event": "leave",
            "tick": 300,
            "version": 2,
            "members": {},
        },
    ],
    "gcf_mesh.FormationSwitch": [
        {
            "timestamp": TS,
            "tick": 300,
            "group": "leaders",
            "source": "schedule",
            "version": 0,
            "formation": {"shape": "column", "spacing": 4.5},
            "members": {"robots": [], "groups": []},
        }
    ],
}


def _changed(message: dict[str, Any], path: tuple[str | int, ...], value: Any) -> dict[str, Any]:
    """A deep copy of ``message`` with the item at ``path`` replaced (or deleted if ``...``)."""
    out = copy.deepcopy(message)
    target: Any = out
    for key in path[:-1]:
        target = target[key]
    if value is ...:
        del target[path[-1]]
    else:
        target[path[-1]] = value
    return out


SCENE = VALID["foxglove.SceneUpdate"][0]
TF = VALID["foxglove.FrameTransforms"][0]
LOG = VALID["foxglove.Log"][0]
STATE = VALID["gcf_mesh.RobotState"][0]
EVENT = VALID["gcf_mesh.Event"][0]
MEMBER = VALID["gcf_mesh.Membership"][0]

INVALID: list[tuple[str, str, dict[str, Any]]] = [
    # Foxglove's own: wrong types and out-of-range values.
    ("foxglove.SceneUpdate", "id not a string", _changed(SCENE, ("entities", 0, "id"), 1)),
    (
        "foxglove.SceneUpdate",
        "nsec >= 1e9",
        _changed(SCENE, ("entities", 0, "timestamp"), {"sec": 0, "nsec": 10**9}),
    ),
    (
        "foxglove.SceneUpdate",
        "unknown line type",
        _changed(SCENE, ("entities", 0, "lines", 0, "type"), 3),
    ),
    (
        "foxglove.SceneUpdate",
        "negative index",
        _changed(SCENE, ("entities", 0, "lines", 0, "indices"), [-1]),
    ),
    ("foxglove.SceneUpdate", "arrows not a list", _changed(SCENE, ("entities", 0, "arrows"), {})),
    (
        "foxglove.FrameTransforms",
        "x a string",
        _changed(TF, ("transforms", 0, "translation", "x"), "1"),
    ),
    ("foxglove.Log", "unknown level", _changed(LOG, ("level",), 6)),
    ("foxglove.Log", "negative line", _changed(LOG, ("line",), -1)),
    # Foxglove's own: the fields 2.x requires.
    ("foxglove.SceneUpdate", "empty", {}),
    ("foxglove.SceneUpdate", "no deletions", _changed(SCENE, ("deletions",), ...)),
    ("foxglove.SceneUpdate", "no models", _changed(SCENE, ("entities", 0, "models"), ...)),
    ("foxglove.SceneUpdate", "no lifetime", _changed(SCENE, ("entities", 0, "lifetime"), ...)),
    (
        "foxglove.SceneUpdate",
        "line without indices",
        _changed(SCENE, ("entities", 0, "lines", 0, "indices"), ...),
    ),
    (
        "foxglove.SceneUpdate",
        "text without billboard",
        _changed(SCENE, ("entities", 0, "texts", 0, "billboard"), ...),
    ),
    (
        "foxglove.SceneUpdate",
        "sphere without size.z",
        _changed(SCENE, ("entities", 0, "spheres", 0, "size", "z"), ...),
    ),
    (
        "foxglove.FrameTransforms",
        "no rotation",
        _changed(TF, ("transforms", 0, "rotation"), ...),
    ),
    (
        "foxglove.FrameTransforms",
        "no translation.z",
        _changed(TF, ("transforms", 0, "translation", "z"), ...),
    ),
    ("foxglove.Log", "no file", _changed(LOG, ("file",), ...)),
    ("foxglove.Log", "no line", _changed(LOG, ("line",), ...)),
    # Ours: missing fields.
    ("gcf_mesh.RobotState", "no timestamp", _changed(STATE, ("timestamp",), ...)),
    ("gcf_mesh.RobotState", "no slot.y", _changed(STATE, ("slot", "y"), ...)),
    ("gcf_mesh.RobotState", "no nsec", _changed(STATE, ("timestamp", "nsec"), ...)),
    ("gcf_mesh.Event", "no detail", _changed(EVENT, ("detail",), ...)),
    ("gcf_mesh.Pose2D", "no theta", _changed(VALID["gcf_mesh.Pose2D"][0], ("theta",), ...)),
    # Ours: extra fields, at the top and nested.
    ("gcf_mesh.RobotState", "extra field", _changed(STATE, ("seq",), 3)),
    ("gcf_mesh.RobotState", "extra nested field", _changed(STATE, ("pose", "z"), 0.0)),
    ("gcf_mesh.RobotState", "extra time field", _changed(STATE, ("timestamp", "ns"), 0)),
    ("gcf_mesh.Summary", "extra field", {"timestamp": TS, "summary": {}, "wall": 1.0}),
    # Ours: wrong types and values.
    ("gcf_mesh.RobotState", "tick a string", _changed(STATE, ("tick",), "15")),
    ("gcf_mesh.RobotState", "tick < -1", _changed(STATE, ("tick",), -2)),
    ("gcf_mesh.RobotState", "robot_id a bool", _changed(STATE, ("robot_id",), True)),
    ("gcf_mesh.RobotState", "robot_id 0", _changed(STATE, ("robot_id",), 0)),
    ("gcf_mesh.RobotState", "stale a float", _changed(STATE, ("stale_neighbours",), 0.5)),
    ("gcf_mesh.RobotState", "pose a list", _changed(STATE, ("pose",), [0.5, -1.0, 0.1])),
    (
        "gcf_mesh.FormationError",
        "converged an int",
        _changed(VALID["gcf_mesh.FormationError"][0], ("converged",), 1),
    ),
    (
        "gcf_mesh.FormationError",
        "negative |e_f|",
        _changed(VALID["gcf_mesh.FormationError"][0], ("abs_e_f",), -0.1),
    ),
    (
        "gcf_mesh.LinkStats",
        "negative count",
        _changed(VALID["gcf_mesh.LinkStats"][0], ("dropped",), -1),
    ),
    (
        "gcf_mesh.NodeStats",
        "ticks a float",
        _changed(VALID["gcf_mesh.NodeStats"][0], ("ticks",), 1.5),
    ),
    ("gcf_mesh.Event", "t null", _changed(EVENT, ("t",), None)),  # absent, not null
    ("gcf_mesh.Event", "detail a string", _changed(EVENT, ("detail",), "lost")),
    ("gcf_mesh.Summary", "summary a list", {"timestamp": TS, "summary": []}),
    ("gcf_mesh.Membership", "unknown event", _changed(MEMBER, ("event",), "move")),
    ("gcf_mesh.Membership", "slot null", _changed(MEMBER, ("slot",), None)),
    ("gcf_mesh.Membership", "group null", _changed(MEMBER, ("group",), None)),
    ("gcf_mesh.Membership", "slot without y", _changed(MEMBER, ("slot", "y"), ...)),
]


def _validator(name: str) -> Any:
    assert jsonschema is not None
    schema = SCHEMAS[name]
    cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
    return cls(schema)


def test_names() -> None:
    assert set(SCHEMAS) == {*FOXGLOVE, *OURS}
    assert all(schema["title"] == name for name, schema in SCHEMAS.items())
    assert set(VALID) == set(SCHEMAS)


def test_schemas_mapping_is_read_only() -> None:
    with pytest.raises(TypeError):
        SCHEMAS["x"] = {}  # type: ignore[index]


def test_the_foxglove_files_are_the_manifests() -> None:
    manifest = FOXGLOVE_MANIFEST
    assert manifest["package"] == "@foxglove/schemas"
    assert manifest["version"] == "2.1.0"
    assert manifest["integrity"].startswith("sha512-")
    listed = {*manifest["files"], "manifest.json"}
    assert {f.name for f in FOXGLOVE_DIR.iterdir() if f.is_file()} == listed
    for name, digest in manifest["files"].items():
        data = (FOXGLOVE_DIR / name).read_bytes()
        assert hashlib.sha256(data).hexdigest() == digest, f"{name} is not the file fetched"


@pytest.mark.parametrize("name", FOXGLOVE)
def test_foxglove_schemas_are_the_official_files(name: str) -> None:
    file = f"{name.removeprefix('foxglove.')}.json"
    data = (FOXGLOVE_DIR / file).read_text(encoding="utf-8")
    schema = json.loads(data)
    assert SCHEMAS[name] == schema
    assert schema["$comment"] == "Generated by https://github.com/foxglove/foxglove-sdk"
    # The form of Foxglove's own files: JSON.stringify(schema, null, 2) + "\n".
    assert data == json.dumps(schema, indent=2, ensure_ascii=False) + "\n"
    assert schema["required"], "Foxglove's 2.x schemas list their required fields"


@needs_jsonschema
@pytest.mark.parametrize("name", sorted(SCHEMAS))
def test_schema_is_valid_json_schema(name: str) -> None:
    schema = SCHEMAS[name]
    cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
    cls.check_schema(schema)
    # The keywords used mean the same in draft-07, which some readers assume.
    jsonschema.Draft7Validator.check_schema(schema)


def _foxglove_reads(schema: dict[str, Any], path: str) -> None:
    """Walk a schema as Foxglove Studio's JSON Schema reader does, failing where it throws.

    After ``parseJsonSchema`` in foxglove/studio ``packages/mcap-support/src/parseJsonSchema.ts``
    (commit 9abf66535509a1bc62df53a3508e627415a620e3).
    """
    assert schema.get("type") == "object", f'{path}: "type" must be "object"'
    assert isinstance(schema.get("properties"), dict), f'{path}: objects need "properties"'
    for field_name, field in schema["properties"].items():
        where = f"{path}.{field_name}"
        if isinstance(field.get("oneOf"), list):
            assert all(type(alt.get("const")) in (int, float) for alt in field["oneOf"]), (
                f"{where}: oneOf alternatives must have number values"
            )
            continue
        kind = field.get("type")
        if kind == "string":
            assert field.get("contentEncoding") in (None, "base64"), where
        elif kind == "object":
            _foxglove_reads(field, where)
        elif kind == "array":
            items = field["items"]
            if items.get("type") == "object":
                _foxglove_reads(items, where)
            elif items.get("type") == "string":
                assert "contentEncoding" not in items, where
            else:
                assert items.get("type") in ("boolean", "number", "integer"), where
        else:
            assert kind in ("boolean", "number", "integer"), f"{where}: unsupported type {kind!r}"


@pytest.mark.parametrize("name", sorted(SCHEMAS))
def test_foxglove_can_read_schema(name: str) -> None:
    _foxglove_reads(json.loads(schema_bytes(name)), name)


@pytest.mark.parametrize("name", OURS)
def test_our_schemas_are_closed(name: str) -> None:
    def walk(schema: dict[str, Any], optional: set[str]) -> None:
        assert schema["additionalProperties"] is False
        assert set(schema["required"]) == set(schema["properties"]) - optional
        for field in schema["properties"].values():
            assert field.get("description"), field
            if field.get("type") == "object" and field.get("properties"):
                walk(field, set())

    schema = SCHEMAS[name]
    assert schema["type"] == "object"
    assert schema["properties"]["timestamp"] == {**TIME}
    walk(schema, OPTIONAL.get(name, set()))


@needs_jsonschema
@pytest.mark.parametrize(
    ("name", "message"),
    [(name, message) for name, messages in VALID.items() for message in messages],
    ids=lambda x: x if isinstance(x, str) else "",
)
def test_example_messages_validate(name: str, message: dict[str, Any]) -> None:
    # They go to the file as JSON, which has no NaN.
    json.dumps(message, allow_nan=False)
    _validator(name).validate(message)


@needs_jsonschema
@pytest.mark.parametrize(
    ("name", "why", "message"), INVALID, ids=[f"{n}: {w}" for n, w, _ in INVALID]
)
def test_invalid_messages_are_rejected(name: str, why: str, message: dict[str, Any]) -> None:
    assert not _validator(name).is_valid(message), why


def test_schema_bytes() -> None:
    for name, schema in SCHEMAS.items():
        data = schema_bytes(name)
        assert json.loads(data) == schema
        assert (
            data == json.dumps(json.loads(data), separators=(",", ":"), ensure_ascii=False).encode()
        )
        assert schema_bytes(name) is data  # cached
    with pytest.raises(KeyError, match=r"foxglove\.Nope"):
        schema_bytes("foxglove.Nope")


def test_to_time() -> None:
    assert to_time(1_500_000_000) == {"sec": 1, "nsec": 500000000}
    assert to_time(0) == {"sec": 0, "nsec": 0}
    assert to_time(999_999_999) == {"sec": 0, "nsec": 999_999_999}
    assert to_time(1_700_000_000_123_456_789) == {"sec": 1_700_000_000, "nsec": 123_456_789}
    with pytest.raises(ValueError, match=">= 0"):
        to_time(-1)
    for bad in (1.5, "1", True):
        with pytest.raises(TypeError):
            to_time(bad)  # type: ignore[arg-type]


def test_to_time_accepts_numpy_ints() -> None:
    np = pytest.importorskip("numpy")
    stamp = to_time(np.int64(2_000_000_001))
    assert stamp == {"sec": 2, "nsec": 1}
    assert all(type(v) is int for v in stamp.values())


@needs_jsonschema
def test_to_time_matches_time_schema() -> None:
    check = jsonschema.Draft202012Validator(TIME)
    for ns in (0, 1, 999_999_999, 10**9, 1_700_000_000_123_456_789):
        check.validate(to_time(ns))
