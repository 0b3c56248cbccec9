"""``sweep``: a study's options read and checked; the study itself runs in
:mod:`gcf_mesh.sweep`."""

from __future__ import annotations

import json
import os
import re
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from gcf_mesh import limits as lim
from gcf_mesh.errors import (
    EXIT_BAD_INPUT,
    EXIT_INTERRUPTED,
    EXIT_RUNTIME,
    ScenarioError,
)
from gcf_mesh.laws import formation, formation_laws
from gcf_mesh.scenario import RunSpec

if TYPE_CHECKING:
    # Imported where used: `gcf-mesh robot --connect` runs a GCF robot, which needs no numpy.
    pass
from gcf_mesh.analysis.report import study_lines
from gcf_mesh.cli.root import JsonOpt, ScenarioArg, app, fail, load_any, one_line


def _floats(option: str, text: str, high: float) -> list[float]:
    try:
        values = [float(x) for x in text.split(",") if x.strip()]
    except ValueError:
        fail(f"{option}: expected comma-separated numbers, got {text!r}")
    if not values or any(not (0 <= v <= high) for v in values):
        fail(f"{option}: expected numbers from 0 to {high:g}, got {text!r}")
    return values


def _seeds(text: str | None, base: RunSpec) -> list[int]:
    """``--seeds A:B``: seeds A..B-1 (default: the file's seed alone)."""
    if text is None:
        return [base.seed]
    m = re.fullmatch(r"\s*(\d+)\s*:\s*(\d+)\s*", text)
    if m is None:
        fail(f"--seeds: expected A:B (seeds A to B-1, integers), got {text!r}")
    a, b = int(m[1]), int(m[2])
    if not a < b or b - 1 > lim.MAX_SEED or b - a > MAX_STUDY_SEEDS:
        fail(
            f"--seeds: expected A < B, B - 1 <= {lim.MAX_SEED} and at most "
            f"{MAX_STUDY_SEEDS} seeds, got {text!r}"
        )
    return list(range(a, b))


MAX_STUDY_SEEDS = 100_000
"""Seeds one ``--seeds`` range may hold (every run is a task and a row)."""


def _start_region(starts: str, region: str | None, min_spacing: float | None, base: RunSpec) -> Any:
    """The :class:`~gcf_mesh.scenario.StartRegion` of ``--starts random`` (the command
    line's ``--region`` / ``--min-spacing`` over the file's ``starts`` section), or None."""
    from gcf_mesh.scenario import StartRegion

    if starts not in ("file", "random"):
        fail(f"--starts: expected file or random, got {starts!r}")
    if starts == "file":
        for option, value in (("--region", region), ("--min-spacing", min_spacing)):
            if value is not None:
                fail(f"{option}: only with --starts random")
        return None
    if min_spacing is not None and not (0 <= min_spacing <= lim.MAX_COORDINATE):
        fail(f"--min-spacing: expected metres from 0 to {lim.MAX_COORDINATE:g}, got {min_spacing}")
    if region is not None:
        try:
            box = [float(x) for x in region.split(",")]
        except ValueError:
            box = []
        if (
            len(box) != 4
            or not all(abs(v) <= lim.MAX_COORDINATE for v in box)
            or not (box[0] < box[1] and box[2] < box[3])
        ):
            fail(
                f"--region: expected XMIN,XMAX,YMIN,YMAX [m] with XMIN < XMAX and "
                f"YMIN < YMAX, got {region!r}"
            )
        spacing = min_spacing if min_spacing is not None else (
            base.starts.min_spacing if base.starts is not None else 1.0
        )  # fmt: skip
        return StartRegion((box[0], box[1], box[2], box[3]), spacing)
    if base.starts is None:
        fail(
            "--starts: random starts need a region: the scenario's starts section "
            "({region: [xmin, xmax, ymin, ymax], min_spacing: M}) or --region"
        )
    if min_spacing is not None:
        return StartRegion(base.starts.region, min_spacing)
    return base.starts


