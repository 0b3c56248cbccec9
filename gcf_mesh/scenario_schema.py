"""The JSON Schema of scenario files, made from the validator's own declarations.

:func:`scenario_schema` builds it from :func:`gcf_mesh.scenario_fields.traced_reads`, the
validator's reads of every field (the same source as ``docs/scenario-reference.md``): each
mapping it reads is an object that allows only the keys read (``additionalProperties:
false``: an unknown key is an error there too), each key required where every mapping of
its kind required it, each value of the type read, with the bounds and choices the reader
applies and its default where that is a constant.

What the schema cannot say, it leaves to ``gcf-mesh validate``: bounds that are another
field's value (``max_age >= time.dt``, ``schedule[].t <= time.duration``), checks that join
fields (``physics_dt`` divides ``dt``, robots x ticks, feasibility), which keys go together
(a ``circle`` path's ``omega``), and where a key means something only under one law (the
schema takes every law's keys, with the loosest of their bounds). So a file the validator
accepts always passes the schema; the schema refuses most of what the validator refuses by
type, bound or name, in an editor, as it is typed.

Draft 7, which editors' YAML language servers read. It ships in the package,
``gcf_mesh/schemas/scenario.schema.json`` (:data:`SCHEMA_FILE`), written by
``tools/scenario_reference.py``; ``gcf-mesh schema`` prints it, and a test holds the file to
what this module makes.
"""

from __future__ import annotations

import importlib.resources
import json
import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcf_mesh import limits as lim
from gcf_mesh.scenario_fields import (
    ITEM_NUMBER,
    ITEM_VECTOR,
    FieldRead,
    constant_like,
    traced_reads,
)

__all__ = [
    "SCHEMA_FILE",
    "SCHEMA_LINE",
    "packaged_schema_text",
    "scenario_schema",
    "schema_line",
    "schema_text",
]

SCHEMA_FILE = Path(__file__).resolve().parent / "schemas" / "scenario.schema.json"
"""Where the schema is in the package (an editor's ``$schema=`` can name this path)."""

SCHEMA_LINE = "# yaml-language-server: $schema="
"""How a scenario file names its schema for an editor's YAML language server: its first
line, followed by the schema's path (relative to the file) or URL."""

DRAFT = "http://json-schema.org/draft-07/schema#"

NAME_PATTERN = r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$"
"""A scenario or group name (:func:`gcf_mesh.fields.name_problem`): letters, digits,
``_ . -``, not starting with ``-`` or ``.``."""


def schema_line(target: str) -> str:
    """The first line of a scenario file whose schema is at ``target``."""
    return f"{SCHEMA_LINE}{target}"


@dataclass
class _Node:
    """A field of the tree: the reads of it, its keys (a mapping), its items (a list) and
    the value of any key (a mapping of robot id to slot, ``slots.ID``)."""

    reads: list[FieldRead] = field(default_factory=list)
    properties: dict[str, _Node] = field(default_factory=dict)
    items: _Node | None = None
    any_key: _Node | None = None


def _tree(reads: Iterable[FieldRead]) -> _Node:
    root = _Node()
    for read in reads:
        node = root
        for segment in read.field.split("."):
            name = segment.rstrip("[]")
            lists = (len(segment) - len(name)) // 2
            if name == "ID":
                node.any_key = node.any_key or _Node()
                node = node.any_key
            else:
                node = node.properties.setdefault(name, _Node())
            for _ in range(lists):
                node.items = node.items or _Node()
                node = node.items
        node.reads.append(read)
    return root


def _required(read: FieldRead) -> bool:
    """Whether ``read`` needs its key present (the reader's ``...`` default, no ``has``)."""
    if read.asked or read.method == "opt_node":
        return False
    if read.method == "node":
        return True
    default: Any = read.args[0] if read.args else read.kwargs.get("default", ...)
    if read.method == "vector":
        default = read.args[1] if len(read.args) > 1 else read.kwargs.get("default", ...)
    return default is ... and bool(read.kwargs.get("required", True))


