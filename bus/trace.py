"""Traces of the bus (DESIGN.md §4, docs/protocol.md P9): a JSON-lines frame log and a
VCD waveform (SCLK, MOSI, MISO, CS0..CS6; CS active low, timescale 1 ns) that
sigrok-cli's `spi` decoder reads back to the logged bytes: the legs' chip-selects in SPI
mode 0, the IMU's (CS6) in mode 3, where SCLK idles high. A run writing traces into a
folder names them frames.jsonl and bus.vcd.

Each trace is written to a temporary name and renamed when closed (mrowa/outfiles.py):
a trace under its name is whole. A write that fails (a full disk) gives the trace up,
its temporary file removed, and sets `error`; `close()` then raises it (OutputError).

The waveform shows each line as its receiver saw it: CSn low only where a leg saw its
chip-select, MOSI as the receiving leg clocked it in, MISO as the master clocked it in.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path

from mrowa.bus.faults import CS_COUNT, IMU_CS
from mrowa.bus.spi import TransferResult
from mrowa.firmware.protocol import adis16405 as imu
from mrowa.firmware.protocol.codec import FrameError
from mrowa.outfiles import StreamFile

FRAMES_NAME = "frames.jsonl"
VCD_NAME = "bus.vcd"
PCAP_NAME = "bus.pcap"


class _StreamTrace:
    """A trace written to its temporary name and committed whole (the module docstring)."""

    def __init__(self, path: str | Path, encoding: str | None):
        self.path = Path(path)
        self.f = StreamFile(self.path, encoding=encoding)

    @property
    def error(self) -> str | None:
        return self.f.error

    def abort(self) -> None:
        self.f.abort()

    def close(self) -> None:
        self.f.commit()


class FrameLog(_StreamTrace):
    """One JSON object per transfer."""

    def __init__(self, path: str | Path, decode: bool = True):
        super().__init__(path, "utf-8")
        self.decode = decode
        self._imu = ImuWords()

    def write(self, r: TransferResult, wire) -> None:
        if self.f.closed:
            return
        main = next((d for d in r.deliveries if d.to_cs == r.cs), r.deliveries[0])
        obj = {
            "t_ns": r.t_ns, "end_ns": r.end_ns, "cs": r.cs, "cs_mask": r.cs_mask,
            "cs_seen": r.cs_seen, "mosi": r.mosi.hex(), "miso": r.miso.hex(),
            "sent_mosi": r.sent_mosi.hex(), "sent_miso": r.sent_miso.hex(),
            "mosi_to": main.to_cs, "result": main.result,
            "verdict": {"mosi": main.frame_class.value, "miso": r.miso_class.value},
        }
        if len(r.deliveries) > 1:
            obj["deliveries"] = [{"to_cs": d.to_cs, "mosi": d.data.hex(), "result": d.result,
                                  "verdict": d.frame_class.value} for d in r.deliveries]
        if self.decode:
            obj["decoded"] = self._imu.decode(r) if r.cs == IMU_CS else _decode(r, wire)
        self.f.write(json.dumps(obj, separators=(",", ":")) + "\n")


def _decode(r: TransferResult, wire) -> dict:
    out: dict = {}
    leg = r.cs + 1
    try:
        req = wire.codec.decode_request(leg, r.sent_mosi)
        out["request"] = {"seq": req.seq, "command": type(req.command).__name__,
                          "fields": {k: v for k, v in vars(req.command).items()}}
    except FrameError as e:
        out["request"] = {"error": str(e)}
    try:
        st = wire.codec.decode_response(leg, r.miso)
        out["response"] = {"seq": st.seq, "command": st.command, "result": st.result.name,
                           "flags": int(st.flags), "crc_errors": st.crc_errors,
                           "rejects": st.rejects, "q_cdeg": list(st.q_cdeg)}
    except FrameError as e:
        out["response"] = {"error": str(e)}
    return out


class ImuWords:
    """The IMU's transfers in words (docs/imu.md): each MOSI word as a command, each MISO
    word as the answer it carries, following the pipeline across transfers (a word's
    answer comes out in the next one) and the bursts' 12 data words."""

    def __init__(self):
        self.pending = "idle"             # what the next MISO word answers
        self.sens_avg = 0x0402            # the part's default; followed through its writes

    def decode(self, r: TransferResult) -> dict:
        words = [int.from_bytes(r.sent_mosi[i:i + 2], "big") for i in range(0, len(r.sent_mosi) - 1, 2)]
        miso = [int.from_bytes(r.miso[i:i + 2], "big") for i in range(0, len(r.miso) - 1, 2)]
        out = {"mosi": [imu.describe(w) for w in words[:1]], "miso": []}
        if words and words[0] == imu.BURST_CMD:
            out["mosi"] = ["burst"]
            out["miso"] = [self._answer(miso[0])] if miso else []
            for addr, w in zip(imu.BURST, miso[1:]):
                out["miso"].append({"register": imu.NAMES[addr], "word": f"{w:04x}",
                                    "nd": bool(w & imu.ND), "ea": bool(w & imu.EA),
                                    "value": imu.output_value(addr, w, self.sens_avg)})
            self.pending = "idle"
        else:
            if miso:
                out["miso"].append(self._answer(miso[0]))
            self.pending = imu.describe(words[0]) if words else "idle"
            if words and words[0] & 0x8000 and (words[0] >> 8) & 0x7E == imu.SENS_AVG:
                hi = (words[0] >> 8) & 1
                b = words[0] & 0xFF
                self.sens_avg = (self.sens_avg & 0xFF) | b << 8 if hi else (self.sens_avg & 0xFF00) | b
        if len(r.miso) % 2:
            out["cut_short"] = True
        return out

    def _answer(self, word: int) -> dict:
        return {"answers": self.pending, "word": f"{word:04x}"}


