"""The MC332's driver for the localisation module's IMU, an ADIS16405 on CS6 (docs/imu.md):
what the master clocks to it each gait tick and what it makes of the answers.

The part's words carry no CRC, parity or checksum, so the driver reads every sample twice:
two bursts back to back each tick (A, then B, ~0.22 ms apart). B's ND flags say whether a
new sample came between them: if not, A and B must agree bit for bit; if one did, every
word may differ by at most what one sample can change through the part's Bartlett filter.
Every frame must also hold its pipelined answer where one is due, ND set in A (a tick is
many samples long), one EA for all twelve words, and a supply voltage in its window. A
pair that fails any of this is rejected whole (the ledger books both frames): a frame
that disagrees with its partner cannot be told from the partner that is wrong.

Each CS-low period is one command word, or a burst (the part needs a stall between words
outside a burst); answers come a word late, so the driver remembers what the first word
of its next frame answers. Start-up: probe (PRODUCT_ID, the configuration), configure if
needed and read back, let the part's filter fill, then read. A configuration check rides
along every `check_every_ticks`; DIAG_STAT is read whenever EA shows (reading clears it).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from functools import reduce
from operator import and_

from mrowa.firmware.protocol import adis16405 as P

IMU_CS = 6
_WORDS = {2: struct.Struct(">H"), 2 * P.BURST_WORDS: struct.Struct(f">{P.BURST_WORDS}H")}
_SUPPLY, _TEMP, _AUX = 0, 10, 11               # indices of the burst's words


def _every_word(word_mask: int) -> int:
    """A mask over a burst's 12 data words (as one big-endian integer) with `word_mask`
    in each word: the pair's checks are a few integer operations, not a loop."""
    return int.from_bytes(word_mask.to_bytes(2, "big") * len(P.BURST), "big")


_ND_ALL, _EA_ALL, _DATA_ALL = _every_word(P.ND), _every_word(P.EA), _every_word(0x3FFF)
# TEMP_OUT and AUX_ADC are 12-bit fields: their bits 13:12 are never set
_UNUSED = (0x3000 << 16) | 0x3000
_PAIR_LEN = 2 * P.BURST_WORDS
# a whole burst frame as one integer: the stale word on top, then the 12 data words
_DATA_BITS = 16 * len(P.BURST)
_DATA_EA_ALL = _DATA_ALL | _EA_ALL
_SUPPLY_SHIFT = 16 * (len(P.BURST) - 1)           # SUPPLY_OUT, the first data word
# each burst word's data field as (mask, sign bit): its count is ((w & mask) ^ sign) - sign
_FIELDS = tuple(((1 << bits) - 1, (1 << (bits - 1)) if signed else 0)
                for bits, signed, _lsb in (P.output_format(a, 0) for a in P.BURST))

# what a frame's first MISO word carries
ZERO = "zero"                     # nothing due (after a burst or a write): 0x0000
UNKNOWN = "unknown"               # the first frame after power-up (whatever was there)


@dataclass(frozen=True)
class ImuSettings:
    smpl_prd: int = 0x0001            # 819.2 samples/s
    sens_avg: int = 0x0204            # ±150 °/s (0.025 °/s a count); 2^4 = 16 taps a stage:
                                      # −3 dB ≈ 16 Hz, under the 25 Hz of 50 reads a second
    power_up_ns: int = 200_000_000    # the part answers 170 ms after power-on
    probe_tries: int = 3              # no answer to this many probes: no IMU fitted
    settle_ns: int = 50_000_000       # after configuring: the filter's 2 × 16 samples fill
    check_every_ticks: int = 50       # read SMPL_PRD and SENS_AVG back once a second
    lost_after_ticks: int = 25        # this many ticks without a good pair: probe again
    supply_v: tuple[float, float] = (4.75, 5.25)
    # the most one sample may change a word when a new one lands between A and B, in
    # counts (docs/imu.md: the default course's largest steps are 81, 74, 13 counts of
    # gyro, 8, 12, 16 of accel, 1 of magn; these are about three times that): supply,
    # gyro at 0.025 °/s, accel at 3.3 mg, magn at 0.5 mgauss, temperature, AUX
    tolerance: tuple[int, ...] = (4, 256, 256, 256, 64, 64, 64, 16, 16, 16, 2, 2)


