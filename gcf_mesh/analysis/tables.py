"""Recordings as tidy tables, and as CSV files: what ``gcf_mesh.api.read_recording``
and ``gcf-mesh analyze --csv`` give (:mod:`gcf_mesh.api` is the notebook façade).

Tables
------
:meth:`RecordingView.table` returns a tidy table: a dict of equally long 1-D numpy arrays,
one row per message (``pandas.DataFrame(table)`` takes it as it is; pandas is not needed).
Columns, in this order: ``log_time`` [s] (Unix time: a realtime run's supervisor wall clock
at reception; a lockstep run's, and ``sim --record``'s, simulated time, tick ``k`` at
``origin + k * dt``; :attr:`RecordingView.log_clock` says which), ``t`` [s] (simulation
time) and ``tick`` where the messages have them, ``robot_id`` where the topic is a robot's,
then every other field, nested objects flattened with dots
(``pose.x``, ``inputs.v``, ``detail.robots``); a ``{"sec", "nsec"}`` time such as
``timestamp`` is one float [s]. A list inside a message (``members.robots``, a formation's
``parts``) is one cell of JSON text.

* Robot topics are read by family: ``table("pose")`` is every ``/robot_<id>/pose`` topic
  concatenated, robot by robot in id order, each in file order (``state``, ``cmd`` and
  ``e_f`` likewise); ``robot_id`` says whose row it is. ``table("/robot_3/pose")`` is one
  topic.
* Other topics by name without the slash: ``tf``, ``events``, ``rosout``, ``links``,
  ``nodes``, ``membership``, ``formation``, ``gcf_summary`` (``/gcf/summary``).
* ``/tf`` is exploded: one row per transform (``world`` -> ``robot_<id>``), ``robot_id``
  read from ``child_frame_id``.
* ``/scene`` is not a table (Foxglove drawing primitives; ``/tf`` and the poses hold the
  same positions): :meth:`RecordingView.messages` gives it raw.
* No NaN, ever: a field some rows lack (an event's ``detail``) is ``None`` in those rows
  (an ``object`` column); a column every row has is ``float64``, ``int64``, ``bool`` or
  ``object`` (text). A non-finite number (the recorder never writes one) is a
  :class:`~gcf_mesh.errors.RecordingError`.
* A topic of the README's list that the file holds no message of (no robot joined, so no
  ``membership``) is an empty table with the one column ``log_time``; an unknown name is a
  :class:`~gcf_mesh.errors.RecordingError` listing the tables there are.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from gcf_mesh.errors import RecordingError
from gcf_mesh.fields import printable
from gcf_mesh.recording.logclock import RecordedClock, log_clock_of
from gcf_mesh.recording.reader import Recording, check_recording
from gcf_mesh.recording.reader import read_recording as _read_recording

__all__ = [
    "KNOWN_TABLES",
    "RecordingView",
    "RobotArrays",
    "Table",
    "csv_cell",
    "read_recording",
    "write_csv",
]

Table = dict[str, npt.NDArray[Any]]
"""A tidy table: column name -> 1-D array, every column of the same length."""

ROBOT_FAMILIES = ("pose", "state", "cmd", "e_f")
"""The per-robot topics ``/robot_<id>/<family>`` the recorder writes."""

KNOWN_TABLES = (
    *ROBOT_FAMILIES,
    "tf",
    "events",
    "rosout",
    "links",
    "nodes",
    "membership",
    "formation",
    "gcf_summary",
)
"""The tables of the README's topics, in the order :attr:`RecordingView.tables` lists them."""

_DEFAULT_FIELDS: dict[str, tuple[str, ...]] = {
    "pose": ("x", "y", "theta"),
    "state": ("pose.x", "pose.y", "pose.theta"),
    "cmd": ("v", "omega"),
    "e_f": ("e_f",),
}
_ROBOT_TOPIC = re.compile(r"/robot_(\d+)/([^/]+)")
_ROBOT_FRAME = re.compile(r"robot_(\d+)")
_NOT_TABLES = frozenset({"/scene"})
_FIRST = ("log_time", "t", "tick", "robot_id")


# --- Recordings ----------------------------------------------------------------------------


