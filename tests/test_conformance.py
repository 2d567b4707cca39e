"""The conformance suite (issue 6): the built-in leg node passes, every mutant is caught by
its named case, the report and JUnit XML carry what CI needs, the COMMAND contract holds."""

from __future__ import annotations

import json
import os
import sys
import xml.etree.ElementTree as ET

import pytest

from mrowa.cli import main
from mrowa.cluster.options import RunOptions
from mrowa.firmware.protocol import commands as C
from mrowa.tools.conformance import leg_cases, runner
from mrowa.tools.conformance.mutants import MUTANTS, command as mutant_command
from mrowa.tools.conformance.nodeproc import LocalNode, command_argv
from mrowa.tools.conformance.scoreboard import Scoreboard

# Cases the built-in node fails today, each with its cause. The test below insists they
# still fail (strict), so a fix shows up as a test to update, not as silence.
KNOWN_BUILTIN_DEVIATIONS: dict[str, str] = {}


def _local(leg, cfg):
    return LocalNode(leg, RunOptions.read(cfg), runner.QUANTUM_NS)


@pytest.fixture(scope="module", params=runner.COUPLINGS)
def builtin_run(request):
    return runner.run_all(seed=1, coupling=request.param)


def test_the_builtin_node_passes_every_case_in_both_couplings(builtin_run):
    """Windowed: each frame and the quiet after it in one ADVANCE_LEG_WINDOW of up to
    10 ms; tight: one ADVANCE_LEG a quantum (docs/conformance.md)."""
    r = builtin_run
    failed = {c.name: c.messages for c in r.cases if not c.passed}
    assert set(failed) == set(KNOWN_BUILTIN_DEVIATIONS), failed
    assert r.processes <= 7            # start-ups are few: one per power-on case (the first,
                                       # P8.6/P7.2/P10, touchdown_first_target, spec_cases)
                                       # and one per P3.1 CRC row (crc_16_kermit, crc_32)


def test_every_case_is_named_once_and_cites_a_spec_clause():
    from mrowa.tools.conformance.clauses import SPEC_CLAUSES
    ids = runner.all_case_ids()
    names = [n for n, _ in ids]
    assert len(names) == len(set(names))
    assert all(c in SPEC_CLAUSES for _, c in ids)
    assert all(a in SPEC_CLAUSES for c in leg_cases.CASES for a in c.also)


@pytest.mark.parametrize("mutant", sorted(MUTANTS))
def test_every_mutant_fails_its_named_case(mutant, builtin_run):
    killer = MUTANTS[mutant]
    r = runner.run_all(mutant_command(mutant), master=False, names=[killer],
                       coupling=builtin_run.coupling)
    (case,) = r.cases
    assert not case.passed, f"mutant {mutant} passed {killer}"
    assert case.messages and all(": " in m for m in case.messages)
    # and the case is a fair one: the built-in node passes it
    ok = {c.name: c.passed for c in builtin_run.cases}
    assert ok[killer]


@pytest.mark.slow
def test_the_mutants_fail_the_whole_suite():
    """Each mutant, run through the whole leg suite, is caught (by more than its own case)."""
    for mutant, killer in MUTANTS.items():
        r = runner.run_all(mutant_command(mutant), master=False)
        failed = {c.name for c in r.cases if not c.passed}
        assert killer in failed, (mutant, failed)
        assert not r.passed


def test_junit_xml_has_one_testcase_per_case_and_the_seed(tmp_path, capsys):
    path = tmp_path / "conformance.xml"
    code = main(["conformance", "--seed", "7", "--junit", str(path), "--json"])
    said = capsys.readouterr()
    out = json.loads(said.out)
    assert f"wrote {path}" in said.err               # named, off the JSON on stdout
    assert code == (0 if out["passed"] else 1)
    root = ET.parse(path).getroot()
    suite = root.find("testsuite")
    props = {p.get("name"): p.get("value") for p in suite.find("properties")}
    assert props["seed"] == "7"
    cases = suite.findall("testcase")
    ids = runner.all_case_ids()
    assert [(c.get("name"), c.get("classname")) for c in cases] == ids
    assert int(suite.get("tests")) == len(ids)
    failed = {c.get("name") for c in cases if c.find("failure") is not None}
    assert failed == {c["case"] for c in out["cases"] if c["verdict"] == "fail"}
    assert int(suite.get("failures")) == len(failed)
    assert out["seed"] == 7 and "P4.3" in out["clauses_covered"]


