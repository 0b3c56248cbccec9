"""``gcf-mesh sweep``: Monte-Carlo studies of convergence, run in parallel on Dask.

A study is a grid of *points* (law x topology x robot count x link latency x loss, with a
start-pose mode and a runtime) and, at every point, one *run* per seed. Each run is one
row of ``runs.csv``, written as soon as it is done, so a study interrupted (Ctrl-C, a lost
cluster) resumes where it stopped: a run whose key (:data:`KEY_FIELDS`) is already in the
file is not run again. ``summary.csv`` holds one row per point (:func:`summarise`) and the
heatmaps show each point's mean convergence time with its 95 % interval.

Runs execute on Dask workers (:func:`execute`): an embedded
:class:`distributed.LocalCluster` of worker processes, or an existing cluster's scheduler.
``sim`` runs the law's in-process simulator exactly as ``gcf-mesh sim`` does; ``up`` runs
``gcf-mesh up --clock lockstep`` as a subprocess of the worker, so every robot is its own
process and no Zenoh session is ever opened in a worker (zenoh-python: a process with an open
session does not exit, and nothing may fork after one).

With ``--robots``, scenarios are generated (:mod:`gcf_mesh.generate`: groups of five)
instead of read from the file. A law point of a formation file runs that law
(:func:`gcf_mesh.laws.set_law`); a PFC file runs as law ``pfc`` (its own ring topology).
"""

from __future__ import annotations

import contextlib
import csv
import hashlib
import io
import json
import math
import os
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from gcf_mesh.errors import GcfMeshError, ScenarioError
from gcf_mesh.fields import parse_yaml, printable
from gcf_mesh.generate import generated_yaml
from gcf_mesh.laws import LAWS, formation, formation_laws, law_of, parse_scenario, set_law
from gcf_mesh.scenario import RunSpec, StartRegion
from gcf_mesh.summary import sample_time

if TYPE_CHECKING:
    from distributed import Client

__all__ = [
    "KEY_FIELDS",
    "POINT_FIELDS",
    "RUN_FIELDS",
    "SUMMARY_FIELDS",
    "ClusterError",
    "RunKey",
    "StudyError",
    "Task",
    "Topology",
    "dask_client",
    "default_topology",
    "execute",
    "file_topology",
    "parse_topologies",
    "pending",
    "prepare_laws",
    "read_runs",
    "run_study",
    "study_tasks",
    "summarise",
    "topology_problem",
    "write_heatmaps",
    "write_summary",
]

KEY_FIELDS = ("law", "topology", "robots", "latency_s", "loss", "seed", "starts", "runtime")
"""What identifies a run: a run of the same key is never run twice in one output folder."""

POINT_FIELDS = tuple(f for f in KEY_FIELDS if f != "seed")
"""What identifies a point: its runs differ only by seed."""

RUN_FIELDS = (
    *KEY_FIELDS,
    "converged",
    "convergence_time_s",
    "final_error_m",
    "peak_error_m",
    "ticks",
    "wall_time_s",
    "error",
)
"""``runs.csv``'s columns: the key, then the result (``final_error_m`` and ``peak_error_m``:
the largest over the measured robots; ``ticks``: the samples measured, t = 0 included, as
``up``'s supervisor counts them), the run's wall time on its worker, and what went wrong if
the run failed (then the result columns are empty)."""

SUMMARY_FIELDS = (
    *POINT_FIELDS,
    "runs",
    "failed",
    "converged",
    "share_converged",
    "mean_s",
    "median_s",
    "ci95_low_s",
    "ci95_high_s",
)
"""``summary.csv``'s columns (see :func:`summarise`)."""

TOPOLOGY_PARAMETER = {"nearest": "k", "range": "radius"}
"""The key a ``--topology MODE:VALUE`` sets in the scenario's ``topology`` section (the
variants' one parameter); any mode also takes ``MODE:KEY=VALUE``."""

UP_TIMEOUT = 3600.0
"""Longest an ``up`` run may take [s] before it is stopped and recorded as failed (a
lockstep run always ends, at its duration or its hold; this catches a hung machine)."""

CONNECT_TIMEOUT = 30.0
"""How long to wait for an existing scheduler, and for its first worker [s]."""

RUNS_CSV, SUMMARY_CSV, STUDY_JSON = "runs.csv", "summary.csv", "study.json"


