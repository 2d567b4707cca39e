"""Traces (docs/protocol.md P9.3): the JSON-lines frame log, and the VCD that sigrok-cli's
SPI decoder reads back to exactly the logged bytes, one decode run per chip-select."""

import json
import shutil
import subprocess

import pytest

from mrowa.bus.faults import FaultChain, parse_faults
from mrowa.bus.spi import SpiWire
from mrowa.bus.trace import FRAMES_NAME, VCD_NAME, TraceDir
from mrowa.config import Where
from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.codec import Codec
from mrowa.firmware.protocol.master import LegLink
from mrowa.firmware.protocol.slave import LegEndpoint

CODEC = Codec()
FAULTS = [{"kind": "ber", "ber": 0.01}, {"kind": "bit_slip", "p": 0.1},
          {"kind": "truncate", "p": 0.1}, {"kind": "drop", "p": 0.05},
          {"kind": "misroute", "p": 0.05, "direction": "mosi"}]


def run_traced(folder, transfers=60):
    w = SpiWire(CODEC.frame_len, codec=CODEC,
                faults=FaultChain(parse_faults(FAULTS, Where("t.toml", "bus.faults")), 11))
    legs = [LegEndpoint(c + 1, CODEC) for c in range(6)]
    for c, leg in enumerate(legs):
        w.attach(c, leg)
    links = [LegLink(c + 1, CODEC) for c in range(6)]
    masks = {7: 0, 13: 0b000011, 29: 0b110000}       # chip-select faults too
    t = 0
    with TraceDir(folder) as tr:
        w.tracers.append(tr)
        for k in range(transfers):
            c = k % 6
            cmd = C.FootTarget(100.0, k, -100.0, 200) if k % 2 else C.Nop()
            r = w.transfer(c, links[c].request(cmd), t, cs_mask=masks.get(k))
            t = r.end_ns + 3_000
    w.ledger.check()
    return w


def test_p9_3_frame_log_fields(tmp_path):
    run_traced(tmp_path)
    rows = [json.loads(line) for line in (tmp_path / FRAMES_NAME).read_text().splitlines()]
    assert len(rows) == 60
    for r in rows:
        for key in ("t_ns", "cs", "mosi", "miso", "sent_mosi", "sent_miso", "verdict"):
            assert key in r
        assert set(r["verdict"]) == {"mosi", "miso"}
        bytes.fromhex(r["mosi"]), bytes.fromhex(r["miso"])
    assert rows[0]["decoded"]["response"]["result"] == "NO_PREVIOUS"
    assert [r["t_ns"] for r in rows] == sorted(r["t_ns"] for r in rows)
    verdicts = {r["verdict"]["mosi"] for r in rows}
    assert {"clean-accepted", "corrupted-rejected"} <= verdicts


def _decode(vcd, cs, line, mode=0):
    cpol, cpha = mode >> 1, mode & 1
    out = subprocess.run(
        # idle stretches cut to 10 µs: the samples are the VCD's nanoseconds, and a
        # trace with the IMU's 20 ms ticks in it would be 10⁹ of them, mostly idle
        [shutil.which("sigrok-cli"), "-I", "vcd:compress=10000", "-i", str(vcd), "-P",
         f"spi:clk=SCLK:mosi=MOSI:miso=MISO:cs=CS{cs}:cpol={cpol}:cpha={cpha}:bitorder=msb-first",
         "-B", f"spi={line}"], capture_output=True, timeout=600)   # a hang guard
    assert out.returncode == 0, out.stderr.decode()
    return out.stdout


