"""The fault chain: injectors between a sender and its receiver, per direction and per
chip-select, applied in configured order (DESIGN.md §4). Each injector instance has its
own generator, seeded from SHA-256 of (run seed, its name), never from Python's hash().

Bit positions count on the wire: bit 0 is the first bit clocked (the MSB of byte 0;
SPI mode 0, MSB first).

TOML (`[[bus.faults]]`, parsed by parse_faults):
  kind = "ber" | "gilbert_elliott" | "stuck_at" | "bit_slip" | "truncate" | "misroute" | "drop"
  direction = "mosi" | "miso" | "both"      (default "both"; misroute is MOSI only)
  cs = [0, 3] | "all"                       (default "all")
  ber:              ber
  gilbert_elliott:  p_good_to_bad, p_bad_to_good (per bit), ber_good, ber_bad
  stuck_at:         bits = [..], value = 0 | 1
  bit_slip:         p (per frame)  — an extra clock edge: one bit repeated, the rest late
  truncate:         p, keep_bytes (optional; default uniform 0..N-1) — CS released early
  misroute:         p, to_cs (optional; default another CS at random)
  drop:             p — the frame never reaches the receiver
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mrowa.config import Where, as_float, as_int, as_str, reject_unknown

CS_COUNT = 7                      # CS0..CS5 the legs, CS6 the IMU (docs/protocol.md P1.1)
IMU_CS = 6
DIRECTIONS = ("mosi", "miso")

_COMMON = {"kind", "direction", "cs", "name"}
_PARAMS: dict[str, dict[str, bool]] = {          # key -> required
    "ber": {"ber": True},
    "gilbert_elliott": {"p_good_to_bad": True, "p_bad_to_good": True,
                        "ber_good": False, "ber_bad": False},
    "stuck_at": {"bits": True, "value": True},
    "bit_slip": {"p": True},
    "truncate": {"p": True, "keep_bytes": False},
    "misroute": {"p": True, "to_cs": False},
    "drop": {"p": True},
}
KINDS = tuple(_PARAMS)


def seed_for(run_seed: int, user: str) -> int:
    """A 64-bit seed for one user of randomness: stable across runs and machines."""
    digest = hashlib.sha256(f"{run_seed}\x00{user}".encode()).digest()
    return int.from_bytes(digest[:8], "big")


@dataclass(frozen=True)
class FaultSpec:
    kind: str
    directions: tuple[str, ...]
    cs: tuple[int, ...]
    params: dict[str, Any] = field(hash=False)
    name: str = ""


def parse_faults(entries: Any, where: Where) -> list[FaultSpec]:
    """Validate the `[[bus.faults]]` array strictly; errors name the file and key."""
    if not isinstance(entries, list):
        raise where.error(f"expected an array of tables ([[bus.faults]]), got {type(entries).__name__}")
    out = []
    names: set[str] = set()
    for i, t in enumerate(entries):
        w = where / i
        if not isinstance(t, dict):
            raise w.error(f"expected a table, got {type(t).__name__}")
        if "kind" not in t:
            raise (w / "kind").error(f"required (one of {', '.join(KINDS)})")
        kind = as_str(t["kind"], w / "kind", set(KINDS))
        reject_unknown(t, _COMMON | set(_PARAMS[kind]), w)
        for k, req in _PARAMS[kind].items():
            if req and k not in t:
                raise (w / k).error(f"required for kind {kind!r}")
        d = as_str(t.get("direction", "both"), w / "direction", {"mosi", "miso", "both"})
        if kind == "misroute" and d != "mosi":
            raise (w / "direction").error("misroute redirects a request to another leg: "
                                          "direction must be \"mosi\"")
        dirs = DIRECTIONS if d == "both" else (d,)
        cs = _parse_cs(t.get("cs", "all"), w / "cs")
        params = _parse_params(kind, t, w)
        name = as_str(t.get("name", f"{i}.{kind}"), w / "name")
        if name in names:                 # the name seeds the generator: two would be twins
            raise (w / "name").error(f"name {name!r} used twice")
        names.add(name)
        out.append(FaultSpec(kind, dirs, cs, params, name))
    return out


def _parse_cs(v: Any, w: Where) -> tuple[int, ...]:
    if v == "all":
        return tuple(range(CS_COUNT))
    if not isinstance(v, list) or not v:
        raise w.error(f"expected \"all\" or a non-empty list of chip-selects 0..{CS_COUNT - 1}, got {v!r}")
    cs = tuple(as_int(x, w / j, lo=0, hi=CS_COUNT - 1) for j, x in enumerate(v))
    if len(set(cs)) != len(cs):
        raise w.error(f"chip-select listed twice: {v!r}")
    return cs


def _prob(t, key, w, default=None) -> float:
    if key not in t:
        return default
    return as_float(t[key], w / key, lo=0.0, hi=1.0)


def _parse_params(kind: str, t: dict, w: Where) -> dict[str, Any]:
    if kind == "ber":
        return {"ber": _prob(t, "ber", w)}
    if kind == "gilbert_elliott":
        p = {"p_good_to_bad": _prob(t, "p_good_to_bad", w),
             "p_bad_to_good": _prob(t, "p_bad_to_good", w),
             "ber_good": _prob(t, "ber_good", w, GilbertElliottParams.ber_good),
             "ber_bad": _prob(t, "ber_bad", w, GilbertElliottParams.ber_bad)}
        for k in ("p_good_to_bad", "p_bad_to_good"):
            if p[k] == 0.0:
                raise (w / k).error("must be > 0 (a state that is never left)")
        return p
    if kind == "stuck_at":
        bits = t["bits"]
        if not isinstance(bits, list) or not bits:
            raise (w / "bits").error(f"expected a non-empty list of bit positions, got {bits!r}")
        return {"bits": tuple(as_int(b, w / "bits" / j, lo=0) for j, b in enumerate(bits)),
                "value": as_int(t["value"], w / "value", lo=0, hi=1)}
    p: dict[str, Any] = {"p": _prob(t, "p", w)}
    if kind == "truncate" and "keep_bytes" in t:
        p["keep_bytes"] = as_int(t["keep_bytes"], w / "keep_bytes", lo=0)
    if kind == "misroute" and "to_cs" in t:
        p["to_cs"] = as_int(t["to_cs"], w / "to_cs", lo=0, hi=CS_COUNT - 1)
    return p


# ---- injectors ------------------------------------------------------------------------
#
# An injector draws its random choices from the frame's length and chip-select alone,
# never from its bytes; what it does to the bytes is then a function of the draw. So a
# chain can be drawn before the bytes exist (the windowed world clocks a leg's MISO after
# the leg has run: docs/node-link.md) and applied to them later, with the same draws, in
# the same order, as applying it at once.

@dataclass
class Delivery:
    """A frame on its way: the bytes so far and the chip-select that will receive it
    (None: it reaches nobody)."""

    data: bytes
    cs: int | None


def _flip(data: bytes, mask_bits: np.ndarray) -> bytes:
    """XOR a per-bit error mask (wire order) into data."""
    err = np.packbits(mask_bits.astype(np.uint8))
    return (np.frombuffer(data, np.uint8) ^ err[:len(data)]).tobytes()


class Injector:
    """draw(n, cs) -> (effect, n', cs'): the random choices for a frame of n bytes to
    chip-select cs; `effect(bytes) -> bytes` (None: the bytes pass unchanged), and the
    frame's length and receiver after it."""

    kind = ""

    def __init__(self, spec: FaultSpec, rng: np.random.Generator):
        self.spec = spec
        self.p = spec.params
        self.rng = rng

    def draw(self, n: int, cs: int | None):
        raise NotImplementedError

    def apply(self, d: Delivery) -> Delivery:
        effect, _n, cs = self.draw(len(d.data), d.cs)
        return Delivery(d.data if effect is None else effect(d.data), cs)


