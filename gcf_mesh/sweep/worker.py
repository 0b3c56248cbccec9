"""One run, on a Dask worker: ``sim`` in the worker's process, ``up`` as a
``gcf-mesh up --clock lockstep`` subprocess.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcf_mesh.fields import printable
from gcf_mesh.laws import law_of, parse_scenario
from gcf_mesh.summary import sample_time

if TYPE_CHECKING:
    pass
from gcf_mesh.sweep.tasks import RUN_FIELDS, UP_TIMEOUT, Task, run_text, where_of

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
            spec = parse_scenario(text, where_of(task.key))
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
