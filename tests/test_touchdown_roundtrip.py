"""tools/touchdown_roundtrip.py: watching the touchdowns leaves the run as it is, the clean
flat start sends every landed foot back within a millimetre of where it stands, and a
correction that differs from the estimate shows as the tilt times the foot's reach."""

import math

import pytest

from mrowa.cluster import inprocess
from mrowa.cluster.master_node import build
from mrowa.cluster.options import RunOptions
from mrowa.tools import touchdown_roundtrip as rt


def test_watching_leaves_the_run_bit_for_bit_and_the_flat_start_round_trips_within_1_mm():
    opts = RunOptions(duration_s=4.0)          # the first six landings, from 2.4 s
    rows, run = rt.trace(opts)
    assert run["digest"] == inprocess.run(RunOptions(duration_s=4.0))["digest"]
    assert len(rows) >= 6 and {r["leg"] for r in rows} == set(range(1, 7)), rows
    total = rt.summarise(rows)
    assert total["touchdowns"] == len(rows) and total["max_abs_mm"] < 1.0, total


def test_a_correction_apart_from_the_estimate_sends_the_feet_off_by_its_tilt():
    """The estimate's turn taken away and the correction held at 2° of pitch (about the
    body's x axis): a front foot is sent off one way and a rear one the other, by ~2°
    times its reach along y (~85–135 mm from the body's origin: 3–5 mm); the middle
    feet, near the axis, move under 1.5 mm."""
    opts = RunOptions(duration_s=3.0)
    unit = build(opts)
    unit.footholds.to_plan = lambda geom, p: p
    unit.levelling.update = lambda *a, **k: None
    unit.levelling.pitch_rad = math.radians(2.0)
    rows, _ = rt.trace(opts, unit)
    assert rows
    for r in rows:
        off = r["sent_minus_stood_mm"]
        if r["leg"] in (2, 5):                  # the middle legs, at y = 0
            assert abs(off) < 1.5, r
            continue
        assert 2.0 < abs(off) < 8.0, r
        if r["leg"] in (1, 4):                  # the front legs (+y)
            front = off
        else:                                   # the rear legs
            rear = off
    assert front * rear < 0, (front, rear)
    assert rt.main(["--start-mm", "5", "nosuch.toml"]) == 2
    for bad in (["--ber", "5"], ["--seed", "x"], ["--start-mm", "nan"]):
        with pytest.raises(SystemExit) as e:
            rt.main(bad)
        assert e.value.code == 2, bad
