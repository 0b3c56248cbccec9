"""The recorder's writer thread: everything queued reaches a finished file; a full queue
drops high-rate records, counted by kind, never the rare ones; a failing writer keeps its
error and the run goes on."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any

import pytest

from gcf_mesh.laws import load_scenario
from gcf_mesh.messages import PlantPose
from gcf_mesh.recording.background import BackgroundRecorder
from gcf_mesh.recording.reader import read_recording
from gcf_mesh.recording.recorder import Recorder

FIG8 = Path(__file__).resolve().parents[2] / "configs" / "fig08_triangle_column.yaml"


def _pose(k: int, rid: int = 2) -> PlantPose:
    return PlantPose(
        robot_id=rid, seq=k, tick=k, stamp=0.05 * k, wall=1000.0 + k, pose=(k, 0.0, 0.0)
    )


def _recorder(path: Path) -> Recorder:
    return Recorder(path, load_scenario(FIG8), "unit")


def test_everything_queued_is_written_and_the_file_finished(tmp_path: Path) -> None:
    path = tmp_path / "run.mcap"
    rec = BackgroundRecorder(_recorder(path))
    for k in range(500):
        rec.pose(_pose(k), 1000.0 + k)
    rec.event("started", 1000.0, 0.0)
    rec.summary({"converged": True}, 1600.0)
    rec.close()
    stats = rec.stats()
    assert stats["queued"] == stats["written"] == 502
    assert stats["dropped"] == 0 and stats["error"] is None
    r = read_recording(path)
    assert not r.torn  # the index was written: the file is finished
    assert [m["tick"] for m in r.messages["/robot_2/pose"]] == list(range(500))
    assert r.messages["/gcf/summary"][0]["summary"] == {"converged": True}


class _Stalled(Recorder):
    """A recorder whose pose writes wait for ``release`` (a disk that stalls)."""

    release: threading.Event

    def pose(self, msg: PlantPose, wall: float) -> None:
        self.release.wait(10.0)
        super().pose(msg, wall)


def test_a_full_queue_drops_and_counts_poses_never_events(tmp_path: Path) -> None:
    inner = _Stalled(tmp_path / "stalled.mcap", load_scenario(FIG8), "unit")
    inner.release = threading.Event()
    rec = BackgroundRecorder(inner, limit=10)
    rec.pose(_pose(0), 1000.0)
    deadline = time.time() + 5.0
    while rec._queue and time.time() < deadline:  # the writer took the first and stalls
        time.sleep(0.01)
    for k in range(1, 31):
        rec.pose(_pose(k), 1000.0 + k)
    for k in range(5):
        rec.event("robot_lost", 1000.0, 1.0, 2, {"k": k})
    stats = rec.stats()
    assert stats["dropped_by_kind"] == {"pose": 20}  # 10 queued, the next 20 dropped
    assert stats["queue_peak"] == 15  # the bound is on high-rate records only
    inner.release.set()
    rec.close()
    r = read_recording(tmp_path / "stalled.mcap")
    assert [m["tick"] for m in r.messages["/robot_2/pose"]] == list(range(11))
    assert len(r.messages["/events"]) == 5
    assert rec.stats()["written"] == 16


class _Failing(Recorder):
    def pose(self, msg: PlantPose, wall: float) -> None:
        raise OSError(28, "No space left on device")


def test_a_failing_writer_keeps_its_error_and_the_run_goes_on(tmp_path: Path) -> None:
    rec = BackgroundRecorder(_Failing(tmp_path / "full.mcap", load_scenario(FIG8), "unit"))
    rec.pose(_pose(0), 1000.0)
    deadline = time.time() + 5.0
    while rec.error is None and time.time() < deadline:
        time.sleep(0.01)
    assert rec.error is not None and "No space left" in rec.error
    rec.pose(_pose(1), 1001.0)  # no raise: counted
    rec.event("started", 1000.0)
    rec.close()
    stats = rec.stats()
    assert stats["dropped_by_kind"] == {"pose": 2, "event": 1}  # the one it failed on too
    assert stats["written"] == 0


def test_close_is_idempotent_and_later_records_are_counted(tmp_path: Path) -> None:
    rec = BackgroundRecorder(_recorder(tmp_path / "x.mcap"))
    rec.close()
    rec.close()
    rec.pose(_pose(0), 1000.0)
    assert rec.stats()["dropped_by_kind"] == {"pose": 1}


@pytest.mark.parametrize("kind", ["membership", "log", "summary"])
def test_rare_records_are_never_dropped_by_the_bound(tmp_path: Path, kind: str) -> None:
    inner = _Stalled(tmp_path / "rare.mcap", load_scenario(FIG8), "unit")
    inner.release = threading.Event()
    rec = BackgroundRecorder(inner, limit=1)
    rec.pose(_pose(0), 1000.0)
    rec.pose(_pose(1), 1001.0)
    calls: dict[str, Any] = {
        "membership": lambda: rec.membership("join", 9, 3, 1, {}, 1000.0, "a", (0.0, 1.0)),
        "log": lambda: rec.log("info", "hello", 1000.0),
        "summary": lambda: rec.summary({"x": 1}, 1000.0),
    }
    for _ in range(3):
        calls[kind]()
    assert rec.stats()["dropped_by_kind"].get(kind, 0) == 0
    inner.release.set()
    rec.close()
