"""tools/course_matrix.py: the default course over a matrix of starts and seeds."""

import json
import subprocess
import sys

import pytest

from mrowa.cluster import inprocess
from mrowa.cluster.options import RunOptions
from mrowa.tools import course_matrix


def run_tool(*args, **kw):
    return subprocess.run([sys.executable, "-m", "mrowa.tools.course_matrix", *args],
                          capture_output=True, text=True, timeout=600, **kw)


def test_a_row_is_the_run_it_names(tmp_path):
    out = tmp_path / "course.jsonl"
    p = run_tool("--start-mm", "0,15", "--seeds", "1", "--duration-s", "2", "--jobs", "2",
                 "--out", str(out), "--json")
    assert p.returncode == 0, p.stderr
    doc = json.loads(p.stdout)
    rows = {r["start_mm"]: r for r in doc["runs"]}
    assert set(rows) == {0.0, 15.0} and doc["failed"] == []
    # start 0 is the built-in default scenario: the same run, bit for bit
    assert rows[0.0]["digest"] == inprocess.run(RunOptions(duration_s=2.0, seed=1))["digest"]
    assert rows[15.0]["digest"] != rows[0.0]["digest"]          # another start, another run
    for r in rows.values():
        assert r["stability_ticks"] == pytest.approx(100, abs=1)   # 2 s of 50 Hz gait ticks
        assert r["stability_ticks_below_zero"] == 0 and r["falls"] == 0
        assert r["map_rmse_mm"] is None or r["map_rmse_mm"] >= 0.0    # the host's map, if any cell
    assert doc["summary"]["runs"] == 2 and doc["summary"]["climbed"] == 0
    # the results file makes a re-run resume: nothing is run again
    assert len(out.read_text().splitlines()) == 2
    again = run_tool("--start-mm", "0,15", "--duration-s", "2", "--out", str(out), "--json")
    assert again.returncode == 0 and json.loads(again.stdout)["runs"] == doc["runs"]
    assert len(out.read_text().splitlines()) == 2
    # the eight processes give the twin's row, digest and all; each row names its engine
    procs = run_tool("--start-mm", "15", "--duration-s", "2", "--engine", "cluster", "--json")
    assert procs.returncode == 0, procs.stderr
    row = json.loads(procs.stdout)["runs"][0]
    assert (row["engine"], rows[15.0]["engine"]) == ("cluster", "twin")
    assert {k: v for k, v in row.items() if k != "engine"} == \
        {k: v for k, v in rows[15.0].items() if k != "engine"}


@pytest.mark.parametrize("args, name", [
    (("--start-mm", "1,x"), "--start-mm"),
    (("--start-mm", "500"), "--start-mm"),
    (("--seeds", "-1"), "--seeds"),
    (("--seeds", "1,1"), "--seeds"),
    (("--start-mm", "5,5.0"), "--start-mm"),
    (("--duration-s", "0"), "--duration-s"),
    (("--jobs", "two"), "--jobs"),
    (("--coupling", "loose"), "--coupling"),
    (("--engine", "abacus"), "--engine"),
    (("--window-ms", "0"), "--window-ms"),
    (("--coupling", "tight", "--window-ms", "5"), "--window-ms"),
])
def test_bad_arguments_exit_2_naming_the_argument(args, name):
    p = run_tool(*args)
    assert p.returncode == 2 and name in p.stderr, p.stderr
    assert "Traceback" not in p.stderr


def test_an_unwritable_results_file_exits_2_naming_out(tmp_path):
    p = run_tool("--start-mm", "0", "--duration-s", "0.1", "--out", str(tmp_path))   # a directory
    assert p.returncode == 2 and "--out" in p.stderr and "Traceback" not in p.stderr, p.stderr


def test_summary_counts_what_the_rows_show():
    def rec(rise, falls, below, margin, heading, map_mm, dips=0):
        return {"status": "ok", "result": {"body_rise_mm": rise, "falls": falls,
                                           "stability_ticks_below_zero": below, "stability_dips": dips,
                                           "min_stability_margin_mm": margin, "heading_deg": heading,
                                           "map_rmse_mm": map_mm}}
    s = course_matrix.summarise([rec(126, 0, 0, 5.0, 1.0, 2.0), rec(40, 0, 12, -80.0, -30.0, None, 2),
                                 rec(125, 1, 3, -2.0, 2.0, 3.0, 3), {"status": "error"}])
    # the map's mean over the runs that walked a cell (a run that mapped nothing has none)
    assert s == {"runs": 3, "climbed": 2, "fell": 1, "margin_below_zero": 2, "ticks_below_zero": 15, "dips": 5,
                 "worst_margin_mm": -80.0, "worst_abs_heading_deg": 30.0, "mean_map_rmse_mm": 2.5}
    # a row kept from a results file written before runs counted their dips: not a count of 0
    old = rec(126, 0, 0, 5.0, 1.0, 2.0)
    del old["result"]["stability_dips"]
    assert course_matrix.summarise([old, rec(40, 0, 12, -80.0, -30.0, None, 2)])["dips"] is None
