"""The master re-arms a leg whose joint tripped its overcurrent protection (central.py,
`CentralUnit._rearm`; docs/cluster.md "The master's firmware"): TORQUE_ENABLE, then
CLEAR_FAULTS, each in place of one foot target; a leg tripping again and again halts."""

from __future__ import annotations

import pytest

from mrowa.cluster.master_node import build
from mrowa.cluster.options import RunOptions
from mrowa.firmware.master.central import MasterState
from mrowa.firmware.protocol import commands as C
from mrowa.tools.coupling_study import FLAT_TERRAIN

F = C.Flag
S = 1_000_000_000
TICK = 20_000_000


def status(flags, command=C.Cmd.FOOT_TARGET) -> C.Status:
    return C.Status(seq=1, leg=2, command=int(command), result=C.Result.OK,
                    flags=F(flags), crc_errors=0, rejects=0, q_cdeg=(0, 0, 0))


@pytest.fixture
def unit():
    return build(RunOptions())


def test_a_tripped_leg_gets_torque_enable_then_clear_faults_then_targets_again(unit):
    on = F.TORQUE_ENABLED | F.FOOT_CONTACT
    unit.last_status[2] = status(on)
    assert unit._rearm(2, 10 * S) is None                      # nothing tripped: targets
    unit.last_status[2] = status(on | F.OVERCURRENT)
    assert isinstance(unit._rearm(2, 10 * S), C.TorqueEnable)
    # the answer read at the next tick is to the frame before TORQUE_ENABLE (P1.3): the
    # flag still set there is the same trip, whose latch CLEAR_FAULTS clears
    assert isinstance(unit._rearm(2, 10 * S + TICK), C.ClearFaults)
    # the answer to TORQUE_ENABLE still reads the latch: the leg gets its target back
    assert unit._rearm(2, 10 * S + 2 * TICK) is None
    unit.last_status[2] = status(on)                          # the answer to CLEAR_FAULTS
    assert unit._rearm(2, 10 * S + 3 * TICK) is None
    assert unit.rearms[2] == [10 * S] and all(not unit.rearms[k] for k in (1, 3, 4, 5, 6))
    assert unit.state != MasterState.HALTED


def rearm_sequence(unit, leg: int, t_ns: int) -> None:
    """The leg's answers read OVERCURRENT: TORQUE_ENABLE, CLEAR_FAULTS, then a target."""
    assert isinstance(unit._rearm(leg, t_ns), C.TorqueEnable)
    assert isinstance(unit._rearm(leg, t_ns + TICK), C.ClearFaults)
    assert unit._rearm(leg, t_ns + 2 * TICK) is None


def test_a_lost_clear_faults_is_sent_again_as_the_same_trip(unit):
    tripped = F.TORQUE_ENABLED | F.OVERCURRENT
    unit.last_status[2] = status(tripped)
    rearm_sequence(unit, 2, 10 * S)
    # the CLEAR_FAULTS frame was lost: the answer read is to the next foot target, the
    # latch still set. Re-armed again, the same trip: not a second one toward the halt
    unit.last_status[2] = status(tripped, C.Cmd.FOOT_TARGET)
    rearm_sequence(unit, 2, 10 * S + 3 * TICK)
    unit.last_status[2] = status(F.TORQUE_ENABLED, C.Cmd.CLEAR_FAULTS)
    assert unit._rearm(2, 10 * S + 6 * TICK) is None
    assert unit.rearms[2] == [10 * S]


def test_a_joint_tripping_again_once_its_clear_faults_is_answered_is_a_second_trip(unit):
    tripped = F.TORQUE_ENABLED | F.OVERCURRENT
    unit.last_status[2] = status(tripped)
    rearm_sequence(unit, 2, 10 * S)
    unit.last_status[2] = status(tripped, C.Cmd.CLEAR_FAULTS)    # answered, and latched again
    assert isinstance(unit._rearm(2, 10 * S + 3 * TICK), C.TorqueEnable)
    assert unit.rearms[2] == [10 * S, 10 * S + 3 * TICK]


def rearm_once(unit, leg: int, t_ns: int):
    unit.last_status[leg] = status(F.TORQUE_ENABLED | F.OVERCURRENT)
    first = unit._rearm(leg, t_ns)
    if isinstance(first, C.TorqueEnable):
        assert isinstance(unit._rearm(leg, t_ns + TICK), C.ClearFaults)
        assert unit._rearm(leg, t_ns + 2 * TICK) is None
    unit.last_status[leg] = status(F.TORQUE_ENABLED)
    assert unit._rearm(leg, t_ns + 3 * TICK) is None
    return first