class StudyError(GcfMeshError):
    """A study that cannot start: its output folder holds another study, or its runs file
    is not one (bad input; the message is one line, for the command's stderr)."""


class ClusterError(StudyError):
    """The ``--scheduler`` cluster cannot be reached, has no worker, or a worker runs
    another gcf-mesh version: the study could not run (not bad input)."""


# --- Points, runs and their keys -------------------------------------------------------------


@dataclass(frozen=True)
class Topology:
    """A ``--topology`` item: its ``label`` (as given, the key's ``topology``) and the
    scenario's ``topology`` section it sets (None: the file's own)."""

    label: str
    section: Mapping[str, Any] | None


def _number(text: str) -> int | float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(text)
    return int(value) if re.fullmatch(r"[+-]?\d+", text.strip()) else value


def parse_topologies(text: str) -> list[Topology]:
    """``grouped,flat,nearest:3,range:6,nearest:k=3`` as :class:`Topology` items. Whether
    a mode exists is the scenario validator's to say (at the first point); this checks the
    form only. Raises :class:`ValueError` naming the item."""
    out = []
    for raw in text.split(","):
        item = raw.strip()
        if not item:
            continue
        name, _, param = item.partition(":")
        if not re.fullmatch(r"[a-z][a-z_]*", name):
            raise ValueError(f"expected a topology mode such as grouped, got {item!r}")
        section: dict[str, Any] = {"mode": name}
        if param:
            key, eq, value = param.rpartition("=")
            if not eq:
                if name not in TOPOLOGY_PARAMETER:
                    raise ValueError(f"{item!r}: mode {name} takes no MODE:VALUE parameter")
                key = TOPOLOGY_PARAMETER[name]
            elif not re.fullmatch(r"[a-z][a-z_]*", key):
                raise ValueError(f"{item!r}: expected MODE:KEY=VALUE")
            try:
                section[key] = _number(value)
            except ValueError:
                raise ValueError(f"{item!r}: expected a number after ':'") from None
        out.append(Topology(item, section))
    if not out:
        raise ValueError(f"expected one or more topology modes, got {text!r}")
    if len({t.label for t in out}) != len(out):
        raise ValueError(f"a topology is listed twice in {text!r}")
    return out


def _canon(value: float) -> str:
    return repr(float(value))


@dataclass(frozen=True)
class RunKey:
    """One run's identity (:data:`KEY_FIELDS`); ``robots`` None: the file's robots."""

    law: str
    topology: str
    robots: int | None
    latency: float
    loss: float
    seed: int
    starts: str
    runtime: str

    def fields(self) -> dict[str, str]:
        """The key as ``runs.csv`` writes it (numbers in one canonical form)."""
        return {
            "law": self.law,
            "topology": self.topology,
            "robots": "" if self.robots is None else str(self.robots),
            "latency_s": _canon(self.latency),
            "loss": _canon(self.loss),
            "seed": str(self.seed),
            "starts": self.starts,
            "runtime": self.runtime,
        }

    @classmethod
    def of_row(cls, row: Mapping[str, str]) -> RunKey:
        """The key of a ``runs.csv`` row (:class:`ValueError` if it is not one)."""
        return cls(
            row["law"],
            row["topology"],
            int(row["robots"]) if row["robots"] else None,
            float(row["latency_s"]),
            float(row["loss"]),
            int(row["seed"]),
            row["starts"],
            row["runtime"],
        )


@dataclass(frozen=True)
class Task:
    """One run for a worker: its key, the point's scenario ``text`` (YAML, validated at the
    point's first seed) and, with random starts, the start poses ``(x, y, theta)`` per robot
    id that replace the file's."""

    key: RunKey
    text: str
    poses: Mapping[int, tuple[float, float, float]] | None = None


def run_text(task: Task) -> str:
    """The scenario text the run executes: the point's, with the run's seed and poses."""
    data = parse_yaml(task.text, "<study>")
    data["seed"] = task.key.seed
    if task.poses is not None:
        for robot in data["robots"]:
            if robot["id"] in task.poses:
                robot["pose"] = [float(v) for v in task.poses[robot["id"]]]
    return yaml.safe_dump(data, sort_keys=False)


