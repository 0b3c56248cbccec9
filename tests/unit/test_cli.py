"""The command line as users call it: real subprocesses, real exit codes and outputs (``sim``
in process, as the fast tier runs it: ``tests/cli_in_process.py``); and, in process, the
checks `up` and `router` make before they start anything."""

from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml

from gcf_mesh import launch
from gcf_mesh.cli import app
from gcf_mesh.generate import generated_scenario, generated_yaml
from gcf_mesh.laws import load_scenario
from gcf_mesh.security import listen_problem
from tests.cli_in_process import gcf_mesh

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
    assert "gcf law (grouping consistent formation" in proc.stdout  # the registry's title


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
    proc = gcf_mesh("sim", str(FIG8), "--json", "--plot", str(png))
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
    proc = gcf_mesh("sim", str(short))
    assert proc.returncode == 1
    assert "did NOT converge" in proc.stdout


def test_sim_law_override() -> None:
    gcf = json.loads(gcf_mesh("sim", str(FIG8), "--json").stdout)
    kan = json.loads(gcf_mesh("sim", str(FIG8), "--json", "--law", "kanayama").stdout)
    assert gcf["law"] == "gcf" and kan["law"] == "kanayama"
    assert gcf["convergence_time"] != kan["convergence_time"]
    lpsi = json.loads(gcf_mesh("sim", str(FIG8), "--json", "--law", "lpsi").stdout)
    assert lpsi["law"] == "lpsi" and lpsi["convergence_time"] == 9.75  # the README's table
    bad = gcf_mesh("sim", str(FIG8), "--law", "pid")
    assert bad.returncode == 2 and "--law: expected one of gcf, kanayama, lpsi" in bad.stderr
    pfc = gcf_mesh("sim", str(CONFIGS / "fig13_spiral_pfc.yaml"), "--law", "gcf")
    assert pfc.returncode == 2 and "pfc scenarios run only under pfc" in pfc.stderr


def test_sim_runs_pfc_files() -> None:
    proc = gcf_mesh("sim", str(CONFIGS / "fig13_spiral_pfc.yaml"), "--json")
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


# --- In process: the checks `up` and `router` make before anything starts -----------------


def cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """``gcf-mesh ARGS`` in this process (the object the script calls)."""
    with pytest.raises(SystemExit) as info:
        app(list(args), prog_name="gcf-mesh")
    out = capsys.readouterr()
    code = info.value.code
    return (code if isinstance(code, int) else 1), out.out, out.err


@pytest.fixture
def started(monkeypatch: pytest.MonkeyPatch) -> list[dict[str, Any]]:
    """Replaces run_up (and the router's serve): records what would have started."""
    calls: list[dict[str, Any]] = []

    def fake_run_up(scenario: Any, run: str, runs_dir: Path, **kwargs: Any) -> int:
        calls.append({"scenario": scenario, "run": run, "runs_dir": runs_dir, **kwargs})
        return 0

    def fake_serve(listen: Any, connect: Any, overrides: Any, denials: Any) -> int:
        calls.append({"listen": listen, "overrides": overrides})
        return 0

    import gcf_mesh.nodes.router

    monkeypatch.setattr(launch, "run_up", fake_run_up)
    monkeypatch.setattr(gcf_mesh.nodes.router, "serve", fake_serve)
    return calls


def refused(code: int, out: str, err: str, *words: str) -> None:
    assert code == 2, (code, out, err)
    assert len(err.splitlines()) == 1 and err.startswith("gcf-mesh: error: "), err
    for w in words:
        assert w in err, err


@pytest.mark.parametrize(
    ("endpoints", "users", "tls", "ok"),
    [
        (["tcp/127.0.0.1:7447"], False, False, True),
        (["tcp/127.3.2.1:0"], False, False, True),
        (["tcp/[::1]:7447", "udp/localhost:7447"], False, False, True),
        (["tcp/0.0.0.0:7447"], False, False, False),
        (["tcp/[::]:7447"], False, False, False),
        (["tcp/192.168.1.5:7447"], False, False, False),
        (["tcp/robots.example.org:7447"], False, False, False),
        (["tcp/127.0.0.1:1", "tcp/10.0.0.1:7447"], False, False, False),
        (["tcp/0.0.0.0:7447"], True, False, True),
        (["tls/0.0.0.0:7447", "quic/0.0.0.0:7448"], False, True, True),
        (["tcp/0.0.0.0:7447"], False, True, False),  # --tls guards tls/ endpoints only
    ],
)
def test_listen_needs_credentials_off_loopback(
    endpoints: list[str], users: bool, tls: bool, ok: bool
) -> None:
    problem = listen_problem(endpoints, users, tls)
    assert (problem is None) == ok, problem
    if problem is not None:
        assert "--insecure" in problem and "--users" in problem


