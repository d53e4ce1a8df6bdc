"""The flight log writer: flushes on its schedule (simulated clock), and a failed write surfaces."""

from __future__ import annotations

import json
import time

import pytest

from conftest import ROOT
from gcs_regulator.cli import main
from gcs_regulator.fly import opening
from gcs_regulator.log.reader import ReadStatus, read_messages
from gcs_regulator.log.writer import FlightLogWriter

HOP = str(ROOT / "missions" / "short_hop.toml")


def _ticks_on_disk(path: str) -> int:
    import os

    if os.path.getsize(path) == 0:
        return 0  # not even the header flushed yet
    return sum(
        1
        for topic, _, _ in read_messages(path, ReadStatus(path, 0), decode=False)
        if topic == "/regulator/tick"
    )


def _wait_idle(w: FlightLogWriter, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while not w._q.empty() and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.05)  # the writer thread finishes the item it took


def test_writer_flushes_once_per_period_of_its_clock(tmp_path):
    """Nothing reaches the file before a flush period of the writer's clock has passed; after
    it, everything logged so far is on disk (what a killed process keeps)."""
    now = [0.0]
    path = str(tmp_path / "flush.mcap")
    w = FlightLogWriter(path, flush_period_s=1.0, clock=lambda: now[0])
    try:
        for k in range(10):
            w.tick({"tick": k})
        _wait_idle(w)
        assert _ticks_on_disk(path) == 0  # the clock stands still: no flush yet
        now[0] = 1.01
        w.tick({"tick": 10})
        deadline = time.monotonic() + 10.0
        while _ticks_on_disk(path) < 11 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert _ticks_on_disk(path) == 11
    finally:
        w.close()
    assert _ticks_on_disk(path) == 11


def test_failed_write_is_reported_not_swallowed(tmp_path):
    path = str(tmp_path / "bad.mcap")
    w = FlightLogWriter(path)
    w.tick({"tick": 0})
    w.tick({"tick": 1, "bad": object()})  # not JSON: the write fails
    w.tick({"tick": 2})
    w.close()
    assert w.log_error is not None and "TypeError" in w.log_error and path in w.log_error
    assert _ticks_on_disk(path) <= 1  # nothing after the failure


class _FailingWriter(FlightLogWriter):
    """A disk that fills up after 2 000 records."""

    def _handle(self, item):
        self.n = getattr(self, "n", 0) + 1
        if self.n > 2000:
            raise OSError(28, "No space left on device")
        super()._handle(item)


@pytest.mark.network
def test_a_log_disk_filling_mid_flight_hands_the_vehicle_over(tmp_path, capsys, monkeypatch):
    """The flight log stops being written (the disk is full): nothing more is recorded, so the
    flight ends in the --on-loss mode (docs/safety.md), the summary and exit code say why."""
    monkeypatch.setattr(opening, "FlightLogWriter", _FailingWriter)
    path = str(tmp_path / "full.mcap")
    code = main(["fly", HOP, "--sim", "--sim-speed", "4", "--hover", "1", "--log", path, "--quiet", "--json"])
    cap = capsys.readouterr()
    out = json.loads(cap.out)
    assert out["completed"] is False and "the flight log failed" in out["aborted"]
    assert "No space left on device" in out["log_error"]
    assert out["exit_action"]["mode"] == "LAND" and out["exit_action"]["confirmed"] is True
    assert code == 3
    assert "the flight log is incomplete" in cap.err
