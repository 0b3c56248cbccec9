"""Write ``docs/scenario-reference.md``: every scenario field with its type, default and bound,
taken from the validator's own declarations, so the reference cannot drift from what
``gcf-mesh validate`` accepts; and the JSON Schema of the format that ships in the package
(``gcf_mesh/schemas/scenario.schema.json``, :mod:`gcf_mesh.scenario_schema`), made from the
same declarations.

How: the scenario readers read every field through :class:`gcf_mesh.fields.Fields`
(``number("dt", ge=lim.MIN_DT, le=lim.MAX_DT)``, ``string("mode", choices=...)``, ...).
:func:`gcf_mesh.scenario_fields.traced_reads` parses a corpus (every file in ``configs/``
and variants that reach every optional section and every law) with those methods traced:
each call gives the field's path, its kind, its default and its bounds, as the validator
applies them. A bound or default that is another field's value (``max_age >= dt``) is
written here as that field, from the call's own source text. Checks that join several
fields (``physics_dt`` divides ``dt``, robots x ticks) are not a single call: they are
listed by hand on the scenario page (*Bounds*).

    .venv/bin/python tools/scenario_reference.py            # rewrite the page and the schema
    .venv/bin/python tools/scenario_reference.py --check    # exit 1 if either is stale

``tests/unit/test_docs.py`` runs the check.
"""

from __future__ import annotations

import argparse
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcf_mesh import scenario_schema
from gcf_mesh.scenario_fields import (
    ITEM_NUMBER,
    ITEM_VECTOR,
    FieldRead,
    constant_like,
    traced_reads,
)

ROOT = Path(__file__).resolve().parent.parent
PAGE = ROOT / "docs" / "scenario-reference.md"

# A bound or default that is another value of the file, by the text of the reader's call.
SYMBOLS = {
    "dt": "`time.dt`",
    "s.duration": "`time.duration`",
    "v_max": "`robot_defaults.v_max`",
    "omega_max": "`robot_defaults.omega_max`",
    "base.latency": "`network.default`'s",
    "base.jitter": "`network.default`'s",
    "base.jitter_dist": "`network.default`'s",
    "base.loss": "`network.default`'s",
    "... if base is None else base.capacity": "`network.receiver`'s (required there)",
    "... if base is None else base.queue": "`network.receiver`'s (required there)",
    "default_members if default_members is not None else ...": "the group's followers",
    "assign_default": "`fixed` (`optimal` in `schedule`)",
    "f'group{len(groups) + 1}'": "`group1`, `group2`, ...",
}

KINDS = {
    "number": "number",
    "integer": "integer",
    "string": "string",
    "name": "name",
    "boolean": "boolean",
    "vector": "list of numbers",
    "seq": "list",
    "node": "mapping",
    "opt_node": "mapping",
    "raw": "value",
}

# What a key read as a plain value is (the reader checks it by hand), and when a key that
# has no default is needed. The test fails on a key here that the readers no longer read.
VALUE_KINDS = {
    "network.links[].from": "robot id or `plant`",
    "network.links[].to": "robot id or `plant`",
    "network.receivers[].robot": "robot id of the file, at most once",
    "topology.adjacency": "N x N list of numbers (robots in file order)",
    "schedule[].formation": "mapping, as `groups[].formation`",
    "groups[].formation.slots": "mapping: follower id to `[x, y]`",
    "schedule[].formation.slots": "mapping: follower id to `[x, y]`",
    "schedule[].group": "a group's name, or `leaders`",
    "convergence.hold": "number",
    "schedule": "list",
}
WHEN = {
    "leaders_formation": "required with two groups or more; refused with one",
    "topology.adjacency": "with `mode: explicit` (required there)",
    "topology.k": "with `mode: nearest` (required there); < robots",
    "topology.radius": "with `mode: range` (required there)",
    "leader.path.v": "with `type: circle` or `line`",
    "leader.path.omega": "with `type: circle`",
    "leader.path.point": "with `type: goal`",
    "leader.path.points": "with `type: waypoints`; at most 10,000",
    "leader.id": "default: the largest out-degree (explicit) or the first group's leader",
    "groups[].formation.shape": "one of `shape`, `parts`, `slots`",
    "groups[].formation.parts": "one of `shape`, `parts`, `slots`",
    "groups[].formation.slots": "one of `shape`, `parts`, `slots`",
    "schedule[].formation.shape": "one of `shape`, `parts`, `slots`",
    "schedule[].formation.slots": "one of `shape`, `parts`, `slots`",
    "schedule": "at most 100 entries, in time order",
    "groups[].formation.parts[].members": "the part's followers",
}


