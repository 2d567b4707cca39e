"""The board's electronics: the L293D + motor circuit solved exactly, the current
sense amplifier and ATD, the encoder, the motor fit against the MG995 figures."""

import math

import pytest
from hypothesis import given, settings, strategies as st

from mrowa.firmware.leg.adc import CurrentSenseScale
from mrowa.plant import dyno
from mrowa.plant.board import BoardConfig, LegBoard
from mrowa.plant.hbridge import BridgeCircuit, HBridgeParams
from mrowa.plant.motor import KGCM_PER_NM, MotorParams
from mrowa.plant.sensors import (CurrentSense, CurrentSenseParams, EncoderParams, FootSwitch,
                                 seeded_rng)


def euler(circuit, i, u, enabled, e, t, n=200_000):
    """The same circuit by brute force: tiny explicit steps, for comparison."""
    dt = t / n
    q = 0.0
    m = MotorParams()
    L = m.l_h
    for _ in range(n):
        s = (i > 0) - (i < 0)
        if enabled:
            if s == 0:
                s = 1 if u - e > circuit.v0 else (-1 if u - e < -circuit.v0 else 0)
            di = 0.0 if s == 0 else (u - e - s * circuit.v0 - circuit.r_on * i) / L
        else:
            di = 0.0 if s == 0 else (-s * circuit.v_off - e - circuit.r_off * i) / L
        i_new = i + dt * di
        if s != 0 and (i_new > 0) != (i > 0) and i != 0 and not enabled:
            i_new = 0.0
        if enabled and s != 0 and i_new * i < 0 and abs(u - e) <= circuit.v0:
            i_new = 0.0
        i_new = max(-circuit.i_max, min(circuit.i_max, i_new))
        q += dt * (i + i_new) / 2
        i = i_new
    return i, q


@pytest.mark.parametrize("i0,u,enabled,e", [
    (0.0, 7.2, True, 0.0),        # start from rest: rises to the 1.2 A? no: 1.01 A
    (0.5, 2.0, True, 0.5),        # inside the drop: runs down to zero and stays
    (0.6, -7.2, True, 1.0),       # reversal: through zero to the other side, to the ceiling
    (0.8, 0.0, False, 0.3),       # disabled: decays through the diodes, stops at zero
    (-0.3, 4.0, True, -1.0),
])
def test_exact_solution_matches_brute_force(i0, u, enabled, e):
    c = BridgeCircuit(HBridgeParams(), MotorParams())
    i_x, q_x = c.solve(i0, u, enabled, e, 2e-3)
    i_e, q_e = euler(c, i0, u, enabled, e, 2e-3)
    assert i_x == pytest.approx(i_e, abs=2e-4)
    assert q_x == pytest.approx(q_e, abs=1e-6)


def test_drop_dead_zone_and_ceiling():
    c = BridgeCircuit(HBridgeParams(), MotorParams())
    assert c.solve(0.0, 1.7, True, 0.0, 0.01) == (0.0, 0.0)        # below the 1.8 V drop
    i, _ = c.solve(0.0, 30.0, True, 0.0, 0.01)
    assert i == 1.2                                                 # the 1.2 A ceiling
    i, _ = c.solve(1.0, 0.0, False, 0.0, 0.01)
    assert i == 0.0                                                 # coasts to nothing


def test_current_sense_zero_sign_and_clamp():
    p = CurrentSenseParams(noise_lsb=0.0)
    assert p.volts(0.0) == 2.5
    assert p.volts(0.5) == pytest.approx(3.5) and p.volts(-0.5) == pytest.approx(1.5)
    assert p.volts(5.0) == 5.0 and p.volts(-5.0) == 0.0            # the rails
    s = CurrentSense(p, seeded_rng(0, "t"))
    assert s.read(0.0) == 512
    assert s.read(0.3) > 512 > s.read(-0.3)                         # sign by direction
    assert s.read(10.0) == 1023 and s.read(-10.0) == 0


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**32), st.lists(st.floats(-1.5, 1.5), min_size=1, max_size=40))
def test_current_sense_noise_is_the_generators_gauss_draw_for_draw(seed, amps):
    """The ATD noise, drawn inline for speed, is random.Random.gauss(0, σ) exactly: the
    same readings, in order, as the amplifier with rng.gauss (and so the same runs)."""
    p = CurrentSenseParams()
    s = CurrentSense(p, seeded_rng(seed, "t"))
    rng = seeded_rng(seed, "t")
    k, per_v = p.gain_v_per_v * p.shunt_ohm, 1024 / p.vref_v
    for a in amps:
        v = min(max(p.zero_v + k * a, p.rail_low_v), p.rail_high_v) + rng.gauss(0.0, p.noise_lsb / per_v)
        assert s.read(a) == min(max(int(v * per_v), 0), 1023)


@settings(max_examples=300, deadline=None)
@given(st.floats(-3.2, 3.2))
def test_encoder_counts_are_the_angle_floored_onto_the_12_bit_turn(q):
    counts = EncoderParams().counts(q)
    assert counts == (math.floor(q * (4096 / (2.0 * math.pi))) + 2048) % 4096


