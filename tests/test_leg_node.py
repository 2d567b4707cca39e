"""The leg node on the stand: tracking, holding still, limits, a stalled joint, the
command interface's rejections, lockstep timing, determinism."""

import math

import numpy as np
import pytest

from mrowa import geometry
from mrowa.firmware import kinematics
from mrowa.firmware.leg.commands import (CommandRejected, CutDrives, HoldPosition, JointKeypoint,
                                         MoveFoot, MoveJoints, SetJointGains, SetTorque)
from mrowa.firmware.leg.config import LegFirmwareConfig
from mrowa.firmware.leg.encoder import COUNTS_PER_RAD
from mrowa.plant.bench import StandRun
from mrowa.plant.board import LegNode
from mrowa.plant.hbridge import HBridgeParams
from mrowa.plant.mechanics import LegMechanicalState

LEG = geometry.default().leg(1)
Q0 = kinematics.ik(LEG, LEG.neutral_foot_mm)
TRACK_BOUND_COUNTS = 12           # docs/leg-node.md: |seek - position| during a move


def peak_to_peak(tr, joint, last):
    p = [x[joint] for x in tr.position[-last:]]
    return max(p) - min(p)


@pytest.mark.parametrize("joint,dq,ms", [(0, 0.8, 400), (1, 0.3, 500), (1, -0.4, 200),
                                         (2, -0.5, 300)])
def test_tracks_a_hermite_move_then_holds_still(joint, dq, ms):
    run = StandRun(LEG, Q0)
    run.run(200)
    i0 = len(run.trace.t_ms)
    q = list(Q0)
    q[joint] += dq
    run.node.command(MoveJoints(tuple(q), ms))
    tr = run.run(ms + 1000)
    err = max(abs(tr.seek[i][joint] - tr.position[i][joint]) for i in range(i0, i0 + ms))
    assert err <= TRACK_BOUND_COUNTS
    for j in range(3):                                    # no limit cycle: <= 1 count
        assert peak_to_peak(tr, j, 500) <= 1
    final = abs(tr.position[-1][joint] - q[joint] * COUNTS_PER_RAD)
    assert final <= 8                                     # steady state within 0.7 deg
    assert not any(j.overcurrent for j in run.node.status().joints)


def test_foot_move_tracks_and_holds():
    run = StandRun(LEG, Q0)
    run.run(100)
    run.node.command(MoveFoot(130.0, 40.0, -80.0, 400))
    tr = run.run(1400)
    for j in range(3):
        assert max(abs(s[j] - p[j]) for s, p in zip(tr.seek, tr.position)) <= TRACK_BOUND_COUNTS
        assert peak_to_peak(tr, j, 500) <= 1
    foot = kinematics.fk(LEG, run.state.q_rad)
    assert np.allclose(foot, (130.0, 40.0, -80.0), atol=1.5)      # mm


def test_high_gain_reproduces_the_seeds_jitter_default_cures_it():
    """The seed: 'holding a position still jitters'. At 4x the default P gain the
    femur, shaken by the coxa's move, settles into a limit cycle of several counts;
    the default gains hold it dead still (docs/leg-node.md "Gains")."""
    def hold_after_move(kp):
        cfg = LegFirmwareConfig(gains=((kp, LegFirmwareConfig().gains[1][1], 1),) * 3, overcurrent_peak_a=5.0,
                                overcurrent_mean_a=5.0)
        run = StandRun(LEG, Q0, cfg)
        run.run(200)
        q = list(Q0)
        q[0] += 0.5
        run.node.command(MoveJoints(tuple(q), 400))
        tr = run.run(2000)
        return peak_to_peak(tr, 1, 1000)
    assert hold_after_move(4 * LegFirmwareConfig().gains[1][0]) >= 5
    assert hold_after_move(LegFirmwareConfig().gains[1][0]) == 0


def test_target_beyond_range_never_drives_outward_past_the_limit():
    hi = LEG.joint_ranges_rad[1][1]
    run = StandRun(LEG, Q0)
    res = run.node.command(MoveJoints((Q0[0], hi + math.radians(30), Q0[2]), 300))
    assert res.clamped == (False, True, False)
    tr = run.run(1200)
    fw = run.node.firmware
    top = fw.max_counts[1]
    # inertia may carry it a little past (the drive is already refused), never far
    assert max(p[1] for p in tr.position) <= top + 12         # 1 deg; the hard stop is 5 deg out
    for p, d in zip(tr.position, tr.drive):
        if p[1] >= top:
            assert d[1] <= 0                                   # no outward push at the limit
    assert run.node.status().joints[1].at_limit


def test_joint_started_past_its_limit_is_only_driven_back():
    lo = LEG.joint_ranges_rad[2][0]
    q0 = (Q0[0], Q0[1], lo - math.radians(3))                   # past the min, inside the stop
    run = StandRun(LEG, q0)
    tr = run.run(500)
    bottom = run.node.firmware.min_counts[2]
    for p, d in zip(tr.position, tr.drive):
        if p[2] <= bottom:
            assert d[2] >= 0
    assert tr.position[0][2] < bottom - 20
    assert tr.position[-1][2] >= bottom - 3                    # and brought back in


