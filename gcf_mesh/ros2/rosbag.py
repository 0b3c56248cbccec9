"""``gcf-mesh analyze RUN.mcap --rosbag2 DIR``: a recorded run as a rosbag2 of the bridge's
topics (MCAP storage, CDR), which ``ros2 bag play`` and ROS 2 tooling take.

Written with ``rosbags`` (pure Python, in the ``ros2`` extra), not rclpy: a bag can be made
on a machine without ROS 2. The messages are the live bridge's (:mod:`gcf_mesh.ros2.bridge`),
from the same conversion (:mod:`gcf_mesh.ros2.convert`): odometry from the recorded plant
poses with the twist of the command in force, ``/clock`` at each new pose tick, ``e_f`` and
the formation's markers from each tick the recording's replay measures
(:func:`~gcf_mesh.analysis.analyze.analyze_file`: the supervisor's own figures), and the
recorded events and membership changes as logs. Every timestamp is the run's time.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcf_mesh.errors import GcfMeshError
from gcf_mesh.measurement import TickRow
from gcf_mesh.recording.recorder import topology_edges
from gcf_mesh.ros2 import convert as cv

__all__ = ["ROSBAGS_MISSING", "BagMessage", "RosbagsUnavailable", "bag_messages", "write_rosbag2"]

ROSBAGS_MISSING = (
    "rosbags is not installed: pip install 'gcf-mesh[ros2]' (or pip install 'rosbags>=0.11,<0.12')"
)
"""The one line ``analyze --rosbag2`` prints when rosbags cannot be imported."""


class RosbagsUnavailable(GcfMeshError):
    """rosbags cannot be imported."""


@dataclass(frozen=True)
class BagMessage:
    """One message of the bag: its ``topic``, ROS 2 type (``nav_msgs/msg/Odometry``), run
    time ``t`` [s] (its timestamp) and fields (:mod:`gcf_mesh.ros2.convert`)."""

    topic: str
    msgtype: str
    t: float
    fields: dict[str, Any]


def bag_messages(
    path: str | os.PathLike[str], frame: str = cv.WORLD_FRAME, ns: str | None = None
) -> list[BagMessage]:
    """Every message of the bridge's topics for recording ``path``, in time order (ties in
    the order the bridge sends them: poses, then the tick's measurement, logs last); ``ns``
    defaults to the recorded run's namespace (:func:`~gcf_mesh.ros2.convert.namespace`).
    Raises ``ValueError`` for a file that is not a gcf-mesh recording."""
    from gcf_mesh.analysis.analyze import analyze_file

    rows: list[TickRow] = []
    analysis = analyze_file(Path(path), on_row=rows.append)
    rec, dt = analysis.rec, analysis.s.dt
    run = rec.metadata.get("gcf_mesh", {}).get("run") or Path(path).stem
    ns = cv.namespace(run) if ns is None else ns
    out: list[tuple[float, int, BagMessage]] = []

    def put(topic: str, msgtype: str, t: float, fields: dict[str, Any], rank: int) -> None:
        out.append((t, rank, BagMessage(topic, msgtype, t, fields)))

    # Odometry and /clock, pose by pose in tick order, as the bridge makes them.
    poses: list[dict[str, Any]] = []
    commands: dict[int, list[dict[str, Any]]] = {}
    for topic, msgs in rec.messages.items():
        if topic.startswith("/robot_") and topic.endswith("/pose"):
            poses += msgs
        elif topic.startswith("/robot_") and topic.endswith("/cmd"):
            for m in msgs:
                commands.setdefault(int(m["robot_id"]), []).append(m)
    poses.sort(key=lambda m: (int(m["tick"]), int(m["robot_id"])))
    for cmds in commands.values():
        cmds.sort(key=lambda m: int(m["tick"]))
    histories: dict[int, cv.CommandHistory] = {}
    taken: dict[int, int] = {}  # robot -> commands added to its history
    newest = -1.0
    for m in poses:
        rid, tick, t = int(m["robot_id"]), int(m["tick"]), float(m["t"])
        history = histories.setdefault(rid, cv.CommandHistory())
        cmds = commands.get(rid, [])
        n = taken.get(rid, 0)
        while n < len(cmds) and int(cmds[n]["tick"]) < tick:
            history.add(int(cmds[n]["tick"]), float(cmds[n]["v"]), float(cmds[n]["omega"]))
            n += 1
        taken[rid] = n
        if t > newest:
            newest = t
            put(cv.CLOCK, cv.CLOCK_TYPE, t, cv.clock(t), 0)
        odom = cv.odometry(t, rid, (m["x"], m["y"], m["theta"]), history.before(tick), frame)
        put(cv.robot_topic(ns, rid, "odom"), cv.ODOMETRY, t, odom, 1)
    for row in rows:
        for rid, e in zip(row.followers, row.e_f, strict=True):
            put(cv.robot_topic(ns, rid, "e_f"), cv.FLOAT64, row.t, cv.formation_error(e), 2)
        markers = cv.formation_markers(
            row.t, row.ids, row.poses, row.targets, row.leader, topology_edges(row.spec), frame
        )
        put(cv.markers_topic(ns), cv.MARKER_ARRAY, row.t, markers, 3)
    name = cv.logger_name(ns)
    for ev in rec.messages.get("/events", []):
        level, text = cv.event_line(str(ev["event"]), ev.get("robot_id"), ev.get("detail"))
        t = float(ev.get("t") or 0.0)
        put(cv.ROSOUT, cv.LOG_TYPE, t, cv.log(t, level, text, name), 4)
    for change in rec.messages.get("/membership", []):
        level, text = cv.membership_line(str(change["kind"]), int(change["robot_id"]))
        t = int(change["tick"]) * dt
        put(cv.ROSOUT, cv.LOG_TYPE, t, cv.log(t, level, text, name), 4)
    out.sort(key=lambda item: (cv.nanoseconds(item[0]), item[1]))
    return [item[2] for item in out]


def _typestore() -> Any:
    try:
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise RosbagsUnavailable(ROSBAGS_MISSING) from None
    return get_typestore(Stores.ROS2_JAZZY)


def _default(store: Any, desc: tuple[Any, Any]) -> Any:
    """The zero value of one field of a rosbags message definition."""
    import numpy as np
    from rosbags.interfaces import Nodetype

    kind, rest = desc
    if kind == Nodetype.BASE:
        name = rest[0]
        return "" if name == "string" else False if name == "bool" else 0
    if kind == Nodetype.NAME:
        return build(store, rest, {})
    sub, size = rest
    if kind == Nodetype.ARRAY and sub[0] == Nodetype.BASE:
        return np.zeros(size, dtype=_DTYPES.get(sub[1][0], "float64"))
    if kind == Nodetype.ARRAY:
        return [_default(store, sub) for _ in range(size)]
    if sub[0] == Nodetype.BASE:  # a sequence of numbers
        return np.zeros(0, dtype=_DTYPES.get(sub[1][0], "float64"))
    return []


_DTYPES = {
    "float64": "float64",
    "float32": "float32",
    "uint8": "uint8",
    "int8": "int8",
    "uint16": "uint16",
    "int16": "int16",
    "uint32": "uint32",
    "int32": "int32",
    "uint64": "uint64",
    "int64": "int64",
    "byte": "uint8",
    "char": "uint8",
}


_IDL_DEFAULTS = {"geometry_msgs/msg/Quaternion": {"w": 1.0}}
"""Defaults the message definitions give that are not zero (rclpy has them, rosbags not)."""


def build(store: Any, msgtype: str, fields: dict[str, Any]) -> Any:
    """A rosbags message of ``msgtype`` from ``fields`` (:mod:`gcf_mesh.ros2.convert`);
    every field not given is zero, empty or false."""
    import numpy as np
    from rosbags.interfaces import Nodetype

    _, defs = store.fielddefs[msgtype]
    values: dict[str, Any] = dict(_IDL_DEFAULTS.get(msgtype, {}))
    for name, desc in defs:
        if name not in fields:
            values.setdefault(name, _default(store, desc))
            continue
        value, (kind, rest) = fields[name], desc
        if kind == Nodetype.NAME:
            values[name] = build(store, rest, value)
        elif kind in (Nodetype.ARRAY, Nodetype.SEQUENCE):
            sub = rest[0]
            if sub[0] == Nodetype.NAME:
                values[name] = [build(store, sub[1], v) for v in value]
            else:
                values[name] = np.asarray(value, dtype=_DTYPES.get(sub[1][0], "float64"))
        else:
            values[name] = value
    return store.types[msgtype](**values)


def _messages(messages: list[BagMessage]) -> Iterator[tuple[str, str, int, Any]]:
    for m in messages:
        yield m.topic, m.msgtype, cv.nanoseconds(m.t), m.fields


def write_rosbag2(
    path: str | os.PathLike[str],
    out: str | os.PathLike[str],
    frame: str = cv.WORLD_FRAME,
    ns: str | None = None,
) -> dict[str, int]:
    """Write recording ``path`` as the rosbag2 folder ``out`` (which must not exist; MCAP
    storage, CDR, ROS 2 Jazzy's message definitions); returns the messages per topic.
    Raises :class:`RosbagsUnavailable`, ``FileExistsError`` or ``ValueError`` (not a
    recording)."""
    store = _typestore()
    from rosbags.rosbag2 import StoragePlugin, Writer

    target = Path(out)
    if target.exists():
        raise FileExistsError(f"{target}: exists (a rosbag2 is written to a new folder)")
    messages = bag_messages(path, frame, ns)
    counts: dict[str, int] = {}
    connections: dict[str, Any] = {}
    with Writer(target, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        for topic, msgtype, stamp, fields in _messages(messages):
            conn = connections.get(topic)
            if conn is None:
                conn = connections[topic] = writer.add_connection(topic, msgtype, typestore=store)
            writer.write(conn, stamp, store.serialize_cdr(build(store, msgtype, fields), msgtype))
            counts[topic] = counts.get(topic, 0) + 1
    return dict(sorted(counts.items()))
