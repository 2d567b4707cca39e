"""The fault chain (docs/protocol.md P9.1): config validation, statistics of the
injectors, determinism from the run seed."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mrowa.bus.faults import FaultChain, parse_faults, seed_for
from mrowa.config import Where
from mrowa.errors import InputError

W = Where("scenario.toml", "bus.faults")
FRAME = bytes(range(17))


def chain(entries, seed=1):
    return FaultChain(parse_faults(entries, W), run_seed=seed)


def test_seed_is_stable_and_per_user():
    assert seed_for(7, "a") == seed_for(7, "a")
    assert seed_for(7, "a") != seed_for(7, "b") != seed_for(8, "a")
    assert isinstance(seed_for(0, "x"), int) and 0 <= seed_for(0, "x") < 2**64


@pytest.mark.parametrize("entries, message", [
    ({"kind": "ber"}, "key 'bus.faults': expected an array"),
    ([{"ber": 0.1}], "key 'bus.faults.0.kind': required"),
    ([{"kind": "noise"}], "key 'bus.faults.0.kind': must be one of"),
    ([{"kind": "ber"}], "key 'bus.faults.0.ber': required"),
    ([{"kind": "ber", "ber": 1.5}], "key 'bus.faults.0.ber': must be <= 1.0"),
    ([{"kind": "ber", "ber": 0.1, "rate": 2}], "key 'bus.faults.0.rate': unknown key"),
    ([{"kind": "ber", "ber": 0.1, "cs": [7]}], "key 'bus.faults.0.cs.0': must be <= 6"),
    ([{"kind": "ber", "ber": 0.1, "cs": "some"}], "key 'bus.faults.0.cs': expected \"all\""),
    ([{"kind": "ber", "ber": 0.1, "direction": "up"}], "key 'bus.faults.0.direction'"),
    ([{"kind": "misroute", "p": 0.1}], "key 'bus.faults.0.direction': misroute"),
    ([{"kind": "gilbert_elliott", "p_good_to_bad": 0.0, "p_bad_to_good": 0.1}],
     "p_good_to_bad': must be > 0"),
    ([{"kind": "stuck_at", "bits": [], "value": 1}], "key 'bus.faults.0.bits'"),
    ([{"kind": "stuck_at", "bits": [3], "value": 2}], "key 'bus.faults.0.value': must be <= 1"),
    ([{"kind": "drop", "p": "often"}], "key 'bus.faults.0.p': expected a number"),
])
def test_parse_faults_errors_name_file_and_key(entries, message):
    with pytest.raises(InputError) as e:
        parse_faults(entries, W)
    assert str(e.value).startswith("scenario.toml: ") and message in str(e.value)


def test_parse_faults_defaults():
    (s,) = parse_faults([{"kind": "ber", "ber": 0.01}], W)
    assert s.directions == ("mosi", "miso") and s.cs == tuple(range(7))   # CS6: the IMU


def test_ber_measured_inside_confidence_interval():
    ber = 2e-3
    c = chain([{"kind": "ber", "ber": ber, "direction": "mosi", "cs": [0]}])
    frames = 20_000
    flips = 0
    for _ in range(frames):
        out = c.apply("mosi", 0, FRAME).data
        flips += sum(bin(a ^ b).count("1") for a, b in zip(out, FRAME))
    n = frames * len(FRAME) * 8
    sd = math.sqrt(n * ber * (1 - ber))
    assert abs(flips - n * ber) < 3.9 * sd          # 99.99 % two-sided


def test_gilbert_elliott_mean_burst_length():
    p_bg = 0.25
    c = chain([{"kind": "gilbert_elliott", "p_good_to_bad": 0.01, "p_bad_to_good": p_bg,
                "ber_good": 0.0, "ber_bad": 1.0, "direction": "miso", "cs": [2]}])
    zeros = bytes(17)
    bits = np.concatenate([np.unpackbits(np.frombuffer(c.apply("miso", 2, zeros).data, np.uint8))
                           for _ in range(10_000)])
    # with ber_bad = 1 and ber_good = 0 the error runs are exactly the bad-state sojourns
    edges = np.diff(np.concatenate(([0], bits, [0])).astype(int))
    runs = np.flatnonzero(edges == -1) - np.flatnonzero(edges == 1)
    mean = runs.mean()
    se = math.sqrt(1 - p_bg) / p_bg / math.sqrt(len(runs))
    assert abs(mean - 1 / p_bg) < 4 * se
    # and the bad-state share is the stationary one, p_gb / (p_gb + p_bg)
    assert abs(bits.mean() - 0.01 / 0.26) < 0.004


def test_same_seed_reproduces_exactly_and_other_seed_differs():
    cfg = [{"kind": "ber", "ber": 0.01}, {"kind": "gilbert_elliott", "p_good_to_bad": 0.01,
            "p_bad_to_good": 0.3}, {"kind": "bit_slip", "p": 0.05},
           {"kind": "truncate", "p": 0.05}, {"kind": "drop", "p": 0.05},
           {"kind": "misroute", "p": 0.05, "direction": "mosi"}]

    def run(seed):
        c = chain(cfg, seed)
        return [(d.data, d.cs) for _ in range(300) for cs in range(6)
                for d in [c.apply("mosi", cs, FRAME), c.apply("miso", cs, FRAME)]]

    assert run(42) == run(42)
    assert run(42) != run(43)


def test_injectors_are_independent_per_cs_and_direction():
    c = chain([{"kind": "ber", "ber": 0.05}])
    a = [c.apply("mosi", 0, FRAME).data for _ in range(50)]
    b = [c.apply("mosi", 1, FRAME).data for _ in range(50)]
    m = [c.apply("miso", 0, FRAME).data for _ in range(50)]
    assert a != b and a != m


def test_stuck_at():
    c = chain([{"kind": "stuck_at", "bits": [0, 9], "value": 1}])
    out = c.apply("mosi", 0, bytes(17)).data
    assert out[0] == 0x80 and out[1] == 0x40 and not any(out[2:])
    c = chain([{"kind": "stuck_at", "bits": [7], "value": 0}])
    assert c.apply("miso", 5, b"\xff" * 17).data[0] == 0xFE


def test_bit_slip_shifts_the_rest_one_bit_late():
    c = chain([{"kind": "bit_slip", "p": 1.0}])
    data = bytes([0b10110010]) * 17
    out = c.apply("mosi", 0, data).data
    assert len(out) == 17 and out != data
    a = np.unpackbits(np.frombuffer(data, np.uint8))
    b = np.unpackbits(np.frombuffer(out, np.uint8))
    at = int(np.flatnonzero(a != b)[0]) if (a != b).any() else 0
    # from the first difference on, b is a delayed by one bit
    assert (b[at:] == a[at - 1:-1]).all()


def test_truncate_drop_misroute():
    c = chain([{"kind": "truncate", "p": 1.0, "keep_bytes": 5}])
    assert c.apply("mosi", 0, FRAME).data == FRAME[:5]
    c = chain([{"kind": "drop", "p": 1.0}])
    assert c.apply("miso", 3, FRAME).cs is None
    c = chain([{"kind": "misroute", "p": 1.0, "direction": "mosi", "to_cs": 4}])
    assert c.apply("mosi", 1, FRAME).cs == 4
    c = chain([{"kind": "misroute", "p": 1.0, "direction": "mosi"}])
    targets = {c.apply("mosi", 2, FRAME).cs for _ in range(200)}
    assert targets == {0, 1, 3, 4, 5, 6}                # any chip-select, the IMU's too


def test_chain_applies_in_configured_order():
    c = chain([{"kind": "truncate", "p": 1.0, "keep_bytes": 3},
               {"kind": "stuck_at", "bits": [40], "value": 1}])
    assert c.apply("mosi", 0, bytes(17)).data == bytes(3)      # bit 40 no longer exists


def test_parse_faults_from_a_scenario_toml():
    import tomllib
    text = """