def test_stalled_joint_trips_overcurrent_and_never_exceeds_the_bound():
    run = StandRun(LEG, Q0)
    run.stand.lock_joint(2)
    run.run(50)
    q = list(Q0)
    q[1] += 0.5
    run.node.command(MoveJoints(tuple(q), 200))
    tr = run.run(800)
    peak = HBridgeParams().peak_current_a
    assert max(abs(c[1]) for c in tr.current) <= peak
    st = run.node.status().joints[1]
    assert st.overcurrent and not st.torque_on
    trip = next(i for i, d in enumerate(tr.drive) if i > 100 and d[1] == 0 and abs(tr.current[i][1]) < 1e-3)
    assert trip < 650          # tripped within ~0.5 s of stalling (the 0.5 s thermal filter)
    assert all(abs(c[1]) < 1e-9 for c in tr.current[trip + 5:])   # and the drive stays cut
    # re-enabling clears the trip and holds where the joint is
    run.node.command(SetTorque(True))
    assert not run.node.status().joints[1].overcurrent


def test_unreachable_foot_target_is_rejected_and_the_previous_stays():
    run = StandRun(LEG, Q0)
    run.node.command(MoveFoot(120.0, 0.0, -90.0, 300))
    before = [m.end_position for m in run.node.firmware.motion]
    with pytest.raises(kinematics.UnreachableError):
        run.node.command(MoveFoot(400.0, 0.0, 0.0, 300))
    with pytest.raises(kinematics.JointRangeError):
        run.node.command(MoveFoot(100.0, 0.0, 60.0, 300))       # reachable, q2 out of range
    with pytest.raises(CommandRejected, match="move_time_ms"):
        run.node.command(MoveFoot(100.0, 0.0, -100.0, -5))
    with pytest.raises(CommandRejected, match="z_mm"):
        run.node.command(MoveFoot(100.0, 0.0, float("nan"), 100))
    assert [m.end_position for m in run.node.firmware.motion] == before
    run.run(800)
    assert np.allclose(kinematics.fk(LEG, run.state.q_rad), (120.0, 0.0, -90.0), atol=1.5)


def test_hold_estop_gains_and_keypoints():
    run = StandRun(LEG, Q0)
    run.node.command(MoveJoints((Q0[0] + 0.8, Q0[1], Q0[2]), 400))
    run.run(150)
    run.node.command(HoldPosition())
    at = run.node.status().joints[0].q_rad
    run.run(300)
    assert abs(run.node.status().joints[0].q_rad - at) < math.radians(3)   # stopped short
    assert not run.node.status().joints[0].moving
    run.node.command(CutDrives())
    st = run.node.status()
    assert st.emergency_stop and not any(j.torque_on for j in st.joints)
    with pytest.raises(CommandRejected, match="emergency stop"):
        run.node.command(MoveJoints(Q0, 100))
    run.run(10)
    assert all(c == 0.0 for c in run.node.board.current_a)
    run.node.command(SetTorque(True))
    assert not run.node.status().emergency_stop
    with pytest.raises(CommandRejected, match="gains"):
        run.node.command(SetJointGains(1, -1, 0, 0))
    with pytest.raises(CommandRejected, match="joint"):
        run.node.command(SetJointGains(4, 1, 0, 0))
    run.node.command(SetJointGains(1, 4096, 1024, 2))
    assert run.node.firmware.pd[0].kp_q8 == 4096
    r = run.node.command(JointKeypoint(1, 200.0, Q0[0] + 0.2, 0.0, 0.5))
    assert r.queued
    r = run.node.command(JointKeypoint(1, 200.0, Q0[0] + 0.4, 0.5, 0.0))
    run.run(600)
    assert run.node.status().joints[0].q_rad == pytest.approx(Q0[0] + 0.4, abs=math.radians(1))


def test_quantum_and_tick_rate_are_independent():
    """A 2 ms quantum runs two 1 kHz interrupts; a 500 Hz loop one per 2 ms."""
    state = LegMechanicalState(np.array(Q0), np.zeros(3), False)
    node = LegNode(LEG, initial=state)
    node.advance(2_000_000, state)
    assert node.firmware.ticks == 2
    node.advance(2_500_000, state)
    assert node.firmware.ticks == 3
    slow = LegNode(LEG, LegFirmwareConfig(tick_hz=500), initial=state)
    slow.advance(10_000_000, state)
    assert slow.firmware.ticks == 5
    with pytest.raises(ValueError, match="t_end_ns"):
        node.advance(2_500_000, state)
    # a 500 Hz loop still tracks on the stand
    run = StandRun(LEG, Q0, LegFirmwareConfig(tick_hz=500), quantum_ns=2_000_000)
    run.node.command(MoveJoints((Q0[0] + 0.5, Q0[1], Q0[2]), 400))
    run.run(1000)
    assert abs(run.state.q_rad[0] - (Q0[0] + 0.5)) < math.radians(1)


def test_same_seed_same_run_other_seed_other_noise():
    def go(seed):
        run = StandRun(LEG, Q0, seed=seed)
        run.node.command(MoveFoot(110.0, 20.0, -95.0, 200))
        run.run(300)
        return run.trace.position, [run.node.firmware.atd[:] for _ in range(1)], run.state.q_rad.tolist()
    a, b = go(3), go(3)
    assert a == b
    c = go(4)
    assert c[1] != a[1] or c[0] != a[0]
