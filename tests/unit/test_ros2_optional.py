"""ROS 2 is optional (issue 22, item 4): without rclpy, ``robot --ros2`` fails in the one
line of :data:`~gcf_mesh.ros2.ROS2_MISSING` (exit 2, nothing started), and nothing outside
``gcf_mesh/ros2/`` imports rclpy: the CLI, a plain ``robot`` and ``sim`` run without it."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from gcf_mesh.ros2 import ROS2_MISSING

PACKAGE = Path(__file__).resolve().parents[2] / "gcf_mesh"
CONFIGS = PACKAGE.parent / "configs"
ROS_MODULES = {"rclpy", "rosidl_runtime_py", "geometry_msgs", "nav_msgs", "std_msgs"}

# Runs the CLI with rclpy unimportable (as where it is not installed).
WITHOUT_RCLPY = """
import sys
sys.modules["rclpy"] = None  # `import rclpy` raises ImportError
sys.argv = ["gcf-mesh", *sys.argv[1:]]
from gcf_mesh.cli import main
main()
"""

# Runs the CLI, then says whether any ROS module was imported.
ROS_IMPORTED = """
import sys
sys.argv = ["gcf-mesh", *sys.argv[1:]]
from gcf_mesh.cli import main
try:
    main()
except SystemExit as exc:
    code = exc.code
print(sorted(m for m in sys.modules if m.split(".")[0] in %r), code)
"""


def _run(script: str, *args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", script, *args], capture_output=True, text=True, timeout=120
    )


def test_robot_ros2_without_rclpy_says_how_to_get_it_in_one_line() -> None:
    proc = _run(WITHOUT_RCLPY, "robot", "--connect", "tcp/127.0.0.1:9", "--ros2", "/tb3")
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.splitlines() == [f"gcf-mesh robot: error: {ROS2_MISSING}"], proc.stderr


def test_the_cli_a_plain_robot_and_sim_import_no_ros() -> None:
    robot = _run(
        ROS_IMPORTED % (ROS_MODULES,),
        "robot",
        "--connect",
        "tcp/127.0.0.1:9",  # nothing listens: it fails to connect, as a robot may
        "--timeout",
        "1",
    )
    assert robot.stdout.split()[-2:] == ["[]", "3"], robot.stdout + robot.stderr
    sim = _run(ROS_IMPORTED % (ROS_MODULES,), "sim", str(CONFIGS / "fig09_triangle.yaml"))
    assert sim.stdout.splitlines()[-1].startswith("[] "), sim.stdout[-2000:] + sim.stderr


def test_options_of_a_ros2_robot_need_ros2() -> None:
    proc = _run(WITHOUT_RCLPY, "robot", "--connect", "tcp/127.0.0.1:9", "--cmd-stamped")
    assert proc.returncode == 2 and "--cmd-stamped needs --ros2 NAMESPACE" in proc.stderr


def test_only_the_ros2_package_imports_ros() -> None:
    users = set()
    for path in PACKAGE.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            if any(n.split(".")[0] in ROS_MODULES for n in names):
                users.add(path.relative_to(PACKAGE).parts[0])
    assert users <= {"ros2"}, users
