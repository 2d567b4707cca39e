"""The node link: the messages the world and the nodes exchange in lockstep quanta.

Specified in docs/node-link.md. Every message is one SOCK_SEQPACKET datagram, packed
with `struct` (little-endian) behind a 4-byte header: link version, message type, and a
16-bit field whose meaning the type gives. Nothing is pickled; a malformed message is
a LinkError naming what is wrong.
"""

from __future__ import annotations

import itertools
import math
import struct
from dataclasses import dataclass, field

import numpy as np

LINK_VERSION = 1

HELLO = 0x01
WELCOME = 0x02
ADVANCE_LEG = 0x10
DONE_LEG = 0x11
ADVANCE_LEG_WINDOW = 0x12
DONE_LEG_WINDOW = 0x13
ADVANCE_MASTER = 0x20
DONE_MASTER = 0x21
SHUTDOWN = 0x30

KIND_MASTER = 0
KIND_LEG = 1

_HEADER = struct.Struct("<BBH")
_HELLO = struct.Struct("<BBHI")          # kind, leg, frame_len, pid
_WELCOME = struct.Struct("<qq")          # quantum_ns, t0_ns
_ADV_LEG = struct.Struct("<q3d3dBB")     # t_end_ns, q, qd, contact, n_frames
_FRAME_IN = struct.Struct("<qH")         # t_ns, length   (then the bytes)
_DONE_LEG = struct.Struct("<3d3dHB")     # torque, q_ref, flags, n_verdicts
_ADV_WIN = struct.Struct("<q3d3dB3d3d3dd3ddH")  # t_end_ns, q, qd, contact, load inertia,
                                         # load torque, its rate, foot clearance, its
                                         # gradient in q, its rate from the body, n_frames
_FRAME_WIN = struct.Struct("<qqH")       # take_ns, t_ns, length   (then the bytes)
_DONE_WIN = struct.Struct("<3dHHB")      # q_ref, n_torques, n_verdicts, n_registers
_REGISTER = struct.Struct("<qH")         # t_ns the register was loaded, length
_ADV_MASTER = struct.Struct("<qB")       # t_end_ns, n_frames
_FRAME_MISO = struct.Struct("<qBH")      # t_ns, cs, length
_XFER = struct.Struct("<BBH")            # cs addressed, cs_mask driven low, length
_LEN = struct.Struct("<H")

MAX_MESSAGE = 65536
# the most UART bytes the world lets wait for an idle master before it wakes it for them
# (an ADVANCE_MASTER carries these and at most one quantum's more: far below MAX_MESSAGE
# at any baud the host link takes, 3 Mbaud being 300 bytes a millisecond)
UART_BLOCK_MAX = 16384


class LinkError(ValueError):
    """A node-link message that does not parse."""


def _header(msg_type: int, aux: int = 0) -> bytes:
    return _HEADER.pack(LINK_VERSION, msg_type, aux)


def message_type(data: bytes) -> int:
    if len(data) < _HEADER.size:
        raise LinkError(f"message of {len(data)} bytes is shorter than the 4-byte header")
    version, msg_type, _ = _HEADER.unpack_from(data)
    if version != LINK_VERSION:
        raise LinkError(f"node-link version {version}, expected {LINK_VERSION}")
    return msg_type


def _expect(data: bytes, msg_type: int) -> int:
    got = message_type(data)
    if got != msg_type:
        raise LinkError(f"expected message type 0x{msg_type:02x}, got 0x{got:02x}")
    return _HEADER.size


# -- HELLO / WELCOME / SHUTDOWN ------------------------------------------------------

@dataclass(frozen=True)
class Hello:
    kind: int
    leg: int
    frame_len: int
    pid: int


def pack_hello(h: Hello) -> bytes:
    return _header(HELLO) + _HELLO.pack(h.kind, h.leg, h.frame_len, h.pid)


def unpack_hello(data: bytes) -> Hello:
    off = _expect(data, HELLO)
    try:
        return Hello(*_HELLO.unpack_from(data, off))
    except struct.error as e:
        raise LinkError(f"HELLO: {e}") from None


def pack_welcome(quantum_ns: int, t0_ns: int = 0) -> bytes:
    return _header(WELCOME) + _WELCOME.pack(quantum_ns, t0_ns)


