"""Studies (``gcf-mesh sweep``) without a cluster: random starts, the scenario's ``starts``
section, ``--topology`` items, the run rows, the resumable file and the per-point statistics."""

from __future__ import annotations

import csv
import math
import os
import signal
import statistics
import threading
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy import stats

from gcf_mesh import sweep as study
from gcf_mesh.core.starts import draw_starts
from gcf_mesh.errors import ScenarioError
from gcf_mesh.laws import law_of, load_scenario, parse_scenario
from gcf_mesh.summary import sample_time

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
FIG12 = CONFIGS / "fig12_grouped.yaml"
REGION = (-10.0, 0.0, -8.0, 8.0)


def _pairwise_min(xy: np.ndarray) -> float:
    d = np.hypot(*(xy[:, :, None] - xy[:, None, :]))
    d[np.diag_indices_from(d)] = np.inf
    return float(d.min())


def test_random_starts_honour_region_spacing_and_seed() -> None:
    fixed = [(0.0, 0.0)]
    a = draw_starts(3, 20, REGION, 1.5, fixed)
    assert a.shape == (3, 20)
    x, y, th = a
    assert np.all((x >= -10) & (x <= 0) & (y >= -8) & (y <= 8))
    assert np.all((th >= -math.pi) & (th < math.pi))
    allxy = np.hstack((a[:2], np.array(fixed).T))
    assert _pairwise_min(allxy) >= 1.5  # among themselves and from the fixed leader
    assert np.array_equal(a, draw_starts(3, 20, REGION, 1.5, fixed))  # reproducible per seed
    b = draw_starts(4, 20, REGION, 1.5, fixed)
    assert not np.allclose(a, b)  # another seed, another set
    assert np.unique(np.round(th, 6)).size == 20  # headings drawn, not constant


def test_random_starts_refuse_a_spacing_that_cannot_be_met() -> None:
    # 10 robots 5 m apart do not fit in a 4 m x 4 m square.
    with pytest.raises(ValueError, match=r"could not place robot \d+ of 10 .* larger region"):
        draw_starts(0, 10, (0.0, 4.0, 0.0, 4.0), 5.0)
    with pytest.raises(ValueError, match="xmin < xmax"):
        draw_starts(0, 3, (1.0, 0.0, 0.0, 1.0), 0.1)
    assert draw_starts(0, 0, REGION, 1.0).shape == (3, 0)


def _with(path: Path, **changes: object) -> str:
    data = yaml.safe_load(path.read_text())
    data.update(changes)
    return yaml.safe_dump(data, sort_keys=False)


def test_the_starts_section_is_read_and_checked() -> None:
    spec = parse_scenario(_with(FIG12, starts={"region": [-9, 0, -5, 5]}), "f.yaml")
    assert spec.starts is not None
    assert spec.starts.region == (-9.0, 0.0, -5.0, 5.0) and spec.starts.min_spacing == 1.0
    assert load_scenario(FIG12).starts is None
    bad = [
        ({"region": [0, -1, 0, 1]}, "starts.region", "xmin < xmax"),
        ({"region": [0, 1, 0]}, "starts.region", ""),
        ({"region": [0, 1, 0, 1], "min_spacing": -1}, "starts.min_spacing", ""),
        ({"region": [0, 1, 0, 1], "spacing": 1}, "starts.spacing", "unknown key"),
        ({}, "starts.region", "required"),
    ]
    for section, field, words in bad:
        with pytest.raises(ScenarioError) as err:
            parse_scenario(_with(FIG12, starts=section), "f.yaml")
        assert err.value.field == field and words in err.value.message
    pfc = parse_scenario(
        _with(CONFIGS / "fig13_spiral_pfc.yaml", starts={"region": [-5, 5, -5, 5]}), "p.yaml"
    )
    assert pfc.starts is not None


def test_topology_items() -> None:
    items = study.parse_topologies("grouped, flat,nearest:3,range:6.5,nearest:k=2")
    assert [t.label for t in items] == ["grouped", "flat", "nearest:3", "range:6.5", "nearest:k=2"]
    assert [dict(t.section or {}) for t in items] == [
        {"mode": "grouped"},
        {"mode": "flat"},
        {"mode": "nearest", "k": 3},
        {"mode": "range", "radius": 6.5},
        {"mode": "nearest", "k": 2},
    ]
    for text in ("", "Grouped", "flat:3", "nearest:x", "range:nan", "flat,flat", "a:b=c"):
        with pytest.raises(ValueError):
            study.parse_topologies(text)


