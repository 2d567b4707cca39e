"""`mrowa experiment crc --check`: every z a count's (the root transform), held to the bound
all of a run's z-scores stay below with probability 99 % when the engine is right
(tools/experiments/crc_experiment.check_rows; docs/experiments.md)."""

import math

import numpy as np
import pytest

from mrowa.tools.experiments import crc_experiment as ce
from mrowa.tools.experiments import stratified
from mrowa.tools.experiments.pud import family_z_bound, poisson_z


def poisson_sf(k: int, lam: float) -> float:
    """P(X >= k), X ~ Poisson(lam), summed exactly."""
    term, below = math.exp(-lam), 0.0
    for i in range(k):
        below += term
        term *= lam / (i + 1)
    return 1.0 - below


def normal_sf(z: float) -> float:
    return 0.5 * math.erfc(z / math.sqrt(2))


@pytest.mark.parametrize("lam", [10.0, 30.0, 71.2, 300.0])
def test_the_counts_z_gives_its_upper_tail_where_the_plain_z_does_not(lam):
    # the count at which the exact upper tail first drops below 1e-3
    k = int(lam)
    while poisson_sf(k, lam) > 1e-3:
        k += 1
    exact = poisson_sf(k, lam)
    root = normal_sf(poisson_z(k, lam))
    plain = normal_sf((k - lam) / math.sqrt(lam))
    assert 1.0 <= root / exact < 1.45, (lam, k, exact, root)      # never rarer than it is
    assert plain < 0.75 * exact                          # the plain z makes it rarer than it is


def test_the_default_seeds_xmodem_point_is_a_count_of_101_at_71_expected():
    """The point the old per-point rule failed: a tail of 5.1e-4, one-sided."""
    assert poisson_sf(101, 71.2) == pytest.approx(5.08e-4, rel=0.01)
    assert poisson_z(101, 71.2) == pytest.approx(3.25, abs=0.01)
    assert (101 - 71.2) / math.sqrt(71.2) == pytest.approx(3.53, abs=0.01)


def test_the_family_bound():
    assert family_z_bound(1, 0.05) == pytest.approx(1.96, abs=0.001)
    assert family_z_bound(23, 0.01) == pytest.approx(3.518, abs=0.001)
    assert family_z_bound(100, 0.01) > family_z_bound(23, 0.01)


def test_the_stratified_count_z_of_one_sampled_stratum_is_its_escape_counts():
    A = [1] + [0] * 3 + [5] + [0] * 20           # n = 24; only weight 4 escapes (47 expected)
    n = len(A) - 1
    q = A[4] / math.comb(n, 4)
    st = stratified.Stratum(4, 0.2, 100_000, 60, False)
    r = stratified.StratifiedResult(0.2 * st.q, 0.0, 0.0, 0.0, st.samples, [st])
    m = st.samples * q / (1 - q)                  # the count the moments match
    assert r.poisson_zscore(A, 0.2 * q) == pytest.approx(poisson_z(60 * m / (st.samples * q), m), rel=1e-9)
    assert r.poisson_zscore(A, 0.2 * q) == pytest.approx(poisson_z(60, st.samples * q), abs=0.01)


def row(i, z=0.1, zp=0.1, mc=None):
    r = {"crc": f"C{i}", "ber": 1e-2, "z": None, "codec": {"bit_for_bit_mismatches": 0},
         "stratified": {"z": z, "z_poisson": zp}}
    if mc:
        und, exp = mc
        r.update(z=(und - exp) / math.sqrt(exp), undetected=und, expected_count=exp, stratified=None)
    return r


def test_a_run_of_23_z_scores_passes_the_default_seeds_point_and_fails_a_real_excess():
    rows = [row(i) for i in range(18)] + [row(18 + i, mc=(100, 100.0)) for i in range(5)]
    assert ce.check_rows(rows) == []
    rows[7] = row(7, z=3.54, zp=3.26)                 # seed 0's XMODEM @ 1e-2
    assert ce.check_rows(rows) == []
    rows[7] = row(7, z=3.9, zp=3.6)
    (msg,) = ce.check_rows(rows)
    assert "C7 @ 0.01: stratified z = +3.90 (as a count +3.60; the bound for 23 z-scores at 0.01 is 3.52)" == msg
    rows[7] = row(7)
    rows[20] = row(20, mc=(200, 100.0))               # twice the escapes theory allows
    (msg,) = ce.check_rows(rows)
    assert msg.startswith("C20 @ 0.01: Monte Carlo z = +10.00")
    rows[20] = row(20, mc=(20, 10.0))                 # under 30 expected: not scored
    assert ce.check_rows(rows) == []
    rows[3] = row(3, z=3.6, zp=None)                  # resumed from an old results file:
    assert len(ce.check_rows(rows)) == 1              # judged on its plain z, not skipped


def test_a_correct_engine_fails_about_one_run_in_a_hundred_and_the_old_rule_one_in_twenty():
    """Runs of 23 Poisson counts at the default run's range of expected escapes, drawn as
    a correct engine would give them: the share of runs the rule fails."""
    rng = np.random.default_rng(20)
    lam = np.geomspace(30, 3000, 23)
    x = rng.poisson(lam, size=(40_000, 23))
    zp = 2 * (np.sqrt(x + 0.375) - np.sqrt(lam + 0.125))
    now = np.mean((np.abs(zp) >= family_z_bound(23, 0.01)).any(axis=1))
    old = np.mean((np.abs((x - lam) / np.sqrt(lam)) >= 3).any(axis=1))
    assert 0.006 < now < 0.014, now
    assert old > 0.05, old


@pytest.mark.slow          # 18 points of 10^7 frames and 2·10^6 samples: a minute and a half
def test_the_default_check_passes_at_the_default_seed(capsys):
    """Issue 20: `mrowa experiment crc --check` with every default exits 0, its seed-0
    XMODEM point (z = +3.54, +3.26 as a count) inside the run's bound."""
    from mrowa.cli import main
    assert main(["experiment", "crc", "--check", "--no-progress", "--jobs", "2"]) == 0
    table = capsys.readouterr().out
    xmodem = next(ln for ln in table.splitlines() if "CRC-16/XMODEM" in ln and " 0.01 " in ln)
    assert xmodem.rstrip().endswith("+3.54")
