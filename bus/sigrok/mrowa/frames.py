"""The protocol's frames as text (docs/protocol.md P2, P5, P6), in plain Python 3 with
nothing imported: sigrok runs it in its own interpreter, beside no mrowa package. Its
tables repeat the spec's; tests/test_bus_decoders.py checks them against the package's
codec (firmware/protocol/), frame by frame."""

VERSION = 0x01
DATA_BYTES = 15
STATUS_LEN = 11               # a response's length field (P2.1)

# P3.1: name -> (width, poly, init, refin, refout, xorout), the catalogue's
CRCS = {
    "none": (0, 0, 0, False, False, 0),
    "CRC-8/SMBUS": (8, 0x07, 0x00, False, False, 0x00),
    "CRC-8/AUTOSAR": (8, 0x2F, 0xFF, False, False, 0xFF),
    "CRC-8/SAE-J1850": (8, 0x1D, 0xFF, False, False, 0xFF),
    "CRC-16/IBM-3740": (16, 0x1021, 0xFFFF, False, False, 0x0000),
    "CRC-16/XMODEM": (16, 0x1021, 0x0000, False, False, 0x0000),
    "CRC-16/KERMIT": (16, 0x1021, 0x0000, True, True, 0x0000),
    "CRC-16/ARC": (16, 0x8005, 0x0000, True, True, 0x0000),
    "CRC-16/MODBUS": (16, 0x8005, 0xFFFF, True, True, 0x0000),
    "CRC-16/DNP": (16, 0x3D65, 0x0000, True, True, 0xFFFF),
    "CRC-16/EN-13757": (16, 0x3D65, 0x0000, False, False, 0xFFFF),
    "CRC-16/OPENSAFETY-B": (16, 0x755B, 0x0000, False, False, 0x0000),
    "CRC-32/ISO-HDLC": (32, 0x04C11DB7, 0xFFFFFFFF, True, True, 0xFFFFFFFF),
}
DEFAULT_CRC = "CRC-16/EN-13757"

# P5.1: code -> (name, payload: (field, struct kind, scale) ...)
COMMANDS = {
    0x00: ("NOP", ()),
    0x01: ("FOOT_TARGET", (("x_mm", "h", 10), ("y_mm", "h", 10), ("z_mm", "h", 10), ("move_ms", "H", 1))),
    0x02: ("JOINT_TARGETS", (("q1_deg", "h", 100), ("q2_deg", "h", 100), ("q3_deg", "h", 100),
                             ("move_ms", "H", 1))),
    0x03: ("TORQUE_ENABLE", ()),
    0x04: ("TORQUE_DISABLE", ()),
    0x05: ("SET_GAINS", (("kp", "H", 256), ("kd", "H", 256), ("joints", "B", 1))),
    0x06: ("HOLD", ()),
    0x07: ("RESET", ()),
    0x08: ("EMERGENCY_STOP", ()),
    0x09: ("CLEAR_FAULTS", ()),
    0x0A: ("SET_WATCHDOG", (("timeout_ms", "H", 1),)),
}
# P6.3
RESULTS = {0x00: "OK", 0x01: "OK_SOME_LOST", 0x02: "NO_PREVIOUS", 0x10: "CRC_ERROR",
           0x11: "LENGTH_ERROR", 0x12: "VERSION_ERROR", 0x13: "REPEATED_SEQ",
           0x14: "WRONG_SEQ", 0x15: "UNKNOWN_COMMAND", 0x16: "OUT_OF_RANGE",
           0x17: "UNREACHABLE", 0x20: "ESTOP_LATCHED"}
# P6.5, bit 0 first
FLAGS = ("TORQUE_ENABLED", "MOVING", "FOOT_CONTACT", "OVERCURRENT", "JOINT_LIMIT",
         "WATCHDOG", "ESTOP", "RX_ERROR")
_SIZE = {"h": 2, "H": 2, "B": 1}


def _reflect(v, bits):
    out = 0
    for _ in range(bits):
        out = (out << 1) | (v & 1)
        v >>= 1
    return out


def crc_of(name, data):
    """The CRC `name` of `data` (bytes), bit by bit in the Williams model."""
    width, poly, init, refin, refout, xorout = CRCS[name]
    if width == 0:
        return 0
    top, mask = 1 << (width - 1), (1 << width) - 1
    reg = init
    for b in data:
        if refin:
            b = _reflect(b, 8)
        reg ^= b << (width - 8)
        for _ in range(8):
            reg = ((reg << 1) ^ poly) & mask if reg & top else (reg << 1) & mask
    if refout:
        reg = _reflect(reg, width)
    return reg ^ xorout


