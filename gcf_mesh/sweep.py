"""``gcf-mesh sweep``: convergence time over link latency, loss, robot count and law.

Every point is one distributed run in lockstep (``gcf-mesh up --clock lockstep``), so link
emulation is real and the result does not depend on the machine's load; the same seed at
every point, so points differ only in what is swept. With ``--robots``, scenarios are
generated (:mod:`gcf_mesh.generate`: groups of five) instead of read from the file. A law
point of a formation file runs that law (:func:`gcf_mesh.laws.set_law`); a PFC file sweeps
as law ``pfc`` (its own file only: generated scenarios are of the formation task).
"""

from __future__ import annotations

import csv
import itertools
import json
import subprocess
import sys
import tempfile
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from gcf_mesh.fields import parse_yaml
from gcf_mesh.generate import generated_yaml
from gcf_mesh.laws import formation_laws, parse_scenario, set_law
from gcf_mesh.scenario import RunSpec

__all__ = ["PointFile", "SweepPoint", "point_files", "run_sweep", "write_csv", "write_heatmaps"]


@dataclass(frozen=True)
class SweepPoint:
    law: str
    robots: int | None
    latency: float
    loss: float
    converged: bool
    convergence_time: float | None
    ticks: int


@dataclass(frozen=True)
class PointFile:
    """One grid point's scenario: its YAML ``text``, already validated as ``scenario``."""

    law: str
    robots: int | None
    latency: float
    loss: float
    text: str
    scenario: RunSpec

    @property
    def name(self) -> str:
        return f"{self.law}-{self.robots}-{self.latency:g}-{self.loss:g}.yaml"


def _point_text(base_text: str, law: str, robots: int | None, latency: float, loss: float) -> str:
    data = parse_yaml(generated_yaml(robots) if robots is not None else base_text, "<sweep>")
    if robots is not None:  # keep the file's time and tolerance on generated scenarios
        base = parse_yaml(base_text, "<sweep>")
        for key in ("time", "convergence"):
            if key in base:
                data[key] = base[key]
    data["clock"] = {"mode": "lockstep"}
    if law in formation_laws():  # a file of another task runs its own law only
        set_law(data, law)
    jitter = latency / 5.0
    data["network"] = {"default": {"latency": latency, "jitter": jitter, "loss": loss}}
    return yaml.safe_dump(data, sort_keys=False)


def point_files(
    base_text: str,
    laws: Sequence[str],
    robots: Sequence[int | None],
    latencies: Sequence[float],
    losses: Sequence[float],
) -> list[PointFile]:
    """Every combination's scenario, validated (a :class:`~gcf_mesh.errors.ScenarioError`
    names the first point that is not), so no run starts for a grid that cannot finish.
    Jitter is a fifth of the latency at every point."""
    out = []
    for law, n, latency, loss in itertools.product(laws, robots, latencies, losses):
        text = _point_text(base_text, law, n, latency, loss)
        where = f"<sweep point law {law}, robots {n}, latency {latency:g}, loss {loss:g}>"
        out.append(PointFile(law, n, latency, loss, text, parse_scenario(text, where)))
    return out


def run_sweep(
    points: Sequence[PointFile],
    progress: Callable[[Iterable[Any]], Iterable[Any]] = lambda it: it,
) -> list[SweepPoint]:
    """Run every point of :func:`point_files`; ``progress`` wraps the iteration (e.g. a
    progress bar)."""
    results = []
    with tempfile.TemporaryDirectory() as tmp_dir:
        tmp = Path(tmp_dir)
        for point in progress(points):
            path = tmp / point.name
            path.write_text(point.text)
            proc = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "gcf_mesh",
                    "up",
                    str(path),
                    "--headless",
                    "--json",
                    "--runs-dir",
                    str(tmp / "runs"),
                ],
                capture_output=True,
                text=True,
                timeout=None,  # a lockstep run always ends: at its duration, or its hold
            )
            try:
                s = json.loads(proc.stdout) if proc.returncode in (0, 1) else None
            except ValueError:
                s = None
            if s is None:
                raise RuntimeError(
                    f"run {path.name} failed ({proc.returncode}): "
                    f"{(proc.stderr or proc.stdout).strip()[-500:]}"
                )
            results.append(
                SweepPoint(
                    point.law,
                    point.robots,
                    point.latency,
                    point.loss,
                    bool(s["converged"]),
                    s["convergence_time"],
                    int(s["ticks"]),
                )
            )
    return results


def write_csv(points: Sequence[SweepPoint], path: Path) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(
            ["law", "robots", "latency_s", "loss", "converged", "convergence_time_s", "ticks"]
        )
        for p in points:
            w.writerow(
                [
                    p.law,
                    "" if p.robots is None else p.robots,
                    p.latency,
                    p.loss,
                    p.converged,
                    "" if p.convergence_time is None else p.convergence_time,
                    p.ticks,
                ]
            )


def write_heatmaps(points: Sequence[SweepPoint], title: str, out: Path) -> list[Path]:
    """One convergence-time heatmap (latency x loss) per law and robot count of ``points``,
    ``heatmap-LAW[-N].png`` in ``out``; a point that never converged is blank. Returns the
    files written."""
    import numpy as np

    from gcf_mesh.analysis.plots import plot_heatmap

    latencies = sorted({p.latency for p in points})
    losses = sorted({p.loss for p in points})
    written = []
    for law, n in dict.fromkeys((p.law, p.robots) for p in points):
        grid = np.full((len(latencies), len(losses)), np.nan)
        for p in points:
            if p.law == law and p.robots == n and p.convergence_time is not None:
                grid[latencies.index(p.latency), losses.index(p.loss)] = p.convergence_time
        path = out / (f"heatmap-{law}" + ("" if n is None else f"-{n}") + ".png")
        plot_heatmap(
            path,
            f"{title}: {law}" + ("" if n is None else f", {n} robots"),
            latencies,
            losses,
            grid,
            "latency [s]",
            "loss rate",
            "convergence time [s]",
        )
        written.append(path)
    return written
