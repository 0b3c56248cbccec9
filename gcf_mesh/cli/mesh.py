"""Commands of a mesh's other processes and of its people: ``router``, ``certs``,
``robot``, ``formation``, ``view``, ``ros2``."""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from gcf_mesh import limits as lim
from gcf_mesh.core.shapes import SHAPES
from gcf_mesh.fields import printable

if TYPE_CHECKING:
    # Imported where used: `gcf-mesh robot --connect` runs a GCF robot, which needs no numpy.
    pass
from gcf_mesh.cli.checks import (
    ROS_FRAME,
    CaOption,
    CertOption,
    KeyOption,
    PasswordFileOption,
    UserOption,
    check_endpoints,
    check_listen,
    check_namespace,
    check_regular,
    check_run_name,
    check_security,
    client_overrides_or_exit,
    live_address,
    numbers_option,
    require_ros2,
)
from gcf_mesh.cli.root import FoxgloveOption, TlsOpt, app, complete_shapes, fail


@app.command()
def router(
    listen: Annotated[
        list[str],
        typer.Option("--listen", metavar="ENDPOINT", help="Endpoint to listen on (repeatable)."),
    ],
    connect: Annotated[
        list[str] | None,
        typer.Option(
            "--connect",
            metavar="ENDPOINT",
            help="Another site's router to link to (repeatable).",
            show_default="none: a router of its own",
        ),
    ] = None,
    users: Annotated[
        Path | None,
        typer.Option(
            "--users",
            help="user:password file of this site's robots (robot-N).",
            show_default="no authentication",
        ),
    ] = None,
    run: Annotated[
        str | None,
        typer.Option(
            "--run",
            help="With --users: apply the run's access control here too.",
            show_default="authentication only",
        ),
    ] = None,
    trust_cn: Annotated[
        list[str] | None,
        typer.Option(
            "--trust-cn",
            metavar="CN",
            help="Certificate common name of the router(s) at --connect, trusted with "
            "everything (needed for --run over a tls/ uplink).",
            show_default="none",
        ),
    ] = None,
    count_denials: Annotated[
        Path | None,
        typer.Option(
            "--count-denials",
            help="Keep a JSON count of denied messages here.",
            show_default="not counted",
        ),
    ] = None,
    user: Annotated[
        str | None,
        typer.Option(
            "--user",
            help="User this router presents upstream (site-NAME).",
            show_default="none",
        ),
    ] = None,
    password_file: Annotated[
        Path | None,
        typer.Option(
            "--password-file",
            help="Its password, first line.",
            show_default="$GCF_MESH_PASSWORD",
        ),
    ] = None,
    tls: TlsOpt = None,
    insecure: Annotated[
        bool,
        typer.Option(
            "--insecure",
            help="Let --listen take a non-loopback endpoint without --users or --tls.",
        ),
    ] = False,
) -> None:
    """A site's router: robots at this site connect here, and it links to the routers at
    --connect (one router per site, routers connected). With --users, robots must
    authenticate; with --run too, each robot-N may publish only its own keys, as on the
    mesh's router (this needs a tls/ uplink, --tls and --trust-cn: see deploy/README.md).
    --user and --password-file (or $GCF_MESH_PASSWORD) are what it presents upstream.
    """
    from gcf_mesh.nodes.router import serve
    from gcf_mesh.security import PASSWORD_ENV, pki_folder, read_users, router_overrides

    check_endpoints("--listen", listen)
    check_endpoints("--connect", connect)
    check_security(users, None, tls)
    if not insecure:
        check_listen(listen, users is not None, tls is not None)
    if run is not None:
        if users is None:
            fail("--run needs --users (access control is for authenticated robots)")
        check_run_name(run)
    login = None
    if user is not None:
        if password_file is not None:
            check_regular("--password-file", password_file)
            try:
                lines = password_file.read_text(encoding="utf-8").splitlines()
            except (OSError, UnicodeDecodeError) as exc:
                fail(f"--password-file: {password_file}: cannot read: {exc}")
            password = lines[0] if lines else ""
        else:
            password = os.environ.get(PASSWORD_ENV, "")
        if not password:
            fail(f"--user {user!r} needs --password-file or ${PASSWORD_ENV}")
        login = (user, password)
    try:
        overrides = router_overrides(
            run,
            dictionary=users,
            robot_users=sorted(read_users(users)) if users is not None else [],
            trusted_cns=trust_cn or [],
            tls=pki_folder(tls) if tls is not None else None,
            login=login,
        )
    except ValueError as exc:
        fail(str(exc))
    raise typer.Exit(serve(listen, connect or [], overrides, count_denials))


