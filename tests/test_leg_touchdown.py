"""Protocol P5.3.2 on the pymunk stand: a foot that meets the ground early stops where it
landed; a standing foot is never pushed below its touchdown; lift-off ends the limit."""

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


def test_a_standing_foot_is_not_pushed_below_its_touchdown_and_lift_off_ends_it():
    run = landed(-130.0)
    fw = run.node.firmware
    touch = fw._touch_z_mm
    run.node.command(FootTarget(100.0, 5.0, -120.0, 200))        # accepted, but held up
    run.run(400)
    assert foot_z(fw.seek) == pytest.approx(touch, abs=0.3)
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
