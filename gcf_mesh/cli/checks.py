"""Checks of the options that reach the network (endpoints, credentials, names), each
exiting 2 with the one line that names the option; the policy itself is
:mod:`gcf_mesh.security`'s."""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from gcf_mesh import limits as lim
from gcf_mesh.fields import name_problem, printable

if TYPE_CHECKING:
    # Imported where used: `gcf-mesh robot --connect` runs a GCF robot, which needs no numpy.
    pass
from gcf_mesh.cli.root import fail
from gcf_mesh.security import endpoint_problem, is_loopback, listen_problem


def require_ros2() -> None:
    """Exit 2 with the one line :data:`~gcf_mesh.ros2.ROS2_MISSING` unless rclpy (and the
    message packages the bridge publishes) import."""
    from gcf_mesh.ros2 import Ros2Unavailable, require_rclpy

    try:
        require_rclpy()
        from gcf_mesh.ros2.bridge import message_class
        from gcf_mesh.ros2.convert import CLOCK_TYPE, FLOAT64, LOG_TYPE, MARKER_ARRAY, ODOMETRY

        for msgtype in (ODOMETRY, FLOAT64, MARKER_ARRAY, LOG_TYPE, CLOCK_TYPE):
            message_class(msgtype)
    except Ros2Unavailable as exc:
        fail(str(exc))


ROS_NAMESPACE = re.compile(r"(/[A-Za-z_][A-Za-z0-9_]*)+")
ROS_FRAME = re.compile(r"[A-Za-z_][A-Za-z0-9_/]*")


def check_namespace(option: str, namespace: str) -> None:
    """Exit 2 naming ``option`` unless ``namespace`` is an absolute ROS 2 namespace."""
    if not ROS_NAMESPACE.fullmatch(namespace):
        fail(
            f"{option}: expected a ROS 2 namespace such as /lab/run1 (letters, digits and _, "
            f"each part not starting with a digit), got {printable(repr(namespace), 80)}"
        )


def live_address(text: str | None) -> Any:
    """``--foxglove [HOST:]PORT`` as an address that can be listened on now, else exit 2."""
    if text is None:
        return None
    from gcf_mesh.recording.live import parse_address, port_problem

    try:
        address = parse_address(text)
    except ValueError as exc:
        fail(f"--foxglove: {exc}")
    problem = port_problem(address)
    if problem is not None:
        fail(f"--foxglove: {problem}")
    if not is_loopback(f"tcp/{address}"):
        typer.echo(
            f"gcf-mesh: warning: --foxglove {address}: the live view has no authentication; "
            "anyone who reaches it sees the run",
            err=True,
        )
    return address


def check_run_name(name: str) -> None:
    """Exit 2 unless ``name`` is a run name (:func:`~gcf_mesh.fields.name_problem`)."""
    problem = name_problem(name, lim.MAX_RUN_NAME_LENGTH)
    if problem is not None:
        fail(f"--run: {problem}, got {printable(repr(name), 80)}")


def check_listen(endpoints: list[str], users: bool, tls: bool) -> None:
    problem = listen_problem(endpoints, users, tls)
    if problem is not None:
        fail(problem)


def check_regular(option: str, path: Path) -> None:
    """Exit 2 unless ``path`` is a regular file (a named pipe would block the read)."""
    import stat

    try:
        mode = path.stat().st_mode
    except OSError as exc:
        fail(f"{option}: {path}: cannot read: {exc.strerror or exc}")
    if not stat.S_ISREG(mode):
        fail(f"{option}: {path}: expected a regular file")


def check_security(users: Path | None, sites: Path | None, tls: Path | None) -> None:
    """Exit 2 with a clear message for unreadable credential files."""
    from gcf_mesh.security import SITE_USER, pki_folder, read_users

    for option, path, names in (("--users", users, None), ("--sites", sites, SITE_USER)):
        if path is not None:
            check_regular(option, path)
            try:
                read_users(path) if names is None else read_users(path, names)
            except ValueError as exc:
                fail(f"{option}: {exc}")
    if sites is not None and users is None:
        fail("--sites needs --users (site routers authenticate like robots)")
    if tls is not None:
        try:
            pki_folder(tls)
        except ValueError as exc:
            fail(f"--tls: {exc}")


def check_endpoints(option: str, endpoints: Sequence[str] | None) -> None:
    """Exit 2 naming ``option`` if one of ``endpoints`` is not an endpoint
    (:func:`endpoint_problem`)."""
    for ep in endpoints or ():
        problem = endpoint_problem(ep)
        if problem is not None:
            fail(f"{option}: {problem}")


def numbers_option(option: str, text: str | None, n: int) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        fail(f"{option}: expected {n} comma-separated numbers, got {text!r}")
    if len(values) != n:
        fail(f"{option}: expected {n} comma-separated numbers, got {text!r}")
    return values


# A client's credentials, as ``gcf-mesh robot`` and ``gcf-mesh formation`` take them.
UserOption = Annotated[
    str | None, typer.Option("--user", help="User name.", show_default="$GCF_MESH_USER")
]
PasswordFileOption = Annotated[
    Path | None,
    typer.Option(
        "--password-file",
        help="File whose first line is the password.",
        show_default="$GCF_MESH_PASSWORD",
    ),
]
CaOption = Annotated[
    Path | None, typer.Option("--ca", help="CA certificate (TLS).", show_default="no TLS")
]
CertOption = Annotated[
    Path | None, typer.Option("--cert", help="Own certificate (mTLS).", show_default="none")
]
KeyOption = Annotated[
    Path | None, typer.Option("--key", help="Own private key (mTLS).", show_default="none")
]


def client_overrides_or_exit(
    user: str | None,
    password_file: Path | None,
    ca: Path | None,
    cert: Path | None,
    key: Path | None,
) -> dict[str, Any]:
    """The Zenoh client settings of those credential options (a robot's, a viewer's, an
    operator's), or exit 2 naming the option."""
    from gcf_mesh.security import client_overrides

    try:
        return client_overrides(user, password_file, ca, cert, key)
    except ValueError as exc:
        fail(str(exc))