class VcdWriter(_StreamTrace):
    """Streams value changes; transfers arrive in time order (the wire enforces it)."""

    SIGNALS = ("SCLK", "MOSI", "MISO") + tuple(f"CS{c}" for c in range(CS_COUNT))

    def __init__(self, path: str | Path):
        super().__init__(path, "ascii")
        self.ids = {name: chr(33 + i) for i, name in enumerate(self.SIGNALS)}
        self.f.write("$date MROWA bus trace $end\n$version mrowa bus.trace $end\n"
                     "$timescale 1ns $end\n$scope module spi $end\n")
        for name in self.SIGNALS:
            self.f.write(f"$var wire 1 {self.ids[name]} {name} $end\n")
        self.f.write("$upscope $end\n$enddefinitions $end\n#0\n$dumpvars\n")
        self.level = {"SCLK": 0, "MOSI": 1, "MISO": 1, **{f"CS{c}": 1 for c in range(CS_COUNT)}}
        for name in self.SIGNALS:
            self.f.write(f"{self.level[name]}{self.ids[name]}\n")
        self.f.write("$end\n")
        self.t = 0

    def _at(self, t: int, changes: dict[str, int]) -> None:
        out = [f"{v}{self.ids[k]}" for k, v in changes.items() if self.level[k] != v]
        if not out:
            return
        if t < self.t:
            raise ValueError(f"VCD time going back: {t} < {self.t}")
        if t != self.t:
            self.f.write(f"#{t}\n")
        self.t = t
        self.level.update(changes)
        self.f.write("\n".join(out) + "\n")

    def write(self, r: TransferResult, wire) -> None:
        n = len(r.miso)
        if n == 0 or self.f.closed:
            return
        mosi = r.mosi if r.mosi else r.sent_mosi[:n]
        rate2 = 2 * r.bit_rate
        idle = 1 if r.mode == 3 else 0           # CPOL

        def half(k: int) -> int:     # half-bit edge k, integer ns, rounded up
            return r.t_ns + -(-k * 1_000_000_000 // rate2)

        if self.level["SCLK"] != idle:
            # the master switches the QSPI's clock polarity between queues, with every
            # chip-select high (the last transfer ended at least a frame gap ago)
            self._at(r.t_ns - 1, {"SCLK": idle})
        cs_low = {f"CS{c}": 0 for c in range(CS_COUNT) if r.cs_seen >> c & 1}
        for i in range(n * 8):
            mo = (mosi[i // 8] >> (7 - i % 8)) & 1
            mi = (r.miso[i // 8] >> (7 - i % 8)) & 1
            # data change on the falling edge, sampled on the rising one (modes 0 and 3);
            # in mode 3 the falling edge leads each bit, in mode 0 the clock is already low
            ch = {"SCLK": 0, "MOSI": mo, "MISO": mi}
            if i == 0:
                ch.update(cs_low)
                if idle:                          # CS falls with the clock still high
                    self._at(half(0), {"SCLK": 1, **cs_low})
                    self._at(half(0) + 1, {"SCLK": 0, "MOSI": mo, "MISO": mi})
                    self._at(half(1), {"SCLK": 1})
                    continue
            self._at(half(2 * i), ch)
            self._at(half(2 * i + 1), {"SCLK": 1})
        # the transfer ends: CS released, data lines idle high, the clock at its idle level
        self._at(half(2 * n * 8), {"SCLK": idle, "MOSI": 1, "MISO": 1,
                                   **{k: 1 for k in cs_low}})

    def close(self) -> None:
        if not self.f.closed:
            self.f.write(f"#{self.t + 1}\n")
        super().close()


class PcapWriter(_StreamTrace):
    """The transfers as a pcap file (docs/protocol.md P9.4), for Wireshark and tshark
    with the dissector in bus/wireshark/mrowa.lua: one record per chip-select period,
    stamped with its start in nanoseconds, link-layer type USER0 (147), each record a
    12-byte header then MOSI as the leg clocked it and MISO as the master clocked it.
    (The format is a 24-byte header and 16 bytes a record: struct does it, no library.)"""

    MAGIC_NS = 0xA1B23C4D            # nanosecond timestamps
    LINKTYPE_USER0 = 147
    VERSION = 1
    HEADER = struct.Struct(">BBBBHHI")   # version, cs, leg, crc id, len mosi, len miso, end − start ns

    def __init__(self, path: str | Path, crc_name: str):
        super().__init__(path, None)
        self.crc_id = pcap_crc_id(crc_name)
        self.f.write(struct.pack("<IHHiIII", self.MAGIC_NS, 2, 4, 0, 0, 65535, self.LINKTYPE_USER0))

    def write(self, r: TransferResult, wire) -> None:
        if self.f.closed:
            return
        mosi = r.mosi if r.mosi else r.sent_mosi[:len(r.miso)]
        leg = 0 if r.cs == IMU_CS else r.cs + 1
        body = self.HEADER.pack(self.VERSION, r.cs, leg, self.crc_id, len(mosi), len(r.miso),
                                min(r.end_ns - r.t_ns, 0xFFFFFFFF)) + mosi + r.miso
        sec, ns = divmod(r.t_ns, 1_000_000_000)
        self.f.write(struct.pack("<IIII", sec, ns, len(body), len(body)) + body)


def pcap_crc_id(name: str) -> int:
    """The CRC's number in a pcap record: its place in the catalogue (P3.1, `mrowa crc
    list`'s order), 0xFF for custom parameters."""
    from mrowa.firmware.protocol.crc import CATALOGUE, lookup
    spec = lookup(name)                  # checked before the run started
    return CATALOGUE.index(spec) if spec in CATALOGUE else 0xFF


class TraceDir:
    """Both traces in one folder (frames.jsonl, bus.vcd); attach to a wire's tracers."""

    def __init__(self, folder: str | Path, decode: bool = True):
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.frames = FrameLog(self.folder / FRAMES_NAME, decode=decode)
        self.vcd = VcdWriter(self.folder / VCD_NAME)

    def write(self, r: TransferResult, wire) -> None:
        self.frames.write(r, wire)
        self.vcd.write(r, wire)

    @property
    def error(self) -> str | None:
        return self.frames.error or self.vcd.error

    def abort(self) -> None:
        self.frames.abort()
        self.vcd.abort()

    def close(self) -> None:
        try:
            self.frames.close()
        finally:
            self.vcd.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
