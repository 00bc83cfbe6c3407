"""Recording on both sides: `steerstack inspect A B --merge OUT` keeps every message once, `--compare` says what
each side has (recording/merge.py); each side's recorder has its own liveliness name."""

from __future__ import annotations

import signal

import pytest

from common import keys, schemas
from common.schemas import Header, MissionState, SdfTile, VehicleState
from recording.inspect import main
from recording.merge import Missing, compare, merge
from recording.readback import read_messages, summary
from services.recorder.core import Recorder, RecordingInfo
from tests.service_process import free_port, listening_bus, start_service, wait_alive

V = "v1"
STATE = keys.STATE.for_vehicle(V)
SDF = keys.SDF.for_vehicle(V)
MISSION = keys.MISSION_STATE.for_vehicle(V)
ALIVE = keys.alive(V, "threat")
MS = 1_000_000


def _state(seq: int, stamp_ns: int | None = None) -> bytes:
    h = Header(vehicle=V, seq=seq, stamp_ns=seq * 100 * MS if stamp_ns is None else stamp_ns)
    return schemas.encode(VehicleState(header=h, x=0.1 * seq, y=0, psi=0, v=1, delta=0))


def _sdf(seq: int) -> bytes:
    return schemas.encode(SdfTile(Header(vehicle=V, seq=seq, stamp_ns=seq * 200 * MS), 0.0, 0.0, 0.5, 1, 1,
                                  b"\x00\x00\x00\x00"))


def _mission(seq: int) -> bytes:
    return schemas.encode(MissionState(Header(vehicle=V, seq=seq, stamp_ns=seq * 300 * MS), state="ACTIVE"))


def _recording(path, start_ns: int, rows) -> None:
    rec = Recorder(path, RecordingInfo(start_time_ns=start_ns, software_version="t", command_line="t", scenario="yard"))
    for log_ns, key, payload in sorted(rows, key=lambda r: r[0]):
        rec.write(key, payload, log_ns)
    rec.finish()


@pytest.fixture
def sides(tmp_path):
    """The vehicle recorded 10 states, 5 tiles (vehicle-local) and the threat coming up; the edge (5 ms later)
    lost states 4 and 5 in a cut, saw the threat's token drop and come back, and has the mission state."""
    vehicle, edge = tmp_path / "vehicle.mcap", tmp_path / "edge.mcap"
    _recording(vehicle, 0, [(i * 100 * MS, STATE, _state(i)) for i in range(10)]
               + [(i * 200 * MS + 1, SDF, _sdf(i)) for i in range(5)] + [(2, ALIVE, b'{"alive":true}')])
    _recording(edge, 5, [(i * 100 * MS + 5 * MS, STATE, _state(i)) for i in (0, 1, 2, 3, 6, 7, 8, 9)]
               + [(7 * MS, ALIVE, b'{"alive":true}'), (450 * MS, ALIVE, b'{"alive":false}'),
                  (650 * MS, ALIVE, b'{"alive":true}')] + [(i * 300 * MS + 3, MISSION, _mission(i)) for i in range(3)])
    return vehicle, edge


def test_merge_keeps_every_message_once_the_first_copy(sides, tmp_path):
    vehicle, edge = sides
    out = tmp_path / "merged.mcap"
    r = merge([[vehicle], [edge]], out)
    # read 10 + 5 + 1 on the vehicle, 8 + 3 + 3 on the edge; the 8 states and the first token both had: 9
    assert (r.read, r.written, r.duplicates) == ([16, 14], 21, 9)
    topics = {t.key: t for t in summary(out).topics}
    assert {k: t.count for k, t in topics.items()} == {STATE: 10, SDF: 5, MISSION: 3, ALIVE: 3}
    assert topics[STATE].dropped == 0
    states = list(read_messages(out, [STATE]))
    assert [m.message.header.seq for m in states] == list(range(10))
    assert [m.log_time_ns for m in states] == [i * 100 * MS for i in range(10)]  # the vehicle's copies came first
    alive = [m.message for m in read_messages(out, [ALIVE])]  # raw: AliveChange is the recorder's own schema
    assert alive == [b'{"alive":true}', b'{"alive":false}', b'{"alive":true}']  # the edge saw the drop


