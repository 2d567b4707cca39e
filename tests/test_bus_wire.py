"""The SPI wire and the ledger (docs/protocol.md P1, P9.2): timing, chip-select physics,
pipelining over the wire, and the ledger invariant under every injector."""

import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from mrowa.bus.faults import FaultChain, KINDS, parse_faults
from mrowa.bus.ledger import FrameClass, Ledger, LedgerError
from mrowa.bus.spi import SpiWire, bit_time_ns
from mrowa.config import Where
from mrowa.firmware.protocol import commands as C
from mrowa.firmware.protocol.codec import Codec
from mrowa.firmware.protocol.master import LegLink
from mrowa.firmware.protocol.slave import LegEndpoint

CODEC = Codec()


def rig(faults=(), seed=0, bit_rate=1_000_000):
    w = SpiWire(CODEC.frame_len, bit_rate=bit_rate, codec=CODEC,
                faults=FaultChain(parse_faults(list(faults), Where("t.toml", "bus.faults")), seed))
    legs = [LegEndpoint(c + 1, CODEC) for c in range(6)]
    for c, leg in enumerate(legs):
        w.attach(c, leg)
    links = [LegLink(c + 1, CODEC) for c in range(6)]
    return w, legs, links


def test_p1_2_duration_from_bit_rate_integer_ns():
    w, _, links = rig()
    r = w.transfer(0, links[0].request(C.Nop()), 1000)
    assert r.end_ns - r.t_ns == 136_000
    assert bit_time_ns(136, 3_000_000) == 45_334          # rounded up, never a float
    w, _, links = rig(bit_rate=4_000_000)
    r = w.transfer(0, links[0].request(C.Nop()), 0)
    assert r.end_ns == 34_000


def test_transfers_may_not_overlap():
    w, _, links = rig()
    w.transfer(0, links[0].request(C.Nop()), 0)
    with pytest.raises(ValueError, match="overlaps"):
        w.transfer(1, links[1].request(C.Nop()), 100_000)


def test_p1_3_pipelined_over_the_wire():
    w, legs, links = rig()
    t = 0
    seen = []
    for k in range(5):
        r = w.transfer(2, links[2].request(C.Nop()), t)
        rep = links[2].reply(r.miso)
        seen.append(rep.status.result if k == 0 else rep.answers_previous)
        t = r.end_ns + 20_000
    assert seen == [C.Result.NO_PREVIOUS, True, True, True, True]


def test_p1_4_no_chip_select_reads_pull_up():
    w, legs, links = rig()
    r = w.transfer(0, links[0].request(C.Nop()), 0, cs_mask=0)
    assert r.miso == b"\xff" * 17 and r.sent_miso == b"" and r.cs_seen == 0
    assert r.deliveries[0].frame_class is FrameClass.CORRUPTED_REJECTED
    assert r.miso_class is FrameClass.CORRUPTED_REJECTED
    w.ledger.check()


def test_p1_4_two_chip_selects_and_their_outputs():
    w, legs, links = rig()
    f0 = legs[0].miso_frame()
    f3 = legs[3].miso_frame()
    r = w.transfer(0, links[0].request(C.Nop()), 0, cs_mask=0b1001)
    assert r.miso == bytes(a & b for a, b in zip(f0, f3))
    assert r.cs_seen == 0b1001
    results = {d.to_cs: d.result for d in r.deliveries}
    assert results == {0: "OK", 3: "CRC_ERROR"}             # leg 4 sees leg 1's data ID
    assert not r.miso_accepted and r.miso_class is FrameClass.CORRUPTED_REJECTED
    w.ledger.check()


def test_misrouted_request_fails_crc_at_the_other_leg():
    w, legs, links = rig([{"kind": "misroute", "p": 1.0, "direction": "mosi", "to_cs": 5}])
    r = w.transfer(1, links[1].request(C.FootTarget(100.0, 0.0, -100.0, 200)), 0)
    assert r.deliveries[0].to_cs == 5 and r.deliveries[0].result == "CRC_ERROR"
    assert r.deliveries[0].frame_class is FrameClass.CORRUPTED_REJECTED
    assert legs[5].crc_errors == 1 and legs[1].expected_seq is None
    # leg 6 answered instead: its response fails the master's check for leg 2
    assert r.miso_class is FrameClass.CORRUPTED_REJECTED


def test_ledger_catches_a_frame_recorded_twice_or_never():
    ledger = Ledger()
    t = ledger.offer(1, "mosi")
    ledger.record(t, clean=True, accepted=True)
    with pytest.raises(LedgerError):
        ledger.record(t, clean=True, accepted=True)
    ledger = Ledger()
    ledger.offer(1, "miso")
    with pytest.raises(LedgerError, match="never recorded"):
        ledger.check()


def test_clean_traffic_is_all_clean_accepted_and_digest_reproduces():
    def run():
        w, legs, links = rig()
        t = 0
        for k in range(20):
            for c in range(6):
                r = w.transfer(c, links[c].request(C.JointTargets(k, -k, 2 * k, 100)), t)
                t = r.end_ns + 20_000
        w.ledger.check()
        return w.ledger.totals(), w.digest()

    (tot, dig), (tot2, dig2) = run(), run()
    assert tot2 == tot
    assert tot["all"] == {"clean-accepted": 240, "clean-rejected": 0, "corrupted-rejected": 0,
                          "corrupted-accepted": 0, "frames": 240}
    assert tot["leg 3"]["mosi"]["frames"] == 20
    assert dig == dig2


