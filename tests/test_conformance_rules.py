"""Coverage by rule (issue 16): the rule cases' own tables are right, they are listed with
their clauses, and the mutation run's staging and score are what docs/conformance.md says.
(The built-in node passing them and the mutants failing their named cases:
tests/test_conformance.py, over every case and every mutant.)"""

from __future__ import annotations

import json
import math
import tomllib

import pytest

from mrowa.cli import main
from mrowa.firmware import kinematics
from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.slave import LegEndpoint
from mrowa.tools import mutation
from mrowa.tools.conformance import leg_cases, rule_cases
from mrowa.tools.conformance.clauses import SPEC_CLAUSES


@pytest.mark.parametrize("leg", range(1, 7))
def test_the_reach_rows_fall_on_the_side_they_claim(leg):
    """Rounded to the wire's 0.1 mm, each FOOT_TARGET is still inside (or outside) the
    joint range it probes, by the reference IK."""
    geom = rule_cases.geometry(leg)
    for label, p, reachable in rule_cases.reach_rows(leg):
        try:
            kinematics.ik(geom, p)
            ok = True
        except kinematics.KinematicsError:
            ok = False
        assert ok == reachable, (leg, label, p)


def test_the_joint_range_rows_are_the_ranges_in_cdeg():
    for leg in range(1, 7):
        geom = rule_cases.geometry(leg)
        for (lo, hi), (lo_c, hi_c) in zip(geom.joint_ranges_rad, rule_cases.ranges_cdeg(leg)):
            # rounded inward, to within the radians' round-off
            assert -1e-9 <= lo_c / 100 - math.degrees(lo) < 0.01
            assert -1e-9 <= math.degrees(hi) - hi_c / 100 < 0.01


def test_seq_class_is_the_reference_endpoints_for_every_delta():
    """The table seq_deltas expects (P7.3, P7.4) against firmware/protocol/slave.py."""
    from mrowa.firmware.protocol.codec import Codec
    codec = Codec()
    for delta in range(256):
        ep = LegEndpoint(1, codec)
        ep.receive(codec.encode_request(1, 100, C.Nop()), 0)
        v = ep.receive(codec.encode_request(1, (100 + delta) & 0xFF, C.Nop()), 1)
        assert v.result is rule_cases.seq_class(delta), delta


def test_the_list_shows_every_rule_case_with_its_clause(capsys):
    assert main(["conformance", "--list", "--json"]) == 0
    listed = {row["case"]: row["clause"] for row in json.loads(capsys.readouterr().out)}
    new = [c for c in leg_cases.CASES if c.run.__module__ == rule_cases.__name__
           or getattr(c.run, "__qualname__", "").startswith(("_bounds_case", "_state_case"))]
    assert len(new) >= 30
    for c in new:
        assert listed[c.name] == c.clause and c.clause in SPEC_CLAUSES
    for clause in ("P5.3.1", "P5.3.2"):
        assert clause in listed.values()


def test_the_gain_cases_run_after_every_case_that_needs_the_defaults():
    names = [c.name for c in leg_cases.CASES]
    # the last case on the shared node; after it only the CRC rows, each on a node of its
    # own (started with its CRC: power-on gains), so nothing meets the gains it leaves
    last = names.index("set_gains_effect")
    assert [c.name for c in leg_cases.CASES if c.crc is None][-1] == "set_gains_effect"
    assert all(c.crc is not None for c in leg_cases.CASES[last + 1:])
    assert names.index("gains_mask_bits") > names.index("after_estop_reset")


def test_staging_lays_the_package_out_as_installed(tmp_path):
    mutation.stage(tmp_path)
    src = tmp_path / "src" / "mrowa"
    for rel in ("firmware/protocol/slave.py", "firmware/leg/servo.py", "bus/spi.py",
                "tools/conformance/leg_cases.py", "cli.py"):
        assert (src / rel).is_file(), rel
    cfg = tomllib.loads((tmp_path / "pyproject.toml").read_text("utf-8"))
    assert "addopts" in cfg["tool"]["pytest"]["ini_options"]          # not ours (-n 2)
    for path in cfg["tool"]["mutmut"]["only_mutate"]:
        assert (tmp_path / path).is_file(), path
    servo = (src / "firmware/leg/servo.py").read_text("utf-8")
    marked = [line for line in servo.splitlines() if "pragma: no mutate block" in line]
    assert len(marked) == len(mutation.NOT_COMMAND_HANDLING["src/mrowa/firmware/leg/servo.py"])
    assert all(line.rstrip().split("#")[0].rstrip().endswith(":") for line in marked)
    assert (tmp_path / "tests" / "test_conformance_suite.py").is_file()


def test_the_score_counts_equivalents_out_and_lists_survivors(capsys):
    status = {f"mrowa.firmware.protocol.slave.x_f__mutmut_{i}": "killed" for i in range(18)}
    status["mrowa.firmware.protocol.slave.x_f__mutmut_18"] = "survived"
    status["mrowa.firmware.protocol.slave.x_f__mutmut_19"] = "survived"
    assert mutation.report(status, {"mrowa.firmware.protocol.slave.x_f__mutmut_19"}) == 0
    out = capsys.readouterr().out
    assert "score: 94.7 %" in out                       # 18 of 19 non-equivalent
    assert "survivor: mrowa.firmware.protocol.slave.x_f__mutmut_18" in out
    assert "mutmut_19 (" not in out
    status["mrowa.firmware.protocol.slave.x_f__mutmut_17"] = "no tests"
    assert mutation.report(status, set()) == 1           # 17 of 20: below 90 %


def test_the_documented_equivalents_are_mutant_names():
    for name in mutation.equivalents():
        assert name.startswith("mrowa.firmware.") and "__mutmut_" in name
