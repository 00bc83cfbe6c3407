"""Wire invariants (common/schemas.py) and the keyed decode (common/wire.py), without Zenoh."""

from __future__ import annotations

import math

import msgspec
import pytest

from common import keys, schemas, wire
from common.schemas import (
    CandidateCosts,
    Completion,
    EmergencyBrake,
    GlobalPath,
    GroundTruth,
    Header,
    InputRefs,
    MissionReply,
    Obstacle,
    PerceivedObstacles,
    PlannerCommand,
    PlannerConfig,
    PlannerStatus,
    SdfTile,
    ThreatAssessment,
    Trajectory,
    VehicleState,
)
from tests.bad_messages import INTRUDER, cases_for, long_x_one_y

V = "amr1"
H = Header(vehicle=V, seq=1, stamp_ns=2)


def path(n: int = 3) -> GlobalPath:
    return GlobalPath(header=H, route_id="r", revision=0, x=[0.25 * i for i in range(n)], y=[0.0] * n,
                      psi=[0.0] * n, v_max=[1.0] * n, kappa=[0.0] * n, direction=[1] * n, segment_id=[0] * n)


def trajectory(n: int = 3) -> Trajectory:
    return Trajectory(header=H, cycle_time_ns=0, x=[0.0] * n, y=[0.0] * n, psi=[0.0] * n, v=[0.5] * n,
                      delta=[0.0] * n, t=[0.1 * (i + 1) for i in range(n)], source="optimizer")


def tile(rows: int = 2, cols: int = 3) -> SdfTile:
    return SdfTile(header=H, center_x=0.0, center_y=0.0, resolution_m=0.1, rows=rows, cols=cols,
                   data=bytes(4 * rows * cols))


def costs(n: int = 3) -> CandidateCosts:
    return CandidateCosts(goal=[0.1] * n, heading=[0.1] * n, path=[0.1] * n, obs=[0.0] * n,
                          total=[0.3] * (n - 1) + [-1.0], feasible=[True] * (n - 1) + [False], steer_rate=[0.0] * n)


def status() -> PlannerStatus:
    return PlannerStatus(header=H, cycle_time_ns=0, active=True, reason="", source="optimizer", stage_ns=[0] * 7,
                         chosen=0, n_feasible=2, candidates=costs())


VALID = [
    path(), trajectory(), tile(), status(), VehicleState(H, 0.0, 0.0, 0.0, 0.0, 0.0),
    PerceivedObstacles(H, [Obstacle(id="p", kind="pedestrian", x=1.0, y=0.0, radius_m=0.3)], 8.0),
    ThreatAssessment(H, severity=0.5, danger=False, forward_distance_m=2.0),
    EmergencyBrake(H, active=True, reason="pedestrian", forward_distance_m=1.0),
    PlannerCommand(H, active=True),
]


# -- invariants on construction -------------------------------------------------


@pytest.mark.parametrize("make, words", [
    (lambda: msgspec.structs.replace(path(), y=[0.0]), "GlobalPath: arrays of one entry per point differ in length: x 3, y 1, psi 3"),
    (lambda: msgspec.structs.replace(path(), segment_id=[]), "segment_id 0"),
    (lambda: msgspec.structs.replace(trajectory(), t=[0.1]), "Trajectory: arrays .* differ in length: x 3, y 3, psi 3, v 3, delta 3, t 1"),
    (lambda: msgspec.structs.replace(costs(), feasible=[True]), "CandidateCosts: .* feasible 1"),
])
def test_parallel_arrays_of_another_length_are_rejected_naming_type_and_lengths(make, words):
    with pytest.raises(ValueError, match=words):
        make()


