"""`steerstack inspect`: counts, rates, gaps, duration, and whether the file was recovered."""

from __future__ import annotations

from common import keys, schemas
from common.schemas import Header, VehicleState
from services.recorder.core import Recorder, RecordingInfo
from services.recorder.inspect import main
from tests.recorder_helpers import killed_recording

STATE_KEY = keys.STATE.for_vehicle("v1")


def test_inspect_prints_counts_rates_and_gaps(tmp_path, capsys):
    path = tmp_path / "run.mcap"
    rec = Recorder(path, RecordingInfo(start_time_ns=0, software_version="9.9", command_line="rec", scenario="yard"))
    for i in range(11):  # 10 Hz for 1 s
        msg = VehicleState(header=Header(vehicle="v1", seq=i, stamp_ns=i), x=0, y=0, psi=0, v=0, delta=0)
        rec.write(STATE_KEY, schemas.encode(msg), log_ns=i * 100_000_000)
    rec.write("fleet/v1/alive/threat", b'{"alive":true}', log_ns=50)
    rec.finish()
    assert main([str(path)]) == 0
    out = capsys.readouterr().out
    (row,) = [line for line in out.splitlines() if line.startswith(STATE_KEY)]
    assert row.split() == [STATE_KEY, "VehicleState", "11", "10.00", "0.100", "11"]
    assert "scenario: yard" in out and "software_version: 9.9" in out
    assert "topics: 2  messages: 12  duration_s: 1.000" in out
    assert "recovered: no" in out and "recorder counts: match" in out


def test_inspect_says_how_much_was_recovered(tmp_path, capsys):
    path = tmp_path / "killed.mcap"
    killed_recording(path, 2000)
    assert main([str(path)]) == 0
    out = capsys.readouterr().out
    assert "recovered: yes (" in out and "the writer did not finish" in out


def test_inspect_rejects_missing_and_junk_files(tmp_path, capsys):
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"junk")
    assert main([str(tmp_path / "absent.mcap")]) == 2
    assert main([str(junk)]) == 2
    assert "not a readable MCAP file" in capsys.readouterr().err