def _where(key: RunKey) -> str:
    return (
        f"<study point law {key.law}, topology {key.topology}, robots {key.robots}, "
        f"latency {key.latency:g}, loss {key.loss:g}, seed {key.seed}>"
    )


def _point_text(
    base_text: str, law: str, robots: int | None, latency: float, loss: float,
    topology: Topology, runtime: str,
) -> str:  # fmt: skip
    data = parse_yaml(generated_yaml(robots) if robots is not None else base_text, "<sweep>")
    if robots is not None:  # keep the file's time and tolerance on generated scenarios
        base = parse_yaml(base_text, "<sweep>")
        for key in ("time", "convergence"):
            if key in base:
                data[key] = base[key]
    if runtime == "up":
        data["clock"] = {"mode": "lockstep"}
    if law in formation_laws():  # a file of another task runs its own law only
        set_law(data, law)
    if topology.section is not None:
        data["topology"] = dict(topology.section)
    jitter = latency / 5.0
    # The grid sets every link; the file's receivers (their capacity) stay as they are.
    kept = {k: v for k, v in (data.get("network") or {}).items() if k in ("receiver", "receivers")}
    data["network"] = {"default": {"latency": latency, "jitter": jitter, "loss": loss}, **kept}
    return yaml.safe_dump(data, sort_keys=False)


def topology_problem(
    base: RunSpec, law: str, robots: int | None, topologies: Sequence[Topology], runtime: str
) -> str | None:
    """What the scenario's validator says of the first ``--topology`` mode it refuses
    (each mode goes to it as given, so modes added to the scenario's ``topology`` section
    work here unchanged), or None. Errors of other fields are left to the points."""
    for t in topologies:
        text = _point_text(base.text, law, robots, 0.0, 0.0, t, runtime)
        try:
            parse_scenario(text, f"--topology {t.label}")
        except ScenarioError as err:
            if err.field.startswith("topology"):
                return f"{t.label}: {err.field}: {err.message}"
    return None


def file_topology(spec: RunSpec) -> str:
    """The label of a file's own topology (no ``--topology``): its mode, as ``validate``
    prints it (a PFC file: ``ring``), with the variant's parameter if it has one."""
    gcf = formation(spec)
    if gcf is None:
        return "ring"
    data = parse_yaml(spec.text, spec.source)
    section = data.get("topology") if isinstance(data, dict) else None
    params = (
        {k: v for k, v in section.items() if k not in ("mode", "adjacency")}
        if isinstance(section, dict)
        else {}
    )
    mode = gcf.topology_mode
    if len(params) == 1 and TOPOLOGY_PARAMETER.get(mode) in params:
        return f"{mode}:{params[TOPOLOGY_PARAMETER[mode]]}"
    return ":".join([mode, *(f"{k}={v}" for k, v in sorted(params.items()))])


def default_topology(base: RunSpec, generated: bool) -> Topology:
    """The topology of a study without ``--topology``: the file's own; on generated
    scenarios (``--robots``) the file's ``topology`` section, but ``grouped`` for an
    ``explicit`` file (its matrix has the file's robot count)."""
    label = file_topology(base)
    if not generated:
        return Topology(label, None)
    data = parse_yaml(base.text, base.source)
    section = data.get("topology") if isinstance(data, dict) else None
    if label == "explicit" or not isinstance(section, dict):
        return Topology("grouped", {"mode": "grouped"})
    return Topology(label, dict(section))