@app.command()
def certs(
    folder: Annotated[
        Path, typer.Argument(help="Where to write the PEM files.", show_default=False)
    ],
    name: Annotated[
        list[str] | None,
        typer.Option(
            "--name",
            metavar="NAME",
            help="A certificate to make (repeatable).",
            show_default="router, robot",
        ),
    ] = None,
    host: Annotated[
        list[str] | None,
        typer.Option(
            "--host",
            metavar="HOST",
            help="Address or name the certificates are valid for (repeatable), besides "
            "127.0.0.1 and localhost.",
            show_default="none",
        ),
    ] = None,
) -> None:
    """Make a test CA and certificates for Zenoh's mutual TLS (for tests and trials only):
    ca.pem, NAME.pem and NAME-key.pem; `up --tls FOLDER` uses router.pem."""
    from gcf_mesh.security import make_test_pki

    names = name or ["router", "robot"]
    hosts = [*(host or []), "127.0.0.1", "localhost"]
    pki = make_test_pki(folder, names, hosts=list(dict.fromkeys(hosts)))
    typer.echo(f"CA {pki.ca}; certificates for {', '.join(names)} in {folder}")


@app.command()
def robot(
    connect: Annotated[
        list[str],
        typer.Option("--connect", metavar="ENDPOINT", help="Router endpoint, e.g. tcp/HOST:PORT."),
    ],
    run: Annotated[
        str | None,
        typer.Option("--run", help="Run to join.", show_default="the only one live"),
    ] = None,
    robot_id: Annotated[
        int | None,
        typer.Option("--id", help="Id to ask for.", show_default="N of user robot-N, else any"),
    ] = None,
    group: Annotated[
        str | None,
        typer.Option("--group", help="Group to ask for.", show_default="the supervisor's choice"),
    ] = None,
    slot: Annotated[
        str | None,
        typer.Option(
            "--slot",
            help="Slot X,Y [m] in the formation frame.",
            show_default="the supervisor's choice",
        ),
    ] = None,
    pose: Annotated[
        str | None,
        typer.Option(
            "--pose",
            help="Start pose X,Y,THETA (m, m, rad).",
            show_default="the supervisor's choice",
        ),
    ] = None,
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    ca: CaOption = None,
    cert: CertOption = None,
    key: KeyOption = None,
    timeout: Annotated[
        float, typer.Option("--timeout", help="Seconds to wait for the mesh to answer.")
    ] = 30.0,
    v_max: Annotated[
        float | None,
        typer.Option(
            "--v-max", help="The robot's speed limit [m/s].", show_default="the run's defaults"
        ),
    ] = None,
    omega_max: Annotated[
        float | None,
        typer.Option(
            "--omega-max",
            help="The robot's turn-rate limit [rad/s].",
            show_default="the run's defaults",
        ),
    ] = None,
    ros2: Annotated[
        str | None,
        typer.Option(
            "--ros2",
            help="Drive a ROS 2 base in this namespace (e.g. /tb3_0): its pose from "
            "NAMESPACE/odom, its commands to NAMESPACE/cmd_vel. Realtime runs only.",
            show_default="a simulated body",
        ),
    ] = None,
    odom_topic: Annotated[
        str | None,
        typer.Option("--odom-topic", help="Odometry topic.", show_default="NAMESPACE/odom"),
    ] = None,
    cmd_topic: Annotated[
        str | None,
        typer.Option("--cmd-topic", help="Command topic.", show_default="NAMESPACE/cmd_vel"),
    ] = None,
    cmd_stamped: Annotated[
        bool,
        typer.Option(
            "--cmd-stamped", help="Send geometry_msgs/TwistStamped (Jazzy's diff_drive_controller)."
        ),
    ] = False,
    cmd_frame: Annotated[
        str, typer.Option("--cmd-frame", help="frame_id of TwistStamped commands.")
    ] = "base_link",
    odom_origin: Annotated[
        str | None,
        typer.Option(
            "--odom-origin",
            help="World pose X,Y,THETA (m, m, rad) of the odometry frame's origin.",
            show_default="placed so the base is where the mesh admits it",
        ),
    ] = None,
    odom_time: Annotated[
        str,
        typer.Option(
            "--odom-time",
            help="header: the odometry's stamp is its time (wall clock, synchronised); "
            "arrival: its arrival (a base on simulated time).",
        ),
    ] = "header",
) -> None:
    """Join a running mesh as one more robot: the supervisor gives it an id, a group and a
    slot (or the ones asked for, when free), and it runs until the run ends.

    With --ros2 NAMESPACE the robot is a ROS 2 base (docs/ros2.md): the plant does not
    integrate it, its odometry is its pose and its commands go to its cmd_vel; it gets a
    zero Twist whenever it must stop. Without rclpy, --ros2 says how to get it (exit 2).

    Passwords come from --password-file or $GCF_MESH_PASSWORD, never the command line.
    With a user named robot-N and no --id, it asks for id N (what access control allows).
    Exit 0 when the run ended, 2 on bad arguments, 3 if no mesh answered, the join was
    refused, the router refused the session or the supervisor removed it (--ros2: or no
    odometry came), 130 if interrupted.
    """
    import time

    from gcf_mesh.nodes.join import join_session
    from gcf_mesh.security import ROBOT_USER, USER_ENV

    started = time.time()
    check_endpoints("--connect", connect)
    want: dict[str, Any] = {}
    name = user or os.environ.get(USER_ENV)
    if robot_id is None and name and (m := ROBOT_USER.fullmatch(name)):
        robot_id = int(m.group(1))
    if robot_id is not None:
        if robot_id < 1:
            fail(f"--id: expected an integer >= 1, got {robot_id}")
        want["id"] = robot_id
    if group is not None:
        want["group"] = group
    if (xy := numbers_option("--slot", slot, 2)) is not None:
        want["slot"] = list(xy)
    if (p := numbers_option("--pose", pose, 3)) is not None:
        want["pose"] = list(p)
    for option, value, most in (
        ("--v-max", v_max, lim.MAX_SPEED),
        ("--omega-max", omega_max, lim.MAX_TURN_RATE),
    ):
        if value is not None:
            if not 0 < value <= most:
                fail(f"{option}: expected a number in (0, {most:g}], got {value:g}")
            want[option[2:].replace("-", "_")] = value
    overrides = client_overrides_or_exit(user, password_file, ca, cert, key)
    if run is not None:
        check_run_name(run)
    echo = lambda line: typer.echo(line, err=True)  # noqa: E731
    if ros2 is None:
        for option, given in (
            ("--odom-topic", odom_topic),
            ("--cmd-topic", cmd_topic),
            ("--odom-origin", odom_origin),
            ("--cmd-stamped", cmd_stamped or None),
        ):
            if given is not None:
                fail(f"{option} needs --ros2 NAMESPACE")
        raise typer.Exit(join_session(connect, want, overrides, run, timeout, started, echo))
    # Imports no rclpy: that happens when the session starts (and fails in one line).
    from gcf_mesh.ros2.robot import Ros2Options, ros2_session

    if odom_time not in ("header", "arrival"):
        fail(f"--odom-time: expected header or arrival, got {odom_time!r}")
    origin = numbers_option("--odom-origin", odom_origin, 3)
    if origin is not None and not all(abs(v) <= lim.MAX_COORDINATE for v in origin):
        fail(f"--odom-origin: expected numbers within +-{lim.MAX_COORDINATE:g}, got {odom_origin}")
    if origin is not None and "pose" in want:
        fail("--pose and --odom-origin: give one (with an origin, the pose is the odometry's)")
    options = Ros2Options(
        namespace=ros2,
        odom_topic=odom_topic,
        cmd_topic=cmd_topic,
        stamped=cmd_stamped,
        cmd_frame=cmd_frame,
        odom_origin=(origin[0], origin[1], origin[2]) if origin is not None else None,
        odom_time="arrival" if odom_time == "arrival" else "header",
    )
    raise typer.Exit(ros2_session(connect, options, want, overrides, run, timeout, started, echo))


