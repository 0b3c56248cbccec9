"""The Dask cluster a study runs on (embedded, or an existing one's scheduler), and
the study's loop over it: results as they come, Ctrl-C between calls into Dask.
"""

from __future__ import annotations

import contextlib
import csv
import signal
import threading
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcf_mesh.fields import printable
from gcf_mesh.laws import LAWS

if TYPE_CHECKING:
    from distributed import Client
from gcf_mesh.sweep.tasks import CONNECT_TIMEOUT, RUN_FIELDS, RUNS_CSV, ClusterError, Task
from gcf_mesh.sweep.worker import execute, worker_version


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