@pytest.mark.parametrize("make, words", [
    (lambda: VehicleState(H, 0.0, math.nan, 0.0, 0.0, 0.0), "VehicleState.y = nan is not finite"),
    (lambda: GroundTruth(H, 0.0, 0.0, 0.0, 0.0, 0.0, False, min_clearance_m=math.inf), "GroundTruth.min_clearance_m"),
    (lambda: msgspec.structs.replace(path(), kappa=[0.0, math.inf, 0.0]), r"GlobalPath.kappa\[1\] = inf"),
    (lambda: msgspec.structs.replace(trajectory(), v=[0.5, 0.5, math.nan]), r"Trajectory.v\[2\] = nan"),
    (lambda: Obstacle(id="o", kind="static", x=0.0, y=0.0, radius_m=math.inf), "Obstacle.radius_m"),
    (lambda: ThreatAssessment(H, severity=math.nan, danger=False), "ThreatAssessment.severity"),
    # msgspec writes NaN as null, which an optional field would read as "no obstacle": refused at the source.
    (lambda: EmergencyBrake(H, active=True, forward_distance_m=math.nan), "EmergencyBrake.forward_distance_m"),
    (lambda: msgspec.structs.replace(tile(), resolution_m=math.inf), "SdfTile.resolution_m"),
    (lambda: msgspec.structs.replace(tile(), resolution_m=0.0), "SdfTile.resolution_m = 0.0 must be > 0"),
    (lambda: msgspec.structs.replace(status(), d_eff_m=math.nan), "PlannerStatus.d_eff_m"),
    (lambda: Completion(math.nan, 0, 0, 0, 0, 0, 0, 0, False, False), "Completion.score"),
    (lambda: PlannerConfig(H, {}, "open_area_following", rate_hz=0.0), "PlannerConfig.rate_hz"),
])
def test_non_finite_physical_numbers_are_rejected_naming_the_field(make, words):
    with pytest.raises(ValueError, match=words):
        make()


def test_direction_values_are_plus_or_minus_one():
    with pytest.raises(ValueError, match=r"GlobalPath.direction\[1\] = 0 must be one of \[1, -1\]"):
        msgspec.structs.replace(path(), direction=[1, 0, 1])
    with pytest.raises(ValueError, match="ThreatAssessment.direction = 2"):
        ThreatAssessment(H, severity=0.0, danger=False, direction=2)


def test_tile_size_must_match_frames_rows_cols_and_itemsize():
    with pytest.raises(ValueError, match=r"SdfTile.data has 20 bytes, frames \* rows \* cols \* itemsize = "
                                         r"1 \* 2 \* 3 \* 4 = 24"):
        msgspec.structs.replace(tile(), data=bytes(20))
    two = msgspec.structs.replace(tile(), data=bytes(48), frames=2, frame_step_s=0.25)  # time-indexed frames
    assert two.frames == 2
    with pytest.raises(ValueError, match=r"frame_step_s = 0.0 must be > 0 with 2 frames"):
        msgspec.structs.replace(two, frame_step_s=0.0)
    with pytest.raises(ValueError, match=r"Expected `int` <= 32"):
        msgspec.json.decode(msgspec.json.encode(two).replace(b'"frames":2', b'"frames":33'), type=SdfTile)
    with pytest.raises(ValueError, match="rows, cols = 0, 3 must both be >= 1"):
        SdfTile(header=H, center_x=0.0, center_y=0.0, resolution_m=0.1, rows=0, cols=3, data=b"")


def test_what_our_own_code_builds_still_constructs():
    # Sentinels (-1), optional fields left None, defaults and empty arrays of one length.
    assert InputRefs().state_seq == -1
    assert tile().state_seq == -1 and tile().obstacles_seq == -1
    assert costs().total[-1] == -1.0
    assert ThreatAssessment(H, severity=0.0, danger=False).forward_distance_m is None
    assert EmergencyBrake(H, active=False).forward_distance_m is None
    assert path(0).x == [] and trajectory(0).t == []
    assert PlannerStatus(header=H, cycle_time_ns=0, active=False, reason="inactive", source="stop", stage_ns=[0] * 7,
                         chosen=-1, n_feasible=0).candidates is None
    assert GroundTruth(H, 0.0, 0.0, 0.0, 0.0, 0.0, False, min_clearance_m=-0.1).min_clearance_m == -0.1
    for msg in VALID:
        assert schemas.decode(schemas.encode(msg), type(msg)) == msg