@app.command("formation")
def formation_cmd(
    run: Annotated[str, typer.Argument(help="Run whose formation to switch.")],
    group: Annotated[
        str, typer.Option("--group", help="Group to switch, or 'leaders' (leaders' formation).")
    ],
    shape: Annotated[
        str,
        typer.Option(
            "--shape", help=f"New shape: {', '.join(SHAPES)}.", autocompletion=complete_shapes
        ),
    ],
    connect: Annotated[
        list[str],
        typer.Option("--connect", metavar="ENDPOINT", help="Router endpoint, e.g. tcp/HOST:PORT."),
    ],
    spacing: Annotated[
        float | None,
        typer.Option("--spacing", help="Spacing [m].", show_default="the group's own"),
    ] = None,
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    ca: CaOption = None,
    cert: CertOption = None,
    key: KeyOption = None,
    timeout: Annotated[
        float, typer.Option("--timeout", help="Seconds to wait for the supervisor's answer.")
    ] = 10.0,
) -> None:
    """Switch a group's formation in a running realtime mesh: the supervisor checks the
    request, re-assigns the slots by travel and every node switches at one tick.

    On a mesh with --users only an operator-NAME user may change formations. Exit 0 when
    switched, 2 on bad arguments, 3 if refused (the reason is printed), unanswered or the
    router refused the session, 130 if interrupted.
    """
    from gcf_mesh.nodes.formation_client import request_formation

    check_run_name(run)
    check_endpoints("--connect", connect)
    if spacing is not None and not (0 < spacing < math.inf):
        fail(f"--spacing: expected a number > 0, got {spacing:g}")
    formation: dict[str, object] = {"shape": shape}
    if spacing is not None:
        formation["spacing"] = spacing
    overrides = client_overrides_or_exit(user, password_file, ca, cert, key)
    code = request_formation(
        connect,
        overrides,
        run,
        group,
        formation,
        timeout,
        lambda line: typer.echo(line, err=True),
        typer.echo,
    )
    raise typer.Exit(code)


