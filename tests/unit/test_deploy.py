"""The deploy/ material: the router configuration loads in the real zenoh library, and every
command and option in the systemd units and the compose file is one gcf-mesh has."""

from __future__ import annotations

import configparser
import json
import os
import shlex
import stat
import subprocess
from pathlib import Path

import pytest
import typer
import yaml
import zenoh

from gcf_mesh.cli import app
from gcf_mesh.security import SITE_USER, read_users

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"
ROOT = DEPLOY.parent


def test_router_config_loads_and_is_explicit() -> None:
    conf = zenoh.Config.from_file(str(DEPLOY / "zenoh-router.json5"))
    assert json.loads(conf.get_json("mode")) == "router"
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("scouting/gossip/enabled")) is False
    listen = json.loads(conf.get_json("listen/endpoints"))
    # Explicit, and loopback: never zenoh's default of every interface.
    assert listen == ["tcp/127.0.0.1:7447"]


def _check_command(words: list[str]) -> None:
    """``gcf-mesh SUB ARGS...``: SUB exists and every --option is one of its options."""
    group = typer.main.get_command(app)
    assert isinstance(group, typer.core.TyperGroup)
    sub = group.commands[words[0]]
    options = {opt for p in sub.params for opt in p.opts}
    for word in words[1:]:
        if word.startswith("--"):
            assert word in options, f"gcf-mesh {words[0]} has no option {word}"


def _unit(name: str) -> configparser.ConfigParser:
    unit = configparser.ConfigParser(strict=False, interpolation=None)
    unit.optionxform = str  # type: ignore[assignment,method-assign]
    unit.read(DEPLOY / "systemd" / name)
    return unit


def _env_example() -> dict[str, str]:
    lines = (DEPLOY / "systemd" / "gcf-mesh.env.example").read_text().splitlines()
    return dict(ln.split("=", 1) for ln in lines if ln and not ln.startswith("#"))


@pytest.mark.parametrize("name", ["gcf-mesh-router.service", "gcf-mesh-robot@.service"])
def test_systemd_units_run_real_commands(name: str) -> None:
    unit = _unit(name)
    assert {"Unit", "Service", "Install"} <= set(unit.sections())
    service = unit["Service"]
    assert service["KillSignal"] == "SIGINT", "a robot leaves cleanly on stop"
    words = shlex.split(service["ExecStart"])
    assert words[0] == "/opt/gcf-mesh/.venv/bin/gcf-mesh"
    env = _env_example()
    expanded: list[str] = []
    for word in words[1:]:
        if word.startswith("$") and not word.startswith("${"):
            expanded += shlex.split(env[word[1:]])
        else:
            expanded.append(word)
    _check_command(expanded)
    assert "--password " not in service["ExecStart"], "no secret on a command line"


def test_compose_file_wires_two_sites() -> None:
    compose = yaml.safe_load((DEPLOY / "compose.yaml").read_text())
    services = compose["services"]
    for name, svc in services.items():
        _check_command([str(w) for w in svc["command"]])
        for secret in svc.get("secrets", []):
            assert secret in compose["secrets"], (name, secret)
    # Robots reach the mesh only through their site's router.
    assert set(services["mesh"]["networks"]) == {"site-a", "wan"}
    assert set(services["router-b"]["networks"]) == {"wan", "site-b"}
    for name in ("robot-30", "robot-31"):
        assert services[name]["networks"] == ["site-b"]
        assert "tcp/router-b:7447" in services[name]["command"]
    dockerfile = (DEPLOY / "Dockerfile").read_text()
    for line in dockerfile.splitlines():
        if line.startswith("COPY") and "pyproject" not in line:
            assert (ROOT / line.split()[1]).exists(), line


def test_make_secrets_makes_what_compose_reads(tmp_path: Path) -> None:
    out = tmp_path / "secrets"
    subprocess.run(["bash", str(DEPLOY / "make-secrets.sh"), str(out)], check=True, timeout=30)
    compose = yaml.safe_load((DEPLOY / "compose.yaml").read_text())
    for secret in compose["secrets"].values():
        path = out / Path(secret["file"]).name
        assert path.is_file(), path
        assert stat.S_IMODE(path.stat().st_mode) == 0o600, path
    robots_b = read_users(out / "robots-b.txt")
    assert set(robots_b) == {"robot-30", "robot-31"}
    assert (out / "robot-30.password").read_text().strip() == robots_b["robot-30"]
    sites = read_users(out / "sites.txt", SITE_USER)
    assert (out / "site-b.password").read_text().strip() == sites["site-b"]
    assert os.access(DEPLOY / "make-secrets.sh", os.X_OK)
