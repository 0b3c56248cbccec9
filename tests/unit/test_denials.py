"""Counting access-control denials from Zenoh 1.10's router log (line formats as Zenoh
1.10.2 writes them, ANSI colours included)."""

from __future__ import annotations

from gcf_mesh.nodes.denials import DenialCounter

ZID = "73650c99c2f4fe80c918e4b51d461782"
ACL = "\x1b[2mzenoh::net::routing::interceptor::access_control\x1b[0m\x1b[2m:\x1b[0m"
HEAD = "\x1b[2m2026-12-13T01:34:26.725915Z\x1b[0m \x1b[35mTRACE\x1b[0m rx-1 ThreadId({t}) "
SUBJECT = f"{ZID} on Interface(lo)+Username(robot8)+Transport(Tcp)+{ZID}"


def _line(text: str, thread: int = 9) -> str:
    return HEAD.format(t=thread) + ACL + " " + text + "\n"


def test_denied_puts_are_counted_per_user_and_key() -> None:
    c = DenialCounter()
    c.feed(_line(f"{SUBJECT} is authorized to Put (ingress) on gcf/r/robot/8/state"))
    first = c.feed(_line(f"{SUBJECT} is unauthorized to Put (ingress) on gcf/r/robot/7/cmd"))
    assert first == "denied robot8 put on gcf/r/robot/7/cmd (further attempts are counted)"
    cached = f"Using cached result: {ZID} is unauthorized to Put (ingress) on gcf/r/robot/7/cmd"
    assert c.feed(_line(cached)) is None
    c.feed(_line(f"{SUBJECT} is unauthorized to Put (egress) on gcf/r/robot/7/cmd"))
    assert c.denied == {("robot8", "put", "gcf/r/robot/7/cmd"): 2}
    assert c.as_dict()["total"] == 2


def test_precomputed_verdicts_of_a_declaration_are_not_messages() -> None:
    c = DenialCounter()
    c.feed(_line("ACL (ingress): caching permissions for `gcf/r/robot/7/cmd` ..."))
    # Nine verdicts follow a declaration on its thread, one per message type; then a put.
    for _ in range(10):
        c.feed(_line(f"{SUBJECT} is unauthorized to Put (ingress) on gcf/r/robot/7/cmd"))
    assert c.total == 1
    other = DenialCounter()
    other.feed(_line("ACL (ingress): caching permissions for `k` ...", thread=9))
    other.feed(_line(f"{SUBJECT} is unauthorized to Put (ingress) on k", thread=5))
    assert other.total == 1, "only the declaring thread's verdicts are skipped"


def test_refused_sessions_are_counted_by_reason() -> None:
    c = DenialCounter()
    base = (
        "2026-12-13T01:34:35Z DEBUG acc-0 ThreadId(05) "
        "zenoh_transport::unicast::establishment::accept: "
    )
    c.feed(base + "UsrPwd extension - Recv OpenSyn. Invalid password. at /x/usrpwd.rs:424.\n")
    c.feed(base + "UsrPwd extension - Recv OpenSyn. Invalid user. at /x/usrpwd.rs:418.\n")
    c.feed(base + "UsrPwd extension - Recv InitSyn. Expected extension. at /x/usrpwd.rs:380.\n")
    c.feed(base + "New transport link accepted from a to b\n")
    assert c.as_dict()["refused_sessions"] == {
        "expected extension": 1,
        "invalid password": 1,
        "invalid user": 1,
    }
    assert c.total == 0
