"""Protocol P5.3.2 on the pymunk stand: a foot that meets the ground early stops where it
landed; a standing foot is pressed below its touchdown no faster than the sink rate;
lift-off ends the limit."""

import numpy as np
import pytest

from mrowa import geometry
from mrowa.firmware import kinematics
from mrowa.firmware.leg import servo
from mrowa.firmware.leg.commands import FootTarget
from mrowa.firmware.leg.encoder import COUNTS_PER_RAD
from mrowa.plant.bench import StandRun
from mrowa.plant.stand import StandParams

LEG = geometry.default().leg(1)
Q0 = kinematics.ik(LEG, LEG.neutral_foot_mm)
GROUND_Z_MM = -110.0          # the stand's block: the switch closes with the foot at ~-105


def foot_z(counts) -> float:
    return float(kinematics.fk(LEG, [c / COUNTS_PER_RAD for c in counts])[2])


def landed(target_z_mm: float, ms: int = 300):
    run = StandRun(LEG, Q0, stand=StandParams(ground_z_mm=GROUND_Z_MM))
    run.run(100)
    run.node.command(FootTarget(100.0, 0.0, target_z_mm, ms))
    run.run(ms + 400)
    return run


def test_a_foot_that_meets_the_ground_early_stops_there():
    run = landed(-130.0)                   # aims 25 mm into the block
    fw = run.node.firmware
    touch = fw._touch_z_mm
    assert run.node.status().foot_contact and touch is not None
    assert -106.5 < touch < -104.0
    # the move in flight was cut short: the foot is held at the touchdown height
    assert foot_z(fw.seek) == pytest.approx(touch - servo.TOUCHDOWN_PRELOAD_MM, abs=0.3)
    assert foot_z(fw.position) == pytest.approx(touch, abs=1.0)
    assert not any(j.overcurrent for j in run.node.status().joints)


def test_without_the_stop_the_move_runs_on_into_the_ground(monkeypatch):
    """The test above fails with the old rule (later targets clamped, the move under way
    left to run on): the joints drive the foot on into the block until the overcurrent
    protection cuts them."""
    monkeypatch.setattr(servo.LegFirmware, "_stop_at_touchdown", lambda self: None)
    run = landed(-130.0)
    assert any(j.overcurrent for j in run.node.status().joints)


def test_a_standing_foot_sinks_no_faster_than_the_sink_rate_and_lift_off_ends_it():
    run = landed(-130.0)
    fw = run.node.firmware
    touch = fw._touch_z_mm
    run.node.command(FootTarget(100.0, 5.0, -120.0, 200))        # accepted, but held up:
    run.run(400)                                                 # 5 mm/s over its 200 ms
    sink = servo.TOUCHDOWN_SINK_MM_PER_S * 0.2
    assert sink == pytest.approx(1.0)
    assert foot_z(fw.seek) == pytest.approx(touch - sink, abs=0.3)
    assert np.allclose(kinematics.fk(LEG, [c / COUNTS_PER_RAD for c in fw.seek])[:2],
                       (100.0, 5.0), atol=0.3)
    run.node.command(FootTarget(100.0, 0.0, -95.0, 300))         # lift off
    run.run(500)
    assert not run.node.status().foot_contact and fw._touch_z_mm is None
    assert foot_z(fw.seek) == pytest.approx(-95.0, abs=0.3)


def test_a_landing_aimed_at_the_ground_is_left_alone():
    run = landed(-104.0)                   # ends 1 mm above the block: no touchdown
    fw = run.node.firmware
    assert not run.node.status().foot_contact
    assert foot_z(fw.seek) == pytest.approx(-104.0, abs=0.3)


def test_a_stream_of_targets_below_the_ground_sinks_the_foot_at_the_sink_rate():
    """The master's stream (a target every 20 ms, each a 40 ms move) asking 15 mm below
    the touchdown: the floor follows down 5 mm/s, as the body's lift asks of a standing
    foot (the first target's allowance is its whole move, 40 ms); a target above the
    floor is taken as sent."""
    run = landed(-130.0)
    fw = run.node.firmware
    touch = fw._touch_z_mm
    for _ in range(20):                                          # 0.4 s
        run.node.command(FootTarget(100.0, 0.0, touch - 15.0, 40))
        run.run(20)
    rate = servo.TOUCHDOWN_SINK_MM_PER_S * 1e-3
    assert fw._touch_z_mm == pytest.approx(touch - rate * (40 + 19 * 20), abs=1e-9)
    assert foot_z(fw.seek) == pytest.approx(fw._touch_z_mm, abs=0.3)
    # the stand's block does not give (a body would rise): pressed 2 mm, still standing
    st = run.node.status()
    assert st.foot_contact and not any(j.overcurrent for j in st.joints)
    floor = fw._touch_z_mm
    run.node.command(FootTarget(100.0, 0.0, floor + 2.0, 40))
    run.run(100)
    assert foot_z(fw.seek) == pytest.approx(floor + 2.0, abs=0.3)
