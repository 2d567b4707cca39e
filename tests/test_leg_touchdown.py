"""Protocol P5.3.2 on the pymunk stand: a foot that meets the ground early stops where it
landed; a standing foot is pressed below its touchdown no faster than the sink rate;
lift-off ends the limit."""

import numpy as np
import pytest

from mrowa import geometry
from mrowa.firmware import kinematics
from mrowa.firmware.leg import servo
from mrowa.firmware.leg.commands import MoveFoot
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
    run.node.command(MoveFoot(100.0, 0.0, target_z_mm, ms))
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


def test_a_standing_foot_is_held_at_its_floor_and_lift_off_ends_it():
    run = landed(-130.0)
    fw = run.node.firmware
    touch = fw._touch_z_mm
    run.node.command(MoveFoot(100.0, 5.0, -120.0, 200))          # accepted, but held up
    run.run(400)
    assert fw._touch_z_mm == touch
    assert foot_z(fw.seek) == pytest.approx(touch, abs=0.3)
    assert np.allclose(kinematics.fk(LEG, [c / COUNTS_PER_RAD for c in fw.seek])[:2],
                       (100.0, 5.0), atol=0.3)
    run.node.command(MoveFoot(100.0, 0.0, -95.0, 300))           # lift off
    run.run(500)
    assert not run.node.status().foot_contact and fw._touch_z_mm is None
    assert foot_z(fw.seek) == pytest.approx(-95.0, abs=0.3)


def test_a_landing_aimed_at_the_ground_is_left_alone():
    run = landed(-104.0)                   # ends 1 mm above the block: no touchdown
    fw = run.node.firmware
    assert not run.node.status().foot_contact
    assert foot_z(fw.seek) == pytest.approx(-104.0, abs=0.3)


def _stream(run, z_of_k, n=20):
    for k in range(n):                                           # every 20 ms, 40 ms moves
        run.node.command(MoveFoot(100.0, 0.0, z_of_k(k), 40))
        run.run(20)


def test_a_stream_going_down_sinks_the_floor_at_the_sink_rate():
    """The master's stream as the body's lift asks it of a standing foot: each target
    0.3 mm lower than the last, 20 ms apart. The floor follows, 5 mm/s (0.1 mm a
    target): the first target is above the landing's, so it asks nothing."""
    run = landed(-130.0)
    fw = run.node.firmware
    touch = fw._touch_z_mm
    _stream(run, lambda k: touch - 0.3 * (k + 1))
    rate = servo.TOUCHDOWN_SINK_MM_PER_S * 1e-3
    assert fw._touch_z_mm == pytest.approx(touch - rate * 20 * 19, abs=1e-9)
    assert foot_z(fw.seek) == pytest.approx(fw._touch_z_mm, abs=0.3)
    st = run.node.status()            # the stand's block does not give (a body would rise)
    assert st.foot_contact and not any(j.overcurrent for j in st.joints)
    floor = fw._touch_z_mm
    run.node.command(MoveFoot(100.0, 0.0, floor + 2.0, 40))      # up: taken as sent
    run.run(100)
    assert foot_z(fw.seek) == pytest.approx(floor + 2.0, abs=0.3)


def test_a_target_that_stays_below_the_floor_does_not_press_the_foot_on():
    """A robot put down on uneven ground, its targets the plan's: a foot on higher ground
    stays where it landed (a floor that sank toward them would tip the body)."""
    run = landed(-130.0)
    fw = run.node.firmware
    touch = fw._touch_z_mm
    _stream(run, lambda k: touch - 15.0)
    assert fw._touch_z_mm == pytest.approx(touch - 0.0, abs=1e-9)
    assert foot_z(fw.seek) == pytest.approx(touch, abs=0.3)