def test_the_table_lists_clause_case_verdict_and_time(capsys):
    code = main(["conformance", "--case", "nop", "--case", "bad_crc", "--no-master"])
    out = capsys.readouterr().out
    assert code == 0
    assert "clause" in out and "simulated" in out
    assert any(line.split()[:3] == ["P4.3", "bad_crc", "pass"] for line in out.splitlines())
    assert "clauses not covered" in out


def test_a_failing_node_exits_1_and_names_the_case(capsys):
    code = main(["conformance", "--node", mutant_command("ignores_crc"), "--case", "bad_crc",
                 "--no-master"])
    cap = capsys.readouterr()
    assert code == 1
    assert "bad_crc" in cap.err and "result: expected CRC_ERROR" in cap.out


def test_bad_arguments_exit_2_naming_them(capsys, tmp_path):
    assert main(["conformance", "--case", "no_such_case"]) == 2
    assert "--case" in capsys.readouterr().err
    assert main(["conformance", "--node", "  "]) == 2
    assert "--node" in capsys.readouterr().err
    assert main(["conformance", "--node", "/nonexistent/leg-node {socket}", "--case", "nop"]) == 2
    assert "--node" in capsys.readouterr().err
    assert main(["conformance", "--junit", str(tmp_path / "no" / "x.xml")]) == 2
    assert "--junit" in capsys.readouterr().err


def test_a_node_that_never_connects_fails_every_case_after_one_try(capsys):
    code = main(["conformance", "--node", f"{sys.executable} -c pass", "--no-master",
                 "--case", "nop", "--case", "hold"])
    assert code == 1
    out = capsys.readouterr().out
    assert out.count("exited with code 0 before connecting") == 2


def test_the_command_contract_placeholders_and_environment(tmp_path):
    """A node started from a wrapper that takes everything from MROWA_* (no placeholders
    on its command line) and one that takes the placeholders; both are served."""
    seen = tmp_path / "seen.json"
    wrapper = tmp_path / "node.py"
    wrapper.write_text(
        "import json, os, sys\n"
        "from mrowa.cluster import leg_node\n"
        f"json.dump({{'argv': sys.argv[1:], 'env': {{k: os.environ[k] for k in "
        f"('MROWA_SOCKET', 'MROWA_LEG', 'MROWA_CONFIG')}}}}, open({str(seen)!r}, 'w'))\n"
        "sys.exit(leg_node.main(['--config', os.environ['MROWA_CONFIG'], '--socket', "
        "os.environ['MROWA_SOCKET'], '--leg', os.environ['MROWA_LEG']]))\n")
    r = runner.run_all(f"{sys.executable} {wrapper} {{leg}} '{{socket}} x'", leg=4,
                       master=False, names=["nop"])
    assert r.passed, r.cases[0].messages
    got = json.loads(seen.read_text())
    assert got["env"]["MROWA_LEG"] == "4"
    assert got["argv"] == ["4", got["env"]["MROWA_SOCKET"] + " x"]   # one argument, no shell
    assert os.path.basename(got["env"]["MROWA_CONFIG"]) == "run.json"


def test_command_argv_never_uses_a_shell():
    argv = command_argv("node --s {socket} 'a; rm -rf {config}' $HOME", {
        "socket": "/tmp/s", "leg": "1", "config": "/tmp/c.json"})
    assert argv == ["node", "--s", "/tmp/s", "a; rm -rf /tmp/c.json", "$HOME"]


def test_scoreboard_names_the_field_and_both_values():
    sb = Scoreboard()
    st = C.Status(3, 1, 0, C.Result.OK, C.Flag.TORQUE_ENABLED, 0, 2, (0, 0, 0))
    sb.response("answer", st, result=C.Result.CRC_ERROR, rejects=2, seq=4,
                flags_set=C.Flag.RX_ERROR, flags_clear=C.Flag.TORQUE_ENABLED)
    assert sb.mismatches == [
        "answer: result: expected CRC_ERROR, got OK",
        "answer: seq echo: expected 4, got 3",
        "answer: flag TORQUE_ENABLED: expected clear, got set (flags TORQUE_ENABLED)",
        "answer: flag RX_ERROR: expected set, got clear (flags TORQUE_ENABLED)",
    ]
    assert not sb.passed