def unpack_welcome(data: bytes) -> tuple[int, int]:
    off = _expect(data, WELCOME)
    try:
        return _WELCOME.unpack_from(data, off)
    except struct.error as e:
        raise LinkError(f"WELCOME: {e}") from None


def pack_shutdown(reason: int = 0) -> bytes:
    return _header(SHUTDOWN, reason)


# -- leg --------------------------------------------------------------------------------

@dataclass
class AdvanceLeg:
    t_end_ns: int
    q_rad: tuple[float, float, float]
    qd_rad_s: tuple[float, float, float]
    foot_contact: bool
    frames: list[tuple[int, bytes]] = field(default_factory=list)   # (t_ns, MOSI bytes)


def pack_advance_leg(a: AdvanceLeg) -> bytes:
    parts = [_header(ADVANCE_LEG),
             _ADV_LEG.pack(a.t_end_ns, *a.q_rad, *a.qd_rad_s, 1 if a.foot_contact else 0,
                           len(a.frames))]
    for t_ns, frame in a.frames:
        parts.append(_FRAME_IN.pack(t_ns, len(frame)))
        parts.append(frame)
    return b"".join(parts)


_HEADER_ADV_LEG = _HEADER.pack(LINK_VERSION, ADVANCE_LEG, 0)


def _frames(data: bytes, off: int, n: int, head: struct.Struct, what: str):
    out = []
    for _ in range(n):
        if off + head.size > len(data):
            raise LinkError(f"{what}: frame header runs past the message end")
        fields = head.unpack_from(data, off)
        off += head.size
        length = fields[-1]
        if off + length > len(data):
            raise LinkError(f"{what}: frame of {length} bytes runs past the message end")
        out.append((*fields[:-1], bytes(data[off:off + length])))
        off += length
    return out, off


def pack_advance_leg_fast(t_end_ns: int, q, qd, contact: bool, frames) -> bytes:
    """pack_advance_leg without the dataclass: q and qd are 3 floats each (the world's
    per-quantum hot path)."""
    head = _HEADER_ADV_LEG + _ADV_LEG.pack(t_end_ns, q[0], q[1], q[2], qd[0], qd[1], qd[2],
                                           1 if contact else 0, len(frames))
    if not frames:
        return head
    parts = [head]
    for t_ns, frame in frames:
        parts.append(_FRAME_IN.pack(t_ns, len(frame)))
        parts.append(frame)
    return b"".join(parts)


def unpack_advance_leg(data: bytes) -> AdvanceLeg:
    off = _expect(data, ADVANCE_LEG)
    try:
        v = _ADV_LEG.unpack_from(data, off)
    except struct.error as e:
        raise LinkError(f"ADVANCE_LEG: {e}") from None
    off += _ADV_LEG.size
    frames, off = _frames(data, off, v[8], _FRAME_IN, "ADVANCE_LEG")
    if off != len(data):
        raise LinkError(f"ADVANCE_LEG: {len(data) - off} trailing bytes")
    return AdvanceLeg(v[0], v[1:4], v[4:7], bool(v[7]), frames)


def unpack_advance_leg_fast(data: bytes):
    """(t_end_ns, q (3 floats), qd (3 floats), contact, frames) without the dataclass."""
    if len(data) < _HEADER.size + _ADV_LEG.size or data[0] != LINK_VERSION or data[1] != ADVANCE_LEG:
        return _as_tuple(unpack_advance_leg(data))          # the checked path raises
    v = _ADV_LEG.unpack_from(data, _HEADER.size)
    n = v[8]
    if n == 0:
        if len(data) != _HEADER.size + _ADV_LEG.size:
            raise LinkError(f"ADVANCE_LEG: {len(data) - _HEADER.size - _ADV_LEG.size} trailing bytes")
        return v[0], v[1:4], v[4:7], bool(v[7]), []
    return _as_tuple(unpack_advance_leg(data))


def _as_tuple(a: "AdvanceLeg"):
    return a.t_end_ns, tuple(a.q_rad), tuple(a.qd_rad_s), a.foot_contact, a.frames


@dataclass
class DoneLeg:
    torque_nm: tuple[float, float, float]
    q_ref_rad: tuple[float, float, float]      # telemetry: the servo loop's reference
    flags: int                                 # telemetry: the status flags (protocol.md)
    verdicts: list[bool]                       # per MOSI frame delivered: accepted?
    miso: bytes                                # what the leg clocks out at the next transfer


