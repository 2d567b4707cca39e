"""`mrowa experiment cluster`: the point, the GE scenario, the summary (with a fake
`mrowa run`), and one tiny real sweep once the cluster's `mrowa run` exists."""

import functools
import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from mrowa.errors import InputError
from mrowa.tools.experiments import cluster_experiment as ke
from mrowa.tools.experiments import sweep


def fake_run(argv, seen=None):
    """What issue 5's `mrowa run --json` documents, made up from the arguments."""
    a = dict(zip(argv[::1], argv[1::1]))
    crc, seed = a["--crc"], int(a["--seed"])
    ber = float(a.get("--ber", 0.0))
    if seen is not None:
        scen = [x for x in argv[4:5] if x.endswith(".toml")]
        seen.append((argv, Path(scen[0]).read_text() if scen else None))
    esc = 0 if crc != "none" else int(1000 * ber) + seed
    leg = {"clean_accepted": 100, "clean_rejected": 0, "corrupted_rejected": 5,
           "corrupted_accepted": esc}
    return {"sim_s": 2.0, "wall_s": 1.0, "rtf": 2.0, "distance_m": 0.5 - esc * 1e-3,
            "heading_deg": 0.0, "falls": int(esc > 3), "min_stability_margin_mm": 30.0 - esc,
            "ledger": {"legs": [{"leg": i, "mosi": leg, "miso": leg} for i in range(1, 7)],
                       "totals": {}},
            "digest": f"{crc}-{seed}", "corrupted_commands_applied": esc,
            "max_foot_error_mm": 1.0 + esc}


def test_argv_follows_the_documented_interface():
    argv = ke.mrowa_run_argv({"crc": "CRC-16/EN-13757", "seed": 4, "duration": 5,
                              "channel": "bsc", "ber": 1e-3}, "scen.toml")
    assert argv[1:] == ["-m", "mrowa", "run", "scen.toml", "--seed", "4", "--crc",
                        "CRC-16/EN-13757", "--duration", "5.0", "--json", "--no-progress",
                        "--ber", "0.001"]


def test_point_and_summary(tmp_path):
    p = {"crc": "none", "seed": 2, "duration": 1.0, "channel": "bsc", "ber": 1e-2,
         "scenario": None}
    row = ke.cluster_point(p, runner=fake_run)
    assert row["corrupted_accepted"] == 12 * 12 and row["frames"] == 12 * (105 + 12)
    assert row["corrupted_commands_applied"] == 12 and row["falls"] == 1
    pts = ke.make_points(["CRC-16/EN-13757", "none"], [1e-3, 1e-2], [1, 2], 1.0, None, None)
    assert len(pts) == 8
    rep = sweep.run_sweep(functools.partial(ke.cluster_point, runner=fake_run), pts, jobs=1)
    summ = ke.summary([r["result"] for r in rep.records])
    by = {(s["crc"], s["ber"]): s for s in summ}
    assert by[("CRC-16/EN-13757", 1e-2)]["corrupted_accepted"] == 0
    assert by[("none", 1e-2)]["corrupted_accepted"] == 12 * (11 + 12)
    assert by[("none", 1e-2)]["falls"] == 2
    ke.plot(summ, str(tmp_path / "c.png"))
    assert (tmp_path / "c.png").read_bytes()[:4] == b"\x89PNG"


def test_ge_point_writes_a_scenario_with_the_fault(tmp_path):
    base = tmp_path / "base.toml"
    base.write_text('[bus]\ncrc = "CRC-16/EN-13757"\n')
    ge = {"p_good_to_bad": 1e-3, "p_bad_to_good": 0.1, "ber_good": 0.0, "ber_bad": 0.3}
    seen = []
    ke.cluster_point({"crc": "none", "seed": 1, "duration": 1.0, "channel": "ge", "ge": ge,
                      "scenario": str(base)}, runner=functools.partial(fake_run, seen=seen))
    argv, text = seen[0]
    assert "--ber" not in argv
    doc = tomllib.loads(text)
    assert doc["bus"]["crc"] == "CRC-16/EN-13757"
    assert doc["bus"]["faults"] == [{"kind": "gilbert_elliott", "name": "experiment.ge", **ge}]
    assert not Path(argv[4]).exists()                   # the temporary file is removed
    base.write_text('[[bus.faults]]\nkind = "ber"\nber = 0.1\n')
    with pytest.raises(InputError, match="already has"):
        ke.ge_scenario_text(str(base), ge)