# -- the same invariants on decode ------------------------------------------------


@pytest.mark.parametrize("msg", VALID, ids=lambda m: type(m).__name__)
def test_every_inconsistent_variant_is_a_validation_error_naming_what_is_wrong(msg):
    key = keys.TOPICS[0].for_vehicle(V)
    for case in cases_for(msg):
        if case.name == "foreign_header":
            assert schemas.decode(case.payload, type(msg)).header.vehicle == INTRUDER  # only the key can tell
            with pytest.raises(msgspec.ValidationError, match=case.words):
                wire.decode_for_key(key, case.payload, type(msg))
        else:
            with pytest.raises(msgspec.ValidationError, match=case.words.replace("$", r"\$").replace("[", r"\[")):
                schemas.decode(case.payload, type(msg))


def test_the_measured_path_100000_x_and_one_y_is_refused():
    with pytest.raises(msgspec.ValidationError, match="GlobalPath: .*x 100000, y 1, psi 3"):
        schemas.decode(long_x_one_y(path()).payload, GlobalPath)


def test_a_nested_inconsistency_names_where_it_is():
    bad = cases_for(status())[0]
    with pytest.raises(msgspec.ValidationError, match=r"CandidateCosts: .*total 2.* - at `\$.candidates`"):
        schemas.decode(bad.payload, PlannerStatus)


# -- header vs key ------------------------------------------------------------------


def test_header_must_name_the_vehicle_of_the_key_ebrake_included():
    key = keys.EBRAKE.for_vehicle(V)
    theirs = EmergencyBrake(Header(vehicle="amr2", seq=0, stamp_ns=0), active=True)
    assert wire.header_mismatch(key, theirs) == (
        "EmergencyBrake.header.vehicle 'amr2' does not match the key's vehicle 'amr1'")
    with pytest.raises(msgspec.ValidationError, match="'amr2' does not match the key's vehicle 'amr1'"):
        wire.decode_for_key(key, schemas.encode(theirs), EmergencyBrake)
    ours = EmergencyBrake(H, active=True)
    assert wire.decode_for_key(key, schemas.encode(ours), EmergencyBrake) == ours


def test_messages_without_header_and_keys_outside_the_layout_have_nothing_to_compare():
    reply = MissionReply(ok=True, state="IDLE")
    assert wire.header_mismatch(keys.MISSION_COMMAND.for_vehicle(V), reply) == ""
    assert wire.header_mismatch("elsewhere/amr2/x", EmergencyBrake(H, active=True)) == ""


class Log:
    def __init__(self) -> None:
        self.records: list[tuple[str, str, dict]] = []

    def warning(self, event, **kw):
        self.records.append(("warning", event, kw))

    def exception(self, event, **kw):
        self.records.append(("exception", event, kw))


def test_deliver_drops_and_logs_a_rejected_payload_and_never_calls_back():
    log, got = Log(), []
    key = keys.PATH.for_vehicle(V)
    assert not wire.deliver(key, long_x_one_y(path()).payload, GlobalPath, got.append, log)
    assert not wire.deliver(key, b"{not json", GlobalPath, got.append, log)
    assert got == []
    (lvl, event, kw), _ = log.records
    assert (lvl, event, kw["key"], kw["schema"]) == ("warning", "message_dropped", key, "GlobalPath")
    assert "GlobalPath: arrays of one entry per point differ in length: x 100000, y 1" in kw["error"]
    assert wire.deliver(key, schemas.encode(path()), GlobalPath, got.append, log) and got == [path()]


def test_deliver_survives_a_handler_that_raises():
    log = Log()

    def handler(_msg):
        raise RuntimeError("bug")

    assert wire.deliver(keys.PATH.for_vehicle(V), schemas.encode(path()), GlobalPath, handler, log)
    assert log.records[0][:2] == ("exception", "handler_failed")