FAULTS = {
    "ber": st.fixed_dictionaries({"ber": st.floats(0, 0.05)}),
    "gilbert_elliott": st.fixed_dictionaries({"p_good_to_bad": st.floats(0.001, 0.5),
                                              "p_bad_to_good": st.floats(0.01, 1.0),
                                              "ber_bad": st.floats(0, 1)}),
    "stuck_at": st.fixed_dictionaries({"bits": st.lists(st.integers(0, 140), min_size=1, max_size=3),
                                       "value": st.integers(0, 1)}),
    "bit_slip": st.fixed_dictionaries({"p": st.floats(0, 1)}),
    "truncate": st.fixed_dictionaries({"p": st.floats(0, 1)}),
    "misroute": st.fixed_dictionaries({"p": st.floats(0, 1), "direction": st.just("mosi")}),
    "drop": st.fixed_dictionaries({"p": st.floats(0, 1)}),
}


@st.composite
def fault_configs(draw):
    kinds = draw(st.lists(st.sampled_from(KINDS), min_size=1, max_size=3))
    out = []
    for k in kinds:
        e = {"kind": k, **draw(FAULTS[k])}
        if k != "misroute":
            e["direction"] = draw(st.sampled_from(["mosi", "miso", "both"]))
        e["cs"] = draw(st.sampled_from(["all", [0], [1, 4]]))
        out.append(e)
    return out


def test_every_kind_has_a_strategy():
    assert set(FAULTS) == set(KINDS)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cfg=fault_configs(), seed=st.integers(0, 2**32), masks=st.lists(
    st.sampled_from([None, None, None, 0, 0b11, 0b100100]), min_size=5, max_size=30))
def test_p9_2_ledger_invariant_under_every_injector(cfg, seed, masks):
    w, legs, links = rig(cfg, seed)
    t = 0
    n = 0
    for k, mask in enumerate(masks):
        c = k % 6
        r = w.transfer(c, links[c].request(C.FootTarget(100.0, k, -100.0, 50)), t, cs_mask=mask)
        n += len(r.deliveries) + 1
        for d in r.deliveries:
            clean = d.to_cs == c and d.data == r.sent_mosi
            assert (d.frame_class in (FrameClass.CLEAN_ACCEPTED, FrameClass.CLEAN_REJECTED)) == clean
        t = r.end_ns + 20_000
    w.ledger.check()
    assert w.ledger.totals()["all"]["frames"] == n


def test_ber_run_has_no_clean_rejects_and_detects_corruption():
    w, legs, links = rig([{"kind": "ber", "ber": 3e-3}], seed=5)
    t = 0
    for k in range(600):
        c = k % 6
        r = w.transfer(c, links[c].request(C.Nop()), t)
        t = r.end_ns + 20_000
    w.ledger.check()
    a = w.ledger.totals()["all"]
    assert a["clean-rejected"] == 0
    assert a["corrupted-rejected"] > 200 and a["corrupted-accepted"] == 0


def test_p9_2_finish_checks_the_ledger_at_the_end_of_a_run(tmp_path):
    from mrowa.bus.trace import TraceDir
    w, legs, links = rig([{"kind": "drop", "p": 0.5}], seed=3)
    w.tracers.append(TraceDir(tmp_path))
    t = 0
    for k in range(30):
        t = w.transfer(k % 6, links[k % 6].request(C.Nop()), t).end_ns + 20_000
    digest = w.finish()
    assert len(digest) == 64 and (tmp_path / "bus.vcd").read_text().endswith("\n")
    w.ledger.offer(1, "mosi")                 # a frame that is never booked
    with pytest.raises(LedgerError):
        w.finish()


def test_p4_2_master_clocking_the_wrong_byte_count():
    w, legs, links = rig()
    frame = links[0].request(C.Nop())
    r = w.transfer(0, frame[:10], 0)
    assert r.end_ns == 80_000 and len(r.miso) == 10
    assert r.deliveries[0].result == "LENGTH_ERROR"
    r = w.transfer(0, frame + b"\0\0", r.end_ns + 20_000)
    assert r.deliveries[0].result == "LENGTH_ERROR"
    assert r.miso[17:] == b"\xff\xff"                    # the leg's register ran dry
    assert w.frame_ns == 136_000
    w.ledger.check()


def test_a_frame_to_a_leg_that_dies_before_its_transfer_completes_is_booked_once():
    """A leg in another process takes its frame when the transfer starts; if it dies
    before the transfer completes, the frame is booked lost once (its verdict resolved
    as the world buries the leg), not again when the wire completes the transfer."""
    from mrowa.cluster.worldloop import RemoteLeg
    w, _legs, links = rig()
    remote = RemoteLeg(1, None, 0)
    w.attach(0, remote)
    res = w.start(0, links[0].request(C.Nop()), 0)
    w.slaves.pop(0)                                  # the world's _leg_died
    for d in remote.pending:
        d.resolve(False, "lost: leg dead")
    w.complete(res)
    assert w.ledger.offered[(1, "mosi")] == 1 and w.ledger.offered[(1, "miso")] == 1
    w.ledger.check()
    assert w.ledger.reasons[(1, "mosi", "lost: leg dead")] == 1