@app.command()
def view(
    run: Annotated[str, typer.Argument(help="Run to view (its name, as up printed it).")],
    connect: Annotated[
        list[str],
        typer.Option("--connect", metavar="ENDPOINT", help="Router endpoint, e.g. tcp/HOST:PORT."),
    ],
    foxglove: FoxgloveOption = "127.0.0.1:8765",
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    ca: CaOption = None,
    cert: CertOption = None,
    key: KeyOption = None,
    timeout: Annotated[
        float,
        typer.Option("--timeout", help="Seconds to wait for the run's roster and supervisor."),
    ] = 30.0,
    max_robots: Annotated[
        int,
        typer.Option(
            "--max-robots",
            min=1,
            help="Most robots a run may have to be viewed (what a roster names, the viewer "
            "holds; anyone may publish one on a mesh without --users).",
        ),
    ] = lim.VIEW_MAX_ROBOTS,
) -> None:
    """Serve a running mesh live to the Foxglove app, from any machine that reaches its
    router: the recording's topics, measured here from what the mesh publishes.

    On a mesh with --users, log in as a robot-N or operator-NAME user (they may read
    everything; the viewer publishes nothing). Exit 0 when the run ended (its stop was
    heard), 2 on bad arguments, 3 if no such run answered, the router refused the session,
    the port is taken, or the run went away without its stop (no roster for 5 s: its
    supervisor or router died), 130 if interrupted.
    """
    from gcf_mesh.nodes.viewer import view_session

    check_run_name(run)
    check_endpoints("--connect", connect)
    address = live_address(foxglove)
    overrides = client_overrides_or_exit(user, password_file, ca, cert, key)
    code = view_session(
        connect,
        overrides,
        run,
        address,
        timeout,
        lambda line: typer.echo(line, err=True),
        max_robots,
    )
    raise typer.Exit(code)


@app.command("ros2")
def ros2_cmd(
    run: Annotated[str, typer.Argument(help="Run to publish (its name, as up printed it).")],
    connect: Annotated[
        list[str],
        typer.Option("--connect", metavar="ENDPOINT", help="Router endpoint, e.g. tcp/HOST:PORT."),
    ],
    namespace: Annotated[
        str | None,
        typer.Option(
            "--namespace",
            help="ROS 2 namespace of the run's topics.",
            show_default="the run's name as a ROS name, e.g. /fig09_triangle_20261225T060000_42",
        ),
    ] = None,
    frame: Annotated[
        str, typer.Option("--frame", help="Fixed world frame of the poses and markers.")
    ] = "map",
    user: UserOption = None,
    password_file: PasswordFileOption = None,
    ca: CaOption = None,
    cert: CertOption = None,
    key: KeyOption = None,
    timeout: Annotated[
        float,
        typer.Option("--timeout", help="Seconds to wait for the run's roster and supervisor."),
    ] = 30.0,
    max_robots: Annotated[
        int,
        typer.Option(
            "--max-robots",
            min=1,
            help="Most robots a run may have to be published (as view's).",
        ),
    ] = lim.VIEW_MAX_ROBOTS,
) -> None:
    """Publish a running mesh to ROS 2, from any machine that reaches its router: each
    member's nav_msgs/Odometry and e_f, the formation as a MarkerArray, the events on
    /rosout and the run's time on /clock (docs/ros2.md).

    Authenticated as view is (a robot-N or operator-NAME user on a mesh with --users).
    Needs rclpy (pip install 'gcf-mesh[ros2]', or a sourced ROS 2). Exit codes as view's:
    0 the run ended, 2 bad arguments or no ROS 2, 3 no such run, refused or gone, 130
    interrupted.
    """
    require_ros2()
    from gcf_mesh.ros2 import Ros2Unavailable
    from gcf_mesh.ros2.bridge import ros2_session

    check_run_name(run)
    check_endpoints("--connect", connect)
    if namespace is not None:
        check_namespace("--namespace", namespace)
    if not ROS_FRAME.fullmatch(frame):
        fail(f"--frame: expected a frame name such as map, got {printable(repr(frame), 80)}")
    overrides = client_overrides_or_exit(user, password_file, ca, cert, key)
    try:
        code = ros2_session(
            connect,
            overrides,
            run,
            timeout,
            lambda line: typer.echo(line, err=True),
            namespace,
            frame,
            max_robots,
        )
    except Ros2Unavailable as exc:
        fail(str(exc))
    raise typer.Exit(code)
