"""tools/coverage_study.py: the stratified estimator's interval held against the exact
P_ud over seeds (docs/experiments.md, "Does the interval cover?")."""

from mrowa.tools import coverage_study as cs


def rec(crc, ber, seed, exact, lo, hi, z):
    return {"status": "ok", "params": {"crc": crc, "ber": ber, "seed": seed},
            "result": {"exact": exact, "estimate": (lo + hi) / 2, "ci_low": lo, "ci_high": hi, "z": z}}


def test_a_row_counts_the_intervals_that_hold_the_exact_value_and_those_that_miss_it_each_way():
    records = [rec("A", 0.01, 1, 1.0, 0.9, 1.1, 0.2), rec("A", 0.01, 2, 1.0, 1.01, 1.2, 3.1),
               rec("A", 0.01, 3, 1.0, 0.7, 0.99, -2.5), rec("A", 0.01, 4, 1.0, 1.0, 1.3, 1.9),
               {"status": "failed", "params": {"crc": "A", "ber": 0.01, "seed": 5}, "error": "x"},
               rec("B", 0.001, 1, 2.0, 1.5, 2.5, None)]
    a, b = cs.rows(records)
    assert (a["runs"], a["covered"], a["missed_low"], a["missed_high"], a["z_at_least_3"]) == (4, 2, 1, 1, 1)
    assert a["coverage"] == 0.5 and a["coverage_ci"][0] < 0.5 < a["coverage_ci"][1]
    assert (b["runs"], b["covered"], b["z_at_least_3"]) == (1, 1, 0)


def test_a_point_is_experiment_crcs_stratified_estimate_at_that_seed():
    from mrowa.tools.experiments.crc_experiment import crc_point
    params = {"crc": "CRC-8/SAE-J1850", "ber": 1e-3, "seed": 7, "strat_samples": 50_000}
    got = cs.coverage_point(params)
    full = crc_point({**params, "data_bits": 120, "channel": "bsc", "frames": 0, "codec_frames": 0})
    assert got["estimate"] == full["stratified"]["estimate"] and got["exact"] == full["exact_pud"]
    assert got["ci_low"] <= got["estimate"] <= got["ci_high"]


def test_bad_arguments_exit_2_naming_the_argument(capsys):
    assert cs.main(["--seeds", "x"]) == 2
    assert "--seeds" in capsys.readouterr().err
    assert cs.main(["--ber", "0.7"]) == 2
    assert "--ber" in capsys.readouterr().err
    assert cs.main(["--crc", "NO-SUCH"]) == 2
