"""The master's footholds (firmware/master/footholds.py): where a lowering foot expects
its ground — on the plane the standing feet fit (a ramp), not at a step's edge."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrowa import geometry
from mrowa.firmware import kinematics
from mrowa.firmware.master import walk
from mrowa.firmware.master.footholds import Footholds
from mrowa.firmware.protocol import commands as C

LEGS = geometry.default().legs
NEUTRAL = np.array([100.0, 0.0, -100.0])
ON, OFF = C.Flag.FOOT_CONTACT, C.Flag(0)


def status(leg, flags):
    q = np.degrees(kinematics.ik(LEGS[leg - 1], NEUTRAL))
    return C.Status(0, leg, int(C.Cmd.FOOT_TARGET), C.Result.OK, flags, 0, 0,
                    tuple(int(round(v * 100)) for v in q))


def at_robot(leg):
    return kinematics.leg_to_robot(LEGS[leg - 1], NEUTRAL)[:2]


def standing(ground, lowering_leg, floor=0.0):
    """Five feet standing at the neutral point on `ground(x, y)` (mm, O_R), the sixth
    about to lower onto the neutral point, its last foothold at `floor`."""
    fh = Footholds(list(LEGS))
    for leg in range(1, 7):
        fh.on_status(leg, status(leg, OFF if leg == lowering_leg else ON))
        fh.offset_mm[leg - 1] = floor if leg == lowering_leg else ground(*at_robot(leg))
    seg = walk._Segment(0, 100_000_000, NEUTRAL + (0, 0, 30.0), NEUTRAL.copy(), phase=3, from_phase=1)
    assert seg.lowering
    fh.adjust(lowering_leg, NEUTRAL, seg, 0.0, 0)
    return fh


@settings(max_examples=40, deadline=None)
@given(leg=st.integers(1, 6), slope_deg=st.floats(0.0, 12.0), lateral=st.floats(-0.05, 0.05),
       base=st.floats(-20.0, 60.0))
def test_on_a_ramp_the_lowering_expects_the_plane_2_mm_below(leg, slope_deg, lateral, base):
    def ramp(x, y):
        return base + math.tan(math.radians(slope_deg)) * y + lateral * x
    fh = standing(ramp, leg, floor=base - 5.0)
    want = ramp(*at_robot(leg)) - fh.predict_margin_mm
    got = fh.offset_mm[leg - 1]
    if want > base - 5.0:                       # only ever raised, and at most 15 mm
        assert got == pytest.approx(min(want, base - 5.0 + fh.predict_max_mm), abs=0.01)  # q in 0.01°
    else:
        assert got == base - 5.0


def test_a_steps_edge_under_the_standing_feet_is_not_a_plane():
    """Front feet up a 20 mm step, the rest below: no plane within 2 mm, so the lowering
    foot keeps its last foothold (a plane through a step would put it mid-height)."""
    def step(x, y):
        return 20.0 if y > 50.0 else 0.0
    fh = standing(step, 2, floor=0.0)
    assert fh.offset_mm[1] == 0.0


def test_three_standing_feet_are_no_evidence():
    def ramp(x, y):
        return 0.2 * y
    fh = Footholds(list(LEGS))
    for leg in range(1, 7):
        fh.on_status(leg, status(leg, ON if leg in (1, 3, 5) else OFF))
        fh.offset_mm[leg - 1] = ramp(*at_robot(leg)) if leg in (1, 3, 5) else 0.0
    seg = walk._Segment(0, 100_000_000, NEUTRAL + (0, 0, 30.0), NEUTRAL.copy(), phase=3, from_phase=1)
    fh.adjust(4, NEUTRAL, seg, 0.0, 0)
    assert fh.offset_mm[3] == 0.0


def test_the_expectation_is_set_once_per_lowering():
    """It is set as the lowering starts; the ticks of the same lowering leave it."""
    def ramp(x, y):
        return 0.1 * y
    fh = standing(ramp, 1)
    first = fh.offset_mm[0]
    fh.offset_mm[2] += 10.0                      # a standing foot's foothold moves
    seg = fh._lowering[0]
    fh.adjust(1, NEUTRAL, seg, 0.5, 50_000_000)
    assert fh.offset_mm[0] == first


def _takes(leg, p):
    try:
        kinematics.ik(LEGS[leg - 1], p)
        return True
    except kinematics.KinematicsError:
        return False


@settings(max_examples=60, deadline=None)
@given(st.floats(-80.0, 150.0), st.floats(-150.0, 150.0), st.floats(-150.0, 100.0),
       st.integers(1, 6))
def test_a_target_pulled_back_is_one_the_leg_takes_as_the_frame_carries_it(dx, dy, dz, leg):
    """Pulled back from beyond the reach, the target is inside it after rounding to the
    frame's 0.1 mm (the leg's own check, P4.7): found within a hair of the edge, the
    unrounded point could round to beyond it, and the leg reject it as UNREACHABLE."""
    fh = Footholds(LEGS)
    far = NEUTRAL + np.array([dx, dy, dz])
    out = fh.reachable(leg, far, NEUTRAL)
    assert _takes(leg, C.foot_mm_as_sent(out))
    assert np.allclose(out, C.foot_mm_as_sent(out))          # and it is what is sent


def test_the_edge_found_without_rounding_can_round_to_beyond_it():
    """Why: the bisection on unrounded points stops within 0.01 mm of the edge, and at
    some edges the 0.1 mm rounding lands outside (found on the default course's ramp)."""
    outside = 0
    for dx in np.linspace(-80.0, 150.0, 6):
        for dy in np.linspace(-150.0, 150.0, 5):
            for dz in np.linspace(-150.0, 100.0, 5):
                far = NEUTRAL + np.array([dx, dy, dz])
                if _takes(1, far):
                    continue
                lo, hi = 0.0, 1.0
                for _ in range(12):
                    mid = 0.5 * (lo + hi)
                    if _takes(1, NEUTRAL + (far - NEUTRAL) * mid):
                        lo = mid
                    else:
                        hi = mid
                outside += not _takes(1, C.foot_mm_as_sent(NEUTRAL + (far - NEUTRAL) * lo))
    assert outside > 0
