"""Reading a recorded run back, finished or torn, and repairing a torn one.

A finished file is read through its index. A file cut short (the supervisor was SIGKILLed)
has no index and an incomplete last chunk: it is read in one linear pass over every complete
record, stopping at the tear. :func:`recover` writes such a file's complete records to a
new, finished, indexed file.
"""

from __future__ import annotations

import json
import os
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, cast

from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer

from gcf_mesh.errors import RecordingError
from gcf_mesh.fields import printable
from gcf_mesh.progress import TrackedFile

__all__ = ["Recording", "check_recording", "read_recording", "recording_of_run", "recover"]

_MAGIC = b"\x89MCAP0\r\n"

# What reading past a tear raises: mcap's own errors, or a short read inside a record.
_TORN = (McapError, EOFError, ValueError, OSError, struct.error)


@dataclass
class Recording:
    """Everything in one MCAP file: messages by topic (decoded JSON, in file order), the
    attachments, the metadata, and whether the file was torn."""

    path: Path
    messages: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    log_times: dict[str, list[int]] = field(default_factory=dict)
    schemas: dict[str, str] = field(default_factory=dict)  # topic -> schema name
    attachments: dict[str, bytes] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    torn: bool = False
    _decode: dict[str, bool] = field(default_factory=dict, repr=False)

    def count(self, topic: str) -> int:
        """Messages on ``topic`` (decoded or not)."""
        return len(self.log_times.get(topic, []))

    @property
    def counts(self) -> dict[str, int]:
        """Messages per topic (decoded or not)."""
        return {t: len(v) for t, v in sorted(self.log_times.items())}


# ``progress``: called with the file position as reading goes (per chunk: TrackedFile).
OnRead = Callable[[int], None] | None


def _linear(path: Path, progress: OnRead = None) -> Iterator[tuple[str, Any]]:
    """Every complete record in file order, as ``("message", (channel, schema, message))``,
    ``("attachment", a)``, ``("metadata", m)``; a tear ends it with ``("torn", error)``."""
    channels: dict[int, Channel] = {}
    schemas: dict[int, Schema] = {}
    with open(path, "rb") as raw:
        f = raw if progress is None else cast(IO[bytes], TrackedFile(raw, progress))
        try:
            for record in StreamReader(f, skip_magic=False).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record
                elif isinstance(record, Channel):
                    channels[record.id] = record
                elif isinstance(record, Message):
                    ch = channels.get(record.channel_id)
                    if ch is not None:
                        yield "message", (ch, schemas.get(ch.schema_id), record)
                elif isinstance(record, Attachment):
                    yield "attachment", record
                elif isinstance(record, Metadata):
                    yield "metadata", record
        except _TORN as exc:
            yield "torn", exc


def recording_of_run(folder: Path) -> Path | None:
    """The recording of the run whose folder is ``folder`` (what ``gcf-mesh up`` writes:
    ``RUNS_DIR/RUN/`` holds the logs and ``summary.json``, the recording is
    ``RUNS_DIR/RUN.mcap`` beside it, or where ``--record`` put it), or None if none is there.

    In this order: the recording ``summary.json`` names (when that file exists; a relative
    path is relative to where ``up`` ran, tried from here), then ``RUN.mcap`` beside the
    folder. Not any ``.mcap`` file inside it: ``up`` writes none there by itself, and a
    folder of several recordings must not stand for one of them.
    """
    candidates: list[Path] = []
    try:
        summary = json.loads((folder / "summary.json").read_text(encoding="utf-8"))
        named = summary.get("recording") if isinstance(summary, dict) else None
        if isinstance(named, str) and named:
            candidates.append(Path(named))
    except (OSError, ValueError):
        pass  # no summary (a run still going, or killed): the other places
    candidates.append(folder.parent / f"{folder.name}.mcap")
    return next((c for c in candidates if c.is_file()), None)


def check_recording(path: str | os.PathLike[str]) -> Path:
    """``path`` if it is a readable file that starts as an MCAP file does; a run's folder
    (:func:`recording_of_run`) is taken for its recording. Raises :class:`RecordingError`,
    naming the path: missing, unreadable, a folder with no recording, not an MCAP file."""
    p = Path(path)
    where = printable(os.fspath(p), 500)
    if p.is_dir():
        found = recording_of_run(p)
        if found is None:
            sibling = printable(os.fspath(p.parent / f"{p.name}.mcap"), 500)
            raise RecordingError(
                f"{where}: expected a recording (.mcap) or a run's folder, got a directory "
                f"without one (no {sibling} beside it, none named in its summary.json)"
            )
        p, where = found, printable(os.fspath(found), 500)
    try:
        with open(p, "rb") as f:
            head = f.read(len(_MAGIC))
    except FileNotFoundError:
        raise RecordingError(f"{where}: file not found") from None
    except OSError as exc:
        raise RecordingError(f"{where}: cannot read: {exc.strerror or exc}") from None
    if head != _MAGIC[: len(head)] or not head:
        raise RecordingError(f"{where}: not an MCAP file (no MCAP magic at its start)")
    return p


