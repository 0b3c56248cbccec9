"""The shipped Zenoh router configuration loads in the real zenoh library and says what
gcf-mesh relies on."""

from __future__ import annotations

import json
from pathlib import Path

import zenoh

DEPLOY = Path(__file__).resolve().parents[2] / "deploy"


def test_router_config_loads_and_is_explicit() -> None:
    conf = zenoh.Config.from_file(str(DEPLOY / "zenoh-router.json5"))
    assert json.loads(conf.get_json("mode")) == "router"
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    assert json.loads(conf.get_json("scouting/gossip/enabled")) is False
    listen = json.loads(conf.get_json("listen/endpoints"))
    # Explicit, and loopback: never zenoh's default of every interface.
    assert listen == ["tcp/127.0.0.1:7447"]
