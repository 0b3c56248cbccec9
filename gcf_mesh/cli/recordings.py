"""Commands on recorded runs: ``analyze``, ``recover``, ``layout``."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from gcf_mesh.errors import (
    RecordingError,
    ScenarioError,
)

if TYPE_CHECKING:
    # Imported where used: `gcf-mesh robot --connect` runs a GCF robot, which needs no numpy.
    pass
from gcf_mesh.analysis.report import analysis_lines, compare_lines
from gcf_mesh.cli.root import JsonOpt, app, fail, warn_of


@app.command()
def analyze(
    files: Annotated[
        list[Path],
        typer.Argument(help="Recorded run(s): .mcap, or a run's folder.", show_default=False),
    ],
    as_json: JsonOpt = False,
    plot: Annotated[
        Path | None,
        typer.Option(
            "--plot", help="Write PNGs (trajectories, e_f, V) here.", show_default="no plots"
        ),
    ] = None,
    compare: Annotated[bool, typer.Option("--compare", help="Several files side by side.")] = False,
    csv_dir: Annotated[
        Path | None,
        typer.Option(
            "--csv",
            help="Write each topic's tidy table as DIR/<table>.csv.",
            show_default="no tables",
        ),
    ] = None,
    rosbag2: Annotated[
        Path | None,
        typer.Option(
            "--rosbag2",
            help="Write the run as a rosbag2 folder DIR (MCAP, CDR) of gcf-mesh ros2's "
            "topics, for ros2 bag play; DIR must not exist (needs rosbags, not rclpy).",
            show_default="no rosbag2",
        ),
    ] = None,
) -> None:
    """Report on a recorded run, recomputed from its poses; reads torn files too. A run's
    folder (RUNS_DIR/RUN/, as up made it) stands for its recording."""
    from gcf_mesh.analysis.analyze import analyze_file
    from gcf_mesh.progress import reading
    from gcf_mesh.recording.reader import check_recording

    if len(files) > 1 and not compare:
        fail("several files need --compare")
    if csv_dir is not None and csv_dir.exists() and not csv_dir.is_dir():
        fail(f"--csv: {csv_dir}: not a directory")
    if rosbag2 is not None:
        if compare:
            fail("--rosbag2 writes one run: give one file, without --compare")
        if rosbag2.exists() or rosbag2.is_symlink():
            fail(f"--rosbag2: {rosbag2}: exists (a rosbag2 is written to a new folder)")
        _require_rosbags()
    reports, wrote = [], []
    for given in files:
        try:
            f = check_recording(given)  # a run's folder (runs/RUN/): the run's recording
        except RecordingError as exc:
            fail(str(exc))
        try:
            with reading(f, quiet=as_json) as progress:  # a bar on a terminal, for a large file
                a = analyze_file(f, progress)
        except (ScenarioError, ValueError) as exc:
            fail(str(exc))
        warn_of(a.s)  # what the recorded run breaks of this version's checks: analysed as it is
        reports.append(a.report())
        if plot is not None:
            from gcf_mesh.analysis.plots import plot_analysis

            pngs = plot_analysis(a, plot / f.stem if compare else plot)
            wrote.append("plot: " + ", ".join(str(p) for p in pngs))
        if csv_dir is not None:
            wrote.append(_write_tables(f, csv_dir / f.stem if compare else csv_dir))
        if rosbag2 is not None:
            wrote.append(_write_rosbag2(f, rosbag2))
    if as_json:
        typer.echo(json.dumps(reports if compare else reports[0], indent=2))
    elif compare:
        for line in compare_lines(reports):
            typer.echo(line)
    else:
        for line in analysis_lines(reports[0]):
            typer.echo(line)
    for line in [] if as_json else wrote:
        typer.echo(line)


def _write_tables(file: Path, out: Path) -> str:
    """``analyze --csv``: every table of ``file`` (:func:`gcf_mesh.analysis.tables.write_csv`); the
    line that says what was written."""
    from gcf_mesh.analysis.tables import read_recording, write_csv

    try:
        written = write_csv(read_recording(file), out)
    except ValueError as exc:
        fail(f"--csv: {exc}")
    return f"csv: {out}: " + ", ".join(f"{p.name} ({rows} rows)" for p, rows in written)


def _require_rosbags() -> None:
    """Exit 2 with the one line saying how to get rosbags unless it imports."""
    from gcf_mesh.ros2.rosbag import ROSBAGS_MISSING

    try:
        import rosbags.rosbag2  # noqa: F401
    except ImportError:
        fail(ROSBAGS_MISSING)


def _write_rosbag2(file: Path, out: Path) -> str:
    """``analyze --rosbag2``: ``file`` as the rosbag2 ``out``; the line that says what was
    written."""
    from gcf_mesh.ros2.rosbag import write_rosbag2

    try:
        counts = write_rosbag2(file, out)
    except FileExistsError:
        fail(f"--rosbag2: {out}: exists (a rosbag2 is written to a new folder)")
    except (OSError, ValueError) as exc:
        fail(f"--rosbag2: {exc}")
    return f"rosbag2: {out}: {sum(counts.values())} messages on {len(counts)} topics"


@app.command()
def recover(
    src: Annotated[Path, typer.Argument(help="A torn recording.", show_default=False)],
    dst: Annotated[
        Path, typer.Argument(help="Where to write the repaired copy.", show_default=False)
    ],
) -> None:
    """Write a finished, indexed copy of a recording cut short (e.g. by SIGKILL)."""
    from gcf_mesh.progress import reading
    from gcf_mesh.recording.reader import recover as do_recover

    if not src.exists():
        fail(f"{src}: file not found")
    if dst.exists() and src.resolve() == dst.resolve():
        fail(f"{dst}: the copy must go to another file than the source")
    try:
        with reading(src) as progress:  # a bar on a terminal, for a large file
            copied, torn = do_recover(src, dst, progress)
    except ValueError as exc:
        fail(str(exc))
    typer.echo(
        f"{dst}: {copied} messages"
        + (" recovered from a torn file" if torn else " copied (the source was complete)")
    )


@app.command()
def layout(
    source: Annotated[
        Path,
        typer.Argument(
            help="A recorded run (.mcap, or a run's folder) or a scenario YAML file.",
            show_default=False,
        ),
    ],
    out: Annotated[
        Path, typer.Option("-o", "--out", help="Where to write the layout (JSON).")
    ] = Path("layout.json"),
) -> None:
    """Write a Foxglove layout for one run's robots: an e_f series per robot measured (a
    recording: those recorded, joined robots included), the path leader named. Import it
    in the app: Layouts > Import from file."""
    from gcf_mesh.recording.layout import layout_text, robots_of

    try:
        robots = robots_of(source)
    except (RecordingError, ScenarioError) as exc:
        fail(str(exc))
    if out.is_dir():
        fail(f"-o: {out}: is a directory (expected the layout file's path)")
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(layout_text(robots))
    except OSError as exc:
        fail(f"-o: {out}: cannot write: {exc.strerror or exc}")
    ids = ", ".join(str(i) for i in robots.measured)
    typer.echo(f"{out}: Foxglove layout, e_f of robots {ids}")