def read_recording(
    path: str | Path, topics: set[str] | None = None, progress: OnRead = None
) -> Recording:
    """Read ``path``; decode only ``topics`` (every topic when None); ``progress`` is told
    the file position as reading goes."""
    p = Path(path)
    rec = Recording(p)
    try:
        with open(p, "rb") as f:
            tracked = None if progress is None else TrackedFile(f)
            reader = make_reader(f if tracked is None else cast(IO[bytes], tracked))
            if tracked is not None:
                reader.get_summary()  # at the file's end: progress counts from the first chunk
                tracked.report = progress
            # File order, not log-time order: nothing here needs the latter, and mcap's
            # ordering heap would be most of the reading time.
            for schema, channel, message in reader.iter_messages(log_time_order=False):
                _add(rec, channel.topic, schema.name if schema else "", message, topics)
            for att in reader.iter_attachments():
                rec.attachments[att.name] = att.data
            for meta in reader.iter_metadata():
                rec.metadata[meta.name] = dict(meta.metadata)
        return rec
    except (*_TORN, AssertionError):
        rec = Recording(p, torn=True)
    for kind, item in _linear(p, progress):
        if kind == "message":
            ch, schema, message = item
            _add(rec, ch.topic, schema.name if schema else "", message, topics)
        elif kind == "attachment":
            rec.attachments[item.name] = item.data
        elif kind == "metadata":
            rec.metadata[item.name] = dict(item.metadata)
    return rec


def _add(
    rec: Recording, topic: str, schema: str, message: Message, topics: set[str] | None
) -> None:
    times = rec.log_times.get(topic)
    if times is None:  # first message on this topic: decide once whether to decode it
        rec.schemas[topic] = schema
        times = rec.log_times[topic] = []
        rec.messages[topic] = []
        rec._decode[topic] = topics is None or topic in topics or _wanted(topic, topics)
    times.append(message.log_time)
    if rec._decode[topic]:  # otherwise counted, not decoded
        rec.messages[topic].append(json.loads(message.data))


def _wanted(topic: str, topics: set[str]) -> bool:
    """``/robot_*/pose`` style patterns in ``topics`` match one path segment."""
    parts = topic.split("/")
    for pattern in topics:
        pat = pattern.split("/")
        if len(pat) == len(parts) and all(
            a in ("*", b) or (a.endswith("*") and b.startswith(a[:-1]))
            for a, b in zip(pat, parts, strict=True)
        ):
            return True
    return False


def recover(src: str | Path, dst: str | Path, progress: OnRead = None) -> tuple[int, bool]:
    """Copy every complete record of ``src`` into a finished, indexed ``dst`` (``progress``:
    as :func:`read_recording`'s).

    Returns ``(messages copied, whether src was torn)``.
    """
    copied, torn, records = 0, False, 0
    schema_ids: dict[int, int] = {}
    channel_ids: dict[int, int] = {}
    tmp = Path(f"{dst}.partial")
    with open(tmp, "wb") as out:
        writer = Writer(out, compression=CompressionType.ZSTD)
        writer.start(profile="", library="gcf-mesh recover")
        for kind, item in _linear(Path(src), progress):
            records += kind != "torn"
            if kind == "message":
                ch, schema, record = item
                if ch.id not in channel_ids:
                    sid = 0
                    if schema is not None:
                        if schema.id not in schema_ids:
                            schema_ids[schema.id] = writer.register_schema(
                                schema.name, schema.encoding, schema.data
                            )
                        sid = schema_ids[schema.id]
                    channel_ids[ch.id] = writer.register_channel(
                        ch.topic, ch.message_encoding, sid, dict(ch.metadata)
                    )
                writer.add_message(
                    channel_ids[ch.id],
                    record.log_time,
                    record.data,
                    record.publish_time,
                    record.sequence,
                )
                copied += 1
            elif kind == "attachment":
                writer.add_attachment(
                    item.create_time, item.log_time, item.name, item.media_type, item.data
                )
            elif kind == "metadata":
                writer.add_metadata(item.name, dict(item.metadata))
            else:
                torn = True
        writer.finish()  # type: ignore[no-untyped-call]
    if records == 0:
        tmp.unlink()
        raise ValueError(f"{src}: no MCAP record could be read: not a recording")
    tmp.replace(dst)  # the copy appears whole, or not at all
    return copied, torn
