"""Reading YAML with field paths: the one way every scenario section is read.

:class:`Fields` wraps a mapping of the file with its field path (``robots[2].pose``) and
tracks which keys were read, so a law's section reader names the field of every problem and
rejects keys it does not know (:meth:`Fields.done`). :func:`parse_yaml` parses the text with
limits (depth, integer length, duplicate keys); :func:`read_scenario_text` reads the file
once, refusing what is not a regular UTF-8 file of bounded size. Every problem is a
:class:`~gcf_mesh.errors.ScenarioError`.
"""

from __future__ import annotations

import contextlib
import difflib
import math
import os
import re
import stat
from collections.abc import Iterator, Sequence
from contextvars import ContextVar
from pathlib import Path
from typing import Any

import yaml

from gcf_mesh import limits as lim
from gcf_mesh.errors import ScenarioError

__all__ = [
    "Fields",
    "beyond_bound",
    "bounds_as_warnings",
    "items_of",
    "kind_of",
    "name_problem",
    "parse_yaml",
    "printable",
    "read_number",
    "read_scenario_text",
    "read_vector",
    "shown",
]


_BOUNDS_BROKEN: ContextVar[list[ScenarioError] | None] = ContextVar("bounds_broken", default=None)


@contextlib.contextmanager
def bounds_as_warnings() -> Iterator[list[ScenarioError]]:
    """Within: a value beyond one of this version's bounds (:func:`beyond_bound`) is noted in
    the list yielded, and reading goes on with it as it is, rather than an error.

    For a recording's scenario (:func:`gcf_mesh.laws.parse_recorded`): a run that happened
    under an older version, before a bound was added or tightened, is data, analysed as it
    was recorded. Types, structure and non-finite numbers are errors still.
    """
    noted: list[ScenarioError] = []
    token = _BOUNDS_BROKEN.set(noted)
    try:
        yield noted
    finally:
        _BOUNDS_BROKEN.reset(token)


def beyond_bound(err: ScenarioError) -> None:
    """A value beyond a bound (a range, a size, a count): raises ``err``, or, within
    :func:`bounds_as_warnings`, notes it and returns (the caller goes on with the value)."""
    noted = _BOUNDS_BROKEN.get()
    if noted is None:
        raise err
    noted.append(err)