@dataclass
class Entry:
    path: str
    kind: str
    default: str
    bound: str
    laws: set[str] = field(default_factory=set)


def _shown(value: Any, source: str | None) -> str:
    if source is not None and source in SYMBOLS:
        return SYMBOLS[source]
    if source is not None and not constant_like(source):
        raise SystemExit(f"scenario_reference: name the value {source!r} in SYMBOLS")
    if isinstance(value, bool):
        return "`true`" if value else "`false`"
    if isinstance(value, float):
        if math.isinf(value):
            return "inf"
        text = f"{value:g}"
        if "e+" in text:
            mant, exp = text.split("e+")
            return f"{mant} x 10^{int(exp)}" if mant != "1" else f"10^{int(exp)}"
        return text
    if isinstance(value, (list, tuple)):
        return "`[" + ", ".join(_shown(v, None).strip("`") for v in value) + "]`"
    if value is None:
        return "none"
    if isinstance(value, str):
        return f"`{value}`" if value else '`""`'
    return str(value)


def _bounds(kwargs: Any, source: Any) -> list[str]:
    parts = []
    for op, sym in (("gt", ">"), ("ge", ">="), ("le", "<=")):
        if kwargs.get(op) is not None:
            parts.append(f"{sym} {_shown(kwargs[op], source.get(op))}")
    return parts


def entry_of(read: FieldRead) -> Entry:
    """The reference's row of one read of the validator (kind, default and bound, shown)."""
    name, args, kwargs, src = read.method, read.args, read.kwargs, read.source
    if name == ITEM_NUMBER:
        return Entry(read.field, "number", "", "; ".join(_bounds(kwargs, {})), {read.law})
    if name == ITEM_VECTOR:
        length, limit = args
        bound = f"each within +-{_shown(float(limit), None)}"
        return Entry(read.field, f"list of {length} numbers", "", bound, {read.law})
    if name in ("node", "opt_node"):
        required = name == "node" and not read.asked
        return Entry(read.field, "mapping", "required" if required else "optional", "",
                     {read.law})  # fmt: skip
    default: Any = args[0] if args else kwargs.get("default", ...)
    if name == "vector":
        default = args[1] if len(args) > 1 else kwargs.get("default", ...)
    required = default is ... and kwargs.get("required", True) and not read.asked
    dshown = (
        "required"
        if required
        else ("optional" if default is ... else _shown(default, src.get("default")))
    )
    if name == "vector" and len(args) > 1:
        dshown = _shown(default, None)
    parts = _bounds(kwargs, src)
    if (name == "string" and kwargs.get("choices") is not None) or (
        name == "string" and len(args) > 1 and args[1] is not None
    ):
        choices = kwargs.get("choices", args[1] if len(args) > 1 else None)
        parts.append("one of " + ", ".join(f"`{c}`" for c in choices))
    if name == "string" and "max_length" in kwargs:
        parts.append(f"at most {kwargs['max_length']} characters")
    if name == "name":
        parts.append("1-64 of `A-Z a-z 0-9 _ . -`, not starting with `-` or `.`")
    kind = KINDS[name]
    if name == "vector":
        length = args[0] if args else kwargs["length"]
        kind = f"list of {length} numbers"
        limit = kwargs.get("limit", math.inf)
        if isinstance(limit, (int, float)):
            if not math.isinf(limit):
                parts.append(f"each within +-{_shown(float(limit), None)}")
        else:
            parts.append("within +-" + " / +-".join(_shown(float(v), None) for v in limit))
    return Entry(read.field, kind, dshown, "; ".join(parts), {read.law})


def collect() -> list[Entry]:
    """One entry per field, kind, default and bound, with the laws it was read under."""
    entries: dict[tuple[str, str, str, str], Entry] = {}
    for read in traced_reads():
        e = entry_of(read)
        key = (e.path, e.kind, e.default, e.bound)
        entries.setdefault(key, Entry(*key)).laws |= e.laws
    return list(entries.values())


SECTION_ORDER = [
    "name",
    "description",
    "seed",
    "time",
    "convergence",
    "d",
    "robot_defaults",
    "robots",
    "groups",
    "leaders_formation",
    "schedule",
    "leader",
    "topology",
    "controller",
    "pfc",
    "network",
    "clock",
    "starts",
    "feasibility",
]
ALL_LAWS = {"gcf", "kanayama", "lpsi", "pfc"}