def test_a_point_is_the_same_run_on_the_twin_and_on_the_eight_processes(tmp_path):
    """--engine twin (the default) and --engine cluster: the same point, the same digest
    and the same figures; each row names its engine. With faults on the wire (BER 1e-3)
    so the digest covers corrupted frames too, and a Gilbert–Elliott point so the
    scenario file the point writes reaches both."""
    flat = tmp_path / "flat.toml"
    flat.write_text("[[commands]]\nat_s = 0.2\nwalk_mm = 60.0\n")
    ge = {"p_good_to_bad": 1e-3, "p_bad_to_good": 0.1, "ber_good": 0.0, "ber_bad": 0.05}
    for extra in ({"channel": "bsc", "ber": 1e-3}, {"channel": "ge", "ge": ge}):
        p = {"crc": "CRC-16/EN-13757", "seed": 3, "duration": 2.0, "scenario": str(flat), **extra}
        twin = ke.cluster_point({**p, "engine": "twin"})
        procs = ke.cluster_point({**p, "engine": "cluster"})
        assert (twin["engine"], procs["engine"]) == ("twin", "cluster")
        assert twin["digest"] == procs["digest"] and twin["frames"] > 0
        same = {k for k in twin if k not in ("engine", "rtf")}
        assert {k: twin[k] for k in same} == {k: procs[k] for k in same}
    assert ke.make_points(["none"], [1e-3], [1], 1.0, None, None)[0]["engine"] == "twin"
    with pytest.raises(InputError, match="engine"):
        ke.cluster_point({**p, "engine": "abacus"})


def test_this_checkouts_mrowa_run_has_the_sweep_flags():
    ok, why = ke.mrowa_run_supports_sweep()
    assert ok, why


@pytest.mark.slow
def test_tiny_real_sweep(tmp_path):
    ok, why = ke.mrowa_run_supports_sweep()
    if not ok:
        pytest.skip(f"LOUD: the cluster's `mrowa run` (issue 5) is not in this checkout — "
                    f"{why}; the real sweep runs after the merge")
    out = tmp_path / "c.jsonl"
    flat = tmp_path / "flat.toml"
    flat.write_text("[scenario]\nname = 'flat'\n[terrain]\ncell_mm = 10.0\n"
                    "x_range_mm = [-800.0, 800.0]\ny_range_mm = [-800.0, 1600.0]\n"
                    "features = []\n[[commands]]\nat_s = 0.2\nwalk_mm = 120.0\n")
    cmd = [sys.executable, "-m", "mrowa", "experiment", "cluster", str(flat), "--crc",
           "CRC-16/EN-13757,none", "--ber", "1e-3", "--seeds", "1,2", "--duration", "4",
           "--out", str(out), "--jobs", "2", "--json"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    res = json.loads(proc.stdout)
    by = {s["crc"]: s for s in res["summary"]}
    # the walking-level difference: with the default CRC nothing corrupted reaches a
    # joint; with none, corrupted targets do, and the feet stray further from the plan
    assert by["CRC-16/EN-13757"]["corrupted_accepted"] == 0
    assert by["CRC-16/EN-13757"]["corrupted_commands_applied"] == 0
    assert by["none"]["corrupted_accepted"] > 0
    assert by["none"]["corrupted_commands_applied"] > 0
    assert by["none"]["max_foot_error_mm"] > by["CRC-16/EN-13757"]["max_foot_error_mm"]
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert again.returncode == 0 and len(out.read_text().splitlines()) == 4   # all skipped
