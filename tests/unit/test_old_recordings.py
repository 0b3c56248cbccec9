"""Recordings written before the schemas were refreshed are still read: ``tests/data``."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest

from gcf_mesh.analysis.analyze import analyze_file
from gcf_mesh.errors import ScenarioError
from gcf_mesh.laws import load_scenario
from gcf_mesh.recording.reader import read_recording

V0 = Path(__file__).resolve().parents[1] / "data" / "recording_v0.mcap"  # commit 2232b4b


def test_analyze_reads_a_recording_of_the_old_format() -> None:
    report = analyze_file(V0).report()
    assert report["torn"] is False
    assert report["scenario"] == "fig08-triangle-column"
    assert report["metadata"]["git_revision"].startswith("2232b4b")
    assert report["ticks"] == 20
    assert report["matches_live"] is True
    assert set(report["robots"]) == {"1", "2", "3", "4"}
    assert report["links"]["robot/1->robot/2"]["dropped"] == 2
    counts = report["message_counts"]
    assert counts["/robot_3/state"] == counts["/tf"] == counts["/robot_4/e_f"] == 20
    assert counts["/scene"] == 10 and counts["/rosout"] == 2 and counts["/events"] == 2


def test_the_cli_analyzes_a_recording_of_the_old_format() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "analyze", str(V0), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["ticks"] == 20


def test_old_messages_read_as_they_were_written() -> None:
    rec = read_recording(V0)
    assert rec.messages["/robot_2/pose"][0]["tick"] == 0
    assert rec.messages["/gcf/summary"][-1]["summary"]["ticks"] == 20


def _rewritten(src: Path, dst: Path, edit: Callable[[str], str]) -> None:
    """A copy of the recording ``src`` at ``dst``, record for record, its scenario
    attachment's text passed through ``edit``: the same run as if its scenario had been so."""
    from mcap.reader import make_reader
    from mcap.writer import Writer

    with open(src, "rb") as f, open(dst, "wb") as out:
        reader = make_reader(f)
        summary = reader.get_summary()
        assert summary is not None
        writer = Writer(out)
        writer.start(profile="", library="tests: an old run, its scenario edited")
        schemas = {
            sid: writer.register_schema(s.name, s.encoding, s.data)
            for sid, s in summary.schemas.items()
        }
        channels = {
            cid: writer.register_channel(
                c.topic, c.message_encoding, schemas.get(c.schema_id, 0), dict(c.metadata)
            )
            for cid, c in summary.channels.items()
        }
        for _, channel, message in reader.iter_messages(log_time_order=False):
            writer.add_message(
                channels[channel.id], message.log_time, message.data, message.publish_time
            )
        for a in reader.iter_attachments():
            data = edit(a.data.decode()).encode() if a.name.endswith(".yaml") else a.data
            writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, data)
        for m in reader.iter_metadata():
            writer.add_metadata(m.name, dict(m.metadata))
        writer.finish()  # type: ignore[no-untyped-call]


def test_a_recording_beyond_a_bound_added_since_is_analysed_with_a_warning(
    tmp_path: Path,
) -> None:
    """Issue 24: a recording whose scenario breaks a bound added since (here ``max_age`` at
    least dt, and a seed beyond 2^63 - 1) no longer opened in ``analyze``. A recording is
    data: it is analysed as recorded, and stderr names each bound it breaks."""
    old = tmp_path / "old.mcap"
    _rewritten(
        V0,
        old,
        lambda text: text.replace("max_age: 0.5 ", "max_age: 0.01").replace(
            "seed: 8", f"seed: {2**64}"
        ),
    )
    proc = subprocess.run(
        [sys.executable, "-m", "gcf_mesh", "analyze", str(old), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    report = json.loads(proc.stdout)
    assert report["ticks"] == 20 and report["matches_live"] is True  # as the fixture's
    where = f"gcf-mesh: warning: {old}:fig08_triangle_column.yaml: "
    then = ": a bound of this version, which the recorded run predates; analysed as recorded"
    assert proc.stderr.splitlines() == [
        f"{where}seed: expected an integer <= {2**63 - 1}, got {2**64}{then}",
        f"{where}controller.max_age: expected a number >= 0.05, got 0.01{then}",
    ]
    assert report["warnings"] == [line.removeprefix(where) for line in proc.stderr.splitlines()]
    # Nothing is relaxed for a scenario to run: sim refuses the same text.
    scenario = tmp_path / "old.yaml"
    scenario.write_bytes(read_recording(old).attachments["fig08_triangle_column.yaml"])
    with pytest.raises(ScenarioError, match=r"seed: expected an integer <= \d+, got \d+$"):
        load_scenario(scenario)