def pack_done_leg(d: DoneLeg) -> bytes:
    return b"".join([
        _header(DONE_LEG),
        _DONE_LEG.pack(*d.torque_nm, *d.q_ref_rad, d.flags, len(d.verdicts)),
        bytes(1 if v else 0 for v in d.verdicts),
        _LEN.pack(len(d.miso)), d.miso,
    ])


_HEADER_DONE_LEG = _HEADER.pack(LINK_VERSION, DONE_LEG, 0)
_NO_MISO = _LEN.pack(0)


def pack_done_leg_fast(torque, q_ref1: float, q_ref2: float, q_ref3: float, flags: int,
                       verdicts, miso: bytes) -> bytes:
    """pack_done_leg without the dataclass (the leg's per-quantum hot path)."""
    head = _HEADER_DONE_LEG + _DONE_LEG.pack(float(torque[0]), float(torque[1]), float(torque[2]),
                                             q_ref1, q_ref2, q_ref3, flags, len(verdicts))
    if not verdicts and not miso:
        return head + _NO_MISO
    return b"".join([head, bytes(1 if v else 0 for v in verdicts), _LEN.pack(len(miso)), miso])


_DONE_LEG_MIN = _HEADER.size + _DONE_LEG.size + _LEN.size


def unpack_done_leg_fast(data: bytes):
    """(torque, q_ref, flags, verdicts, miso) from a DONE_LEG, without the dataclass (the
    world's per-quantum hot path); anything unusual goes through the checked path."""
    if len(data) == _DONE_LEG_MIN and data[0] == LINK_VERSION and data[1] == DONE_LEG:
        v = _DONE_LEG.unpack_from(data, _HEADER.size)
        if v[7] == 0 and data[-2:] == _NO_MISO:
            return v[0:3], v[3:6], v[6], (), b""
    d = unpack_done_leg(data)
    return d.torque_nm, d.q_ref_rad, d.flags, d.verdicts, d.miso


def unpack_done_leg(data: bytes) -> DoneLeg:
    off = _expect(data, DONE_LEG)
    try:
        v = _DONE_LEG.unpack_from(data, off)
        off += _DONE_LEG.size
        n = v[7]
        verdicts = [b != 0 for b in data[off:off + n]]
        if len(verdicts) != n:
            raise LinkError("DONE_LEG: verdicts run past the message end")
        off += n
        (length,) = _LEN.unpack_from(data, off)
        off += _LEN.size
    except struct.error as e:
        raise LinkError(f"DONE_LEG: {e}") from None
    miso = bytes(data[off:off + length])
    if len(miso) != length or off + length != len(data):
        raise LinkError("DONE_LEG: MISO buffer length does not match the message")
    return DoneLeg(v[0:3], v[3:6], v[6], verdicts, miso)


# -- leg, windowed coupling (docs/node-link.md "Time and coupling") -----------------------

@dataclass
class AdvanceLegWindow:
    """Run the window up to t_end_ns: the leg's own joints start from the world's state
    and move against the load the world puts on them; frames are taken at their ticks."""

    t_end_ns: int
    q_rad: tuple[float, float, float]
    qd_rad_s: tuple[float, float, float]
    foot_contact: bool
    load_inertia_kg_m2: tuple[float, float, float]   # what the rest of the robot adds (inf: clamped)
    load_nm: tuple[float, float, float]              # the load torque at the window's start ...
    load_rate_nm_s: tuple[float, float, float]       # ... and how it changes over the window
    clearance_m: float                               # the foot above the ground below it ...
    clearance_per_rad: tuple[float, float, float]    # ... how the leg's joints move it (m/rad)
    clearance_rate_m_s: float                        # ... and how the body does, joints held
    frames: list[tuple[int, int, bytes]] = field(default_factory=list)   # (take_ns, t_ns, MOSI)


def pack_advance_leg_window(a: AdvanceLegWindow) -> bytes:
    parts = [_header(ADVANCE_LEG_WINDOW),
             _ADV_WIN.pack(a.t_end_ns, *a.q_rad, *a.qd_rad_s, 1 if a.foot_contact else 0,
                           *a.load_inertia_kg_m2, *a.load_nm, *a.load_rate_nm_s,
                           a.clearance_m, *a.clearance_per_rad, a.clearance_rate_m_s,
                           len(a.frames))]
    for take_ns, t_ns, frame in a.frames:
        parts.append(_FRAME_WIN.pack(take_ns, t_ns, len(frame)))
        parts.append(frame)
    return b"".join(parts)


