"""Every field a scenario file may have, as the validator itself reads it.

The validator has no table of fields: each reader asks :class:`~gcf_mesh.fields.Fields` for
its keys (``number("dt", ge=lim.MIN_DT, le=lim.MAX_DT)``, ``string("mode", choices=...)``).
So the table is read off the readers: :func:`traced_reads` parses a corpus (every shipped
file in ``configs/`` and variants that reach every optional section, under every law that
can run each) with those methods observed. Each call gives the field's path, its kind, its
default and its bounds as the validator applies them, and the source text of its arguments:
a bound or default that is another field's value (``max_age >= dt``) is known to be one.

Two things are made from it, and so cannot drift from ``gcf-mesh validate``:
``docs/scenario-reference.md`` (``tools/scenario_reference.py``) and the JSON Schema of the
format (:mod:`gcf_mesh.scenario_schema`). Checks that join several fields (``physics_dt``
divides ``dt``, robots x ticks) are no single call; they are in neither.

Observing means replacing ``Fields``' methods for the time of :func:`traced_reads`: it is
for generating those files (and their tests), never for a run; not thread-safe.
"""

from __future__ import annotations

import ast
import contextlib
import copy
import dataclasses
import functools
import importlib.resources
import inspect
import itertools
import linecache
import math
import re
import weakref
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

import yaml

from gcf_mesh import fields as fields_module
from gcf_mesh.errors import ScenarioError
from gcf_mesh.laws import formation_laws, parse_scenario, set_law
from gcf_mesh.scenario import build, schedule, sections

__all__ = [
    "ITEM_NUMBER",
    "ITEM_VECTOR",
    "FieldRead",
    "constant_like",
    "corpus",
    "normalised",
    "shipped_configs",
    "traced_reads",
]

ITEM_NUMBER = "item_number"
"""The method of a number read on its own (:func:`~gcf_mesh.fields.read_number`: an
adjacency entry), not through a mapping's key."""

ITEM_VECTOR = "item_vector"
"""Likewise a list of numbers (:func:`~gcf_mesh.fields.read_vector`: an explicit slot)."""

_METHODS = (
    "has",
    "raw",
    "number",
    "integer",
    "string",
    "name",
    "boolean",
    "vector",
    "seq",
    "node",
    "opt_node",
)

_ITEM_READERS = ("read_number", "read_vector")
_READER_MODULES = (sections, build, schedule)
"""The scenario package's modules whose readers call :data:`_ITEM_READERS` directly."""


@dataclass(frozen=True)
class FieldRead:
    """One read of one field by the validator.

    ``path`` is the field as read (``robots[2].pose``; :func:`normalised` makes it
    ``robots[].pose``); ``method`` the :class:`~gcf_mesh.fields.Fields` method (its kind:
    ``number``, ``node``, ...) or :data:`ITEM_NUMBER` / :data:`ITEM_VECTOR`; ``args`` and
    ``kwargs`` the values it was called with (``ge=0.001``); ``source`` the same arguments
    as source text (``{"ge": "lim.MIN_DT"}``; ``default`` for the positional default), so
    that a value taken from another field is told from a constant (:func:`constant_like`);
    ``asked`` whether the reader asked ``has(key)`` first (the key is then optional);
    ``owner`` which mapping of which parse it was read from (-1 for an item read), so that
    a key is required only where every mapping of its kind required it; ``law`` the law
    the file was read under; ``label`` the corpus entry; ``complete`` False if that parse
    stopped at an error (a file moved to a law that cannot run it), so its mappings may
    lack keys they require.
    """

    path: str
    method: str
    args: tuple[Any, ...]
    kwargs: Mapping[str, Any]
    source: Mapping[str, str]
    asked: bool
    owner: int
    law: str
    label: str
    complete: bool = True

    @property
    def field(self) -> str:
        """The field whatever the item: ``robots[].pose``, ``groups[].formation.slots.ID``."""
        return normalised(self.path)


def normalised(path: str) -> str:
    """``path`` with list indices as ``[]`` and explicit slots' ids as ``ID``."""
    path = re.sub(r"\[\d+\]", "[]", path)
    return re.sub(r"\.slots\.\d+", ".slots.ID", path)


