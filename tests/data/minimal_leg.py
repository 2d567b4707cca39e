#!/usr/bin/env python3
"""A minimal leg node that is not MRÓWA's: the Python standard library only, written
from docs/node-link.md and docs/protocol.md. It speaks the node link (HELLO, WELCOME,
ADVANCE_LEG / ADVANCE_LEG_WINDOW, DONE_LEG / DONE_LEG_WINDOW, SHUTDOWN) and the SPI
frames with the default CRC (CRC-16/EN-13757), answering every good request with a
status frame, but it has no kinematics: it holds its joints where they were at its
first ADVANCE (a PD torque), whatever the master asks.

    minimal_leg.py --socket PATH --leg N        (the conformance COMMAND contract)
"""

import argparse
import socket
import struct
import sys

VERSION, HELLO, WELCOME, ADV, DONE, ADV_WIN, DONE_WIN, SHUTDOWN = 1, 0x01, 0x02, 0x10, 0x11, 0x12, 0x13, 0x30
HEADER = struct.Struct("<BBH")
ADV_LEG = struct.Struct("<q3d3dBB")
ADV_WIN_S = struct.Struct("<q3d3dB3d3d3dd3ddH")
KP_NM_PER_RAD, KD_NM_S_PER_RAD = 6.0, 0.4
FRAME_LEN = 17                      # 15 data bytes and a 16-bit CRC
TORQUE_ENABLED, FOOT_CONTACT = 0x01, 0x04


def crc16_en13757(data: bytes) -> int:
    """poly 0x3D65, init 0, not reflected, xorout 0xFFFF (check 0xC2B7)."""
    crc = 0
    for b in data:
        crc ^= b << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x3D65) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc ^ 0xFFFF


assert crc16_en13757(b"123456789") == 0xC2B7


class Leg:
    def __init__(self, leg: int):
        self.leg = leg
        self.hold = None
        self.register = bytes(FRAME_LEN)     # before the first request: nothing to say
        self.q = (0.0, 0.0, 0.0)
        self.contact = False

    def take(self, frame: bytes) -> bool:
        """One request: a status answer loaded if it is good (CRC, version, length)."""
        if len(frame) != FRAME_LEN:
            return False
        data, crc = frame[:15], int.from_bytes(frame[15:], "big")
        if crc16_en13757(bytes([0xA0 + self.leg]) + data) != crc or data[0] != VERSION:
            return False
        q_cdeg = [max(-32768, min(32767, round(a * 18000 / 3.141592653589793))) for a in self.q]
        flags = TORQUE_ENABLED | (FOOT_CONTACT if self.contact else 0)
        body = bytes([VERSION, 11, data[2], self.leg, data[3], 0x00, flags, 0, 0]) \
            + struct.pack(">3h", *q_cdeg)
        self.register = body + crc16_en13757(bytes([0xB0 + self.leg]) + body).to_bytes(2, "big")
        return True

    def torque(self, q, qd):
        if self.hold is None:
            self.hold = tuple(q)
        return [KP_NM_PER_RAD * (h - a) - KD_NM_S_PER_RAD * v for h, a, v in zip(self.hold, q, qd)]


def frames(data: bytes, off: int, n: int, head: struct.Struct):
    out = []
    for _ in range(n):
        *times, length = head.unpack_from(data, off)
        off += head.size
        out.append((*times, data[off:off + length]))
        off += length
    return out


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("--socket", required=True)
    p.add_argument("--leg", type=int, required=True)
    args = p.parse_args()
    leg = Leg(args.leg)
    s = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    s.connect(args.socket)
    import os
    s.send(HEADER.pack(VERSION, HELLO, 0) + struct.pack("<BBHI", 1, args.leg, FRAME_LEN, os.getpid()))
    welcome = s.recv(65536)
    if not welcome:
        return 0
    quantum_ns, t_ns = struct.unpack_from("<qq", welcome, HEADER.size)
    while True:
        msg = s.recv(65536)
        if not msg or msg[1] == SHUTDOWN:
            return 0
        if msg[1] == ADV:
            v = ADV_LEG.unpack_from(msg, HEADER.size)
            leg.q, leg.contact = v[1:4], bool(v[7])
            verdicts = [leg.take(f) for _t, f in frames(msg, HEADER.size + ADV_LEG.size, v[8], struct.Struct("<qH"))]
            tq = leg.torque(v[1:4], v[4:7])
            s.send(HEADER.pack(VERSION, DONE, 0) + struct.pack("<3d3dHB", *tq, *leg.hold, 0, len(verdicts))
                   + bytes(verdicts) + struct.pack("<H", FRAME_LEN) + leg.register)
            t_ns = v[0]
        elif msg[1] == ADV_WIN:
            v = ADV_WIN_S.unpack_from(msg, HEADER.size)
            leg.q, leg.contact = v[1:4], bool(v[7])
            t_end = v[0]
            verdicts, registers = [], []
            for take_ns, _t, f in frames(msg, HEADER.size + ADV_WIN_S.size, v[22], struct.Struct("<qqH")):
                ok = leg.take(f)
                verdicts.append(ok)
                if ok:
                    registers.append((take_ns, leg.register))
            n = (t_end - t_ns) // quantum_ns
            tq = leg.torque(v[1:4], v[4:7])
            out = [HEADER.pack(VERSION, DONE_WIN, 0), struct.pack("<3dHHB", *leg.hold, n, len(verdicts), len(registers)),
                   struct.pack("<3d", *tq) * n, bytes(verdicts)]
            for t, reg in registers:
                out += [struct.pack("<qH", t, len(reg)), reg]
            s.send(b"".join(out))
            t_ns = t_end
        else:
            print(f"minimal leg {args.leg}: unexpected message type {msg[1]:#x}", file=sys.stderr)
            return 1


if __name__ == "__main__":
    sys.exit(main())
