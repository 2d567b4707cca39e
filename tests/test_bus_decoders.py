"""The bus traces' decoders (docs/protocol.md P9.3, P9.4): sigrok's `mrowa` decoder over
bus.vcd and Wireshark's dissector over bus.pcap, each against the package's own codec —
their tables, any frame, and a run with bit errors read back by the real tools."""

from __future__ import annotations

import json
import re
import shutil
import struct
import subprocess

import pytest
from hypothesis import given
from hypothesis import strategies as st

from mrowa.bus.sigrok.mrowa import frames
from mrowa.bus.trace import FRAMES_NAME, PCAP_NAME, VCD_NAME, PcapWriter
from mrowa.cli import main
from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.codec import Codec, FrameError
from mrowa.firmware.protocol.crc import CATALOGUE, computed_check

pytestmark = pytest.mark.xdist_group("traced-run")    # the module's run made once, on one worker

LUA = __import__("mrowa.bus.wireshark", fromlist=["x"]).__path__[0] + "/mrowa.lua"
CRC_NAMES = [s.name for s in CATALOGUE]


# -- the decoders' tables are the spec's ------------------------------------------------

def test_the_decoders_tables_are_the_packages():
    assert list(frames.CRCS) == CRC_NAMES                          # the pcap's crc id order
    for spec in CATALOGUE:
        assert frames.CRCS[spec.name] == (spec.width, spec.poly, spec.init, spec.refin,
                                          spec.refout, spec.xorout)
        if spec.width:
            assert frames.crc_of(spec.name, b"123456789") == computed_check(spec) == spec.check
    assert {code: name for code, (name, _p) in frames.COMMANDS.items()} == {c.value: c.name for c in C.Cmd}
    assert frames.RESULTS == {r.value: r.name for r in C.Result}
    assert frames.FLAGS == tuple(f.name for f in sorted(C.Flag, key=lambda f: f.value))
    lua = open(LUA, encoding="utf-8").read()
    rows = re.findall(r'\{"(CRC-[^"]+|none)", (\d+), (0x[0-9A-F]+|0), (0x[0-9A-F]+|0), (true|false), (0x[0-9A-F]+|0)\}', lua)
    assert [(n, int(w), int(p, 0), int(i, 0), r == "true", int(x, 0)) for n, w, p, i, r, x in rows] == \
        [(s.name, s.width, s.poly, s.init, s.refin, s.xorout) for s in CATALOGUE]
    for c in C.Cmd:
        assert f'[0x{c.value:02X}] = "{c.name}"' in lua
    for r in C.Result:
        assert f'[0x{r.value:02X}] = "{r.name}"' in lua


# -- any frame: the decoder reads what the codec wrote, and its CRC verdict -------------

COMMANDS = st.one_of(
    st.builds(C.FootTarget, st.integers(-3000, 3000).map(lambda v: v / 10), st.integers(-3000, 3000).map(lambda v: v / 10),
              st.integers(-3000, 3000).map(lambda v: v / 10), st.integers(1, 10_000)),
    st.builds(C.JointTargets, st.integers(-18000, 18000).map(lambda v: v / 100),
              st.integers(-18000, 18000).map(lambda v: v / 100),
              st.integers(-18000, 18000).map(lambda v: v / 100), st.integers(1, 10_000)),
    st.builds(C.SetGains, st.integers(0, 0x7FFF).map(lambda v: v / 256), st.integers(0, 0x7FFF).map(lambda v: v / 256),
              st.integers(1, 7)),
    st.builds(C.SetWatchdog, st.integers(0, 10_000)),
    st.sampled_from([C.Nop(), C.TorqueEnable(), C.TorqueDisable(), C.Hold(), C.Reset(),
                     C.EmergencyStop(), C.ClearFaults()]),
)


def wire_fields(cmd) -> dict:
    """The command's fields as the decoder prints them (the spec's units and places)."""
    places = {"x_mm": 1, "y_mm": 1, "z_mm": 1, "q1_deg": 2, "q2_deg": 2, "q3_deg": 2, "kp": 4, "kd": 4}
    out = {}
    for k, v in vars(cmd).items():
        name = {"joints": "joints"}.get(k, k)
        out[name] = f"{v:.{places[k]}f}" if k in places else str(v)
    return out