@app.command()
def sweep(
    file: ScenarioArg,
    latency: Annotated[
        str, typer.Option(help="Link latencies [s], comma-separated.")
    ] = "0,0.05,0.1",
    loss: Annotated[str, typer.Option(help="Bernoulli loss rates, comma-separated.")] = "0,0.1,0.2",
    robots: Annotated[
        str | None,
        typer.Option(
            help="Robot counts (generated scenarios, groups of 5).",
            show_default="the file's robots",
        ),
    ] = None,
    law: Annotated[
        str | None,
        typer.Option(
            help=f"Laws, comma-separated: {', '.join(formation_laws())} (a PFC file runs "
            "pfc only).",
            show_default="the file's law",
        ),
    ] = None,
    seeds: Annotated[
        str | None,
        typer.Option(
            help="Seeds A:B, one run per seed A..B-1.", show_default="the file's seed alone"
        ),
    ] = None,
    starts: Annotated[
        str,
        typer.Option(
            help="Start poses: file (the file's), or random (drawn per seed in a region; "
            "the path leader keeps its pose)."
        ),
    ] = "file",
    region: Annotated[
        str | None,
        typer.Option(
            metavar="XMIN,XMAX,YMIN,YMAX",
            help="Where random starts are drawn [m].",
            show_default="the file's starts.region",
        ),
    ] = None,
    min_spacing: Annotated[
        float | None,
        typer.Option(
            help="Least distance between random starts [m].",
            show_default="the file's starts.min_spacing, or 1",
        ),
    ] = None,
    topology: Annotated[
        str | None,
        typer.Option(
            help="Topology modes, comma-separated: grouped, flat, MODE:VALUE (nearest:3, "
            "range:6), MODE:KEY=VALUE.",
            show_default="the file's",
        ),
    ] = None,
    runtime: Annotated[
        str,
        typer.Option(help="sim (the in-process simulator) or up (lockstep processes)."),
    ] = "sim",
    workers: Annotated[
        int | None,
        typer.Option(
            help="Worker processes of the embedded Dask cluster.", show_default="the cores"
        ),
    ] = None,
    scheduler: Annotated[
        str | None,
        typer.Option(
            metavar="tcp://HOST:PORT",
            help="Run on this existing Dask cluster instead (same gcf-mesh on every worker).",
            show_default="an embedded cluster",
        ),
    ] = None,
    as_json: JsonOpt = False,
    out: Annotated[
        Path, typer.Option(help="Folder for runs.csv, summary.csv and heatmaps.")
    ] = Path("runs/sweep"),
) -> None:
    """A study: one run per seed at every point of law x topology x robots x latency x loss,
    in parallel on Dask; runs.csv (resumable), summary.csv and heatmaps with 95 % intervals.
    A PFC file sweeps latency and loss as law pfc. Exit 3 if a run failed (its row says why)."""
    from gcf_mesh import sweep as study

    base = load_any(file)
    replans = formation(base) is not None
    if not replans and robots is not None:
        fail(
            f"--robots: generated scenarios are of the formation task; a {base.law} file "
            "sweeps latency and loss only"
        )
    if not replans and topology is not None:
        fail(f"--topology: a {base.law} file has its own ring topology")
    law = law or base.law
    latencies = _floats("--latency", latency, lim.MAX_LATENCY)
    losses = _floats("--loss", loss, 1.0)
    counts: list[int | None] = [None]
    if robots is not None:
        try:
            ints = [int(x) for x in robots.split(",") if x.strip()]
        except ValueError:
            fail(f"--robots: expected comma-separated integers, got {robots!r}")
        if not ints or any(not 2 <= c <= lim.MAX_ROBOTS for c in ints):
            fail(f"--robots: expected integers from 2 to {lim.MAX_ROBOTS}, got {robots!r}")
        counts = list(dict.fromkeys(ints))
    laws = list(dict.fromkeys(x.strip() for x in law.split(",") if x.strip()))
    allowed = formation_laws() if replans else (base.law,)
    if not laws or any(x not in allowed for x in laws):
        fail(f"--law: expected one or more of {', '.join(allowed)}, got {law!r}")
    if runtime not in ("sim", "up"):
        fail(f"--runtime: expected sim or up, got {runtime!r}")
    if scheduler is not None:
        if workers is not None:
            fail("--workers: an existing cluster (--scheduler) has its own workers")
        if not re.fullmatch(r"[a-z]+://\S+:\d+", scheduler):
            fail(f"--scheduler: expected an address such as tcp://HOST:8786, got {scheduler!r}")
    n_workers = workers if workers is not None else (os.cpu_count() or 1)
    if not 1 <= n_workers <= MAX_STUDY_WORKERS:
        fail(f"--workers: expected 1 to {MAX_STUDY_WORKERS}, got {n_workers}")
    run_seeds = _seeds(seeds, base)
    start_region = _start_region(starts, region, min_spacing, base)
    if topology is None:
        topologies = [study.default_topology(base, generated=robots is not None)]
    else:
        try:
            topologies = study.parse_topologies(topology)
        except ValueError as exc:
            fail(f"--topology: {exc}")
        problem = study.topology_problem(base, laws[0], counts[0], topologies, runtime)
        if problem is not None:
            fail(f"--topology: {problem}")

    def check(spec: RunSpec) -> None:
        if runtime != "up":
            return
        from gcf_mesh.launch import machine_capacity

        # The embedded cluster runs its workers' meshes at once on this machine; a
        # --scheduler's workers are elsewhere, one mesh each as far as this one knows.
        meshes = n_workers if scheduler is None else 1
        capacity, why = machine_capacity(spec, meshes=meshes)
        if len(spec.robots) > capacity:
            fewer = " (fewer --workers run more robots each)" if meshes > 1 else ""
            fail(
                f"--robots: {len(spec.robots)} robot processes are more than this "
                f"machine runs ({why}){fewer}"
            )

    try:
        # Every point's scenario is built and checked before the first run starts.
        tasks = study.study_tasks(
            base, laws=laws, topologies=topologies, robots=counts, latencies=latencies,
            losses=losses, seeds=run_seeds, starts=start_region, runtime=runtime, check=check,
        )  # fmt: skip
    except ScenarioError as err:
        fail(str(err))
    except ValueError as exc:  # random starts that cannot keep their spacing
        option = "--min-spacing" if (min_spacing is not None or region is not None) else (
            f"{file}: starts.min_spacing"
        )  # fmt: skip
        fail(f"{option}: {exc}")

    from gcf_mesh.progress import bar

    try:
        rows, todo = study.pending(tasks, out, base, start_region)
        with bar("study", len(todo), quiet=as_json) as progress:
            rows += study.run_study(
                todo,
                out,
                lambda: study.dask_client(
                    scheduler, n_workers, prepare=lambda: study.prepare_laws(todo)
                ),
                progress.advance,
            )
    except study.StudyError as exc:
        typer.echo(f"gcf-mesh: error: {one_line(str(exc))}", err=True)
        bad_input = not isinstance(exc, study.ClusterError)
        raise typer.Exit(EXIT_BAD_INPUT if bad_input else EXIT_RUNTIME) from None
    except KeyboardInterrupt:
        typer.echo(
            f"gcf-mesh: interrupted; the runs done are in {out / study.RUNS_CSV}: "
            "run the same command again to resume",
            err=True,
        )
        raise typer.Exit(EXIT_INTERRUPTED) from None
    ran = len(todo)
    wanted = {t.key for t in tasks}
    mine = [r for r in rows if study.RunKey.of_row(r) in wanted]
    points = study.summarise(rows)
    study.write_summary(points, out / study.SUMMARY_CSV)
    heatmaps = study.write_heatmaps(points, file.stem, out)
    failed = [r for r in mine if r["error"]]
    if as_json:
        typer.echo(
            json.dumps(
                {
                    "runs": len(mine),
                    "ran": ran,
                    "skipped": len(mine) - ran,
                    "failed": len(failed),
                    "runs_csv": str(out / study.RUNS_CSV),
                    "summary_csv": str(out / study.SUMMARY_CSV),
                    "heatmaps": [str(h) for h in heatmaps],
                    "points": points,
                },
                indent=2,
            )
        )
    else:
        typer.echo(
            f"{len(mine)} runs ({ran} run now, {len(mine) - ran} already in "
            f"{out / study.RUNS_CSV}); {out / study.SUMMARY_CSV} and heatmaps in {out}"
        )
        for line in study_lines(points):
            typer.echo(line)
        for r in failed[:5]:
            typer.echo(f"failed: seed {r['seed']} ({r['law']}, {r['topology']}): {r['error']}")
    if failed:
        raise typer.Exit(EXIT_RUNTIME)


MAX_STUDY_WORKERS = 1024
"""Most worker processes ``--workers`` starts on this machine."""
