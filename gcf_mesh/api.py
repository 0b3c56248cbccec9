"""gcf-mesh from Python (a notebook, a script): scenarios, the simulator, recordings, reports.

``import gcf_mesh.api as gm``::

    spec = gm.load_scenario("configs/fig08_triangle_column.yaml")
    run = gm.simulate(spec)                 # what `gcf-mesh sim` runs and reports
    view = gm.read_recording("runs/x.mcap")  # finished or torn
    poses = view.table("pose")              # tidy columns: pandas.DataFrame(poses)
    rep = gm.report("runs/x.mcap")          # what `gcf-mesh analyze` prints

Every function raises the project's errors (:mod:`gcf_mesh.errors`), one line naming the
file: :class:`~gcf_mesh.errors.ScenarioError` for a scenario (and its field),
:class:`~gcf_mesh.errors.RecordingError` for a recording. Both are ``ValueError``.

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

import copy
import csv
import json
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from gcf_mesh import limits as lim
from gcf_mesh.errors import RecordingError, ScenarioError
from gcf_mesh.fields import printable
from gcf_mesh.laws import law_of, parse_scenario, with_options
from gcf_mesh.laws import load_scenario as _load_scenario
from gcf_mesh.laws.base import Run
from gcf_mesh.recording.logclock import RecordedClock, log_clock_of
from gcf_mesh.recording.reader import Recording, check_recording
from gcf_mesh.recording.reader import read_recording as _read_recording
from gcf_mesh.scenario import RunSpec

__all__ = [
    "KNOWN_TABLES",
    "RecordingView",
    "Report",
    "RobotArrays",
    "SimResult",
    "load_scenario",
    "read_recording",
    "report",
    "simulate",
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


# --- Scenarios and the simulator -----------------------------------------------------------


def load_scenario(scenario: str | os.PathLike[str] | Mapping[str, Any]) -> RunSpec:
    """Load and validate a scenario, as every ``gcf-mesh`` command does: a file, or a
    mapping of the file's content (a ``dict`` built in a notebook).

    Parameters
    ----------
    scenario
        A scenario YAML file (any law: GCF, Kanayama, l-psi, PFC), or its content as a
        mapping (``yaml.safe_load`` of such a file; nested mappings, lists and tuples, numbers
        (numpy's too), strings, booleans, None). A mapping is written as YAML and validated
        as that text: the same checks as a file's, and the scenario's ``.text`` is what
        ``gcf-mesh up`` would run.

    Returns
    -------
    RunSpec
        The validated scenario (``.name``, ``.ids``, ``.dt`` [s], ``.duration`` [s],
        ``.tolerance`` [m], ...).

    Raises
    ------
    ScenarioError
        The file is missing, unreadable or malformed, or the mapping is; ``str(err)`` is
        ``"<file>: <field>: <what was expected>"`` (``err.source``, ``err.field``), the file
        of a mapping being ``<mapping>``. Anything else than a path or a mapping names
        what it got.
    """
    if isinstance(scenario, Mapping):
        return parse_scenario(_scenario_text(scenario, MAPPING_SOURCE), MAPPING_SOURCE)
    if isinstance(scenario, (str, os.PathLike)):
        return _load_scenario(Path(scenario))
    raise ScenarioError(
        "<scenario>",
        "",
        f"expected a scenario file's path or a mapping, got {type(scenario).__name__}",
    )


MAPPING_SOURCE = "<mapping>"
"""What errors of a scenario given as a mapping (:func:`load_scenario`) name as its file."""


def _scenario_text(data: Mapping[str, Any], source: str) -> str:
    """``data`` as the YAML text of a scenario file (:func:`load_scenario`), or a
    :class:`ScenarioError` naming the field of a value YAML cannot hold."""
    import yaml

    text = yaml.safe_dump(_plain(data, source, "", 0), sort_keys=False, allow_unicode=True)
    size = len(text.encode("utf-8"))
    if size > lim.MAX_SCENARIO_BYTES:  # as a file's (read_scenario_text)
        raise ScenarioError(
            source, "", f"expected at most {lim.MAX_SCENARIO_BYTES} bytes of YAML, got {size}"
        )
    return text


def _plain(value: Any, source: str, where: str, depth: int) -> Any:
    """``value`` as YAML's plain data (dicts, lists, and scalars; a numpy scalar or array as
    its Python value), or a :class:`ScenarioError` naming the field ``where``."""
    field = where or "(top level)"
    if depth > lim.MAX_YAML_DEPTH:
        raise ScenarioError(
            source, field, f"expected data nested at most {lim.MAX_YAML_DEPTH} levels deep"
        )
    if isinstance(value, np.ndarray | np.generic):
        value = value.tolist()
    if value is None or isinstance(value, bool | int | float | str):
        return value
    if isinstance(value, Mapping):
        out: dict[Any, Any] = {}
        for key, item in value.items():
            if isinstance(key, np.generic):
                key = key.item()
            if not (key is None or isinstance(key, bool | int | float | str)):
                raise ScenarioError(
                    source, field, f"expected keys that are strings, got {type(key).__name__}"
                )
            path = f"{where}.{key}" if where else str(key)
            out[key] = _plain(item, source, printable(path, 200), depth + 1)
        return out
    if isinstance(value, list | tuple):
        return [_plain(v, source, f"{where}[{i}]", depth + 1) for i, v in enumerate(value)]
    raise ScenarioError(
        source,
        field,
        "expected a mapping, a list, a number, a string, a boolean or null, got "
        f"{type(value).__name__}",
    )


@dataclass(frozen=True)
class SimResult:
    """An in-process run (:func:`simulate`), sampled at every control tick.

    Attributes
    ----------
    spec : RunSpec
        The scenario that ran (with ``law`` / ``consensus`` applied).
    times : ndarray, shape (T,)
        Simulation time of each tick [s], from 0.
    robot_ids : ndarray of int, shape (N,)
        Robot ids, in the order of the robot axis of ``poses`` and ``inputs``.
    poses : ndarray, shape (T, N, 3)
        ``x`` [m], ``y`` [m], ``theta`` [rad] of each robot at each tick.
    inputs : ndarray, shape (T, N, 2)
        The commands ``v`` [m/s], ``omega`` [rad/s] of each robot at each tick.
    measured : ndarray of int, shape (M,)
        Ids of the robots whose error is measured (a formation law: all but the path
        leader; PFC: every robot), the order of the axis of ``error``.
    error : ndarray, shape (T, M)
        The law's error [m]: signed ``e_f`` (Eq. 32) for a formation law, PFC's ring error.
    value : ndarray, shape (T, M)
        The law's Lyapunov candidate ``V`` (GCF, Kanayama: Eq. 29).
    convergence_time : float or None
        When every measured robot was inside the tolerance for good [s] (1 us resolution,
        the summary's figure); None if never.
    summary : dict
        What ``gcf-mesh sim --json`` prints (same numbers).
    run : Run
        The simulator's own result (``poses`` there are ``(T, 3, N)``).
    """

    spec: RunSpec
    times: npt.NDArray[np.float64]
    robot_ids: npt.NDArray[np.int64]
    poses: npt.NDArray[np.float64]
    inputs: npt.NDArray[np.float64]
    measured: npt.NDArray[np.int64]
    error: npt.NDArray[np.float64]
    value: npt.NDArray[np.float64]
    convergence_time: float | None
    summary: dict[str, Any]
    run: Run

    @property
    def converged(self) -> bool:
        """Whether the formation converged within the run (``sim`` exits 0)."""
        return self.convergence_time is not None

    def record(self, path: str | os.PathLike[str]) -> Path:
        """Write this run to ``path`` as ``gcf-mesh sim --record`` does (an MCAP file that
        Foxglove opens and :func:`read_recording` and :func:`report` read, on simulated
        time); returns the path."""
        from gcf_mesh.recording.simulated import record_simulation

        p = Path(path)
        record_simulation(self.run, p)
        return p


def simulate(
    scenario: RunSpec | str | os.PathLike[str] | Mapping[str, Any],
    *,
    law: str | None = None,
    consensus: str | None = None,
) -> SimResult:
    """Run the in-process reference simulator, exactly as ``gcf-mesh sim`` does.

    Parameters
    ----------
    scenario
        A scenario (:func:`load_scenario`), the path of its file or its mapping.
    law
        Run a formation scenario under another formation law (``sim --law``): ``gcf``,
        ``kanayama`` or ``lpsi``.
    consensus
        What the consensus averages (``sim --consensus``): ``reference`` or ``position``.

    Returns
    -------
    SimResult
        Times, poses ``(T, N, 3)``, inputs, errors and the summary ``sim --json`` prints.

    Raises
    ------
    ScenarioError
        A malformed scenario file, an option that makes the scenario invalid (names the
        field it set, e.g. ``controller.law``), or a section the law's simulator cannot run:
        an emulated ``network`` under l-psi or PFC, or one whose links x ticks exceed the
        network model's bound (names the field, e.g. ``network.default.loss``).
    """
    if isinstance(scenario, (str, os.PathLike, Mapping)):
        scenario = load_scenario(scenario)
    spec = with_options(scenario, law=law, consensus=consensus)
    run = law_of(spec).simulate(spec)
    summary = run.summary()
    return SimResult(
        spec=spec,
        times=np.asarray(run.times, dtype=float),
        robot_ids=np.array(spec.ids, dtype=np.int64),
        poses=np.ascontiguousarray(np.transpose(run.poses, (0, 2, 1)), dtype=float),
        inputs=np.ascontiguousarray(np.transpose(run.inputs, (0, 2, 1)), dtype=float),
        measured=np.array(run.measured, dtype=np.int64),
        error=np.asarray(run.error, dtype=float),
        value=np.asarray(run.value, dtype=float),
        convergence_time=summary["convergence_time"],
        summary=summary,
        run=run,
    )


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


# --- The report ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Report:
    """What ``gcf-mesh analyze`` prints about a recording, recomputed from its poses
    (:func:`report`). :meth:`as_dict` is exactly what ``analyze --json`` prints.

    Attributes
    ----------
    file : str
        The recording.
    torn : bool
        The file was cut short (read up to the tear).
    scenario : str
        The scenario's name.
    metadata : dict
        The file's ``gcf_mesh`` metadata (run, seed, version, git revision, ...).
    ticks : int
        Ticks measured.
    t_end : float or None
        Simulation time of the last measured tick [s].
    tolerance : float
        The scenario's tolerance [m].
    converged : bool
        Whether the formation converged.
    convergence_time : float or None
        The recomputed convergence time [s].
    live_convergence_time : float or None
        The supervisor's live figure [s] (None: no summary, e.g. torn).
    matches_live : bool or None
        Whether the two agree (None without a live summary).
    lyapunov_nonincreasing : bool
        ``dV/dt <= 0`` held for every robot.
    robots : dict
        Per measured robot id (text): ``convergence_time`` [s], ``error`` and
        ``peak_error`` [m], ``lyapunov_increases``.
    links : dict
        Per link ``"SRC->DST"``: configured and measured latency [s] and loss, sent,
        dropped.
    nodes : dict
        Per process: ticks, deadlines missed, ticks skipped, malformed messages dropped.
    failovers : list of dict
        Path-leader failovers: lost, elected, ticks, wall times [s].
    message_counts : dict
        Messages per topic.
    mode : str
        The clock: ``realtime`` or ``lockstep``.
    realtime_factor, deadlines_met, lag_p99_ticks, overloaded, overload_reasons
        Whether the run kept real time (None where not recorded).
    switches : list of dict or None
        Formation switches and their re-forming times [s]; None when the run had none
        (``analyze --json`` then has no ``switches`` key).
    warnings : list of str or None
        What the recorded scenario breaks of this version's checks (a bound added since the
        run, a slot beyond its robot's limits), analysed as recorded; None when nothing
        (``analyze --json`` then has no ``warnings`` key).
    """

    file: str
    torn: bool
    scenario: str
    metadata: dict[str, str]
    ticks: int
    t_end: float | None
    tolerance: float
    converged: bool
    convergence_time: float | None
    live_convergence_time: float | None
    matches_live: bool | None
    lyapunov_nonincreasing: bool
    robots: dict[str, dict[str, Any]]
    links: dict[str, dict[str, Any]]
    nodes: dict[str, dict[str, int]]
    failovers: list[dict[str, Any]]
    message_counts: dict[str, int]
    mode: str
    realtime_factor: float | None
    deadlines_met: bool | None
    lag_p99_ticks: float | None
    overloaded: bool | None
    overload_reasons: list[str]
    switches: list[dict[str, Any]] | None = None
    warnings: list[str] | None = None

    @classmethod
    def from_dict(cls, report: Mapping[str, Any]) -> Report:
        """The report of :meth:`gcf_mesh.analysis.analyze.Analysis.report`'s dict (a key
        this class does not know is a ``TypeError``: the two must not drift apart)."""
        return cls(**copy.deepcopy(dict(report)))

    def as_dict(self) -> dict[str, Any]:
        """The dict ``gcf-mesh analyze --json`` prints (a copy: changing it changes no
        report)."""
        out = {f.name: copy.deepcopy(getattr(self, f.name)) for f in fields(self)}
        for optional in ("switches", "warnings"):
            if out[optional] is None:
                del out[optional]
        return out


def report(path: str | os.PathLike[str]) -> Report:
    """The report ``gcf-mesh analyze`` prints, recomputed from a recording's poses.

    Parameters
    ----------
    path
        A recording, finished or torn, or the run's folder (as :func:`read_recording`).

    Returns
    -------
    Report
        Convergence time [s], per-robot rows, links, nodes, failovers, switches...;
        ``report(path).as_dict()`` equals ``analyze --json``'s output.

    Raises
    ------
    RecordingError
        Missing, not an MCAP file, or not a gcf-mesh recording (no scenario attached).
    ScenarioError
        The attached scenario does not validate.
    """
    from gcf_mesh.analysis.analyze import analyze_file

    p = check_recording(path)
    try:
        analysis = analyze_file(p)
    except ScenarioError:
        raise
    except ValueError as exc:
        where, why = printable(os.fspath(p), 500), printable(str(exc), 2000)
        raise RecordingError(why if why.startswith(where) else f"{where}: {why}") from None
    return Report.from_dict(analysis.report())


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
