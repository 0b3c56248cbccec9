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

Recordings as tables (:meth:`RecordingView.table`, :func:`write_csv`): their columns and
rules are :mod:`gcf_mesh.analysis.tables`'s.
"""

from __future__ import annotations

import copy
import os
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from gcf_mesh import limits as lim
from gcf_mesh.analysis.tables import (
    KNOWN_TABLES,
    RecordingView,
    RobotArrays,
    read_recording,
    write_csv,
)
from gcf_mesh.errors import RecordingError, ScenarioError
from gcf_mesh.fields import printable
from gcf_mesh.laws import law_of, parse_scenario, with_options
from gcf_mesh.laws import load_scenario as _load_scenario
from gcf_mesh.laws.base import Run
from gcf_mesh.recording.reader import check_recording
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