def study_tasks(
    base: RunSpec,
    *,
    laws: Sequence[str],
    topologies: Sequence[Topology],
    robots: Sequence[int | None],
    latencies: Sequence[float],
    losses: Sequence[float],
    seeds: Sequence[int],
    starts: StartRegion | None,
    runtime: str,
    check: Callable[[RunSpec], None] = lambda spec: None,
) -> list[Task]:
    """Every run of the study, points in grid order and seeds within each point.

    Each point's scenario is built and validated (at its first seed, and ``check``-ed, e.g.
    against the machine's capacity) before anything runs: a
    :class:`~gcf_mesh.errors.ScenarioError` names the first point that is not valid. With
    ``starts`` (random starts), every seed's start set is drawn here
    (:func:`~gcf_mesh.core.starts.draw_starts`: the path leader keeps the file's pose, every
    other robot is drawn); a spacing that cannot be met is a :class:`ValueError`.
    """
    from gcf_mesh.core.starts import draw_starts

    tasks: list[Task] = []
    drawn: dict[tuple[Any, ...], Mapping[int, tuple[float, float, float]]] = {}
    mode = "file" if starts is None else "random"
    for law in laws:
        for topo in topologies:
            for n in robots:
                for latency in latencies:
                    for loss in losses:
                        text = _point_text(base.text, law, n, latency, loss, topo, runtime)
                        first = RunKey(law, topo.label, n, latency, loss, seeds[0], mode, runtime)
                        spec = parse_scenario(run_text(Task(first, text)), _where(first))
                        check(spec)
                        gcf = formation(spec)
                        fixed = [gcf.path_leader] if gcf is not None else []
                        free = [r for r in spec.ids if r not in fixed]
                        pinned = [spec.robots[spec.index(r)].pose[:2] for r in fixed]
                        for seed in seeds:
                            key = RunKey(law, topo.label, n, latency, loss, seed, mode, runtime)
                            poses = None
                            if starts is not None:
                                at = (seed, tuple(free), tuple(pinned))
                                if at not in drawn:
                                    p = draw_starts(
                                        seed, len(free), starts.region, starts.min_spacing, pinned
                                    )
                                    drawn[at] = {
                                        rid: (float(p[0, k]), float(p[1, k]), float(p[2, k]))
                                        for k, rid in enumerate(free)
                                    }
                                poses = drawn[at]
                            tasks.append(Task(key, text, poses))
    return tasks


# --- One run, on a worker --------------------------------------------------------------------


def _result(summary: Mapping[str, Any], ticks: int) -> dict[str, str]:
    robots = summary.get("robots") or {}
    finals = [r["error"] for r in robots.values() if r.get("error") is not None]
    peaks = [r["peak_error"] for r in robots.values() if r.get("peak_error") is not None]
    t = sample_time(summary.get("convergence_time"))  # as `sim` and `up` print it
    return {
        "converged": "true" if summary.get("converged") else "false",
        "convergence_time_s": "" if t is None else repr(float(t)),
        "final_error_m": repr(float(max(finals))) if finals else "",
        "peak_error_m": repr(float(max(peaks))) if peaks else "",
        "ticks": str(ticks),
    }


def _run_up(text: str) -> dict[str, str]:
    """``gcf-mesh up --headless --json`` on ``text`` (lockstep), in its own process group,
    stopped whole on a timeout; the worker itself never opens a Zenoh session."""
    with tempfile.TemporaryDirectory(prefix="gcf-study-") as tmp:
        path = Path(tmp) / "scenario.yaml"
        path.write_text(text)
        cmd = [sys.executable, "-m", "gcf_mesh", "up", str(path), "--headless", "--json",
               "--runs-dir", str(Path(tmp) / "runs")]  # fmt: skip
        proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            start_new_session=True,
        )  # fmt: skip
        try:
            out, err = proc.communicate(timeout=UP_TIMEOUT)
        except BaseException:  # a timeout, or the worker stopping: end the run's processes
            _stop_group(proc)
            raise
        summary = None
        if proc.returncode in (0, 1):
            try:
                summary = json.loads(out)
            except ValueError:
                summary = None
        if summary is None:
            raise RuntimeError(
                f"gcf-mesh up exited {proc.returncode}: {(err or out).strip()[-300:]}"
            )
        return _result(summary, int(summary.get("ticks", 0)))


def _stop_group(proc: subprocess.Popen[str]) -> None:
    for sig, wait in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(proc.pid, sig)
        except (ProcessLookupError, PermissionError):
            return
        try:
            proc.wait(wait)
            return
        except subprocess.TimeoutExpired:
            continue


def execute(task: Task) -> dict[str, str]:
    """Run ``task`` (on a Dask worker) and return its ``runs.csv`` row. Never raises for a
    failing run: the row's ``error`` says what went wrong."""
    start = time.perf_counter()
    row = dict.fromkeys(RUN_FIELDS, "")
    row.update(task.key.fields())
    try:
        text = run_text(task)
        if task.key.runtime == "up":
            result = _run_up(text)
        else:
            spec = parse_scenario(text, _where(task.key))
            run = law_of(spec).simulate(spec)  # exactly what `gcf-mesh sim` runs
            result = _result(run.summary(), len(run.times))
        row.update(result)
    except Exception as exc:
        row["error"] = printable(f"{type(exc).__name__}: {exc}", 500)
    row["wall_time_s"] = f"{time.perf_counter() - start:.3f}"
    return row


