"""Validation is a contract: a corpus of malformed scenarios through the real command line.

Every case must give exit code 2 and exactly one line on stderr, ``gcf-mesh: error: FILE:
FIELD: what was expected``, naming the file and the field, with no traceback and nothing on
stdout. The command line runs in process (``app([...])``, the very object the
``gcf-mesh`` script calls) so the corpus is cheap; a few cases also go through a real
``python -m gcf_mesh`` process. For the cases that used to pass ``validate`` and then fail
(or hang) in ``sim`` or ``up``, those commands must refuse them too, before anything starts:
no simulation, no run folder, no child process.
"""

from __future__ import annotations

import copy
import os
import shutil
import subprocess
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml

from gcf_mesh.cli import app
from gcf_mesh.generate import generated_yaml
from tests.unit.test_scenario import BASE  # the smallest valid GCF scenario

CONFIGS = Path(__file__).resolve().parents[2] / "configs"

PFC_BASE: dict[str, Any] = yaml.safe_load((CONFIGS / "fig13_spiral_pfc.yaml").read_text())

_DELETE = object()


def _apply(data: dict[str, Any], path: str, value: Any) -> None:
    *parents, last = path.split(".")
    node: Any = data
    for key in parents:
        node = node[int(key)] if key.isdigit() else node.setdefault(key, {})
    if value is _DELETE:
        del node[last]
    elif last.isdigit():
        node[int(last)] = value
    else:
        node[last] = value


def gcf(**changes: Any) -> str:
    """BASE with ``changes`` applied; keys are dotted paths with ``__`` for the dots."""
    data = copy.deepcopy(BASE)
    for path, value in changes.items():
        _apply(data, path.replace("__", "."), value)
    return yaml.safe_dump(data, sort_keys=False)


def pfc(**changes: Any) -> str:
    data = copy.deepcopy(PFC_BASE)
    for path, value in changes.items():
        _apply(data, path.replace("__", "."), value)
    return yaml.safe_dump(data, sort_keys=False)


def edit(fn: Callable[[dict[str, Any]], None], base: dict[str, Any] = BASE) -> str:
    data = copy.deepcopy(base)
    fn(data)
    return yaml.safe_dump(data, sort_keys=False)


def many_robots(n: int, **time: float) -> Callable[[Path], Path]:
    """A generated team of ``n`` robots, written when its case runs (generating it takes
    seconds: at collection, every xdist worker would pay them)."""

    def write(folder: Path) -> Path:
        data = yaml.safe_load(generated_yaml(n))
        data["time"].update(time)
        path = folder / "bad scenario.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
        return path

    return write