def test_a_restarted_publisher_is_not_a_duplicate(tmp_path):
    a, b = tmp_path / "a.mcap", tmp_path / "b.mcap"
    # the publisher restarted: seq 0 and 1 again, with other stamps; side b has only the second life
    _recording(a, 0, [(0, STATE, _state(0)), (1, STATE, _state(1)), (10, STATE, _state(0, 5_000 * MS)),
                      (11, STATE, _state(1, 5_100 * MS))])
    _recording(b, 0, [(12, STATE, _state(0, 5_000 * MS)), (13, STATE, _state(1, 5_100 * MS))])
    r = merge([[a], [b]], tmp_path / "m.mcap")
    assert (r.written, r.duplicates) == (4, 2)


def test_compare_counts_what_each_side_has(sides):
    vehicle, edge = sides
    c = compare([vehicle], [edge])
    rows = {k.key: k for k in c.keys}
    assert (rows[STATE].counts, rows[STATE].only, rows[STATE].seq_dropped) == ([10, 8], [2, 0], [0, 2])
    assert rows[STATE].max_gap_s == [pytest.approx(0.1), pytest.approx(0.3)]  # the cut: states 3 -> 6
    assert (rows[SDF].counts, rows[SDF].only, rows[SDF].max_gap_s[1]) == ([5, 0], [5, 0], None)
    assert (rows[ALIVE].counts, rows[ALIVE].only) == ([1, 3], [0, 2])
    assert c.only_keys == [[SDF], [MISSION]]
    # on the keys both record: the vehicle lacks the token's drop and return, the edge the states of the cut
    assert c.missing == [Missing(ALIVE, side=0, first_ns=450 * MS, last_ns=650 * MS, messages=2),
                         Missing(STATE, side=1, first_ns=400 * MS, last_ns=500 * MS, messages=2)]


def test_inspect_merge_and_compare_on_the_command_line(sides, tmp_path, capsys):
    vehicle, edge = sides
    out = tmp_path / "merged.mcap"
    assert main([str(vehicle), str(edge), "--merge", str(out)]) == 0
    assert f"merged 16 + 14 messages into {out}: 21 written, 9 recorded on more than one side" in capsys.readouterr().out
    assert main([str(out)]) == 0  # the merged file reads as a consistent recording
    assert "recorder counts: match" in capsys.readouterr().out
    assert main([str(vehicle), str(edge), "--merge", str(out)]) == 2  # never overwritten
    assert "file exists" in capsys.readouterr().err
    assert main([str(vehicle), str(edge), "--compare"]) == 0
    text = capsys.readouterr().out
    (row,) = [line for line in text.splitlines() if line.startswith(STATE)]
    assert row.split() == [STATE, "10", "8", "2", "0", "0.100", "0.300", "0", "2"]
    assert f"keys only in A: 1 ({SDF})" in text and f"keys only in B: 1 ({MISSION})" in text
    assert "messages only in A: 7" in text and "messages only in B: 5" in text
    assert "and 2 shorter runs (4 messages) missing on one side" in text  # each under 0.5 s
    assert main([str(vehicle), str(tmp_path / "absent.mcap"), "--compare"]) == 2
    with pytest.raises(SystemExit):
        main([str(vehicle), "--compare"])  # one side is nothing to compare


@pytest.mark.timeout(60)
def test_each_sides_recorder_declares_its_own_token(tmp_path):
    port = free_port()
    bus = listening_bus(port)
    log_path = tmp_path / "recorder.log"
    proc = start_service("services.recorder", V, port, log_path, "--out", str(tmp_path / "v.mcap"),
                         "--name", "vehicle_recorder")
    try:
        wait_alive(bus, proc, log_path, V, "vehicle_recorder", timeout_s=30)
        assert not bus.alive_now(keys.alive(V, "recorder"), timeout_s=0.5)  # the edge recorder's stays its own
    finally:
        proc.send_signal(signal.SIGINT)
        proc.wait(30)
        bus.close()
    assert proc.returncode == 0
    bad = start_service("services.recorder", V, port, tmp_path / "bad.log", "--name", "no/slash")
    assert bad.wait(30) == 2 and "--name 'no/slash' must match" in (tmp_path / "bad.log").read_text()