def worker_version() -> str:
    """gcf-mesh's version on a worker (``--scheduler``: every worker must have the same)."""
    from gcf_mesh import __version__

    return __version__


# --- The output folder -----------------------------------------------------------------------


def read_runs(path: Path) -> list[dict[str, str]]:
    """The rows of ``runs.csv`` at ``path`` ([] if there is none), repairing it in place: a
    torn last line (the study was killed while writing it) is cut off, and rows of failed
    runs are removed (so they run again). Raises :class:`StudyError` for a file that is
    not a study's runs."""
    if not path.exists():
        return []
    raw = path.read_bytes()
    cut = raw.rfind(b"\n") + 1
    text = raw[:cut].decode("utf-8", errors="replace")
    lines = list(csv.reader(io.StringIO(text)))
    if not lines:
        path.write_bytes(b"")
        return []
    if tuple(lines[0]) != RUN_FIELDS:
        raise StudyError(
            f"{path}: expected a study's runs (columns {', '.join(RUN_FIELDS)}), got "
            f"{printable(','.join(lines[0]), 200)}: choose another --out"
        )
    rows = []
    for number, line in enumerate(lines[1:], start=2):
        if len(line) != len(RUN_FIELDS):
            raise StudyError(f"{path}: line {number}: expected {len(RUN_FIELDS)} columns")
        row = dict(zip(RUN_FIELDS, line, strict=True))
        try:
            RunKey.of_row(row)
        except ValueError:
            raise StudyError(f"{path}: line {number}: not a run's key") from None
        rows.append(row)
    kept = [r for r in rows if not r["error"]]
    if cut != len(raw) or len(kept) != len(rows):
        _write_rows(path, kept)
    return kept


def _write_rows(path: Path, rows: Sequence[Mapping[str, str]]) -> None:
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, RUN_FIELDS)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


def _check_study(out: Path, base: RunSpec, starts: StartRegion | None) -> None:
    """``out/study.json`` records what a study's rows depend on beyond their key: the
    scenario file's text and, once random starts ran, their region and spacing. Resuming
    with another file, or random starts from another region, is refused."""
    path = out / STUDY_JSON
    sha = hashlib.sha256(base.text.encode()).hexdigest()
    mine = None if starts is None else {
        "region": list(starts.region), "min_spacing": starts.min_spacing
    }  # fmt: skip
    before: Any = None
    if path.exists():
        try:
            before = json.loads(path.read_text())
        except ValueError:
            before = None
        theirs = before.get("random_starts") if isinstance(before, dict) else None
        if (
            not isinstance(before, dict)
            or before.get("scenario_sha256") != sha
            or (mine is not None and theirs is not None and theirs != mine)
        ):
            raise StudyError(
                f"{out}: holds a study of another scenario file or start region ({path}): "
                "choose another --out"
            )
        if mine is None or theirs is not None:
            return
    record = {"scenario": base.name, "scenario_sha256": sha, "random_starts": mine}
    if isinstance(before, dict) and mine is None:
        record["random_starts"] = before.get("random_starts")
    path.write_text(json.dumps(record, indent=2) + "\n")


def prepare_laws(todo: Sequence[Task]) -> None:
    """Ready ``simulate`` in this process for every law of ``todo``'s in-process runs
    (:attr:`~gcf_mesh.laws.base.Law.prepare`: GCF's compiles or loads its kernels), so that
    the embedded cluster's workers, started after it, load them from numba's cache rather
    than each compiling them at once."""
    for name in sorted({t.key.law for t in todo if t.key.runtime == "sim"}):
        prepare = LAWS[name].prepare
        if prepare is not None:
            prepare()


