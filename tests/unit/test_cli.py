"""The command line as users call it: real subprocesses, real exit codes and outputs."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
FIG8 = CONFIGS / "fig08_triangle_column.yaml"


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "gcf_mesh", *args], capture_output=True, text=True, timeout=120
    )


def test_validate_ok() -> None:
    proc = run("validate", str(FIG8))
    assert proc.returncode == 0
    assert "ok" in proc.stdout and "path leader 5" in proc.stdout


def test_topology_prints_eq16_matrices() -> None:
    proc = run("topology", str(FIG8), "--json")
    assert proc.returncode == 0
    info = json.loads(proc.stdout)
    assert info["D"][0][0] == 4 and info["L"][2] == [0, 0, 2, -1, -1]
    assert info["largest_out_degree"] == 5 and info["has_spanning_tree"] is True
    assert sorted(round(e[0], 9) for e in info["eigenvalues"]) == [0, 1, 1, 3, 4]
    text = run("topology", str(FIG8)).stdout
    assert "out-degree: 1:0  2:1  3:2  4:2  5:4" in text


def test_sim_json_and_plot(tmp_path: Path) -> None:
    png = tmp_path / "fig8.png"
    proc = run("sim", str(FIG8), "--json", "--plot", str(png))
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["converged"] is True
    assert set(summary["robots"]) == {"1", "2", "3", "4"}
    assert summary["convergence_time"] == max(
        r["convergence_time"] for r in summary["robots"].values()
    )
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000


def test_sim_exit_1_when_not_converged(tmp_path: Path) -> None:
    short = tmp_path / "short.yaml"
    short.write_text(FIG8.read_text().replace("duration: 30.0", "duration: 2.0"))
    proc = run("sim", str(short))
    assert proc.returncode == 1
    assert "did NOT converge" in proc.stdout


def test_sim_law_override() -> None:
    gcf = json.loads(run("sim", str(FIG8), "--json").stdout)
    kan = json.loads(run("sim", str(FIG8), "--json", "--law", "kanayama").stdout)
    assert gcf["law"] == "gcf" and kan["law"] == "kanayama"
    assert gcf["convergence_time"] != kan["convergence_time"]
    bad = run("sim", str(FIG8), "--law", "pid")
    assert bad.returncode == 2 and "--law" in bad.stderr


def test_sim_runs_pfc_files() -> None:
    proc = run("sim", str(CONFIGS / "fig13_spiral_pfc.yaml"), "--json")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["law"] == "pfc" and summary["converged"] is True
    assert len(summary["robots"]) == 9


def test_certs_writes_a_test_pki(tmp_path: Path) -> None:
    proc = run("certs", str(tmp_path / "pki"), "--name", "router", "--name", "robot-7")
    assert proc.returncode == 0, proc.stderr
    names = {p.name for p in (tmp_path / "pki").iterdir()}
    assert names == {
        "ca.pem",
        "ca-key.pem",
        "router.pem",
        "router-key.pem",
        "robot-7.pem",
        "robot-7-key.pem",
    }