def _constant(read: FieldRead, argument: str) -> bool:
    """Whether ``argument`` of ``read`` is the same in every file (not another field's)."""
    source = read.source.get(argument)
    return source is None or constant_like(source)


def _number_bounds(reads: list[FieldRead]) -> dict[str, float]:
    """The loosest of the reads' constant bounds (a bound one read lacks is no bound);
    integers stay integers (``seed <= 2**63 - 1`` is no float)."""
    out: dict[str, float] = {}
    lows: list[tuple[float, bool]] = []  # (bound, exclusive)
    highs: list[float] = []
    for r in reads:
        ge, gt, le = (r.kwargs.get(op) for op in ("ge", "gt", "le"))
        if ge is not None and _constant(r, "ge"):
            lows.append((ge, False))
        elif gt is not None and _constant(r, "gt"):
            lows.append((gt, True))
        else:
            lows.append((-math.inf, False))
        highs.append(le if le is not None and _constant(r, "le") else math.inf)
    low, exclusive = min(lows, key=lambda b: (b[0], b[1]))
    if math.isfinite(low):
        out["exclusiveMinimum" if exclusive else "minimum"] = _json_number(low)
    if math.isfinite(high := max(highs)):
        out["maximum"] = _json_number(high)
    return out


def _json_number(x: float) -> float:
    """``x`` as JSON writes it best: ``10``, not ``10.0``; an integer as it is."""
    if isinstance(x, float) and x.is_integer() and abs(x) < 2**53:
        return int(x)
    return x


def _vector(length: int, limit: Any) -> dict[str, Any]:
    """A list of ``length`` numbers within ``+-limit`` (one limit, or one per component)."""

    def number(m: float) -> dict[str, Any]:
        bounded = math.isfinite(m)
        extra = {"minimum": _json_number(-m), "maximum": _json_number(m)} if bounded else {}
        return {"type": "number", **extra}

    out: dict[str, Any] = {"type": "array", "minItems": length, "maxItems": length}
    if isinstance(limit, (int, float)):
        out["items"] = number(float(limit))
    else:
        out["items"] = [number(float(m)) for m in limit]
    return out


def _default(reads: list[FieldRead]) -> tuple[bool, Any]:
    """``(True, value)`` if every read gives the same constant default, else ``(False,
    None)``."""
    values = []
    for r in reads:
        if r.method in ("node", "opt_node", "seq", ITEM_NUMBER, ITEM_VECTOR):
            return False, None
        value = r.args[-1] if r.method == "vector" and len(r.args) > 1 else (
            r.args[0] if r.args and r.method != "vector" else r.kwargs.get("default", ...)
        )  # fmt: skip
        if value is ... or value is None or not _constant(r, "default"):
            return False, None
        values.append(list(value) if isinstance(value, tuple) else value)
    if not values or any(v != values[0] for v in values):
        return False, None
    return True, values[0]


def _choices(read: FieldRead) -> tuple[str, ...]:
    """What a ``string`` read accepts (its ``choices``), or ``()`` for any string."""
    choices = read.kwargs.get("choices", read.args[1] if len(read.args) > 1 else None)
    return tuple(choices or ())


def _scalar(method: str, reads: list[FieldRead]) -> dict[str, Any]:
    """The schema of the value a reader's ``method`` accepts."""
    if method in ("number", ITEM_NUMBER):
        return {"type": "number", **_number_bounds(reads)}
    if method == "integer":
        return {"type": "integer", **_number_bounds(reads)}
    if method == "boolean":
        return {"type": "boolean"}
    if method == "name":
        return {"type": "string", "pattern": NAME_PATTERN, "maxLength": lim.MAX_NAME_LENGTH}
    if method == "string":
        out: dict[str, Any] = {"type": "string"}
        choices = [_choices(r) for r in reads]
        if all(choices):  # every read names its choices: their union
            out["enum"] = list(dict.fromkeys(c for group in choices for c in group))
        else:
            lengths = [int(r.kwargs.get("max_length", lim.MAX_DESCRIPTION_LENGTH)) for r in reads]
            out["maxLength"] = max(lengths)
        return out
    if method in ("vector", ITEM_VECTOR):
        r = reads[0]
        if method == ITEM_VECTOR:
            length, limit = r.args
        else:
            length = r.args[0] if r.args else r.kwargs["length"]
            limit = r.kwargs.get("limit", math.inf)
        return _vector(int(length), limit)
    raise ValueError(f"no schema for a {method} read")