def test_the_same_seed_gives_the_same_run_and_the_seed_is_used():
    def run(seed):
        r = runner.run_all(seed=seed, node_factory=_local, master=False,
                           names=["bad_crc", "measured_angles", "first_frame_syncs"])
        return [(c.name, c.passed, c.sim_ns, c.messages) for c in r.cases]
    assert run(3) == run(3)
    # the seed picks the corrupted bit, the angles and the first seq: the frames differ
    frames = {}
    for seed in (3, 4):
        import mrowa.tools.conformance.bench as bench_mod
        sent = []
        orig = bench_mod.Bench.clock

        def spy(self, mosi, *a, **k):
            sent.append(bytes(mosi))
            return orig(self, mosi, *a, **k)
        bench_mod.Bench.clock = spy
        try:
            runner.run_all(seed=seed, node_factory=_local, master=False, names=["bad_crc"])
        finally:
            bench_mod.Bench.clock = orig
        frames[seed] = sent
    assert frames[3] != frames[4]


def test_another_leg_number_passes_too():
    """The suite is not tied to leg 1: data IDs, echoes and vectors follow --leg."""
    r = runner.run_all(leg=5, seed=2, node_factory=_local, master=False)
    failed = {c.name for c in r.cases if not c.passed}
    assert failed == set(KNOWN_BUILTIN_DEVIATIONS)


def test_the_leg_node_does_not_import_mujoco():
    import subprocess
    code = ("import sys\nfrom mrowa.cluster.options import RunOptions\n"
            "from mrowa.cluster.leg_node import LegProcess\nLegProcess(1, RunOptions())\n"
            "print('mujoco' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                         timeout=600)
    assert out.stdout.strip() == "False"


def test_every_case_is_documented():
    from pathlib import Path
    doc = (Path(__file__).resolve().parents[1] / "docs" / "conformance.md").read_text("utf-8")
    for name, clause in runner.all_case_ids():
        assert f"`{name}`" in doc, name
    for mutant, killer in MUTANTS.items():
        assert f"| `{mutant}` |" in doc and f"`{killer}`" in doc


def test_a_chatty_node_does_not_spoil_the_json(tmp_path, capfd):
    wrapper = tmp_path / "chatty.py"
    wrapper.write_text("import sys\nprint('hello from the node', flush=True)\n"
                       "from mrowa.cluster import leg_node\nsys.exit(leg_node.main(sys.argv[1:]))\n")
    code = main(["conformance", "--node", f"{sys.executable} {wrapper} --config {{config}} "
                 "--socket {socket} --leg {leg}", "--case", "nop", "--no-master", "--json"])
    out, err = capfd.readouterr()
    assert code == 0
    assert json.loads(out)["passed"] is True
    assert "hello from the node" in err


def test_the_master_cases_have_teeth(monkeypatch):
    """A master whose policy never trips fails the K-tick and dead-leg cases; one that
    trips at the first bad tick fails the superseding and K-tick cases."""
    from mrowa.firmware.master import error_policy
    assert all(c.passed for c in runner.run_master(seed=1))
    record = error_policy.ErrorPolicy.record
    monkeypatch.setattr(error_policy.ErrorPolicy, "record", lambda self, leg, ok, reason="": False)
    failed = {c.name for c in runner.run_master(seed=1) if not c.passed}
    assert failed == {"master_k_tick_stop", "master_dead_leg"}

    def hasty(self, leg, ok, reason=""):
        self.k_ticks = 1
        return record(self, leg, ok, reason)
    monkeypatch.setattr(error_policy.ErrorPolicy, "record", hasty)
    failed = {c.name for c in runner.run_master(seed=1) if not c.passed}
    assert {"master_supersedes_rejected_target", "master_k_tick_stop"} <= failed