@dataclass(slots=True)
class Reading:
    """One checked sample: gyro °/s, accel g, magn gauss in the part's (= O_R's) axes."""

    t_ns: int
    gyro_dps: tuple[float, float, float]
    accel_g: tuple[float, float, float]
    magn_gauss: tuple[float, float, float]
    new_sample: bool                  # a sample landed between A and B (tolerance check)


@dataclass
class Plan:
    """One queued CS-low period: its MOSI and what its first MISO word answers."""

    kind: str                         # "word" | "burst"
    word: int
    answers: object                   # ZERO, UNKNOWN, or the register address read before


_PAIR_PLAN = [Plan("burst", P.BURST_CMD, ZERO), Plan("burst", P.BURST_CMD, ZERO)]
_PAIR_FRAMES = [P.BURST_CMD.to_bytes(2, "big") + bytes(2 * len(P.BURST))] * 2


@dataclass
class ImuDriver:
    settings: ImuSettings = field(default_factory=ImuSettings)
    state: str = "power-up"           # power-up | probe | configure | run | absent
    reading: Reading | None = None    # the newest checked sample (None until one)
    ready_ns: int | None = None       # when readings became usable
    stats: dict = field(default_factory=lambda: {
        "pairs_ok": 0, "pairs_new_sample": 0, "pairs_rejected": 0,
        "frames_rejected": 0, "configures": 0, "probes": 0, "config_mismatches": 0,
        "diag_reads": 0, "diag_flags": 0, "lost": 0})
    reasons: dict = field(default_factory=dict)

    def __post_init__(self):
        s = self.settings                       # what the settings fix, worked out once
        self._supply_counts = (s.supply_v[0] / P.SUPPLY_LSB_V, s.supply_v[1] / P.SUPPLY_LSB_V)
        self._lsb = (P.gyro_scale(s.sens_avg)[1], P.ACCEL_LSB_G, P.MAGN_LSB_GAUSS)
        self._plan: list[Plan] = []   # what the frames now on their way were
        self._answer_due: object = UNKNOWN
        self._probe_failures = 0
        self._want_diag = False
        self._ticks = 0
        self._bad_ticks = 0
        self._config_ok_since: int | None = None
        self._mismatches: dict[int, int] = {}        # register -> mismatching reads in a row

    @property
    def fitted(self) -> bool:
        return self.state != "absent"

    # -- what to clock this tick --------------------------------------------------------
    def queue(self, t_ns: int) -> list[bytes]:
        """The CS6 frames for this gait tick, in order (they go out before the legs')."""
        s = self.settings
        self._ticks += 1
        words: list[tuple[str, int]] = []
        if self.state == "power-up" and t_ns >= s.power_up_ns:
            self.state = "probe"
        if self.state == "probe":
            self.stats["probes"] += 1
            words = [("word", P.read_word(a)) for a in
                     (P.PRODUCT_ID, P.SMPL_PRD, P.SENS_AVG, P.DIAG_STAT, P.PRODUCT_ID)]
        elif self.state == "configure":
            self.stats["configures"] += 1
            words = [("word", w) for w in P.write_words(P.SMPL_PRD, s.smpl_prd)
                     + P.write_words(P.SENS_AVG, s.sens_avg)]
            self.state = "probe"      # read back next tick
        elif self.state == "run":
            if (self._ticks % s.check_every_ticks and not self._want_diag
                    and self._answer_due is ZERO):
                # the tick of every tick: two bursts after a burst (built once)
                self._plan = _PAIR_PLAN
                return _PAIR_FRAMES
            if self._ticks % s.check_every_ticks == 0:
                words += [("word", P.read_word(P.SMPL_PRD)), ("word", P.read_word(P.SENS_AVG))]
            if self._want_diag:
                words.append(("word", P.read_word(P.DIAG_STAT)))
                self._want_diag = False
            words += [("burst", P.BURST_CMD), ("burst", P.BURST_CMD)]
        plan, frames = [], []
        for kind, w in words:
            plan.append(Plan(kind, w, self._answer_due))
            if kind == "burst":
                frames.append(w.to_bytes(2, "big") + bytes(2 * len(P.BURST)))
                self._answer_due = ZERO
            else:
                frames.append(w.to_bytes(2, "big"))
                self._answer_due = ZERO if w & 0x8000 else (w >> 8) & 0x7E
        self._plan = plan
        return frames

    # -- what came back -----------------------------------------------------------------
    def judge(self, frames: list[tuple[int, bytes]]) -> list[bool]:
        """Verdicts for the CS6 frames the last queue() sent (transfer time, MISO), in
        order; updates the state and `reading`."""
        plan, self._plan = self._plan, []
        if (plan is _PAIR_PLAN and len(frames) == 2 and len(frames[0][1]) == _PAIR_LEN
                and len(frames[1][1]) == _PAIR_LEN):
            return self._judge_two_bursts(frames)
        n = min(len(plan), len(frames))
        verdicts = [False] * len(frames)
        if n < len(plan):                      # frames that never came back (run ended)
            self._answer_due = UNKNOWN
        words = []
        for k in range(n):
            miso = frames[k][1]
            st = _WORDS.get(len(miso))
            words.append(st.unpack(miso) if st is not None else
                         [int.from_bytes(miso[i:i + 2], "big") for i in range(0, len(miso) - 1, 2)])
        bursts = []
        for k in range(n):
            p, w, miso = plan[k], words[k], frames[k][1]
            expected_len = 2 * (P.BURST_WORDS if p.kind == "burst" else 1)
            if len(miso) != expected_len:
                self._reject(verdicts, k, "short frame")
                self._answer_due = UNKNOWN     # the pipeline's next answer is unknown
                continue
            ok, why = self._check_answer(p.answers, w[0])
            if p.kind == "burst":
                bursts.append((k, ok, why))
                continue
            verdicts[k] = ok
            if not ok:
                self._reject(verdicts, k, why)
        if self.state == "probe" and n:
            self._after_probe(plan[:n], words, verdicts)
        if len(bursts) == 2:
            self._judge_pair(bursts, frames[bursts[1][0]][0],
                             [words[k] for k, _, _ in bursts], verdicts)
        elif bursts:
            for k, _, _ in bursts:
                self._reject(verdicts, k, "unpaired burst")
        if self.state == "run":
            self._bad_ticks = 0 if any(verdicts[k] for k, _, _ in bursts) else self._bad_ticks + 1
            silent = bursts and all(reduce(and_, words[k]) == 0xFFFF for k, _, _ in bursts)
            if silent or self._bad_ticks >= self.settings.lost_after_ticks:
                # nobody drove MISO (the part restarting: after a reset it answers with
                # its defaults), or nothing good for a while: find it and set it up again
                self.stats["lost"] += 1
                self._restart("probe")
        return verdicts

    def _restart(self, state: str) -> None:
        self.state, self.reading, self.ready_ns = state, None, None
        self._bad_ticks = 0
        self._mismatches.clear()

    def _judge_two_bursts(self, frames) -> list[bool]:
        """The usual tick's frames. The usual answer first, in a few integer operations
        on the frames whole: both stale words zero, ND set in all of A and in none of B
        (no sample between), A and B equal but for ND, one EA for all, the 12-bit words'
        top bits clear, the supply in its window; anything else takes the full path."""
        ma, mb = frames[0][1], frames[1][1]
        ia, ib = int.from_bytes(ma, "big"), int.from_bytes(mb, "big")
        lo, hi = self._supply_counts
        unpack = _WORDS[_PAIR_LEN].unpack
        if (ia >> _DATA_BITS == 0 and ib >> _DATA_BITS == 0 and ia & _ND_ALL == _ND_ALL
                and not (ia | ib) & _UNUSED and ia & _EA_ALL in (0, _EA_ALL)
                and ib & _EA_ALL in (0, _EA_ALL) and self.ready_ns is not None
                and lo <= (ia >> _SUPPLY_SHIFT) & 0x3FFF <= hi
                and lo <= (ib >> _SUPPLY_SHIFT) & 0x3FFF <= hi):
            nd_b = ib & _ND_ALL
            if not nd_b and not (ia ^ ib) & _DATA_EA_ALL:      # the same sample twice
                self._accept(frames[1][0], unpack(mb), ib, False)
                return [True, True]
            if nd_b == _ND_ALL:                                 # a sample came between
                wa, wb = unpack(ma), unpack(mb)
                for a, b, tol, (mask, sign) in zip(wa[1:], wb[1:], self.settings.tolerance, _FIELDS):
                    if abs((((b & mask) ^ sign) - sign) - (((a & mask) ^ sign) - sign)) > tol:
                        break
                else:
                    self.stats["pairs_new_sample"] += 1
                    self._accept(frames[1][0], wb, ib, True)
                    return [True, True]
        wa, wb = unpack(ma), unpack(mb)
        verdicts = [False, False]
        self._judge_pair(((0, wa[0] == 0, "stale word not zero"),
                          (1, wb[0] == 0, "stale word not zero")), frames[1][0], (wa, wb), verdicts,
                         (int.from_bytes(ma[2:], "big"), int.from_bytes(mb[2:], "big")))
        if verdicts[0]:
            self._bad_ticks = 0
        else:
            self._bad_ticks += 1
            if reduce(and_, wa) == 0xFFFF == reduce(and_, wb) or \
                    self._bad_ticks >= self.settings.lost_after_ticks:
                self.stats["lost"] += 1
                self._restart("probe")
        return verdicts

    def _accept(self, t_b: int, frame_b, int_b: int, new_sample: bool) -> None:
        self.stats["pairs_ok"] += 1
        self._bad_ticks = 0
        if int_b & _EA_ALL:
            self._want_diag = True
        self._read_out(t_b, frame_b, new_sample)

    def _reject(self, verdicts: list[bool], k: int, why: str) -> None:
        verdicts[k] = False
        self.stats["frames_rejected"] += 1
        self.reasons[why] = self.reasons.get(why, 0) + 1

    def _check_answer(self, answers, word: int) -> tuple[bool, str]:
        """The pipelined answer in a frame's first word, where the driver knows it."""
        s = self.settings
        if answers == UNKNOWN:
            return True, ""
        if answers == ZERO:
            return (word == 0, "stale word not zero")
        if answers == P.PRODUCT_ID:
            return (word == P.PRODUCT_ID_VALUE, "PRODUCT_ID")
        if answers == P.DIAG_STAT:
            if word & 0x0080:                  # the one bit DIAG_STAT never sets
                return False, "DIAG_STAT bit 7"
            self.stats["diag_reads"] += 1
            if word:
                self.stats["diag_flags"] += 1
            return True, ""
        if answers in (P.SMPL_PRD, P.SENS_AVG) and self.state == "run":
            want = s.smpl_prd if answers == P.SMPL_PRD else s.sens_avg
            if word != want:
                # a read that disagrees: a bit error, or the part lost its settings
                # (a reset, a bad write); two in a row of one register reconfigure
                n = self._mismatches[answers] = self._mismatches.get(answers, 0) + 1
                self.stats["config_mismatches"] += 1
                if n >= 2 and self.state == "run":
                    self._restart("configure")
                return False, "configuration read back"
            self._mismatches[answers] = 0
            return True, ""
        return True, ""

    def _after_probe(self, plan: list[Plan], words, verdicts: list[bool]) -> None:
        """A probe's answers: PRODUCT_ID, SMPL_PRD, SENS_AVG, DIAG_STAT in frames 1..4."""
        if len(words) < 5 or plan[0].kind != "word" or (plan[0].word >> 8) != P.PRODUCT_ID:
            return                              # that was the configure program's read-back
        ident, smpl, sens = words[1][0], words[2][0], words[3][0]
        if ident != P.PRODUCT_ID_VALUE:
            self._probe_failures += 1
            if self._probe_failures >= self.settings.probe_tries and self.ready_ns is None \
                    and self.stats["configures"] == 0:
                self.state = "absent"           # never answered: no IMU on CS6
            return
        self._probe_failures = 0
        if smpl == self.settings.smpl_prd and sens == self.settings.sens_avg:
            self.state = "run"
            self._config_ok_since = None
        else:
            self.state = "configure"

    def _judge_pair(self, bursts, t_b: int, words, verdicts: list[bool], ints=None) -> None:
        s = self.settings
        (ka, ok_a, why_a), (kb, ok_b, why_b) = bursts
        wa, wb = words[0][1:], words[1][1:]
        why = why_a if not ok_a else why_b if not ok_b else ""
        new_sample = False
        if not why:
            ia, ib = ints if ints is not None else (self._as_int(wa), self._as_int(wb))
            why = self._structure(ia, wa) or self._structure(ib, wb)
            if not why and ia & _ND_ALL != _ND_ALL:
                why = "no new data in A"           # a tick is many samples: the part stopped
        if not why:
            nd_b = ib & _ND_ALL
            if nd_b not in (0, _ND_ALL):
                why = "ND differs within B"
            elif not nd_b:
                if (ia ^ ib) & (_DATA_ALL | _EA_ALL):
                    why = "A and B differ"
            else:
                new_sample = True
                for a, b, tol, addr in zip(wa, wb, s.tolerance, P.BURST):
                    if abs(P.output_counts(addr, b) - P.output_counts(addr, a)) > tol:
                        why = "new sample beyond its step"
                        break
        if why:
            self.stats["pairs_rejected"] += 1
            self._reject(verdicts, ka, why)
            self._reject(verdicts, kb, why)
            return
        verdicts[ka] = verdicts[kb] = True
        self.stats["pairs_ok"] += 1
        self.stats["pairs_new_sample"] += new_sample
        if ib & _EA_ALL:
            self._want_diag = True
        if self.ready_ns is None:
            if self._config_ok_since is None:
                self._config_ok_since = t_b
            if t_b - self._config_ok_since < s.settle_ns:
                return                          # the part's filter is still filling
            self.ready_ns = t_b
        self._read_out(t_b, words[1], new_sample)

    def _read_out(self, t_b: int, frame_b, new_sample: bool) -> None:
        """B's burst (its stale word first) as a reading."""
        g, a, m = self._lsb
        c = [((w & 0x3FFF) ^ 0x2000) - 0x2000 for w in frame_b[2:11]]   # 14-bit two's complement
        self.reading = Reading(t_b, (c[0] * g, c[1] * g, c[2] * g), (c[3] * a, c[4] * a, c[5] * a),
                               (c[6] * m, c[7] * m, c[8] * m), new_sample)

    @staticmethod
    def _as_int(ws) -> int:
        return int.from_bytes(_WORDS[2 * P.BURST_WORDS].pack(0, *ws)[2:], "big")

    def _structure(self, i: int, ws) -> str:
        """The checks one burst allows by itself: one EA for all its words, a supply in
        its window, the 12-bit words' top bits clear."""
        ea = i & _EA_ALL
        if ea and ea != _EA_ALL:
            return "EA differs within a burst"
        lo, hi = self._supply_counts
        if not lo <= ws[_SUPPLY] & 0x3FFF <= hi:
            return "supply out of its window"
        if i & _UNUSED:
            return "12-bit word with bits 13:12 set"
        return ""