class Ber(Injector):
    """Independent bit errors at probability `ber` per bit."""

    def draw(self, n, cs):
        if not n or self.p["ber"] == 0.0:
            return None, n, cs
        hits = self.rng.random(n * 8) < self.p["ber"]
        return ((lambda data: _flip(data, hits)) if np.count_nonzero(hits) else None), n, cs


@dataclass(frozen=True)
class GilbertElliottParams:
    """The Gilbert–Elliott channel: a good and a bad state, one Markov step per bit, each
    bit in error at its state's BER. One definition for the bus's injector below (one
    stream, its state kept across frames, starting good) and the CRC experiments
    (tools/experiments/channels.py: each frame alone, starting in the stationary state)."""

    p_good_to_bad: float
    p_bad_to_good: float
    ber_good: float = 0.0
    ber_bad: float = 0.5

    @property
    def pi_bad(self) -> float:
        """The stationary probability of the bad state."""
        return self.p_good_to_bad / (self.p_good_to_bad + self.p_bad_to_good)

    @property
    def mean_ber(self) -> float:
        return self.pi_bad * self.ber_bad + (1 - self.pi_bad) * self.ber_good


class GilbertElliott(Injector):
    """The bus's Gilbert–Elliott injector (GilbertElliottParams), memory kept across
    frames. Sojourns are drawn as geometric lengths (mean 1/p_good_to_bad good,
    1/p_bad_to_good bad)."""

    def __init__(self, spec, rng):
        super().__init__(spec, rng)
        self.ch = GilbertElliottParams(**self.p)
        self.bad = False
        self.left = int(rng.geometric(self.ch.p_good_to_bad))

    def states(self, nbits: int) -> np.ndarray:
        out = np.empty(nbits, dtype=bool)
        pos = 0
        while pos < nbits:
            if self.left == 0:
                self.bad = not self.bad
                self.left = int(self.rng.geometric(
                    self.ch.p_bad_to_good if self.bad else self.ch.p_good_to_bad))
            k = min(self.left, nbits - pos)
            out[pos:pos + k] = self.bad
            pos += k
            self.left -= k
        return out

    def draw(self, n, cs):
        if not n:
            return None, n, cs
        bad = self.states(n * 8)
        rate = np.where(bad, self.ch.ber_bad, self.ch.ber_good)
        hits = self.rng.random(len(bad)) < rate
        return ((lambda data: _flip(data, hits)) if np.count_nonzero(hits) else None), n, cs