def _schema(node: _Node, laws: frozenset[str]) -> dict[str, Any]:
    """The schema of ``node``; ``laws``: the laws its parent is read under (a key read under
    fewer says which, for an editor's hover; its own keys then say nothing more)."""
    own = frozenset(r.law for r in node.reads) or laws
    methods = list(dict.fromkeys(r.method for r in node.reads))
    typed = [m for m in methods if m not in ("raw", "seq", "node", "opt_node")]
    out: dict[str, Any] = {}
    if typed:
        out = _scalar(typed[0], [r for r in node.reads if r.method == typed[0]])
    elif node.properties or node.any_key or {"node", "opt_node"} & set(methods):
        out = {"type": "object"}
    elif node.items is not None or "seq" in methods:
        out = {"type": "array"}
    if node.items is not None:
        out["items"] = _schema(node.items, own)
    if node.properties:
        out["properties"] = {k: _schema(child, own) for k, child in node.properties.items()}
        required = _required_keys(node)
        if required:
            out["required"] = required
        out["additionalProperties"] = False
    if node.any_key is not None:
        # Explicit slots: a follower's id (a YAML integer; a string of digits in JSON).
        out["propertyNames"] = {"pattern": "^[0-9]+$"}
        out["additionalProperties"] = _schema(node.any_key, own)
    nullable = any(r.method == "raw" and r.args[:1] == (None,) for r in node.reads)
    if nullable and "type" in out:  # read as a value first: null is "not given"
        out["type"] = [out["type"], "null"]
    given, value = _default(node.reads)
    if given:
        out["default"] = value
    if own != laws:
        word = "law" if len(own) == 1 else "laws"
        out["description"] = f"Read under {word} {', '.join(sorted(own))} only."
    return out


def _required_keys(node: _Node) -> list[str]:
    """The keys of ``node`` that every mapping of its kind read as required (only parses
    that ran to the end count: one stopped early did not read every key)."""
    owners: set[int] = set()
    required: dict[str, set[int]] = {}
    for key, child in node.properties.items():
        for r in child.reads:
            if not r.complete or r.owner < 0:
                continue
            owners.add(r.owner)
            if _required(r):
                required.setdefault(key, set()).add(r.owner)
    return [k for k in node.properties if owners and required.get(k) == owners]


def scenario_schema() -> dict[str, Any]:
    """The JSON Schema (draft 7) of a scenario file, as a dict (module docstring)."""
    reads = traced_reads()
    body = _schema(_tree(reads), frozenset(r.law for r in reads))
    return {
        "$schema": DRAFT,
        "title": "gcf-mesh scenario",
        "description": (
            "A gcf-mesh scenario file (docs/scenarios.md; every field: "
            "docs/scenario-reference.md), generated from the validator's declarations. "
            "gcf-mesh validate checks what a schema cannot: bounds that are other fields' "
            "values, checks that join fields, and that every robot can hold its slot."
        ),
        **body,
    }


def schema_text() -> str:
    """:func:`scenario_schema` as the text of :data:`SCHEMA_FILE`."""
    return json.dumps(scenario_schema(), indent=2) + "\n"


def packaged_schema_text() -> str:
    """The schema as the package ships it (what ``gcf-mesh schema`` prints)."""
    ref = importlib.resources.files("gcf_mesh").joinpath("schemas/scenario.schema.json")
    return ref.read_text(encoding="utf-8")