@contextmanager
def dask_client(
    scheduler: str | None, workers: int, prepare: Callable[[], None] | None = None
) -> Iterator[Client]:
    """A Dask client: of ``scheduler`` (an existing cluster, e.g. ``tcp://host:8786``), or
    of an embedded :class:`~distributed.LocalCluster` of ``workers`` worker processes (one
    thread each, on 127.0.0.1, any free port, no dashboard), ``prepare()`` called first
    (:func:`prepare_laws`). Dask's own logging is quieted to errors. Raises
    :class:`ClusterError` if the cluster cannot be reached, has no worker, or a worker runs
    another gcf-mesh version."""
    import logging

    for name in ("distributed", "dask", "tornado", "bokeh"):
        logging.getLogger(name).setLevel(logging.ERROR)
    from distributed import Client

    cluster = None
    try:
        if scheduler is None:
            if prepare is not None:
                prepare()
            with _workers_ignore_sigint():
                cluster = _local_cluster(workers)
            client = Client(cluster, set_as_default=False)  # type: ignore[no-untyped-call]
        else:
            try:
                client = Client(  # type: ignore[no-untyped-call]
                    scheduler, timeout=CONNECT_TIMEOUT, set_as_default=False
                )
            except (OSError, TimeoutError) as exc:
                raise ClusterError(f"--scheduler: cannot reach {scheduler}: {exc}") from None
    except BaseException:
        if cluster is not None:
            cluster.close()
        raise
    try:
        if scheduler is not None:
            try:
                client.wait_for_workers(1, timeout=CONNECT_TIMEOUT)
            except TimeoutError:
                raise ClusterError(
                    f"--scheduler: {scheduler} has no worker after {CONNECT_TIMEOUT:g} s"
                ) from None
            try:
                versions = client.run(worker_version)
            except Exception as exc:
                raise ClusterError(
                    f"--scheduler: a worker cannot import gcf_mesh ({type(exc).__name__}: "
                    f"{printable(str(exc), 200)}): install this version on every worker"
                ) from None
            mine = worker_version()
            for address, version in versions.items():
                if version != mine:
                    raise ClusterError(
                        f"--scheduler: worker {address} runs gcf-mesh {version}, this is {mine}"
                    )
        yield client
    except KeyboardInterrupt:
        # Closing now cancels the runs in flight and kills their workers; Dask's loop logs
        # what that breaks (a cancelled callback, a closed comm) as errors, which after
        # Ctrl-C are not news: the command says itself where the runs done are. (Loggers
        # of theirs have levels of their own, so logging is muted whole, until closed.)
        logging.disable(logging.CRITICAL)
        raise
    finally:
        try:
            client.close()  # type: ignore[no-untyped-call]
            if cluster is not None:
                cluster.close()
                _stop_resource_tracker()
        finally:
            logging.disable(logging.NOTSET)


def _local_cluster(workers: int) -> Any:
    import logging

    from distributed import LocalCluster

    return LocalCluster(  # type: ignore[no-untyped-call]
        n_workers=workers,
        threads_per_worker=1,  # processes, not threads: runs are CPU-bound Python
        processes=True,
        host="127.0.0.1",
        scheduler_port=0,
        # The scheduler serves HTTP (health, metrics) even without a dashboard, by default
        # on 8787: a second study on the machine then warns "Port 8787 is already in use" on
        # the user's terminal. Any free port of 127.0.0.1, no dashboard.
        dashboard_address="127.0.0.1:0",
        scheduler_kwargs={"dashboard": False},
        worker_dashboard_address=None,
        silence_logs=logging.ERROR,
    )


@contextmanager
def _workers_ignore_sigint() -> Iterator[None]:
    """SIGINT ignored while the worker processes start, so they inherit that (a Python
    started with SIGINT ignored keeps it so): Ctrl-C on a terminal reaches the whole process
    group, and it is the command that stops the study, closing the cluster; workers
    interrupted on their own would only print tracebacks. Only from the main thread."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)


def _stop_resource_tracker() -> None:
    """End multiprocessing's resource tracker, which the cluster's spawned workers started:
    left alone it outlives the command by a moment (it exits when it sees its pipe close),
    so a caller waiting for the command's processes would see one left."""
    from multiprocessing import resource_tracker

    stop = getattr(resource_tracker._resource_tracker, "_stop", None)  # CPython >= 3.8
    if stop is not None:
        with contextlib.suppress(Exception):  # only tidiness: it exits by itself anyway
            stop()