def unpack_advance_leg_window(data: bytes) -> AdvanceLegWindow:
    off = _expect(data, ADVANCE_LEG_WINDOW)
    try:
        v = _ADV_WIN.unpack_from(data, off)
    except struct.error as e:
        raise LinkError(f"ADVANCE_LEG_WINDOW: {e}") from None
    off += _ADV_WIN.size
    frames, off = _frames(data, off, v[22], _FRAME_WIN, "ADVANCE_LEG_WINDOW")
    if off != len(data):
        raise LinkError(f"ADVANCE_LEG_WINDOW: {len(data) - off} trailing bytes")
    if v[7] > 1:
        raise LinkError(f"ADVANCE_LEG_WINDOW: foot switch {v[7]}, expected 0 or 1")
    return AdvanceLegWindow(v[0], v[1:4], v[4:7], bool(v[7]), v[8:11], v[11:14], v[14:17],
                            v[17], v[18:21], v[21], frames)


@dataclass
class DoneLegWindow:
    torque_nm: list | np.ndarray   # one (3,) row per quantum of the window, in order
    q_ref_rad: tuple[float, float, float]      # telemetry: the servo loop's reference at the end
    verdicts: list[bool]       # per MOSI frame of the ADVANCE: accepted?
    registers: list[tuple[int, bytes]] = field(default_factory=list)   # (t_ns loaded, bytes)


_TORQUES: dict[int, struct.Struct] = {}      # n quanta -> "<{3n}d"


def _torques(n: int) -> struct.Struct:
    s = _TORQUES.get(n)
    if s is None:
        s = _TORQUES[n] = struct.Struct(f"<{3 * n}d")
    return s


def pack_done_leg_window(d: DoneLegWindow) -> bytes:
    n = len(d.torque_nm)
    flat = list(itertools.chain.from_iterable(d.torque_nm))   # (struct: no numpy per window)
    if len(flat) != 3 * n:
        raise ValueError(f"DONE_LEG_WINDOW: {len(flat)} torques for {n} quanta of 3 joints")
    parts = [_header(DONE_LEG_WINDOW),
             _DONE_WIN.pack(*d.q_ref_rad, n, len(d.verdicts), len(d.registers)),
             _torques(n).pack(*flat),
             bytes(1 if v else 0 for v in d.verdicts)]
    for t_ns, frame in d.registers:
        parts.append(_REGISTER.pack(t_ns, len(frame)))
        parts.append(frame)
    return b"".join(parts)


def unpack_done_leg_window(data: bytes) -> DoneLegWindow:
    """The torques come back as a numpy (n, 3) array."""
    off = _expect(data, DONE_LEG_WINDOW)
    try:
        v = _DONE_WIN.unpack_from(data, off)
    except struct.error as e:
        raise LinkError(f"DONE_LEG_WINDOW: {e}") from None
    off += _DONE_WIN.size
    n, n_verd, n_reg = v[3], v[4], v[5]
    if off + 24 * n + n_verd > len(data):
        raise LinkError("DONE_LEG_WINDOW: torques or verdicts run past the message end")
    torque = np.frombuffer(data, dtype="<f8", count=3 * n, offset=off).reshape(n, 3)
    off += 24 * n
    verdicts = [b != 0 for b in data[off:off + n_verd]]
    off += n_verd
    registers, off = _frames(data, off, n_reg, _REGISTER, "DONE_LEG_WINDOW")
    if off != len(data):
        raise LinkError(f"DONE_LEG_WINDOW: {len(data) - off} trailing bytes")
    return DoneLegWindow(torque, v[0:3], verdicts, registers)


# -- master ------------------------------------------------------------------------------

@dataclass
class AdvanceMaster:
    t_end_ns: int
    frames: list[tuple[int, int, bytes]] = field(default_factory=list)   # (t_ns, cs, MISO)
    uart: bytes = b""            # bytes from the host link's UART (docs/host-link.md)


_UART = struct.Struct("<H")


