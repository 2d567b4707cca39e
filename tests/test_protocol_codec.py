"""The codec (docs/protocol.md P2, P4, P5, P6): round trip of every command and status,
one typed error per malformed class, the data ID, and the worked examples (P10)."""

import re
from pathlib import Path

import pytest
from hypothesis import given, strategies as st

from mrowa.firmware.protocol import codec as K
from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.crc import CATALOGUE
from mrowa.firmware.protocol.vectors import build, load

CODEC = K.Codec()
DOC = Path(__file__).resolve().parents[1] / "docs" / "protocol.md"

i16 = st.integers(-32768, 32767)
angle = st.integers(-C.ANGLE_CDEG_MAX, C.ANGLE_CDEG_MAX)
move = st.integers(1, C.MOVE_MS_MAX)
gain = st.integers(0, C.GAIN_RAW_MAX)
commands = st.one_of(
    st.sampled_from([C.Nop(), C.TorqueEnable(), C.TorqueDisable(), C.Hold(), C.Reset(),
                     C.EmergencyStop(), C.ClearFaults()]),
    st.builds(lambda x, y, z, m: C.FootTarget(x / 10, y / 10, z / 10, m), i16, i16, i16, move),
    st.builds(lambda a, b, c, m: C.JointTargets(a / 100, b / 100, c / 100, m), angle, angle, angle, move),
    st.builds(lambda p, d, j: C.SetGains(p / 256, d / 256, j), gain, gain, st.integers(1, 7)),
    st.builds(C.SetWatchdog, st.integers(0, C.WATCHDOG_MS_MAX)),
)


def test_p2_1_frame_length():
    assert CODEC.frame_len == 17
    assert {K.Codec(s).frame_len for s in CATALOGUE} == {15, 16, 17, 19}


@given(leg=st.integers(1, 6), seq=st.integers(0, 255), cmd=commands)
def test_p5_round_trip_every_command(leg, seq, cmd):
    frame = CODEC.encode_request(leg, seq, cmd)
    assert len(frame) == CODEC.frame_len
    assert CODEC.decode_request(leg, frame) == K.Request(seq, cmd)


def test_p5_1_every_command_code_has_a_strategy():
    seen = set()
    for cmd in [C.Nop(), C.FootTarget(1, 2, 3, 4), C.JointTargets(1, 2, 3, 4), C.TorqueEnable(),
                C.TorqueDisable(), C.SetGains(1, 1), C.Hold(), C.Reset(), C.EmergencyStop(),
                C.ClearFaults(), C.SetWatchdog(5)]:
        assert CODEC.decode_request(3, CODEC.encode_request(3, 9, cmd)).command == cmd
        seen.add(cmd.code)
    assert seen == set(C.Cmd)


statuses = st.builds(
    C.Status, seq=st.integers(0, 255), leg=st.integers(1, 6), command=st.integers(0, 255),
    result=st.sampled_from(list(C.Result)), flags=st.integers(0, 255).map(C.Flag),
    crc_errors=st.integers(0, 255), rejects=st.integers(0, 255),
    q_cdeg=st.tuples(i16, i16, i16))


@given(statuses)
def test_p6_round_trip_status(s):
    assert CODEC.decode_response(s.leg, CODEC.encode_response(s.leg, s)) == s


@pytest.mark.parametrize("spec", CATALOGUE, ids=lambda s: s.name)
def test_round_trip_under_every_crc(spec):
    codec = K.Codec(spec)
    cmd = C.FootTarget(-12.3, 45.6, -78.9, 300)
    assert codec.decode_request(2, codec.encode_request(2, 200, cmd)).command == cmd


def test_p4_values_that_cannot_be_sent_are_refused_by_the_encoder():
    with pytest.raises(C.PayloadRange, match="x_mm"):
        CODEC.encode_request(1, 0, C.FootTarget(4000.0, 0, 0, 10))
    with pytest.raises(C.PayloadRange, match="move_ms"):
        CODEC.encode_request(1, 0, C.FootTarget(0, 0, 0, 0))


# ---- every malformed class, its typed error (P4) -----------------------------------

GOOD = CODEC.encode_request(1, 5, C.FootTarget(100.0, 0.0, -100.0, 200))


def raw(code=int(C.Cmd.NOP), payload=b"", **kw):
    return CODEC.encode_raw_request(1, 5, code, payload, **kw)