def test_an_unknown_topology_is_the_validators_to_name() -> None:
    base = load_scenario(FIG12)
    bogus = study.parse_topologies("grouped,bogus")
    problem = study.topology_problem(base, "gcf", None, bogus, "sim")
    assert problem is not None and problem.startswith("bogus: topology.mode: expected one of")
    assert study.topology_problem(base, "gcf", None, bogus[:1], "sim") is None
    assert study.file_topology(base) == "grouped"
    assert study.file_topology(load_scenario(CONFIGS / "fig13_spiral_pfc.yaml")) == "ring"


def _tasks(seeds: list[int], starts: object = "random") -> list[study.Task]:
    from gcf_mesh.scenario import StartRegion

    return study.study_tasks(
        load_scenario(FIG12),
        laws=["gcf"],
        topologies=study.parse_topologies("grouped,flat"),
        robots=[None],
        latencies=[0.0],
        losses=[0.0],
        seeds=seeds,
        starts=StartRegion(REGION, 1.0) if starts == "random" else None,
        runtime="sim",
    )


def test_study_tasks_pair_start_sets_across_topologies() -> None:
    tasks = _tasks([0, 1])
    assert [(t.key.topology, t.key.seed) for t in tasks] == [
        ("grouped", 0), ("grouped", 1), ("flat", 0), ("flat", 1),
    ]  # fmt: skip
    by = {(t.key.topology, t.key.seed): t for t in tasks}
    assert by["grouped", 0].poses == by["flat", 0].poses  # the same start set per seed
    assert by["grouped", 0].poses != by["grouped", 1].poses
    poses = by["grouped", 0].poses
    assert poses is not None and set(poses) == set(range(2, 10))  # the path leader keeps its
    spec = parse_scenario(study.run_text(by["flat", 1]), "x")
    assert spec.seed == 1 and spec.robots[0].pose == (0.0, 0.0, 0.0)
    assert spec.robots[1].pose == tuple(by["flat", 1].poses[2])  # type: ignore[index]
    # File starts: the file's poses at every seed.
    file_spec = parse_scenario(study.run_text(_tasks([5], "file")[0]), "x")
    assert file_spec.start_poses().tolist() == load_scenario(FIG12).start_poses().tolist()


def test_execute_is_the_simulator_and_a_failure_is_a_row() -> None:
    task = _tasks([0])[0]
    row = study.execute(task)
    assert row["error"] == "" and set(row) == set(study.RUN_FIELDS)
    spec = parse_scenario(study.run_text(task), "x")
    run = law_of(spec).simulate(spec)
    t = sample_time(run.convergence_time)
    assert row["ticks"] == str(len(run.times))
    assert row["converged"] == ("true" if t is not None else "false")
    assert row["convergence_time_s"] == ("" if t is None else repr(float(t)))
    assert float(row["peak_error_m"]) == pytest.approx(float(abs(run.error).max()))
    broken = study.Task(task.key, task.text.replace("law: gcf", "law: nonsense"))
    bad = study.execute(broken)
    assert bad["error"].startswith("ScenarioError:") and bad["converged"] == ""
    assert bad["seed"] == "0" and bad["topology"] == "grouped"


def _row(seed: int, topo: str, t: float | None, error: str = "") -> dict[str, str]:
    key = study.RunKey("gcf", topo, None, 0.05, 0.1, seed, "random", "sim")
    row = dict.fromkeys(study.RUN_FIELDS, "")
    row.update(key.fields())
    if error:
        row["error"] = error
    else:
        row["converged"] = "false" if t is None else "true"
        row["convergence_time_s"] = "" if t is None else repr(t)
    return row


