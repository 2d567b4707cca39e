"""The host link: COBS+CRC framing, messages, the UART wire and its faults, scripted
sessions, the master's command handling (docs/host-link.md)."""

import pytest

from mrowa.bus.uart import UartFaults, UartFaultSpec, UartWire
from mrowa.config import Where
from mrowa.errors import InputError
from mrowa.firmware.protocol import host_frames as HF
from mrowa.firmware.protocol import host_messages as M
from mrowa.host.link import HostClient
from mrowa.host.session import parse_host_session


def test_frame_round_trip_has_no_zero_inside_and_one_delimiter():
    body = bytes(range(256))[:200]
    f = HF.encode(M.TELEMETRY, 7, body)
    assert f.endswith(b"\x00") and b"\x00" not in f[:-1]
    d = HF.Deframer()
    (fr,) = d.feed(f)
    assert (fr.kind, fr.seq, fr.body) == (M.TELEMETRY, 7, body)


def test_every_single_byte_corruption_is_dropped_and_counted():
    f = HF.encode(M.WALK, 1, M.pack_command(M.HostCommand(M.WALK, distance_mm=300.0)))
    bad = 0
    for i in range(len(f) - 1):
        for x in (0x01, 0x80, 0xFF):
            g = bytearray(f)
            g[i] ^= x
            d = HF.Deframer()
            got = d.feed(bytes(g) + HF.encode(M.STOP, 2, b""))
            # the damaged frame never comes out; the next one always does
            assert [fr.kind for fr in got] == [M.STOP], (i, x)
            bad += d.frames_dropped
    assert bad >= (len(f) - 1) * 3


def test_resynchronises_mid_stream_and_counts_junk():
    d = HF.Deframer()
    junk = bytes([0x55]) * 600                 # longer than any frame
    got = d.feed(b"\x13\x37" + b"\x00" + junk + b"\x00" + HF.encode(M.PING, 9, b""))
    assert [fr.seq for fr in got] == [9]
    assert d.dropped["too-long"] == 1 and d.frames_dropped == 2


def test_command_bodies_checked_for_length_type_and_range():
    with pytest.raises(HF.FrameDrop, match="length"):
        M.unpack_command(M.WALK, b"\x00\x00")
    with pytest.raises(HF.FrameDrop, match="type"):
        M.unpack_command(0x42, b"")
    with pytest.raises(HF.FrameDrop, match="range"):
        M.unpack_command(M.WALK, (0).to_bytes(4, "big") + (20000).to_bytes(2, "big"))
    c = M.HostCommand(M.DRIVE, step_mm=25.0, direction_deg=-90.0, turn_deg=0.0)
    assert M.unpack_command(M.DRIVE, M.pack_command(c)) == c


def test_telemetry_round_trip():
    legs = tuple(M.LegTelemetry(0x07, 3, (100, -200, 300), 1, 2, 3) for _ in range(6))
    t = M.Telemetry(1234, 1, M.F_POSE_OK, 5, 6, 7, 8, 9, (1.25, -2.5, 100.0),
                    (0.001, -0.002, 3.5), legs, 0b1011)
    c = HostClient()
    c.feed(HF.encode(M.TELEMETRY, 0, M.pack_telemetry(t)))
    assert c.telemetry == t


def test_the_telemetry_tells_which_recent_seqs_were_taken():
    """H4's taken mask: bit k is the command of seq last_seq - k, so a command lost
    between two taken ones shows as a clear bit (the count alone cannot place it); a
    PING's seq is no command's, and its bit stays clear."""
    from mrowa.firmware import gait
    from mrowa.firmware.master import walk
    from mrowa.firmware.master.host_link import HostLink
    from mrowa.geometry import default
    legs = default().legs
    link, host = HostLink(legs), HostClient()
    planner = walk.WalkPlanner(legs, gait.GaitTiming(), [])
    frames = [host.send(M.HostCommand(M.WALK, distance_mm=10.0)) for _ in range(3)]
    frames.append(host.send(M.HostCommand(M.PING)))
    frames.append(host.send(M.HostCommand(M.STOP)))
    for k in (0, 2, 3, 4):                       # seq 1 lost on the link
        link.on_rx(frames[k])
    link.tick(0, M.MasterState.STANDING, {}, planner)
    host.feed(link.take_tx())
    tel = host.telemetry
    assert (tel.last_seq, tel.commands_ok) == (4, 3)
    assert tel.taken_mask == 0b10101             # seqs 4, 2 and 0; 3 the PING, 1 lost


