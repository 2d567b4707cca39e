"""The Hermite curve and the keypoint queue (firmware/leg/curve.py, motion.py)."""

import pytest
from hypothesis import given, settings, strategies as st

from mrowa.firmware.leg.curve import Curve
from mrowa.firmware.leg.motion import QUEUE_USABLE, Keypoint, MotionQueue


def test_hand_computed_values():
    # p0=0, v0=0, p1=100, v1=0 over 10 ms: p(s) = 100(3s² - 2s³), v = 100·6s(1-s)/10
    c = Curve(0.0, 0.0, 0.0, 10.0, 100.0, 0.0)
    assert c.at(5.0) == pytest.approx((50.0, 15.0))          # top speed mid-way: 1.5·Δp/T
    assert c.at(2.5) == pytest.approx((15.625, 11.25))       # 100(3/16 - 2/64); 60·.25·.75
    # with end velocities: p0=10, v0=2, p1=30, v1=-1, T=4, at s=0.5:
    # h00=.5 h10=.125 h01=.5 h11=-.125 -> 5 + .125·8 + 15 - .125·(-4) = 21.5
    c = Curve(1.0, 10.0, 2.0, 5.0, 30.0, -1.0)
    p, v = c.at(3.0)
    assert p == pytest.approx(21.5)
    # v = (h00' p0 + h10' T v0 + h01' p1 + h11' T v1)/T at s=.5: (-1.5·10 - .25·8 + 1.5·30 - .25·-4)/4
    assert v == pytest.approx((-15.0 - 2.0 + 45.0 + 1.0) / 4.0)


def test_end_conditions_exact_and_hold_outside():
    c = Curve(2.0, -7.0, 3.0, 12.0, 40.0, -2.0)
    assert c.at(2.0) == (-7.0, 3.0)
    assert c.at(12.0) == (40.0, -2.0)
    assert c.at(1.0) == (-7.0, 0.0)          # before: hold the start, still
    assert c.at(100.0) == (40.0, 0.0)        # after: hold the end, still


@settings(max_examples=200, deadline=None)
@given(p0=st.floats(-2000, 2000), p1=st.floats(-2000, 2000), v0=st.floats(-20, 20),
       v1=st.floats(-20, 20), d=st.floats(1.0, 5000.0))
def test_end_conditions_any_segment(p0, p1, v0, v1, d):
    c = Curve(0.0, p0, v0, d, p1, v1)
    eps = d * 1e-7
    pa, va = c.at(eps)
    pb, vb = c.at(d - eps)
    tol = 1e-4 * (1 + abs(p0) + abs(p1) + d * (abs(v0) + abs(v1)))
    assert pa == pytest.approx(p0, abs=tol) and pb == pytest.approx(p1, abs=tol)
    assert va == pytest.approx(v0, abs=1e-3 * (1 + abs(p1 - p0) / d + abs(v0) + abs(v1)))
    assert vb == pytest.approx(v1, abs=1e-3 * (1 + abs(p1 - p0) / d + abs(v0) + abs(v1)))


def test_velocity_continuous_across_keypoints():
    m = MotionQueue(0.0)
    assert m.append(Keypoint(10.0, 100.0, 5.0, 5.0))     # through 100 at 5 counts/ms
    assert m.append(Keypoint(20.0, 150.0, 0.0, 0.0))
    samples = [m.next(0.125) for _ in range(320)]        # 40 ms, exact binary steps
    # the keypoint at t = 10 ms: position 100, velocity 5 exactly, and from both sides
    assert samples[79] == (100.0, 5.0)
    left, right = samples[78], samples[80]
    assert abs(left[1] - 5.0) < 0.8 and abs(right[1] - 5.0) < 0.8
    assert (m.curve.p0, m.curve.v0) == (100.0, 5.0)     # the second segment leaves at 5
    # no velocity jump anywhere: consecutive samples differ by a bounded acceleration
    # (the largest here is 6·Δp/T² ≈ 6 counts/ms², 0.75 per 0.125 ms step)
    for (_, va), (_, vb) in zip(samples, samples[1:]):
        assert abs(vb - va) < 0.8
    assert samples[239] == (150.0, 0.0)                 # the end, exactly, at 30 ms
    assert samples[-1] == (150.0, 0.0) and not m.moving  # and held


def test_queue_holds_seven():
    m = MotionQueue(0.0)
    assert all(m.append(Keypoint(1.0, float(i), 0.0, 0.0)) for i in range(QUEUE_USABLE))
    assert QUEUE_USABLE == 7
    assert not m.append(Keypoint(1.0, 99.0, 0.0, 0.0))  # full: refused, nothing changed
    assert m.end_position == 6.0


def test_move_to_starts_from_the_current_seek_smoothly():
    m = MotionQueue(0.0)
    m.move_to(100.0, 10.0)
    for _ in range(5):
        p, v = m.next(1.0)
    m.move_to(0.0, 10.0)               # reverse mid-way: starts at the seek's p and v
    p2, v2 = m.next(0.0)
    assert (p2, v2) == (p, v)
    with pytest.raises(ValueError):
        m.move_to(1.0, 0.0)


def test_soft_start_and_stop():
    m = MotionQueue(0.0)
    m.move_to(1000.0, 100.0)
    vs = [m.next(1.0)[1] for _ in range(100)]
    assert vs[0] < 0.1 * max(vs) and vs[-2] < 0.1 * max(vs)
    assert max(vs) == pytest.approx(15.0, rel=1e-3)     # 1.5 × mean speed, mid-way
    assert vs.index(max(vs)) in (48, 49, 50)