class Fields:
    """A mapping from the YAML file, with its field path, that tracks which keys were read."""

    def __init__(self, source: str, path: str, data: Any) -> None:
        if not isinstance(data, dict):
            raise ScenarioError(
                source, path or "(top level)", f"expected a mapping, got {kind_of(data)}"
            )
        self.source, self.path, self.data = source, path, data
        self._used: set[str] = set()
        self._known: set[str] = set()  # every key the reader asked about: the valid names

    def field(self, key: str) -> str:
        return _join(self.path, key)

    def error(self, key: str, message: str) -> ScenarioError:
        return ScenarioError(self.source, self.field(key), message)

    def has(self, key: str) -> bool:
        self._known.add(key)
        return key in self.data

    def raw(self, key: str, default: Any = ..., required: bool = True) -> Any:
        self._used.add(key)
        self._known.add(key)
        if key in self.data:
            return self.data[key]
        if default is ... and required:
            # A key missing because it was misspelt: the misspelt one is the problem.
            unread = [k for k in self.data if isinstance(k, str) and k not in self._used]
            typo = difflib.get_close_matches(key, unread, n=1, cutoff=TYPO_CUTOFF)
            if typo:
                raise self._unknown(typo[0], key)
            raise self.error(key, "is required")
        return None if default is ... else default

    def node(self, key: str) -> Fields:
        return Fields(self.source, self.field(key), self.raw(key))

    def opt_node(self, key: str) -> Fields:
        return Fields(self.source, self.field(key), self.raw(key, {}))

    def seq(self, key: str, default: Any = ...) -> list[Any]:
        value = self.raw(key, default)
        if not isinstance(value, list):
            raise self.error(key, f"expected a list, got {kind_of(value)}")
        return value

    def number(
        self,
        key: str,
        default: Any = ...,
        *,
        gt: float | None = None,
        ge: float | None = None,
        le: float | None = None,
    ) -> float:
        value = self.raw(key, default)
        return read_number(self.source, self.field(key), value, gt=gt, ge=ge, le=le)

    def integer(
        self, key: str, default: Any = ..., *, ge: int | None = None, le: int | None = None
    ) -> int:
        value = self.raw(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(key, f"expected an integer, got {kind_of(value)}")
        if ge is not None and value < ge:
            beyond_bound(self.error(key, f"expected an integer >= {ge}, got {value}"))
        if le is not None and value > le:
            beyond_bound(self.error(key, f"expected an integer <= {le}, got {value}"))
        return value

    def string(
        self,
        key: str,
        default: Any = ...,
        choices: Sequence[str] | None = None,
        max_length: int = lim.MAX_DESCRIPTION_LENGTH,
    ) -> str:
        value = self.raw(key, default)
        if not isinstance(value, str):
            raise self.error(key, f"expected a string, got {kind_of(value)}")
        if choices is not None and value not in choices:
            raise self.error(key, f"expected one of {', '.join(choices)}; got {shown(value)}")
        if len(value) > max_length:
            beyond_bound(
                self.error(key, f"expected at most {max_length} characters, got {len(value)}")
            )
        return value

    def name(self, key: str, default: Any = ...) -> str:
        """A name (see :func:`name_problem`)."""
        value = self.string(key, default, max_length=lim.MAX_NAME_LENGTH)
        problem = name_problem(value)
        if problem is not None:
            raise self.error(key, problem)
        return value

    def boolean(self, key: str, default: Any = ...) -> bool:
        value = self.raw(key, default)
        if not isinstance(value, bool):
            raise self.error(key, f"expected true or false, got {kind_of(value)}")
        return value

    def vector(
        self, key: str, length: int, default: Any = ..., limit: float | Sequence[float] = math.inf
    ) -> tuple[float, ...]:
        return read_vector(self.source, self.field(key), self.raw(key, default), length, limit)

    def done(self) -> None:
        """Reject keys that were never read: they are typos or unsupported options."""
        for key in self.data:
            if key not in self._used:
                absent = sorted(k for k in self._known if k not in self.data)
                near = difflib.get_close_matches(str(key), absent, n=1)
                raise self._unknown(key, near[0] if near else None)

    def _unknown(self, key: Any, meant: str | None) -> ScenarioError:
        """``key`` is none of this mapping's: an error naming it, and ``meant``, the valid
        name nearest to it (:mod:`difflib`), if there is one."""
        hint = f" (did you mean {meant!r}?)" if meant is not None else ""
        return ScenarioError(self.source, self.field(_key_text(key)), f"unknown key{hint}")


TYPO_CUTOFF = 0.75
"""How alike (:class:`difflib.SequenceMatcher` ratio) a key of the file must be to a
required key that is missing to be reported as its misspelling (``tolrance`` and
``tolerance``: 0.94) rather than the missing key: high enough that another valid key still
to be read is not taken for one (``robot_defaults`` and ``robots``: 0.6)."""


def printable(text: str, limit: int = 300) -> str:
    """``text`` on one line: control and line-break characters escaped (``\\n``), cut to
    ``limit`` characters. Error messages quote file names, keys and values with it."""
    out = "".join(c if c.isprintable() else repr(c)[1:-1] for c in text)
    return out if len(out) <= limit else out[:limit] + "..."


def shown(value: Any) -> str:
    """A user's value quoted in a message: its repr, on one line, at most 60 characters."""
    return printable(repr(value), 60)


def _key_text(key: Any) -> str:
    return printable(str(key), 60)


def _join(path: str, key: str) -> str:
    if not key:
        return path
    return f"{path}.{key}" if path else key


_NAME = re.compile(r"[A-Za-z0-9_.-]+")


def name_problem(name: str, max_length: int = lim.MAX_NAME_LENGTH) -> str | None:
    """What is wrong with ``name`` as a scenario, group or run name, or None.

    A name is 1 to ``max_length`` ASCII letters, digits, ``_``, ``.`` and ``-``, and does not
    start with ``-`` (a child process would read it as an option) or ``.`` (a hidden file,
    or ``..``): it becomes a command-line argument, a file name and a Zenoh key chunk.
    """
    if not name:
        return "expected a non-empty name"
    if len(name) > max_length:
        return f"expected a name of at most {max_length} characters, got {len(name)}"
    if _NAME.fullmatch(name) is None:
        return "expected letters, digits, '_', '.' or '-' only"
    if name[0] in "-.":
        return "expected a name that does not start with '-' or '.'"
    return None


def kind_of(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    return {
        bool: "a boolean",
        int: "an integer",
        float: "a number",
        str: "a string",
        list: "a list",
        dict: "a mapping",
    }.get(type(value), type(value).__name__)


def read_number(
    source: str,
    where: str,
    value: Any,
    *,
    gt: float | None = None,
    ge: float | None = None,
    le: float | None = None,
) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(source, where, f"expected a number, got {kind_of(value)}")
    x = float(value)
    if not math.isfinite(x):
        raise ScenarioError(source, where, f"expected a finite number, got {value}")
    if gt is not None and not x > gt:
        beyond_bound(ScenarioError(source, where, f"expected a number > {gt:g}, got {x:g}"))
    if ge is not None and not x >= ge:
        beyond_bound(ScenarioError(source, where, f"expected a number >= {ge:g}, got {x:g}"))
    if le is not None and not x <= le:
        beyond_bound(ScenarioError(source, where, f"expected a number <= {le:g}, got {x:g}"))
    return x


def read_vector(
    source: str,
    where: str,
    value: Any,
    length: int,
    limit: float | Sequence[float] = math.inf,
) -> tuple[float, ...]:
    """A list of ``length`` finite numbers, each within ``+-limit`` (one limit for all, or
    one per component)."""
    if not isinstance(value, list) or len(value) != length:
        raise ScenarioError(
            source,
            where,
            f"expected a list of {length} numbers, got {kind_of(value)}"
            + (f" of length {len(value)}" if isinstance(value, list) else ""),
        )
    limits = [limit] * length if isinstance(limit, (int, float)) else list(limit)
    out = []
    for i, (v, m) in enumerate(zip(value, limits, strict=True)):
        x = read_number(source, f"{where}[{i}]", v)
        if abs(x) > m:
            beyond_bound(
                ScenarioError(
                    source, f"{where}[{i}]", f"expected a number within +-{m:g}, got {x:g}"
                )
            )
        out.append(x)
    return tuple(out)


def items_of(parent: Fields, key: str, default: Any = ...) -> Iterator[tuple[str, Any]]:
    for i, item in enumerate(parent.seq(key, default)):
        yield f"{parent.field(key)}[{i}]", item


_INT_TAG = "tag:yaml.org,2002:int"
_MERGE_TAG = "tag:yaml.org,2002:merge"
_TIMESTAMP_TAG = "tag:yaml.org,2002:timestamp"


_FLOAT_TAG = "tag:yaml.org,2002:float"
_BOOL_TAG = "tag:yaml.org,2002:bool"


def _yaml11_problem(node: yaml.ScalarNode) -> str | None:
    """What is wrong with a plain scalar that YAML 1.1 (PyYAML's resolver) reads otherwise
    than YAML 1.2, which scenario files are read as, or None: base 60
    (``duration: 1:00``, 60 in 1.1, a string in 1.2), octal by a leading zero (``010``: 8,
    10), binary (``0b11``), digits grouped by ``_`` (``1_000``: 1000, a string) and the
    booleans ``yes``/``no``/``on``/``off`` (strings in 1.2). Refused rather than read
    either way: a file must not mean one thing here and another in every other YAML 1.2
    reader, and each wrong reading ran (a duration of ``1:00`` ran 60 s)."""
    if node.style is not None:  # quoted, or a block scalar: a string in both
        return None
    text = node.value
    digits = text.lstrip("+-")
    if node.tag in (_INT_TAG, _FLOAT_TAG):
        if ":" in text:
            return _yaml11(text, f"in base 60 ({_base60(text):g})", f"{_base60(text):g}")
        if "_" in text:
            return _yaml11(text, f"as {text.replace('_', '')}", text.replace("_", ""))
        if node.tag == _INT_TAG and digits.startswith("0b"):
            return _yaml11(text, f"in binary ({int(text, 0)})", str(int(text, 0)))
        if node.tag == _INT_TAG and len(digits) > 1 and digits[0] == "0" and digits[1] != "x":
            return (
                f"expected YAML 1.2, which scenario files are, got {text!r}: octal in YAML "
                f"1.1 ({int(text, 8)}), {int(text)} in YAML 1.2; write {int(text)} without "
                "the leading zero"
            )
    if node.tag == _BOOL_TAG and text.lower() not in ("true", "false"):
        value = "true" if text.lower() in ("yes", "on", "y") else "false"
        return _yaml11(text, f"as the boolean {value}", value)
    return None


def _yaml11(text: str, reading: str, written: str) -> str:
    """The message for a plain scalar YAML 1.1 reads ``reading`` and YAML 1.2 as a string."""
    return (
        f"expected YAML 1.2, which scenario files are, got {text!r}: YAML 1.1 reads it "
        f"{reading}, YAML 1.2 as a string; write {written}, or quote it for the string"
    )


def _base60(text: str) -> float:
    """``text`` (``[-+]d:dd[:dd...][.frac]``) read in base 60, as YAML 1.1 does."""
    sign = -1.0 if text.startswith("-") else 1.0
    value = 0.0
    for part in text.lstrip("+-").replace("_", "").split(":"):
        value = value * 60 + float(part)
    return sign * value


class _TooDeep(Exception):
    def __init__(self, mark: Any) -> None:
        self.mark = mark


class _Loader(yaml.SafeLoader):
    """PyYAML's safe loader, bounded: collections nested at most
    :data:`~gcf_mesh.limits.MAX_YAML_DEPTH` deep (the composer recurses per level; 50,000
    levels overflowed Python's stack), and YAML 1.2's exponent floats (``1e-3``), which
    YAML 1.1 reads as strings."""

    def __init__(self, text: str) -> None:
        super().__init__(text)
        self._depth = 0

    def compose_node(self, parent: Any, index: Any) -> Any:
        self._depth += 1
        try:
            if self._depth > lim.MAX_YAML_DEPTH:
                raise _TooDeep(self.peek_event().start_mark)  # type: ignore[no-untyped-call]
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1


_Loader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"^[-+]?[0-9][0-9_]*(?:\.[0-9_]*)?[eE][-+]?[0-9]+$"),
    list("-+0123456789"),
)