@dataclass(frozen=True)
class RobotArrays:
    """One robot family's fields as arrays over ticks and robots
    (:meth:`RecordingView.arrays`).

    Attributes
    ----------
    ticks : ndarray of int, shape (T,)
        Every control tick recorded on the family, ascending.
    t : ndarray, shape (T,)
        Simulation time of each tick [s].
    robot_ids : ndarray of int, shape (N,)
        Robot ids, ascending: the order of the robot axis.
    fields : tuple of str
        Field names, the order of the last axis of ``values`` (e.g. ``x``, ``y``, ``theta``).
    values : ndarray, shape (T, N, F)
        The fields (poses: ``x`` [m], ``y`` [m], ``theta`` [rad]); NaN where ``present`` is
        False (a robot that had not joined yet, had left, or a tick a torn file lost).
    present : ndarray of bool, shape (T, N)
        Whether robot ``n`` has a message at tick ``k``.
    """

    ticks: npt.NDArray[np.int64]
    t: npt.NDArray[np.float64]
    robot_ids: npt.NDArray[np.int64]
    fields: tuple[str, ...]
    values: npt.NDArray[np.float64]
    present: npt.NDArray[np.bool_]

    def field(self, name: str) -> npt.NDArray[np.float64]:
        """The ``(T, N)`` array of one field, e.g. ``arrays.field("x")``."""
        try:
            return self.values[:, :, self.fields.index(name)]
        except ValueError:
            raise KeyError(f"no field {name!r}; fields: {', '.join(self.fields)}") from None


