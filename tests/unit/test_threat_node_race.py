"""A perception message that arrives while the threat node builds its tile: the cycle's assessment names the
perception its model state was observed into, so replay (which folds the recorded perception up to the seq an
assessment names) recomputes it bit for bit."""

from __future__ import annotations

from common.scenario import load_scenario
from common.schemas import Header, Obstacle, PerceivedObstacles, VehicleState
from services.threat import registry
from services.threat.node import ThreatNode


def _perceived(seq: int, x: float) -> PerceivedObstacles:
    ob = Obstacle(id="p", kind="pedestrian", x=x, y=0.3, radius_m=0.3, vx=-0.2)
    return PerceivedObstacles(header=Header(vehicle="v", seq=seq, stamp_ns=seq * 100_000_000), obstacles=[ob],
                              sensor_range_m=20.0)


def test_the_assessment_names_the_perception_its_tracks_came_from():
    model = registry.from_scenario("predictive", load_scenario("construction_pedestrian"))
    clock = {"ns": 0}
    node = ThreatNode("v", model, lambda _: None, clock=lambda: clock["ns"])
    state = VehicleState(header=Header(vehicle="v", seq=1, stamp_ns=0), x=0.0, y=0.0, psi=0.0, v=1.0, delta=0.0)
    for seq in range(1, 6):
        clock["ns"] = seq * 100_000_000
        node.on_obstacles(_perceived(seq, 8.0 - 0.1 * seq), state, 0.0)
    late = _perceived(6, 7.3)
    real_sdf = model.sdf

    def sdf_while_a_message_arrives(*args):
        tile = real_sdf(*args)
        node.on_obstacles(late, state, 0.0)  # what the perception callback does meanwhile
        return tile

    model.sdf = sdf_while_a_message_arrives
    try:
        clock["ns"] = 650_000_000
        out = node.cycle(state, 0.0)
    finally:
        del model.sdf
    assert out.sdf.obstacles_seq == 5 and out.assessment.obstacles_seq == 6
    # What replay does for that assessment: fold the perception up to its seq, resume, assess at its stamp.
    mstate = model.initial_state()
    for seq in range(1, 7):
        mstate = model.observe(mstate, late if seq == 6 else _perceived(seq, 8.0 - 0.1 * seq))
    result, _ = model.assess(model.resume(mstate, out.assessment.direction), state, list(late.obstacles),
                             out.assessment.header.stamp_ns)
    assert result.severity == out.assessment.severity and result.forward_distance_m == out.assessment.forward_distance_m
