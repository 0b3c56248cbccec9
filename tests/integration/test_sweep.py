"""``gcf-mesh sweep --runtime up``: real lockstep runs (every robot a process, started by a Dask
worker) over a latency x loss grid, a CSV and a heatmap."""

from __future__ import annotations

import csv
import subprocess
import sys
from pathlib import Path

import pytest

from gcf_mesh.laws import load_scenario
from gcf_mesh.laws.gcf.simulate import simulate
from gcf_mesh.laws.pfc.simulate import simulate_pfc
from tests.integration.conftest import CONFIGS, DEADLINE_FREE, scenario_file

pytestmark = pytest.mark.integration


def test_sweep_latency_and_loss(tmp_path: Path) -> None:
    # 12 s of Fig. 8 (it converges at 6.1 s): the grid's runs, not the whole 30 s, are the point.
    fig8 = scenario_file(tmp_path, "fig08_triangle_column.yaml", "fig8", time={"duration": 12.0})
    out = tmp_path / "sweep"
    proc = subprocess.run(
        [
            *DEADLINE_FREE,
            sys.executable,
            "-m",
            "gcf_mesh",
            "sweep",
            str(fig8),
            "--latency",
            "0,0.1",
            "--loss",
            "0,0.3",
            "--runtime",
            "up",
            "--workers",
            "2",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=600,
        start_new_session=True,
    )
    assert proc.returncode == 0, proc.stderr
    assert "sweep" not in proc.stderr and "━" not in proc.stderr  # no bar: not a terminal
    with open(out / "runs.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4 and {r["runtime"] for r in rows} == {"up"}
    grid = {(float(r["latency_s"]), float(r["loss"])): r for r in rows}
    ideal = grid[(0.0, 0.0)]
    # The ideal point is the simulator's run, exactly (lockstep reproduces it).
    t_sim = simulate(load_scenario(fig8)).convergence_time
    assert t_sim is not None and float(ideal["convergence_time_s"]) == pytest.approx(t_sim)
    worst = grid[(0.1, 0.3)]
    assert worst["convergence_time_s"] == "" or float(worst["convergence_time_s"]) != t_sim
    assert int(ideal["ticks"]) > 0 and ideal["error"] == ""
    assert (out / "heatmap-gcf-explicit-file-up.png").read_bytes()[:4] == b"\x89PNG"


def test_sweep_a_pfc_file(tmp_path: Path) -> None:
    # 20 s of Fig. 13 (it converges at 9.2 s; the file runs 60): the sweep is the point.
    path = scenario_file(
        tmp_path, "fig13_spiral_pfc.yaml", "pfc-sweep", convergence={"hold": 1.0},
        time={"duration": 20.0},
    )  # fmt: skip
    out = tmp_path / "sweep"
    proc = subprocess.run(
        [*DEADLINE_FREE, sys.executable, "-m", "gcf_mesh", "sweep", str(path),
         "--latency", "0,0.05", "--loss", "0", "--runtime", "up", "--workers", "1",
         "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=600,
        start_new_session=True,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    with open(out / "runs.csv") as f:
        rows = {float(r["latency_s"]): r for r in csv.DictReader(f)}
    assert set(rows) == {0.0, 0.05} and {r["law"] for r in rows.values()} == {"pfc"}
    t_sim = simulate_pfc(load_scenario(path)).convergence_time
    assert t_sim is not None
    assert float(rows[0.0]["convergence_time_s"]) == pytest.approx(t_sim)
    assert (out / "heatmap-pfc-ring-file-up.png").read_bytes()[:4] == b"\x89PNG"
    refused = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "sweep", str(path), "--robots", "5"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert refused.returncode == 2
    assert "--robots" in refused.stderr and "a pfc file sweeps latency and loss only" in (
        refused.stderr
    )
    other_law = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "sweep", str(path), "--law", "gcf"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert other_law.returncode == 2 and "--law: expected one or more of pfc" in other_law.stderr


def test_sweep_rejects_bad_grid(tmp_path: Path) -> None:
    proc = subprocess.run(
        [
            *DEADLINE_FREE,
            sys.executable,
            "-m",
            "gcf_mesh",
            "sweep",
            str(CONFIGS / "fig08_triangle_column.yaml"),
            "--loss",
            "0,1.5",
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 2 and "--loss" in proc.stderr