class Sink:
    def __init__(self, send=b""):
        self.got = bytearray()
        self.to_send = send

    def receive(self, t_ns, data):
        self.got += data

    def transmit(self, t_ns):
        out, self.to_send = self.to_send, b""
        return out


def test_uart_paces_at_the_baud_rate():
    host = Sink()
    wire = UartWire(host, baud=115_200)
    wire.exchange(1_000_000, bytes(100))          # 1 ms = 11.52 byte times
    assert len(host.got) == 11
    for k in range(2, 11):
        wire.exchange(k * 1_000_000, b"")
    assert len(host.got) == 100                   # 115.2 byte times by 10 ms
    # an idle line saves no time: a later burst is paced again
    for k in range(11, 100):
        wire.exchange(k * 1_000_000, b"")
    wire.exchange(100_000_000, bytes(50))
    assert len(host.got) == 100 + (1152 - 1140)   # one quantum's byte times, no more


def test_uart_faults_are_seeded_and_counted():
    def run(seed):
        host = Sink()
        wire = UartWire(host, faults=UartFaults([UartFaultSpec("byte_error", 0.05)], seed))
        for k in range(1, 200):
            wire.exchange(k * 1_000_000, bytes(range(1, 12)))
        return bytes(host.got), wire.counters()["injected"]["to_host"]["byte_error"]
    a, na = run(1)
    b, nb = run(1)
    c, _ = run(2)
    assert a == b and na == nb and a != c
    assert na == sum(x != y for x, y in zip(a, bytes(range(1, 12)) * 199))
    assert 0.03 < na / len(a) < 0.07


def test_session_table_parsed_and_bad_keys_named():
    s = parse_host_session({"baud": 57600, "commands": [
        {"at_s": 1.0, "drive": {"step_mm": 20}}, {"at_s": 0.5, "walk_mm": 100}],
        "faults": [{"kind": "drop", "rate": 0.01, "direction": "to_master"}]}, Where("s.toml", "host"))
    assert s.baud == 57600 and [c[1].kind for c in s.commands] == [M.WALK, M.DRIVE]
    assert s.faults[0].directions == ("to_master",)
    with pytest.raises(InputError, match=r"host\.commands\.0\.walk_mm"):
        parse_host_session({"commands": [{"walk_mm": "far"}]}, Where("s.toml", "host"))
    with pytest.raises(InputError, match=r"host\.faults\.0\.kind"):
        parse_host_session({"faults": [{"kind": "gremlin"}]}, Where("s.toml", "host"))
    with pytest.raises(InputError, match=r"'host\.speed'"):
        parse_host_session({"speed": 3}, Where("s.toml", "host"))


def test_node_link_carries_uart_bytes_and_stays_the_same_without():
    from mrowa.bus import nodelink as NL
    a = NL.AdvanceMaster(5_000_000, [(1, 2, b"\x01\x02")])
    plain = NL.pack_advance_master(a)
    assert NL.unpack_advance_master(plain) == a
    b = NL.AdvanceMaster(5_000_000, [(1, 2, b"\x01\x02")], uart=b"\x00abc\x00")
    packed = NL.pack_advance_master(b)
    assert packed[:len(plain)] == plain and NL.unpack_advance_master(packed) == b
    d = NL.DoneMaster(1, 0, (1.0, 2.0, 0.5), [True], [(0, 1, b"xy")], uart=b"\x05\x00")
    assert NL.unpack_done_master(NL.pack_done_master(d)) == d
    halted = NL.DoneMaster(2, 4, (1.0, 2.0, 0.5), [], [], 7, b"", (0.1, -0.2, 0.3), halt_cause=2)
    assert NL.unpack_done_master(NL.pack_done_master(halted)) == halted   # the halt's cause too
    with pytest.raises(NL.LinkError, match="UART block"):
        NL.unpack_done_master(NL.pack_done_master(d) + b"!")


def test_cli_bad_host_input_exits_2_naming_the_field(tmp_path, capsys):
    from mrowa.cli import main
    bad = tmp_path / "bad.toml"
    bad.write_text('[host]\n[[host.commands]]\nat_s = 1.0\nwalk_mm = "far"\n')
    assert main(["run", str(bad)]) == 2
    assert "host.commands.0.walk_mm" in capsys.readouterr().err
    assert main(["host", "--port", "70000"]) == 2
    assert "--port" in capsys.readouterr().err