class RecordingView:
    """A recording read whole (:func:`read_recording`): its topics as tidy tables and arrays.

    Attributes
    ----------
    path : Path
        The file.
    torn : bool
        True if the file was cut short (read up to the tear; ``gcf-mesh recover`` repairs).
    metadata : dict
        The file's metadata records by name (``metadata["gcf_mesh"]``: run, scenario, seed,
        version, git revision, clock, law, ...).
    recording : Recording
        The reader's own object (decoded messages by topic, log times [ns], attachments).
    """

    def __init__(self, recording: Recording) -> None:
        self.recording = recording
        self.path = recording.path
        self.torn = recording.torn
        self.metadata = recording.metadata

    @property
    def log_clock(self) -> RecordedClock:
        """The clock of the file's log times (:mod:`gcf_mesh.recording.logclock`):
        ``kind`` ``"wall"`` (a realtime run, and every file recorded before lockstep runs
        were recorded on simulated time) or ``"simulated"`` (``origin_ns``: tick 0's log
        time [ns]; ``run_time(ns)`` gives a log time's simulation time [s])."""
        try:
            return log_clock_of(self.metadata.get("gcf_mesh"))
        except ValueError as exc:
            raise RecordingError(f"{self._where}: metadata gcf_mesh: {exc}") from None

    def __repr__(self) -> str:
        torn = ", torn" if self.torn else ""
        return f"<RecordingView {self.path}{torn}: {sum(self.counts.values())} messages>"

    @property
    def topics(self) -> tuple[str, ...]:
        """Every topic with at least one message, sorted."""
        return tuple(sorted(self.recording.log_times))

    @property
    def counts(self) -> dict[str, int]:
        """Messages per topic."""
        return self.recording.counts

    @property
    def scenario_text(self) -> str | None:
        """The scenario YAML the run was recorded with (its attachment), None if absent."""
        for name, data in self.recording.attachments.items():
            if name.endswith((".yaml", ".yml")):
                return data.decode()
        return None

    @property
    def tables(self) -> tuple[str, ...]:
        """Names :meth:`table` takes that have rows here: the README's topics first (in
        :data:`KNOWN_TABLES` order), then any other topics'."""
        names = {_table_name(t) for t in self.topics if t not in _NOT_TABLES}
        known = [n for n in KNOWN_TABLES if n in names]
        return (*known, *sorted(names - set(known)))

    def messages(self, topic: str) -> list[dict[str, Any]]:
        """The decoded messages of one ``topic`` (e.g. ``"/scene"``), in file order."""
        if topic not in self.recording.messages:
            raise RecordingError(
                f"{self._where}: no topic {printable(topic, 200)}; topics: "
                + (", ".join(self.topics) or "none")
            )
        return self.recording.messages[topic]

    def table(self, name: str) -> Table:
        """A tidy table of one topic or topic family (see the module docstring).

        Parameters
        ----------
        name
            A robot family (``pose``, ``state``, ``cmd``, ``e_f``: every robot's, with
            ``robot_id``), another topic's name without its slash (``tf``, ``events``,
            ``links``, ``nodes``, ``gcf_summary``...), or a topic (``/robot_3/pose``).

        Returns
        -------
        dict of str to ndarray, each of shape (rows,)
            ``log_time`` [s], ``t`` [s], ``tick``, ``robot_id`` where present, then the
            flattened fields. ``pandas.DataFrame(table)`` takes it as it is.

        Raises
        ------
        RecordingError
            An unknown name (the message lists the tables there are), ``/scene``, or a
            non-finite number in a message.
        """
        topics = self._topics_of(name)
        rows: list[dict[str, Any]] = []
        for topic, robot in topics:
            rows.extend(_rows(self.recording, topic, robot))
        return _columns(rows, f"{self._where}: {printable(name, 200)}")

    def arrays(self, family: str = "pose", fields: Sequence[str] | None = None) -> RobotArrays:
        """One robot family's fields as ``(ticks, robots, fields)`` arrays.

        Parameters
        ----------
        family
            ``pose`` (default), ``state``, ``cmd`` or ``e_f``.
        fields
            Columns of the family's :meth:`table` to take; by default ``pose``:
            ``x, y, theta``; ``state``: ``pose.x, pose.y, pose.theta``; ``cmd``:
            ``v, omega``; ``e_f``: ``e_f``.

        Returns
        -------
        RobotArrays
            ``values`` of shape ``(T, N, F)`` over the ticks and robots recorded, NaN where
            a robot has no message at a tick (``present`` is False); a tick a robot has
            two messages of takes the later one.

        Raises
        ------
        RecordingError
            Not a robot family, or a column (``tick``, ``robot_id``, a field) that is not a
            number in every row.
        """
        if family not in ROBOT_FAMILIES:
            raise RecordingError(
                f"{self._where}: arrays: expected a robot family ({', '.join(ROBOT_FAMILIES)}), "
                f"got {printable(repr(family), 200)}"
            )
        names = tuple(fields) if fields is not None else _DEFAULT_FIELDS[family]
        table = self.table(family)
        n_rows = len(table["log_time"])
        missing = [c for c in ("tick", "robot_id", *names) if c not in table]
        if n_rows and missing:
            raise RecordingError(f"{self._where}: {family}: no column {', '.join(missing)}")
        sparse = [c for c in ("tick", "robot_id", *names) if n_rows and table[c].dtype == object]
        if sparse:
            raise RecordingError(
                f"{self._where}: {family}: column {', '.join(sparse)} is not a number in every row"
            )
        if not n_rows:
            empty = np.zeros(0, dtype=np.int64)
            return RobotArrays(
                empty,
                np.zeros(0),
                empty,
                names,
                np.zeros((0, 0, len(names))),
                np.zeros((0, 0), bool),
            )
        ticks, tick_at = np.unique(table["tick"].astype(np.int64), return_inverse=True)
        ids, robot_at = np.unique(table["robot_id"].astype(np.int64), return_inverse=True)
        values = np.full((len(ticks), len(ids), len(names)), math.nan)
        present = np.zeros((len(ticks), len(ids)), dtype=bool)
        t = np.full(len(ticks), math.nan)
        for f, col in enumerate(names):
            values[tick_at, robot_at, f] = table[col].astype(float)
        present[tick_at, robot_at] = True
        if "t" in table:
            t[tick_at[::-1]] = table["t"].astype(float)[::-1]  # each tick's first message's
        return RobotArrays(ticks, t, ids, names, values, present)

    @property
    def _where(self) -> str:
        return printable(os.fspath(self.path), 500)

    def _topics_of(self, name: str) -> list[tuple[str, int | None]]:
        """The topics of table ``name``, with the robot id of a robot topic."""
        if name in _NOT_TABLES or name == "scene":
            raise RecordingError(
                f"{self._where}: /scene is not a table (drawing primitives); "
                "messages('/scene') gives it raw"
            )
        out: list[tuple[str, int | None]] = []
        for topic in self.topics:
            if topic in _NOT_TABLES:
                continue
            m = _ROBOT_TOPIC.fullmatch(topic)
            if topic == name or _table_name(topic) == name:
                out.append((topic, int(m.group(1)) if m else None))
        if not out and name not in KNOWN_TABLES:
            raise RecordingError(
                f"{self._where}: no table {printable(repr(name), 200)}; tables: "
                + (", ".join(self.tables) or "none (no messages)")
            )
        return sorted(out, key=lambda x: (-1 if x[1] is None else x[1], x[0]))


def read_recording(path: str | os.PathLike[str]) -> RecordingView:
    """Read a recording, finished or torn (cut short: read up to the tear).

    Parameters
    ----------
    path
        An MCAP file ``gcf-mesh up`` recorded (any version: older files read too), or the
        run's folder ``RUNS_DIR/RUN/`` (:func:`~gcf_mesh.recording.reader.recording_of_run`).

    Returns
    -------
    RecordingView
        ``.topics``, ``.tables``, ``.table(name)``, ``.arrays(family)``, ``.torn``,
        ``.metadata``.

    Raises
    ------
    RecordingError
        The file is missing, unreadable or not an MCAP file.
    """
    p = check_recording(path)
    return RecordingView(_read_recording(p))