def test_up_refuses_an_open_listen_unless_insecure(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], started: list[dict[str, Any]]
) -> None:
    runs = tmp_path / "runs"
    base = ["up", str(FIG8), "--headless", "--runs-dir", str(runs), "--listen"]
    refused(*cli(capsys, *base, "tcp/0.0.0.0:7447"), "--insecure", "tcp/0.0.0.0:7447")
    assert not runs.exists() and not started
    code, _, err = cli(capsys, *base, "tcp/0.0.0.0:7447", "--insecure")
    assert code == 0, err
    assert started[-1]["join_listen"] == ["tcp/0.0.0.0:7447"]
    users = tmp_path / "robots.txt"
    users.write_text("robot-7:secret\n")
    code, _, err = cli(capsys, *base, "tcp/0.0.0.0:7447", "--users", str(users))
    assert code == 0, err
    code, _, err = cli(capsys, *base, "tcp/127.0.0.1:7447")
    assert code == 0, err


def test_router_refuses_an_open_listen_unless_insecure(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], started: list[dict[str, Any]]
) -> None:
    refused(*cli(capsys, "router", "--listen", "tcp/0.0.0.0:7447"), "--insecure")
    assert not started
    code, _, err = cli(capsys, "router", "--listen", "tcp/0.0.0.0:7447", "--insecure")
    assert code == 0 and started, err
    code, _, err = cli(capsys, "router", "--listen", "tcp/127.0.0.1:7447")
    assert code == 0, err
    users = tmp_path / "robots.txt"
    users.write_text("robot-7:secret\n")
    code, _, err = cli(capsys, "router", "--listen", "tcp/0.0.0.0:7447", "--users", str(users))
    assert code == 0, err


def test_credential_files_must_be_regular_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], started: list[dict[str, Any]]
) -> None:
    import os

    fifo = tmp_path / "users.fifo"
    os.mkfifo(fifo)
    refused(*cli(capsys, "up", str(FIG8), "--users", str(fifo)), "--users", "regular file")
    assert not started