def _check_nodes(loader: _Loader, root: yaml.Node, source: str) -> None:
    """Refuse duplicate keys (YAML keeps the last one silently), YAML 1.1's readings
    (:func:`_yaml11_problem`; merge keys ``<<``) and integers of more than
    :data:`~gcf_mesh.limits.MAX_INT_DIGITS` characters (Python refuses to convert 4,300
    digits), naming the field. Each node is visited once, so aliases cost nothing."""
    seen: set[int] = set()
    stack: list[tuple[yaml.Node, str]] = [(root, "")]
    while stack:
        node, path = stack.pop()
        if id(node) in seen:
            continue
        seen.add(id(node))
        if isinstance(node, yaml.ScalarNode):
            problem = _yaml11_problem(node)
            if problem is not None:
                raise ScenarioError(source, path or "(top level)", problem)
            if node.tag == _TIMESTAMP_TAG:
                try:  # built now (and cached) so that an impossible date names its field
                    loader.construct_object(node)
                except (ValueError, OverflowError) as exc:
                    raise ScenarioError(
                        source, path or "(top level)", f"expected a valid date: {exc}"
                    ) from None
            if node.tag == _INT_TAG and len(node.value) > lim.MAX_INT_DIGITS:
                raise ScenarioError(
                    source,
                    path or "(top level)",
                    f"expected an integer of at most {lim.MAX_INT_DIGITS} digits, got one "
                    f"of {len(node.value)} characters",
                )
        elif isinstance(node, yaml.SequenceNode):
            stack.extend((item, f"{path}[{i}]") for i, item in enumerate(node.value))
        elif isinstance(node, yaml.MappingNode):
            keys: set[Any] = set()
            for key_node, value_node in node.value:
                field = path
                if isinstance(key_node, yaml.ScalarNode) and key_node.tag != _MERGE_TAG:
                    stack.append((key_node, path))
                    if key_node.tag == _INT_TAG and len(key_node.value) > lim.MAX_INT_DIGITS:
                        continue  # reported when the key's node is checked
                    key = loader.construct_object(key_node)
                    field = _join(path, _key_text(key))
                    try:
                        duplicate = key in keys
                        keys.add(key)
                    except TypeError:  # unhashable: the constructor reports it
                        duplicate = False
                    if duplicate:
                        raise ScenarioError(source, field, "duplicate key")
                elif isinstance(key_node, yaml.ScalarNode):
                    raise ScenarioError(
                        source,
                        _join(path, "<<"),
                        "expected YAML 1.2, which scenario files are, got a merge key "
                        "('<<'): YAML 1.1 merges in the mapping it names, YAML 1.2 has no "
                        "merge keys; write the keys out",
                    )
                else:
                    stack.append((key_node, path))
                stack.append((value_node, field))