# --- CSV -----------------------------------------------------------------------------------


def write_csv(view: RecordingView, directory: str | os.PathLike[str]) -> list[tuple[Path, int]]:
    """Write every table of ``view`` (:attr:`RecordingView.tables`) as ``DIR/<name>.csv``.

    One header row, then one row per table row; numbers as Python writes them (``repr``:
    they read back exactly), ``True``/``False``, an empty cell for ``None``. Written with
    the :mod:`csv` module (no pandas needed); ``pandas.read_csv`` reads them.

    Parameters
    ----------
    view
        A recording (:func:`read_recording`).
    directory
        Created if absent (with its parents).

    Returns
    -------
    list of (Path, int)
        Each file written and its number of rows (without the header).

    Raises
    ------
    RecordingError
        ``directory`` is not a directory, or a file cannot be written.
    """
    out = Path(directory)
    where = printable(os.fspath(out), 500)
    if out.exists() and not out.is_dir():
        raise RecordingError(f"{where}: not a directory")
    try:
        out.mkdir(parents=True, exist_ok=True)
        written = []
        for name in view.tables:
            table = view.table(name)
            target = out / f"{name}.csv"
            with open(target, "w", newline="", encoding="utf-8") as f:
                writer = csv.writer(f)
                writer.writerow(list(table))
                rows = _csv_rows(table)
                writer.writerows(rows)
            written.append((target, len(table["log_time"])))
    except OSError as exc:
        raise RecordingError(f"{where}: cannot write: {exc.strerror or exc}") from None
    return written


def csv_cell(value: Any) -> str:
    """How :func:`write_csv` writes one table cell."""
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value)
    return str(value)


def _csv_rows(table: Table) -> Iterable[list[str]]:
    columns = [col.tolist() for col in table.values()]
    for row in zip(*columns, strict=True):
        yield [csv_cell(v) for v in row]


# --- Helpers -------------------------------------------------------------------------------


def _table_name(topic: str) -> str:
    m = _ROBOT_TOPIC.fullmatch(topic)
    return m.group(2) if m else topic.strip("/").replace("/", "_")


def _rows(rec: Recording, topic: str, robot: int | None) -> Iterable[dict[str, Any]]:
    times = rec.log_times.get(topic, [])
    for ns, msg in zip(times, rec.messages.get(topic, []), strict=True):
        base: dict[str, Any] = {"log_time": ns / 1e9}
        if topic == "/tf":
            for tf in msg.get("transforms", []):
                m = _ROBOT_FRAME.fullmatch(str(tf.get("child_frame_id", "")))
                row = {**base, "robot_id": int(m.group(1)) if m else None}
                _flatten(tf, "", row)
                yield row
            continue
        if robot is not None:
            base["robot_id"] = robot  # the message's own robot_id, if any, replaces it
        _flatten(msg, "", base)
        yield base


def _flatten(obj: Mapping[str, Any], prefix: str, row: dict[str, Any]) -> None:
    for key, value in obj.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            if set(value) == {"sec", "nsec"}:
                row[name] = value["sec"] + value["nsec"] * 1e-9
            else:
                _flatten(value, f"{name}.", row)
        elif isinstance(value, list):
            row[name] = json.dumps(value, separators=(",", ":"))
        else:
            row[name] = value


def _columns(rows: list[dict[str, Any]], where: str) -> Table:
    names: dict[str, None] = {"log_time": None}
    for row in rows:
        names.update(dict.fromkeys(row))
    order = [c for c in _FIRST if c in names] + [c for c in names if c not in _FIRST]
    return {c: _array([row.get(c) for row in rows], f"{where}: {c}") for c in order}


def _array(values: list[Any], where: str) -> npt.NDArray[Any]:
    """One column: typed when every row has a value of one kind, else ``object``."""
    if not values:
        return np.zeros(0)
    if any(v is None for v in values):
        kind = "object"
    elif all(isinstance(v, bool) for v in values):
        return np.array(values, dtype=bool)
    elif all(isinstance(v, int) and not isinstance(v, bool) for v in values):
        try:
            return np.array(values, dtype=np.int64)
        except OverflowError:
            kind = "object"
    elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        arr = np.array(values, dtype=float)
        if not np.all(np.isfinite(arr)):
            raise RecordingError(f"{where}: a non-finite number (the recorder writes none)")
        return arr
    else:
        kind = "object"
    for v in values:
        if isinstance(v, float) and not math.isfinite(v):
            raise RecordingError(f"{where}: a non-finite number (the recorder writes none)")
    out = np.empty(len(values), dtype=kind)
    out[:] = values
    return out