def test_machine_capacity_rule() -> None:
    s = load_scenario(FIG8)  # realtime, 20 Hz
    gb = 2.0**30
    per_robot = 20.0 * (launch.ROBOT_TICK_CPU + launch.MESH_TICK_CPU)  # cores
    two = launch.machine_capacity(s, cores=2, available=24 * gb)[0]
    assert two == int((2 - launch.MESH_IDLE_CORES) / per_robot)
    # What the estimate says of that many robots: they fit in two cores, one more does not.
    assert launch.cpu_estimate(s, two) <= 2.0 < launch.cpu_estimate(s, two + 1)
    assert launch.machine_capacity(s, cores=8, available=24 * gb)[0] > 4 * two
    # Memory: 80 % of 1 GB less 400 MB for the rest, 60 MB a robot.
    limit, why = launch.machine_capacity(s, cores=64, available=1 * gb)
    assert limit == int((0.8 * 1024 - 400) / 60) and "GB available" in why
    # A faster wall clock (time_scale 2: 40 Hz) halves what a core carries.
    fast = dataclasses.replace(s, clock=dataclasses.replace(s.clock, time_scale=2.0))
    assert launch.machine_capacity(fast, cores=2, available=24 * gb)[0] in (two // 2, two // 2 + 1)
    # Two meshes at once (a study's two workers) share the cores and the memory, each with
    # its own router, plant and supervisor.
    half, why = launch.machine_capacity(s, cores=2, available=24 * gb, meshes=2)
    assert half == int((2 - 2 * launch.MESH_IDLE_CORES) / (2 * per_robot)) and half < two / 2
    assert "2 runs at once" in why
    assert launch.machine_capacity(s, cores=64, available=1 * gb, meshes=2)[0] == int(
        (0.8 * 1024 - 2 * 400) / (2 * 60)
    )
    lock = dataclasses.replace(s, clock=dataclasses.replace(s.clock, mode="lockstep"))
    assert launch.machine_capacity(lock, cores=2, available=24 * gb)[0] == two


def test_up_warns_before_a_run_that_may_not_keep_real_time() -> None:
    s = load_scenario(FIG8)
    assert launch.load_warning(s, cores=2) is None  # 5 robots
    per_robot = launch.cpu_estimate(s, 1) - launch.MESH_IDLE_CORES
    n = int((1.75 - launch.MESH_IDLE_CORES) / per_robot)  # 80-90 % of two cores
    many = dataclasses.replace(s, robots=s.robots[:1] * n)  # only the count matters here
    tight = launch.load_warning(many, cores=2)
    assert tight is not None and "may not keep real time" in tight, tight
    assert f"{launch.cpu_estimate(many):.1f} of this machine's 2 cores" in tight
    assert "will not keep real time" in (launch.load_warning(many, cores=1) or "")
    lock = dataclasses.replace(many, clock=dataclasses.replace(s.clock, mode="lockstep"))
    assert launch.load_warning(lock, cores=1) is None  # lockstep waits: never late


def test_up_refuses_more_robots_than_the_machine_runs_unless_forced(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    started: list[dict[str, Any]],
) -> None:
    monkeypatch.setattr(launch, "_usable_cores", lambda: 1)
    monkeypatch.setattr(launch, "_available_bytes", lambda: 24 * 2.0**30)
    path = tmp_path / "g30.yaml"
    path.write_text(generated_yaml(30))
    runs = tmp_path / "runs"
    args = ["up", str(path), "--headless", "--runs-dir", str(runs)]
    limit = launch.machine_capacity(generated_scenario(30), cores=1)[0]
    assert limit < 30
    refused(*cli(capsys, *args), "30 robot processes", f"at most {limit}", "--force")
    assert not runs.exists() and not started
    code, _, err = cli(capsys, *args, "--force")
    assert code == 0 and len(started[-1]["scenario"].robots) == 30, err
    assert "the run will not keep real time" in err  # forced: said before the start


def test_up_max_robots(capsys: pytest.CaptureFixture[str], started: list[dict[str, Any]]) -> None:
    refused(*cli(capsys, "up", str(FIG8), "--max-robots", "4"), "--max-robots", "5 robots")
    refused(*cli(capsys, "up", str(FIG8), "--max-robots", "1001"), "--max-robots", "1000")
    assert not started
    assert cli(capsys, "up", str(FIG8), "--max-robots", "25")[0] == 0
    assert started[-1]["max_robots"] == 25
    assert cli(capsys, "up", str(FIG8))[0] == 0
    assert started[-1]["max_robots"] is None  # the supervisor's own default


def test_up_options_are_validated_with_the_scenario(
    capsys: pytest.CaptureFixture[str], started: list[dict[str, Any]]
) -> None:
    # 20 Hz at 60 x real time would be a 0.8 ms wall-clock tick.
    refused(*cli(capsys, "up", str(FIG8), "--time-scale", "60"), "clock.time_scale")
    refused(*cli(capsys, "up", str(FIG8), "--time-scale", "1e9"), "--time-scale")
    refused(*cli(capsys, "up", str(FIG8), "--seed", "-1"), "--seed")
    refused(*cli(capsys, "up", str(FIG8), "--seed", str(2**64)), "--seed")
    refused(*cli(capsys, "up", str(FIG8), "--clock", "fast"), "--clock")
    assert not started
    code, _, err = cli(capsys, "up", str(FIG8), "--seed", "5", "--clock", "lockstep")
    assert code == 0, err
    s = started[-1]["scenario"]
    assert s.seed == 5 and s.clock.mode == "lockstep"
    # What the processes will read is the scenario as overridden and validated.
    assert yaml.safe_load(s.text)["seed"] == 5


@pytest.mark.parametrize(
    "name", ["--run=-h", "--run=--help", "--run=.x", "--run=a/b", "--run=" + "r" * 101]
)
def test_up_run_names_cannot_look_like_options(
    capsys: pytest.CaptureFixture[str], started: list[dict[str, Any]], name: str
) -> None:
    refused(*cli(capsys, "up", str(FIG8), name), "--run")
    assert not started


def test_default_run_name_of_the_longest_scenario_name_is_valid(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], started: list[dict[str, Any]]
) -> None:
    path = tmp_path / "long.yaml"
    path.write_text(FIG8.read_text().replace("name: fig08-triangle-column", "name: " + "n" * 64))
    code, _, err = cli(capsys, "up", str(path))
    assert code == 0, err
    assert started[-1]["run"].startswith("n" * 64 + "-")