LAW_CONSTANTS = frozenset({"min_d"})
"""Bounds a law passes to a reader every law shares (:func:`~gcf_mesh.scenario.sections.
read_run_head`'s ``min_d``): the same in every file of that law, which is how fields are
traced (law by law)."""


def constant_like(source: str) -> bool:
    """True if ``source`` (an argument's text) is a literal, a bound of
    :mod:`gcf_mesh.limits` (``lim.MAX_DT``), a module constant or one of
    :data:`LAW_CONSTANTS`: the same in every file of a law."""
    try:
        node = ast.parse(source, mode="eval").body
    except SyntaxError:
        return False
    for n in ast.walk(node):
        if isinstance(n, ast.Name) and not (
            n.id.isupper() or n.id == "lim" or n.id in LAW_CONSTANTS
        ):
            return False
    return True


# --- The source text of a call --------------------------------------------------------------


def _call_source(frame: FrameType, method: str) -> dict[str, str]:
    """The keyword arguments (and the positional default) of the call being made in
    ``frame``, as source text."""
    code = frame.f_code
    if Path(code.co_filename).name == "fields.py":  # items_of's own call: the values given
        return {}
    if not hasattr(code, "co_positions"):  # Python 3.10: the call that spans this line
        return dict(_call_on_line(code.co_filename, frame.f_lineno, method))
    positions = list(code.co_positions())[frame.f_lasti // 2]
    return dict(_call_at(code.co_filename, *positions))


@functools.cache
def _call_on_line(filename: str, line: int, method: str) -> tuple[tuple[str, str], ...]:
    tree = ast.parse(Path(filename).read_text())
    calls = [
        n
        for n in ast.walk(tree)
        if isinstance(n, ast.Call)
        and isinstance(n.func, ast.Attribute)
        and n.func.attr == method
        and n.lineno <= line <= (n.end_lineno or n.lineno)
    ]
    if not calls:
        return ()
    call = min(calls, key=lambda n: (n.end_lineno or n.lineno) - n.lineno)
    return _arguments(call)


@functools.cache
def _call_at(
    filename: str, lineno: int | None, end_lineno: int | None, col: int | None, end_col: int | None
) -> tuple[tuple[str, str], ...]:
    if lineno is None or end_lineno is None or col is None or end_col is None:
        return ()
    lines = [linecache.getline(filename, n) for n in range(lineno, end_lineno + 1)]
    if len(lines) == 1:
        text = lines[0][col:end_col]
    else:
        lines[0] = lines[0][col:]
        lines[-1] = lines[-1][:end_col]
        text = "".join(lines)
    try:
        call = ast.parse(text.strip(), mode="eval").body
    except SyntaxError:
        return ()
    if not isinstance(call, ast.Call):
        return ()
    return _arguments(call)


def _arguments(call: ast.Call) -> tuple[tuple[str, str], ...]:
    out = [(kw.arg or "**", ast.unparse(kw.value)) for kw in call.keywords]
    if len(call.args) >= 2:
        out.append(("default", ast.unparse(call.args[1])))
    return tuple(out)


# --- Observing the readers ------------------------------------------------------------------


class _Tracer:
    """Collects the :class:`FieldRead` of every outermost ``Fields`` call (``number`` calls
    ``raw``: one read) while :meth:`tracing`."""

    def __init__(self) -> None:
        self.reads: list[FieldRead] = []
        self.law = ""
        self.label = ""
        self.depth = 0
        self.asked: weakref.WeakKeyDictionary[Any, set[str]] = weakref.WeakKeyDictionary()
        self.owners: weakref.WeakKeyDictionary[Any, int] = weakref.WeakKeyDictionary()
        self.serial = itertools.count()

    def owner(self, fields: Any) -> int:
        if fields not in self.owners:
            self.owners[fields] = next(self.serial)
        return self.owners[fields]

    def add(
        self,
        path: str,
        method: str,
        args: tuple[Any, ...],
        kwargs: Mapping[str, Any],
        source: Mapping[str, str],
        asked: bool,
        owner: int,
    ) -> None:
        self.reads.append(
            FieldRead(path, method, args, dict(kwargs), dict(source), asked, owner, self.law,
                      self.label)
        )  # fmt: skip

    def wrap_method(self, name: str) -> Callable[..., Any]:
        original = getattr(fields_module.Fields, name)
        tracer = self

        @functools.wraps(original)
        def traced(self: Any, key: str, *args: Any, **kwargs: Any) -> Any:
            tracer.depth += 1
            try:
                if tracer.depth == 1 and name != "has":
                    asked = key in tracer.asked.get(self, set())
                    caller = inspect.currentframe()
                    assert caller is not None and caller.f_back is not None  # CPython's frames
                    source = _call_source(caller.f_back, name)
                    path = self.field(key)
                    if path.startswith("network.default.") and source.get("default", "").startswith(
                        "base."
                    ):
                        del source["default"]  # network.default's base is the ideal link
                    tracer.add(path, name, args, kwargs, source, asked, tracer.owner(self))
                if name == "has":
                    tracer.asked.setdefault(self, set()).add(key)
                return original(self, key, *args, **kwargs)
            finally:
                tracer.depth -= 1

        return traced

    @contextlib.contextmanager
    def tracing(self) -> Iterator[None]:
        saved = {n: getattr(fields_module.Fields, n) for n in _METHODS}
        # The scenario package's readers call these by the names their modules imported
        # them as: each module's are traced.
        saved_items = {
            (m, n): getattr(m, n) for m in _READER_MODULES for n in _ITEM_READERS if hasattr(m, n)
        }
        saved_number, saved_vector = fields_module.read_number, fields_module.read_vector
        tracer = self

        def read_number(source: str, where: str, value: Any, **kw: Any) -> float:
            if tracer.depth == 0:
                tracer.add(where, ITEM_NUMBER, (), kw, {}, False, -1)
            return saved_number(source, where, value, **kw)

        def read_vector(
            source: str, where: str, value: Any, length: int, limit: Any = math.inf
        ) -> tuple[float, ...]:
            if tracer.depth == 0:
                tracer.add(where, ITEM_VECTOR, (length, limit), {}, {}, False, -1)
            return saved_vector(source, where, value, length, limit)

        try:
            for n in _METHODS:
                setattr(fields_module.Fields, n, self.wrap_method(n))
            traced_items = {"read_number": read_number, "read_vector": read_vector}
            for m, n in saved_items:
                setattr(m, n, traced_items[n])
            yield
        finally:
            for n, f in saved.items():
                setattr(fields_module.Fields, n, f)
            for (m, n), f in saved_items.items():
                setattr(m, n, f)


# --- The corpus -----------------------------------------------------------------------------


def shipped_configs() -> list[tuple[str, str]]:
    """``(file name, text)`` of every scenario in ``configs/``, as the package ships them
    (``gcf_mesh/configs`` is the repository's ``configs/``)."""
    folder = importlib.resources.files("gcf_mesh").joinpath("configs")
    files = sorted((p for p in folder.iterdir() if p.name.endswith(".yaml")), key=lambda p: p.name)
    return [(p.name, p.read_text(encoding="utf-8")) for p in files]


def _law_of(data: dict[str, Any]) -> str:
    return "pfc" if "pfc" in data else str(data["controller"]["law"])


def corpus() -> Iterator[tuple[str, str, dict[str, Any]]]:
    """``(label, law, data)``: every shipped file, then variants that reach every optional
    field (paths, networks, schedules, slots, topologies, laws)."""
    configs = dict(shipped_configs())
    for name, text in configs.items():
        data = yaml.safe_load(text)
        yield name, _law_of(data), data
    base = yaml.safe_load(configs["fig12_grouped.yaml"])

    def variant(**changes: Any) -> dict[str, Any]:
        d = copy.deepcopy(base)
        d.update(changes)
        return d

    yield "line", "gcf", variant(leader={"id": 1, "path": {"type": "line", "v": 1.0}})
    goal = {"type": "goal", "point": [30.0, 0.0], "m": 0.2, "k": 0.5, "k_heading": 1.0,
            "tolerance": 0.1}  # fmt: skip
    yield "goal", "gcf", variant(leader={"id": 1, "path": goal})
    waypoints = {"type": "waypoints", "points": [[10.0, 0.0], [10.0, 10.0]], "loop": True}
    yield "waypoints", "gcf", variant(leader={"id": 1, "path": waypoints})
    link = {
        "latency": 0.05,
        "jitter": 0.01,
        "jitter_dist": "uniform",
        "loss": 0.1,
        "burst": {"p_good_to_bad": 0.01, "p_bad_to_good": 0.3, "loss_good": 0.0, "loss_bad": 1.0},
    }
    network = {
        "default": link,
        "links": [{"from": 1, "to": 4, **link}],
        "receiver": {"capacity": 400, "queue": 20},
        "receivers": [{"robot": 3, "capacity": 800, "queue": 5}],
    }
    yield (
        "network",
        "gcf",
        variant(
            network=network,
            clock={"mode": "lockstep", "time_scale": 1.0},
            convergence={"tolerance": 0.1, "hold": 2.0},
            starts={"region": [-12, 0, -8, 8], "min_spacing": 1.0},
            feasibility="warn",
        ),
    )
    schedule = [
        {"t": 10.0, "group": "a", "formation": {"slots": {4: [-1.5, 1.0], 5: [-1.5, -1.0]}}},
        {"t": 20.0, "group": "leaders", "formation": {"shape": "column", "spacing": 4.5}},
    ]
    yield "schedule", "gcf", variant(schedule=schedule)
    slots = variant()
    slots["groups"][0]["formation"] = {"slots": {4: [-1.5, 1.0], 5: [-1.5, -1.0]}}
    yield "slots", "gcf", slots
    for mode, extra in (("nearest", {"k": 2}), ("range", {"radius": 8.0}), ("flat", {}),
                        ("star", {})):  # fmt: skip
        yield mode, "gcf", variant(topology={"mode": mode, **extra})
    kanayama = {"law": "kanayama", "consensus": "position", "max_age": 0.5}
    yield "kanayama", "kanayama", variant(controller=kanayama)
    lpsi = {"law": "lpsi", "gains": {"a1": 1.5, "a2": 1.5}, "max_age": 0.5}
    yield "lpsi", "lpsi", variant(controller=lpsi)
    pfc = yaml.safe_load(configs["fig13_spiral_pfc.yaml"])
    pfc.update(
        network={
            "default": link,
            "links": [{"from": 1, "to": 2, **link}],
            "receiver": {"capacity": 400, "queue": 20},
            "receivers": [{"robot": 3, "capacity": 800}],
        },
        clock={"mode": "lockstep", "time_scale": 2.0},
        feasibility="warn",
        convergence={"tolerance": 0.1, "hold": 1.0},
        starts={"region": [-8, 8, -8, 8], "min_spacing": 1.0},
    )
    yield "pfc", "pfc", pfc


@functools.cache
def traced_reads() -> tuple[FieldRead, ...]:
    """Every field read of every :func:`corpus` entry, each formation file also under every
    other formation law (a file moved to a law it cannot run is skipped; the corpus itself
    must be valid). About a second; cached."""
    tracer = _Tracer()
    with tracer.tracing():
        for label, law, data in corpus():
            runs = [(law, data)]
            if law != "pfc":
                for other in sorted(set(formation_laws()) - {law}):
                    moved = copy.deepcopy(data)
                    set_law(moved, other)
                    runs.append((other, moved))
            for name, d in runs:
                tracer.law, tracer.label = name, label
                first = len(tracer.reads)
                try:
                    parse_scenario(yaml.safe_dump(d, sort_keys=False), label)
                except ScenarioError:
                    if name == law:
                        raise
                    tracer.reads[first:] = [
                        dataclasses.replace(r, complete=False) for r in tracer.reads[first:]
                    ]
    return tuple(tracer.reads)
