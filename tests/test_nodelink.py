"""The node link's windowed messages (docs/node-link.md): what is packed is what is read
back, and a malformed message is a LinkError, never a half-read one."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrowa.bus import nodelink as nl

finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
triple = st.tuples(finite, finite, finite)
frame = st.binary(min_size=0, max_size=40)
ns = st.integers(0, 2**62)


@st.composite
def advances(draw):
    frames = draw(st.lists(st.tuples(ns, ns, frame), max_size=8))
    inertia = draw(st.tuples(*[st.one_of(st.just(math.inf), st.floats(0, 1))] * 3))
    return nl.AdvanceLegWindow(draw(ns), draw(triple), draw(triple), draw(st.booleans()),
                               inertia, draw(triple), draw(triple), draw(finite), draw(triple),
                               draw(finite), frames)


@st.composite
def dones(draw):
    n = draw(st.integers(0, 30))
    torque = [draw(triple) for _ in range(n)]
    return nl.DoneLegWindow(torque, draw(triple), draw(st.lists(st.booleans(), max_size=8)),
                            draw(st.lists(st.tuples(ns, frame), max_size=5)))


@given(advances())
@settings(max_examples=200)
def test_advance_leg_window_round_trips(a):
    b = nl.unpack_advance_leg_window(nl.pack_advance_leg_window(a))
    assert b == a


@given(dones())
@settings(max_examples=200)
def test_done_leg_window_round_trips(d):
    e = nl.unpack_done_leg_window(nl.pack_done_leg_window(d))
    assert [tuple(r) for r in e.torque_nm.tolist()] == [tuple(r) for r in d.torque_nm]
    assert (e.q_ref_rad, e.verdicts, e.registers) == (tuple(d.q_ref_rad), d.verdicts, d.registers)


@given(advances(), st.data())
@settings(max_examples=100)
def test_a_cut_or_padded_advance_is_a_link_error(a, data):
    msg = nl.pack_advance_leg_window(a)
    cut = data.draw(st.integers(0, len(msg) - 1))
    with pytest.raises(nl.LinkError):
        nl.unpack_advance_leg_window(msg[:cut])
    with pytest.raises(nl.LinkError):
        nl.unpack_advance_leg_window(msg + b"\0")


@given(dones(), st.data())
@settings(max_examples=100)
def test_a_cut_or_padded_done_is_a_link_error(d, data):
    msg = nl.pack_done_leg_window(d)
    cut = data.draw(st.integers(0, len(msg) - 1))
    with pytest.raises(nl.LinkError):
        nl.unpack_done_leg_window(msg[:cut])
    with pytest.raises(nl.LinkError):
        nl.unpack_done_leg_window(msg + b"\0")


def test_a_foot_switch_other_than_0_or_1_and_another_type_are_link_errors():
    a = nl.AdvanceLegWindow(1, (0,) * 3, (0,) * 3, False, (0,) * 3, (0,) * 3, (0,) * 3, 0.0,
                            (0,) * 3, 0.0)
    msg = bytearray(nl.pack_advance_leg_window(a))
    msg[4 + 8 + 48] = 2                                  # the foot switch byte
    with pytest.raises(nl.LinkError, match="foot switch"):
        nl.unpack_advance_leg_window(bytes(msg))
    with pytest.raises(nl.LinkError, match="expected message type"):
        nl.unpack_done_leg_window(nl.pack_advance_leg_window(a))


@pytest.mark.parametrize("coupling", ["windowed", "tight"])
def test_a_leg_that_answers_a_malformed_done_is_closed_and_booked_dead(tmp_path, coupling):
    """A link error on the world's side (docs/node-link.md): the world closes that leg's
    link, the leg is dead from then on, and the run says why, with no traceback."""
    from mrowa.cluster.inprocess import LocalLink
    from mrowa.cluster.leg_node import LegProcess
    from mrowa.cluster.master_node import MasterNode, build
    from mrowa.cluster.options import RunOptions
    from mrowa.cluster.worldloop import WorldLoop
    sc = tmp_path / "s.toml"
    sc.write_text(f'[scenario]\nduration_s = 1.0\n[cluster]\ncoupling = "{coupling}"\n')
    opts = RunOptions(scenario_path=str(sc))
    master = MasterNode(build(opts))
    links, closed = {}, []
    for leg in range(1, 7):
        p = LegProcess(leg, opts)
        link = LocalLink(p.on_welcome, p.on_advance)
        if leg == 3:
            calls = [0]

            def garbled(msg, on_advance=p.on_advance):
                calls[0] += 1
                out = on_advance(msg)
                return out[:-1] if calls[0] == 40 else out     # one byte short
            link = LocalLink(p.on_welcome, garbled)
            link.close = lambda: closed.append(3)
        links[leg] = (link, 0)
    r = WorldLoop(opts, LocalLink(master.on_welcome, master.on_advance), links,
                  lambda t, total: None).run()
    assert closed                                    # at the error (and again at the end)
    said = [p for p in r["problems"] if p.startswith("leg 3 ")]
    assert len(said) == 1 and "broke its link" in said[0] and "the world closed it" in said[0], r["problems"]
    assert r["dead_legs"] == [3], r["dead_legs"]


def test_the_twins_windows_as_contents_are_the_same_run_as_its_windows_as_bytes():
    """The in-process twin hands a leg its window as the message's contents, not packed
    (mrowa/cluster/inprocess.py): packing is exact, so the run is the one the bytes give,
    bit for bit, bit errors and all."""
    from mrowa.cluster import inprocess
    from mrowa.cluster.inprocess import LocalLink
    from mrowa.cluster.leg_node import LegProcess
    from mrowa.cluster.master_node import MasterNode, build
    from mrowa.cluster.options import RunOptions
    from mrowa.cluster.worldloop import WorldLoop
    opts = RunOptions(duration_s=1.5, seed=7, ber=1e-3)
    contents = inprocess.run(opts)
    legs = {leg: LegProcess(leg, opts) for leg in range(1, 7)}
    links = {leg: (LocalLink(p.on_welcome, p.on_advance), 0) for leg, p in legs.items()}
    master = MasterNode(build(opts))
    as_bytes = WorldLoop(opts, LocalLink(master.on_welcome, master.on_advance), links,
                         lambda t, total: None).run()
    assert as_bytes["digest"] == contents["digest"]
    assert as_bytes["ledger"] == contents["ledger"]
    assert as_bytes["ledger"]["legs"][0]["mosi"]["corrupted_rejected"] > 0    # errors were in it