def parse_yaml(text: str, source: str) -> Any:
    """``text`` as YAML; malformed YAML is a :class:`ScenarioError` with line and column.

    Also errors: duplicate keys, nesting deeper than
    :data:`~gcf_mesh.limits.MAX_YAML_DEPTH`, integers longer than
    :data:`~gcf_mesh.limits.MAX_INT_DIGITS`, and what YAML 1.1 reads otherwise than YAML
    1.2 (:func:`_yaml11_problem`, merge keys), naming the field.
    """
    loader: _Loader | None = None
    try:
        loader = _Loader(text)
        node = loader.get_single_node()
        if node is None:
            return None
        _check_nodes(loader, node, source)
        return loader.construct_document(node)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark else "YAML"
        if isinstance(exc, yaml.reader.ReaderError):
            where = f"character {exc.position + 1}"
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ScenarioError(source, where, f"malformed YAML: {printable(problem)}") from None
    except _TooDeep as exc:
        raise ScenarioError(
            source,
            f"line {exc.mark.line + 1}, column {exc.mark.column + 1}",
            f"expected YAML nested at most {lim.MAX_YAML_DEPTH} levels deep",
        ) from None
    except ScenarioError:
        raise
    except (ValueError, TypeError, OverflowError) as exc:
        # A scalar the resolver matched but Python cannot build (a timestamp 2001-13-45).
        raise ScenarioError(source, "YAML", f"malformed YAML: {printable(str(exc))}") from None
    finally:
        if loader is not None:
            loader.dispose()


