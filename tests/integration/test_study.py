"""``gcf-mesh sweep`` as a study on Dask: an embedded LocalCluster of two worker processes,
and an existing cluster (``dask scheduler`` and ``dask worker`` started here on 127.0.0.1)."""

from __future__ import annotations

import contextlib
import csv
import json
import math
import os
import signal
import socket
import statistics
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy import stats

from gcf_mesh import sweep as study
from gcf_mesh.laws import law_of, load_scenario, parse_scenario
from gcf_mesh.scenario import StartRegion
from gcf_mesh.summary import sample_time
from tests.integration.conftest import DEADLINE_FREE, group_alive, scenario_file

pytestmark = pytest.mark.integration

REGION = [-10.0, 0.0, -8.0, 8.0]
RESULT = ("converged", "convergence_time_s", "final_error_m", "peak_error_m", "ticks", "error")


def _sweep(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    proc = subprocess.Popen(
        [*DEADLINE_FREE, sys.executable, "-m", "gcf_mesh", "sweep", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # the cluster's processes are in this group: all gone after
    )
    try:
        out, err = proc.communicate(timeout=timeout)
    finally:
        deadline = time.monotonic() + 5.0  # a process that is exiting may take a moment
        while group_alive(proc.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        if group_alive(proc.pid):
            os.killpg(proc.pid, signal.SIGKILL)
            pytest.fail("the study left processes behind")
    return subprocess.CompletedProcess(proc.args, proc.returncode, out, err)


@contextmanager
def _port_held(port: int) -> Iterator[None]:
    """127.0.0.1:``port`` listened on for the block (if another process holds it, it is held
    all the same)."""
    with socket.socket() as sock:
        with contextlib.suppress(OSError):
            sock.bind(("127.0.0.1", port))
            sock.listen()
        yield


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _opt(v: str) -> float | None:
    return None if v == "" else float(v)


def test_study_on_a_local_cluster_resumes(tmp_path: Path) -> None:
    path = scenario_file(
        tmp_path, "fig12_grouped.yaml", "study12", time={"duration": 25.0},
        starts={"region": REGION, "min_spacing": 1.0},
    )  # fmt: skip
    out = tmp_path / "study"
    args = (str(path), "--seeds", "0:3", "--topology", "grouped,flat", "--starts", "random",
            "--latency", "0", "--loss", "0", "--workers", "2", "--out", str(out))  # fmt: skip
    with _port_held(8787):  # as by another study, or a Dask dashboard, on the machine
        first = _sweep(*args)
    assert first.returncode == 0, first.stderr
    # No bar (not a terminal), none of Dask's logging, and no "Port 8787 is already in use":
    # the embedded scheduler serves its HTTP on a free port (seen in CI, two studies at once).
    assert first.stderr == ""
    assert "6 runs (6 run now, 0 already in" in first.stdout
    rows = _rows(out / "runs.csv")
    assert sorted((r["topology"], r["seed"]) for r in rows) == sorted(
        (t, str(s)) for t in ("grouped", "flat") for s in range(3)
    )
    assert {(r["law"], r["starts"], r["runtime"], r["robots"], r["error"]) for r in rows} == {
        ("gcf", "random", "sim", "", "")
    }
    # Each row is the simulator's run of that seed's start set, as `gcf-mesh sim` runs it.
    tasks = study.study_tasks(
        load_scenario(path), laws=["gcf"], topologies=study.parse_topologies("grouped,flat"),
        robots=[None], latencies=[0.0], losses=[0.0], seeds=[0, 1, 2],
        starts=StartRegion(tuple(REGION), 1.0), runtime="sim",  # type: ignore[arg-type]
    )  # fmt: skip
    by_key = {study.RunKey.of_row(r): r for r in rows}
    for task in tasks:
        # The scenario built by hand from the file: the topology, seed and start set.
        data = yaml.safe_load(path.read_text())
        data["topology"] = {"mode": task.key.topology}
        data["seed"] = task.key.seed
        assert task.poses is not None and set(task.poses) == set(range(2, 10))
        for robot in data["robots"]:
            robot["pose"] = list(task.poses.get(robot["id"], robot["pose"]))
        spec = parse_scenario(yaml.safe_dump(data), "direct")
        xy = spec.start_poses()[:2, 1:]  # the path leader (robot 1) keeps its pose
        assert np.all((xy[0] >= -10) & (xy[0] <= 0) & (xy[1] >= -8) & (xy[1] <= 8))
        t = sample_time(law_of(spec).simulate(spec).convergence_time)
        assert _opt(by_key[task.key]["convergence_time_s"]) == t
    assert any(  # the two topologies are two runs, not one run twice
        by_key[g.key]["peak_error_m"] != by_key[f.key]["peak_error_m"]
        or by_key[g.key]["convergence_time_s"] != by_key[f.key]["convergence_time_s"]
        for g, f in zip(tasks[:3], tasks[3:], strict=True)
    )
    # The summary, against a computation from the rows.
    summary = {r["topology"]: r for r in _rows(out / "summary.csv")}
    assert set(summary) == {"grouped", "flat"}
    for topo, point in summary.items():
        mine = [r for r in rows if r["topology"] == topo]
        times = [float(r["convergence_time_s"]) for r in mine if r["converged"] == "true"]
        assert int(point["runs"]) == 3 and int(point["converged"]) == len(times)
        assert float(point["share_converged"]) == pytest.approx(len(times) / 3)
        if len(times) >= 2:
            half = (
                stats.t.ppf(0.975, len(times) - 1) * np.std(times, ddof=1) / math.sqrt(len(times))
            )
            assert float(point["mean_s"]) == pytest.approx(np.mean(times))
            assert float(point["median_s"]) == pytest.approx(statistics.median(times))
            assert float(point["ci95_low_s"]) == pytest.approx(np.mean(times) - half)
            assert float(point["ci95_high_s"]) == pytest.approx(np.mean(times) + half)
    assert (out / "heatmap-gcf-grouped-random-sim.png").read_bytes()[:4] == b"\x89PNG"
    assert (out / "heatmap-gcf-flat-random-sim.png").exists()

    # Again: everything is in runs.csv, nothing runs (and no cluster starts).
    before = (out / "runs.csv").read_bytes()
    again = _sweep(*args)
    assert again.returncode == 0 and "6 runs (0 run now, 6 already in" in again.stdout
    assert (out / "runs.csv").read_bytes() == before

    # One row lost and a torn last line (a study killed while writing): just that one reruns.
    lines = before.decode().splitlines(keepends=True)
    dropped = next(r for r in rows if r["topology"] == "flat" and r["seed"] == "1")
    kept = [ln for ln in lines if not ln.startswith("gcf,flat,,0.0,0.0,1,")]
    assert len(kept) == len(lines) - 1
    (out / "runs.csv").write_text("".join(kept) + "gcf,grouped,,0.0,0.0,")
    third = _sweep(*args)
    assert third.returncode == 0, third.stderr
    assert "6 runs (1 run now, 5 already in" in third.stdout
    after = _rows(out / "runs.csv")
    assert len(after) == 6
    redone = next(r for r in after if r["topology"] == "flat" and r["seed"] == "1")
    assert [redone[k] for k in RESULT] == [dropped[k] for k in RESULT]


BAD = [
    (("--seeds", "3:1"), "--seeds"),
    (("--seeds", "a:b"), "--seeds"),
    (("--starts", "random"), "random starts need a region"),
    (("--starts", "sometimes"), "--starts"),
    (("--region", "0,1,0,1"), "--region: only with --starts random"),
    (("--starts", "random", "--region", "0,1,1,0"), "--region"),
    (("--starts", "random", "--region", "0,2,0,2", "--min-spacing", "3"), "--min-spacing"),
    (("--topology", "bogus"), "--topology: bogus: topology.mode: expected one of"),
    (("--topology", "nearest:x"), "--topology"),
    (("--runtime", "docker"), "--runtime"),
    (("--workers", "0"), "--workers"),
    (("--scheduler", "tcp://127.0.0.1:1", "--workers", "2"), "--workers"),
    (("--scheduler", "localhost"), "--scheduler"),
]


def test_bad_options_exit_2_and_run_nothing(tmp_path: Path) -> None:
    fig12 = str(Path(__file__).resolve().parents[2] / "configs" / "fig12_grouped.yaml")
    out = tmp_path / "never"
    for args, words in BAD:
        proc = _sweep(fig12, *args, "--out", str(out), timeout=60)
        assert proc.returncode == 2, (args, proc.stderr)
        assert proc.stderr.startswith("gcf-mesh: error: ") and words in proc.stderr, proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1
        assert not out.exists()
    other = tmp_path / "old"
    other.mkdir()
    (other / "runs.csv").write_text("law,robots,latency_s,loss\n")  # not a study's
    proc = _sweep(fig12, "--latency", "0", "--loss", "0", "--out", str(other), timeout=60)
    assert proc.returncode == 2 and "expected a study's runs" in proc.stderr


def _stop(proc: subprocess.Popen[bytes]) -> None:
    for sig in (signal.SIGTERM, signal.SIGKILL):
        try:
            os.killpg(proc.pid, sig)
        except ProcessLookupError:
            break
        try:
            proc.wait(15)
            break
        except subprocess.TimeoutExpired:
            continue
    deadline = time.monotonic() + 15
    while group_alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not group_alive(proc.pid)


def _port_closed(address: str) -> bool:
    host, port = address.split("://", 1)[1].rsplit(":", 1)
    with socket.socket() as s:
        s.settimeout(1.0)
        return s.connect_ex((host, int(port))) != 0


@pytest.fixture
def dask_cluster(tmp_path: Path) -> Iterator[str]:
    """``dask scheduler`` and one ``dask worker`` on 127.0.0.1 (a free port, no dashboard),
    each in its own process group, ended by the fixture; yields the scheduler's address."""
    dask = str(Path(sys.executable).parent / "dask")
    info = tmp_path / "scheduler.json"
    procs: list[subprocess.Popen[bytes]] = []
    log = open(tmp_path / "dask.log", "wb")  # noqa: SIM115 - closed below
    try:
        procs.append(subprocess.Popen(
            [*DEADLINE_FREE, dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
             "--no-dashboard", "--dashboard-address", "127.0.0.1:0", "--scheduler-file", str(info)],
            stdout=log, stderr=log, start_new_session=True,
        ))  # fmt: skip
        deadline = time.monotonic() + 60
        while not info.exists() or not info.read_text().strip():
            assert time.monotonic() < deadline and procs[0].poll() is None, "no scheduler"
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:")
        procs.append(subprocess.Popen(
            [*DEADLINE_FREE, dask, "worker", "--scheduler-file", str(info), "--host", "127.0.0.1",
             "--nworkers", "1", "--nthreads", "1", "--no-dashboard"],
            stdout=log, stderr=log, start_new_session=True,
        ))  # fmt: skip
        yield address
    finally:
        for proc in reversed(procs):
            _stop(proc)
        log.close()
    assert _port_closed(address)


def test_study_on_an_existing_cluster(tmp_path: Path, dask_cluster: str) -> None:
    path = scenario_file(tmp_path, "fig09_triangle.yaml", "study9", time={"duration": 10.0})
    out = tmp_path / "study"
    proc = _sweep(str(path), "--scheduler", dask_cluster, "--seeds", "0:2", "--latency", "0",
                  "--loss", "0", "--json", "--out", str(out))  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert (report["runs"], report["ran"], report["failed"]) == (2, 2, 0)
    rows = _rows(out / "runs.csv")
    assert sorted(r["seed"] for r in rows) == ["0", "1"]
    t_sim = sample_time(law_of(load_scenario(path)).simulate(load_scenario(path)).convergence_time)
    # File starts and an ideal network: the seed changes nothing (sim has no random draws).
    assert {_opt(r["convergence_time_s"]) for r in rows} == {t_sim}
    [point] = report["points"]
    assert point["runs"] == 2 and point["share_converged"] == 1.0 and point["mean_s"] == t_sim
    assert point["ci95_low_s"] == point["ci95_high_s"] == t_sim


def test_ctrl_c_stops_the_study_and_it_resumes(tmp_path: Path) -> None:
    """SIGINT to the whole process group, as Ctrl-C on a terminal sends it: exit 130, no
    worker traceback, nothing left running, every row whole; the same command finishes it."""
    path = scenario_file(tmp_path, "fig09_triangle.yaml", "study9", time={"duration": 5.0})
    out = tmp_path / "study"
    study = [str(path), "--seeds", "0:200", "--latency", "0", "--loss", "0", "--workers", "2",
             "--out", str(out)]  # fmt: skip
    args = [*DEADLINE_FREE, sys.executable, "-m", "gcf_mesh", "sweep", *study]
    proc = subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    runs = out / "runs.csv"
    try:
        deadline = time.monotonic() + 120
        while not (runs.exists() and len(runs.read_text().splitlines()) > 3):
            assert time.monotonic() < deadline and proc.poll() is None, proc.stderr
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130
    assert err.startswith("gcf-mesh: interrupted; the runs done are in"), err
    assert "Traceback" not in err, err
    deadline = time.monotonic() + 5.0
    while group_alive(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not group_alive(proc.pid)
    done = _rows(runs)
    assert 3 <= len(done) < 200 and all(r["error"] == "" and r["ticks"] == "101" for r in done)
    assert runs.read_text().endswith("\n")
    resumed = _sweep(*study)
    assert resumed.returncode == 0, resumed.stderr
    assert f"200 runs ({200 - len(done)} run now, {len(done)} already in" in resumed.stdout
    rows = _rows(runs)
    assert sorted(int(r["seed"]) for r in rows) == list(range(200))
    assert rows[: len(done)] == done  # the rows before the interrupt, untouched
