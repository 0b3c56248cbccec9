"""A study's statistics: each point's mean convergence time with its 95 % interval,
``summary.csv`` and the heatmaps.
"""

from __future__ import annotations

import csv
import math
import re
import statistics
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcf_mesh.summary import sample_time

if TYPE_CHECKING:
    pass
from gcf_mesh.sweep.tasks import POINT_FIELDS, SUMMARY_FIELDS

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
