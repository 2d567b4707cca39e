"""Outside leg nodes in a full run (`mrowa run --leg-node N=COMMAND`, docs/cluster.md):
the built-in leg through that path gives the plain run bit for bit; a leg that is not
the package's (tests/data/minimal_leg.py, the standard library only) takes part in a
walk with the rest built-in; nothing is left in the temporary folder."""

import json
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

WALK = """
[scenario]
name = "walk"
duration_s = 5.0
[[commands]]
at_s = 0.2
walk_mm = 120.0
"""
BUILT_IN = (f"{shlex.quote(sys.executable)} -m mrowa.cluster.leg_node "
            "--config {config} --socket {socket} --leg {leg}")
MINIMAL = f"{shlex.quote(sys.executable)} {Path(__file__).parent / 'data' / 'minimal_leg.py'} " \
          "--socket {socket} --leg {leg}"


def run(tmp_path, *args):
    sc = tmp_path / "walk.toml"
    sc.write_text(WALK)
    # the run's TMPDIR, the test's own: short, for a UNIX socket's path (108 bytes)
    tmp = Path(tempfile.mkdtemp(prefix="mrowa-test-"))
    try:
        p = subprocess.run([sys.executable, "-m", "mrowa", "run", str(sc), "--json", *args],
                           capture_output=True, text=True, timeout=600,
                           env=dict(os.environ, TMPDIR=str(tmp)))
        assert list(tmp.iterdir()) == []         # the socket's name went once it connected
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return p.returncode, (json.loads(p.stdout) if p.stdout.strip() else None), p.stderr


def test_a_temporary_folder_too_long_for_a_socket_exits_2_naming_it(tmp_path):
    deep = tmp_path / ("d" * 100)
    deep.mkdir()
    p = subprocess.run([sys.executable, "-m", "mrowa", "run", "--leg-node", f"3={BUILT_IN}"],
                       capture_output=True, text=True, timeout=600, cwd=tmp_path,
                       env=dict(os.environ, TMPDIR=str(deep)))
    assert p.returncode == 2 and "TMPDIR" in p.stderr and "--leg-node" in p.stderr, p.stderr
    assert list(deep.iterdir()) == []


def test_the_built_in_leg_through_leg_node_is_the_plain_run_bit_for_bit(tmp_path):
    # 2 s: standing, then walking, is enough for a digest to tell (the walk of 5 s
    # is the minimal leg's, below, which needs the distance)
    code, plain, err = run(tmp_path, "--duration", "2")
    assert code == 0, err[-1500:]
    code, outside, err = run(tmp_path, "--duration", "2", "--leg-node", f"3={BUILT_IN}")
    assert code == 0, err[-1500:]
    assert outside["digest"] == plain["digest"]
    assert outside["falls"] == 0 and outside["problems"] == []


def test_a_minimal_outside_leg_walks_with_the_rest_built_in(tmp_path):
    code, r, err = run(tmp_path, "--leg-node", f"3={MINIMAL}")
    assert code == 0, err[-1500:]
    assert r["falls"] == 0 and r["problems"] == [] and r["dead_legs"] == []
    leg3 = r["ledger"]["legs"][2]
    assert leg3["mosi"]["clean_accepted"] > 100      # it took the master's frames ...
    assert leg3["miso"]["clean_accepted"] > 100      # ... and the master its status frames
    assert r["distance_m"] > 0.06                     # five legs walk, the sixth holds
    assert [(n["name"], n["exit"]) for n in r["nodes"]][-1] == ("spawner", 0)
    assert [n["exit"] for n in r["nodes"]] == [0] * 9    # the eight and the spawner


@pytest.mark.parametrize("value, says", [
    ("7=python3 x.py", "leg 1..6"), ("3=", "N=COMMAND"), ("three=x", "N=COMMAND"),
    ("3=/nonexistent/leg-node --leg {leg}", "no program"), ("3='unclosed", "--leg-node"),
])
def test_a_bad_leg_node_exits_2_naming_it(tmp_path, value, says):
    p = subprocess.run([sys.executable, "-m", "mrowa", "run", "--leg-node", value],
                       capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert p.returncode == 2, p.stderr
    assert "--leg-node" in p.stderr and says in p.stderr, p.stderr
    assert len(p.stderr.strip().splitlines()) == 1 and "Traceback" not in p.stderr


def test_a_leg_given_twice_exits_2(tmp_path):
    p = subprocess.run([sys.executable, "-m", "mrowa", "run", "--leg-node", f"3={BUILT_IN}",
                        "--leg-node", f"3={BUILT_IN}"], capture_output=True, text=True,
                       timeout=600, cwd=tmp_path)
    assert p.returncode == 2 and "leg 3 given twice" in p.stderr, p.stderr
