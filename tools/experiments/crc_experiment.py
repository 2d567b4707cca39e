"""`mrowa experiment crc`: measured undetected-error rates against exact theory.

One sweep point = one CRC on one channel: the exact P_ud, the vectorised Monte Carlo on
volume, the crcmod/codec path on a sample (checked bit for bit against the engine on the
same error patterns), and the stratified estimate. Points are deterministic in their
parameters, so they can run anywhere (sweep.py).
"""

from __future__ import annotations

import functools
import json
import math
from typing import Any

import numpy as np

from mrowa.bus.faults import GilbertElliottParams, seed_for
from mrowa.errors import InputError
from mrowa.firmware.protocol.crc import generator, lookup
from mrowa.tools.experiments import channels, montecarlo, stratified
from mrowa.tools.experiments.linear import wire_columns
from mrowa.tools.experiments.pud import family_z_bound, poisson_z, pud, wilson, zscore
from mrowa.tools.experiments.weights import weight_distribution

ROW_KEYS = ("crc", "data_bits", "ber", "frames", "undetected", "rate", "ci_low", "ci_high",
            "exact_pud", "hd")


@functools.lru_cache(maxsize=64)
def searched_hd(crc_name: str, data_bits: int) -> int | None:
    """The protocol's own meet-in-the-middle HD search (independent of the weights);
    None beyond its budget."""
    from mrowa.firmware.protocol.hamming import hamming_distance as search
    spec = lookup(crc_name)
    try:
        return search(generator(spec), spec.width, data_bits, max_weight=8)
    except InputError:
        return None


def hamming_distance(crc_name: str, data_bits: int, slow: bool = False) -> int | None:
    """From the exact weights, else from the HD search (CRC-32)."""
    w = weight_distribution(crc_name, data_bits, slow)
    return w.hd if w is not None else searched_hd(crc_name, data_bits)


def channel_of(params: dict) -> GilbertElliottParams | float:
    if params.get("channel", "bsc") == "ge":
        return channels.ge_channel(**params["ge"])
    return float(params["ber"])


