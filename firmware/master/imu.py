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

from dataclasses import dataclass, field

from mrowa.firmware.protocol import adis16405 as P

IMU_CS = 6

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


@dataclass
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


@dataclass
class ImuDriver:
    settings: ImuSettings = field(default_factory=ImuSettings)
    state: str = "power-up"           # power-up | probe | configure | run | absent
    reading: Reading | None = None    # the newest checked sample (None until one)
    ready_ns: int | None = None       # when readings became usable
    stats: dict = field(default_factory=lambda: {
        "pairs": 0, "pairs_ok": 0, "pairs_new_sample": 0, "pairs_rejected": 0,
        "frames_rejected": 0, "configures": 0, "probes": 0, "config_mismatches": 0,
        "diag_reads": 0, "diag_flags": 0, "lost": 0})
    reasons: dict = field(default_factory=dict)

    def __post_init__(self):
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
        n = min(len(plan), len(frames))
        verdicts = [False] * len(frames)
        if n < len(plan):                      # frames that never came back (run ended)
            self._answer_due = UNKNOWN
        words = []
        for k in range(n):
            miso = frames[k][1]
            words.append([int.from_bytes(miso[i:i + 2], "big") for i in range(0, len(miso) - 1, 2)])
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
            self._judge_pair(bursts, [frames[k] for k, _, _ in bursts],
                             [words[k] for k, _, _ in bursts], verdicts)
        elif bursts:
            for k, _, _ in bursts:
                self._reject(verdicts, k, "unpaired burst")
        if self.state == "run":
            self._bad_ticks = 0 if any(verdicts[k] for k, _, _ in bursts) else self._bad_ticks + 1
            silent = bursts and all(w == 0xFFFF for k, _, _ in bursts for w in words[k])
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

    def _judge_pair(self, bursts, frames, words, verdicts: list[bool]) -> None:
        s = self.settings
        (ka, ok_a, why_a), (kb, ok_b, why_b) = bursts
        wa, wb = words[0][1:], words[1][1:]
        self.stats["pairs"] += 1
        why = why_a if not ok_a else why_b if not ok_b else self._structure(wa, wb)
        new_sample = False
        if not why:
            nd_b = {w & P.ND for w in wb}
            if len(nd_b) != 1:
                why = "ND differs within B"
            elif nd_b == {0}:
                if any((a ^ b) & 0x7FFF for a, b in zip(wa, wb)):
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
        if wb[0] & P.EA:
            self._want_diag = True
        t_b = frames[1][0]
        if self.ready_ns is None:
            if self._config_ok_since is None:
                self._config_ok_since = t_b
            if t_b - self._config_ok_since < s.settle_ns:
                return                          # the part's filter is still filling
            self.ready_ns = t_b
        v = [P.output_value(a, w, s.sens_avg) for a, w in zip(P.BURST, wb)]
        self.reading = Reading(t_b, (v[1], v[2], v[3]), (v[4], v[5], v[6]), (v[7], v[8], v[9]),
                               new_sample)

    def _structure(self, wa: list[int], wb: list[int]) -> str:
        """The checks one burst allows by itself (in A and in B)."""
        lo, hi = self.settings.supply_v
        for name, ws in (("A", wa), ("B", wb)):
            if len({w & P.EA for w in ws}) != 1:
                return f"EA differs within {name}"
            supply = P.output_value(P.SUPPLY_OUT, ws[0], 0)
            if not lo <= supply <= hi:
                return "supply out of its window"
            if (ws[10] | ws[11]) & 0x3000:      # TEMP_OUT, AUX_ADC: 12-bit fields
                return "12-bit word with bits 13:12 set"
        if any(not w & P.ND for w in wa):
            return "no new data in A"           # a tick is many samples: the part stopped
        return ""