[[bus.faults]]
kind = "gilbert_elliott"
direction = "miso"
cs = [0, 5]
p_good_to_bad = 1e-4
p_bad_to_good = 0.2
ber_bad = 0.5

[[bus.faults]]
kind = "misroute"
direction = "mosi"
p = 0.001
to_cs = 3
"""
    specs = parse_faults(tomllib.loads(text)["bus"]["faults"], W)
    assert [s.kind for s in specs] == ["gilbert_elliott", "misroute"]
    assert specs[0].cs == (0, 5) and specs[0].directions == ("miso",)
    c = FaultChain(specs, 9)
    assert len(c.chains[("miso", 5)]) == 1 and len(c.chains[("mosi", 5)]) == 1
    assert not c.chains[("mosi", 0)][0].p.get("ber")


def test_fault_names_must_differ():
    with pytest.raises(InputError, match="key 'bus.faults.1.name': name 'x' used twice"):
        parse_faults([{"kind": "drop", "p": 0.1, "name": "x"},
                      {"kind": "ber", "ber": 0.1, "name": "x"}], W)


def test_the_spec_example_parses():
    import re
    import tomllib
    from pathlib import Path
    doc = (Path(__file__).resolve().parents[1] / "docs" / "protocol.md").read_text()
    block = re.search(r"```toml\n(.*?)```", doc, re.S).group(1)
    text = "\n".join(line.strip() for line in block.splitlines())
    specs = parse_faults(tomllib.loads(text)["bus"]["faults"], W)
    assert [s.kind for s in specs] == ["gilbert_elliott", "misroute"]


EVERY_KIND = [
    {"kind": "ber", "ber": 0.05, "name": "b"},
    {"kind": "gilbert_elliott", "p_good_to_bad": 0.01, "p_bad_to_good": 0.2, "name": "g"},
    {"kind": "stuck_at", "bits": [3, 77], "value": 1, "name": "s"},
    {"kind": "bit_slip", "p": 0.3, "name": "sl"},
    {"kind": "truncate", "p": 0.3, "name": "t"},
    {"kind": "misroute", "p": 0.3, "direction": "mosi", "name": "m"},
    {"kind": "drop", "p": 0.2, "name": "d"},
]


@given(st.lists(st.tuples(st.sampled_from(["mosi", "miso"]), st.integers(0, 6),
                          st.binary(min_size=0, max_size=24)), min_size=1, max_size=40),
       st.integers(0, 2**32))
@settings(max_examples=60, deadline=None)
def test_drawing_first_and_applying_later_is_applying_at_once(frames, seed):
    """A chain's draws depend on a frame's length and chip-select only, so the windowed
    world may draw a MISO frame's faults before the leg has loaded its bytes: drawn for
    every frame first, applied afterwards, the deliveries are those of applying each at
    once."""
    now, later = chain(EVERY_KIND, seed), chain(EVERY_KIND, seed)
    at_once = [now.apply(d, cs, data) for d, cs, data in frames]
    drawn = [later.draw(d, cs, len(data)) for d, cs, data in frames]
    for plan, got, (_d, _cs, data) in zip(drawn, at_once, frames):
        d = plan.apply(data)
        assert (d.data, d.cs) == (got.data, got.cs)
        assert plan.n == len(got.data)