class StuckAt(Injector):
    def _stick(self, data: bytes) -> bytes:
        b = bytearray(data)
        for pos in self.p["bits"]:
            if pos < len(b) * 8:
                mask = 0x80 >> (pos % 8)
                b[pos // 8] = (b[pos // 8] | mask) if self.p["value"] else (b[pos // 8] & ~mask)
        return bytes(b)

    def draw(self, n, cs):
        return self._stick, n, cs


class BitSlip(Injector):
    """A spurious clock edge at a random bit: that bit is sampled twice, everything after
    it arrives one bit late and the frame's last bit falls off the end."""

    def draw(self, n, cs):
        if not n or self.rng.random() >= self.p["p"]:
            return None, n, cs
        at = int(self.rng.integers(0, n * 8))

        def slip(data: bytes) -> bytes:
            bits = np.unpackbits(np.frombuffer(data, np.uint8))
            return np.packbits(np.concatenate((bits[:at + 1], bits[at:-1]))).tobytes()
        return slip, n, cs


class Truncate(Injector):
    """CS released early: only the first k bytes are clocked."""

    def draw(self, n, cs):
        if not n or self.rng.random() >= self.p["p"]:
            return None, n, cs
        k = self.p.get("keep_bytes")
        k = int(self.rng.integers(0, n)) if k is None else min(k, n - 1)
        return (lambda data: data[:k]), k, cs


class Misroute(Injector):
    def draw(self, n, cs):
        if cs is None or self.rng.random() >= self.p["p"]:
            return None, n, cs
        to = self.p.get("to_cs")
        if to is None:
            to = int(self.rng.integers(0, CS_COUNT - 1))
            to += to >= cs                        # any chip-select but its own
        return None, n, to


class Drop(Injector):
    def draw(self, n, cs):
        if self.rng.random() >= self.p["p"]:
            return None, n, cs
        return None, n, None


@dataclass
class Drawn:
    """A chain's draws for one frame: what it will do to the bytes, and the length and
    receiver the frame will have (known before the bytes are)."""

    effects: list
    n: int
    cs: int | None

    def apply(self, data: bytes) -> Delivery:
        data = bytes(data)
        for effect in self.effects:
            data = effect(data)
        return Delivery(data, self.cs)


_CLASSES = {"ber": Ber, "gilbert_elliott": GilbertElliott, "stuck_at": StuckAt,
            "bit_slip": BitSlip, "truncate": Truncate, "misroute": Misroute, "drop": Drop}


class FaultChain:
    """Per (direction, cs): the injectors in configured order, each its own generator."""

    def __init__(self, specs: list[FaultSpec] | tuple = (), run_seed: int = 0):
        self.run_seed = run_seed
        self.chains: dict[tuple[str, int], list[Injector]] = {
            (d, cs): [] for d in DIRECTIONS for cs in range(CS_COUNT)}
        for spec in specs:
            for d in spec.directions:
                for cs in spec.cs:
                    user = f"bus.faults.{spec.name}.{d}.cs{cs}"
                    rng = np.random.default_rng(seed_for(run_seed, user))
                    self.chains[(d, cs)].append(_CLASSES[spec.kind](spec, rng))

    def draw(self, direction: str, cs: int, n: int) -> Drawn:
        """The chain's random choices for a frame of n bytes sent to chip-select cs."""
        effects = []
        to: int | None = cs
        for inj in self.chains[(direction, cs)]:
            effect, n, to = inj.draw(n, to)
            if effect is not None:
                effects.append(effect)
        return Drawn(effects, n, to)

    def apply(self, direction: str, cs: int, data: bytes) -> Delivery:
        return self.draw(direction, cs, len(data)).apply(data)

    def empty(self) -> bool:
        return not any(self.chains.values())
