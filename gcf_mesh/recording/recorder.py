"""The supervisor's MCAP recorder: every run to one file that Foxglove opens as it is.

Channels are JSON with ``jsonschema`` schemas (:mod:`gcf_mesh.recording.schemas`); topic names
follow ROS conventions (the README lists them all). Log time, and every message's
``timestamp``, is on the recording's :class:`~gcf_mesh.recording.logclock.LogClock`: a realtime
run's is the supervisor's wall clock when it received (or computed) the message, a lockstep
run's (and ``sim --record``'s) the simulated time of its tick; every message also carries the
run's simulation time ``t`` where it has one.

Crash safety: the open chunk is closed and the file flushed to the OS every
``flush_period`` seconds, so a SIGKILL loses at most that much; :meth:`Recorder.close`
writes the summary section (the index) on a normal end, SIGINT or SIGTERM.
"""

from __future__ import annotations

import json
import math
import subprocess
import time
from pathlib import Path
from typing import IO, Any

from mcap.data_stream import RecordBuilder
from mcap.writer import CompressionType, Writer

from gcf_mesh import __version__
from gcf_mesh.laws import formation
from gcf_mesh.measurement import TickRow
from gcf_mesh.messages import LinkReport, PlantPose, RobotState, VelocityCommand
from gcf_mesh.netem import LinkStats
from gcf_mesh.recording.live import LiveView
from gcf_mesh.recording.logclock import LogClock
from gcf_mesh.recording.schemas import (
    EVENT,
    FORMATION,
    FORMATION_ERROR,
    LINK_STATS,
    MEMBERSHIP,
    NODE_STATS,
    POSE_2D,
    ROBOT_STATE,
    SUMMARY,
    VELOCITY_COMMAND,
    EventSample,
    FormationSwitch,
    LinkSample,
    MembershipChange,
    Record,
    schema_bytes,
    to_time,
)
from gcf_mesh.scenario import RunSpec

__all__ = ["Recorder", "git_revision", "topology_edges"]

LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
SCENE_PERIOD = 0.1  # s of simulation between scene updates (the poses go out every tick) ...
SCENE_ENTITY_RATE = 200.0  # ... up to 20 robots; beyond, about this many entities a second


def git_revision() -> str:
    """The checkout's git revision, or ``"unknown"``."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
            cwd=Path(__file__).resolve().parent,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return out.stdout.strip() if out.returncode == 0 else "unknown"


def _ns(wall: float) -> int:
    return int(wall * 1e9)


def topology_edges(spec: RunSpec) -> list[tuple[int, int]]:
    """The topology's edges ``(heard, hearer)`` as robot ids."""
    return [(spec.ids[j], spec.ids[i]) for i, j in zip(*spec.adjacency.nonzero(), strict=True)]


class _PackedRecord:
    """A summary record kept as the bytes it will be written as.

    mcap's writer holds one ``ChunkIndex`` per chunk until :meth:`Writer.finish` writes the
    summary, each with a dict of every channel in the chunk: with a chunk a second and four
    channels a robot that is megabytes an hour (measured by ``tools/soak.py``). Its bytes
    are about a seventh of that; the file is the same, message indexes included (Foxglove's
    indexed reader needs them)."""

    __slots__ = ("data",)

    def __init__(self, record: Any) -> None:
        builder = RecordBuilder()
        record.write(builder)
        self.data: bytes = builder.end()  # type: ignore[no-untyped-call]

    def write(self, stream: RecordBuilder) -> None:
        stream.write(self.data)


def _quat_z(theta: float) -> dict[str, float]:
    return {"x": 0.0, "y": 0.0, "z": math.sin(theta / 2.0), "w": math.cos(theta / 2.0)}


def _num(x: float) -> str:
    """``x`` as JSON writes it (``repr``); refused if not finite, as ``json.dumps`` with
    ``allow_nan=False`` refuses it."""
    if not math.isfinite(x):
        raise ValueError(f"a recorded number must be finite, got {x!r}")
    return repr(x)


def _time_json(ns: int) -> str:
    """:func:`~gcf_mesh.recording.schemas.to_time` of ``ns`` [ns], as JSON."""
    sec, nsec = divmod(ns, 1_000_000_000)
    return f'{{"sec":{sec},"nsec":{nsec}}}'