def render(entries: list[Entry]) -> str:
    # A field read the same way under every law it is read under is one row.
    merged: dict[tuple[str, str, str, str], Entry] = {}
    for e in entries:
        key = (e.path, e.kind, e.default, e.bound)
        merged.setdefault(key, Entry(*key)).laws |= e.laws
    by_path: dict[str, list[Entry]] = {}
    for e in merged.values():
        by_path.setdefault(e.path, []).append(e)
    for path, rows in by_path.items():
        plain = [e for e in rows if e.kind == "value"]
        typed = [e for e in rows if e.kind != "value"]
        if plain and typed:  # read as a value first (None?), then checked as its type
            for e in typed:
                e.default = plain[0].default if e.default == "required" else e.default
                e.laws |= plain[0].laws
            rows[:] = typed
        if path in VALUE_KINDS:
            for e in rows:
                e.kind = VALUE_KINDS[path] if e.kind in ("value", "list") else e.kind
        # rows that differ only in the laws they were reached under: one row
        seen: dict[tuple[str, str, str], Entry] = {}
        for e in rows:
            k = (e.kind, e.default, e.bound)
            if k in seen:
                seen[k].laws |= e.laws
            else:
                seen[k] = e
        rows[:] = list(seen.values())
        if path in WHEN:
            for e in rows:
                e.bound = "; ".join(x for x in (e.bound, WHEN[path]) if x)
    formation_laws = {"gcf", "kanayama", "lpsi"}

    def laws_of(e: Entry) -> str:
        if e.laws >= ALL_LAWS:
            return "all"
        if e.laws >= formation_laws and "pfc" not in e.laws:
            return "formation laws"
        return ", ".join(sorted(e.laws))

    def order(path: str) -> tuple[int, str]:
        top = re.split(r"[.\[]", path, maxsplit=1)[0]
        return (SECTION_ORDER.index(top) if top in SECTION_ORDER else 99, "")

    paths = sorted(by_path, key=order)  # stable: the readers' own order within a section
    out = [
        "# Every field and its bound",
        "",
        "<!-- Generated by tools/scenario_reference.py from the validator's own declarations;",
        "     do not edit: run `.venv/bin/python tools/scenario_reference.py`. -->",
        "",
        "Every key a scenario file may have, as the validator reads it: its type, its default",
        "(*required*: no default; *optional*: may be left out, with no default value), and",
        "the bound `gcf-mesh validate` (and so `sim`, `up`, `sweep`) enforces. Generated from",
        "the readers' calls in `gcf_mesh/scenario/` and the laws' sections",
        "(`tools/scenario_reference.py`; a test fails when this page is stale). `[]` is any",
        "item of a list; *laws* says under which laws the key is read (a formation law's file",
        "has `controller`, PFC's has `pfc`). Bounds that join several fields (`physics_dt`",
        "divides `dt`, robots x ticks, the reach of a run, `topology.k` < robots) are in",
        "[Scenario files](scenarios.md#bounds-and-why). An unknown key is an error, with the",
        "nearest valid name. The same declarations make the format's JSON Schema, for editors",
        "([Checking as you type](scenarios.md#checking-as-you-type-the-json-schema)).",
        "",
    ]
    current = None
    for path in paths:
        top = re.split(r"[.\[]", path, maxsplit=1)[0]
        if top != current:
            current = top
            out += [
                "",
                f"## `{top}`",
                "",
                "| field | type | default | bound | laws |",
                "|---|---|---|---|---|",
            ]
        for e in by_path[path]:
            bound = e.bound.replace("|", "\\|") or "-"
            out.append(f"| `{e.path}` | {e.kind} | {e.default or '-'} | {bound} | {laws_of(e)} |")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the page is stale")
    args = parser.parse_args(argv)
    entries = collect()
    unknown = (set(VALUE_KINDS) | set(WHEN)) - {e.path for e in entries}
    if unknown:
        raise SystemExit(f"scenario_reference: no longer read: {', '.join(sorted(unknown))}")
    outputs = {PAGE: render(entries), scenario_schema.SCHEMA_FILE: scenario_schema.schema_text()}
    if args.check:
        stale = [p for p, text in outputs.items() if not p.exists() or p.read_text() != text]
        for path in stale:
            print(f"{path.relative_to(ROOT)} is stale: run tools/scenario_reference.py")
        return 1 if stale else 0
    for path, text in outputs.items():
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
        print(f"wrote {path.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
