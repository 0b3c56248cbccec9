"""Progress bars (``gcf_mesh/progress.py``): drawn on a terminal only, never with ``--json``,
never on stdout; what a command prints or writes is the same with or without one.

A terminal is either a rich ``Console(force_terminal=True)`` on a ``StringIO`` (in process,
replacing :func:`gcf_mesh.progress._console`), or a real pseudo-terminal as the stderr of a
``gcf-mesh`` subprocess. Recordings are made by the project's recorder (``record_sim``).
"""

from __future__ import annotations

import csv
import importlib.util
import io
import json
import os
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import pytest
from rich.console import Console

import gcf_mesh.progress as progress
from gcf_mesh.cli import app
from gcf_mesh.recording.reader import read_recording, recover
from tests.unit.test_recording import FIG8, record_sim

ROOT = Path(__file__).resolve().parents[2]
BAR = "━"  # rich's bar is drawn with it


@pytest.fixture(scope="module")
def recording(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("progress") / "run.mcap"
    record_sim(path, 300)
    return path


@pytest.fixture
def terminal(monkeypatch: pytest.MonkeyPatch) -> io.StringIO:
    """stderr is a terminal: bars are drawn into the returned buffer."""
    out = io.StringIO()
    console = Console(file=out, force_terminal=True, width=100, color_system=None)
    monkeypatch.setattr(progress, "_console", lambda: console)
    return out


@pytest.fixture
def any_size(monkeypatch: pytest.MonkeyPatch) -> None:
    """analyze and recover draw a bar for files of any size (the test files are small)."""
    monkeypatch.setattr(progress, "MIN_BYTES", 0)


def cli(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    """``gcf-mesh ARGS`` in process (stderr, as captured, is not a terminal)."""
    with pytest.raises(SystemExit) as info:
        app(list(args), prog_name="gcf-mesh")
    out = capsys.readouterr()
    code = info.value.code
    return (code if isinstance(code, int) else 1), out.out, out.err


# --- The module --------------------------------------------------------------------------


def test_enabled_only_on_a_terminal_and_not_quiet() -> None:
    assert not progress.enabled(io.StringIO())
    assert not progress.enabled(object())  # no isatty at all
    master, slave = os.openpty()
    try:
        with open(slave, "w", closefd=False) as tty:
            assert progress.enabled(tty)
            assert not progress.enabled(tty, quiet=True)
    finally:
        os.close(master)
        os.close(slave)


def test_off_a_terminal_nothing_is_drawn_and_rich_not_imported() -> None:
    code = (
        "import sys, gcf_mesh.progress as p\n"
        "with p.bar('x', 3) as b:\n"
        "    b.advance(); b.update(3)\n"
        "assert list(p.iterate(range(3), 'y')) == [0, 1, 2]\n"
        "print('rich' in sys.modules, b.shown)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=60, cwd=ROOT
    )
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "False False\n" and proc.stderr == ""


def test_on_a_terminal_the_bar_reaches_100_percent(terminal: io.StringIO) -> None:
    assert list(progress.iterate(["a", "b", "c", "d"], "points")) == ["a", "b", "c", "d"]
    drawn = terminal.getvalue()
    assert "points" in drawn and BAR in drawn
    assert "100%" in drawn and "4/4" in drawn


def test_quiet_draws_nothing_even_on_a_terminal(terminal: io.StringIO) -> None:
    with progress.bar("x", 10, quiet=True) as b:
        b.advance(10)
    assert list(progress.iterate(range(3), "y", quiet=True)) == [0, 1, 2]
    assert terminal.getvalue() == "" and not b.shown


def test_a_bar_that_raises_is_not_completed(terminal: io.StringIO) -> None:
    with pytest.raises(RuntimeError), progress.bar("x", 10) as b:
        b.advance(3)
        raise RuntimeError
    assert "100%" not in terminal.getvalue() and " 30%" in terminal.getvalue()


def test_reading_reports_per_chunk_and_reads_the_same(recording: Path) -> None:
    positions: list[int] = []
    got = read_recording(recording, progress=positions.append)
    plain = read_recording(recording)
    assert got.messages == plain.messages and got.attachments == plain.attachments
    assert got.metadata == plain.metadata and got.torn is plain.torn is False
    size = recording.stat().st_size
    # From the first chunk on (the summary at the end was read first), forward, to the end.
    assert positions and positions == sorted(positions) and positions[0] < size // 4
    assert positions[-1] > size // 2
    # Rate-limited: far fewer reports than messages.
    assert len(positions) < sum(plain.counts.values()) // 20


def test_a_torn_file_and_recover_report_their_reading(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    rec, _ = record_sim(path, 200, flush_period=0.0, close=False)
    rec._file.flush()
    torn = tmp_path / "torn.mcap"
    torn.write_bytes(path.read_bytes()[:-37])
    rec.close()
    positions: list[int] = []
    got = read_recording(torn, progress=positions.append)
    assert got.torn and got.messages == read_recording(torn).messages
    assert positions and positions == sorted(positions)
    copied: list[int] = []
    assert recover(torn, tmp_path / "a.mcap", copied.append) == recover(torn, tmp_path / "b.mcap")
    assert copied and (tmp_path / "a.mcap").read_bytes() == (tmp_path / "b.mcap").read_bytes()


def test_small_files_get_no_bar(terminal: io.StringIO, recording: Path) -> None:
    assert recording.stat().st_size < progress.MIN_BYTES
    with progress.reading(recording) as report:
        assert report is None
    assert terminal.getvalue() == ""


# --- The commands, in process -------------------------------------------------------------


@pytest.mark.usefixtures("any_size")
def test_analyze_off_a_terminal_prints_no_bar(
    capsys: pytest.CaptureFixture[str], recording: Path
) -> None:
    for args in (["--json"], []):
        code, out, err = cli(capsys, "analyze", str(recording), *args)
        assert code == 0 and err == ""
        assert BAR not in out and "%" not in out


@pytest.mark.usefixtures("any_size")
def test_analyze_on_a_terminal_draws_the_bytes_and_prints_the_same(
    capsys: pytest.CaptureFixture[str], terminal: io.StringIO, recording: Path, tmp_path: Path
) -> None:
    code, out, err = cli(capsys, "analyze", str(recording), "--plot", str(tmp_path / "a"))
    drawn = terminal.getvalue()
    assert code == 0 and err == ""
    assert "reading run.mcap" in drawn and "100%" in drawn and "kB" in drawn
    terminal.seek(0)
    terminal.truncate()
    # --json: nothing drawn on the same terminal.
    code, as_json, _ = cli(capsys, "analyze", str(recording), "--json")
    assert code == 0 and terminal.getvalue() == ""
    assert json.loads(as_json)["ticks"] > 0
    # The report, the plots and the JSON are those of a run without any bar.
    with pytest.MonkeyPatch.context() as m:
        m.setattr(progress, "_console", lambda: None)
        plain = cli(capsys, "analyze", str(recording), "--plot", str(tmp_path / "b"))[1]
        assert plain.replace(str(tmp_path / "b"), str(tmp_path / "a")) == out  # plot: FILES
        assert cli(capsys, "analyze", str(recording), "--json")[1] == as_json
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == sorted(
        p.name for p in (tmp_path / "b").iterdir()
    )


@pytest.mark.usefixtures("any_size")
def test_analyze_compare_draws_one_bar_per_file(
    capsys: pytest.CaptureFixture[str], terminal: io.StringIO, recording: Path, tmp_path: Path
) -> None:
    other = tmp_path / "other.mcap"
    other.write_bytes(recording.read_bytes())
    code, _, _ = cli(capsys, "analyze", str(recording), str(other), "--compare")
    drawn = terminal.getvalue()
    assert code == 0 and "reading run.mcap" in drawn and "reading other.mcap" in drawn


@pytest.mark.usefixtures("any_size")
def test_recover_on_and_off_a_terminal_writes_the_same_file(
    capsys: pytest.CaptureFixture[str], recording: Path, tmp_path: Path
) -> None:
    code, quiet_out, err = cli(capsys, "recover", str(recording), str(tmp_path / "quiet.mcap"))
    assert code == 0 and err == ""
    out = io.StringIO()
    with pytest.MonkeyPatch.context() as m:
        m.setattr(progress, "_console", lambda: Console(file=out, force_terminal=True, width=100))
        code, drawn_out, err = cli(capsys, "recover", str(recording), str(tmp_path / "bar.mcap"))
    assert code == 0 and err == ""
    assert "reading run.mcap" in out.getvalue() and "100%" in out.getvalue()
    assert drawn_out.replace("bar.mcap", "quiet.mcap") == quiet_out
    assert (tmp_path / "bar.mcap").read_bytes() == (tmp_path / "quiet.mcap").read_bytes()


def _fake_sweep(monkeypatch: pytest.MonkeyPatch) -> None:
    """A study without a cluster or runs: each run 'converges' at 1 s + its latency."""
    import contextlib

    import gcf_mesh.sweep as sweep

    def results(client: Any, todo: Any) -> Any:
        for task in todo:
            row = dict.fromkeys(sweep.RUN_FIELDS, "")
            row.update(task.key.fields(), converged="true")
            row["convergence_time_s"] = repr(1.0 + task.key.latency)
            yield task, row

    monkeypatch.setattr(sweep, "dask_client", lambda *a, **k: contextlib.nullcontext())
    monkeypatch.setattr(sweep.cluster, "_results", results)  # run_study's own
    monkeypatch.setattr(sweep, "write_heatmaps", lambda *a: [])


def test_sweep_draws_its_runs_on_a_terminal_only(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    _fake_sweep(monkeypatch)
    grid = ["sweep", str(FIG8), "--latency", "0,0.1", "--loss", "0,0.1,0.2", "--seeds", "0:2"]
    code, quiet_out, err = cli(capsys, *grid, "--out", str(tmp_path / "quiet"))
    assert code == 0 and err == ""  # not even the label, off a terminal
    out = io.StringIO()
    monkeypatch.setattr(
        progress, "_console", lambda: Console(file=out, force_terminal=True, width=100)
    )
    code, drawn_out, err = cli(capsys, *grid, "--out", str(tmp_path / "bar"))
    assert code == 0 and err == ""
    assert "study" in out.getvalue() and "12/12" in out.getvalue() and "100%" in out.getvalue()
    assert drawn_out.replace("bar", "quiet") == quiet_out
    with open(tmp_path / "quiet" / "runs.csv") as a, open(tmp_path / "bar" / "runs.csv") as b:
        assert list(csv.reader(a)) == list(csv.reader(b))
    out.truncate(0)
    code, again, err = cli(capsys, *grid, "--out", str(tmp_path / "bar"))  # nothing left
    assert code == 0 and "12 runs (0 run now" in again


def test_reproduce_paper_counts_its_runs(
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    terminal: io.StringIO,
    tmp_path: Path,
) -> None:
    """The bar's total is the number of runs main starts (faked here), and it reaches it."""
    spec = importlib.util.spec_from_file_location(
        "reproduce_paper", ROOT / "tools" / "reproduce_paper.py"
    )
    assert spec is not None and spec.loader is not None
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    calls: list[list[str]] = []

    def fake_run(cmd: list[str], **kwargs: Any) -> subprocess.CompletedProcess[str]:
        calls.append(cmd)
        out = {"law": "gcf", "convergence_time": 1.5}
        return subprocess.CompletedProcess(cmd, 0, json.dumps(out), "")

    monkeypatch.setattr(tool.subprocess, "run", fake_run)
    monkeypatch.setattr(
        sys, "argv", ["reproduce_paper.py", "--out", str(tmp_path), "--laws", "gcf,lpsi"]
    )
    assert tool.main() == 0
    total = tool.runs(["gcf", "lpsi"], True)
    assert len(calls) == total
    assert f"{total}/{total}" in terminal.getvalue() and "100%" in terminal.getvalue()
    assert (tmp_path / "table.md").exists() and (tmp_path / "laws.md").exists()
    assert "Fig. 8" in capsys.readouterr().out  # stdout (not a terminal) is left as it was


# --- A real terminal: gcf-mesh with a pseudo-terminal as stderr -----------------------------

# gcf-mesh, drawing bars for files of any size.
ANY_SIZE = (
    "import sys, gcf_mesh.progress as p; p.MIN_BYTES = 0; from gcf_mesh.cli import app; "
    "app(sys.argv[1:], prog_name='gcf-mesh')"
)


def on_terminal(*args: str) -> tuple[int, str, str]:
    """``gcf-mesh ARGS`` with stderr on a pseudo-terminal, stdout a pipe: (exit code,
    stdout, what the terminal got)."""
    master, slave = os.openpty()
    env = {**os.environ, "COLUMNS": "100", "TERM": "xterm"}
    proc = subprocess.Popen(
        [sys.executable, "-c", ANY_SIZE, *args],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=slave,
        env=env,
        cwd=ROOT,
    )
    os.close(slave)
    seen: list[bytes] = []

    def drain() -> None:
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: the child closed the terminal
                return
            if not data:
                return
            seen.append(data)

    reader = threading.Thread(target=drain)
    reader.start()
    try:
        out, _ = proc.communicate(timeout=120)
    finally:
        reader.join(10)
        os.close(master)
    return proc.returncode, out.decode(), b"".join(seen).decode(errors="replace")


def test_analyze_on_a_real_terminal(recording: Path) -> None:
    code, out, term = on_terminal("analyze", str(recording))
    assert code == 0 and "100%" in term and BAR in term and "reading run.mcap" in term
    assert BAR not in out and "%" not in out
    code, as_json, quiet = on_terminal("analyze", str(recording), "--json")
    assert code == 0 and quiet == ""  # --json: nothing at all on the terminal
    piped = subprocess.run(
        [sys.executable, "-c", ANY_SIZE, "analyze", str(recording), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert piped.returncode == 0 and piped.stderr == "" and piped.stdout == as_json
    plain = subprocess.run(
        [sys.executable, "-c", ANY_SIZE, "analyze", str(recording)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert plain.stderr == "" and plain.stdout == out
