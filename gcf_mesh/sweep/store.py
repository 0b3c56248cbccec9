"""The study's folder: ``runs.csv`` read (repaired) and appended to, the study it
holds checked, and what is left to run.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcf_mesh.fields import printable
from gcf_mesh.scenario import RunSpec, StartRegion

if TYPE_CHECKING:
    pass
from gcf_mesh.sweep.tasks import RUN_FIELDS, RUNS_CSV, STUDY_JSON, RunKey, StudyError, Task

# --- The output folder -----------------------------------------------------------------------


def read_runs(path: Path) -> list[dict[str, str]]:
    """The rows of ``runs.csv`` at ``path`` ([] if there is none), repairing it in place: a
    torn last line (the study was killed while writing it) is cut off, and rows of failed
    runs are removed (so they run again). Raises :class:`StudyError` for a file that is
    not a study's runs."""
    if not path.exists():
        return []
    raw = path.read_bytes()
    cut = raw.rfind(b"\n") + 1
    text = raw[:cut].decode("utf-8", errors="replace")
    lines = list(csv.reader(io.StringIO(text)))
    if not lines:
        path.write_bytes(b"")
        return []
    if tuple(lines[0]) != RUN_FIELDS:
        raise StudyError(
            f"{path}: expected a study's runs (columns {', '.join(RUN_FIELDS)}), got "
            f"{printable(','.join(lines[0]), 200)}: choose another --out"
        )
    rows = []
    for number, line in enumerate(lines[1:], start=2):
        if len(line) != len(RUN_FIELDS):
            raise StudyError(f"{path}: line {number}: expected {len(RUN_FIELDS)} columns")
        row = dict(zip(RUN_FIELDS, line, strict=True))
        try:
            RunKey.of_row(row)
        except ValueError:
            raise StudyError(f"{path}: line {number}: not a run's key") from None
        rows.append(row)
    kept = [r for r in rows if not r["error"]]
    if cut != len(raw) or len(kept) != len(rows):
        write_rows(path, kept)
    return kept


def write_rows(path: Path, rows: Sequence[Mapping[str, str]]) -> None:
    tmp = path.with_suffix(".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, RUN_FIELDS)
        w.writeheader()
        w.writerows(rows)
    tmp.replace(path)


def check_study(out: Path, base: RunSpec, starts: StartRegion | None) -> None:
    """``out/study.json`` records what a study's rows depend on beyond their key: the
    scenario file's text and, once random starts ran, their region and spacing. Resuming
    with another file, or random starts from another region, is refused."""
    path = out / STUDY_JSON
    sha = hashlib.sha256(base.text.encode()).hexdigest()
    mine = None if starts is None else {
        "region": list(starts.region), "min_spacing": starts.min_spacing
    }  # fmt: skip
    before: Any = None
    if path.exists():
        try:
            before = json.loads(path.read_text())
        except ValueError:
            before = None
        theirs = before.get("random_starts") if isinstance(before, dict) else None
        if (
            not isinstance(before, dict)
            or before.get("scenario_sha256") != sha
            or (mine is not None and theirs is not None and theirs != mine)
        ):
            raise StudyError(
                f"{out}: holds a study of another scenario file or start region ({path}): "
                "choose another --out"
            )
        if mine is None or theirs is not None:
            return
    record = {"scenario": base.name, "scenario_sha256": sha, "random_starts": mine}
    if isinstance(before, dict) and mine is None:
        record["random_starts"] = before.get("random_starts")
    path.write_text(json.dumps(record, indent=2) + "\n")


def pending(
    tasks: Sequence[Task], out: Path, base: RunSpec, starts: StartRegion | None
) -> tuple[list[dict[str, str]], list[Task]]:
    """The rows already in ``out/runs.csv`` (:func:`read_runs`: repaired) and the ``tasks``
    whose key is not among them (a key given twice, once). Checks that ``out`` holds this
    study (:class:`StudyError` otherwise)."""
    out.mkdir(parents=True, exist_ok=True)
    check_study(out, base, starts)
    rows = read_runs(out / RUNS_CSV)
    done = {RunKey.of_row(r) for r in rows}
    todo = []
    for t in tasks:
        if t.key not in done:
            done.add(t.key)
            todo.append(t)
    return rows, todo
