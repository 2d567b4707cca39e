"""Long runs (marked slow): a leg stepping for 20 s without a trip or a drift, and the
benchmark producing its rows (its figures are not checked here: DESIGN keeps
performance in benchmarks, not in timed tests)."""

import math

import numpy as np
import pytest

from mrowa import geometry
from mrowa.firmware import kinematics
from mrowa.firmware.leg.commands import MoveFoot
from mrowa.plant.bench import StandRun
from mrowa.plant.stand import StandParams

LEG = geometry.default().leg(4)
FEET = [(100.0, 30.0, -80.0), (100.0, 30.0, -100.0), (100.0, -30.0, -100.0), (100.0, -30.0, -80.0)]


@pytest.mark.slow
def test_twenty_seconds_of_stepping_on_the_block():
    """Stance targets put the foot's bottom exactly on the block: the support spring
    presses it down (the switch closes), the PD holds the position without a fight.
    (Targets *below* the surface make the position loop push into a rigid block: a
    stall, which the overcurrent protection rightly trips within half a second.)"""
    run = StandRun(LEG, kinematics.ik(LEG, LEG.neutral_foot_mm),
                   stand=StandParams(ground_z_mm=-105.0), seed=11)
    contacts = 0
    for n in range(80):
        run.node.command(MoveFoot(*FEET[n % 4], 240))
        run.run(250)
        st = run.node.status()
        assert not any(j.overcurrent for j in st.joints), n
        contacts += st.foot_contact
        foot = kinematics.fk(LEG, run.state.q_rad)
        assert np.allclose(foot, FEET[n % 4], atol=2.0), (n, foot)
    assert 30 <= contacts <= 50          # down in half the stages, up in the others


@pytest.mark.slow
def test_benchmark_rows():
    from benchmarks import bench_leg
    rows = bench_leg.run()
    assert len(rows) == 5
    assert all(isinstance(v, float) and v > 0 and math.isfinite(v) for _, v, _, _ in rows)