def pending(
    tasks: Sequence[Task], out: Path, base: RunSpec, starts: StartRegion | None
) -> tuple[list[dict[str, str]], list[Task]]:
    """The rows already in ``out/runs.csv`` (:func:`read_runs`: repaired) and the ``tasks``
    whose key is not among them (a key given twice, once). Checks that ``out`` holds this
    study (:class:`StudyError` otherwise)."""
    out.mkdir(parents=True, exist_ok=True)
    _check_study(out, base, starts)
    rows = read_runs(out / RUNS_CSV)
    done = {RunKey.of_row(r) for r in rows}
    todo = []
    for t in tasks:
        if t.key not in done:
            done.add(t.key)
            todo.append(t)
    return rows, todo


def _results(
    client: Client, todo: Sequence[Task]
) -> Iterator[tuple[Task, dict[str, str] | Exception]]:
    """Each task of ``todo`` with its row (or the exception its future raised), as the
    cluster finishes them.

    Ctrl-C never interrupts a call into Dask: a KeyboardInterrupt raised inside
    ``distributed``'s ``sync`` leaves its event loop a callback that fails, and tornado
    logs that as an error on the terminal. While the results are awaited, SIGINT only sets
    a flag (:func:`_sigint_deferred`); the results arrive with their futures (gathered on
    Dask's own loop), and this loop polls, so that KeyboardInterrupt is raised here, between
    calls, within :data:`POLL` seconds."""
    from distributed import as_completed

    futures = client.map(execute, todo, pure=False)
    which = {fut.key: task for fut, task in zip(futures, todo, strict=True)}
    done = as_completed(  # type: ignore[no-untyped-call]
        futures, loop=client.loop, with_results=True, raise_errors=False
    )
    with _sigint_deferred() as interrupted:
        while done.has_ready() or not done.is_empty():  # type: ignore[no-untyped-call]
            if interrupted.is_set():
                raise KeyboardInterrupt
            if not done.has_ready():  # type: ignore[no-untyped-call]
                interrupted.wait(POLL)
                continue
            fut, outcome = next(done)
            result = outcome[1] if fut.status == "error" else outcome  # (type, exc, tb)
            fut.release()
            yield which[fut.key], result


POLL = 0.05
"""s: how often the study looks for finished runs and for Ctrl-C."""


@contextmanager
def _sigint_deferred() -> Iterator[threading.Event]:
    """An event that SIGINT sets instead of raising KeyboardInterrupt, in the main thread
    (elsewhere there is no signal to defer: the event is never set)."""
    interrupted = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield interrupted
        return
    before = signal.signal(signal.SIGINT, lambda *_: interrupted.set())
    try:
        yield interrupted
    finally:
        signal.signal(signal.SIGINT, before)


def run_study(
    todo: Sequence[Task],
    out: Path,
    connect: Callable[[], Any],
    advance: Callable[[], None] = lambda: None,
) -> list[dict[str, str]]:
    """Run ``todo`` (:func:`pending`) on Dask, appending each row to ``out/runs.csv`` as
    soon as it is done (an interrupted study resumes from there); returns the new rows.

    ``connect()`` gives a context manager of a Dask client (:func:`dask_client`), entered
    only if there is something to run; ``advance()`` is called per run done (a progress
    bar). A run whose worker died is a row with that error, not a failed study."""
    if not todo:
        return []
    path = out / RUNS_CSV
    new_file = not path.exists() or path.stat().st_size == 0
    rows = []
    with open(path, "a", newline="") as f:
        w = csv.DictWriter(f, RUN_FIELDS)
        if new_file:
            w.writeheader()
            f.flush()
        with connect() as client:
            for task, result in _results(client, todo):
                if isinstance(result, BaseException):  # the worker died (KilledWorker), lost
                    row = dict.fromkeys(RUN_FIELDS, "")
                    row.update(task.key.fields())
                    row["error"] = printable(f"{type(result).__name__}: {result}", 500)
                else:
                    row = result
                w.writerow(row)
                f.flush()  # on disk as soon as it is done: an interrupted study resumes
                rows.append(row)
                advance()
    return rows


# --- Statistics, tables and heatmaps ---------------------------------------------------------


def _t975(df: int) -> float:
    from scipy.stats import t

    return float(t.ppf(0.975, df))