def _file_kind(mode: int) -> str:
    for test, kind in (
        (stat.S_ISDIR, "a directory"),
        (stat.S_ISFIFO, "a named pipe"),
        (stat.S_ISCHR, "a character device"),
        (stat.S_ISBLK, "a block device"),
        (stat.S_ISSOCK, "a socket"),
    ):
        if test(mode):
            return kind
    return "not a regular file"


def read_scenario_text(path: str | Path) -> str:
    """A scenario file's text, read once: a regular file (symlinks followed) of UTF-8 text,
    at most :data:`~gcf_mesh.limits.MAX_SCENARIO_BYTES` bytes. Anything else (missing,
    unreadable, a named pipe, a device, too big) is a :class:`ScenarioError`, raised before
    reading more than the limit."""
    source = printable(os.fspath(path))
    try:
        # O_NONBLOCK: opening a named pipe must not wait for a writer.
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise ScenarioError(source, "", "file not found") from None
    except (OSError, ValueError) as exc:
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ScenarioError(source, "", f"cannot read: {printable(why)}") from None
    try:
        info = os.fstat(fd)
        if not stat.S_ISREG(info.st_mode):
            raise ScenarioError(
                source, "", f"expected a regular file, got {_file_kind(info.st_mode)}"
            )
        cap = lim.MAX_SCENARIO_BYTES
        if info.st_size > cap:
            raise ScenarioError(
                source, "", f"expected a file of at most {cap} bytes, got {info.st_size}"
            )
        chunks: list[bytes] = []
        size = 0
        while size <= cap:  # the file may grow while we read it
            chunk = os.read(fd, cap + 1 - size)
            if not chunk:
                break
            chunks.append(chunk)
            size += len(chunk)
        if size > cap:
            raise ScenarioError(source, "", f"expected a file of at most {cap} bytes")
    except OSError as exc:
        raise ScenarioError(source, "", f"cannot read: {printable(str(exc))}") from None
    finally:
        os.close(fd)
    data = b"".join(chunks)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            source, "", f"expected UTF-8 text, got byte 0x{data[exc.start]:02x} at {exc.start}"
        ) from None