def crc_field(name, data):
    """The CRC field's bytes in wire order (P3.3): MSB first unreflected, LSB first
    reflected."""
    width, _poly, _init, refin, _refout, _xorout = CRCS[name]
    value = crc_of(name, data)
    n = width // 8
    big = value.to_bytes(n, "big") if n else b""
    return big[::-1] if refin else big


def frame_len(crc):
    return DATA_BYTES + CRCS[crc][0] // 8


def _signed(hi, lo, kind):
    v = (hi << 8) | lo
    return v - 0x10000 if kind == "h" and v & 0x8000 else v


def _number(v, scale):
    if scale == 1:
        return str(v)
    return "%.*f" % ({10: 1, 100: 2, 256: 4}[scale], v / scale)


def check(frame, data_id, crc):
    """(crc_ok, problem or None) for one frame as clocked in."""
    n = frame_len(crc)
    if len(frame) != n:
        return False, "LENGTH_ERROR: %d bytes, not %d" % (len(frame), n)
    want = crc_field(crc, bytes([data_id]) + bytes(frame[:DATA_BYTES]))
    got = bytes(frame[DATA_BYTES:])
    if got != want:
        return False, "CRC bad: %s, not %s" % (got.hex(), want.hex())
    if frame[0] != VERSION:
        return True, "VERSION_ERROR: version %d" % frame[0]
    return True, None


def request(frame, leg, crc=DEFAULT_CRC):
    """A MOSI frame to `leg`: a dict with seq, command, fields (as the spec names them,
    in its units), crc_ok, problem, and its line of text."""
    crc_ok, problem = check(frame, 0xA0 + leg, crc)
    out = {"leg": leg, "dir": "MOSI", "crc_ok": crc_ok, "problem": problem, "fields": {}}
    if len(frame) >= 4:
        out["seq"] = frame[2]
        code = frame[3]
        known = code in COMMANDS
        name, payload = COMMANDS.get(code, ("UNKNOWN_0x%02X" % code, ()))
        out["command"] = name
        i = 4
        for field, kind, scale in payload:
            if i + _SIZE[kind] > min(DATA_BYTES, len(frame)):
                break
            v = frame[i] if kind == "B" else _signed(frame[i], frame[i + 1], kind)
            out["fields"][field] = _number(v, scale)
            i += _SIZE[kind]
        if crc_ok and problem is None:           # P4.6, where the CRC lets it be read
            if not known:
                out["problem"] = "UNKNOWN_COMMAND"
            elif frame[1] != i - 4 or any(frame[i:DATA_BYTES]):
                out["problem"] = "LENGTH_ERROR: length field %d, padding %s" % (
                    frame[1], "zero" if not any(frame[i:DATA_BYTES]) else "not zero")
    out["text"] = _line(out)
    return out


def response(frame, leg, crc=DEFAULT_CRC):
    """A MISO frame from `leg`: seq echo, command answered, result, flags, counters and
    the measured angles (0.01°), crc_ok, problem, text."""
    crc_ok, problem = check(frame, 0xB0 + leg, crc)
    out = {"leg": leg, "dir": "MISO", "crc_ok": crc_ok, "problem": problem, "fields": {}}
    if len(frame) >= DATA_BYTES:
        out["seq"] = frame[2]
        out["command"] = COMMANDS.get(frame[4], ("UNKNOWN_0x%02X" % frame[4], ()))[0]
        f = out["fields"]
        f["leg_echo"] = str(frame[3])
        f["result"] = RESULTS.get(frame[5], "UNKNOWN_0x%02X" % frame[5])
        f["flags"] = "|".join(n for b, n in enumerate(FLAGS) if frame[6] >> b & 1) or "-"
        f["crc_errors"] = str(frame[7])
        f["rejects"] = str(frame[8])
        for k in range(3):
            f["q%d_deg" % (k + 1)] = _number(_signed(frame[9 + 2 * k], frame[10 + 2 * k], "h"), 100)
        if crc_ok and problem is None:           # the master's other checks (P4.8)
            if frame[1] != STATUS_LEN:
                out["problem"] = "length field %d, not %d" % (frame[1], STATUS_LEN)
            elif frame[3] != leg:
                out["problem"] = "leg echo %d, not %d" % (frame[3], leg)
            elif frame[5] not in RESULTS:
                out["problem"] = "result code 0x%02X undefined" % frame[5]
    out["text"] = _line(out)
    return out


def _line(d):
    words = ["leg %d %s" % (d["leg"], d["dir"])]
    if "seq" in d:
        words.append("seq %d %s" % (d["seq"], d["command"]))
    words += ["%s=%s" % kv for kv in d["fields"].items()]
    words.append("CRC ok" if d["crc_ok"] else "CRC BAD")
    if d["problem"]:
        words.append("[%s]" % d["problem"])
    return " ".join(words)