def test_summary_statistics() -> None:
    times = [10.0, 12.5, 11.0, 15.25]
    rows = [_row(s, "flat", t) for s, t in enumerate(times)]
    rows += [_row(9, "flat", None), _row(10, "flat", None, error="KilledWorker: gone")]
    rows += [_row(0, "grouped", 7.0), _row(1, "grouped", None)]
    points = {p["topology"]: p for p in study.summarise(rows)}
    flat = points["flat"]
    assert (flat["runs"], flat["failed"], flat["converged"]) == (6, 1, 4)
    assert flat["share_converged"] == pytest.approx(4 / 5)  # failed runs are not counted
    mean, sd = float(np.mean(times)), float(np.std(times, ddof=1))
    half = stats.t.ppf(0.975, 3) * sd / 2.0
    assert flat["mean_s"] == pytest.approx(mean)
    assert flat["median_s"] == pytest.approx(statistics.median(times))
    assert flat["ci95_low_s"] == pytest.approx(mean - half)
    assert flat["ci95_high_s"] == pytest.approx(mean + half)
    grouped = points["grouped"]
    assert grouped["share_converged"] == 0.5 and grouped["mean_s"] == 7.0
    assert grouped["ci95_low_s"] is None  # one converged run has no interval
    assert flat["latency_s"] == "0.05" and "seed" not in flat


def _write(path: Path, rows: list[dict[str, str]]) -> None:
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, study.RUN_FIELDS)
        w.writeheader()
        w.writerows(rows)


def test_runs_file_repairs_a_torn_line_and_retries_failures(tmp_path: Path) -> None:
    path = tmp_path / "runs.csv"
    assert study.read_runs(path) == []
    good = [_row(0, "flat", 5.0), _row(1, "flat", None)]
    _write(path, [*good, _row(2, "flat", None, error="RuntimeError: boom")])
    with open(path, "a") as f:
        f.write("gcf,flat,,0.05,0.1,3,ran")  # killed while writing
    rows = study.read_runs(path)
    assert rows == good
    assert path.read_text().endswith("\n") and len(path.read_text().splitlines()) == 3
    path.write_text("law,robots,latency_s\ngcf,,0\n")  # the old sweep.csv
    with pytest.raises(study.StudyError, match="expected a study's runs"):
        study.read_runs(path)
    _write(path, good)
    with open(path, "a") as f:
        f.write("gcf,flat,,x,0.1,3,random,sim,,,,,,,\n")
    with pytest.raises(study.StudyError, match="line 4: not a run's key"):
        study.read_runs(path)


def test_pending_skips_done_runs_and_refuses_another_study(tmp_path: Path) -> None:
    tasks = _tasks([0, 1])
    base = load_scenario(FIG12)
    from gcf_mesh.scenario import StartRegion

    region = StartRegion(REGION, 1.0)
    rows, todo = study.pending(tasks, tmp_path, base, region)
    assert rows == [] and todo == tasks
    _write(tmp_path / "runs.csv", [study.execute(tasks[1])])
    rows, todo = study.pending([*tasks, tasks[0]], tmp_path, base, region)
    assert len(rows) == 1 and [t.key for t in todo] == [tasks[0].key, *[t.key for t in tasks[2:]]]
    with pytest.raises(study.StudyError, match="another scenario file or start region"):
        study.pending(tasks, tmp_path, base, StartRegion((0.0, 1.0, 0.0, 1.0), 0.1))
    other = load_scenario(CONFIGS / "fig11_flat.yaml")
    with pytest.raises(study.StudyError, match="another scenario file"):
        study.pending(tasks, tmp_path, other, None)
    assert study.pending(tasks, tmp_path, base, None)[0] == rows  # file starts: same study


def test_default_topology_of_generated_scenarios() -> None:
    """Without --topology: the file's own; generated scenarios (--robots) take the file's
    section, but an explicit matrix (of the file's robot count) becomes grouped."""
    flat = load_scenario(CONFIGS / "fig11_flat.yaml")
    assert study.default_topology(flat, generated=False) == study.Topology("flat", None)
    assert study.default_topology(flat, generated=True).section == {"mode": "flat"}
    explicit = load_scenario(CONFIGS / "fig08_triangle_column.yaml")
    assert study.default_topology(explicit, generated=False).label == "explicit"
    assert study.default_topology(explicit, generated=True) == study.Topology(
        "grouped", {"mode": "grouped"}
    )