def _quat_json(theta: float) -> str:
    """:func:`_quat_z` as JSON."""
    return f'{{"x":0.0,"y":0.0,"z":{math.sin(theta / 2.0)!r},"w":{math.cos(theta / 2.0)!r}}}'


def scene_period(robots: int) -> float:
    """Seconds of simulation between ``/scene`` updates for ``robots`` robots:
    :data:`SCENE_PERIOD`, longer for large teams so that the scene costs about
    :data:`SCENE_ENTITY_RATE` entities a second (``/tf`` moves the robots every tick, the
    scene only adds targets, labels and edges: a viewer needs it far less often)."""
    return max(SCENE_PERIOD, robots / SCENE_ENTITY_RATE)


class Recorder:
    """Writes one run to ``path`` (None: no file) and to ``live`` (a Foxglove live view,
    if given), its log times on ``clock`` (default :meth:`LogClock.for_run`: wall for a
    realtime run, simulated for lockstep); call :meth:`close` on every path out.

    Every method takes ``wall``, the wall time [s since the epoch] the message was received
    or computed: the log time on a wall clock, unused on a simulated one."""

    def __init__(
        self,
        path: Path | None,
        scenario: RunSpec,
        run: str,
        flush_period: float = 1.0,
        live: LiveView | None = None,
        clock: LogClock | None = None,
    ) -> None:
        self.path = path
        self.s = scenario
        self.clock = clock if clock is not None else LogClock.for_run(scenario)
        self.flush_period = flush_period
        self.live = live  # every message goes there too (gcf_mesh.recording.live)
        self._file: IO[bytes] | None = None
        self._w: Writer | None = None
        self._packed = 0  # chunk indexes packed so far
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self._last_flush = time.time()
        self._closed = False
        self._edges_of: tuple[RunSpec, list[tuple[int, int]]] = (scenario, topology_edges(scenario))
        if path is not None:
            self._open(path, run)

    def _open(self, path: Path, run: str) -> None:
        """Start the MCAP file: header, the scenario as an attachment, the run's metadata."""
        scenario = self.s
        path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(path, "wb")  # noqa: SIM115 - closed in close()
        self._w = Writer(self._file, compression=CompressionType.ZSTD)
        self._w.start(profile="", library=f"gcf-mesh/{__version__}")
        opened = time.time()
        now, logged = _ns(opened), self.clock.at(opened)
        name = Path(scenario.source).name
        if not name.endswith((".yaml", ".yml")):  # a scenario that was never a file
            name = f"{scenario.name}.yaml"
        self._w.add_attachment(
            create_time=now,
            log_time=logged,
            name=name,
            media_type="application/yaml",
            data=scenario.text.encode(),
        )
        planned = formation(scenario)
        metadata = {
            "run": run,
            "scenario": scenario.name,
            "seed": str(scenario.seed),
            "version": __version__,
            "git_revision": git_revision(),
            "clock": scenario.clock.mode,
            "law": scenario.law,
            "topology": planned.topology_mode if planned is not None else "ring",
            **scenario.controller.metadata(),
            **self.clock.metadata(),
        }
        self._w.add_metadata("gcf_mesh", metadata)

    # --- low level ---------------------------------------------------------------------------

    def _channel(self, w: Writer, topic: str, schema: str) -> int:
        ch = self._channels.get(topic)
        if ch is None:
            sid = self._schemas.get(schema)
            if sid is None:
                sid = w.register_schema(schema, "jsonschema", schema_bytes(schema))
                self._schemas[schema] = sid
            ch = w.register_channel(topic, "json", sid)
            self._channels[topic] = ch
        return ch

    def write(
        self,
        topic: str,
        schema: str,
        obj: dict[str, Any],
        log: int,
        publish_wall: float | None = None,
    ) -> None:
        """One JSON message on ``topic``, logged at ``log`` [ns, on :attr:`clock`]."""
        self.write_json(
            topic,
            schema,
            json.dumps(obj, separators=(",", ":"), allow_nan=False).encode(),
            log,
            publish_wall,
        )

    def write_record(
        self,
        topic: str,
        record: Record,
        source: Any,
        log: int,
        publish_wall: float | None = None,
    ) -> None:
        """One ``gcf_mesh.*`` record of ``source`` on ``topic``, as its declaration maps it,
        logged (and stamped) at ``log`` [ns]."""
        obj = record.build(source, to_time(log))
        self.write(topic, record.title, obj, log, publish_wall)

    def write_json(
        self,
        topic: str,
        schema: str,
        data: bytes,
        log: int,
        publish_wall: float | None = None,
    ) -> None:
        """One message on ``topic`` that is JSON already (the high-rate topics' fast path),
        logged at ``log`` [ns], to the file and the live view. Its publish time is the
        sender's ``publish_wall`` [s] on a wall clock, else the log time (a simulated
        clock's timeline has no wall times in it)."""
        if self._closed:
            return
        wall_clock = self.clock.kind == "wall"
        if self._w is not None:
            self._w.add_message(
                self._channel(self._w, topic, schema),
                log_time=log,
                data=data,
                publish_time=_ns(publish_wall) if publish_wall and wall_clock else log,
            )
        if self.live is not None:
            self.live.log(topic, schema, data, log)
        self.counts[topic] = self.counts.get(topic, 0) + 1
        self.flush_if_due()

    def flush_if_due(self) -> None:
        """Flush if ``flush_period`` has passed since the last flush."""
        if not self._closed and time.time() - self._last_flush >= self.flush_period:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk and hand the bytes to the OS (bounds what SIGKILL loses)."""
        self._last_flush = time.time()
        if self._w is None or self._file is None:
            return
        self._w.flush()  # type: ignore[no-untyped-call]
        self._file.flush()
        self._pack_chunk_indexes()

    def _pack_chunk_indexes(self) -> None:
        """Keep the writer's chunk indexes as bytes (see :class:`_PackedRecord`); the list
        is the writer's private one, so an mcap without it is simply left as it is."""
        indexes = getattr(self._w, "_Writer__chunk_indices", None)
        if not isinstance(indexes, list):
            return
        for n in range(self._packed, len(indexes)):
            indexes[n] = _PackedRecord(indexes[n])
        self._packed = len(indexes)

    def close(self) -> None:
        """Write the index and close (the live view too); idempotent."""
        if self._closed:
            return
        self._closed = True
        try:
            if self._w is not None and self._file is not None:
                self._w.finish()  # type: ignore[no-untyped-call]
                self._file.close()
        finally:
            if self.live is not None:
                self.live.close()

    # --- what the supervisor records ---------------------------------------------------------

    # The topics written for every message and every tick are formatted directly, not built
    # by their Record (schemas.py) for json.dumps (three times faster):
    # tests/unit/test_record_encoding.py checks the bytes equal json.dumps of Record.build, so
    # a field declared there and not here fails. Every number they carry is finite: the
    # wire's bounds guarantee it for messages, :func:`_num` checks the rest.

    def pose(self, msg: PlantPose, wall: float) -> None:
        x, y, th = msg.pose
        log = self.clock.of_tick(wall, msg.tick)
        self.write_json(
            f"/robot_{msg.robot_id}/pose",
            POSE_2D.title,
            (
                f'{{"timestamp":{_time_json(log)},"t":{msg.stamp!r},"tick":{msg.tick},'
                f'"robot_id":{msg.robot_id},"x":{x!r},"y":{y!r},"theta":{th!r}}}'
            ).encode(),
            log,
            msg.wall,
        )

    def state(self, msg: RobotState, wall: float) -> None:
        (x, y, th), (v, w), (rx, ry), (ft, fv, fw), (sx, sy) = (
            msg.pose,
            msg.inputs,
            msg.reference,
            msg.formation,
            msg.slot,
        )
        log = self.clock.of_tick(wall, msg.tick)
        self.write_json(
            f"/robot_{msg.robot_id}/state",
            ROBOT_STATE.title,
            (
                f'{{"timestamp":{_time_json(log)},"t":{msg.stamp!r},"tick":{msg.tick},'
                f'"robot_id":{msg.robot_id},"pose":{{"x":{x!r},"y":{y!r},"theta":{th!r}}},'
                f'"inputs":{{"v":{v!r},"omega":{w!r}}},"reference":{{"x":{rx!r},"y":{ry!r}}},'
                f'"formation":{{"theta":{ft!r},"v":{fv!r},"omega":{fw!r}}},'
                f'"slot":{{"x":{sx!r},"y":{sy!r}}},"stale_neighbours":{msg.stale_neighbours},'
                f'"path_index":{msg.path_index}}}'
            ).encode(),
            log,
            msg.wall,
        )

    def cmd(self, msg: VelocityCommand, wall: float) -> None:
        log = self.clock.of_tick(wall, msg.tick)
        self.write_json(
            f"/robot_{msg.robot_id}/cmd",
            VELOCITY_COMMAND.title,
            (
                f'{{"timestamp":{_time_json(log)},"t":{msg.stamp!r},"tick":{msg.tick},'
                f'"robot_id":{msg.robot_id},"v":{msg.v!r},"omega":{msg.omega!r}}}'
            ).encode(),
            log,
            msg.wall,
        )

    def tick(self, row: TickRow, wall: float) -> None:
        """``e_f`` and ``V`` of every follower, ``/tf``, and ``/scene`` every
        :func:`scene_period` of simulation."""
        log = self.clock.of_tick(wall, row.tick)
        stamp = _time_json(log)
        tolerance = self.s.tolerance
        for m, rid in enumerate(row.followers):
            e = float(row.e_f[m])
            self.write_json(
                f"/robot_{rid}/e_f",
                FORMATION_ERROR.title,
                (
                    f'{{"timestamp":{stamp},"t":{row.t!r},"tick":{row.tick},"robot_id":{rid},'
                    f'"e_f":{_num(e)},"abs_e_f":{_num(abs(e))},'
                    f'"lyapunov":{_num(float(row.lyapunov[m]))},'
                    f'"converged":{"true" if abs(e) < tolerance else "false"}}}'
                ).encode(),
                log,
            )
        poses = row.poses
        transforms = ",".join(
            f'{{"timestamp":{stamp},"parent_frame_id":"world","child_frame_id":"robot_{rid}",'
            f'"translation":{{"x":{_num(float(poses[0, n]))},"y":{_num(float(poses[1, n]))},'
            f'"z":0.0}},"rotation":{_quat_json(float(poses[2, n]))}}}'
            for n, rid in enumerate(row.ids)  # the membership of this tick
        )
        self.write_json(
            "/tf", "foxglove.FrameTransforms", f'{{"transforms":[{transforms}]}}'.encode(), log
        )
        every = max(1, round(scene_period(len(row.ids)) / self.s.dt))
        if row.tick % every == 0:
            self.write("/scene", "foxglove.SceneUpdate", self._scene(row, to_time(log)), log)

    def _edges(self, spec: RunSpec) -> list[tuple[int, int]]:
        if self._edges_of[0] is not spec:  # the membership changed: so did the topology
            self._edges_of = (spec, topology_edges(spec))
        return self._edges_of[1]

    def _scene(self, row: TickRow, stamp: dict[str, int]) -> dict[str, Any]:
        ids = row.ids
        targets = row.targets.T
        pos = {rid: (float(row.poses[0, n]), float(row.poses[1, n])) for n, rid in enumerate(ids)}
        life = {"sec": 0, "nsec": 0}
        entities = []
        for n, rid in enumerate(ids):
            x, y = pos[rid]
            th = float(row.poses[2, n])
            pose = {"position": {"x": x, "y": y, "z": 0.0}, "orientation": _quat_z(th)}
            colour = (
                {"r": 0.9, "g": 0.3, "b": 0.1, "a": 1.0}
                if rid == row.leader
                else {"r": 0.1, "g": 0.5, "b": 0.9, "a": 1.0}
            )
            tx, ty = (float(v) for v in targets[n])
            entities.append(
                {
                    "timestamp": stamp,
                    "frame_id": "world",
                    "id": f"robot_{rid}",
                    "lifetime": life,
                    "frame_locked": False,
                    "metadata": [{"key": "robot_id", "value": str(rid)}],
                    "arrows": [
                        {
                            "pose": pose,
                            "shaft_length": 0.5,
                            "shaft_diameter": 0.06,
                            "head_length": 0.2,
                            "head_diameter": 0.15,
                            "color": colour,
                        }
                    ],
                    "cubes": [],
                    "cylinders": [],
                    "lines": [],
                    "triangles": [],
                    "models": [],
                    "spheres": [
                        {"pose": pose, "size": {"x": 0.3, "y": 0.3, "z": 0.3}, "color": colour},
                        {
                            "pose": {
                                "position": {"x": tx, "y": ty, "z": 0.0},
                                "orientation": _quat_z(0.0),
                            },
                            "size": {"x": 0.2, "y": 0.2, "z": 0.05},
                            "color": {"r": 0.2, "g": 0.8, "b": 0.2, "a": 0.5},
                        },
                    ],
                    "texts": [
                        {
                            "pose": pose,
                            "billboard": True,
                            "font_size": 14.0,
                            "scale_invariant": True,
                            "color": colour,
                            "text": str(rid),
                        }
                    ],
                }
            )
        edges = [
            {"x": c, "y": d, "z": 0.0}
            for j, i in self._edges(row.spec)
            for c, d in (pos[j], pos[i])
        ]
        entities.append(
            {
                "timestamp": stamp,
                "frame_id": "world",
                "id": "topology",
                "lifetime": life,
                "frame_locked": False,
                "metadata": [],
                "arrows": [],
                "cubes": [],
                "spheres": [],
                "cylinders": [],
                "triangles": [],
                "models": [],
                "texts": [],
                "lines": [
                    {
                        "type": 2,
                        "pose": {
                            "position": {"x": 0.0, "y": 0.0, "z": 0.0},
                            "orientation": _quat_z(0.0),
                        },
                        "thickness": 0.02,
                        "scale_invariant": False,
                        "points": edges,
                        "color": {"r": 0.5, "g": 0.5, "b": 0.5, "a": 0.6},
                        "colors": [],
                        "indices": [],
                    }
                ],
            }
        )
        return {"deletions": [], "entities": entities}

    def link_report(self, report: LinkReport, wall: float) -> None:
        log = self.clock.at(wall)
        for name, raw in sorted(report.links.items()):
            sample = LinkSample(report.node, name, LinkStats.from_dict(raw))
            self.write_record("/links", LINK_STATS, sample, log, report.wall)
        self.write_record("/nodes", NODE_STATS, report, log, report.wall)

    def event(
        self,
        kind: str,
        wall: float,
        t: float | None = None,
        robot_id: int | None = None,
        detail: dict[str, Any] | None = None,
    ) -> None:
        # Unknown fields are left out, not null: Foxglove's schema reader has no null type.
        log = self.clock.at(wall, t)
        self.write_record("/events", EVENT, EventSample(kind, t, robot_id, detail), log)
        words = f"{kind}" + (f" robot {robot_id}" if robot_id is not None else "")
        self.log("warning" if "lost" in kind else "info", words, wall, t)

    def membership(
        self,
        kind: str,
        robot_id: int,
        tick: int,
        version: int,
        members: dict[str, Any],
        wall: float,
        group: str | None = None,
        slot: tuple[float, float] | None = None,
    ) -> None:
        """A join or leave on ``/membership``, with the whole membership from ``tick`` on
        (what ``gcf-mesh analyze`` replays)."""
        change = MembershipChange(kind, robot_id, tick, version, members, group, slot)
        t = tick * self.s.dt
        self.write_record("/membership", MEMBERSHIP, change, self.clock.at(wall, t))
        self.log("info", f"robot {robot_id} {'joined' if kind == 'join' else 'left'}", wall, t)

    def formation_switch(
        self,
        tick: int,
        group: str,
        source: str,
        version: int,
        formation: dict[str, Any],
        members: dict[str, Any],
        wall: float,
    ) -> None:
        """A formation switch on ``/formation``, with the whole membership from ``tick`` on
        (what ``gcf-mesh analyze`` replays and measures the re-forming of)."""
        switch = FormationSwitch(tick, group, source, version, formation, members)
        t = tick * self.s.dt  # a scheduled switch is logged at its tick, not when announced
        self.write_record("/formation", FORMATION, switch, self.clock.at(wall, t))
        self.log("info", f"formation of {group} switched at tick {tick} ({source})", wall, t)

    def log(self, level: str, message: str, wall: float, t: float | None = None) -> None:
        """One ``/rosout`` line, at simulation time ``t`` [s] when it has one (a simulated
        clock; None: the newest tick's)."""
        log = self.clock.at(wall, t)
        self.write(
            "/rosout",
            "foxglove.Log",
            {
                "timestamp": to_time(log),
                "level": LOG_LEVELS[level],
                "message": message,
                "name": "supervisor",
                "file": "",
                "line": 0,
            },
            log,
        )

    def summary(self, summary: dict[str, Any], wall: float) -> None:
        self.write_record("/gcf/summary", SUMMARY, summary, self.clock.at(wall))
