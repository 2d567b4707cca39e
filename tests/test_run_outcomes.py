"""A run judged against its scenario's [expect] (mrowa/cluster/outcome.py,
docs/cluster.md "Run outcomes"): a fall, a halt or a broken bound is a problem, named
with its figure and its bound, and `mrowa run` exits 1."""

import json
import subprocess
import sys

import pytest
from hypothesis import given, settings, strategies as st

from mrowa import scenario
from mrowa.cluster import inprocess, outcome
from mrowa.cluster.options import RunOptions
from mrowa.errors import InputError

GROUND = """
[terrain]
cell_mm = 10.0
x_range_mm = [-600.0, 600.0]
y_range_mm = [-400.0, 1000.0]
base_depth_mm = 50.0
"""
# a 250 mm drop just ahead of the front feet (they stand at y = +110 mm)
CLIFF = """
[[terrain.features]]
kind = "step"
direction = "+y"
start_mm = 130.0
height_mm = -250.0
"""
WALK = "[[commands]]\nat_s = 0.2\nwalk_mm = {mm}\n"


def write(tmp_path, name, duration_s, *parts):
    path = tmp_path / f"{name}.toml"
    path.write_text(f'[scenario]\nname = "{name}"\nduration_s = {duration_s}\n' + "".join(parts))
    return str(path)


def mrowa_run(*args):
    p = subprocess.run([sys.executable, "-m", "mrowa", "run", "--json", "--no-progress", *args],
                       capture_output=True, text=True, timeout=600)
    return p.returncode, (json.loads(p.stdout) if p.stdout.strip() else None), p.stderr


def check(r, key):
    return next(c for c in r["expect"]["checks"] if c["key"] == key)


# -- whole runs -----------------------------------------------------------------------

def test_a_walk_off_a_250_mm_cliff_is_a_fall_a_problem_and_exit_1(tmp_path):
    """No [expect] table: a fall is a problem all the same. The in-process twin gives
    the same result (measured: the fall at t = 3.040 s, tilted 48°)."""
    sc = write(tmp_path, "cliff", 4.0, GROUND, CLIFF, WALK.format(mm=400.0))
    code, r, err = mrowa_run(sc)
    assert r is not None, err
    assert code == 1 and r["falls"] >= 1, (code, r["problems"])
    fell = [p for p in r["problems"] if p.startswith("the robot fell")]
    assert len(fell) == 1 and "at t = " in fell[0] and "0 allowed ([expect] falls)" in fell[0], r["problems"]
    assert "the robot fell" in err and "Traceback" not in err
    assert r["expect"]["stated"] is False and check(r, "falls")["met"] is False
    twin = inprocess.run(RunOptions(scenario_path=sc))
    assert twin["problems"] == r["problems"] and twin["expect"] == r["expect"]
    assert twin["digest"] == r["digest"]


EXPECT_SHORT = """
[expect]
falls = 0
halts = 0
min_distance_mm = {lo}
max_distance_mm = {hi}
min_heading_deg = -3.0
max_heading_deg = 3.0
min_margin_mm = 0.0
"""


def test_a_short_walk_that_meets_its_expect_exits_0(tmp_path):
    """60 mm on flat ground (measured 59.2 mm, heading +0.02°, least margin 27.0 mm)."""
    sc = write(tmp_path, "short", 3.0, GROUND, WALK.format(mm=60.0), EXPECT_SHORT.format(lo=40.0, hi=80.0))
    code, r, err = mrowa_run(sc)
    assert code == 0 and r["problems"] == [], (code, err[-1500:])
    assert r["expect"]["stated"] and r["expect"]["not_judged"] is None
    assert [c["key"] for c in r["expect"]["checks"]] == list(scenario.EXPECT_KEYS[:2]) + [
        "min_margin_mm", "min_distance_mm", "max_distance_mm", "min_heading_deg",
        "max_heading_deg"]
    assert all(c["met"] for c in r["expect"]["checks"]), r["expect"]
    assert check(r, "min_distance_mm")["value"] == pytest.approx(r["distance_m"] * 1000)