@given(crc=st.sampled_from(CRC_NAMES), leg=st.integers(1, 6), seq=st.integers(0, 255), cmd=COMMANDS,
       flip=st.one_of(st.none(), st.integers(0, 8 * 19 - 1)))
def test_any_request_reads_as_the_codec_wrote_it_and_any_flip_is_judged_as_the_codec_does(crc, leg, seq, cmd, flip):
    codec = Codec(crc)
    frame = bytearray(codec.encode_request(leg, seq, cmd))
    if flip is not None and flip < 8 * len(frame):
        frame[flip // 8] ^= 0x80 >> (flip % 8)
    d = frames.request(bytes(frame), leg, crc)
    try:
        codec.open_request(leg, bytes(frame))
        codec_crc_ok = True
    except FrameError as e:
        codec_crc_ok = "CRC" not in type(e).__name__ and "Crc" not in type(e).__name__
    assert d["crc_ok"] == codec_crc_ok
    if bytes(frame) == codec.encode_request(leg, seq, cmd):
        assert d["crc_ok"] and d["problem"] is None and d["seq"] == seq
        assert d["command"] == C.Cmd(cmd.code).name
        assert d["fields"] == wire_fields(cmd)
    # another leg's data ID never passes (P2.4), but with no CRC at all
    if crc != "none":
        assert not frames.request(bytes(frame), leg % 6 + 1, crc)["crc_ok"]


@given(leg=st.integers(1, 6), seq=st.integers(0, 255), result=st.sampled_from(list(C.Result)),
       flags=st.integers(0, 255), counts=st.tuples(st.integers(0, 255), st.integers(0, 255)),
       q=st.tuples(*[st.integers(-18000, 18000)] * 3))
def test_any_response_reads_as_the_codec_wrote_it(leg, seq, result, flags, counts, q):
    codec = Codec()
    status = C.Status(seq, leg, int(C.Cmd.FOOT_TARGET), result, C.Flag(flags), counts[0], counts[1], q)
    d = frames.response(codec.encode_response(leg, status), leg)
    assert d["crc_ok"] and d["problem"] is None and d["seq"] == seq
    assert d["fields"]["result"] == result.name and d["fields"]["leg_echo"] == str(leg)
    assert d["fields"]["crc_errors"] == str(counts[0]) and d["fields"]["rejects"] == str(counts[1])
    assert [d["fields"][f"q{k}_deg"] for k in (1, 2, 3)] == [f"{v / 100:.2f}" for v in q]
    names = [f.name for f in C.Flag if flags & f.value]
    assert set(d["fields"]["flags"].split("|")) == (set(names) or {"-"})
    # the master's other checks (P4.8), as the codec makes them
    other = leg % 6 + 1
    wrong_echo = codec.encode_response(other, C.Status(seq, other, 1, result, C.Flag(flags), 0, 0, q))
    d2 = frames.response(wrong_echo, other)
    assert d2["problem"] is None                 # its own leg's: fine
    forged = bytearray(wrong_echo[:15])
    forged[3] = leg                              # a leg echo that is not the data ID's leg
    forged = codec.seal(0xB0 + other, bytes(forged))
    assert "leg echo" in frames.response(forged, other)["problem"]
    with pytest.raises(FrameError):
        codec.decode_response(other, forged)


# -- a run with bit errors, read back by sigrok-cli and tshark --------------------------

@pytest.fixture(scope="module")
def traced_run(tmp_path_factory):
    from mrowa.cluster import inprocess
    from mrowa.cluster.options import RunOptions
    out = tmp_path_factory.mktemp("traced")
    r = inprocess.run(RunOptions(duration_s=0.4, ber=1e-3, seed=3, out_dir=str(out), vcd=True, pcap=True))
    rows = [json.loads(line) for line in (out / FRAMES_NAME).read_text().splitlines()]
    return out, r, rows


def installed(tmp_path):
    sig, wsh = tmp_path / "sigrok", tmp_path / "wireshark"
    assert main(["trace", "install", "--sigrok-dir", str(sig), "--wireshark-dir", str(wsh)]) == 0
    return sig, wsh


def test_the_pcap_holds_every_transfer_as_the_log_has_it(traced_run):
    out, _r, rows = traced_run
    data = (out / PCAP_NAME).read_bytes()
    magic, major, minor, _tz, _sig, snap, link = struct.unpack("<IHHiIII", data[:24])
    assert (magic, major, minor, link) == (PcapWriter.MAGIC_NS, 2, 4, 147)
    i, got = 24, []
    while i < len(data):
        sec, ns, n, orig = struct.unpack("<IIII", data[i:i + 16])
        body = data[i + 16:i + 16 + n]
        version, cs, leg, crc_id, n_mosi, n_miso, dur = PcapWriter.HEADER.unpack(body[:12])
        got.append((sec * 10**9 + ns, cs, body[12:12 + n_mosi].hex(), body[12 + n_mosi:].hex(), crc_id, dur))
        i += 16 + n
    assert [(g[0], g[1], g[3]) for g in got] == [(r["t_ns"], r["cs"], r["miso"]) for r in rows]
    assert all(g[2] == (r["mosi"] or r["sent_mosi"][:len(r["miso"])]) for g, r in zip(got, rows))
    assert {g[4] for g in got} == {CRC_NAMES.index(frames.DEFAULT_CRC)}
    assert all(g[5] == r["end_ns"] - r["t_ns"] for g, r in zip(got, rows))


def legs_rows(rows, cs):
    return [r for r in rows if r["cs"] == cs and r["cs_seen"] >> cs & 1]


@pytest.mark.needs_tool("sigrok-cli")
def test_sigrok_reads_every_frame_of_the_vcd_as_the_log_has_it(traced_run, tmp_path):
    out, _r, rows = traced_run
    sig, _w = installed(tmp_path)
    bad = 0
    for cs in range(6):
        leg = cs + 1
        p = subprocess.run(
            [shutil.which("sigrok-cli"), "-I", "vcd:compress=10000", "-i", str(out / VCD_NAME), "-P",
             f"spi:clk=SCLK:mosi=MOSI:miso=MISO:cs=CS{cs},mrowa:leg={leg}", "-A", "mrowa=request:response"],
            capture_output=True, text=True, timeout=600, env={"SIGROKDECODE_DIR": str(sig), "PATH": "/usr/bin:/bin"})
        assert p.returncode == 0, p.stderr
        lines = [line.split(": ", 1)[1] for line in p.stdout.splitlines() if line.startswith("mrowa-1: ")]
        want = []
        for r in legs_rows(rows, cs):
            want.append(frames.request(bytes.fromhex(r["mosi"]), leg)["text"])
            want.append(frames.response(bytes.fromhex(r["miso"]), leg)["text"])
        assert lines == want, f"CS{cs}"
        bad += sum("CRC BAD" in line for line in lines)
        # and the ledger's judgement (P9.2): a request marked bad was corrupted on the
        # wire and rejected; a clean one reads ok
        for r in legs_rows(rows, cs):
            mosi_ok = frames.request(bytes.fromhex(r["mosi"]), leg)["crc_ok"]
            if not mosi_ok:
                assert r["verdict"]["mosi"] == "corrupted-rejected", r
            if r["verdict"]["mosi"].startswith("clean"):
                assert mosi_ok, r
    assert bad > 0                            # the run's bit errors were read as such


@pytest.mark.needs_tool("tshark")
def test_tshark_reads_every_frame_of_the_pcap_as_the_log_has_it(traced_run, tmp_path):
    out, _r, rows = traced_run
    _s, wsh = installed(tmp_path)
    fields = ["mrowa.cs", "mrowa.leg", "mrowa.req.seq", "mrowa.req.command", "mrowa.req.crc_ok",
              "mrowa.req.x_mm", "mrowa.req.move_ms", "mrowa.rsp.seq", "mrowa.rsp.result",
              "mrowa.rsp.crc_ok", "mrowa.rsp.q2_deg"]
    cmd = [shutil.which("tshark"), "-X", f"lua_script:{wsh / 'mrowa.lua'}", "-r", str(out / PCAP_NAME),
           "-T", "fields", "-E", "occurrence=f"]
    for f in fields:
        cmd += ["-e", f]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert p.returncode == 0, p.stderr
    got = [dict(zip(fields, line.split("\t"))) for line in p.stdout.splitlines()]
    assert len(got) == len(rows)
    bad = 0
    for g, r in zip(got, rows):
        assert int(g["mrowa.cs"]) == r["cs"]
        if r["cs"] == 6:
            assert g["mrowa.leg"] == "0"
            continue
        leg = r["cs"] + 1
        q = frames.request(bytes.fromhex(r["mosi"]), leg)
        s = frames.response(bytes.fromhex(r["miso"]), leg)
        assert g["mrowa.req.crc_ok"] == ("1" if q["crc_ok"] else "0")
        assert g["mrowa.rsp.crc_ok"] == ("1" if s["crc_ok"] else "0")
        bad += (not q["crc_ok"]) + (not s["crc_ok"])
        assert int(g["mrowa.req.seq"]) == q["seq"] and int(g["mrowa.rsp.seq"]) == s["seq"]
        assert int(g["mrowa.req.command"], 16) == bytes.fromhex(r["mosi"])[3]
        assert frames.RESULTS[int(g["mrowa.rsp.result"], 16)] == s["fields"]["result"]
        assert float(g["mrowa.rsp.q2_deg"]) == pytest.approx(float(s["fields"]["q2_deg"]))
        if "x_mm" in q["fields"]:
            assert float(g["mrowa.req.x_mm"]) == pytest.approx(float(q["fields"]["x_mm"]))
            assert int(g["mrowa.req.move_ms"]) == int(q["fields"]["move_ms"])
    assert bad > 0


@pytest.mark.needs_tool("tshark")
def test_the_dissectors_crc_is_the_spec_s_for_a_reflected_32_bit_crc_with_either_bit_library(tmp_path):
    """CRC-32/ISO-HDLC (reflected, 32 bits: the field LSB byte first, P3.3) at a BER that
    spoils most frames, through Lua 5.2's bit32 and through Wireshark's BitOp (what a Lua
    5.4 build has): both read every frame's CRC as frames.py does."""
    from mrowa.cluster import inprocess
    from mrowa.cluster.options import RunOptions
    crc = "CRC-32/ISO-HDLC"
    inprocess.run(RunOptions(duration_s=0.3, ber=1e-2, seed=3, crc=crc, out_dir=str(tmp_path), pcap=True))
    rows = [json.loads(line) for line in (tmp_path / FRAMES_NAME).read_text().splitlines()]
    want = ["\t".join(("1" if frames.request(bytes.fromhex(r["mosi"]), r["cs"] + 1, crc)["crc_ok"] else "0",
                       "1" if frames.response(bytes.fromhex(r["miso"]), r["cs"] + 1, crc)["crc_ok"] else "0"))
            if r["cs"] < 6 else "\t" for r in rows]
    assert {"0\t0", "1\t1"} <= set(want)
    no_bit32 = tmp_path / "no_bit32.lua"
    no_bit32.write_text(f"bit32 = nil\ndofile({json.dumps(LUA)})\n")
    for script in (LUA, str(no_bit32)):
        p = subprocess.run([shutil.which("tshark"), "-X", f"lua_script:{script}", "-r", str(tmp_path / PCAP_NAME),
                            "-T", "fields", "-e", "mrowa.req.crc_ok", "-e", "mrowa.rsp.crc_ok"],
                           capture_output=True, text=True, timeout=600)
        assert p.returncode == 0, p.stderr
        assert p.stdout.splitlines() == want, script