def test_a_leg_tripping_a_fourth_time_within_ten_seconds_halts_the_walk_naming_it(unit):
    for k in range(3):                                        # three trips, 3 s apart
        assert isinstance(rearm_once(unit, 4, (1 + 3 * k) * S), C.TorqueEnable)
    assert unit.state != MasterState.HALTED
    unit.last_status[4] = status(F.TORQUE_ENABLED | F.OVERCURRENT)
    assert unit._rearm(4, 10 * S) is None                     # the fourth, 9 s after the first
    assert unit.state == MasterState.HALTED and unit.failed_leg == 4
    assert unit.halt_reason == "leg 4: overcurrent tripped 4 times within 10 s"


def test_trips_further_apart_than_the_window_are_each_re_armed(unit):
    for k in range(6):                                        # one every 4 s: at most 3 in 10 s
        assert isinstance(rearm_once(unit, 1, (1 + 4 * k) * S), C.TorqueEnable)
    assert unit.state != MasterState.HALTED and len(unit.rearms[1]) == 6


FLAT_WALK = ("[scenario]\nname = \"flat, 150 mm\"\nduration_s = 7.0\n" + FLAT_TERRAIN
             + "[[commands]]\nat_s = 0.2\nwalk_mm = 150.0\n")


def walk_with_trips(tmp_path, leg: int, joint: int, at_s: list[float]):
    """The flat walk in the in-process twin with `leg`'s `joint` (0-based) tripped by
    hand at each time of `at_s`: its protection latched as a real trip latches it, so
    the firmware cuts the drive at its next tick (firmware/leg/servo.py)."""
    from mrowa.cluster import inprocess
    sc = tmp_path / "flat.toml"
    sc.write_text(FLAT_WALK)
    unit = build(RunOptions(scenario_path=str(sc)))
    lp = inprocess.loop(RunOptions(scenario_path=str(sc)), unit=unit)
    process = lp.legs[leg].sock.on_advance.__self__      # the leg's LegProcess
    firmware = process.node.firmware
    due = sorted(int(t * S) for t in at_s)
    cut_seen = []
    physics = lp._physics

    def tripping(t0, t1):
        if due and t0 >= due[0]:
            due.pop(0)
            firmware.overcurrent[joint].tripped = True
        physics(t0, t1)
        if firmware.overcurrent[joint].tripped and not firmware.torque_on[joint]:
            cut_seen.append(t1)
    lp._physics = tripping
    return lp.run(), unit, firmware, cut_seen


def test_a_joint_tripped_on_the_walk_is_re_armed_and_the_walk_goes_on(tmp_path, capsys):
    r, unit, firmware, cut = walk_with_trips(tmp_path, leg=3, joint=1, at_s=[2.0])
    assert cut and cut[0] <= 2.02 * S                      # the firmware cut the femur
    # re-armed within three gait ticks of the trip: its answer is read a tick later
    assert len(unit.rearms[3]) == 1 and 2 * S < unit.rearms[3][0] <= 2 * S + 3 * TICK
    assert all(not t for k, t in unit.rearms.items() if k != 3)
    assert cut[-1] <= unit.rearms[3][0] + 2 * TICK         # the drive back on at TORQUE_ENABLE
    assert all(firmware.torque_on) and not firmware.overcurrent[1].tripped
    assert not unit.last_status[3].flags & F.OVERCURRENT   # and the latch cleared
    assert unit.state != MasterState.HALTED and r["problems"] == [] and r["falls"] == 0
    assert r["distance_m"] == pytest.approx(0.15, rel=0.1)
    assert r["faults_cleared"] == [0, 0, 1, 0, 0, 0]      # the summary counts it
    from mrowa.commands.run import print_summary
    # and `mrowa run` prints it (with the launcher's own timings, which the twin lacks)
    print_summary({**r, "wall_s": 1.0, "rtf": 1.0, "loop_rtf": 1.0, "startup_s": 1.0,
                   "sync_efficiency": 1.0})
    printed = capsys.readouterr().out.splitlines()
    assert "overcurrent trips re-armed by the master: leg 3 ×1" in printed, printed


def test_a_joint_that_trips_four_times_in_ten_seconds_halts_the_run_naming_its_leg(tmp_path):
    r, unit, _firmware, _cut = walk_with_trips(tmp_path, leg=5, joint=2, at_s=[1.5, 2.5, 3.5, 4.5])
    assert len(unit.rearms[5]) == 3
    assert unit.state == MasterState.HALTED and unit.failed_leg == 5
    assert unit.halt_reason == "leg 5: overcurrent tripped 4 times within 10 s"
    assert any("a joint of leg 5 kept tripping its overcurrent protection" in p
               for p in r["problems"]), r["problems"]