@pytest.mark.needs_tool("sigrok-cli")            # tests/conftest.py: fails under CI=true
def test_p9_3_vcd_decodes_to_the_frame_log(tmp_path):
    run_traced(tmp_path)
    rows = [json.loads(line) for line in (tmp_path / FRAMES_NAME).read_text().splitlines()]
    vcd = tmp_path / VCD_NAME
    for cs in range(6):
        mine = [r for r in rows if r["cs_seen"] >> cs & 1]
        assert mine, f"CS{cs} never selected"
        want_mosi = b"".join(bytes.fromhex(r["mosi"]) for r in mine)
        want_miso = b"".join(bytes.fromhex(r["miso"]) for r in mine)
        assert _decode(vcd, cs, "mosi") == want_mosi, f"CS{cs} MOSI"
        assert _decode(vcd, cs, "miso") == want_miso, f"CS{cs} MISO"
    # the run had faults in it, so the check covered damaged and short frames too
    assert any(len(r["miso"]) < 34 for r in rows)
    assert any(r["mosi"] != r["sent_mosi"] for r in rows)


@pytest.mark.needs_tool("sigrok-cli")
def test_p9_3_the_imu_on_cs6_decodes_in_mode_3_beside_the_legs_in_mode_0(tmp_path):
    """The IMU's transfers (SPI mode 3, SCLK idling high, 16-bit words) and the legs'
    (mode 0) in one VCD: sigrok reads each chip-select in its own mode back to the log."""
    from mrowa.cluster.runsetup import CS_MODES
    from mrowa.cluster.worldloop import IMU_GAP_NS
    from mrowa.firmware.master.imu import IMU_CS, ImuDriver
    from mrowa.plant.imu.adis16405 import Adis16405
    from mrowa.plant.imu.truth import G_M_S2, TruthLog

    truth = TruthLog(capacity=2000)
    for k in range(1500):
        truth.append(k * 1_000_000, (0.0, 0.0, G_M_S2), (0.0, 0.0, 0.0), (0.0, 0.19e-4, -0.46e-4))
    w = SpiWire(CODEC.frame_len, codec=CODEC, cs_modes=CS_MODES)
    w.attach(0, LegEndpoint(1, CODEC))
    w.attach(IMU_CS, Adis16405(truth, 3, bit_rate_hz=w.rate_of(IMU_CS)))
    driver, link = ImuDriver(), LegLink(1, CODEC)
    with TraceDir(tmp_path) as tr:
        w.tracers.append(tr)
        back = []
        for tick in range(60):                   # 1.2 s: past the part's start-up, reading
            t = tick * 20_000_000
            driver.judge(back)
            back = []
            r = w.transfer(0, link.request(C.Nop()), t + 100_000)
            t_x = r.end_ns + 50_000
            for frame in driver.queue(t):
                r = w.transfer(IMU_CS, frame, t_x)
                back.append((r.t_ns, r.miso))
                t_x = r.end_ns + IMU_GAP_NS
    assert driver.state == "run"
    rows = [json.loads(line) for line in (tmp_path / FRAMES_NAME).read_text().splitlines()]
    vcd = tmp_path / VCD_NAME
    for cs in (0, IMU_CS):
        mine = [r for r in rows if r["cs_seen"] >> cs & 1]
        assert mine, f"CS{cs} never selected"
        mode = CS_MODES[cs][0] if cs in CS_MODES else 0
        assert mode == (3 if cs == IMU_CS else 0)
        for line in ("mosi", "miso"):
            want = b"".join(bytes.fromhex(r[line]) for r in mine)
            assert _decode(vcd, cs, line, mode) == want, f"CS{cs} {line.upper()}"
    # the mode is on the wire: SCLK idles high as CS6 falls (CPOL 1), low as CS0 falls
    assert _sclk_at_select(vcd) == {"CS0": {0}, "CS6": {1}}


def _sclk_at_select(vcd):
    """Each chip-select's falls in a VCD, and the levels SCLK had at them."""
    names, level, seen = {}, {}, {}
    for line in vcd.read_text().splitlines():
        if line.startswith("$var"):
            _, _, _, ident, name, _ = line.split()
            names[ident] = name
        elif line[:1] in "01" and line[1:] in names:
            name, v = names[line[1:]], int(line[0])
            if name.startswith("CS") and v == 0 and level.get(name) == 1:
                seen.setdefault(name, set()).add(level["SCLK"])
            level[name] = v
    return seen