def test_a_broken_distance_bound_exits_1_naming_the_figure_and_the_bound(tmp_path):
    sc = write(tmp_path, "short", 3.0, GROUND, WALK.format(mm=60.0), EXPECT_SHORT.format(lo=500.0, hi=800.0))
    code, r, err = mrowa_run(sc)
    assert code == 1, err[-1500:]
    d_mm = r["distance_m"] * 1000
    assert r["problems"] == [f"the body walked {d_mm:.1f} mm (commanded 60.0 mm): below "
                             f"[expect] min_distance_mm = 500"], r["problems"]
    assert r["problems"][0] in err and "Traceback" not in err
    assert check(r, "min_distance_mm")["met"] is False and check(r, "max_distance_mm")["met"]


def test_a_run_cut_short_by_duration_is_not_held_to_the_whole_walks_bounds(tmp_path):
    """--duration 1 stops the 60 mm walk near its start: distance and heading are not
    judged (and the summary says so), falls and the margin are."""
    sc = write(tmp_path, "short", 3.0, GROUND, WALK.format(mm=60.0), EXPECT_SHORT.format(lo=40.0, hi=80.0))
    r = inprocess.run(RunOptions(scenario_path=sc, duration_s=1.0))
    assert r["problems"] == [], r["problems"]
    assert check(r, "min_distance_mm")["met"] is None and check(r, "falls")["met"] is True
    assert check(r, "min_margin_mm")["met"] is True
    assert "distance and heading not judged" in r["expect"]["not_judged"]


# -- the default scenario's statement -----------------------------------------------

def test_the_default_scenario_states_a_good_run_without_a_margin_bound():
    e = scenario.default().expect
    assert e.stated and e.falls == 0 and e.halts == 0
    assert e.min_distance_mm == 2200.0 and e.max_distance_mm == 2600.0
    assert (e.min_heading_deg, e.max_heading_deg) == (-20.0, 20.0)
    # the course dips to -6.0 mm today (docs/cluster.md): not bounded, an open item
    assert e.min_margin_mm is None


def test_a_scenario_without_expect_allows_no_fall_and_no_halt(tmp_path):
    e = scenario.load(write(tmp_path, "plain", 2.0, WALK.format(mm=30.0))).expect
    assert e == scenario.Expect() and not e.stated


# -- the table's parsing --------------------------------------------------------------

@pytest.mark.parametrize("body, key, says", [
    ("fallz = 0", "expect.fallz", "unknown key"),
    ("falls = -1", "expect.falls", "must be >= 0"),
    ("falls = 0.5", "expect.falls", "expected an integer"),
    ("halts = 2", "expect.halts", "must be <= 1"),
    ("min_distance_mm = 'far'", "expect.min_distance_mm", "expected a number"),
    ("min_distance_mm = nan", "expect.min_distance_mm", "finite"),
    ("min_heading_deg = 1e300", "expect.min_heading_deg", "must be <="),
    ("min_distance_mm = 300.0\nmax_distance_mm = 200.0", "expect.max_distance_mm",
     "below min_distance_mm"),
    ("min_heading_deg = 5.0\nmax_heading_deg = -5.0", "expect.max_heading_deg",
     "below min_heading_deg"),
])
def test_a_bad_expect_table_is_an_input_error_naming_the_key(tmp_path, body, key, says):
    path = write(tmp_path, "bad", 2.0, f"[expect]\n{body}\n")
    with pytest.raises(InputError) as e:
        scenario.load(path)
    msg = str(e.value)
    assert path in msg and f"key '{key}'" in msg and says in msg and "\n" not in msg, msg