def test_a_points_network_is_the_grid_but_the_files_receivers_stay(tmp_path: Path) -> None:
    """``--latency`` and ``--loss`` set every link; a receiver capacity of the file is the
    study's condition (a complete graph's load), not something the grid may drop."""
    data = yaml.safe_load(FIG12.read_text())
    data["network"] = {
        "default": {"latency": 0.2},
        "links": [{"from": 1, "to": 4, "loss": 0.5}],
        "receiver": {"capacity": 100, "queue": 5},
        "receivers": [{"robot": 3, "capacity": 800}],
    }
    path = tmp_path / "capacity.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    [task] = study.study_tasks(
        load_scenario(path), laws=["gcf"], topologies=study.parse_topologies("flat"),
        robots=[None], latencies=[0.05], losses=[0.1], seeds=[0], starts=None, runtime="sim",
    )  # fmt: skip
    network = yaml.safe_load(study.run_text(task))["network"]
    assert network == {
        "default": {"latency": 0.05, "jitter": 0.01, "loss": 0.1},
        "receiver": {"capacity": 100, "queue": 5},
        "receivers": [{"robot": 3, "capacity": 800}],
    }
    row = study.execute(task)
    spec = parse_scenario(study.run_text(task), "x")
    run = law_of(spec).simulate(spec)
    assert run.extras["receiver_load"]["dropped"] > 0  # the capacity was in force
    assert row["error"] == "" and row["ticks"] == str(len(run.times))


_RELEASE = threading.Event()


def _fake_execute(task: study.Task) -> dict[str, str]:
    """A run: seed 1 fails, seed 2 is still running when Ctrl-C comes (module level: Dask
    pickles the function even for a cluster of threads)."""
    if task.key.seed == 1:
        raise RuntimeError("boom")
    if task.key.seed == 2:
        _RELEASE.wait(30)
    return {"seed": str(task.key.seed)}


def test_results_keep_a_failed_run_and_ctrl_c_is_raised_between_dask_calls(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A run that raises is a result, not a failed study; SIGINT while runs are awaited is
    raised from the study's own loop, never inside a call into Dask (whose event loop would
    then log a failed callback on the terminal), and the handler is restored after."""
    monkeypatch.setattr(study.cluster, "execute", _fake_execute)  # what its loop maps
    # Whatever an earlier test of this process left (SIG_IGN, seen in the whole suite), the
    # handler the study found is the one it must leave.
    earlier = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        _interrupt_the_results()
    finally:
        signal.signal(signal.SIGINT, earlier)


def _interrupt_the_results() -> None:
    from distributed import Client

    with Client(  # type: ignore[no-untyped-call]
        processes=False,
        n_workers=1,
        threads_per_worker=2,
        dashboard_address="127.0.0.1:0",
        scheduler_kwargs={"dashboard": False},
    ) as client:
        grouped = [t for t in _tasks([0, 1, 2]) if t.key.topology == "grouped"]
        results = study.cluster._results(client, grouped)
        got = dict((task.key.seed, r) for task, r in (next(results), next(results)))
        assert got[0] == {"seed": "0"}
        assert isinstance(got[1], RuntimeError) and str(got[1]) == "boom"
        threading.Timer(0.2, os.kill, (os.getpid(), signal.SIGINT)).start()
        with pytest.raises(KeyboardInterrupt) as interrupt:
            next(results)
        _RELEASE.set()
    assert Path(interrupt.traceback[-1].path).as_posix().endswith("gcf_mesh/sweep/cluster.py")
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_cluster_that_cannot_be_reached_is_a_cluster_error_not_bad_input() -> None:
    # In a process of its own: a failed connect leaves distributed's IO loop thread running.
    import socket
    import subprocess
    import sys

    with socket.socket() as s:  # a port of 127.0.0.1 that nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    code = f"""
from gcf_mesh import sweep as study
study.CONNECT_TIMEOUT = 1.0
try:
    with study.dask_client("tcp://127.0.0.1:{port}", 1):
        pass
except study.ClusterError as exc:
    print(type(exc).__name__, isinstance(exc, study.StudyError), exc)
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert proc.stdout.startswith(
        f"ClusterError True --scheduler: cannot reach tcp://127.0.0.1:{port}"
    ), proc.stdout + proc.stderr