def test_a_study_of_processes_counts_the_meshes_its_workers_run_at_once(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """``sweep --runtime up --workers 2`` runs two meshes at once on this machine: a run that
    fits alone but not twice over is refused before any worker starts, saying why."""
    monkeypatch.setattr(launch, "_usable_cores", lambda: 64)
    monkeypatch.setattr(launch, "_available_bytes", lambda: 1500 * 2.0**20)
    s = load_scenario(FIG8)
    n = len(s.robots)
    assert launch.machine_capacity(s)[0] >= n > launch.machine_capacity(s, meshes=2)[0]
    out = tmp_path / "study"
    args = ["sweep", str(FIG8), "--runtime", "up", "--latency", "0", "--loss", "0"]
    code, stdout, err = cli(capsys, *args, "--workers", "2", "--out", str(out))
    refused(code, stdout, err, f"{n} robot processes", "2 runs at once", "fewer --workers")
    assert not (out / "runs.csv").exists()


# --- Endpoints: one check for every --connect and --listen ---------------------------------


@pytest.fixture
def sessions(monkeypatch: pytest.MonkeyPatch, started: list[dict[str, Any]]) -> list[str]:
    """Replaces what robot, formation and view open (and, through ``started``, what up and
    router start): records which would have been opened."""
    import gcf_mesh.nodes.formation_client
    import gcf_mesh.nodes.join
    import gcf_mesh.nodes.viewer

    opened: list[str] = []
    for module, name in (
        (gcf_mesh.nodes.join, "join_session"),
        (gcf_mesh.nodes.formation_client, "request_formation"),
        (gcf_mesh.nodes.viewer, "view_session"),
    ):
        monkeypatch.setattr(module, name, lambda *a, n=name, **k: opened.append(n) or 0)
    return opened


@pytest.mark.parametrize("endpoint", ["127.0.0.1:7999", "tcp/127.0.0.1", "tcp/127.0.0.1:99999"])
@pytest.mark.parametrize(
    ("option", "args"),
    [
        ("--connect", ["robot", "--timeout", "1"]),
        ("--connect", ["view", "r1", "--timeout", "1"]),
        ("--connect", ["formation", "r1", "--group", "a", "--shape", "line", "--timeout", "1"]),
        ("--connect", ["router", "--listen", "tcp/127.0.0.1:0"]),
        ("--listen", ["router"]),
        ("--listen", ["up", str(FIG8), "--headless"]),
    ],
    ids=["robot", "view", "formation", "router --connect", "router --listen", "up --listen"],
)
def test_every_connect_and_listen_takes_only_protocol_host_port(
    capsys: pytest.CaptureFixture[str],
    started: list[dict[str, Any]],
    sessions: list[str],
    option: str,
    args: list[str],
    endpoint: str,
) -> None:
    """Issue 24: ``robot --connect 127.0.0.1:7999`` (no ``tcp/``) was "no router answered",
    exit 3, with a Rust source path; it is bad input, refused before anything opens."""
    refused(*cli(capsys, *args, option, endpoint), option, "expected tcp/HOST:PORT", endpoint)
    assert not started and not sessions


def test_robot_without_a_protocol_is_bad_input_not_an_absent_router() -> None:
    proc = run("robot", "--connect", "127.0.0.1:7999", "--timeout", "1")
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr == (
        "gcf-mesh: error: --connect: expected tcp/HOST:PORT (or tls/, udp/, quic/; a port up "
        "to 65535) such as tcp/127.0.0.1:7447, got '127.0.0.1:7999'\n"
    )