def padded(size: int) -> str:
    text = gcf()
    return text + ("# " + "x" * 77 + "\n") * (size // 80 + 1)


def explicit(matrix: list[list[float]]) -> str:
    return gcf(topology={"mode": "explicit", "adjacency": matrix})


Content = str | bytes | Callable[[Path], Path]


@dataclass(frozen=True)
class Case:
    id: str
    content: Content
    field: str  # the field the message must name ("" for the file itself)
    words: str  # what it must say

    def write(self, folder: Path) -> Path:
        if callable(self.content):
            return self.content(folder)
        path = folder / "bad scenario.yaml"
        if isinstance(self.content, bytes):
            path.write_bytes(self.content)
        else:
            path.write_text(self.content, encoding="utf-8")
        return path


def _fifo(folder: Path) -> Path:
    path = folder / "pipe.yaml"
    os.mkfifo(path)
    return path


def _dev_zero(folder: Path) -> Path:
    path = folder / "zero.yaml"
    path.symlink_to("/dev/zero")
    return path


def _directory(folder: Path) -> Path:
    path = folder / "dir.yaml"
    path.mkdir()
    return path


def _missing(folder: Path) -> Path:
    return folder / "missing.yaml"


def _newline_name(folder: Path) -> Path:
    path = folder / "two\nlines.yaml"
    path.write_text("- not a mapping\n")
    return path


def _bomb() -> str:
    """A billion laughs: nine levels of nine aliases, read once each."""
    lines = ["a0: &a0 [1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    for k in range(1, 9):
        lines.append(f"a{k}: &a{k} [" + ", ".join([f"*a{k - 1}"] * 9) + "]")
    return "\n".join(lines) + "\n" + gcf().replace("robots:", "robots: *a8\nold_robots:", 1)


DEEP = "name: deep\nx: " + "[" * 50_000 + "]" * 50_000 + "\n"
BIG_INT = gcf().replace("name: base", "name: base\nseed: " + "9" * 5000)
DUPLICATE = gcf().replace("  dt: 0.05\n", "  dt: 0.05\n  dt: 0.1\n")
DUPLICATE_NESTED = gcf().replace("- id: 2\n", "- id: 2\n  id: 4\n")
X_HUGE = gcf(robots__1__pose=[1e308, 0.0, 0.0])

CASES: list[Case] = [
    # --- what the hostile tester measured (used to crash, hang or pass and then fail) ---
    Case("deep nesting", DEEP, "line 2", "nested at most"),
    Case("5000-digit integer", BIG_INT, "seed", "at most 32 digits"),
    Case("duration 1e12", gcf(time__duration=1e12), "time.duration", "<= 1e+06"),
    Case("dt 1e-9", gcf(time__dt=1e-9), "time.dt", ">= 0.001"),
    Case("time_scale 1e9", gcf(clock={"time_scale": 1e9}), "clock.time_scale", "<= 100"),
    Case("id 10^30", gcf(robots__2__id=10**30), "robots[2].id", "<= 2147483647"),
    Case("id 2^31", gcf(robots__2__id=2**31), "robots[2].id", "<= 2147483647"),
    Case(
        "latency 1e308",
        gcf(network={"default": {"latency": 1e308}}),
        "network.default.latency",
        "<= 10",
    ),
    Case("k_x 1e308", gcf(controller__gains__k_x=1e308), "controller.gains.k_x", "<= 1000"),
    Case("leader v 1e308", gcf(leader__path__v=1e308), "leader.path.v", "<= 100"),
    Case("name --help", gcf(name="--help"), "name", "start with '-'"),
    Case("name -h", gcf(name="-h"), "name", "start with '-'"),
    Case("name of 4000 characters", gcf(name="a" * 4000), "name", "at most 64"),
    Case("named pipe", _fifo, "", "named pipe"),
    Case("symlink to /dev/zero", _dev_zero, "", "character device"),
    Case("100,000 robots", lambda f: _write(f, _robots_text(100_000)), "", "bytes"),
    Case("1,001 robots", many_robots(1001), "robots", "at most 1000 robots"),
    Case("padded to over 1 MB", padded(1_100_000), "", "at most 1000000 bytes"),
    Case("duplicate key", DUPLICATE, "time.dt", "duplicate key"),
    Case("duplicate key in a list item", DUPLICATE_NESTED, "robots[1].id", "duplicate key"),
    # --- YAML 1.1's readings, where scenario files are YAML 1.2 (issue 27, item 7) ---
    Case(
        "duration 1:00 (base 60)",
        gcf().replace("duration: 5.0", "duration: 1:00"),
        "time.duration",
        "YAML 1.1 reads it in base 60 (60), YAML 1.2 as a string; write 60",
    ),
    Case(
        "dt 0:00.05 (base 60)",
        gcf().replace("dt: 0.05", "dt: 0:00.05"),
        "time.dt",
        "in base 60 (0.05)",
    ),
    Case(
        "merge key",
        gcf().replace("- id: 2\n", "- <<: {id: 2}\n  pose: [-1.0, 1.0, 0.0]\n", 1),
        "robots[1].<<",
        "got a merge key ('<<')",
    ),
    Case(
        "merge key of an alias",
        gcf()
        .replace("time:\n", "time: &t\n")
        .replace("convergence:\n", "again:\n  <<: *t\nconvergence:\n"),
        "again.<<",
        "YAML 1.2 has no merge keys",
    ),
    Case(
        "seed 010 (octal)", gcf(seed="SEED").replace("SEED", "010"), "seed", "octal in YAML 1.1 (8)"
    ),
    Case("seed 1_000", gcf(seed="SEED").replace("SEED", "1_000"), "seed", "reads it as 1000"),
    Case("seed 0b11", gcf(seed="SEED").replace("SEED", "0b11"), "seed", "in binary (3)"),
    Case(
        "loop yes",
        gcf(leader={"path": {"type": "waypoints", "points": [[1, 0]], "loop": "LOOP"}}).replace(
            "LOOP", "yes"
        ),
        "leader.path.loop",
        "as the boolean true, YAML 1.2 as a string; write true",
    ),
    Case("pose x 1e308", X_HUGE, "robots[1].pose[0]", "within +-1e+06"),
    Case("directory", _directory, "", "directory"),
    Case("missing file", _missing, "", "file not found"),
    Case("not UTF-8", b"name: \xff\xfe\n", "", "UTF-8"),
    # --- time and clock ---
    Case("dt 100", gcf(time__dt=100.0), "time.dt", "<= 10"),
    Case(
        "physics_dt too fine",
        gcf(time={"dt": 1.0, "physics_dt": 0.005, "duration": 5.0}),
        "time.physics_dt",
        "at most 100 physics steps",
    ),
    Case("physics_dt 1e-6", gcf(time__physics_dt=1e-6), "time.physics_dt", ">= 0.001"),
    Case(
        "10^8 ticks",
        gcf(time={"dt": 0.001, "duration": 1e5}),
        "time.duration",
        "at most 10000000 ticks",
    ),
    Case(
        "too many robot-ticks",
        many_robots(200, duration=2000.0),
        "time.duration",
        "robot-ticks",
    ),
    Case(
        "drives beyond the coordinates",
        gcf(robot_defaults={"v_max": 100.0}, time__duration=2e4),
        "time.duration",
        "could drive",
    ),
    Case(
        "turns beyond the angles",
        gcf(robot_defaults={"v_max": 0.001, "omega_max": 100.0}, time__duration=2e4),
        "time.duration",
        "could turn",
    ),
    Case(
        "wall tick under 1 ms",
        gcf(clock={"mode": "realtime", "time_scale": 60.0}),
        "clock.time_scale",
        "wall-clock tick",
    ),
    Case("time_scale 0", gcf(clock={"time_scale": 0.0}), "clock.time_scale", ">= 0.001"),
    Case("hold 1e12", gcf(convergence__hold=1e12), "convergence.hold", "<= 1e+06"),
    Case("tolerance 1e308", gcf(convergence__tolerance=1e308), "convergence.tolerance", "<="),
    Case("duration NaN", gcf(time__duration=float("nan")), "time.duration", "finite"),
    # --- robots ---
    Case("v_max 101", gcf(robots__0__v_max=101.0), "robots[0].v_max", "<= 100"),
    Case(
        "omega_max 1000 by default",
        gcf(robot_defaults={"omega_max": 1000.0}),
        "robot_defaults.omega_max",
        "<= 100",
    ),
    Case("heading 1e7", gcf(robots__0__pose=[0.0, 0.0, 1e7]), "robots[0].pose[2]", "+-1e+06"),
    Case("d 1e308", gcf(d=1e308), "d", "<= 10"),
    Case("seed -1", gcf(seed=-1), "seed", ">= 0"),
    Case("seed 2^64", gcf(seed=2**64), "seed", "<= 9223372036854775807"),
    Case(
        "hex integer of 40 digits",
        gcf().replace("id: 1\n", "id: 0x" + "f" * 40 + "\n"),
        "robots[0].id",
        "digits",
    ),
    # --- names and text ---
    Case("name with a slash", gcf(name="a/b"), "name", "letters, digits"),
    Case("name starting with a dot", gcf(name=".hidden"), "name", "start with"),
    Case("empty name", gcf(name=""), "name", "non-empty"),
    Case("group name -x", gcf(groups__0__name="-x"), "groups[0].name", "start with '-'"),
    Case("group name too long", gcf(groups__0__name="g" * 65), "groups[0].name", "at most 64"),
    Case(
        "description of 20,000 characters",
        gcf(description="d" * 20_000),
        "description",
        "at most 10000",
    ),
    Case("unknown key with a newline", gcf(**{"a\nb": 1}), "a\\nb", "unknown key"),
    # --- leader path ---
    Case(
        "circle omega 1000",
        gcf(leader__path={"type": "circle", "v": 1.0, "omega": 1e3}),
        "leader.path.omega",
        "<= 100",
    ),
    Case(
        "goal speed 1e9",
        gcf(leader__path={"type": "goal", "point": [5.0, 0.0], "m": 1e9}),
        "leader.path.m",
        "<= 100",
    ),
    Case(
        "goal gain 1e308",
        gcf(leader__path={"type": "goal", "point": [5.0, 0.0], "k": 1e308}),
        "leader.path.k",
        "<= 1000",
    ),
    Case(
        "goal beyond 1e6 m",
        gcf(leader__path={"type": "goal", "point": [1e7, 0.0]}),
        "leader.path.point[0]",
        "+-1e+06",
    ),
    Case(
        "waypoint 1e308",
        gcf(leader__path={"type": "waypoints", "points": [[1e308, 0.0]]}),
        "leader.path.points[0][0]",
        "+-1e+06",
    ),
    Case(
        "10,001 waypoints",
        gcf(leader__path={"type": "waypoints", "points": [[1.0, 0.0]] * 10_001}),
        "leader.path.points",
        "at most 10000",
    ),
    Case("leader id 2^40", gcf(leader__id=2**40), "leader.id", "<= 2147483647"),
    # --- controller and formation ---
    Case(
        "k_a tiny",
        gcf(controller__gains__k_a=1e-9, controller__gains__k_b=1.0),
        "controller.gains.k_a",
        ">= 0.001",
    ),
    Case("k_y infinite", gcf().replace("k_y: 1.0", "k_y: .inf"), "controller.gains.k_y", "finite"),
    Case("max_age 1e6", gcf(controller__max_age=1e6), "controller.max_age", "<= 60"),
    # Validated once, then under up every state was stale and the run could not converge.
    Case("max_age below dt", gcf(controller__max_age=1e-4), "controller.max_age", ">= 0.05"),
    Case(
        "spacing 1e308",
        gcf(groups__0__formation__spacing=1e308),
        "groups[0].formation.spacing",
        "<=",
    ),
    Case(
        "formation beyond 1e6 m",
        gcf(groups__0__formation__spacing=1e6),
        "groups[0].formation",
        "reference point",
    ),
    Case(
        "slot 1e7",
        gcf(groups__0__formation={"slots": {2: [1e7, 0.0], 3: [-1.0, 0.0]}}),
        "groups[0].formation.slots.2[0]",
        "+-1e+06",
    ),
    Case(
        "offset 1e308",
        gcf(groups__0__formation__offset=[1e308, 0.0]),
        "groups[0].formation.offset[0]",
        "+-1e+06",
    ),
    Case(
        "adjacency weight 1e308",
        explicit([[0, 0, 0], [1e308, 0, 0], [1, 0, 0]]),
        "topology.adjacency[1][0]",
        "<= 1000",
    ),
    # --- network ---
    Case(
        "jitter 100 s",
        gcf(network={"default": {"jitter": 100.0}}),
        "network.default.jitter",
        "<= 10",
    ),
    Case(
        "burst probability 2",
        gcf(network={"default": {"burst": {"p_good_to_bad": 2.0, "p_bad_to_good": 0.3}}}),
        "network.default.burst.p_good_to_bad",
        "<= 1",
    ),
    Case(
        "link latency 11 s",
        gcf(network={"links": [{"from": 1, "to": 2, "latency": 11.0}]}),
        "network.links[0].latency",
        "<= 10",
    ),
    Case(
        "link end a list",
        gcf(network={"links": [{"from": [1], "to": 2}]}),
        "network.links[0].from",
        "robot id",
    ),
    Case(
        "link end a float",
        gcf(network={"links": [{"from": 1.5, "to": 2}]}),
        "network.links[0].from",
        "robot id",
    ),
    Case(
        "latency NaN",
        gcf().replace("name: base", "name: base\nnetwork: {default: {latency: .nan}}"),
        "network.default.latency",
        "finite",
    ),
    # --- YAML itself ---
    Case("billion laughs", _bomb(), "robots[0]", "expected a mapping"),
    Case(
        "recursive alias",
        gcf().replace("robots:", "robots: &r [*r]\nold:", 1),
        "robots[0]",
        "expected a mapping",
    ),
    Case(
        "python tag",
        gcf(name="x").replace("name: x", "name: !!python/object:os.system x"),
        "line 1",
        "malformed YAML",
    ),
    Case("two documents", gcf() + "---\nname: other\n", "line", "malformed YAML"),
    Case("tab indentation", "name: x\ntime:\n\tdt: 0.05\n", "line 3", "malformed YAML"),
    Case(
        "impossible date",
        gcf(description="x").replace("description: x", "description: 2001-13-45"),
        "description",
        "valid date",
    ),
    Case("NUL character", "name: a\x00b\n", "character 8", "unacceptable character"),
    Case("unhashable key", "? [1, 2]\n: 3\n", "line 1", "unhashable key"),
    Case("empty file", "", "(top level)", "expected a mapping"),
    Case("file name with a newline", _newline_name, "(top level)", "expected a mapping"),
    # --- PFC files ---
    Case("pfc d 0", pfc(d=0.0), "d", ">= 0.001"),
    Case("pfc k_r 1e308", pfc(pfc__k_r=1e308), "pfc.k_r", "<= 1000"),
    Case(
        "pfc target speed 1000",
        pfc(pfc__target_velocity=[1e3, 0.0]),
        "pfc.target_velocity[0]",
        "+-100",
    ),
    Case(
        "pfc ring beyond 1e6 m",
        pfc(pfc__spiral={"r0": 1.0, "growth": 5e5}),
        "pfc.spiral",
        "could lie",
    ),
    Case(
        "pfc one robot",
        edit(lambda d: d.update(robots=d["robots"][:1]), PFC_BASE),
        "robots",
        "at least 2",
    ),
    Case(
        "pfc duplicate key",
        pfc().replace("  k_r: 1.0\n", "  k_r: 1.0\n  k_r: 2.0\n"),
        "pfc.k_r",
        "duplicate key",
    ),
]


def _robots_text(n: int) -> str:
    """``n`` robots in one group, flow style (about 30 bytes each)."""
    robots = "".join(f"  - {{id: {i}, pose: [{-i}, 0, 0]}}\n" for i in range(1, n + 1))
    return gcf().replace("robots:\n", "robots:\n" + robots + "old_robots:\n", 1)


def _write(folder: Path, text: str) -> Path:
    path = folder / "big.yaml"
    path.write_text(text)
    return path


def cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """``gcf-mesh ARGS`` in this process: exit code, stdout, stderr."""
    with pytest.raises(SystemExit) as info:
        app(list(args), prog_name="gcf-mesh")
    out = capsys.readouterr()
    code = info.value.code
    return (code if isinstance(code, int) else 1), out.out, out.err


def assert_one_line_error(code: int, out: str, err: str, path: Path, case: Case) -> None:
    assert code == 2, (code, out, err)
    lines = err.splitlines()
    assert len(lines) == 1, err
    line = lines[0]
    assert line.startswith("gcf-mesh: error: "), line
    shown = str(path).replace("\n", "\\n")
    assert shown in line, line
    assert f"{shown}: {case.field}" in line if case.field else True, line
    assert case.words in line, line
    assert "Traceback" not in err and out == ""


def test_corpus_is_big_enough() -> None:
    assert len({c.id for c in CASES}) == len(CASES) >= 60


def test_base_files_are_valid(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    for name, text in (("gcf", gcf()), ("pfc", pfc())):
        path = tmp_path / f"{name}.yaml"
        path.write_text(text)
        code, out, err = cli(capsys, "validate", str(path))
        assert code == 0 and ": ok: " in out, err


@pytest.mark.timeout(60)
@pytest.mark.parametrize("case", CASES, ids=lambda c: c.id)
def test_validate_refuses_in_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], case: Case
) -> None:
    path = case.write(tmp_path)
    code, out, err = cli(capsys, "validate", str(path))
    assert_one_line_error(code, out, err, path, case)


# The cases that used to be accepted and then failed (or hung, or crashed) in sim or up.
STARTED_BEFORE = [
    "deep nesting",
    "5000-digit integer",
    "duration 1e12",
    "dt 1e-9",
    "time_scale 1e9",
    "id 2^31",
    "latency 1e308",
    "k_x 1e308",
    "leader v 1e308",
    "name --help",
    "name of 4000 characters",
    "named pipe",
    "pose x 1e308",
    "duplicate key",
    "padded to over 1 MB",
]
RUN_CASES = [c for c in CASES if c.id in STARTED_BEFORE]


def test_run_cases_exist() -> None:
    assert len(RUN_CASES) == len(STARTED_BEFORE)


class Started(AssertionError):
    """Something was started that validation should have prevented."""


def _forbid_starting(monkeypatch: pytest.MonkeyPatch) -> None:
    def started(*args: Any, **kwargs: Any) -> Any:
        raise Started(f"started {args!r}")

    import dataclasses

    import gcf_mesh.launch
    from gcf_mesh.laws import LAWS

    for name, law in LAWS.items():
        monkeypatch.setitem(LAWS, name, dataclasses.replace(law, simulate=started))
    monkeypatch.setattr(gcf_mesh.launch, "run_up", started)
    monkeypatch.setattr(subprocess, "Popen", started)


@pytest.mark.timeout(60)
@pytest.mark.parametrize("case", RUN_CASES, ids=lambda c: c.id)
def test_sim_and_up_refuse_before_starting(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    case: Case,
) -> None:
    _forbid_starting(monkeypatch)
    path = case.write(tmp_path)
    code, out, err = cli(capsys, "sim", str(path))
    assert_one_line_error(code, out, err, path, case)
    runs = tmp_path / "runs"
    code, out, err = cli(capsys, "up", str(path), "--headless", "--runs-dir", str(runs))
    assert_one_line_error(code, out, err, path, case)
    assert not runs.exists()


SUBPROCESS_CASES = [
    c
    for c in CASES
    if c.id
    in (
        "deep nesting",
        "5000-digit integer",
        "named pipe",
        "duplicate key",
        "file name with a newline",
    )
]


@pytest.mark.timeout(120)
@pytest.mark.parametrize("case", SUBPROCESS_CASES, ids=lambda c: c.id)
def test_real_process_refuses_in_one_line(tmp_path: Path, case: Case) -> None:
    path = case.write(tmp_path)
    proc = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "validate", str(path)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert_one_line_error(proc.returncode, proc.stdout, proc.stderr, path, case)


def test_unreadable_file_is_one_line(tmp_path: Path) -> None:
    """typer's own check of the argument used to answer with a boxed usage message."""
    path = tmp_path / "secret.yaml"
    path.write_text(gcf())
    path.chmod(0)
    command = [sys.executable, "-m", "gcf_mesh", "validate", str(path)]
    if os.geteuid() == 0:  # root reads any file: ask as nobody
        if shutil.which("setpriv") is None:
            pytest.skip("running as root without setpriv")
        command = ["setpriv", "--reuid=65534", "--regid=65534", "--clear-groups", *command]
    proc = subprocess.run(command, capture_output=True, text=True, timeout=60, cwd="/")
    case = Case("unreadable", "", "", "cannot read: Permission denied")
    assert_one_line_error(proc.returncode, proc.stdout, proc.stderr, path, case)


@pytest.mark.parametrize(
    "args",
    [
        ("validate",),
        ("up", "FILE", "--seed", "abc"),
        ("sim", "FILE", "--no-such-option"),
        ("up", "FILE", "--max-robots", "9" * 5000),
        ("no-such-command",),
    ],
    ids=["missing argument", "seed not a number", "unknown option", "huge option", "command"],
)
def test_usage_errors_are_one_line(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: tuple[str, ...]
) -> None:
    path = tmp_path / "ok.yaml"
    path.write_text(gcf())
    code, out, err = cli(capsys, *(str(path) if a == "FILE" else a for a in args))
    assert code == 2, (code, out, err)
    assert len(err.splitlines()) == 1 and err.startswith("gcf-mesh: error: "), err
    assert "Traceback" not in err