def _pack_uart(data: bytes) -> list[bytes]:
    """The optional UART block that ends ADVANCE_MASTER and DONE_MASTER: absent when
    there are no bytes, so a run without a host sends the same messages as before."""
    if not data:
        return []
    if len(data) > 0xFFFF:
        raise ValueError("UART block over 65535 bytes")
    return [_UART.pack(len(data)), bytes(data)]


def _unpack_uart(data: bytes, off: int, what: str) -> bytes:
    if off == len(data):
        return b""
    try:
        (n,) = _UART.unpack_from(data, off)
    except struct.error as e:
        raise LinkError(f"{what}: {e}") from None
    off += _UART.size
    if n == 0 or off + n != len(data):
        raise LinkError(f"{what}: UART block length {n} does not match the message")
    return bytes(data[off:])


def pack_advance_master(a: AdvanceMaster) -> bytes:
    parts = [_header(ADVANCE_MASTER), _ADV_MASTER.pack(a.t_end_ns, len(a.frames))]
    for t_ns, cs, frame in a.frames:
        parts.append(_FRAME_MISO.pack(t_ns, cs, len(frame)))
        parts.append(frame)
    return b"".join(parts + _pack_uart(a.uart))


def unpack_advance_master(data: bytes) -> AdvanceMaster:
    off = _expect(data, ADVANCE_MASTER)
    try:
        t_end, n = _ADV_MASTER.unpack_from(data, off)
    except struct.error as e:
        raise LinkError(f"ADVANCE_MASTER: {e}") from None
    off += _ADV_MASTER.size
    frames, off = _frames(data, off, n, _FRAME_MISO, "ADVANCE_MASTER")
    return AdvanceMaster(t_end, frames, _unpack_uart(data, off, "ADVANCE_MASTER"))


_DONE_M = struct.Struct("<BBB3d3dqBB")  # state, failed_leg, halt cause, commanded x/y/heading,
                                        # attitude roll/pitch/yaw, idle_until_ns, n_verdicts, n_xfers
_NO_ATTITUDE = (math.nan, math.nan, math.nan)       # on the wire: no estimate


@dataclass
class DoneMaster:
    state: int                                      # a MasterState (host_messages.py)
    failed_leg: int                                 # 0: none
    commanded: tuple[float, float, float]           # body x mm, y mm, heading rad (gait model)
    verdicts: list[bool]                            # per MISO frame delivered: accepted?
    transfers: list[tuple[int, int, bytes]]         # (cs, cs_mask, MOSI) for the next boundary
    idle_until_ns: int = 0                          # nothing to do before this time
    uart: bytes = b""                               # bytes the master's UART sends to the host
    attitude_rad: tuple[float, float, float] | None = None   # the IMU's estimate, if any
    halt_cause: int = 0                             # error_policy.HALT_*; 0: not halted


def pack_done_master(d: DoneMaster) -> bytes:
    parts = [_header(DONE_MASTER),
             _DONE_M.pack(d.state, d.failed_leg, d.halt_cause, *d.commanded,
                          *(d.attitude_rad if d.attitude_rad is not None else _NO_ATTITUDE),
                          d.idle_until_ns,
                          len(d.verdicts),
                          len(d.transfers)),
             bytes(1 if v else 0 for v in d.verdicts)]
    for cs, mask, frame in d.transfers:
        parts.append(_XFER.pack(cs, mask, len(frame)))
        parts.append(frame)
    return b"".join(parts + _pack_uart(d.uart))


def unpack_done_master(data: bytes) -> DoneMaster:
    off = _expect(data, DONE_MASTER)
    try:
        v = _DONE_M.unpack_from(data, off)
    except struct.error as e:
        raise LinkError(f"DONE_MASTER: {e}") from None
    off += _DONE_M.size
    n_verd, n_xfer = v[10], v[11]
    verdicts = [b != 0 for b in data[off:off + n_verd]]
    if len(verdicts) != n_verd:
        raise LinkError("DONE_MASTER: verdicts run past the message end")
    off += n_verd
    xfers, off = _frames(data, off, n_xfer, _XFER, "DONE_MASTER")
    return DoneMaster(v[0], v[1], v[3:6], verdicts, [(c, m, f) for c, m, f in xfers], v[9],
                      _unpack_uart(data, off, "DONE_MASTER"),
                      None if math.isnan(v[6]) else v[6:9], v[2])