@pytest.mark.parametrize("frame, error, result", [
    (GOOD[:-1], K.WrongLength, C.Result.LENGTH_ERROR),                       # P4.2
    (GOOD + b"\0", K.WrongLength, C.Result.LENGTH_ERROR),
    (b"", K.WrongLength, C.Result.LENGTH_ERROR),
    (bytes([GOOD[0]]) + bytes([GOOD[1] ^ 0x10]) + GOOD[2:], K.CrcMismatch, C.Result.CRC_ERROR),  # P4.3
    (raw(version=2), K.BadVersion, C.Result.VERSION_ERROR),                  # P4.4
    (raw(code=0x7E), K.UnknownCommand, C.Result.UNKNOWN_COMMAND),            # P4.6
    (raw(length=3), K.BadLengthField, C.Result.LENGTH_ERROR),
    (raw(code=int(C.Cmd.HOLD), payload=b"\0\0\1", length=0), K.NonzeroPadding, C.Result.LENGTH_ERROR),
    (raw(code=int(C.Cmd.FOOT_TARGET), payload=bytes(8)), K.OutOfRange, C.Result.OUT_OF_RANGE),  # move 0
    (raw(code=int(C.Cmd.JOINT_TARGETS), payload=(18001).to_bytes(2, "big") + bytes(4) + b"\0\x10"),
     K.OutOfRange, C.Result.OUT_OF_RANGE),                                   # P5.4
    (raw(code=int(C.Cmd.SET_GAINS), payload=b"\x80\0\0\0\x07"), K.OutOfRange, C.Result.OUT_OF_RANGE),
    (raw(code=int(C.Cmd.SET_GAINS), payload=b"\0\1\0\1\x08"), K.OutOfRange, C.Result.OUT_OF_RANGE),
    (raw(code=int(C.Cmd.SET_WATCHDOG), payload=(10001).to_bytes(2, "big")), K.OutOfRange,
     C.Result.OUT_OF_RANGE),
])
def test_p4_malformed_request_has_typed_error(frame, error, result):
    with pytest.raises(error) as e:
        CODEC.decode_request(1, frame)
    assert type(e.value) is error and e.value.result is result
    assert "\n" not in str(e.value)


def test_p2_4_frame_for_another_leg_fails_crc_because_of_data_id():
    for leg in range(1, 7):
        frame = CODEC.encode_request(leg, 1, C.FootTarget(100.0, 0.0, -100.0, 200))
        for other in range(1, 7):
            if other == leg:
                assert CODEC.decode_request(other, frame).seq == 1
            else:
                with pytest.raises(K.CrcMismatch, match=f"data ID {0xA0 + other:#04x}"):
                    CODEC.decode_request(other, frame)
    # the same bytes differ only in the CRC field: the ID is not sent
    a = CODEC.encode_request(1, 1, C.Nop())
    b = CODEC.encode_request(2, 1, C.Nop())
    assert a[:K.DATA_BYTES] == b[:K.DATA_BYTES] and a != b


def test_p2_4_request_is_not_a_response():
    frame = CODEC.encode_request(1, 0, C.Nop())
    with pytest.raises(K.CrcMismatch):
        CODEC.decode_response(1, frame)


def test_p4_8_malformed_responses():
    s = C.Status(1, 2, 0, C.Result.OK, C.Flag(0), 0, 0, (0, 0, 0))
    good = CODEC.encode_response(2, s)
    with pytest.raises(K.WrongLength):
        CODEC.decode_response(2, good[:5])
    with pytest.raises(K.CrcMismatch):                       # another leg's response
        CODEC.decode_response(3, good)
    lying = CODEC.encode_response(2, C.Status(1, 3, 0, C.Result.OK, C.Flag(0), 0, 0, (0, 0, 0)))
    with pytest.raises(K.WrongLeg):                          # ID folded right, echo wrong
        CODEC.decode_response(2, lying)
    data = bytearray(good[:K.DATA_BYTES])
    data[5] = 0x7F
    with pytest.raises(K.UnknownResult):
        CODEC.decode_response(2, CODEC.seal(K.response_data_id(2), bytes(data)))
    data = bytearray(good[:K.DATA_BYTES])
    data[1] = 10
    with pytest.raises(K.BadLengthField):
        CODEC.decode_response(2, CODEC.seal(K.response_data_id(2), bytes(data)))


def test_counters_saturate_on_the_wire():
    s = C.Status(1, 2, 0, C.Result.OK, C.Flag(0), 1000, 300, (0, 0, 0))
    back = CODEC.decode_response(2, CODEC.encode_response(2, s))
    assert (back.crc_errors, back.rejects) == (255, 255)


# ---- P10: worked examples --------------------------------------------------------------

def test_p10_vectors_file_is_what_the_code_computes():
    assert load() == build()


def test_p10_every_vector_is_in_the_spec_and_decodes():
    doc = DOC.read_text(encoding="utf-8")
    in_doc = set(re.findall(r"`([0-9a-f]{30,})`", doc))
    v = load()
    hexes = {r["hex"] for r in v["requests"]} | {r["hex"] for r in v["responses"]}
    assert hexes == in_doc
    for r in v["requests"]:
        req = CODEC.decode_request(r["leg"], bytes.fromhex(r["hex"]))
        assert type(req.command).__name__ == r["command"] and req.seq == r["seq"]
    for r in v["responses"]:
        st_ = CODEC.decode_response(r["leg"], bytes.fromhex(r["hex"]))
        assert st_.result.name == r["fields"]["result"]
