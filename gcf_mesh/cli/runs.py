"""Commands that run a scenario: ``sim`` (the in-process simulator) and ``up`` (every
robot a process)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from gcf_mesh import limits as lim
from gcf_mesh.core.gains import CONSENSUS_MODES
from gcf_mesh.errors import (
    EXIT_NOT_CONVERGED,
    ScenarioError,
)
from gcf_mesh.laws import formation, formation_laws, law_of

if TYPE_CHECKING:
    # Imported where used: `gcf-mesh robot --connect` runs a GCF robot, which needs no numpy.
    pass
from gcf_mesh.analysis.report import sim_lines
from gcf_mesh.cli.checks import (
    check_endpoints,
    check_listen,
    check_namespace,
    check_run_name,
    check_security,
    live_address,
    require_ros2,
)
from gcf_mesh.cli.root import (
    FoxgloveOption,
    JsonOpt,
    ScenarioArg,
    TlsOpt,
    app,
    check_law_options,
    complete_laws,
    fail,
    load_any,
    with_cli_options,
)


@app.command()
def sim(
    file: ScenarioArg,
    as_json: JsonOpt = False,
    plot: Annotated[
        Path | None,
        typer.Option(
            "--plot", help="Write trajectories and e_f to this PNG.", show_default="no plot"
        ),
    ] = None,
    law: Annotated[
        str | None,
        typer.Option(
            "--law",
            help=f"Run under another formation law: {', '.join(formation_laws())}.",
            show_default="the file's",
            autocompletion=complete_laws,
        ),
    ] = None,
    consensus: Annotated[
        str | None,
        typer.Option(
            "--consensus",
            help=f"Override what the consensus averages: {' or '.join(CONSENSUS_MODES)}.",
            show_default="the file's",
        ),
    ] = None,
    record: Annotated[
        Path | None,
        typer.Option(
            "--record",
            help="Also write the run to this MCAP file, as up records one (simulated time): "
            "Foxglove opens it, analyze reports on it.",
            show_default="not recorded",
        ),
    ] = None,
) -> None:
    """Run the in-process reference simulator; exit 0 if the formation converged, else 1.

    ``--law`` runs a formation scenario under another formation law (its own default
    gains where the file's are another law's); ``--consensus`` is GCF's and Kanayama's.
    """
    check_law_options(law, consensus)
    if record is not None and record.is_dir():  # before the run, not after it
        fail(f"--record: {record}: is a directory (expected the recording's path)")
    spec = with_cli_options(load_any(file), law=law, consensus=consensus)
    try:
        result = law_of(spec).simulate(spec)
    except ScenarioError as err:  # a section this law's simulator cannot run (its network)
        fail(str(err))
    summary = result.summary()
    if spec.warnings:  # only then: a summary without any keeps its shape
        summary["warnings"] = list(spec.warnings)
    if record is not None:
        from gcf_mesh.recording.simulated import record_simulation

        try:
            record_simulation(result, record)
        except OSError as exc:
            fail(f"--record: {record}: cannot write: {exc.strerror or exc}")
        summary["recording"] = str(record)
    if plot is not None:
        from gcf_mesh.analysis.plots import plot_run, switch_marks

        plot_run(
            plot,
            spec.name,
            result.times,
            result.poses,
            spec.ids,
            result.measured,
            result.error,
            spec.tolerance,
            result.convergence_time,
            switches=switch_marks(summary.get("switches", [])),
            leaders=[f.path_leader] if (f := formation(spec)) is not None else [],
        )
    if as_json:
        typer.echo(json.dumps(summary, indent=2))
    else:
        for line in sim_lines(summary):
            typer.echo(line)
        if plot is not None:
            typer.echo(f"plot: {plot}")
        if record is not None:
            typer.echo(f"recording: {record}")
    if result.convergence_time is None:
        raise typer.Exit(EXIT_NOT_CONVERGED)


@app.command()
def up(
    file: ScenarioArg,
    headless: Annotated[bool, typer.Option("--headless", help="No live table.")] = False,
    as_json: JsonOpt = False,
    run: Annotated[
        str | None,
        typer.Option("--run", help="Run name.", show_default="scenario name, UTC time, pid"),
    ] = None,
    runs_dir: Annotated[Path, typer.Option("--runs-dir", help="Where run folders go.")] = Path(
        "runs"
    ),
    clock: Annotated[
        str | None,
        typer.Option(
            "--clock", help="Override the clock: realtime or lockstep.", show_default="the file's"
        ),
    ] = None,
    time_scale: Annotated[
        float | None,
        typer.Option("--time-scale", help="Realtime speed-up factor.", show_default="the file's"),
    ] = None,
    seed: Annotated[
        int | None,
        typer.Option("--seed", help="Override the scenario's seed.", show_default="the file's"),
    ] = None,
    law: Annotated[
        str | None,
        typer.Option(
            "--law",
            help=f"Run under another formation law: {', '.join(formation_laws())}.",
            show_default="the file's",
            autocompletion=complete_laws,
        ),
    ] = None,
    record: Annotated[
        Path | None,
        typer.Option("--record", help="MCAP file.", show_default="RUNS_DIR/RUN.mcap"),
    ] = None,
    listen: Annotated[
        list[str] | None,
        typer.Option(
            "--listen",
            metavar="ENDPOINT",
            help="Endpoint where remote robots join, e.g. tcp/0.0.0.0:7447 (repeatable).",
            show_default="only the loopback endpoint the mesh itself uses",
        ),
    ] = None,
    users: Annotated[
        Path | None,
        typer.Option(
            "--users",
            help="user:password file of the robots that may join (users robot-N): turns on "
            "authentication and access control (robot-N publishes only robot N's keys).",
            show_default="no authentication",
        ),
    ] = None,
    sites: Annotated[
        Path | None,
        typer.Option(
            "--sites",
            help="user:password file of other sites' routers (users site-NAME), trusted "
            "with everything (with --users).",
            show_default="no other sites",
        ),
    ] = None,
    tls: TlsOpt = None,
    insecure: Annotated[
        bool,
        typer.Option(
            "--insecure",
            help="Let --listen take a non-loopback endpoint without --users or --tls: "
            "anyone who reaches it can then join, stop the run or forge the roster.",
        ),
    ] = False,
    max_robots: Annotated[
        int | None,
        typer.Option(
            "--max-robots",
            help="Most robots the run may hold, joined robots included.",
            show_default="the scenario's robots + 20",
        ),
    ] = None,
    force: Annotated[
        bool,
        typer.Option(
            "--force", help="Start more robot processes than this machine is judged to run."
        ),
    ] = False,
    foxglove: FoxgloveOption = None,
    ros2: Annotated[
        bool,
        typer.Option(
            "--ros2",
            help="Publish the run to ROS 2 as gcf-mesh ros2 does (one more process of the "
            "run; needs rclpy: pip install 'gcf-mesh[ros2]').",
        ),
    ] = False,
    ros2_namespace: Annotated[
        str | None,
        typer.Option(
            "--ros2-namespace",
            help="With --ros2: the ROS 2 namespace of the run's topics "
            "(deploy/ros2/gcf-mesh.rviz shows /gcf).",
            show_default="the run's name as a ROS name",
        ),
    ] = None,
) -> None:
    """Run the scenario with every robot as its own process over Zenoh on loopback.

    Exit 0 if the formation converged, 1 if not, 2 on bad input, 3 if the run failed,
    130 if interrupted. The run is recorded to RUNS_DIR/RUN.mcap (--record to choose);
    logs, mesh.json, summary.json and the scenario as validated (scenario.yaml, which
    every process of the run reads) go to RUNS_DIR/RUN/. Nothing is created or started
    until every check has passed.
    """
    from gcf_mesh.launch import default_run_name, load_warning, machine_capacity, run_up

    s = load_any(file)
    if clock is not None and clock not in ("realtime", "lockstep"):
        fail(f"--clock: expected realtime or lockstep, got {clock!r}")
    if time_scale is not None and not lim.MIN_TIME_SCALE <= time_scale <= lim.MAX_TIME_SCALE:
        fail(
            f"--time-scale: expected a number from {lim.MIN_TIME_SCALE:g} to "
            f"{lim.MAX_TIME_SCALE:g}, got {time_scale:g}"
        )
    if seed is not None and not 0 <= seed <= lim.MAX_SEED:
        fail(f"--seed: expected an integer from 0 to {lim.MAX_SEED}, got {seed}")
    check_law_options(law, None)
    # Checked as a whole again: e.g. a faster clock may ask for too short a wall tick.
    s = with_cli_options(s, law=law, clock=clock, time_scale=time_scale, seed=seed)
    name = run or default_run_name(s)
    check_run_name(name)
    check_endpoints("--listen", listen)
    check_security(users, sites, tls)
    if listen and not insecure:
        check_listen(listen, users is not None, tls is not None)
    if max_robots is not None and not len(s.robots) <= max_robots <= lim.MAX_ROBOTS:
        fail(
            f"--max-robots: expected from the scenario's {len(s.robots)} robots to "
            f"{lim.MAX_ROBOTS}, got {max_robots}"
        )
    live = live_address(foxglove)
    if ros2_namespace is not None:
        if not ros2:
            fail("--ros2-namespace needs --ros2")
        check_namespace("--ros2-namespace", ros2_namespace)
    if ros2:
        require_ros2()
    capacity, why = machine_capacity(s)
    if len(s.robots) > capacity and not force:
        fail(
            f"{s.source}: robots: {len(s.robots)} robot processes are more than this machine "
            f"runs ({why}); --force starts them anyway"
        )
    warning = load_warning(s)
    if warning is not None:
        typer.echo(f"gcf-mesh: warning: {warning}", err=True)
    code = run_up(
        s,
        name,
        runs_dir,
        max_robots=max_robots,
        headless=headless,
        as_json=as_json,
        join_listen=listen or (),
        users_file=users,
        sites_file=sites,
        tls_dir=tls,
        record=record,
        foxglove=live,
        ros2=ros2,
        ros2_namespace=ros2_namespace,
        echo=typer.echo,
    )
    raise typer.Exit(code)