@settings(max_examples=300, deadline=None)
@given(st.floats(-1.2, 1.2))
def test_current_sense_round_trip(amps):
    """counts -> amperes in the firmware gives back the current within one count."""
    s = CurrentSense(CurrentSenseParams(noise_lsb=0.0), seeded_rng(0, "t"))
    scale = CurrentSenseScale()
    back = scale.amps(s.read(amps))
    assert abs(back - amps) <= 0.5 / scale.counts_per_amp + 1e-12   # half a count: 1.2 mA


def test_board_current_sign_follows_direction():
    b = LegBoard(BoardConfig(current_sense=CurrentSenseParams(noise_lsb=0.0)))
    b.pwm_write(0, 255, True)
    b.pwm_write(1, 255, False)
    b.integrate(5_000_000)
    assert b.atd_read(0) > 512 + 300 and b.atd_read(1) < 512 - 300
    assert b.atd_read(2) == 512                                     # disabled: no current


def test_dead_time_on_direction_change():
    b = LegBoard()
    b.pwm_write(0, 255, True)
    b.integrate(5_000_000)
    b.pwm_write(0, 255, False)
    b.integrate(b.config.bridge.dead_time_ns)      # inside the dead time: coasting down
    assert 0.0 < b.current_a[0] < 0.75              # falling, not yet reversed
    b.integrate(5_000_000)
    assert b.current_a[0] < -0.9


def test_encoder_12_bit():
    e = EncoderParams()
    assert e.counts(0.0) == 2048
    assert e.counts(2 * math.pi / 4096 * 10.5) == 2058
    assert e.counts(-math.pi / 2) == 1024


def test_foot_switch_bounces_then_settles_deterministically():
    def reads(seed):
        f = FootSwitch(2_000_000, seeded_rng(seed, "leg1/footswitch"))
        f.set(True, 0)
        return [f.read(t * 100_000) for t in range(30)]
    a = reads(1)
    assert a == reads(1)                           # same seed, same chatter
    assert all(a[20:]) and not all(a[:20])         # chatters for 2 ms, then closed


def test_motor_fit_reproduces_the_listings_without_the_l293d():
    """The servo's own electronics drop little: with no bridge drop the fitted motor
    gives the MG995 listing figures (docs/leg-node.md "Motor fit")."""
    for vs, speed, torque_kgcm, stall_a in ((4.8, 0.20, 8.5, 1.2), (6.0, 0.16, 10.0, 1.5)):
        cfg = BoardConfig(bridge=HBridgeParams(supply_v=vs, drop_v=0.0, drop_ohm=0.0,
                                               peak_current_a=10.0))
        nl = dyno.no_load_test(cfg)
        st_ = dyno.stall_test(cfg)
        assert nl["speed_s_per_60deg"] == pytest.approx(speed, rel=0.05)
        assert nl["no_load_current_a"] == pytest.approx(0.17, rel=0.02)
        assert st_["stall_current_a"] == pytest.approx(stall_a, rel=0.01)
        assert st_["stall_torque_kgcm"] == pytest.approx(torque_kgcm, rel=0.11)


def test_motor_at_the_default_supply_through_the_l293d():
    nl = dyno.no_load_test()
    st_ = dyno.stall_test()
    assert nl["supply_v"] == 7.2
    # the 1.8 V + 1.33 Ω drop: the motor sees ~5.2 V running free, ~4.1 V stalled
    assert nl["speed_s_per_60deg"] == pytest.approx(0.189, abs=0.003)
    assert st_["stall_current_a"] == pytest.approx(1.013, abs=0.005)
    assert st_["stall_torque_kgcm"] == pytest.approx(6.99, abs=0.05)
    assert st_["stall_current_a"] <= HBridgeParams().peak_current_a
    # at 12 V the part's peak rating caps the stall current and so the torque
    hi = dyno.stall_test(BoardConfig(bridge=HBridgeParams(supply_v=12.0)))
    assert hi["stall_current_a"] == 1.2
    assert hi["stall_torque_nm"] == pytest.approx(0.813 * 1.2 - 0.138)
    assert KGCM_PER_NM == pytest.approx(10.197, abs=1e-3)


@settings(max_examples=300, deadline=None)
@given(i0=st.floats(-1.2, 1.2), u=st.floats(-7.2, 7.2), e=st.floats(-5.0, 5.0),
       enabled=st.booleans(), t1=st.floats(1e-6, 2e-3), t2=st.floats(1e-6, 2e-3))
def test_exact_solution_composes(i0, u, e, enabled, t1, t2):
    """Solving t1 then t2 from where it ended equals solving t1 + t2 at once (what an
    exact solution must do), and the current never leaves the bridge's ceiling."""
    c = BridgeCircuit(HBridgeParams(), MotorParams())
    ia, qa = c.solve(i0, u, enabled, e, t1)
    ib, qb = c.solve(ia, u, enabled, e, t2)
    i_all, q_all = c.solve(i0, u, enabled, e, t1 + t2)
    assert ib == pytest.approx(i_all, abs=1e-9)
    assert qa + qb == pytest.approx(q_all, abs=1e-12)
    assert abs(i_all) <= c.i_max + 1e-12
    assert abs(q_all) <= c.i_max * (t1 + t2) + 1e-12