def test_a_bad_expect_table_exits_2_before_anything_starts(tmp_path):
    path = write(tmp_path, "bad", 2.0, "[expect]\nhalts = 3\n")
    p = subprocess.run([sys.executable, "-m", "mrowa", "run", path, "--out",
                        str(tmp_path / "out")], capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and "expect.halts" in p.stderr and "Traceback" not in p.stderr
    assert len(p.stderr.strip().splitlines()) == 1


# -- the judgement itself -------------------------------------------------------------

def summary(distance_mm=100.0, heading=0.0, falls=0, margin=10.0):
    return {"falls": falls, "distance_m": distance_mm / 1000, "commanded_distance_m": 0.1,
            "heading_deg": heading, "min_stability_margin_mm": margin,
            "stability_ticks_below_zero": 3 if margin < 0 else 0, "stability_ticks": 100}


def test_each_problem_names_the_figure_and_the_bound():
    e = scenario.Expect(min_distance_mm=200.0, max_heading_deg=5.0, min_margin_mm=0.0,
                        stated=True)
    ev = outcome.Events(fall_ns=1_234_000_000, fall_why="its body plate touched the ground",
                        halt_ns=2_000_000_000, failed_leg=4)
    problems, _ = outcome.judge(e, summary(distance_mm=90.0, heading=7.5, falls=2, margin=-6.0), ev)
    assert problems == [
        "the robot fell 2 times, first at t = 1.234 s (its body plate touched the ground): "
        "2 falls, 0 allowed ([expect] falls)",
        "the master stopped the walk at t = 2.000 s: leg 4 failed its link; 1 halt, 0 allowed "
        "([expect] halts)",
        "the least static stability margin was -6.0 mm (below zero at 3 of 100 gait ticks): "
        "below [expect] min_margin_mm = 0",
        "the body walked 90.0 mm (commanded 100.0 mm): below [expect] min_distance_mm = 200",
        "the heading changed by +7.5°: above [expect] max_heading_deg = 5",
    ]


def test_a_scenario_may_allow_a_fall_and_a_halt():
    e = scenario.Expect(falls=1, halts=1, stated=True)
    ev = outcome.Events(fall_ns=1, fall_why="x", halt_ns=2, failed_leg=1)
    problems, out = outcome.judge(e, summary(falls=1), ev)
    assert problems == [] and all(c["met"] for c in out["checks"])


bound = st.one_of(st.none(), st.floats(-500, 500, allow_nan=False))


@settings(max_examples=300, deadline=None)
@given(lo_d=bound, hi_d=bound, lo_h=bound, hi_h=bound, margin_bound=bound,
       d=st.floats(0, 1000), h=st.floats(-400, 400), m=st.floats(-200, 200),
       falls=st.integers(0, 3), allowed=st.integers(0, 3), reached=st.booleans())
def test_a_problem_for_each_bound_broken_and_only_then(lo_d, hi_d, lo_h, hi_h, margin_bound,
                                                       d, h, m, falls, allowed, reached):
    e = scenario.Expect(falls=allowed, min_distance_mm=lo_d, max_distance_mm=hi_d,
                        min_heading_deg=lo_h, max_heading_deg=hi_h, min_margin_mm=margin_bound)
    ev = outcome.Events(fall_ns=5 if falls else None, fall_why="w", reached_end=reached,
                        cut_short="" if reached else "cut short")
    problems, out = outcome.judge(e, summary(d, h, falls, m), ev)
    broken = [c for c in out["checks"] if c["met"] is False]
    assert len(problems) == len(broken)
    for c in out["checks"]:
        if c["met"] is not None:
            lower = c["key"].startswith("min_")
            assert c["met"] == (c["value"] <= c["bound"] if c["key"] in ("falls", "halts") else
                                c["value"] >= c["bound"] if lower else c["value"] <= c["bound"])
    # the end-of-walk bounds wait for the walk's end; falls and the margin never do
    unjudged = {c["key"] for c in out["checks"] if c["met"] is None}
    assert unjudged <= {"min_distance_mm", "max_distance_mm", "min_heading_deg", "max_heading_deg"}
    assert bool(unjudged) == (not reached and any(b is not None for b in (lo_d, hi_d, lo_h, hi_h)))
    assert (out["not_judged"] is not None) == bool(unjudged)
