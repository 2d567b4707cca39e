"""`mrowa experiment` on the command line: outputs, exit codes, one-line errors."""

import json
import subprocess
import sys

import pytest


def mrowa(*args, timeout=600):               # a hang guard
    return subprocess.run([sys.executable, "-m", "mrowa", "experiment", *args],
                          capture_output=True, text=True, timeout=timeout)


def test_json_rows_and_plot(tmp_path):
    png = tmp_path / "pud.png"
    p = mrowa("crc", "--crc", "CRC-8/SAE-J1850,CRC-16/ARC", "--ber", "1e-2,1e-3",
              "--frames", "200000", "--codec-frames", "300", "--strat-samples", "50000",
              "--json", "--plot", str(png), "--check", "--jobs", "1")
    assert p.returncode == 0, p.stderr
    rows = json.loads(p.stdout)
    assert len(rows) == 4
    keys = {"crc", "data_bits", "ber", "frames", "undetected", "rate", "ci_low", "ci_high",
            "exact_pud", "hd"}
    for r in rows:
        assert keys <= set(r) and r["data_bits"] == 120 and r["frames"] == 200000
        assert r["ci_low"] <= r["rate"] <= r["ci_high"]
        assert r["codec"]["bit_for_bit_mismatches"] == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {png}" in p.stderr                # named, off the JSON on stdout


def test_exact_only_table():
    p = mrowa("crc", "--exact-only", "--crc", "CRC-16/EN-13757,CRC-32", "--ber", "1e-3")
    assert p.returncode == 0, p.stderr
    assert "A6=247683" in p.stdout and "2.175e-13" in p.stdout
    assert "CRC-32/ISO-HDLC" in p.stdout and "none:" in p.stdout     # no exact value claimed
    p = mrowa("crc", "--exact-only", "--crc", "CRC-8/SMBUS", "--data-bits", "13", "--ber",
              "0.5", "--json")
    (row,) = json.loads(p.stdout)
    assert row["exact_pud"] == pytest.approx((2 ** 13 - 1) / 2 ** 21)
    assert row["frames"] == 0 and row["undetected"] is None


def test_ge_channel():
    p = mrowa("crc", "--crc", "CRC-8/SMBUS", "--channel", "ge", "--p-gb", "0.002",
              "--p-bg", "0.1", "--ber-bad", "0.3", "--frames", "100000",
              "--codec-frames", "100", "--json", "--jobs", "1")
    assert p.returncode == 0, p.stderr
    (row,) = json.loads(p.stdout)
    assert row["channel"] == "ge" and row["exact_method"] == "markov"
    assert row["ber"] == pytest.approx(0.3 * 0.002 / 0.102)


def test_bursts_json():
    p = mrowa("bursts", "--crc", "CRC-8/SMBUS", "--lengths", "8-9", "--order", "crc", "--json")
    assert p.returncode == 0, p.stderr
    r8, r9 = json.loads(p.stdout)
    assert r8["escapes"] == 0 and r9["fraction"] == 2 ** -7 == r9["expected"]


@pytest.mark.parametrize("args,arg", [
    (["crc", "--ber", "0"], "--ber"),
    (["crc", "--ber", "1e-3,x"], "--ber"),
    (["crc", "--crc", "CRC-9/NOPE"], "--crc"),
    (["crc", "--data-bits", "0"], "--data-bits"),
    (["crc", "--data-bits", "13"], "--data-bits"),
    (["crc", "--frames", "0"], "--frames"),
    (["crc", "--jobs", "-1"], "--jobs"),
    (["crc", "--channel", "ge"], "--p-gb"),
    (["crc", "--channel", "ge", "--p-gb", "0", "--p-bg", "0.1"], "--p-gb"),
    (["crc", "--p-gb", "0.1"], "--p-gb"),
    (["crc", "--scheduler", "nowhere"], "--scheduler"),
    (["bursts", "--lengths", "5-2"], "--lengths"),
    (["bursts", "--crc", "none"], "--crc"),
    (["cluster", "--seeds", "a"], "--seeds"),
])
def test_bad_input_is_one_line_exit_2(args, arg):
    p = mrowa(*args, "--no-progress" if args[0] == "crc" else "--json")
    assert p.returncode == 2, (p.stdout, p.stderr)
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and arg in lines[0]
