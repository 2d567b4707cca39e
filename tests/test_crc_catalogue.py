"""P3.1: every offered CRC reproduces its catalogue check value (REFERENCES.md §D),
through crcmod's C extension; custom parameters are validated."""

import json
import subprocess
import sys

import pytest

from mrowa.config import Where
from mrowa.errors import InputError
from mrowa.firmware.protocol import crc as crcs

# REFERENCES.md §D, copied here independently of the catalogue in the code.
REFERENCE_CHECKS = {
    "CRC-8/SMBUS": 0xF4, "CRC-8/AUTOSAR": 0xDF, "CRC-8/SAE-J1850": 0x4B,
    "CRC-16/IBM-3740": 0x29B1, "CRC-16/XMODEM": 0x31C3, "CRC-16/KERMIT": 0x2189,
    "CRC-16/ARC": 0xBB3D, "CRC-16/MODBUS": 0x4B37, "CRC-16/DNP": 0xEA82,
    "CRC-16/OPENSAFETY-B": 0x20FE, "CRC-32/ISO-HDLC": 0xCBF43926,
    "CRC-16/EN-13757": 0xC2B7,      # Greg Cook's catalogue (reveng)
}


def test_crcmod_uses_its_c_extension():
    from crcmod.crcmod import _usingExtension
    assert _usingExtension is True


@pytest.mark.parametrize("name", sorted(REFERENCE_CHECKS))
def test_p3_1_check_value(name):
    spec = crcs.lookup(name)
    assert crcs.computed_check(spec) == REFERENCE_CHECKS[name]
    assert spec.check == REFERENCE_CHECKS[name]


def test_p3_1_catalogue_is_the_offered_set():
    names = {s.name for s in crcs.CATALOGUE}
    assert names == set(REFERENCE_CHECKS) | {"none"}


def test_lookup_is_case_insensitive_and_knows_aliases():
    assert crcs.lookup("crc-16/dnp").name == "CRC-16/DNP"
    assert crcs.lookup("CRC-16/CCITT-FALSE").name == "CRC-16/IBM-3740"


def test_unknown_name_is_a_one_line_input_error():
    with pytest.raises(InputError, match="unknown CRC 'CRC-7/FOO'"):
        crcs.lookup("CRC-7/FOO")


def test_custom_parameters_equal_catalogue():
    spec = crcs.lookup("custom:width=16,poly=0x3d65,init=0,refin=false,refout=false,xorout=0xffff")
    assert crcs.computed_check(spec) == 0xC2B7


@pytest.mark.parametrize("text, problem", [
    ("width=16,poly=0x3d65,refin=true,refout=false", "refin .* and refout .* differ"),
    ("width=12,poly=0x80f", "width must be 8, 16, 24, 32 or 64"),
    ("width=8,poly=0x1ff", "does not fit"),
    ("width=8,poly=0x06", "no x\\^0 term"),
    ("width=8", "poly is required"),
    ("width=8,poly=0x07,colour=red", "bad item"),
    ("width=8,poly=zz", "poly must be an integer"),
])
def test_custom_parameters_rejected(text, problem):
    with pytest.raises(InputError, match=problem):
        crcs.lookup("custom:" + text)


def test_parse_crc_from_scenario_table():
    w = Where("scn.toml", "bus.crc")
    assert crcs.parse_crc("CRC-16/ARC", w).poly == 0x8005
    spec = crcs.parse_crc({"width": 8, "poly": 0x2F, "init": 0xFF, "xorout": 0xFF}, w)
    assert crcs.computed_check(spec) == 0xDF
    with pytest.raises(InputError, match="scn.toml: key 'bus.crc.polynom': unknown key"):
        crcs.parse_crc({"width": 8, "polynom": 7}, w)
    with pytest.raises(InputError, match="scn.toml: key 'bus.crc.refin': expected true or false"):
        crcs.parse_crc({"width": 8, "poly": 7, "refin": 1}, w)
    with pytest.raises(InputError, match="scn.toml: key 'bus.crc': unknown CRC"):
        crcs.parse_crc("CRC-9", w)


def _cli(*args):
    return subprocess.run([sys.executable, "-m", "mrowa", "crc", *args],
                          capture_output=True, text=True, timeout=600)      # a hang guard


def test_cli_list_json_checks_computed():
    out = _cli("list", "--json")
    assert out.returncode == 0, out.stderr
    rows = json.loads(out.stdout)
    by = {r["name"]: r for r in rows}
    for name, check in REFERENCE_CHECKS.items():
        r = by[name]
        assert set(r) == {"name", "width", "poly", "init", "refin", "refout", "xorout", "check"}
        assert r["check"] == check


def test_cli_hd_json_and_bad_name():
    out = _cli("hd", "CRC-16/DNP", "--data-bits", "128", "--json")
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == {"name": "CRC-16/DNP", "data_bits": 128, "hd": 6}
    bad = _cli("hd", "NOPE", "--data-bits", "64")
    assert bad.returncode == 2
    assert len(bad.stderr.strip().splitlines()) == 1 and "unknown CRC 'NOPE'" in bad.stderr
    bad = _cli("hd", "CRC-16/DNP", "--data-bits", "0")
    assert bad.returncode == 2


@pytest.mark.parametrize("spec", crcs.CATALOGUE, ids=lambda s: s.name)
def test_resume_from_the_data_id_state_equals_one_pass(spec):
    c = crcs.Crc(spec)
    data = bytes(range(15))
    for data_id in (0x00, 0xA1, 0xB6, 0xFF):
        assert c.resume(data, c.compute(bytes((data_id,)))) == c.compute(bytes((data_id,)) + data)