def summarise(rows: Sequence[Mapping[str, str]]) -> list[dict[str, Any]]:
    """One entry per point (:data:`SUMMARY_FIELDS`) of ``rows``, in first-seen order.

    ``runs``: rows of the point; ``failed``: rows with an error (neither converged nor not:
    they enter no statistic but this count); ``converged``: runs that converged;
    ``share_converged``: ``converged / (runs - failed)``. ``mean_s``, ``median_s`` and the
    95 % interval are over the *converged* runs only (a run that never converged has no
    convergence time; its absence shows in the share, so the time statistics are
    conditional on convergence): the interval is Student's t of the mean,
    ``mean +- t(0.975, n - 1) s / sqrt(n)`` with the sample standard deviation ``s``, given
    from two converged runs on (None below; equal to the mean when every run took the same
    time). Times in seconds; None where there is nothing to average."""
    points: dict[tuple[str, ...], list[Mapping[str, str]]] = {}
    for r in rows:
        points.setdefault(tuple(r[f] for f in POINT_FIELDS), []).append(r)
    out = []
    for key, runs in points.items():
        failed = sum(1 for r in runs if r["error"])
        times = [float(r["convergence_time_s"]) for r in runs if r["converged"] == "true"]
        completed = len(runs) - failed
        entry: dict[str, Any] = dict(zip(POINT_FIELDS, key, strict=True))
        n = len(times)
        mean = statistics.fmean(times) if times else None
        low = high = None
        if n >= 2 and mean is not None:
            half = _t975(n - 1) * statistics.stdev(times) / math.sqrt(n)
            low, high = mean - half, mean + half
        entry.update(
            runs=len(runs),
            failed=failed,
            converged=n,
            share_converged=n / completed if completed else None,
            mean_s=sample_time(mean),  # to 1 us, as every time is: no float noise
            median_s=sample_time(statistics.median(times)) if times else None,
            ci95_low_s=sample_time(low),
            ci95_high_s=sample_time(high),
        )
        out.append(entry)
    return out


def write_summary(points: Sequence[Mapping[str, Any]], path: Path) -> None:
    """``summary.csv``: :func:`summarise`'s entries, empty cells for None."""
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, SUMMARY_FIELDS)
        w.writeheader()
        for p in points:
            w.writerow({k: "" if p[k] is None else p[k] for k in SUMMARY_FIELDS})


def _file_part(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "_"


def write_heatmaps(points: Sequence[Mapping[str, Any]], title: str, out: Path) -> list[Path]:
    """One heatmap (latency x loss) of the mean convergence time per law, topology, robot
    count, start mode and runtime of ``points`` (:func:`summarise`), each cell labelled with
    its mean, 95 % interval and share converged; a point where no run converged is blank.
    ``heatmap-LAW-TOPOLOGY[-N]-STARTS-RUNTIME.png`` in ``out``. Returns the files written."""
    import numpy as np

    from gcf_mesh.analysis.plots import plot_heatmap

    latencies = sorted({float(p["latency_s"]) for p in points})
    losses = sorted({float(p["loss"]) for p in points})
    groups = dict.fromkeys(
        (p["law"], p["topology"], p["robots"], p["starts"], p["runtime"]) for p in points
    )
    written = []
    for law, topo, n, starts, runtime in groups:
        grid = np.full((len(latencies), len(losses)), np.nan)
        labels = [["" for _ in losses] for _ in latencies]
        for p in points:
            if (p["law"], p["topology"], p["robots"], p["starts"], p["runtime"]) != (
                law, topo, n, starts, runtime
            ):  # fmt: skip
                continue
            i, j = latencies.index(float(p["latency_s"])), losses.index(float(p["loss"]))
            share = p["share_converged"]
            tail = "" if share is None else f"\n{100 * share:.0f} % conv."
            if p["mean_s"] is None:
                labels[i][j] = "never" + tail
                continue
            grid[i, j] = p["mean_s"]
            ci = (
                ""
                if p["ci95_low_s"] is None
                else f"\n[{p['ci95_low_s']:.1f}, {p['ci95_high_s']:.1f}]"
            )
            labels[i][j] = f"{p['mean_s']:.1f}{ci}{tail}"
        parts = [law, topo, *([n] if n else []), starts, runtime]
        path = out / ("heatmap-" + "-".join(_file_part(str(x)) for x in parts) + ".png")
        plot_heatmap(
            path,
            f"{title}: {law}, {topo}" + (f", {n} robots" if n else "") + f", {starts} starts",
            latencies,
            losses,
            grid,
            "latency [s]",
            "loss rate",
            "mean convergence time [s] (95 % CI)",
            labels=labels,
        )
        written.append(path)
    return written