def exact_for(crc_name: str, data_bits: int, ch, slow: bool = False
              ) -> tuple[float | None, str]:
    """Exact P_ud and how it was obtained."""
    spec = lookup(crc_name)
    if isinstance(ch, GilbertElliottParams):
        cols = wire_columns(spec, data_bits // 8) if data_bits % 8 == 0 else None
        if cols is None:
            return None, "GE needs whole bytes"
        v = channels.exact_markov_pud(cols, spec.width, ch)
        return v, ("markov" if v is not None else "none: 2^r syndrome states too many")
    w = weight_distribution(crc_name, data_bits, slow)
    if w is None:
        return None, "none: 2^r dual and 2^k code too big (--slow-exact)"
    return pud(w.A, ch), w.method


def crc_point(params: dict) -> dict[str, Any]:
    """The sweep's point function. params: crc, data_bits, channel ("bsc" with ber, or
    "ge" with ge = {p_good_to_bad, p_bad_to_good, ber_good, ber_bad}), frames,
    codec_frames, strat_samples, seed, exact_only."""
    name, k = params["crc"], int(params["data_bits"])
    spec = lookup(name)
    ch = channel_of(params)
    ber = ch.mean_ber if isinstance(ch, GilbertElliottParams) else ch
    slow = bool(params.get("slow_exact", False))
    exact, method = exact_for(name, k, ch, slow)
    w = weight_distribution(name, k, slow)
    row: dict[str, Any] = {
        "crc": spec.name, "data_bits": k, "ber": ber, "channel": params.get("channel", "bsc"),
        "frames": 0, "undetected": None, "rate": None, "ci_low": None, "ci_high": None,
        "exact_pud": exact, "exact_method": method, "hd": hamming_distance(name, k, slow),
        "first_weights": [[wt, a] for wt, a in w.first_nonzero(3)] if w else None,
        "z": None,
    }
    if isinstance(ch, GilbertElliottParams):
        row["ge"] = params["ge"]
    if params.get("exact_only"):
        return row
    seed = int(params.get("seed", 0))
    chan = json.dumps(params["ge"], sort_keys=True) if isinstance(ch, GilbertElliottParams) \
        else repr(ber)
    user = f"experiment.crc/{spec.name}/{k}/{params.get('channel', 'bsc')}/{chan}"
    eng = montecarlo.Engine(name, k)
    frames = int(params["frames"])
    rng = np.random.default_rng(seed_for(seed, user + "/vector"))
    cnt = eng.run_ge(rng, frames, ch) if isinstance(ch, GilbertElliottParams) \
        else eng.run_bsc(rng, frames, ch)
    lo, hi = wilson(cnt.undetected, cnt.frames)
    row.update(frames=cnt.frames, undetected=cnt.undetected, corrupted=cnt.corrupted,
               rate=cnt.undetected / cnt.frames if cnt.frames else None, ci_low=lo, ci_high=hi,
               expected_count=exact * cnt.frames if exact is not None else None,
               z=zscore(cnt.undetected, cnt.frames, exact) if exact is not None else None)
    m = int(params.get("codec_frames", 0))
    if m:
        rng = np.random.default_rng(seed_for(seed, user + "/codec"))
        errs = channels.ge_packed(rng, m, eng.n, ch) if isinstance(ch, GilbertElliottParams) \
            else channels.bsc_packed(rng, m, eng.n, ch)
        v, mismatches = montecarlo.bit_for_bit(name, k, errs, rng)
        und = int((v.corrupted & v.crc_passed).sum())
        clo, chi = wilson(und, m)
        row["codec"] = {"path": "codec" if k == montecarlo.PROTOCOL_DATA_BITS else "crcmod",
                        "frames": m, "corrupted": int(v.corrupted.sum()), "undetected": und,
                        "decoded_accepted": int((v.corrupted & v.decoded).sum()),
                        "rate": und / m, "ci_low": clo, "ci_high": chi,
                        "bit_for_bit_mismatches": len(mismatches)}
    s = int(params.get("strat_samples", 0))
    if s and not isinstance(ch, GilbertElliottParams) and 0.0 < ch < 1.0:
        rng = np.random.default_rng(seed_for(seed, user + "/stratified"))
        # strata below the HD are zero by theorem; the HD comes from the independent
        # search, not from the weights the estimate is then compared with
        r = stratified.estimate(eng.cols, ch, s, rng, hd=searched_hd(name, k))
        row["stratified"] = {"estimate": r.estimate, "ci_low": r.ci_low, "ci_high": r.ci_high,
                             "se": r.se, "samples": r.samples,
                             "z": r.null_zscore(w.A, exact) if w is not None and exact
                             else None,
                             "z_poisson": r.poisson_zscore(w.A, exact) if w is not None and exact
                             else None}
    return row


def make_points(crcs: list[str], bers: list[float], data_bits: int, *, ge: dict | None,
                frames: int, codec_frames: int, strat_samples: int, seed: int,
                exact_only: bool, slow_exact: bool = False) -> list[dict]:
    base = {"data_bits": data_bits, "frames": frames, "codec_frames": codec_frames,
            "strat_samples": strat_samples, "seed": seed, "exact_only": exact_only}
    if slow_exact:                  # only when set, so earlier results files still resume
        base["slow_exact"] = True
    if ge is not None:
        return [{**base, "crc": c, "channel": "ge", "ge": ge} for c in crcs]
    return [{**base, "crc": c, "channel": "bsc", "ber": b} for c in crcs for b in bers]


def _fmt(v, spec=".3g") -> str:
    return "-" if v is None else format(v, spec)


def table_rows(rows: list[dict]) -> tuple[list[str], list[list[str]]]:
    head = ["crc", "ber", "hd", "frames", "undet", "rate", "95% CI", "exact", "z",
            "codec undet/frames", "stratified [95% CI]", "z_strat"]
    out = []
    for r in rows:
        c, s = r.get("codec"), r.get("stratified")
        out.append([
            r["crc"], _fmt(r["ber"]), _fmt(r["hd"], "d"), str(r["frames"] or "-"),
            _fmt(r["undetected"], "d"), _fmt(r["rate"]),
            "-" if r["ci_low"] is None else f"[{r['ci_low']:.3g}, {r['ci_high']:.3g}]",
            _fmt(r["exact_pud"]), _fmt(r["z"], "+.2f"),
            f"{c['undetected']}/{c['frames']}" if c else "-",
            f"{s['estimate']:.3g} [{s['ci_low']:.2g}, {s['ci_high']:.2g}]" if s else "-",
            _fmt(s["z"] if s else None, "+.2f")])
    return head, out


FAMILY_ALPHA = 0.01     # the chance that a correct engine fails a whole --check run


def check_rows(rows: list[dict], min_expected: float = 30.0,
               alpha: float = FAMILY_ALPHA) -> list[str]:
    """What must hold; returns the failures (empty: all good). Every z is a count's, by
    the root transform (pud.poisson_z), and held to the bound that all the run's z-scores
    stay below with probability 1 - alpha when the engine is right: one run checks a
    few dozen, and each alone past 3 is not rare enough to call a failure."""
    bad = []
    scored = []                                 # (what, the plain z, the count's z)
    for r in rows:
        c = r.get("codec")
        if c and c["bit_for_bit_mismatches"]:
            bad.append(f"{r['crc']} @ {r['ber']:.3g}: {c['bit_for_bit_mismatches']} frames where "
                       "the engine and the crcmod path disagree")
        if r["z"] is not None and (r.get("expected_count") or 0) >= min_expected:
            scored.append((f"{r['crc']} @ {r['ber']:.3g}: Monte Carlo", r["z"],
                           poisson_z(r["undetected"], r["expected_count"])))
        s = r.get("stratified")
        if s and s.get("z") is not None:
            # a point resumed from a results file of before the count's z: the plain one
            zp = s["z"] if s.get("z_poisson") is None else s["z_poisson"]
            scored.append((f"{r['crc']} @ {r['ber']:.3g}: stratified", s["z"], zp))
    bound = family_z_bound(len(scored), alpha)
    for what, z, zp in scored:
        if abs(zp) >= bound:
            bad.append(f"{what} z = {z:+.2f} (as a count {zp:+.2f}; the bound for "
                       f"{len(scored)} z-scores at {alpha:g} is {bound:.2f})")
    return bad


def plot(rows: list[dict], path: str) -> None:
    """P_ud against BER, log-log: the exact curve per CRC, measured points with their
    Wilson intervals, stratified estimates as open markers."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 6))
    names = list(dict.fromkeys(r["crc"] for r in rows))
    for i, name in enumerate(names):
        color = f"C{i % 10}"
        rs = [r for r in rows if r["crc"] == name and r["channel"] == "bsc"]
        if not rs:
            continue
        k = rs[0]["data_bits"]
        w = weight_distribution(name, k, rs[0]["exact_method"] == "macwilliams-streamed")
        lo = min(r["ber"] for r in rs)
        if w is not None:
            ps = np.logspace(math.log10(lo) - 1, math.log10(0.5), 200)
            ax.loglog(ps, [pud(w.A, p) for p in ps], "-", color=color, lw=1,
                      label=f"{name} exact (HD {w.hd})")
        pts = [r for r in rs if r["rate"]]
        if pts:
            x = np.array([r["ber"] for r in pts])
            y = np.array([r["rate"] for r in pts])
            yerr = np.array([[r["rate"] - r["ci_low"] for r in pts],
                             [r["ci_high"] - r["rate"] for r in pts]])
            ax.errorbar(x, y, yerr=yerr, fmt="o", color=color, ms=4, capsize=3,
                        label=f"{name} Monte Carlo")
        st = [r["stratified"] | {"ber": r["ber"]} for r in rs
              if r.get("stratified") and r["stratified"]["estimate"] > 0]
        if st:
            y = np.array([s["estimate"] for s in st])
            yerr = np.array([[s["estimate"] - s["ci_low"] for s in st],
                             [s["ci_high"] - s["estimate"] for s in st]])
            ax.errorbar([s["ber"] for s in st], y, yerr=yerr, fmt="s", mfc="none", color=color,
                        ms=7, capsize=2, elinewidth=0.8)
    ax.set_xlabel("bit-error rate p")
    ax.set_ylabel("P_ud (undetected frames per frame)")
    ax.set_title(f"Undetected-error probability, {rows[0]['data_bits']} data bits "
                 "(squares: stratified)")
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    from mrowa.tools.plots import save
    save(fig, path, dpi=120)
