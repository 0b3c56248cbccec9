"""Counting what Zenoh's access control denied, from the router's own log.

Zenoh 1.10 tells nobody when it drops a message for access control: not the sender, not
the intended receivers, not the Python API. It logs it, at TRACE under
``zenoh::net::routing::interceptor::access_control``, to file descriptor 1. The router
process (``--count-denials``) points that descriptor at a pipe before Zenoh starts logging
and feeds every line to :class:`DenialCounter`. The lines look like::

    <zid> on Interface(lo)+Username(robot8)+Transport(Tcp)+<zid> is unauthorized to Put
        (ingress) on gcf/r/robot/7/cmd       (one line)
    Using cached result: <zid> is unauthorized to Put (ingress) on gcf/r/robot/7/cmd
    ACL (ingress): caching permissions for `gcf/r/robot/7/cmd` ...

The last kind is not a message: when a key expression is declared, Zenoh works out the
permissions of all nine message types for it at once, logging nine verdicts on that thread,
which are skipped. A cached verdict names only the session id, mapped back to its user
from the session's earlier lines. Measured in ``tests/unit/test_denials.py`` on lines that
Zenoh 1.10.2 wrote.
"""

from __future__ import annotations

import re
from collections import Counter

__all__ = ["LOG_FILTER", "DenialCounter"]

LOG_FILTER = (
    "warn,zenoh::net::routing::interceptor::access_control=trace,"
    "zenoh_transport::unicast::establishment::accept=debug"
)
"""``RUST_LOG`` for a counting router: access-control verdicts, why sessions were refused,
and warnings. (Never ``debug`` for all of Zenoh: its config dump prints passwords.)"""

_TARGET = "interceptor::access_control"
_REFUSED = re.compile(r"establishment::accept: UsrPwd extension - .*?\. (?P<why>[^.]+)\.")
_VERDICT = re.compile(
    r"(?P<cached>Using cached result: )?(?P<zid>[0-9a-f]+)(?: on (?P<subject>\S+))? "
    r"is (?P<verdict>unauthorized|authorized) to (?P<action>.+?) \((?P<flow>ingress|egress)\)"
    r" on (?P<key>\S+)"
)
_CACHING = re.compile(r"ACL \((?:ingress|egress)\): caching permissions for")
_THREAD = re.compile(r"ThreadId\((\d+)\)")
_USER = re.compile(r"Username\(([^)]*)\)")
_ANSI = re.compile(r"\x1b\[[0-9;]*m")
_PRECOMPUTED = 9  # message types Zenoh decides at once when a key expression is declared


class DenialCounter:
    """Denied messages by ``(user, action, key)``, fed one log line at a time."""

    def __init__(self) -> None:
        self.denied: Counter[tuple[str, str, str]] = Counter()
        self.refused: Counter[str] = Counter()  # sessions refused at authentication, by reason
        self._users: dict[str, str] = {}
        self._skip: dict[str, int] = {}

    def feed(self, line: str) -> str | None:
        """Count what ``line`` reports; return a sentence for the log the first time a
        session is refused for a reason or a user is denied a key, else None."""
        # Most lines are verdicts for allowed messages of sessions already known: skip
        # them before any regular expression (the router feeds every message's line).
        if " is authorized to " in line and "Using cached result" in line:
            return None
        line = _ANSI.sub("", line)
        if (refused := _REFUSED.search(line)) is not None:
            why = refused["why"].lower()
            self.refused[why] += 1
            return f"refused a session: {why}" if self.refused[why] == 1 else None
        if _TARGET not in line:
            return None
        thread = _THREAD.search(line)
        tid = thread.group(1) if thread else "?"
        if _CACHING.search(line):
            self._skip[tid] = _PRECOMPUTED
            return None
        m = _VERDICT.search(line)
        if m is None:
            return None
        if m["subject"]:
            named = _USER.search(m["subject"])
            self._users[m["zid"]] = named.group(1) if named else m["subject"]
        if not m["cached"] and self._skip.get(tid, 0) > 0:
            self._skip[tid] -= 1
            return None
        if m["verdict"] != "unauthorized" or m["flow"] != "ingress":
            return None
        user = self._users.get(m["zid"], m["zid"])
        what = (user, m["action"].lower(), m["key"])
        self.denied[what] += 1
        if self.denied[what] > 1:
            return None
        return f"denied {user} {what[1]} on {what[2]} (further attempts are counted)"

    @property
    def total(self) -> int:
        return sum(self.denied.values())

    def as_dict(self) -> dict[str, object]:
        """``{"total": n, "attempts": [{"user", "action", "key", "count"}, ...],
        "refused_sessions": {reason: n}}``."""
        return {
            "total": self.total,
            "refused_sessions": dict(sorted(self.refused.items())),
            "attempts": [
                {"user": u, "action": a, "key": k, "count": n}
                for (u, a, k), n in sorted(self.denied.items())
            ],
        }
